/*
 * bench.c - host time per controller call (rt_controller_eval), median over batches.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * usage: bench [CALLS_PER_BATCH [BATCHES]]
 * Cycles through the test states of m4/test_vectors.h so that no call can be
 * folded away; prints "ns_per_call_median=... ns_per_call_min=...".
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "regiontrack_controller.h"
#include "test_vectors.h"

static rt_real work[RT_CONTROLLER_WORK_REALS];
static rt_int iwork[RT_CONTROLLER_WORK_INTS];

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define MAX_BATCHES 1001

int main(int argc, char **argv)
{
    static rt_controller_t ctrl;
    static double per_call[MAX_BATCHES];
    rt_controller_output_t out;
    volatile rt_real sink = 0;
    long calls = argc > 1 ? atol(argv[1]) : 2000;
    long batches = argc > 2 ? atol(argv[2]) : 101;
    long b, k;
    if (batches > MAX_BATCHES) batches = MAX_BATCHES;
    if (calls < 1 || batches < 1) return 64;
    if (rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork,
                           RT_CONTROLLER_WORK_INTS, NULL) != RT_OK) {
        return 1;
    }
    for (b = -5; b < batches; ++b) {   /* 5 warm-up batches */
        double start = now_ns();
        for (k = 0; k < calls; ++k) {
            int i = (int)(k % RT_TV_N);
            rt_controller_eval(&ctrl, rt_tv_t[i], rt_tv_eta[i], rt_tv_v[i], rt_tv_theta_hat[i], &out);
            sink = sink + out.tau[0];
        }
        if (b >= 0) per_call[b] = (now_ns() - start) / (double)calls;
    }
    qsort(per_call, (size_t)batches, sizeof per_call[0], compare_doubles);
    printf("ns_per_call_median=%.1f ns_per_call_min=%.1f calls_per_batch=%ld batches=%ld\n",
           per_call[batches / 2], per_call[0], calls, batches);
    return sink != sink;   /* keeps sink alive; 0 unless NaN */
}

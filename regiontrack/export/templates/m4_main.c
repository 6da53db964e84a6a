/*
 * m4_main.c - run the controller on a Cortex-M4F (QEMU mps2-an386, semihosting).
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * Prints, with integers only (no float printf, which would pull in soft-double code):
 *   sizeof rt_controller_t=<bytes> rt_controller_output_t=<bytes>
 *   tau <i> <status> <bits of tau[0]> ... <bits of tau[5]>     (IEEE bits in hex, one line per test state)
 *   maxrel <max relative error vs the double reference in units of 1e-9>
 *   stack_bytes=<stack used by one rt_controller_eval call, measured by painting>
 *   systick_ticks=<ticks> calls=<n>   (SysTick over n calls; meaningful with qemu -icount shift=0)
 * and exits with 0 if every state is within RT_TV_TOL of the reference, 1 otherwise.
 *
 * Built with -DRT_M4_TRACE_ONLY it makes one marked call and exits: counting
 * the instructions between rt_region_begin and rt_region_end in a
 * "qemu -singlestep -d exec,nochain" log gives the exact instruction count.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "regiontrack_controller.h"
#include "test_vectors.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

#ifndef RT_M4_TIMED_CALLS
#define RT_M4_TIMED_CALLS 100
#endif

static rt_real work[RT_CONTROLLER_WORK_REALS];
static rt_int iwork[RT_CONTROLLER_WORK_INTS];
static rt_controller_t ctrl;
static rt_controller_output_t out;

void rt_region_begin(void) __attribute__((noinline));
void rt_region_end(void) __attribute__((noinline));
void rt_region_begin(void) { __asm__ __volatile__("" ::: "memory"); }
void rt_region_end(void) { __asm__ __volatile__("" ::: "memory"); }

#ifdef RT_M4_TRACE_ONLY
int main(void)
{
    if (rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork,
                           RT_CONTROLLER_WORK_INTS, NULL) != RT_OK) {
        return 1;
    }
    /* an empty region first, to subtract the cost of the markers themselves */
    rt_region_begin();
    rt_region_end();
    rt_region_begin();
    rt_controller_eval(&ctrl, rt_tv_t[0], rt_tv_eta[0], rt_tv_v[0], rt_tv_theta_hat[0], &out);
    rt_region_end();
    return 0;
}
#else

static void print_bits(rt_real x)
{
#if RT_REAL_IS_FLOAT
    uint32_t bits;
    memcpy(&bits, &x, sizeof bits);
    printf(" %08lx", (unsigned long)bits);
#else
    uint32_t words[2];
    memcpy(words, &x, sizeof words);
    /* little endian: words[1] holds the sign, exponent and high mantissa */
    printf(" %08lx%08lx", (unsigned long)words[1], (unsigned long)words[0]);
#endif
}

static rt_real abs_real(rt_real x) { return x < 0 ? -x : x; }

/* Stack painting: fill the free stack below the caller with a pattern, run one call,
 * find the deepest word that changed. */
#define PAINT_WORDS 4096u
#define PAINT_PATTERN 0xC0FFEE11u

static uint32_t *current_sp(void)
{
    uint32_t *sp;
    __asm__ __volatile__("mov %0, sp" : "=r"(sp));
    return sp;
}

static void paint(uint32_t *lo, uint32_t *hi) __attribute__((noinline));
static void paint(uint32_t *lo, uint32_t *hi)
{
    volatile uint32_t *p;
    for (p = lo; p < hi; ++p) *p = PAINT_PATTERN;
}

static unsigned long measure_stack(void) __attribute__((noinline));
static unsigned long measure_stack(void)
{
    uint32_t *top = current_sp() - 32;            /* leave room for paint()'s own frame */
    uint32_t *bottom = top - PAINT_WORDS;
    volatile uint32_t *p;
    paint(bottom, top);
    rt_controller_eval(&ctrl, rt_tv_t[1 % RT_TV_N], rt_tv_eta[1 % RT_TV_N], rt_tv_v[1 % RT_TV_N],
                       rt_tv_theta_hat[1 % RT_TV_N], &out);
    for (p = bottom; p < top && *p == PAINT_PATTERN; ++p) {
    }
    return (unsigned long)((uintptr_t)top - (uintptr_t)p) + 32u * 4u;
}

int main(void)
{
    int i, k, status, failed = 0;
    uint32_t s0, s1;
    rt_real max_rel = 0;
    if (rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork,
                           RT_CONTROLLER_WORK_INTS, NULL) != RT_OK) {
        printf("init failed\n");
        return 1;
    }
    printf("sizeof rt_controller_t=%lu rt_controller_output_t=%lu\n",
           (unsigned long)sizeof(rt_controller_t), (unsigned long)sizeof(rt_controller_output_t));
    for (i = 0; i < RT_TV_N; ++i) {
        rt_real err = 0, scale = 0;
        status = rt_controller_eval(&ctrl, rt_tv_t[i], rt_tv_eta[i], rt_tv_v[i], rt_tv_theta_hat[i], &out);
        printf("tau %d %d", i, status);
        for (k = 0; k < 6; ++k) {
            rt_real d = abs_real(out.tau[k] - rt_tv_tau_ref[i][k]);
            err = d > err ? d : err;
            scale = abs_real(rt_tv_tau_ref[i][k]) > scale ? abs_real(rt_tv_tau_ref[i][k]) : scale;
            print_bits(out.tau[k]);
        }
        printf("\n");
        if (status != RT_OK) failed = 1;
        if (scale > 0) err = err / scale;
        max_rel = err > max_rel ? err : max_rel;
        if (!(err <= (rt_real)RT_TV_TOL)) failed = 1;
    }
    printf("maxrel_e9=%lu\n", (unsigned long)(max_rel * (rt_real)1e9 + (rt_real)0.5));
    printf("stack_bytes=%lu\n", measure_stack());

    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u;                                 /* enable, processor clock, no interrupt */
    s0 = SYST_CVR;
    for (k = 0; k < RT_M4_TIMED_CALLS; ++k) {
        i = k % RT_TV_N;
        rt_controller_eval(&ctrl, rt_tv_t[i], rt_tv_eta[i], rt_tv_v[i], rt_tv_theta_hat[i], &out);
    }
    s1 = SYST_CVR;
    SYST_CSR = 0u;
    printf("systick_ticks=%lu calls=%d\n", (unsigned long)((s0 - s1) & 0xFFFFFFu), RT_M4_TIMED_CALLS);
    printf(failed ? "FAIL\n" : "PASS\n");
    return failed;
}
#endif

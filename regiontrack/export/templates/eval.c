/*
 * eval.c - evaluate the generated controller at states read from stdin.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * Input: whitespace-separated numbers, per state
 *     t eta[6] v[6] theta_hat[RT_N_THETA]
 * Output: one line per state
 *     status tau[6] theta_hat_dot[RT_N_THETA] dxi[6] s[6]
 * printed with 17 significant digits (exact for both float and double).
 * Used by the regiontrack tests to check the C code against CasADi.
 */
#include <stdio.h>

#include "regiontrack_controller.h"

static rt_real work[RT_CONTROLLER_WORK_REALS];
static rt_int iwork[RT_CONTROLLER_WORK_INTS];

static int read_values(rt_real *dst, int n)
{
    int i;
    double value;
    for (i = 0; i < n; ++i) {
        if (scanf("%lf", &value) != 1) {
            return 0;
        }
        dst[i] = (rt_real)value;
    }
    return 1;
}

static void print_values(const rt_real *src, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        printf(" %.17g", (double)src[i]);
    }
}

int main(void)
{
    static rt_controller_t ctrl;
    rt_real t, eta[6], v[6], theta_hat[RT_N_THETA_ALLOC];
    rt_controller_output_t out;
    int status = rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork,
                                    RT_CONTROLLER_WORK_INTS, NULL);
    if (status != RT_OK) {
        fprintf(stderr, "rt_controller_init failed with %d\n", status);
        return 1;
    }
    while (read_values(&t, 1) && read_values(eta, 6) && read_values(v, 6)
           && read_values(theta_hat, RT_N_THETA)) {
        status = rt_controller_eval(&ctrl, t, eta, v, theta_hat, &out);
        printf("%d", status);
        print_values(out.tau, 6);
        print_values(out.theta_hat_dot, RT_N_THETA);
        print_values(out.dxi, 6);
        print_values(out.s, 6);
        printf("\n");
    }
    return 0;
}

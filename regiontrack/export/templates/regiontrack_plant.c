/*
 * regiontrack_plant.c - wrappers over the generated plant and plant RK4 step.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 */
#include "regiontrack_plant.h"

#include <stddef.h>

#define RT_AT_LEAST_1(n) ((n) > 0 ? (n) : 1)

static rt_real rt_plant_w[RT_AT_LEAST_1(RT_PLANT_SZ_W)];
static rt_int rt_plant_iw[RT_AT_LEAST_1(RT_PLANT_SZ_IW)];
static rt_real rt_plant_rk4_w[RT_AT_LEAST_1(RT_PLANT_RK4_SZ_W)];
static rt_int rt_plant_rk4_iw[RT_AT_LEAST_1(RT_PLANT_RK4_SZ_IW)];

int rt_plant_derivative(const rt_real *eta, const rt_real *v, const rt_real *tau,
                        const rt_real *theta, rt_real *eta_dot, rt_real *v_dot)
{
    const rt_real *arg[RT_AT_LEAST_1(RT_PLANT_SZ_ARG)];
    rt_real *res[RT_AT_LEAST_1(RT_PLANT_SZ_RES)];
    int i;
    for (i = 0; i < RT_AT_LEAST_1(RT_PLANT_SZ_ARG); ++i) {
        arg[i] = NULL;
    }
    for (i = 0; i < RT_AT_LEAST_1(RT_PLANT_SZ_RES); ++i) {
        res[i] = NULL;
    }
    arg[0] = eta;
    arg[1] = v;
    arg[2] = tau;
    arg[3] = theta;
    res[0] = eta_dot;
    res[1] = v_dot;
    return rt_plant_gen(arg, res, rt_plant_iw, rt_plant_w, 0);
}

int rt_plant_step(const rt_real *eta, const rt_real *v, const rt_real *tau,
                  const rt_real *theta, rt_real h, rt_real *eta_next, rt_real *v_next)
{
    const rt_real *arg[RT_AT_LEAST_1(RT_PLANT_RK4_SZ_ARG)];
    rt_real *res[RT_AT_LEAST_1(RT_PLANT_RK4_SZ_RES)];
    int i;
    for (i = 0; i < RT_AT_LEAST_1(RT_PLANT_RK4_SZ_ARG); ++i) {
        arg[i] = NULL;
    }
    for (i = 0; i < RT_AT_LEAST_1(RT_PLANT_RK4_SZ_RES); ++i) {
        res[i] = NULL;
    }
    arg[0] = eta;
    arg[1] = v;
    arg[2] = tau;
    arg[3] = theta;
    arg[4] = &h;
    res[0] = eta_next;
    res[1] = v_next;
    return rt_plant_rk4_gen(arg, res, rt_plant_rk4_iw, rt_plant_rk4_w, 0);
}

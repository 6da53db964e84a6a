/*
 * regiontrack_plant.h - the vehicle model for software-in-the-loop tests.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * The plant is eqs. (1)-(2) of the paper, M v' + C(v) v + D(v) v + g(eta) = tau,
 * eta' = J(eta) v, with the adapted parameters theta as an input (layout
 * RT_THETA_* in regiontrack_controller.h) and every other vehicle parameter
 * fixed at its config value.  Not needed on the vehicle.
 *
 * The wrappers keep their work memory in static arrays (no heap), so they are
 * not reentrant: call them from one thread only.
 */
#ifndef REGIONTRACK_PLANT_H
#define REGIONTRACK_PLANT_H

#include "regiontrack_controller.h"
#include "rt_plant_gen.h"
#include "rt_plant_rk4_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

/* work sizes (from rt_plant_gen_work() and rt_plant_rk4_gen_work()) */
#define RT_PLANT_SZ_ARG @PLANT_SZ_ARG@
#define RT_PLANT_SZ_RES @PLANT_SZ_RES@
#define RT_PLANT_SZ_IW @PLANT_SZ_IW@
#define RT_PLANT_SZ_W @PLANT_SZ_W@
#define RT_PLANT_RK4_SZ_ARG @RK4_SZ_ARG@
#define RT_PLANT_RK4_SZ_RES @RK4_SZ_RES@
#define RT_PLANT_RK4_SZ_IW @RK4_SZ_IW@
#define RT_PLANT_RK4_SZ_W @RK4_SZ_W@

/**
 * Plant derivative: (eta', v') = plant(eta, v, tau, theta).
 * @return 0 on success, nonzero if the generated function failed.
 */
int rt_plant_derivative(const rt_real *eta, const rt_real *v, const rt_real *tau,
                        const rt_real *theta, rt_real *eta_dot, rt_real *v_dot);

/**
 * One classical RK4 step of length h (s) of the plant with tau held constant
 * over the step (zero-order hold, as a real thruster command is).
 * eta_next/v_next may not alias eta/v.
 * @return 0 on success, nonzero if the generated function failed.
 */
int rt_plant_step(const rt_real *eta, const rt_real *v, const rt_real *tau,
                  const rt_real *theta, rt_real h, rt_real *eta_next, rt_real *v_next);

#ifdef __cplusplus
}
#endif

#endif /* REGIONTRACK_PLANT_H */

/*
 * regiontrack_controller.h - C API of the adaptive region tracking controller
 * (Li, Hou & Cheah, ICARCV 2010) exported by regiontrack @RT_VERSION@.
 *
 * Config:    @CONFIG_NAME@
 * Precision: @PRECISION@ (rt_real = casadi_real = @REAL_TYPE@, rt_int = casadi_int = @INT_TYPE@)
 *
 * Plain C99, no heap, no global mutable state: every call works only on the
 * rt_controller_t the caller owns and on the work memory handed to
 * rt_controller_init().  The arithmetic is in rt_controller_gen.c, generated
 * by CasADi @CASADI_VERSION@ from the symbolic control law.
 *
 * Typical firmware use (one call per control period dt):
 *
 *     static rt_real work[RT_CONTROLLER_WORK_REALS];
 *     static rt_int iwork[RT_CONTROLLER_WORK_INTS];
 *     static rt_controller_t ctrl;
 *     rt_controller_output_t out;
 *     rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS,
 *                        iwork, RT_CONTROLLER_WORK_INTS, NULL);
 *     for (;;) {
 *         ... read t, eta, v from the navigation filter ...
 *         if (rt_controller_step(&ctrl, t, eta, v, dt, &out) != RT_OK) { ... fail safe ... }
 *         ... send out.tau to the thruster allocation ...
 *     }
 */
#ifndef REGIONTRACK_CONTROLLER_H
#define REGIONTRACK_CONTROLLER_H

#include <stddef.h>

#include "rt_controller_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Scalar types of the generated code. */
typedef casadi_real rt_real;
typedef casadi_int rt_int;

/** 1 if rt_real is float, 0 if it is double. */
#define RT_REAL_IS_FLOAT @REAL_IS_FLOAT@

/** Number of runtime parameters (the config's `parameters:`); 0: every number is compiled in. */
#define RT_N_P @N_P@
#if RT_N_P > 0
#include "regiontrack_params.h"   /* rt_params_t, its defaults and checks */
#endif

/* ------------------------------------------------------------------ sizes */
#define RT_N_ETA 6      /**< eta = [x y z phi theta psi]: m, m, m, rad, rad, rad (earth frame, zyx Euler) */
#define RT_N_V 6        /**< v = [u v w p q r]: m/s, m/s, m/s, rad/s, rad/s, rad/s (body frame) */
#define RT_N_TAU 6      /**< tau = [X Y Z K M N]: N, N, N, N m, N m, N m (body frame) */
#define RT_N_THETA @N_THETA@    /**< number of adapted parameters (length of theta_hat) */
/** RT_N_THETA, but at least 1 (for array declarations). */
#define RT_N_THETA_ALLOC @N_THETA_ALLOC@

/* ---------------------------------------------------- work memory (from rt_controller_gen_work()) */
#define RT_CONTROLLER_SZ_ARG @SZ_ARG@   /**< pointers to inputs */
#define RT_CONTROLLER_SZ_RES @SZ_RES@   /**< pointers to outputs */
#define RT_CONTROLLER_SZ_IW @SZ_IW@    /**< integer work elements (rt_int) */
#define RT_CONTROLLER_SZ_W @SZ_W@     /**< real work elements (rt_real) */
/** Length of the rt_real work array to pass to rt_controller_init() (RT_CONTROLLER_SZ_W, at least 1). */
#define RT_CONTROLLER_WORK_REALS ((RT_CONTROLLER_SZ_W) > 0 ? (RT_CONTROLLER_SZ_W) : 1)
/** Length of the rt_int work array to pass to rt_controller_init() (RT_CONTROLLER_SZ_IW, at least 1). */
#define RT_CONTROLLER_WORK_INTS ((RT_CONTROLLER_SZ_IW) > 0 ? (RT_CONTROLLER_SZ_IW) : 1)

/* ------------------------------------------ parameter vector layout (theta_hat, theta) */
/* Index of each adapted parameter in theta_hat (and in the plant's theta). */
@THETA_INDEX_MACROS@
/** Parameter values of the config's vehicle model, in theta order (the "true" plant values). */
#define RT_THETA_NOMINAL_INIT { @THETA_NOMINAL@ }
/** Initial estimate theta_hat(0) of the config (adaptation.initial_estimate), in theta order. */
#define RT_THETA_HAT0_INIT { @THETA_HAT0@ }

/* ------------------------------------------------------------ return codes */
#define RT_OK 0                   /**< success */
#define RT_ERR_ARGUMENT (-1)      /**< a NULL pointer where an array was required */
#define RT_ERR_WORK (-2)          /**< work memory missing or smaller than the macros above */
#define RT_ERR_NOT_INITIALIZED (-3) /**< rt_controller_init() was not called (or failed) */
#define RT_ERR_EVAL (-4)          /**< the generated function returned an error */
#define RT_ERR_NOT_FINITE (-5)    /**< an output is NaN or infinite (outputs are still written) */
#define RT_ERR_PARAMS (-6)        /**< rt_controller_set_params: a value fails its check (previous kept) */

/** Controller instance: owned by the caller, filled by rt_controller_init(). */
typedef struct rt_controller {
    const rt_real *arg[RT_CONTROLLER_SZ_ARG];   /**< input pointers handed to the generated code */
    rt_real *res[RT_CONTROLLER_SZ_RES];         /**< output pointers handed to the generated code */
    rt_real *w;                                 /**< caller's real work memory */
    rt_int *iw;                                 /**< caller's integer work memory */
    rt_real theta_hat[RT_N_THETA_ALLOC];        /**< current parameter estimate (used by rt_controller_step) */
    rt_real theta_hat_comp[RT_N_THETA_ALLOC];   /**< compensation of the summation theta_hat += dt * theta_hat_dot */
#if RT_N_P > 0
    rt_real p[RT_N_P];                          /**< runtime parameters in force (rt_controller_set_params) */
#endif
    int initialized;                            /**< nonzero after a successful init */
} rt_controller_t;

/** Everything one controller evaluation returns (units in README.md). */
typedef struct rt_controller_output {
    rt_real tau[RT_N_TAU];                  /**< control forces/moments, eq. (17): N, N m (body frame) */
    rt_real theta_hat_dot[RT_N_THETA_ALLOC];/**< adaptation law, eq. (18): units of theta_hat per second */
    rt_real dxi[RT_N_ETA];                  /**< region error Delta xi, eq. (10); alpha*dxi is a velocity */
    rt_real s[RT_N_V];                      /**< sliding vector s = v - v_r, eq. (13): m/s, rad/s */
} rt_controller_output_t;

/**
 * Prepare a controller.
 *
 * @param ctrl        instance to initialise (caller-owned storage, e.g. static)
 * @param work        rt_real work array of at least RT_CONTROLLER_WORK_REALS elements
 * @param n_work      its length in elements
 * @param iwork       rt_int work array of at least RT_CONTROLLER_WORK_INTS elements
 * @param n_iwork     its length in elements
 * @param theta_hat0  initial estimate, RT_N_THETA values in the layout above,
 *                    or NULL for the config's RT_THETA_HAT0_INIT
 * @return RT_OK, RT_ERR_ARGUMENT or RT_ERR_WORK
 */
int rt_controller_init(rt_controller_t *ctrl, rt_real *work, size_t n_work,
                       rt_int *iwork, size_t n_iwork, const rt_real *theta_hat0);

/**
 * Evaluate the control law once, as a pure function of its inputs
 * (the instance's own theta_hat is neither read nor changed).
 *
 * @param t          time in s (drives the reference eta_o(t) and the scaling S(t))
 * @param eta        RT_N_ETA values: position (m) and zyx Euler angles (rad)
 * @param v          RT_N_V values: body velocities (m/s) and rates (rad/s)
 * @param theta_hat  RT_N_THETA parameter estimates (may be NULL only if RT_N_THETA == 0)
 * @param out        receives tau, theta_hat_dot, dxi and s
 * @return RT_OK, RT_ERR_ARGUMENT, RT_ERR_NOT_INITIALIZED, RT_ERR_EVAL or RT_ERR_NOT_FINITE
 */
int rt_controller_eval(rt_controller_t *ctrl, rt_real t, const rt_real *eta, const rt_real *v,
                       const rt_real *theta_hat, rt_controller_output_t *out);

/**
 * One control period: evaluate with the instance's theta_hat, then advance the
 * estimate by explicit Euler, theta_hat += dt * theta_hat_dot, with compensated
 * (Kahan) summation: at kHz rates the increments are close to the resolution of
 * theta_hat in float, and plain summation would lose or bias them.
 * If the outputs are not finite, theta_hat is left unchanged.
 * (Needs IEEE arithmetic: do not compile regiontrack_controller.c with -ffast-math.)
 *
 * @param dt  time in s until the next call (the control period)
 * @return as rt_controller_eval()
 */
int rt_controller_step(rt_controller_t *ctrl, rt_real t, const rt_real *eta, const rt_real *v,
                       rt_real dt, rt_controller_output_t *out);

/** Copy the current estimate (RT_N_THETA values) into theta_hat. */
void rt_controller_get_theta_hat(const rt_controller_t *ctrl, rt_real *theta_hat);

/** Replace the current estimate with RT_N_THETA values. */
void rt_controller_set_theta_hat(rt_controller_t *ctrl, const rt_real *theta_hat);

/** Name of parameter i of theta (e.g. "m_T"), or NULL if i is out of range. */
const char *rt_controller_parameter_name(int i);

#if RT_N_P > 0
/**
 * Replace the runtime parameters (rt_controller_init starts with RT_PARAMS_DEFAULT_INIT).
 * Takes effect at the next evaluation; theta_hat is kept.
 *
 * @param bad_index  if not NULL, receives -1, or the index in p of the first failed value
 * @return RT_OK, RT_ERR_ARGUMENT, or RT_ERR_PARAMS (a value is not finite, a gain or size is
 *         not positive, waypoint times do not increase): then the previous parameters are kept
 */
int rt_controller_set_params(rt_controller_t *ctrl, const rt_params_t *params, int *bad_index);

/** The runtime parameters in force. */
void rt_controller_get_params(const rt_controller_t *ctrl, rt_params_t *params);
#endif

#ifdef __cplusplus
}
#endif

#endif /* REGIONTRACK_CONTROLLER_H */

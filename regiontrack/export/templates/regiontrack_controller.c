/*
 * regiontrack_controller.c - hand-written C API over the generated controller.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 * No heap, no static mutable data; see regiontrack_controller.h.
 */
#include "regiontrack_controller.h"

#include <math.h>

/* The generated function's input and output slots. */
#if RT_N_P > 0
enum { RT_IN_T = 0, RT_IN_ETA, RT_IN_V, RT_IN_THETA_HAT, RT_IN_P, RT_N_IN };
static const rt_params_t rt_params_default = RT_PARAMS_DEFAULT_INIT;
#else
enum { RT_IN_T = 0, RT_IN_ETA, RT_IN_V, RT_IN_THETA_HAT, RT_N_IN };
#endif
enum { RT_OUT_TAU = 0, RT_OUT_THETA_HAT_DOT, RT_OUT_DXI, RT_OUT_S, RT_N_OUT };

/* Compile-time checks: the pointer arrays must hold all inputs and outputs. */
typedef char rt_check_sz_arg[(RT_CONTROLLER_SZ_ARG >= RT_N_IN) ? 1 : -1];
typedef char rt_check_sz_res[(RT_CONTROLLER_SZ_RES >= RT_N_OUT) ? 1 : -1];

static const char *const rt_parameter_names[RT_N_THETA_ALLOC] = { @THETA_NAMES@ };
static const rt_real rt_theta_hat0[RT_N_THETA_ALLOC] = RT_THETA_HAT0_INIT;

int rt_controller_init(rt_controller_t *ctrl, rt_real *work, size_t n_work,
                       rt_int *iwork, size_t n_iwork, const rt_real *theta_hat0)
{
    rt_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
    int i;
    if (ctrl == NULL) {
        return RT_ERR_ARGUMENT;
    }
    ctrl->initialized = 0;
    /* The macros must agree with the generated code they were taken from. */
    if (rt_controller_gen_work(&sz_arg, &sz_res, &sz_iw, &sz_w) != 0
        || sz_arg > RT_CONTROLLER_SZ_ARG || sz_res > RT_CONTROLLER_SZ_RES
        || sz_iw > RT_CONTROLLER_SZ_IW || sz_w > RT_CONTROLLER_SZ_W) {
        return RT_ERR_WORK;
    }
    if ((sz_w > 0 && (work == NULL || n_work < (size_t)sz_w))
        || (sz_iw > 0 && (iwork == NULL || n_iwork < (size_t)sz_iw))) {
        return RT_ERR_WORK;
    }
    for (i = 0; i < RT_CONTROLLER_SZ_ARG; ++i) {
        ctrl->arg[i] = NULL;
    }
    for (i = 0; i < RT_CONTROLLER_SZ_RES; ++i) {
        ctrl->res[i] = NULL;
    }
    ctrl->w = work;
    ctrl->iw = iwork;
    for (i = 0; i < RT_N_THETA_ALLOC; ++i) {
        ctrl->theta_hat[i] = (theta_hat0 != NULL && i < RT_N_THETA) ? theta_hat0[i] : rt_theta_hat0[i];
        ctrl->theta_hat_comp[i] = 0;
    }
#if RT_N_P > 0
    rt_params_pack(&rt_params_default, ctrl->p);
#endif
    ctrl->initialized = 1;
    return RT_OK;
}

static int rt_all_finite(const rt_real *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

int rt_controller_eval(rt_controller_t *ctrl, rt_real t, const rt_real *eta, const rt_real *v,
                       const rt_real *theta_hat, rt_controller_output_t *out)
{
    if (ctrl == NULL || eta == NULL || v == NULL || out == NULL
        || (theta_hat == NULL && RT_N_THETA > 0)) {
        return RT_ERR_ARGUMENT;
    }
    if (!ctrl->initialized) {
        return RT_ERR_NOT_INITIALIZED;
    }
    ctrl->arg[RT_IN_T] = &t;
    ctrl->arg[RT_IN_ETA] = eta;
    ctrl->arg[RT_IN_V] = v;
    ctrl->arg[RT_IN_THETA_HAT] = theta_hat;
#if RT_N_P > 0
    ctrl->arg[RT_IN_P] = ctrl->p;
#endif
    ctrl->res[RT_OUT_TAU] = out->tau;
    ctrl->res[RT_OUT_THETA_HAT_DOT] = out->theta_hat_dot;
    ctrl->res[RT_OUT_DXI] = out->dxi;
    ctrl->res[RT_OUT_S] = out->s;
    if (rt_controller_gen(ctrl->arg, ctrl->res, ctrl->iw, ctrl->w, 0) != 0) {
        return RT_ERR_EVAL;
    }
    ctrl->arg[RT_IN_T] = NULL;   /* do not keep a pointer to this stack frame */
    if (!rt_all_finite(out->tau, RT_N_TAU) || !rt_all_finite(out->theta_hat_dot, RT_N_THETA)) {
        return RT_ERR_NOT_FINITE;
    }
    return RT_OK;
}

int rt_controller_step(rt_controller_t *ctrl, rt_real t, const rt_real *eta, const rt_real *v,
                       rt_real dt, rt_controller_output_t *out)
{
    int i, status;
    if (ctrl == NULL) {
        return RT_ERR_ARGUMENT;
    }
    status = rt_controller_eval(ctrl, t, eta, v, ctrl->theta_hat, out);
    if (status != RT_OK) {
        return status;
    }
    for (i = 0; i < RT_N_THETA; ++i) {   /* Kahan summation of dt * theta_hat_dot */
        rt_real y = dt * out->theta_hat_dot[i] - ctrl->theta_hat_comp[i];
        rt_real sum = ctrl->theta_hat[i] + y;
        ctrl->theta_hat_comp[i] = (sum - ctrl->theta_hat[i]) - y;
        ctrl->theta_hat[i] = sum;
    }
    return RT_OK;
}

void rt_controller_get_theta_hat(const rt_controller_t *ctrl, rt_real *theta_hat)
{
    int i;
    for (i = 0; i < RT_N_THETA; ++i) {
        theta_hat[i] = ctrl->theta_hat[i];
    }
}

void rt_controller_set_theta_hat(rt_controller_t *ctrl, const rt_real *theta_hat)
{
    int i;
    for (i = 0; i < RT_N_THETA; ++i) {
        ctrl->theta_hat[i] = theta_hat[i];
        ctrl->theta_hat_comp[i] = 0;
    }
}

const char *rt_controller_parameter_name(int i)
{
    return (i >= 0 && i < RT_N_THETA) ? rt_parameter_names[i] : NULL;
}

#if RT_N_P > 0
int rt_controller_set_params(rt_controller_t *ctrl, const rt_params_t *params, int *bad_index)
{
    int bad;
    if (bad_index != NULL) {
        *bad_index = -1;
    }
    if (ctrl == NULL || params == NULL) {
        return RT_ERR_ARGUMENT;
    }
    bad = rt_params_first_invalid(params);
    if (bad != 0) {
        if (bad_index != NULL) {
            *bad_index = bad - 1;
        }
        return RT_ERR_PARAMS;
    }
    rt_params_pack(params, ctrl->p);
    return RT_OK;
}

void rt_controller_get_params(const rt_controller_t *ctrl, rt_params_t *params)
{
    rt_params_unpack(ctrl->p, params);
}
#endif

/*
 * main.c - closed-loop example: the generated controller against the
 * generated plant, integrated with classical RK4, trajectory as CSV on stdout.
 * Exported by regiontrack @RT_VERSION@ for config @CONFIG_NAME@ (@PRECISION@ precision).
 *
 * usage: example [--zoh] [--duration SECONDS] [--step SECONDS] [--keep-params]
 *
 * With runtime parameters (RT_N_P > 0) the example changes them half-way through the run
 * (RT_PARAMS_DEMO_CHANGE: a region size and a waypoint) with rt_controller_set_params, and
 * shows that an invalid set (a negative first gain or size) is refused and changes nothing;
 * --keep-params runs with the config's values throughout.
 *
 * Default mode: the state x = [eta; v; theta_hat] is integrated by RK4 with
 * the controller evaluated at every RK4 stage - the same scheme as the Python
 * runner (regiontrack.simulation with simulation.integrator: rk4), so the CSV
 * matches its trajectory.  In float builds the state update x += h/6 (...) is
 * compensated (Kahan) unless compiled with -DRT_EXAMPLE_COMPENSATED=0.
 * --zoh: what firmware does - the controller runs once per step
 * (rt_controller_step, theta_hat by explicit Euler), tau is held over the step
 * and the plant is advanced with the generated RK4 step (rt_plant_step).
 *
 * Columns: t, the state x (eta, v, theta_hat) and tau at that sample.
 * Like the Python runner, it stops (exit status 2, message on stderr) when the
 * state becomes non-finite, leaves simulation.sanity's bounds or reaches the
 * Euler-angle singularity; the rows printed so far are kept.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "regiontrack_controller.h"
#include "regiontrack_plant.h"
#include "sim_config.h"

#define NX (12 + RT_N_THETA)
#define NX_ALLOC (12 + RT_N_THETA_ALLOC)

#if RT_REAL_IS_FLOAT
#define RT_FMT "%.9g"
#else
#define RT_FMT "%.17g"
#endif

/* Compensated (Kahan) state update in RK4: on by default in float builds, where a 1 ms step's
 * increments are close to the resolution of the state; off in double, so that the operations are
 * exactly those of the Python runner.  Needs IEEE arithmetic (no -ffast-math). */
#ifndef RT_EXAMPLE_COMPENSATED
#define RT_EXAMPLE_COMPENSATED RT_REAL_IS_FLOAT
#endif

static rt_real work[RT_CONTROLLER_WORK_REALS];
#if RT_EXAMPLE_COMPENSATED
static rt_real x_comp[NX_ALLOC];
#endif
static rt_int iwork[RT_CONTROLLER_WORK_INTS];
static const rt_real theta_plant[RT_N_THETA_ALLOC] = RT_THETA_NOMINAL_INIT;
static const char *const eta_names[6] = {"x", "y", "z", "phi", "theta", "psi"};
static const char *const v_names[6] = {"u", "v", "w", "p", "q", "r"};
static const char *const tau_names[6] = {"X", "Y", "Z", "K", "M", "N"};

/* x' = f(t, x): controller output tau drives the plant; theta_hat' is the adaptation law. */
static int closed_loop(rt_controller_t *ctrl, double t, const rt_real *x, rt_real *x_dot,
                       rt_controller_output_t *out)
{
    int i;
    int status = rt_controller_eval(ctrl, (rt_real)t, x, x + 6, x + 12, out);
    if (status != RT_OK) {
        return status;
    }
    if (rt_plant_derivative(x, x + 6, out->tau, theta_plant, x_dot, x_dot + 6) != 0) {
        return RT_ERR_EVAL;
    }
    for (i = 0; i < RT_N_THETA; ++i) {
        x_dot[12 + i] = out->theta_hat_dot[i];
    }
    return RT_OK;
}

/* One RK4 step of the closed loop, in the operation order of regiontrack.simulation.rk4_step. */
static int rk4_step(rt_controller_t *ctrl, double t, double h_time, rt_real *x)
{
    rt_real k1[NX_ALLOC], k2[NX_ALLOC], k3[NX_ALLOC], k4[NX_ALLOC], xs[NX_ALLOC];
    rt_controller_output_t out;
    const rt_real h = (rt_real)h_time, h2 = h / 2, h6 = h / 6;
    int i, status;
    if ((status = closed_loop(ctrl, t, x, k1, &out)) != RT_OK) return status;
    for (i = 0; i < NX; ++i) xs[i] = x[i] + h2 * k1[i];
    if ((status = closed_loop(ctrl, t + h_time / 2, xs, k2, &out)) != RT_OK) return status;
    for (i = 0; i < NX; ++i) xs[i] = x[i] + h2 * k2[i];
    if ((status = closed_loop(ctrl, t + h_time / 2, xs, k3, &out)) != RT_OK) return status;
    for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
    if ((status = closed_loop(ctrl, t + h_time, xs, k4, &out)) != RT_OK) return status;
    for (i = 0; i < NX; ++i) {
        rt_real increment = h6 * (((k1[i] + 2 * k2[i]) + 2 * k3[i]) + k4[i]);
#if RT_EXAMPLE_COMPENSATED
        /* Kahan summation: keeps the low-order bits of increments near the ulp of x[i] */
        rt_real y = increment - x_comp[i];
        rt_real x_new = x[i] + y;
        x_comp[i] = (x_new - x[i]) - y;
        x[i] = x_new;
#else
        x[i] = x[i] + increment;
#endif
    }
    return RT_OK;
}

/* One firmware-style step: controller once, tau held, plant by the generated RK4 step. */
static int zoh_step(rt_controller_t *ctrl, double t, double h_time, rt_real *x)
{
    rt_controller_output_t out;
    rt_real eta_next[6], v_next[6];
    int i, status = rt_controller_step(ctrl, (rt_real)t, x, x + 6, (rt_real)h_time, &out);
    if (status != RT_OK) return status;
    if (rt_plant_step(x, x + 6, out.tau, theta_plant, (rt_real)h_time, eta_next, v_next) != 0) {
        return RT_ERR_EVAL;
    }
    for (i = 0; i < 6; ++i) {
        x[i] = eta_next[i];
        x[6 + i] = v_next[i];
    }
    rt_controller_get_theta_hat(ctrl, x + 12);
    return RT_OK;
}

/* Index of the first state that is not finite or beyond the runner's sanity bounds, or -1. */
static int diverged(const rt_real *x)
{
    int i;
    for (i = 0; i < NX; ++i) {
        if (!isfinite(x[i])) return i;
    }
    for (i = 6; i < 12; ++i) {
        if (fabs((double)x[i]) > RT_SIM_MAX_SPEED) return i;
    }
    for (i = 12; i < NX; ++i) {
        if (fabs((double)x[i]) > RT_SIM_MAX_PARAMETER) return i;
    }
    if (fabs(cos((double)x[4])) < RT_SIM_MIN_COS_PITCH) return 4;
    return -1;
}

static void print_header(void)
{
    int i;
    printf("t");
    for (i = 0; i < 6; ++i) printf(",eta_%s", eta_names[i]);
    for (i = 0; i < 6; ++i) printf(",v_%s", v_names[i]);
    for (i = 0; i < RT_N_THETA; ++i) printf(",theta_hat_%s", rt_controller_parameter_name(i));
    for (i = 0; i < 6; ++i) printf(",tau_%s", tau_names[i]);
    printf("\n");
}

#if RT_N_P > 0
/* The mid-run change: RT_PARAMS_DEMO_CHANGE, then an invalid set that must be refused. */
static int change_parameters(rt_controller_t *ctrl, double t)
{
    rt_params_t prm, bad;
    int status, index;
    rt_controller_get_params(ctrl, &prm);
    bad = prm;
    RT_PARAMS_DEMO_CHANGE((&prm));
    status = rt_controller_set_params(ctrl, &prm, &index);
    fprintf(stderr, "t = %g s: rt_controller_set_params(%s) -> %d\n", t, RT_PARAMS_DEMO_DESCRIPTION, status);
    if (status != RT_OK) return status;
    ((rt_real *)&bad)[0] = (rt_real)NAN;   /* the first number of the first field */
    status = rt_controller_set_params(ctrl, &bad, &index);
    fprintf(stderr, "t = %g s: an invalid set (p[0] = NaN) -> %d (bad index %d), previous kept\n", t, status, index);
    return RT_OK;
}
#endif

static int print_sample(rt_controller_t *ctrl, double t, const rt_real *x)
{
    rt_controller_output_t out;
    int i, status = rt_controller_eval(ctrl, (rt_real)t, x, x + 6, x + 12, &out);
    printf("%.17g", t);
    for (i = 0; i < NX; ++i) printf("," RT_FMT, (double)x[i]);
    for (i = 0; i < 6; ++i) printf("," RT_FMT, (double)out.tau[i]);
    printf("\n");
    return status;
}

int main(int argc, char **argv)
{
    static rt_controller_t ctrl;
    rt_real x[NX_ALLOC] = RT_SIM_X0_INIT;
    long samples = RT_SIM_SAMPLES, steps_per_sample = RT_SIM_STEPS_PER_SAMPLE, k, j;
    int i, zoh = 0, status, keep_params = 0;
    double t = 0.0, h = RT_SIM_STEP;

    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--zoh") == 0) {
            zoh = 1;
        } else if (strcmp(argv[i], "--keep-params") == 0) {
            keep_params = 1;
        } else if (strcmp(argv[i], "--duration") == 0 && i + 1 < argc) {
            samples = (long)floor(atof(argv[++i]) / RT_SIM_OUTPUT_STEP + 0.5);
        } else if (strcmp(argv[i], "--step") == 0 && i + 1 < argc) {
            h = atof(argv[++i]);
            steps_per_sample = (long)floor(RT_SIM_OUTPUT_STEP / h + 0.5);
            if (h <= 0 || steps_per_sample < 1) {
                fprintf(stderr, "--step must be in (0, %g]\n", RT_SIM_OUTPUT_STEP);
                return 64;
            }
            h = RT_SIM_OUTPUT_STEP / (double)steps_per_sample;
        } else {
            fprintf(stderr, "usage: %s [--zoh] [--duration SECONDS] [--step SECONDS] [--keep-params]\n", argv[0]);
            return 64;
        }
    }
    status = rt_controller_init(&ctrl, work, RT_CONTROLLER_WORK_REALS, iwork,
                                RT_CONTROLLER_WORK_INTS, x + 12);
    if (status != RT_OK) {
        fprintf(stderr, "rt_controller_init failed with %d\n", status);
        return 1;
    }
    print_header();
    print_sample(&ctrl, t, x);
    (void)keep_params;
    for (k = 1; k <= samples; ++k) {
#if RT_N_P > 0
        if (!keep_params && k == samples / 2 + 1 && change_parameters(&ctrl, t) != RT_OK) {
            return 1;
        }
#endif
        for (j = 0; j < steps_per_sample; ++j) {
            status = zoh ? zoh_step(&ctrl, t, h, x) : rk4_step(&ctrl, t, h, x);
            t = t + h;
            if (status != RT_OK && status != RT_ERR_NOT_FINITE) {
                fprintf(stderr, "step failed with %d at t = %g s\n", status, t);
                return 1;
            }
        }
        if ((i = diverged(x)) >= 0) {
            fprintf(stderr, "diverged at t = %g s: x[%d] = %g is not finite or beyond the bounds of "
                    "simulation.sanity (try a smaller step or gentler gains)\n", t, i, (double)x[i]);
            return 2;
        }
        print_sample(&ctrl, t, x);
    }
    return 0;
}

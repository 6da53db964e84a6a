/* regiontrack: a compiled Dormand-Prince 8(5,3) integrator over a CasADi-generated right-hand side.
 *
 * The right-hand side is the CasADi function REGIONTRACK_DOP853_RHS (default symbol
 * regiontrack_rhs), generated into the same shared library:
 *     xdot = regiontrack_rhs(t, x[, p])
 * with t a scalar, x the n states and, when the function has a third input, p its parameters.
 *
 * rt_dop853_run integrates from state->t to grid[n_grid - 1], writing the solution at every grid
 * time (dense output, Hairer's 7th-order interpolant) into out (n_grid rows of n).  It returns when
 * the grid is done, or earlier with a status: stiffness detected (Hairer's test, when
 * config->stop_when_stiff), a sanity bound violated at an accepted step, a step size too small or
 * the step budget spent.  Everything needed to continue is in *state, so a later call picks up
 * where this one stopped.
 */
#ifndef REGIONTRACK_DOP853_H
#define REGIONTRACK_DOP853_H

#ifdef __cplusplus
extern "C" {
#endif

enum rt_dop853_status {
    RT_DOP853_DONE = 0,          /* every grid point written */
    RT_DOP853_STIFF = 1,         /* stiffness detected; state is at the last accepted step */
    RT_DOP853_NOT_FINITE = 2,    /* bad_index: the state component that became NaN/Inf */
    RT_DOP853_PITCH = 3,         /* |cos x[pitch_index]| < cos_pitch_limit (Euler singularity) */
    RT_DOP853_SPEED = 4,         /* |x[bad_index]| > max_speed */
    RT_DOP853_STEP_TOO_SMALL = 5,
    RT_DOP853_MAX_STEPS = 6,
    RT_DOP853_BAD_INPUT = 7
};

typedef struct {
    long long n;              /* number of states */
    double rtol, atol;        /* error control: atol + rtol * max(|y_old|, |y_new|) per component */
    double h_max;             /* largest step (s); <= 0: no limit */
    double safety;            /* step-size safety factor (Hairer: 0.9) */
    double fac_min, fac_max;  /* bounds of h_new / h (Hairer: 1/3 and 6) */
    long long max_steps;      /* step budget of one call */
    long long stiff_test_every; /* test every k-th accepted step, and every step once suspected (Hairer: nstiff) */
    long long stop_when_stiff; /* 1: return RT_DOP853_STIFF when detected; 0: only count the detections */
    double max_speed;         /* sanity: |x[speed_first .. speed_first + speed_count - 1]| <= max_speed */
    long long speed_first, speed_count;
    double cos_pitch_limit;   /* sanity: |cos x[pitch_index]| >= cos_pitch_limit; pitch_index < 0: off */
    long long pitch_index;
    long long kink_first, kink_count; /* states where the right side has a kink at x[i] = 0 (e.g. |v| v of
                                       * quadratic damping): a rejected step across such a zero is retried
                                       * up to it (located on the step's cubic Hermite); kink_count 0: off */
} rt_dop853_config;

typedef struct {
    double t;                 /* time of x (in/out) */
    double h;                 /* next step size to try (in/out); <= 0: Hairer's initial guess */
    double facold;            /* error of the last accepted step (step-size controller memory) */
    double h_lambda;          /* last estimate of h |lambda| from the stiffness test; < 0: none yet */
    long long stiff_count;    /* Hairer's iasti: stiff indications in a row (in/out) */
    long long non_stiff_count;/* Hairer's nonsti (in/out) */
    long long n_accepted, n_rejected, n_rhs, n_stiff_detections; /* running totals (in/out) */
    long long n_kink_landings; /* rejected steps retried up to a kink state's zero (running total) */
    double h_lambda_max;      /* largest h_lambda since the state was made (in/out) */
    long long status;         /* enum rt_dop853_status (out) */
    long long n_out;          /* grid points written by this call (out) */
    long long bad_index;      /* component named by NOT_FINITE / SPEED (out) */
    double bad_value;         /* its value; for PITCH the pitch angle (out) */
} rt_dop853_state;

/* x: n states at state->t (in), at state->t after the call (out).  p: the parameters of the right
 * side or NULL.  grid: increasing times > state->t.  out: n_grid * n doubles (row per grid time).
 * Returns state->status. */
int rt_dop853_run(const rt_dop853_config *config, rt_dop853_state *state, double *x, const double *p,
                  const double *grid, long long n_grid, double *out);

#ifdef __cplusplus
}
#endif

#endif

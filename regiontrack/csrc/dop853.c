/* regiontrack: Dormand-Prince 8(5,3) with Hairer's error estimate, dense output and stiffness test.
 *
 * Follows E. Hairer's DOP853 (Hairer, Norsett & Wanner, Solving Ordinary Differential Equations I,
 * 2nd ed., Springer 1993, sections II.4-II.6 and II.10 "dense output"; stiffness detection IV.2):
 *   - 12 stages, 8th-order solution, error = h * err5^2 / sqrt(n (err5^2 + 0.01 err3^2)) with the
 *     5th- and 3rd-order estimators (Hairer's "stretched" error, robust for large steps);
 *   - step control h_new = h / clamp(err^(1/8) / safety, 1/fac_max, 1/fac_min), no step growth right
 *     after a rejection;
 *   - stiffness: h |lambda| ~ h ||f(y_new) - f(y_stage12)|| / ||y_new - y_stage12|| (both at t + h);
 *     above 6.1 (the edge of DOP853's stability region) 15 times with fewer than 6 non-stiff
 *     steps in between means "stiff";
 *   - dense output: 3 extra stages per step that contains a grid time, 7th-order interpolant;
 *   - kinks: where the right side has a kink at x[i] = 0 (|v| v of quadratic damping and |v| in the
 *     regressor: the derivative of f jumps when a velocity changes sign), a step across that zero has
 *     an error ~ h^2, not h^9, so the order-8 controller shrinks it 3..8 times before one passes, and
 *     the steps that pass with the kink inside carry an error the embedded estimate underrates.  A
 *     rejected step in which such a state changes sign is instead retried up to just short of the
 *     zero (the root of the step's cubic Hermite through x, y_new and their slopes, less a margin;
 *     again from the retry if it still crosses), then one short step by the slope onto the zero, so
 *     the kink falls on a step end.  Steps so shortened skip the stiffness test.
 * The right-hand side is the CasADi-generated function named by REGIONTRACK_DOP853_RHS.
 */
#include "dop853.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dop853_tableau.h"

#ifndef REGIONTRACK_DOP853_RHS
#define REGIONTRACK_DOP853_RHS regiontrack_rhs
#endif
#define RT_CAT_(a, b) a##b
#define RT_CAT(a, b) RT_CAT_(a, b)
#define RHS REGIONTRACK_DOP853_RHS
#define RHS_WORK RT_CAT(REGIONTRACK_DOP853_RHS, _work)
#define RHS_N_IN RT_CAT(REGIONTRACK_DOP853_RHS, _n_in)

typedef long long int rt_int;   /* casadi_int of the generated code */
int RHS(const double **arg, double **res, rt_int *iw, double *w, int mem);
int RHS_WORK(rt_int *sz_arg, rt_int *sz_res, rt_int *sz_iw, rt_int *sz_w);
rt_int RHS_N_IN(void);

#define HAIRER_STIFF_H_LAMBDA 6.1
#define HAIRER_STIFF_IN_A_ROW 15
#define HAIRER_NON_STIFF_RESET 6
#define UROUND 2.220446049250313e-16
/* a kink closer than this fraction of the step to its start is the zero the last step ended on */
#define KINK_MIN_FRACTION 1e-4
/* kink landing only while the step is limited by accuracy: h |lambda| of the last stiffness test below
 * this (half of 6.1); at the stability limit a rejected step is the step's fault, not the kink's
 * (h_lambda < 0: no test yet since the start: no landing either) */
#define KINK_MAX_H_LAMBDA 3.0
/* the approach ends this fraction of its step short of the estimated zero, so it does not cross */
#define KINK_MARGIN 1e-4
/* approaches that still cross are retried from the crossing trial's root at most this often */
#define KINK_MAX_TRIES 4
/* the step onto the zero is taken if the slope puts it within this fraction of the step before */
#define KINK_SNAP_MAX 0.1

typedef struct {
    const double **arg;
    double **res;
    rt_int *iw;
    double *w;
    const double *p;          /* NULL: zeros (CasADi's convention for a missing input) */
    int with_p;
    long long *n_rhs;
} rhs_call;

static int eval(rhs_call *f, double t, const double *x, double *xdot) {
    f->arg[0] = &t;
    f->arg[1] = x;
    if (f->with_p) f->arg[2] = f->p;
    f->res[0] = xdot;
    ++*f->n_rhs;
    return RHS(f->arg, f->res, f->iw, f->w, 0);
}

static double max_d(double a, double b) { return a > b ? a : b; }
static double min_d(double a, double b) { return a < b ? a : b; }

/* Hairer's initial step guess (subroutine HINIT of dop853.f, order 8). */
static double initial_step(const rt_dop853_config *c, rhs_call *f, double t, const double *x, const double *f0,
                           double *y1, double *f1, double h_max) {
    long long n = c->n;
    double dnf = 0, dny = 0;
    for (long long i = 0; i < n; ++i) {
        double sk = c->atol + c->rtol * fabs(x[i]);
        dnf += (f0[i] / sk) * (f0[i] / sk);
        dny += (x[i] / sk) * (x[i] / sk);
    }
    double h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : sqrt(dny / dnf) * 0.01;
    h = min_d(h, h_max);
    for (long long i = 0; i < n; ++i) y1[i] = x[i] + h * f0[i];
    eval(f, t + h, y1, f1);
    double der2 = 0;
    for (long long i = 0; i < n; ++i) {
        double sk = c->atol + c->rtol * fabs(x[i]);
        double d = (f1[i] - f0[i]) / sk;
        der2 += d * d;
    }
    der2 = sqrt(der2) / h;
    double der12 = max_d(fabs(der2), sqrt(dnf));
    double h1 = der12 <= 1e-15 ? max_d(1e-6, fabs(h) * 1e-3) : pow(0.01 / der12, 1.0 / 8.0);
    h = min_d(min_d(100 * fabs(h), h1), h_max);
    return isfinite(h) && h > 0 ? h : 1e-6;
}

/* The zero in (0, 1) of the cubic Hermite through (0, p0, slope m0) and (1, p1, slope m1), p0 p1 < 0. */
static double hermite_root(double p0, double p1, double m0, double m1) {
    double lo = 0.0, hi = 1.0;
    for (int it = 0; it < 60 && hi - lo > 1e-15; ++it) {
        double sm = 0.5 * (lo + hi), s2 = sm * sm, s3 = s2 * sm;
        double v = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + sm) * m0 + (3 * s2 - 2 * s3) * p1 + (s3 - s2) * m1;
        if ((v < 0) == (p0 < 0)) lo = sm; else hi = sm;
    }
    return 0.5 * (lo + hi);
}

/* The earliest zero of a kink state inside a trial step from x (slope f0) to y1 (slope f1, both at
 * t + h) as a fraction of h in (KINK_MIN_FRACTION, 1), its state in *which; 0 if none changes sign. */
static double kink_fraction(const rt_dop853_config *c, const double *x, const double *y1, const double *f0,
                            const double *f1, double h, long long *which) {
    double first = 1.0;
    long long begin = c->kink_first < 0 ? 0 : c->kink_first;
    for (long long i = begin; i < c->kink_first + c->kink_count && i < c->n; ++i) {
        if (!(x[i] * y1[i] < 0)) continue;
        double root = hermite_root(x[i], y1[i], h * f0[i], h * f1[i]);
        if (root > KINK_MIN_FRACTION && root < first) {
            first = root;
            *which = i;
        }
    }
    return first < 1.0 ? first : 0.0;
}

/* Sanity checks of an accepted state; returns a status (RT_DOP853_DONE if fine). */
static int check_state(const rt_dop853_config *c, rt_dop853_state *s, const double *y) {
    for (long long i = 0; i < c->n; ++i) {
        if (!isfinite(y[i])) {
            s->bad_index = i;
            s->bad_value = y[i];
            return RT_DOP853_NOT_FINITE;
        }
    }
    if (c->pitch_index >= 0 && c->pitch_index < c->n && fabs(cos(y[c->pitch_index])) < c->cos_pitch_limit) {
        s->bad_index = c->pitch_index;
        s->bad_value = y[c->pitch_index];
        return RT_DOP853_PITCH;
    }
    for (long long i = c->speed_first < 0 ? 0 : c->speed_first; i < c->speed_first + c->speed_count && i < c->n; ++i) {
        if (fabs(y[i]) > c->max_speed) {
            s->bad_index = i;
            s->bad_value = y[i];
            return RT_DOP853_SPEED;
        }
    }
    return RT_DOP853_DONE;
}

int rt_dop853_run(const rt_dop853_config *c, rt_dop853_state *s, double *x, const double *p,
                  const double *grid, long long n_grid, double *out) {
    const long long n = c->n;
    s->n_out = 0;
    s->bad_index = -1;
    s->bad_value = 0;
    if (n <= 0 || n_grid <= 0 || !(grid[0] > s->t) || !(c->rtol > 0) || !(c->atol > 0)) {
        return (int)(s->status = RT_DOP853_BAD_INPUT);
    }
    rt_int sz_arg, sz_res, sz_iw, sz_w;
    RHS_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w);
    /* K: 16 stage derivatives; y_new, y_stage (stage state), scratch; dense-output coefficients */
    size_t doubles = (size_t)(DOP853_STAGES_EXTENDED + 3 + 7) * (size_t)n + (size_t)sz_w;
    double *mem = malloc(doubles * sizeof(double));
    const double **arg = malloc((size_t)(sz_arg > 3 ? sz_arg : 3) * sizeof(double *));
    double **res = malloc((size_t)(sz_res > 1 ? sz_res : 1) * sizeof(double *));
    rt_int *iw = malloc((size_t)(sz_iw > 1 ? sz_iw : 1) * sizeof(rt_int));
    if (!mem || !arg || !res || !iw) {
        free(mem); free(arg); free(res); free(iw);
        return (int)(s->status = RT_DOP853_BAD_INPUT);
    }
    double *K[DOP853_STAGES_EXTENDED];
    for (int j = 0; j < DOP853_STAGES_EXTENDED; ++j) K[j] = mem + (size_t)j * n;
    double *y_new = mem + (size_t)DOP853_STAGES_EXTENDED * n;
    double *y_stage = y_new + n;
    double *scratch = y_stage + n;
    double *F = scratch + n;                  /* 7 dense-output vectors */
    rhs_call f = {arg, res, iw, mem + (size_t)(DOP853_STAGES_EXTENDED + 3 + 7) * n, p,
                  RHS_N_IN() > 2, &s->n_rhs};

    const double t_end = grid[n_grid - 1];
    const double h_max = c->h_max > 0 ? c->h_max : fabs(t_end - s->t);
    double t = s->t, h = s->h;
    double facold = s->facold > 0 ? s->facold : 1e-4;
    int reject = 0, status = RT_DOP853_DONE;
    /* kink landing: 0 none, 1 approaching the zero of state kink, 2 the step onto it */
    int landing = 0, tries = 0;
    long long kink = -1;
    double h_unlanded = 0;                    /* the step the kink interrupted */
    long long next_grid = 0, steps = 0;

    eval(&f, t, x, K[0]);
    if (!(h > 0)) h = initial_step(c, &f, t, x, K[0], y_new, K[1], h_max);
    h = min_d(h, h_max);

    while (next_grid < n_grid) {
        if (steps >= c->max_steps) { status = RT_DOP853_MAX_STEPS; break; }
        if (0.1 * fabs(h) <= fabs(t) * UROUND || !(h > 0)) { status = RT_DOP853_STEP_TOO_SMALL; break; }
        int last = 0;
        if ((t + 1.01 * h - t_end) > 0) { h = t_end - t; last = 1; }
        ++steps;
        /* stages 1..11 (0 is f(t, x), kept from the previous step: first same as last) */
        for (int j = 1; j < DOP853_STAGES; ++j) {
            for (long long i = 0; i < n; ++i) {
                double acc = 0;
                for (int l = 0; l < j; ++l) acc += dop853_a[j][l] * K[l][i];
                y_stage[i] = x[i] + h * acc;
            }
            eval(&f, t + dop853_c[j] * h, y_stage, K[j]);
        }
        /* y_stage now holds stage 12's state (c = 1); the 8th-order solution and both estimators */
        double err5 = 0, err3 = 0;
        for (long long i = 0; i < n; ++i) {
            double acc = 0, e5 = 0, e3 = 0;
            for (int l = 0; l < DOP853_STAGES; ++l) {
                acc += dop853_a[DOP853_STAGES][l] * K[l][i];
                e5 += dop853_e5[l] * K[l][i];
                e3 += dop853_e3[l] * K[l][i];
            }
            y_new[i] = x[i] + h * acc;
            double sk = c->atol + c->rtol * max_d(fabs(x[i]), fabs(y_new[i]));
            err5 += (e5 / sk) * (e5 / sk);
            err3 += (e3 / sk) * (e3 / sk);
        }
        double deno = err5 + 0.01 * err3;
        if (deno <= 0) deno = 1;
        double err = fabs(h) * err5 / sqrt(deno * (double)n);
        if (!isfinite(err)) {                 /* overflow in a trial stage: shrink hard and retry */
            ++s->n_rejected;
            h *= c->fac_min;
            reject = 1;
            last = 0;
            continue;
        }
        double fac11 = pow(err, 1.0 / 8.0);
        double fac = max_d(1.0 / c->fac_max, min_d(1.0 / c->fac_min, fac11 / c->safety));
        double h_new = h / fac;
        const double *f_end = K[DOP853_STAGES - 1];   /* slope at t + h (stage 12) */
        if (landing == 1 && x[kink] * y_new[kink] < 0 && tries < KINK_MAX_TRIES) {
            double root = hermite_root(x[kink], y_new[kink], h * K[0][kink], h * f_end[kink]);
            if (root > KINK_MIN_FRACTION) {   /* the approach crossed: again from its (better) root */
                ++s->n_rejected;
                ++tries;
                h *= root * (1 - KINK_MARGIN);
                reject = 1;
                continue;
            }
        }
        if (err > 1.0) {                      /* rejected */
            ++s->n_rejected;
            double root = 0;
            if (landing == 0 && s->h_lambda >= 0 && s->h_lambda <= KINK_MAX_H_LAMBDA)
                root = kink_fraction(c, x, y_new, K[0], f_end, h, &kink);
            if (root > 0) {                   /* approach the kink */
                ++s->n_kink_landings;
                h_unlanded = h;
                h *= root * (1 - KINK_MARGIN);
                landing = 1;
                tries = 1;
            } else {
                h /= min_d(1.0 / c->fac_min, fac11 / c->safety);
                landing = 0;
            }
            reject = 1;
            continue;
        }
        /* accepted */
        facold = max_d(err, 1e-4);
        ++s->n_accepted;
        double *f_new = K[DOP853_STAGES];
        eval(&f, t + h, y_new, f_new);
        /* Hairer's stiffness test: y_stage and y_new both approximate y(t + h); not on a step shortened
         * to a kink (its h |lambda| would say "not stiff" about a step the controller did not choose) */
        if (c->stiff_test_every > 0 && landing == 0
            && (s->n_accepted % c->stiff_test_every == 0 || s->stiff_count > 0)) {
            double num = 0, den = 0;
            for (long long i = 0; i < n; ++i) {
                double df = f_new[i] - K[DOP853_STAGES - 1][i], dy = y_new[i] - y_stage[i];
                num += df * df;
                den += dy * dy;
            }
            if (den > 0) s->h_lambda = fabs(h) * sqrt(num / den);
            if (den > 0 && s->h_lambda > s->h_lambda_max) s->h_lambda_max = s->h_lambda;
            if (den > 0 && s->h_lambda > HAIRER_STIFF_H_LAMBDA) {
                s->non_stiff_count = 0;
                if (++s->stiff_count == HAIRER_STIFF_IN_A_ROW) {
                    ++s->n_stiff_detections;
                    if (c->stop_when_stiff) status = RT_DOP853_STIFF;
                    s->stiff_count = 0;
                }
            } else if (++s->non_stiff_count == HAIRER_NON_STIFF_RESET) {
                s->stiff_count = 0;
            }
        }
        double t_new = last ? t_end : t + h;
        int bad = check_state(c, s, y_new);
        if (bad != RT_DOP853_DONE) {
            t = t_new;
            memcpy(x, y_new, (size_t)n * sizeof(double));
            status = bad;
            break;
        }
        /* dense output onto the grid times in (t, t_new] */
        if (next_grid < n_grid && grid[next_grid] <= t_new) {
            int prepared = 0;
            while (next_grid < n_grid && grid[next_grid] <= t_new) {
                double *row = out + (size_t)next_grid * n;
                if (grid[next_grid] == t_new) {
                    memcpy(row, y_new, (size_t)n * sizeof(double));
                } else {
                    if (!prepared) {
                        for (int j = DOP853_STAGES + 1; j < DOP853_STAGES_EXTENDED; ++j) {
                            for (long long i = 0; i < n; ++i) {
                                double acc = 0;
                                for (int l = 0; l < j; ++l) acc += dop853_a[j][l] * K[l][i];
                                scratch[i] = x[i] + h * acc;
                            }
                            eval(&f, t + dop853_c[j] * h, scratch, K[j]);
                        }
                        for (long long i = 0; i < n; ++i) {
                            double dy = y_new[i] - x[i], bspl = h * K[0][i] - dy;
                            F[0 * n + i] = dy;
                            F[1 * n + i] = bspl;
                            F[2 * n + i] = dy - h * f_new[i] - bspl;
                            for (int d = 0; d < 4; ++d) {
                                double acc = 0;
                                for (int l = 0; l < DOP853_STAGES_EXTENDED; ++l) acc += dop853_d[d][l] * K[l][i];
                                F[(3 + d) * n + i] = h * acc;
                            }
                        }
                        prepared = 1;
                    }
                    /* Hairer's CONTD8: y_old + s (F0 + (1-s) (F1 + s (F2 + (1-s) (F3 + s (F4 + (1-s) (F5 + s F6)))))) */
                    double sg = (grid[next_grid] - t) / h, s1 = 1.0 - sg;
                    for (long long i = 0; i < n; ++i) {
                        double v = F[6 * n + i];
                        v = F[5 * n + i] + sg * v;
                        v = F[4 * n + i] + s1 * v;
                        v = F[3 * n + i] + sg * v;
                        v = F[2 * n + i] + s1 * v;
                        v = F[1 * n + i] + sg * v;
                        v = F[0 * n + i] + s1 * v;
                        row[i] = x[i] + sg * v;
                    }
                }
                ++next_grid;
            }
        }
        memcpy(x, y_new, (size_t)n * sizeof(double));
        memcpy(K[0], f_new, (size_t)n * sizeof(double));
        t = t_new;
        if (landing == 1) {                   /* short of the zero: onto it by the slope, then on */
            double gap = -x[kink] / K[0][kink];
            if (gap > 1e3 * fabs(t) * UROUND && gap < KINK_SNAP_MAX * h_unlanded) {
                h_new = gap;
                landing = 2;
            } else {
                h_new = h_unlanded;
                landing = 0;
            }
        } else if (landing == 2) {            /* on the kink: the step the smooth solution allowed */
            h_new = h_unlanded;
            landing = 0;
        } else if (reject) {
            h_new = min_d(h_new, h);          /* no growth right after a rejection */
        }
        reject = 0;
        h = min_d(fabs(h_new), h_max);
        if (status != RT_DOP853_DONE) break;
    }
    s->t = t;
    s->h = h;
    s->facold = facold;
    s->n_out = next_grid;
    s->status = status;
    free(mem); free(arg); free(res); free(iw);
    return status;
}

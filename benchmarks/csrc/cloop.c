/* Pure C loop over a generated CasADi function (rk4_step, or rollout_chunk): no Python.
 *
 * Built by benchmarks/_speed/cloop.py together with the generated C of ENTRY, with
 *   -DENTRY=<function>        the generated function to call (rk4_step or rollout_chunk)
 *   -DNXT=<n>                 length of [x; t]
 *   -DSTEPS_PER_CALL=<k>      RK4 steps per call of ENTRY
 *   -DOUT_COLS=<c>            columns of its output; the last one is the next [x; t]
 *
 * Usage: cloop h steps repeats < xt0
 * Reads [x; t] from stdin, prints "ns_per_step <ns>" for each repeat (after one untimed warm-up
 * pass) and "x <final [x; t]>".  Timed with clock_gettime(CLOCK_MONOTONIC).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#if !defined(ENTRY) || !defined(NXT) || !defined(STEPS_PER_CALL) || !defined(OUT_COLS)
#error "define ENTRY, NXT, STEPS_PER_CALL and OUT_COLS (-D...)"
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define STR_(a) #a
#define STR(a) STR_(a)

typedef double casadi_real;
typedef long long int casadi_int;
int ENTRY(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int CAT(ENTRY, _work)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char** argv) {
  if (argc < 4) { fprintf(stderr, "usage: %s h steps repeats < xt0\n", argv[0]); return 2; }
  double h = atof(argv[1]);
  long n = atol(argv[2]) / STEPS_PER_CALL;
  int reps = atoi(argv[3]);
  double x0[NXT];
  for (int i = 0; i < NXT; i++)
    if (scanf("%lf", &x0[i]) != 1) { fprintf(stderr, "need %d numbers on stdin\n", NXT); return 2; }
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  CAT(ENTRY, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg + 2));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res + 1));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w + 1));
  static double a[NXT * OUT_COLS], b[NXT * OUT_COLS];
  double *cur = a, *next = b;
  for (int r = 0; r <= reps; r++) {
    memcpy(a, x0, sizeof x0);
    cur = a; next = b;
    double t0 = now_ns();
    for (long k = 0; k < n; k++) {
      arg[0] = cur; arg[1] = &h; res[0] = next;
      if (ENTRY(arg, res, iw, w, 0)) { fprintf(stderr, STR(ENTRY) " failed\n"); return 1; }
#if OUT_COLS == 1
      double* tmp = cur; cur = next; next = tmp;   /* the output is the next state */
#else
      memcpy(cur, next + NXT * (OUT_COLS - 1), NXT * sizeof(double));
#endif
    }
    double t1 = now_ns();
    if (r > 0) printf("ns_per_step %.6f\n", (t1 - t0) / (double)(n * STEPS_PER_CALL));
  }
  printf("x");
  for (int i = 0; i < NXT; i++) printf(" %.17g", cur[i]);
  printf("\n");
  return 0;
}

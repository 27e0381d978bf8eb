/* dcl_integrate.h -- what the stepping loops (dcl_integrate.c, dcl_expint.c), the
 * sampled loop (dcl_sampled.c) and the metrics (dcl_metrics.c) of dcl_sym's compiled
 * simulation share: the calling convention of the generated functions, the status codes,
 * the stepping loop itself, the error norm and the bound on a state, and NumPy's
 * pairwise sum. */
#ifndef DCL_INTEGRATE_H
#define DCL_INTEGRATE_H

#include <math.h>

typedef long long dcl_int; /* casadi_int of the generated code */
typedef int (*dcl_fn)(const double** arg, double** res, dcl_int* iw, double* w, int mem);

/* A generated function and its CasADi work arrays. */
typedef struct {
  dcl_fn f;
  const double** arg;
  double** res;
  dcl_int* iw;
  double* w;
} dcl_function;

#define DCL_DOPRI5 0
#define DCL_RK4 1

#define DCL_OK 0
#define DCL_FULL 1           /* the solution buffer is full */
#define DCL_DIVERGED 2       /* a state is not finite or beyond x_limit */
#define DCL_STEP_UNDERFLOW 3 /* the step size fell below its floor */
#define DCL_FN_FAILED 4      /* the system function returned non-zero */
#define DCL_FIRMWARE 5       /* the firmware step returned a status other than OK */
#define DCL_STATE_DIVERGED 6 /* the sampled controller's state is not finite or too large */
#define DCL_OUT_OF_BOUNDS 7  /* speed, turn rate, heading error or torque out of bounds */

/* Doubles of work needed for nx states and ny outputs. */
#define DCL_WORK(nx, ny) (16 * (nx) + (ny))

int dcl_integrate(dcl_fn f, const double** arg, double** res, dcl_int* iw, double* w,
                  int nx, int ny, int seg_arg, int nu,
                  int method, double rtol, double atol, double h_max, double h,
                  double* h_next, int n_sub, double x_limit,
                  const double* x0, int n_seg, const double* breaks, const double* seg_u,
                  long n_rec, const double* t_rec, double* x_rec, double* y_rec,
                  long cap, double* t_sol, double* x_sol, double* y_sol,
                  long* counts, double* t_reached, double* x_end, double* work);

/* fmax and fmin exactly as the C library's (a NaN loses; of equal values the second),
 * inlined: the library's are calls, which the error norm makes ten times a step. */
static inline double dcl_fmax(double a, double b) { return (a > b || b != b) ? a : b; }
static inline double dcl_fmin(double a, double b) { return (a < b || b != b) ? a : b; }

/* 1 when every |x_i| <= limit (i < n), else 0: a NaN fails it too. */
static inline int dcl_within(int n, const double* x, double limit) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(fabs(x[i]) <= limit)) return 0;
  return 1;
}

/* The error norm of a step from a to b with error estimate e: the RMS of
 * e_i / (atol + rtol max(|a_i|, |b_i|)) over i < n. */
static inline double dcl_rms_scaled(int n, const double* e, const double* a, const double* b,
                                    double rtol, double atol) {
  double sum = 0.0;
  int i;
  for (i = 0; i < n; ++i) {
    double r = e[i] / (atol + rtol * dcl_fmax(fabs(a[i]), fabs(b[i])));
    sum += r * r;
  }
  return sqrt(sum / n);
}

/* The i-th term of a sum. */
typedef double (*dcl_term)(const void* ctx, long i);

/* The sum of term(ctx, lo + i) over i < n in NumPy's pairwise order (np.sum). */
double dcl_pairwise(dcl_term term, const void* ctx, long lo, long n);

#endif

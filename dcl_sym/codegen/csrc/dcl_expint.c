/* dcl_expint.c -- an exponential (Lawson) Dormand-Prince 5(4) stepping loop.
 *
 * Hand-written (not generated), compiled with the generated C and dcl_integrate.c, whose
 * header (dcl_integrate.h) it shares: the function handle, the statuses.
 * For a system x_dot = f(t, x) whose block x[off .. off + m) has a constant linear part
 * A (m x m), it integrates
 *
 *     x_dot = A x + N(t, x),   N = f - A x   (A acting on the block alone),
 *
 * taking the linear flow exp(tA) exactly: the generalized integrating-factor method
 * (Lawson 1967; Krogstad, J. Comput. Phys. 203, 2005; Hochbruck & Ostermann, Acta
 * Numerica 2010, sec. 2.7) on DOPRI5's tableau.  With N_1 = N(t_n, x_n) held, the
 * linear flow under that constant input is exact, g(s) = (exp(sA) - I) A^-1 N_1, and
 * Lawson's method takes the rest, N - N_1:
 *
 *     X_i     = E(c_i) x_n + g(c_i h) + h sum_j a_ij E(c_i - c_j) (N_j - N_1),
 *     x_{n+1} = X_7 (FSAL),  error  h sum_j e_j E(1 - c_j) (N_j - N_1),
 *
 * E(s) = exp(s h A): a constant input through A's fast modes (a disturbance step) costs
 * nothing, and the step is bounded by how N varies.  Outside the block (A = 0 there)
 * this is DOPRI5 itself.  A = V diag(lambda) W
 * (W = V^-1) is given by its eigendecomposition; inside a step the block is carried in
 * modal coordinates, where E(s) is the diagonal exp(s h lambda): DOPRI5's nodes are
 * multiples of h/90, so every factor is a power of exp(h lambda / 90).  A is real, so
 * its complex modes come in conjugate pairs whose coordinates are conjugate: one mode of
 * each pair is carried (the real modes in real coordinates), and the block is mapped to
 * them and back by real matrices, v = T y, y = Ti v, where y lists the real modes'
 * coordinates and the real and imaginary parts of each pair's.  Dense output:
 * DOPRI5's interpolant of v(t) = exp(-(t - t_n) A) (x(t) - g(t - t_n)), mapped back.
 * The step is capped so that |Re lambda| h <= 50 (the factors exp(-c h lambda) of the
 * dense output stay finite).  Step-size control, landing on the segment boundaries,
 * records, solution samples and statuses are those of dcl_integrate (same calling
 * convention, method DCL_LAWSON5), except that the dense samples inside a step get their
 * outputs y too (a call of the outputs function each, without the rate), or y's leading
 * entries alone where g_dense is given; y is evaluated at the accepted steps alone, not
 * at rejected attempts.  The modal form travels in the head of the work array (layout
 * below, size dcl_expint_work).
 */
#include <complex.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "dcl_integrate.h"

#define DCL_LAWSON5 2
#define DCL_BAD_METHOD 8 /* called for another method than DCL_LAWSON5 */

#define N90 90 /* the nodes of DOPRI5 in units of h / 90 */

/* The function of the outputs y, when they are not f's second output: g(t, x, a_2, ...)
 * -> (y), called with f's arguments a_2, ... only where y is recorded, so that the
 * stages evaluate the rate alone; and optionally g_dense(t, x, a_2, ...) -> (the
 * leading entries of y), which the dense samples inside a step get instead (the rest
 * of their y is not written, as in dcl_integrate). */
typedef struct {
  dcl_function g, g_dense;
  int n_arg;
} lw_outputs;

#define LW_OUTPUTS 16 /* doubles of the work array's head that hold an lw_outputs */
typedef char lw_outputs_fit[sizeof(lw_outputs) <= LW_OUTPUTS * sizeof(double) ? 1 : -1];

/* Work layout (doubles): an lw_outputs (LW_OUTPUTS doubles, set by dcl_expint_outputs;
 * zero: y is f's second output), [off, m, nm, nr], lambda (m complex: the nm modes
 * carried, the nr real ones first, then one of each conjugate pair), T and Ti (m x m
 * each, row-major; y's order: the real modes, then (Re, Im) of each pair), then the
 * scratch below (sized for nm = m). */
long dcl_expint_work(int nx, int ny, int m) {
  long head = LW_OUTPUTS + 4 + 2L * m + 2L * m * m;
  long real_part = 7L * nx + 5L * nx + 5L * nx + ny;
  long complex_part = 7L * m + 2L * m + 5L * m + (N90 + 1L) * m + 5L * m + m + 8L * m + 2L * m;
  return head + real_part + 2 * complex_part;
}

typedef struct {
  dcl_function fn;
  int nx, ny, off, m, nm, nr;
  double* y;
  long evals;
  const double complex* lam; /* nm */
  const double *T, *Ti;      /* m x m, row-major */
  double complex* inv;       /* nm: 1 / lambda (0 for lambda = 0) */
  lw_outputs out;
} lw_sys;

/* Store g (dense = 0) or g_dense (dense = 1) and its CasADi work arrays in the head of
 * work (see lw_outputs). */
void dcl_expint_outputs(double* work, int dense, dcl_fn g, const double** arg,
                        double** res, dcl_int* iw, double* w, int n_arg) {
  lw_outputs out;
  dcl_function* fn = dense ? &out.g_dense : &out.g;
  memcpy(&out, work, sizeof out);
  fn->f = g; fn->arg = arg; fn->res = res; fn->iw = iw; fn->w = w;
  out.n_arg = n_arg;
  memcpy(work, &out, sizeof out);
}

/* a b without C99's checks for infinities (a library call per product otherwise) */
static double complex cmul(double complex a, double complex b) {
  double ar = creal(a), ai = cimag(a), br = creal(b), bi = cimag(b);
  return (ar * br - ai * bi) + I * (ar * bi + ai * br);
}

/* The rate x_dot at (t, x); y too where it is f's second output and want_y is set. */
static int lw_call(lw_sys* s, double t, const double* x, double* x_dot, int want_y) {
  dcl_function* f = &s->fn;
  f->arg[0] = &t;
  f->arg[1] = x;
  f->res[0] = x_dot;
  if (s->ny > 0) f->res[1] = want_y && s->out.g.f == NULL ? s->y : NULL;
  s->evals++;
  return f->f(f->arg, f->res, f->iw, f->w, 0);
}

/* The outputs y at (t, x) by g (s->out.g or g_dense) alone where it is given (no
 * rate), else by f (its rate into the scratch x_dot). */
static int lw_output(lw_sys* s, dcl_function* g, double t, const double* x, double* y,
                     double* x_dot) {
  int k;
  dcl_function* f = &s->fn;
  if (g->f == NULL) {
    double* saved = s->y;
    int rc;
    s->y = y;
    rc = lw_call(s, t, x, x_dot, 1);
    s->y = saved;
    return rc;
  }
  f->arg[0] = &t;
  f->arg[1] = x;
  for (k = 0; k < s->out.n_arg; ++k) g->arg[k] = f->arg[k];
  g->res[0] = y;
  return g->f(g->arg, g->res, g->iw, g->w, 0);
}

/* z = the modal coordinates of v (the block's m values): y = Ti v */
static void to_modal(const lw_sys* s, const double* v, double complex* z) {
  int j, r, m = s->m;
  const double* row = s->Ti;
  double* pair;
  for (r = 0; r < s->nr; ++r, row += m) {
    double a = 0.0;
    for (j = 0; j < m; ++j) a += row[j] * v[j];
    z[r] = a;
  }
  for (pair = (double*)(z + r); r < s->nm; ++r, row += 2 * m, pair += 2) {
    double re = 0.0, im = 0.0;
    for (j = 0; j < m; ++j) {
      re += row[j] * v[j];
      im += row[m + j] * v[j];
    }
    pair[0] = re; /* C99 6.2.5: a complex is an array of its two parts */
    pair[1] = im;
  }
}

/* v = T y, y from the modal coordinates z */
static void from_modal(const lw_sys* s, const double complex* z, double* v) {
  int i, k, m = s->m, nr = s->nr, n_pair = 2 * (s->nm - nr);
  const double* pair = (const double*)(z + nr); /* (Re, Im) of each pair's mode */
  for (i = 0; i < m; ++i) {
    const double* row = s->T + i * m;
    double acc = 0.0;
    for (k = 0; k < nr; ++k) acc += row[k] * creal(z[k]);
    for (row += nr, k = 0; k < n_pair; k += 2) acc += row[k] * pair[k] + row[k + 1] * pair[k + 1];
    v[i] = acc;
  }
}

/* The block of N = f - A x in modal form, from the rate k and the modal coordinates z
 * of x's block: W k - lambda z. */
static void nonlinear(const lw_sys* s, const double* k, const double complex* z,
                      double complex* nu) {
  int r;
  to_modal(s, k + s->off, nu);
  for (r = 0; r < s->nm; ++r) nu[r] -= cmul(s->lam[r], z[r]);
}

/* The components outside the block, in order: for (j = slow(s, 0); j < n; j = slow(s, j + 1)) */
static int slow(const lw_sys* s, int j) { return j == s->off ? s->off + s->m : j; }

static const double C90[7] = {0, 18, 27, 72, 80, 90, 90};
static const double TABLEAU[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
static const double ERR[7] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920,
                              -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

typedef struct {
  double *N[7], *x, *x_new, *xs, *err, *rc;
  double complex *nu[7], *mu, *zeta, *rcm, *P, *Pinv, *tmp, *G, *nu0, *sub, *pow_sub;
} lw_scratch;

/* (exp(s lambda) - 1) / lambda, from p = exp(s lambda) and inv = 1 / lambda (0 for
 * lambda = 0): s phi_1(s lambda), by its series where the difference would cancel. */
static double complex flow(double s, double complex lambda, double complex inv,
                           double complex p) {
  double complex z = s * lambda;
  if (fabs(creal(z)) + fabs(cimag(z)) < 1e-3)
    return s * (1.0 + cmul(z, 0.5 + cmul(z, 1.0 / 6 + z / 24)));
  return cmul(p - 1.0, inv);
}

/* 1 / p without C99's checks for infinities. */
static double complex cinv(double complex p) {
  double re = creal(p), im = cimag(p), d = re * re + im * im;
  return re / d - I * (im / d);
}

/* One attempt from (t, x) over h, N[0], nu[0] and mu (the modal x_n) known; writes
 * x_new, err, N/nu of the stages (the 7th at x_new, with y if it is f's second output)
 * and zeta (the modal x_new). */
static int lw_attempt(lw_sys* s, lw_scratch* w, double t, const double* x, double h) {
  int i, j, r, n = s->nx, nm = s->nm, rc;
  double complex d1;
  for (r = 0; r < nm; ++r) { /* P[k] = exp(k h lambda / 90) for the k used; G[i] = g(c_i h) */
    double complex* P = w->P + r;
    d1 = cexp(s->lam[r] * (h / N90));
    P[0] = 1.0;
    P[8 * nm] = cmul(cmul(cmul(d1, d1), cmul(d1, d1)), cmul(cmul(d1, d1), cmul(d1, d1)));
    P[9 * nm] = cmul(P[8 * nm], d1);
    P[10 * nm] = cmul(P[9 * nm], d1);
    P[18 * nm] = cmul(P[9 * nm], P[9 * nm]);
    P[27 * nm] = cmul(P[18 * nm], P[9 * nm]);
    P[45 * nm] = cmul(P[27 * nm], P[18 * nm]);
    P[53 * nm] = cmul(P[45 * nm], P[8 * nm]);
    P[54 * nm] = cmul(P[27 * nm], P[27 * nm]);
    P[62 * nm] = cmul(P[54 * nm], P[8 * nm]);
    P[63 * nm] = cmul(P[54 * nm], P[9 * nm]);
    P[72 * nm] = cmul(P[63 * nm], P[9 * nm]);
    P[80 * nm] = cmul(P[72 * nm], P[8 * nm]);
    P[90 * nm] = cmul(P[80 * nm], P[10 * nm]);
    for (i = 1; i < 7; ++i)
      w->G[(i - 1) * nm + r] = cmul(flow(C90[i] / N90 * h, s->lam[r], s->inv[r],
                                        w->P[(int)C90[i] * nm + r]), w->nu[0][r]);
  }
  for (i = 1; i < 7; ++i) {
    double* xi = i == 6 ? w->x_new : w->xs;
    int ci = (int)C90[i];
    for (j = slow(s, 0); j < n; j = slow(s, j + 1)) {
      double acc = 0.0;
      int l;
      for (l = 0; l < i; ++l) acc += TABLEAU[i][l] * w->N[l][j];
      xi[j] = x[j] + h * acc;
    }
    for (r = 0; r < nm; ++r) {
      double complex acc = cmul(w->P[ci * nm + r], w->mu[r]) + w->G[(i - 1) * nm + r];
      int l;
      for (l = 1; l < i; ++l)
        if (TABLEAU[i][l] != 0.0)
          acc += h * TABLEAU[i][l] * cmul(w->P[(ci - (int)C90[l]) * nm + r],
                                          w->nu[l][r] - w->nu[0][r]);
      w->zeta[r] = acc;
    }
    from_modal(s, w->zeta, xi + s->off);
    if ((rc = lw_call(s, t + C90[i] / N90 * h, xi, w->N[i], i == 6))) return rc;
    nonlinear(s, w->N[i], w->zeta, w->nu[i]);
  }
  for (j = slow(s, 0); j < n; j = slow(s, j + 1)) {
    double acc = 0.0;
    for (i = 0; i < 7; ++i) acc += ERR[i] * w->N[i][j];
    w->err[j] = h * acc;
  }
  for (r = 0; r < nm; ++r) {
    double complex acc = 0.0;
    for (i = 1; i < 7; ++i)
      if (ERR[i] != 0.0)
        acc += ERR[i] * cmul(w->P[(N90 - (int)C90[i]) * nm + r], w->nu[i][r] - w->nu[0][r]);
    w->tmp[r] = h * acc;
  }
  from_modal(s, w->tmp, w->err + s->off);
  return 0;
}

/* DOPRI5's dense coefficients of v (slow components real in rc, block modal in rcm:
 * v = exp(-sA) (x - g(s)), its rates exp(-c_j h A) (N_j - N_1)). */
static void lw_dense(const lw_sys* s, lw_scratch* w, double h, const double* x) {
  static const double d[7] = {-12715105075.0 / 11282082432.0, 0,
                              87487479700.0 / 32700410799.0, -10690763975.0 / 1880347072.0,
                              701980252875.0 / 199316789632.0, -1453857185.0 / 822651844.0,
                              69997945.0 / 29380423.0};
  int i, j, r, n = s->nx, nm = s->nm;
  for (r = 0; r < nm; ++r) /* exp(-c h lambda) = 1 / P[c] */
    for (i = 0; i < 5; ++i) w->Pinv[i * nm + r] = cinv(w->P[(int)C90[i + 1] * nm + r]);
  for (j = slow(s, 0); j < n; j = slow(s, j + 1)) {
    double dx, bspl, dense = 0.0;
    dx = w->x_new[j] - x[j];
    bspl = h * w->N[0][j] - dx;
    for (i = 0; i < 7; ++i) dense += d[i] * w->N[i][j];
    w->rc[j] = x[j];
    w->rc[n + j] = dx;
    w->rc[2 * n + j] = bspl;
    w->rc[3 * n + j] = dx - h * w->N[6][j] - bspl;
    w->rc[4 * n + j] = h * dense;
  }
  for (r = 0; r < nm; ++r) {
    double complex K[7], dv, bspl, dense = 0.0;
    w->nu0[r] = w->nu[0][r]; /* N_1 of the step, for the interpolant's g */
    double complex v_new = cmul(w->zeta[r] - w->G[5 * nm + r], w->Pinv[4 * nm + r]);
    K[0] = 0.0;
    for (i = 1; i < 7; ++i)
      K[i] = cmul(w->nu[i][r] - w->nu[0][r], w->Pinv[(i < 6 ? i - 1 : 4) * nm + r]);
    dv = v_new - w->mu[r];
    bspl = h * K[0] - dv;
    for (i = 0; i < 7; ++i) dense += d[i] * K[i];
    w->rcm[r] = w->mu[r];
    w->rcm[nm + r] = dv;
    w->rcm[2 * nm + r] = bspl;
    w->rcm[3 * nm + r] = dv - h * K[6] - bspl;
    w->rcm[4 * nm + r] = h * dense;
  }
}

/* The state at t_n + theta h; p: exp(theta h lambda) of the modes (NULL: computed). */
static void lw_interpolate(const lw_sys* s, lw_scratch* w, double h, double theta,
                           const double complex* p_theta, double* out) {
  int j, r, n = s->nx, nm = s->nm;
  double th1 = 1.0 - theta;
  const double* rc = w->rc;
  const double complex* q = w->rcm;
  for (j = slow(s, 0); j < n; j = slow(s, j + 1))
    out[j] = rc[j] + theta * (rc[n + j] + th1 * (rc[2 * n + j] + theta *
             (rc[3 * n + j] + th1 * rc[4 * n + j])));
  for (r = 0; r < nm; ++r) {
    double complex p = p_theta ? p_theta[r] : cexp(s->lam[r] * (theta * h));
    w->tmp[r] = cmul(p, q[r] + theta * (q[nm + r] + th1 * (q[2 * nm + r] + theta *
                        (q[3 * nm + r] + th1 * q[4 * nm + r])))) +
                cmul(flow(theta * h, s->lam[r], s->inv[r], p), w->nu0[r]);
  }
  from_modal(s, w->tmp, out + s->off);
}

/* Point the scratch into the work array; the step cap from lambda. */
static double lw_setup(lw_sys* s, lw_scratch* w, double* work) {
  int i, r, n = s->nx, m, nm;
  double *p, worst = 0.0;
  double complex* c;
  memcpy(&s->out, work, sizeof s->out);
  work += LW_OUTPUTS;
  s->off = (int)work[0];
  s->m = m = (int)work[1];
  s->nm = nm = (int)work[2];
  s->nr = (int)work[3];
  s->lam = (const double complex*)(work + 4);
  s->T = work + 4 + 2 * m;
  s->Ti = s->T + m * m;
  p = work + 4 + 2 * m + 2 * m * m;
  for (i = 0; i < 7; ++i) w->N[i] = p + i * n;
  p += 7 * n;
  w->x = p; w->x_new = p + n; w->xs = p + 2 * n; w->err = p + 3 * n; w->rc = p + 5 * n;
  p += 10 * n;
  s->y = p;
  p += s->ny;
  c = (double complex*)p;
  for (i = 0; i < 7; ++i) w->nu[i] = c + i * nm;
  c += 7 * nm;
  w->mu = c; w->zeta = c + nm; c += 2 * nm;
  w->rcm = c; c += 5 * nm;
  w->P = c; c += (N90 + 1) * nm;
  w->Pinv = c; c += 5 * nm;
  w->tmp = c; c += nm;
  w->G = c; c += 6 * nm;
  w->nu0 = c; c += nm;
  w->sub = c; w->pow_sub = c + nm; c += 2 * nm;
  s->inv = c;
  for (r = 0; r < nm; ++r) s->inv[r] = s->lam[r] == 0.0 ? 0.0 : cinv(s->lam[r]);
  for (r = 0; r < nm; ++r) worst = dcl_fmax(worst, fabs(creal(s->lam[r])));
  return worst > 0 ? 50.0 / worst : HUGE_VAL;
}

/* The record at the times of (t, t_new] and the solution samples of the accepted step;
 * DCL_FULL, DCL_FN_FAILED or DCL_OK. */
static int lw_emit(lw_sys* s, lw_scratch* w, double t, double h, double t_new, int n_sub,
                   long n_rec, const double* t_rec, long* next_rec, double* x_rec,
                   double* y_rec, long cap, long* n_sol, double* t_sol, double* x_sol,
                   double* y_sol) {
  int i, j, r, n = s->nx, ny = s->ny;
  while (*next_rec < n_rec && t_rec[*next_rec] <= t_new) {
    double* xr = x_rec + *next_rec * n;
    if (t_rec[*next_rec] >= t_new) {
      for (i = 0; i < n; ++i) xr[i] = w->x_new[i];
      if (y_rec) for (i = 0; i < ny; ++i) y_rec[*next_rec * ny + i] = s->y[i];
    } else {
      lw_interpolate(s, w, h, (t_rec[*next_rec] - t) / h, NULL, xr);
      if (y_rec && lw_output(s, &s->out.g, t_rec[*next_rec], xr, y_rec + *next_rec * ny, w->xs))
        return DCL_FN_FAILED;
    }
    ++*next_rec;
  }
  if (*n_sol + n_sub > cap) return DCL_FULL;
  if (n_sub > 1) /* exp(j h lambda / n_sub) of the dense samples: powers of one */
    for (r = 0; r < s->nm; ++r) w->pow_sub[r] = w->sub[r] = cexp(s->lam[r] * (h / n_sub));
  for (j = 1; j < n_sub; ++j) { /* the dense samples, with their outputs */
    t_sol[*n_sol] = t + h * (double)j / n_sub;
    if (j > 1)
      for (r = 0; r < s->nm; ++r) w->pow_sub[r] = cmul(w->pow_sub[r], w->sub[r]);
    lw_interpolate(s, w, h, (double)j / n_sub, w->pow_sub, x_sol + *n_sol * n);
    if (y_sol && lw_output(s, s->out.g_dense.f ? &s->out.g_dense : &s->out.g, t_sol[*n_sol],
                           x_sol + *n_sol * n, y_sol + *n_sol * ny, w->xs))
      return DCL_FN_FAILED;
    ++*n_sol;
  }
  t_sol[*n_sol] = t_new;
  for (i = 0; i < n; ++i) x_sol[*n_sol * n + i] = w->x_new[i];
  if (y_sol) for (i = 0; i < ny; ++i) y_sol[*n_sol * ny + i] = s->y[i];
  ++*n_sol;
  return DCL_OK;
}

/* The step size after an attempt of error e (DOPRI5's PI control); 1 if accepted. */
static int lw_control(double e, double step, double* hh, double* facold, int* last_rejected) {
  const double beta = 0.04, expo1 = 0.2 - 0.04 * 0.75, safe = 0.9;
  const double facc1 = 1.0 / 0.2, facc2 = 1.0 / 10.0;
  double fac11;
  if (!(e == e) || e > 1e300) { *hh = step / facc1; *last_rejected = 1; return 0; }
  fac11 = pow(e, expo1);
  if (e <= 1.0) {
    double fac = dcl_fmax(facc2, dcl_fmin(facc1, fac11 / pow(*facold, beta) / safe));
    *hh = step / fac;
    if (*last_rejected) *hh = dcl_fmin(*hh, step);
    *facold = dcl_fmax(e, 1e-4);
    *last_rejected = 0;
    return 1;
  }
  *hh = step / dcl_fmin(facc1, fac11 / safe);
  *last_rejected = 1;
  return 0;
}

/* Arguments as dcl_integrate's (method must be DCL_LAWSON5; h: the first step, <= 0
 * for 1 ms), work: dcl_expint_work(nx, ny, m) doubles, its head filled by the caller. */
int dcl_integrate_lawson(dcl_fn f, const double** arg, double** res, dcl_int* iw, double* w,
                         int nx, int ny, int seg_arg, int nu,
                         int method, double rtol, double atol, double h_max, double h,
                         double* h_next, int n_sub, double x_limit,
                         const double* x0, int n_seg, const double* breaks,
                         const double* seg_u, long n_rec, const double* t_rec,
                         double* x_rec, double* y_rec, long cap, double* t_sol,
                         double* x_sol, double* y_sol, long* counts, double* t_reached,
                         double* x_end, double* work) {
  lw_sys s;
  lw_scratch sc;
  double t, hh, facold = 1e-4, cap_h, *tmp;
  double complex* tmpc;
  long n_sol = 0, accepted = 0, rejected = 0, next_rec = 0;
  int seg, i, status = DCL_OK, last_rejected = 0;

  if (method != DCL_LAWSON5) return DCL_BAD_METHOD;
  s.fn.f = f; s.fn.arg = arg; s.fn.res = res; s.fn.iw = iw; s.fn.w = w;
  s.nx = nx; s.ny = ny;
  s.evals = 0;
  cap_h = lw_setup(&s, &sc, work);
  hh = h > 0 ? h : 1e-3;
  for (i = 0; i < nx; ++i) sc.x[i] = x0[i];
  t = breaks[0];
  for (seg = 0; seg < n_seg && status == DCL_OK; ++seg) {
    double t_end = breaks[seg + 1];
    int last = 0;
    arg[seg_arg] = seg_u + (size_t)seg * nu;
    if (lw_call(&s, t, sc.x, sc.N[0], seg == 0)) { status = DCL_FN_FAILED; break; }
    if (seg == 0) {
      if (cap < 1) { status = DCL_FULL; break; }
      if (s.out.g.f != NULL && lw_output(&s, &s.out.g, t, sc.x, s.y, sc.xs)) {
        status = DCL_FN_FAILED;
        break;
      }
      t_sol[0] = t;
      for (i = 0; i < nx; ++i) x_sol[i] = sc.x[i];
      if (y_sol) for (i = 0; i < ny; ++i) y_sol[i] = s.y[i];
      n_sol = 1;
      while (next_rec < n_rec && t_rec[next_rec] <= t) {
        for (i = 0; i < nx; ++i) x_rec[next_rec * nx + i] = sc.x[i];
        if (y_rec) for (i = 0; i < ny; ++i) y_rec[next_rec * ny + i] = s.y[i];
        ++next_rec;
      }
    }
    to_modal(&s, sc.x + s.off, sc.mu);
    nonlinear(&s, sc.N[0], sc.mu, sc.nu[0]);
    while (!last) {
      double step, t_new;
      hh = dcl_fmin(dcl_fmin(hh, h_max), cap_h);
      if (t + 1.01 * hh >= t_end) { step = t_end - t; last = 1; } else step = hh;
      if (step <= 1e-14 * dcl_fmax(1.0, fabs(t))) { status = DCL_STEP_UNDERFLOW; break; }
      if (lw_attempt(&s, &sc, t, sc.x, step)) { status = DCL_FN_FAILED; break; }
      double e = dcl_rms_scaled(nx, sc.err, sc.x, sc.x_new, rtol, atol);
      if (!lw_control(e, step, &hh, &facold, &last_rejected)) {
        last = 0; ++rejected; continue;
      }
      t_new = last ? t_end : t + step;
      ++accepted;
      if (!dcl_within(nx, sc.x_new, x_limit)) {
        status = DCL_DIVERGED; t = t_new;
        for (i = 0; i < nx; ++i) sc.x[i] = sc.x_new[i];
        break;
      }
      if (s.out.g.f != NULL && lw_output(&s, &s.out.g, t_new, sc.x_new, s.y, sc.xs)) {
        status = DCL_FN_FAILED;
        break;
      }
      lw_dense(&s, &sc, step, sc.x);
      status = lw_emit(&s, &sc, t, step, t_new, n_sub, n_rec, t_rec, &next_rec, x_rec,
                       y_rec, cap, &n_sol, t_sol, x_sol, y_sol);
      if (status != DCL_OK) break;
      t = t_new; /* FSAL: the 7th stage's N is the next step's first */
      tmp = sc.x; sc.x = sc.x_new; sc.x_new = tmp;
      tmp = sc.N[0]; sc.N[0] = sc.N[6]; sc.N[6] = tmp;
      tmpc = sc.nu[0]; sc.nu[0] = sc.nu[6]; sc.nu[6] = tmpc;
      tmpc = sc.mu; sc.mu = sc.zeta; sc.zeta = tmpc;
    }
  }
  if (h_next) *h_next = hh;
  counts[0] = n_sol; counts[1] = accepted; counts[2] = rejected; counts[3] = s.evals;
  *t_reached = t;
  for (i = 0; i < nx; ++i) x_end[i] = sc.x[i];
  return status;
}

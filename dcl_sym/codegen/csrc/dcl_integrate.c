/* dcl_integrate.c -- the stepping loop of dcl_sym's compiled simulation.
 *
 * Hand-written (not generated): it is compiled together with the generated C of
 * dcl_sym.c and calls any generated system function
 *
 *     f(t, x, a_2, ..., a_{n-1}) -> (x_dot, y)
 *
 * through its CasADi calling convention.  x_dot is the state's rate, y (optional) what
 * the run records besides the state; argument `seg_arg` takes a per-segment input (the
 * disturbance torques, constant between switches), the other arguments are fixed by
 * the caller.  Two methods:
 *
 *   DCL_DOPRI5  Dormand & Prince 5(4) (Hairer, Norsett & Wanner, Solving ODEs I,
 *               II.4-5): FSAL, embedded 4th-order error estimate, PI step-size control
 *               (beta = 0.04), 4th-order dense output, Hairer's starting step;
 *   DCL_RK4     classical RK4 with the largest equal steps <= h in each segment; dense
 *               output by cubic Hermite interpolation.
 *
 * Both land exactly on every segment boundary.  After each accepted step the solution
 * is sampled n_sub times: n_sub - 1 dense states inside (y is not evaluated there) and
 * the step end with its x and y (y from the FSAL evaluation, free); the record is filled at the requested times t_rec from the dense
 * output, so the record never shortens a step.  No dynamic memory; the caller passes a
 * work array of DCL_WORK(nx, ny) doubles.
 */
#include <math.h>
#include <stddef.h>

#include "dcl_integrate.h"

typedef struct {
  dcl_function fn;
  int nx, ny;
  double* y; /* ny, the outputs of the latest call */
  long evals;
} dcl_sys;

static int call(dcl_sys* s, double t, const double* x, double* x_dot, int with_y) {
  s->fn.arg[0] = &t;
  s->fn.arg[1] = x;
  s->fn.res[0] = x_dot;
  if (s->ny > 0) s->fn.res[1] = with_y ? s->y : NULL;
  s->evals++;
  return s->fn.f(s->fn.arg, s->fn.res, s->fn.iw, s->fn.w, 0);
}

/* Dense output of the last step [t, t + h] at theta in [0, 1]. */
typedef struct {
  int method, nx;
  double t, h;
  const double *x, *x_new, *k1, *k_end, *rc; /* rc: DOPRI5's 5 x nx coefficients */
} dcl_step;

static void interpolate(const dcl_step* st, double theta, double* out) {
  int i, n = st->nx;
  double th1 = 1.0 - theta;
  if (st->method == DCL_DOPRI5) {
    const double* rc = st->rc;
    for (i = 0; i < n; ++i)
      out[i] = rc[i] + theta * (rc[n + i] + th1 * (rc[2 * n + i] + theta *
               (rc[3 * n + i] + th1 * rc[4 * n + i])));
  } else { /* cubic Hermite from the end values and rates */
    double h00 = (1.0 + 2.0 * theta) * th1 * th1, h10 = theta * th1 * th1;
    double h01 = theta * theta * (3.0 - 2.0 * theta), h11 = -theta * theta * th1;
    for (i = 0; i < n; ++i)
      out[i] = h00 * st->x[i] + h10 * st->h * st->k1[i] + h01 * st->x_new[i] +
               h11 * st->h * st->k_end[i];
  }
}

/* One DOPRI5 attempt from (t, x) over h with k1 = f(t, x); writes x_new, the error
 * estimate in err, k2..k7 (k7 = f(t + h, x_new), with y).  Returns f's status. */
static int dopri5_attempt(dcl_sys* s, double t, const double* x, double h, double** k,
                          double* xs, double* x_new, double* err) {
  static const double
      c2 = 1.0 / 5, c3 = 3.0 / 10, c4 = 4.0 / 5, c5 = 8.0 / 9,
      a21 = 1.0 / 5,
      a31 = 3.0 / 40, a32 = 9.0 / 40,
      a41 = 44.0 / 45, a42 = -56.0 / 15, a43 = 32.0 / 9,
      a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561, a54 = -212.0 / 729,
      a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247, a64 = 49.0 / 176,
      a65 = -5103.0 / 18656,
      a71 = 35.0 / 384, a73 = 500.0 / 1113, a74 = 125.0 / 192, a75 = -2187.0 / 6784,
      a76 = 11.0 / 84,
      e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920, e5 = -17253.0 / 339200,
      e6 = 22.0 / 525, e7 = -1.0 / 40;
  int i, n = s->nx, rc;
  double *k1 = k[0], *k2 = k[1], *k3 = k[2], *k4 = k[3], *k5 = k[4], *k6 = k[5], *k7 = k[6];
  for (i = 0; i < n; ++i) xs[i] = x[i] + h * a21 * k1[i];
  if ((rc = call(s, t + c2 * h, xs, k2, 0))) return rc;
  for (i = 0; i < n; ++i) xs[i] = x[i] + h * (a31 * k1[i] + a32 * k2[i]);
  if ((rc = call(s, t + c3 * h, xs, k3, 0))) return rc;
  for (i = 0; i < n; ++i) xs[i] = x[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
  if ((rc = call(s, t + c4 * h, xs, k4, 0))) return rc;
  for (i = 0; i < n; ++i)
    xs[i] = x[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
  if ((rc = call(s, t + c5 * h, xs, k5, 0))) return rc;
  for (i = 0; i < n; ++i)
    xs[i] = x[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
  if ((rc = call(s, t + h, xs, k6, 0))) return rc;
  for (i = 0; i < n; ++i)
    x_new[i] = x[i] + h * (a71 * k1[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] +
                           a76 * k6[i]);
  if ((rc = call(s, t + h, x_new, k7, 1))) return rc;
  for (i = 0; i < n; ++i)
    err[i] = h * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] +
                  e7 * k7[i]);
  return 0;
}

/* DOPRI5's dense-output coefficients of the accepted step. */
static void dopri5_dense(int n, double h, const double* x, const double* x_new,
                         double** k, double* rc) {
  static const double d1 = -12715105075.0 / 11282082432.0, d3 = 87487479700.0 / 32700410799.0,
                      d4 = -10690763975.0 / 1880347072.0, d5 = 701980252875.0 / 199316789632.0,
                      d6 = -1453857185.0 / 822651844.0, d7 = 69997945.0 / 29380423.0;
  int i;
  for (i = 0; i < n; ++i) {
    double dx = x_new[i] - x[i], bspl = h * k[0][i] - dx;
    rc[i] = x[i];
    rc[n + i] = dx;
    rc[2 * n + i] = bspl;
    rc[3 * n + i] = dx - h * k[6][i] - bspl;
    rc[4 * n + i] = h * (d1 * k[0][i] + d3 * k[2][i] + d4 * k[3][i] + d5 * k[4][i] +
                         d6 * k[5][i] + d7 * k[6][i]);
  }
}

/* One RK4 step; k[6] = f(t + h, x_new) with y. */
static int rk4_attempt(dcl_sys* s, double t, const double* x, double h, double** k,
                       double* xs, double* x_new) {
  int i, n = s->nx, rc;
  double *k1 = k[0], *k2 = k[1], *k3 = k[2], *k4 = k[3];
  for (i = 0; i < n; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
  if ((rc = call(s, t + 0.5 * h, xs, k2, 0))) return rc;
  for (i = 0; i < n; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
  if ((rc = call(s, t + 0.5 * h, xs, k3, 0))) return rc;
  for (i = 0; i < n; ++i) xs[i] = x[i] + h * k3[i];
  if ((rc = call(s, t + h, xs, k4, 0))) return rc;
  for (i = 0; i < n; ++i) x_new[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
  return call(s, t + h, x_new, k[6], 1);
}

/* Hairer's starting step (Solving ODEs I, II.4). */
static int initial_step(dcl_sys* s, double t, const double* x, const double* f0,
                        double rtol, double atol, double h_max, double* x1, double* f1,
                        double* h_out) {
  int i, n = s->nx, rc;
  double d0 = 0, d1 = 0, d2 = 0, h0, h1;
  for (i = 0; i < n; ++i) {
    double sk = atol + rtol * fabs(x[i]);
    d0 += (x[i] / sk) * (x[i] / sk);
    d1 += (f0[i] / sk) * (f0[i] / sk);
  }
  d0 = sqrt(d0 / n);
  d1 = sqrt(d1 / n);
  h0 = (d0 < 1e-10 || d1 < 1e-10) ? 1e-6 : 0.01 * d0 / d1;
  h0 = dcl_fmin(h0, h_max);
  for (i = 0; i < n; ++i) x1[i] = x[i] + h0 * f0[i];
  if ((rc = call(s, t + h0, x1, f1, 0))) return rc;
  for (i = 0; i < n; ++i) {
    double sk = atol + rtol * fabs(x[i]), r = (f1[i] - f0[i]) / sk;
    d2 += r * r;
  }
  d2 = sqrt(d2 / n) / h0;
  h1 = dcl_fmax(d1, d2) <= 1e-15 ? dcl_fmax(1e-6, h0 * 1e-3) : pow(0.01 / dcl_fmax(d1, d2), 0.2);
  *h_out = dcl_fmin(dcl_fmin(100.0 * h0, h1), h_max);
  return 0;
}

/* Integrate from breaks[0] to breaks[n_seg] (see the file comment).
 *
 * f, arg, res, iw, w   the system function and its CasADi work arrays; arg[0], arg[1],
 *                      arg[seg_arg], res[0] and res[1] are set here
 * nx, ny, seg_arg, nu  sizes: states, outputs (0: none), index and size of the
 *                      per-segment argument
 * method               DCL_DOPRI5 or DCL_RK4
 * rtol, atol, h_max    DOPRI5's tolerances and largest step
 * h                    RK4's largest step; DOPRI5's first step (<= 0: Hairer's guess);
 *                      on return *h_next is DOPRI5's proposal for a following call
 * n_sub                solution samples per accepted step (>= 1; the y of the
 *                      n_sub - 1 dense ones inside a step are not written)
 * x_limit              |x_i| beyond this counts as diverged
 * x0                   initial state (nx)
 * breaks, seg_u        n_seg + 1 increasing times; n_seg x nu segment inputs
 * t_rec, x_rec, y_rec  n_rec increasing record times in [breaks[0], breaks[n_seg]];
 *                      the record is written there (y_rec may be NULL)
 * cap, t_sol, x_sol, y_sol  the solution samples: t_sol[0] = breaks[0] and then n_sub
 *                      per accepted step, at most cap (y_sol may be NULL)
 * counts               out: [solution samples, accepted steps, rejected steps, f calls]
 * t_reached            out: the time reached (where the run stopped on an error)
 * x_end                out: the state at t_reached (nx)
 * work                 DCL_WORK(nx, ny) doubles
 * Returns DCL_OK or an error status.
 */
int dcl_integrate(dcl_fn f, const double** arg, double** res, dcl_int* iw, double* w,
                  int nx, int ny, int seg_arg, int nu,
                  int method, double rtol, double atol, double h_max, double h,
                  double* h_next, int n_sub, double x_limit,
                  const double* x0, int n_seg, const double* breaks, const double* seg_u,
                  long n_rec, const double* t_rec, double* x_rec, double* y_rec,
                  long cap, double* t_sol, double* x_sol, double* y_sol,
                  long* counts, double* t_reached, double* x_end, double* work) {
  dcl_sys s;
  double *k[7], *x, *x_new, *xs, *err, *rc, *tmp;
  double t, hh = h, facold = 1e-4;
  const double beta = 0.04, expo1 = 0.2 - 0.04 * 0.75, safe = 0.9;
  const double facc1 = 1.0 / 0.2, facc2 = 1.0 / 10.0;
  long n_sol = 0, accepted = 0, rejected = 0, next_rec = 0;
  int seg, i, j, status = DCL_OK, last_rejected = 0;

  s.fn.f = f; s.fn.arg = arg; s.fn.res = res; s.fn.iw = iw; s.fn.w = w;
  s.nx = nx; s.ny = ny;
  s.evals = 0;
  for (i = 0; i < 7; ++i) k[i] = work + i * nx;
  x = work + 7 * nx; x_new = work + 8 * nx; xs = work + 9 * nx; err = work + 10 * nx;
  rc = work + 11 * nx;         /* 5 nx */
  s.y = work + 16 * nx;        /* ny */
  for (i = 0; i < nx; ++i) x[i] = x0[i];
  t = breaks[0];

  for (seg = 0; seg < n_seg && status == DCL_OK; ++seg) {
    double t_end = breaks[seg + 1];
    int rcode, last = 0;
    long n_fixed = 0, step_k = 0;
    arg[seg_arg] = seg_u + (size_t)seg * nu;
    if ((rcode = call(&s, t, x, k[0], 1))) { status = DCL_FN_FAILED; break; }
    if (seg == 0) { /* the first sample, and the record at t0 */
      if (cap < 1) { status = DCL_FULL; break; }
      t_sol[0] = t;
      for (i = 0; i < nx; ++i) x_sol[i] = x[i];
      if (y_sol) for (i = 0; i < ny; ++i) y_sol[i] = s.y[i];
      n_sol = 1;
      while (next_rec < n_rec && t_rec[next_rec] <= t) {
        for (i = 0; i < nx; ++i) x_rec[next_rec * nx + i] = x[i];
        if (y_rec) for (i = 0; i < ny; ++i) y_rec[next_rec * ny + i] = s.y[i];
        ++next_rec;
      }
      if (method == DCL_DOPRI5 && hh <= 0) {
        if ((rcode = initial_step(&s, t, x, k[0], rtol, atol, h_max, xs, k[1], &hh))) {
          status = DCL_FN_FAILED; break;
        }
      }
    }
    if (method == DCL_RK4) {
      n_fixed = (long)ceil((t_end - t) / h - 1e-9);
      if (n_fixed < 1) n_fixed = 1;
    }
    while (!last) {
      double step, t_new;
      dcl_step st;
      if (method == DCL_RK4) {
        ++step_k;
        last = step_k == n_fixed;
        t_new = last ? t_end : breaks[seg] + (t_end - breaks[seg]) * (double)step_k / n_fixed;
        step = t_new - t;
        if ((rcode = rk4_attempt(&s, t, x, step, k, xs, x_new))) { status = DCL_FN_FAILED; break; }
      } else {
        double e, fac11, fac;
        hh = dcl_fmin(hh, h_max);
        if (t + 1.01 * hh >= t_end) { step = t_end - t; last = 1; } else step = hh;
        if (step <= 1e-14 * dcl_fmax(1.0, fabs(t))) { status = DCL_STEP_UNDERFLOW; break; }
        if ((rcode = dopri5_attempt(&s, t, x, step, k, xs, x_new, err))) {
          status = DCL_FN_FAILED; break;
        }
        e = dcl_rms_scaled(nx, err, x, x_new, rtol, atol);
        if (!(e == e) || e > 1e300) { /* not finite: shrink hard */
          hh = step / facc1; last = 0; ++rejected; last_rejected = 1; continue;
        }
        fac11 = pow(e, expo1);
        if (e <= 1.0) {
          fac = fac11 / pow(facold, beta);
          fac = dcl_fmax(facc2, dcl_fmin(facc1, fac / safe));
          hh = step / fac;
          if (last_rejected) hh = dcl_fmin(hh, step);
          facold = dcl_fmax(e, 1e-4);
          last_rejected = 0;
        } else {
          hh = step / dcl_fmin(facc1, fac11 / safe);
          last = 0; ++rejected; last_rejected = 1;
          continue;
        }
        t_new = last ? t_end : t + step;
        dopri5_dense(nx, step, x, x_new, k, rc);
      }
      ++accepted;
      st.method = method; st.nx = nx; st.t = t; st.h = step;
      st.x = x; st.x_new = x_new; st.k1 = k[0]; st.k_end = k[6]; st.rc = rc;
      if (!dcl_within(nx, x_new, x_limit)) {
        status = DCL_DIVERGED; t = t_new;
        for (i = 0; i < nx; ++i) x[i] = x_new[i];
        break;
      }
      /* the record inside (t, t_new], from the dense output */
      while (next_rec < n_rec && t_rec[next_rec] <= t_new) {
        double* xr = x_rec + next_rec * nx;
        if (t_rec[next_rec] >= t_new) {
          for (i = 0; i < nx; ++i) xr[i] = x_new[i];
          if (y_rec) for (i = 0; i < ny; ++i) y_rec[next_rec * ny + i] = s.y[i];
        } else {
          interpolate(&st, (t_rec[next_rec] - t) / step, xr);
          if (y_rec) {
            double* saved_y = s.y;
            s.y = y_rec + next_rec * ny;
            if (call(&s, t_rec[next_rec], xr, xs, 1)) { status = DCL_FN_FAILED; }
            s.y = saved_y;
          }
        }
        ++next_rec;
      }
      if (status != DCL_OK) break;
      /* the solution samples: n_sub - 1 dense states inside (no outputs there), then
       * the step end with its outputs */
      if (n_sol + n_sub > cap) { status = DCL_FULL; break; }
      for (j = 1; j < n_sub; ++j) {
        t_sol[n_sol] = t + step * (double)j / n_sub;
        interpolate(&st, (double)j / n_sub, x_sol + n_sol * nx);
        ++n_sol;
      }
      t_sol[n_sol] = t_new;
      for (i = 0; i < nx; ++i) x_sol[n_sol * nx + i] = x_new[i];
      if (y_sol) for (i = 0; i < ny; ++i) y_sol[n_sol * ny + i] = s.y[i];
      ++n_sol;
      /* advance: FSAL, k1 of the next step is k7 of this one */
      t = t_new;
      for (i = 0; i < nx; ++i) x[i] = x_new[i];
      tmp = k[0]; k[0] = k[6]; k[6] = tmp;
    }
  }
  if (h_next) *h_next = hh;
  counts[0] = n_sol; counts[1] = accepted; counts[2] = rejected; counts[3] = s.evals;
  *t_reached = t;
  for (i = 0; i < nx; ++i) x_end[i] = x[i];
  return status;
}

/* dcl_metrics.c -- the metrics of a run (dcl_sym.sim.metrics, which documents them and
 * calls these), in C: one pass over the solution's samples each, the sums taken in
 * NumPy's pairwise order (np.sum), so that they are those NumPy gives.  Called through
 * ctypes, they run without the GIL: the metrics of a sweep's runs run in parallel.
 * Arrays are row-major: q_e (n x 3), tau, tau_d, tau_hat (n x 2).  No dynamic memory:
 * the caller passes `scratch` (n doubles) where one is needed.
 */
#include <math.h>
#include <stddef.h>

#include "dcl_integrate.h"

/* The sum of term(ctx, lo + i), i < n, in NumPy's pairwise order. */
double dcl_pairwise(dcl_term term, const void* ctx, long lo, long n) {
  double r[8], res = 0.0;
  long i, j;
  if (n < 8) {
    for (i = 0; i < n; ++i) res += term(ctx, lo + i);
    return res;
  }
  if (n <= 128) {
    for (j = 0; j < 8; ++j) r[j] = term(ctx, lo + j);
    for (i = 8; i < n - n % 8; i += 8)
      for (j = 0; j < 8; ++j) r[j] += term(ctx, lo + i + j);
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += term(ctx, lo + i);
    return res;
  }
  i = n / 2;
  i -= i % 8;
  return dcl_pairwise(term, ctx, lo, i) + dcl_pairwise(term, ctx, lo + i, n - i);
}

static double nan_max(double a, double b) { /* np.max: a NaN wins */
  if (isnan(a) || isnan(b)) return NAN;
  return b > a ? b : a;
}

/* The time after which excess (> 0 outside a band) stays <= 0 until the end,
 * interpolated linearly between the samples around the last exit; t[0] if it never
 * leaves, NaN if it is still outside at the end. */
static double last_exit(long n, const double* t, const double* excess) {
  long k;
  if (n < 1) return NAN;
  for (k = n - 1; k >= 0 && !(excess[k] > 0); --k) {
  }
  if (k < 0) return t[0];
  if (k == n - 1) return NAN;
  return t[k] + excess[k] / (excess[k] - excess[k + 1]) * (t[k + 1] - t[k]);
}

/* First time after which every |q_e| component stays within band. */
double dcl_settling_time(long n, const double* t, const double* q_e, double band,
                         double* scratch) {
  long k;
  for (k = 0; k < n; ++k)
    scratch[k] = nan_max(nan_max(fabs(q_e[3 * k]), fabs(q_e[3 * k + 1])),
                         fabs(q_e[3 * k + 2])) - band;
  return last_exit(n, t, scratch);
}

typedef struct {
  const double *t, *x;
  const long* index; /* the samples taken (NULL: all) */
} trapezoid;

static double square_term(const void* ctx, long i) {
  const trapezoid* c = ctx;
  long a = c->index ? c->index[i] : i, b = c->index ? c->index[i + 1] : i + 1;
  return (c->x[b] * c->x[b] + c->x[a] * c->x[a]) / 2 * (c->t[b] - c->t[a]);
}

/* Time-weighted (trapezoidal) RMS of x over t at the n samples `index` (NULL: 0..n-1). */
static double rms_at(long n, const double* t, const double* x, const long* index) {
  trapezoid c;
  long first = index ? index[0] : 0, last = index ? index[n - 1] : n - 1;
  if (n < 1) return NAN;
  if (t[last] <= t[first]) return sqrt(x[first] * x[first]);
  c.t = t; c.x = x; c.index = index;
  return sqrt(dcl_pairwise(square_term, &c, 0, n - 1) / (t[last] - t[first]));
}

double dcl_rms(long n, const double* t, const double* x) { return rms_at(n, t, x, NULL); }

static double variation_term(const void* ctx, long i) {
  const double* tau = ctx;
  return fabs(tau[i + 2] - tau[i]);
}

/* Total variation of tau (both wheels) per second of the run [N m/s]. */
double dcl_chattering(long n, const double* t, const double* tau) {
  if (n < 2 || t[n - 1] <= t[0]) return 0.0;
  return dcl_pairwise(variation_term, tau, 0, 2 * (n - 1)) / (t[n - 1] - t[0]);
}

static double power_term(const void* ctx, long i) {
  const trapezoid* c = ctx;
  const double* tau = c->x;
  double p0 = tau[2 * i] * tau[2 * i] + tau[2 * i + 1] * tau[2 * i + 1];
  double p1 = tau[2 * i + 2] * tau[2 * i + 2] + tau[2 * i + 3] * tau[2 * i + 3];
  return (p1 + p0) / 2 * (c->t[i + 1] - c->t[i]);
}

/* The integral of |tau|^2 dt [N^2 m^2 s], trapezoidal. */
double dcl_control_effort(long n, const double* t, const double* tau) {
  trapezoid c;
  if (n < 2) return 0.0;
  c.t = t; c.x = tau; c.index = NULL;
  return dcl_pairwise(power_term, &c, 0, n - 1);
}

/* The metrics of the state and the torque: out = [settling_time, rms_position_error,
 * peak_position_error, rms_heading_error, peak_heading_error, peak_torque, chattering,
 * control_effort]; scratch: 3 n doubles. */
void dcl_metrics(long n, const double* t, const double* q_e, const double* tau, double band,
                 double* out, double* scratch) {
  double ts = dcl_settling_time(n, t, q_e, band, scratch), peak_tau = 0.0;
  double *position = scratch, *heading = scratch + n, peak_position = NAN, peak_heading = NAN;
  long *after = (long*)(scratch + 2 * n), m = 0, k; /* sizeof(long) <= sizeof(double) */
  for (k = 0; k < n; ++k) {
    position[k] = hypot(q_e[3 * k], q_e[3 * k + 1]);
    heading[k] = fabs(q_e[3 * k + 2]);
    if (!isnan(ts) && t[k] >= ts) {
      peak_position = m ? nan_max(peak_position, position[k]) : position[k];
      peak_heading = m ? nan_max(peak_heading, heading[k]) : heading[k];
      after[m++] = k;
    }
    peak_tau = nan_max(peak_tau, nan_max(fabs(tau[2 * k]), fabs(tau[2 * k + 1])));
  }
  out[0] = ts;
  out[1] = m ? rms_at(m, t, position, after) : NAN;
  out[2] = peak_position;
  out[3] = m ? rms_at(m, t, heading, after) : NAN;
  out[4] = peak_heading;
  out[5] = n ? peak_tau : NAN;
  out[6] = dcl_chattering(n, t, tau);
  out[7] = dcl_control_effort(n, t, tau);
}

/* The estimate tau_hat of tau_d after each disturbance step (a change of tau_d of a
 * wheel between samples k - 1 and k), until the next change of either wheel: writes
 * [t, wheel (0 left, 1 right), height, convergence_time, overshoot, error_0_5s] per step
 * into out, at most cap of them; returns how many steps there are. */
long dcl_observer_steps(long n, const double* t, const double* tau_d, const double* tau_hat,
                        long cap, double* out, double* scratch) {
  long count = 0, k, w, end, j, at;
  for (k = 1; k < n; ++k) {
    double change = nan_max(fabs(tau_d[2 * k] - tau_d[2 * k - 2]),
                            fabs(tau_d[2 * k + 1] - tau_d[2 * k - 1]));
    if (!(change > 0)) continue;
    for (end = k + 1; end < n; ++end) { /* the next change of either wheel */
      double next = nan_max(fabs(tau_d[2 * end] - tau_d[2 * end - 2]),
                            fabs(tau_d[2 * end + 1] - tau_d[2 * end - 1]));
      if (next > 0) break;
    }
    for (w = 0; w < 2; ++w) {
      double height = tau_d[2 * k + w] - tau_d[2 * k - 2 + w], beyond = -INFINITY;
      double sign = height > 0 ? 1.0 : -1.0, *row = out + 6 * count;
      if (!(tau_d[2 * k + w] != tau_d[2 * k - 2 + w])) continue;
      if (count++ >= cap) continue;
      for (j = k; j < end; ++j) {
        double error = tau_hat[2 * j + w] - tau_d[2 * j + w];
        scratch[j - k] = fabs(error) - 0.05 * fabs(height);
        beyond = nan_max(beyond, sign * error);
      }
      for (at = k; at < n && t[at] < t[k] + 0.5; ++at) { /* searchsorted, left */
      }
      row[0] = t[k];
      row[1] = (double)w;
      row[2] = height;
      row[3] = last_exit(end - k, t + k, scratch) - t[k];
      row[4] = (isnan(beyond) ? beyond : (beyond > 0 ? beyond : 0.0)) / fabs(height) * 100;
      row[5] = at < end ? fabs(tau_hat[2 * at + w] - tau_d[2 * at + w]) : NAN;
    }
  }
  return count;
}

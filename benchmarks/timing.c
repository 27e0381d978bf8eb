/*
 * Timing harness for `make bench`: ns per call of the generated controller step and
 * ns per evaluation of the generated closed-loop system (rate and outputs, what the
 * stepping loop calls), at paper scenario values.
 * Each figure is the median of REPEATS timed loops.  Prints two numbers.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <time.h>

#include "dcl_paper.h"

#define REPEATS 7

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int compare(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double median(double *v, int n) {
  qsort(v, n, sizeof *v, compare);
  return v[n / 2];
}

int main(void) {
  static const double p_plant[8] = {3.0, 0.1, 0.25, 0.3, 0.1, 0.0, HUGE_VAL, HUGE_VAL};
  static const double p[16] = {3.0, 0.1, 0.25, 0.3, 0.1, 1.0, 2.0, 2.0, 2.0, 3.0,
                               5.0, 5.0, 4.0, 4.0, 10.0, 2000.0};
  static casadi_real w_sys[dcl_sys_figure_eight_paper_SZ_W + 1];
  static casadi_int iw_sys[dcl_sys_figure_eight_paper_SZ_IW + 1];
  static casadi_real w_const[dcl_const_figure_eight_paper_SZ_W + 1];
  static casadi_int iw_const[dcl_const_figure_eight_paper_SZ_IW + 1];
  double t = 0.0, tau_d[2] = {20.0, 25.0}, X_dot[10], y[12], c[64];
  double q[3] = {-0.09, -0.27, 2.03}, nu[2] = {0.1, -0.2}, xc[4] = {0.01, 0.02, 20.0, 25.0};
  double ref[9] = {0.0, 0.0, 0.46, 1.118, 0.0, 0.0, 0.3, -0.95, 0.0}, dt = 1e-3;
  double tau[2], xc_new[4], q_e[3], nu_c[2], s[2], X0[10], times[REPEATS], sink = 0.0;
  const casadi_real *arg[dcl_sys_figure_eight_paper_SZ_ARG + dcl_controller_step_paper_SZ_ARG];
  casadi_real *res[dcl_sys_figure_eight_paper_SZ_RES + dcl_controller_step_paper_SZ_RES];
  casadi_int iw[dcl_controller_step_paper_SZ_IW + 1];
  casadi_real w[dcl_controller_step_paper_SZ_W + 1];
  long calls = 200000, k;
  int r, i;

  arg[0] = q; arg[1] = nu; arg[2] = ref; arg[3] = xc; arg[4] = p; arg[5] = &dt;
  res[0] = tau; res[1] = xc_new; res[2] = q_e; res[3] = nu_c; res[4] = s;
  for (r = 0; r < REPEATS; ++r) {
    double start = now();
    for (k = 0; k < calls; ++k) {
      q[0] = 1e-9 * k; /* a new input each call */
      dcl_controller_step_paper(arg, res, iw, w, 0);
      sink += tau[0];
    }
    times[r] = (now() - start) / calls * 1e9;
  }
  printf("%.2f\n", median(times, REPEATS));

  for (i = 0; i < 10; ++i) X0[i] = 0.0;
  X0[0] = -0.0894; X0[1] = -0.268; X0[2] = 2.034; X0[9] = 0.4636;
  /* the closed loop's constants c of the parameters, once (as a run computes them) */
  arg[0] = p; arg[1] = p_plant; res[0] = c;
  if (dcl_const_figure_eight_paper_sparsity_out(0)[0] > 64 ||
      dcl_const_figure_eight_paper(arg, res, iw_const, w_const, 0)) return 2;
  arg[0] = &t; arg[1] = X0; arg[2] = tau_d; arg[3] = p; arg[4] = p_plant; arg[5] = c;
  res[0] = X_dot; res[1] = y;
  for (r = 0; r < REPEATS; ++r) {
    double start = now();
    for (k = 0; k < calls; ++k) {
      t = 1e-6 * k; /* a new input each call */
      dcl_sys_figure_eight_paper(arg, res, iw_sys, w_sys, 0);
      sink += X_dot[3];
    }
    times[r] = (now() - start) / calls * 1e9;
  }
  printf("%.2f\n", median(times, REPEATS));
  return sink == 12345.678; /* keeps the loops from being optimized away */
}

/*
 * dcl_sym example: the generated controller step, sampled at 1 kHz, tracking the
 * figure-eight of the paper on the generated robot model, with the paper's step
 * disturbances.  No Python, no CasADi runtime, no dynamic memory: only generated/.
 *
 *   gcc -std=c99 -O2 -I../../generated track.c ../../generated/dcl_sym.c -lm -o track
 *   ./track > track.csv            (add float_step.c and -DDCL_FLOAT for the float step)
 *
 * Output: CSV, one line every 10 ms: t, x, y, theta, x_e, y_e, theta_e, tau_l, tau_r.
 */
#include <math.h>
#include <stdio.h>

#include "dcl_sym.h"

#define PI 3.14159265358979323846
#define RATE 1000.0 /* controller sample rate [Hz] */

#ifdef DCL_FLOAT
/* float_step.c: the single-precision controller step behind a double interface */
void dcl_float_step(const double q[3], const double nu[2], const double ref[9],
                    const double xc[4], const double p[16], double dt, double tau[2],
                    double xc_new[4], double q_e[3]);
#endif

/* The paper's disturbance [N m]: left 20, 40 on [5, 10); right 25, 55 on [2.5, 7.5). */
static void disturbance(double t, double tau_d[2]) {
  tau_d[0] = (t >= 5.0 && t < 10.0) ? 40.0 : 20.0;
  tau_d[1] = (t >= 2.5 && t < 7.5) ? 55.0 : 25.0;
}

static void controller(const double q[3], const double nu[2], const double ref[9],
                       const double xc[4], const double p[16], double dt, double tau[2],
                       double xc_new[4], double q_e[3]) {
#ifdef DCL_FLOAT
  dcl_float_step(q, nu, ref, xc, p, dt, tau, xc_new, q_e);
#else
  double nu_c[2], s[2];
  const casadi_real *arg[dcl_controller_step_SZ_ARG];
  casadi_real *res[dcl_controller_step_SZ_RES];
  casadi_int iw[dcl_controller_step_SZ_IW + 1];
  casadi_real w[dcl_controller_step_SZ_W + 1];
  arg[0] = q; arg[1] = nu; arg[2] = ref; arg[3] = xc; arg[4] = p; arg[5] = &dt;
  res[0] = tau; res[1] = xc_new; res[2] = q_e; res[3] = nu_c; res[4] = s;
  dcl_controller_step(arg, res, iw, w, 0);
#endif
}

static void reference(double t, double signals[9]) {
  const casadi_real *arg[dcl_reference_figure_eight_SZ_ARG];
  casadi_real *res[dcl_reference_figure_eight_SZ_RES];
  casadi_int iw[dcl_reference_figure_eight_SZ_IW + 1];
  casadi_real w[dcl_reference_figure_eight_SZ_W + 1];
  arg[0] = &t; res[0] = signals;
  dcl_reference_figure_eight(arg, res, iw, w, 0);
}

static void plant(double t, double Y[6], const double tau[2], const double tau_d[2],
                  const double p_plant[5], double h) {
  double Y_next[6];
  int i;
  const casadi_real *arg[dcl_plant_rk4_figure_eight_SZ_ARG];
  casadi_real *res[dcl_plant_rk4_figure_eight_SZ_RES];
  casadi_int iw[dcl_plant_rk4_figure_eight_SZ_IW + 1];
  casadi_real w[dcl_plant_rk4_figure_eight_SZ_W + 1];
  arg[0] = &t; arg[1] = Y; arg[2] = tau; arg[3] = tau_d; arg[4] = p_plant; arg[5] = &h;
  res[0] = Y_next;
  dcl_plant_rk4_figure_eight(arg, res, iw, w, 0);
  for (i = 0; i < 6; ++i) Y[i] = Y_next[i];
}

int main(void) {
  /* p: m, I, R, r, d, delta, k1, k2, k3, k4, sigma1, sigma2, c1, c2, kappa, mu */
  const double p[16] = {3.0, 0.1, 0.25, 0.3, 0.1, 1.0, 2.0, 2.0, 2.0, 3.0,
                        5.0, 5.0, 4.0, 4.0, 10.0, 2000.0};
  const double q_e0[3] = {0.2, -0.2, -PI / 2};
  const double dt = 1.0 / RATE, T = 4 * PI;
  const long n = (long)ceil(T * RATE - 1e-9);
  double signals[9], ref[9], Y[6], xc[4] = {0.0, 0.0, 0.0, 0.0};
  double tau[2], xc_new[4], q_e[3], tau_d[2], theta, last = 0.0;
  long k;
  int i;

  /* Initial posture from q_e(0): theta = theta_r - theta_e, [x, y] = p_r - Rot^T e. */
  reference(0.0, signals);
  theta = signals[8] - q_e0[2];
  Y[0] = signals[0] - (cos(theta) * q_e0[0] - sin(theta) * q_e0[1]);
  Y[1] = signals[1] - (sin(theta) * q_e0[0] + cos(theta) * q_e0[1]);
  Y[2] = theta;
  Y[3] = 0.0;
  Y[4] = 0.0;
  Y[5] = signals[8]; /* the reference heading, integrated with the plant */

  printf("t,x,y,theta,x_e,y_e,theta_e,tau_l,tau_r\n");
  for (k = 0; k < n; ++k) {
    double t = k * dt, h = (k + 1 == n) ? T - t : dt;
    reference(t, signals);
    ref[0] = signals[0]; ref[1] = signals[1]; ref[2] = Y[5];
    for (i = 2; i < 8; ++i) ref[i + 1] = signals[i];
    /* dt: the time since the previous call (0 at the first) */
    controller(Y, Y + 3, ref, xc, p, t - last, tau, xc_new, q_e);
    last = t;
    for (i = 0; i < 4; ++i) xc[i] = xc_new[i];
    if (k % 10 == 0) {
      printf("%.6f,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, Y[0], Y[1], Y[2],
             q_e[0], q_e[1], q_e[2], tau[0], tau[1]);
    }
    disturbance(t + h / 2, tau_d);
    plant(t, Y, tau, tau_d, p, h); /* the plant's parameters: the first 5 of p */
  }
  return 0;
}

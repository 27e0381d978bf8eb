/*
 * dcl_sym example: the firmware controller step (generated/firmware/), sampled at 1 kHz,
 * tracking the figure-eight of the paper on the generated robot model, with the paper's
 * step disturbances.  No Python, no CasADi runtime, no dynamic memory: only generated/.
 *
 *   G=../../generated
 *   gcc -std=c99 -O2 -I$G -I$G/firmware track.c $G/dcl_common.c \
 *       $G/firmware/dcl_controller_f64.c -lm -o track
 *   ./track > track.csv
 *   (add -DDCL_FLOAT float_step.c $G/firmware/dcl_controller_f32.c for the float step)
 *
 * Output: CSV, one line every 10 ms: t, x, y, theta, x_e, y_e, theta_e, tau_l, tau_r.
 */
#include <math.h>
#include <stdio.h>

#include "dcl_common.h"
#include "dcl_controller_f64.h"

#define PI 3.14159265358979323846
#define RATE 1000.0 /* controller sample rate [Hz] */

#ifdef DCL_FLOAT
/* float_step.c: the single-precision firmware step behind a double interface */
int dcl_float_init(const double p[16]);
int dcl_float_step(const double q[3], const double nu[2], const double ref[9], double dt,
                   double tau[2], double q_e[3]);
#endif

/* The paper's disturbance [N m]: left 20, 40 on [5, 10); right 25, 55 on [2.5, 7.5). */
static void disturbance(double t, double tau_d[2]) {
  tau_d[0] = (t >= 5.0 && t < 10.0) ? 40.0 : 20.0;
  tau_d[1] = (t >= 2.5 && t < 7.5) ? 55.0 : 25.0;
}

/* The double firmware step, or the float one (-DDCL_FLOAT), on one controller. */
typedef struct {
  dcl_controller_f64_config cfg;
  dcl_controller_f64_state state;
} controller_t;

static int controller_init(controller_t *c, const double p[16]) {
  const double no_limit[2] = {INFINITY, INFINITY};
  /* dt_max 1.5 periods (within the stable 2.4 ms), no measurement lag */
  int status = dcl_controller_f64_init(p, no_limit, 1.5 / RATE, 0u, &c->cfg);
  if (status != DCL_CONTROLLER_F64_OK) return status;
#ifdef DCL_FLOAT
  status = dcl_float_init(p);
  if (status != DCL_CONTROLLER_F64_OK) return status;
#endif
  return dcl_controller_f64_reset(&c->state);
}

static int controller(controller_t *c, const double q[3], const double nu[2],
                      const double ref[9], double dt, double tau[2], double q_e[3]) {
#ifdef DCL_FLOAT
  (void)c;
  return dcl_float_step(q, nu, ref, dt, tau, q_e);
#else
  dcl_controller_f64_input in;
  dcl_controller_f64_output out;
  int i, status;
  for (i = 0; i < 3; ++i) in.q[i] = q[i];
  for (i = 0; i < 2; ++i) in.nu[i] = nu[i];
  for (i = 0; i < DCL_CONTROLLER_F64_N_REF; ++i) in.ref[i] = ref[i];
  in.dt = dt;
  status = dcl_controller_f64_step(&c->cfg, &c->state, &in, &out);
  for (i = 0; i < 2; ++i) tau[i] = out.tau[i];
  for (i = 0; i < 3; ++i) q_e[i] = out.q_e[i];
  return status;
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
                  const double p_plant[8], double h) {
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
  /* the simulated robot: m, I, R, r, d, the wheels' spin inertia I_w (none), and each
     wheel's actuator limit (none) */
  const double p_plant[8] = {3.0, 0.1, 0.25, 0.3, 0.1, 0.0, HUGE_VAL, HUGE_VAL};
  const double q_e0[3] = {0.2, -0.2, -PI / 2};
  const double dt = 1.0 / RATE, T = 4 * PI;
  const long n = (long)ceil(T * RATE - 1e-9);
  double signals[9], ref[9], Y[6];
  double tau[2], q_e[3], tau_d[2], theta, last = 0.0;
  controller_t c;
  long k;
  int i;

  if (controller_init(&c, p) != 0) {
    fprintf(stderr, "controller init failed\n");
    return 1;
  }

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
    if (controller(&c, Y, Y + 3, ref, t - last, tau, q_e) != 0) {
      fprintf(stderr, "controller step failed at t = %g\n", t);
      return 1;
    }
    last = t;
    if (k % 10 == 0) {
      printf("%.6f,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, Y[0], Y[1], Y[2],
             q_e[0], q_e[1], q_e[2], tau[0], tau[1]);
    }
    disturbance(t + h / 2, tau_d);
    plant(t, Y, tau, tau_d, p_plant, h);
  }
  return 0;
}

/* The single-precision controller step (generated/dcl_sym_float.c) behind a double
 * interface, for comparison with the double step in track.c.  On a microcontroller the
 * float arrays are the interface. */
#include "dcl_sym_float.h"

void dcl_float_step(const double q[3], const double nu[2], const double ref[9],
                    const double xc[4], const double p[16], double dt, double tau[2],
                    double xc_new[4], double q_e[3]);

void dcl_float_step(const double q[3], const double nu[2], const double ref[9],
                    const double xc[4], const double p[16], double dt, double tau[2],
                    double xc_new[4], double q_e[3]) {
  float fq[3], fnu[2], fref[9], fxc[4], fp[16], fdt = (float)dt;
  float ftau[2], fxc_new[4], fq_e[3], fnu_c[2], fs[2];
  const casadi_real *arg[dcl_controller_step_f32_SZ_ARG];
  casadi_real *res[dcl_controller_step_f32_SZ_RES];
  casadi_int iw[dcl_controller_step_f32_SZ_IW + 1];
  casadi_real w[dcl_controller_step_f32_SZ_W + 1];
  int i;
  for (i = 0; i < 3; ++i) fq[i] = (float)q[i];
  for (i = 0; i < 2; ++i) fnu[i] = (float)nu[i];
  for (i = 0; i < 9; ++i) fref[i] = (float)ref[i];
  for (i = 0; i < 4; ++i) fxc[i] = (float)xc[i];
  for (i = 0; i < 16; ++i) fp[i] = (float)p[i];
  arg[0] = fq; arg[1] = fnu; arg[2] = fref; arg[3] = fxc; arg[4] = fp; arg[5] = &fdt;
  res[0] = ftau; res[1] = fxc_new; res[2] = fq_e; res[3] = fnu_c; res[4] = fs;
  dcl_controller_step_f32(arg, res, iw, w, 0);
  for (i = 0; i < 2; ++i) tau[i] = ftau[i];
  for (i = 0; i < 4; ++i) xc_new[i] = fxc_new[i];
  for (i = 0; i < 3; ++i) q_e[i] = fq_e[i];
}

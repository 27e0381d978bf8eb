/* The single-precision firmware step (generated/firmware/dcl_controller_f32.c) behind a
 * double interface, for comparison with the double firmware step in track.c.  On a
 * microcontroller the float structs are the interface; this adapter keeps one controller
 * in static storage, which the firmware files themselves never do. */
#include "dcl_controller_f32.h"

int dcl_float_init(const double p[16]);
int dcl_float_step(const double q[3], const double nu[2], const double ref[9], double dt,
                   double tau[2], double q_e[3]);

static dcl_controller_f32_config cfg;
static dcl_controller_f32_state state;

int dcl_float_init(const double p[16]) {
  float fp[DCL_CONTROLLER_F32_N_PARAMS];
  const float no_limit[2] = {1e30f, 1e30f};
  int i, status;
  for (i = 0; i < DCL_CONTROLLER_F32_N_PARAMS; ++i) fp[i] = (float)p[i];
  status = dcl_controller_f32_init(fp, no_limit, 0.0015f, 0u, &cfg);  /* 1 kHz, no lag */
  if (status != DCL_CONTROLLER_F32_OK) return status;
  return dcl_controller_f32_reset(&state);
}

int dcl_float_step(const double q[3], const double nu[2], const double ref[9], double dt,
                   double tau[2], double q_e[3]) {
  dcl_controller_f32_input in;
  dcl_controller_f32_output out;
  int i, status;
  for (i = 0; i < 3; ++i) in.q[i] = (float)q[i];
  for (i = 0; i < 2; ++i) in.nu[i] = (float)nu[i];
  for (i = 0; i < DCL_CONTROLLER_F32_N_REF; ++i) in.ref[i] = (float)ref[i];
  in.dt = (float)dt;
  status = dcl_controller_f32_step(&cfg, &state, &in, &out);
  for (i = 0; i < 2; ++i) tau[i] = out.tau[i];
  for (i = 0; i < 3; ++i) q_e[i] = out.q_e[i];
  return status;
}

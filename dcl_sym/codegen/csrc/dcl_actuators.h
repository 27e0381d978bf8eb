/* dcl_actuators.h -- the actuator stage of dcl_sym's sample chain (dcl_actuators.c).
 *
 * Between the controller step and the plant: the torque each wheel's actuator applies
 * over a sample interval, from the command held over it.  One rule, used by the compiled
 * sampled loop (dcl_sampled.c) and, through ctypes, by the loops stepped from Python
 * (dcl_sym.sim.actuators). */
#ifndef DCL_ACTUATORS_H
#define DCL_ACTUATORS_H

#include "dcl_fields.h"

typedef struct {
  double tau_max[2]; /* each wheel's torque limit [N m] (inf: none) */
  double deadband;   /* [N m] (0: none) */
  double lag;        /* time constant of the first-order lag [s] (0: none) */
  double rate_max;   /* the set point's rate limit [N m/s] (inf: none) */
  double set[2];     /* the rate-limited set point of the last interval [N m] */
  double out[2];     /* the lag's output at the start of the next interval [N m] */
} dcl_actuators;

/* The torque applied over an interval of length h [s] that starts dt [s] after the last
 * one began (0 at the first), under the held command [N m]. */
void dcl_actuators_apply(dcl_actuators* a, double dt, double h, const double* command,
                         double* applied);

/* The size of dcl_actuators [bytes] and its fields, for the check of its ctypes twin
 * (dcl_fields.h). */
long dcl_actuators_layout(const dcl_field** fields);

#endif

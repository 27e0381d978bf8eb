/* dcl_actuators.c -- the actuator stage (see dcl_actuators.h).
 *
 * Per wheel, in this order, over each sample interval [t_k, t_k + h):
 *
 *   1. saturation: the command clipped to +-tau_max (as np.clip: NaN stays NaN);
 *   2. deadband: a dead zone of +-deadband, the command beyond it less the deadband;
 *   3. rate limit: the set point moves from the last interval's by at most
 *      rate_max dt (dt the time since that interval began; from 0 at the first);
 *   4. lag: tau_dot = (set - tau) / lag from the output at t_k (0 at the first), exact
 *      for the set point held: the interval gets the lag's mean over it (the same
 *      impulse), and the output at t_k + h starts the next one.
 *
 * With the defaults (no deadband, lag or rate limit) the torque applied is the command
 * saturated, bit for bit. */
#include <math.h>

#include "dcl_actuators.h"

static double clip(double x, double limit) { /* np.clip: NaN stays NaN */
  return x < -limit ? -limit : (x > limit ? limit : x);
}

void dcl_actuators_apply(dcl_actuators* a, double dt, double h, const double* command,
                         double* applied) {
  int i;
  for (i = 0; i < 2; ++i) {
    double u = clip(command[i], a->tau_max[i]);
    if (a->deadband > 0) u -= clip(u, a->deadband);
    if (isfinite(a->rate_max)) u = a->set[i] + clip(u - a->set[i], a->rate_max * dt);
    a->set[i] = u;
    if (a->lag > 0) {
      double decay = exp(-h / a->lag);
      double mean = h > 0 ? a->lag / h * (1 - decay) : 1.0; /* of exp(-s/lag) over h */
      applied[i] = u + (a->out[i] - u) * mean;
      a->out[i] = u + (a->out[i] - u) * decay;
    } else {
      applied[i] = u;
      a->out[i] = u;
    }
  }
}

static const dcl_field actuators_fields[] = {
    DCL_FIELD(dcl_actuators, tau_max), DCL_FIELD(dcl_actuators, deadband),
    DCL_FIELD(dcl_actuators, lag),     DCL_FIELD(dcl_actuators, rate_max),
    DCL_FIELD(dcl_actuators, set),     DCL_FIELD(dcl_actuators, out),
    DCL_FIELDS_END};

DCL_LAYOUT(dcl_actuators, actuators_fields)

/* dcl_sampled.c -- the sampled loop of dcl_sym's compiled simulation.
 *
 * Hand-written (not generated), compiled with dcl_integrate.c and the generated C.  At
 * each sample instant t_k of a run (the instants are the timing stage's: the nominal
 * k / rate, or with jitter each period drawn by the caller; a sample the step overran
 * skips 1-3, the row and the command held):
 *
 *   1. the reference at t_k (the generated reference function);
 *   2. what the sensors measure (dcl_sensors: white noise drawn by the caller, the
 *      velocity from quantized wheel encoders, a delay of whole samples), or the truth;
 *   3. the controller step: the generated CasADi step
 *      (q, nu, ref, xc, p, dt) -> (tau, xc_new, q_e, nu_c, *outputs), or the shipped
 *      firmware step through a function pointer on its caller-owned structs (in float or
 *      double, at byte offsets the caller gives);
 *   4. the actuators (dcl_actuators.c: limit, deadband, rate limit, lag) give the torque
 *      applied over the interval;
 *   5. the plant integrated by dcl_integrate with that torque held up to t_{k+1} (the
 *      plant system of the run: of equal wheels, or of each wheel's radius), landing on
 *      every disturbance switch, the record filled inside the interval;
 *   6. the checks of the run: the controller state finite and within x_limit, the
 *      integrator's status, the speed, turn rate, heading error and applied torque
 *      within their bounds; the first that fails stops the run with its status and
 *      the sample it failed at (the caller words the error).
 *
 * The solution is every accepted step (an interval's end is the next one's start); the
 * controller's outputs are held per sample (one row of `width` doubles: tau applied, xc, nu_c,
 * the controller's own outputs, and with sensors the measurement the step was given).
 * No dynamic memory: the caller owns every buffer.
 */
#include <math.h>
#include <string.h>

#include "dcl_actuators.h"
#include "dcl_integrate.h"
#include "dcl_layout.h" /* DCL_NX: the plant's state (x, y, theta, v, omega, theta_r), DCL_NY:
                           its outputs (q_e, q_r), ... (dcl_sym/controllers/layout.py) */

#define NX DCL_NX
#define NY DCL_NY

/* ---- sensors ---------------------------------------------------------------------- */

typedef struct {
  double q_noise[DCL_NQ], nu_noise[DCL_NNU]; /* std deviations [m, m, rad], [m/s, rad/s] */
  int noisy, ticks, delay;        /* noise on?, encoder ticks per turn (0: none), samples */
  int timed;                      /* hand each measurement's own elapsed time (see below) */
  double R, r;                    /* the controller's model: half track, wheel radius [m] */
  double r_wheel[2];              /* its wheels' radii (left, right) [m] */
  double plant_R;                 /* the plant's half track [m] */
  double plant_r_wheel[2];        /* its wheels' radii (left, right) [m] */
  double phi[2];                  /* true wheel angles (left, right) [rad] */
  double counts[2];               /* encoder counts at the last sample */
  double t_last;                  /* time of the last measurement [s] */
  int has_last;                   /* a measurement was taken */
  long n;                         /* measurements so far */
  long capacity;                  /* of the history */
  double* history;                /* HISTORY per measurement: q, nu before the delay, the
                                     elapsed time */
} dcl_sensors;

#define HISTORY (DCL_N_MEASURED + 1)

static const dcl_field sensors_fields[] = {
    DCL_FIELD(dcl_sensors, q_noise),   DCL_FIELD(dcl_sensors, nu_noise),
    DCL_FIELD(dcl_sensors, noisy),     DCL_FIELD(dcl_sensors, ticks),
    DCL_FIELD(dcl_sensors, delay),     DCL_FIELD(dcl_sensors, timed),
    DCL_FIELD(dcl_sensors, R),         DCL_FIELD(dcl_sensors, r),
    DCL_FIELD(dcl_sensors, r_wheel),   DCL_FIELD(dcl_sensors, plant_R),
    DCL_FIELD(dcl_sensors, plant_r_wheel), DCL_FIELD(dcl_sensors, phi),
    DCL_FIELD(dcl_sensors, counts),    DCL_FIELD(dcl_sensors, t_last),
    DCL_FIELD(dcl_sensors, has_last),  DCL_FIELD(dcl_sensors, n),
    DCL_FIELD(dcl_sensors, capacity),  DCL_FIELD(dcl_sensors, history),
    DCL_FIELDS_END};

/* The size of dcl_sensors [bytes] and its fields, for the check of its ctypes twin
 * (dcl_fields.h). */
DCL_LAYOUT(dcl_sensors, sensors_fields)

/* nu from the change of the wheels' counts since the last measurement (0 at the first). */
static void encoders(dcl_sensors* s, double t, double* nu) {
  const double pi = 3.141592653589793;
  double resolution = 2 * pi / s->ticks, counts[2], speeds[2] = {0.0, 0.0};
  int i;
  for (i = 0; i < 2; ++i) {
    counts[i] = floor(s->phi[i] / resolution);
    if (s->has_last) speeds[i] = (counts[i] - s->counts[i]) * resolution / (t - s->t_last);
    /* each wheel's rim speed as a wheel of the model's radius r would turn for it
     * (r_wheel / r is 1 exactly for equal wheels) */
    speeds[i] *= s->r_wheel[i] / s->r;
    s->counts[i] = counts[i];
  }
  /* phi_dot_l = (v - R omega) / r, phi_dot_r = (v + R omega) / r */
  nu[0] = s->r * (speeds[0] + speeds[1]) / 2;
  nu[1] = s->r * (speeds[1] - speeds[0]) / (2 * s->R);
}

/* The measurement at t of the true plant state Y (q = Y[0:3], nu = Y[3:5]), with the
 * draws z (5 standard normals; unused without noise): writes into `given` the one of
 * measurement max(n - delay, 0), and as given[5] its elapsed time (since the measurement
 * before it; 0 at the first).  Returns DCL_FULL (and measures nothing) if the history is
 * full.
 *
 * The elapsed time goes with the measurement because a controller that integrates the
 * measured velocity (paper_robust's count integral) must weight each delayed speed by
 * the time its counts were taken over, not by the current period, or the integral stops
 * summing to the counts when the periods vary (timing jitter, overruns). */
int dcl_sensors_measure(dcl_sensors* s, double t, const double* Y, const double* z,
                        double* given) {
  double* m = s->history + HISTORY * s->n;
  long k;
  int i;
  if (s->n >= s->capacity) return DCL_FULL;
  for (i = 0; i < DCL_N_MEASURED; ++i) m[i] = Y[i];
  m[DCL_N_MEASURED] = s->has_last ? t - s->t_last : 0.0;
  if (s->ticks) encoders(s, t, m + DCL_MEASURED_NU);
  s->t_last = t;
  s->has_last = 1;
  if (s->noisy) {
    for (i = 0; i < DCL_NQ; ++i) m[i] = m[i] + s->q_noise[i] * z[i];
    for (i = 0; i < DCL_NNU; ++i)
      m[DCL_MEASURED_NU + i] = m[DCL_MEASURED_NU + i] + s->nu_noise[i] * z[DCL_MEASURED_NU + i];
  }
  k = s->n > s->delay ? s->n - s->delay : 0;
  ++s->n;
  for (i = 0; i < HISTORY; ++i) given[i] = s->history[HISTORY * k + i];
  return DCL_OK;
}

typedef struct {
  const double *t, *Y;
} solution_rows;

/* The trapezoid of v over rows i, i + 1 of the plant's solution. */
static double travel_term(const void* ctx, long i) {
  const solution_rows* rows = ctx;
  return (rows->t[i + 1] - rows->t[i]) * (rows->Y[(i + 1) * NX + DCL_Y_V] + rows->Y[i * NX + DCL_Y_V]) /
         2;
}

/* Integrate the true wheel angles over n >= 2 rows (t, Y) of the plant's solution: the
 * turn of the wheels exact (the change of theta), their mean travel the trapezoid of v. */
void dcl_sensors_advance(dcl_sensors* s, long n, const double* t, const double* Y) {
  solution_rows rows;
  double distance, turn = Y[(n - 1) * NX + DCL_Y_THETA] - Y[DCL_Y_THETA];
  rows.t = t;
  rows.Y = Y;
  distance = dcl_pairwise(travel_term, &rows, 0, n - 1); /* as np.sum, for the same counts */
  s->phi[0] += (distance - s->plant_R * turn) / s->plant_r_wheel[0];
  s->phi[1] += (distance + s->plant_R * turn) / s->plant_r_wheel[1];
}

/* ---- the controller step ---------------------------------------------------------- */

typedef int (*dcl_firmware_step)(const void* cfg, void* state, const void* in, void* out);

typedef struct {
  /* the generated step (q, nu, ref, xc, p, dt[, tau_max]) -> (tau, xc_new, q_e, nu_c,
   * *outputs) (arg[4] = p and arg[6] = tau_max set by the caller), or step.f = NULL */
  dcl_function step;
  int n_out;
  const int* sizes; /* of its outputs */
  /* the firmware step on its structs, or fw = NULL */
  dcl_firmware_step fw;
  const void* cfg;
  void* state;
  void* inp;
  void* out;
  int real_size;          /* bytes of its real: 4 (float) or 8 (double) */
  const long* in_offsets; /* bytes into *in of q, nu, ref, dt */
  int n_pieces;
  const long* pieces; /* the held row from its structs: (0: out, 1: state; byte offset;
                         count) each */
} dcl_controller;

static void put(void* base, long offset, int real_size, int n, const double* v) {
  int i;
  if (real_size == 4)
    for (i = 0; i < n; ++i) ((float*)((char*)base + offset))[i] = (float)v[i];
  else
    memcpy((char*)base + offset, v, sizeof(double) * n);
}

static void get(const void* base, long offset, int real_size, int n, double* v) {
  int i;
  if (real_size == 4)
    for (i = 0; i < n; ++i) v[i] = ((const float*)((const char*)base + offset))[i];
  else
    memcpy(v, (const char*)base + offset, sizeof(double) * n);
}

/* One step on (q, nu, ref, xc, dt): the row [tau, xc_new, nu_c, *outputs]. Returns the
 * generated function's status (DCL_FN_FAILED) or DCL_FIRMWARE with *fw_status. */
static int controller_step(const dcl_controller* c, const double* q, const double* nu,
                           const double* ref, const double* xc, double dt, double* row,
                           int* fw_status) {
  int i, at = 0;
  const dcl_function* f = &c->step;
  if (f->f) {
    f->arg[0] = q; f->arg[1] = nu; f->arg[2] = ref; f->arg[3] = xc; f->arg[5] = &dt;
    for (i = 0; i < c->n_out; ++i) { /* the row without q_e (output 2) */
      f->res[i] = i == 2 ? NULL : row + at;
      if (i != 2) at += c->sizes[i];
    }
    return f->f(f->arg, f->res, f->iw, f->w, 0) ? DCL_FN_FAILED : DCL_OK;
  }
  put(c->inp, c->in_offsets[0], c->real_size, DCL_NQ, q);
  put(c->inp, c->in_offsets[1], c->real_size, DCL_NNU, nu);
  put(c->inp, c->in_offsets[2], c->real_size, DCL_N_REF, ref);
  put(c->inp, c->in_offsets[3], c->real_size, 1, &dt);
  *fw_status = c->fw(c->cfg, c->state, c->inp, c->out);
  if (*fw_status) return DCL_FIRMWARE;
  for (i = 0; i < c->n_pieces; ++i) {
    const long* piece = c->pieces + 3 * i;
    get(piece[0] ? c->state : c->out, piece[1], c->real_size, (int)piece[2], row + at);
    at += (int)piece[2];
  }
  return DCL_OK;
}

/* ---- the loop --------------------------------------------------------------------- */

typedef struct {
  /* the plant (t, Y, tau, tau_d, p_plant) -> (Y_dot, [q_e, q_r]) (arg[4] = p_plant set
   * by the caller); the reference t -> signals (x_r, y_r, then the rates of ref) */
  dcl_function plant, reference;
  dcl_controller* controller;
  dcl_sensors* sensors; /* NULL: the step gets the truth */
  const double* noise;  /* DCL_NOISE_DRAWS standard normals per sample (noisy sensors) */
  int n_xc, width;      /* the controller state's size; the held row's */
  int method;
  double rtol, atol, h_max, h, x_limit;
  double bounds[4]; /* speed [m/s], turn rate [rad/s], heading error [rad], torque [N m] */
  dcl_actuators* actuators;
  long n_samples;         /* sample intervals */
  const double* samples;  /* n_samples + 1 instants (the timing stage's) */
  const char* skipped;    /* per sample: 1 if the step overran it (NULL: none) */
  long n_switches;        /* disturbance switches inside the run */
  const double* switches; /* their times, increasing */
  const double* tau_d;    /* (n_switches + 1) x 2: the disturbance between them */
  long n_rec;
  const double* t_rec;
  double* x_rec;
  double* y_rec;
  long cap; /* rows of t_sol, x_sol, y_sol */
  double* t_sol;
  double* x_sol;
  double* y_sol;
  double* held;     /* n_samples x width */
  long* sol_rows;   /* the solution's rows of each interval */
  long* rec_rows;   /* the record's */
  const double* y0; /* the plant's state at t = 0 */
  double* xc;       /* n_xc: the controller state at t = 0; on return the last */
  double* scratch;  /* DCL_WORK(NX, NY) + 2 n_switches + 64 doubles */
  /* on return */
  long n_sol, accepted; /* rows of the solution, accepted steps */
  long failed, first;   /* the sample it stopped at, the first row of its interval */
  int fw_status;
  double t_reached;
  double* x_end; /* NX: the plant's state where it stopped */
} dcl_sampled_run;

/* The run within its bounds over the n rows from `first`, under the applied torque. */
static int within_bounds(const dcl_sampled_run* run, long first, long n, const double* tau) {
  long i;
  const double* b = run->bounds;
  if (!(fabs(tau[0]) <= b[3]) || !(fabs(tau[1]) <= b[3])) return 0;
  for (i = first; i < first + n; ++i)
    if (!(fabs(run->x_sol[i * NX + DCL_Y_V]) <= b[0]) ||
        !(fabs(run->x_sol[i * NX + DCL_Y_OMEGA]) <= b[1]) ||
        !(fabs(run->y_sol[i * NY + DCL_Y_THETA_E]) <= b[2]))
      return 0;
  return 1;
}

/* The breaks t0 < switches < t1 and the disturbance between them; *seg: the segment of
 * the run t0 lies in, advanced past the switches taken. */
static int interval_breaks(const dcl_sampled_run* run, double t0, double t1, long* seg,
                           double* breaks, double* seg_u) {
  int n = 0;
  while (*seg < run->n_switches && run->switches[*seg] <= t0) ++*seg;
  breaks[0] = t0;
  for (;;) {
    seg_u[2 * n] = run->tau_d[2 * *seg];
    seg_u[2 * n + 1] = run->tau_d[2 * *seg + 1];
    ++n;
    if (*seg < run->n_switches && run->switches[*seg] < t1) {
      breaks[n] = run->switches[(*seg)++];
    } else {
      breaks[n] = t1;
      return n;
    }
  }
}

#define RUN(f) DCL_FIELD(dcl_sampled_run, f)
static const dcl_field sampled_run_fields[] = {
    RUN(plant),      RUN(reference),  RUN(controller), RUN(sensors),   RUN(noise),
    RUN(n_xc),       RUN(width),      RUN(method),     RUN(rtol),      RUN(atol),
    RUN(h_max),      RUN(h),          RUN(x_limit),    RUN(bounds),    RUN(actuators),
    RUN(n_samples),  RUN(samples),    RUN(skipped),    RUN(n_switches),
    RUN(switches),   RUN(tau_d),      RUN(n_rec),      RUN(t_rec),     RUN(x_rec),
    RUN(y_rec),      RUN(cap),        RUN(t_sol),      RUN(x_sol),     RUN(y_sol),
    RUN(held),       RUN(sol_rows),   RUN(rec_rows),   RUN(y0),        RUN(xc),
    RUN(scratch),    RUN(n_sol),      RUN(accepted),   RUN(failed),    RUN(first),
    RUN(fw_status),  RUN(t_reached),  RUN(x_end),      DCL_FIELDS_END};
#undef RUN
#define CONTROLLER(f) DCL_FIELD(dcl_controller, f)
static const dcl_field controller_fields[] = {
    CONTROLLER(step),      CONTROLLER(n_out),      CONTROLLER(sizes),    CONTROLLER(fw),
    CONTROLLER(cfg),       CONTROLLER(state),      CONTROLLER(inp),      CONTROLLER(out),
    CONTROLLER(real_size), CONTROLLER(in_offsets), CONTROLLER(n_pieces), CONTROLLER(pieces),
    DCL_FIELDS_END};
#undef CONTROLLER

/* The sizes of the loop's structs [bytes] and their fields, for the check of their
 * ctypes twins (dcl_fields.h). */
DCL_LAYOUT(dcl_sampled_run, sampled_run_fields)
DCL_LAYOUT(dcl_controller, controller_fields)

/* The chain up to the controller step at sample k (t0): the reference, the sensors, the
 * step (handed the time since the last step, *last, or the measurement's own elapsed
 * time); its row into `held`, its torque into `command`.  Returns DCL_OK or the status. */
static int sample_step(dcl_sampled_run* run, long k, double t0, const double* Y,
                       double* last, double* held, double* command) {
  double q[DCL_NQ], nu[DCL_NNU], ref[DCL_N_REF], signals[16], given[HISTORY];
  int i, status;
  run->reference.arg[0] = &t0;
  run->reference.res[0] = signals;
  if (run->reference.f(run->reference.arg, run->reference.res, run->reference.iw,
                       run->reference.w, 0))
    return DCL_FN_FAILED;
  /* x_r, y_r, the continuous heading, the rates (the layout of reference_input) */
  for (i = 0; i < DCL_REF_THETA_R; ++i) ref[i] = signals[i];
  ref[DCL_REF_THETA_R] = Y[DCL_Y_THETA_R];
  for (i = 0; i < DCL_N_RATES; ++i) ref[DCL_REF_RATES + i] = signals[DCL_SIGNAL_RATES + i];
  if (run->sensors) {
    if (dcl_sensors_measure(run->sensors, t0, Y,
                            run->noise ? run->noise + DCL_NOISE_DRAWS * k : NULL, given))
      return DCL_FN_FAILED;
    memcpy(q, given, sizeof q);
    memcpy(nu, given + DCL_MEASURED_NU, sizeof nu);
    memcpy(held + run->width - DCL_N_MEASURED, given, sizeof(double) * DCL_N_MEASURED);
  } else {
    memcpy(q, Y, sizeof q);
    memcpy(nu, Y + 3, sizeof nu);
  }
  status = controller_step(run->controller, q, nu, ref, run->xc,
                           run->sensors && run->sensors->timed ? given[DCL_N_MEASURED]
                                                               : t0 - *last,
                           held, &run->fw_status);
  if (status) return status;
  memcpy(run->xc, held + DCL_HELD_XC, sizeof(double) * run->n_xc);
  memcpy(command, held, sizeof(double) * 2);
  *last = t0;
  return DCL_OK;
}

/* Run the sampled loop (see the file comment); returns DCL_OK or the status it stopped
 * with (run->failed: the sample). */
int dcl_sampled(dcl_sampled_run* run) {
  double Y[NX], command[2] = {0.0, 0.0}, tau[2], t_reached, h_next;
  double *work = run->scratch, *breaks = work + DCL_WORK(NX, NY);
  double* seg_u = breaks + run->n_switches + 2;
  double h = run->h, last = 0.0;
  long k, seg = 0, rec = 0, row = 0, counts[4];
  int status;
  memcpy(Y, run->y0, sizeof Y);
  run->accepted = 0;
  run->plant.arg[2] = tau;
  for (k = 0; k < run->n_samples; ++k) {
    double t0 = run->samples[k], t1 = run->samples[k + 1], *held = run->held + k * run->width;
    long rec_end = rec;
    int n_seg;
    run->failed = k;
    run->first = row;
    run->t_reached = t0;
    if (k > 0 && run->skipped && run->skipped[k]) /* an overrun: no step, the row and */
      memcpy(held, held - run->width, sizeof(double) * run->width); /* the command held */
    else if ((status = sample_step(run, k, t0, Y, &last, held, command)))
      return status;
    dcl_actuators_apply(run->actuators, k ? t0 - run->samples[k - 1] : 0.0, t1 - t0, command,
                        tau);
    memcpy(held, tau, sizeof tau); /* the row holds the torque the wheels get */
    n_seg = interval_breaks(run, t0, t1, &seg, breaks, seg_u);
    if (k == run->n_samples - 1) rec_end = run->n_rec;
    else while (rec_end < run->n_rec && run->t_rec[rec_end] < t1) ++rec_end;
    if (!dcl_within(run->n_xc, run->xc, run->x_limit)) return DCL_STATE_DIVERGED;
    status = dcl_integrate(run->plant.f, run->plant.arg, run->plant.res, run->plant.iw,
                           run->plant.w, NX, NY, DCL_NQ, DCL_NNU, run->method, run->rtol, run->atol,
                           run->h_max, h, &h_next, 1, run->x_limit, Y, n_seg, breaks, seg_u,
                           rec_end - rec, run->t_rec + rec, run->x_rec + rec * NX,
                           run->y_rec ? run->y_rec + rec * NY : NULL, run->cap - row,
                           run->t_sol + row, run->x_sol + row * NX, run->y_sol + row * NY,
                           counts, &t_reached, run->x_end, work);
    run->n_sol = row + counts[0];
    if (status) {
      run->t_reached = t_reached;
      return status;
    }
    if (!within_bounds(run, row, counts[0], tau)) return DCL_OUT_OF_BOUNDS;
    if (run->method == DCL_DOPRI5) h = h_next;
    run->accepted += counts[1];
    if (run->sensors)
      dcl_sensors_advance(run->sensors, counts[0], run->t_sol + row, run->x_sol + row * NX);
    /* the interval's end is the next one's start */
    run->sol_rows[k] = k == run->n_samples - 1 ? counts[0] : counts[0] - 1;
    run->rec_rows[k] = rec_end - rec;
    row += run->sol_rows[k];
    rec = rec_end;
    memcpy(Y, run->x_end, sizeof Y);
  }
  run->t_reached = run->samples[run->n_samples];
  return DCL_OK;
}

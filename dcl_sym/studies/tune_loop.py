"""The gradient refinement of ``dcl-sym tune``: the sampled closed loop as a CasADi
function of the gains, differentiated by AD and minimized by IPOPT (``nlpsol``).

**One sample** (:func:`sample_map`) is what the simulator's sampled loop does, from the
same pieces: the measurement (the plant's posture and velocity plus a noise draw,
``delay`` samples old through a buffer), the generated controller step
(:func:`dcl_sym.controllers.closed_loop.controller_step_function`, under the anti-windup
rule when the controller has integrators), the torque clipped, through the motors'
first-order lag (exact for the command held, as ``dcl_actuators.c``) and held while the
plant (its own parameters) moves by RK4
(:func:`dcl_sym.controllers.closed_loop.plant_rk4_step`), and the running sums of the
soft cost.  The timing stage is the simulator's: the sample instants of
:func:`dcl_sym.sim.timeline.sample_times` (the jitter's draws), the overrun samples of
:func:`dcl_sym.sim.timing.skipped` (the command and controller state held, the next
step handed the time since the last one).  The encoders' quantization, which AD
cannot pass, enters as the white noise of the same variance (one tick of each wheel's
count, differenced: a triangular error of variance 1/6 tick^2 per sample).
:func:`surrogate_cost` folds it over the horizon (``mapaccum``: one loop, not unrolled).

**The problem** (:func:`refine`): over the log-gains within their bounds, minimize the
worst case smoothed, (sum_i J_i^8)^(1/8) over the plants of the set, J_i the soft
cost of :class:`dcl_sym.studies.tune_spec.Requirements` on the surrogate run of plant i
plus :data:`LIMIT_WEIGHT` times the square of its share of time at the torque limit
above the requirement's (each sample counted smoothly, by its demand's excess over the
limit: the surrogate of the at-the-limit requirement).  IPOPT with a limited-memory
Hessian; the exact gradient of each J_i by AD through the fold.  IPOPT's last iterate
is kept only if its worst cost is below the start's; and it is a candidate only:
``dcl-sym tune`` keeps it if the full runs and the margins accept it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import cache

import casadi as ca
import numpy as np

from ..controllers import Controller
from ..controllers.closed_loop import (
    ClosedLoop,
    controller_step_function,
    plant_rk4_step,
    plant_state,
    reference_function,
    reference_input,
)
from ..controllers.layout import MEASUREMENT, PLANT_PARAMS, PLANT_STATE, SIGNALS, Block, Layout
from ..core.reference import REFERENCES
from ..sim.limits import scenario_params
from ..sim.scenario import Scenario
from ..sim.simulator import initial_state
from ..sim.timeline import disturbance, sample_times
from ..sim.timing import skipped
from .tune_spec import Requirements

__all__ = ["LIMIT_WEIGHT", "SAMPLE_INPUTS", "Refinement", "measurement_noise", "refine",
           "sample_map", "surrogate_cost", "surrogate_state"]

#: Weight of the squared excess of the surrogate's share of time at the torque limit over
#: the requirement's.
LIMIT_WEIGHT = 10.0
#: The demand above the limit at which the surrogate counts half of a sample as at the
#: limit, as a share of the limit (the smooth indicator excess / (excess + this)).
_AT_LIMIT = 0.05
#: Smoothing of |delta tau| in the surrogate's total variation [N m].
_TV_SMOOTH = 1e-4
#: The order of the norm that smooths the worst case (even).
_NORM = 8


def surrogate_state(controller: Controller, delay: int) -> Layout:
    """The surrogate loop's state S: the plant's state Y
    (:data:`~dcl_sym.controllers.layout.PLANT_STATE`), the controller's state, the torque
    applied over the last sample, the command held (an overrun keeps it), the motors'
    lagged torque, the ``delay`` last measurements (latest first) and the running
    sums."""
    return Layout("surrogate loop state", (
        *PLANT_STATE.blocks, Block("xc", controller.state_names, tuple(u for _, u in
                                                                       controller.state)),
        Block("tau_last", ("tau_l", "tau_r"), ("N m", "N m")),
        Block("tau_cmd", ("tau_cmd_l", "tau_cmd_r"), ("N m", "N m")),
        Block("tau_a", ("tau_a_l", "tau_a_r"), ("N m", "N m")),
        Block("buffer", tuple(f"{c}_{k}" for k in range(1, delay + 1)
                              for c in MEASUREMENT.names),
              MEASUREMENT.units * delay),
        Block("sums", ("position", "variation", "effort", "at_limit"),
              ("m^2 s", "N m", "N^2 m^2 s", "s"))))


#: One sample's inputs w: the time, the interval to the next sample (the timing's
#: jitter), the time since the step last ran (its dt: 0 at the first) and whether it runs
#: (0: it overran, the command held), the measurement's noise, the disturbance, and
#: whether the transient is over (1) or not (0).
SAMPLE_INPUTS = Layout("surrogate sample inputs", (
    Block("t", ("t",), ("s",)),
    Block("h", ("h",), ("s",)),
    Block("dt", ("dt",), ("s",)),
    Block("runs", ("runs",), ("1",)),
    Block("noise", MEASUREMENT.names, MEASUREMENT.units),
    Block("tau_d", ("tau_dl", "tau_dr"), ("N m", "N m")),
    Block("after", ("after",), ("1",))))


@cache
def sample_map(controller: Controller, reference: str, delay: int, substeps: int
               ) -> ca.Function:
    """One sample of the surrogate loop: (S, w, P) -> S_next.

    S (:func:`surrogate_state`); w (:data:`SAMPLE_INPUTS`); P = [p, p_plant
    (:data:`~dcl_sym.controllers.layout.PLANT_PARAMS`), lag] (lag: the motors' time
    constant [s], 0: none).
    """
    n_p = len(controller.param_names)
    layout = surrogate_state(controller, delay)
    S = ca.SX.sym("S", layout.width)
    w = ca.SX.sym("w", SAMPLE_INPUTS.width)
    P = ca.SX.sym("P", n_p + PLANT_PARAMS.width + 1)
    Y, xc = S[layout.through("q", "theta_r")], S[layout["xc"]]
    tau_last, buffer, sums = S[layout["tau_last"]], S[layout["buffer"]], S[layout["sums"]]
    tau_cmd, tau_a = S[layout["tau_cmd"]], S[layout["tau_a"]]
    t, noise = w[SAMPLE_INPUTS["t"]], w[SAMPLE_INPUTS["noise"]]
    h, dt_step, runs = (w[SAMPLE_INPUTS[n]] for n in ("h", "dt", "runs"))
    tau_d, after = w[SAMPLE_INPUTS["tau_d"]], w[SAMPLE_INPUTS["after"]]
    p, p_plant = P[:n_p], P[n_p:n_p + PLANT_PARAMS.width]
    lag = P[n_p + PLANT_PARAMS.width]
    measured = Y[PLANT_STATE.through("q", "nu")] + noise
    used = buffer[MEASUREMENT.width * (delay - 1):] if delay else measured
    signals = reference_function(REFERENCES[reference])(t)
    ref = reference_input(signals, Y[PLANT_STATE["theta_r"]])
    limits = p_plant[PLANT_PARAMS["tau_max"]]
    args = [used[MEASUREMENT["q"]], used[MEASUREMENT["nu"]], ref, xc, p, dt_step]
    if ClosedLoop.applies_limits(controller):
        args.append(limits)
    tau_new, xc_stepped = controller_step_function(controller, limited=True)(*args)[0:2]
    # an overrun skips the step: the command and the controller state held
    tau = ca.if_else(runs > 0.5, tau_new, tau_cmd)
    xc_new = ca.if_else(runs > 0.5, xc_stepped, xc)
    clipped = ca.fmin(ca.fmax(tau, -limits), limits)
    # the motors' first-order lag, exact for the command held (dcl_actuators.c): the
    # interval gets the lag's mean, the lag moves to its value at the end
    decay = ca.if_else(lag > 0, ca.exp(-h / ca.fmax(lag, 1e-300)), 0)
    mean = ca.if_else(lag > 0, lag / h * (1 - decay), 0)
    applied = clipped + (tau_a - clipped) * mean
    tau_a_next = clipped + (tau_a - clipped) * decay
    plant = plant_rk4_step(REFERENCES[reference])
    Y_next, dt = Y, h / substeps
    for k in range(substeps):  # the torque held (zero-order hold), saturated by the plant
        Y_next = plant(t + k * dt, Y_next, applied, tau_d, p_plant, dt)
    change = applied - tau_last
    excess = ca.fmax(ca.fabs(tau) - limits, 0)
    at_limit = ca.mmax(excess / (excess + _AT_LIMIT * limits))  # 0/inf = 0: no limit
    position = ca.sumsqr(ca.vertcat(*(Y[PLANT_STATE.index(c)] for c in ("x", "y")))
                         - signals[SIGNALS["p_r"]])
    sums_next = sums + ca.vertcat(
        after * position * h, ca.sum1(ca.sqrt(change ** 2 + _TV_SMOOTH ** 2)),
        ca.sumsqr(applied) * h, at_limit * h)
    shifted = ca.vertcat(measured, buffer)[:MEASUREMENT.width * delay]
    return ca.Function(f"tune_sample_{controller.name}_{delay}", [S, w, P],
                       [ca.vertcat(Y_next, xc_new, applied, tau, tau_a_next, shifted,
                                   sums_next)],
                       ["S", "w", "P"], ["S_next"])


def measurement_noise(scenario: Scenario, count: int, seed: int) -> np.ndarray:
    """(count, 5) draws of the measurement noise [m, m, rad, m/s, rad/s]: the sensors'
    noise, and the encoders' quantization as white noise of its variance (see the module
    doc); zero for ideal sensors."""
    sensors, robot = scenario.sensors, scenario.robot
    sigma = np.array([*sensors.q_noise, *sensors.nu_noise])
    if sensors.encoder_ticks:
        wheel = robot.r * 2 * math.pi / sensors.encoder_ticks * scenario.controller_rate \
            / math.sqrt(6.0)  # m/s, per wheel: a difference of two counts
        quantized = np.array([wheel / math.sqrt(2.0), wheel / (math.sqrt(2.0) * robot.R)])
        sigma[3:5] = np.hypot(sigma[3:5], quantized)
    return np.random.default_rng(seed).standard_normal((count, 5)) * sigma


@dataclass(frozen=True)
class _Run:
    """The fixed inputs of one plant's surrogate run."""

    S0: np.ndarray
    W: np.ndarray
    P_fixed: np.ndarray
    delay: int
    samples: int
    horizon: float


def _setup(scenario: Scenario, horizon: float, requirements: Requirements, seed: int
           ) -> _Run:
    instants = sample_times(replace(scenario, T=min(horizon, scenario.T)))
    times, h = instants[:-1], np.diff(instants)
    count = len(times)
    skips = skipped(scenario.timing, count)
    runs = np.ones(count) if skips is None else (~skips).astype(float)
    runs[0] = 1.0
    last = np.maximum.accumulate(np.where(runs > 0, np.arange(count), 0))
    previous = np.concatenate([[0], last[:-1]])  # the last sample the step ran at, before
    dt = np.where(np.arange(count) > 0, times - times[previous], 0.0)
    delay = scenario.sensors.delay
    Y0, xc0 = plant_state(scenario.descriptor, initial_state(scenario))
    layout = surrogate_state(scenario.descriptor, delay)
    S0 = np.zeros(layout.width)
    S0[layout.through("q", "theta_r")], S0[layout["xc"]] = Y0, xc0
    S0[layout["buffer"]] = np.tile(Y0[PLANT_STATE.through("q", "nu")], delay)
    W = np.column_stack([times, h, dt, runs, measurement_noise(scenario, count, seed),
                         disturbance(scenario, times),
                         (times >= requirements.transient).astype(float)]).T
    p, p_plant = scenario_params(scenario)
    return _Run(S0, W, np.concatenate([p_plant, [scenario.actuators.lag]]), delay, count,
                float(instants[-1]))


def surrogate_cost(scenario: Scenario, p: ca.MX, requirements: Requirements,
                   horizon: float, seed: int = 0, substeps: int = 1) -> ca.MX:
    """The soft cost of ``scenario``'s surrogate run over ``horizon`` [s] with the
    parameter vector ``p`` (symbolic or numeric; layout of
    :meth:`dcl_sym.controllers.Controller.param_vector`), with the limit penalty (see
    the module doc)."""
    run = _setup(scenario, horizon, requirements, seed)
    step = sample_map(scenario.descriptor, scenario.reference, run.delay, substeps)
    fold = step.mapaccum("tune_fold", run.samples)
    P = ca.vertcat(p, run.P_fixed)
    S = fold(run.S0, run.W, ca.repmat(P, 1, run.samples))[:, -1]
    sums = S[surrogate_state(scenario.descriptor, run.delay)["sums"]]
    window = max(run.horizon - requirements.transient, 1.0 / scenario.controller_rate)
    rms = ca.sqrt(sums[0] / window + 1e-12)
    excess = ca.fmax(sums[3] / run.horizon - requirements.limit_fraction, 0)
    return (requirements.rms_weight * rms
            + requirements.variation_weight * sums[1] / run.horizon
            + requirements.effort_weight * sums[2] + LIMIT_WEIGHT * excess ** 2)


@dataclass(frozen=True)
class Refinement:
    """What IPOPT found.

    Parameters
    ----------
    gains : dict of str to float
        The refined values of the tuned gains.
    status : str
        IPOPT's return status (e.g. "Solve_Succeeded", "Maximum_Iterations_Exceeded").
    iterations : int
        Its iterations.
    start_cost, cost : float
        The surrogate's worst cost at the start and at the result.
    seconds : float
        Wall time [s].
    """

    gains: dict
    status: str
    iterations: int
    start_cost: float
    cost: float
    seconds: float


def refine(plants: list[Scenario], start: dict, bounds: dict, requirements: Requirements,
           horizon: float, iterations: int, seed: int = 0) -> Refinement:
    """Minimize the worst surrogate cost over ``plants`` from the gains ``start``.

    Parameters
    ----------
    plants : list of Scenario
        The plant set (each with the gains of ``start`` for the fixed gains).
    start : dict of str to float
        The tuned gains' starting values, within ``bounds``.
    bounds : dict of str to (float, float)
        The tuned gains' bounds.
    requirements : Requirements
        The soft cost's weights and the transient.
    horizon : float
        The surrogate's horizon [s].
    iterations : int
        IPOPT's iteration budget, >= 1.
    seed : int
        Seed of the noise draws (one per plant, seed + its index).

    Returns
    -------
    Refinement
    """
    began = time.perf_counter()
    names = list(start)
    x = ca.MX.sym("log_gains", len(names))
    costs = []
    for k, plant in enumerate(plants):
        descriptor = plant.descriptor
        fixed = descriptor.param_vector(plant.robot, plant.gains)
        entries = [ca.MX(float(v)) for v in fixed]
        for j, name in enumerate(names):
            entries[5 + descriptor.gain_names.index(name)] = ca.exp(x[j])
        costs.append(surrogate_cost(plant, ca.vertcat(*entries), requirements, horizon,
                                    seed + k))
    g = ca.vertcat(*costs)
    worst = ca.Function("worst", [x], [ca.mmax(g)])
    x0 = np.log([start[n] for n in names])
    start_cost = float(worst(x0))
    # the worst case smoothed: the p-norm of the costs (>= max / n^(1/p), -> max)
    smooth = ca.norm_2(ca.vertcat(*(c ** (_NORM // 2) for c in costs))) ** (2 / _NORM)
    solver = ca.nlpsol("tune", "ipopt", {"x": x, "f": smooth}, {
        "ipopt.max_iter": iterations, "ipopt.print_level": 0, "print_time": False,
        "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-6,
        "ipopt.acceptable_tol": 1e-4, "ipopt.sb": "yes"})
    low = np.log([bounds[n][0] for n in names])
    high = np.log([bounds[n][1] for n in names])
    found = solver(x0=x0, lbx=low, ubx=high)
    stats = solver.stats()
    x_best = np.clip(np.array(found["x"]).ravel(), low, high)
    if not float(worst(x_best)) < start_cost:  # IPOPT's last iterate, not better
        x_best = x0
    return Refinement({n: float(v) for n, v in zip(names, np.exp(x_best), strict=True)},
                      str(stats.get("return_status")), int(stats.get("iter_count", 0)),
                      start_cost, float(worst(x_best)), time.perf_counter() - began)

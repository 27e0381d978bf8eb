"""The gradient refinement of ``dcl-sym tune``: the sampled closed loop as a CasADi
function of the gains, differentiated by AD and minimized by IPOPT (``nlpsol``).

**One sample** (:func:`sample_map`) is what the simulator's sampled loop does, from the
same pieces: the measurement (the plant's posture and velocity plus a noise draw,
``delay`` samples old through a buffer), the generated controller step
(:func:`dcl_sym.controllers.closed_loop.controller_step_function`, under the anti-windup
rule when the controller has integrators), the torque held and saturated while the plant
(its own parameters) moves by RK4
(:func:`dcl_sym.controllers.closed_loop.plant_rk4_step`), and the running sums of the
soft cost.  The encoders' quantization, which AD cannot pass, enters as the white noise
of the same variance (one tick of each wheel's count, differenced: a triangular error of
variance 1/6 tick^2 per sample).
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
from dataclasses import dataclass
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
from ..sim.timeline import disturbance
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
    applied at the last sample, the ``delay`` last measurements (latest first) and the
    running sums."""
    return Layout("surrogate loop state", (
        *PLANT_STATE.blocks, Block("xc", controller.state_names, tuple(u for _, u in
                                                                       controller.state)),
        Block("tau_last", ("tau_l", "tau_r"), ("N m", "N m")),
        Block("buffer", tuple(f"{c}_{k}" for k in range(1, delay + 1)
                              for c in MEASUREMENT.names),
              MEASUREMENT.units * delay),
        Block("sums", ("position", "variation", "effort", "at_limit"),
              ("m^2 s", "N m", "N^2 m^2 s", "s"))))


#: One sample's inputs w: the time, the measurement's noise, the disturbance, and whether
#: the transient is over (1) or not (0).
SAMPLE_INPUTS = Layout("surrogate sample inputs", (
    Block("t", ("t",), ("s",)),
    Block("noise", MEASUREMENT.names, MEASUREMENT.units),
    Block("tau_d", ("tau_dl", "tau_dr"), ("N m", "N m")),
    Block("after", ("after",), ("1",))))


@cache
def sample_map(controller: Controller, reference: str, delay: int, substeps: int
               ) -> ca.Function:
    """One sample of the surrogate loop: (S, w, P) -> S_next.

    S (:func:`surrogate_state`); w (:data:`SAMPLE_INPUTS`); P = [p, p_plant
    (:data:`~dcl_sym.controllers.layout.PLANT_PARAMS`), h].
    """
    n_p = len(controller.param_names)
    layout = surrogate_state(controller, delay)
    S = ca.SX.sym("S", layout.width)
    w = ca.SX.sym("w", SAMPLE_INPUTS.width)
    P = ca.SX.sym("P", n_p + PLANT_PARAMS.width + 1)
    Y, xc = S[layout.through("q", "theta_r")], S[layout["xc"]]
    tau_last, buffer, sums = S[layout["tau_last"]], S[layout["buffer"]], S[layout["sums"]]
    t, noise = w[SAMPLE_INPUTS["t"]], w[SAMPLE_INPUTS["noise"]]
    tau_d, after = w[SAMPLE_INPUTS["tau_d"]], w[SAMPLE_INPUTS["after"]]
    p, p_plant, h = P[:n_p], P[n_p:n_p + PLANT_PARAMS.width], P[n_p + PLANT_PARAMS.width]
    measured = Y[PLANT_STATE.through("q", "nu")] + noise
    used = buffer[MEASUREMENT.width * (delay - 1):] if delay else measured
    signals = reference_function(REFERENCES[reference])(t)
    ref = reference_input(signals, Y[PLANT_STATE["theta_r"]])
    limits = p_plant[PLANT_PARAMS["tau_max"]]
    args = [used[MEASUREMENT["q"]], used[MEASUREMENT["nu"]], ref, xc, p, h]
    if ClosedLoop.applies_limits(controller):
        args.append(limits)
    tau, xc_new = controller_step_function(controller, limited=True)(*args)[0:2]
    plant = plant_rk4_step(REFERENCES[reference])
    Y_next, dt = Y, h / substeps
    for k in range(substeps):  # the torque held (zero-order hold), saturated by the plant
        Y_next = plant(t + k * dt, Y_next, tau, tau_d, p_plant, dt)
    applied = ca.fmin(ca.fmax(tau, -limits), limits)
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
                       [ca.vertcat(Y_next, xc_new, applied, shifted, sums_next)],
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
    h = 1.0 / scenario.controller_rate
    count = max(1, int(round(horizon / h)))
    times = np.arange(count) * h
    delay = scenario.sensors.delay
    Y0, xc0 = plant_state(scenario.descriptor, initial_state(scenario))
    layout = surrogate_state(scenario.descriptor, delay)
    S0 = np.zeros(layout.width)
    S0[layout.through("q", "theta_r")], S0[layout["xc"]] = Y0, xc0
    S0[layout["buffer"]] = np.tile(Y0[PLANT_STATE.through("q", "nu")], delay)
    W = np.column_stack([times, measurement_noise(scenario, count, seed),
                         disturbance(scenario, times),
                         (times >= requirements.transient).astype(float)]).T
    p, p_plant = scenario_params(scenario)
    return _Run(S0, W, np.concatenate([p_plant, [h]]), delay, count, count * h)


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

"""Closed-loop simulation of a scenario with the compiled generated functions.

The stepping loop runs in C (``dcl_sym/codegen/csrc/dcl_integrate.c``, through
:class:`dcl_sym.runtime.Integrator`) on the generated system function, which gives the
rate and the recorded outputs in one call:

- continuous-time controller: the closed loop, by adaptive Dormand-Prince 5(4)
  (``method = "dopri5"``, the default) or fixed-step RK4 (``"rk4"``), landing exactly
  on every disturbance switch;
- sampled controller (``controller_rate > 0``): the embeddable controller step at each
  sample instant k / rate, the torque held (zero-order hold) while the plant is
  integrated by the same loop up to the next sample.  The step is the generated CasADi
  step, or (``[controller] firmware = "f32" | "f64"``) the shipped firmware step itself
  (:class:`dcl_sym.firmware.FirmwareController`: limits, anti-windup, heading unwrap,
  guards; a non-OK status stops the run).  It is given what the sensors measure
  (:class:`dcl_sym.scenario.Sensors`: noise, quantized encoders, a delay); with
  non-ideal sensors the measurements it got are recorded as the outputs ``q_meas`` and
  ``nu_meas``.

A run has two views (:class:`SimulationResult`): the **solution** (every accepted step
of the integrator, with the torque and errors at each), from which every metric is
computed, and the **record** the user asked for (``record_dt``: a uniform grid plus
every disturbance switch, filled from the dense output).  :func:`reference_run` is a
tight CVODES run on the symbolic right-hand side for accuracy checks.

A run that diverges (a non-finite or exploding state) stops with
:class:`SimulationError` naming the time; nothing is written for it.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from functools import cache, lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.firmware import STATUS, Status
from ..codegen.library import SIMULATION_SOURCES, compile_library, generate
from ..controllers import ROBOT_NAMES
from ..controllers.closed_loop import PLANT_STATE_NAMES, closed_loop_rhs, output_layout, state_names
from ..core.reference import REFERENCES, reference_signals
from ..core.tracking import inverse_error_transform
from ..errors import ScenarioError, SimulationError
from ..fileio import atomic_write_bytes, atomic_write_text
from ..runtime.compiled import DIVERGED, FN_FAILED, STEP_UNDERFLOW, CompiledFunction, Integrator
from ..runtime.firmware import FirmwareController
from .metrics import METRIC_UNITS, compute_metrics
from .scenario import Scenario

__all__ = [
    "OUTPUT_FORMATS",
    "check_memory",
    "memory_estimate",
    "SimulationError",
    "SimulationResult",
    "Simulator",
    "initial_state",
    "record_times",
    "disturbance",
    "scenario_params",
    "reference_run",
]

#: A state component beyond this magnitude counts as diverged.
DIVERGED_LIMIT = 1e8
#: Solution samples per accepted step of the continuous run: the step end (state and
#: outputs) and SAMPLES_PER_STEP - 1 dense states inside, which resolve the observer's
#: fast transient for its metrics (overshoot, convergence) at no evaluation cost.
SAMPLES_PER_STEP = 4
#: File formats of :meth:`SimulationResult.save`, by extension.
OUTPUT_FORMATS = (".npz", ".csv")
#: The measurements a sampled run with non-ideal sensors records (held over each
#: sample interval, like the torque): what the controller step was given.
MEASUREMENT_UNITS = {"q_meas": ("m", "m", "rad"), "nu_meas": ("m/s", "rad/s")}



def scenario_params(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The controller's parameter vector p (its robot model, then its gains) and the
    plant's p_plant (7: the simulated robot, then each wheel's torque limit)."""
    p = scenario.descriptor.param_vector(scenario.robot, scenario.gains)
    plant = [getattr(scenario.plant_params, n) for n in ROBOT_NAMES]
    return p, np.array([*plant, *scenario.tau_max])


def disturbance(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """tau_d at the given times, (N, 2)."""
    return np.column_stack([scenario.left.at(times), scenario.right.at(times)])


def _switches(scenario: Scenario, start: float, end: float) -> list[float]:
    """Disturbance switch times strictly inside (start, end), sorted."""
    times = scenario.left.switch_times() | scenario.right.switch_times()
    return sorted(b for b in times if start < b < end)


def _segments(scenario: Scenario, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints start < switches < end and the disturbance on each segment."""
    breaks = np.array([start, *_switches(scenario, start, end), end])
    return breaks, disturbance(scenario, (breaks[:-1] + breaks[1:]) / 2)


def record_times(scenario: Scenario) -> np.ndarray:
    """The record grid: t = k record_dt in [0, T], every disturbance switch, and T."""
    dt = scenario.record_dt
    grid = np.arange(math.floor(scenario.T / dt * (1 + 1e-12)) + 1) * dt
    grid = grid[grid <= scenario.T]
    return np.unique(np.concatenate([grid, _switches(scenario, 0.0, scenario.T),
                                     [scenario.T]]))


@cache
def _reference_start(reference: str) -> np.ndarray:
    t, signals = reference_signals(REFERENCES[reference])
    return np.array(ca.Function("r", [t], [signals])(0.0)).ravel()


def initial_state(scenario: Scenario) -> np.ndarray:
    """X(0): the posture from q_e(0) by inverting the error transform at t = 0 with
    theta(0) = theta_r(0) - theta_e(0); nu(0); the controller state 0 (for the paper's
    controller int_e_nu(0) = 0, tau_hat_d(0) = 0)."""
    q_r0, q0 = _initial_posture(scenario.reference, scenario.q_e0)
    return np.concatenate([q0, scenario.nu0, np.zeros(len(scenario.descriptor.state)),
                           [q_r0[2]]])


@lru_cache(maxsize=64)
def _initial_posture(reference: str, q_e0: tuple) -> tuple[np.ndarray, np.ndarray]:
    r0 = _reference_start(reference)
    q_r0 = np.array([r0[0], r0[1], r0[8]])
    return q_r0, np.array(inverse_error_transform(ca.DM(q_r0), ca.DM(q_e0))).ravel()


#: Columns of the CSV record that every run has: (array, component names, units).
_CSV_COLUMNS = (
    ("q", ("x", "y", "theta"), ("m", "m", "rad")),
    ("q_r", ("x_r", "y_r", "theta_r"), ("m", "m", "rad")),
    ("q_e", ("x_e", "y_e", "theta_e"), ("m", "m", "rad")),
    ("nu", ("v", "omega"), ("m/s", "rad/s")),
    ("nu_c", ("v_c", "omega_c"), ("m/s", "rad/s")),
    ("tau", ("tau_l", "tau_r"), ("N m", "N m")),
    ("tau_d", ("tau_dl", "tau_dr"), ("N m", "N m")),
)


@dataclass
class SimulationResult:
    """A run: the record (the arrays below) and its metrics.

    Arrays: ``t`` (N,) [s], ``q`` (N, 3) [x m, y m, theta rad], ``q_r`` (N, 3),
    ``q_e`` (N, 3), ``nu`` (N, 2) [v m/s, omega rad/s], ``nu_c`` (N, 2), ``tau`` (N, 2)
    [N m], ``tau_d`` (N, 2) [N m], ``xc`` (N, n) the controller state (its names and
    units in ``scenario.descriptor.state``), and ``outputs``, the controller's own
    recorded signals by name (e.g. the paper's sliding variable ``s``, (N, 2)).
    ``solution`` is the same at the integrator's own resolution (every accepted step),
    from which ``metrics`` are computed; None for a record read back from a file.

    Parameters
    ----------
    scenario : Scenario
        The scenario that was run.
    t : numpy.ndarray, shape (N,)
        Record times [s].
    q : numpy.ndarray, shape (N, 3)
        Robot posture (x [m], y [m], theta [rad]).
    q_r : numpy.ndarray, shape (N, 3)
        Reference posture (x_r [m], y_r [m], theta_r [rad]).
    q_e : numpy.ndarray, shape (N, 3)
        Posture error (x_e [m], y_e [m], theta_e [rad]).
    nu : numpy.ndarray, shape (N, 2)
        Robot velocity (v [m/s], omega [rad/s]).
    nu_c : numpy.ndarray, shape (N, 2)
        Commanded velocity of the outer loop (v_c [m/s], omega_c [rad/s]).
    tau : numpy.ndarray, shape (N, 2)
        Wheel torques applied to the plant (left, right) [N m].
    tau_d : numpy.ndarray, shape (N, 2)
        Wheel disturbance torques (left, right) [N m].
    xc : numpy.ndarray, shape (N, n)
        The controller's state; names and units in ``scenario.descriptor.state``.
    outputs : dict of str to numpy.ndarray
        The controller's own recorded signals by name, each with N rows.
    steps : int
        Number of accepted integrator steps of the run.
    metrics : dict
        Metrics computed from the solution, by name (units in
        :data:`dcl_sym.metrics.METRIC_UNITS`).
    solution : SimulationResult or None
        The same arrays at every accepted step; None for a record read back from a file.
    """

    scenario: Scenario
    t: np.ndarray
    q: np.ndarray
    q_r: np.ndarray
    q_e: np.ndarray
    nu: np.ndarray
    nu_c: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    xc: np.ndarray
    outputs: dict = field(default_factory=dict)
    steps: int = 0
    metrics: dict = field(default_factory=dict)
    solution: SimulationResult | None = None

    #: The arrays every run has, besides ``xc`` and ``outputs``.
    ARRAYS = ("t", "q", "q_r", "q_e", "nu", "nu_c", "tau", "tau_d")

    @property
    def tau_hat(self) -> np.ndarray | None:
        """The controller's disturbance estimate (N, 2) [N m], or None if it has none."""
        estimate = self.scenario.descriptor.estimate
        if not estimate:
            return None
        names = self.scenario.descriptor.state_names
        return self.xc[:, [names.index(n) for n in estimate]]

    def arrays(self) -> dict[str, np.ndarray]:
        """Every recorded array by name: :attr:`ARRAYS`, ``xc`` and the outputs."""
        return {**{name: getattr(self, name) for name in self.ARRAYS}, "xc": self.xc,
                **self.outputs}

    def save(self, path: str | Path) -> Path:
        """Write the record atomically: ``.npz`` (the arrays, the controller state's
        names, the metrics with their units and the scenario) or ``.csv`` (one row per
        record time, a header with units; the metrics and the scenario go beside it, in
        ``PATH.metrics.json``)."""
        path = Path(path)
        if path.suffix == ".csv":
            atomic_write_text(path.with_name(path.name + ".metrics.json"), json.dumps(
                {"metrics": self.metrics, "units": METRIC_UNITS,
                 "scenario": self.scenario.as_toml_dict()}, indent=2, sort_keys=True) + "\n")
            return atomic_write_text(path, self._csv())
        if path.suffix != ".npz":
            raise ValueError(f"the output file must end in one of {OUTPUT_FORMATS}, got "
                             f"{path.name!r}")
        buffer = io.BytesIO()
        np.savez(
            buffer,
            **self.arrays(),
            xc_names=np.array(self.scenario.descriptor.state_names, dtype=str),
            metrics=json.dumps(self.metrics, sort_keys=True),
            metric_units=json.dumps(METRIC_UNITS, sort_keys=True),
            scenario=json.dumps(self.scenario.as_toml_dict(), sort_keys=True),
        )
        return atomic_write_bytes(path, buffer.getvalue())

    def _columns(self) -> list[tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]]:
        laws = self.scenario.descriptor.built
        columns = [(getattr(self, a), names, units) for a, names, units in _CSV_COLUMNS]
        state = self.scenario.descriptor.state
        if state:
            columns.append((self.xc, tuple(n for n, _ in state), tuple(u for _, u in state)))
        units_of = {**MEASUREMENT_UNITS, **laws.units}
        for name, values in self.outputs.items():
            units = units_of.get(name, ("",) * values.shape[1])
            columns.append((values, tuple(f"{name}_{k}" for k in range(values.shape[1])),
                            units))
        return columns

    def _csv(self) -> str:
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        columns = self._columns()
        writer.writerow(["t [s]"] + [f"{name} [{unit}]" if unit else name
                                     for _, names, units in columns
                                     for name, unit in zip(names, units, strict=True)])
        table = np.column_stack([self.t, *(values for values, _, _ in columns)])
        writer.writerows([repr(float(v)) for v in row] for row in table)
        return text.getvalue()


class Simulator:
    """Runs scenarios with one compiled library (compiled once, cached by content hash,
    checked before it is loaded).

    Parameters
    ----------
    cache_dir : path
        Where compiled libraries are kept.
    """

    def __init__(self, cache_dir: str | Path = "build/cache") -> None:
        library = generate()[0]
        self.library_path = compile_library(library, cache_dir,
                                            extra_sources=SIMULATION_SOURCES)
        self.cache_dir = Path(cache_dir)
        self._functions = {f.name(): f for f in library.functions}
        self._compiled: dict[str, CompiledFunction] = {}
        self._integrators: dict[str, Integrator] = {}
        self._firmware: dict[tuple[str, str], FirmwareController] = {}

    def compiled(self, name: str) -> CompiledFunction:
        """A compiled generated function by name (one instance per simulator)."""
        if name not in self._compiled:
            self._compiled[name] = CompiledFunction(self.library_path, self._functions[name])
        return self._compiled[name]

    def integrator(self, name: str, seg_arg: int) -> Integrator:
        """The stepping loop around the generated system function ``name``."""
        if name not in self._integrators:
            self._integrators[name] = Integrator(self.compiled(name), seg_arg)
        return self._integrators[name]

    def clone(self) -> Simulator:
        """A simulator sharing the library, with its own work arrays (for a thread)."""
        other = object.__new__(Simulator)
        other.library_path, other._functions = self.library_path, self._functions
        other.cache_dir = self.cache_dir
        other._compiled, other._integrators, other._firmware = {}, {}, {}
        return other

    def firmware(self, precision: str, controller: str) -> FirmwareController:
        """The shipped firmware step of ``controller`` in ``precision``, compiled for the
        host (one instance per simulator; :meth:`run` initializes it for each run)."""
        key = (precision, controller)
        if key not in self._firmware:
            self._firmware[key] = FirmwareController(precision, cache_dir=self.cache_dir,
                                                     controller=controller)
        return self._firmware[key]

    def run(self, scenario: Scenario, record: bool = True) -> SimulationResult:
        """Simulate ``scenario``; raises :class:`SimulationError` if it diverges.

        With ``record=False`` (sweeps) no record is made: the result's arrays are the
        solution's.
        """
        check_memory(scenario, record)
        run = self._run_sampled if scenario.controller_rate > 0 else self._run_continuous
        return run(scenario, record)

    def _options(self, scenario: Scenario, n_sub: int) -> dict:
        return {"method": scenario.method, "rtol": scenario.rtol, "atol": scenario.atol,
                "h_max": scenario.h_max, "h": scenario.h if scenario.method == "rk4" else 0.0,
                "n_sub": n_sub, "x_limit": DIVERGED_LIMIT}

    def _run_continuous(self, scenario: Scenario, record: bool) -> SimulationResult:
        p, p_plant = scenario_params(scenario)
        loop = self.integrator(f"dcl_sys_{scenario.reference}_{scenario.controller}",
                               seg_arg=2)
        breaks, tau_d = _segments(scenario, 0.0, scenario.T)
        t_rec = record_times(scenario) if record and scenario.record_dt > 0 else None
        capacity = SAMPLES_PER_STEP * _steps_estimate(scenario, breaks) + 1
        sol = loop.run(initial_state(scenario), breaks, tau_d, {3: p, 4: p_plant},
                       t_rec=t_rec, capacity=capacity, **self._options(scenario, SAMPLES_PER_STEP))
        _check_status(sol.status, sol.t_reached, sol.x_end, state_names(scenario.descriptor))
        ends = slice(0, None, SAMPLES_PER_STEP)
        solution = _closed_loop_view(scenario, sol.t[ends], sol.x[ends], sol.y[ends],
                                     sol.accepted)
        # the observer metrics from the dense output inside the steps too
        estimate = scenario.descriptor.estimate
        dense = None if not estimate else (  # the estimate is a state: free in between
            sol.t, disturbance(scenario, sol.t),
            sol.x[:, [5 + scenario.descriptor.state_names.index(n) for n in estimate]])
        record_view = None if t_rec is None else _closed_loop_view(
            scenario, t_rec, sol.x_rec, sol.y_rec, sol.accepted)
        return _finish(solution, record_view, dense)

    def _run_sampled(self, scenario: Scenario, record: bool) -> SimulationResult:
        period = 1.0 / scenario.controller_rate
        step = self._sampled_step(scenario, period)
        loop = self.integrator(f"dcl_plant_sys_{scenario.reference}", seg_arg=3)
        reference = self.compiled(f"dcl_reference_{scenario.reference}")
        _, p_plant = scenario_params(scenario)
        options = self._options(scenario, 1)
        # samples at k / rate exactly, the last interval shortened to end at T
        n_samples = math.ceil(scenario.T / period - 1e-9)
        samples = np.minimum(np.arange(n_samples + 1) * period, scenario.T)
        # a sample within rounding of a disturbance switch (7.5 s at 600 Hz is
        # 4500 * (1/600) = 7.500000000000001) is the switch: else the switch would cut a
        # segment of one ulp, on which the adaptive step underflows
        switches = np.array(_switches(scenario, 0.0, scenario.T))
        if len(switches):
            nearest = switches[np.argmin(np.abs(samples[:, None] - switches), axis=1)]
            close = np.abs(samples - nearest) <= 1e-9 * period
            samples = np.where(close, nearest, samples)
        t_rec = record_times(scenario) if record and scenario.record_dt > 0 else None
        X0 = initial_state(scenario)
        Y = np.concatenate([X0[0:5], X0[-1:]])
        xc = X0[5:-1].copy()
        sensors = None if scenario.sensors.ideal else _SensorModel(scenario)
        tau = np.zeros(2)
        pieces = {"sol": [], "rec": []}
        steps, last, h_next = 0, 0.0, 0.0
        for k in range(len(samples) - 1):
            t0, t1 = samples[k], samples[k + 1]
            (signals,) = reference(np.array([t0]))
            ref = np.concatenate([signals[0, 0:2], Y[5:6], signals[0, 2:8]])
            q, nu = (Y[0:3], Y[3:5]) if sensors is None else sensors.measure(t0, Y)
            tau_out, xc, nu_c, extra = step(t0, q, nu, ref, xc, t0 - last)
            tau[:], last = tau_out, t0
            breaks, tau_d = _segments(scenario, t0, t1)
            inside = None
            if t_rec is not None:
                lo, hi = np.searchsorted(t_rec, [t0, t1], side="left")
                if k == len(samples) - 2:
                    hi = len(t_rec)
                inside = t_rec[lo:hi]
            sol = loop.run(Y, breaks, tau_d, {2: tau, 4: p_plant}, t_rec=inside,
                           capacity=64, **{**options, "h": options["h"] or h_next})
            _check_status(sol.status, sol.t_reached, sol.x_end, PLANT_STATE_NAMES)
            h_next = sol.h_next if scenario.method == "dopri5" else 0.0
            measured = () if sensors is None else (np.array(q), np.array(nu))
            held = (tau.copy(), xc, nu_c, *extra, *measured)
            # the solution: the interval's start (the new torque) and its steps; the
            # interval's end is the next one's start
            end = None if k == len(samples) - 2 else -1
            pieces["sol"].append((sol.t[:end], sol.x[:end], sol.y[:end], held))
            if inside is not None and len(inside):
                pieces["rec"].append((inside, sol.x_rec, sol.y_rec, held))
            steps += sol.accepted
            if sensors is not None:
                sensors.advance(sol.t, sol.x)
            Y = sol.x_end
        record_view = _sampled_view(scenario, pieces["rec"], steps) if pieces["rec"] else None
        return _finish(_sampled_view(scenario, pieces["sol"], steps), record_view)

    def _sampled_step(self, scenario: Scenario, period: float):
        """The controller step of a sampled run, ``(t, q, nu, ref, xc, dt) -> (tau, xc_new,
        nu_c, extras)``: the generated CasADi step, or the shipped firmware step
        (initialized with the scenario's parameters and torque limits, dt_max = two
        sample periods; it keeps its own state, and its xc is reported)."""
        p, _ = scenario_params(scenario)
        if not scenario.firmware:
            generated = self.compiled(f"dcl_controller_step_{scenario.controller}")

            def step(t, q, nu, ref, xc, dt):
                tau, xc_new, _, nu_c, *extra = generated(q, nu, ref, xc, p, np.array([dt]))
                return (tau.ravel(), xc_new.ravel(), nu_c.ravel(),
                        [e.ravel() for e in extra])

            return step
        precision = scenario.firmware
        firmware = self.firmware(precision, scenario.controller)
        status = firmware.init(p, scenario.tau_max, 2 * period)
        if status != Status.OK:
            raise SimulationError(
                f"the {precision} firmware init rejected the scenario's parameters "
                f"({status.name}: {STATUS[status.name][1]}): p = {p.tolist()}, tau_max = "
                f"{list(scenario.tau_max)}")
        firmware.reset()
        names = list(scenario.descriptor.built.outputs)

        def firmware_step(t, q, nu, ref, xc, dt):
            out = firmware.step(q, nu, ref, dt)
            if out.status != Status.OK:
                raise SimulationError(
                    f"the {precision} firmware step returned status {out.status.name} "
                    f"({STATUS[out.status.name][1]}) at t = {t:.6g} s; nothing was written")
            return (out.tau, firmware.xc, out.extras["nu_c"],
                    [out.extras[name] for name in names])

        return firmware_step


class _SensorModel:
    """What the sensors of :class:`dcl_sym.scenario.Sensors` measure at each sample.

    :meth:`measure` is called at each sample with the true plant state Y (in order) and
    returns the measured (q, nu) the step is given: that of sample max(k - delay, 0).
    :meth:`advance` is given the plant's solution over the interval that follows, from
    which the wheel angles are integrated: the turn of the wheels is exact (the change
    of theta), their mean travel the trapezoid of v over the integrator's steps.
    """

    def __init__(self, scenario: Scenario) -> None:
        sensors = scenario.sensors
        self.q_noise, self.nu_noise = np.array(sensors.q_noise), np.array(sensors.nu_noise)
        self.noisy = bool(self.q_noise.any() or self.nu_noise.any())
        self.rng = np.random.default_rng(sensors.seed)
        self.delay = sensors.delay
        self.ticks = sensors.encoder_ticks
        plant, robot = scenario.plant_params, scenario.robot
        self.plant_R, self.plant_r = plant.R, plant.r
        self.R, self.r = robot.R, robot.r
        self.phi = np.zeros(2)        # true wheel angles (left, right) [rad], 0 at t = 0
        self.counts = np.zeros(2)     # encoder counts at the last sample
        self.t_last: float | None = None
        self.history: list[tuple[np.ndarray, np.ndarray]] = []

    def measure(self, t: float, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, nu = Y[0:3].copy(), Y[3:5].copy()
        if self.ticks:
            nu = self._encoders(t)
        if self.noisy:
            z = self.rng.standard_normal(5)
            q += self.q_noise * z[0:3]
            nu = nu + self.nu_noise * z[3:5]
        self.history.append((q, nu))
        return self.history[max(len(self.history) - 1 - self.delay, 0)]

    def _encoders(self, t: float) -> np.ndarray:
        """nu from the change of the wheels' counts since the last sample (0 at the
        first sample: there is no earlier count)."""
        resolution = 2 * math.pi / self.ticks
        counts = np.floor(self.phi / resolution)
        if self.t_last is None:
            speeds = np.zeros(2)
        else:
            speeds = (counts - self.counts) * resolution / (t - self.t_last)
        self.counts, self.t_last = counts, t
        # phi_dot_l = (v - R omega) / r, phi_dot_r = (v + R omega) / r
        return np.array([self.r * (speeds[0] + speeds[1]) / 2,
                         self.r * (speeds[1] - speeds[0]) / (2 * self.R)])

    def advance(self, t: np.ndarray, Y: np.ndarray) -> None:
        """Integrate the true wheel angles over one interval of the plant's solution
        (times t, states Y, the interval's start and end included)."""
        travel = float(np.sum(np.diff(t) * (Y[1:, 3] + Y[:-1, 3]) / 2))
        turn = float(Y[-1, 2] - Y[0, 2])
        self.phi += np.array([travel - self.plant_R * turn,
                              travel + self.plant_R * turn]) / self.plant_r


def memory_estimate(scenario: Scenario, record: bool = True) -> int:
    """Bytes a run will hold, estimated before anything is allocated: the record (every
    array of every view), the solution buffers (steps from :func:`_steps_estimate`, a
    sample per controller period at least) and, for a sampled run, its per-sample
    bookkeeping."""
    n_x = len(state_names(scenario.descriptor))
    n_y = sum(size for _, size in output_layout(scenario.descriptor))
    columns = 8 * (n_x + n_y) * 3  # values, the result's arrays, the merged views
    breaks = np.array([0.0, scenario.T])
    steps = _steps_estimate(scenario, breaks)
    samples = math.ceil(scenario.T * scenario.controller_rate)
    rows = SAMPLES_PER_STEP * max(steps, samples)
    if record and scenario.record_dt > 0:
        rows += math.ceil(scenario.T / scenario.record_dt)
    return rows * columns + samples * 2048  # ~2 kB per sample of Python bookkeeping


def check_memory(scenario: Scenario, record: bool = True) -> None:
    """Refuse, before any work, a run whose estimate exceeds half the machine's memory,
    saying how much it would need and how to reduce it."""
    need = memory_estimate(scenario, record)
    limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    if need > limit:
        raise ScenarioError(
            f"this run would need about {need / 2**30:.1f} GiB (more than half of the "
            f"{2 * limit / 2**30:.0f} GiB here): T = {scenario.T:g} s, record_dt = "
            f"{scenario.record_dt:g} s, controller_rate = {scenario.controller_rate:g} Hz; "
            "shorten simulation.T, raise simulation.record_dt, or lower "
            "simulation.controller_rate")


def _steps_estimate(scenario: Scenario, breaks: np.ndarray) -> int:
    """Steps of a run: exact for RK4; for DOPRI5 one per millisecond, which the paper's
    scenarios stay below (a run that needs more repeats itself with a larger buffer)."""
    if scenario.method == "rk4":
        return int(sum(max(1, math.ceil((b - a) / scenario.h - 1e-9))
                       for a, b in zip(breaks[:-1], breaks[1:], strict=True)))
    return max(4096, math.ceil((breaks[-1] - breaks[0]) / 1e-3))


def _finish(solution: SimulationResult, record: SimulationResult | None,
            dense: tuple | None = None) -> SimulationResult:
    """The metrics from the solution (the observer's from ``dense`` = (t, tau_d,
    tau_hat) with the dense output inside each step, when given); the record (or,
    without one, the solution itself) carries them."""
    solution.metrics = compute_metrics(solution, dense=dense)
    if record is None:
        return solution
    record.metrics, record.solution = solution.metrics, solution
    return record


def _closed_loop_view(scenario: Scenario, t: np.ndarray, X: np.ndarray, y: np.ndarray,
                      steps: int) -> SimulationResult:
    """The run's arrays from the closed-loop state X and outputs y at times t."""
    layout = output_layout(scenario.descriptor)
    parts = dict(zip([name for name, _ in layout],
                     np.split(y, np.cumsum([size for _, size in layout])[:-1], axis=1),
                     strict=True))
    fixed = {name: parts.pop(name) for name in ("tau", "q_e", "nu_c", "q_r")}
    return SimulationResult(scenario, t, X[:, 0:3], fixed["q_r"], fixed["q_e"], X[:, 3:5],
                            fixed["nu_c"], fixed["tau"], disturbance(scenario, t),
                            X[:, 5:-1], parts, steps)


def _sampled_view(scenario: Scenario, pieces: list, steps: int) -> SimulationResult:
    """The sampled run's arrays from (t, Y, y = [q_e, q_r], held controller outputs
    (tau, xc, nu_c, *outputs)) of each sample interval."""
    t = np.concatenate([piece[0] for piece in pieces])
    Y = np.concatenate([piece[1] for piece in pieces])
    y = np.concatenate([piece[2] for piece in pieces])

    def held(i):
        return np.concatenate([np.repeat(piece[3][i][None, :], len(piece[0]), axis=0)
                               for piece in pieces])

    demand, xc, nu_c, *extra = (held(i) for i in range(len(pieces[0][3])))
    limit = np.array(scenario.tau_max)
    tau = np.clip(demand, -limit, limit)  # what the wheels get
    names = list(scenario.descriptor.built.outputs)
    if not scenario.sensors.ideal:
        names += list(MEASUREMENT_UNITS)
    return SimulationResult(scenario, t, Y[:, 0:3], y[:, 3:6], y[:, 0:3], Y[:, 3:5], nu_c,
                            tau, disturbance(scenario, t), xc,
                            dict(zip(names, extra, strict=True)), steps)


def _check_status(status: int, t: float, x: np.ndarray, names) -> None:
    if status == DIVERGED or status == STEP_UNDERFLOW:
        bad = ~np.isfinite(x) | (np.abs(x) > DIVERGED_LIMIT)
        worst = int(np.argmax(bad)) if bad.any() else int(np.argmax(np.abs(x)))
        why = "diverged" if status == DIVERGED else "stalled (step size underflow)"
        raise SimulationError(
            f"the simulation {why} at t = {t:.6g} s: `{names[worst]}` is {x[worst]:.6g}; "
            "nothing was written (try other gains, a smaller step h or tolerances)"
        )
    if status == FN_FAILED:
        raise SimulationError(f"a generated function failed at t = {t:.6g} s")


def reference_run(scenario: Scenario, times: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """The closed loop integrated by CVODES (BDF, tolerance ``tol``) on the symbolic
    right-hand side, one integration per constant-disturbance segment; the state X at
    ``times`` (sorted, from 0), shape (len(times), len(X)).  Continuous-time
    controller."""
    rhs = closed_loop_rhs(REFERENCES[scenario.reference], scenario.descriptor)
    n_p = rhs.size1_in(3)
    t = ca.SX.sym("t")
    X = ca.SX.sym("X", rhs.size1_in(1))
    P = ca.SX.sym("P", 2 + n_p + rhs.size1_in(4))
    ode = rhs(t, X, P[0:2], P[2:2 + n_p], P[2 + n_p:])
    p, p_plant = scenario_params(scenario)
    breaks, tau_d = _segments(scenario, 0.0, scenario.T)
    out = np.empty((len(times), rhs.size1_in(1)))
    state = initial_state(scenario)
    out[times == 0] = state
    for (a, b), u in zip(zip(breaks[:-1], breaks[1:], strict=True), tau_d, strict=True):
        inside = np.flatnonzero((times > a) & (times <= b))
        grid = [*times[inside]] if len(inside) and times[inside[-1]] == b else \
            [*times[inside], b]
        integrator = ca.integrator("ref", "cvodes", {"x": X, "t": t, "p": P, "ode": ode}, a,
                                   grid, {"abstol": tol, "reltol": tol, "max_num_steps": 10**7})
        sol = np.array(integrator(x0=state, p=np.concatenate([u, p, p_plant]))["xf"]).T
        out[inside] = sol[: len(inside)]
        state = sol[-1]
    return out

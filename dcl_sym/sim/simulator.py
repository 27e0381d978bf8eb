"""Closed-loop simulation of a scenario with the compiled generated functions.

The stepping loop runs in C (``dcl_sym/codegen/csrc/dcl_integrate.c``, through
:class:`dcl_sym.runtime.compiled.Integrator`) on the generated system function, which gives the
rate and the recorded outputs in one call:

- continuous-time controller: the closed loop, by adaptive Dormand-Prince 5(4)
  (``method = "dopri5"``, the default) or fixed-step RK4 (``"rk4"``), landing exactly
  on every disturbance switch; under a finite torque limit the controller's integrators
  follow the anti-windup rule of the firmware step
  (:func:`dcl_sym.sim.limits.closed_loop`);
- sampled controller (``controller_rate > 0``): the embeddable controller step at each
  sample instant k / rate, the torque held (zero-order hold) while the plant is
  integrated by the same loop up to the next sample, all of it in C
  (``dcl_sym/codegen/csrc/dcl_sampled.c``, through
  :class:`dcl_sym.runtime.compiled.SampledLoop`).  The step is the generated CasADi
  step (under a finite torque limit the one with the firmware's anti-windup rule,
  ``dcl_controller_step_limited_<controller>``), or (``[controller] firmware = "f32" |
  "f64"``) the shipped firmware step itself
  (:class:`dcl_sym.runtime.firmware.FirmwareController`: limits, anti-windup, heading unwrap,
  guards; a non-OK status stops the run).  It is given what the sensors measure
  (:class:`dcl_sym.sim.scenario.Sensors`: noise, quantized encoders, a delay); with
  non-ideal sensors the measurements it got are recorded as the outputs ``q_meas`` and
  ``nu_meas``.

A run has two views (:class:`SimulationResult`): the **solution** (every accepted step
of the integrator, with the torque and errors at each), from which every metric is
computed, and the **record** the user asked for (``record_dt``: a uniform grid plus
every disturbance switch, filled from the dense output); its files are written by
:mod:`dcl_sym.sim.results`.  :func:`dcl_sym.sim.reference_run.reference_run` is a tight
CVODES run on the symbolic right-hand side for accuracy checks.

A run that diverges stops with :class:`SimulationError` naming the time and what left
its bounds: a non-finite state or one beyond :data:`DIVERGED_LIMIT`, or a speed, turn
rate, heading or torque beyond the bounds derived from its scenario
(:func:`dcl_sym.sim.limits.run_bounds`), checked on the continuous loop's solution and
after every sample interval of the sampled one; nothing is written for it.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.build import SIMULATION_SOURCES, compile_library
from ..codegen.firmware import LAGS, STATUS, Status
from ..codegen.library import common_library, controller_library, find
from ..controllers import Controller
from ..controllers.closed_loop import output_layout, plant_state, state_layout
from ..controllers.layout import (
    MEASUREMENT,
    PLANT_OUTPUTS,
    PLANT_STATE,
    SIGNALS,
    Layout,
    held_row,
)
from ..core.tracking import inverse_error_transform
from ..errors import ParameterTypeError, ScenarioError, SimulationError
from ..runtime.compiled import (
    DIVERGED,
    FIRMWARE,
    FN_FAILED,
    FULL,
    OK,
    OUT_OF_BOUNDS,
    STATE_DIVERGED,
    STEP_UNDERFLOW,
    CompiledFunction,
    ControllerStep,
    Integrator,
    SampledLoop,
    SampledSolution,
    generated_step,
)
from ..runtime.firmware import FirmwareController
from .actuators import ActuatorModel, actuator_state
from .expint import lawson_loop
from .limits import (
    RunBounds,
    closed_loop,
    first_breach,
    reference_start,
    run_bounds,
    scenario_params,
)
from .memory import MIN_MEAN_STEP, SAMPLES_PER_STEP, check_memory, step_limit, steps_estimate
from .metrics import compute_metrics
from .mujoco_run import run_mujoco
from .results import SimulationResult
from .scenario import Scenario
from .sensors import SensorModel
from .timeline import disturbance, record_times, sample_times, segments, switches
from .timing import skipped

__all__ = ["DIVERGED_LIMIT", "Simulator", "initial_state"]

#: A state component beyond this magnitude counts as diverged.
DIVERGED_LIMIT = 1e8




def initial_state(scenario: Scenario) -> np.ndarray:
    """X(0): the posture from q_e(0) by inverting the error transform at t = 0 with
    theta(0) = theta_r(0) - theta_e(0); nu(0); the controller state 0 (for the paper's
    controller int_e_nu(0) = 0, tau_hat_d(0) = 0)."""
    q_r0, q0 = _initial_posture(scenario.reference, scenario.q_e0)
    return np.concatenate([q0, scenario.nu0, np.zeros(len(scenario.descriptor.state)),
                           [q_r0[2]]])


@lru_cache(maxsize=64)
def _initial_posture(reference: str, q_e0: tuple) -> tuple[np.ndarray, np.ndarray]:
    r0 = reference_start(reference)
    q_r0 = np.concatenate([r0[SIGNALS["p_r"]], [r0[SIGNALS["theta_r0"]]]])
    return q_r0, np.array(inverse_error_transform(ca.DM(q_r0), ca.DM(q_e0))).ravel()


class Simulator:
    """Runs scenarios with the compiled generated code: a run of a controller loads one
    library, built from that controller's generated source, the shared one (references,
    plant) and the stepping loop, compiled on first use, cached by content hash and
    checked before it is loaded.

    Parameters
    ----------
    cache_dir : path
        Where compiled libraries are kept.

    Examples
    --------
    >>> from dcl_sym import Simulator, paper_scenario
    >>> result = Simulator().run(paper_scenario())  # compiled once into build/cache
    >>> round(result.metrics["settling_time"], 2)
    3.61
    """

    def __init__(self, cache_dir: str | Path = "build/cache") -> None:
        self.cache_dir = Path(cache_dir)
        self._libraries: dict[Controller | None, tuple[Path, dict[str, ca.Function]]] = {}
        self._compiled: dict[tuple[Controller | None, str], CompiledFunction] = {}
        self._integrators: dict[tuple[Controller | None, str], Integrator] = {}
        self._firmware: dict[tuple[str, str], FirmwareController] = {}
        self._loops: dict[tuple[Controller | None, str], SampledLoop] = {}

    def _library(self, controller: Controller | None) -> tuple[Path, dict[str, ca.Function]]:
        if controller not in self._libraries:
            libraries = (common_library(),) if controller is None else (
                controller_library(controller), common_library())
            path = compile_library(libraries, self.cache_dir, extra_sources=SIMULATION_SOURCES)
            self._libraries[controller] = path, {f.name(): f for lib in libraries
                                                 for f in lib.functions}
        return self._libraries[controller]

    def library(self, controller: Controller | None = None) -> Path:
        """The compiled library of the runs of ``controller`` (a descriptor of
        :data:`dcl_sym.controllers.CONTROLLERS`): its generated source, the shared one and
        the stepping loop; ``None``: the shared source and the loop alone."""
        return self._library(controller)[0]

    def compiled(self, name: str, controller: Controller | None = None) -> CompiledFunction:
        """A compiled generated function by name (one instance per simulator), from the
        library of ``controller``; by default from the smallest library that holds it
        (its controller's, or for a shared function the shared one alone)."""
        key = self._key(name, controller)
        if key not in self._compiled:
            path, functions = self._library(key[0])
            self._compiled[key] = CompiledFunction(path, functions[name])
        return self._compiled[key]

    def integrator(self, name: str, seg_arg: int,
                   controller: Controller | None = None) -> Integrator:
        """The stepping loop around the generated system function ``name`` (of the library
        of ``controller``, as in :meth:`compiled`)."""
        key = self._key(name, controller)
        if key not in self._integrators:
            self._integrators[key] = Integrator(self.compiled(name, key[0]), seg_arg)
        return self._integrators[key]

    @staticmethod
    def _key(name: str, controller: Controller | None) -> tuple[Controller | None, str]:
        return (find(name).controller if controller is None else controller), name

    def clone(self) -> Simulator:
        """A simulator sharing the compiled libraries, with its own work arrays (for a
        thread)."""
        other = Simulator(self.cache_dir)
        other._libraries = self._libraries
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
        if not isinstance(scenario, Scenario):
            raise ParameterTypeError(f"`scenario` must be a Scenario, got {scenario!r}")
        check_memory(scenario, record)
        run = self._run_sampled if scenario.controller_rate > 0 else self._run_continuous
        if scenario.physics.engine == "mujoco":
            run = self._run_mujoco
        return run(scenario, record)

    def _run_mujoco(self, scenario: Scenario, record: bool) -> SimulationResult:
        """The sampled run on the MuJoCo plant (:func:`dcl_sym.sim.mujoco_run.run_mujoco`),
        with the same controller step as :meth:`_run_sampled`."""
        step = self._sampled_step(scenario, 1.0 / scenario.controller_rate)
        sensors = None if scenario.sensors.ideal else SensorModel(
            scenario, self.library(scenario.descriptor), len(sample_times(scenario)) - 1)
        library = self.library(scenario.descriptor)
        actuators = ActuatorModel(scenario.tau_max, scenario.actuators, library)
        return _finish(library, *run_mujoco(scenario, step, initial_state(scenario), record,
                                            actuators, sensors))

    def _options(self, scenario: Scenario, n_sub: int) -> dict:
        return {"method": scenario.method, "rtol": scenario.rtol, "atol": scenario.atol,
                "h_max": scenario.h_max, "h": scenario.h if scenario.method == "rk4" else 0.0,
                "n_sub": n_sub, "x_limit": DIVERGED_LIMIT}

    def _run_continuous(self, scenario: Scenario, record: bool) -> SimulationResult:
        p, p_plant = scenario_params(scenario)
        descriptor, loop = scenario.descriptor, closed_loop(scenario)
        name = loop.system_name
        # what the closed loop's evaluations share: its parameters' own subexpressions
        c = self.compiled(loop.constants_name, descriptor)(p, p_plant)[0].ravel()
        fixed = {3: p, 4: p_plant, 5: c}
        loop = self.integrator(name, seg_arg=2, controller=descriptor)
        if scenario.method == "lawson5":  # the inner loop's linear part taken exactly
            loop = lawson_loop(loop, scenario.reference, scenario.controller)
            fixed = {3: p, 4: p_plant}  # its own system takes the parameters alone
        breaks, tau_d = segments(scenario, 0.0, scenario.T)
        t_rec = record_times(scenario) if record and scenario.record_dt > 0 else None
        capacity = SAMPLES_PER_STEP * steps_estimate(scenario, breaks) + 1
        sol = loop.run(initial_state(scenario), breaks, tau_d, fixed,
                       t_rec=t_rec, capacity=capacity,
                       max_capacity=SAMPLES_PER_STEP * step_limit(scenario) + 1,
                       reuse=True, **self._options(scenario, SAMPLES_PER_STEP))
        _check_steps(sol.status, scenario, sol.t_reached)
        system = self.compiled(name, scenario.descriptor)  # the law the loop stepped
        layout = state_layout(scenario.descriptor)
        _check_status(sol.status, sol.t_reached, sol.x_end, layout.names, layout.units,
                      _rate(system, scenario, (), (p, p_plant, c)))
        # the step ends, copied out of the loop's buffers (its next run reuses them)
        ends = slice(0, None, SAMPLES_PER_STEP)
        solution = _closed_loop_view(scenario, sol.t[ends].copy(), sol.x[ends].copy(),
                                     sol.y[ends].copy(), sol.accepted)
        _check_bounds(run_bounds(scenario), solution.t, solution.nu, solution.q_e[:, 2],
                      solution.tau, sampled=False)
        # the observer metrics from the dense output inside the steps too
        estimate = scenario.descriptor.estimate
        dense = None if not estimate else (  # the estimate is a state: free in between
            sol.t, disturbance(scenario, sol.t),
            sol.x[:, [layout.index(n) for n in estimate]])
        record_view = None if t_rec is None else _closed_loop_view(
            scenario, t_rec, sol.x_rec, sol.y_rec, sol.accepted)
        return _finish(self.library(scenario.descriptor), solution, record_view, dense)

    def _run_sampled(self, scenario: Scenario, record: bool) -> SimulationResult:
        """The sampled run in the compiled loop (:class:`dcl_sym.runtime.compiled.SampledLoop`):
        Python only sets it up and reads what it wrote."""
        descriptor, reference = scenario.descriptor, scenario.reference
        plant, p_plant = _plant(scenario)
        key = (descriptor, plant)
        if key not in self._loops:
            self._loops[key] = SampledLoop(
                self.compiled(plant, descriptor),
                self.compiled(f"dcl_reference_{reference}", descriptor))
        step = self._controller_step(scenario, 1.0 / scenario.controller_rate)
        samples = sample_times(scenario)
        n = len(samples) - 1
        inside = np.array(switches(scenario, 0.0, scenario.T))
        edges = np.concatenate([[0.0], inside, [scenario.T]])
        t_rec = record_times(scenario) if record and scenario.record_dt > 0 else None
        X0 = initial_state(scenario)
        sensors = None if scenario.sensors.ideal else SensorModel(
            scenario, self.library(descriptor), n)
        bounds = run_bounds(scenario)
        Y0, xc0 = plant_state(descriptor, X0)
        sol = self._loops[key].run(
            step, Y0, xc0, samples, inside,
            disturbance(scenario, (edges[:-1] + edges[1:]) / 2), p_plant,
            method=scenario.method, rtol=scenario.rtol, atol=scenario.atol,
            h_max=scenario.h_max, h=scenario.h if scenario.method == "rk4" else 0.0,
            x_limit=DIVERGED_LIMIT, actuators=actuator_state(scenario.tau_max, scenario.actuators),
            skipped=skipped(scenario.timing, n),
            bounds=(bounds.speed, bounds.turn_rate, bounds.heading_error, bounds.torque),
            t_rec=t_rec, sensors=None if sensors is None else sensors.state,
            noise=None if sensors is None else sensors.draws(n),
            width=step.width + (0 if sensors is None else MEASUREMENT.width),
            capacity=n + steps_estimate(scenario, edges) + len(inside) + 1,
            max_capacity=n + step_limit(scenario) + len(inside) + 1)
        _check_steps(sol.status, scenario, sol.t_reached)
        if sol.status != OK:
            self._raise_sampled(scenario, sol, samples, bounds)
        held = sol.held.copy()  # with the torque the wheels get, once per sample
        solution = _sampled_view(scenario, sol.t, sol.x, sol.y,
                                 np.repeat(held, sol.sol_rows, axis=0), sol.accepted)
        record_view = None if t_rec is None or not len(t_rec) else _sampled_view(
            scenario, t_rec, sol.x_rec, sol.y_rec, np.repeat(held, sol.rec_rows, axis=0),
            sol.accepted)
        return _finish(self.library(scenario.descriptor), solution, record_view)

    def _raise_sampled(self, scenario: Scenario, sol: SampledSolution, samples: np.ndarray,
                       bounds: RunBounds) -> None:
        """Raise the error of a sampled run the compiled loop stopped at sample
        ``sol.failed``, in the words of the continuous run's checks."""
        t0, held = samples[sol.failed], sol.held[sol.failed]
        names, row = scenario.descriptor.state_names, _held_layout(scenario)
        if sol.status == FIRMWARE:
            status = Status(sol.fw_status)
            raise SimulationError(
                f"the {scenario.firmware} firmware step returned status {status.name} "
                f"({STATUS[status.name][1]}) at t = {t0:.6g} s; nothing was written")
        if sol.status == STATE_DIVERGED:
            _check_controller_state(t0, held[row["xc"]], names)
        if sol.status == OUT_OF_BOUNDS:
            rows = slice(sol.first, len(sol.t))
            _check_bounds(bounds, sol.t[rows], sol.x[rows, PLANT_STATE["nu"]],
                          sol.y[rows, PLANT_OUTPUTS.index("theta_e")],
                          np.broadcast_to(held[row["tau"]], (len(sol.t[rows]), 2)), sampled=True)
        plant, p_plant = _plant(scenario)
        _check_status(sol.status, sol.t_reached, sol.x_end, PLANT_STATE.names, PLANT_STATE.units,
                      _rate(self.compiled(plant, scenario.descriptor), scenario,
                            (held[row["tau"]],), (p_plant,)))
        raise SimulationError(f"the sampled loop stopped with status {sol.status} at t = "
                              f"{sol.t_reached:.6g} s; nothing was written")

    def _firmware_step(self, scenario: Scenario, period: float) -> FirmwareController:
        """The shipped firmware step of a sampled run, initialized with the scenario's
        parameters, torque limits, longest sample period (the nominal one, or with the
        timing stage's jitter the longest it draws), lag, robot, reference and initial
        state (:meth:`FirmwareController.init_sampled`), and reset."""
        p, _ = scenario_params(scenario)
        precision = scenario.firmware
        firmware = self.firmware(precision, scenario.controller)
        X0 = initial_state(scenario)
        # the longest period the timing stage gives (an overrun: two of them)
        longest = period * (1 + scenario.timing.jitter)
        initial = X0[[state_layout(scenario.descriptor).index(n) for n in ("x", "y", "v",
                                                                             "omega")]]
        status = firmware.init_sampled(p, scenario.tau_max, longest, scenario.sensors.delay,
                                       scenario.robot, scenario.reference, initial)
        lag = scenario.sensors.delay
        stable = firmware.layout.dt_stable[lag] if 0 <= lag < LAGS else None
        if status != Status.OK and stable is not None and longest > stable:
            raise ScenarioError(
                f"`simulation.controller_rate` = {1 / period:g} Hz is too slow for the "
                f"{precision} firmware step of {scenario.controller}: its longest period "
                f"{longest:g} s is beyond the {stable:.6g} s it is stable at with {lag} "
                f"samples of lag; sample at {math.ceil(1 / stable)} Hz or faster")
        if status != Status.OK:
            raise ScenarioError(
                f"the {precision} firmware init rejected the scenario ({status.name}: "
                f"{STATUS[status.name][1]}): tau_max = {list(scenario.tau_max)}, sample "
                f"period {period:g} s, lag {lag} samples (the firmware knows lags 0 to "
                f"{LAGS - 1})")
        firmware.reset()
        return firmware

    def _controller_step(self, scenario: Scenario, period: float) -> ControllerStep:
        """The controller step of a sampled run for the compiled loop: the generated
        CasADi step or the shipped firmware step (:meth:`_firmware_step`)."""
        if scenario.firmware:
            return self._firmware_step(scenario, period).controller_step(
                list(scenario.descriptor.built.outputs))
        step, tau_max = self._generated_step(scenario)
        return generated_step(step, scenario_params(scenario)[0], *tau_max)

    def _generated_step(self, scenario: Scenario) -> tuple[CompiledFunction, tuple]:
        """The generated step of a sampled run and what it takes after dt: under a finite
        torque limit the step with the firmware's anti-windup rule, and the limits."""
        loop = closed_loop(scenario)
        step = self.compiled(loop.step_name, scenario.descriptor)
        return step, (np.array(scenario.tau_max, dtype=float),) if loop.limited else ()

    def _sampled_step(self, scenario: Scenario, period: float):
        """The controller step of a sampled run on a plant stepped from Python (MuJoCo),
        ``(t, q, nu, ref, xc, dt) -> (tau, xc_new, nu_c, extras)``: the generated CasADi
        step, or the shipped firmware step (:meth:`_firmware_step`; it keeps its own
        state, and its xc is reported)."""
        p, _ = scenario_params(scenario)
        if not scenario.firmware:
            generated, after = self._generated_step(scenario)

            def step(t, q, nu, ref, xc, dt):
                tau, xc_new, _, nu_c, *extra = generated(q, nu, ref, xc, p, np.array([dt]),
                                                         *after)
                return (tau.ravel(), xc_new.ravel(), nu_c.ravel(),
                        [e.ravel() for e in extra])

            return step
        precision = scenario.firmware
        firmware = self._firmware_step(scenario, period)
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


def _plant(scenario: Scenario) -> tuple[str, np.ndarray]:
    """The generated plant system of a sampled run on the model's plant and its last
    input: ``dcl_plant_sys_<reference>`` and p_plant, or for wheels of unequal radii
    ``dcl_plant_sys_wheels_<reference>`` and p_plant with each wheel's radius
    (:data:`~dcl_sym.controllers.layout.PLANT_WHEEL_PARAMS`; :mod:`dcl_sym.sim.wheels`)."""
    _, p_plant = scenario_params(scenario)
    r = scenario.plant_params.r
    if scenario.plant_wheels.equal(r):
        return f"dcl_plant_sys_{scenario.reference}", p_plant
    return (f"dcl_plant_sys_wheels_{scenario.reference}",
            np.concatenate([p_plant, scenario.plant_wheels.radii(r)]))


def _finish(library: Path, solution: SimulationResult, record: SimulationResult | None,
            dense: tuple | None = None) -> SimulationResult:
    """The metrics from the solution (the observer's from ``dense`` = (t, tau_d,
    tau_hat) with the dense output inside each step, when given), by the metrics' C of
    the run's ``library``; the record (or, without one, the solution itself) carries
    them."""
    solution.metrics = compute_metrics(solution, dense=dense, library=library)
    if record is None:
        return solution
    record.metrics, record.solution = solution.metrics, solution
    return record


def _closed_loop_view(scenario: Scenario, t: np.ndarray, X: np.ndarray, y: np.ndarray,
                      steps: int) -> SimulationResult:
    """The run's arrays from the closed-loop state X and outputs y at times t."""
    parts, start = {}, 0
    for name, size in output_layout(scenario.descriptor):  # views of y's columns
        parts[name], start = y[:, start:start + size], start + size
    fixed = {name: parts.pop(name) for name in ("tau", "q_e", "nu_c", "q_r")}
    layout = state_layout(scenario.descriptor)
    return SimulationResult(scenario, t, X[:, layout["q"]], fixed["q_r"], fixed["q_e"],
                            X[:, layout["nu"]], fixed["nu_c"], fixed["tau"],
                            disturbance(scenario, t), X[:, layout["xc"]], parts, steps)


def _sampled_view(scenario: Scenario, t: np.ndarray, Y: np.ndarray, y: np.ndarray,
                  held: np.ndarray, steps: int) -> SimulationResult:
    """The sampled run's arrays from the plant's state Y and outputs y = [q_e, q_r] at
    times t and the controller's held row at each [tau (the actuators' output:
    what the wheels get), xc, nu_c, *outputs, and with sensors the measurement q_meas,
    nu_meas]."""
    row = _held_layout(scenario)
    blocks = {block.name: held[:, row.span(block.name)] for block in row.blocks}
    tau, xc, nu_c = (blocks.pop(name) for name in ("tau", "xc", "nu_c"))
    return SimulationResult(scenario, t, Y[:, PLANT_STATE["q"]], y[:, PLANT_OUTPUTS["q_r"]],
                            y[:, PLANT_OUTPUTS["q_e"]], Y[:, PLANT_STATE["nu"]], nu_c, tau,
                            disturbance(scenario, t), xc, blocks, steps)


def _held_layout(scenario: Scenario) -> Layout:
    """The row the sampled loop holds per sample in ``scenario``'s run."""
    descriptor = scenario.descriptor
    sizes = dict(output_layout(descriptor))
    return held_row(descriptor.state_names,
                    [(name, sizes[name]) for name in descriptor.built.outputs],
                    measured=not scenario.sensors.ideal)


_ADVICE = "nothing was written (try other gains, a smaller step h or tolerances)"


def _per_second(unit: str) -> str:
    """The unit of a rate: m -> m/s, m/s -> m/s^2."""
    return f"{unit[:-2]}/s^2" if unit.endswith("/s") else f"{unit}/s"


def _rate(system: CompiledFunction, scenario: Scenario, before: tuple, after: tuple):
    """``rate(t, x) -> (x_dot, tau_d(t))`` of a generated system (t, x, *before, tau_d,
    *after) -> (x_dot, y), for the message of a stall."""

    def rate(t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau_d = disturbance(scenario, np.array([t]))[0]
        return system(np.array([t]), x, *before, tau_d, *after)[0].ravel(), tau_d

    return rate


def _check_steps(status: int, scenario: Scenario, t: float) -> None:
    """Raise for a run that filled the largest buffer :func:`~.memory.step_limit` allows."""
    if status == FULL:
        raise SimulationError(
            f"the simulation needs more than {step_limit(scenario):,} steps (a mean step "
            f"under {MIN_MEAN_STEP:g} s, or the memory of a core's share) by t = {t:.6g} s "
            f"of T = {scenario.T:g} s: the loop chatters (e.g. a wheel's torque switching at "
            "its limit); nothing was written (try other gains, or a shorter simulation.T)")


def _check_status(status: int, t: float, x: np.ndarray, names, units, rate=None) -> None:
    """Raise for a run the integrator stopped: the state that blew up, or, for a stall
    with a finite state, the one whose rate ``rate(t, x)`` is largest there (with the
    disturbance torque, the usual cause)."""
    if status == DIVERGED or status == STEP_UNDERFLOW:
        bad = ~np.isfinite(x) | (np.abs(x) > DIVERGED_LIMIT)
        why = "diverged" if status == DIVERGED else "stalled (step size underflow)"
        if bad.any() or rate is None:
            worst = int(np.argmax(bad)) if bad.any() else int(np.argmax(np.abs(x)))
            raise SimulationError(f"the simulation {why} at t = {t:.6g} s: "
                                  f"`{names[worst]}` is {x[worst]:.6g}; {_ADVICE}")
        x_dot, tau_d = rate(t, x)
        with np.errstate(invalid="ignore", over="ignore"):
            speed = np.where(np.isfinite(x_dot), np.abs(x_dot) / (1 + np.abs(x)), np.inf)
        worst = int(np.argmax(speed))
        raise SimulationError(
            f"the simulation {why} at t = {t:.6g} s: `{names[worst]}` changes at "
            f"{x_dot[worst]:.3g} {_per_second(units[worst])} there, under the disturbance "
            "torque "
            f"[{tau_d[0]:.3g}, {tau_d[1]:.3g}] N m; {_ADVICE}")
    if status == FN_FAILED:
        raise SimulationError(f"a generated function failed at t = {t:.6g} s")


def _check_bounds(bounds: RunBounds, t: np.ndarray, nu: np.ndarray, theta_e: np.ndarray,
                  tau: np.ndarray, sampled: bool) -> None:
    """Raise if the run left the bounds of its scenario (:func:`~.limits.first_breach`);
    the common case, well inside them (a NaN is not), costs four reductions."""
    if (np.abs(nu[:, 0]).max() <= bounds.speed and np.abs(nu[:, 1]).max() <= bounds.turn_rate
            and np.abs(theta_e).max() <= bounds.heading_error
            and np.abs(tau).max() <= bounds.torque):
        return
    where = first_breach(bounds, t, nu, theta_e, tau)
    if where is not None:
        raise SimulationError(f"the simulation diverged {where}; nothing was written (try "
                              + ("other gains or a higher controller_rate)" if sampled else
                                 "other gains, a smaller step h or tolerances)"))


def _check_controller_state(t: float, xc: np.ndarray, names) -> None:
    """Raise for a sampled controller state that is not finite or beyond
    :data:`DIVERGED_LIMIT` (the continuous loop's integrator checks its own)."""
    bad = ~np.isfinite(xc) | (np.abs(xc) > DIVERGED_LIMIT)
    if bad.any():
        worst = int(np.argmax(bad))
        raise SimulationError(f"the simulation diverged at t = {t:.6g} s: `{names[worst]}` "
                              f"is {xc[worst]:.6g}; {_ADVICE}")

"""Simulation scenarios: robot, plant, gains, reference, initial state, disturbance,
horizon and step size, as frozen, validated dataclasses (:class:`Scenario`,
:class:`Disturbance`, :class:`Sensors`); :mod:`dcl_sym.sim.scenario_toml` reads them
from TOML and applies ``--set`` overrides.  The dataclass defaults are the paper's
scenario.

A scenario that cannot be simulated faithfully is refused with :class:`ScenarioError`
naming the field, the condition and the value: disturbance steps that overlap or start
after the horizon, a controller rate below :func:`min_controller_rate` or too low for the
loop's fastest mode, a measurement delay as long as the run
(:func:`dcl_sym.sim.limits.check_sampling`), sensors or a firmware step in a
continuous-time run.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from ..controllers import CONTROLLERS
from ..controllers.inner_loop import check_structure
from ..core.params import RobotParams
from ..core.reference import REFERENCES
from ..errors import ParameterError, ParameterTypeError, ScenarioError
from ..runtime.compiled import METHODS
from .actuators import Actuators
from .limits import check_sampling, limited, scenario_params
from .physics import PlantPhysics
from .timing import Timing, whole
from .wheels import Wheels

__all__ = [
    "MIN_CONTROLLER_RATE",
    "MIN_SAMPLES_PER_RUN",
    "SIMULATION_KEYS",
    "Disturbance",
    "FIRMWARE_CHOICES",
    "Scenario",
    "ScenarioError",
    "finite",
    "min_controller_rate",
    "Sensors",
]


#: The least number of controller samples over a run with a sampled controller.
MIN_SAMPLES_PER_RUN = 100
#: The least sample rate of a sampled controller [Hz]: the outer loop's time constants
#: are about 1/k = 0.25-0.5 s at the paper's gains and the figure-eight turns at about
#: 1 rad/s, so 20 Hz gives 5 to 10 samples per time constant of the slower dynamics.
#: (Rates below 500 Hz are valid runs but may let the fast observer loop grow: a run that
#: diverges stops with a SimulationError.)
MIN_CONTROLLER_RATE = 20.0
#: ``[controller] firmware``: "" (the generated CasADi step) or a firmware precision.
FIRMWARE_CHOICES = ("", "f32", "f64")
#: ``[simulation]`` keys: the Scenario fields of the same names.
SIMULATION_KEYS = ("T", "h", "controller_rate", "method", "rtol", "atol", "h_max",
                   "record_dt")


def min_controller_rate(T: float) -> float:
    """The least ``controller_rate`` [Hz] of a sampled run of horizon ``T`` [s]:
    ``max(MIN_SAMPLES_PER_RUN / T, MIN_CONTROLLER_RATE)``."""
    return max(MIN_SAMPLES_PER_RUN / T, MIN_CONTROLLER_RATE)


def finite(name: str, value: Any, allow_inf: bool = False) -> float:
    """``value`` as a float: a real number, finite (or, with ``allow_inf``, +inf)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(f"`{name}` must be a real number, got {value!r}")
    if allow_inf and (math.isnan(value) or value == -math.inf):
        raise ScenarioError(f"`{name}` must be a number or inf, got {value}")
    if not allow_inf and not math.isfinite(value):
        raise ScenarioError(f"`{name}` must be finite, got {value}")
    return float(value)


@dataclass(frozen=True)
class Disturbance:
    """A piecewise-constant wheel torque [N m]: ``base``, and ``value`` on each step
    ``[start, end)`` [s] of ``steps``.

    Parameters
    ----------
    base : float
        The torque outside every step [N m].
    steps : tuple of (float, float, float)
        ``(start, end, value)`` of each step: the torque is ``value`` [N m] on
        ``[start, end)`` [s], with ``0 <= start < end``.

    Steps must not overlap (one may end where the next starts): where two would overlap
    it is not clear whether they add or one wins, so the overlap is refused; give the
    sum on the common interval as a step of its own.

    Examples
    --------
    >>> from dcl_sym import Disturbance
    >>> d = Disturbance(base=20.0, steps=((5.0, 10.0, 40.0),))
    >>> d.at(1.0), d.at(6.0)
    (20.0, 40.0)
    """

    base: float = 0.0
    steps: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "base", finite("base", self.base))
        if not isinstance(self.steps, (list, tuple)):
            raise ScenarioError(f"`steps` must be a list of [start, end, value], got "
                                f"{self.steps!r}")
        steps = []
        for k, step in enumerate(self.steps):
            if not isinstance(step, (list, tuple)) or len(step) != 3:
                raise ScenarioError(f"disturbance step {k} must be [start, end, value], got "
                                    f"{step!r}")
            start, end, value = (finite(f"steps[{k}]", v) for v in step)
            if not 0 <= start < end:
                raise ScenarioError(
                    f"disturbance step {k} must have 0 <= start < end, got [{start}, {end}]"
                )
            steps.append((start, end, value))
        order = sorted(range(len(steps)), key=lambda k: steps[k][0])
        for a, b in zip(order[:-1], order[1:], strict=True):
            if steps[b][0] < steps[a][1]:
                raise ScenarioError(
                    f"disturbance steps {a} {list(steps[a])} and {b} {list(steps[b])} overlap "
                    f"on [{steps[b][0]:g}, {min(steps[a][1], steps[b][1]):g}) s; steps must not "
                    "overlap: split them and give the sum on the common interval as its own step"
                )
        object.__setattr__(self, "steps", tuple(steps))

    def at(self, t: float | np.ndarray) -> float | np.ndarray:
        """The torque at time(s) t."""
        t = np.asarray(t, dtype=float)
        value = np.full(t.shape, self.base)
        for start, end, v in self.steps:
            value = np.where((start <= t) & (t < end), v, value)
        return value if value.ndim else float(value)

    def switch_times(self) -> set[float]:
        return {t for start, end, _ in self.steps for t in (start, end)}


@dataclass(frozen=True)
class Sensors:
    """What a sampled controller measures (``[sensors]``): at each sample the true
    posture and velocity, with white Gaussian noise, the velocity from quantized wheel
    encoders, delayed by whole samples.  The defaults measure the truth.

    Parameters
    ----------
    q_noise : (3,) floats
        Standard deviations of the noise on the measured posture [m, m, rad], >= 0.
    nu_noise : (2,) floats
        Standard deviations of the noise on the measured velocity [m/s, rad/s], >= 0
        (added after the encoders, when they are on).
    seed : int
        Seed of the noise generator (``numpy.random.default_rng``), >= 0: the same seed
        gives the same run.
    encoder_ticks : int
        Encoder ticks per wheel revolution, >= 0; 0: the velocity is measured exactly.
        Otherwise each wheel's angle phi (phi_dot = (v -+ R omega) / r, left/right, with
        the plant's R and r) is counted in steps of 2 pi / ticks, each wheel's speed is
        the change of its count over the sample time, and nu follows from the two wheel
        speeds with the controller's model R and r.
    delay : int
        Measurement delay in whole samples, >= 0 and shorter than the run: the step at
        sample k gets the measurement of sample max(k - delay, 0).

    Examples
    --------
    >>> from dcl_sym import Sensors
    >>> Sensors().ideal, Sensors(encoder_ticks=1024, delay=1).ideal
    (True, False)
    """

    q_noise: tuple[float, float, float] = (0.0, 0.0, 0.0)
    nu_noise: tuple[float, float] = (0.0, 0.0)
    seed: int = 0
    encoder_ticks: int = 0
    delay: int = 0

    def __post_init__(self) -> None:
        for name, units in (("q_noise", "m, m, rad"), ("nu_noise", "m/s, rad/s")):
            value = getattr(self, name)
            size = len(units.split(", "))
            given = list(value) if isinstance(value, (list, tuple)) else value
            if not isinstance(value, (list, tuple)) or len(value) != size or not all(
                    not isinstance(v, bool) and isinstance(v, (int, float))
                    and math.isfinite(v) and v >= 0 for v in value):
                raise ScenarioError(f"`sensors.{name}` must be {size} standard deviations "
                                    f">= 0 [{units}], got {given!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        object.__setattr__(self, "seed", whole("sensors.seed", self.seed, ""))
        object.__setattr__(self, "encoder_ticks", whole(
            "sensors.encoder_ticks", self.encoder_ticks, "of ticks per revolution (0: ideal) "))
        object.__setattr__(self, "delay", whole("sensors.delay", self.delay, "of samples "))

    @property
    def ideal(self) -> bool:
        """True if the sensors measure the truth (no noise, no encoders, no delay)."""
        return (not any(self.q_noise) and not any(self.nu_noise) and not self.encoder_ticks
                and not self.delay)

    def describe(self) -> str:
        """The settings that make them non-ideal, as ``sensors.key = value``."""
        default = Sensors()
        return ", ".join(f"`sensors.{f.name}` = {_shown(getattr(self, f.name))}"
                         for f in fields(self) if f.name != "seed"
                         and getattr(self, f.name) != getattr(default, f.name))


def _values(params: Any) -> dict:
    """The fields of a flat parameter dataclass (numbers and words, as robot, plant and
    gains are) by name: what ``dataclasses.asdict`` gives it, without its recursion and
    deep copies (a nested dataclass would fail the JSON of a record or a sweep)."""
    return {f.name: getattr(params, f.name) for f in fields(params)}


def _shown(value: Any) -> str:
    return f"[{', '.join(f'{v:g}' for v in value)}]" if isinstance(value, tuple) else str(value)


def _paper_left() -> Disturbance:
    # tau_dl: 20 N m, 40 on [5 s, 10 s) (the paper's "kN" can only be N m, see
    # docs/guide/assumptions.md)
    return Disturbance(20.0, ((5.0, 10.0, 40.0),))


def _paper_right() -> Disturbance:
    # tau_dr: 25 N m, 55 on [2.5 s, 7.5 s)
    return Disturbance(25.0, ((2.5, 7.5, 55.0),))


@dataclass(frozen=True)
class Scenario:
    """One closed-loop simulation.

    Parameters
    ----------
    robot : RobotParams
        The robot model the controller uses.
    gains : gains dataclass of the controller
        The controller's gains (an instance of ``Controller.gains``; default: its own).
    plant : RobotParams or None
        The simulated robot; None means the same as ``robot``.
    reference : str
        A name of :data:`dcl_sym.core.reference.REFERENCES`.
    q_e0 : (3,) floats
        Initial posture error [m, m, rad]; the robot's posture follows by inverting the
        error transform at t = 0.
    nu0 : (2,) floats
        Initial velocity [m/s, rad/s].
    left, right : Disturbance
        Wheel disturbance torques.
    T : float
        Horizon [s].
    h : float
        Largest step [s] of the fixed-step method ``"rk4"``; each interval between
        disturbance switches (and controller samples) is split into equal steps.
    tau_max : (2,) floats
        The simulated actuators' torque limit per wheel [N m] (> 0; infinite: none):
        the plant gets the demand saturated to it (``[actuators] tau_max``, a number for
        both wheels or [left, right]).
    controller : str
        A name of :data:`dcl_sym.controllers.CONTROLLERS` (``"paper"``: the paper's
        controller with the toolkit's derived laws; ``"paper_printed"``: as printed).
    other_gains : tuple of (str, gains)
        Gains given for other controllers (used when the scenario switches to one of
        them); ``gains`` are always those of ``controller``.
    controller_rate : float
        0 for the continuous-time controller; otherwise the sample rate [Hz] of the
        discrete controller step with zero-order hold, at least
        :func:`min_controller_rate` (T) and the Nyquist rate of the loop's fastest mode
        (:func:`dcl_sym.sim.limits.check_sampling`).
    method : {"dopri5", "rk4", "lawson5"}
        The compiled integrator: adaptive Dormand-Prince 5(4) with error control
        (``rtol``, ``atol``, ``h_max``), fixed-step RK4 (``h``), or the exponential
        (Lawson) Dormand-Prince 5(4) that takes the inner loop's linear part exactly
        (:mod:`dcl_sym.sim.expint`; the paper's controller on a plant equal to its model,
        continuous time, no torque limit).  All land on every disturbance switch and
        controller sample.
    rtol, atol : float
        Relative and absolute error tolerance of ``"dopri5"``, in (0, 1).
    h_max : float
        Largest step [s] of ``"dopri5"``.
    record_dt : float
        Spacing [s] of the record (t = k record_dt, plus every disturbance switch and
        T), filled from the integrator's dense output; 0 records the solution itself
        (every accepted step).  Metrics never depend on it: they are computed from the
        solution.
    sensors : Sensors
        What a sampled controller measures (noise, encoders, delay); the default measures
        the truth.  Non-ideal sensors need ``controller_rate > 0``.
    firmware : {"", "f32", "f64"}
        "" steps the generated CasADi controller step; "f32" or "f64" the shipped
        firmware step of that precision (:class:`dcl_sym.runtime.firmware.FirmwareController`,
        with limits ``tau_max``, anti-windup, heading unwrap and guards).  Needs
        ``controller_rate > 0``.
    physics : PlantPhysics
        How the plant is simulated (``[plant] engine``, ``I_w``, ``m_w``, ``friction``,
        ``timestep``): the toolkit's model (default) or MuJoCo, which needs
        ``controller_rate > 0``.
    timing : Timing
        When a sampled controller's step runs (``[timing]``: jitter, overruns); the
        default is nominal.  Non-nominal timing needs ``controller_rate > 0``.
    actuators : Actuators
        The actuators' lag, deadband and rate limit (``[actuators]``); the default is
        ideal.  Non-ideal actuators need ``controller_rate > 0``.
    plant_wheels, robot_wheels : Wheels
        Each wheel's radius on the plant (``[plant] r_left, r_right``) and in the
        controller's model (``[robot] r_left, r_right``); by default the robot's ``r``.
        Unequal radii need ``controller_rate > 0``.

    Every disturbance step must start before ``T`` (one that starts later would never
    act); a step may end after ``T`` (it then lasts to the end of the run).

    Examples
    --------
    >>> from dcl_sym import Disturbance, Scenario
    >>> s = Scenario(T=2.0, reference="circle", left=Disturbance(), right=Disturbance())
    >>> s.controller, s.T
    ('paper', 2.0)
    >>> s.with_controller("kanayama_ct").controller
    'kanayama_ct'
    """

    robot: RobotParams = field(default_factory=RobotParams)
    gains: Any = None
    plant: RobotParams | None = None
    reference: str = "figure_eight"
    q_e0: tuple[float, float, float] = (0.2, -0.2, -math.pi / 2)
    nu0: tuple[float, float] = (0.0, 0.0)
    left: Disturbance = field(default_factory=_paper_left)
    right: Disturbance = field(default_factory=_paper_right)
    T: float = 4 * math.pi
    h: float = 5e-4
    tau_max: tuple[float, float] = (math.inf, math.inf)
    controller: str = "paper"
    other_gains: tuple = ()
    controller_rate: float = 0.0
    method: str = "dopri5"
    rtol: float = 1e-6
    atol: float = 1e-6
    h_max: float = 0.05
    record_dt: float = 1e-3
    sensors: Sensors = field(default_factory=Sensors)
    firmware: str = ""
    physics: PlantPhysics = field(default_factory=PlantPhysics)
    timing: Timing = field(default_factory=Timing)
    actuators: Actuators = field(default_factory=Actuators)
    plant_wheels: Wheels = field(default_factory=Wheels)
    robot_wheels: Wheels = field(default_factory=Wheels)

    def __post_init__(self) -> None:
        for name, kind, what in (("robot", RobotParams, "RobotParams"),
                                 ("plant", RobotParams | None, "RobotParams or None"),
                                 ("left", Disturbance, "Disturbance"),
                                 ("right", Disturbance, "Disturbance"),
                                 ("sensors", Sensors, "Sensors"),
                                 ("physics", PlantPhysics, "PlantPhysics")):
            if not isinstance(getattr(self, name), kind):
                raise ParameterTypeError(f"`{name}` must be a {what}, got "
                                         f"{getattr(self, name)!r}")
        if self.reference not in REFERENCES:
            raise ScenarioError(
                f"`reference` must be one of {sorted(REFERENCES)}, got {self.reference!r}"
            )
        if self.controller not in CONTROLLERS:
            raise ScenarioError(f"unknown controller {self.controller!r}; known: "
                             f"{', '.join(CONTROLLERS)}")
        descriptor = CONTROLLERS[self.controller]
        if self.gains is None:
            object.__setattr__(self, "gains", dict(self.other_gains).get(
                self.controller, descriptor.default_gains()))
        if not isinstance(self.gains, descriptor.gains):
            raise ScenarioError(f"`gains` of controller `{self.controller}` must be "
                             f"{descriptor.gains.__name__}, got {type(self.gains).__name__}")
        for name, gains in self.other_gains:
            if name not in CONTROLLERS or not isinstance(gains, CONTROLLERS[name].gains):
                raise ScenarioError(f"`other_gains` must pair a controller with its gains, "
                                 f"got {name!r}: {type(gains).__name__}")
        limits = self.tau_max
        if isinstance(limits, (int, float)) and not isinstance(limits, bool):
            limits = (limits, limits)
        limits = tuple(finite("tau_max", v, allow_inf=True) for v in limits)
        if len(limits) != 2 or not all(v > 0 for v in limits):
            raise ScenarioError(f"`tau_max` must be > 0 per wheel (inf: no limit), got "
                             f"{list(limits)}")
        object.__setattr__(self, "tau_max", limits)
        for name, size in (("q_e0", 3), ("nu0", 2)):
            value = tuple(getattr(self, name))
            if len(value) != size:
                raise ScenarioError(f"`{name}` must have {size} values, got {len(value)}")
            object.__setattr__(self, name, tuple(finite(name, v) for v in value))
        for name in ("T", "h"):
            value = finite(name, getattr(self, name))
            if not value > 0:
                raise ScenarioError(f"`{name}` must be > 0, got {value}")
            object.__setattr__(self, name, value)
        if self.h > self.T:
            raise ScenarioError(f"`h` must be <= T = {self.T:g} s, got {self.h}")
        if self.method not in METHODS:
            raise ScenarioError(f"`method` must be one of {tuple(METHODS)}, got {self.method!r}")
        for name in ("rtol", "atol"):
            value = finite(name, getattr(self, name))
            if not 0 < value < 1:
                raise ScenarioError(f"`{name}` must be in (0, 1), got {value}")
            object.__setattr__(self, name, value)
        h_max = finite("h_max", self.h_max)
        if not h_max > 0:
            raise ScenarioError(f"`h_max` must be > 0, got {h_max}")
        object.__setattr__(self, "h_max", h_max)
        record_dt = finite("record_dt", self.record_dt)
        if record_dt < 0:
            raise ScenarioError(f"`record_dt` must be >= 0 (0: every step), got {record_dt}")
        object.__setattr__(self, "record_dt", record_dt)
        rate = finite("controller_rate", self.controller_rate)
        if rate < 0:
            raise ScenarioError(f"`controller_rate` must be >= 0 (0: continuous), got {rate}")
        object.__setattr__(self, "controller_rate", rate)
        if not isinstance(self.sensors, Sensors):
            raise ScenarioError(f"`sensors` must be a Sensors, got {self.sensors!r}")
        if self.firmware not in FIRMWARE_CHOICES:
            raise ScenarioError(f"`controller.firmware` must be one of "
                                f"{', '.join(map(repr, FIRMWARE_CHOICES))} (\"\": the "
                                f"generated CasADi step), got {self.firmware!r}")
        if not isinstance(self.physics, PlantPhysics):
            raise ScenarioError(f"`physics` must be a PlantPhysics, got {self.physics!r}")
        self.physics.check(self.plant_params)
        for name, cls in (("timing", Timing), ("actuators", Actuators),
                          ("plant_wheels", Wheels), ("robot_wheels", Wheels)):
            if not isinstance(getattr(self, name), cls):
                raise ScenarioError(f"`{name}` must be a {cls.__name__}, got "
                                    f"{getattr(self, name)!r}")
        self._check_against_horizon()
        self._check_sampled_only()
        self._check_method()
        check_sampling(self)

    def _check_method(self) -> None:
        """``"lawson5"`` takes the inner loop of the paper's controller exactly: the
        continuous-time loop of that controller on a plant equal to its model, without
        torque limits (:func:`dcl_sym.controllers.inner_loop.check_structure`)."""
        if self.method != "lawson5":
            return
        if self.controller_rate > 0:
            raise ScenarioError(
                f"`method` = 'lawson5' integrates the continuous-time closed loop; a sampled "
                f"controller (`controller_rate` = {self.controller_rate:g} Hz) needs 'dopri5' "
                "or 'rk4'")
        if limited(self):
            raise ScenarioError(
                f"`method` = 'lawson5' needs no torque limit (the anti-windup rule changes "
                f"the inner loop), got `actuators.tau_max` = {list(self.tau_max)}; use "
                "'dopri5'")
        try:
            check_structure(self.descriptor, *scenario_params(self))
        except ParameterError as err:
            raise ScenarioError(f"`method` = 'lawson5': {err}") from None

    def _check_sampled_only(self) -> None:
        """Sensors, timing, actuator dynamics, unequal wheels and the firmware step act in
        the sampled chain only."""
        if self.controller_rate > 0:
            return
        wheels = [f"`{side}.{k}` = {v:g}" for side, w, r in (
            ("plant", self.plant_wheels, self.plant_params.r),
            ("robot", self.robot_wheels, self.robot.r)) if not w.equal(r)
            for k, v in w.given().items()]
        given = ([f"`controller.firmware` = {self.firmware!r}"] if self.firmware else []) + (
            [self.sensors.describe()] if not self.sensors.ideal else []) + (
            ['`plant.engine` = "mujoco"'] if self.physics.engine == "mujoco" else []) + (
            [self.timing.describe()] if not self.timing.nominal else []) + (
            [self.actuators.describe()] if not self.actuators.ideal else []) + wheels
        if given:
            raise ScenarioError(
                f"{' and '.join(given)} need a sampled controller: `simulation.controller_rate` "
                "must be > 0 (e.g. --set simulation.controller_rate=1000), got 0 "
                "(continuous-time controller)")

    def _check_against_horizon(self) -> None:
        """The checks that need T: disturbance steps and the controller rate."""
        late = [(side, k, step) for side in ("left", "right")
                for k, step in enumerate(getattr(self, side).steps) if step[0] >= self.T]
        if late:
            sides = sorted({side for side, _, _ in late})
            raise ScenarioError(
                f"disturbance steps must start before T = {self.T:g} s (a later one would "
                "never act), got " + ", ".join(
                    f"`disturbance.{side}.steps[{k}]` = [{', '.join(f'{v:g}' for v in step)}]"
                    for side, k, step in late)
                + "; remove them (" + " ".join(f"--set disturbance.{side}.steps=[]"
                                               for side in sides)
                + "), move them, or lengthen T"
            )
        minimum = min_controller_rate(self.T)
        if 0 < self.controller_rate < minimum:
            raise ScenarioError(
                f"`controller_rate` must be 0 (continuous) or >= {minimum:g} Hz "
                f"(at least {MIN_SAMPLES_PER_RUN} samples over T = {self.T:g} s and at least "
                f"{MIN_CONTROLLER_RATE:g} Hz), got {self.controller_rate:g}"
            )

    @property
    def plant_params(self) -> RobotParams:
        return self.robot if self.plant is None else self.plant

    @property
    def descriptor(self):
        """The :class:`dcl_sym.controllers.Controller` of ``controller``."""
        return CONTROLLERS[self.controller]

    def with_controller(self, name: str) -> Scenario:
        """The same scenario with controller ``name``: its gains from ``other_gains``
        if the scenario gives them, else its own defaults; the current gains are kept
        in ``other_gains`` for a switch back."""
        if name == self.controller:
            return self
        kept = {**dict(self.other_gains), self.controller: self.gains}
        gains = kept.pop(name, None)
        return replace(self, controller=name, gains=gains,
                       other_gains=tuple(sorted(kept.items())))

    def as_toml_dict(self) -> dict:
        """The scenario in the TOML layout (for the record kept with results, and the
        hash of a sweep's run: a sweep makes it once per run)."""
        return {
            "robot": {**_values(self.robot), **self.robot_wheels.given()},
            "plant": {**_values(self.plant_params), **_values(self.physics),
                      **self.plant_wheels.given()},
            "controller": {"name": self.controller, "firmware": self.firmware},
            "gains": {**_values(self.gains),
                      **{name: _values(gains) for name, gains in self.other_gains}},
            "reference": {"name": self.reference},
            "initial": {"q_e": list(self.q_e0), "nu": list(self.nu0)},
            "disturbance": {
                side: {"base": d.base, "steps": [list(s) for s in d.steps]}
                for side, d in (("left", self.left), ("right", self.right))
            },
            "actuators": {"tau_max": list(self.tau_max), **_values(self.actuators)},
            "timing": _values(self.timing),
            "sensors": {f.name: list(v) if isinstance(v := getattr(self.sensors, f.name), tuple)
                        else v for f in fields(Sensors)},
            "simulation": {key: getattr(self, key) for key in SIMULATION_KEYS},
        }

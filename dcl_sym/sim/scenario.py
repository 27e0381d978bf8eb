"""Simulation scenarios: robot, plant, gains, reference, initial state, disturbance,
horizon and step size, read from TOML; the paper's scenario is the default.

A scenario file has the sections ``[controller]`` (``name``, a key of
:data:`dcl_sym.controllers.CONTROLLERS`), ``[robot]`` (the controller's model),
``[plant]`` (the simulated robot; defaults to the robot), ``[gains]`` (the gains of the
named controller; a table ``[gains.NAME]`` gives those of controller NAME, used when the
scenario switches to it), ``[reference]`` (``name``), ``[initial]`` (``q_e``, ``nu``),
``[disturbance.left]`` / ``[disturbance.right]`` (``base`` and ``steps`` = list of
``[start, end, value]``), ``[actuators]`` (``tau_max``), ``[sensors]`` (``q_noise``,
``nu_noise``, ``seed``, ``encoder_ticks``, ``delay``: what a sampled controller measures,
:class:`Sensors`) and ``[simulation]`` (``T``, ``controller_rate``, ``method``,
``rtol``, ``atol``, ``h_max``, ``h``, ``record_dt``).  ``[controller]`` also takes
``firmware`` (``"f32"`` or ``"f64"``: a sampled run steps the shipped firmware step).
``[initial]`` also takes the components ``x_e``, ``y_e``, ``theta_e``, ``v``, ``omega``
one by one, and a disturbance ``step``
(the value of its first step).  :func:`with_overrides` applies ``section.key=value``
settings (the value in TOML syntax), as ``dcl-sym simulate --set`` and ``sweep --vary``.

A scenario that cannot be simulated faithfully is refused with :class:`ScenarioError`
naming the field, the condition and the value: disturbance steps that overlap or start
after the horizon, a controller rate below :func:`min_controller_rate`, sensors or a
firmware step in a continuous-time run.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers import CONTROLLERS
from ..core.params import RobotParams
from ..core.reference import REFERENCES
from ..errors import ScenarioError
from ..runtime.compiled import METHODS

__all__ = [
    "MIN_CONTROLLER_RATE",
    "MIN_SAMPLES_PER_RUN",
    "Disturbance",
    "FIRMWARE_CHOICES",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "min_controller_rate",
    "paper_scenario",
    "Sensors",
    "with_overrides",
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


def min_controller_rate(T: float) -> float:
    """The least ``controller_rate`` [Hz] of a sampled run of horizon ``T`` [s]:
    ``max(MIN_SAMPLES_PER_RUN / T, MIN_CONTROLLER_RATE)``."""
    return max(MIN_SAMPLES_PER_RUN / T, MIN_CONTROLLER_RATE)


def _finite(name: str, value: Any, allow_inf: bool = False) -> float:
    """``value`` as a float: a real number, finite (or, with ``allow_inf``, +inf)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"`{name}` must be a real number, got {value!r}")
    if allow_inf and (math.isnan(value) or value == -math.inf):
        raise ValueError(f"`{name}` must be a number or inf, got {value}")
    if not allow_inf and not math.isfinite(value):
        raise ValueError(f"`{name}` must be finite, got {value}")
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
    """

    base: float = 0.0
    steps: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "base", _finite("base", self.base))
        if not isinstance(self.steps, (list, tuple)):
            raise ScenarioError(f"`steps` must be a list of [start, end, value], got "
                                f"{self.steps!r}")
        steps = []
        for k, step in enumerate(self.steps):
            if not isinstance(step, (list, tuple)) or len(step) != 3:
                raise ValueError(f"disturbance step {k} must be [start, end, value], got {step!r}")
            start, end, value = (_finite(f"steps[{k}]", v) for v in step)
            if not 0 <= start < end:
                raise ValueError(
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


def _whole(name: str, value: Any, what: str) -> int:
    """A whole number >= 0 (an integral float, as a sweep gives, is accepted)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and float(value).is_integer() and value >= 0):
        raise ScenarioError(f"`{name}` must be a whole number {what}>= 0, got {value!r}")
    return int(value)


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
        Measurement delay in whole samples, >= 0: the step at sample k gets the
        measurement of sample max(k - delay, 0).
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
        object.__setattr__(self, "seed", _whole("sensors.seed", self.seed, ""))
        object.__setattr__(self, "encoder_ticks", _whole(
            "sensors.encoder_ticks", self.encoder_ticks, "of ticks per revolution (0: ideal) "))
        object.__setattr__(self, "delay", _whole("sensors.delay", self.delay, "of samples "))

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


def _shown(value: Any) -> str:
    return f"[{', '.join(f'{v:g}' for v in value)}]" if isinstance(value, tuple) else str(value)


def _paper_left() -> Disturbance:
    # tau_dl: 20 N m, 40 on [5 s, 10 s) (the paper's "kN" can only be N m, see README)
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
        A name of :data:`dcl_sym.reference.REFERENCES`.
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
        :func:`min_controller_rate` (T).
    method : {"dopri5", "rk4"}
        The compiled integrator: adaptive Dormand-Prince 5(4) with error control
        (``rtol``, ``atol``, ``h_max``) or fixed-step RK4 (``h``).  Both land on every
        disturbance switch and controller sample.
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
        firmware step of that precision (:class:`dcl_sym.firmware.FirmwareController`,
        with limits ``tau_max``, anti-windup, heading unwrap and guards).  Needs
        ``controller_rate > 0``.

    Every disturbance step must start before ``T`` (one that starts later would never
    act); a step may end after ``T`` (it then lasts to the end of the run).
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

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ValueError(
                f"`reference` must be one of {sorted(REFERENCES)}, got {self.reference!r}"
            )
        if self.controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {self.controller!r}; known: "
                             f"{', '.join(CONTROLLERS)}")
        descriptor = CONTROLLERS[self.controller]
        if self.gains is None:
            object.__setattr__(self, "gains", dict(self.other_gains).get(
                self.controller, descriptor.default_gains()))
        if not isinstance(self.gains, descriptor.gains):
            raise ValueError(f"`gains` of controller `{self.controller}` must be "
                             f"{descriptor.gains.__name__}, got {type(self.gains).__name__}")
        for name, gains in self.other_gains:
            if name not in CONTROLLERS or not isinstance(gains, CONTROLLERS[name].gains):
                raise ValueError(f"`other_gains` must pair a controller with its gains, "
                                 f"got {name!r}: {type(gains).__name__}")
        limits = self.tau_max
        if isinstance(limits, (int, float)) and not isinstance(limits, bool):
            limits = (limits, limits)
        limits = tuple(_finite("tau_max", v, allow_inf=True) for v in limits)
        if len(limits) != 2 or not all(v > 0 for v in limits):
            raise ValueError(f"`tau_max` must be > 0 per wheel (inf: no limit), got "
                             f"{list(limits)}")
        object.__setattr__(self, "tau_max", limits)
        for name, size in (("q_e0", 3), ("nu0", 2)):
            value = tuple(getattr(self, name))
            if len(value) != size:
                raise ValueError(f"`{name}` must have {size} values, got {len(value)}")
            object.__setattr__(self, name, tuple(_finite(name, v) for v in value))
        for name in ("T", "h"):
            value = _finite(name, getattr(self, name))
            if not value > 0:
                raise ValueError(f"`{name}` must be > 0, got {value}")
            object.__setattr__(self, name, value)
        if self.h > self.T:
            raise ValueError(f"`h` must be <= T = {self.T:g} s, got {self.h}")
        if self.method not in METHODS:
            raise ValueError(f"`method` must be one of {tuple(METHODS)}, got {self.method!r}")
        for name in ("rtol", "atol"):
            value = _finite(name, getattr(self, name))
            if not 0 < value < 1:
                raise ValueError(f"`{name}` must be in (0, 1), got {value}")
            object.__setattr__(self, name, value)
        h_max = _finite("h_max", self.h_max)
        if not h_max > 0:
            raise ValueError(f"`h_max` must be > 0, got {h_max}")
        object.__setattr__(self, "h_max", h_max)
        record_dt = _finite("record_dt", self.record_dt)
        if record_dt < 0:
            raise ValueError(f"`record_dt` must be >= 0 (0: every step), got {record_dt}")
        object.__setattr__(self, "record_dt", record_dt)
        rate = _finite("controller_rate", self.controller_rate)
        if rate < 0:
            raise ValueError(f"`controller_rate` must be >= 0 (0: continuous), got {rate}")
        object.__setattr__(self, "controller_rate", rate)
        if not isinstance(self.sensors, Sensors):
            raise ScenarioError(f"`sensors` must be a Sensors, got {self.sensors!r}")
        if self.firmware not in FIRMWARE_CHOICES:
            raise ScenarioError(f"`controller.firmware` must be one of "
                                f"{', '.join(map(repr, FIRMWARE_CHOICES))} (\"\": the "
                                f"generated CasADi step), got {self.firmware!r}")
        self._check_against_horizon()
        self._check_sampled_only()

    def _check_sampled_only(self) -> None:
        """Sensors and the firmware step act at controller samples only."""
        if self.controller_rate > 0:
            return
        given = ([f"`controller.firmware` = {self.firmware!r}"] if self.firmware else []) + (
            [self.sensors.describe()] if not self.sensors.ideal else [])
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
        """The scenario in the TOML layout (for the record kept with results)."""
        return {
            "robot": asdict(self.robot),
            "plant": asdict(self.plant_params),
            "controller": {"name": self.controller, "firmware": self.firmware},
            "gains": {**asdict(self.gains),
                      **{name: asdict(gains) for name, gains in self.other_gains}},
            "reference": {"name": self.reference},
            "initial": {"q_e": list(self.q_e0), "nu": list(self.nu0)},
            "disturbance": {
                side: {"base": d.base, "steps": [list(s) for s in d.steps]}
                for side, d in (("left", self.left), ("right", self.right))
            },
            "actuators": {"tau_max": list(self.tau_max)},
            "sensors": {f.name: list(v) if isinstance(v := getattr(self.sensors, f.name), tuple)
                        else v for f in fields(Sensors)},
            "simulation": {key: getattr(self, key) for key in _SIMULATION_KEYS},
        }


_SECTIONS = {"robot": RobotParams, "plant": RobotParams}
_SIMULATION_KEYS = ("T", "h", "controller_rate", "method", "rtol", "atol", "h_max",
                    "record_dt")
#: ``[initial]`` keys: the vectors, and their components by name.
_INITIAL = {"q_e": ("q_e0", 3), "nu": ("nu0", 2)}
_INITIAL_COMPONENTS = {
    "x_e": ("q_e0", 0), "y_e": ("q_e0", 1), "theta_e": ("q_e0", 2),
    "v": ("nu0", 0), "omega": ("nu0", 1),
}
#: ``[disturbance.SIDE]`` keys; ``step`` is the value of the first step.
_DISTURBANCE_KEYS = {"base", "steps", "step"}


def _unknown(section: str, key: str, known) -> ScenarioError:
    return ScenarioError(f"unknown key `{section}.{key}`; known: "
                         + ", ".join(f"{section}.{k}" for k in sorted(known)))


def _table(name: str, content: Any, what: str) -> dict:
    if not isinstance(content, dict):
        raise ScenarioError(f"`{name}` must be a table ({what}), got {content!r}")
    return content


def _list(name: str, value: Any, what: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"`{name}` must be a list ({what}), got {value!r}")
    return list(value)


def _initial(content: dict, base: Scenario) -> dict[str, tuple]:
    changes = {}
    for key in content:
        if key not in _INITIAL and key not in _INITIAL_COMPONENTS:
            raise _unknown("initial", key, {*_INITIAL, *_INITIAL_COMPONENTS})
    for key, (attr, size) in _INITIAL.items():
        if key in content:
            changes[attr] = tuple(_list(f"initial.{key}", content[key], f"{size} numbers"))
    for key, (attr, index) in _INITIAL_COMPONENTS.items():
        if key in content:
            vector = list(changes.get(attr, getattr(base, attr)))
            if index >= len(vector):
                raise ScenarioError(f"`initial.{key}`: `{attr}` has {len(vector)} values")
            vector[index] = _finite(f"initial.{key}", content[key])
            changes[attr] = tuple(vector)
    return changes


def _disturbance(side: str, profile: Any, current: Disturbance) -> Disturbance:
    name = f"disturbance.{side}"
    profile = _table(name, profile, "base, steps")
    for key in profile:
        if key not in _DISTURBANCE_KEYS:
            raise _unknown(name, key, _DISTURBANCE_KEYS)
    steps = _list(f"{name}.steps", profile.get("steps", current.steps),
                  "of [start, end, value]")
    if "step" in profile:
        if not steps:
            raise ScenarioError(f"`{name}.step` sets the value of the first step, but the "
                                f"{side} disturbance has no step")
        if isinstance(steps[0], (list, tuple)):
            steps[0] = (*steps[0][:2], profile["step"])
    try:
        return Disturbance(profile.get("base", current.base),
                           tuple(tuple(s) if isinstance(s, list) else s for s in steps))
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"`{name}`: {err}") from err


def _from_dict(data: dict, base: Scenario) -> Scenario:
    try:
        data = dict(data)
        later = {}
        if "controller" in data:
            base, later = _controller(_table("controller", data.pop("controller"),
                                             "a section"), base)
        if "gains" in data:
            base = _gains(_table("gains", data.pop("gains"), "a section"), base)
        return replace(base, **_changes(data, base), **later)
    except ScenarioError:
        raise
    except (TypeError, ValueError) as err:
        raise ScenarioError(str(err)) from err


def _controller(content: dict, base: Scenario) -> tuple[Scenario, dict]:
    """``[controller]``: ``name`` switches the scenario to that controller; ``firmware``
    is returned as a change to apply with the others (it is checked against the
    controller rate, which may be set in the same settings)."""
    for key in content:
        if key not in ("name", "firmware"):
            raise _unknown("controller", key, {"name", "firmware"})
    name = content.get("name", base.controller)
    if name not in CONTROLLERS:
        raise ScenarioError(f"unknown controller {name!r} (`controller.name`); known: "
                            f"{', '.join(CONTROLLERS)}")
    later = {"firmware": content["firmware"]} if "firmware" in content else {}
    return base.with_controller(name), later


def _gains(content: dict, base: Scenario) -> Scenario:
    """``[gains]``: keys are gains of the scenario's controller; a table ``[gains.NAME]``
    gives the gains of controller NAME (validated against its own dataclass)."""
    own = {k: v for k, v in content.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in content.items() if isinstance(v, dict)}
    given = dict(base.other_gains)
    given[base.controller] = base.gains
    for name, values in [(base.controller, own), *tables.items()]:
        if name not in CONTROLLERS:
            raise ScenarioError(f"`gains.{name}`: unknown controller {name!r}; known: "
                                f"{', '.join(CONTROLLERS)}")
        descriptor = CONTROLLERS[name]
        where = "gains" if name == base.controller and values is own else f"gains.{name}"
        for key in values:
            if key not in descriptor.gain_names:
                raise ScenarioError(
                    f"unknown key `{where}.{key}`: not a gain of controller `{name}`; "
                    f"known: {', '.join(descriptor.gain_names)}")
        current = given.get(name, descriptor.default_gains())
        try:
            given[name] = replace(current, **values)
        except (TypeError, ValueError) as err:
            raise ScenarioError(f"[{where}] (controller `{name}`) {err}") from err
    gains = given.pop(base.controller)
    return replace(base, gains=gains, other_gains=tuple(sorted(given.items())))


def _changes(data: dict, base: Scenario) -> dict[str, Any]:
    """The Scenario fields set by the TOML layout ``data``."""
    changes: dict[str, Any] = {}
    for section, content in data.items():
        content = _table(section, content, "a section")
        if section in _SECTIONS:
            cls = _SECTIONS[section]
            names = {f.name for f in fields(cls)}
            for key in content:
                if key not in names:
                    raise _unknown(section, key, names)
            current = getattr(base, "plant_params" if section == "plant" else section)
            try:
                changes[section] = replace(current, **content)
            except (TypeError, ValueError) as err:
                raise ScenarioError(f"[{section}] {err}") from err
        elif section == "reference":
            for key in content:
                if key != "name":
                    raise _unknown(section, key, {"name"})
            changes["reference"] = content.get("name", base.reference)
        elif section == "initial":
            changes.update(_initial(content, base))
        elif section == "disturbance":
            for side, profile in content.items():
                if side not in ("left", "right"):
                    raise _unknown(section, side, {"left", "right"})
                changes[side] = _disturbance(side, profile, getattr(base, side))
        elif section == "actuators":
            for key in content:
                if key != "tau_max":
                    raise _unknown(section, key, {"tau_max"})
            if "tau_max" in content:  # a number or [left, right]: Scenario checks it
                changes["tau_max"] = content["tau_max"]
        elif section == "sensors":
            names = {f.name for f in fields(Sensors)}
            for key in content:
                if key not in names:
                    raise _unknown(section, key, names)
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in content.items()}
            changes["sensors"] = replace(base.sensors, **values)
        elif section == "simulation":
            for key, value in content.items():
                if key not in _SIMULATION_KEYS:
                    raise _unknown(section, key, _SIMULATION_KEYS)
                changes[key] = value
        else:
            raise ScenarioError(f"unknown section `{section}`; known: controller, robot, "
                                "plant, actuators, sensors, gains, reference, initial, "
                                "disturbance, simulation")
    return changes


def paper_scenario() -> Scenario:
    """The paper's scenario (§5), from the shipped ``paper.toml``.

    Returns
    -------
    Scenario
        The paper's robot, gains, reference, initial error, disturbances and horizon.
    """
    text = resources.files("dcl_sym.sim").joinpath("scenarios/paper.toml").read_text()
    return _from_dict(tomllib.loads(text), Scenario())


def load_scenario(path: str | Path | None = None) -> Scenario:
    """A scenario from a TOML file; keys it leaves out keep the paper's values.

    Parameters
    ----------
    path : str or pathlib.Path or None
        The TOML scenario file (layout in the module docstring); None: the paper's
        scenario.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        The file cannot be read, is not valid TOML, or holds an unknown or invalid key.
    """
    if path is None:
        return paper_scenario()
    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as err:
        raise ScenarioError(f"cannot read the scenario {path}: {err.strerror or err}") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    return _from_dict(data, paper_scenario())


def with_overrides(scenario: Scenario, settings: list[str]) -> Scenario:
    """Apply ``section.key=value`` settings (value in TOML syntax, e.g. ``gains.mu=500``,
    ``initial.q_e=[0.1, 0, 0]``, ``initial.theta_e=0.5``, ``disturbance.left.base=0``,
    ``disturbance.left.step=60``), as ``dcl-sym simulate --set`` and the fields of
    ``dcl-sym sweep --vary``.

    Parameters
    ----------
    scenario : Scenario
        The scenario the settings change (it is not modified).
    settings : list of str
        ``section.key=value`` settings; values in the unit of their field (SI: m, rad,
        s, N m, kg, ...).

    Returns
    -------
    Scenario
        A new, validated scenario with the settings applied.

    Raises
    ------
    ScenarioError
        A malformed, conflicting, unknown or invalid setting.
    """
    data: dict = {}
    for setting in settings:
        if "=" not in setting:
            raise ScenarioError(f"a setting must be section.key=value, got {setting!r}")
        path, value_text = setting.split("=", 1)
        parts = path.strip().split(".")
        if len(parts) < 2 or not all(parts):
            raise ScenarioError(f"a setting must name section.key, got {path!r}")
        try:
            value = tomllib.loads(f"v = {value_text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = value_text.strip()  # a bare word, e.g. law=printed
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"`{path.strip()}` conflicts with another setting of "
                                    f"`{part}`")
        if isinstance(node.get(parts[-1]), dict):
            raise ScenarioError(f"`{path.strip()}` conflicts with another setting inside it")
        node[parts[-1]] = value
    return _from_dict(data, scenario)

"""What ``dcl-sym tune`` is asked for: the requirements (``[requirements]``), the plant set
(``[uncertainty]``) and the budget (``[tuning]``) of a scenario file, each validated up
front, and the plants of the set as scenarios.

**The plant set.** Each key of ``[uncertainty]`` names a scenario field through
:data:`UNCERTAINTY_KEYS` (``m -> plant.m``, ``delay -> sensors.delay``, ...) and gives a
range ``[low, high]``: *relative* for the robot's parameters (``m = [-0.2, 0.2]``: the
plant's mass from 0.8 to 1.2 times the scenario's), *absolute* for the sample chain's
stages (``delay = [1, 2]`` samples, ``lag = [0, 0.005]`` s), whose nominal value is the
scenario's.  A plant is the scenario with the fields set through the scenario's own
override machinery (:func:`dcl_sym.sim.scenario_toml.with_overrides`), so a stage key
works as soon as the scenario has the field; a key whose field the scenario does not
have yet is refused by name.  A range that is inverted, not finite, or excludes the
nominal model (relative: 0 outside it; absolute: the scenario's value outside it) is
refused before any work.

The set is the nominal scenario, the vertices of the box (all 2^n when 2^n <=
``vertices``, else ``vertices`` of them drawn without repeats) and ``samples``
Latin-hypercube points inside it (whole-number fields rounded), all seeded.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import DclError, ScenarioError
from ..sim.scenario import Scenario
from ..sim.scenario_toml import TUNE_SECTIONS, with_overrides
from ..sim.wheels import WHEEL_KEYS
from .sweep import latin_hypercube

__all__ = ["TUNE_SECTIONS", "UNCERTAINTY_KEYS", "Budget", "PlantPoint", "Requirements",
           "TuningInfeasible", "Uncertainty", "plant_set", "read_table"]

#: ``[uncertainty]`` key -> (scenario field, kind): "relative" (a fraction of the
#: nominal value), "absolute" (a value), "whole" (an absolute whole number).
UNCERTAINTY_KEYS: dict[str, tuple[str, str]] = {
    "m": ("plant.m", "relative"),
    "I": ("plant.I", "relative"),
    "d": ("plant.d", "relative"),
    "r": ("plant.r", "relative"),  # both wheels at once
    "r_left": ("plant.r_left", "relative"),
    "r_right": ("plant.r_right", "relative"),
    "lag": ("actuators.lag", "absolute"),
    "delay": ("sensors.delay", "whole"),
    "jitter": ("timing.jitter", "absolute"),
    "overrun_every": ("timing.overrun_every", "whole"),
}


class TuningInfeasible(DclError):
    """No candidate meets the hard requirements (exit 1: a result, not a mistake).

    Parameters
    ----------
    message : str
        The message, naming the binding requirement and its best value.
    binding : str
        The binding requirement's key (e.g. ``requirements.limit_fraction``).
    best : float
        The best value any candidate reached of it (its unit: the requirement's).
    """

    exit_code = 1

    def __init__(self, message: str, binding: str = "", best: float = math.nan) -> None:
        super().__init__(message)
        self.binding = binding
        self.best = best


def _number(where: str, value: Any, low: float = -math.inf, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value) or value < low or (strict and value == low):
        bound = "" if low == -math.inf else f" {'>' if strict else '>='} {low:g}"
        raise ScenarioError(f"`{where}` must be a finite number{bound}, got {value!r}")
    return float(value)


def _whole(where: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ScenarioError(f"`{where}` must be a whole number >= {low}, got {value!r}")
    return value


def read_table(cls, section: str, content: dict):
    """``cls`` (:class:`Requirements` or :class:`Budget`) from the keys of the table
    ``content`` of ``section``, an unknown key refused by name."""
    names = [f.name for f in fields(cls)]
    for key in content:
        if key not in names:
            raise ScenarioError(f"unknown key `{section}.{key}`; known: "
                                + ", ".join(f"{section}.{n}" for n in names))
    return cls(**content)


@dataclass(frozen=True)
class Requirements:
    """``[requirements]``: the hard ones (every plant, else no design) and the weights
    of the soft cost (the worst plant's is minimized).

    Parameters
    ----------
    epsilon : float
        The sampled loop's spectral radius must be <= 1 - epsilon at every frozen point,
        in (0, 1).
    margin_factor : float
        The sampled delay margin on the measured velocity, (L + 1) / rate for the
        largest velocity lag L of L samples the sampled loop bears (its hold and the
        motors' lag modelled), must be >= margin_factor times the chain's lag,
        D = (delay + 1) / rate [s] (delay samples, half a sample of the encoders'
        difference, half a sample of the hold), >= 0.
    limit_fraction : float
        The nominal run's share of time with a motor at its torque limit, in [0, 1].
    peak_torque : float
        The nominal run's peak torque must be within it and within the actuators' limit
        [N m], > 0 (inf: the actuators' limit alone).
    transient : float
        The soft cost's errors are measured after this time [s], >= 0.
    rms_weight : float
        Weight of the RMS position error after the transient [1/m], >= 0.
    variation_weight : float
        Weight of the torque's total variation per second (chatter) [s/(N m)], >= 0.
    effort_weight : float
        Weight of the control effort, the integral of the squared torques
        [1/(N^2 m^2 s)], >= 0.

    The soft cost J = rms_weight RMS + variation_weight TV + effort_weight effort is
    dimensionless.

    Examples
    --------
    >>> from dcl_sym import Requirements
    >>> Requirements().limit_fraction, Requirements(epsilon=1e-3).epsilon
    (0.05, 0.001)
    """

    epsilon: float = 1e-4
    margin_factor: float = 2.0
    limit_fraction: float = 0.05
    peak_torque: float = math.inf  # N m
    transient: float = 5.0
    rms_weight: float = 1.0  # 1/m
    variation_weight: float = 1e-5  # s/(N m)
    effort_weight: float = 0.0  # 1/(N^2 m^2 s)

    def __post_init__(self) -> None:
        where = "requirements."
        epsilon = _number(where + "epsilon", self.epsilon, 0.0, strict=True)
        if not epsilon < 1:
            raise ScenarioError(f"`requirements.epsilon` must be < 1, got {epsilon}")
        fraction = _number(where + "limit_fraction", self.limit_fraction, 0.0)
        if fraction > 1:
            raise ScenarioError(f"`requirements.limit_fraction` must be <= 1, got {fraction}")
        if isinstance(self.peak_torque, bool) or not isinstance(
                self.peak_torque, (int, float)) or not self.peak_torque > 0:
            raise ScenarioError(f"`requirements.peak_torque` must be a number > 0 [N m] (inf: "
                                f"the actuators' limit), got {self.peak_torque!r}")
        for name in ("margin_factor", "transient", "rms_weight", "variation_weight",
                     "effort_weight"):
            object.__setattr__(self, name, _number(where + name, getattr(self, name), 0.0))
        if not (self.rms_weight or self.variation_weight or self.effort_weight):
            raise ScenarioError("the soft cost has no weight: give `requirements.rms_weight`, "
                                "`variation_weight` or `effort_weight` > 0")

    def soft_cost(self, rms: float, variation: float, effort: float) -> float:
        """J (dimensionless) from the RMS error [m], the torque variation [N m/s] and the
        effort [N^2 m^2 s]; inf when one is not finite."""
        value = (self.rms_weight * rms + self.variation_weight * variation
                 + self.effort_weight * effort)
        return value if math.isfinite(value) else math.inf


@dataclass(frozen=True)
class Budget:
    """``[tuning]``: the optimizer's budget and the plant set's size.

    Parameters
    ----------
    candidates : int
        Latin-hypercube candidates of the global exploration (each gain log-uniform in
        its bounds), besides the scenario's own gains, >= 0.
    iterations : int
        IPOPT iterations of the gradient refinement, >= 0 (0: none).
    horizon : float
        The refinement's horizon [s] (its surrogate loop; 0: the scenario's T), >= 0.
    vertices : int
        The most vertices of the uncertainty box in the set, >= 0.
    samples : int
        Latin-hypercube plants inside the box, >= 0.
    points : int
        Frozen points of the margins, >= 1.
    margin_vertices : int
        The most vertices of the box of the keys that enter the sampled linearization at
        which the design's margins are checked
        (:func:`dcl_sym.studies.tune.margin_vertices`), >= 1.
    substeps : int
        RK4 steps of the plant per sample in the margins' sampled loop, >= 1.
    seed : int
        Seed of every draw, >= 0.
    """

    candidates: int = 48
    iterations: int = 10
    horizon: float = 0.0
    vertices: int = 4
    samples: int = 2
    points: int = 8
    margin_vertices: int = 64
    substeps: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        for name, low in (("candidates", 0), ("iterations", 0), ("vertices", 0),
                          ("samples", 0), ("points", 1), ("margin_vertices", 1),
                          ("substeps", 1), ("seed", 0)):
            _whole(f"tuning.{name}", getattr(self, name), low)
        object.__setattr__(self, "horizon", _number("tuning.horizon", self.horizon, 0.0))


@dataclass(frozen=True)
class PlantPoint:
    """One plant of the set: a label, the ``[uncertainty]`` values, its scenario."""

    label: str
    values: dict
    scenario: Scenario


def _nominal(scenario: Scenario, key: str, field: str) -> float:
    """The scenario's value of ``field`` (``section.key``), refused by name when the
    scenario does not have it."""
    section, name = field.split(".")
    table = scenario.as_toml_dict().get(section, {})
    if name in WHEEL_KEYS and name not in table and "r" in table:
        return table["r"]  # a wheel's radius not given is the section's r
    if name not in table:
        raise ScenarioError(
            f"`uncertainty.{key}` varies `{field}`, which this scenario does not have "
            f"(known `{section}` keys: {', '.join(sorted(table)) or 'none'}); remove it or "
            "use a version of dcl_sym whose sample chain has it")
    return table[name]


@dataclass(frozen=True)
class Uncertainty:
    """``[uncertainty]``: the range of each key (see the module doc), checked against
    the scenario's nominal values.

    Parameters
    ----------
    ranges : dict of str to (float, float)
        key -> (low, high) as given.
    nominal : dict of str to float
        key -> the scenario's value of its field.
    """

    ranges: dict
    nominal: dict

    @classmethod
    def from_table(cls, content: dict, scenario: Scenario) -> Uncertainty:
        """Validate ``[uncertainty]`` against ``scenario``.

        Raises
        ------
        ScenarioError
            An unknown key, a key whose field the scenario lacks, a range that is not
            two finite numbers, is inverted, or excludes the nominal model.
        """
        ranges, nominal = {}, {}
        for key, value in content.items():
            if key not in UNCERTAINTY_KEYS:
                raise ScenarioError(f"unknown key `uncertainty.{key}`; known: "
                                    + ", ".join(f"uncertainty.{k}" for k in UNCERTAINTY_KEYS))
            field, kind = UNCERTAINTY_KEYS[key]
            where = f"uncertainty.{key}"
            if not isinstance(value, list) or len(value) != 2:
                raise ScenarioError(f"`{where}` must be a range [low, high], got {value!r}")
            low, high = (_number(f"{where}[{k}]", v) for k, v in enumerate(value))
            if not low <= high:
                raise ScenarioError(f"`{where}` must have low <= high, got [{low:g}, {high:g}]")
            center = _nominal(scenario, key, field)
            if kind == "relative":
                if not (-1 < low <= 0 <= high):
                    raise ScenarioError(
                        f"`{where}` is relative (a fraction of the scenario's `{field}` = "
                        f"{center:g}): it must hold the nominal model, -1 < low <= 0 <= "
                        f"high, got [{low:g}, {high:g}]")
            elif not low <= center <= high:
                raise ScenarioError(
                    f"`{where}` must hold the nominal model, the scenario's `{field}` = "
                    f"{center:g}, got [{low:g}, {high:g}]")
            if kind == "whole" and not (low.is_integer() and high.is_integer()):
                raise ScenarioError(f"`{where}` must be whole numbers, got [{low:g}, {high:g}]")
            ranges[key], nominal[key] = (low, high), center
        return cls(ranges, nominal)

    def value(self, key: str, u: float) -> float | int:
        """The field's value at u in [0, 1] of the key's range."""
        low, high = self.ranges[key]
        kind = UNCERTAINTY_KEYS[key][1]
        x = low + (high - low) * u
        if kind == "relative":
            return float(self.nominal[key] * (1 + x))
        return int(round(x)) if kind == "whole" else float(x)

    def settings(self, point: dict) -> list[str]:
        """The ``section.key=value`` settings of a point (key -> value)."""
        return [f"{UNCERTAINTY_KEYS[key][0]}={value!r}" for key, value in point.items()]


def plant_set(scenario: Scenario, uncertainty: Uncertainty, budget: Budget,
              not_robots: list | None = None) -> list[PlantPoint]:
    """The nominal scenario, the vertices and the samples (see the module doc), each
    made by :func:`dcl_sym.sim.scenario_toml.with_overrides` and so validated.

    A point of the box that is no robot (independent ranges can combine into one that the
    plant's physics refuses, e.g. a yaw inertia below what the offset mass and the wheels
    alone give) is an error naming it; given a list ``not_robots``, it is left out of the
    set instead and its (values, reason) appended there.  A set left with the nominal
    plant alone is an error."""
    keys = list(uncertainty.ranges)
    plants = [PlantPoint("nominal", {}, scenario)]
    if not keys:
        return plants
    rng = np.random.default_rng(budget.seed)
    corners = list(itertools.product((0.0, 1.0), repeat=len(keys)))
    if len(corners) > budget.vertices:
        corners = [corners[k] for k in sorted(rng.choice(len(corners), budget.vertices,
                                                         replace=False))]
    inside = np.column_stack([latin_hypercube(rng, budget.samples) for _ in keys]) \
        if budget.samples else np.zeros((0, len(keys)))
    points = [("vertex", c) for c in corners] + [("sample", tuple(u)) for u in inside]
    for k, (kind, u) in enumerate(points):
        values = {key: uncertainty.value(key, float(x)) for key, x in zip(keys, u, strict=True)}
        try:
            plant = with_overrides(scenario, uncertainty.settings(values))
        except ScenarioError as err:
            if not_robots is None:
                raise ScenarioError(f"the plant {values} of the uncertainty set: {err}"
                                    ) from None
            not_robots.append((values, str(err)))
            continue
        plants.append(PlantPoint(f"{kind} {k}", values, plant))
    if points and len(plants) == 1:
        raise ScenarioError(f"no point of the uncertainty set is a robot; the first: "
                            f"{not_robots[0][0]}: {not_robots[0][1]}")
    return plants

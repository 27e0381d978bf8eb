"""Tuning of a controller's gains on the paper's scenario, by the same budget for every
controller (:class:`TuningSpec`), and the tuned gains kept for a rerun."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..fileio import atomic_write_text
from ..sim.scenario import Scenario
from .compare_rows import TRANSIENT, run_row, shipped_scenario
from .sweep import latin_hypercube

__all__ = ["TuningSpec", "kept_tunings", "tune", "tuned_gains", "tuning_cost"]


@dataclass(frozen=True)
class TuningSpec:
    """Tuning of a controller's gains on the paper's scenario, the same for every
    controller.

    The candidates are the defaults and ``runs`` Latin-hypercube points, each gain
    log-uniform in [g / spread, g spread] around its default g (a gain whose default is
    0, e.g. a friction feed-forward, stays 0); the tuned gains are the candidate of
    least :func:`tuning_cost` (the defaults on a tie, so the tuned cost is never above
    the defaults').  A candidate its gains dataclass refuses, or that diverges, costs
    inf and still counts in the budget.

    Parameters
    ----------
    runs : int
        Sampled candidates per controller (the budget, besides the defaults' run).
    seed : int
        Sampling seed, >= 0.
    spread : float
        Factor of the sampling range (> 1).
    torque_bound : float
        Peak torque [N m] above which the cost is penalized.
    torque_weight : float
        Penalty [m per N m] on the peak torque above ``torque_bound``.

    Examples
    --------
    >>> from dcl_sym import TuningSpec
    >>> TuningSpec(runs=10).runs
    10
    """

    runs: int = 40
    seed: int = 0
    spread: float = 4.0
    torque_bound: float = 150.0  # N m
    torque_weight: float = 1e-3  # m / (N m)

    def __post_init__(self) -> None:
        for name, least in (("runs", 1), ("seed", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ScenarioError(f"tuning `{name}` must be an integer >= {least}, got "
                                    f"{value!r}")
        for name in ("spread", "torque_bound", "torque_weight"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ScenarioError(f"tuning `{name}` must be a finite number > 0, got "
                                    f"{value!r}")
        if not self.spread > 1:
            raise ScenarioError(f"tuning `spread` must be > 1, got {self.spread}")

    def describe(self) -> str:
        """The cost and the budget in words."""
        return (f"cost J = RMS position error after the transient [m] + "
                f"{self.torque_weight:g} m/(N m) x max(0, peak torque - "
                f"{self.torque_bound:g} N m) (inf if the run diverges); the defaults and "
                f"{self.runs} Latin-hypercube candidates per controller, each gain "
                f"log-uniform in [g/{self.spread:g}, {self.spread:g} g] around its default "
                f"g (seed {self.seed}), on the paper's scenario")


def tuning_cost(row: dict, spec: TuningSpec) -> float:
    """J = rms_position_error + torque_weight max(0, peak_torque - torque_bound) [m];
    inf for a diverged run or an undefined error."""
    if row.get("status") == "diverged":
        return math.inf
    value = row["rms_position_error"] + spec.torque_weight * max(
        0.0, row["peak_torque"] - spec.torque_bound)
    return value if math.isfinite(value) else math.inf


def _candidates(defaults, spec: TuningSpec) -> list[dict]:
    values = asdict(defaults)
    names = [n for n, v in values.items() if v != 0]
    rng = np.random.default_rng(spec.seed)
    points = []
    columns = {n: latin_hypercube(rng, spec.runs) for n in names}
    for k in range(spec.runs):
        points.append({n: float(values[n] * spec.spread ** (2 * columns[n][k] - 1))
                       for n in names})
    return points


def tune(simulator, base: Scenario, controller: str, spec: TuningSpec,
         transient: float = TRANSIENT) -> dict:
    """Tune ``controller``'s gains on ``base`` (see :class:`TuningSpec`).

    Returns
    -------
    dict
        ``gains`` (dict of the tuned values), ``cost_default``, ``cost_tuned`` [m],
        ``runs`` (candidates sampled), ``refused`` and ``diverged`` (of them).
    """
    scenario = base.with_controller(controller)
    defaults = scenario.descriptor.default_gains()
    start = replace(scenario, gains=defaults)
    row, _ = run_row(simulator, start, transient, record=False)
    best_cost = cost_default = tuning_cost(row, spec)
    best, refused, diverged = defaults, 0, int(row["status"] == "diverged")
    for values in _candidates(defaults, spec):
        try:
            gains = replace(defaults, **values)
        except (TypeError, ValueError):
            refused += 1
            continue
        row, _ = run_row(simulator, replace(scenario, gains=gains), transient, record=False)
        diverged += row["status"] == "diverged"
        cost = tuning_cost(row, spec)
        if cost < best_cost:
            best, best_cost = gains, cost
    return {"gains": asdict(best), "cost_default": cost_default, "cost_tuned": best_cost,
            "runs": spec.runs, "refused": refused, "diverged": diverged}


def _tuning_key(base: Scenario, controller: str, spec: TuningSpec, transient: float) -> str:
    scenario = base.with_controller(controller)
    text = json.dumps({"base": replace(scenario, gains=scenario.descriptor.default_gains())
                       .as_toml_dict(), "spec": asdict(spec), "transient": transient,
                       "controller": controller}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def kept_tunings(path: Path, log: Callable[[str], None]) -> dict:
    """The ``controllers`` table of a file of kept tunings (``{}`` when there is none,
    or when it is unreadable, which ``log`` is told)."""
    if not path.exists():
        return {}
    try:
        kept = json.loads(path.read_text())["controllers"]
        if not isinstance(kept, dict):
            raise ValueError("not a table of controllers")
    except (OSError, ValueError, KeyError, TypeError) as err:
        log(f"notice: {path} is unreadable ({err}); tuning again")
        return {}
    return kept


def tuned_gains(simulator, controllers: Sequence[str], spec: TuningSpec, transient: float,
                 out: Path, log: Callable[[str], None]) -> dict[str, dict]:
    """The tuned gains of each controller, from ``out/tuned_gains.json`` when it holds
    them for the same base scenario, spec and transient, else tuned (and saved)."""
    path = out / "tuned_gains.json"
    kept = kept_tunings(path, log)
    base = shipped_scenario("paper")
    tuned = {}
    for name in controllers:
        key = _tuning_key(base, name, spec, transient)
        entry = kept.get(name)
        if isinstance(entry, dict) and entry.get("key") == key:
            tuned[name] = entry
            log(f"tuned gains of {name}: kept from {path}")
            continue
        entry = {**tune(simulator, base, name, spec, transient), "key": key}
        kept[name] = tuned[name] = entry
        log(f"tuned {name}: cost {entry['cost_default']:.4g} -> {entry['cost_tuned']:.4g} m "
            f"({spec.runs} candidates, {entry['diverged']} diverged)")
        atomic_write_text(path, json.dumps({"spec": asdict(spec), "cost": spec.describe(),
                                            "transient": transient, "controllers": kept},
                                           indent=2, sort_keys=True) + "\n")
    return tuned

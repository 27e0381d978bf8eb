"""The comparison's runs: the controllers and scenarios resolved, one run as a row of
metrics (columns and definitions: :mod:`dcl_sym.studies.compare`), and every controller
on every scenario."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..controllers import CONTROLLERS
from ..errors import ScenarioError, SimulationError
from ..sim.figures import full_resolution
from ..sim.limits import reference_extremes
from ..sim.metrics import errors_after, held_fraction, limit_fraction, settling_time
from ..sim.scenario import Scenario
from ..sim.scenario_toml import load_scenario
from .sweep import failure_reason

__all__ = [
    "COLUMNS",
    "ENGINE_SCENARIOS",
    "SCENARIOS",
    "TRANSIENT",
    "check_transient",
    "compare_rows",
    "resolve_controllers",
    "resolve_scenarios",
    "run_row",
    "scenario_v_r",
    "shipped_scenario",
]

#: The shipped comparison scenarios (``dcl_sym/sim/scenarios/NAME.toml``), in table order.
SCENARIOS = ("paper", "paper_sampled", "encoder_lag", "torque_limit", "model_mismatch",
             "circle", "slow_eight", "reversing")
#: Shipped scenarios on the MuJoCo plant (the extra ``mujoco``): by name, not in ``all``.
ENGINE_SCENARIOS = ("mujoco_slip", "real_robot")
#: The default transient [s]: errors are measured on [TRANSIENT, T].
TRANSIENT = 5.0
#: Columns of ``compare.csv``, with their units.
COLUMNS = (
    ("scenario", ""), ("controller", ""), ("gains", ""), ("status", ""), ("covered", ""),
    ("rms_position_error", "m"), ("peak_position_error", "m"),
    ("rms_heading_error", "rad"), ("peak_heading_error", "rad"),
    ("settling_time", "s"), ("peak_torque", "N m"), ("control_effort", "N^2 m^2 s"),
    ("torque_variation", "N m/s"), ("limit_fraction", "1"), ("held_fraction", "1"),
    ("observer_convergence_time", "s"),
    ("peak_wheel_slip", "m/s"), ("peak_side_slip", "m/s"), ("slip_time", "s"), ("steps", ""),
    ("note", ""),
)
#: The slip columns: measured on MuJoCo only (NaN on the model, whose wheels never slip).
SLIP_COLUMNS = ("peak_wheel_slip", "peak_side_slip", "slip_time")
_METRICS = tuple(name for name, unit in COLUMNS if unit)


# ------------------------------------------------------------------ input


def shipped_scenario(name: str) -> Scenario:
    """The shipped scenario ``dcl_sym/sim/scenarios/NAME.toml``."""
    text = resources.files("dcl_sym.sim").joinpath(f"scenarios/{name}.toml")
    with resources.as_file(text) as path:
        return load_scenario(path)


def resolve_scenarios(names: Sequence[str] | str | None = None) -> list[tuple[str, Scenario]]:
    """(name, scenario) for each of ``names``: ``"all"`` (or None) for :data:`SCENARIOS`,
    a shipped scenario's name, or the path of a TOML file (named by its stem).  An
    unknown name, or none, raises :class:`ScenarioError` listing the shipped ones."""
    if names is None or names == "all" or list(names) == ["all"]:
        names = SCENARIOS
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    if not names:
        raise ScenarioError(f"no scenario given; name at least one: {', '.join(SCENARIOS)}, "
                            "all, or the path of a TOML scenario file")
    out = []
    for name in names:
        if name in SCENARIOS or name in ENGINE_SCENARIOS:
            out.append((name, shipped_scenario(name)))
        elif name.endswith(".toml") or Path(name).exists():
            if not Path(name).exists():
                raise ScenarioError(f"scenario file {name} does not exist; give a TOML file "
                                    f"or a shipped scenario: {', '.join(SCENARIOS)}")
            out.append((Path(name).stem, load_scenario(name)))
        else:
            raise ScenarioError(f"unknown scenario {name!r}; known: "
                                f"{', '.join(SCENARIOS + ENGINE_SCENARIOS)}, all, or the path "
                                "of a TOML scenario file")
    labels = [label for label, _ in out]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"a scenario is named twice: {labels}")
    return out


def resolve_controllers(names: Sequence[str] | str | None = None) -> list[str]:
    """Controller names: ``"all"`` (or None) for every entry of
    :data:`dcl_sym.controllers.CONTROLLERS`; an unknown name, or none, raises
    :class:`ScenarioError` listing the known ones."""
    if names is None or names == "all" or list(names) == ["all"]:
        return list(CONTROLLERS)
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    if not names:
        raise ScenarioError(f"no controller given; name at least one: "
                            f"{', '.join(CONTROLLERS)}, or all")
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown:
        raise ScenarioError(f"unknown controller{'s' if len(unknown) > 1 else ''} "
                            f"{', '.join(map(repr, unknown))}; known: "
                            f"{', '.join(CONTROLLERS)}, all")
    if len(set(names)) != len(names):
        raise ScenarioError(f"a controller is named twice: {list(names)}")
    return list(names)


def scenario_v_r(scenario: Scenario) -> tuple[float, float]:
    """The least and greatest reference speed v_r [m/s] over [0, T] (on 4001 uniform
    times, :func:`dcl_sym.sim.limits.reference_extremes`)."""
    low, high, _ = reference_extremes(scenario.reference, scenario.T)
    return low, high


def _coverage(scenario: Scenario) -> str:
    """'' if the controller's claims cover the scenario's v_r, else why not."""
    low, high = scenario_v_r(scenario)
    descriptor = scenario.descriptor
    if descriptor.covers(low, high):
        return ""
    a, b = descriptor.v_r_range
    return (f"v_r in [{low:.3g}, {high:.3g}] m/s leaves ({a:g}, {b:g}) m/s, the range its "
            "claims cover")


# ------------------------------------------------------------------ one run


def _wrapped(q_e: np.ndarray) -> np.ndarray:
    out = np.array(q_e, dtype=float)
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


def _row(scenario: Scenario, solution, transient: float) -> dict:
    """The metrics of a run from its solution."""
    q_e = _wrapped(solution.q_e)
    observer = solution.metrics["observer"]
    if observer:
        times = [s["convergence_time"] for s in observer]
        convergence = math.inf if any(math.isnan(v) for v in times) else float(max(times))
    else:
        convergence = math.nan
    return {
        **errors_after(solution.t, q_e, transient),
        "settling_time": settling_time(solution.t, q_e, solution.metrics["settling_band"]),
        "peak_torque": solution.metrics["peak_torque"],
        "control_effort": solution.metrics["control_effort"],
        "torque_variation": solution.metrics["chattering"],
        "observer_convergence_time": convergence,
        **{key: solution.metrics.get(key, math.nan) for key in SLIP_COLUMNS},
        "limit_fraction": limit_fraction(solution.t, solution.tau, scenario.tau_max),
        "held_fraction": held_fraction(solution.xc, [
            n in scenario.descriptor.integrators for n in scenario.descriptor.state_names]),
        "steps": solution.steps,
    }


def run_row(simulator, scenario: Scenario, transient: float, record: bool
            ) -> tuple[dict, tuple[np.ndarray, np.ndarray] | None]:
    """(row metrics and status, (t, position error) at full resolution or None)."""
    try:
        result = simulator.run(scenario, record=record)
    except SimulationError as err:
        return _not_run("diverged", failure_reason(err)), None
    solution = result.solution or result
    curve = None
    if record:
        run = full_resolution(result)
        curve = (run["t"], np.hypot(run["q_e"][:, 0], run["q_e"][:, 1]))
    return {**_row(scenario, solution, transient), "status": "ok", "note": ""}, curve


# ------------------------------------------------------------------ the rows


def _gains_label(scenario: Scenario) -> str:
    return "default" if scenario.gains == scenario.descriptor.default_gains() else "scenario"


def _not_run(status: str, note: str) -> dict:
    """The values of a row with no run (a diverged run's, or a tuning's outcome)."""
    return {**dict.fromkeys(_METRICS, math.nan),
            "steps": 0, "status": status, "note": note}


def compare_rows(simulator, controllers: Sequence[str],
                 scenarios: Sequence[tuple[str, Scenario]], transient: float = TRANSIENT,
                 tuned: dict | None = None, record: bool = True,
                 on_row: Callable[[dict], None] | None = None,
                 tuned_by: tuple[str, str, dict] | None = None) -> tuple[list[dict], dict]:
    """Run every controller on every scenario (and with its ``tuned`` gains, a dict
    name -> gains values, where given); returns (rows, curves).

    ``tuned_by`` is (scenario label, gains label, outcomes by controller) of
    :func:`dcl_sym.studies.compare_tuned.tuned_by`: on that scenario a controller also
    runs with its tuned gains, or, when its tuning found none, has a row of that status
    (``infeasible``, ``untunable``) whose note is why.  A run the scenario refuses for
    that controller (its firmware step at a rate it is not stable at) is a row of status
    ``refused`` with the reason."""
    rows, curves = [], {}
    by_label, by_gains, outcomes = tuned_by or ("", "", {})
    for label, scenario in scenarios:
        for name in controllers:
            own = scenario.with_controller(name)
            runs = [(_gains_label(own), own)]
            if tuned and name in tuned:
                runs.append(("tuned", replace(own, gains=replace(
                    own.descriptor.default_gains(), **tuned[name]))))
            outcome = outcomes.get(name) if label == by_label else None
            if outcome is not None:
                runs.append((by_gains, replace(own, gains=replace(
                    own.gains, **outcome["gains"])) if "gains" in outcome
                    else _not_run(outcome["status"], outcome["message"])))
            for gains_label, run_scenario in runs:
                if isinstance(run_scenario, dict):
                    values, curve = dict(run_scenario), None
                else:
                    try:
                        values, curve = run_row(simulator, run_scenario, transient, record)
                    except ScenarioError as err:  # e.g. a firmware step refusing the rate
                        values, curve = _not_run("refused", str(err)), None
                uncovered = _coverage(own)
                note = "; ".join(n for n in (values.pop("note"), uncovered) if n)
                row = {"scenario": label, "controller": name, "gains": gains_label,
                       **values, "covered": "no" if uncovered else "yes", "note": note}
                rows.append(row)
                if curve is not None:
                    curves[(label, name, gains_label)] = curve
                if on_row:
                    on_row(row)
    return rows, curves


def check_transient(transient: float, scenarios: Sequence[tuple[str, Scenario]]) -> None:
    """Refuse a transient that is not a number of seconds >= 0 or does not end before T
    of every scenario."""
    if not (isinstance(transient, (int, float)) and math.isfinite(transient)
            and transient >= 0):
        raise ScenarioError(f"the transient must be a number of seconds >= 0, got "
                            f"{transient!r}")
    short = [(label, s.T) for label, s in scenarios if not transient < s.T]
    if short:
        raise ScenarioError(
            f"the transient ({transient:g} s) must end before T of every scenario, got "
            + ", ".join(f"{label}: T = {T:g} s" for label, T in short)
            + "; give a shorter --transient or lengthen T")

"""Every controller on every scenario with the compiled simulation (``dcl-sym compare``).

Each scenario's own controller is replaced by each compared one
(:meth:`dcl_sym.scenario.Scenario.with_controller`): the controller runs with the gains
the scenario file gives it (``[gains.NAME]``, or ``[gains]`` for the file's own
controller) and otherwise with its own defaults (its published or standard tuning).
With ``tuned=True`` each controller also runs with gains tuned on the paper's scenario
by the same budget (:func:`tune`).

The table (``DIR/compare.csv``, ``DIR/compare.md``) has a row per (scenario, controller,
gains), every metric from the solution (every accepted step of the integrator):

- ``rms_position_error``, ``peak_position_error`` [m]: RMS (time-weighted) and peak of
  sqrt(x_e^2 + y_e^2) **after the transient**, a fixed ``transient`` (default 5 s) from
  the start of the run -- not after settling, since a controller without a disturbance
  estimate never settles into the 0.01 band under the paper's disturbances;
- ``rms_heading_error``, ``peak_heading_error`` [rad]: the same for |theta_e| wrapped to
  (-pi, pi] (the physical heading difference: a law that is 2 pi periodic in theta_e may
  settle at theta_e = 2 pi, the same posture);
- ``settling_time`` [s]: :func:`dcl_sym.metrics.settling_time` (band 0.01 on |x_e|,
  |y_e| [m] and the wrapped |theta_e| [rad]); NaN: never within T;
- ``peak_torque`` [N m]: max |tau_l|, |tau_r| (what the wheels get, after the actuator
  limit);
- ``control_effort`` [N^2 m^2 s]: the integral of |tau|^2 over the run;
- ``torque_variation`` [N m/s]: the total variation of the torque per second (the
  ``chattering`` metric);
- ``observer_convergence_time`` [s]: for a controller with a disturbance estimate the
  worst convergence time over the disturbance steps (inf if one never converges); NaN
  for a controller without one.

A run that diverges is a row with ``status = "diverged"`` and its reason.  A scenario
whose reference speed v_r leaves the range a controller's claims cover
(:attr:`dcl_sym.controllers.Controller.v_r_range`, e.g. v_r < 0 for a law whose V_dot
<= 0 needs v_r > 0) runs, and its row has ``covered = "no"`` with the reason.

Figures (drawn from the full-resolution run: the record merged with the solution):
``metrics_default.png`` (and ``metrics_tuned.png``), a bar chart per metric across
controllers and scenarios, and ``error_<scenario>.png``, the position error against
time of every controller on that scenario.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import cache
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from ..controllers import CONTROLLERS
from ..core.reference import REFERENCES, reference_signals
from ..errors import ScenarioError, SimulationError
from ..fileio import atomic_write_bytes, atomic_write_text, check_output_dir
from ..sim.figures import full_resolution
from ..sim.metrics import errors_after, settling_time
from ..sim.scenario import Scenario
from ..sim.scenario_toml import load_scenario
from ..sim.simulator import Simulator

__all__ = [
    "COLUMNS",
    "SCENARIOS",
    "TRANSIENT",
    "Comparison",
    "TuningSpec",
    "compare_rows",
    "draw_comparison",
    "error_figure",
    "markdown",
    "metrics_figure",
    "resolve_controllers",
    "resolve_scenarios",
    "run_comparison",
    "scenario_v_r",
    "tune",
    "tuning_cost",
    "write_table",
]

#: The shipped comparison scenarios (``dcl_sym/scenarios/NAME.toml``), in table order.
SCENARIOS = ("paper", "paper_sampled", "torque_limit", "model_mismatch", "circle",
             "slow_eight", "reversing")
#: The default transient [s]: errors are measured on [TRANSIENT, T].
TRANSIENT = 5.0
#: Columns of ``compare.csv``, with their units.
COLUMNS = (
    ("scenario", ""), ("controller", ""), ("gains", ""), ("status", ""), ("covered", ""),
    ("rms_position_error", "m"), ("peak_position_error", "m"),
    ("rms_heading_error", "rad"), ("peak_heading_error", "rad"),
    ("settling_time", "s"), ("peak_torque", "N m"), ("control_effort", "N^2 m^2 s"),
    ("torque_variation", "N m/s"), ("observer_convergence_time", "s"), ("steps", ""),
    ("note", ""),
)
_METRICS = tuple(name for name, unit in COLUMNS if unit)


# ------------------------------------------------------------------ input


def _shipped(name: str) -> Scenario:
    text = resources.files("dcl_sym.sim").joinpath(f"scenarios/{name}.toml")
    with resources.as_file(text) as path:
        return load_scenario(path)


def resolve_scenarios(names: Sequence[str] | str | None = None) -> list[tuple[str, Scenario]]:
    """(name, scenario) for each of ``names``: ``"all"`` (or None) for :data:`SCENARIOS`,
    a shipped scenario's name, or the path of a TOML file (named by its stem).  An
    unknown name raises :class:`ScenarioError` listing the shipped ones."""
    if names is None or names == "all" or list(names) == ["all"]:
        names = SCENARIOS
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    out = []
    for name in names:
        if name in SCENARIOS:
            out.append((name, _shipped(name)))
        elif name.endswith(".toml") or Path(name).is_file():
            if not Path(name).is_file():
                raise ScenarioError(f"scenario file {name} does not exist; give a TOML file "
                                    f"or a shipped scenario: {', '.join(SCENARIOS)}")
            out.append((Path(name).stem, load_scenario(name)))
        else:
            raise ScenarioError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}, "
                                "all, or the path of a TOML scenario file")
    labels = [label for label, _ in out]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"a scenario is named twice: {labels}")
    return out


def resolve_controllers(names: Sequence[str] | str | None = None) -> list[str]:
    """Controller names: ``"all"`` (or None) for every entry of
    :data:`dcl_sym.controllers.CONTROLLERS`; an unknown name raises
    :class:`ScenarioError` listing the known ones."""
    if names is None or names == "all" or list(names) == ["all"]:
        return list(CONTROLLERS)
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown:
        raise ScenarioError(f"unknown controller{'s' if len(unknown) > 1 else ''} "
                            f"{', '.join(map(repr, unknown))}; known: "
                            f"{', '.join(CONTROLLERS)}, all")
    if len(set(names)) != len(names):
        raise ScenarioError(f"a controller is named twice: {list(names)}")
    return list(names)


@cache
def _v_r_fun(reference: str) -> ca.Function:
    t, signals = reference_signals(REFERENCES[reference])
    return ca.Function("v_r", [t], [signals[2]])


def scenario_v_r(scenario: Scenario, samples: int = 4001) -> tuple[float, float]:
    """The least and greatest reference speed v_r [m/s] over [0, T] (on ``samples``
    uniform times)."""
    times = np.linspace(0.0, scenario.T, samples)
    v_r = np.array(_v_r_fun(scenario.reference).map(samples)(times)).ravel()
    return float(v_r.min()), float(v_r.max())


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
        "steps": solution.steps,
    }


def _run(simulator, scenario: Scenario, transient: float, record: bool
         ) -> tuple[dict, tuple[np.ndarray, np.ndarray] | None]:
    """(row metrics and status, (t, position error) at full resolution or None)."""
    try:
        result = simulator.run(scenario, record=record)
    except SimulationError as err:
        return {**dict.fromkeys(_METRICS, math.nan), "steps": 0, "status": "diverged",
                "note": str(err)}, None
    solution = result.solution or result
    curve = None
    if record:

        run = full_resolution(result)
        curve = (run["t"], np.hypot(run["q_e"][:, 0], run["q_e"][:, 1]))
    return {**_row(scenario, solution, transient), "status": "ok", "note": ""}, curve


# ------------------------------------------------------------------ tuning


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
        Sampling seed.
    spread : float
        Factor of the sampling range (> 1).
    torque_bound : float
        Peak torque [N m] above which the cost is penalized.
    torque_weight : float
        Penalty [m per N m] on the peak torque above ``torque_bound``.
    """

    runs: int = 40
    seed: int = 0
    spread: float = 4.0
    torque_bound: float = 150.0  # N m
    torque_weight: float = 1e-3  # m / (N m)

    def __post_init__(self) -> None:
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise ScenarioError(f"tuning `runs` must be an integer >= 1, got {self.runs!r}")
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
    columns = {n: (rng.permutation(spec.runs) + rng.random(spec.runs)) / spec.runs
               for n in names}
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
    row, _ = _run(simulator, start, transient, record=False)
    best_cost = cost_default = tuning_cost(row, spec)
    best, refused, diverged = defaults, 0, int(row["status"] == "diverged")
    for values in _candidates(defaults, spec):
        try:
            gains = replace(defaults, **values)
        except (TypeError, ValueError):
            refused += 1
            continue
        row, _ = _run(simulator, replace(scenario, gains=gains), transient, record=False)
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


def _tuned_gains(simulator, controllers: Sequence[str], spec: TuningSpec, transient: float,
                 out: Path, log: Callable[[str], None]) -> dict[str, dict]:
    """The tuned gains of each controller, from ``out/tuned_gains.json`` when it holds
    them for the same base scenario, spec and transient, else tuned (and saved)."""
    path = out / "tuned_gains.json"
    kept: dict = {}
    if path.exists():
        try:
            kept = json.loads(path.read_text())["controllers"]
            if not isinstance(kept, dict):
                raise ValueError("not a table of controllers")
        except (OSError, ValueError, KeyError, TypeError) as err:
            log(f"notice: {path} is unreadable ({err}); tuning again")
            kept = {}
    base = _shipped("paper")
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


# ------------------------------------------------------------------ comparison


@dataclass
class Comparison:
    """The outcome of :func:`run_comparison`: the ``rows`` of the table, the position
    error of each run against time (``curves``: (scenario, controller, gains) -> (t [s],
    error [m])), the ``tuned`` gains by controller (empty without tuning), the files
    written (``paths``)."""

    rows: list[dict]
    curves: dict = field(default_factory=dict)
    tuned: dict = field(default_factory=dict)
    transient: float = TRANSIENT
    spec: TuningSpec | None = None
    paths: list[Path] = field(default_factory=list)


def _gains_label(scenario: Scenario) -> str:
    return "default" if scenario.gains == scenario.descriptor.default_gains() else "scenario"


def compare_rows(simulator, controllers: Sequence[str],
                 scenarios: Sequence[tuple[str, Scenario]], transient: float = TRANSIENT,
                 tuned: dict | None = None, record: bool = True,
                 on_row: Callable[[dict], None] | None = None) -> tuple[list[dict], dict]:
    """Run every controller on every scenario (and with its ``tuned`` gains, a dict
    name -> gains values, where given); returns (rows, curves)."""
    rows, curves = [], {}
    for label, scenario in scenarios:
        for name in controllers:
            own = scenario.with_controller(name)
            runs = [(_gains_label(own), own)]
            if tuned and name in tuned:
                runs.append(("tuned", replace(own, gains=replace(
                    own.descriptor.default_gains(), **tuned[name]))))
            for gains_label, run_scenario in runs:
                values, curve = _run(simulator, run_scenario, transient, record)
                uncovered = _coverage(run_scenario)
                note = "; ".join(n for n in (values.pop("note"), uncovered) if n)
                row = {"scenario": label, "controller": name, "gains": gains_label,
                       **values, "covered": "no" if uncovered else "yes", "note": note}
                rows.append(row)
                if curve is not None:
                    curves[(label, name, gains_label)] = curve
                if on_row:
                    on_row(row)
    return rows, curves


def _check_transient(transient: float, scenarios: Sequence[tuple[str, Scenario]]) -> None:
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


def run_comparison(controllers: Sequence[str] | str | None = None,
                   scenarios: Sequence[str] | str | None = None, out: str | Path = "build/compare",
                   tuned: bool = False, spec: TuningSpec | None = None,
                   transient: float = TRANSIENT, cache_dir: str | Path = "build/cache",
                   figures: bool = True, log: Callable[[str], None] = lambda _: None,
                   on_row: Callable[[dict], None] | None = None) -> Comparison:
    """Compare ``controllers`` (names or "all") on ``scenarios`` (names, TOML paths,
    already built ``(label, Scenario)`` pairs, or "all") and write the table and figures
    into ``out``.

    With ``tuned``, each controller's gains are tuned on the paper's scenario by ``spec``
    (default :class:`TuningSpec`), kept in ``out/tuned_gains.json`` for a rerun, and each
    controller runs with them beside its defaults.

    Parameters
    ----------
    controllers : sequence of str, str or None
        Names of :data:`dcl_sym.controllers.CONTROLLERS`, or "all" / None for every one.
    scenarios : sequence, str or None
        Shipped scenario names, TOML paths, ``(label, Scenario)`` pairs, or "all" / None
        for the shipped comparison scenarios.
    out : path
        The output folder (``compare.csv``, ``compare.md``, figures).
    tuned : bool
        Also run each controller with gains tuned on the paper's scenario.
    spec : TuningSpec, optional
        The tuning budget and cost (default :class:`TuningSpec`).
    transient : float
        Errors are measured on [transient, T] [s].
    cache_dir : path
        The compiled-library cache.
    figures : bool
        Draw the figures (and keep the records they need).
    log : callable
        Called with a line of progress text.
    on_row : callable, optional
        Called with each row of the table as soon as it is known.

    Returns
    -------
    Comparison
        The rows, the error curves, the tuned gains and the files written.
    """

    names = resolve_controllers(controllers)
    if scenarios and not isinstance(scenarios, str) and all(
            isinstance(s, tuple) for s in scenarios):
        chosen = list(scenarios)
    else:
        chosen = resolve_scenarios(scenarios)
    _check_transient(transient, chosen)
    spec = spec or TuningSpec()
    out = check_output_dir(out)
    simulator = Simulator(cache_dir)
    tuned_entries = _tuned_gains(simulator, names, spec, transient, out, log) if tuned else {}
    rows, curves = compare_rows(simulator, names, chosen, transient,
                                {n: e["gains"] for n, e in tuned_entries.items()},
                                record=figures, on_row=on_row)
    comparison = Comparison(rows, curves, tuned_entries, transient, spec if tuned else None)
    comparison.paths = write_table(out, comparison)
    if figures:
        comparison.paths += draw_comparison(comparison, out)
    return comparison


# ------------------------------------------------------------------ output


def _csv_value(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv(rows: list[dict]) -> str:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow([f"{name} [{unit}]" if unit else name for name, unit in COLUMNS])
    for row in rows:
        writer.writerow([_csv_value(row[name]) for name, _ in COLUMNS])
    return text.getvalue()


def _fmt(value: float, scale: float = 1.0, nan: str = "—", inf: str = "never") -> str:
    """Three significant digits (all the integer digits below 10^4; e-notation from
    there, and below 10^-3)."""
    if math.isnan(value):
        return nan
    if math.isinf(value):
        return inf
    value *= scale
    if value == 0:
        return "0"
    exponent = math.floor(math.log10(abs(value)))
    if -3 <= exponent < 4:
        return f"{value:.{max(0, 2 - exponent)}f}"
    mantissa = value / 10.0 ** exponent
    if abs(round(mantissa, 2)) >= 10:
        mantissa, exponent = mantissa / 10, exponent + 1
    return f"{mantissa:.2f}e{exponent}"


#: Markdown columns: (header, key, scale to the shown unit).
_MD = (
    ("RMS pos. err. [mm]", "rms_position_error", 1e3),
    ("peak pos. err. [mm]", "peak_position_error", 1e3),
    ("RMS heading err. [mrad]", "rms_heading_error", 1e3),
    ("peak heading err. [mrad]", "peak_heading_error", 1e3),
    ("settling [s]", "settling_time", 1.0),
    ("peak τ [N m]", "peak_torque", 1.0),
    ("effort ∫‖τ‖² dt [N² m² s]", "control_effort", 1.0),
    ("TV(τ)/T [N m/s]", "torque_variation", 1.0),
    ("observer conv. [s]", "observer_convergence_time", 1.0),
)


def markdown(comparison: Comparison) -> str:
    """The table in Markdown, with its caption (the definitions) and the notes."""
    t = comparison.transient
    lines = [
        f"Posture errors after the transient, on [{t:g} s, T] (time-weighted RMS and "
        "peak of sqrt(x_e² + y_e²) and of |θ_e| wrapped to (−π, π]); settling: the first "
        "time after which |x_e|, |y_e| [m] and |θ_e| [rad] stay within 0.01 (never: not "
        "within T); peak τ: max |τ_l|, |τ_r| the wheels get; effort: ∫ (τ_l² + τ_r²) dt "
        "over the run; TV(τ)/T: total variation of the torque per second; observer conv.: "
        "worst convergence time of the disturbance estimate over the steps (to 5 % of the "
        "step; — without an observer). All from the solution (every accepted step). "
        "† the scenario's v_r is outside the range the controller's claims cover (run "
        "anyway).",
        "",
        "| scenario | controller | gains | " + " | ".join(h for h, _, _ in _MD) + " |",
        "|" + "---|" * (3 + len(_MD)),
    ]
    notes = []
    for row in comparison.rows:
        name = row["controller"] + (" †" if row["covered"] == "no" else "")
        if row["status"] == "diverged":
            notes.append(f"{row['scenario']} / {row['controller']} ({row['gains']}): "
                         f"{row['note']}")
            cells = [f"**diverged** [{len(notes)}]"] + [""] * (len(_MD) - 1)
        else:
            cells = [_fmt(row[key], scale, nan="never" if key == "settling_time" else "—",
                          inf="not converged") for _, key, scale in _MD]
        lines.append(f"| {row['scenario']} | {name} | {row['gains']} | "
                     + " | ".join(cells) + " |")
    if notes:
        lines += [""] + [f"[{k}] {note}" for k, note in enumerate(notes, 1)]
    uncovered = sorted({(r["controller"], r["scenario"], r["note"].split("; ")[-1])
                        for r in comparison.rows if r["covered"] == "no"})
    if uncovered:
        lines += [""] + [f"† {c} on {s}: {why}" for c, s, why in uncovered]
    if comparison.tuned:
        lines += ["", f"Tuned gains ({comparison.spec.describe()}):", ""]
        for name, entry in comparison.tuned.items():
            values = ", ".join(f"{k} = {v:.4g}" for k, v in entry["gains"].items())
            lines.append(f"- {name}: J {entry['cost_default']:.4g} m (default) -> "
                         f"{entry['cost_tuned']:.4g} m (tuned); {values}")
    return "\n".join(lines) + "\n"


def write_table(out: str | Path, comparison: Comparison) -> list[Path]:
    """Write ``compare.csv`` (SI units, one row per run) and ``compare.md`` atomically."""
    out = Path(out)
    return [atomic_write_text(out / "compare.csv", _csv(comparison.rows)),
            atomic_write_text(out / "compare.md", markdown(comparison))]


# ------------------------------------------------------------------ figures


#: Bar-chart panels: (key, axis label, log scale).
_PANELS = (
    ("rms_position_error", "RMS position error after the transient [m]", True),
    ("peak_position_error", "peak position error after the transient [m]", True),
    ("settling_time", "settling time [s]", False),
    ("peak_torque", "peak torque [N m]", True),
    ("control_effort", r"control effort $\int \|\tau\|^2 dt$ [N$^2$ m$^2$ s]", True),
    ("torque_variation", "torque total variation per second [N m/s]", True),
)


def _save(fig, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    return atomic_write_bytes(path, buffer.getvalue())


def metrics_figure(comparison: Comparison, gains: str = "default"):
    """Bar charts of the metrics (one panel each): groups = scenarios, a bar per
    controller; hatched: outside the controller's claims; x: no value (diverged, or
    never settled)."""
    from matplotlib.figure import Figure

    rows = [r for r in comparison.rows if (r["gains"] == "tuned") == (gains == "tuned")]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    fig = Figure(figsize=(12, 10), layout="constrained")
    axes = fig.subplots(3, 2).ravel()
    width = 0.8 / max(len(controllers), 1)
    for ax, (key, label, log) in zip(axes, _PANELS, strict=True):
        values = [r[key] for r in rows if math.isfinite(r[key]) and r[key] > 0]
        floor = min(values) / 3 if (log and values) else 0.0
        for j, name in enumerate(controllers):
            for i, scenario in enumerate(scenarios):
                row = next((r for r in rows if r["scenario"] == scenario
                            and r["controller"] == name), None)
                if row is None:
                    continue
                x = i + (j - (len(controllers) - 1) / 2) * width
                value = row[key]
                if math.isfinite(value) and (value > 0 or not log):
                    ax.bar(x, value, width * 0.9, color=f"C{j}",
                           hatch="//" if row["covered"] == "no" else None,
                           edgecolor="k" if row["covered"] == "no" else f"C{j}",
                           linewidth=0.5, label=name if i == 0 else None)
                else:
                    ax.plot(x, floor if log else 0.0, "x", color=f"C{j}", ms=7, mew=2,
                            clip_on=False, label=name if i == 0 else None)
        if log and values:
            ax.set_yscale("log")
            ax.set_ylim(bottom=floor)
        ax.set_xticks(range(len(scenarios)), scenarios, rotation=30, ha="right")
        ax.set_ylabel(label, fontsize="small")
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(controllers))
    fig.suptitle(f"Controllers compared ({gains} gains); hatched: outside the range of v_r "
                 "its claims cover; x: no value (diverged, or never settled)",
                 fontsize="medium")
    return fig


def error_figure(comparison: Comparison, scenario: str):
    """Position error sqrt(x_e^2 + y_e^2) [m] against time of every controller on
    ``scenario`` (log scale; dashed: tuned gains), from the full-resolution runs."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    controllers = list(dict.fromkeys(r["controller"] for r in comparison.rows))
    for (label, name, gains), (t, error) in comparison.curves.items():
        if label != scenario:
            continue
        j = controllers.index(name)
        ax.plot(t, np.maximum(error, 1e-7), color=f"C{j}", lw=1.0,
                ls="--" if gains == "tuned" else "-",
                label=name + (" (tuned)" if gains == "tuned" else ""))
    ax.axvline(comparison.transient, color="k", lw=0.8, ls=":",
               label=f"end of the transient ({comparison.transient:g} s)")
    ax.set(yscale="log", xlabel="t [s]", ylabel="position error $\\sqrt{x_e^2 + y_e^2}$ [m]",
           title=f"Position error on `{scenario}`")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1))
    return fig


def draw_comparison(comparison: Comparison, out: str | Path) -> list[Path]:
    """Write ``metrics_default.png`` (``metrics_tuned.png`` with tuning) and
    ``error_<scenario>.png`` for each scenario into ``out``."""
    out = Path(out)
    paths = [_save(metrics_figure(comparison, "default"), out / "metrics_default.png")]
    if any(r["gains"] == "tuned" for r in comparison.rows):
        paths.append(_save(metrics_figure(comparison, "tuned"), out / "metrics_tuned.png"))
    for scenario in dict.fromkeys(r["scenario"] for r in comparison.rows):
        paths.append(_save(error_figure(comparison, scenario), out / f"error_{scenario}.png"))
    return paths

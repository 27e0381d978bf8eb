"""``dcl-sym tune``: gains for any registry controller, chosen by requirements over a set
of plants (:mod:`dcl_sym.studies.tune_spec`), written as a full scenario.

The steps:

1. **The problem** (:func:`load_problem`): the scenario of ``--config`` switched to the
   controller, its ``[requirements]``, ``[uncertainty]`` and ``[tuning]`` validated, and
   the plant set made, before any run.  The runs of the tuning are on the toolkit's
   model of the plant (``plant.engine = "model"``: a MuJoCo run is about 250 times
   slower); the chosen design is then run on the scenario's own plant.
2. **Global exploration**: the scenario's gains and ``candidates`` Latin-hypercube
   points (the sweep's :func:`dcl_sym.studies.sweep.latin_hypercube`, each gain
   log-uniform), in three rounds: half of them in the bounds its descriptor declares
   (:attr:`dcl_sym.controllers.Controller.gain_bounds`), a quarter in a box of
   :data:`ZOOM` of each log-range about the best so far, a quarter in one half as wide.
   Each is run on the nominal plant, and on the rest of the set if the nominal run
   meets the run requirements (:func:`dcl_sym.studies.compare_rows.run_row`).  A
   candidate's soft cost is its worst plant's (:meth:`Requirements.soft_cost`); "best"
   is the fewest failed requirements, then the least time at the limit, then the cost.
   A candidate whose runs meet the run requirements gets a cheap radius check there and
   then (:func:`_screen`: the sampled loop's spectral radius at the set's largest delay,
   frozen at the margins' points along its run), so a candidate that tracks
   only by chattering at the motors' limit fails ``epsilon`` before the next round's
   box is centred, and the zoom rounds centre on stable candidates.
3. **The hard requirements**, for the best :data:`MARGIN_CHECKS` by the soft cost:
   every run of the set finishes; on the nominal run the peak torque is within the
   actuators' limit (and ``peak_torque``) and the share of time at the limit is at
   most ``limit_fraction``;
   and the margins of the sampled loop (:mod:`dcl_sym.verify.margins`: the controller's
   model against the scenario's own plant, its robot, wheels and encoders
   (:func:`margin_plant`), its adaptive estimates held
   (:attr:`dcl_sym.controllers.Controller.adaptive`), frozen along the sampled run the
   simulator makes on it at the scenario's rate, with its motors' limit and lag, from
   the transient to T:
   :func:`margin_options`): at every sensor delay of the set, posture and velocity
   lagged, the spectral radius <= 1 - epsilon at every frozen point; and the sampled
   delay margin, the largest velocity lag L the sampled loop bears with that radius,
   (L + 1) / rate >= margin_factor times the chain's lag D (:func:`chain_lag`: the
   largest delay + 1 samples, each up to 1 + the largest jitter periods long, and one
   period more when steps overrun; :func:`required_lag`).  The sampled map holds the
   delay, the hold and the motors' lag, so none of them is counted twice: D is the lag
   the sensor chain adds, the factor the margin on it.  Gains whose runs track only
   because the motors' limit holds an oscillation (a linearization unstable at every
   frozen point, the torque chattering to the limit) fail the radius.  The first
   candidate that meets them all, and whose nominal run on the scenario's own plant
   meets the run requirements too, is the design, once the same two margin
   requirements hold **at every plant of the set that the linearization sees**
   (:func:`margin_vertices`: the vertices of the box of m, I, d, the wheels' radii, the
   motors' lag and the sensor delay, each its own plant against the controller's model;
   jitter and overruns are in D), else the next candidate is tried; the first to fail
   there alone is given the margin repair (:func:`_repair`: one gain at a time by x 0.5
   or x 2, the moves that bring the failing vertices within the bound evaluated as
   candidates).  When none does, :class:`TuningInfeasible` names the binding
   requirement and the best value any candidate reached, and nothing is written.
4. **Gradient refinement** from the least-cost candidate that meets the margins: IPOPT
   on the surrogate sampled loop, gradients by AD
   (:func:`dcl_sym.studies.tune_loop.refine`); its result is run and its margins
   checked like the candidates', and it is the design if it meets every requirement and
   costs less.  When no candidate meets the run requirements, it starts from a stable
   one that fails the limit alone (:func:`_limit_start`: the surrogate's cost holds the
   limit).  Not run when no candidate checked meets the margins: the surrogate's cost
   does not contain them.
"""

from __future__ import annotations

import itertools
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import CodegenError, ScenarioError
from ..fileio import atomic_write_text
from ..runtime.firmware import verified_layout
from ..sim.scenario import Scenario
from ..sim.scenario_toml import TUNE_SECTIONS, load_scenario, with_overrides
from ..verify.margins import MarginOptions, MarginPlant, sampled_loop, worst_radius
from .compare_rows import run_row
from .sweep import latin_hypercube
from .tune_loop import Refinement, refine
from .tune_spec import (
    UNCERTAINTY_KEYS,
    Budget,
    Requirements,
    TuningInfeasible,
    Uncertainty,
    plant_set,
    read_table,
)

__all__ = ["LINEARIZED", "Candidate", "TuneProblem", "TuneResult", "chain_lag",
           "load_problem", "margin_options", "margin_plant", "margin_vertices", "required_lag",
           "tune_design", "tuned_toml", "write_tuned"]

#: The most candidates whose margins are computed (in rank order) before giving up; the
#: scenario's own gains are checked last when they are not among them.
MARGIN_CHECKS = 24


@dataclass(frozen=True)
class TuneProblem:
    """A tuning problem, validated.

    Parameters
    ----------
    scenario : Scenario
        The nominal scenario, switched to the controller.
    requirements : Requirements
    uncertainty : Uncertainty
    budget : Budget
    plants : list of PlantPoint
        The plant set, nominal first, on the plant the scenario names.
    tables : dict
        The ``[requirements]`` and ``[tuning]`` tables in full (defaults filled in), the
        ``[uncertainty]`` table as given.
    not_robots : list of (dict, str)
        The points of the box left out of the set as no robot: their values, the reason.

    Examples
    --------
    >>> from dcl_sym import load_problem
    >>> problem = load_problem(None, "kanayama_ct", ["simulation.controller_rate=1000"])
    >>> [plant.label for plant in problem.plants], problem.not_robots
    (['nominal'], [])
    """

    scenario: Scenario
    requirements: Requirements
    uncertainty: Uncertainty
    budget: Budget
    plants: list
    tables: dict
    not_robots: list = field(default_factory=list)

    @property
    def bounds(self) -> dict:
        """The tuned gains' bounds (the descriptor's)."""
        return dict(self.scenario.descriptor.gain_bounds)


def _split_settings(settings: list[str]) -> tuple[list[str], dict]:
    """(scenario settings, {section: {key: value}} of the tune sections)."""
    plain, tables = [], {}
    for setting in settings:
        head = setting.split("=", 1)[0].strip()
        section = head.split(".")[0]
        if section in TUNE_SECTIONS and "=" in setting:
            key = head.split(".", 1)[1] if "." in head else ""
            if not key:
                raise ScenarioError(f"a setting must name section.key, got {head!r}")
            text = setting.split("=", 1)[1].strip()
            try:
                value = tomllib.loads(f"v = {text}")["v"]
            except tomllib.TOMLDecodeError:
                value = text  # a bare word: refused by name where a number is asked
            tables.setdefault(section, {})[key] = value
        else:
            plain.append(setting)
    return plain, tables


def load_problem(config: str | Path | None, controller: str,
                 settings: list[str] | None = None) -> TuneProblem:
    """The tuning problem of a scenario file (see the module doc).

    Parameters
    ----------
    config : path or None
        The scenario TOML with ``[requirements]``, ``[uncertainty]`` and ``[tuning]``
        (each optional: the defaults, no uncertainty); None: the paper's scenario.
    controller : str
        A key of :data:`dcl_sym.controllers.CONTROLLERS`.
    settings : list of str, optional
        ``section.key=value`` overrides, the tune sections' keys included.

    Returns
    -------
    TuneProblem

    Raises
    ------
    ScenarioError
        A bad scenario, requirement, range or budget; a controller without gain bounds;
        a sampled controller is needed (``simulation.controller_rate`` > 0).

    Examples
    --------
    >>> from dcl_sym import load_problem
    >>> problem = load_problem(None, "kanayama_ct", ["simulation.controller_rate=1000",
    ...                                              "uncertainty.m=[-0.2, 0.2]"])
    >>> len(problem.plants), sorted(problem.bounds)[:2]  # nominal, 2 vertices, 2 samples
    (5, ['K_theta', 'K_x'])
    """
    plain, given = _split_settings(list(settings or []))
    base = load_scenario(config)
    tables = {}
    if config is not None:
        try:
            data = tomllib.loads(Path(config).read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
            raise ScenarioError(f"cannot read {config}: {err}") from err
        tables = {s: dict(data.get(s, {})) for s in TUNE_SECTIONS}
    for section in TUNE_SECTIONS:
        tables[section] = {**tables.get(section, {}), **given.get(section, {})}
    scenario = with_overrides(base.with_controller(controller), plain)
    if scenario.controller_rate <= 0:
        raise ScenarioError("tuning needs a sampled controller: `simulation.controller_rate` "
                            "must be > 0 (e.g. --set simulation.controller_rate=1000), got 0")
    if not scenario.descriptor.gain_bounds:
        raise ScenarioError(f"controller `{controller}` declares no gain bounds "
                            "(`gain_bounds` of its descriptor): nothing to tune")
    requirements = read_table(Requirements, "requirements", tables["requirements"])
    if not requirements.transient < scenario.T:
        raise ScenarioError(f"`requirements.transient` ({requirements.transient:g} s) must "
                            f"end before T = {scenario.T:g} s")
    budget = read_table(Budget, "tuning", {k: v for k, v in tables["tuning"].items()
                                           if k != "record"})  # a tuned file's record
    uncertainty = Uncertainty.from_table(tables["uncertainty"], scenario)
    not_robots: list = []
    plants = plant_set(scenario, uncertainty, budget, not_robots)
    return TuneProblem(scenario, requirements, uncertainty, budget, plants,
                       {"requirements": asdict(requirements),
                        "uncertainty": tables["uncertainty"], "tuning": asdict(budget)},
                       not_robots)


@dataclass
class Candidate:
    """One candidate's gains and what its runs and margins gave."""

    gains: dict
    origin: str
    rows: list = field(default_factory=list)
    cost: float = math.inf
    worst_plant: str = ""
    failed: list = field(default_factory=list)
    margins: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TuneResult:
    """The design and how it was found.

    Parameters
    ----------
    scenario : Scenario
        The tuned scenario (the nominal one with the tuned gains).
    candidate : Candidate
        The chosen candidate (its runs on the model plant, its margins).
    own_plant : dict
        Its nominal run on the scenario's own plant (a row of :func:`run_row`).
    default_cost : float
        The scenario's own gains' worst soft cost.
    refinement : Refinement or None
        IPOPT's result (None when the budget has no iterations or no candidate met the
        run requirements).
    evaluated : int
        Candidates run.
    seconds : float
        Wall time [s].
    """

    scenario: Scenario
    candidate: Candidate
    own_plant: dict
    default_cost: float
    refinement: Refinement | None
    evaluated: int
    seconds: float


def _model_plant(scenario: Scenario) -> Scenario:
    """The exploration's runs: the model plant and the controller's generated step (the
    scenario's own plant and firmware step are the final check's; a firmware step at
    other gains is built, with its stable periods, once per candidate)."""
    settings = ['plant.engine="model"'] if scenario.physics.engine != "model" else []
    settings += ['controller.firmware=""'] if scenario.firmware else []
    return with_overrides(scenario, settings) if settings else scenario


#: The second round of the exploration samples a box about the first round's best, of
#: this share of each gain's log-range on either side.
ZOOM = 0.125


def _candidates(problem: TuneProblem, count: int, rng: np.random.Generator,
                center: dict | None = None, zoom: float = ZOOM) -> list[dict]:
    """``count`` log-uniform Latin-hypercube points in the bounds, or (``center``) in
    the box of ``zoom`` of each log-range about it, within the bounds."""
    box = {}
    for n, (low, high) in problem.bounds.items():
        a, b = math.log(low), math.log(high)
        if center is not None:
            middle, half = math.log(center[n]), zoom * (b - a)
            a, b = max(a, middle - half), min(b, middle + half)
        box[n] = (a, b)
    columns = {n: latin_hypercube(rng, count) for n in box}
    return [{n: float(math.exp(a + (b - a) * columns[n][k])) for n, (a, b) in box.items()}
            for k in range(count)]


def at_limit(row: dict) -> float:
    """The share of a run at the torque limit that ``limit_fraction`` bounds: the torque
    the wheels get at the limit, or the command beyond it holding the integrators
    (:func:`dcl_sym.sim.metrics.held_fraction`), whichever is more.  Behind the motors'
    lag the first alone misses a command that saturates sample by sample: on real_robot
    a design read 0.0 % while its integrators were held on 85 % of the samples."""
    held = row.get("held_fraction", math.nan)
    share = row.get("limit_fraction", math.inf)
    return max(share, held) if not math.isnan(held) else share


def _rank(candidate: Candidate, requirements: Requirements) -> tuple:
    """Fewest failed requirements, then least time at the limit above the requirement,
    then the soft cost."""
    nominal = candidate.rows[0] if candidate.rows else {}
    excess = at_limit(nominal) - requirements.limit_fraction
    return (len(candidate.failed), max(excess, 0.0) if not math.isnan(excess) else math.inf,
            candidate.cost)


def _with_gains(scenario: Scenario, gains: dict) -> Scenario:
    return replace(scenario, gains=replace(scenario.gains, **gains))


def _run_requirements(rows: list[dict], scenario: Scenario, requirements: Requirements
                      ) -> list[tuple[str, float, str]]:
    """(requirement, value, text) of each run requirement a candidate fails."""
    failed = []
    diverged = [row["plant"] for row in rows if row["status"] != "ok"]
    if diverged:
        failed.append(("stable", len(diverged), f"the runs of {len(diverged)} plants of the "
                       f"set diverge ({', '.join(diverged[:3])})"))
    nominal = rows[0]
    if nominal["status"] == "ok":
        limit = min(requirements.peak_torque, max(scenario.tau_max))
        if nominal["peak_torque"] > limit * (1 + 1e-9):
            failed.append(("peak_torque", nominal["peak_torque"],
                           f"peak torque {nominal['peak_torque']:.4g} N m > the limit "
                           f"{limit:g} N m"))
        share = at_limit(nominal)
        if share > requirements.limit_fraction:
            failed.append(("limit_fraction", share,
                           f"a motor at its limit {100 * share:.3g} % of the time (the "
                           f"torque {100 * nominal['limit_fraction']:.3g} %, the integrators "
                           f"held {100 * nominal['held_fraction']:.3g} %) > "
                           f"{100 * requirements.limit_fraction:g} %"))
    return failed


def _evaluate(simulator, problem: TuneProblem, gains: dict, origin: str) -> Candidate:
    """Run ``gains`` on every plant of the set (on the model plant)."""
    candidate = Candidate(gains, origin)
    try:
        _with_gains(problem.scenario, gains)
    except (TypeError, ValueError) as err:
        candidate.failed = [("gains", math.nan, f"refused: {err}")]
        return candidate
    costs = []
    for plant in problem.plants:
        row, _ = run_row(simulator, _model_plant(_with_gains(plant.scenario, gains)),
                         problem.requirements.transient, record=False)
        row["plant"] = plant.label
        candidate.rows.append(row)
        costs.append(problem.requirements.soft_cost(
            row["rms_position_error"], row["torque_variation"], row["control_effort"])
            if row["status"] == "ok" else math.inf)
        if plant.label == "nominal" and _run_requirements(
                candidate.rows, problem.scenario, problem.requirements):
            break  # the nominal run fails: the rest of the set need not be run
    worst = int(np.argmax(costs))
    candidate.cost, candidate.worst_plant = costs[worst], problem.plants[worst].label
    candidate.failed = _run_requirements(candidate.rows, problem.scenario,
                                         problem.requirements)
    return candidate


def _delays(problem: TuneProblem) -> list[int]:
    return sorted({p.scenario.sensors.delay for p in problem.plants})


def _largest(problem: TuneProblem, key: str) -> float:
    """The largest value of the ``[uncertainty]`` key's field over the box (the
    scenario's own value when the key is not varied)."""
    if key in problem.uncertainty.ranges:
        return problem.uncertainty.value(key, 1.0)
    section, name = UNCERTAINTY_KEYS[key][0].split(".")
    return problem.scenario.as_toml_dict()[section][name]


def chain_lag(problem: TuneProblem) -> float:
    """D [s], the lag the sample chain adds at its worst over the box: (delay + 1)
    samples (the sensor delay, half a sample of the hold and half of the encoders'
    difference), each up to (1 + jitter) periods long, and one period more when a step
    overruns (the command of the sample before held): ((delay + 1) (1 + jitter) +
    [overrun_every > 0]) / rate, each at its largest (see the module doc)."""
    delay, jitter = _largest(problem, "delay"), _largest(problem, "jitter")
    overruns = 1 if _largest(problem, "overrun_every") else 0
    return ((delay + 1) * (1 + jitter) + overruns) / problem.scenario.controller_rate


def margin_plant(plant: Scenario) -> MarginPlant:
    """The plant of a scenario as the margins' step map moves it
    (:class:`dcl_sym.verify.margins.MarginPlant`): ``[plant]``'s robot, wheels' spin
    inertia and radii, measured through encoders that count with ``[robot]``'s radii
    (when it has encoders; else the velocity measured true)."""
    robot = plant.robot
    encoders = plant.robot_wheels.radii(robot.r) if plant.sensors.encoder_ticks else None
    return MarginPlant(plant.plant_params, float(plant.physics.I_w),
                       plant.plant_wheels.radii(plant.plant_params.r), encoders)


def margin_options(scenario: Scenario, problem: TuneProblem, delay: int,
                   plant: Scenario | None = None) -> MarginOptions:
    """The margins' options of a candidate's ``scenario`` at a sensor ``delay``: frozen
    along the sampled run the simulator makes (the rate, the delay, the motors' limit and
    lag) after the transient, the controller's model against ``plant``'s robot, motors'
    lag and encoders (:func:`margin_plant`; default: the scenario's own plant)."""
    transient = problem.requirements.transient
    plant = plant or scenario
    return MarginOptions(reference=scenario.reference, robot=scenario.robot,
                         gains=scenario.gains, points=problem.budget.points,
                         substeps=problem.budget.substeps, settle=transient,
                         span=scenario.T - transient, actuator_lag=plant.actuators.lag,
                         nominal_rate=scenario.controller_rate, nominal_delay=delay,
                         torque_limit=float(min(scenario.tau_max)),
                         plant=margin_plant(plant), held=scenario.descriptor.adaptive)


def required_lag(problem: TuneProblem) -> int:
    """The velocity's lag [samples] the sampled loop must bear for the margin
    requirement: the least L with (L + 1) / rate >= margin_factor x D (the lag L, half a
    sample of the hold and half of the encoders' difference; the hold and the motors'
    lag are in the sampled map already, so nothing is counted twice)."""
    samples = problem.requirements.margin_factor * chain_lag(problem) \
        * problem.scenario.controller_rate
    return max(int(_largest(problem, "delay")), math.ceil(samples - 1 - 1e-9))


def _sampled_margin(scenario: Scenario, problem: TuneProblem, limit: float) -> float:
    """The sampled delay margin [s]: (L + 1) / rate for the largest velocity lag L from
    the set's largest delay to :func:`required_lag` at which the sampled loop (posture
    lagged by that delay) keeps its spectral radius <= ``limit``; 0 when none does."""
    delay = max(_delays(problem))
    options = margin_options(scenario, problem, delay)
    for lag in range(required_lag(problem), delay - 1, -1):
        if worst_radius(scenario.descriptor, options, scenario.controller_rate,
                        (lag, delay))[0] <= limit:
            return (lag + 1) / scenario.controller_rate
    return 0.0


def _radius_failure(radius: float, limit: float, where: str = ""
                    ) -> list[tuple[str, float, str]]:
    """The requirement ``epsilon`` failed by a spectral ``radius`` above ``limit``."""
    return [] if radius <= limit else [
        ("epsilon", radius, f"spectral radius {radius:.6g} > 1 - epsilon = {limit:.6g}{where}")]


def _screen(problem: TuneProblem, candidate: Candidate) -> list[tuple[str, float, str]]:
    """The exploration's radius check of a candidate that meets the run requirements:
    the sampled loop at the set's largest delay (posture and velocity lagged), frozen at
    the margins' points along its run (about a second a candidate: the radius alone, not
    the margins' second check, exact test and delay scan).  A radius above 1 - epsilon
    at one of them is a frozen point at which the requirement fails,
    so the candidate fails ``epsilon`` and the zoom rounds do not centre on it: gains
    that track only by chattering at the motors' limit are told from stable ones before
    the next round is drawn, not after the exploration."""
    scenario = _with_gains(problem.scenario, candidate.gains)
    delay = max(_delays(problem))
    options = margin_options(scenario, problem, delay)
    radius = worst_radius(scenario.descriptor, options, scenario.controller_rate,
                          (delay, delay))[0]
    candidate.margins = {"screen_spectral_radius": radius}
    return _radius_failure(radius, 1 - problem.requirements.epsilon,
                           f" (the exploration's check, {options.points} points, "
                           f"{delay} samples of lag)")


def _margins(problem: TuneProblem, candidate: Candidate) -> list[tuple[str, float, str]]:
    """The margin requirements a candidate fails; its margins kept on it."""
    scenario = _with_gains(problem.scenario, candidate.gains)
    controller, rate = scenario.descriptor, scenario.controller_rate
    radii = {d: sampled_loop(controller, rate, d, "both", margin_options(scenario, problem, d)
                             )["spectral_radius"] for d in _delays(problem)}
    limit = 1 - problem.requirements.epsilon
    worst = max(radii.values())
    margin = _sampled_margin(scenario, problem, limit) if worst <= limit else 0.0
    required = problem.requirements.margin_factor * chain_lag(problem)
    candidate.margins = {**candidate.margins, "spectral_radius": worst,
                         "spectral_radius_by_delay": {str(d): r for d, r in radii.items()},
                         "delay_margin": margin, "delay_margin_required": required}
    failed = _radius_failure(worst, limit)
    if not margin >= required * (1 - 1e-9):
        failed.append(("margin_factor", margin, f"sampled delay margin on nu "
                       f"{margin * 1e3:.4g} ms < {problem.requirements.margin_factor:g} x "
                       f"{chain_lag(problem) * 1e3:.4g} ms"))
    if scenario.firmware:
        failed += _firmware_period(scenario)
    return failed


#: The ``[uncertainty]`` keys that enter the sampled linearization: the plant's robot and
#: wheels against the controller's model, the motors' lag, the sensor delay.  The
#: timing's jitter and overruns do not (the map holds one period): they enter the delay
#: bound, :func:`chain_lag`.
LINEARIZED = ("m", "I", "d", "r", "r_left", "r_right", "lag", "delay")


def margin_vertices(problem: TuneProblem) -> tuple[list[tuple[dict, Scenario]], list]:
    """The plants at which the design's margins are checked: the vertices of the box of
    the :data:`LINEARIZED` keys of ``[uncertainty]`` (the other keys at their nominal
    values), all 2^n of them when 2^n <= ``tuning.margin_vertices``, else that many: the
    corner of the largest lag and delay (the robot nominal) and the rest drawn (seeded).
    Returns ((values, plant scenario) of each, (values, reason) of the vertices that are
    no robot)."""
    keys = [k for k in problem.uncertainty.ranges if k in LINEARIZED]
    corners = [dict(zip(keys, c, strict=True))
               for c in itertools.product((0.0, 1.0), repeat=len(keys))]
    most = problem.budget.margin_vertices
    if len(corners) > most:
        chain = {k: 1.0 for k in keys if k in ("lag", "delay")}  # the robot nominal
        rng = np.random.default_rng(problem.budget.seed)
        drawn = sorted(rng.choice(len(corners), max(most - 1, 0), replace=False))
        corners = [chain, *(corners[k] for k in drawn)][:most]
    found, not_robots = [], []
    for corner in corners:
        values = {k: problem.uncertainty.value(k, u) for k, u in corner.items()}
        try:
            found.append((values, with_overrides(problem.scenario,
                                                 problem.uncertainty.settings(values))))
        except ScenarioError as err:  # a corner the plant's physics refuses
            not_robots.append((values, str(err)))
    return found, not_robots


def _vertex_margins(problem: TuneProblem, candidate: Candidate
                    ) -> list[tuple[str, float, str]]:
    """The margin requirements a candidate fails at a vertex of :func:`margin_vertices`:
    at each, the controller's model against that plant, its motors' lag and its sensor
    delay d (posture and velocity lagged by d), the spectral radius <= 1 - epsilon at
    every frozen point of the sampled run on it, and with the velocity lagged by
    :func:`required_lag` samples too (the delay margin).  The worst of each is kept on
    the candidate (``vertex_*`` of its margins)."""
    scenario = _with_gains(problem.scenario, candidate.gains)
    controller, rate = scenario.descriptor, scenario.controller_rate
    limit, lag_nu = 1 - problem.requirements.epsilon, required_lag(problem)
    vertices, not_robots = margin_vertices(problem)
    worst = {"radius": (-math.inf, 0.0, {}), "margin": (-math.inf, 0.0, {})}
    for values, plant in vertices:
        delay = plant.sensors.delay
        options = margin_options(scenario, problem, delay, _with_gains(plant, candidate.gains))
        for kind, lags in (("radius", (delay, delay)), ("margin", (lag_nu, delay))):
            radius, t, _ = worst_radius(controller, options, rate, lags)
            if radius > worst[kind][0]:
                worst[kind] = (radius, t, values)
    candidate.margins = {
        **candidate.margins, "vertices": len(vertices),
        "vertices_not_robots": len(not_robots),
        "vertex_keys": [k for k in problem.uncertainty.ranges if k in LINEARIZED],
        "vertex_worst_radius": worst["radius"][0], "vertex_worst_t": worst["radius"][1],
        "vertex_worst_values": worst["radius"][2],
        "vertex_worst_margin_radius": worst["margin"][0],
        "vertex_worst_margin_values": worst["margin"][2]}
    failed = []
    radius, t, values = worst["radius"]
    failed += _radius_failure(radius, limit, f" at t = {t:.4g} s on the vertex {values}")
    radius, t, values = worst["margin"]
    if radius > limit:
        failed.append(("margin_factor", math.nan, f"the sampled loop with "
                       f"{lag_nu} samples of velocity lag, spectral radius {radius:.6g} > "
                       f"{limit:.6g} at t = {t:.4g} s on the vertex {values}: its delay "
                       f"margin is below {problem.requirements.margin_factor:g} x "
                       f"{chain_lag(problem) * 1e3:.4g} ms"))
    return failed


#: The margin repair's moves: each tuned gain alone times each factor (within its
#: bounds); the first :data:`REPAIR_TRIES` of them by the radius at the failing vertex
#: are evaluated as candidates.
REPAIR_STEPS, REPAIR_TRIES = (0.5, 2.0), 3


def _repair(simulator, problem: TuneProblem, candidate: Candidate,
            log: Callable[[str], None]) -> list[Candidate]:
    """Candidates near one whose runs and nominal margins meet the requirements but whose
    margins fail at a vertex of the set (:func:`_vertex_margins`): each tuned gain alone
    scaled by each of :data:`REPAIR_STEPS` within its bounds, scored by the worse of the
    radius at the vertex where the radius is worst and the lagged radius at the vertex
    where that is worst (the two it failed at); of the moves that bring both within 1 -
    epsilon, the :data:`REPAIR_TRIES` of least score are evaluated like any candidate
    (their runs on the set, then the margins).  The surrogate's cost does not contain
    the margins, so the refinement can end just outside them at a vertex; a move of one
    gain is a search on the margins alone, and its result is checked in full (the design
    only if it meets every requirement, at the vertices too)."""
    scenario = _with_gains(problem.scenario, candidate.gains)
    rate, limit = scenario.controller_rate, 1 - problem.requirements.epsilon
    checks = []
    for key, lags in (("vertex_worst_values", None), ("vertex_worst_margin_values",
                                                      required_lag(problem))):
        plant = with_overrides(problem.scenario, problem.uncertainty.settings(
            candidate.margins[key]))
        delay = plant.sensors.delay
        checks.append((plant, delay, (lags if lags is not None else delay, delay)))

    def score(gains: dict) -> float:
        moved = _with_gains(scenario, gains)
        return max(worst_radius(moved.descriptor, margin_options(
            moved, problem, delay, _with_gains(plant, gains)), rate, lags)[0]
            for plant, delay, lags in checks)

    moves = []
    for name, (low, high) in problem.bounds.items():
        for factor in REPAIR_STEPS:
            value = candidate.gains[name] * factor
            if low <= value <= high:
                gains = {**candidate.gains, name: value}
                moves.append((score(gains), f"{name} x {factor:g}", gains))
    within = sorted((m for m in moves if m[0] <= limit), key=lambda m: m[0])
    log(f"margin repair of {candidate.origin}: {len(within)} of {len(moves)} one-gain "
        f"moves bring the failing vertices within {limit:.6g}"
        + (f" (the best: {within[0][1]}, {within[0][0]:.6g})" if within else ""))
    tried = []
    for _, move, gains in within[:REPAIR_TRIES]:
        moved = _evaluate(simulator, problem, gains, f"margin repair ({move})")
        if not moved.failed:
            moved.failed = _margins(problem, moved)
        tried.append(moved)
    return sorted(tried, key=lambda c: c.cost)


def _firmware_period(scenario: Scenario) -> list[tuple[str, float, str]]:
    """The firmware step's own bound at the candidate's gains: the longest period the
    timing stage gives within the stable period its init accepts for the lag (the rule
    the simulator's firmware run applies,
    :func:`dcl_sym.runtime.firmware.verified_layout`)."""
    lag = scenario.sensors.delay
    try:
        periods = verified_layout(scenario.descriptor, scenario.robot, scenario.gains).dt_stable
    except CodegenError as err:  # stable at no rate the firmware's analysis scans
        return [("firmware_period", math.inf, f"the {scenario.firmware} firmware step at "
                 f"these gains accepts no period: {err}")]
    longest = (1 + scenario.timing.jitter) / scenario.controller_rate
    if lag < len(periods) and longest <= periods[lag]:
        return []
    rate = (1 + scenario.timing.jitter) / periods[lag] if lag < len(periods) else math.inf
    return [("firmware_period", rate, f"the {scenario.firmware} firmware step at these gains "
             f"accepts at most {periods[lag] * 1e3:.4g} ms with {lag} samples of lag, "
             f"below the longest period {longest * 1e3:.4g} ms: it needs {rate:.4g} Hz")]


#: Candidates whose runs fail the limit alone given the margins when no candidate meets
#: the run requirements (:func:`_limit_start`).
LIMIT_STARTS = 8


def _limit_start(problem: TuneProblem, candidates: list[Candidate],
                 log: Callable[[str], None]) -> Candidate | None:
    """A start for the refinement when no candidate meets the run requirements and the
    margins: of those that fail the limit alone, nearest it first (:func:`at_limit` of
    the nominal run), those that pass the exploration's radius check (:func:`_screen`),
    and of the first :data:`LIMIT_STARTS` of them the first that meets the margins.  The
    surrogate's cost holds the limit (a penalty on its share at the limit), not the
    margins, so descending it from a stable candidate over the limit can end within it;
    the result is run and checked like any candidate (the start is never the design)."""
    over = sorted((c for c in candidates if {f[0] for f in c.failed} == {"limit_fraction"}),
                  key=lambda c: at_limit(c.rows[0]))
    tried = 0
    for candidate in over:
        if tried == LIMIT_STARTS:
            break
        screened = _screen(problem, candidate)
        if screened:
            candidate.failed += screened
            continue
        tried += 1
        failed = _margins(problem, candidate)
        candidate.failed += failed
        if not failed:
            return candidate
        log(f"{candidate.origin} (over the limit): {'; '.join(f[2] for f in failed)}")
    return None


def _at_vertices(problem: TuneProblem, candidate: Candidate, log: Callable[[str], None]
                 ) -> list[tuple[str, float, str]]:
    """:func:`_vertex_margins` once per candidate (kept on its margins), logged."""
    if "vertex_failed" not in candidate.margins:
        failed = _vertex_margins(problem, candidate)
        m = candidate.margins
        m["vertex_failed"] = failed
        log(f"{candidate.origin}: margins at {m['vertices']} vertices of "
            f"{', '.join(m['vertex_keys']) or 'the nominal plant'}: worst spectral radius "
            f"{m['vertex_worst_radius']:.6g} (t = {m['vertex_worst_t']:.4g} s, "
            f"{m['vertex_worst_values']}), with {required_lag(problem)} samples of "
            f"velocity lag {m['vertex_worst_margin_radius']:.6g}")
    return candidate.margins["vertex_failed"]


#: The requirements decided by the margins (computed for the best candidates only).
_MARGIN_REQUIREMENTS = ("epsilon", "margin_factor", "firmware_period")
#: How each requirement's best value is chosen and shown: (better is lower?, text).
_BEST = {
    "stable": (True, "the fewest plants whose run diverges: {:.0f}"),
    "peak_torque": (True, "the lowest peak torque: {:.4g} N m"),
    "limit_fraction": (True, "the least time at the limit: {:.3%}"),
    "epsilon": (True, "the least spectral radius: {:.6g}"),
    "margin_factor": (False, "the largest delay margin: {:.4g} s"),
    "firmware_period": (True, "the lowest rate the firmware step accepts: {:.4g} Hz"),
    "gains": (True, "{}"),
}


def _infeasible(candidates: list[Candidate], problem: TuneProblem) -> TuningInfeasible:
    """The error naming the binding requirement: the first requirement whose best value
    over the candidates still fails it (else the one the best-ranked candidate fails)."""
    failures: dict[str, list[float]] = {}
    for c in candidates:
        for name, value, _ in c.failed:
            failures.setdefault(name, []).append(value)

    def passes(c: Candidate, name: str) -> bool:  # the margins: only where computed
        checked = "spectral_radius" in c.margins or name not in _MARGIN_REQUIREMENTS
        return checked and name not in {f[0] for f in c.failed}

    binding = next((name for name in _BEST if name in failures
                    and not any(passes(c, name) for c in candidates)), None)
    if binding is None:
        ranked = sorted((c for c in candidates if c.failed),
                        key=lambda c: (len(c.failed), c.cost))
        binding = ranked[0].failed[0][0]
    lower, text = _BEST[binding]
    values = [v for v in failures[binding] if not math.isnan(v)]
    best = (min(values) if lower else max(values)) if values else math.nan
    key = "requirements." + binding if binding not in ("stable", "gains") else binding
    return TuningInfeasible(
        f"no gains of `{problem.scenario.controller}` meet the requirements: the binding one "
        f"is `{key}` ({_requirement_text(binding, problem)}); of {len(candidates)} "
        f"candidates, {text.format(best)}; relax it, widen the gain bounds or give a larger "
        "budget (`tuning.candidates`); nothing was written", binding=key, best=best)


def _requirement_text(name: str, problem: TuneProblem) -> str:
    r = problem.requirements
    return {
        "stable": "every run of the plant set finishes",
        "peak_torque": f"peak torque <= {min(r.peak_torque, max(problem.scenario.tau_max)):g}"
                       " N m",
        "limit_fraction": f"at the torque limit <= {100 * r.limit_fraction:g} % of the time",
        "epsilon": f"spectral radius <= 1 - {r.epsilon:g}",
        "margin_factor": f"delay margin >= {r.margin_factor:g} x {chain_lag(problem):g} s",
        "gains": "gains its dataclass accepts",
    }[name]


def tune_design(simulator, problem: TuneProblem, log: Callable[[str], None] = print
                ) -> TuneResult:
    """Tune (see the module doc).

    Parameters
    ----------
    simulator : Simulator
        Runs the candidates (its compiled-library cache).
    problem : TuneProblem
        From :func:`load_problem`.
    log : callable
        Receives one line per step.

    Returns
    -------
    TuneResult

    Raises
    ------
    TuningInfeasible
        No candidate meets the hard requirements (names the binding one).

    Examples
    --------
    >>> from dcl_sym import Simulator, load_problem, tune_design
    >>> settings = ["simulation.controller_rate=1000", "simulation.T=2",
    ...         "disturbance.left.steps=[]", "disturbance.right.steps=[]",
    ...         "requirements.transient=1", "tuning.candidates=0", "tuning.iterations=0",
    ...         "tuning.points=4"]
    >>> problem = load_problem(None, "kanayama_ct", settings)  # its own gains alone
    >>> result = tune_design(Simulator(), problem, log=lambda line: None)
    >>> result.candidate.origin, result.own_plant["status"]
    ('scenario', 'ok')
    """
    began = time.perf_counter()
    names = list(problem.bounds)
    own = {n: getattr(problem.scenario.gains, n) for n in names}
    varied = ", ".join(problem.uncertainty.ranges) or "nominal only"
    if problem.not_robots:
        log(f"plant set: {len(problem.not_robots)} points of the box are no robot, left out "
            f"(the first: {problem.not_robots[0][1]})")
    log(f"plant set: {len(problem.plants)} plants ({varied}); "
        f"{problem.budget.candidates} candidates, gains {', '.join(names)}")

    def explore(gains: dict, origin: str) -> Candidate:
        candidate = _evaluate(simulator, problem, gains, origin)
        if not candidate.failed:
            candidate.failed = _screen(problem, candidate)
        return candidate

    candidates = [explore(own, "scenario")]
    default_cost = candidates[0].cost
    rng = np.random.default_rng(problem.budget.seed)
    total = problem.budget.candidates
    best = candidates[0]
    for k, (count, zoom) in enumerate(((total - 2 * (total // 4), None),
                                       (total // 4, ZOOM), (total // 4, ZOOM / 2))):
        points = _candidates(problem, count, rng, None if zoom is None else best.gains, zoom)
        candidates += [explore(gains, f"exploration round {k + 1}") for gains in points]
        best = min(candidates, key=lambda c: _rank(c, problem.requirements))
    runs_ok = sorted((c for c in candidates if not c.failed), key=lambda c: c.cost)
    screened = sum(any(f[0] == "epsilon" for f in c.failed) for c in candidates)
    log(f"exploration: {len(runs_ok)} of {len(candidates)} candidates meet the run "
        f"requirements and the radius check ({screened} more the runs alone); worst-plant "
        f"cost {default_cost:.4g} (scenario's gains) -> "
        f"{runs_ok[0].cost if runs_ok else math.inf:.4g}")
    checked = runs_ok[:MARGIN_CHECKS]
    if candidates[0] in runs_ok and candidates[0] not in checked:
        checked.append(candidates[0])
    for candidate in checked:
        candidate.failed = _margins(problem, candidate)
        if candidate.failed:
            log(f"{candidate.origin}: {'; '.join(f[2] for f in candidate.failed)}")
    stable = [c for c in checked if not c.failed]
    origin = stable[0] if stable else None  # the least cost of those that meet them all
    if problem.budget.iterations and origin is None:
        origin = _limit_start(problem, candidates, log)
    refinement = None
    if problem.budget.iterations and origin is not None:
        horizon = problem.budget.horizon or problem.scenario.T
        plants = [_with_gains(p.scenario, origin.gains) for p in problem.plants]
        refinement = refine(plants, dict(origin.gains), problem.bounds, problem.requirements,
                            horizon, problem.budget.iterations, problem.budget.seed)
        log(f"refinement from {origin.origin}: IPOPT {refinement.status} after "
            f"{refinement.iterations} iterations ({refinement.seconds:.1f} s); surrogate "
            f"worst cost {refinement.start_cost:.4g} -> {refinement.cost:.4g}")
        refined = _evaluate(simulator, problem, {**origin.gains, **refinement.gains},
                            "refinement")
        candidates.append(refined)
        if not refined.failed:
            refined.failed = _margins(problem, refined)
        log(f"refined gains: worst-plant cost {refined.cost:.4g}"
            + (f"; fails {', '.join(f[2] for f in refined.failed)}" if refined.failed else ""))
        if not refined.failed:
            stable = sorted([refined, *stable], key=lambda c: c.cost)
    elif problem.budget.iterations:
        log(f"refinement: not run: none of the {len(checked)} candidates checked meets the "
            "margins, and the surrogate's cost does not contain them: descending it from "
            "one that fails them cannot make one that meets them")
    queue, repaired = list(stable), False
    while queue:
        candidate = queue.pop(0)
        tuned = _with_gains(problem.scenario, candidate.gains)
        own_plant, _ = run_row(simulator, tuned, problem.requirements.transient,
                               record=False)
        own_plant["plant"] = "nominal"
        failed = _run_requirements([own_plant], tuned, problem.requirements)
        if failed:
            candidate.failed = failed
            log(f"{candidate.origin} on the scenario's own plant: "
                f"{'; '.join(f[2] for f in failed)}")
            continue
        failed = _at_vertices(problem, candidate, log)
        if failed:
            candidate.failed = failed
            log(f"{candidate.origin} at the vertices: {'; '.join(f[2] for f in failed)}")
            if not repaired:  # the first to fail there alone: its repair, once
                repaired = True
                moves = _repair(simulator, problem, candidate, log)
                candidates += moves
                queue = [c for c in moves if not c.failed] + queue
            continue
        return TuneResult(tuned, candidate, own_plant, default_cost, refinement,
                          len(candidates), time.perf_counter() - began)
    raise _infeasible(candidates, problem)


# ------------------------------------------------------------------ the tuned scenario


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _toml_tables(name: str, table: dict, lines: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines += ["", f"[{name}]", *(f"{k} = {_toml_value(v)}" for k, v in plain.items())]
    for key, value in table.items():
        if isinstance(value, dict):
            _toml_tables(f"{name}.{key}", value, lines)


def _record(result: TuneResult, problem: TuneProblem) -> dict:
    c, own = result.candidate, result.own_plant
    worst = next(row for row in c.rows if row["plant"] == c.worst_plant)
    refinement = result.refinement
    return {
        "controller": problem.scenario.controller,
        "origin": c.origin,
        "candidates": result.evaluated,
        "plants": len(problem.plants),
        "plants_not_robots": len(problem.not_robots),
        "seconds": round(result.seconds, 1),
        "cost": c.cost,
        "cost_scenario_gains": result.default_cost,
        "worst_plant": c.worst_plant,
        "worst_plant_values": {k: v for k, v in next(
            p.values for p in problem.plants if p.label == c.worst_plant).items()},
        "worst_rms_position_error": worst["rms_position_error"],
        "worst_torque_variation": worst["torque_variation"],
        "nominal_rms_position_error": own["rms_position_error"],
        "nominal_limit_fraction": own["limit_fraction"],
        "nominal_held_fraction": own["held_fraction"],
        "nominal_peak_torque": own["peak_torque"],
        "nominal_torque_variation": own["torque_variation"],
        "spectral_radius": c.margins["spectral_radius"],
        "spectral_radius_limit": 1 - problem.requirements.epsilon,
        "delay_margin": c.margins["delay_margin"],
        "delay_margin_required": c.margins["delay_margin_required"],
        "margins_held": list(problem.scenario.descriptor.adaptive),
        "margin_vertices": c.margins["vertices"],
        "margin_vertices_not_robots": c.margins["vertices_not_robots"],
        "margin_vertex_keys": c.margins["vertex_keys"],
        "margin_worst_radius": c.margins["vertex_worst_radius"],
        "margin_worst_t": c.margins["vertex_worst_t"],
        "margin_worst_vertex": c.margins["vertex_worst_values"],
        "margin_worst_radius_lagged": c.margins["vertex_worst_margin_radius"],
        "margin_worst_vertex_lagged": c.margins["vertex_worst_margin_values"],
        "ipopt_status": refinement.status if refinement else "not run",
        "ipopt_iterations": refinement.iterations if refinement else 0,
    }


def tuned_toml(result: TuneResult, problem: TuneProblem) -> str:
    """The tuned scenario as TOML: every scenario section (gains tuned), the tune
    sections as given, and the ``[tuning.record]``: the requirements' achieved values,
    the worst plant, the convergence."""
    data = result.scenario.as_toml_dict()
    tuning = {**problem.tables["tuning"], "record": _record(result, problem)}
    lines = [f"# Tuned by `dcl-sym tune --controller {problem.scenario.controller}`: gains "
             "chosen by [requirements] over the plant set of [uncertainty]; the record of "
             "what they achieve is [tuning.record]. Units: SI."]
    for name, table in [*data.items(), ("requirements", problem.tables["requirements"]),
                        ("uncertainty", problem.tables["uncertainty"]), ("tuning", tuning)]:
        _toml_tables(name, table, lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def write_tuned(path: str | Path, result: TuneResult, problem: TuneProblem) -> Path:
    """Write the tuned scenario (:func:`tuned_toml`) atomically (whole or not at all).

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.toml`` file.
    result : TuneResult
        What :func:`tune_design` returned.
    problem : TuneProblem
        The problem it solved.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> from dcl_sym import Simulator, load_problem, load_scenario, tune_design, write_tuned
    >>> settings = ["simulation.controller_rate=1000", "simulation.T=2",
    ...         "disturbance.left.steps=[]", "disturbance.right.steps=[]",
    ...         "requirements.transient=1", "tuning.candidates=0", "tuning.iterations=0",
    ...         "tuning.points=4"]
    >>> problem = load_problem(None, "kanayama_ct", settings)
    >>> result = tune_design(Simulator(), problem, log=lambda line: None)
    >>> load_scenario(write_tuned("tuned.toml", result, problem)).controller
    'kanayama_ct'
    """
    return atomic_write_text(path, tuned_toml(result, problem))

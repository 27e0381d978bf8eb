"""``dcl-sym tune`` end to end on a short run with a tiny budget: the machinery, not the
design (the figures of a full tuning are measured by benchmarks/tune.py)."""

import math

import pytest

from dcl_sym.cli import main
from dcl_sym.errors import ScenarioError
from dcl_sym.sim.scenario_toml import load_scenario, paper_scenario, with_overrides
from dcl_sym.studies.tune import (
    chain_lag,
    load_problem,
    margin_options,
    margin_vertices,
    required_lag,
    tune_design,
    write_tuned,
)
from dcl_sym.studies.tune_spec import TuningInfeasible

#: kanayama_ct (a static law: a small library) on 2 s of the figure-eight at 500 Hz,
#: one sample of lag, a torque limit above the transient's need but for a few samples.
CONFIG = """
[controller]
name = "kanayama_ct"

[simulation]
T = 2.0
controller_rate = 500.0

[disturbance.left]
base = 0.0
steps = []

[disturbance.right]
base = 0.0
steps = []

[sensors]
delay = 1

[actuators]
tau_max = 60.0

[requirements]
transient = 1.0
margin_factor = 1.0

[uncertainty]
m = [-0.2, 0.2]
delay = [1, 2]

[tuning]
candidates = 2
iterations = 1
horizon = 1.5
vertices = 2
samples = 0
points = 2
substeps = 1
"""


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("tune") / "scenario.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def tuned(config, simulator):
    problem = load_problem(config, "kanayama_ct")
    return problem, tune_design(simulator, problem, log=lambda line: None)


def test_the_tuned_scenario_runs_and_records_what_it_achieves(tuned, tmp_path):
    problem, result = tuned
    record = result.candidate
    assert len(problem.plants) == 3 and result.evaluated == 4  # own, 2 explored, refined
    assert not record.failed and record.cost <= result.default_cost or \
        record.origin != "scenario"
    assert record.margins["spectral_radius"] <= 1 - problem.requirements.epsilon
    assert record.margins["delay_margin"] >= record.margins["delay_margin_required"] \
        == pytest.approx(1.0 * 3 / 500.0)  # (largest delay + 1) / rate
    # and at each vertex of m and delay: the worst radius of the four, and where
    assert record.margins["vertices"] == 4 and record.margins["vertex_keys"] == ["m", "delay"]
    assert record.margins["vertex_worst_radius"] <= 1 - problem.requirements.epsilon
    assert record.margins["vertex_worst_margin_radius"] <= 1 - problem.requirements.epsilon
    assert set(record.margins["vertex_worst_values"]) == {"m", "delay"}
    assert result.own_plant["limit_fraction"] <= 0.05
    assert result.refinement is not None and result.refinement.iterations <= 1
    assert result.refinement.cost <= result.refinement.start_cost
    path = write_tuned(tmp_path / "tuned.toml", result, problem)
    loaded = load_scenario(path)  # a full scenario: `dcl-sym simulate` runs it
    assert loaded.gains == result.scenario.gains and loaded.controller == "kanayama_ct"
    assert loaded.T == 2.0 and loaded.sensors.delay == 1 and loaded.tau_max == (60.0, 60.0)
    again = load_problem(path, "kanayama_ct")  # and it can be tuned again
    assert again.uncertainty.ranges == problem.uncertainty.ranges
    assert again.requirements == problem.requirements
    text = path.read_text()
    assert "[tuning.record]" in text and 'worst_plant = "' in text
    assert f"cost = {record.cost!r}" in text
    assert "margin_vertices = 4" in text and "[tuning.record.margin_worst_vertex]" in text


def test_an_infeasible_requirement_is_named_and_nothing_is_written(config, tmp_path,
                                                                   capsys, simulator):
    out = tmp_path / "tuned.toml"
    code = main(["tune", "--controller", "kanayama_ct", "--config", str(config), "--out",
                 str(out), "--iterations", "0", "--set", "actuators.tau_max=5.0",
                 "--cache", str(simulator.cache_dir)])
    err = capsys.readouterr().err
    assert code == 1 and not out.exists()
    assert "the binding one is `requirements.limit_fraction`" in err
    assert "the least time at the limit: " in err and "Traceback" not in err
    best = float(err.split("the least time at the limit: ")[1].split("%")[0])
    assert 5.0 < best <= 100.0


@pytest.mark.parametrize("setting, match", [
    ("uncertainty.m=[0.1, 0.2]", "must hold the nominal model"),
    ("uncertainty.jitter=[0.1, 0.2]", "must hold the nominal model"),
    ("requirements.epsilon=2", "`requirements.epsilon` must be < 1"),
    ("tuning.candidates=many", "`tuning.candidates` must be a whole number >= 0, got 'many'"),
])
def test_bad_tables_are_refused_before_any_run(config, tmp_path, capsys, setting, match):
    out = tmp_path / "tuned.toml"
    code = main(["tune", "--controller", "kanayama_ct", "--config", str(config), "--out",
                 str(out), "--set", setting])
    err = capsys.readouterr().err
    assert code == 2 and match in err and not out.exists()
    assert err.count("\n") == 1  # one message


def test_a_continuous_controller_or_an_unknown_one_is_refused(config):
    with pytest.raises(ScenarioError, match="tuning needs a sampled controller"):
        load_problem(config, "kanayama_ct", ["simulation.controller_rate=0",
                                             "sensors.delay=0"])
    with pytest.raises(ScenarioError, match="unknown controller 'nope'"):
        load_problem(config, "nope")


@pytest.mark.parametrize("setting, match", [
    ("requirements.peak_torque=10", r"the binding one is `requirements.peak_torque` "
     r"\(peak torque <= 10 N m\); of 3 candidates, the lowest peak torque: [1-9]"),
    ("requirements.epsilon=0.5", r"the binding one is `requirements.epsilon` \(spectral "
     r"radius <= 1 - 0.5\); of 3 candidates, the least spectral radius: 0\.9"),
])
def test_the_binding_requirement_is_one_no_candidate_meets(config, simulator, setting,
                                                           match):
    problem = load_problem(config, "kanayama_ct", [setting, "tuning.iterations=0"])
    with pytest.raises(TuningInfeasible, match=match):
        tune_design(simulator, problem, log=lambda line: None)


def test_real_robot_is_a_tuning_problem_as_shipped():
    from dcl_sym.studies.compare_rows import ENGINE_SCENARIOS, resolve_scenarios

    [(label, scenario)] = resolve_scenarios("real_robot")
    assert label in ENGINE_SCENARIOS and scenario.controller == "paper_robust"
    assert scenario.physics.engine == "mujoco" and scenario.tau_max == (3.0, 3.0)
    assert scenario.physics.friction == 0.8 and scenario.sensors.encoder_ticks == 1024
    from importlib import resources

    with resources.as_file(resources.files("dcl_sym.sim") / "scenarios/real_robot.toml") \
            as path:
        problem = load_problem(path, "paper_robust")
        relaxed = load_problem(path, "paper_robust", ["requirements.margin_factor=0.5"])
    assert problem.uncertainty.ranges == {"m": (-0.2, 0.2), "I": (-0.2, 0.2),
                                          "d": (-0.3, 0.3), "r": (-0.03, 0.03),
                                          "delay": (1.0, 2.0), "lag": (0.0, 0.005),
                                          "jitter": (0.0, 0.1), "overrun_every": (50.0, 200.0)}
    # the stages as shipped: 1 kHz +-5 %, an overrun every 200th sample, a 2 ms motor lag,
    # the model's wheels 1 % off
    assert (scenario.timing.jitter, scenario.timing.overrun_every) == (0.05, 200)
    assert scenario.actuators.lag == 0.002
    assert scenario.robot_wheels.radii(scenario.robot.r) == (0.303, 0.297)
    # the budget's 4 vertices and 2 samples, less the points of the box that are no robot
    assert len(problem.plants) == 1 + 4 + 2 - len(problem.not_robots)
    assert all("yaw inertia" in why for _, why in problem.not_robots)
    # the margin requirement: (L + 1) / rate >= 2 x D, D = ((2 + 1) (1 + 0.1) + 1) / rate
    # (the largest delay, each sample up to 10 % long, one more for an overrun): 8
    # samples of velocity lag, the hold and the motors' lag in the sampled map (not
    # counted again)
    assert chain_lag(problem) == pytest.approx(4.3e-3)
    assert required_lag(problem) == 8
    options = margin_options(problem.scenario, problem, 2)
    assert (options.nominal_rate, options.nominal_delay, options.torque_limit,
            options.actuator_lag) == (1000.0, 2, 3.0, 0.002)
    # the controller's model against the plant: its wheels of 0.3 m counted as 0.303 and
    # 0.297 m by the encoders, the wheels' spin inertia
    assert (options.plant.radii, options.plant.odometry, options.plant.I_w) == (
        (0.3, 0.3), (0.303, 0.297), 0.0135)
    assert required_lag(relaxed) == 2  # never below the set's largest delay
    assert options.held == ()  # paper_robust adapts nothing; paper_robust_i its radii,
    # held in its margins (the loop at frozen estimates)
    adaptive = load_problem(path, "paper_robust_i")
    assert margin_options(adaptive.scenario, adaptive, 1).held == ("eps_hat_l", "eps_hat_r")
    # the margins' vertices: every corner of m, I, d, r, delay and lag (2^6 <= 64), those
    # the physics refuses (a yaw inertia <= 0 left to the chassis) left out
    vertices, not_robots = margin_vertices(problem)
    assert len(vertices) + len(not_robots) == 64 and len(vertices) >= 32
    assert all("yaw inertia" in why for _, why in not_robots)
    assert {frozenset(v) for v, _ in vertices} == {frozenset(("m", "I", "d", "r", "delay",
                                                              "lag"))}
    fewer = load_problem(path, "paper_robust", ["tuning.margin_vertices=5"])
    vertices, not_robots = margin_vertices(fewer)
    assert len(vertices) + len(not_robots) == 5
    assert vertices[0][0] == {"delay": 2, "lag": 0.005}  # the chain's corner, robot nominal


def test_gains_the_firmware_accepts_no_period_for_fail_its_requirement(monkeypatch):
    from dcl_sym.errors import CodegenError
    from dcl_sym.studies import tune

    scenario = with_overrides(paper_scenario(), ["controller.name=paper_robust",
                                                 "controller.firmware=f32",
                                                 "simulation.controller_rate=1000",
                                                 "sensors.delay=1"])
    assert tune._firmware_period(scenario) == []  # the defaults: 1 kHz is within 5.67 ms

    def refuse(*args):
        raise CodegenError("stable at no sample rate scanned for any lag")

    monkeypatch.setattr(tune, "verified_layout", refuse)
    [(name, value, text)] = tune._firmware_period(scenario)
    assert name == "firmware_period" and value == math.inf and "accepts no period" in text


def test_no_refinement_from_gains_that_fail_the_margins(config, simulator):
    """IPOPT starts only from a candidate that meets the margins (its surrogate does not
    contain them); when none does the log says why and the binding one is named."""
    problem = load_problem(config, "kanayama_ct", ["requirements.epsilon=0.5"])
    lines: list[str] = []
    with pytest.raises(TuningInfeasible, match="`requirements.epsilon`"):
        tune_design(simulator, problem, log=lines.append)
    assert any(line.startswith("refinement: not run: none of the") for line in lines)
    assert not any(line.startswith("refinement from") for line in lines)


def test_the_exploration_checks_the_radius_before_it_zooms(config, simulator):
    """A candidate whose runs meet the requirements but whose frozen sampled loop has a
    radius above 1 - epsilon fails ``epsilon`` inside the exploration: it is not a zoom
    centre and is never given the full margins."""
    from dcl_sym.studies import tune

    problem = load_problem(config, "kanayama_ct", ["requirements.epsilon=0.5",
                                                   "tuning.iterations=0"])
    lines: list[str] = []
    with pytest.raises(TuningInfeasible, match="`requirements.epsilon`"):
        tune_design(simulator, problem, log=lines.append)
    [summary] = [line for line in lines if line.startswith("exploration:")]
    assert summary.startswith("exploration: 0 of 3 candidates meet the run requirements "
                              "and the radius check (3 more the runs alone)")
    # the check itself: the radius at the set's largest delay, 1 - epsilon the bound
    candidate = tune.Candidate(
        {n: getattr(problem.scenario.gains, n) for n in problem.bounds}, "scenario")
    [(name, radius, text)] = tune._screen(problem, candidate)
    assert name == "epsilon" and 0.5 < radius < 1 and "the exploration's check" in text
    assert candidate.margins == {"screen_spectral_radius": radius}
    passing = load_problem(config, "kanayama_ct")
    assert tune._screen(passing, candidate) == []


def test_the_limit_requirement_counts_a_command_that_holds_the_integrators(tuned):
    """Behind the motors' lag the torque the wheels get rarely sits at the limit; the
    samples at which the anti-windup rule held the integrators count as at the limit."""
    from dcl_sym.studies.tune import at_limit

    problem, result = tuned
    assert result.own_plant["held_fraction"] == 0.0  # kanayama_ct has no integrators
    assert at_limit(result.own_plant) == result.own_plant["limit_fraction"]
    row = {"limit_fraction": 0.0, "held_fraction": 0.85}
    assert at_limit(row) == 0.85
    assert at_limit({"limit_fraction": 0.02, "held_fraction": math.nan}) == 0.02
    from dcl_sym.studies.tune import _run_requirements

    [(name, value, text)] = _run_requirements(
        [{**result.own_plant, **row}], problem.scenario, problem.requirements)
    assert (name, value) == ("limit_fraction", 0.85) and "the integrators held 85 %" in text


def test_the_refinement_may_start_over_the_limit_from_a_stable_candidate(config, simulator):
    """When no candidate meets the run requirements, the nearest to the limit that fails
    it alone and meets the margins starts IPOPT (whose cost holds the limit); it is
    never the design itself."""
    problem = load_problem(config, "kanayama_ct", ["requirements.limit_fraction=0"])
    lines: list[str] = []
    with pytest.raises(TuningInfeasible, match="`requirements.limit_fraction`"):
        tune_design(simulator, problem, log=lines.append)  # no run is never at the limit
    assert any(line.startswith("exploration: 0 of") for line in lines)
    assert any(line.startswith("refinement from") for line in lines)


def test_the_margins_hold_at_every_vertex_of_the_plant_set(config, simulator):
    """A design whose margins hold on the nominal plant but not at a vertex of the set
    (here a 50 ms motor lag, the radius bound set between the two) is refused, the
    vertex named; each vertex is the controller's model against that plant.  The margin
    repair then moves one gain until the vertex is within the bound, and that candidate,
    checked in full, is the design."""
    from dcl_sym.studies import tune

    settings = ["uncertainty.lag=[0, 0.05]", "requirements.epsilon=0.006",
                "tuning.candidates=0", "tuning.iterations=0"]
    problem = load_problem(config, "kanayama_ct", settings)
    vertices, not_robots = margin_vertices(problem)
    assert len(vertices) == 8 and not not_robots  # m, delay, lag: 2^3
    candidate = tune.Candidate(
        {n: getattr(problem.scenario.gains, n) for n in problem.bounds}, "scenario")
    assert tune._margins(problem, candidate) == []  # the nominal plant: within 0.994
    [(name, radius, text), *_] = tune._vertex_margins(problem, candidate)
    assert name == "epsilon" and 0.994 < radius == candidate.margins["vertex_worst_radius"]
    assert candidate.margins["vertex_worst_values"]["lag"] == 0.05 and "'lag': 0.05" in text
    lines: list[str] = []
    result = tune_design(simulator, problem, log=lines.append)
    assert any(line.startswith("scenario at the vertices: spectral radius 0.994")
               for line in lines)
    assert any(line.startswith("margin repair of scenario: ") for line in lines)
    design = result.candidate
    assert design.origin.startswith("margin repair (") and not design.failed
    assert design.margins["vertex_worst_radius"] <= 0.994 < radius
    [moved] = [n for n in design.gains if design.gains[n] != candidate.gains[n]]
    assert design.gains[moved] / candidate.gains[moved] in tune.REPAIR_STEPS

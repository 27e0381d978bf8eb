"""dcl-sym compare: the table, its marks, the tuning, the errors, the effort metric."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, replace

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.errors import ScenarioError
from dcl_sym.sim.metrics import control_effort, errors_after
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.studies.compare import (
    COLUMNS,
    SCENARIOS,
    TuningSpec,
    compare_rows,
    resolve_controllers,
    resolve_scenarios,
    run_comparison,
    scenario_v_r,
    tune,
    tuning_cost,
)

#: The paper's scenario shortened to 3 s, its disturbance steps moved inside.
SHORT = ["simulation.T=3.0", "disturbance.left.steps=[[1.0, 2.0, 40.0]]",
         "disturbance.right.steps=[[0.5, 1.5, 55.0]]"]
SHORT_TOML = """\
[simulation]
T = 3.0
[disturbance.left]
steps = [[1.0, 2.0, 40.0]]
[disturbance.right]
steps = [[0.5, 1.5, 55.0]]
"""
TRANSIENT = 1.0


def short(*extra: str):
    return with_overrides(paper_scenario(), [*SHORT, *extra])


# ------------------------------------------------------------------ metrics


def test_control_effort_of_known_signals():
    t = np.linspace(0, 2 * np.pi, 20001)
    # |tau|^2 = sin^2 + cos^2 = 1: the integral is the duration
    assert control_effort(t, np.column_stack([np.sin(t), np.cos(t)])) == \
        pytest.approx(2 * np.pi, rel=1e-12)
    s = np.linspace(0, 1, 2001)
    # integral of t^2 + (2t)^2 over [0, 1] = 5/3, trapezoid error O(h^2)
    assert control_effort(s, np.column_stack([s, 2 * s])) == pytest.approx(5 / 3, rel=1e-6)
    # non-uniform samples weigh by time, not by count
    u = np.concatenate([np.linspace(0, 0.5, 1000, endpoint=False), [1.0]])
    assert control_effort(u, np.full((len(u), 2), 3.0)) == pytest.approx(18.0)
    assert control_effort(np.array([0.0]), np.ones((1, 2))) == 0.0


def test_errors_after_a_fixed_time():
    t = np.linspace(0, 4, 4001)
    q_e = np.zeros((len(t), 3))
    q_e[:, 0] = np.where(t < 1, 1.0, 0.3)  # a large transient, then 0.3 m
    q_e[:, 1] = np.where(t < 1, 0.0, 0.4)
    q_e[:, 2] = np.where(t < 1, 2.0, -0.1)
    e = errors_after(t, q_e, 1.5)
    assert e["rms_position_error"] == pytest.approx(0.5)
    assert e["peak_position_error"] == pytest.approx(0.5)
    assert e["rms_heading_error"] == pytest.approx(0.1)
    assert math.isnan(errors_after(t, q_e, 4.0)["rms_position_error"])


# ------------------------------------------------------------------ input


def test_shipped_scenarios_load_and_say_what_they_are():
    scenarios = dict(resolve_scenarios("all"))
    assert list(scenarios) == list(SCENARIOS)
    assert scenarios["paper_sampled"].controller_rate == 1000.0
    assert scenarios["torque_limit"].tau_max == (80.0, 80.0)
    mismatch = scenarios["model_mismatch"]
    assert mismatch.robot.d == 0.0 and mismatch.plant_params.d == 0.1
    assert mismatch.plant_params.m == pytest.approx(1.3 * mismatch.robot.m)
    assert mismatch.plant_params.I == pytest.approx(2 * mismatch.robot.I)
    assert scenarios["slow_eight"].T == pytest.approx(16 * math.pi)
    assert scenario_v_r(scenarios["reversing"])[1] < 0 < scenario_v_r(scenarios["circle"])[0]


def test_coverage_comes_from_the_descriptor():
    reverse = scenario_v_r(dict(resolve_scenarios(["reversing"]))["reversing"])
    forward = scenario_v_r(paper_scenario())
    for c in CONTROLLERS.values():
        assert c.covers(*forward)
    covered = {name for name, c in CONTROLLERS.items() if c.covers(*reverse)}
    assert covered == {name for name, c in CONTROLLERS.items() if c.v_r_range[0] < 0}
    assert "deluca_ct" in covered and "kanayama_ct" not in covered


@pytest.mark.parametrize("names, message", [
    (["nope"], "unknown controller 'nope'; known: paper, paper_printed, kanayama_ct"),
    (["paper", "paper"], "named twice"),
])
def test_unknown_controller_lists_the_known_ones(names, message):
    with pytest.raises(ScenarioError, match=message):
        resolve_controllers(names)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'moon'; known: paper, "
                       "paper_sampled, torque_limit"):
        resolve_scenarios(["moon"])
    with pytest.raises(ScenarioError, match="does not exist"):
        resolve_scenarios(["missing.toml"])


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "paper,nope"], "unknown controller 'nope'; known: paper"),
    (["--scenarios", "moon"], "unknown scenario 'moon'; known: paper"),
    (["--scenarios", "paper", "--transient", "20"], "transient .20 s. must end before T"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    assert main(["compare", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert __import__("re").search(message, err), err


def test_cli_output_path_is_checked_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["compare", "--controllers", "paper", "--scenarios", "paper",
                 "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err


# ------------------------------------------------------------------ the table


def test_cli_writes_a_row_per_controller_and_scenario(simulator, tmp_path, capsys):
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT_TOML)
    reverse = tmp_path / "short_reverse.toml"
    reverse.write_text(SHORT_TOML + '[reference]\nname = "figure_eight_reverse"\n')
    out = tmp_path / "out"
    code = main(["compare", "--controllers", "paper,kanayama_ct", "--scenarios",
                 f"{scenario},{reverse}", "--transient", str(TRANSIENT), "--out", str(out),
                 "--cache", str(simulator.library_path.parent)])
    assert code == 0, capsys.readouterr().err
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [f"{n} [{u}]" if u else n for n, u in COLUMNS]
    assert {(r["scenario"], r["controller"]) for r in rows} == {
        (s, c) for s in ("short", "short_reverse") for c in ("paper", "kanayama_ct")}
    assert all(r["status"] == "ok" and r["gains"] == "default" for r in rows)
    marks = {(r["scenario"], r["controller"]): r["covered"] for r in rows}
    assert marks[("short_reverse", "kanayama_ct")] == "no"
    assert marks[("short_reverse", "paper")] == marks[("short", "kanayama_ct")] == "yes"
    paper = next(r for r in rows if r["scenario"] == "short" and r["controller"] == "paper")
    assert float(paper["observer_convergence_time [s]"]) > 0
    ct = next(r for r in rows if r["scenario"] == "short" and r["controller"] == "kanayama_ct")
    assert math.isnan(float(ct["observer_convergence_time [s]"]))  # no observer
    assert float(ct["control_effort [N^2 m^2 s]"]) > 0
    md = (out / "compare.md").read_text()
    assert f"on [{TRANSIENT:g} s, T]" in md and "| short_reverse | kanayama_ct † |" in md
    assert "leaves (0, inf) m/s" in md
    for name in ("metrics_default.png", "error_short.png", "error_short_reverse.png"):
        assert (out / name).stat().st_size > 10_000


def test_a_diverging_run_is_a_row_with_its_reason(simulator):
    scenario = short("simulation.method='rk4'", "simulation.h=0.05")
    rows, curves = compare_rows(simulator, ["paper", "kanayama_ct"], [("coarse", scenario)],
                                TRANSIENT, record=False)
    by_name = {r["controller"]: r for r in rows}
    assert by_name["paper"]["status"] == "diverged"
    assert "diverged at t =" in by_name["paper"]["note"]
    assert math.isnan(by_name["paper"]["rms_position_error"])
    assert by_name["kanayama_ct"]["status"] == "ok"
    assert curves == {}


def test_scenario_gains_for_a_controller_are_used(simulator):
    scenario = short("gains.kanayama_ct.k4v=30.0")
    rows, _ = compare_rows(simulator, ["kanayama_ct", "deluca_ct"], [("s", scenario)],
                           TRANSIENT, record=False)
    assert [r["gains"] for r in rows] == ["scenario", "default"]


# ------------------------------------------------------------------ tuning


def test_tuned_gains_are_no_worse_than_the_defaults_on_the_cost(simulator):
    spec = TuningSpec(runs=4, seed=1)
    base = short()
    entry = tune(simulator, base, "kanayama_ct", spec, TRANSIENT)
    assert entry["cost_tuned"] <= entry["cost_default"] < math.inf
    defaults = asdict(CONTROLLERS["kanayama_ct"].default_gains())
    assert set(entry["gains"]) == set(defaults)
    for name, value in entry["gains"].items():  # inside the sampled range
        assert defaults[name] / 4 <= value <= 4 * defaults[name]
    # the cost of the tuned gains, run again, is the one reported
    scenario = base.with_controller("kanayama_ct")
    tuned = replace(scenario, gains=replace(scenario.gains, **entry["gains"]))
    rows, _ = compare_rows(simulator, ["kanayama_ct"], [("s", tuned)], TRANSIENT, record=False)
    assert tuning_cost(rows[0], spec) == pytest.approx(entry["cost_tuned"], rel=1e-9)


def test_a_zero_default_gain_stays_zero_and_spec_is_validated(simulator):
    entry = tune(simulator, short(), "kanayama_pi", TuningSpec(runs=2), TRANSIENT)
    assert entry["gains"]["k_s"] == 0.0
    with pytest.raises(ScenarioError, match="`runs` must be an integer >= 1"):
        TuningSpec(runs=0)
    with pytest.raises(ScenarioError, match="`spread` must be > 1"):
        TuningSpec(spread=1.0)


def test_tuned_comparison_keeps_the_gains_for_a_rerun(simulator, tmp_path):
    lines: list[str] = []
    args = dict(controllers=["kanayama_ct"], scenarios=[("s", short())], out=tmp_path,
                tuned=True, spec=TuningSpec(runs=2), transient=TRANSIENT,
                cache_dir=simulator.library_path.parent, figures=False, log=lines.append)
    first = run_comparison(**args)
    assert [r["gains"] for r in first.rows] == ["default", "tuned"]
    assert (tmp_path / "tuned_gains.json").exists()
    assert any(line.startswith("tuned kanayama_ct") for line in lines)
    lines.clear()
    second = run_comparison(**args)
    assert lines == [f"tuned gains of kanayama_ct: kept from {tmp_path / 'tuned_gains.json'}"]
    assert second.tuned["kanayama_ct"]["gains"] == first.tuned["kanayama_ct"]["gains"]
    assert "Tuned gains (cost J = RMS position error" in (tmp_path / "compare.md").read_text()

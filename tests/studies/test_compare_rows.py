"""The comparison's rows: controllers and scenarios resolved, coverage, one run a row."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.errors import ScenarioError
from dcl_sym.sim.scenario_toml import paper_scenario
from dcl_sym.studies.compare_rows import (
    SCENARIOS,
    compare_rows,
    resolve_controllers,
    resolve_scenarios,
    scenario_v_r,
)
from tests.studies.conftest import TRANSIENT, short


def test_shipped_scenarios_load_and_say_what_they_are():
    scenarios = dict(resolve_scenarios("all"))
    assert list(scenarios) == list(SCENARIOS)
    assert scenarios["paper_sampled"].controller_rate == 1000.0
    lagged = scenarios["encoder_lag"]
    assert lagged.sensors.delay == 1 and lagged.sensors.encoder_ticks == 1024
    assert lagged == replace(scenarios["paper_sampled"], sensors=replace(
        scenarios["paper_sampled"].sensors, delay=1))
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
    ([], "no controller given; name at least one: paper, paper_printed, .*, or all"),
    ("", "no controller given"),
    (" , ", "no controller given"),
])
def test_unknown_controller_lists_the_known_ones(names, message):
    with pytest.raises(ScenarioError, match=message):
        resolve_controllers(names)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'moon'; known: paper, "
                       "paper_sampled, encoder_lag, torque_limit"):
        resolve_scenarios(["moon"])
    with pytest.raises(ScenarioError, match="does not exist"):
        resolve_scenarios(["missing.toml"])
    for nothing in ([], "", ","):
        with pytest.raises(ScenarioError, match="no scenario given; name at least one: paper, "):
            resolve_scenarios(nothing)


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


def test_a_run_the_scenario_refuses_is_a_row_with_the_reason(simulator):
    # the paper's f32 firmware step with one sample of lag is stable only at periods far
    # below 1 ms: its init refuses the rate, and the row says why instead of ending
    lagged = short('controller.firmware="f32"', "simulation.controller_rate=1000",
                   "sensors.delay=1")
    rows, curves = compare_rows(simulator, ["paper"], [("lagged", lagged)], TRANSIENT,
                                record=False)
    (row,) = rows
    assert row["status"] == "refused" and not curves
    assert "too slow for the f32 firmware step of paper" in row["note"]
    assert math.isnan(row["rms_position_error"]) and row["steps"] == 0

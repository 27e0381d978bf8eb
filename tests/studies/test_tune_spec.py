"""The plant set, the requirements and the budget of ``dcl-sym tune``, checked up front."""

import math
from pathlib import Path

import pytest

import dcl_sym
from dcl_sym.errors import ScenarioError
from dcl_sym.sim.scenario_toml import load_scenario, paper_scenario, with_overrides
from dcl_sym.studies.tune_spec import (
    Budget,
    Requirements,
    Uncertainty,
    plant_set,
    read_table,
)

SCENARIOS = Path(dcl_sym.__file__).parent / "sim" / "scenarios"


@pytest.fixture(scope="module")
def sampled():
    return with_overrides(paper_scenario(), ["simulation.controller_rate=1000",
                                             "sensors.delay=1"])


def test_plant_set_applies_each_range_through_the_scenario(sampled):
    uncertainty = Uncertainty.from_table({"m": [-0.2, 0.1], "r": [-0.03, 0.03],
                                          "delay": [1, 2]}, sampled)
    plants = plant_set(sampled, uncertainty, Budget(vertices=8, samples=3, seed=1))
    assert [p.label for p in plants][0] == "nominal" and len(plants) == 1 + 8 + 3
    assert plants[0].scenario is sampled
    masses = sorted({p.scenario.plant_params.m for p in plants[1:9]})
    assert masses == pytest.approx([3.0 * 0.8, 3.0 * 1.1])  # the vertices: the ends
    for plant in plants[1:]:
        assert plant.scenario.plant_params.m == pytest.approx(plant.values["m"])
        assert plant.scenario.plant_params.r == pytest.approx(plant.values["r"])
        assert plant.scenario.sensors.delay == plant.values["delay"] in (1, 2)
        assert plant.scenario.robot == sampled.robot  # the controller's model is kept
        assert 2.4 - 1e-12 <= plant.values["m"] <= 3.3 + 1e-12


def test_the_sample_chain_keys_vary_their_stages(sampled):
    uncertainty = Uncertainty.from_table({"r_left": [-0.03, 0.03], "r_right": [-0.03, 0.0],
                                          "lag": [0.0, 0.005], "jitter": [0.0, 0.1],
                                          "overrun_every": [0, 50]}, sampled)
    plants = plant_set(sampled, uncertainty, Budget(vertices=4, samples=2, seed=2))
    assert uncertainty.nominal["r_left"] == sampled.plant_params.r  # r's default
    for plant in plants[1:]:
        scenario, values = plant.scenario, plant.values
        radii = scenario.plant_wheels.radii(scenario.plant_params.r)
        assert radii == pytest.approx((values["r_left"], values["r_right"]))
        assert scenario.actuators.lag == pytest.approx(values["lag"])
        assert scenario.timing.jitter == pytest.approx(values["jitter"])
        assert scenario.timing.overrun_every == values["overrun_every"]
        assert scenario.robot_wheels == sampled.robot_wheels  # the model is kept


def test_a_point_that_is_no_robot_is_refused_or_left_out():
    slip = load_scenario(SCENARIOS / "mujoco_slip.toml")  # wheels of 0.3 kg on MuJoCo
    # at m + 20 %, d + 30 % and I - 20 % the offset mass and the wheels alone need more
    # yaw inertia than I: no robot
    table = {"m": [-0.2, 0.2], "I": [-0.2, 0.2], "d": [-0.3, 0.3]}
    uncertainty = Uncertainty.from_table(table, slip)
    budget = Budget(vertices=8, samples=0)
    with pytest.raises(ScenarioError, match=r"of the uncertainty set: .*yaw inertia"):
        plant_set(slip, uncertainty, budget)
    left_out: list = []
    plants = plant_set(slip, uncertainty, budget, left_out)
    assert left_out and len(plants) == 1 + 8 - len(left_out)
    assert all("yaw inertia" in why for _, why in left_out)
    assert {"m": 3.6, "I": 0.08, "d": 0.13} in [
        {k: round(v, 12) for k, v in values.items()} for values, _ in left_out]


def test_vertices_are_drawn_when_there_are_more_than_the_budget(sampled):
    uncertainty = Uncertainty.from_table({"m": [-0.2, 0.2], "I": [-0.2, 0.2],
                                          "d": [-0.3, 0.3]}, sampled)
    plants = plant_set(sampled, uncertainty, Budget(vertices=3, samples=0))
    corners = {tuple(p.values.values()) for p in plants[1:]}
    assert len(plants) == 4 and len(corners) == 3  # no repeats


@pytest.mark.parametrize("table, match", [
    ({"m": [0.2, -0.2]}, r"`uncertainty.m` must have low <= high, got \[0.2, -0.2\]"),
    ({"m": [0.1, 0.2]}, r"must hold the nominal model, -1 < low <= 0 <= high"),
    ({"I": [-1.0, 0.2]}, r"-1 < low"),
    ({"d": [-0.1, math.inf]}, r"`uncertainty.d\[1\]` must be a finite number, got inf"),
    ({"d": [-0.1, math.nan]}, r"`uncertainty.d\[1\]` must be a finite number, got nan"),
    ({"delay": [2, 3]}, r"must hold the nominal model, the scenario's `sensors.delay` = 1"),
    ({"delay": [0.5, 2]}, r"`uncertainty.delay` must be whole numbers"),
    ({"m": 0.2}, r"`uncertainty.m` must be a range \[low, high\], got 0.2"),
    ({"mass": [0, 1]}, r"unknown key `uncertainty.mass`; known: uncertainty.m, "),
])
def test_bad_ranges_are_refused_up_front(sampled, table, match):
    with pytest.raises(ScenarioError, match=match):
        Uncertainty.from_table(table, sampled)


@pytest.mark.parametrize("cls, section, table, match", [
    (Requirements, "requirements", {"epsilon": 0}, r"`requirements.epsilon` must be a "
     r"finite number > 0, got 0"),
    (Requirements, "requirements", {"epsilon": 1.0}, r"must be < 1"),
    (Requirements, "requirements", {"limit_fraction": 1.5}, r"must be <= 1, got 1.5"),
    (Requirements, "requirements", {"rms_weight": 0, "variation_weight": 0},
     r"the soft cost has no weight"),
    (Requirements, "requirements", {"margin": 2}, r"unknown key `requirements.margin`; "
     r"known: requirements.epsilon"),
    (Budget, "tuning", {"candidates": -1}, r"`tuning.candidates` must be a whole number "
     r">= 0, got -1"),
    (Budget, "tuning", {"points": 0}, r"`tuning.points` must be a whole number >= 1"),
    (Budget, "tuning", {"margin_vertices": 0}, r"`tuning.margin_vertices` must be a whole "
     r"number >= 1, got 0"),
    (Budget, "tuning", {"horizon": -1.0}, r"`tuning.horizon` must be a finite number >= 0"),
])
def test_bad_requirements_and_budgets_are_refused(cls, section, table, match):
    with pytest.raises(ScenarioError, match=match):
        read_table(cls, section, table)


def test_soft_cost_weights_its_terms():
    requirements = Requirements(rms_weight=2.0, variation_weight=1e-3, effort_weight=0.5)
    assert requirements.soft_cost(0.01, 100.0, 2.0) == pytest.approx(0.02 + 0.1 + 1.0)
    assert requirements.soft_cost(math.nan, 1.0, 1.0) == math.inf

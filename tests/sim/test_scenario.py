"""Tests for :mod:`dcl_sym.sim.scenario`: the scenario dataclasses and their checks
(given through ``--set`` settings, as a user gives them)."""

import math
from dataclasses import asdict, replace

import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.sim.limits import fastest_mode
from dcl_sym.sim.scenario import Disturbance, Scenario, ScenarioError, min_controller_rate
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides


def test_disturbance_profile_vectorized():
    d = Disturbance(1.0, ((1.0, 2.0, 5.0), (2.0, 3.0, 7.0)))  # adjacent steps may touch
    assert list(d.at([0.5, 1.2, 1.7, 2.0, 2.5, 3.0])) == [1.0, 5.0, 5.0, 7.0, 7.0, 1.0]
    assert d.switch_times() == {1.0, 2.0, 3.0}


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_the_toml_layout_holds_every_parameter_as_asdict_gives_it(controller):
    # (a sweep hashes this layout per run: the same values as before, so kept batches
    # of an earlier sweep still count when it is resumed)
    scenario = with_overrides(paper_scenario().with_controller(controller),
                              ["robot.d=0.05", "plant.m=3.5", "plant.friction=0.2"])
    scenario = scenario.with_controller("paper").with_controller(controller)
    layout = scenario.as_toml_dict()
    assert layout["robot"] == asdict(scenario.robot)
    assert layout["plant"] == {**asdict(scenario.plant_params), **asdict(scenario.physics)}
    assert layout["gains"] == {**asdict(scenario.gains),
                               **{name: asdict(g) for name, g in scenario.other_gains}}
    assert layout["robot"]["d"] == 0.05 and layout["plant"]["m"] == 3.5


@pytest.mark.parametrize("setting, message", [
    # overlapping steps are refused (neither "the later wins" nor "they add" is obvious)
    ("disturbance.left.steps=[[1, 5, 40], [3, 8, 60]]",
     r"steps 0 \[1.0, 5.0, 40.0\] and 1 \[3.0, 8.0, 60.0\] overlap on \[3, 5\) s"),
    ("disturbance.right.steps=[[3, 8, 60], [1, 5, 40]]", r"overlap on \[3, 5\) s"),
    ("disturbance.left.steps=[[20, 30, 40]]",
     r"must start before T = 12.5664 s .*`disturbance.left.steps\[0\]` = \[20, 30, 40\]"),
    ("simulation.T=1", r"--set disturbance.left.steps=\[\] --set disturbance.right.steps"),
    ("disturbance.left.steps=5", r"`disturbance.left.steps` must be a list .*got 5"),
    ("disturbance.left=5", r"`disturbance.left` must be a table .*got 5"),
    ("disturbance.left.steps=[5]", r"step 0 must be \[start, end, value\], got 5"),
    ("disturbance.left.steps=[[1, 2]]", r"step 0 must be \[start, end, value\]"),
    ("disturbance.left.stepz=1", "unknown key `disturbance.left.stepz`"),
    ("initial.q_e=5", r"`initial.q_e` must be a list .*got 5"),
    ("initial.z_e=1", "unknown key `initial.z_e`"),
    ("simulation.controller_rate=0.001",
     r"`controller_rate` must be 0 \(continuous\) or >= 20 Hz .*got 0.001"),
])
def test_scenarios_that_cannot_be_simulated_faithfully_are_refused(setting, message):
    with pytest.raises(ScenarioError, match=message):
        with_overrides(paper_scenario(), [setting])


def test_a_step_may_end_after_the_horizon():
    s = with_overrides(paper_scenario(), ["simulation.T=8"])
    assert s.left.steps == ((5.0, 10.0, 40.0),)


def test_minimum_controller_rate():
    # at least 100 samples over the run, and at least 20 Hz
    assert min_controller_rate(4 * math.pi) == 20.0
    assert min_controller_rate(1.0) == 100.0
    s = with_overrides(paper_scenario(), ["controller.name=kanayama_ct",
                                          "simulation.controller_rate=20"])
    assert s.controller_rate == 20.0
    with pytest.raises(ScenarioError, match=">= 100 Hz"):
        Scenario(T=1.0, controller_rate=99.0, left=Disturbance(), right=Disturbance())


def test_a_rate_that_cannot_see_the_fastest_mode_is_refused():
    # the paper's observer loop: 527 rad/s at mu = 2000 (README: about 84 Hz)
    paper = paper_scenario()
    assert fastest_mode(paper) == pytest.approx(527.05, abs=0.01)
    assert fastest_mode(paper.with_controller("kanayama_ct")) == pytest.approx(20.0)
    with pytest.raises(ScenarioError, match=r"`controller_rate` = 20 Hz cannot track this loop: "
                                            r"its fastest mode is 527 rad/s, 83.9 Hz "
                                            r"\(controller `paper`.*less than once per period; "
                                            r"give at least 84 Hz"):
        with_overrides(paper, ["simulation.controller_rate=20"])
    assert with_overrides(paper, ["simulation.controller_rate=84"]).controller_rate == 84
    # the mode is the scenario's: a larger mu, a faster observer, a higher least rate
    with pytest.raises(ScenarioError, match="give at least 168 Hz"):
        with_overrides(paper, ["gains.mu=8000", "simulation.controller_rate=100"])
    # a saturating law is that fast only in its boundary layer: kappa = 1000 (sigma1 kappa =
    # 5000 rad/s) at 1 kHz chatters but runs (README), above one sample per period
    kappa = with_overrides(paper, ["gains.kappa=1000", "simulation.controller_rate=1000"])
    assert fastest_mode(kappa) == pytest.approx(5000, rel=0.01)


def test_a_delay_as_long_as_the_run_is_refused():
    settings = ["simulation.controller_rate=1000", "simulation.T=1",
                "disturbance.left.steps=[]", "disturbance.right.steps=[]"]
    assert with_overrides(paper_scenario(), [*settings, "sensors.delay=999"]).sensors.delay \
        == 999
    with pytest.raises(ScenarioError, match=r"`sensors.delay` = 1000000000000000000 samples is "
                                            r"1e\+15 s at 1000 Hz, as long as the run or longer "
                                            r"\(T = 1 s, 1000 samples\).*below 1000 samples"):
        with_overrides(paper_scenario(), [*settings, "sensors.delay=1000000000000000000"])


SAMPLED_SETTINGS = ["simulation.controller_rate=1000"]


@pytest.mark.parametrize("settings, message", [
    (["sensors.q_noise=[0.001, -0.001, 0.002]"],
     r"`sensors.q_noise` must be 3 standard deviations >= 0 \[m, m, rad\], "
     r"got \[0.001, -0.001, 0.002\]"),
    (["sensors.nu_noise=[0.01]"], r"`sensors.nu_noise` must be 2 standard deviations >= 0"),
    (["sensors.nu_noise=0.01"], r"`sensors.nu_noise` must be 2 .*got 0.01"),
    (["sensors.nu_noise=[0.01, nan]"], r"`sensors.nu_noise` must be 2 standard deviations"),
    (["sensors.delay=1.5"], r"`sensors.delay` must be a whole number of samples >= 0, got 1.5"),
    (["sensors.delay=-1"], r"`sensors.delay` must be a whole number of samples >= 0, got -1"),
    (["sensors.encoder_ticks=100.5"],
     r"`sensors.encoder_ticks` must be a whole number of ticks per revolution \(0: ideal\) "
     r">= 0, got 100.5"),
    (["sensors.seed=-3"], r"`sensors.seed` must be a whole number >= 0, got -3"),
    (["sensors.seed=true"], r"`sensors.seed` must be a whole number >= 0, got True"),
    (["sensors.gain=1"], r"unknown key `sensors.gain`; known: sensors.delay"),
    (["controller.firmware=f16"],
     r"`controller.firmware` must be one of '', 'f32', 'f64' .*got 'f16'"),
    (["controller.firmwre=f32"], r"unknown key `controller.firmwre`"),
])
def test_bad_sensor_and_firmware_settings_are_refused(settings, message):
    with pytest.raises(ScenarioError, match=message):
        with_overrides(paper_scenario(), SAMPLED_SETTINGS + settings)


@pytest.mark.parametrize("setting, named", [
    ("controller.firmware=f32", r"`controller.firmware` = 'f32'"),
    ("sensors.delay=1", r"`sensors.delay` = 1"),
    ("sensors.q_noise=[0.001, 0, 0]", r"`sensors.q_noise` = \[0.001, 0, 0\]"),
    ("sensors.encoder_ticks=1024", r"`sensors.encoder_ticks` = 1024"),
])
def test_sensors_and_firmware_need_a_sampled_controller(setting, named):
    with pytest.raises(ScenarioError, match=named + r" need a sampled controller: "
                       r"`simulation.controller_rate` must be > 0 .*got 0"):
        with_overrides(paper_scenario(), [setting])
    # a seed alone measures nothing differently: allowed
    assert with_overrides(paper_scenario(), ["sensors.seed=5"]).sensors.seed == 5


@pytest.mark.parametrize("make, message", [
    (lambda s: s.with_controller("nope"), "unknown controller 'nope'; known: paper, "),
    (lambda s: replace(s, T=-1.0), r"`T` must be > 0, got -1.0"),
    (lambda s: replace(s, reference="square"), "`reference` must be one of"),
    (lambda s: replace(s, gains=3), "`gains` of controller `paper` must be Gains, got int"),
    (lambda s: replace(s, q_e0=(0.0, "a", 0.0)), "`q_e0` must be a real number, got 'a'"),
    (lambda s: replace(s, tau_max=-1.0), r"`tau_max` must be > 0 per wheel"),
])
def test_every_scenario_refusal_of_the_python_api_is_a_scenario_error(make, message):
    # a DclError (one message at the command line) and a ValueError, as before
    with pytest.raises(ScenarioError, match=message):
        make(paper_scenario())

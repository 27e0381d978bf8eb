"""Tests for :mod:`dcl_sym.sim.scenario_toml`: the paper's scenario, scenario files and
``--set`` overrides."""

import math
import os
import time
from pathlib import Path

import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.gains import Gains
from dcl_sym.core.params import RobotParams
from dcl_sym.sim.scenario import Scenario, ScenarioError
from dcl_sym.sim.scenario_toml import (
    MAX_SCENARIO_BYTES,
    _from_dict,
    load_scenario,
    paper_scenario,
    with_overrides,
)


def test_paper_scenario_is_the_papers_section_5():
    s = paper_scenario()
    assert s.robot == RobotParams() and s.gains == Gains() and s.plant_params == s.robot
    assert s.q_e0 == (0.2, -0.2, -math.pi / 2) and s.nu0 == (0.0, 0.0)
    assert s.T == pytest.approx(4 * math.pi)
    assert s.left.at(4.9) == 20 and s.left.at(5.0) == 40 and s.left.at(10.0) == 20
    assert s.right.at(2.5) == 55 and s.right.at(7.49) == 55 and s.right.at(7.5) == 25
    assert s == Scenario()  # the TOML file and the dataclass defaults agree


def test_a_scenario_switches_controller_with_its_own_gains():
    base = paper_scenario()
    switched = with_overrides(base, ["controller.name=kanayama_ct"])
    assert switched.controller == "kanayama_ct"
    assert switched.gains == CONTROLLERS["kanayama_ct"].default_gains()
    # gains given for it in the scenario are used when it is chosen, in either order
    tuned = with_overrides(base, ["gains.kanayama_ct.K_x=5", "controller.name=kanayama_ct"])
    assert tuned.gains.K_x == 5 and tuned.gains.K_y == switched.gains.K_y
    assert with_overrides(base, ["controller.name=kanayama_ct", "gains.K_x=5"]) == tuned
    # and the paper's gains are kept for a switch back
    back = with_overrides(with_overrides(base, ["gains.mu=500"]), [
        "controller.name=deluca_ct"]).with_controller("paper")
    assert back.gains.mu == 500
    assert tuned.as_toml_dict()["controller"] == {"name": "kanayama_ct", "firmware": ""}
    assert tuned.as_toml_dict()["gains"]["paper"]["mu"] == 2000.0


def test_overrides():
    s = with_overrides(paper_scenario(), ["robot.d=0", "gains.mu=500",
                                          "controller.name=paper_printed",
                                          "initial.q_e=[0.1, 0, 0]", "plant.m=4",
                                          "disturbance.left.base=0"])
    assert s.robot.d == 0 and s.gains.mu == 500 and s.controller == "paper_printed"
    assert s.q_e0 == (0.1, 0.0, 0.0) and s.plant_params.m == 4 and s.robot.m == 3
    assert s.left.base == 0 and s.left.steps == ((5.0, 10.0, 40.0),)


@pytest.mark.parametrize("setting, error, message", [
    (["gains.foo=1"], ScenarioError, "unknown key `gains.foo`"),
    (["foo.bar=1"], ScenarioError, "unknown section `foo`"),
    (["gains.mu=0"], ValueError, r"`mu` must be > 0 \(Theorem 3\), got 0.0"),
    (["simulation.h=0"], ValueError, "`h` must be > 0, got 0.0"),
    (["simulation.h=20"], ValueError, r"`h` must be <= T = 12.5664 s, got 20.0"),
    (["controller.name=nope"], ValueError, "unknown controller 'nope' .*known: paper, "),
    (["gains.K_x=3"], ValueError, "unknown key `gains.K_x`: not a gain of controller `paper`"),
    (["gains.kanayama_ct.mu=3"], ValueError,
     "unknown key `gains.kanayama_ct.mu`: not a gain of controller `kanayama_ct`; known: K_x"),
    (["gains.kanayama_ct.K_x=-1"], ValueError,
     r"\[gains.kanayama_ct\] \(controller `kanayama_ct`\) `K_x` must be > 0"),
    (["gains.nobody.K_x=1"], ValueError, "`gains.nobody`: unknown controller 'nobody'"),
    (["reference.name=square"], ValueError, "`reference` must be one of"),
    (["initial.q_e=[1, 2]"], ValueError, "`q_e0` must have 3 values, got 2"),
    (["simulation.controller_rate=-1"], ValueError, "`controller_rate` must be >= 0"),
    (["disturbance.left.steps=[[3, 1, 5]]"], ValueError, "0 <= start < end"),
    (["gains.k1=abc"], ScenarioError, "`k1` must be a real number"),
    (["gains"], ValueError, "section.key=value"),
])
def test_bad_settings_are_clear_errors(setting, error, message):
    with pytest.raises(error, match=message):
        with_overrides(paper_scenario(), setting)


def test_load_from_toml(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[gains]\nk4 = 5.0\n[simulation]\nT = 8.0\n")
    s = load_scenario(path)
    assert s.gains.k4 == 5.0 and s.T == 8.0 and s.gains.mu == 2000.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    bad.write_text("simulation = 5\n")
    with pytest.raises(ScenarioError, match="`simulation` must be a table"):
        load_scenario(bad)


def test_initial_components_are_fields_like_in_a_sweep():
    s = with_overrides(paper_scenario(), ["initial.x_e=0.1", "initial.theta_e=0.5",
                                          "initial.omega=0.2"])
    assert s.q_e0 == (0.1, -0.2, 0.5) and s.nu0 == (0.0, 0.2)
    s = with_overrides(paper_scenario(), ["initial.q_e=[1, 2, 3]", "initial.y_e=0"])
    assert s.q_e0 == (1.0, 0.0, 3.0)


def test_step_sets_the_value_of_the_first_step():
    s = with_overrides(paper_scenario(), ["disturbance.left.step=60"])
    assert s.left.steps == ((5.0, 10.0, 60.0),)
    with pytest.raises(ScenarioError, match="the left disturbance has no step"):
        with_overrides(paper_scenario(), ["disturbance.left.steps=[]",
                                          "disturbance.left.step=60"])


def test_a_gain_given_twice_for_the_scenarios_controller_is_refused(tmp_path):
    both = "[gains]\nmu = 500\nk1 = 3\n\n[gains.paper]\nmu = 100\nk1 = 3\n"
    (tmp_path / "twice.toml").write_text(both)
    with pytest.raises(ScenarioError, match=r"`gains.k1` \(3\) and `gains.paper.k1` \(3\) both "
                                            r"give `k1` of the scenario's controller `paper` "
                                            r"\(and so do mu\); give each gain once"):
        load_scenario(tmp_path / "twice.toml")
    with pytest.raises(ScenarioError, match="`gains.K_x` .* and `gains.kanayama_ct.K_x`"):
        with_overrides(paper_scenario(), ["controller.name=kanayama_ct", "gains.K_x=2",
                                          "gains.kanayama_ct.K_x=3"])
    # different gains both ways, or the same one for another controller, are no ambiguity
    s = with_overrides(paper_scenario(), ["gains.mu=500", "gains.paper.k1=3",
                                          "gains.kanayama_ct.K_x=3"])
    assert (s.gains.mu, s.gains.k1, dict(s.other_gains)["kanayama_ct"].K_x) == (500, 3, 3)


def test_unreadable_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read the scenario .*No such file"):
        load_scenario(tmp_path / "missing.toml")


def test_only_a_regular_file_of_a_bounded_size_is_read(tmp_path):
    os.mkfifo(tmp_path / "pipe.toml")  # no writer: opening it would block
    (tmp_path / "big.toml").write_text("#" * (MAX_SCENARIO_BYTES + 1))
    for path, message in ((Path("/dev/zero"), "is a character device, not a regular file"),
                          (tmp_path / "pipe.toml", r"is a pipe \(FIFO\), not a regular file"),
                          (tmp_path, "is a folder, not a regular file"),
                          (tmp_path / "big.toml", r"\(1,048,577 bytes\) is larger than the "
                                                  "1024 kB a scenario may have")):
        start = time.perf_counter()
        with pytest.raises(ScenarioError, match=message):
            load_scenario(path)
        assert time.perf_counter() - start < 1  # refused before it was read
    (tmp_path / "ok.toml").write_text("[gains]\nmu = 500\n")
    assert load_scenario(tmp_path / "ok.toml").gains.mu == 500.0


def test_sensor_and_firmware_settings_as_a_sweep_gives_them():
    # in one set of settings, in any order; integral floats (a sweep's values) are whole
    scenario = with_overrides(paper_scenario(), [
        "controller.firmware=f32", "sensors.delay=2.0", "sensors.encoder_ticks=1024.0",
        "sensors.q_noise=[0.001, 0.001, 0.002]", "sensors.nu_noise=[0.01, 0.02]",
        "simulation.controller_rate=1000"])
    assert scenario.firmware == "f32" and scenario.sensors.delay == 2
    assert isinstance(scenario.sensors.encoder_ticks, int)
    assert scenario.sensors.q_noise == (0.001, 0.001, 0.002)
    layout = scenario.as_toml_dict()
    assert layout["controller"]["firmware"] == "f32"
    assert layout["sensors"] == {"q_noise": [0.001, 0.001, 0.002], "nu_noise": [0.01, 0.02],
                                 "seed": 0, "encoder_ticks": 1024, "delay": 2}
    # the layout reads back as the same sensors and firmware
    back = _from_dict(layout, paper_scenario())
    assert (back.sensors, back.firmware) == (scenario.sensors, scenario.firmware)

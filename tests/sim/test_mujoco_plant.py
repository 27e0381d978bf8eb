"""The MuJoCo plant: the scenario keys, the robot built from them, and the sampled run
(the controller step, the firmware step, the sensors) on it."""

import importlib.util
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import ScenarioError
from dcl_sym.sim.physics import PlantPhysics, chassis_yaw_inertia, wheel_inertials
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.sim.timeline import sample_times
from tests.sim.conftest import SAMPLED

mujoco = pytest.importorskip("mujoco")

from dcl_sym.sim.mujoco_plant import MujocoPlant  # noqa: E402

ON_MUJOCO = replace(SAMPLED, physics=PlantPhysics(engine="mujoco"))


def test_the_engine_is_a_plant_key_and_needs_a_sampled_controller():
    scenario = with_overrides(paper_scenario(), ["plant.engine=mujoco", "plant.I_w=0.01",
                                                 "simulation.controller_rate=1000"])
    assert scenario.physics == PlantPhysics(engine="mujoco", I_w=0.01)
    assert scenario.plant is None  # the physics alone leaves the plant the robot
    assert scenario.as_toml_dict()["plant"]["engine"] == "mujoco"
    with pytest.raises(ScenarioError, match=r'`plant.engine` = "mujoco" need a sampled'):
        with_overrides(paper_scenario(), ["plant.engine=mujoco"])
    with pytest.raises(ScenarioError, match=r"`plant.engine` must be one of 'model', 'mujoco'"):
        with_overrides(paper_scenario(), ["plant.engine=bullet"])
    with pytest.raises(ScenarioError, match=r"`plant.friction` must be a finite number > 0"):
        with_overrides(paper_scenario(), ["plant.friction=0"])
    with pytest.raises(ScenarioError, match=r"`plant.m_w` must leave the chassis a mass"):
        with_overrides(paper_scenario(), ["plant.engine=mujoco", "plant.m_w=1.5",
                                          "simulation.controller_rate=1000"])


def test_without_the_extra_the_engine_is_a_one_line_error(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    with pytest.raises(ScenarioError, match=r"needs the optional extra `mujoco`.*"
                                            r"pip install 'dcl_sym\[mujoco\]'") as err:
        PlantPhysics(engine="mujoco")
    assert "\n" not in str(err.value)


def test_the_robot_has_the_plants_mass_mass_centre_and_yaw_inertia():
    robot = paper_scenario().robot
    physics = PlantPhysics(engine="mujoco", m_w=0.2, I_w=0.01)
    plant = MujocoPlant(robot, physics)
    plant.reset(np.zeros(3), np.zeros(2))
    model, data = plant.model, plant.data
    bodies = [model.body(n).id for n in ("chassis", "wheel_left", "wheel_right")]
    assert sum(model.body_mass[b] for b in bodies) == pytest.approx(robot.m, rel=1e-12)
    centre = sum(model.body_mass[b] * data.xipos[b] for b in bodies) / robot.m
    assert centre[0] == pytest.approx(robot.d, rel=1e-12)
    # yaw inertia about the axle midpoint: chassis about its centre + parallel axes + wheels
    m_w, I_w = wheel_inertials(physics)
    chassis = model.body("chassis").id
    yaw = (chassis_yaw_inertia(robot, physics) + model.body_mass[chassis]
           * data.xipos[chassis][0] ** 2 + 2 * (m_w * robot.R**2 + I_w / 2))
    assert yaw == pytest.approx(robot.I, rel=1e-12)
    assert model.body_inertia[model.body("wheel_left").id][1] == pytest.approx(0.01)


def test_a_sampled_run_on_mujoco_has_the_usual_record_and_the_slip(simulator, tmp_path):
    result = simulator.run(replace(ON_MUJOCO, record_dt=1e-3))
    assert len(result.t) == 1001 and len(result.solution.t) == 10001
    assert result.solution.outputs["slip"].shape == (len(result.solution.t), 3)
    assert result.metrics["peak_wheel_slip"] < 1e-4  # friction 100: no wheel slips
    assert result.metrics["slip_time"] == 0
    assert result.metrics["peak_torque"] > 50 and result.metrics["control_effort"] > 0
    result.save(tmp_path / "run.npz")
    result.save(tmp_path / "run.csv")
    header = (tmp_path / "run.csv").read_text().splitlines()[0]
    assert "slip_2 [m/s]" in header and "phi_0 [rad]" in header


def test_the_firmware_step_and_encoders_run_on_mujoco(simulator):
    generated = simulator.run(ON_MUJOCO, record=False)
    firmware = simulator.run(replace(ON_MUJOCO, firmware="f64"), record=False)
    np.testing.assert_allclose(firmware.q, generated.q, atol=1e-9)
    # the paper's gains do not survive encoder lag (README): the PI wheel loops do
    pi = ON_MUJOCO.with_controller("kanayama_pi")
    exact = simulator.run(pi, record=False)
    encoders = simulator.run(with_overrides(pi, ["sensors.encoder_ticks=1024"]), record=False)
    assert 0 < np.max(np.abs(encoders.q - exact.q)) < 2e-2  # 1024 ticks: 8 mm
    # the encoders count MuJoCo's wheel angles: their rate is the left hub's speed
    rim = np.diff(encoders.outputs["phi"][:, 0]) / np.diff(encoders.t) * pi.robot.r
    hub = encoders.nu[:, 0] - pi.robot.R * encoders.nu[:, 1]
    np.testing.assert_allclose(rim, (hub[1:] + hub[:-1]) / 2, atol=2e-3)


def test_the_timing_and_actuator_stages_act_on_mujoco_as_in_the_compiled_loop(simulator):
    """MuJoCo's loop takes the same instants, overruns and actuator rule: under a torque
    rate limit no interval's torque moves by more than rate_max * dt (jitter and overruns
    on)."""
    pi = ON_MUJOCO.with_controller("kanayama_pi")
    run = simulator.run(with_overrides(pi, ["timing.jitter=0.1", "timing.overrun_every=7",
                                            "actuators.rate_max=500"]),
                        record=False)
    samples = sample_times(with_overrides(pi, ["timing.jitter=0.1"]))[:-1]
    rows = [int(np.flatnonzero(run.t == s)[0]) for s in samples]
    tau = run.tau[rows]
    steps = np.abs(np.diff(tau, axis=0))
    assert np.all(steps <= 500 * np.diff(samples)[:, None] * (1 + 1e-9))
    assert steps.max() > 0.1  # the torque moves


def test_unequal_wheels_on_mujoco_drift_as_on_the_model_plant(simulator):
    """A plant whose right wheel is the smaller (0.306 m left, 0.297 m right) and whose
    wheels spin (I_w = 0.01 kg m^2), the controller told nothing of it (encoders and
    odometry of r = 0.3 m): MuJoCo's robot, built with those wheels, turns toward the
    smaller wheel as the model's plant of each wheel's radius does, with the same
    heading and position drift along the run (measured: 8 % and 2 % of the drift apart
    over 0.25 s)."""
    wheels = ["plant.r_left=0.306", "plant.r_right=0.297"]
    radii = (0.306, 0.297)
    robot = MujocoPlant(SAMPLED.robot, PlantPhysics(engine="mujoco"), radii=radii)
    sizes = [robot.model.geom(f"wheel_{side}").size[0] for side in ("left", "right")]
    assert sizes == list(radii)
    R = SAMPLED.robot.R  # rolling: each rim's speed is its hub's
    np.testing.assert_allclose(robot.wheel_rates(0.5, 0.8) * radii, [0.5 - R * 0.8,
                                                                     0.5 + R * 0.8])
    base = with_overrides(replace(SAMPLED.with_controller("kanayama_pi"), T=0.25,
                                  record_dt=1e-3), ["sensors.encoder_ticks=1024"])
    drift = {}
    for physics in (PlantPhysics(engine="mujoco", I_w=0.01, m_w=0.2), PlantPhysics(I_w=0.01)):
        scenario = replace(base, physics=physics)
        equal, unequal = (simulator.run(s) for s in (scenario, with_overrides(scenario, wheels)))
        drift[physics.engine] = unequal.q - equal.q
    on_mujoco, on_model = drift["mujoco"], drift["model"]
    assert on_mujoco[:, 2].min() < -5e-3  # 5 mrad clockwise: toward the smaller wheel
    assert np.abs(on_mujoco[:, 2] - on_model[:, 2]).max() < 0.15 * np.abs(on_model[:, 2]).max()
    assert (np.abs(on_mujoco[:, :2] - on_model[:, :2]).max()
            < 0.1 * np.abs(on_model[:, :2]).max())

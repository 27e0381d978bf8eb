"""Identification from logs of the MuJoCo plant (independent of the model): the round
trip, a log with too little excitation, an MCAP log against its CSV twin, the
identified scenario and the CLI's commands."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.sim.robot_log import mujoco_log, read_log, validate, write_csv
from dcl_sym.sim.scenario_toml import load_scenario, paper_scenario, with_overrides
from dcl_sym.studies.identify import PARAMS, excitation_plan, identified_toml, identify

pytest.importorskip("mujoco", reason="pip install 'dcl_sym[mujoco]'")

#: The MuJoCo robot: the paper's, d = 5 cm, the right wheel 1 % larger, viscous friction.
TRUE = {"m": 3.0, "I": 0.1, "r_left": 0.3, "r_right": 0.303, "b_left": 0.02, "b_right": 0.03}


@pytest.fixture(scope="module")
def scenario():
    return with_overrides(paper_scenario(), [
        "sensors.encoder_ticks=4096", "sensors.q_noise=[0.001, 0.001, 0.002]", "robot.d=0.05",
        "actuators.tau_max=20", "simulation.controller_rate=100", "plant.timestep=0.00025"])


@pytest.fixture(scope="module")
def rich(scenario):
    """8 s at 50 Hz of the excitation plan: every parameter but I_w excited."""
    plan = excitation_plan(scenario, duration=8, rate=50, period=4)
    return validate(mujoco_log(scenario, plan, r_left=TRUE["r_left"],
                               r_right=TRUE["r_right"],
                               damping=(TRUE["b_left"], TRUE["b_right"])), scenario)


@pytest.fixture(scope="module")
def rich_result(rich, scenario):
    return identify(rich, scenario)


@pytest.mark.slow
def test_round_trip_on_mujoco_log(rich_result):
    e = rich_result.estimates
    assert abs(e["m"].value / TRUE["m"] - 1) < 0.05
    assert abs(e["I"].value / TRUE["I"] - 1) < 0.10
    for side in ("r_left", "r_right"):
        assert abs(e[side].value / TRUE[side] - 1) < 0.01
        assert e[side].identified
    # the wheels' spin inertia is never determined by torques and motion: said, not made up
    assert "I_w" in rich_result.not_identifiable
    assert e["I_w"].value == 0.0


@pytest.mark.slow
def test_intervals_hold_the_truth(rich_result):
    """The 95 % intervals of m, I and the radii hold the MuJoCo robot's values (the
    residuals' correlation widens them: the model misses some of MuJoCo's physics).
    The viscous friction's do not: MuJoCo's contacts dissipate too, and the estimate
    takes that in (about 4 % and 4 % high; docs/guide/identify.md)."""
    for name in ("m", "I", "r_left", "r_right"):
        value = TRUE[name]
        low, high = rich_result.estimates[name].interval
        assert low <= value <= high, (name, low, value, high)


@pytest.mark.slow
def test_intervals_hold_the_truth_at_1khz(scenario):
    """At 1 kHz the residuals of the model's mismatch with MuJoCo are strongly
    correlated from sample to sample: the sandwich (HAC) covariance widens the
    intervals of m, I and the radii to hold the true values (2 s, to keep it short)."""
    fast = with_overrides(scenario, ["simulation.controller_rate=1000"])
    plan = excitation_plan(fast, duration=2, rate=1000, period=2)
    log = validate(mujoco_log(fast, plan, r_left=TRUE["r_left"], r_right=TRUE["r_right"],
                              damping=(TRUE["b_left"], TRUE["b_right"])), fast)
    result = identify(log, fast)
    for name in ("m", "I", "r_left", "r_right"):
        low, high = result.estimates[name].interval
        assert low <= TRUE[name] <= high, (name, low, TRUE[name], high)
    assert "I_w" in result.not_identifiable


@pytest.mark.slow
def test_the_lag_the_log_shows_is_identified_and_written(scenario):
    """MuJoCo's motors lag 20 ms: with ``estimate=PARAMS`` the lag is identified (within
    10 %; MuJoCo's actuator filter is not exactly the model's) and IDENTIFIED.toml sets
    ``[actuators] lag`` to it, with its interval in ``[uncertainty]``."""
    plan = excitation_plan(scenario, duration=8, rate=50, period=4)
    log = validate(mujoco_log(scenario, plan, r_right=TRUE["r_right"],
                              damping=(TRUE["b_left"], TRUE["b_right"]), lag=0.02), scenario)
    result = identify(log, scenario, estimate=PARAMS)
    lag = result.estimates["lag"]
    assert lag.identified and abs(lag.value / 0.02 - 1) < 0.10
    data = tomllib.loads(identified_toml(scenario, result))
    assert data["actuators"]["lag"] == lag.value
    assert "lag" in data["uncertainty"]


@pytest.mark.slow
def test_straight_driving_cannot_identify_the_turn(scenario):
    """Equal torques on equal wheels: no turn, so I (and d) cannot be determined."""
    t = np.arange(151) / 50
    tau = 0.5 * np.sin(2 * math.pi * t / 3)
    plan = np.column_stack([t, tau, tau])
    log = validate(mujoco_log(scenario, plan), scenario)
    result = identify(log, scenario)
    assert "I" in result.not_identifiable
    assert "I" in result.summary() and "not identifiable" in result.summary()
    assert result.estimates["I"].value == scenario.robot.I


@pytest.mark.slow
def test_identified_toml(tmp_path, rich_result, scenario):
    data = tomllib.loads(identified_toml(scenario, rich_result))
    e = rich_result.estimates
    assert data["robot"]["m"] == e["m"].value
    assert data["plant"]["m"] == e["m"].value
    assert data["robot"]["r"] == pytest.approx((e["r_left"].value + e["r_right"].value) / 2)
    for side in ("r_left", "r_right"):  # each wheel's radius, on the model and the plant
        assert data["robot"][side] == data["plant"][side] == e[side].value
    assert "lag" not in data["uncertainty"]  # not estimated: the scenario's lag stays
    for key, (low, high) in data["uncertainty"].items():
        assert low <= 0 <= high
        assert e[key].value * (1 + low) == pytest.approx(e[key].interval[0])
    assert "I_w" not in data["uncertainty"]
    path = tmp_path / "identified.toml"
    path.write_text(identified_toml(scenario, rich_result))
    loaded = load_scenario(path)  # a scenario the other commands take
    assert loaded.robot.m == e["m"].value


def test_mcap_twin_identifies_the_same(tmp_path, rich, scenario):
    """The same log as rosbag2/MCAP (written here with the mcap writer): read back to
    the same table, so identified the same."""
    pytest.importorskip("mcap", reason="pip install 'dcl_sym[logs]'")
    path = tmp_path / "log.mcap"
    _write_mcap(path, rich, scenario.sensors.encoder_ticks)
    twin = validate(read_log(path), scenario, ticks_from_radians=True)
    assert np.allclose(twin.t, rich.t, atol=1e-9)
    assert np.array_equal(twin.tau, rich.tau)
    assert np.allclose(twin.counts, rich.counts, atol=1e-6)
    assert np.allclose(twin.pose, rich.pose, atol=1e-12)


def _write_mcap(path, log, ticks):
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    from dcl_sym.sim.robot_log import MCAP_TOPICS, WHEEL_JOINTS

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2")
        channels = {}
        for key, (topic, kind) in MCAP_TOPICS.items():
            schema = writer.register_schema(name=kind, encoding="ros2msg",
                                            data=_msgdef(store, kind).encode())
            channels[key] = writer.register_channel(topic=topic, message_encoding="cdr",
                                                    schema_id=schema)
        for k in range(len(log.t)):
            ns = round(log.t[k] * 1e9)
            stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            header = Header(stamp=stamp, frame_id="odom")
            phi = log.counts[k] * 2 * math.pi / ticks
            joints = T["sensor_msgs/msg/JointState"](
                header=header, name=list(WHEEL_JOINTS), position=np.array(phi),
                velocity=np.zeros(0), effort=np.zeros(0))
            layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
            effort = T["std_msgs/msg/Float64MultiArray"](layout=layout,
                                                          data=np.array(log.tau[k]))
            yaw = log.pose[k, 2]
            pose = T["geometry_msgs/msg/PoseStamped"](header=header, pose=T[
                "geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](
                    x=log.pose[k, 0], y=log.pose[k, 1], z=0.0), orientation=T[
                    "geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                    w=math.cos(yaw / 2))))
            for key, msg, kind in (("efforts", effort, MCAP_TOPICS["efforts"][1]),
                                   ("joints", joints, MCAP_TOPICS["joints"][1]),
                                   ("pose", pose, MCAP_TOPICS["pose"][1])):
                writer.add_message(channel_id=channels[key], log_time=ns, publish_time=ns,
                                   data=bytes(store.serialize_cdr(msg, kind)))
        writer.finish()


def _msgdef(store, kind):
    return store.generate_msgdef(kind, ros_version=2)[0]


def test_cli_identify_and_excite(tmp_path, rich, scenario, capsys):
    config = tmp_path / "robot.toml"
    config.write_text("[sensors]\nencoder_ticks = 4096\nq_noise = [0.001, 0.001, 0.002]\n"
                      "[simulation]\ncontroller_rate = 100\n[robot]\nd = 0.05\n"
                      "[actuators]\ntau_max = 20\n")
    plan, run = tmp_path / "plan.csv", tmp_path / "run.csv"
    assert main(["excite", "--config", str(config), "--out", str(plan), "--duration", "4",
                 "--rate", "50", "--mujoco", str(run), "--set", "plant.m=3.3"]) == 0
    rows = np.loadtxt(plan, delimiter=",", skiprows=1)
    assert rows.shape == (201, 3) and rows[-1, 0] == pytest.approx(4.0)
    # the plan run on MuJoCo's robot (10 % heavier than the prior), identified
    out = tmp_path / "identified.toml"
    assert main(["identify", "--log", str(run), "--config", str(config), "--out",
                 str(out)]) == 0
    assert abs(tomllib.loads(out.read_text())["robot"]["m"] / 3.3 - 1) < 0.05
    bad = tmp_path / "bad.csv"
    write_csv(bad, type(rich)(t=rich.t[:50], tau=rich.tau[:50], counts=rich.counts[:50],
                              pose=rich.pose[:50]))
    assert main(["identify", "--log", str(bad), "--config", str(config), "--out",
                 str(tmp_path / "out.toml")]) == 2
    assert "too short" in capsys.readouterr().err
    assert not (tmp_path / "out.toml").exists()

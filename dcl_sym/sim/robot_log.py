"""A robot's log: what the robot was told and what it measured, read from a CSV or a
rosbag2/MCAP file, checked before any work, and made from the MuJoCo plant for tests.

The CSV has the columns ``t, tau_l, tau_r, enc_l, enc_r, x, y, theta``, one row a
sample, in SI units: time [s], the commanded wheel torques [N m] (held until the next
row), the wheel encoders' counts (``sensors.encoder_ticks`` per revolution, forward
positive) and the posture of the axle midpoint in the world frame [m, m, rad] (from
odometry, motion capture or a lidar).

The MCAP file is a rosbag2 recording (CDR messages with their ``ros2msg`` schemas) with
the topics of :data:`MCAP_TOPICS`:

- ``/joint_states`` (``sensor_msgs/msg/JointState``): the joints ``left_wheel_joint``
  and ``right_wheel_joint``, their ``position`` [rad] (the encoder angles); each message
  is a sample, at its header stamp;
- ``/effort_controller/commands`` (``std_msgs/msg/Float64MultiArray``, the topic of
  ros2_control's forward command controller): [tau_l, tau_r] [N m], held from its log
  time on;
- ``/pose`` (``geometry_msgs/msg/PoseStamped``): the axle midpoint's pose, its yaw from
  the quaternion; interpolated linearly to each sample's time.

:func:`validate` checks a log against a scenario's sensors and robot before any work;
each failure is a :class:`dcl_sym.errors.LogError` naming the row (1-based, the CSV's
data rows) or the column.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LogError
from ..fileio import atomic_write_text
from .mujoco_plant import MujocoPlant, mjcf
from .scenario import Scenario

__all__ = ["COLUMNS", "MCAP_TOPICS", "MIN_SAMPLES", "RobotLog", "read_log", "read_csv",
           "read_mcap", "write_csv", "validate", "mujoco_log", "mujoco_xml"]

#: The CSV's columns, in order.
COLUMNS = ("t", "tau_l", "tau_r", "enc_l", "enc_r", "x", "y", "theta")
#: The rosbag2/MCAP topics read: (topic, message type).
MCAP_TOPICS = {
    "joints": ("/joint_states", "sensor_msgs/msg/JointState"),
    "efforts": ("/effort_controller/commands", "std_msgs/msg/Float64MultiArray"),
    "pose": ("/pose", "geometry_msgs/msg/PoseStamped"),
}
#: The wheel joints' names in ``/joint_states``.
WHEEL_JOINTS = ("left_wheel_joint", "right_wheel_joint")
#: The fewest samples a log may have: below it nothing can be identified.
MIN_SAMPLES = 100
#: The encoders and the pose may disagree over a window by this share of the motion
#: (radii and track not yet known) plus five standard deviations of their noise.
CONSISTENCY_SHARE = 0.25
#: The window of the pose-encoder check [s].
CONSISTENCY_WINDOW = 0.25


@dataclass(frozen=True)
class RobotLog:
    """A robot's log, one row a sample.

    Parameters
    ----------
    t : (n,) array
        Sample times [s].
    tau : (n, 2) array
        Commanded torques [tau_l, tau_r] [N m], held from each sample to the next.
    counts : (n, 2) array
        Encoder counts [left, right], forward positive.
    pose : (n, 3) array
        Measured posture [x, y, theta] of the axle midpoint [m, m, rad].
    """

    t: np.ndarray
    tau: np.ndarray
    counts: np.ndarray
    pose: np.ndarray

    @property
    def table(self) -> np.ndarray:
        """The log as the CSV's table, (n, 8) in the order of :data:`COLUMNS`."""
        return np.column_stack([self.t, self.tau, self.counts, self.pose])


def _from_table(table: np.ndarray) -> RobotLog:
    return RobotLog(t=table[:, 0], tau=table[:, 1:3], counts=table[:, 3:5], pose=table[:, 5:8])


def read_log(path: str | Path) -> RobotLog:
    """The log of a ``.csv`` or ``.mcap`` file (by its suffix); see the module docstring.

    Raises
    ------
    LogError
        The file is missing, of another kind, or not in the documented layout.
    """
    path = Path(path)
    if not path.is_file():
        raise LogError(f"`--log` {path}: no such file")
    if path.suffix.lower() == ".csv":
        return read_csv(path)
    if path.suffix.lower() == ".mcap":
        return read_mcap(path)
    raise LogError(f"`--log` {path} must end in .csv or .mcap, got "
                   f"{path.suffix or 'no suffix'}")


def read_csv(path: str | Path) -> RobotLog:
    """The log of a CSV file with a header of :data:`COLUMNS` (any order); a missing or
    extra column, or a value that is not a number, is a :class:`LogError` naming it."""
    text = Path(path).read_text(encoding="utf-8", errors="replace")
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise LogError(f"{path}: empty; expected a header {', '.join(COLUMNS)}")
    header = [name.strip() for name in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    extra = [c for c in header if c not in COLUMNS]
    if missing or extra or len(set(header)) != len(header):
        said = "; ".join(filter(None, [
            missing and f"missing column(s) {', '.join(missing)}",
            extra and f"extra column(s) {', '.join(extra)}",
            len(set(header)) != len(header) and "a column given twice"]))
        raise LogError(f"{path}: {said}; expected the columns {', '.join(COLUMNS)}")
    order = [header.index(c) for c in COLUMNS]
    table = np.empty((len(rows) - 1, len(COLUMNS)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise LogError(f"{path}: row {i + 1} has {len(row)} values, the header "
                           f"{len(header)}")
        for j, k in enumerate(order):
            try:
                table[i, j] = float(row[k])
            except ValueError:
                raise LogError(f"{path}: row {i + 1}, column `{COLUMNS[j]}`: not a number, "
                               f"got {row[k]!r}") from None
    return _from_table(table)


def write_csv(path: str | Path, log: RobotLog) -> Path:
    """Write ``log`` as a CSV of :data:`COLUMNS`, atomically (counts as integers)."""
    out = io.StringIO()
    out.write(",".join(COLUMNS) + "\n")
    for row in log.table:
        out.write(",".join([repr(float(row[0])), repr(float(row[1])), repr(float(row[2])),
                            str(int(row[3])), str(int(row[4])),
                            *(repr(float(v)) for v in row[5:])]) + "\n")
    return atomic_write_text(path, out.getvalue())


def _typestore():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise LogError("reading an MCAP log needs `mcap` and `rosbags`: "
                       "pip install 'dcl_sym[logs]'") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def read_mcap(path: str | Path) -> RobotLog:
    """The log of a rosbag2/MCAP file with the topics of :data:`MCAP_TOPICS`."""
    store = _typestore()
    from mcap.reader import make_reader

    wanted = {topic: kind for topic, kind in MCAP_TOPICS.values()}
    joints, efforts, poses = [], [], []
    try:
        with open(path, "rb") as fh:
            for schema, channel, message in make_reader(fh).iter_messages(
                    topics=list(wanted)):
                kind = wanted[channel.topic]
                if schema is None or schema.name != kind:
                    raise LogError(f"{path}: topic `{channel.topic}` must carry {kind}, got "
                                   f"{schema.name if schema else 'no schema'}")
                msg = store.deserialize_cdr(message.data, kind)
                if channel.topic == MCAP_TOPICS["joints"][0]:
                    joints.append((_stamp(msg.header.stamp), _wheel_positions(path, msg)))
                elif channel.topic == MCAP_TOPICS["efforts"][0]:
                    if len(msg.data) != 2:
                        raise LogError(f"{path}: `{channel.topic}` must hold [tau_l, tau_r],"
                                       f" got {len(msg.data)} values")
                    efforts.append((message.log_time, np.asarray(msg.data, float)))
                else:
                    poses.append((_stamp(msg.header.stamp), _planar(msg.pose)))
    except LogError:
        raise
    except Exception as err:  # the mcap reader's own errors: a file that is not MCAP
        raise LogError(f"{path}: not a readable MCAP file: {err}") from err
    for name, got in (("joints", joints), ("efforts", efforts), ("pose", poses)):
        if not got:
            raise LogError(f"{path}: no messages on `{MCAP_TOPICS[name][0]}` "
                           f"({MCAP_TOPICS[name][1]})")
    ns = np.array([s for s, _ in joints], dtype=np.int64)
    phi = np.array([p for _, p in joints])
    t_cmd = np.array([s for s, _ in efforts], dtype=np.int64)
    cmd = np.array([c for _, c in efforts])
    command = np.searchsorted(t_cmd, ns, side="right") - 1
    t = ns * 1e-9
    if command[0] < 0:
        raise LogError(f"{path}: the first joint state (t = {t[0]:.9g} s) comes before any "
                       f"command on `{MCAP_TOPICS['efforts'][0]}`")
    t_pose = np.array([s for s, _ in poses], dtype=np.int64) * 1e-9
    pose = np.array([p for _, p in poses])
    pose[:, 2] = np.unwrap(pose[:, 2])
    measured = np.column_stack([np.interp(t, t_pose, pose[:, i]) for i in range(3)])
    return RobotLog(t=t, tau=cmd[command], counts=phi, pose=measured)


def _stamp(stamp) -> int:
    """A ROS time in whole nanoseconds (matched exactly against the log times)."""
    return stamp.sec * 10**9 + stamp.nanosec


def _wheel_positions(path, msg) -> np.ndarray:
    names = list(msg.name)
    try:
        return np.array([msg.position[names.index(j)] for j in WHEEL_JOINTS])
    except ValueError:
        raise LogError(f"{path}: `{MCAP_TOPICS['joints'][0]}` must name the joints "
                       f"{', '.join(WHEEL_JOINTS)}, got {', '.join(names)}") from None


def _planar(pose) -> np.ndarray:
    qw, qx, qy, qz = pose.orientation.w, pose.orientation.x, pose.orientation.y, \
        pose.orientation.z
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return np.array([pose.position.x, pose.position.y, yaw])


def validate(log: RobotLog, scenario: Scenario, ticks_from_radians: bool = False) -> RobotLog:
    """Check ``log`` before any work; returns it with the heading unwrapped (and, for
    an MCAP log, ``ticks_from_radians``, its encoder angles [rad] as counts).

    Checks, each a :class:`LogError` naming the row (1-based) or the column: at least
    :data:`MIN_SAMPLES` rows; every value finite; t increasing; no count changing by
    more than half a revolution in one sample (``sensors.encoder_ticks`` must be set);
    the pose moving as the encoders say, within :data:`CONSISTENCY_SHARE` of the
    motion over each :data:`CONSISTENCY_WINDOW` plus five standard deviations of the
    noise (``sensors.q_noise``, the encoders' quantization).
    """
    ticks = scenario.sensors.encoder_ticks
    if not ticks:
        raise LogError("`sensors.encoder_ticks` must be > 0 for a log (the counts per wheel "
                       "revolution), got 0; set it in the scenario or with --set")
    table = log.table
    n = len(table)
    if n < MIN_SAMPLES:
        raise LogError(f"the log is too short to identify anything: {n} rows, at least "
                       f"{MIN_SAMPLES} needed")
    bad = ~np.isfinite(table)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise LogError(f"row {i + 1}, column `{COLUMNS[j]}`: must be finite, got "
                       f"{table[i, j]}")
    dt = np.diff(log.t)
    if not np.all(dt > 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise LogError(f"row {i + 1}: `t` must increase, got {log.t[i]:.9g} s after "
                       f"{log.t[i - 1]:.9g} s")
    counts = log.counts * (ticks / (2 * math.pi)) if ticks_from_radians else log.counts
    jump = np.abs(np.diff(counts, axis=0))
    if np.any(jump > ticks / 2):
        i, j = np.argwhere(jump > ticks / 2)[0]
        raise LogError(f"row {i + 2}, column `{COLUMNS[3 + j]}`: the count jumps by "
                       f"{jump[i, j]:.0f}, more than half a revolution "
                       f"({ticks / 2:g} of `sensors.encoder_ticks` = {ticks}) in one sample")
    pose = log.pose.copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    checked = RobotLog(t=log.t.copy(), tau=log.tau.copy(), counts=counts, pose=pose)
    _check_consistent(checked, scenario)
    return checked


def _check_consistent(log: RobotLog, scenario: Scenario) -> None:
    """The pose against the encoders' odometry (the scenario's r and R), window by
    window."""
    robot, sensors = scenario.robot, scenario.sensors
    phi = log.counts * (2 * math.pi / sensors.encoder_ticks)
    travel = robot.r * np.diff(phi, axis=0).sum(axis=1) / 2
    turn = robot.r * (np.diff(phi[:, 1]) - np.diff(phi[:, 0])) / (2 * robot.R)
    tick = robot.r * 2 * math.pi / sensors.encoder_ticks
    sx, sy, st = sensors.q_noise
    step = max(1, int(np.searchsorted(log.t, log.t[0] + CONSISTENCY_WINDOW)))
    for a in range(0, len(log.t) - 1, step):
        b = min(a + step, len(log.t) - 1)
        moved = float(np.hypot(*(log.pose[b, :2] - log.pose[a, :2])))
        path = float(np.abs(travel[a:b]).sum())
        allowed = (1 + CONSISTENCY_SHARE) * path + 5 * math.hypot(sx, sy) * math.sqrt(2) + 4 * tick
        if moved > allowed:
            raise LogError(f"rows {a + 1}-{b + 1}: the pose moves {moved:.4g} m, the encoders "
                           f"at most {path:.4g} m (with `robot.r` = {robot.r:g} m): the pose "
                           "contradicts the encoders beyond the noise model "
                           "(`sensors.q_noise`, the encoder ticks)")
        rotated = float(log.pose[b, 2] - log.pose[a, 2])
        counted = float(turn[a:b].sum())
        allowed = (CONSISTENCY_SHARE * float(np.abs(turn[a:b]).sum()) + 5 * st * math.sqrt(2)
                   + 4 * tick / robot.R)
        if abs(rotated - counted) > allowed:
            raise LogError(f"rows {a + 1}-{b + 1}: the pose turns {rotated:.4g} rad, the "
                           f"encoders {counted:.4g} rad (with `robot.R` = {robot.R:g} m): the "
                           "pose contradicts the encoders beyond the noise model "
                           "(`sensors.q_noise`, the encoder ticks)")


def mujoco_xml(scenario: Scenario, r_left: float, r_right: float, damping: tuple = (0, 0),
               frictionloss: tuple = (0, 0), lag: float = 0.0) -> str:
    """The MJCF of the scenario's MuJoCo robot (:func:`dcl_sym.sim.mujoco_plant.mjcf`)
    with wheels of radii ``r_left``, ``r_right`` [m], viscous ``damping`` [N m s/rad]
    and Coulomb ``frictionloss`` [N m] on the wheel hinges, and motors with a first-order
    lag of time constant ``lag`` [s] (MuJoCo's filter actuator; 0: none)."""
    xml = mjcf(scenario.plant_params, scenario.physics, (r_left, r_right))
    edits = []
    for side, name, b, c in (("left", "phi_l", damping[0], frictionloss[0]),
                             ("right", "phi_r", damping[1], frictionloss[1])):
        edits.append((f'<joint name="{name}" type="hinge" axis="0 1 0"/>',
                      f'<joint name="{name}" type="hinge" axis="0 1 0" damping="{b!r}" '
                      f'frictionloss="{c!r}"/>'))
        if lag > 0:
            edits.append((f'<motor name="tau_{side[0]}" joint="{name}"/>',
                          f'<general name="tau_{side[0]}" joint="{name}" dyntype="filter" '
                          f'dynprm="{lag!r}"/>'))
    for old, new in edits:
        if xml.count(old) != 1:  # the plant's MJCF changed: this must follow it
            raise RuntimeError(f"the MuJoCo plant's MJCF has no single {old!r}")
        xml = xml.replace(old, new)
    return xml


def mujoco_log(scenario: Scenario, plan: np.ndarray, *, r_left: float | None = None,
               r_right: float | None = None, damping: tuple = (0.0, 0.0),
               frictionloss: tuple = (0.0, 0.0), lag: float = 0.0, seed: int = 0
               ) -> RobotLog:
    """The log of the scenario's plant in MuJoCo driven by the torque ``plan``.

    The robot starts at rest at the origin; each plan row's torque is held to the next
    row's time (the last row is the end).  Counts are the wheel angles floored to
    ``sensors.encoder_ticks``; the pose is the true one with white Gaussian noise of
    ``sensors.q_noise`` (seeded by ``seed``).

    Parameters
    ----------
    scenario : Scenario
        The plant (``[plant]``: m, I, R, r, d, I_w, m_w, friction, timestep) and the
        sensors.
    plan : (n, 3) array
        Rows [t, tau_l, tau_r] [s, N m, N m], t increasing from 0.
    r_left, r_right : float or None
        The wheels' radii [m] (None: the plant's r).
    damping, frictionloss, lag
        Viscous [N m s/rad] and Coulomb [N m] friction per wheel, actuator lag [s]
        (:func:`mujoco_xml`).
    seed : int
        Seed of the pose noise.

    Returns
    -------
    RobotLog
        n rows, the torque of each row that of the plan.
    """
    plant = scenario.plant_params
    r_left = plant.r if r_left is None else r_left
    r_right = plant.r if r_right is None else r_right
    xml = mujoco_xml(scenario, r_left, r_right, damping, frictionloss, lag)
    robot = MujocoPlant(plant, scenario.physics, xml=xml, radii=(r_left, r_right))
    robot.reset(np.zeros(3), np.zeros(2))
    plan = np.asarray(plan, dtype=float)
    states = [robot.state()]
    for k in range(len(plan) - 1):
        states.append(robot.advance(plan[k + 1, 0], plan[k, 1:3], np.zeros(2))[-1])
    states = np.array(states)
    ticks = scenario.sensors.encoder_ticks
    counts = np.floor(states[:, 6:8] * ticks / (2 * math.pi))
    noise = np.random.default_rng(seed).standard_normal((len(plan), 3))
    pose = states[:, 1:4] + noise * np.asarray(scenario.sensors.q_noise)
    return RobotLog(t=plan[:, 0].copy(), tau=plan[:, 1:3].copy(), counts=counts, pose=pose)

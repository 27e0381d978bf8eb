"""The MuJoCo plant: an independent physics engine for the robot of a scenario's
``[plant]`` (``engine = "mujoco"``, the optional extra ``mujoco``).

The robot is built in code as MJCF (:func:`mjcf`), from the plant's m, I, R, r, d and
:class:`dcl_sym.sim.physics.PlantPhysics`:

- a chassis on slides along the world x, y and z axes and a yaw hinge about the axle
  midpoint (the posture q = [x, y, theta] is that of the axle midpoint, theta the hinge
  angle: continuous); pitch and roll are held, as the planar model assumes (the paper's
  torques react on the chassis: with a free body the 3 kg robot would pitch over its
  axle);
- its mass m - 2 m_w with the mass centre d m / (m - 2 m_w) ahead of the axle, so that
  the whole robot has mass m, mass centre d and yaw inertia I about the axle midpoint;
- two wheels at +-R (left at +y) on hinges about the axle, positive forward, of radius
  r, or each its own (``[plant] r_left, r_right``: each hub raised or lowered so that
  it rests on the ground, the axle kept level as the planar model has it), of mass m_w
  and spin inertia I_w (a thin disc: I_w / 2 about a diameter; both raised to
  :data:`dcl_sym.sim.physics.WHEEL_FLOOR`, taken from the chassis), each touching the
  ground at one point (a sphere of the wheel's radius: a cylinder's rim would touch at
  two points and scrub in a turn), with Coulomb friction ``friction``;
- a frictionless caster (a sphere of 2 cm, 0.3 m ahead of the axle) that carries part of
  the weight;
- the controller's torques [tau_l, tau_r] as motors on the wheel hinges, the
  disturbance tau_d as joint torques opposing them (M_bar nu_dot + V_bar nu + tau_d =
  tau, eq. (4)).

Integration: MuJoCo's RK4 (:data:`INTEGRATOR`) with an elliptic friction cone, the
friction made hard (``impratio``) and the no-slip solver (``noslip_iterations``) so
that a wheel that friction can hold does not creep; each controller sample interval is
split into equal steps of at most ``timestep`` (0.1 ms by default;
docs/guide/mujoco.md gives the halving test).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.params import RobotParams
from ..errors import SimulationError
from .physics import PlantPhysics, chassis_yaw_inertia, wheel_inertials

__all__ = ["CASTER", "INTEGRATOR", "MujocoPlant", "mjcf"]

#: A state component beyond this magnitude counts as diverged.
DIVERGED_LIMIT = 1e8
#: MuJoCo's integrator for the plant.
INTEGRATOR = "RK4"
#: The contacts' time constant [s] (MuJoCo's solref; critically damped, impedance 0.99
#: to 0.999): stiff, so that the ground sinks in by about 1e-8 m and a wheel that
#: friction holds creeps at about 1e-7 m/s (at 0.02 s, MuJoCo's default, the wheels
#: would roll on a radius 0.1 mm short and the axle drift sideways at 1 cm/s).  It needs
#: steps of at most a half of it.
SOLREF = 5e-4
#: The caster: (distance ahead of the axle [m], radius [m]).
CASTER = (0.3, 0.02)

_TEMPLATE = """<mujoco model="dcl_robot">
  <option timestep="{timestep!r}" integrator="{integrator}" cone="elliptic" impratio="100"
          noslip_iterations="50" gravity="0 0 -9.81"/>
  <default>
    <geom solref="{solref!r} 1" solimp="0.99 0.999 0.001"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" condim="1" friction="0 0 0"/>
    <body name="chassis" pos="0 0 {r!r}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="theta" type="hinge" axis="0 0 1"/>
      <inertial pos="{offset!r} 0 0" mass="{chassis_mass!r}"
                diaginertia="{chassis_yaw!r} {chassis_yaw!r} {chassis_yaw!r}"/>
      <geom name="caster" type="sphere" size="{caster_radius!r}"
            pos="{caster_x!r} 0 {caster_z!r}" condim="1" friction="0 0 0"/>
      <body name="wheel_left" pos="0 {R!r} {z_left!r}">
        <joint name="phi_l" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{m_w!r}" diaginertia="{I_diam!r} {I_w!r} {I_diam!r}"/>
        <geom name="wheel_left" type="sphere" size="{r_left!r}" condim="3"
              friction="{friction!r} 0 0" contype="1" conaffinity="1"/>
      </body>
      <body name="wheel_right" pos="0 {minus_R!r} {z_right!r}">
        <joint name="phi_r" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="{m_w!r}" diaginertia="{I_diam!r} {I_w!r} {I_diam!r}"/>
        <geom name="wheel_right" type="sphere" size="{r_right!r}" condim="3"
              friction="{friction!r} 0 0" contype="1" conaffinity="1"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="chassis" body2="wheel_left"/>
    <exclude body1="chassis" body2="wheel_right"/>
    <exclude body1="wheel_left" body2="wheel_right"/>
  </contact>
  <actuator>
    <motor name="tau_l" joint="phi_l"/>
    <motor name="tau_r" joint="phi_r"/>
  </actuator>
</mujoco>
"""


def mjcf(plant: RobotParams, physics: PlantPhysics,
         radii: tuple[float, float] | None = None) -> str:
    """The MJCF of the robot ``plant`` (m, I, R, r, d) with ``physics`` (wheels,
    friction, timestep) and each wheel's radius ``radii`` (left, right) [m] (None: both
    r), as described in the module docstring."""
    m_w, I_w = wheel_inertials(physics)
    chassis_mass = plant.m - 2 * m_w
    r_left, r_right = radii or (plant.r, plant.r)
    return _TEMPLATE.format(
        timestep=physics.timestep, integrator=INTEGRATOR, solref=SOLREF, r=plant.r, R=plant.R,
        minus_R=-plant.R, r_left=r_left, r_right=r_right, z_left=r_left - plant.r,
        z_right=r_right - plant.r, offset=plant.d * plant.m / chassis_mass,
        chassis_mass=chassis_mass, chassis_yaw=chassis_yaw_inertia(plant, physics),
        caster_radius=CASTER[1], caster_x=CASTER[0], caster_z=CASTER[1] - plant.r,
        m_w=m_w, I_w=I_w, I_diam=I_w / 2, friction=physics.friction)


class MujocoPlant:
    """The MuJoCo robot of :func:`mjcf`, stepped with the torque held.

    Parameters
    ----------
    plant : RobotParams
        The simulated robot (m, I, R, r, d).
    physics : PlantPhysics
        Wheels, friction, largest step.
    xml : str, optional
        The MJCF to load instead of :func:`mjcf` (tests: a robot built wrongly on
        purpose).
    radii : (2,) floats, optional
        Each wheel's radius (left, right) [m] (None: both the plant's r).
    """

    def __init__(self, plant: RobotParams, physics: PlantPhysics, xml: str | None = None,
                 radii: tuple[float, float] | None = None) -> None:
        import mujoco  # the optional extra

        self._mujoco = mujoco
        self.plant, self.physics = plant, physics
        self.radii = np.array(radii or (plant.r, plant.r), dtype=float)
        self.model = mujoco.MjModel.from_xml_string(xml or mjcf(plant, physics, radii))
        self.data = mujoco.MjData(self.model)
        joint = {name: self.model.joint(name) for name in ("x", "y", "z", "theta", "phi_l",
                                                            "phi_r")}
        self._qpos = {n: int(j.qposadr[0]) for n, j in joint.items()}
        self._dof = {n: int(j.dofadr[0]) for n, j in joint.items()}
        self._wheels = [self._dof["phi_l"], self._dof["phi_r"]]

    def reset(self, q: np.ndarray, nu: np.ndarray, t: float = 0.0) -> None:
        """Put the robot at posture q [m, m, rad] with velocity nu [m/s, rad/s], the
        wheels rolling without slip at angle 0, resting on the ground, at time t [s]."""
        mujoco, data = self._mujoco, self.data
        mujoco.mj_resetData(self.model, data)
        v, omega = nu
        rates = self.wheel_rates(v, omega)
        for name, value in (("x", q[0]), ("y", q[1]), ("theta", q[2])):
            data.qpos[self._qpos[name]] = value
        for name, value in (("x", v * math.cos(q[2])), ("y", v * math.sin(q[2])),
                            ("theta", omega), ("phi_l", rates[0]), ("phi_r", rates[1])):
            data.qvel[self._dof[name]] = value
        data.qpos[self._qpos["z"]] = self._resting_height()
        data.time = t
        mujoco.mj_forward(self.model, data)

    def _resting_height(self) -> float:
        """The chassis z slide at which the robot's weight rests on the contacts (found
        by settling the robot once, 0.5 s, with every other joint held): starting there,
        the contacts do not bounce the chassis at t = 0."""
        mujoco, model = self._mujoco, self.model
        data = mujoco.MjData(model)
        z = self._dof["z"]
        for _ in range(math.ceil(0.5 / model.opt.timestep)):
            data.qvel[:z], data.qvel[z + 1:] = 0, 0
            mujoco.mj_step(model, data)
        return float(data.qpos[self._qpos["z"]])

    def wheel_rates(self, v: float, omega: float) -> np.ndarray:
        """phi_dot [rad/s] of the wheels rolling without slip at nu = [v, omega]."""
        R = self.plant.R
        return np.array([v - R * omega, v + R * omega]) / self.radii

    def advance(self, t_end: float, tau: np.ndarray, tau_d: np.ndarray) -> np.ndarray:
        """Step the robot to time ``t_end`` [s] with tau and tau_d [N m] held, in equal
        steps of at most ``timestep``; returns the state after each step (see
        :meth:`state`; its times exact fractions of the interval, t_end the last), shape
        (n_steps, 11)."""
        mujoco, model, data = self._mujoco, self.model, self.data
        start = data.time
        n = max(1, math.ceil((t_end - start) / self.physics.timestep * (1 - 1e-12)))
        model.opt.timestep = (t_end - start) / n
        data.ctrl[:] = tau
        data.qfrc_applied[self._wheels] = -np.asarray(tau_d)
        out = np.empty((n, 11))
        for k in range(n):
            mujoco.mj_step(model, data)
            data.time = t_end if k == n - 1 else start + (t_end - start) * (k + 1) / n
            out[k] = self.state()
        unstable = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        if unstable or not np.all(np.abs(out) < DIVERGED_LIMIT):
            raise SimulationError(
                f"the MuJoCo plant diverged at t = {out[-1, 0] if not unstable else data.time:.6g}"
                " s (accelerations not finite); nothing was written (wheels that slip may "
                "need other gains, a torque limit or more friction: `plant.friction`)")
        return out

    def state(self) -> np.ndarray:
        """[t, x, y, theta, v, omega, phi_l, phi_r, slip_l, slip_r, slip_lateral]: time
        [s], the axle midpoint's posture [m, m, rad] and velocity [m/s, rad/s], the
        wheel angles [rad], each wheel's slip (rim speed r_i phi_dot_i less the ground speed
        of its hub along the heading, v -+ R omega) [m/s] and the axle midpoint's
        sideways speed [m/s] (0 without slip)."""
        qpos, qvel = self.data.qpos, self.data.qvel
        theta = qpos[self._qpos["theta"]]
        x_dot, y_dot = qvel[self._dof["x"]], qvel[self._dof["y"]]
        c, s = math.cos(theta), math.sin(theta)
        v, omega = c * x_dot + s * y_dot, qvel[self._dof["theta"]]
        rim = self.radii * qvel[self._wheels]
        hub = np.array([v - self.plant.R * omega, v + self.plant.R * omega])
        return np.array([self.data.time, qpos[self._qpos["x"]], qpos[self._qpos["y"]], theta,
                         v, omega, qpos[self._qpos["phi_l"]], qpos[self._qpos["phi_r"]],
                         *(rim - hub), -s * x_dot + c * y_dot])

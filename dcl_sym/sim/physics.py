"""How the simulated robot is simulated: the ``[plant]`` keys beyond the robot's own
(:class:`PlantPhysics`).

``engine = "model"`` (the default) integrates the toolkit's model, eqs (1)-(4), with
the compiled stepping loop; ``"mujoco"`` steps an independent physics engine, a MuJoCo
robot built from the scenario (:mod:`dcl_sym.sim.mujoco_plant`): rigid bodies, wheels on
hinges touching the ground at one point each, a frictionless caster, Coulomb friction.
Both take the wheels' spin inertia ``I_w``; the rest is MuJoCo's alone.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, fields

from ..core.params import RobotParams
from ..errors import ScenarioError

__all__ = ["ENGINES", "WHEEL_FLOOR", "PlantPhysics", "chassis_yaw_inertia", "require_mujoco",
           "wheel_inertials"]

#: ``[plant] engine``: the toolkit's model, or the MuJoCo robot.
ENGINES = ("model", "mujoco")


def require_mujoco() -> None:
    """Raise a one-line :class:`ScenarioError` naming the extra if MuJoCo is missing."""
    if importlib.util.find_spec("mujoco") is None:
        raise ScenarioError("`plant.engine` = \"mujoco\" needs the optional extra `mujoco`, "
                            "which is not installed: pip install 'dcl_sym[mujoco]'")


@dataclass(frozen=True)
class PlantPhysics:
    """The simulated robot's physics beyond :class:`dcl_sym.core.params.RobotParams`.

    Parameters
    ----------
    engine : {"model", "mujoco"}
        What is simulated: the toolkit's model, or the MuJoCo robot (needs a sampled
        controller, ``simulation.controller_rate > 0``, and the extra ``mujoco``).
    I_w : float
        Spin inertia of each wheel about its axle [kg m^2], >= 0 (both engines; 0: the
        paper's massless wheels).  ``m`` and ``I`` of the robot are totals, the wheels
        included.
    m_w : float
        Mass of each wheel [kg], >= 0, part of ``m`` (MuJoCo only: it moves weight from
        the chassis to the wheels; the model's m, I and d already hold it).
    friction : float
        Coefficient of friction between the wheels and the ground, > 0 (MuJoCo only).
        The default, 100, is the model's idealization (wheels that roll without
        slipping whatever the torque: the paper's transient asks for over 400 N of
        traction from a wheel loaded with about 7 N); a rubber tyre has about 0.8.
    timestep : float
        The largest MuJoCo step [s], > 0; each controller sample interval is split
        into equal steps no longer than it (MuJoCo only).
    """

    engine: str = "model"
    I_w: float = 0.0        # kg m^2
    m_w: float = 0.0        # kg
    friction: float = 100.0  # 1
    timestep: float = 1e-4  # s

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ScenarioError(f"`plant.engine` must be one of "
                                f"{', '.join(map(repr, ENGINES))}, got {self.engine!r}")
        for f in fields(self):
            if f.name == "engine":
                continue
            value = getattr(self, f.name)
            positive = f.name in ("friction", "timestep")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and (value > 0 if positive else value >= 0)):
                raise ScenarioError(f"`plant.{f.name}` must be a finite number "
                                    f"{'> 0' if positive else '>= 0'}, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        if self.engine == "mujoco":
            require_mujoco()

    def check(self, plant: RobotParams) -> None:
        """The wheels must leave the chassis a positive mass and yaw inertia: the
        robot's m and I [kg, kg m^2] are totals."""
        if self.engine != "mujoco":
            return
        chassis_mass = plant.m - 2 * self.m_w
        if not chassis_mass > 0:
            raise ScenarioError(f"`plant.m_w` must leave the chassis a mass > 0: 2 m_w < m "
                                f"= {plant.m:g} kg, got m_w = {self.m_w:g} kg")
        if not chassis_yaw_inertia(plant, self) > 0:
            raise ScenarioError(
                f"the wheels (m_w = {self.m_w:g} kg at R = {plant.R:g} m, I_w = "
                f"{self.I_w:g} kg m^2) and the offset mass centre must leave the chassis a "
                f"yaw inertia > 0 within `plant.I` = {plant.I:g} kg m^2: raise I or lower "
                "m_w, I_w")


#: The least wheel mass [kg] and spin inertia [kg m^2] MuJoCo is given: a body on a
#: joint needs some; the chassis gives up the same, so the totals stay exact.
WHEEL_FLOOR = (1e-3, 1e-6)


def wheel_inertials(physics: PlantPhysics) -> tuple[float, float]:
    """(mass [kg], spin inertia [kg m^2]) of each wheel as MuJoCo has it: the
    scenario's, raised to :data:`WHEEL_FLOOR`."""
    return max(physics.m_w, WHEEL_FLOOR[0]), max(physics.I_w, WHEEL_FLOOR[1])


def chassis_yaw_inertia(plant: RobotParams, physics: PlantPhysics) -> float:
    """The chassis's yaw inertia about its own mass centre [kg m^2]: I about the axle
    midpoint less the wheels' (each m_w R^2 + I_w / 2, a thin disc about a diameter)
    and less the chassis mass at its offset d m / (m - 2 m_w)."""
    m_w, I_w = wheel_inertials(physics)
    chassis_mass = plant.m - 2 * m_w
    offset = plant.d * plant.m / chassis_mass
    return plant.I - 2 * (m_w * plant.R**2 + I_w / 2) - chassis_mass * offset**2

"""Each wheel's radius (``[plant]`` and ``[robot]`` keys ``r_left``, ``r_right``), the
plant stage's per-wheel geometry.

By default both wheels have the robot's ``r``.  On the plant ([plant]) unequal radii
change the force each wheel's torque (the actuator's and the disturbance's) puts on the
ground, tau / r_i, and with spinning wheels (``I_w > 0``) the inertia: the compiled
loop steps the model's plant of each wheel's radius (``dcl_plant_sys_wheels_<reference>``,
:mod:`dcl_sym.core.model` with ``radii``), MuJoCo builds each wheel with its radius, and
the encoders count each wheel's own turn.  On the robot ([robot], the controller's
model) they are the radii the odometry converts each wheel's counted turn with.  Equal
radii step the plant of the single ``r``: today's results bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import ScenarioError

__all__ = ["WHEEL_KEYS", "Wheels"]

#: The keys of [plant] and [robot] that are per-wheel radii.
WHEEL_KEYS = ("r_left", "r_right")


@dataclass(frozen=True)
class Wheels:
    """Each wheel's radius [m]: a number > 0, or None for the robot's ``r``.

    Parameters
    ----------
    r_left, r_right : float or None
        The left and right wheel's radius [m] (None: ``r``).

    Examples
    --------
    >>> from dcl_sym import Wheels
    >>> Wheels(r_left=0.306).radii(0.3)
    (0.306, 0.3)
    """

    r_left: float | None = None
    r_right: float | None = None

    def __post_init__(self) -> None:
        for name in WHEEL_KEYS:
            value: Any = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise ScenarioError(f"`{name}` must be a wheel radius > 0 [m], got {value!r}")
            object.__setattr__(self, name, float(value))

    def radii(self, r: float) -> tuple[float, float]:
        """(left, right) radii [m] for a robot of wheel radius ``r`` [m]."""
        return (r if self.r_left is None else self.r_left,
                r if self.r_right is None else self.r_right)

    def equal(self, r: float) -> bool:
        """True if both wheels have the radius ``r`` [m]."""
        return self.radii(r) == (r, r)

    def given(self) -> dict[str, float]:
        """The radii set (for a scenario's TOML)."""
        return {name: getattr(self, name) for name in WHEEL_KEYS
                if getattr(self, name) is not None}

"""Frozen, validated parameters of the robot (the plant), and the field check every
parameter dataclass uses (the robot's and each controller's gains).

Defaults are the paper's §5 values; the inertia ``I`` is not printed in the paper and
defaults to 0.1 kg·m² (a documented assumption, see docs/guide/assumptions.md).  Every condition the
theorems need is checked in ``__post_init__``; a violation raises a :class:`ValueError`
naming the field, the condition, the theorem and the value (a
:class:`~dcl_sym.errors.ParameterError`, or :class:`~dcl_sym.errors.ParameterTypeError`
for a value that is not a real number).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ParameterError, ParameterTypeError

__all__ = ["ROBOT_NAMES", "RobotParams", "check_fields"]


def check_fields(obj: object, positive: dict[str, str]) -> None:
    """Validate every field of a parameter dataclass: a finite real number, and > 0
    where ``positive`` maps its name to what needs it (a theorem, or physics)."""
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ParameterTypeError(f"`{f.name}` must be a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"`{f.name}` must be finite, got {value}")
        if f.name in positive and not value > 0:
            raise ParameterError(f"`{f.name}` must be > 0 ({positive[f.name]}), got {value}")
        object.__setattr__(obj, f.name, value)


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the differential-drive robot, eqs (1)-(4).

    Parameters
    ----------
    m : float
        Mass [kg].
    I : float
        Moment of inertia about the axle midpoint [kg·m²] (not printed in the paper).
    R : float
        Half of the wheel track, axle midpoint to a wheel [m].
    r : float
        Wheel radius [m].
    d : float
        Offset of the mass centre ahead of the axle midpoint [m]; ``d = 0`` is the
        paper's stated assumption, ``d = 0.1`` its printed value.  Any real value is a
        valid robot; the inner-loop theorems as printed need ``d = 0``.

    Examples
    --------
    >>> from dcl_sym import RobotParams
    >>> RobotParams()
    RobotParams(m=3.0, I=0.1, R=0.25, r=0.3, d=0.1)
    >>> RobotParams(m=0)
    Traceback (most recent call last):
    ...
    dcl_sym.errors.ParameterError: `m` must be > 0 (physics: mass), got 0.0
    """

    m: float = 3.0  # kg
    I: float = 0.1  # kg m^2
    R: float = 0.25  # m
    r: float = 0.3  # m
    d: float = 0.1  # m

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "m": "physics: mass",
                "I": "physics: inertia",
                "R": "physics: half track",
                "r": "physics: wheel radius",
            },
        )


#: The robot model's part of every parameter vector, in order.
ROBOT_NAMES: tuple[str, ...] = tuple(f.name for f in fields(RobotParams))

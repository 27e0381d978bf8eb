"""The actuator stage of the sample chain (``[actuators]``): the torque each wheel gets
from the command the controller step holds over a sample interval.

The rule is C, ``dcl_sym/codegen/csrc/dcl_actuators.c`` (saturation to ``tau_max``, a
deadband, a rate limit of the set point, a first-order lag taken exactly over the
interval), compiled into the simulation library: the compiled sampled loop calls it in
C, a loop stepped from Python (MuJoCo's) through :class:`ActuatorModel`.  The defaults
(no deadband, lag or rate limit) apply the command saturated, bit for bit.  In a
continuous-time run the torque limit acts through the closed loop's own saturation
(:func:`dcl_sym.controllers.closed_loop.applied_torque`); the other keys need a sampled
controller.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..codegen.build import load_library
from ..errors import ScenarioError
from ..runtime.compiled import check_layout

__all__ = ["ActuatorModel", "Actuators", "actuator_state"]

_D = ctypes.c_double


@dataclass(frozen=True)
class Actuators:
    """The wheels' actuators beyond the torque limit (``[actuators]`` ``lag``,
    ``deadband``, ``rate_max``; ``tau_max`` is :attr:`dcl_sym.Scenario.tau_max`).  The
    defaults are ideal.

    Parameters
    ----------
    lag : float
        Time constant of each actuator's first-order lag [s], >= 0 (0: none).
    deadband : float
        Dead zone of the command [N m], >= 0: a command within +-deadband gives no
        torque, one beyond it the command less the deadband (0: none).
    rate_max : float
        The largest rate of the set point [N m/s], > 0 (inf: no limit).

    Examples
    --------
    >>> from dcl_sym import Actuators
    >>> Actuators().ideal, Actuators(lag=0.004).ideal
    (True, False)
    """

    lag: float = 0.0
    deadband: float = 0.0
    rate_max: float = math.inf

    def __post_init__(self) -> None:
        for name, unit in (("lag", "s"), ("deadband", "N m")):
            value = _number(f"actuators.{name}", getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ScenarioError(f"`actuators.{name}` must be finite and >= 0 [{unit}] "
                                    f"(0: none), got {value}")
            object.__setattr__(self, name, value)
        rate = _number("actuators.rate_max", self.rate_max)
        if not rate > 0:
            raise ScenarioError(f"`actuators.rate_max` must be > 0 [N m/s] (inf: no limit), "
                                f"got {rate}")
        object.__setattr__(self, "rate_max", rate)

    @property
    def ideal(self) -> bool:
        """True if the actuators apply the (saturated) command itself."""
        return self == Actuators()

    def describe(self) -> str:
        """The settings that make them non-ideal, as ``actuators.key = value``."""
        default = Actuators()
        return ", ".join(f"`actuators.{f.name}` = {getattr(self, f.name):g}"
                         for f in fields(self) if getattr(self, f.name) != getattr(default,
                                                                                   f.name))


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ScenarioError(f"`{name}` must be a number, got {value!r}")
    return float(value)


class _ActuatorState(ctypes.Structure):
    """``dcl_actuators`` of ``dcl_actuators.h`` (:func:`check_layout` checks its fields)."""

    _fields_ = [("tau_max", _D * 2), ("deadband", _D), ("lag", _D), ("rate_max", _D),
                ("set", _D * 2), ("out", _D * 2)]


def actuator_state(tau_max, actuators: Actuators) -> _ActuatorState:
    """The C stage's state at rest (no torque) for the limits ``tau_max`` [N m] (2)."""
    return _ActuatorState(tau_max=(_D * 2)(*tau_max), deadband=actuators.deadband,
                          lag=actuators.lag, rate_max=actuators.rate_max)


class ActuatorModel:
    """The actuator stage for a loop stepped from Python: :meth:`apply` at each sample.

    Parameters
    ----------
    tau_max : (2,) floats
        Each wheel's torque limit [N m] (inf: none).
    actuators : Actuators
        Deadband, lag and rate limit.
    library : path
        A compiled simulation library (it holds the stage's C).
    """

    def __init__(self, tau_max, actuators: Actuators, library: str | Path) -> None:
        lib = load_library(library)
        check_layout(lib, "dcl_actuators", _ActuatorState)
        self.state = actuator_state(tau_max, actuators)
        self._apply = lib.dcl_actuators_apply
        self._apply.restype = None

    def apply(self, dt: float, h: float, command: np.ndarray) -> np.ndarray:
        """The torque applied [N m] (2) over the interval of length ``h`` [s] that starts
        ``dt`` [s] after the last one began (0 at the first), under ``command`` [N m]."""
        command = np.ascontiguousarray(command, dtype=float)
        applied = np.zeros(2)
        self._apply(ctypes.byref(self.state), _D(dt), _D(h),
                    ctypes.c_void_p(command.ctypes.data), ctypes.c_void_p(applied.ctypes.data))
        return applied

"""The units of every named quantity the generated code documents, in one table: the
generated README (:mod:`dcl_sym.codegen.library`) and the firmware headers and README
(:mod:`dcl_sym.codegen.firmware`) take their units from :func:`unit_table` only.

A controller's state entries have the units its descriptor gives them
(:attr:`dcl_sym.controllers.Controller.state`).  The names every controller shares
have theirs in :data:`SHARED_UNITS`: the plant's state (``PLANT_STATE_NAMES`` of
:mod:`dcl_sym.controllers.closed_loop`: the measured posture and velocity, the
reference heading), the reference sample and signals (``REF_NAMES``, and
``SIGNAL_NAMES`` of :mod:`dcl_sym.core.reference`), the robot's parameters
(:class:`dcl_sym.core.params.RobotParams`) and the plant's (``PLANT_PARAM_NAMES``).
A gain has no unit here: its descriptor gives none.
"""

from __future__ import annotations

from ..controllers import CONTROLLERS

__all__ = ["SHARED_UNITS", "unit_table"]

#: Units of the names shared by every controller (SI).
SHARED_UNITS: dict[str, str] = {
    # measured posture and velocity, and the reference heading (the plant's state)
    "x": "m", "y": "m", "theta": "rad", "v": "m/s", "omega": "rad/s", "theta_r": "rad",
    # the reference sample and signals
    "x_r": "m", "y_r": "m", "v_r": "m/s", "omega_r": "rad/s", "v_r_dot": "m/s^2",
    "omega_r_dot": "rad/s^2", "v_r_ddot": "m/s^3", "omega_r_ddot": "rad/s^3",
    "theta_r0": "rad",
    # the robot (RobotParams), the plant's wheel spin inertia and torque limit per wheel
    "m": "kg", "I": "kg m^2", "R": "m", "r": "m", "d": "m", "I_w": "kg m^2",
    "tau_max_l": "N m", "tau_max_r": "N m", "r_left": "m", "r_right": "m",
}


def unit_table() -> dict[str, str]:
    """Name -> unit of every named quantity: :data:`SHARED_UNITS` and the state entries
    of every controller of :data:`dcl_sym.controllers.CONTROLLERS`, as its descriptor
    gives them (read at each call, so a controller registered later is included).

    Raises
    ------
    ValueError
        A name that would get two units (a state entry named as a shared quantity, or
        as another controller's entry, with another unit).
    """
    table = dict(SHARED_UNITS)
    for controller in CONTROLLERS.values():
        for name, unit in controller.state:
            if table.setdefault(name, unit) != unit:
                raise ValueError(
                    f"controller `{controller.name}`: state entry `{name}` must have the "
                    f"unit it has elsewhere, [{table[name]}], got [{unit}]; give the entry "
                    "another name")
    return table

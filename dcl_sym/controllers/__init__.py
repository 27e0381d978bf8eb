"""The controllers: one module each, a :class:`Controller` descriptor per entry, and the
registry :data:`CONTROLLERS` (name -> descriptor), on the model of
:data:`dcl_sym.core.reference.REFERENCES`.

Adding a controller is one module (its gains dataclass, its laws in error coordinates
and its claims, see :mod:`dcl_sym.controllers.base`), one line below, and its tests.
"""

from __future__ import annotations

from ..errors import ParameterError
from .base import ROBOT_NAMES, Controller, Laws
from .deluca import DELUCA_CT
from .kanayama import KANAYAMA_CT
from .kanayama_pi import KANAYAMA_PI
from .paper import PAPER, PAPER_PRINTED
from .paper.robust import PAPER_ROBUST
from .paper.robust_i import PAPER_ROBUST_I

__all__ = ["CONTROLLERS", "ROBOT_NAMES", "Controller", "Laws", "controller"]

#: Every controller, by name.
CONTROLLERS: dict[str, Controller] = {
    c.name: c for c in (PAPER, PAPER_PRINTED, KANAYAMA_CT, DELUCA_CT, KANAYAMA_PI, PAPER_ROBUST,
                          PAPER_ROBUST_I)
}


def controller(name: str) -> Controller:
    """The controller of that name; an unknown name lists the known ones."""
    if name not in CONTROLLERS:
        raise ParameterError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]

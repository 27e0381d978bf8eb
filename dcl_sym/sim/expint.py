"""The exponential method ``"lawson5"`` of a continuous-time run: the closed loop's fast
block (nu, int_e, tau_hat_d) has the constant linear part A of
:func:`dcl_sym.controllers.inner_loop.fast_matrix`, which the Lawson Dormand-Prince 5(4)
loop (:class:`dcl_sym.runtime.expint.LawsonIntegrator`) takes exactly, so that its step
is set by the rest: the outer loop, the tanh's remainder, the disturbance switches.

The scenario has been checked for the structure (:meth:`Scenario._check_method`): the
paper's controller, a plant equal to its model, no torque limit, continuous time.
"""

from __future__ import annotations

from weakref import WeakKeyDictionary

import numpy as np

from ..controllers.inner_loop import fast_matrix
from ..runtime.compiled import Integrator
from ..runtime.expint import LawsonIntegrator

__all__ = ["FAST_BLOCK", "lawson_loop"]

#: Where the fast block (nu, int_e, tau_hat_d) starts in the closed-loop state.
FAST_BLOCK = 3

_LOOPS: WeakKeyDictionary[Integrator, LawsonIntegrator] = WeakKeyDictionary()


def lawson_loop(loop: Integrator, p: np.ndarray) -> LawsonIntegrator:
    """The exponential loop around the system function of ``loop`` (one per loop, so
    one per simulator and thread), its linear part that of the parameters ``p``."""
    if loop not in _LOOPS:
        _LOOPS[loop] = LawsonIntegrator(loop.system, loop.seg_arg)
    lawson = _LOOPS[loop]
    lawson.set_linear_part(FAST_BLOCK, np.array(fast_matrix()(p)))
    return lawson

"""The exponential method ``"lawson5"`` of a continuous-time run.

The run is integrated in w = (q, z, theta_r), z = (S, int_e, tau_hat_d)
(:func:`dcl_sym.controllers.inner_loop.z_system`), where the inner loop is z_dot = L z +
B tau_d - sigma1 tanh(kappa S) with L constant: the Lawson Dormand-Prince 5(4) loop
(:class:`dcl_sym.runtime.expint.LawsonIntegrator`) takes L exactly, and what is left
(the tanh, the disturbance, the posture's rate) sets the step.  The loop returns the
run in the closed loop's own state X (the system's second output [X, y] at the step ends
and the record, X alone at the dense samples inside a step, whose y is not written, as
the other methods leave it), so the simulator sees a solution like the other methods'.

The scenario has been checked for the structure (:meth:`Scenario._check_method`): the
paper's controller, a plant equal to its model, no torque limit, continuous time.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from weakref import WeakKeyDictionary

import numpy as np

from ..codegen.build import SIMULATION_SOURCES, compile_library
from ..codegen.library import generated_library
from ..controllers import CONTROLLERS
from ..controllers.inner_loop import inner_loop_matrices, z_of_state, z_system
from ..core.reference import REFERENCES
from ..runtime.compiled import CompiledFunction, Integrator, Solution
from ..runtime.expint import LawsonIntegrator

__all__ = ["Z_BLOCK", "ZLoop", "lawson_loop"]

#: Where z = (S, int_e, tau_hat_d) lies in w (and int_e, tau_hat_d in X).
Z_BLOCK = slice(3, 9)


@cache
def _library(reference: str, controller: str):
    return generated_library(f"dcl_zsys_{reference}_{controller}",
                             z_system(REFERENCES[reference], CONTROLLERS[controller]))


class ZLoop:
    """The ``lawson5`` loop of the closed loop of ``reference`` under ``controller``
    ("paper"), compiled into ``cache_dir``; :meth:`run` takes and gives X."""

    def __init__(self, reference: str, controller: str, cache_dir) -> None:
        lib = _library(reference, controller)
        path = compile_library(lib, cache_dir, extra_sources=SIMULATION_SOURCES)
        self.system = CompiledFunction(path, lib.functions[0])
        self.outputs = CompiledFunction(path, lib.functions[1])
        self._loop = LawsonIntegrator(self.system, seg_arg=2, outputs=self.outputs,
                                      dense_outputs=CompiledFunction(path, lib.functions[2]))
        self._z = z_of_state(REFERENCES[reference], CONTROLLERS[controller])
        self._L: tuple[bytes, np.ndarray] | None = None  # (p, L) of the last run
        self.nx = self._loop.nx

    def run(self, x0: np.ndarray, breaks, seg_u, fixed: dict, **options) -> Solution:
        """:meth:`Integrator.run` from the closed-loop state ``x0`` with ``fixed`` = {3:
        p, 4: p_plant}; the solution and the record in X, with their outputs y."""
        p = fixed[3]
        self._loop.set_linear_part(Z_BLOCK.start, self._linear_part(p))
        w0 = np.array(x0, dtype=float)
        w0[Z_BLOCK] = np.array(self._z(breaks[0], x0, p)).ravel()
        sol = self._loop.run(w0, breaks, seg_u, fixed, **{**options, "method": "lawson5"})
        n = self.nx
        (Xy_end,) = self.outputs(np.array([sol.t_reached]), sol.x_end,
                                 np.asarray(seg_u, dtype=float).reshape(-1, 2)[-1],
                                 *fixed.values())
        return replace(sol, x=sol.y[:, :n], y=sol.y[:, n:], x_rec=sol.y_rec[:, :n],
                       y_rec=sol.y_rec[:, n:], x_end=Xy_end.ravel()[:n])

    def _linear_part(self, p: np.ndarray) -> np.ndarray:
        """L of the parameters ``p``, kept while p stays the same (a scenario's runs)."""
        key = np.asarray(p, dtype=float).tobytes()
        if self._L is None or self._L[0] != key:
            self._L = key, np.array(inner_loop_matrices()(p)[0])
        return self._L[1]


_LOOPS: WeakKeyDictionary[Integrator, ZLoop] = WeakKeyDictionary()


def lawson_loop(loop: Integrator, reference: str, controller: str) -> ZLoop:
    """The ``lawson5`` loop beside the closed-loop ``loop`` of a simulator (one per
    loop, so one per simulator and thread), compiled into the same cache."""
    if loop not in _LOOPS:
        _LOOPS[loop] = ZLoop(reference, controller, loop.system.library.parent)
    return _LOOPS[loop]

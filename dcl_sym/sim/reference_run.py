"""A tight reference solution for accuracy checks: the closed loop by CVODES."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ParameterError
from .limits import closed_loop, scenario_params
from .scenario import Scenario
from .simulator import initial_state
from .timeline import segments

__all__ = ["reference_run"]


def reference_run(scenario: Scenario, times: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """The closed loop integrated by CVODES (BDF, tolerance ``tol``) on the symbolic
    right-hand side, one integration per constant-disturbance segment; the state X at
    ``times`` (sorted, from 0), shape (len(times), len(X)).  Continuous-time
    controller, under the anti-windup rule when a torque limit is finite.

    Raises
    ------
    ParameterError
        ``times`` is not a sorted array of times in [0, T], or ``tol`` is not in (0, 1).
    """
    times = _checked_times(times, scenario.T)
    if not (isinstance(tol, float | int) and 0 < tol < 1):
        raise ParameterError(f"`tol` must be in (0, 1), got {tol!r}")
    rhs = closed_loop(scenario).rate()
    n_p = rhs.size1_in(3)
    t = ca.SX.sym("t")
    X = ca.SX.sym("X", rhs.size1_in(1))
    P = ca.SX.sym("P", 2 + n_p + rhs.size1_in(4))
    ode = rhs(t, X, P[0:2], P[2:2 + n_p], P[2 + n_p:])
    p, p_plant = scenario_params(scenario)
    breaks, tau_d = segments(scenario, 0.0, scenario.T)
    out = np.empty((len(times), rhs.size1_in(1)))
    state = initial_state(scenario)
    out[times == 0] = state
    for (a, b), u in zip(zip(breaks[:-1], breaks[1:], strict=True), tau_d, strict=True):
        inside = np.flatnonzero((times > a) & (times <= b))
        grid = [*times[inside]] if len(inside) and times[inside[-1]] == b else \
            [*times[inside], b]
        integrator = ca.integrator("ref", "cvodes", {"x": X, "t": t, "p": P, "ode": ode}, a,
                                   grid, {"abstol": tol, "reltol": tol, "max_num_steps": 10**7})
        sol = np.array(integrator(x0=state, p=np.concatenate([u, p, p_plant]))["xf"]).T
        out[inside] = sol[: len(inside)]
        state = sol[-1]
    return out


def _checked_times(times, T: float) -> np.ndarray:
    """``times`` as a 1-D float array, refused unless sorted and in [0, T]."""
    try:
        times = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"`times` must be numbers [s], got {times!r}") from None
    if times.ndim != 1 or not len(times) or not np.isfinite(times).all():
        raise ParameterError(f"`times` must be a 1-D array of finite times [s], got shape "
                             f"{times.shape}")
    if np.any(np.diff(times) < 0):
        k = int(np.argmax(np.diff(times) < 0))
        raise ParameterError(f"`times` must be sorted: times[{k + 1}] = {times[k + 1]:g} s "
                             f"comes before times[{k}] = {times[k]:g} s; sort them")
    if times[0] < 0 or times[-1] > T:
        raise ParameterError(f"`times` must lie in [0, T] = [0, {T:g}] s, got "
                             f"[{times[0]:g}, {times[-1]:g}] s")
    return times

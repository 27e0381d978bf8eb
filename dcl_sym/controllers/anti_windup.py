"""Anti-windup under per-wheel torque limits: what the rule is stated in, once, for
every part that applies it (the firmware step, :mod:`dcl_sym.codegen.firmware`, prints
:func:`excess_function` into its C).

**The excess over the limits.** Of a torque demand tau = [tau_l, tau_r] [N m] under the
limits tau_max (> 0, may be +inf), per wheel m_i = |tau_i| - tau_max_i (:func:`over`) and
in all

    E(tau) = sum_i max(m_i, 0)   [N m]                          (:func:`excess`),

zero exactly when both wheels are within their limits (always, with infinite limits).

**The rule: conditional integration.** The protected states (the controller's
integrators, :attr:`Controller.integrators`) stop integrating while a wheel is at its
limit and integrating them would raise the excess.  In the firmware step (sample time
dt): xc_adv = xc + dt xc_dot is the state advanced as without limits, xc_held the same
with the protected entries kept.  If E(tau(xc_adv)) > 0, the step holds when
E(tau(xc_held)) < E(tau(xc_adv)); if holding brings the torque within the limits
(E(tau(xc_held)) = 0), the protected entries advance by the largest fraction of the step
that keeps the torque within them.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["over", "excess", "excess_function"]


def over(tau: ca.SX, tau_max: ca.SX) -> ca.SX:
    """m = |tau| - tau_max per wheel [N m]: > 0 beyond the limit (-inf without one).

    Parameters
    ----------
    tau : casadi.SX, (2,)
        Torque demand [tau_l, tau_r] [N m].
    tau_max : casadi.SX, (2,)
        Limit per wheel [N m] (> 0, may be +inf).
    """
    return ca.fabs(tau) - tau_max


def excess(tau: ca.SX, tau_max: ca.SX) -> ca.SX:
    """The excess over the limits, E = sum_i max(|tau_i| - tau_max_i, 0) [N m], (1,):
    0 while both wheels are within their limits (arguments as :func:`over`)."""
    m = over(tau, tau_max)
    return ca.sum1(ca.if_else(m > 0, m, 0))


def excess_function() -> ca.Function:
    """:func:`excess` as the function the firmware prints into C:
    (tau, tau_max) -> excess."""
    tau, tau_max = ca.SX.sym("tau", 2), ca.SX.sym("tau_max", 2)
    return ca.Function("excess", [tau, tau_max], [excess(tau, tau_max)],
                       ["tau", "tau_max"], ["excess"])

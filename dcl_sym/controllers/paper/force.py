"""Inner loop (force controller), §4: the integral sliding surface (11), its rate along
the plant (4), the reaching law, the torque laws solved from it, and the observer.

Nothing here is typed from the printed laws (12), (14), (15): the torque is the input
that makes the sliding variable obey the reaching law, solved by AD from the plant
model, and the observer is the gradient law that cancels the estimation cross term of
V3.  The verifier compares them with the printed forms in :mod:`dcl_sym.controllers.paper.printed`.
"""

from __future__ import annotations

import casadi as ca

from ...core.calculus import solve_affine, time_derivative
from ...core.model import plant_acceleration
from . import symbols as sym

__all__ = [
    "integral_gain",
    "sliding_surface",
    "inner_loop_rates",
    "sliding_rate",
    "reaching_law",
    "torque_law",
    "observer_rate",
    "virtual_velocity_rate",
]


def integral_gain() -> ca.SX:
    """c = diag(c1, c2) of eq. (11)."""
    return ca.diag(ca.vertcat(sym.c1, sym.c2))


def sliding_surface(nu_c: ca.SX, nu: ca.SX, int_e: ca.SX) -> ca.SX:
    """Eq. (11): S = e_nu + c int_0^t e_nu ds, with e_nu = nu_c - nu."""
    return nu_c - nu + integral_gain() @ int_e


def inner_loop_rates(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau: ca.SX, tau_d: ca.SX
) -> list[tuple[ca.SX, ca.SX]]:
    """(symbol, rate) pairs of the inner loop: nu_c moves with nu_c_dot, nu along the
    plant (4) driven by tau against tau_d, the integral state with e_nu = nu_c - nu.
    ``nu``, ``nu_c`` and ``int_e`` must be pure symbols."""
    return [
        (nu_c, nu_c_dot),
        (nu, plant_acceleration(q, nu, tau, tau_d)),
        (int_e, nu_c - nu),
    ]


def sliding_rate(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau: ca.SX, tau_d: ca.SX
) -> ca.SX:
    """d/dt of eq. (11) by AD along the inner-loop motion (:func:`inner_loop_rates`)."""
    rates = inner_loop_rates(q, nu, nu_c, nu_c_dot, int_e, tau, tau_d)
    return time_derivative(sliding_surface(nu_c, nu, int_e), rates)


def reaching_law(surface: ca.SX) -> ca.SX:
    """The target sliding dynamics: S_dot = -sigma1 tanh(kappa S) - sigma2 S."""
    return -sym.sigma1 * ca.tanh(sym.kappa * surface) - sym.sigma2 * surface


def torque_law(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau_d_used: ca.SX
) -> ca.SX:
    """The wheel torques that make S obey the reaching law on the plant (4), when the
    plant's disturbance is taken to be ``tau_d_used``: the known tau_d gives the law of
    Theorem 2 (the role of eq. (12)), the estimate tau_hat_d that of Theorem 3 (eq. (14)).
    """
    rate = sliding_rate(q, nu, nu_c, nu_c_dot, int_e, sym.tau, tau_d_used)
    target = reaching_law(sliding_surface(nu_c, nu, int_e))
    return solve_affine(rate, sym.tau, target)


def observer_rate(q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX) -> ca.SX:
    """The adaptive law (role of eq. (15)): tau_hat_d_dot = mu (d S_dot / d tau_d)^T S.

    With the certainty-equivalence torque, S_dot carries -(d S_dot / d tau_d) tau_tilde_d,
    and this rate cancels it in V3_dot, by construction.
    """
    rate = sliding_rate(q, nu, nu_c, nu_c_dot, int_e, sym.tau, sym.tau_d)
    gradient = ca.jacobian(rate, sym.tau_d)
    return sym.mu * gradient.T @ sliding_surface(nu_c, nu, int_e)


def virtual_velocity_rate(
    nu_c: ca.SX, rates: list[tuple[ca.SX, ca.SX]]
) -> ca.SX:
    """nu_c_dot by AD: the outer-loop output differentiated along the robot's actual
    motion and the reference, given as (symbol, rate) pairs."""
    return time_derivative(nu_c, rates)

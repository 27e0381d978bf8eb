"""Lyapunov functions V1 (Theorem 1), V2 (Theorem 2), V3 (Theorem 3) and their time
derivatives along the closed loop, by AD.

The derivatives are returned with the control inputs still free (v_c, omega_c, its rate,
tau, tau_hat_d), so the same expression serves the printed and the synthesized laws:
substitute a law and the derivative along that closed loop follows.
"""

from __future__ import annotations

import casadi as ca

from ...core.calculus import time_derivative
from ...core.tracking import error_dynamics
from . import symbols as sym
from .force import inner_loop_rates, sliding_surface
from .motion import x_bar_e

__all__ = ["V1", "V1_dot", "V2", "V2_dot", "V3", "V3_dot"]


def V1(q_e: ca.SX, omega_c: ca.SX) -> ca.SX:
    """V1 = x_bar_e^2/2 + y_e^2/2 + (2/k3)(1 - cos(theta_e/2))."""
    return (
        x_bar_e(q_e, omega_c) ** 2 / 2
        + q_e[1] ** 2 / 2
        + 2 / sym.k3 * (1 - ca.cos(q_e[2] / 2))
    )


def V1_dot() -> ca.SX:
    """d/dt V1 along the error dynamics (5) with the robot moving at nu_c = [v_c, omega_c]
    and omega_c a signal with rate omega_c_dot: a function of q_e, v_c, omega_c,
    omega_c_dot, v_r, omega_r and the gains."""
    rates = [
        (sym.q_e, error_dynamics(sym.q_e, sym.nu_c, sym.nu_r)),
        (sym.omega_c, sym.omega_c_dot),
    ]
    return time_derivative(V1(sym.q_e, sym.omega_c), rates)


def V2(surface: ca.SX) -> ca.SX:
    """V2 = S^T S / 2."""
    return ca.dot(surface, surface) / 2


def V2_dot(q: ca.SX, nu_c_dot: ca.SX, tau: ca.SX, tau_d: ca.SX) -> ca.SX:
    """d/dt V2 along the inner loop (plant (4) driven by tau against tau_d), in terms of
    q, nu, nu_c, int_e and the given nu_c_dot, tau, tau_d."""
    rates = inner_loop_rates(q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, tau, tau_d)
    return time_derivative(V2(sliding_surface(sym.nu_c, sym.nu, sym.int_e)), rates)


def V3(surface: ca.SX, tau_tilde_d: ca.SX) -> ca.SX:
    """V3 = S^T S / 2 + tau_tilde_d^T tau_tilde_d / (2 mu), tau_tilde_d = tau_hat_d - tau_d."""
    return V2(surface) + ca.dot(tau_tilde_d, tau_tilde_d) / (2 * sym.mu)


def V3_dot(q: ca.SX, nu_c_dot: ca.SX, tau: ca.SX, tau_hat_d_dot: ca.SX) -> ca.SX:
    """d/dt V3 along the inner loop with the observer: the plant is driven by tau against
    the true tau_d (rate tau_d_dot), the estimate tau_hat_d moves with tau_hat_d_dot."""
    rates = inner_loop_rates(q, sym.nu, sym.nu_c, nu_c_dot, sym.int_e, tau, sym.tau_d)
    rates += [(sym.tau_hat_d, tau_hat_d_dot), (sym.tau_d, sym.tau_d_dot)]
    surface = sliding_surface(sym.nu_c, sym.nu, sym.int_e)
    return time_derivative(V3(surface, sym.tau_hat_d - sym.tau_d), rates)

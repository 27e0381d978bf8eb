"""Outer loop (motion controller), §3: the backstepping variable (6), the angular law
(9) and the rate of omega_c by AD along the error dynamics (5).

The linear law v_c is not typed here: the toolkit's v_c is synthesized from Theorem 1
(:mod:`dcl_sym.controllers.paper.design`), the printed eq. (10) lives in
:mod:`dcl_sym.controllers.paper.printed`.
"""

from __future__ import annotations

import casadi as ca

from ...core.calculus import solve_affine, time_derivative
from ...core.tracking import error_dynamics
from . import symbols as sym

__all__ = ["stabilizer", "x_bar_e", "omega_c_law", "omega_c_rate", "omega_r_given_omega_c"]


def stabilizer(omega_c: ca.SX) -> ca.SX:
    """The function x_e is steered to, per unit y_e: k1 2 delta omega_c / (1 + omega_c^2)."""
    return sym.k1 * 2 * sym.delta * omega_c / (1 + omega_c**2)


def x_bar_e(q_e: ca.SX, omega_c: ca.SX) -> ca.SX:
    """Eq. (6): x_bar_e = x_e - k1 2 delta omega_c / (1 + omega_c^2) y_e."""
    return q_e[0] - stabilizer(omega_c) * q_e[1]


def omega_c_law(q_e: ca.SX, nu_r: ca.SX) -> ca.SX:
    """Eq. (9): omega_c = omega_r + 2 v_r k3 y_e cos(theta_e/2) + k4 sin(theta_e/2)."""
    y_e, theta_e = q_e[1], q_e[2]
    v_r, omega_r = nu_r[0], nu_r[1]
    return omega_r + 2 * v_r * sym.k3 * y_e * ca.cos(theta_e / 2) + sym.k4 * ca.sin(theta_e / 2)


def omega_c_rate(q_e: ca.SX, nu: ca.SX, nu_r: ca.SX, nu_r_dot: ca.SX) -> ca.SX:
    """d/dt of eq. (9) by AD along the error dynamics (5) of a robot moving with nu.

    The outer-loop design (Theorem 1) evaluates it at nu = nu_c; the closed loop can
    evaluate it along the robot's actual velocity.
    """
    law = omega_c_law(q_e, nu_r)
    return time_derivative(law, [(q_e, error_dynamics(q_e, nu, nu_r)), (nu_r, nu_r_dot)])


def omega_r_given_omega_c(q_e: ca.SX, v_r: ca.SX, omega_c: ca.SX) -> ca.SX:
    """omega_r as a function of omega_c, by solving (9) (affine in omega_r, coefficient 1).

    Lets identities that hold "with omega_c given by (9)" be stated with omega_c as a free
    symbol: the map omega_r <-> omega_c is one to one for fixed q_e, v_r.
    """
    law = omega_c_law(q_e, ca.vertcat(v_r, sym.omega_r))
    return solve_affine(law, sym.omega_r, omega_c)

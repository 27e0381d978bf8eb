"""The paper's printed equations, exactly as printed, each tagged with its number.

This is the only module that copies a printed formula; everything else in the package
is derived.  The verifier compares the derivations with these forms.  Readings of the
print that are needed to give a formula a meaning at all are stated where they occur.
"""

from __future__ import annotations

import casadi as ca

from ...core.model import reduced_coriolis, reduced_inertia
from . import symbols as sym
from .force import integral_gain, sliding_surface
from .motion import x_bar_e

__all__ = [
    "eq5_error_dynamics",
    "eq7_x_bar_e_dot",
    "omega_c_dot_printed",
    "eq10_v_c",
    "V1_dot_expanded_printed",
    "V1_dot_printed",
    "eq12_torque",
    "eq13_sliding_rate",
    "eq14_torque",
    "eq15_observer",
    "V2_dot_printed",
    "V3_dot_printed",
    "Mbar_spd_claim",
]


def eq5_error_dynamics(q_e: ca.SX, nu_c: ca.SX, nu_r: ca.SX) -> ca.SX:
    """Eq. (5): [v_r cos(theta_e) + omega_c y_e - v_c, v_r sin(theta_e) - omega_c x_e,
    omega_r - omega_c]."""
    x_e, y_e, theta_e = q_e[0], q_e[1], q_e[2]
    v_c, omega_c = nu_c[0], nu_c[1]
    v_r, omega_r = nu_r[0], nu_r[1]
    return ca.vertcat(
        v_r * ca.cos(theta_e) + omega_c * y_e - v_c,
        v_r * ca.sin(theta_e) - omega_c * x_e,
        omega_r - omega_c,
    )


def eq7_x_bar_e_dot(q_e: ca.SX, q_e_dot: ca.SX, omega_c: ca.SX, omega_c_dot: ca.SX) -> ca.SX:
    """Eq. (7) (its left side is printed x_e_dot; it is the rate of x_bar_e):
    x_e_dot - k1 (2 delta - 2 delta omega_c^2)/(omega_c^4 + 2 omega_c^2 + 1) omega_c_dot y_e
    - k1 2 delta omega_c/(1 + omega_c^2) y_e_dot."""
    k1, delta = sym.k1, sym.delta
    return (
        q_e_dot[0]
        - k1 * (2 * delta - 2 * delta * omega_c**2) / (omega_c**4 + 2 * omega_c**2 + 1)
        * omega_c_dot * q_e[1]
        - k1 * 2 * delta * omega_c / (1 + omega_c**2) * q_e_dot[1]
    )


def omega_c_dot_printed(q_e: ca.SX, nu_r: ca.SX, nu_r_dot: ca.SX, omega_c: ca.SX) -> ca.SX:
    """The rate of omega_c printed under Theorem 1:
    omega_r_dot + 2 k3 y_e v_r_dot cos(theta_e/2)
    + 2 k3 (v_r sin(theta_e) - omega_c x_e) v_r cos(theta_e/2)
    - k3 y_e v_r (omega_r - omega_c) sin(theta_e/2) + k4/2 (omega_r - omega_c) cos(theta_e/2)."""
    x_e, y_e, theta_e = q_e[0], q_e[1], q_e[2]
    v_r, omega_r = nu_r[0], nu_r[1]
    v_r_dot, omega_r_dot = nu_r_dot[0], nu_r_dot[1]
    k3, k4 = sym.k3, sym.k4
    c, s = ca.cos(theta_e / 2), ca.sin(theta_e / 2)
    return (
        omega_r_dot
        + 2 * k3 * y_e * v_r_dot * c
        + 2 * k3 * (v_r * ca.sin(theta_e) - omega_c * x_e) * v_r * c
        - k3 * y_e * v_r * (omega_r - omega_c) * s
        + k4 / 2 * (omega_r - omega_c) * c
    )


def eq10_v_c(q_e: ca.SX, nu_r: ca.SX, omega_c: ca.SX, omega_c_dot: ca.SX) -> ca.SX:
    """Eq. (10): v_c = v_r cos(theta_e) + k1 2 delta omega_c/(1 + omega_c^2) x_e
    - k1 v_r 2 delta omega_c/(1 + omega_c^2) sin(theta_e)
    - k1 (2 delta - 2 delta omega_c^2)/(omega_c^4 + 2 omega_c^2 + 1) omega_c_dot y_e
    + k2 x_e - k1 k2 2 delta omega_c/(1 + omega_c^2) y_e."""
    x_e, y_e, theta_e = q_e[0], q_e[1], q_e[2]
    v_r = nu_r[0]
    k1, k2, delta = sym.k1, sym.k2, sym.delta
    frac = 2 * delta * omega_c / (1 + omega_c**2)
    return (
        v_r * ca.cos(theta_e)
        + k1 * frac * x_e
        - k1 * v_r * frac * ca.sin(theta_e)
        - k1 * (2 * delta - 2 * delta * omega_c**2) / (omega_c**4 + 2 * omega_c**2 + 1)
        * omega_c_dot * y_e
        + k2 * x_e
        - k1 * k2 * frac * y_e
    )


def V1_dot_expanded_printed(
    q_e: ca.SX, nu_c: ca.SX, nu_r: ca.SX, omega_c_dot: ca.SX
) -> ca.SX:
    """The last line of the expansion of V1_dot in the proof of Theorem 1 (before (9)
    and (10) are substituted):
    x_bar_e [(v_r cos(theta_e) - v_c) - k1 (2 delta - 2 delta omega_c^2)/(...) omega_c_dot y_e
    - k1 2 delta omega_c/(1 + omega_c^2) (v_r sin(theta_e) - x_e omega_c)]
    - k1 2 delta omega_c^2/(1 + omega_c^2) y_e^2
    + 1/k3 sin(theta_e/2) [(omega_r - omega_c) + 2 k3 y_e v_r cos(theta_e/2)]."""
    x_e, y_e, theta_e = q_e[0], q_e[1], q_e[2]
    v_c, omega_c = nu_c[0], nu_c[1]
    v_r, omega_r = nu_r[0], nu_r[1]
    k1, k3, delta = sym.k1, sym.k3, sym.delta
    x_bar = x_bar_e(q_e, omega_c)
    return (
        x_bar
        * (
            (v_r * ca.cos(theta_e) - v_c)
            - k1 * (2 * delta - 2 * delta * omega_c**2) / (omega_c**4 + 2 * omega_c**2 + 1)
            * omega_c_dot * y_e
            - k1 * 2 * delta * omega_c / (1 + omega_c**2) * (v_r * ca.sin(theta_e) - x_e * omega_c)
        )
        - k1 * 2 * delta * omega_c**2 / (1 + omega_c**2) * y_e**2
        + 1 / k3 * ca.sin(theta_e / 2)
        * ((omega_r - omega_c) + 2 * k3 * y_e * v_r * ca.cos(theta_e / 2))
    )


def V1_dot_printed(q_e: ca.SX, omega_c: ca.SX) -> ca.SX:
    """V1_dot of Theorem 1 after (9), (10):
    -k2 x_bar_e^2 - k1 y_e^2 2 delta omega_c^2/(1 + omega_c^2) - k4/k3 sin^2(theta_e/2)."""
    y_e, theta_e = q_e[1], q_e[2]
    return (
        -sym.k2 * x_bar_e(q_e, omega_c) ** 2
        - sym.k1 * y_e**2 * 2 * sym.delta * omega_c**2 / (1 + omega_c**2)
        - sym.k4 / sym.k3 * ca.sin(theta_e / 2) ** 2
    )


def _eq12_with(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, disturbance: ca.SX
) -> ca.SX:
    M_bar = reduced_inertia(q)
    V_bar = reduced_coriolis(q, nu)
    c = integral_gain()
    e_nu = nu_c - nu
    surface = sliding_surface(nu_c, nu, int_e)
    return (
        M_bar @ nu_c_dot
        + c @ M_bar @ e_nu
        + V_bar @ nu_c
        + disturbance
        + M_bar @ (sym.sigma1 * ca.tanh(sym.kappa * surface) + sym.sigma2 * surface)
    )


def eq12_torque(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau_d: ca.SX
) -> ca.SX:
    """Eq. (12): tau = M nu_c_dot + c M e_nu + V_m nu_c + tau_d + M_bar[sigma1 tanh(kappa S)
    + sigma2 S].  Printed with M and V_m, which are 3x3 and cannot multiply the 2-vectors;
    read as M_bar and V_bar (as in (14)); c = diag(c1, c2) multiplies from the left as
    printed."""
    return _eq12_with(q, nu, nu_c, nu_c_dot, int_e, tau_d)


def eq13_sliding_rate(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau: ca.SX, tau_d: ca.SX
) -> ca.SX:
    """Eq. (13), the bracket of V2_dot = S^T (...):
    c e_nu + nu_c_dot - M_bar^-1 tau + M_bar^-1 V_bar nu_c + M_bar^-1 tau_d."""
    M_bar = reduced_inertia(q)
    V_bar = reduced_coriolis(q, nu)
    e_nu = nu_c - nu
    return (
        integral_gain() @ e_nu
        + nu_c_dot
        - ca.solve(M_bar, tau)
        + ca.solve(M_bar, V_bar @ nu_c)
        + ca.solve(M_bar, tau_d)
    )


def eq14_torque(
    q: ca.SX, nu: ca.SX, nu_c: ca.SX, nu_c_dot: ca.SX, int_e: ca.SX, tau_hat_d: ca.SX
) -> ca.SX:
    """Eq. (14): tau = M_bar nu_c_dot + c M_bar e_nu + V_bar nu_c + tau_hat_d
    + M_bar[sigma1 tanh(kappa S) + sigma2 S]."""
    return _eq12_with(q, nu, nu_c, nu_c_dot, int_e, tau_hat_d)


def eq15_observer(q: ca.SX, surface: ca.SX) -> ca.SX:
    """Eq. (15): tau_hat_d_dot = mu (M_bar^-1)^T S."""
    return sym.mu * ca.inv(reduced_inertia(q)).T @ surface


def V2_dot_printed(surface: ca.SX) -> ca.SX:
    """V2_dot of Theorem 2: -sigma1 S^T tanh(kappa S) - sigma2 S^T S."""
    return -sym.sigma1 * ca.dot(surface, ca.tanh(sym.kappa * surface)) - sym.sigma2 * ca.dot(
        surface, surface
    )


def V3_dot_printed(surface: ca.SX) -> ca.SX:
    """V3_dot of Theorem 3, printed the same as V2_dot: -sigma1 S^T tanh(kappa S)
    - sigma2 S^T S."""
    return V2_dot_printed(surface)


def Mbar_spd_claim(q: ca.SX, z: ca.SX) -> tuple[ca.SX, ca.SX]:
    """§2.1: "M_bar = (S^T B)^-1 S^T M S is a symmetric positive definite inertia matrix".

    Returns the two things that must hold: the asymmetry M_bar[0, 1] - M_bar[1, 0]
    (must vanish) and the quadratic form z^T M_bar z (must be > 0 for z != 0).
    """
    M_bar = reduced_inertia(q)
    return M_bar[0, 1] - M_bar[1, 0], ca.dot(z, M_bar @ z)

"""Dynamics of the differential-drive robot, eqs (1)-(4) of the paper.

The posture q = [x, y, theta] is that of the axle midpoint; the mass centre lies a
distance d ahead of it on the body axis (the general form of the model the paper cites;
d = 0 is the paper's "mass centre on the axle").  M and V_m are derived from the kinetic
energy by AD (Lagrange), B from the wheel kinematics, S spans the null space of the
constraint A; the reduced matrices of eqs (3)-(4) follow from them, with dS/dt by AD.

The energy may include the wheels' spin, I_w/2 (phi_dot_l^2 + phi_dot_r^2), with I_w
the spin inertia of each wheel about its axle (m and I already hold the wheels as parts
of the rigid body: its mass and yaw inertia).  ``I_w`` defaults to the number 0, which
CasADi folds away: the paper's model, expression for expression.  The simulated plant
takes it as the parameter ``sym.I_w``.

Each wheel may have its own radius, ``radii`` = (r_left, r_right) [m] (e.g.
``(sym.r_left, sym.r_right)``): it enters through the wheel rates phi_dot_i = (v -+ R
omega) / r_i alone, so B and the wheels' spin energy.  ``radii`` defaults to None, both
wheels of radius ``sym.r``: the paper's model, expression for expression (the
controllers' models, and so their generated code, are built on it).
"""

from __future__ import annotations

import casadi as ca

from . import symbols as sym
from .calculus import time_derivative

#: Each wheel's radius (r_left, r_right) [m], or None: both ``sym.r``.
Radii = tuple[ca.SX | float, ca.SX | float] | None

__all__ = [
    "BODY_FRAME",
    "Radii",
    "kinetic_energy",
    "inertia_matrix",
    "coriolis_matrix",
    "input_matrix",
    "constraint_matrix",
    "velocity_matrix",
    "reduced_inertia",
    "reduced_coriolis",
    "plant_acceleration",
]

#: The body-frame posture q = 0, where a controller evaluates M_bar and V_bar: both are
#: posture-independent (the verifier's ``Mbar_invariant`` claim).
BODY_FRAME = ca.SX.zeros(3)


_q_dot = ca.SX.sym("q_dot", 3)


def _at(expr: ca.SX, *pairs: tuple[ca.SX, ca.SX]) -> ca.SX:
    """``expr`` built on the pure symbols of ``pairs`` evaluated at their values
    (AD needs pure symbols; callers may pass any expression, e.g. q = 0)."""
    return ca.substitute([expr], [a for a, _ in pairs], [b for _, b in pairs])[0]


def kinetic_energy(q: ca.SX, q_dot: ca.SX, I_w: ca.SX | float = 0, radii: Radii = None
                   ) -> ca.SX:
    """Kinetic energy [J]; I is the inertia about the axle midpoint, so the mass centre
    carries I - m d^2 about itself; I_w [kg m^2] the spin inertia of each wheel, radii
    [m] each wheel's radius (None: both r)."""
    return _at(_kinetic_energy(I_w, radii), (sym.q, q), (_q_dot, q_dot))


def _kinetic_energy(I_w: ca.SX | float, radii: Radii = None) -> ca.SX:
    q, q_dot = sym.q, _q_dot
    theta = q[2]
    # p_c = [x + d cos(theta), y + d sin(theta)]: the mass centre
    p_c = q[:2] + sym.d * ca.vertcat(ca.cos(theta), ca.sin(theta))
    p_c_dot = time_derivative(p_c, [(q, q_dot)])
    # T = m/2 |p_c_dot|^2 + (I - m d^2)/2 theta_dot^2 + I_w/2 |phi_dot|^2
    return (sym.m / 2 * ca.sumsqr(p_c_dot) + (sym.I - sym.m * sym.d**2) / 2 * q_dot[2] ** 2
            + I_w / 2 * ca.sumsqr(_wheel_rates(q, q_dot, radii)))


def _wheel_rates(q: ca.SX, q_dot: ca.SX, radii: Radii = None) -> ca.SX:
    """[phi_dot_l, phi_dot_r] [rad/s]: each wheel rolling without slip, forward
    positive; the right wheel forward turns the robot counter-clockwise."""
    theta = q[2]
    forward = ca.cos(theta) * q_dot[0] + ca.sin(theta) * q_dot[1]
    rims = ca.vertcat(forward - sym.R * q_dot[2], forward + sym.R * q_dot[2])
    # phi_dot_l = (forward - R theta_dot)/r_l, phi_dot_r = (forward + R theta_dot)/r_r
    if radii is None:
        return rims / sym.r
    return rims / ca.vertcat(*radii)


def inertia_matrix(q: ca.SX, I_w: ca.SX | float = 0, radii: Radii = None) -> ca.SX:
    """M(q) of eq. (1), 3x3: the Hessian of the kinetic energy in q_dot."""
    M, _ = ca.hessian(_kinetic_energy(I_w, radii), _q_dot)
    return _at(M, (sym.q, q))


def coriolis_matrix(q: ca.SX, q_dot: ca.SX, I_w: ca.SX | float = 0, radii: Radii = None
                    ) -> ca.SX:
    """V_m(q, q_dot) of eq. (1), 3x3, from the Christoffel symbols of M:
    V_m[k, j] = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) q_dot_i."""
    M = inertia_matrix(sym.q, I_w, radii)
    dM = [ca.jacobian(M[:, j], sym.q) for j in range(3)]  # dM[j][k, i] = dM_kj / dq_i
    V_m = ca.SX.zeros(3, 3)
    for k in range(3):
        for j in range(3):
            for i in range(3):
                christoffel = (dM[j][k, i] + dM[i][k, j] - dM[j][i, k]) / 2
                V_m[k, j] += christoffel * _q_dot[i]
    return _at(V_m, (sym.q, q), (_q_dot, q_dot))


def input_matrix(q: ca.SX, radii: Radii = None) -> ca.SX:
    """B(q) of eq. (1), 3x2, for tau = [tau_l, tau_r]: the transpose of the map from
    q_dot to the wheel rates (virtual work of the wheel torques)."""
    return ca.jacobian(_wheel_rates(q, _q_dot, radii), _q_dot).T


def constraint_matrix(q: ca.SX) -> ca.SX:
    """A(q) of eq. (1), 1x3: no lateral slip of the axle midpoint, A(q) q_dot = 0."""
    theta = q[2]
    # -sin(theta) x_dot + cos(theta) y_dot = 0
    return ca.horzcat(-ca.sin(theta), ca.cos(theta), 0)


def velocity_matrix(q: ca.SX) -> ca.SX:
    """S(q) of eq. (2), 3x2: q_dot = S(q) nu, a basis of the null space of A(q)."""
    theta = q[2]
    return ca.vertcat(
        ca.horzcat(ca.cos(theta), 0),
        ca.horzcat(ca.sin(theta), 0),
        ca.horzcat(0, 1),
    )


def reduced_inertia(q: ca.SX, I_w: ca.SX | float = 0, radii: Radii = None) -> ca.SX:
    """M_bar = (S^T B)^-1 S^T M S of eqs (3)-(4), 2x2."""
    S = velocity_matrix(q)
    return ca.solve(S.T @ input_matrix(q, radii), S.T @ inertia_matrix(q, I_w, radii) @ S)


def reduced_coriolis(q: ca.SX, nu: ca.SX, I_w: ca.SX | float = 0, radii: Radii = None
                     ) -> ca.SX:
    """V_bar = (S^T B)^-1 S^T (M S_dot + V_m S) of eqs (3)-(4), 2x2, along q_dot = S nu."""
    S = velocity_matrix(sym.q)
    q_dot = S @ sym.nu
    S_dot = time_derivative(S, [(sym.q, q_dot)])
    inner = (inertia_matrix(sym.q, I_w, radii) @ S_dot
             + coriolis_matrix(sym.q, q_dot, I_w, radii) @ S)
    V_bar = ca.solve(S.T @ input_matrix(sym.q, radii), S.T @ inner)
    return _at(V_bar, (sym.q, q), (sym.nu, nu))


def plant_acceleration(q: ca.SX, nu: ca.SX, tau: ca.SX, tau_d: ca.SX,
                       I_w: ca.SX | float = 0, radii: Radii = None) -> ca.SX:
    """nu_dot [m/s^2, rad/s^2] (2,) of eq. (4) solved for the acceleration:
    M_bar nu_dot + V_bar nu + tau_d = tau, with the robot's actual velocity nu (and
    wheels of spin inertia I_w [kg m^2] and radii [m], None: both r)."""
    return ca.solve(reduced_inertia(q, I_w, radii),
                    tau - reduced_coriolis(q, nu, I_w, radii) @ nu - tau_d)

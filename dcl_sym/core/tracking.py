"""Tracking-error transform of §3 and the error dynamics of eq. (5), derived.

The error dynamics are obtained by differentiating the transform along the kinematics
(2) of the robot and of the reference (which obeys the same nonholonomic kinematics),
never typed in.  The transform is invariant under planar rigid motions, so the
dynamics in error coordinates are the derived dynamics at the identity pose
(q = 0, q_r = q_e); the verifier checks this against the derivation at general poses.
"""

from __future__ import annotations

import casadi as ca

from . import symbols as sym
from .calculus import time_derivative
from .model import BODY_FRAME, velocity_matrix

__all__ = ["error_transform", "inverse_error_transform", "posture_error_rate", "error_dynamics"]


def _rotation(theta: ca.SX) -> ca.SX:
    # [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]: world frame -> robot frame
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, s, 0), ca.horzcat(-s, c, 0), ca.horzcat(0, 0, 1))


def error_transform(q: ca.SX, q_r: ca.SX) -> ca.SX:
    """q_e = Rot(theta) (q_r - q), §3 of the paper; theta_e is not wrapped."""
    return _rotation(q[2]) @ (q_r - q)


def inverse_error_transform(q_r: ca.SX, q_e: ca.SX) -> ca.SX:
    """The robot posture q with error q_e from the reference q_r:
    theta = theta_r - theta_e, [x, y] = [x_r, y_r] - Rot(theta)^T [x_e, y_e]."""
    theta = q_r[2] - q_e[2]
    return q_r - _rotation(theta).T @ q_e


def posture_error_rate(q: ca.SX, q_r: ca.SX, nu: ca.SX, nu_r: ca.SX) -> ca.SX:
    """d/dt q_e at general poses: the transform differentiated along q_dot = S(q) nu and
    q_r_dot = S(q_r) nu_r (eq. (2) for robot and reference)."""
    q_e = error_transform(q, q_r)
    return time_derivative(q_e, [(q, velocity_matrix(q) @ nu), (q_r, velocity_matrix(q_r) @ nu_r)])


def error_dynamics(q_e: ca.SX, nu: ca.SX, nu_r: ca.SX) -> ca.SX:
    """Eq. (5) in error coordinates, for a robot moving with velocity nu = [v, omega]
    (the outer-loop design puts nu = nu_c): the derived rate at the identity pose."""
    rate = posture_error_rate(sym.q, sym.q_r, nu, nu_r)
    return ca.substitute([rate], [sym.q, sym.q_r], [BODY_FRAME, q_e])[0]

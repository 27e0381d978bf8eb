"""Kanayama's kinematic law with a per-wheel PI velocity loop: what most hobby and
teaching robots run (registry entry ``kanayama_pi``).

The outer loop is Kanayama et al. (1990) (:func:`dcl_sym.controllers.kanayama.kanayama_nu_c`).
Its command nu_c is turned into wheel-speed set points by the wheel kinematics of the
model, phi_dot = B(0)^T S(0) nu, i.e. phi_dot_l = (v - R omega)/r,
phi_dot_r = (v + R omega)/r (derived from :func:`dcl_sym.core.model.input_matrix` and
:func:`dcl_sym.core.model.velocity_matrix`, not typed); each wheel then runs

    tau_wheel = k_s sign(phi_dot_c) + K_p e + K_i int(e),   e = phi_dot_c - phi_dot,

a PI loop on its own speed error with no model of the robot (no M_bar, V_bar, no
nu_c_dot).  The feed-forward is the static-friction term k_s sign(set point) of
WPILib's ``SimpleMotorFeedforward`` (kS sgn(v) + kV v + kA a, in volts there; its kV and
kA terms stand for the motor's back-EMF and the robot's inertia, which a torque command
without a model does not have, so they are left out); the default k_s = 0: the plant of
eq. (4) has no Coulomb friction (its disturbance tau_d is what the integrators take up).

The state is the two integrals of the wheel-speed errors [rad]; they are the
controller's integrators, held by the closed loop's anti-windup while the torque
saturates.  No Lyapunov claim: the law is simulated only (``claims()`` is empty).

Default gains: Kanayama's (see :class:`dcl_sym.controllers.kanayama.KanayamaGains`), and
K_p = 4 N m s/rad, K_i = 40 N m/rad: a double pole near 20 rad/s on the wheel inertia
seen by one wheel of the paper's robot (m = 3 kg, I = 0.1 kg m^2, R = 0.25 m, r = 0.3 m:
m r^2/2 = 0.135 and I r^2/(2 R^2) = 0.072 kg m^2 for the common and differential modes,
J s^2 + K_p s + K_i).  Chosen here, not published: hobby robots tune these on the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ..core import symbols as sym
from ..core.model import BODY_FRAME, input_matrix, velocity_matrix
from ..core.params import check_fields
from ..errors import ParameterError
from .base import Controller, Laws
from .kanayama import KANAYAMA_BOUNDS, KANAYAMA_GAIN_RULES, K_theta, K_x, K_y, kanayama_nu_c

__all__ = ["KANAYAMA_PI", "KanayamaPIGains", "claims", "wheel_speeds"]

K_p, K_i, k_s = ca.SX.sym("K_p"), ca.SX.sym("K_i"), ca.SX.sym("k_s")
#: Integrals of the wheel-speed errors [rad], left and right.
int_e_l, int_e_r = ca.SX.sym("int_e_l"), ca.SX.sym("int_e_r")


@dataclass(frozen=True)
class KanayamaPIGains:
    """Gains of Kanayama's outer loop and the per-wheel PI loop.

    Parameters
    ----------
    K_x, K_y, K_theta : float
        Kanayama's gains [1/s, 1/m^2, 1/m]; > 0.
    K_p : float
        Proportional gain on a wheel's speed error [N m s/rad]; > 0.
    K_i : float
        Integral gain [N m/rad]; > 0.
    k_s : float
        Static-friction feed-forward [N m], k_s sign(wheel-speed set point); >= 0.
    """

    K_x: float = 10.0  # 1/s
    K_y: float = 64.0  # 1/m^2
    K_theta: float = 16.0  # 1/m
    K_p: float = 4.0  # N m s/rad
    K_i: float = 40.0  # N m/rad
    k_s: float = 0.0  # N m

    def __post_init__(self) -> None:
        check_fields(self, {**KANAYAMA_GAIN_RULES, "K_p": "PI velocity loop: K_p > 0",
                            "K_i": "PI velocity loop: K_i > 0"})
        if self.k_s < 0:
            raise ParameterError(f"`k_s` must be >= 0 (a friction estimate), got {self.k_s}")


def wheel_speeds(nu: ca.SX) -> ca.SX:
    """Wheel speeds [phi_dot_l, phi_dot_r] (2,) [rad/s] of a robot moving with nu =
    [v, omega]: B(0)^T S(0) nu, the wheel kinematics of the model."""
    return input_matrix(BODY_FRAME).T @ velocity_matrix(BODY_FRAME) @ nu


def _laws() -> Laws:
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r)
    set_point = wheel_speeds(nu_c)
    e = set_point - wheel_speeds(sym.nu)
    integral = ca.vertcat(int_e_l, int_e_r)
    tau = k_s * ca.sign(set_point) + K_p * e + K_i * integral
    return Laws(tau, e, nu_c, {"e_wheel": e}, {"e_wheel": ("rad/s", "rad/s")})


def claims() -> list:
    """No Lyapunov claim: the law is simulated only."""
    return []


KANAYAMA_PI = Controller(
    name="kanayama_pi",
    description="Kanayama's kinematic law with a per-wheel PI velocity loop, no model",
    source="Kanayama et al. (1990) outer loop; wheel-speed PI with WPILib "
           "SimpleMotorFeedforward's static-friction term",
    gains=KanayamaPIGains,
    state=(("int_e_l", "rad"), ("int_e_r", "rad")),
    laws=_laws,
    claims=claims,
    integrators=("int_e_l", "int_e_r"),
    heading_period=2 * math.pi,
    symbols=(K_x, K_y, K_theta, K_p, K_i, k_s, int_e_l, int_e_r),
    # k_s, the static-friction feed-forward, is the robot's, not tuned
    gain_bounds={**KANAYAMA_BOUNDS, "K_p": (0.4, 40.0), "K_i": (4.0, 400.0)},
    # no claims of its own; its outer loop is Kanayama's, whose V_dot <= 0 needs v_r > 0
    v_r_range=(0.0, math.inf),
)

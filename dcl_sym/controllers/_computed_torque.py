"""The computed-torque inner loop of Fierro & Lewis (1997), shared by the controllers that
backstep a kinematic law into the dynamics (``kanayama_ct``, ``deluca_ct``): the
command's rate by AD, the computed torque and its laws, the backstepping term, and the
claims each of them states about it.

Source
------
R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping
kinematics into dynamics", J. Robotic Systems 14(3):149-163, 1997: a kinematic law gives
the velocity command nu_c, the auxiliary input is ``u = nu_c_dot + K_4 (nu_c - nu)`` and
the computed torque ``tau = M_bar u + V_bar nu`` (their friction and disturbance terms
are zero here: the plant of eq. (4) has only tau_d), so that ``e_nu_dot = -K_4 e_nu``;
``K_4`` positive definite diagonal (``diag(k4v, k4w)`` here).

The claims (:func:`computed_torque_claim`, :func:`composite_claim`) are built for a
given law: the identity e_nu_dot = -K_4 e_nu on the plant (4), and the rate of the
composite Lyapunov function ``V + e_nu^T e_nu / 2`` in the variables (q_e, e_nu).
"""

from __future__ import annotations

import casadi as ca

from ..core import symbols as sym
from ..core.calculus import time_derivative
from ..core.checks import Check, Claim, identity
from ..core.model import BODY_FRAME, plant_acceleration, reduced_coriolis, reduced_inertia
from ..core.symbols import e_nu, e_omega, e_v  # the velocity error, re-exported
from ..core.tracking import error_dynamics
from ..errors import ParameterError
from .base import Laws

__all__ = [
    "BOX",
    "K_4_RULES",
    "Q_E_NAMES",
    "V_dot_along",
    "backstepping_term",
    "composite_claim",
    "computed_torque",
    "computed_torque_claim",
    "computed_torque_laws",
    "e_nu",
    "e_omega",
    "e_v",
    "k4v",
    "k4w",
    "nu_c_rate",
    "plant_e_nu_dot",
]

# K_4 = diag(k4v, k4w) as symbols, named as the gains dataclasses' fields.
k4v, k4w = ca.SX.sym("k4v"), ca.SX.sym("k4w")

#: The checks of K_4's gains, for :func:`dcl_sym.core.params.check_fields`.
K_4_RULES = {"k4v": "Fierro & Lewis 1997: K_4 > 0", "k4w": "Fierro & Lewis 1997: K_4 > 0"}
#: The posture error's names: where a kinematic V is definite.
Q_E_NAMES = ("x_e", "y_e", "theta_e")
#: Search box of K_4 and of the velocity error, for the verifier.
BOX: dict[str, tuple[float, float]] = {
    "k4v": (0.5, 30.0), "k4w": (0.5, 30.0), "e_v": (-2.0, 2.0), "e_omega": (-2.0, 2.0),
}


def nu_c_rate(nu_c: ca.SX) -> ca.SX:
    """nu_c_dot (2,) by AD along the robot's actual motion: q_e_dot from (5) with the
    measured nu, and the reference signals' own rates.  ``nu_c`` may depend on q_e and
    the reference signals only (not on nu, whose rate is the plant's)."""
    if ca.depends_on(nu_c, sym.nu):
        raise ParameterError("nu_c must not depend on the measured velocity nu: its rate would "
                         "need the plant's acceleration")
    return time_derivative(nu_c, [
        (sym.q_e, error_dynamics(sym.q_e, sym.nu, sym.nu_r)),
        (sym.nu_r, sym.nu_r_dot),
        (sym.nu_r_dot, sym.nu_r_ddot),
    ])


def backstepping_term(V: ca.SX) -> ca.SX:
    """-G^T dV/dq_e (2,), G = d q_e_dot / d nu of (5) (derived by AD): the term that,
    added to the computed torque's auxiliary input, cancels the cross term that the
    velocity error e_nu puts into V_dot (V_dot(nu) = V_dot(nu_c) + c^T e_nu)."""
    G = ca.jacobian(error_dynamics(sym.q_e, sym.nu, sym.nu_r), sym.nu)
    return -(G.T @ ca.gradient(V, sym.q_e))


def computed_torque(nu_c: ca.SX, K_4: ca.SX, extra: ca.SX | None = None) -> ca.SX:
    """Fierro & Lewis' computed torque tau = M_bar (nu_c_dot + K_4 e_nu [+ extra])
    + V_bar nu (2,) [N m], e_nu = nu_c - nu, M_bar and V_bar of the controller's model
    in the body frame (q = 0, the verifier's ``Mbar_invariant``), nu_c_dot by
    :func:`nu_c_rate`.  ``K_4`` is (2,) (its diagonal) or (2, 2); ``extra`` an optional
    term of the auxiliary input (e.g. :func:`backstepping_term`)."""
    K_4 = ca.diag(K_4) if K_4.shape == (2, 1) else K_4
    u = nu_c_rate(nu_c) + K_4 @ (nu_c - sym.nu)
    if extra is not None:
        u = u + extra
    return reduced_inertia(BODY_FRAME) @ u + reduced_coriolis(BODY_FRAME, sym.nu) @ sym.nu


def computed_torque_laws(nu_c: ca.SX, K_4: ca.SX) -> Laws:
    """A static controller: ``nu_c`` tracked by the computed torque, no state; records
    the velocity error e_nu [m/s, rad/s]."""
    return Laws(computed_torque(nu_c, K_4), ca.SX(0, 1), nu_c, {"e_nu": nu_c - sym.nu},
                {"e_nu": ("m/s", "rad/s")})


# ---------------------------------------------------------------- claims


def V_dot_along(V: ca.SX, nu: ca.SX) -> ca.SX:
    """dV/dt along (5) for a robot moving with velocity nu, by AD."""
    return time_derivative(V, [(sym.q_e, error_dynamics(sym.q_e, nu, sym.nu_r))])


def plant_e_nu_dot(nu_c: ca.SX, tau: ca.SX) -> ca.SX:
    """e_nu_dot = nu_c_dot - nu_dot on the plant (4) with tau_d = 0 and the
    controller's model (same robot symbols)."""
    return nu_c_rate(nu_c) - plant_acceleration(BODY_FRAME, sym.nu, tau, ca.SX.zeros(2))


def _in_velocity_error(expr: ca.SX, nu_c: ca.SX) -> ca.SX:
    """nu = nu_c - e_nu: the measured velocity through the velocity error."""
    return ca.substitute(expr, sym.nu, nu_c - e_nu)


def computed_torque_claim(claim_id: str, equations: str, nu_c: ca.SX, tau: ca.SX,
                          K_4: ca.SX, box: dict, positive: frozenset[str] = frozenset()
                          ) -> Claim:
    """The computed-torque identity e_nu_dot = -K_4 e_nu of a controller whose torque is
    ``tau`` and whose velocity command is ``nu_c`` (K_4 (2, 2))."""
    return Claim(
        claim_id, equations,
        "with the computed torque on the plant (4) (tau_d = 0, the controller's model the "
        "plant's), the velocity error obeys e_nu_dot = -K_4 e_nu",
        (identity("e_nu_dot = -K_4 e_nu", plant_e_nu_dot(nu_c, tau), -K_4 @ (nu_c - sym.nu)),),
        box=box, positive=positive,
    )


def _composite(V: ca.SX, nu_c: ca.SX, tau: ca.SX) -> ca.SX:
    """d/dt (V + e_nu^T e_nu / 2) along (5) with the actual nu and the plant (4), in
    the variables q_e, e_nu."""
    V_dot = V_dot_along(V, sym.nu) + (nu_c - sym.nu).T @ plant_e_nu_dot(nu_c, tau)
    return _in_velocity_error(V_dot, nu_c)


def composite_claim(claim_id: str, equations: str, statement: str, V: ca.SX, nu_c: ca.SX,
                    tau: ca.SX, target: ca.SX, box: dict, positive: frozenset[str] = frozenset(),
                    condition: tuple = ()) -> Claim:
    """V_c = V + e_nu^T e_nu / 2 along (5) and the plant (4) under ``tau``: its rate,
    derived by AD in the variables (q_e, e_nu), equals ``target`` and is <= 0."""
    V_c_dot = _composite(V, nu_c, tau)
    return Claim(
        claim_id, equations, statement,
        (identity("AD V_c_dot = expected V_c_dot", V_c_dot, target),
         Check("nonpositive", "V_c_dot <= 0", V_c_dot, exact=target,
               definite_in=Q_E_NAMES + ("e_v", "e_omega"))),
        condition=condition, box=box, positive=positive,
    )

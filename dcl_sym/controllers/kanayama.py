"""Kanayama et al. (1990) kinematic tracking law, and Fierro & Lewis (1997): the same law
backstepped into the dynamics by computed torque (registry entry ``kanayama_ct``).

Sources
-------
- Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control method
  for an autonomous mobile robot", Proc. IEEE ICRA 1990, pp. 384-389: the control rule
  ``v_c = v_r cos(theta_e) + K_x x_e``,
  ``omega_c = omega_r + v_r (K_y y_e + K_theta sin(theta_e))``
  with ``K_x, K_y, K_theta > 0``, the Lyapunov function
  ``V = (x_e^2 + y_e^2)/2 + (1 - cos(theta_e))/K_y`` and
  ``V_dot = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y`` (<= 0 for v_r > 0).  The error
  q_e = Rot(theta)(q_r - q) and its dynamics are those of eq. (5) of the paper (derived
  here by :func:`dcl_sym.tracking.error_dynamics`, not typed).
- R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping
  kinematics into dynamics", J. Robotic Systems 14(3):149-163, 1997: Kanayama's law as
  the velocity command (their kinematic controller, with k1, k2, k3 = K_x, K_y,
  K_theta), the auxiliary input ``u = nu_c_dot + K_4 (nu_c - nu)`` and the computed
  torque ``tau = M_bar u + V_bar nu`` (their friction and disturbance terms are zero
  here: the plant of eq. (4) has only tau_d), so that ``e_nu_dot = -K_4 e_nu``;
  ``K_4`` positive definite diagonal (``diag(k4v, k4w)`` here).

What was checked, and what could not be: the control rule and V_dot above are the forms
quoted identically by the later literature and by many public implementations (the
search corpora hold no copy of either paper, so their equation numbers are not cited);
Kanayama's gains K_x = 10 1/s,
K_y = 6.4e-3 1/cm^2, K_theta = 0.16 1/cm (critical damping, K_y = K_theta^2/4) are the
values usually quoted from the 1990 paper, here in SI units (64 1/m^2, 16 1/m); the
exact composite Lyapunov function of Fierro & Lewis and their simulation gains could
not be checked against the paper, so the composite function is the textbook
``V + e_nu^T e_nu / 2`` and K_4 is chosen (below), not published.

What the verifier is asked (:func:`claims`):

``kanayama_Vdot``
    V_dot along (5) with the law, derived by AD, equals the published expression, and
    it is <= 0 for v_r > 0 (only semidefinite: 0 at x_e = theta_e = 0, y_e != 0).
``kanayama_reverse``
    the same sign for a reversing reference (v_r < 0), which the source does not claim:
    the verifier falsifies it, which is why the law is marked for v_r > 0.
``fierro_lewis_ct``
    the computed-torque identity e_nu_dot = -K_4 e_nu on the plant (4) with tau_d = 0
    and the controller's model equal to the plant's.
``fl_composite``
    V_c = V + e_nu^T e_nu / 2 with the torque as published: V_c_dot = V_dot(nu_c)
    - e_nu^T K_4 e_nu + x_e e_v + sin(theta_e) e_omega / K_y.  The cross terms make it
    indefinite; it is <= 0 only under the gain condition (derived by completing the
    squares) ``4 K_x k4v >= 1`` and ``4 v_r K_theta K_y k4w >= 1`` -- which for fixed
    gains fails as v_r -> 0 (at the default gains, for v_r < 1.2e-5 m/s).  The verifier
    reports it conditional: a counterexample over small gains, holding under the
    condition, each part of it needed.
``fl_composite_bs``
    with the backstepping cross term ``-G^T dV/dq_e = [x_e, sin(theta_e)/K_y]`` added to
    the auxiliary input (G = d q_e_dot / d nu, derived by AD), V_c_dot = -K_x x_e^2
    - v_r K_theta sin^2(theta_e)/K_y - e_nu^T K_4 e_nu <= 0 for v_r > 0, for any gains.

The law uses theta_e only through sin and cos: it is 2 pi periodic and needs no wrap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ..core import symbols as sym
from ..core.calculus import time_derivative
from ..core.checks import Check, Claim, identity
from ..core.model import plant_acceleration, reduced_coriolis, reduced_inertia
from ..core.params import check_fields
from ..core.tracking import error_dynamics
from .base import Controller, Laws

__all__ = [
    "KANAYAMA_CT",
    "KanayamaCTGains",
    "KanayamaGains",
    "backstepping_term",
    "claims",
    "composite_claim",
    "computed_torque",
    "computed_torque_claim",
    "computed_torque_laws",
    "kanayama_V",
    "kanayama_nu_c",
    "nu_c_rate",
]

# The gains as symbols, named as the fields of the dataclasses below.
K_x, K_y, K_theta = ca.SX.sym("K_x"), ca.SX.sym("K_y"), ca.SX.sym("K_theta")
k4v, k4w = ca.SX.sym("k4v"), ca.SX.sym("k4w")
#: Velocity tracking error e_nu = nu_c - nu [m/s, rad/s], the inner loop's Lyapunov
#: variable (claims only).
e_v, e_omega = ca.SX.sym("e_v"), ca.SX.sym("e_omega")
e_nu = ca.vertcat(e_v, e_omega)

_BODY = ca.SX.zeros(3)
_Q_LYAP = ("x_e", "y_e", "theta_e")
_KANAYAMA = {"K_x": "Kanayama et al. 1990: K_x > 0", "K_y": "Kanayama et al. 1990: K_y > 0",
             "K_theta": "Kanayama et al. 1990: K_theta > 0"}
#: Search box of the gains and of v_r > 0 (the claims' condition), for the verifier.
BOX: dict[str, tuple[float, float]] = {
    "K_x": (0.5, 20.0), "K_y": (1.0, 100.0), "K_theta": (0.5, 30.0),
    "k4v": (0.5, 30.0), "k4w": (0.5, 30.0),
    "v_r": (0.05, 2.0), "e_v": (-2.0, 2.0), "e_omega": (-2.0, 2.0),
}
#: The box of the composite claim as published: its gain condition holds on nearly all
#: of BOX (it fails at the default gains only for v_r < 1.2e-5 m/s), so the claim for
#: all positive gains is searched where it can fail, over small gains.
SMALL_GAINS_BOX: dict[str, tuple[float, float]] = {
    **BOX, **{n: (0.01, 2.0) for n in ("K_x", "K_y", "K_theta", "k4v", "k4w")},
    "v_r": (0.01, 2.0),
}
_POSITIVE = frozenset({"K_x", "K_y", "K_theta", "k4v", "k4w", "v_r"})


@dataclass(frozen=True)
class KanayamaGains:
    """Gains of Kanayama's kinematic law.

    Parameters
    ----------
    K_x : float
        Longitudinal gain [1/s]; > 0.
    K_y : float
        Lateral gain [1/m^2]; > 0.
    K_theta : float
        Heading gain [1/m]; > 0.

    Defaults are the values quoted from Kanayama et al. (1990) in SI units (10 1/s,
    6.4e-3 1/cm^2, 0.16 1/cm: critical damping of the linearized lateral error,
    K_y = K_theta^2 / 4).
    """

    K_x: float = 10.0  # 1/s
    K_y: float = 64.0  # 1/m^2
    K_theta: float = 16.0  # 1/m

    def __post_init__(self) -> None:
        check_fields(self, _KANAYAMA)


@dataclass(frozen=True)
class KanayamaCTGains:
    """Gains of Fierro & Lewis: Kanayama's outer loop and the computed-torque K_4.

    Parameters
    ----------
    K_x, K_y, K_theta : float
        Kanayama's gains [1/s, 1/m^2, 1/m], see :class:`KanayamaGains`; > 0.
    k4v, k4w : float
        K_4 = diag(k4v, k4w) [1/s], the velocity-error decay rates; > 0 (Fierro & Lewis
        1997: K_4 positive definite).  Default 20 1/s: not published; a few times the
        outer loop's lateral natural frequency sqrt(K_y) v_r (8.8 rad/s at the
        figure-eight's v_r = 1.1 m/s), so the inner loop is the faster one.
    """

    K_x: float = 10.0  # 1/s
    K_y: float = 64.0  # 1/m^2
    K_theta: float = 16.0  # 1/m
    k4v: float = 20.0  # 1/s
    k4w: float = 20.0  # 1/s

    def __post_init__(self) -> None:
        check_fields(self, {**_KANAYAMA, "k4v": "Fierro & Lewis 1997: K_4 > 0",
                            "k4w": "Fierro & Lewis 1997: K_4 > 0"})


# ---------------------------------------------------------------- builders


def kanayama_nu_c(q_e: ca.SX, nu_r: ca.SX, gains: ca.SX | None = None) -> ca.SX:
    """Kanayama's velocity command nu_c = [v_c, omega_c] (2,) [m/s, rad/s].

    ``gains`` = [K_x, K_y, K_theta] (symbols by default).
    """
    kx, ky, kth = (K_x, K_y, K_theta) if gains is None else (gains[0], gains[1], gains[2])
    x, y, th = q_e[0], q_e[1], q_e[2]
    v_r, omega_r = nu_r[0], nu_r[1]
    return ca.vertcat(v_r * ca.cos(th) + kx * x,
                      omega_r + v_r * (ky * y + kth * ca.sin(th)))


def kanayama_V(q_e: ca.SX, K_y_: ca.SX = K_y) -> ca.SX:
    """Kanayama's V = (x_e^2 + y_e^2)/2 + (1 - cos theta_e)/K_y [m^2]."""
    return (q_e[0] ** 2 + q_e[1] ** 2) / 2 + (1 - ca.cos(q_e[2])) / K_y_


def nu_c_rate(nu_c: ca.SX) -> ca.SX:
    """nu_c_dot (2,) by AD along the robot's actual motion: q_e_dot from (5) with the
    measured nu, and the reference signals' own rates.  ``nu_c`` may depend on q_e and
    the reference signals only (not on nu, whose rate is the plant's)."""
    if ca.depends_on(nu_c, sym.nu):
        raise ValueError("nu_c must not depend on the measured velocity nu: its rate would "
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
    return reduced_inertia(_BODY) @ u + reduced_coriolis(_BODY, sym.nu) @ sym.nu


def computed_torque_laws(nu_c: ca.SX, K_4: ca.SX) -> Laws:
    """A static controller: ``nu_c`` tracked by the computed torque, no state; records
    the velocity error e_nu [m/s, rad/s]."""
    return Laws(computed_torque(nu_c, K_4), ca.SX(0, 1), nu_c, {"e_nu": nu_c - sym.nu},
                {"e_nu": ("m/s", "rad/s")})


def _laws() -> Laws:
    return computed_torque_laws(kanayama_nu_c(sym.q_e, sym.nu_r), ca.vertcat(k4v, k4w))


# ---------------------------------------------------------------- claims



def _V_dot_target(q_e: ca.SX = sym.q_e) -> ca.SX:
    """The published V_dot = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y."""
    return -K_x * q_e[0] ** 2 - sym.v_r * K_theta * ca.sin(q_e[2]) ** 2 / K_y


def _V_dot_along(V: ca.SX, nu: ca.SX) -> ca.SX:
    """dV/dt along (5) for a robot moving with velocity nu, by AD."""
    return time_derivative(V, [(sym.q_e, error_dynamics(sym.q_e, nu, sym.nu_r))])


def claim_kanayama_V_dot(nu_c: ca.SX | None = None) -> Claim:
    """Kanayama's V_dot identity and sign for v_r > 0 (``nu_c`` default: the law)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    derived = _V_dot_along(kanayama_V(sym.q_e), nu_c)
    target = _V_dot_target()
    return Claim(
        "kanayama_Vdot", "Kanayama et al. 1990, control rule and Proposition (with (5))",
        "with Kanayama's law, V_dot along (5) = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y"
        " <= 0 for v_r > 0 (semidefinite: 0 at x_e = theta_e = 0)",
        (identity("AD V_dot = published V_dot", derived, target),
         Check("nonpositive", "V_dot <= 0 (v_r > 0)", derived, exact=target,
               definite_in=_Q_LYAP)),
        box=BOX, positive=_POSITIVE,
    )


def claim_kanayama_reversing(nu_c: ca.SX | None = None) -> Claim:
    """The sign for v_r < 0, which the source does not claim (the verifier falsifies it)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    derived = _V_dot_along(kanayama_V(sym.q_e), nu_c)
    return Claim(
        "kanayama_reverse", "Kanayama et al. 1990 (not claimed there)",
        "Kanayama's V_dot <= 0 also for a reversing reference (v_r < 0): the law's "
        "stability argument needs v_r > 0",
        (Check("nonpositive", "V_dot <= 0 (v_r < 0)", derived, definite_in=_Q_LYAP),),
        box={**BOX, "v_r": (-2.0, -0.05)},
        positive=_POSITIVE - {"v_r"},
    )


def _plant_e_nu_dot(nu_c: ca.SX, tau: ca.SX) -> ca.SX:
    """e_nu_dot = nu_c_dot - nu_dot on the plant (4) with tau_d = 0 and the
    controller's model (same robot symbols)."""
    return nu_c_rate(nu_c) - plant_acceleration(_BODY, sym.nu, tau, ca.SX.zeros(2))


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
        (identity("e_nu_dot = -K_4 e_nu", _plant_e_nu_dot(nu_c, tau), -K_4 @ (nu_c - sym.nu)),),
        box=box, positive=positive,
    )


def claim_fierro_lewis_ct(nu_c: ca.SX | None = None, tau: ca.SX | None = None) -> Claim:
    """The computed-torque identity of ``kanayama_ct`` (or of a mutated law/torque)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    tau = computed_torque(nu_c, ca.vertcat(k4v, k4w)) if tau is None else tau
    return computed_torque_claim("fierro_lewis_ct", "Fierro & Lewis 1997, computed torque; (4)",
                                 nu_c, tau, ca.diag(ca.vertcat(k4v, k4w)), BOX, _POSITIVE)


def _composite(V: ca.SX, nu_c: ca.SX, tau: ca.SX) -> ca.SX:
    """d/dt (V + e_nu^T e_nu / 2) along (5) with the actual nu and the plant (4), in
    the variables q_e, e_nu."""
    V_dot = _V_dot_along(V, sym.nu) + (nu_c - sym.nu).T @ _plant_e_nu_dot(nu_c, tau)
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
               definite_in=_Q_LYAP + ("e_v", "e_omega"))),
        condition=condition, box=box, positive=positive,
    )


#: The gain condition under which the composite V_dot with the published torque is
#: <= 0 (completing the squares in (x_e, e_v) and (sin theta_e, e_omega)); as
#: substitutions k4v -> k4v + 1/(4 K_x), k4w -> k4w + 1/(4 v_r K_theta K_y) with the new
#: k4v, k4w > 0, i.e. 4 K_x k4v > 1 and 4 v_r K_theta K_y k4w > 1.
GAIN_CONDITION = (
    ("4 K_x k4v >= 1", {"k4v": k4v + 1 / (4 * K_x)}),
    ("4 v_r K_theta K_y k4w >= 1 (fails as v_r -> 0 for fixed gains)",
     {"k4w": k4w + 1 / (4 * sym.v_r * K_theta * K_y)}),
)


def claim_fierro_lewis_composite(tau: ca.SX | None = None) -> Claim:
    """The composite V_c = V + e_nu^T e_nu / 2 with the torque as published."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r)
    tau = computed_torque(nu_c, ca.vertcat(k4v, k4w)) if tau is None else tau
    cross = e_v * sym.x_e + e_omega * ca.sin(sym.theta_e) / K_y
    target = _V_dot_target() - k4v * e_v**2 - k4w * e_omega**2 + cross
    return composite_claim(
        "fl_composite",
        "Fierro & Lewis 1997, computed torque with Kanayama's law; (4), (5)",
        "with the computed torque as published, V_c = V + e_nu^T e_nu / 2 has V_c_dot = "
        "V_dot(nu_c) - e_nu^T K_4 e_nu + x_e e_v + sin(theta_e) e_omega / K_y <= 0",
        kanayama_V(sym.q_e), nu_c, tau, target, SMALL_GAINS_BOX, _POSITIVE,
        condition=GAIN_CONDITION,
    )


def claim_fierro_lewis_corrected(tau: ca.SX | None = None) -> Claim:
    """The composite V_c with the backstepping cross term added to the torque."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r)
    V = kanayama_V(sym.q_e)
    if tau is None:
        tau = computed_torque(nu_c, ca.vertcat(k4v, k4w), backstepping_term(V))
    target = _V_dot_target() - k4v * e_v**2 - k4w * e_omega**2
    return composite_claim(
        "fl_composite_bs",
        "Fierro & Lewis 1997 with the backstepping term; (4), (5)",
        "with the cross term -G^T dV/dq_e = [x_e, sin(theta_e)/K_y] added to the computed "
        "torque's auxiliary input, V_c_dot = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y "
        "- e_nu^T K_4 e_nu <= 0 for v_r > 0",
        V, nu_c, tau, target, BOX, _POSITIVE,
    )


def claims() -> list[Claim]:
    """The claims of ``kanayama_ct``, in report order."""
    return [claim_kanayama_V_dot(), claim_kanayama_reversing(), claim_fierro_lewis_ct(),
            claim_fierro_lewis_composite(), claim_fierro_lewis_corrected()]


KANAYAMA_CT = Controller(
    name="kanayama_ct",
    description="Kanayama's kinematic law backstepped into the dynamics by computed torque",
    source="Fierro & Lewis (1997), computed torque on Kanayama et al. (1990)'s control rule",
    gains=KanayamaCTGains,
    state=(),
    laws=_laws,
    claims=claims,
    heading_period=2 * math.pi,
    symbols={"K_x": K_x, "K_y": K_y, "K_theta": K_theta, "k4v": k4v, "k4w": k4w},
    # kanayama_Vdot: V_dot <= 0 needs v_r > 0 (kanayama_reversing is falsified)
    v_r_range=(0.0, math.inf),
)

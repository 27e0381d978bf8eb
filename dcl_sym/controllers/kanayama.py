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
  here by :func:`dcl_sym.core.tracking.error_dynamics`, not typed).
- R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping
  kinematics into dynamics", J. Robotic Systems 14(3):149-163, 1997: Kanayama's law as
  the velocity command (their kinematic controller, with k1, k2, k3 = K_x, K_y,
  K_theta), tracked by their computed torque (:mod:`dcl_sym.controllers._computed_torque`,
  shared with ``deluca_ct``), so that ``e_nu_dot = -K_4 e_nu``.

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
from ..core.checks import Check, Claim, RegionClaim, identity
from ..core.params import check_fields
from ._computed_torque import BOX as _CT_BOX
from ._computed_torque import (
    K_4_RULES,
    Q_E_NAMES,
    V_dot_along,
    backstepping_term,
    composite_claim,
    computed_torque,
    computed_torque_claim,
    computed_torque_laws,
    e_omega,
    e_v,
    k4v,
    k4w,
)
from .base import Controller, Laws

__all__ = [
    "KANAYAMA_BOUNDS",
    "KANAYAMA_CT",
    "KANAYAMA_GAIN_RULES",
    "KanayamaCTGains",
    "KanayamaGains",
    "claims",
    "kanayama_V",
    "kanayama_nu_c",
]

# The gains as symbols, named as the fields of the dataclasses below.
K_x, K_y, K_theta = ca.SX.sym("K_x"), ca.SX.sym("K_y"), ca.SX.sym("K_theta")

#: The checks of Kanayama's gains, for :func:`dcl_sym.core.params.check_fields`.
KANAYAMA_GAIN_RULES = {"K_x": "Kanayama et al. 1990: K_x > 0",
                       "K_y": "Kanayama et al. 1990: K_y > 0",
                       "K_theta": "Kanayama et al. 1990: K_theta > 0"}
#: Search box of the gains, of v_r > 0 (the claims' condition) and of the inner loop's
#: symbols, for the verifier.
BOX: dict[str, tuple[float, float]] = {
    "K_x": (0.5, 20.0), "K_y": (1.0, 100.0), "K_theta": (0.5, 30.0), **_CT_BOX,
    "v_r": (0.05, 2.0),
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
        check_fields(self, KANAYAMA_GAIN_RULES)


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
        check_fields(self, {**KANAYAMA_GAIN_RULES, **K_4_RULES})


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


def _laws() -> Laws:
    return computed_torque_laws(kanayama_nu_c(sym.q_e, sym.nu_r), ca.vertcat(k4v, k4w))


# ---------------------------------------------------------------- claims


def _V_dot_target(q_e: ca.SX = sym.q_e) -> ca.SX:
    """The published V_dot = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y."""
    return -K_x * q_e[0] ** 2 - sym.v_r * K_theta * ca.sin(q_e[2]) ** 2 / K_y


def claim_kanayama_V_dot(nu_c: ca.SX | None = None) -> Claim:
    """Kanayama's V_dot identity and sign for v_r > 0 (``nu_c`` default: the law)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    derived = V_dot_along(kanayama_V(sym.q_e), nu_c)
    target = _V_dot_target()
    return Claim(
        "kanayama_Vdot", "Kanayama et al. 1990, control rule and Proposition (with (5))",
        "with Kanayama's law, V_dot along (5) = -K_x x_e^2 - v_r K_theta sin^2(theta_e)/K_y"
        " <= 0 for v_r > 0 (semidefinite: 0 at x_e = theta_e = 0)",
        (identity("AD V_dot = published V_dot", derived, target),
         Check("nonpositive", "V_dot <= 0 (v_r > 0)", derived, exact=target,
               definite_in=Q_E_NAMES)),
        box=BOX, positive=_POSITIVE,
    )


def claim_kanayama_reversing(nu_c: ca.SX | None = None) -> Claim:
    """The sign for v_r < 0, which the source does not claim (the verifier falsifies it)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    derived = V_dot_along(kanayama_V(sym.q_e), nu_c)
    return Claim(
        "kanayama_reverse", "Kanayama et al. 1990 (not claimed there)",
        "Kanayama's V_dot <= 0 also for a reversing reference (v_r < 0): the law's "
        "stability argument needs v_r > 0",
        (Check("nonpositive", "V_dot <= 0 (v_r < 0)", derived, definite_in=Q_E_NAMES),),
        box={**BOX, "v_r": (-2.0, -0.05)},
        positive=_POSITIVE - {"v_r"},
    )


def claim_fierro_lewis_ct(nu_c: ca.SX | None = None, tau: ca.SX | None = None) -> Claim:
    """The computed-torque identity of ``kanayama_ct`` (or of a mutated law/torque)."""
    nu_c = kanayama_nu_c(sym.q_e, sym.nu_r) if nu_c is None else nu_c
    tau = computed_torque(nu_c, ca.vertcat(k4v, k4w)) if tau is None else tau
    return computed_torque_claim("fierro_lewis_ct", "Fierro & Lewis 1997, computed torque; (4)",
                                 nu_c, tau, ca.diag(ca.vertcat(k4v, k4w)), BOX, _POSITIVE)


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


def region_composite() -> ca.SX:
    """W = V + e_nu^T e_nu / 2 (``fl_composite``'s), e_nu = nu_c - nu, over q_e, nu,
    nu_r and the gains."""
    e = kanayama_nu_c(sym.q_e, sym.nu_r) - sym.nu
    return kanayama_V(sym.q_e) + ca.dot(e, e) / 2


#: The certified inner estimate of the region of attraction under 80 N m per wheel
#: (``fl_composite`` holds at the default gains for v_r > 1.2e-5 m/s, which the
#: figure-eight keeps); W is 2 pi periodic in theta_e, so the box is |theta_e| <= pi.
REGION_CLAIMS = (
    RegionClaim("kanayama_region", "Fierro & Lewis 1997; (4), (5), tau_max",
                "W = V + e_nu^T e_nu / 2", region_composite, lambda: ca.SX(0, 1),
                half_widths=(8.0, 8.0, math.pi, 6.0, 12.0)),
)


#: The ranges ``dcl-sym tune`` chooses Kanayama's gains in [1/s, 1/m^2, 1/m].
KANAYAMA_BOUNDS = {"K_x": (1.0, 100.0), "K_y": (5.0, 500.0), "K_theta": (2.0, 100.0)}

KANAYAMA_CT = Controller(
    name="kanayama_ct",
    description="Kanayama's kinematic law backstepped into the dynamics by computed torque",
    source="Fierro & Lewis (1997), computed torque on Kanayama et al. (1990)'s control rule",
    gains=KanayamaCTGains,
    state=(),
    laws=_laws,
    claims=claims,
    region_claims=REGION_CLAIMS,
    heading_period=2 * math.pi,
    symbols=(K_x, K_y, K_theta, k4v, k4w),
    gain_bounds={**KANAYAMA_BOUNDS, **dict.fromkeys(("k4v", "k4w"), (2.0, 200.0))},
    # kanayama_Vdot: V_dot <= 0 needs v_r > 0 (kanayama_reversing is falsified)
    v_r_range=(0.0, math.inf),
)

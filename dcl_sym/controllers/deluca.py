"""De Luca, Oriolo & Vendittelli (2001) nonlinear tracking law (the "Ramsete" of robotics
teams), with Fierro & Lewis' computed-torque inner loop (registry entry ``deluca_ct``).

Source
------
A. De Luca, G. Oriolo, M. Vendittelli, "Control of wheeled mobile robots: an
experimental overview", in RAMSETE, LNCIS 270, Springer 2001, pp. 181-226, §4.2
(nonlinear trajectory tracking): with the error q_e = Rot(theta)(q_r - q) and its
dynamics (eq. (5) of the paper, derived here),

    v_c = v_r cos(theta_e) + k1 x_e,
    omega_c = omega_r + k2 v_r sinc(theta_e) y_e + k3 theta_e,

k1, k3 > 0 (there: bounded functions of v_r, omega_r; constants here), k2 > 0 constant;
V = (k2/2)(x_e^2 + y_e^2) + theta_e^2/2 and V_dot = -k1 k2 x_e^2 - k3 theta_e^2 <= 0 for
any sign of v_r (only semidefinite in q_e; asymptotic tracking needs a persistently
exciting reference, which the source shows by Barbalat's lemma).

What was checked: the law, V and V_dot above against WPILib's ``RamseteController``
(wpilibsuite/allwpilib, ``wpimath/.../controller/RamseteController.java``), which cites
the same chapter and implements v = v_r cos e_theta + k e_x,
omega = omega_r + k e_theta + b v_r sinc(e_theta) e_y with k = 2 zeta sqrt(omega_r^2 +
b v_r^2), i.e. k2 = b, k1 = k3 = k (De Luca et al.'s experimental choice), and
sinc(x) = 1 - x^2/6 for |x| < 1e-9, else sin(x)/x.  The chapter itself is not in the
search corpora; its equation numbers could not be checked.

Default gains: WPILib's defaults b = 2 rad^2/m^2, zeta = 0.7 ("well tested"), evaluated
at the figure-eight's v_r = 1.1 m/s, omega_r = 0: k2 = 2, k1 = k3 = 2 zeta sqrt(b) v_r
= 2.2 1/s (constant gains here, so they keep their authority where v_r is small).

The law wraps theta_e to (-pi, pi] itself (theta_w = atan2(sin theta_e, cos theta_e)), so
it is 2 pi periodic.  sinc(theta_w) is written sin(theta_e)/theta_w (sin theta_e =
sin theta_w exactly), guarded by its series 1 - theta_w^2/6 for |theta_w| < 1e-4, where
the two differ by less than theta^4/120 < 1e-18, below double rounding: no 0/0 at the
goal, and CasADi's if_else_zero masks the untaken branch in values and derivatives.  The
exact proofs use the unguarded form (the guard is an opaque Piecewise to the prover);
the claim ``deluca_sinc`` checks numerically, around 0, that the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ..core import symbols as sym
from ..core.checks import Check, Claim, identity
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

__all__ = ["DELUCA_CT", "DeLucaCTGains", "claims", "deluca_V", "deluca_nu_c", "sinc",
           "wrapped_heading"]

#: The kinematic gains, named as the source.
_k1, _k2, _k3 = (ca.SX.sym(n) for n in ("k1", "k2", "k3"))
#: Radius below which sinc is its series [rad].
SINC_SERIES_BELOW = 1e-4
_DELUCA = {"k1": "De Luca et al. 2001: k1 > 0", "k2": "De Luca et al. 2001: k2 > 0",
           "k3": "De Luca et al. 2001: k3 > 0"}
_POSITIVE = frozenset({"k1", "k2", "k3", "k4v", "k4w"})


@dataclass(frozen=True)
class DeLucaCTGains:
    """Gains of De Luca et al.'s law and of the computed-torque inner loop.

    Parameters
    ----------
    k1 : float
        Longitudinal gain [1/s]; > 0.
    k2 : float
        Lateral gain [rad^2/m^2] (WPILib's b); > 0.
    k3 : float
        Heading gain [1/s]; > 0.
    k4v, k4w : float
        K_4 = diag(k4v, k4w) [1/s] of the computed torque (see
        :class:`dcl_sym.controllers.kanayama.KanayamaCTGains`, and
        :mod:`dcl_sym.controllers._computed_torque`); > 0.
    """

    k1: float = 2.2  # 1/s
    k2: float = 2.0  # rad^2/m^2
    k3: float = 2.2  # 1/s
    k4v: float = 20.0  # 1/s
    k4w: float = 20.0  # 1/s

    def __post_init__(self) -> None:
        check_fields(self, {**_DELUCA, **K_4_RULES})


def wrapped_heading(theta_e: ca.SX) -> ca.SX:
    """theta_e wrapped to (-pi, pi]: atan2(sin theta_e, cos theta_e) [rad]."""
    return ca.atan2(ca.sin(theta_e), ca.cos(theta_e))


def sinc(theta_e: ca.SX, guarded: bool = True) -> ca.SX:
    """sin(theta_w)/theta_w of the wrapped heading, as sin(theta_e)/theta_w; ``guarded``:
    the series 1 - theta_w^2/6 below :data:`SINC_SERIES_BELOW` (the compiled form)."""
    theta_w = wrapped_heading(theta_e)
    exact = ca.sin(theta_e) / theta_w
    if not guarded:
        return exact
    return ca.if_else(ca.fabs(theta_w) < SINC_SERIES_BELOW, 1 - theta_w**2 / 6, exact)


def deluca_nu_c(q_e: ca.SX, nu_r: ca.SX, guarded: bool = True) -> ca.SX:
    """De Luca et al.'s velocity command nu_c = [v_c, omega_c] (2,) [m/s, rad/s]."""
    x, y, th = q_e[0], q_e[1], q_e[2]
    v_r, omega_r = nu_r[0], nu_r[1]
    return ca.vertcat(v_r * ca.cos(th) + _k1 * x,
                      omega_r + _k2 * v_r * sinc(th, guarded) * y + _k3 * wrapped_heading(th))


def deluca_V(q_e: ca.SX) -> ca.SX:
    """V = (k2/2)(x_e^2 + y_e^2) + theta_w^2/2 [rad^2], theta_w the wrapped heading."""
    return _k2 / 2 * (q_e[0] ** 2 + q_e[1] ** 2) + wrapped_heading(q_e[2]) ** 2 / 2


def _laws() -> Laws:
    return computed_torque_laws(deluca_nu_c(sym.q_e, sym.nu_r), ca.vertcat(k4v, k4w))


# ---------------------------------------------------------------- claims


def _V_dot_target() -> ca.SX:
    return -_k1 * _k2 * sym.x_e**2 - _k3 * wrapped_heading(sym.theta_e) ** 2


def claim_deluca_V_dot(nu_c: ca.SX | None = None, nu_c_exact: ca.SX | None = None) -> Claim:
    """V_dot identity and sign, for any sign of v_r (``nu_c``: the compiled law, checked
    numerically; ``nu_c_exact``: its unguarded form, for the exact proof)."""
    if nu_c is None:
        nu_c = deluca_nu_c(sym.q_e, sym.nu_r)
        nu_c_exact = deluca_nu_c(sym.q_e, sym.nu_r, guarded=False)
    nu_c_exact = nu_c if nu_c_exact is None else nu_c_exact
    V = deluca_V(sym.q_e)
    derived = V_dot_along(V, nu_c)
    target = _V_dot_target()
    check = identity("AD V_dot = published V_dot", derived, target)
    return Claim(
        "deluca_Vdot", "De Luca, Oriolo & Vendittelli 2001, §4.2 (with (5))",
        "with De Luca et al.'s law, V_dot along (5) = -k1 k2 x_e^2 - k3 theta_e^2 <= 0 "
        "for any sign of v_r (semidefinite: 0 at x_e = theta_e = 0)",
        (Check("zero", check.what, check.expr, scale=check.scale,
               exact=V_dot_along(V, nu_c_exact) - target),
         Check("nonpositive", "V_dot <= 0", derived, exact=target, definite_in=Q_E_NAMES)),
        exact_note="exact proof with sinc unguarded (sin(theta_e)/theta_w); the guard is "
                   "checked by deluca_sinc",
    )


def claim_deluca_sinc() -> Claim:
    """The compiled (guarded) sinc equals sin(theta_w)/theta_w, around 0 and 2 pi."""
    guarded, exact = sinc(sym.theta_e), sinc(sym.theta_e, guarded=False)
    near = ca.SX.sym("theta_near")  # theta_e = 2 pi + theta_near
    return Claim(
        "deluca_sinc", "De Luca et al. 2001, sinc in omega_c; generated C",
        "the guarded sinc of the compiled law (series below 1e-4 rad) equals "
        "sin(theta_e)/theta_w, near 0 and near 2 pi",
        (identity("guarded sinc = sin/theta_w near 0", guarded, exact),
         identity("guarded sinc = sin/theta_w near 2 pi",
               ca.substitute(guarded, sym.theta_e, 2 * ca.pi + near),
               ca.substitute(exact, sym.theta_e, 2 * ca.pi + near))),
        relied_on=True,
        box={"theta_e": (-1e-3, 1e-3), "theta_near": (-1e-3, 1e-3)},
        exact_note="holds numerically (to the check's 1e-9 relative tolerance), and cannot "
                   "be proven: it is no identity. Below 1e-4 rad the guard takes the series "
                   "1 - theta_w^2/6, which falls short of sin(theta_w)/theta_w by between 0 "
                   "and theta_w^4/120 <= 8.4e-19 (the alternating Taylor series), about "
                   "1/130 of the spacing of doubles near 1; at theta_w = 0 the right side "
                   "is 0/0 and the guard gives its limit, 1. The true statement (a gap of at "
                   "most theta_w^4/120) is out of reach of the ball enclosures that prove "
                   "the margin claims: sin(theta)/theta in balls is not finite on a box that "
                   "holds 0 and elsewhere is as wide, relative to 1, as the box is relative "
                   "to theta (a box of relative width 1e-6 gives 1e-6), so a bound of 1e-18 "
                   "would take boxes of relative width 1e-18; it needs Taylor models or "
                   "Arb's own sinc",
    )


#: The gain condition of the composite V_dot with the published computed torque
#: (completing the squares): 4 k1 k4v >= k2 and 4 k3 k4w >= 1 -- constant gains, no
#: condition on v_r (unlike Kanayama's).
GAIN_CONDITION = (
    ("4 k1 k4v >= k2", {"k4v": k4v + _k2 / (4 * _k1)}),
    ("4 k3 k4w >= 1", {"k4w": k4w + 1 / (4 * _k3)}),
)
_SMALL_GAINS_BOX = {**_CT_BOX, **{n: (0.01, 2.0) for n in ("k1", "k2", "k3", "k4v", "k4w")},
                    "v_r": (-2.0, 2.0)}
_CT_BOX_ANY_V_R = {**_CT_BOX, "v_r": (-2.0, 2.0)}


def claim_deluca_ct() -> Claim:
    nu_c = deluca_nu_c(sym.q_e, sym.nu_r)
    return computed_torque_claim(
        "deluca_ct", "Fierro & Lewis 1997 computed torque on De Luca et al. 2001; (4)",
        nu_c, computed_torque(nu_c, ca.vertcat(k4v, k4w)), ca.diag(ca.vertcat(k4v, k4w)),
        _CT_BOX_ANY_V_R, _POSITIVE)


def claim_deluca_composite(corrected: bool = False) -> Claim:
    """V + e_nu^T e_nu / 2 with the published torque, or with the backstepping term
    -G^T dV/dq_e = [k2 x_e, theta_w] added (``corrected``).  Exact proofs on the
    unguarded sinc; numerics on the compiled law."""
    V = deluca_V(sym.q_e)
    target = _V_dot_target() - k4v * e_v**2 - k4w * e_omega**2
    extra = backstepping_term(V) if corrected else None
    forms = []
    for guarded in (True, False):
        nu_c = deluca_nu_c(sym.q_e, sym.nu_r, guarded)
        forms.append((nu_c, computed_torque(nu_c, ca.vertcat(k4v, k4w), extra)))
    if corrected:
        claim_id, statement, box, condition = (
            "deluca_comp_bs",
            "with the cross term [k2 x_e, theta_w] added to the computed torque's auxiliary "
            "input, V_c_dot = -k1 k2 x_e^2 - k3 theta_e^2 - e_nu^T K_4 e_nu <= 0",
            _CT_BOX_ANY_V_R, ())
    else:
        target = target + _k2 * sym.x_e * e_v + wrapped_heading(sym.theta_e) * e_omega
        claim_id, statement, box, condition = (
            "deluca_composite",
            "with the computed torque as published, V_c = V + e_nu^T e_nu / 2 has V_c_dot ="
            " V_dot(nu_c) - e_nu^T K_4 e_nu + k2 x_e e_v + theta_e e_omega <= 0",
            _SMALL_GAINS_BOX, GAIN_CONDITION)
    numeric = composite_claim(claim_id, "", statement, V, *forms[0], target, box)
    exact = composite_claim(claim_id, "", statement, V, *forms[1], target, box)
    zero, sign = numeric.checks
    return Claim(
        claim_id, "Fierro & Lewis 1997 computed torque on De Luca et al. 2001; (4), (5)",
        statement,
        (Check("zero", zero.what, zero.expr, scale=zero.scale, exact=exact.checks[0].expr),
         sign),
        condition=condition, box=box, positive=_POSITIVE,
        exact_note="exact proof with sinc unguarded; the guard is checked by deluca_sinc",
    )


def claims() -> list[Claim]:
    """The claims of ``deluca_ct``, in report order."""
    return [claim_deluca_V_dot(), claim_deluca_sinc(), claim_deluca_ct(),
            claim_deluca_composite(), claim_deluca_composite(corrected=True)]


DELUCA_CT = Controller(
    name="deluca_ct",
    description="De Luca et al.'s nonlinear tracking law (Ramsete) with computed torque",
    source="De Luca, Oriolo & Vendittelli (2001) §4.2, inner loop of Fierro & Lewis (1997)",
    gains=DeLucaCTGains,
    state=(),
    laws=_laws,
    claims=claims,
    heading_period=2 * math.pi,
    symbols=(_k1, _k2, _k3, k4v, k4w),
    box={n: (0.1, 10.0) for n in ("k1", "k2", "k3")},
    gain_bounds={**dict.fromkeys(("k1", "k2", "k3"), (0.2, 20.0)),
                 **dict.fromkeys(("k4v", "k4w"), (2.0, 200.0))},
)

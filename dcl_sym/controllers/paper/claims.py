"""Every claim of the paper, and every fact the toolkit's own design relies on, as
machine-checkable statements over the symbolic layer.

A :class:`Claim` is a conjunction of :class:`Check` objects: ``zero`` (an identity,
residual = 0 for all values) or ``nonpositive`` (a sign claim, expr <= 0, with the
variables with respect to which definiteness is classified).  A claim may carry a
``condition``: substitutions under which it is expected to hold when it fails without
them; the verifier checks both sides.

The builders take the laws as arguments, so a mutated law can be checked by the same
claim (that is how the tests show the verifier catches wrong laws).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import casadi as ca

from ...core.calculus import time_derivative
from ...core.checks import Check, Claim, MarginClaim, RegionClaim, identity
from ...core.model import (
    BODY_FRAME,
    constraint_matrix,
    reduced_coriolis,
    reduced_inertia,
    velocity_matrix,
)
from ...core.tracking import error_dynamics, error_transform, posture_error_rate
from . import printed as paper
from . import symbols as sym
from .design import close_outer_loop, omega_c_dot_design, synthesized_v_c
from .force import observer_rate, sliding_rate, sliding_surface, torque_law
from .lyapunov import V1, V3, V1_dot, V2_dot, V3_dot
from .motion import omega_c_law, omega_r_given_omega_c, stabilizer, x_bar_e

__all__ = ["CLAIM_BUILDERS", "MARGIN_CLAIMS", "REGION_CLAIMS", "derived_expressions",
           "paper_claims", "region_composite", "region_quadratic"]



def _reduce_outer(expr: ca.SX) -> ca.SX:
    """omega_r eliminated through (9), so omega_c is a free symbol (see
    :func:`dcl_sym.controllers.paper.motion.omega_r_given_omega_c`)."""
    omega_r = omega_r_given_omega_c(sym.q_e, sym.v_r, sym.omega_c)
    return ca.substitute(expr, sym.omega_r, omega_r)


_REDUCED_OUTER = (
    "exact proof with omega_c and omega_c_dot as free symbols and omega_r eliminated "
    "through (9) (one to one), which proves it for omega_c from (9)"
)

_Q_LYAP = ("x_e", "y_e", "theta_e")


# ---------------------------------------------------------------- kinematics, model


def claim_eq5(printed: Callable = paper.eq5_error_dynamics) -> Claim:
    q_e = error_transform(sym.q, sym.q_r)
    derived = posture_error_rate(sym.q, sym.q_r, sym.nu_c, sym.nu_r)
    return Claim(
        "eq5",
        "(2), (5)",
        "the error dynamics (5) are the rate of the error transform along (2)",
        (identity("derived q_e_dot = printed (5)", derived, printed(q_e, sym.nu_c, sym.nu_r)),),
    )


def claim_eq5_frame() -> Claim:
    q_e = error_transform(sym.q, sym.q_r)
    general = posture_error_rate(sym.q, sym.q_r, sym.nu, sym.nu_r)
    body = error_dynamics(q_e, sym.nu, sym.nu_r)
    return Claim(
        "eq5_frame",
        "(2), (5)",
        "the error dynamics in error coordinates (derived at the identity pose) equal the "
        "derivation at every pose (rigid-motion invariance the toolkit uses)",
        (identity("q_e_dot(q, q_r) = q_e_dot(q_e)", general, body),),
        relied_on=True,
    )


def claim_SA_null() -> Claim:
    product = velocity_matrix(sym.q).T @ constraint_matrix(sym.q).T
    return Claim(
        "SA_null",
        "(1), (2)",
        "S(q) spans the null space of the constraint: S^T(q) A^T(q) = 0",
        (identity("S^T A^T = 0", product, ca.SX.zeros(product.shape)),),
        relied_on=True,
    )


def claim_Mbar_invariant() -> Claim:
    return Claim(
        "Mbar_invariant",
        "(3), (4)",
        "M_bar and V_bar do not depend on the posture q (the compiled laws use q = 0)",
        (
            identity("M_bar(q) = M_bar(0)", reduced_inertia(sym.q), reduced_inertia(BODY_FRAME)),
            identity(
                "V_bar(q, nu) = V_bar(0, nu)",
                reduced_coriolis(sym.q, sym.nu),
                reduced_coriolis(BODY_FRAME, sym.nu),
            ),
        ),
        relied_on=True,
    )


_z = ca.SX.sym("z", 2)


def claim_Mbar_spd() -> Claim:
    asymmetry, quadratic = paper.Mbar_spd_claim(sym.q, _z)
    return Claim(
        "Mbar_spd",
        "§2.1, (3), (4)",
        "M_bar = (S^T B)^-1 S^T M S is symmetric positive definite",
        (
            Check("nonpositive", "z^T M_bar z > 0 for z != 0", -quadratic,
                  definite_in=("z_0", "z_1"), strict=True),
            Check("zero", "M_bar[0,1] = M_bar[1,0]", asymmetry, scale=ca.fabs(asymmetry)),
        ),
    )


# ---------------------------------------------------------------- outer loop


def claim_eq7(printed: Callable = paper.eq7_x_bar_e_dot) -> Claim:
    q_e_dot = error_dynamics(sym.q_e, sym.nu_c, sym.nu_r)
    rate = time_derivative(
        x_bar_e(sym.q_e, sym.omega_c), [(sym.q_e, q_e_dot), (sym.omega_c, sym.omega_c_dot)]
    )
    return Claim(
        "eq7",
        "(5), (6), (7)",
        "(7) is the rate of x_bar_e (6) along (5), omega_c a signal with rate omega_c_dot",
        (identity("d/dt x_bar_e = printed (7)", rate,
               printed(sym.q_e, q_e_dot, sym.omega_c, sym.omega_c_dot)),),
    )


def claim_omega_c_dot(printed: Callable = paper.omega_c_dot_printed) -> Claim:
    return Claim(
        "omega_c_dot",
        "(5), (9), Theorem 1",
        "the printed omega_c_dot is the rate of (9) along (5) with nu = nu_c",
        (identity("AD rate of (9) = printed omega_c_dot", omega_c_dot_design(),
               printed(sym.q_e, sym.nu_r, sym.nu_r_dot, sym.omega_c)),),
    )


def claim_V1_dot_expansion(printed: Callable = paper.V1_dot_expanded_printed) -> Claim:
    return Claim(
        "V1_dot_expansion",
        "(5)-(7), proof of Theorem 1",
        "the expansion of V1_dot before (9), (10) are substituted",
        (identity("AD V1_dot = printed expansion", V1_dot(),
               printed(sym.q_e, sym.nu_c, sym.nu_r, sym.omega_c_dot)),),
    )


def claim_V1_pd() -> Claim:
    value = V1(sym.q_e, omega_c_law(sym.q_e, sym.nu_r))
    return Claim(
        "V1_pd",
        "proof of Theorem 1",
        "V1 is positive definite and radially unbounded in q_e",
        (Check("nonpositive", "V1 > 0 for q_e != 0", -value, definite_in=_Q_LYAP, strict=True),),
        box={"theta_e": (-4.5 * ca.pi, 4.5 * ca.pi)},
    )


def _theorem1(claim_id: str, statement: str, v_c_law: ca.SX, omega_c_dot: ca.SX,
              relied_on: bool, display: Mapping[str, ca.SX]) -> Claim:
    target = paper.V1_dot_printed(sym.q_e, sym.omega_c)
    closed = close_outer_loop(V1_dot(), v_c_law, omega_c_dot)
    closed_target = close_outer_loop(target, v_c_law, omega_c_dot)
    # with the law, omega_c and omega_c_dot still free: the form for the exact proof
    along = ca.substitute(V1_dot(), sym.v_c, v_c_law)
    return Claim(
        claim_id,
        "(5)-(10), Theorem 1",
        statement,
        (
            identity("V1_dot = printed V1_dot", closed, closed_target,
                  exact=_reduce_outer(along - target)),
            Check("nonpositive", "V1_dot <= 0", closed, exact=target, definite_in=_Q_LYAP),
        ),
        relied_on=relied_on,
        exact_note=_REDUCED_OUTER,
        display=display,
    )


def claim_thm1(v_c_law: ca.SX | None = None, omega_c_dot: ca.SX | None = None) -> Claim:
    """Theorem 1 with the printed laws (9), (10) and the printed omega_c_dot."""
    if v_c_law is None:
        v_c_law = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
    if omega_c_dot is None:
        omega_c_dot = paper.omega_c_dot_printed(sym.q_e, sym.nu_r, sym.nu_r_dot, sym.omega_c)
    return _theorem1(
        "thm1",
        "with (9) and (10) as printed, V1_dot = -k2 x_bar_e^2 - k1 y_e^2 2 delta omega_c^2/"
        "(1 + omega_c^2) - k4/k3 sin^2(theta_e/2) <= 0",
        v_c_law, omega_c_dot, relied_on=False, display={},
    )


def claim_thm1_synth(v_c_law: ca.SX | None = None) -> Claim:
    """Theorem 1 with the toolkit's synthesized v_c."""
    v_c_law = synthesized_v_c() if v_c_law is None else v_c_law
    printed = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
    return _theorem1(
        "thm1_synth",
        "with (9) and the synthesized v_c, V1_dot equals the printed V1_dot and is <= 0",
        v_c_law, omega_c_dot_design(), relied_on=True,
        display={"v_c - v_c(10)": _reduce_outer(v_c_law - printed)},
    )


# ---------------------------------------------------------------- inner loop

_S_LYAP = ("s_v", "s_omega")
_V3_LYAP = _S_LYAP + ("tau_tilde_l", "tau_tilde_r")
_D0 = ("d = 0 (mass centre on the axle: V_bar = 0)", {"d": 0.0})
_C_EQUAL = ("c1 = c2 (c commutes with M_bar)", {"c2": sym.c1})
_TAU_CONST = ("tau_d is constant (tau_d_dot = 0)", {"tau_dl_dot": 0.0, "tau_dr_dot": 0.0})


def _in_sliding_coordinates(expr: ca.SX) -> ca.SX:
    """nu = nu_c - (S - c int_e): the robot's velocity through the sliding variable, so
    that a derivative is a function of S (and int_e, nu_c, ...)."""
    nu = sym.nu_c - (sym.s - ca.diag(ca.vertcat(sym.c1, sym.c2)) @ sym.int_e)
    return ca.substitute(expr, sym.nu, nu)


def _law_args(disturbance: ca.SX) -> tuple:
    return (sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, disturbance)


def claim_eq13() -> Claim:
    derived = sliding_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau, sym.tau_d)
    printed = paper.eq13_sliding_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau,
                                      sym.tau_d)
    return Claim(
        "eq13", "(4), (11), (13)",
        "(13) is the rate of the sliding variable (11) along the plant (4)",
        (identity("AD S_dot = printed (13)", derived, printed),),
        condition=(_D0,),
    )


def claim_eq12() -> Claim:
    return Claim(
        "eq12", "(4), (11), (12)",
        "the printed torque (12) is the torque that gives the reaching law on the plant (4)",
        (identity("derived torque = printed (12)", torque_law(*_law_args(sym.tau_d)),
               paper.eq12_torque(*_law_args(sym.tau_d))),),
        condition=(_D0, _C_EQUAL),
    )


def claim_eq14() -> Claim:
    return Claim(
        "eq14", "(4), (11), (14)",
        "the printed torque (14) is the certainty-equivalence torque for the estimate",
        (identity("derived torque = printed (14)", torque_law(*_law_args(sym.tau_hat_d)),
               paper.eq14_torque(*_law_args(sym.tau_hat_d))),),
        condition=(_D0, _C_EQUAL),
    )


def claim_eq15() -> Claim:
    surface = sliding_surface(sym.nu_c, sym.nu, sym.int_e)
    derived = observer_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e)
    return Claim(
        "eq15", "(15), Theorem 3",
        "the printed observer (15) is the law that cancels the estimation cross term of V3",
        (identity("derived observer = printed (15)", derived,
                  paper.eq15_observer(sym.q, surface)),),
    )


def _theorem2(claim_id: str, statement: str, law: ca.SX, relied_on: bool,
              condition: bool) -> Claim:
    closed = _in_sliding_coordinates(V2_dot(sym.q, sym.nu_c_dot, law, sym.tau_d))
    target = paper.V2_dot_printed(sym.s)
    return Claim(
        claim_id, "(4), (11)-(13), Theorem 2", statement,
        (
            identity("V2_dot = printed V2_dot", closed, target),
            Check("nonpositive", "V2_dot <= 0", closed, exact=target, definite_in=_S_LYAP),
        ),
        relied_on=relied_on,
        condition=(_D0, _C_EQUAL) if condition else (),
    )


def claim_thm2(law: ca.SX | None = None) -> Claim:
    """Theorem 2 with the printed torque (12)."""
    law = paper.eq12_torque(*_law_args(sym.tau_d)) if law is None else law
    return _theorem2(
        "thm2", "with (12), V2_dot = -sigma1 S^T tanh(kappa S) - sigma2 S^T S <= 0",
        law, relied_on=False, condition=True,
    )


def claim_thm2_synth(law: ca.SX | None = None) -> Claim:
    """Theorem 2 with the toolkit's derived torque."""
    law = torque_law(*_law_args(sym.tau_d)) if law is None else law
    return _theorem2(
        "thm2_synth", "with the derived torque, V2_dot equals the printed V2_dot and is <= 0",
        law, relied_on=True, condition=False,
    )


def _theorem3(claim_id: str, statement: str, law: ca.SX, observer: ca.SX, relied_on: bool,
              condition: tuple) -> Claim:
    closed = V3_dot(sym.q, sym.nu_c_dot, law, observer)
    closed = ca.substitute(closed, sym.tau_hat_d, sym.tau_d + sym.tau_tilde_d)
    closed = _in_sliding_coordinates(closed)
    target = paper.V3_dot_printed(sym.s)
    return Claim(
        claim_id, "(4), (11), (14)-(16), Theorem 3", statement,
        (
            identity("V3_dot = printed V3_dot", closed, target),
            Check("nonpositive", "V3_dot <= 0", closed, exact=target, definite_in=_V3_LYAP),
        ),
        relied_on=relied_on, condition=condition,
    )


def claim_thm3(law: ca.SX | None = None, observer: ca.SX | None = None) -> Claim:
    """Theorem 3 with the printed torque (14) and observer (15)."""
    law = paper.eq14_torque(*_law_args(sym.tau_hat_d)) if law is None else law
    if observer is None:
        observer = paper.eq15_observer(sym.q, sliding_surface(sym.nu_c, sym.nu, sym.int_e))
    return _theorem3(
        "thm3", "with (14) and (15), V3_dot = -sigma1 S^T tanh(kappa S) - sigma2 S^T S <= 0",
        law, observer, relied_on=False,
        condition=(_D0, _C_EQUAL, _TAU_CONST),
    )


def claim_thm3_synth(law: ca.SX | None = None, observer: ca.SX | None = None) -> Claim:
    """Theorem 3 with the toolkit's derived torque and observer."""
    law = torque_law(*_law_args(sym.tau_hat_d)) if law is None else law
    if observer is None:
        observer = observer_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e)
    return _theorem3(
        "thm3_synth",
        "with the derived torque and observer, V3_dot equals the printed V3_dot and is <= 0",
        law, observer, relied_on=True, condition=(_TAU_CONST,),
    )


# ---------------------------------------------------------------- the whole loop

#: The weight of V3 in the composite V1 + w V3 [s^2]: any w > 0.
_w = ca.SX.sym("w")
_COMPOSITE_LYAP = _Q_LYAP + _V3_LYAP + ("e_v", "e_omega")


def _V1_along_actual() -> tuple[ca.SX, list, ca.SX, ca.SX]:
    """(omega_c of (9), the motion along the actual nu, V1's rate along it, affine in
    nu (Theorem 1's at nu = nu_c), and its coefficient dV1_dot/dnu, (1, 2))."""
    omega_c = omega_c_law(sym.q_e, sym.nu_r)
    motion = [(sym.q_e, error_dynamics(sym.q_e, sym.nu, sym.nu_r)), (sym.nu_r, sym.nu_r_dot)]
    V1_rate = time_derivative(V1(sym.q_e, omega_c), motion)
    return omega_c, motion, V1_rate, ca.jacobian(V1_rate, sym.nu)


def claim_composite(v_c_law: ca.SX | None = None, law: ca.SX | None = None,
                    observer: ca.SX | None = None) -> Claim:
    """V1 + w V3 along the full closed loop of the derived laws: the robot at its actual
    velocity nu = nu_c - e_nu (Theorem 1 takes nu = nu_c), the inner loop driving e_nu,
    tau_d constant (as ``thm3_synth`` needs); in the variables (q_e, S, tau_tilde_d,
    e_nu), int_e_nu = c^-1 (S - e_nu) by (11)."""
    v_c_law = synthesized_v_c() if v_c_law is None else v_c_law
    law = torque_law(*_law_args(sym.tau_hat_d)) if law is None else law
    if observer is None:
        observer = observer_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e)
    nu_c = close_outer_loop(ca.vertcat(v_c_law, sym.omega_c), v_c_law)
    omega_c, motion, V1_rate, coupling = _V1_along_actual()
    actual = nu_c - sym.e_nu
    nu_c_dot = time_derivative(nu_c, [*motion, (sym.nu_r_dot, sym.nu_r_ddot)])
    inner = V3_dot(sym.q, sym.nu_c_dot, law, observer)
    inner = ca.substitute(inner, sym.tau_hat_d, sym.tau_d + sym.tau_tilde_d)
    inner = ca.substitute(_in_sliding_coordinates(inner), sym.tau_d_dot, ca.SX.zeros(2))
    c = ca.diag(ca.vertcat(sym.c1, sym.c2))
    loop = ca.substitute([ca.substitute(V1_rate, sym.nu, actual) + _w * inner],
                         [sym.int_e], [ca.solve(c, sym.s - sym.e_nu)])[0]
    loop = ca.substitute([loop], [sym.nu_c_dot], [ca.substitute(nu_c_dot, sym.nu, actual)])[0]
    loop = ca.substitute(loop, sym.nu_c, nu_c)
    target = (paper.V1_dot_printed(sym.q_e, omega_c) + _w * paper.V3_dot_printed(sym.s)
              - coupling @ sym.e_nu)
    # exactly: Theorem 1's residual (omega_c free, as thm1_synth), Theorem 3's (nu_c free)
    thm1 = _reduce_outer(ca.substitute(V1_dot(), sym.v_c, v_c_law)
                         - paper.V1_dot_printed(sym.q_e, sym.omega_c))
    thm3 = inner - paper.V3_dot_printed(sym.s)
    on_surface = [sym.s, sym.tau_tilde_d], [ca.SX.zeros(2), ca.SX.zeros(2)]
    return Claim(
        "paper_composite", "(5), (9), (11), (14)-(16), Theorems 1-3",
        "V = V1 + w V3 (some w > 0) is a Lyapunov function of the whole closed loop, the "
        "robot at its actual velocity nu = nu_c - e_nu, tau_d constant: V_dot = "
        "V1_dot_printed + w V3_dot_printed - (dV1_dot/dnu) e_nu <= 0",
        (
            identity("V_dot = V1_dot_printed + w V3_dot_printed - (dV1_dot/dnu) e_nu", loop,
                     target, exact=ca.vertcat(thm1, thm3)),
            # the form the identity proves equal, where V3's part vanishes and w with it
            Check("nonpositive", "on S = 0, tau_tilde_d = 0 (V3 = 0, no w): V_dot <= 0",
                  ca.substitute([target], *on_surface)[0],
                  definite_in=_Q_LYAP + ("e_v", "e_omega")),
            Check("nonpositive", "V_dot <= 0", loop, exact=target,
                  definite_in=_COMPOSITE_LYAP),
        ),
        condition=(("nu = nu_c (e_nu = 0: Theorem 1's assumption)",
                    {"e_v": 0.0, "e_omega": 0.0}),),
        box={"w": (0.01, 100.0), "e_v": (-2.0, 2.0), "e_omega": (-2.0, 2.0)},
        positive=frozenset({"w"}),
    )


#: Builders of the paper's claims, in report order.
CLAIM_BUILDERS: tuple[Callable[[], Claim], ...] = (
    claim_SA_null,
    claim_Mbar_invariant,
    claim_Mbar_spd,
    claim_eq5,
    claim_eq5_frame,
    claim_eq7,
    claim_omega_c_dot,
    claim_V1_dot_expansion,
    claim_V1_pd,
    claim_thm1,
    claim_thm1_synth,
    claim_eq13,
    claim_eq12,
    claim_thm2,
    claim_thm2_synth,
    claim_eq14,
    claim_eq15,
    claim_thm3,
    claim_thm3_synth,
    claim_composite,
)


def paper_claims() -> list[Claim]:
    """The paper's claims (:data:`CLAIM_BUILDERS`), each built afresh, in report order."""
    return [build() for build in CLAIM_BUILDERS]


#: The stability claims of the toolkit's derived laws at the paper's gains, decided by
#: :mod:`dcl_sym.verify.margins`: the continuous inner loop (e_nu, int e_nu, tau_tilde_d)
#: is Hurwitz, and the controller step sampled at 1 kHz (the rate of the firmware and of
#: the ``paper_sampled`` scenario) is stable without lag and with one sample of velocity
#: lag (the last is the finding that it is not).
MARGIN_CLAIMS: tuple[MarginClaim, ...] = (
    MarginClaim("paper_inner_lti", "(4), (11), (14), (15)", relied_on=True),
    MarginClaim("paper_1khz", "(4), (11)-(15), sampled", rate=1000.0, relied_on=True),
    MarginClaim("paper_1khz_lag1", "(4), (11)-(15), sampled", rate=1000.0, delay=1),
)


# ---------------------------------------------------------------- under torque limits

#: The weights of the composite of :data:`REGION_CLAIMS`: W = V1 + w V3 + rho/2 |int
#: e_nu|^2.  V1 + w V3 alone is no Lyapunov function of the whole loop (paper_composite:
#: on S = 0 the coupling x_bar_e e_v is unopposed, and e_nu = -c int e_nu is free); the
#: term in int e_nu gives W_dot the part -rho c |int e_nu|^2 + rho int e_nu^T S, and
#: completing the squares at zero error in (x_bar_e, int e_v) needs rho > c1/(4 k2) (0.5
#: at the default gains), in (sin(theta_e/2), int e_omega) rho > c2/(4 k3 k4), then w
#: large enough for S.  Where omega_c = 0 (the figure-eight's inflections) V1_dot has no
#: y_e^2 term and the cross terms bound the level whatever the weights.
REGION_WEIGHTS = {"w": 0.5, "rho": 30.0}


def region_composite(w: float = REGION_WEIGHTS["w"], rho: float = REGION_WEIGHTS["rho"]
                     ) -> ca.SX:
    """W = V1 + w V3 + rho/2 |int e_nu|^2 over the symbols of the derived laws (q_e,
    nu, the reference signals, int_e_nu, tau_hat_d, the gains) and tau_d."""
    nu_c = close_outer_loop(ca.vertcat(synthesized_v_c(), sym.omega_c), synthesized_v_c())
    surface = sliding_surface(nu_c, sym.nu, sym.int_e)
    return (V1(sym.q_e, omega_c_law(sym.q_e, sym.nu_r))
            + w * V3(surface, sym.tau_hat_d - sym.tau_d)
            + rho / 2 * ca.dot(sym.int_e, sym.int_e))


def region_quadratic(g: ca.SX, w: float = REGION_WEIGHTS["w"],
                     rho: float = REGION_WEIGHTS["rho"]) -> dict[str, ca.SX | float]:
    """W_dot of :func:`region_composite` as a quadratic form where the wheels are within
    their limits and the integrators run: W_dot = phi^T Q phi + R.

    phi = (x_bar_e, omega_c y_e, sin(theta_e/2), e_nu, int_e_nu) [m, rad/s m, -, m/s,
    rad/s, m, rad]; tau_tilde_d drops out (the observer cancels it).  Q (7, 7) is written
    in the free variables f = (x_bar_e, y_e, theta_e, omega_c, v_r) (and the gains), each
    bound to its expression (``bind``: omega_c by (9)); R = -w sigma1 sum_i (S_i
    tanh(kappa S_i) - g kappa S_i^2) holds the rest of the sliding term, S = e_nu + c
    int_e_nu, and R <= 0 where g <= tanh(kappa |S_i|) / (kappa |S_i|) (tanh(x)/x is even
    and falls with |x|).  Writing omega_c y_e, not y_e, keeps Q definite where omega_c =
    0 (the figure-eight's inflections), where W_dot has no y_e^2 term.

    Parameters
    ----------
    g : casadi.SX
        The lower bound of tanh(kappa S_i) / (kappa S_i) Q is written with, in (0, 1].
    w, rho : float
        The weights of :func:`region_composite`.

    Returns
    -------
    dict
        ``phi`` (7,); ``Q`` (7, 7) over ``free`` (5,), ``bind`` (5,) their expressions
        in q_e, nu_r and the gains; ``R`` and ``rate`` (1,): V1_dot_printed + w
        V3_dot_printed - (dV1_dot/dnu) e_nu + rho int_e_nu^T e_nu, the form the loop of
        ``paper_composite`` is proven equal to plus the integral term's rate, so that
        rate - phi^T Q(bind) phi - R is identically zero; ``part`` V1 over ``free``
        (W >= V1: {W <= c} lies in {V1 <= c}); ``w`` (W >= w |S|^2 / 2); ``kappa``
        the gain of R's tanh; ``words`` phi in words; ``normalized`` (xi, c, errors):
        the errors of {W <= c} as the image of the unit ball |xi| <= 1 (see
        ``_normalized`` in this module).
    """
    omega_c, _, _, coupling = _V1_along_actual()
    x_bar, u = ca.SX.sym("x_bar_e"), sym.omega_c
    y_e, theta_e = sym.q_e[1], sym.q_e[2]
    a = stabilizer(u)
    a_u = ca.jacobian(a, u)
    u_q = ca.jacobian(omega_c, sym.q_e)  # free of omega_r: (0, du/dy_e, du/dtheta_e)
    x_e = x_bar + a * y_e
    # the coupling x_bar_e e_v + (a y_e^2 + x_bar_e (x_e dx_bar/dy_e + dx_bar/dtheta_e)
    # + sin(theta_e/2)/k3) e_omega, a y_e^2 = 2 k1 delta (omega_c y_e) y_e / (1 + omega_c^2)
    x_bar_y = -a - y_e * a_u * u_q[1]
    x_bar_theta = -y_e * a_u * u_q[2]
    gain = sym.sigma2 + sym.sigma1 * sym.kappa * g
    c = (sym.c1, sym.c2)
    Q = ca.SX.zeros(7, 7)
    Q[0, 0], Q[1, 1] = -sym.k2, -2 * sym.k1 * sym.delta / (1 + u**2)
    Q[2, 2] = -sym.k4 / sym.k3
    Q[0, 3] = 1 / 2
    Q[0, 4] = (x_e * x_bar_y + x_bar_theta) / 2
    Q[1, 4] = sym.k1 * sym.delta * y_e / (1 + u**2)
    Q[2, 4] = 1 / (2 * sym.k3)
    for i in range(2):
        Q[3 + i, 3 + i] = -w * gain
        Q[3 + i, 5 + i] = -w * gain * c[i] + rho / 2
        Q[5 + i, 5 + i] = -w * gain * c[i] ** 2
    Q = ca.triu(Q) + ca.triu(Q, False).T
    surface = sym.e_nu + ca.vertcat(sym.c1 * sym.int_e[0], sym.c2 * sym.int_e[1])
    R = -w * sym.sigma1 * sum(surface[i] * ca.tanh(sym.kappa * surface[i])
                              - g * sym.kappa * surface[i] ** 2 for i in range(2))
    rate = (paper.V1_dot_printed(sym.q_e, omega_c) + w * paper.V3_dot_printed(surface)
            - coupling @ sym.e_nu + rho * ca.dot(sym.int_e, sym.e_nu))
    phi = ca.vertcat(x_bar_e(sym.q_e, omega_c), omega_c * y_e, ca.sin(theta_e / 2),
                     sym.e_nu, sym.int_e)
    free = ca.vertcat(x_bar, y_e, theta_e, u, sym.v_r)
    bind = ca.vertcat(phi[0], y_e, theta_e, omega_c, sym.v_r)
    part = x_bar**2 / 2 + y_e**2 / 2 + 2 / sym.k3 * (1 - ca.cos(theta_e / 2))
    return {"phi": phi, "Q": Q, "free": free, "bind": bind, "R": R, "rate": rate,
            "part": part, "w": w, "kappa": sym.kappa,
            "words": "(x_bar_e, omega_c y_e, sin(theta_e/2), e_nu, int e_nu)",
            "normalized": _normalized(w, rho)}


#: The normalized coordinates of {W <= c} and the level.
_XI, _LEVEL = ca.SX.sym("xi", 9), ca.SX.sym("level")


def _normalized(w: float, rho: float) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(xi (9,), c, the errors (q_e, e_nu, int_e_nu, tau_hat_d - tau_d) (9,) in xi, c,
    nu_r and the gains): W splits as V1 + w |S|^2 / 2 + w |tau_tilde_d|^2 / (2 mu) + rho/2
    |int e_nu|^2, V1 = x_bar_e^2 / 2 + y_e^2 / 2 + (4 / k3) sin^2(theta_e / 4), so with

        xi = (x_bar_e, y_e, sqrt(8 / k3) sin(theta_e / 4), sqrt(w) S,
              sqrt(w / mu) tau_tilde_d, sqrt(rho) int e_nu) / sqrt(2 c)

    W = c |xi|^2: the component of {W <= c} with theta_e in (-2 pi, 2 pi) is the image
    of the unit ball (theta_e = 4 asin(.), x_e = x_bar_e + a(omega_c) y_e, omega_c by
    (9) free of x_e, e_nu = S - c int e_nu)."""
    s = ca.sqrt(2 * _LEVEL)
    y_e = s * _XI[1]
    theta_e = 4 * ca.asin(s * _XI[2] / ca.sqrt(8 / sym.k3))
    q_e = ca.vertcat(0, y_e, theta_e)
    x_e = s * _XI[0] + stabilizer(omega_c_law(q_e, sym.nu_r)) * y_e
    surface = s * _XI[3:5] / math.sqrt(w)
    integral = s * _XI[7:9] / math.sqrt(rho)
    tau_tilde = s * _XI[5:7] / ca.sqrt(w / sym.mu)
    e_nu = surface - ca.vertcat(sym.c1 * integral[0], sym.c2 * integral[1])
    return _XI, _LEVEL, ca.vertcat(x_e, y_e, theta_e, e_nu, integral, tau_tilde)


#: The certified inner estimate of the region of attraction of the derived laws under
#: 80 N m per wheel, decided by :mod:`dcl_sym.verify.region`.
REGION_CLAIMS: tuple[RegionClaim, ...] = (
    RegionClaim(
        "paper_region", "(5), (9), (11), (14)-(16), tau_max",
        f"W = V1 + {REGION_WEIGHTS['w']:g} V3 + {REGION_WEIGHTS['rho']:g}/2 |int e_nu|^2",
        region_composite, lambda: ca.vertcat(0, 0, sym.tau_d),
        half_widths=(8.0, 8.0, 2 * ca.pi, 6.0, 12.0, 3.0, 3.0, 150.0, 150.0),
        quadratic=region_quadratic,
    ),
)


def derived_expressions() -> dict[str, ca.SX]:
    """The derived expressions of the paper's design the verification report shows
    (the descriptor's ``derived``): LaTeX label -> SX."""
    return {
        r"\dot q_e \text{ (5), derived}": error_dynamics(sym.q_e, sym.nu_c, sym.nu_r),
        r"\dot\omega_c \text{ (by AD of (9) along (5))}": omega_c_dot_design(),
        r"v_c \text{ (synthesized from Theorem 1)}": synthesized_v_c(),
        r"\bar M": reduced_inertia(BODY_FRAME),
        r"\bar V_m": reduced_coriolis(BODY_FRAME, sym.nu),
        r"\tau \text{ (derived, observer form)}": torque_law(
            BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e, sym.tau_hat_d
        ),
        r"\dot{\hat\tau}_d \text{ (derived observer)}": observer_rate(
            BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e
        ),
    }

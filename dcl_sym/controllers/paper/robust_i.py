"""``paper_robust`` with each wheel's radius estimated on line from the posture error
(registry entry ``paper_robust_i``): the outer loop's error dynamics (5) extended by the
wheels' radius errors, the backstepping argument of Theorem 1 redone for them.

Why: on a robot whose wheels are not the model's, the encoders' velocity is the true one
scaled by r_model / r_plant.  ``paper_robust``'s inner loop makes that measured velocity
track nu_c exactly (its integral sliding surface), so the robot moves at about
(r_plant / r_model) nu_c: a bias in the velocity the outer loop commands.  Its outer
loop is proportional (Theorem 1 has no integral state), so the bias leaves a steady
posture error of about b / k2 (10.4 mm RMS on ``encoder_lag`` at +2 %): no gain
removes it, a larger one only shrinks it.

**The extended error dynamics.**  A robot whose wheels are (1 + eps_i) times the
model's, its encoders read through the model's radius, moves at
:func:`robot_velocity` = T^-1 diag(1 + eps) T nu_meas (T the model's wheel map).  The
controller commands nu_cmd = :func:`radius_command` (nu_c, eps_hat) = T^-1 diag(1 +
eps_hat)^-1 T nu_c, so that (5) is driven by nu_c + T^-1 diag(eps_tilde / (1 + eps_hat))
T nu_c, affine in the estimates' error eps_tilde = eps - eps_hat.  With

    V = W + eps_tilde^T eps_tilde / (2 gamma),   W = e_i^2 ln(1 + V1 / e_i^2)

(:func:`normalized_V1`, V1 of Theorem 1 with omega_c of (9); W is V1 near the path and
radially unbounded, its gradient V1's over 1 + V1 / e_i^2), the law
eps_hat_dot = gamma (d W_dot / d eps_tilde)^T (:func:`adaptation_rate`, by AD; exact, as
W_dot is affine in eps_tilde) cancels eps_tilde in V_dot, and V_dot = the printed V1_dot
/ (1 + V1 / e_i^2) <= 0 for any positive gains and any radii (claim ``robust_i_thm1``).
The gradient vanishes at q_e = 0, so the estimates hold where the error does.  The
normalization keeps the initial transient from winding them up (with V1 itself the
transient of ``encoder_lag`` left 11 mm after 5 s with exact radii).

**The inner loop** is ``paper_robust``'s
(:func:`dcl_sym.controllers.paper.robust.inner_laws`) at nu_cmd, its rate by AD along
the motion at nu_c (the robot's motion when the estimates are right) and the estimates'
law: Theorem 2 on the controller's model holds for it for any outer command and any rate
of the estimates (claim ``robust_i_thm2``).

Why a sibling and not a change of ``paper_robust``: every shipped result of
``paper_robust`` (its claims, margins, generated C, firmware table, tuned scenarios and
compare tables) stays bit-identical, and the comparison with and without the estimates
is a registry lookup.  See docs/guide/paper-robust.md (*Structure for a radius error*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ...core.calculus import time_derivative
from ...core.checks import Check, Claim, MarginClaim, identity
from ...core.model import BODY_FRAME, plant_acceleration
from ...core.params import check_fields
from ...core.tracking import error_dynamics
from ..base import Controller, Laws
from ..kanayama_pi import wheel_speeds
from . import printed as paper
from . import symbols as sym
from .claims import _REDUCED_OUTER, _reduce_outer
from .controller import laws_in_error_coordinates
from .design import close_outer_loop, synthesized_v_c
from .force import integral_gain
from .lyapunov import V1, V2, V1_dot
from .motion import omega_c_law
from .robust import BOX as _ROBUST_BOX
from .robust import PAPER_ROBUST, RobustGains, inner_laws, nu_hat, outer_command

__all__ = ["MARGIN_CLAIMS", "PAPER_ROBUST_I", "RobustIGains", "adaptation_rate", "claims",
           "normalized_V1", "radius_command", "robot_velocity"]

# The estimates of each wheel's relative radius error, eps = r_wheel / r - 1 [1], and
# their gains: the adaptation rate gamma [1/m^2] and the error scale e_i [m].
eps_hat_l, eps_hat_r = ca.SX.sym("eps_hat_l"), ca.SX.sym("eps_hat_r")
eps_hat = ca.vertcat(eps_hat_l, eps_hat_r)
gamma, e_i = ca.SX.sym("gamma"), ca.SX.sym("e_i")
# The estimates' error eps_tilde = eps - eps_hat (the claims' coordinate).
eps_tilde = ca.SX.sym("eps_tilde", 2)
# The estimates' rate as a free symbol [1/s] (Theorem 2 holds for any).
eps_hat_dot = ca.SX.sym("eps_hat_dot", 2)

#: The default adaptation rate [1/m^2] and error scale [m] (see RobustIGains).
GAMMA, E_I = 4.0, 0.02


@dataclass(frozen=True)
class RobustIGains(RobustGains):
    """Gains of ``paper_robust_i``: those of ``paper_robust``
    (:class:`~dcl_sym.controllers.paper.robust.RobustGains`, the same defaults) and the
    radius estimate's.

    Parameters
    ----------
    gamma : float
        Adaptation rate of the radius estimates [1/m^2]; > 0.  Near the path at speed
        v_r the common mode's error obeys x_e_ddot + k2 x_e_dot + gamma v_r^2 / 2 x_e = 0:
        the default 4 damps it critically at k2 = 2, v_r = 0.71 m/s (the figure-eight's
        mean speed).
    e_i : float
        Error scale [m] of the normalized Lyapunov function e_i^2 ln(1 + V1 / e_i^2):
        the estimates adapt at their full rate for V1 << e_i^2 (posture errors of a few
        e_i), and at e_i^2 / V1 of it in a large transient, so that the transient does
        not wind them up; > 0.  Default 0.02 m.
    """

    gamma: float = GAMMA
    e_i: float = E_I

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, dict.fromkeys(("gamma", "e_i"), "the extended Theorem 1"))


def _wheel_map() -> ca.SX:
    """T (2, 2): the wheel speeds [rad/s] of a robot moving with nu, T nu
    (:func:`dcl_sym.controllers.kanayama_pi.wheel_speeds`)."""
    return ca.jacobian(wheel_speeds(sym.nu), sym.nu)


def robot_velocity(nu_measured: ca.SX, eps: ca.SX) -> ca.SX:
    """The velocity (2,) [m/s, rad/s] of a robot whose wheels are (1 + eps_i) times the
    model's, where its encoders read ``nu_measured`` through the model's radius:
    T^-1 diag(1 + eps) T nu_measured."""
    T = _wheel_map()
    return ca.solve(T, (1 + eps) * (T @ nu_measured))


def radius_command(nu_c: ca.SX, eps: ca.SX) -> ca.SX:
    """The measured velocity (2,) that moves a robot with wheels (1 + eps_i) times the
    model's at ``nu_c``: T^-1 diag(1 + eps)^-1 T nu_c (the inverse of
    :func:`robot_velocity`)."""
    return ca.solve(_wheel_map(), _wheel_command(nu_c, eps))


def _wheel_command(nu_c: ca.SX, eps: ca.SX) -> ca.SX:
    """The wheel command phi (2,) [rad/s]: the wheel speeds the encoders read when a
    robot with wheels (1 + eps_i) times the model's moves at ``nu_c``, T nu_c / (1 +
    eps) (:func:`radius_command` is T^-1 phi)."""
    return (_wheel_map() @ nu_c) / (1 + eps)


def _wheel_command_rate(nu_c: ca.SX, nu_c_dot: ca.SX, eps: ca.SX, eps_dot: ca.SX) -> ca.SX:
    """d/dt of the wheel command phi = :func:`_wheel_command` (2,) [rad/s^2] along
    nu_c_dot and eps_dot, by the quotient rule: (T nu_c_dot - phi eps_dot) / (1 + eps),
    one division per wheel where AD of the quotient takes three (the firmware step
    evaluates it up to three times per call).  ``robust_i_thm2`` fails unless it is the
    rate of phi; ``tests/controllers/paper/test_robust_i.py`` compares it with AD's."""
    return (_wheel_map() @ nu_c_dot - _wheel_command(nu_c, eps) * eps_dot) / (1 + eps)


def _V1_closed() -> ca.SX:
    """V1 with omega_c of (9): a function of q_e, nu_r and the gains."""
    return V1(sym.q_e, omega_c_law(sym.q_e, sym.nu_r))


def normalized_V1() -> ca.SX:
    """e_i^2 ln(1 + V1 / e_i^2) [m^2]: V1 near q_e = 0, radially unbounded, growing as
    ln V1 in a large transient."""
    return e_i**2 * ca.log(1 + _V1_closed() / e_i**2)


def _along(expr: ca.SX, nu: ca.SX) -> ca.SX:
    """d/dt expr along (5) with the robot moving at ``nu`` and the reference."""
    return time_derivative(expr, [(sym.q_e, error_dynamics(sym.q_e, nu, sym.nu_r)),
                                  (sym.nu_r, sym.nu_r_dot)])


def _true_velocity(nu_c: ca.SX) -> ca.SX:
    """The robot's velocity under the command for nu_c at the estimates eps_hat, when its
    wheels are eps_hat + eps_tilde off: nu_c where eps_tilde = 0, affine in eps_tilde."""
    return robot_velocity(radius_command(nu_c, eps_hat), eps_hat + eps_tilde)


def adaptation_rate(nu_c: ca.SX) -> ca.SX:
    """eps_hat_dot = gamma (d W_dot / d eps_tilde)^T (2,) [1/s], W = normalized V1: the
    gradient law that cancels the estimates' error in W_dot (W_dot is affine in
    eps_tilde, so it is exact), for the outer loop's nu_c.

    Formed by the chain rule, each factor by AD: W_dot = dW/dq_e (5)(nu) + dW/dnu_r
    nu_r_dot sees the robot's velocity nu only through (5), affine in nu, and that
    velocity, T^-1 ((1 + eps_hat + eps_tilde) phi) for the wheel command phi = T nu_cmd
    (:func:`robot_velocity` at :func:`radius_command`), is linear in eps_tilde: the
    gradient is dW/dq_e d(5)/dnu T^-1 diag(phi).  So W is differentiated once for both
    wheels (a forward sweep through W_dot per wheel repeats it), and each estimate
    enters only through its wheel's phi: all the firmware step recomputes when it holds
    the estimates (anti-windup).  ``robust_i_thm1`` checks that it cancels eps_tilde;
    ``tests/controllers/paper/test_robust_i.py`` that it is the sweep's gradient."""
    # W up to the constant -e_i^2 ln(e_i^2): the same gradient, formed with one division
    W_q = ca.jacobian(e_i**2 * ca.log(e_i**2 + _V1_closed()), sym.q_e)
    B_nu = ca.jacobian(error_dynamics(sym.q_e, sym.nu, sym.nu_r), sym.nu)
    T_inv = ca.solve(_wheel_map(), ca.SX.eye(2))
    return gamma * (W_q @ B_nu @ T_inv).T * _wheel_command(nu_c, eps_hat)


def inner_laws_of_command() -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(tau, xc_dot, S, nu_cmd) of the inner loop driven by the command through the
    estimated radii, nu_cmd = :func:`radius_command` (nu_c, eps_hat), in terms of the
    outer loop's nu_c, its rate nu_c_dot and the estimates' rate eps_hat_dot (pure
    symbols), the measured nu, the state and p: ``paper_robust``'s inner loop
    (:func:`dcl_sym.controllers.paper.robust.inner_laws`) at nu_cmd, its rate T^-1
    ``_wheel_command_rate``."""
    nu_cmd = radius_command(sym.nu_c, eps_hat)
    nu_cmd_dot = ca.solve(_wheel_map(), _wheel_command_rate(sym.nu_c, sym.nu_c_dot, eps_hat,
                                                            eps_hat_dot))
    return (*inner_laws(nu_cmd, nu_cmd_dot), nu_cmd)


def _laws() -> Laws:
    # the outer loop's command and its rate along the motion at nu_c (the robot's motion
    # when the estimates are right), as paper_robust's; the estimates' law
    nu_c, nu_c_dot = outer_command()
    tau, xc_dot, surface, nu_cmd = ca.substitute(
        list(inner_laws_of_command()), [sym.nu_c, sym.nu_c_dot, eps_hat_dot],
        [nu_c, nu_c_dot, adaptation_rate(nu_c)])
    return Laws(tau, ca.vertcat(xc_dot, adaptation_rate(nu_c)), nu_cmd, {"s": surface},
                {"s": ("m/s", "rad/s")})


# ---------------------------------------------------------------- claims

_Q_LYAP = ("x_e", "y_e", "theta_e")
_S_LYAP = ("s_v", "s_omega")
_POSITIVE = frozenset({"l_v", "l_omega", "mu_v", "mu_omega", "gamma", "e_i"})
BOX = {**_ROBUST_BOX, "gamma": (0.1, 20.0), "e_i": (0.005, 0.5),
       "eps_hat_l": (-0.3, 0.3), "eps_hat_r": (-0.3, 0.3),
       "eps_tilde_0": (-0.3, 0.3), "eps_tilde_1": (-0.3, 0.3),
       "eps_hat_dot_0": (-1.0, 1.0), "eps_hat_dot_1": (-1.0, 1.0)}


def _extended_rate(nu_c: ca.SX) -> ca.SX:
    """d/dt of V = e_i^2 ln(1 + V1/e_i^2) + eps_tilde^T eps_tilde / (2 gamma) with the
    robot at the velocity its wheels give under the command for ``nu_c`` through the
    estimates, the estimates' error moving with -eps_hat_dot (the radii constant)."""
    V = normalized_V1() + ca.dot(eps_tilde, eps_tilde) / (2 * gamma)
    return time_derivative(V, [
        (sym.q_e, error_dynamics(sym.q_e, _true_velocity(nu_c), sym.nu_r)),
        (sym.nu_r, sym.nu_r_dot),
        (eps_tilde, -adaptation_rate(nu_c)),
    ])


def claim_thm1() -> Claim:
    """Theorem 1 for the extended error dynamics: the estimates' error cancels in V_dot
    for any command (nu_c free), and with the outer loop's nu_c V_dot is the printed
    V1_dot over 1 + V1/e_i^2."""
    v_c = synthesized_v_c()
    nu_c = laws_in_error_coordinates("derived")[3]
    printed = paper.V1_dot_printed(sym.q_e, sym.omega_c)
    scale = 1 + _V1_closed() / e_i**2  # > 0: V_dot <= 0 iff V_dot scale <= 0
    closed = _extended_rate(nu_c) * scale
    # the exact proof in thm1_synth's form: omega_c free, omega_r eliminated through (9)
    along = ca.substitute(V1_dot(), sym.v_c, v_c)
    command = robot_velocity(radius_command(sym.nu_c, eps_hat), eps_hat)
    return Claim(
        "robust_i_thm1", "(5)-(9), wheels (1 + eps) times the model's, Theorem 1",
        "paper_robust_i: where the wheels are (1 + eps_hat + eps_tilde) times the model's, "
        "V = e_i^2 ln(1 + V1/e_i^2) + eps_tilde^T eps_tilde/(2 gamma) has V_dot = the "
        "printed V1_dot / (1 + V1/e_i^2) <= 0 (any positive gains, any radii); and the "
        "command moves a robot with the estimated wheels at nu_c",
        (identity("the estimates' error cancels: V_dot = d/dt e_i^2 ln(1 + V1/e_i^2) at "
                  "nu_c (any nu_c)", _extended_rate(sym.nu_c),
                  _along(normalized_V1(), sym.nu_c)),
         identity("V_dot (1 + V1/e_i^2) = printed V1_dot", closed,
                  close_outer_loop(printed, v_c), exact=_reduce_outer(along - printed)),
         Check("nonpositive", "V_dot (1 + V1/e_i^2) <= 0", closed, exact=printed,
               definite_in=_Q_LYAP),
         identity("velocity of the command at the estimated radii = nu_c", command,
                  sym.nu_c)),
        relied_on=True, box=BOX, positive=_POSITIVE, exact_note=_REDUCED_OUTER,
    )


def claim_thm2() -> Claim:
    """Theorem 2 on the controller's model for the command through the estimated radii:
    the estimate moving as the model (4) under the torque against tau_hat_d, the
    integral with nu_cmd - nu_hat, for any outer command nu_c (rate nu_c_dot) and any
    rate eps_hat_dot of the estimates."""
    tau, xc_dot, surface, nu_cmd = inner_laws_of_command()
    rates = [(sym.nu_c, sym.nu_c_dot), (eps_hat, eps_hat_dot),
             (nu_hat, plant_acceleration(BODY_FRAME, nu_hat, tau, sym.tau_hat_d)),
             (sym.int_e, nu_cmd - nu_hat)]
    closed = time_derivative(V2(surface), rates)
    closed = ca.substitute(closed, nu_hat, nu_cmd - (sym.s - integral_gain() @ sym.int_e))
    target = paper.V2_dot_printed(sym.s)
    return Claim(
        "robust_i_thm2", "(4), (11)-(13), Theorem 2, on the model, the radius command",
        "paper_robust_i: on the controller's model the sliding variable of the estimate "
        "obeys the reaching law, V2_dot = -sigma1 S^T tanh(kappa S) - sigma2 S^T S <= 0, "
        "for the command through the estimated radii (any positive gains, any d, any "
        "outer command and any rate of the estimates)",
        (identity("V2_dot = printed V2_dot", closed, target),
         Check("nonpositive", "V2_dot <= 0", closed, exact=target, definite_in=_S_LYAP)),
        relied_on=True, box=BOX, positive=_POSITIVE,
    )


def claims() -> list[Claim]:
    """The claims of ``paper_robust_i``."""
    return [claim_thm1(), claim_thm2()]


#: The sampled loop at the design rate with one sample of lag on posture and velocity,
#: decided at frozen points of the nominal run as paper_robust's ``robust_1khz_lag1``.
#: Not relied on: frozen, the estimates' slow mode sits at the unit circle (at the
#: figure-eight's inflections the frozen spectral radius exceeds 1 by about 1e-5, a
#: growth of 0.008 1/s, for every gamma tried), which the frozen-point test cannot
#: separate from the time-varying loop's convergence (docs/guide/paper-robust.md).
MARGIN_CLAIMS: tuple[MarginClaim, ...] = (
    MarginClaim("robust_i_1khz_lag1", "sampled, estimator, radius estimates", rate=1000.0,
                delay=1, measurement="both"),
)

#: The ranges ``dcl-sym tune`` chooses the gains in: paper_robust's and the estimate's.
GAIN_BOUNDS = {**PAPER_ROBUST.gain_bounds, "gamma": (0.2, 50.0), "e_i": (0.002, 0.2)}

PAPER_ROBUST_I = Controller(
    name="paper_robust_i",
    description="paper_robust with each wheel's radius estimated on line from the "
                "posture error",
    source="Yue, Wang & Zhang, eqs (5)-(15) as in paper_robust, the error dynamics (5) "
           "extended by each wheel's radius error, estimated by the gradient law of Theorem 1's V1",
    gains=RobustIGains, state=(*PAPER_ROBUST.state, ("eps_hat_l", "1"), ("eps_hat_r", "1")),
    laws=_laws, claims=claims, margin_claims=MARGIN_CLAIMS,
    integrators=(*PAPER_ROBUST.integrators, "eps_hat_l", "eps_hat_r"),
    adaptive=("eps_hat_l", "eps_hat_r"),
    estimate=PAPER_ROBUST.estimate, heading_period=4 * math.pi, box=sym.BOX,
    gain_bounds=GAIN_BOUNDS,
    symbols=(*PAPER_ROBUST.symbols, gamma, e_i, eps_hat_l, eps_hat_r),
)

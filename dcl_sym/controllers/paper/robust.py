"""The paper's controller made deployable on a real sensor chain (registry entry
``paper_robust``): the same backstepping outer loop, integral sliding mode and adaptive
disturbance observer, closed around a model-based estimate of the velocity instead of
the measured one.

Why: with wheel encoders the measured velocity is a difference of counts (1024 ticks on
r = 0.3 m wheels: 1.84 mm of travel per tick, so one tick per 1 ms sample reads as
1.84 m/s), half a sample late and, on a bus, a sample or two later still.  The paper's
inner loop feeds it straight into the torque with gain M_bar (c + sigma2 + sigma1 kappa)
and closes its observer mode (84 Hz, damping 0.05) around it: its delay margin on the
velocity is 0.197 ms (docs: guide/margins.md).  What the encoders do measure well
is the count itself, i.e. the integral of the velocity.

The laws (every rate derived by AD, nothing typed from a printed form):

- **Outer loop**: the toolkit's derived laws of the paper, eqs (6), (9) and the
  synthesized v_c (:mod:`.design`): Theorem 1 carries over unchanged.
- **Velocity estimate** nu_hat: the plant (4) as the controller knows it, driven by the
  controller's own torque less its switching term and by the disturbance estimate,
  corrected by the innovation: ``nu_hat_dot = M_bar^-1 (tau - M_bar sigma1 tanh(kappa S)
  - V_bar(nu_hat) nu_hat - tau_hat_d) + L (nu - nu_hat)``, L = diag(l_v, l_omega)
  (:func:`model_acceleration`: the switching term, at most sigma1 per channel, is left
  to the innovation, which spares the firmware step a second tanh).
- **Integral sliding surface** (11) on the estimate, with the integral of the measured
  velocity error (the count error, which the encoders measure to one tick):
  ``S = (nu_c - nu_hat) + c int (nu_c - nu) dt``.
- **Torque**: the toolkit's derived torque (the role of (14)) evaluated at the estimate:
  the torque that makes S obey the reaching law
  ``S_dot = -sigma1 tanh(kappa S) - sigma2 S`` on the controller's model; nu_c_dot by
  AD along the commanded motion (Theorem 1's assumption), so that it depends on the
  posture error and the reference alone.
- **Observer** (15) with its gain generalized per channel:
  ``tau_hat_d_dot = M_bar diag(mu_v, mu_omega) S``.  The printed gain mu (M_bar^-1)^T is
  the case diag(mu_v, mu_omega) = mu M_bar^-1 M_bar^-T, which at the paper's robot
  weights the turning channel 56 times the linear one (the 84 Hz mode); the rate of the
  estimate as an acceleration, M_bar^-1 tau_hat_d, is diag(mu_v, mu_omega) S here.  It
  is the gradient law of V3 = S^T S / 2 + tau_tilde_d^T (M_bar Mu M_bar^T)^-1
  tau_tilde_d / 2, so the paper's proof of Theorem 3 goes through for any positive gains.

What carries over (:func:`claims`, checked by ``make verify``): Theorem 1 as is (the same
outer loop; ``thm1_synth``); Theorem 2 on the controller's model (``robust_thm2``:
V2_dot = -sigma1 S^T tanh(kappa S) - sigma2 S^T S, for any positive gains, any d);
Theorem 3 where the estimate is exact (``robust_thm3``: nu_hat = nu, V3_dot equals the
printed V3_dot, needs a constant tau_d as the paper's does).  With the estimator in the
loop the linearized loop, per channel, has the poles -c and those of
:func:`channel_polynomial`, Hurwitz under a gain condition, not for any positive gains;
the margin claims (:data:`MARGIN_CLAIMS`) decide the continuous and the sampled loops
at the design rate and lags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import casadi as ca

from ...core.calculus import solve_affine, time_derivative
from ...core.checks import Check, Claim, MarginClaim, identity
from ...core.model import BODY_FRAME, plant_acceleration, reduced_inertia
from ...core.params import check_fields
from ...core.tracking import error_dynamics
from ..base import Controller, Laws
from . import printed as paper
from . import symbols as sym
from .controller import laws_in_error_coordinates
from .force import integral_gain, reaching_law, sliding_surface, torque_law
from .lyapunov import V2

__all__ = ["DESIGN_BANDWIDTH", "MARGIN_CLAIMS", "PAPER_ROBUST", "RobustGains", "claims",
           "channel_polynomial", "estimator_gain", "inner_laws", "model_acceleration",
           "observer_gain", "outer_command", "pole_placement", "switching_term"]

# The velocity estimate [m/s, rad/s] and the gains of the estimator [1/s] and of the
# observer [1/s^2], per channel (linear, turning).
v_hat, omega_hat = ca.SX.sym("v_hat"), ca.SX.sym("omega_hat")
nu_hat = ca.vertcat(v_hat, omega_hat)
l_v, l_omega = ca.SX.sym("l_v"), ca.SX.sym("l_omega")
mu_v, mu_omega = ca.SX.sym("mu_v"), ca.SX.sym("mu_omega")


#: The pole placement's ratios (:func:`pole_placement`): the estimator's rate and the
#: sliding surface's own rate per unit of the reaching rate, and the observer's
#: learning rate [1/s] (5 % in 3 / 15 = 0.2 s).
ESTIMATOR_RATIO, SURFACE_RATIO, LEARNING_RATE = 2.0, 1.0 / 3.0, 15.0
#: The paper's boundary layer, kept: sigma1 [as in (12)] and kappa.
SIGMA1, KAPPA = 5.0, 10.0
#: The bandwidth [rad/s] ``dcl-sym design --rate 1000 --delay 1`` synthesizes for the
#: paper's robot: the default gains.
DESIGN_BANDWIDTH = 137.0


def channel_polynomial(sigma1: float, sigma2: float, kappa: float, c: float, l: float,
                       mu: float) -> list[float]:
    """The characteristic polynomial [1, a2, a1, a0] of one channel of the inner loop,
    linearized at S = 0 with the estimator in the loop (exact measurement, d = 0; the
    other pole is -c): states S, the estimate's error nu - nu_hat and the observer's
    M_bar^-1 (tau_hat_d - tau_d),

        s^3 + (sigma2 + l) s^2 + (sigma2 l + sigma1 kappa (l + c)) s + mu (l + c),

    Hurwitz iff (sigma2 + l) (sigma2 l + sigma1 kappa (l + c)) > mu (l + c); with tanh
    saturated (kappa -> 0) iff (sigma2 + l) sigma2 l > mu (l + c)."""
    return [1.0, sigma2 + l, sigma2 * l + sigma1 * kappa * (l + c), mu * (l + c)]


def pole_placement(bandwidth: float, learning_rate: float = LEARNING_RATE) -> dict:
    """The inner-loop gains of ``paper_robust`` for a reaching rate ``bandwidth``
    [rad/s], the same in both channels.

    sigma2 = bandwidth (the rate that remains when tanh(kappa S) saturates; the paper's
    sigma1, kappa are kept); l = 2 bandwidth (the estimate settles faster than the
    reaching law acts on it); c = bandwidth / 3 (the surface's own rate, the return of
    the count error, well below the reaching rate: the two time scales of integral
    sliding mode); mu = r (sigma2 l + sigma1 kappa (l + c)) / (l + c), which puts the
    slow root of :func:`channel_polynomial` near -r: the observer learns a step at the
    rate r.

    Returns
    -------
    dict
        ``sigma1, sigma2, c1, c2, kappa, l_v, l_omega, mu_v, mu_omega``.
    """
    l, c = ESTIMATOR_RATIO * bandwidth, SURFACE_RATIO * bandwidth
    mu = learning_rate * (bandwidth * l + SIGMA1 * KAPPA * (l + c)) / (l + c)
    return {"sigma1": SIGMA1, "sigma2": bandwidth, "c1": c, "c2": c, "kappa": KAPPA,
            "l_v": l, "l_omega": l, "mu_v": mu, "mu_omega": mu}


_DEFAULT = pole_placement(DESIGN_BANDWIDTH)


@dataclass(frozen=True)
class RobustGains:
    """Gains of ``paper_robust``.

    The defaults are the inner loop synthesized for 1 kHz with one sample of
    measurement lag on the paper's robot (``dcl-sym design --rate 1000 --delay 1``,
    :func:`pole_placement` of :data:`DESIGN_BANDWIDTH`); the outer-loop gains are the
    paper's.

    Parameters
    ----------
    delta, k1, k2, k3, k4 : float
        Backstepping gains of eqs (6), (9) and the synthesized v_c; > 0 (Theorem 1).
    sigma1, sigma2 : float
        Reaching-law gains, S_dot = -sigma1 tanh(kappa S) - sigma2 S: sigma1 [m/s^2,
        rad/s^2], sigma2 [1/s]; > 0 (Theorem 2).
    c1, c2 : float
        Integral weights of the sliding surface (11) [1/s]; > 0 (Theorem 2).
    kappa : float
        Slope of the tanh boundary layer [s/m, s/rad]; > 0 (Theorem 2).
    l_v, l_omega : float
        Velocity-estimator gains [1/s]; > 0 (the estimate converges).
    mu_v, mu_omega : float
        Observer gains [1/s^2] of the generalized (15); > 0 (Theorem 3).
    """

    delta: float = 1.0
    k1: float = 2.0
    k2: float = 2.0
    k3: float = 2.0
    k4: float = 3.0
    sigma1: float = _DEFAULT["sigma1"]
    sigma2: float = _DEFAULT["sigma2"]
    c1: float = _DEFAULT["c1"]
    c2: float = _DEFAULT["c2"]
    kappa: float = _DEFAULT["kappa"]
    l_v: float = _DEFAULT["l_v"]
    l_omega: float = _DEFAULT["l_omega"]
    mu_v: float = _DEFAULT["mu_v"]
    mu_omega: float = _DEFAULT["mu_omega"]

    def __post_init__(self) -> None:
        rules = {**dict.fromkeys(("delta", "k1", "k2", "k3", "k4"), "Theorem 1"),
                 **dict.fromkeys(("sigma1", "sigma2", "c1", "c2", "kappa"), "Theorem 2"),
                 **dict.fromkeys(("l_v", "l_omega"), "the velocity estimate converges"),
                 **dict.fromkeys(("mu_v", "mu_omega"), "Theorem 3")}
        check_fields(self, rules)


def estimator_gain() -> ca.SX:
    """L = diag(l_v, l_omega) [1/s]."""
    return ca.diag(ca.vertcat(l_v, l_omega))


def observer_gain() -> ca.SX:
    """diag(mu_v, mu_omega) [1/s^2]."""
    return ca.diag(ca.vertcat(mu_v, mu_omega))


def switching_term(surface: ca.SX) -> ca.SX:
    """sigma1 tanh(kappa S): the switching (boundary-layer) part of the reaching law."""
    return sym.sigma1 * ca.tanh(sym.kappa * surface)


def model_acceleration() -> ca.SX:
    """The acceleration the controller's model gets from the torque without its switching
    term, in terms of nu_c, nu_c_dot (symbols), the state and p: the nu_hat_dot at which
    S = (nu_c - nu_hat) + c int_e, its integral moving with nu_c - nu_hat, obeys the
    reaching law less its switching term, S_dot = -sigma2 S (claim ``robust_thm2``: it
    is M_bar^-1 (tau - M_bar sigma1 tanh(kappa S) - V_bar nu_hat - tau_hat_d)).

    The estimator integrates this, and leaves the switching term (at most sigma1 per
    channel) to the innovation and the observer, as the paper leaves to it what the model
    does not know: the firmware step then evaluates tanh(kappa S) once, for the torque,
    not again for the estimator (see docs/guide/paper-robust.md: 3.96 kB of .text instead of
    4.26 kB)."""
    rate = ca.SX.sym("nu_hat_dot", 2)
    surface = sliding_surface(sym.nu_c, nu_hat, sym.int_e)
    derivative = time_derivative(surface, [(sym.nu_c, sym.nu_c_dot), (nu_hat, rate),
                                           (sym.int_e, sym.nu_c - nu_hat)])
    return solve_affine(derivative, rate, reaching_law(surface) + switching_term(surface))


def inner_laws(nu_c: ca.SX, nu_c_dot: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(tau, xc_dot, S) of the inner loop for a command nu_c with rate nu_c_dot, in
    terms of the measured nu, the state [int_e, tau_hat_d, nu_hat] and p (``nu_c`` and
    ``nu_c_dot`` pure symbols or expressions free of them).

    xc_dot = [nu_c - nu (the measured integral), M_bar diag(mu) S (observer),
    the model's acceleration + L (nu - nu_hat) (estimator)]."""
    law = ca.substitute(torque_law(BODY_FRAME, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e,
                                   sym.tau_hat_d), sym.nu, nu_hat)
    tau, model = ca.substitute([law, model_acceleration()], [sym.nu_c, sym.nu_c_dot],
                               [nu_c, nu_c_dot])
    surface = sliding_surface(nu_c, nu_hat, sym.int_e)
    nu_hat_dot = model + estimator_gain() @ (sym.nu - nu_hat)
    tau_hat_dot = reduced_inertia(BODY_FRAME) @ observer_gain() @ surface
    return tau, ca.vertcat(nu_c - sym.nu, tau_hat_dot, nu_hat_dot), surface


def outer_command() -> tuple[ca.SX, ca.SX]:
    """(nu_c, nu_c_dot) (2,), (2,): the outer loop's command (the derived laws) and its
    rate by AD along the commanded motion (as Theorem 1 assumes the robot moves): a
    function of q_e and the reference alone, so the firmware step computes it once."""
    nu_c = laws_in_error_coordinates("derived")[3]
    nu_c_dot = time_derivative(nu_c, [
        (sym.q_e, error_dynamics(sym.q_e, nu_c, sym.nu_r)),
        (sym.nu_r, sym.nu_r_dot),
        (sym.nu_r_dot, sym.nu_r_ddot),
    ])
    return nu_c, nu_c_dot


def _laws() -> Laws:
    nu_c, nu_c_dot = outer_command()
    tau, xc_dot, surface = inner_laws(nu_c, nu_c_dot)
    return Laws(tau, xc_dot, nu_c, {"s": surface}, {"s": ("m/s", "rad/s")})


# ---------------------------------------------------------------- claims

_S_LYAP = ("s_v", "s_omega")
_TAU_CONST = ("tau_d is constant (tau_d_dot = 0)", {"tau_dl_dot": 0.0, "tau_dr_dot": 0.0})
#: The search box of the claims: the estimator's and observer's gains, the estimate.
BOX = {"l_v": (1.0, 1000.0), "l_omega": (1.0, 1000.0), "mu_v": (1.0, 1e4),
       "mu_omega": (1.0, 1e4), "v_hat": (-2.0, 2.0), "omega_hat": (-2.0, 2.0)}
_POSITIVE = frozenset({"l_v", "l_omega", "mu_v", "mu_omega"})


def _split(xc_dot: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    return xc_dot[0:2], xc_dot[2:4], xc_dot[4:6]


def _nu_hat_from_s(expr: ca.SX) -> ca.SX:
    """nu_hat = nu_c - (S - c int_e): the estimate through the sliding variable."""
    return ca.substitute(expr, nu_hat, sym.nu_c - (sym.s - integral_gain() @ sym.int_e))


def claim_thm2() -> Claim:
    """Theorem 2 on the controller's model: the estimate moving as the model (4) moves
    under the torque against tau_hat_d, its integral with nu_c - nu_hat; and the
    estimator's rate without innovation is that motion."""
    tau, xc_dot, surface = inner_laws(sym.nu_c, sym.nu_c_dot)
    model = plant_acceleration(BODY_FRAME, nu_hat, tau, sym.tau_hat_d)
    rates = [(sym.nu_c, sym.nu_c_dot), (nu_hat, model), (sym.int_e, sym.nu_c - nu_hat)]
    closed = _nu_hat_from_s(time_derivative(V2(surface), rates))
    target = paper.V2_dot_printed(sym.s)
    estimator = ca.substitute(_split(xc_dot)[2], sym.nu, nu_hat)
    smooth = tau - reduced_inertia(BODY_FRAME) @ switching_term(surface)
    smooth = plant_acceleration(BODY_FRAME, nu_hat, smooth, sym.tau_hat_d)
    return Claim(
        "robust_thm2", "(4), (11)-(13), Theorem 2, on the model",
        "paper_robust: on the controller's model the sliding variable of the estimate "
        "obeys the reaching law, V2_dot = -sigma1 S^T tanh(kappa S) - sigma2 S^T S <= 0, "
        "and where the measurement agrees with the estimate, the estimator moves as the "
        "model under the torque less its switching term (any positive gains, any d)",
        (identity("V2_dot = printed V2_dot", closed, target),
         Check("nonpositive", "V2_dot <= 0", closed, exact=target, definite_in=_S_LYAP),
         identity("estimator rate at nu = nu_hat = model acceleration without the "
                  "switching term", estimator, smooth)),
        relied_on=True, box=BOX, positive=_POSITIVE,
    )


def claim_thm3() -> Claim:
    """Theorem 3 where the estimate is exact (nu_hat = nu): the plant (4) against tau_d,
    the observer with the generalized gain, V3 weighted by (M_bar Mu M_bar^T)^-1."""
    tau, xc_dot, _ = (ca.substitute(e, nu_hat, sym.nu) for e in inner_laws(sym.nu_c,
                                                                              sym.nu_c_dot))
    int_dot, tau_hat_dot, _ = _split(xc_dot)
    rates = [(sym.nu_c, sym.nu_c_dot), (sym.int_e, int_dot), (sym.tau_hat_d, tau_hat_dot),
             (sym.nu, plant_acceleration(sym.q, sym.nu, tau, sym.tau_d)),
             (sym.tau_d, sym.tau_d_dot)]
    surface = sliding_surface(sym.nu_c, sym.nu, sym.int_e)
    M_bar = reduced_inertia(BODY_FRAME)
    error = ca.solve(M_bar, sym.tau_hat_d - sym.tau_d)  # the estimate's error as accel.
    V3 = V2(surface) + ca.dot(error, ca.solve(observer_gain(), error)) / 2
    closed = time_derivative(V3, rates)
    closed = ca.substitute(closed, sym.tau_hat_d, sym.tau_d + sym.tau_tilde_d)
    closed = ca.substitute(closed, sym.nu, sym.nu_c - (sym.s - integral_gain() @ sym.int_e))
    target = paper.V3_dot_printed(sym.s)
    return Claim(
        "robust_thm3", "(4), (11), (14), (15) generalized, Theorem 3",
        "paper_robust with an exact velocity estimate: V3 = S^T S/2 + tau_tilde_d^T (M_bar "
        "Mu M_bar^T)^-1 tau_tilde_d/2 has V3_dot = -sigma1 S^T tanh(kappa S) - sigma2 "
        "S^T S <= 0 (any positive gains)",
        (identity("V3_dot = printed V3_dot", closed, target),
         Check("nonpositive", "V3_dot <= 0", closed, exact=target,
               definite_in=_S_LYAP + ("tau_tilde_l", "tau_tilde_r"))),
        relied_on=True, condition=(_TAU_CONST,), box=BOX, positive=_POSITIVE,
    )


def claims() -> list[Claim]:
    """The claims of ``paper_robust`` (Theorem 1 is the paper's ``thm1_synth``: the
    same outer loop)."""
    return [claim_thm2(), claim_thm3()]


#: The stability claims at the design point and the lags the sensor chain may add,
#: decided by :mod:`dcl_sym.verify.margins` (lag on the posture and the velocity
#: together, as the simulator's ``sensors.delay``).
MARGIN_CLAIMS: tuple[MarginClaim, ...] = (
    MarginClaim("robust_inner", "(4), (11), (14), (15) generalized, estimator",
                relied_on=True),
    MarginClaim("robust_1khz_lag1", "sampled, estimator", rate=1000.0, delay=1,
                measurement="both", relied_on=True),
    MarginClaim("robust_1khz_lag2", "sampled, estimator", rate=1000.0, delay=2,
                measurement="both", relied_on=True),
    MarginClaim("robust_500_lag1", "sampled, estimator", rate=500.0, delay=1,
                measurement="both", relied_on=True),
    MarginClaim("robust_act2ms", "sampled, estimator, actuator lag",
                rate=1000.0, delay=1, measurement="both", lag=0.002),
)

_STATE = (("int_e_v", "m"), ("int_e_omega", "rad"), ("tau_hat_l", "N m"),
          ("tau_hat_r", "N m"), ("v_hat", "m/s"), ("omega_hat", "rad/s"))

#: The ranges ``dcl-sym tune`` chooses the gains in (delta, the bound of (6), is kept).
GAIN_BOUNDS = {**dict.fromkeys(("k1", "k2", "k3", "k4"), (0.2, 20.0)),
               "sigma1": (0.5, 50.0), "sigma2": (5.0, 500.0), "c1": (1.0, 200.0),
               "c2": (1.0, 200.0), "kappa": (1.0, 100.0),
               **dict.fromkeys(("l_v", "l_omega"), (10.0, 2000.0)),
               **dict.fromkeys(("mu_v", "mu_omega"), (50.0, 5e4))}

PAPER_ROBUST = Controller(
    name="paper_robust",
    description="the paper's controller closed around a model-based velocity estimate",
    source="Yue, Wang & Zhang, eqs (6), (9), (11), (14), (15) with the toolkit's derived "
           "laws, the velocity estimated from the model, observer gain per channel",
    gains=RobustGains, state=_STATE, laws=_laws, claims=claims, margin_claims=MARGIN_CLAIMS,
    integrators=("int_e_v", "int_e_omega", "tau_hat_l", "tau_hat_r"),
    estimate=("tau_hat_l", "tau_hat_r"), heading_period=4 * math.pi, box=sym.BOX,
    gain_bounds=GAIN_BOUNDS,
    symbols=(*(sym.PARAM_SYMBOLS[f.name] for f in fields(RobustGains)
               if f.name in sym.PARAM_SYMBOLS),
             l_v, l_omega, mu_v, mu_omega, *ca.vertsplit(sym.int_e),
             *ca.vertsplit(sym.tau_hat_d), v_hat, omega_hat),
)

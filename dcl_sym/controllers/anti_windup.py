"""Anti-windup under per-wheel torque limits: the one rule of every run, stated here
for the continuous-time closed loop (:meth:`dcl_sym.controllers.closed_loop.ClosedLoop.rate`
with ``limited=True``) and the firmware step (:mod:`dcl_sym.codegen.firmware`, which
prints :func:`excess_function` into its C).

**The excess over the limits.** Of a torque demand tau = [tau_l, tau_r] [N m] under the
limits tau_max (> 0, may be +inf), per wheel m_i = |tau_i| - tau_max_i (:func:`over`) and
in all

    E(tau) = sum_i max(m_i, 0)   [N m]                          (:func:`excess`),

zero exactly when both wheels are within their limits (always, with infinite limits).
The protected states are the controller's integrators (:attr:`Controller.integrators`:
the paper's int_e_nu and tau_hat_d, kanayama_pi's wheel integrators), held together;
the other state entries always advance.

**The rule: conditional integration.** The protected states stop integrating while a
wheel is at its limit and integrating them would raise the excess.

- *Discrete* (the firmware step, and the generated step under a limit,
  :func:`limited_step_state`; sample time dt): xc_adv = xc + dt xc_dot is the state
  advanced as without limits, xc_held the same with the protected entries kept.  If
  E(tau(xc_adv)) > 0, the step holds when E(tau(xc_held)) < E(tau(xc_adv)); if holding
  brings the torque within the limits (E(tau(xc_held)) = 0), the protected entries
  advance by the largest fraction of the step that keeps the torque within them
  (:func:`limit_fraction`, the torque taken as linear in the integrators).
- *Continuous* (the closed loop): the protected rates are alpha P xc_dot (P: 1 on the
  protected entries), alpha in [0, 1] the largest minimizer of

      Phi(alpha) = sum_i max(a_i + alpha g_i + k m_i, 0)        (:func:`integration_fraction`)

  where a_i is dm_i/dt with the protected states held and g_i the part their
  integration adds (dm_i/dt = a_i + alpha g_i), both by AD along the closed loop, and
  k = :data:`BOUNDARY_RATE`.  Each term asks dm_i/dt <= -k m_i.  For a wheel beyond
  its limit by more than |dm_i/dt| / k the term is linear, m_i's own rate: the sum over
  those wheels is dE/dt, and alpha = 0 (hold) iff dE/dt|_int = sum_i g_i > 0 — the
  discrete test E(tau(xc_held)) < E(tau(xc_adv)) as dt -> 0 (their difference is
  dt dE/dt|_int + o(dt)).  A wheel within its limit by more than that does not count,
  as in E.  A wheel near its limit lets the integration go only as fast as the torque
  tends to the limit at the rate k — the continuous form of the discrete partial
  advance; as k -> infinity it is the sliding motion on |tau_i| = tau_max_i that the
  discrete step approaches as dt -> 0.  The layer keeps the right-hand side continuous
  where the plain switch would chatter on the limit (and an adaptive step would shrink
  to microseconds).

With infinite limits every term is inactive (m_i = -inf), alpha = 1 exactly and the
rates are those of the law, bit for bit: every use of m_i, a_i and g_i sits behind a
test of a finite comparison (never a product with an infinity: inf * 0 = NaN).
"""

from __future__ import annotations

import casadi as ca

from .base import Controller

__all__ = ["BOUNDARY_RATE", "over", "excess", "excess_function", "protected_mask",
           "integration_fraction", "limited_state_rate", "state_fraction", "limit_fraction",
           "limited_step_state"]

#: k [1/s] of the continuous rule: the integration may move a wheel's excess m_i no
#: faster than dm_i/dt = -k m_i near its limit (the boundary layer of the continuous
#: rule, |dm_i/dt| / k wide).  Its time constant, 0.1 ms, is the sample time of the
#: 10 kHz firmware step the continuous rule is checked against (the discrete step
#: reaches the limit within one sample); the mode it adds is 1e4 rad/s, crossed only
#: while a wheel is at its limit.
BOUNDARY_RATE = 1.0e4


def over(tau: ca.SX, tau_max: ca.SX) -> ca.SX:
    """m = |tau| - tau_max per wheel [N m]: > 0 beyond the limit (-inf without one).

    Parameters
    ----------
    tau : casadi.SX, (2,)
        Torque demand [tau_l, tau_r] [N m].
    tau_max : casadi.SX, (2,)
        Limit per wheel [N m] (> 0, may be +inf).
    """
    return ca.fabs(tau) - tau_max


def excess(tau: ca.SX, tau_max: ca.SX) -> ca.SX:
    """The excess over the limits, E = sum_i max(|tau_i| - tau_max_i, 0) [N m], (1,):
    0 while both wheels are within their limits (arguments as :func:`over`)."""
    m = over(tau, tau_max)
    return ca.sum1(ca.if_else(m > 0, m, 0))


def excess_function() -> ca.Function:
    """:func:`excess` as the function the firmware prints into C:
    (tau, tau_max) -> excess."""
    tau, tau_max = ca.SX.sym("tau", 2), ca.SX.sym("tau_max", 2)
    return ca.Function("excess", [tau, tau_max], [excess(tau, tau_max)],
                       ["tau", "tau_max"], ["excess"])


def protected_mask(controller: Controller) -> ca.DM:
    """P, (n,): 1 on the entries of the controller state protected from windup
    (:attr:`Controller.integrators`), 0 elsewhere."""
    return ca.DM([float(name in controller.integrators) for name in controller.state_names])


def integration_fraction(m: ca.SX, held: ca.SX, integrating: ca.SX,
                         rate: float = BOUNDARY_RATE) -> ca.SX:
    """alpha in [0, 1], the largest minimizer of Phi(alpha) = sum_i max(held_i + alpha
    integrating_i + rate m_i, 0) (see the module doc).

    Parameters
    ----------
    m : casadi.SX, (2,)
        Excess per wheel, :func:`over` [N m].
    held, integrating : casadi.SX, (2,)
        dm/dt [N m/s] with the protected states held, and the part their integration
        adds.
    rate : float
        k [1/s].

    Returns
    -------
    casadi.SX, (1,)
        1 when no term is active (exactly: infinite limits give 1.0).
    """
    offset = [held[i] + rate * m[i] for i in range(2)]
    # a term is active where it is > 0 for some alpha in [0, 1]; an inactive one is 0
    active = [ca.logic_or(offset[i] > 0, offset[i] + integrating[i] > 0) for i in range(2)]

    def phi(alpha: ca.SX) -> ca.SX:
        return sum(ca.if_else(active[i], ca.fmax(offset[i] + alpha * integrating[i], 0), 0)
                   for i in range(2))

    # Phi is convex and piecewise linear: its minimizers are among 1, 0 and the kinks
    kinks = [ca.if_else(ca.logic_and(active[i], integrating[i] != 0),
                        ca.fmin(ca.fmax(-offset[i] / integrating[i], 0), 1), 1)
             for i in range(2)]
    best, lowest = ca.SX(1), phi(1)
    for alpha in (*kinks, ca.SX(0)):
        value = phi(alpha)
        better = ca.logic_or(value < lowest, ca.logic_and(value == lowest, alpha > best))
        best, lowest = ca.if_else(better, alpha, best), ca.if_else(better, value, lowest)
    return best


def limited_state_rate(controller: Controller, tau: ca.SX, tau_max: ca.SX, xc: ca.SX,
                       xc_dot: ca.SX, others: ca.SX, others_rate: ca.SX) -> ca.SX:
    """The controller-state rate under the limits: the protected entries of ``xc_dot``
    times :func:`integration_fraction`, the others as they are (``xc_dot`` itself for a
    controller without integrators).

    Parameters
    ----------
    controller : Controller
        Its :attr:`Controller.integrators` are the protected entries.
    tau : casadi.SX, (2,)
        Torque demand [N m], an expression of ``xc`` and ``others``.
    tau_max : casadi.SX, (2,)
        Limit per wheel [N m] (> 0, may be +inf).
    xc, xc_dot : casadi.SX, (n,)
        The controller state (symbols) and its rate under the law.
    others, others_rate : casadi.SX, (k,)
        The rest of what ``tau`` depends on (symbols: time, posture, velocity, reference
        heading) and their rates along the closed loop.

    Returns
    -------
    casadi.SX, (n,)
    """
    if not controller.integrators:
        return xc_dot
    mask = protected_mask(controller)
    alpha = state_fraction(controller, tau, tau_max, xc, xc_dot, others, others_rate)
    return ca.vertcat(*(xc_dot[i] * alpha if mask[i] else xc_dot[i]
                        for i in range(xc_dot.numel())))


def state_fraction(controller: Controller, tau: ca.SX, tau_max: ca.SX, xc: ca.SX,
                   xc_dot: ca.SX, others: ca.SX, others_rate: ca.SX) -> ca.SX:
    """alpha, the fraction of their rates the protected entries integrate at under the
    limits (:func:`integration_fraction` of the closed loop's m, held and integrating
    parts; arguments as :func:`limited_state_rate`, whose rates it scales), (1,): 1
    exactly where no wheel is near its limit.  The region claims read it
    (:func:`dcl_sym.verify.region.search_expressions`): where alpha = 1 and no wheel
    saturates, the limited loop is the law's own."""
    mask = protected_mask(controller)
    m = over(tau, tau_max)
    integrating = ca.jtimes(m, xc, mask * xc_dot)
    held = ca.jtimes(m, xc, (1 - mask) * xc_dot) + ca.jtimes(m, others, others_rate)
    return integration_fraction(m, held, integrating)


def limit_fraction(held: ca.SX, adv: ca.SX, tau_max: ca.SX) -> ca.SX:
    """The largest alpha in [0, 1] keeping held + alpha (adv - held) within the limits,
    ``held`` within them: for each wheel beyond its limit under ``adv``, where the line
    from ``held`` meets it (the firmware prints the same rule as C).

    Parameters
    ----------
    held, adv : casadi.SX, (2,)
        Torque demands [N m] with the protected states held and advanced.
    tau_max : casadi.SX, (2,)
        Limit per wheel [N m] (> 0, may be +inf).

    Returns
    -------
    casadi.SX, (1,)
    """
    alpha = ca.SX(1)
    for i in range(2):
        bound = ca.if_else(adv[i] > 0, tau_max[i], -tau_max[i])
        reach = (bound - held[i]) / (adv[i] - held[i])
        alpha = ca.if_else(ca.logic_and(ca.fabs(adv[i]) > tau_max[i], reach < alpha), reach,
                           alpha)
    return ca.if_else(alpha > 0, alpha, 0)


def limited_step_state(controller: Controller, tau_of, xc: ca.SX, xc_adv: ca.SX,
                       tau_max: ca.SX) -> ca.SX:
    """The state a discrete step keeps under the limits (the discrete rule of the module
    doc): ``xc_adv`` unless it takes the torque beyond them; then the protected entries
    held (if that lowers the excess), or advanced by :func:`limit_fraction` (if holding
    brings the torque within the limits).

    Parameters
    ----------
    controller : Controller
        Its :attr:`Controller.integrators` are the protected entries.
    tau_of : callable
        ``xc -> tau``: the torque demand [N m] (2,) the law gives with a state (the
        sample's measurement fixed).
    xc, xc_adv : casadi.SX, (n,)
        The state at the previous sample and advanced over dt as without limits.
    tau_max : casadi.SX, (2,)
        Limit per wheel [N m] (> 0, may be +inf: then ``xc_adv``).

    Returns
    -------
    casadi.SX, (n,)
    """
    protected = [name in controller.integrators for name in controller.state_names]
    n = len(protected)
    xc_held = ca.vertcat(*(xc[i] if protected[i] else xc_adv[i] for i in range(n)))
    tau_adv, tau_held = tau_of(xc_adv), tau_of(xc_held)
    excess_adv, excess_held = excess(tau_adv, tau_max), excess(tau_held, tau_max)
    alpha = limit_fraction(tau_held, tau_adv, tau_max)

    def kept(i: int) -> ca.SX:  # a protected entry; the others always advance
        partly = xc[i] + alpha * (xc_adv[i] - xc[i])
        saturated = ca.if_else(excess_held > 0,
                               ca.if_else(excess_held < excess_adv, xc[i], xc_adv[i]), partly)
        return ca.if_else(excess_adv > 0, saturated, xc_adv[i])

    return ca.vertcat(*(kept(i) if protected[i] else xc_adv[i] for i in range(n)))

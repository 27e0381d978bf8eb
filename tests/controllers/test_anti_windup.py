import math

import casadi as ca
import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.anti_windup import (
    BOUNDARY_RATE,
    excess,
    excess_function,
    integration_fraction,
    protected_mask,
)
from dcl_sym.controllers.closed_loop import (
    ClosedLoop,
    controller_function,
    controller_step_function,
    plant_vector,
    reference_function,
    reference_input,
)
from dcl_sym.core.reference import REFERENCES

FIG8 = REFERENCES["figure_eight"]
INF = math.inf
_m, _held, _integrating = (ca.SX.sym(n, 2) for n in ("m", "held", "integrating"))
FRACTION = ca.Function("fraction", [_m, _held, _integrating],
                       [integration_fraction(_m, _held, _integrating)])


def _fraction(m, held, integrating) -> float:
    return float(FRACTION(m, held, integrating))


@pytest.mark.parametrize(("tau", "tau_max", "expected"), [
    ([90.0, -70.0], [80.0, 80.0], 10.0),     # left beyond by 10 N m
    ([90.0, -100.0], [80.0, 80.0], 30.0),    # both beyond: the sum
    ([-80.0, 80.0], [80.0, 80.0], 0.0),      # at the limits: no excess
    ([1e6, -1e6], [INF, INF], 0.0),          # no limits
    ([math.nan, 0.0], [80.0, 80.0], 0.0),    # a NaN torque adds nothing (as in the C)
])
def test_excess_over_the_limits(tau, tau_max, expected):
    assert float(excess_function()(tau, tau_max)) == expected
    assert float(ca.evalf(excess(ca.DM(tau), ca.DM(tau_max)))) == expected


def test_the_protected_entries_are_the_descriptors_integrators():
    assert list(np.array(protected_mask(CONTROLLERS["paper"])).ravel()) == [1, 1, 1, 1]
    assert protected_mask(CONTROLLERS["kanayama_ct"]).numel() == 0


@pytest.mark.parametrize(("m", "held", "integrating", "expected"), [
    # no limits: every term inactive, exactly 1 whatever the rates
    ([-INF, -INF], [5.0, -3.0], [1e5, 0.0], 1.0),
    # within the limits, far from them: integrate
    ([-50.0, -60.0], [100.0, 0.0], [1e3, -1e3], 1.0),
    # beyond, the integration raises the excess: hold (whatever the rest does)
    ([20.0, -60.0], [-500.0, 0.0], [1e3, 0.0], 0.0),
    ([20.0, -60.0], [500.0, 0.0], [1e3, 0.0], 0.0),
    # beyond, the integration lowers it: integrate
    ([20.0, -60.0], [500.0, 0.0], [-1e3, 0.0], 1.0),
    # both beyond: hold iff the integration raises the sum (g_l + g_r)
    ([20.0, 30.0], [0.0, 0.0], [1e3, -2e3], 1.0),
    ([20.0, 30.0], [0.0, 0.0], [2e3, -1e3], 0.0),
    # at the limit, the torque falling back by itself at 400 N m/s while the integration
    # would push it out at 1000: integrate only as fast as it stays at the limit
    ([0.0, -60.0], [-400.0, 0.0], [1e3, 0.0], 0.4),
    # left far beyond and lowered by the integration, right at its limit and raised by it:
    # the integration goes as far as the right wheel stays at its limit
    ([50.0, 0.0], [0.0, -400.0], [-1e3, 2e3], 0.2),
])
def test_integration_fraction(m, held, integrating, expected):
    assert _fraction(m, held, integrating) == pytest.approx(expected, abs=1e-12)


def test_the_continuous_rule_is_the_discrete_one_as_dt_goes_to_zero(rng):
    """Away from the boundary layer (|m_i| > |dm_i/dt| / k), the continuous fraction is
    the firmware's choice as dt -> 0: with E(adv) > 0, hold iff E(held) < E(adv)."""
    dt, checked = 1e-7, 0
    for _ in range(2000):
        m = rng.uniform(-30, 30, 2)
        held, integrating = rng.uniform(-1e4, 1e4, 2), rng.uniform(-1e4, 1e4, 2)
        if np.any(np.abs(m) * BOUNDARY_RATE <= np.abs(held) + np.abs(integrating)):
            continue
        e_held = np.maximum(m + dt * held, 0).sum()
        e_adv = np.maximum(m + dt * (held + integrating), 0).sum()
        discrete = 0.0 if e_adv > 0 and e_held < e_adv else 1.0
        assert _fraction(m, held, integrating) == discrete, (m, held, integrating)
        checked += 1
    assert checked > 1000


@pytest.mark.parametrize("name", ["paper", "paper_printed", "kanayama_pi"])
def test_with_infinite_limits_the_limited_loop_is_the_law_bit_for_bit(name, rng):
    """inf * 0 = NaN must never reach a rate: the limited right-hand side with infinite
    limits equals the plain one exactly, also where a torque or a rate is 0."""
    controller = CONTROLLERS[name]
    plain, limited = (ClosedLoop(FIG8, controller, flag).system() for flag in (False, True))
    assert limited.name() == ClosedLoop(FIG8, controller, True).system_name == \
        f"dcl_sys_limited_figure_eight_{name}"
    n = len(controller.state)
    p = controller.param_vector()
    p_plant = plant_vector(p[:5])  # no wheel inertia, no limit
    c_plain, c_limited = (ClosedLoop(FIG8, controller, flag).constants()(p, p_plant)
                          for flag in (False, True))
    for k in range(20):
        X = rng.normal(scale=0.5, size=6 + n)
        X[5 + n] = float(reference_function(FIG8)(0.1 * k)[8])
        if k == 0:
            X[5:5 + n] = 0.0  # zero integrators: zero rates of them are possible
        args = (0.1 * k, X, [20.0, 25.0], p, p_plant)
        for a, b in zip(plain(*args, c_plain), limited(*args, c_limited), strict=True):
            a, b = np.array(a), np.array(b)
            assert np.isfinite(b).all() and np.array_equal(a, b)
            assert np.array_equal(np.signbit(a), np.signbit(b))


def test_a_controller_without_integrators_has_one_closed_loop():
    controller = CONTROLLERS["kanayama_ct"]
    loop = ClosedLoop(REFERENCES["circle"], controller, True)
    assert loop == ClosedLoop(REFERENCES["circle"], controller) and not loop.limited
    assert loop.system_name == "dcl_sys_circle_kanayama_ct"
    plain, limited = (ClosedLoop(FIG8, controller, flag).rate() for flag in (False, True))
    assert limited.name() == plain.name() and limited.n_instructions() == plain.n_instructions()


@pytest.mark.parametrize(("tau_hat", "raises"), [([-50.0, 50.0], True), ([50.0, -50.0], False)])
def test_beyond_the_limit_the_integrators_stop_iff_integrating_raises_the_excess(tau_hat,
                                                                                 raises):
    """The paper's controller off the path, both wheels beyond a 10 N m limit: where an
    Euler step of the law's integrator rates raises the excess the limited loop holds
    them, where it lowers it they integrate as the law says; the plant is the same."""
    controller = CONTROLLERS["paper"]
    plain, limited = (ClosedLoop(FIG8, controller, flag).rate() for flag in (False, True))
    p = controller.param_vector()
    p_plant = plant_vector(p[:5], tau_max=(10.0, 10.0))
    theta_r = float(reference_function(FIG8)(0.0)[8])
    X = np.array([0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, *tau_hat, theta_r])
    free, held = (np.array(f(0.0, X, [20.0, 25.0], p, p_plant)).ravel()
                  for f in (plain, limited))
    ref = reference_input(np.array(reference_function(FIG8)(0.0)).ravel(), theta_r)
    step = controller_function(controller)

    def e(xc):
        return float(excess(step(X[0:3], X[3:5], ref, xc, p)[0], ca.DM([10.0, 10.0])))

    assert e(X[5:9]) > 5.0  # well beyond the limits
    assert (e(X[5:9] + 1e-6 * free[5:9]) > e(X[5:9])) == raises
    assert np.array_equal(held[5:9], np.zeros(4) if raises else free[5:9])
    assert np.array_equal(free[[0, 1, 2, 3, 4, 9]], held[[0, 1, 2, 3, 4, 9]])


def _limited_step(name: str):
    controller = CONTROLLERS[name]
    plain, limited = (controller_step_function(controller, limited=flag) for flag in (False, True))
    assert limited.name() == ClosedLoop(FIG8, controller, True).step_name == \
        f"dcl_controller_step_limited_{name}"
    return controller, plain, limited


def _step_args(controller, rng, k: int):
    q, nu = rng.normal(scale=0.5, size=3), rng.normal(scale=0.5, size=2)
    ref = reference_input(np.array(reference_function(FIG8)(0.1 * k)).ravel(), 0.0)
    xc = rng.normal(scale=5.0, size=len(controller.state))
    return q, nu, ref, xc, controller.param_vector(), 1e-3


@pytest.mark.parametrize("name", ["paper", "kanayama_pi"])
def test_the_limited_step_is_the_step_while_the_limits_are_not_reached(name, rng):
    controller, plain, limited = _limited_step(name)
    for k in range(20):
        args = _step_args(controller, rng, k)
        for tau_max in ([INF, INF], [1e9, 1e9]):
            for a, b in zip(plain(*args), limited(*args, tau_max), strict=True):
                assert np.array_equal(np.array(a), np.array(b))


def test_the_limited_step_holds_or_advances_its_integrators_up_to_the_limit(rng):
    """The firmware's discrete rule: beyond the limit the integrators (all of the paper's
    state) hold when that lowers the excess; when holding brings the torque within the
    limits they advance by the fraction that puts the saturating wheel on its limit (up
    to the torque's curvature in them over one sample)."""
    controller, plain, limited = _limited_step("paper")
    seen = dict.fromkeys(("within", "held", "partly", "advanced"), 0)
    for k in range(300):
        q, nu, ref, xc, p, _ = _step_args(controller, rng, k)
        dt = 10 ** rng.uniform(-5, -1.3)  # up to 50 ms: the integration moves the torque far
        free = [np.array(v).ravel() for v in plain(q, nu, ref, xc, p, dt)]
        held = np.array(plain(q, nu, ref, xc, p, 0.0)[0]).ravel()  # the state kept
        # about the held torque: the advanced one beyond it, or not; the held one too
        tau_max = np.full(2, np.abs(held).max() * rng.uniform(0.5, 1.5))
        tau, xc_new = (np.array(v).ravel() for v in limited(q, nu, ref, xc, p, dt, tau_max)[:2])
        excess_held, excess_free = (np.maximum(np.abs(t) - tau_max, 0).sum()
                                    for t in (held, free[0]))
        if excess_free == 0:
            assert np.array_equal(xc_new, free[1]) and np.array_equal(tau, free[0])
            seen["within"] += 1
        elif excess_held > 0 and excess_held < excess_free:
            assert np.array_equal(xc_new, xc) and np.array_equal(tau, held)
            seen["held"] += 1
        elif excess_held == 0:
            assert np.abs(tau).max() == pytest.approx(tau_max[0], rel=1e-2)
            assert np.all(np.sign(xc_new - xc) * np.sign(free[1] - xc) >= 0)  # toward it
            seen["partly"] += 1
        else:  # holding would saturate as much: integrate (rare in these draws)
            assert np.array_equal(xc_new, free[1])
            seen["advanced"] += 1
    assert min(seen["within"], seen["held"], seen["partly"]) > 5, seen

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import closed_loop_rhs, plant_vector
from dcl_sym.controllers.paper.claims import region_composite
from dcl_sym.core.reference import REFERENCES
from dcl_sym.verify.region import RegionOptions, composite_function, search_coordinates
from dcl_sym.verify.region_claims import verify_region_claim

PAPER = CONTROLLERS["paper"]
CLAIM = PAPER.region_claims[0]
QUICK = RegionOptions(samples=3000, rays=400, radii=16, starts=4)


@pytest.fixture(scope="module")
def result():
    return verify_region_claim(PAPER, CLAIM)


def test_the_paper_region_holds_numerically_with_its_evidence(result):
    numbers = result.numbers
    assert result.status == "holds-numerically" and result.counterexample is None
    level = numbers["level"]
    assert CLAIM.floor < level <= numbers["face_min"]
    # the level is bound by a point with W_dot > 0 just above it: the evidence that it
    # cannot be raised
    assert numbers["bound"] == "search" and numbers["worst_W"] == level
    assert numbers["worst_W_dot"] > 0
    assert set(numbers["worst"]) == set(search_coordinates(PAPER))
    assert numbers["evaluations"] == 20000 + 2000 * 24 and numbers["starts"] == 24
    assert numbers["local_points"] in {k * 24 * 32 * 24 for k in (1, 2, 3)}
    assert f"c = {level:.4g}" in result.summary
    assert "tau_max = 80 N m" in result.detail and "anti-windup" in result.detail


def test_the_rising_point_rises_on_the_simulated_loop(result):
    # W_dot at the worst point, recomputed by finite differences of W along the very
    # right-hand side the simulator integrates (limited: saturation, anti-windup)
    worst = result.numbers["worst"]
    W = composite_function(PAPER, CLAIM)
    p = PAPER.param_vector()
    tau_d = np.array(CLAIM.tau_d)
    rhs = closed_loop_rhs(REFERENCES["figure_eight"], PAPER, limited=True)
    X, t = _state_at(worst, p)
    X_dot = np.array(rhs(t, X, tau_d, p, plant_vector(p[:5], 0.0, (80.0, 80.0)))).ravel()
    h = 1e-6
    rate = (float(W(t + h, X + h * X_dot, tau_d, p)) - float(W(t - h, X - h * X_dot, tau_d,
                                                              p))) / (2 * h)
    assert rate == pytest.approx(result.numbers["worst_W_dot"], rel=1e-4)
    assert float(W(t, X, tau_d, p)) == pytest.approx(result.numbers["level"], rel=1e-9)


def _state_at(point: dict, p: np.ndarray):
    """The closed-loop state of a search point: posture from the reference and the
    errors, nu = nu_c - e_nu, the state from its offsets."""
    import casadi as ca

    from dcl_sym.controllers.closed_loop import controller_function, reference_input
    from dcl_sym.core.reference import reference_signals
    from dcl_sym.core.tracking import inverse_error_transform

    t_sym, signals = reference_signals(REFERENCES["figure_eight"])
    s = np.array(ca.Function("r", [t_sym], [signals])(point["t"])).ravel()
    q_e = np.array([point[k] for k in ("x_e", "y_e", "theta_e")])
    q_r = np.array([s[0], s[1], s[-1]])
    q = np.array(inverse_error_transform(ca.DM(q_r), ca.DM(q_e))).ravel()
    xc = np.array([point[f"{n}~"] for n in PAPER.state_names]) + np.r_[0, 0, CLAIM.tau_d]
    ref = reference_input(s, s[-1])
    nu_c = np.array(controller_function(PAPER)(q, np.zeros(2), ref, xc, p)[3]).ravel()
    nu = nu_c - np.array([point["e_v"], point["e_omega"]])
    return np.concatenate([q, nu, xc, [s[-1]]]), point["t"]


def test_without_the_integral_term_the_composite_gives_no_set():
    # V1 + V3 (paper_composite's) does not grow with int e_nu: on a face of the box
    # with S = e_nu + c int e_nu = 0 (and q_e = 0, tau_tilde_d = 0) it is 0, so no
    # level bounds a set in the box
    bare = replace(CLAIM, id="bare", function=lambda: region_composite(1.0, 0.0))
    found = verify_region_claim(PAPER, bare, QUICK)
    assert found.status == "falsified"
    assert found.numbers["face_min"] < 1e-9 and found.numbers["level"] < CLAIM.floor
    assert found.summary.startswith("fails: W does not bound a set in the box")
    point = found.counterexample
    for e, integral in (("e_v", "int_e_v~"), ("e_omega", "int_e_omega~")):
        assert point[e] + 4.0 * point[integral] == pytest.approx(0.0, abs=1e-6)  # S = 0




def test_the_computed_torque_certifies_no_set_against_a_constant_disturbance():
    # kanayama_ct has no estimate of tau_d: under the base disturbances the loop settles
    # off the origin, and W = V + |e_nu|^2 / 2 rises just above the floor; without the
    # disturbance the level is the least W on the box's faces, V's bound 2/K_y in theta_e
    kanayama = CONTROLLERS["kanayama_ct"]
    claim = kanayama.region_claims[0]
    found = verify_region_claim(kanayama, claim, QUICK)
    assert found.status == "falsified" and found.numbers["bound"] == "search"
    assert found.numbers["level"] < 10 * claim.floor and found.numbers["worst_W_dot"] > 0
    calm = verify_region_claim(kanayama, replace(claim, tau_d=(0.0, 0.0)), QUICK)
    K_y = kanayama.param_vector()[kanayama.param_names.index("K_y")]
    assert calm.status == "holds-numerically" and calm.numbers["bound"] == "box"
    assert calm.numbers["level"] == pytest.approx(2 / K_y, rel=1e-6)

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.closed_loop import ClosedLoop, plant_vector
from dcl_sym.controllers.paper.claims import region_composite
from dcl_sym.core.reference import REFERENCES
from dcl_sym.verify.claims import region_claims
from dcl_sym.verify.decide import decide_all, region_effort
from dcl_sym.verify.engine import VerifyOptions
from dcl_sym.verify.region import (
    SET,
    RegionOptions,
    certify_region,
    composite_function,
    search_coordinates,
)
from dcl_sym.verify.region_claims import verify_region_claim
from dcl_sym.verify.region_level import LevelOptions
from tests.conftest import BUILD_CACHE

PAPER = CONTROLLERS["paper"]
CLAIM = PAPER.region_claims[0]
QUICK = RegionOptions(samples=2000, rays=200, radii=16, starts=3)
#: The verifier's options of tests/verify/test_report.py: the claim is decided once, in
#: the cache both share (re-checked from its certificate before it is used).
SHARED = VerifyOptions(samples=1000, starts=4)
#: The certified level at a small effort, where the search's own result is tested: the
#: torque side starved, so that the certificates decide nothing.
LOW = LevelOptions(high=0.01, bisections=1, torque_evaluations=1)


@pytest.fixture(scope="module")
def result():
    (claim,) = [c for _, c in region_claims() if c.id == CLAIM.id]
    return decide_all([claim], SHARED, jobs=1, cache=BUILD_CACHE / "verify")[0]


def test_the_paper_region_reports_its_level_with_the_search_s_rounds(result):
    numbers = result.numbers
    # one chain: the claim's level rests on its quadratic form, the search gives the
    # estimate from above
    options = replace(region_effort(SHARED), chains=1)
    level = numbers["level"]
    assert CLAIM.floor * SET < level <= numbers["face_min"] and result.counterexample is None
    # the level is bound by a point with W_dot > 0 just above it: the evidence that it
    # cannot be raised
    assert numbers["bound"] == "search" and numbers["worst_W"] == level
    assert numbers["worst_W_dot"] > 0
    assert set(numbers["worst"]) == set(search_coordinates(PAPER))
    # each chain's history of c over its rounds: never rising, the least last entry the
    # level
    chains = numbers["chains"]
    assert len(chains) == options.chains and min(c["level"] for c in chains) == level
    assert numbers["rounds"] == sum(len(c["history"]) for c in chains)
    assert numbers["evaluations"] >= numbers["rounds"] * options.evaluations
    assert numbers["starts"] == numbers["rounds"] * 2 * options.starts
    for chain in chains:
        history = chain["history"]
        assert len(history) <= options.max_rounds and history[-1] == chain["level"]
        assert all(b <= a for a, b in zip(history, history[1:], strict=False))
        # converged: the last `quiet` rounds found nothing below c (1 - tolerance)
        before = [numbers["face_min"], *history[:-1]]
        quiet = [c >= b * (1 - options.tolerance) for b, c in zip(before, history,
                                                                    strict=True)]
        assert chain["converged"] == (len(quiet) >= options.quiet
                                      and all(quiet[-options.quiet:]))
    agree = max(c["level"] for c in chains) * (1 - options.tolerance) <= level
    converged = agree and all(c["converged"] for c in chains)
    assert numbers["converged"] == converged
    # the claim is proven on its certified level; the search's is the estimate from
    # above beside it, its rising point re-checked
    assert result.status == "proven"
    assert f"the search's estimate from above c <= {level:.4g} (proven)" in result.summary
    assert "tau_max = 80 N m" in result.detail and "anti-windup" in result.detail


def test_the_paper_region_s_findings_are_made_rigorous(result):
    rigorous = result.numbers["rigorous"]
    # the rising point that bounds c, re-checked in balls: c <= its W, proven
    rising = rigorous["rising"]
    assert rising["proven"] and rising["W_dot_lower"] > 0
    assert result.numbers["level"] <= rising["W_upper"] <= result.numbers["level"] * (1 + 1e-9)
    # W_dot = 0 where only the estimate is off (q_e = 0, e_nu = 0, int e_nu = 0): W_dot
    # is semidefinite on the shell, so no branch-and-bound can close it
    point = rigorous["stationary"]["z"]
    assert CLAIM.floor <= rigorous["stationary"]["W"] <= result.numbers["level"]
    assert [k for k, v in point.items() if v != 0] in (["tau_hat_l~"], ["tau_hat_r~"])
    assert rigorous["bnb"] is None
    assert "no enclosure proves W_dot < 0" in result.detail
    # the rising point that bounds c has a wheel beyond its limit and the integrators
    # held: the level is the torque limit's, and where the wheels are within their
    # limits W_dot is a quadratic form in phi plus R <= 0, proven exactly
    assert rising["load_lower"] > 1 and rising["alpha_upper"] < 1
    assert rigorous["quadratic"]["proven"]
    assert "the level is bound by the torque limit" in result.detail
    assert "proven exactly: where the wheels are within their limits" in result.detail


def test_the_paper_region_is_proven_at_its_certified_level_and_rechecked(result):
    # both certificates, produced at the verifier's default effort, re-checked by the
    # independent checker: Q < 0 on the hull of {W <= c_Q}, and the torque demand below
    # the limit on {W <= c} for a c <= c_Q, well below the search's estimate from above
    import json

    from tests.verify.certificate_check import check_level, check_torque

    level, torque = result.numbers["rigorous"]["level"], result.numbers["rigorous"]["torque"]
    cert = result.numbers["certificate"]
    assert 10 * CLAIM.floor < torque["level"] <= level["level"] < result.numbers["level"]
    assert any(s == "proven" for _, s, _ in level["tried"])
    assert check_level(json.dumps(cert), CLAIM.span) == {
        "leaves": level["leaves"], "bound": level["bound"], "level": level["level"]}
    checked = check_torque(json.dumps(cert["torque"]), CLAIM.tau_max, CLAIM.span)
    assert checked["leaves"] == torque["leaves"] and checked["level"] == torque["level"]
    assert torque["bound"] <= checked["bound"] * 1.1 and checked["bound"] < CLAIM.tau_max
    assert result.status == "proven" and result.checks[0].proven
    assert result.checks[0].value == torque["level"]
    assert result.summary.startswith(f"c = {torque['level']:.4g} proven")
    assert f"estimate from above c <= {result.numbers['level']:.4g}" in result.summary
    assert "positively invariant" in result.detail and "Barbalat" in result.detail


@pytest.mark.parametrize("how", ["torque leaf", "torque level", "no torque", "level leaf",
                                 "no proof"])
def test_a_stored_decision_with_a_corrupted_certificate_is_not_used(result, how):
    # the verify cache re-checks a stored decision from its certificates before it uses
    # it: a torque leaf gone, the torque level raised, the torque certificate dropped
    # while the level is still claimed, a leaf of Q's tree raised, or the status proven
    # with both the torque certificate and its level dropped
    import copy

    from dcl_sym.verify.region_claims import recheck_region_claim

    assert recheck_region_claim(PAPER, CLAIM, result)
    numbers = copy.deepcopy(result.numbers)
    cert = numbers["certificate"]
    if how == "torque leaf":
        cert["torque"]["leaves"].pop(0)
    elif how == "torque level":
        numbers["rigorous"]["torque"]["level"] = cert["torque"]["level"] = 0.01
        cert["torque"]["evaluated_at"] = 0.01 * (1 + 2.0 ** -30)
    elif how == "no torque":
        del cert["torque"]
    elif how == "no proof":
        del cert["torque"]
        numbers["rigorous"]["torque"]["level"] = None
    else:
        node = cert["tree"]
        while "children" in node:
            node = node["children"][0]
        node["bound"] = 10.0  # lambda raised far past what the leaf proves
    assert not recheck_region_claim(PAPER, CLAIM, replace(result, numbers=numbers))


def test_a_wrong_quadratic_form_is_not_proven():
    from dcl_sym.controllers.paper.claims import region_quadratic
    from dcl_sym.verify.region_claims import quadratic_identity

    def wrong(g):
        form = region_quadratic(g)
        Q = form["Q"]
        Q[1, 1] = 0.9 * Q[1, 1]  # the omega_c y_e weight 10 % off
        return {**form, "Q": Q}

    assert quadratic_identity(PAPER, CLAIM)["proven"]
    assert not quadratic_identity(PAPER, replace(CLAIM, quadratic=wrong))["proven"]
    assert quadratic_identity(PAPER, replace(CLAIM, quadratic=None)) is None


def test_no_further_search_contradicts_a_level_reported_as_holding(result):
    # a search from other seeds, a few seconds: a `holds-numerically` level must not be
    # undercut by more than the tolerance; an `undecided` one is an estimate from above
    further = certify_region(PAPER, CLAIM, replace(QUICK, seed=101, quiet=1, max_rounds=2,
                                                   chains=1))
    level = result.numbers["level"]
    if result.status == "holds-numerically":
        assert further["level"] >= level * (1 - RegionOptions().tolerance), further["worst"]
    else:  # proven on the certified level: no rising point below it
        assert result.status == "proven"
        assert further["level"] >= result.numbers["rigorous"]["torque"]["level"]


def test_a_search_whose_rounds_run_out_decides_nothing():
    # one round: it lowers c from the least W on the faces, so it cannot have converged
    found = verify_region_claim(PAPER, CLAIM, replace(QUICK, quiet=1, max_rounds=1,
                                                      chains=1), levels=LOW)
    assert found.status == "undecided" and found.counterexample is None
    assert found.numbers["rounds"] == 1 and not found.numbers["converged"]
    assert found.numbers["level"] > SET * CLAIM.floor
    assert "not converged (a chain's last rounds still lowered its c" in found.detail


def test_the_rising_point_rises_on_the_simulated_loop(result):
    # W_dot at the worst point, recomputed by finite differences of W along the very
    # right-hand side the simulator integrates (limited: saturation, anti-windup)
    worst = result.numbers["worst"]
    W = composite_function(PAPER, CLAIM)
    p = PAPER.param_vector()
    tau_d = np.array(CLAIM.tau_d)
    rhs = ClosedLoop(REFERENCES["figure_eight"], PAPER, limited=True).rate()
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
    found = verify_region_claim(PAPER, bare, QUICK, levels=LOW)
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
    assert found.numbers["rigorous"]["rising"]["proven"]  # W_dot > 0 there, in balls
    assert found.summary.endswith("(re-checked in balls)")
    calm = verify_region_claim(kanayama, replace(claim, tau_d=(0.0, 0.0)), QUICK)
    K_y = kanayama.param_vector()[kanayama.param_names.index("K_y")]
    assert calm.status == "holds-numerically" and calm.numbers["bound"] == "box"
    assert calm.numbers["converged"]
    assert calm.numbers["rounds"] == QUICK.chains * QUICK.quiet
    assert calm.numbers["level"] == pytest.approx(2 / K_y, rel=1e-6)


def test_the_rising_point_is_rechecked_by_the_independent_checker(result):
    import casadi as ca

    from dcl_sym.controllers.closed_loop import plant_vector
    from dcl_sym.verify.region import search_expressions
    from tests.verify.certificate_check import check_rising

    p = PAPER.param_vector()
    z, *outputs = search_expressions(
        PAPER, CLAIM, p, plant_vector(p[:5], 0.0, (CLAIM.tau_max, CLAIM.tau_max)))
    f = ca.Function("rising", [z], outputs)
    point = [result.numbers["worst"][n] for n in search_coordinates(PAPER)]
    found = check_rising(f, point, CLAIM.floor)
    assert found["rising"] and found["saturating"]
    assert found["W"] == pytest.approx(result.numbers["level"], rel=1e-9)
    # a corrupted point (the posture errors halved) is not confirmed as one
    corrupted = [v / 2 if n in ("x_e", "y_e", "theta_e") else v
                 for n, v in zip(search_coordinates(PAPER), point, strict=True)]
    assert not check_rising(f, corrupted, CLAIM.floor)["rising"]



def test_the_cache_rechecks_a_stored_result_from_its_certificate(result):
    # what the verify cache runs before it takes a stored result: the level's
    # certificate and the rising point, each re-checked; a corrupted one is refused
    import copy

    from dcl_sym.verify.region_claims import recheck_region_claim

    assert recheck_region_claim(PAPER, CLAIM, result)
    raised = copy.deepcopy(result.numbers)
    leaf = raised["certificate"]["tree"]
    while "children" in leaf:
        leaf = leaf["children"][-1]
    leaf["bound"] = 100 * leaf["bound"] + 1.0
    assert not recheck_region_claim(PAPER, CLAIM, replace(result, numbers=raised))
    moved = copy.deepcopy(result.numbers)
    moved["worst"] = dict.fromkeys(moved["worst"], 0.0)  # the origin: W < floor there
    assert not recheck_region_claim(PAPER, CLAIM, replace(result, numbers=moved))

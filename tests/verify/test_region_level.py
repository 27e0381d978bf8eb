"""The certified level of a region claim's quadratic form (dcl_sym.verify.region_level):
Q proven negative definite on the hull of {W <= c} at a small level, the certificate
re-checked by the toolkit and by the independent checker
(tests/verify/certificate_check.py), a corrupted one rejected by both, and a Q that is
indefinite at a point of the hull found there."""

from __future__ import annotations

import copy
import json
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.controllers import CONTROLLERS  # noqa: E402
from dcl_sym.controllers.paper.claims import region_quadratic  # noqa: E402
from dcl_sym.errors import ParameterError  # noqa: E402
from dcl_sym.verify.region_level import (  # noqa: E402
    LevelOptions,
    certified_level,
    least_ratio,
    level_box,
    quadratic_functions,
    recheck_level,
)
from tests.verify.certificate_check import check_level  # noqa: E402

PAPER = CONTROLLERS["paper"]
CLAIM = PAPER.region_claims[0]
#: A small level: Q closes on about a hundred boxes in under a second.
SMALL = LevelOptions(high=0.01, bisections=1)


@pytest.fixture(scope="module")
def small():
    return certified_level(PAPER, CLAIM, SMALL)


@pytest.fixture(scope="module")
def functions():
    return quadratic_functions(PAPER, CLAIM)


def test_q_is_proven_negative_definite_on_the_hull_of_a_small_level(small):
    assert small["level"] == 0.01 and small["tried"] == [[0.01, "proven", small["boxes"]]]
    assert small["bound"] > 0 and small["leaves"] >= 1
    cert = small["certificate"]
    assert recheck_level(cert, CLAIM.span)
    text = json.dumps(cert, allow_nan=False)
    rechecked = check_level(text, CLAIM.span)
    assert rechecked == {"leaves": small["leaves"], "bound": small["bound"], "level": 0.01}


def _first_leaf(tree: dict) -> dict:
    """The leaf both checkers visit first (the last child, all the way down)."""
    while "children" in tree:
        tree = tree["children"][-1]
    return tree


def _corrupted(cert: dict, how: str) -> dict:
    bad = copy.deepcopy(cert)
    if how == "level":  # a higher level: g is no longer below tanh(kappa s)/(kappa s)
        bad["level"] = 1.5 * cert["level"]
    elif how == "bound":
        leaf = _first_leaf(bad["tree"])
        leaf["bound"] = 100 * leaf["bound"] + 1.0
    elif how == "box":  # the root box shrunk: V1 is not above c on its face
        bad["tree"]["box"][0] = [0.5 * v for v in bad["tree"]["box"][0]]
    elif how == "leaf":  # a node with one child: part of the box is not covered
        node = bad["tree"]
        while "children" in node["children"][-1]:
            node = node["children"][-1]
        node["children"].pop(0)
    elif how == "span":  # the hull over half the period
        bad["span"] = cert["span"] / 2
    return bad


@pytest.mark.parametrize("how", ["level", "bound", "box", "leaf", "span"])
def test_a_corrupted_certificate_is_rejected_by_both_checkers(small, how):
    bad = _corrupted(small["certificate"], how)
    assert not recheck_level(bad, CLAIM.span)
    with pytest.raises(ValueError):
        check_level(json.dumps(bad), CLAIM.span)


def test_the_level_box_holds_the_set_and_the_hull_of_omega_c_and_v_r(functions):
    c = 0.02
    box = level_box(functions, CLAIM, c, 64)
    rng = np.random.default_rng(3)
    # V1 > c outside the box's first three (sampled), and omega_c, v_r along the period
    # at points of (y_e, theta_e) in the box inside its last two
    points = rng.uniform(-1, 1, (3, 4000)) * 2 * np.abs(box[:3, 1:2])
    V1 = np.array(functions["part"](points)).ravel()
    inside = np.all(np.abs(points) <= box[:3, 1:2], axis=0)
    assert np.all(inside[V1 <= c]) and np.sum(V1 <= c) > 100
    t = rng.uniform(0, CLAIM.span, 4000)
    f = rng.uniform(box[1:3, 0:1], box[1:3, 1:2], (2, 4000))
    omega_v = np.array(functions["hull"].map(4000)(t, f))
    assert np.all((box[3:, 0:1] <= omega_v) & (omega_v <= box[3:, 1:2]))
    # g rounded down from tanh(kappa s) / (kappa s), s = sqrt(2 c / w)
    x = functions["kappa"] * np.sqrt(2 * c / functions["w"])
    assert least_ratio(c, functions["w"], functions["kappa"]) == pytest.approx(
        np.tanh(x) / x, rel=1e-12)
    assert least_ratio(c, functions["w"], functions["kappa"]) <= np.tanh(x) / x


def test_an_indefinite_q_is_found_at_a_point_and_certifies_no_level():
    def wrong(g):
        form = region_quadratic(g)
        Q = ca.SX(form["Q"])
        Q[0, 0] = -0.01 * Q[0, 0]  # the x_bar_e weight of the wrong sign
        return {**form, "Q": Q}

    found = certified_level(PAPER, replace(CLAIM, quadratic=wrong),
                            LevelOptions(high=0.01, bisections=2, quadratic_boxes=50))
    assert found["level"] is None and found["certificate"] is None
    assert [status for _, status, _ in found["tried"]] == ["indefinite", "indefinite"]


def test_bad_options_and_a_claim_without_a_form_are_refused():
    with pytest.raises(ParameterError, match="`bisections` must be an integer >= 1, got 0"):
        LevelOptions(bisections=0)
    with pytest.raises(ParameterError, match="`high` must be a finite number > 0, got -1"):
        LevelOptions(high=-1)
    with pytest.raises(ParameterError, match="needs the claim's quadratic form"):
        certified_level(PAPER, replace(CLAIM, quadratic=None))


def test_w_splits_as_the_certificate_assumes():
    # the level rests on W = V1 + w |S|^2 / 2 + w |tau_tilde|^2 / (2 mu) + rho/2 |int
    # e_nu|^2 >= V1, w |S|^2 / 2 (S = e_nu + c int e_nu): checked on the search's own W
    # at random points, V1 the form's part at its bound free variables
    from dcl_sym.controllers.paper.claims import REGION_WEIGHTS
    from dcl_sym.core import symbols as sym
    from dcl_sym.core.reference import REFERENCES, reference_signals
    from dcl_sym.verify.region import claim_search

    search, _ = claim_search(PAPER, CLAIM)
    form = region_quadratic(ca.SX.sym("g"))
    gains = dict(zip(PAPER.param_names, PAPER.param_vector(), strict=True))
    t, signals = reference_signals(REFERENCES[CLAIM.reference])
    V1 = ca.substitute(ca.substitute(form["part"], form["free"], form["bind"]),
                       ca.vertcat(PAPER.p, sym.nu_r), ca.vertcat(PAPER.param_vector(),
                                                                 signals[2:4]))
    V1 = ca.Function("V1", [t, sym.q_e], [V1])
    rng = np.random.default_rng(5)
    w, rho = REGION_WEIGHTS["w"], REGION_WEIGHTS["rho"]
    C = np.array([gains["c1"], gains["c2"]])
    for z in rng.standard_normal((40, 10)) * [3, .3, .3, .5, .5, .5, .05, .05, 5, 5]:
        S = z[4:6] + C * z[6:8]
        split = (float(V1(z[0], z[1:4])) + w * S @ S / 2 + rho * z[6:8] @ z[6:8] / 2
                 + w * z[8:10] @ z[8:10] / (2 * gains["mu"]))
        assert float(search(z)[0]) == pytest.approx(split, rel=1e-9, abs=1e-12)

"""The torque side of paper_region's level: the demand in the normalized coordinates is
the search's own (W = c |xi|^2, the same |tau|) and its rate the closed loop's, the
branch-and-bound proves a small level and does not prove one under a limit the demand
exceeds."""

from __future__ import annotations

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest

pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.controllers import CONTROLLERS  # noqa: E402
from dcl_sym.controllers.anti_windup import BOUNDARY_RATE  # noqa: E402
from dcl_sym.controllers.closed_loop import (  # noqa: E402
    ClosedLoop,
    controller_function,
    plant_vector,
    reference_input,
    state_layout,
)
from dcl_sym.controllers.layout import SIGNALS  # noqa: E402
from dcl_sym.core import symbols as sym  # noqa: E402
from dcl_sym.core.reference import REFERENCES, reference_signals  # noqa: E402
from dcl_sym.core.tracking import inverse_error_transform  # noqa: E402
from dcl_sym.errors import ParameterError  # noqa: E402
from dcl_sym.verify.affine import Affine, AffineFunction  # noqa: E402
from dcl_sym.verify.region import claim_search  # noqa: E402
from dcl_sym.verify.region_level import LevelOptions  # noqa: E402
from dcl_sym.verify.region_torque import (  # noqa: E402
    _covers,
    _quarters,
    recheck_torque,
    torque_bnb,
    torque_certificate,
    torque_functions,
    torque_level,
)
from tests.verify.certificate_check import check_torque, slice_bounds  # noqa: E402

PAPER = CONTROLLERS["paper"]
CLAIM = PAPER.region_claims[0]


@pytest.fixture(scope="module")
def demand():
    return torque_functions(PAPER, CLAIM)


def test_the_demand_is_the_search_s_on_the_image_of_the_ball(demand):
    search, _ = claim_search(PAPER, CLAIM)
    xi, level, errors = CLAIM.quadratic(ca.SX.sym("g"))["normalized"]
    t, signals = reference_signals(REFERENCES[CLAIM.reference])
    errors = ca.substitute(ca.substitute(errors, PAPER.p, ca.DM(PAPER.param_vector())),
                           sym.nu_r, signals[SIGNALS["nu_r"]])
    point = ca.Function("point", [t, xi, level], [errors])
    rng = np.random.default_rng(3)
    for c in (0.003, 0.05):
        for _ in range(8):
            x = rng.standard_normal(9)
            x *= rng.uniform() / np.linalg.norm(x)
            time = rng.uniform(0, CLAIM.span)
            z = np.concatenate([[time], np.array(point(time, x, c)).ravel()])
            W, _, load = (float(v) for v in search(z))
            assert W == pytest.approx(c * x @ x, rel=1e-8)
            tau = np.array(demand(time, x, c)[0]).ravel()
            assert np.abs(tau).max() == pytest.approx(load * CLAIM.tau_max, rel=1e-9)


@pytest.fixture(scope="module")
def small(demand):
    """The torque side proven at c = 2e-4, and its certificate's JSON."""
    found = torque_bnb(demand, CLAIM, 2e-4, 32, 200)
    return found, torque_certificate(demand, CLAIM, 2e-4, found)


def test_a_small_level_is_proven_and_a_low_limit_is_not(demand, small):
    found, _ = small
    assert found["status"] == "proven" and found["open"] == 0
    assert found["bound"] < CLAIM.tau_max
    covered = sorted((leaf[0], leaf[1]) for leaf in found["leaves"] if leaf[2] is None)
    assert covered[0][0] == 0 and covered[-1][1] == CLAIM.span
    assert all(a[1] == b[0] for a, b in zip(covered[:-1], covered[1:], strict=True))  # no gap
    # the demand at the origin is about tau_d = (20, 25) N m: a 24 N m limit is exceeded
    low = dataclasses.replace(CLAIM, tau_max=24.0)
    assert torque_bnb(demand, low, 2e-4, 32, 8)["status"] == "undecided"


def test_bad_effort_is_refused(demand):
    with pytest.raises(ParameterError, match="`c` must be"):
        torque_bnb(demand, CLAIM, 0.0, 4, 4)
    with pytest.raises(ParameterError, match="`slices` must be"):
        torque_bnb(demand, CLAIM, 0.01, 0, 4)


def test_the_demand_s_rate_is_that_of_the_closed_loop(demand):
    # d tau / dt by AD of the law on the closed-loop state X along the closed loop's own
    # rate (the simulator's), at points of the image of the ball: the frame's rate in
    # error coordinates, with the reference's rates as variables, must equal it
    reference = REFERENCES[CLAIM.reference]
    p = PAPER.param_vector()
    p_plant = plant_vector(p[:5], 0.0, (CLAIM.tau_max,) * 2)
    layout = state_layout(PAPER)
    t, signals = reference_signals(reference)
    X = ca.SX.sym("X", layout.width)
    q, nu, xc, heading = (X[layout[k]] for k in ("q", "nu", "xc", "theta_r"))
    law = controller_function(PAPER)
    tau_X = law(q, nu, reference_input(signals, heading), xc, p)[0]
    X_dot = ClosedLoop(reference, PAPER).rate()(t, X, CLAIM.tau_d, p, p_plant)
    tau_rate = ca.jacobian(tau_X, X) @ X_dot + ca.jacobian(tau_X, t)
    along = ca.Function("along", [t, X], [tau_X, tau_rate])
    # X from (t, errors): the search's own map (nu = nu_c - e_nu)
    xi, level, errors = CLAIM.quadratic(ca.SX.sym("g"))["normalized"]
    errors = ca.substitute(ca.substitute(errors, PAPER.p, ca.DM(p)), sym.nu_r,
                           signals[SIGNALS["nu_r"]])
    theta_r = signals[SIGNALS["theta_r0"]]
    q_of = inverse_error_transform(ca.vertcat(signals[SIGNALS["p_r"]], theta_r), errors[0:3])
    xc_of = errors[5:] + ca.substitute(CLAIM.origin(), sym.tau_d, ca.DM(CLAIM.tau_d))
    nu_free = ca.SX.sym("nu", 2)
    nu_c = law(q_of, nu_free, reference_input(signals, theta_r), xc_of, p)[3]
    state = ca.Function("state", [t, xi, level],
                        [ca.vertcat(q_of, nu_c - errors[3:5], xc_of, theta_r)])
    rng = np.random.default_rng(4)
    for _ in range(6):
        x = rng.standard_normal(9)
        x *= rng.uniform() / np.linalg.norm(x)
        time = rng.uniform(0, CLAIM.span)
        tau, rate = (np.array(v).ravel() for v in along(time, state(time, x, 0.01)))
        mine, my_rate = (np.array(v).ravel() for v in demand(time, x, 0.01))
        np.testing.assert_allclose(mine, tau, rtol=1e-9)
        np.testing.assert_allclose(my_rate, rate, rtol=1e-7, atol=1e-7 * np.abs(rate).max())


def test_the_independent_checker_re_checks_the_certificate(small):
    _, cert = small
    checked = check_torque(json.dumps(cert), CLAIM.tau_max, CLAIM.span)
    assert checked["leaves"] == len(cert["leaves"]) and checked["bound"] < CLAIM.tau_max


@pytest.mark.parametrize("how", ["raised level", "removed slice", "lowered bound",
                                 "other limit"])
def test_a_corrupted_torque_certificate_is_rejected(small, how):
    cert = json.loads(json.dumps(small[1]))
    if how == "raised level":
        cert["level"] = cert["evaluated_at"] = 0.2
    elif how == "removed slice":
        del cert["leaves"][len(cert["leaves"]) // 2]
    elif how == "lowered bound":
        cert["leaves"][0][3] -= 10.0
    else:
        cert["tau_max"] = 30.0
    rejected = "does not hold|do not cover|not the claim.s|cannot enclose|does not enclose"
    with pytest.raises(ValueError, match=rejected):
        check_torque(json.dumps(cert), CLAIM.tau_max if how != "other limit" else None,
                     CLAIM.span)


def test_the_hardest_slice_at_c_0_003_is_below_the_limit_by_both_evaluators(demand):
    # t in [1.190, 1.203] s, the slice of the c = 0.003 certificate the checker rejected
    # (80.22 N m) while it lost the second-order form of every wide 1/x: both evaluators'
    # bounds hold the samples of the slice and are below tau_max, within the checker's 10 %
    span, c = CLAIM.span, 0.003
    low, high = span * 97 / 1024, span * 98 / 1024
    level = c * (1 + 2.0 ** -30)  # the certificate's evaluated_at
    xi = [Affine.symbol(j, 10, 9) for j in range(9)]
    forms = AffineFunction(demand, 10, 9)([Affine.interval(low, high, 9, 10, 9)], xi, [level])
    mine = [max(-a.range()[0], a.range()[1]) + max(-b.range()[0], b.range()[1]) / BOUNDARY_RATE
            for a, b in zip(*forms, strict=True)]
    checker = [float(h) for h in slice_bounds(demand, low, high, level, BOUNDARY_RATE)]
    rng = np.random.default_rng(5)
    x = rng.standard_normal((9, 300))
    x /= np.linalg.norm(x, axis=0) / np.where(rng.uniform(size=300) < 0.5, 1.0,
                                              rng.uniform(size=300) ** (1 / 9))
    tau, tau_dot = (np.array(v) for v in demand(rng.uniform(low, high, (1, 300)), x, level))
    sampled = (np.abs(tau) + np.abs(tau_dot) / BOUNDARY_RATE).max(axis=1)
    for w in (0, 1):
        assert sampled[w] <= min(mine[w], checker[w])
        assert max(mine[w], checker[w]) < CLAIM.tau_max and checker[w] <= 1.1 * mine[w]


def test_the_package_s_recheck_accepts_the_certificate_and_rejects_its_corruptions(small):
    # the verify cache's re-check (the package's own evaluator, a batch): the claim's
    # limit, period, k and demand, a cover of the period and the ball, every leaf below
    # the limit
    cert = json.loads(json.dumps(small[1]))
    assert recheck_torque(cert, PAPER, CLAIM)
    other = dataclasses.replace(CLAIM, tau_d=(10.0, 25.0))
    corruptions = {
        "missing leaf": lambda c: c["leaves"].pop(len(c["leaves"]) // 2),
        "raised level": lambda c: c.update(level=0.02, evaluated_at=0.02 * (1 + 2.0 ** -30)),
        "evaluated below": lambda c: c.update(evaluated_at=c["level"]),
        "lower limit": lambda c: c.update(tau_max=24.0),
        "other demand": lambda c: c.update(function=torque_functions(PAPER, other).serialize()),
        "no slices": lambda c: c.pop("slices"),
        "a slice moved": lambda c: c["leaves"][0].__setitem__(1, c["leaves"][0][1] * 0.99),
    }
    for how, corrupt in corruptions.items():
        bad = json.loads(json.dumps(cert))
        corrupt(bad)
        assert not recheck_torque(bad, PAPER, CLAIM), how
    # a limit the demand exceeds: the cover holds, a leaf's re-evaluated bound does not
    assert not recheck_torque(cert, PAPER, dataclasses.replace(CLAIM, tau_max=24.0))


def test_the_cover_is_rebuilt_from_the_top_with_cells():
    # [0, 1] in one slice, split into its four quadrants' squares; one square split in
    # t, another into its quarters inside the disk: a cover; less any leaf, none
    whole = [[0.0, 1.0, [list(r) for r in q], 1.0] for q in _quarters(None)]
    first, second, *rest = whole
    split_t = [[0.0, 0.5, first[2], 1.0], [0.5, 1.0, first[2], 1.0]]
    squares = _quarters(tuple(map(tuple, second[2])))
    corner = ((-1.0, -0.5), (0.5, 1.0))  # split once more
    squares.remove(corner)
    inner = _quarters(corner)
    assert len(inner) == 3  # its own corner square lies outside the unit disk
    cells = [[0.0, 1.0, [list(r) for r in q], 1.0] for q in (*squares, *inner)]
    leaves = split_t + cells + rest
    assert _covers(leaves, 1.0, 1)
    for k in range(len(leaves)):
        assert not _covers(leaves[:k] + leaves[k + 1:], 1.0, 1), k
    assert not _covers(leaves, 1.0, 2)  # other starting slices


def test_the_torque_level_is_the_largest_proven_below_q_s(demand):
    effort = LevelOptions(torque_levels=(1e-3, 2e-4, 1e-4), torque_slices=32,
                          torque_evaluations=200)
    found = torque_level(PAPER, CLAIM, 5e-4, effort)  # 1e-3 is above Q's: not tried
    assert found["level"] == 2e-4 and [c for c, *_ in found["tried"]] == [2e-4]
    assert found["bound"] < CLAIM.tau_max and recheck_torque(found["certificate"], PAPER,
                                                             CLAIM)
    starved = torque_level(PAPER, CLAIM, 5e-4, dataclasses.replace(effort,
                                                                   torque_evaluations=1))
    assert starved["level"] is None and starved["certificate"] is None
    assert [s for _, s, _ in starved["tried"]] == ["undecided", "undecided"]
    with pytest.raises(ParameterError, match="`highest` must be"):
        torque_level(PAPER, CLAIM, 0.0, effort)
    with pytest.raises(ParameterError, match="`torque_levels` must be"):
        LevelOptions(torque_levels=(0.003, -1.0))
    with pytest.raises(ParameterError, match="`torque_evaluations` must be"):
        LevelOptions(torque_evaluations=0)


def test_a_cell_near_the_sphere_keeps_all_of_the_ball_above_it():
    # squares whose least distance from 0 is just below 1: the other seven coordinates'
    # radius rho must satisfy rho^2 >= 1 - d^2 exactly (d^2 from the square's doubles),
    # whatever the roundings of d^2 (1 - d^2 is tiny there, its relative error large)
    from fractions import Fraction

    from dcl_sym.verify.region_torque import _cell_forms, _inside

    for k in range(40, 53):
        for low in (math.sqrt(0.5) * (1 - 2.0 ** -k), math.nextafter(math.sqrt(0.5), 0)):
            cell = ((low, 1.0), (low, 1.0))
            d2 = 2 * Fraction(low) ** 2
            assert _inside(cell) or d2 >= 1
            if _inside(cell):
                rho = Fraction(float(_cell_forms([cell], 7)[0].a[0, 0]))
                assert rho * rho >= 1 - d2, (k, low)


@pytest.fixture(scope="module")
def with_cells(demand):
    """A certificate with cells: c = 0.0037 over the first 1.3 s (the hardest turn of
    the figure-eight), where slices of t alone do not close."""
    claim = dataclasses.replace(CLAIM, span=1.3)
    found = torque_bnb(demand, claim, 0.0037, 13, 3000)
    assert found["status"] == "proven"
    return claim, torque_certificate(demand, claim, 0.0037, found)


def test_the_independent_checker_re_checks_cells_and_their_cover(with_cells):
    claim, cert = with_cells
    cells = [k for k, leaf in enumerate(cert["leaves"]) if leaf[2] is not None]
    assert len(cells) >= 50  # squares of (xi_1, xi_2) at several depths
    checked = check_torque(json.dumps(cert), claim.tau_max, claim.span)
    assert checked["leaves"] == len(cert["leaves"]) and checked["bound"] < claim.tau_max
    for how in ("a cell removed", "a cell shrunk"):
        bad = json.loads(json.dumps(cert))
        square = bad["leaves"][cells[len(cells) // 2]][2]
        if how == "a cell removed":
            del bad["leaves"][cells[len(cells) // 2]]
        else:
            square[0][1] = 0.5 * (square[0][0] + square[0][1])
        with pytest.raises(ValueError, match="do not cover the period and the ball"):
            check_torque(json.dumps(bad), claim.tau_max, claim.span)
        assert not recheck_torque(bad, PAPER, claim), how
    assert recheck_torque(cert, PAPER, claim)

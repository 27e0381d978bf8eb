"""The margins in ball arithmetic (dcl_sym.verify.enclosed_margins): eigenvalue
enclosures that hold the true eigenvalues, near-double eigenvalues bounded by Gershgorin
after a similarity, defective ones by a Lyapunov certificate, verdicts that follow the
bounds, the lagged loop refuted."""

from __future__ import annotations

import numpy as np
import pytest

flint = pytest.importorskip("flint", reason="pip install 'python-flint==0.9.0'")

from dcl_sym.controllers import CONTROLLERS  # noqa: E402
from dcl_sym.verify.ball import lower, upper  # noqa: E402
from dcl_sym.verify.enclosed_margins import (  # noqa: E402
    eigenvalue_discs,
    enclosed_inner_loop,
    enclosed_sampled_loop,
    lyapunov_certifies,
)
from dcl_sym.verify.margins import MarginOptions, sampled_loop  # noqa: E402

FEW = MarginOptions(points=1)


def _column_major(matrix: np.ndarray) -> list:
    return [flint.arb(float(x)) for x in matrix.T.ravel()]


def _holds(discs, value: complex) -> bool:
    """Whether ``value`` may lie in a disc: within r of a point of its centre ball."""
    found, _ = discs
    return any(lower(abs(z - flint.acb(value))) <= r for z, r in found)


def test_the_eigenvalue_balls_hold_the_eigenvalues_of_random_matrices():
    rng = np.random.default_rng(3)
    for _ in range(5):
        J = rng.standard_normal((5, 5))
        discs = eigenvalue_discs(_column_major(J), 5)
        assert discs[1] == "eigenvalue balls"
        # numpy's eigenvalues lie within their rounding of the balls
        for value in np.linalg.eigvals(J):
            assert min(upper(abs(z - flint.acb(complex(value)))) for z, _ in discs[0]) < 1e-10


def test_the_eigenvalue_balls_contain_known_eigenvalues_exactly():
    # a rotation block (0.5 +- 0.75j) and a triangular block (0.25, -0.125, 1.5), mixed
    # by a permutation: the eigenvalues are exact doubles
    J = np.zeros((5, 5))
    J[0:2, 0:2] = [[0.5, -0.75], [0.75, 0.5]]
    J[2:5, 2:5] = [[0.25, 3.0, -1.0], [0.0, -0.125, 2.0], [0.0, 0.0, 1.5]]
    order = [3, 0, 4, 1, 2]
    J = J[np.ix_(order, order)]
    discs = eigenvalue_discs(_column_major(J), 5)
    for value in (0.5 + 0.75j, 0.5 - 0.75j, 0.25, -0.125, 1.5):
        assert _holds(discs, value), value
    assert not _holds(discs, 1.5 + 1e-12)


def test_a_near_double_eigenvalue_is_bounded_by_discs_that_hold_it():
    # like the paper's sampled inner loop, exp(-4 h) twice: here 0.996 +- sqrt(1e-3 d) for
    # every d in [0, 2e-12], a pair that meets, which Arb's balls cannot isolate
    entries = [flint.arb(0.996), flint.arb(1e-12, 1e-12), flint.arb(1e-3), flint.arb(0.996)]
    discs = eigenvalue_discs(entries, 2)
    assert discs[1] == "Gershgorin discs after a similarity"
    for d in (0.0, 1e-12, 2e-12):
        for sign in (-1, 1):
            assert _holds(discs, 0.996 + sign * np.sqrt(1e-3 * d)), d
    assert max(upper(abs(z)) + r for z, r in discs[0]) < 0.99601


def test_a_matrix_with_a_ball_that_is_not_finite_gives_no_discs():
    entries = _column_major(np.eye(2))
    entries[1] = flint.arb("nan")
    assert eigenvalue_discs(entries, 2) is None


def test_the_sampled_loop_is_proven_stable_at_1khz_and_unstable_with_a_lag():
    paper = CONTROLLERS["paper"]
    stable = enclosed_sampled_loop(paper, 1000.0, 0, "nu", FEW)
    numeric = sampled_loop(paper, 1000.0, 0, "nu", FEW)["spectral_radius"]
    assert stable["verdict"] == "proven"
    assert numeric <= stable["worst_upper"] < 1 and stable["entry_radius"] < 1e-12
    lagged = enclosed_sampled_loop(paper, 1000.0, 1, "nu", FEW)
    assert lagged["verdict"] == "refuted"
    assert max(p["radius_lower"] for p in lagged["points"]) > 1.1


def test_the_frozen_inner_loop_of_paper_robust_is_proven_hurwitz():
    found = enclosed_inner_loop(CONTROLLERS["paper_robust"], FEW)
    assert found["verdict"] == "proven" and found["worst_upper"] < -10
    assert all(p["real_lower"] <= p["real_upper"] < 0 for p in found["points"])


def test_a_lyapunov_certificate_bounds_a_defective_eigenvalue_and_no_better():
    # a Jordan block (the lag buffers' shift is one at 0): Arb's balls cannot isolate it
    jordan = np.array([[0.5, 1.0, 0.0], [0.0, 0.5, 1.0], [0.0, 0.0, 0.5]])
    entries = _column_major(jordan)
    assert lyapunov_certifies(entries, 3, True, 0.75)
    assert not lyapunov_certifies(entries, 3, True, 0.45)  # the radius is 0.5
    continuous = _column_major(jordan - 1.5 * np.eye(3))  # -1, three times
    assert lyapunov_certifies(continuous, 3, False, -0.5)
    assert not lyapunov_certifies(continuous, 3, False, -1.2)

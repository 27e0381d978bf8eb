"""The exact stability tests: Schur-Cohn and Hurwitz on known polynomials (stable,
unstable, on the boundary), agreement with the roots on random ones, the exact
characteristic polynomial, and the exact evaluation of CasADi graphs."""

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

from dcl_sym.verify.stability import (
    NotExact,
    characteristic_polynomial,
    evaluate_exactly,
    hurwitz,
    rational,
    schur_cohn,
)


@pytest.mark.parametrize("roots, stable", [
    ([0.2, 0.3], True),
    ([-0.9, 0.5 + 0.5j, 0.5 - 0.5j], True),
    ([1.1, 0.5], False),
    ([0.5, -1.5], False),
    ([0.8j, -0.8j, 0.99], True),
])
def test_schur_cohn_on_known_polynomials(roots, stable):
    coefficients = [Fraction(c).limit_denominator(10**6) for c in np.real(np.poly(roots))]
    assert schur_cohn(coefficients).stable is stable


def test_a_root_on_the_unit_circle_is_not_stable():
    # (z - 1)(z - 1/2) and z^2 + 1: roots on the circle, exactly; (z - 2)(z - 1/2):
    # reciprocal roots, the same singular step
    for coefficients in ([1, Fraction(-3, 2), Fraction(1, 2)], [1, 0, 1],
                         [1, Fraction(-5, 2), 1]):
        test = schur_cohn(coefficients)
        assert not test.stable and "|p(0)| = |lead|" in test.reason
    # a root just inside is stable, exactly: (z - (1 - 10^-12)) (z - 1/2)
    inside = 1 - Fraction(1, 10**12)
    assert schur_cohn([1, -(inside + Fraction(1, 2)), inside / 2]).stable


@pytest.mark.parametrize("coefficients, stable", [
    ([1, 3, 2], True),            # (s + 1)(s + 2)
    ([1, -1, 2], False),          # roots with Re = 1/2
    ([1, 0, 1], False),           # +-j: the boundary
    ([1, 1, 0], False),           # a root at 0
    ([1, 2, 3, 4, 5], False),     # Routh: a sign change
    ([1, 6, 11, 6], True),        # (s + 1)(s + 2)(s + 3)
    ([1, -1], False),             # s = 1: the bilinear image loses its degree
])
def test_hurwitz_on_known_polynomials(coefficients, stable):
    assert hurwitz(coefficients).stable is stable


def test_the_tests_agree_with_the_roots(rng):
    for _ in range(200):
        coefficients = [Fraction(int(c), 8) for c in rng.integers(-16, 17, 5)]
        coefficients[0] = Fraction(int(rng.integers(1, 9)))
        roots = np.roots([float(c) for c in coefficients])
        if np.min(np.abs(np.abs(roots) - 1)) > 1e-9:
            assert schur_cohn(coefficients).stable is bool(np.all(np.abs(roots) < 1))
        if np.min(np.abs(roots.real)) > 1e-9:
            assert hurwitz(coefficients).stable is bool(np.all(roots.real < 0))


def test_characteristic_polynomial_is_exact(rng):
    A = rng.integers(-5, 6, (6, 6))
    exact = characteristic_polynomial([[Fraction(int(x)) for x in row] for row in A])
    assert all(c.denominator == 1 for c in exact)
    assert np.allclose([float(c) for c in exact], np.poly(A), rtol=1e-9, atol=1e-6)
    assert characteristic_polynomial([[Fraction(1, 3)]]) == [1, Fraction(-1, 3)]
    with pytest.raises(ValueError, match="must be square"):
        characteristic_polynomial([[1, 2]])


def test_floats_are_the_rationals_they_denote():
    assert rational(0.1) == Fraction(1, 10) and rational(3) == 3
    with pytest.raises(NotExact):
        rational(float("inf"))
    with pytest.raises(ValueError, match="zero polynomial"):
        schur_cohn([0, 0])


def test_exact_evaluation_of_a_casadi_graph():
    x, y = ca.SX.sym("x"), ca.SX.sym("y", 2)
    f = ca.Function("f", [x, y], [ca.vertcat(x / 3 + ca.tanh(y[0]) + ca.cos(y[1]),
                                             y[0] * y[1]), ca.sqrt(x)])
    out = evaluate_exactly(f, [[Fraction(9, 4)], [0, 0]])
    assert out == [[Fraction(7, 4), 0], [Fraction(3, 2)]]
    with pytest.raises(NotExact, match="OP_SIN"):
        evaluate_exactly(ca.Function("g", [x], [ca.sin(x)]), [[1]])
    with pytest.raises(ValueError, match="takes 2 values"):
        evaluate_exactly(f, [[1], [1]])

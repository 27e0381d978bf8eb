"""Exact stability tests in rational arithmetic (Python :class:`fractions.Fraction` in
and out; FLINT's exact integers and rationals, through python-flint, for the heavy
arithmetic).

- :func:`characteristic_polynomial`: det(z I - A) of a rational matrix, exactly
  (FLINT's ``fmpq_mat.charpoly``: no rounding).
- :func:`schur_cohn`: are all roots of a real polynomial strictly inside the unit circle
  (discrete-time stability)?  The Schur-Cohn recursion: p is Schur stable iff
  |p(0)| < |lead(p)| and (lead(p) p(z) - p(0) p*(z)) / z is, p*(z) = z^n p(1/z) the
  reciprocal polynomial (Schur 1917, Cohn 1922; Jury's table is the same recursion),
  on integer coefficients (p scaled by the common denominator, each step divided by
  the content: a positive factor, which moves no root).
- :func:`hurwitz`: are all roots strictly in the left half plane (continuous-time
  stability)?  The bilinear map s = (z - 1)/(z + 1) takes the open left half plane onto
  the open unit disc, so p(s) is Hurwitz iff (z + 1)^n p((z - 1)/(z + 1)) is Schur stable.
- :func:`evaluate_exactly`: a CasADi ``Function`` evaluated on rationals by replaying its
  instructions, for expressions that are rational at the point (transcendental functions
  only where their value is rational: sin 0, cos 0, tanh 0, ...).

A root on the circle (or the imaginary axis) is not strictly stable: the boundary case
is reported as unstable, with the step of the recursion at which it shows.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction

import casadi as ca

from ..core.calculus import op_name
from .ball import arb_module

__all__ = [
    "NotExact",
    "StabilityTest",
    "characteristic_polynomial",
    "evaluate_exactly",
    "hurwitz",
    "rational",
    "schur_cohn",
]


class NotExact(ValueError):
    """An expression that is not rational at the point asked (e.g. sin of 1), so it
    cannot be evaluated exactly."""


@dataclass(frozen=True)
class StabilityTest:
    """The verdict of an exact test.

    Parameters
    ----------
    stable : bool
        Every root strictly inside the unit circle (:func:`schur_cohn`) or strictly in
        the left half plane (:func:`hurwitz`).
    degree : int
        Degree of the polynomial tested.
    reason : str
        Why, in words: the recursion step that fails (a root on or outside the
        boundary), or that every step passes.
    """

    stable: bool
    degree: int
    reason: str


def rational(value: float | int | Fraction) -> Fraction:
    """A number as a rational: a float by its decimal representation (0.1 -> 1/10, the
    number that was written), so printed parameters become the rationals they denote."""
    if isinstance(value, Fraction):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        raise NotExact(f"{value} is not a rational number")
    return Fraction(repr(float(value))) if isinstance(value, float) else Fraction(value)


def characteristic_polynomial(matrix: Sequence[Sequence[Fraction]]) -> list[Fraction]:
    """det(z I - A) of a square rational matrix, exactly (FLINT's ``fmpq_mat.charpoly``).

    Parameters
    ----------
    matrix : sequence of sequences of Fraction, n x n
        The matrix A.

    Returns
    -------
    list of Fraction, length n + 1
        The coefficients, highest degree first (the first is 1).
    """
    a = [[Fraction(x) for x in row] for row in matrix]
    n = len(a)
    if any(len(row) != n for row in a):
        raise ValueError(f"the matrix must be square, got rows of lengths {[len(r) for r in a]}")
    flint = arb_module()
    entries = [flint.fmpq(x.numerator, x.denominator) for row in a for x in row]
    found = flint.fmpq_mat(n, n, entries).charpoly().coeffs()  # lowest degree first
    return [Fraction(int(c.p), int(c.q)) for c in reversed(found)]


def _strip(coefficients: Sequence) -> list[Fraction]:
    p = [rational(c) for c in coefficients]
    while p and p[0] == 0:
        p = p[1:]
    if not p:
        raise ValueError("the zero polynomial has no roots to test")
    return p


def schur_cohn(coefficients: Sequence) -> StabilityTest:
    """Whether every root of a real polynomial lies strictly inside the unit circle.

    Parameters
    ----------
    coefficients : sequence of Fraction, int or float
        Highest degree first (floats are taken by their decimal representation, see
        :func:`rational`).

    Returns
    -------
    StabilityTest
        The exact verdict.
    """
    rationals = _strip(coefficients)
    degree = len(rationals) - 1
    fmpz = arb_module().fmpz
    common = math.lcm(*(c.denominator for c in rationals))
    p = [fmpz(c.numerator * (common // c.denominator)) for c in rationals]
    step = 0
    while len(p) > 1:
        lead, constant = p[0], p[-1]
        if abs(constant) >= abs(lead):  # the product of the roots' moduli is >= 1
            relation = "=" if abs(constant) == abs(lead) else ">"
            return StabilityTest(False, degree, f"step {step} of the Schur-Cohn recursion: "
                                 f"|p(0)| {relation} |lead| (a root on or outside the unit "
                                 "circle)")
        # (lead p(z) - p(0) p*(z)) / z, divided by its content (exact: only its roots
        # matter; its lead lead^2 - p(0)^2 > 0)
        q = [lead * a - constant * b for a, b in zip(p, reversed(p), strict=True)][:-1]
        content = functools.reduce(lambda g, c: g.gcd(c), q, fmpz(0))
        p = [c // content for c in q]
        step += 1
    return StabilityTest(True, degree, f"all {degree} steps of the Schur-Cohn recursion "
                         "pass: every root strictly inside the unit circle")


def _times(p: list[Fraction], q: list[Fraction]) -> list[Fraction]:
    out = [Fraction(0)] * (len(p) + len(q) - 1)
    for i, a in enumerate(p):
        for j, b in enumerate(q):
            out[i + j] += a * b
    return out


def hurwitz(coefficients: Sequence) -> StabilityTest:
    """Whether every root of a real polynomial lies strictly in the left half plane.

    Parameters
    ----------
    coefficients : sequence of Fraction, int or float
        Highest degree first.

    Returns
    -------
    StabilityTest
        The exact verdict (the Schur-Cohn test of the bilinear image).
    """
    p = _strip(coefficients)
    n = len(p) - 1
    image = [Fraction(0)] * (n + 1)
    for k, a in enumerate(p):  # a s^(n-k) -> a (z - 1)^(n-k) (z + 1)^k
        term = [a]
        for _ in range(n - k):
            term = _times(term, [Fraction(1), Fraction(-1)])
        for _ in range(k):
            term = _times(term, [Fraction(1), Fraction(1)])
        image = [x + y for x, y in zip(image, term, strict=True)]
    if image[0] == 0:  # p(1) = 0 ... the leading coefficient of the image is p(1)
        return StabilityTest(False, n, "a root at s = 1")
    test = schur_cohn(image)
    reason = ("every root strictly in the left half plane (Schur-Cohn on the bilinear "
              "image)" if test.stable else f"bilinear image: {test.reason} (a root on or "
              "right of the imaginary axis)")
    return StabilityTest(test.stable, n, reason)


def _exact_transcendental(op: int, x: Fraction) -> Fraction:
    """sin, cos, tanh, ... at the points where their value is rational (0)."""
    at_zero = {ca.OP_SIN: 0, ca.OP_TAN: 0, ca.OP_SINH: 0, ca.OP_TANH: 0, ca.OP_ATAN: 0,
               ca.OP_ASIN: 0, ca.OP_ASINH: 0, ca.OP_ATANH: 0, ca.OP_COS: 1, ca.OP_COSH: 1,
               ca.OP_EXP: 1, ca.OP_EXPM1: 0, ca.OP_LOG1P: 0}
    if op in at_zero and x == 0:
        return Fraction(at_zero[op])
    if op == ca.OP_SQRT and x >= 0:
        root = Fraction(math.isqrt(x.numerator), math.isqrt(x.denominator))
        if root * root == x:
            return root
    raise NotExact(f"{op_name(op)}({x}) is not rational")


def _atan2(y: Fraction, x: Fraction) -> Fraction:
    if y == 0 and x > 0:
        return Fraction(0)
    raise NotExact(f"atan2({y}, {x}) is not rational")


#: Rational operations: op code -> function of Fractions.
_RATIONAL: dict[int, Callable[..., Fraction]] = {
    ca.OP_ADD: lambda x, y: x + y, ca.OP_SUB: lambda x, y: x - y,
    ca.OP_MUL: lambda x, y: x * y, ca.OP_DIV: lambda x, y: x / y,
    ca.OP_NEG: lambda x: -x, ca.OP_SQ: lambda x: x * x, ca.OP_TWICE: lambda x: 2 * x,
    ca.OP_INV: lambda x: 1 / x, ca.OP_FABS: abs,
    ca.OP_SIGN: lambda x: Fraction((x > 0) - (x < 0)),
    ca.OP_CONSTPOW: lambda x, y: x ** int(y) if y.denominator == 1 else _not_exact("pow"),
    ca.OP_POW: lambda x, y: x ** int(y) if y.denominator == 1 else _not_exact("pow"),
    ca.OP_FMIN: min, ca.OP_FMAX: max,
    ca.OP_LT: lambda x, y: Fraction(x < y), ca.OP_LE: lambda x, y: Fraction(x <= y),
    ca.OP_EQ: lambda x, y: Fraction(x == y), ca.OP_NE: lambda x, y: Fraction(x != y),
    ca.OP_NOT: lambda x: Fraction(x == 0), ca.OP_AND: lambda x, y: Fraction(x != 0 and y != 0),
    ca.OP_OR: lambda x, y: Fraction(x != 0 or y != 0),
    ca.OP_IF_ELSE_ZERO: lambda c, x: x if c != 0 else Fraction(0),
    ca.OP_ATAN2: _atan2,
}


def _not_exact(what: str) -> Fraction:
    raise NotExact(f"{what} with a non-integer exponent is not rational")


def evaluate_exactly(function: ca.Function, inputs: Sequence[Sequence]) -> list[list[Fraction]]:
    """Evaluate an SX ``Function`` on rationals, instruction by instruction.

    Parameters
    ----------
    function : casadi.Function
        An SX function (dense inputs and outputs are read column-major).
    inputs : sequence of sequences of Fraction, int or float
        One flat sequence per input, its entries column-major.

    Returns
    -------
    list of lists of Fraction
        One flat list per output (column-major; structural zeros are 0).

    Raises
    ------
    NotExact
        When a value met is not rational (a transcendental function away from the
        points where it is rational).
    """
    args = [[rational(x) for x in values] for values in inputs]
    for k, values in enumerate(args):
        if len(values) != function.nnz_in(k):
            raise ValueError(f"input {k} of `{function.name()}` takes "
                             f"{function.nnz_in(k)} values, got {len(values)}")
    outputs = [[Fraction(0)] * function.numel_out(k) for k in range(function.n_out())]
    rows = [function.sparsity_out(k).get_triplet() for k in range(function.n_out())]
    work: dict[int, Fraction] = {}
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        i, o = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = args[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            r, c = rows[o[0]][0][o[1]], rows[o[0]][1][o[1]]
            outputs[o[0]][r + c * function.size1_out(o[0])] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = rational(function.instruction_constant(k))
        elif op in _RATIONAL:
            work[o[0]] = _RATIONAL[op](*(work[a] for a in i))
        else:
            work[o[0]] = _exact_transcendental(op, work[i[0]])
    return outputs

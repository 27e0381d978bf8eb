"""First-order affine forms on the toolkit's CasADi SX functions: rigorous enclosures
that keep what interval and ball arithmetic lose, the dependency between the inputs.

:class:`AffineFunction` walks a ``casadi.Function``'s instructions (the compiled form of
:mod:`dcl_sym.verify.ball`) and evaluates each operation on affine forms (first-order
Taylor models)

    x = c + sum_j a_j eps_j + [-e, e]

in noise symbols eps of two kinds: the first ``ball`` of them lie in the unit ball
|eps|_2 <= 1 (the normalized coordinates of an ellipsoid, such as a sublevel set of a
quadratic Lyapunov function), the others each in [-1, 1] (a box, such as the
reference's signals over a slice of time).  The range of a form is therefore

    c +/- (||a_ball||_2 + ||a_box||_1 + e)                      (:meth:`Affine.range`),

the linear part bounded over the ball, not over the box that holds it (a factor up to
sqrt(ball) narrower).  Identical subexpressions are one node of the SX graph and so one
form: x - x is exactly 0, where an interval gives twice the width of x.

The operations:

- ``+ - neg``, and ``*`` by a constant: exact up to rounding.
- ``*`` of two forms: the cross term of the linear parts over the ball is the quadratic
  form eps^T sym(p q^T) eps, whose eigenvalues are (p.q +/- |p||q|)/2: its centre p.q/2
  moves into c and its half width |p||q|/2 into e (so x*x >= 0 comes out as it should);
  the terms with box symbols are bounded by their norms.
- sin, cos, tan, tanh, sinh, cosh, exp, log, sqrt, 1/x, atan, asin (and / and pow through
  them): linearized at the centre c, the rest bounded by the narrower of the mean value
  theorem (slope the midpoint of Arb's f'(range), rest (its half width) * R) and
  Taylor's of order two (slope f'(c), rest in f''(range) R^2 / 2), R the argument's
  radius about c.  A range outside the domain
  (sqrt or log of a range that reaches 0, 1/x of a range holding 0, asin beyond
  [-1, 1]) is refused.
- fabs (a secant of slope alpha in [-1, 1]: |x| - alpha x is convex, 0 at 0 and largest
  at an end of the range), fmin and fmax through it.
- The comparisons, logic, sign and if_else: only where the ranges decide them; an
  undecided one raises :class:`UndecidedError`, so that a caller splits its input set
  (nothing is evaluated across a jump).

Every coefficient is a double computed with round-to-nearest; the rounding errors of
each operation are bounded (2^-52 per rounded result, a relative 2^-40 on every sum of
at most :data:`MAX_SYMBOLS` terms, 2^-1000 for an underflow) and added into e, and the
values of the elementary functions come from Arb balls (python-flint), so the form of an
output holds the function's value at every point of the input set.  Each node also keeps
an interval bound, its own operation on its arguments' ranges, and its range is the
intersection; a form that an overflow left NaN (inf - inf) has the range of its bound
alone, or (-inf, inf).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from .ball import (
    _BINARY,
    _BRANCH,
    _CONST,
    _INPUT,
    _JUMP,
    _MERGE,
    _UNARY,
    EnclosureError,
    _compile,
    _table,
    arb_module,
    interval,
    lower,
    upper,
)

__all__ = ["MAX_SYMBOLS", "Affine", "AffineFunction", "UndecidedError"]

#: The most noise symbols a form may have (the rounding bounds assume it).
MAX_SYMBOLS = 256
#: The rounding error of one rounded double, relative (2 u).
_ROUND = 2.0 ** -52
#: The inflation of a float sum of nonnegative terms that bounds its rounding.
_REL = 2.0 ** -40
#: An absolute allowance for underflow, per operation.
_TINY = 2.0 ** -1000


#: The operations whose value is >= 0 wherever it is defined.
_NONNEGATIVE = (ca.OP_SQ, ca.OP_FABS, ca.OP_SQRT, ca.OP_EXP, ca.OP_COSH)


class UndecidedError(EnclosureError):
    """A comparison, sign or if_else that the forms do not decide: the input set
    straddles a jump of the function (split it)."""


def _up(value: float) -> float:
    """``value`` (a float sum of nonnegative terms) raised past its rounding error (0
    stays 0: a sum of nonnegative doubles is 0 only when every term is)."""
    return value * (1.0 + _REL) + _TINY if value else 0.0


class Affine:
    """An affine form c + a . eps + [-e, e] (see the module doc).

    Parameters
    ----------
    centre : float
        c.
    coefficients : numpy.ndarray, (n,)
        a, one per noise symbol.
    error : float
        e >= 0, the remainder's half width.
    ball : int
        How many of the noise symbols (the first) lie in the unit ball; the rest lie
        in [-1, 1] each.
    """

    __slots__ = ("c", "a", "e", "ball", "bound", "_linear")

    def __init__(self, centre: float, coefficients: np.ndarray, error: float,
                 ball: int) -> None:
        self.c, self.a, self.e, self.ball = float(centre), coefficients, float(error), ball
        #: An interval (low, high) that also holds the value (the interval arithmetic
        #: of the same node), or None: the range is the intersection.
        self.bound: tuple[float, float] | None = None
        self._linear: float | None = None  # linear_radius, once computed

    @classmethod
    def constant(cls, value: float, symbols: int, ball: int) -> Affine:
        """The exact form of a double, with ``symbols`` noise symbols."""
        return cls(value, np.zeros(symbols), 0.0, ball)

    @classmethod
    def symbol(cls, j: int, symbols: int, ball: int, centre: float = 0.0,
               scale: float = 1.0) -> Affine:
        """centre + scale eps_j, exact (both doubles)."""
        a = np.zeros(symbols)
        a[j] = scale
        return cls(centre, a, 0.0, ball)

    @classmethod
    def interval(cls, low: float, high: float, j: int, symbols: int, ball: int) -> Affine:
        """A form of [low, high] (doubles, low <= high) on the box symbol eps_j."""
        if not (low <= high) or j < ball:
            raise EnclosureError(f"an interval form needs `low` <= `high` and a box "
                                 f"symbol (j >= {ball}), got [{low!r}, {high!r}], j = {j}")
        centre, half = 0.5 * low + 0.5 * high, 0.5 * high - 0.5 * low
        slack = max(centre - half - low, high - centre - half, 0.0)
        form = cls.symbol(j, symbols, ball, centre, half)
        form.e = _up(slack + _ROUND * (abs(centre) + half))
        return form

    def is_constant(self) -> bool:
        """True when the form is one exact double."""
        return self.e == 0.0 and not self.a.any()

    def linear_radius(self) -> float:
        """An upper bound of |a . eps| over the set: ||a_ball||_2 + ||a_box||_1."""
        if self._linear is None:
            a = self.a
            self._linear = _up(math.sqrt(float(a[:self.ball] @ a[:self.ball]))
                               + float(np.abs(a[self.ball:]).sum()))
        return self._linear

    def _reach(self) -> float:
        """The linear radius plus e, rounded up; inf where an overflow made it NaN (inf
        - inf): nothing is known of the form then but its bound."""
        r = _up(self.linear_radius() + self.e)
        return math.inf if math.isnan(r) else r

    def radius(self) -> float:
        """An upper bound of |x - c| over the set (the linear radius plus e, or the
        distance from c to the farther end of the bound, the lesser)."""
        r = self._reach()
        if self.bound is None:
            return r
        low, high = self.bound
        return min(r, _up(max(high - self.c, self.c - low, 0.0)) if high > low else r)

    def range(self) -> tuple[float, float]:
        """Doubles (low, high) with low <= x <= high everywhere on the set (the bound, or
        (-inf, inf), where an overflow left the form NaN)."""
        r = self._reach()
        if r == 0.0:
            return self.c, self.c
        low = math.nextafter(self.c - r, -math.inf)
        high = math.nextafter(self.c + r, math.inf)
        if math.isnan(low):  # c itself is NaN
            low, high = -math.inf, math.inf
        if self.bound is not None:
            low, high = max(low, self.bound[0]), min(high, self.bound[1])
        return low, high

    def __repr__(self) -> str:
        low, high = self.range()
        return f"Affine(c={self.c!r}, e={self.e!r}, range=[{low!r}, {high!r}])"


def _sum_abs(*arrays: np.ndarray) -> float:
    return float(sum(np.abs(x).sum() for x in arrays))


def _like(x: Affine, centre: float, a: np.ndarray, error: float) -> Affine:
    return Affine(centre, a, error, x.ball)


def _add(x: Affine, y: Affine) -> Affine:
    c, a = x.c + y.c, x.a + y.a
    return _like(x, c, a, _up(x.e + y.e + _ROUND * (abs(c) + _sum_abs(a))))


def _neg(x: Affine) -> Affine:
    return _like(x, -x.c, -x.a, x.e)


def _sub(x: Affine, y: Affine) -> Affine:
    return _add(x, _neg(y))


def _scale(x: Affine, s: float) -> Affine:
    c, a = s * x.c, s * x.a
    return _like(x, c, a, _up(abs(s) * x.e + _ROUND * (abs(c) + _sum_abs(a))))


def _shift(x: Affine, centre: float, error: float) -> Affine:
    """x + centre + [-error, error]."""
    c = x.c + centre
    return _like(x, c, x.a, _up(x.e + error + _ROUND * abs(c)))


def _mul(x: Affine, y: Affine) -> Affine:
    if y.is_constant():
        return _scale(x, y.c)
    if x.is_constant():
        return _scale(y, x.c)
    n = x.ball
    p, q, P, Q = x.a[:n], y.a[:n], x.a[n:], y.a[n:]
    pq = float(p @ q)
    norm_p, norm_q = math.sqrt(float(p @ p)), math.sqrt(float(q @ q))
    box_p, box_q = float(np.abs(P).sum()), float(np.abs(Q).sum())
    Lx, Ly = _up(norm_p + box_p), _up(norm_q + box_q)
    c0 = x.c * y.c
    c = c0 + 0.5 * pq
    a = x.c * y.a + y.c * x.a
    rounding = (_ROUND * (abs(c) + abs(c0) + 2 * _sum_abs(x.c * y.a, y.c * x.a))
                + 4 * _REL * float(np.abs(p * q).sum()))
    cross = 0.5 * norm_p * norm_q + norm_p * box_q + box_p * norm_q + box_p * box_q
    remainder = x.e * (abs(y.c) + Ly) + y.e * (abs(x.c) + Lx) + x.e * y.e
    return _like(x, c, a, _up(cross + remainder + rounding + _TINY))  # _TINY: underflow


def _ends(ball: Any) -> tuple[float, float, float]:
    """(mid, low, high) of an Arb ball as doubles, low <= ball <= high."""
    return float(ball.mid()), lower(ball), upper(ball)


def _linearized(x: Affine, value: Any, slope: Any, point_slope: Any,
                curvature: Any) -> Affine:
    """f(x) from Arb balls of f(c) (``value``), f' over x's range (``slope``), f'(c)
    (``point_slope``) and f'' over x's range (``curvature``): the narrower of

    - the mean value form f(c) + alpha (x - c) + (f'(range) - alpha)(x - c), alpha the
      midpoint of f'(range), and
    - the second-order form f(c) + f'(c)(x - c) + f''(range)(x - c)^2 / 2, whose last
      term lies in [min(f'', 0), max(f'', 0)] R^2 / 2 (R the radius of x about c).
    """
    if not (value.is_finite() and slope.is_finite()):
        raise EnclosureError(f"an elementary function is not finite (or not "
                             f"differentiable) on the range {x.range()} of its argument")
    f0, f_low, f_high = _ends(value)
    radius = x.radius()
    alpha, d_low, d_high = _ends(slope)
    spread = max(f_high - f0, f0 - f_low)
    best = (abs(alpha) * x.e + max(d_high - alpha, alpha - d_low, 0.0) * radius, alpha, 0.0)
    if curvature.is_finite() and point_slope.is_finite():
        beta, b_low, b_high = _ends(point_slope)
        _, k_low, k_high = _ends(curvature)
        square = _up(radius * radius) / 2
        q_low, q_high = min(k_low, 0.0) * square, max(k_high, 0.0) * square
        shift = 0.5 * q_low + 0.5 * q_high
        error = (abs(beta) * x.e + max(b_high - beta, beta - b_low) * radius
                 + max(q_high - shift, shift - q_low))
        if error < best[0]:
            best = (error, beta, shift)
    error, alpha, shift = best
    a = alpha * x.a
    centre = f0 + shift
    error += spread + _ROUND * (_sum_abs(a) + abs(centre))
    return _like(x, centre, a, _up(error))


def _elementary(flint: Any) -> dict[int, tuple[Callable, Callable, Callable]]:
    """op -> (f, f', f'') on Arb balls, from the ball module's table."""
    ball = _table(flint)
    sq, one, two = ball[ca.OP_SQ], flint.arb(1), flint.arb(2)
    sin, cos, tan, tanh = ball[ca.OP_SIN], ball[ca.OP_COS], ball[ca.OP_TAN], ball[ca.OP_TANH]
    sqrt, inv = ball[ca.OP_SQRT], ball[ca.OP_INV]
    return {
        ca.OP_SIN: (sin, cos, lambda x: -sin(x)),
        ca.OP_COS: (cos, lambda x: -sin(x), lambda x: -cos(x)),
        ca.OP_TAN: (tan, lambda x: one + sq(tan(x)), lambda x: two * tan(x) * (one + sq(tan(x)))),
        ca.OP_TANH: (tanh, lambda x: one - sq(tanh(x)),
                     lambda x: -two * tanh(x) * (one - sq(tanh(x)))),
        ca.OP_SINH: (ball[ca.OP_SINH], ball[ca.OP_COSH], ball[ca.OP_SINH]),
        ca.OP_COSH: (ball[ca.OP_COSH], ball[ca.OP_SINH], ball[ca.OP_COSH]),
        ca.OP_EXP: (ball[ca.OP_EXP], ball[ca.OP_EXP], ball[ca.OP_EXP]),
        ca.OP_LOG: (ball[ca.OP_LOG], inv, lambda x: -sq(inv(x))),
        ca.OP_SQRT: (sqrt, lambda x: 1 / (2 * sqrt(x)), lambda x: -inv(4 * x * sqrt(x))),
        ca.OP_INV: (inv, lambda x: -sq(inv(x)), lambda x: two * inv(x) * sq(inv(x))),
        ca.OP_ATAN: (ball[ca.OP_ATAN], lambda x: one / (one + sq(x)),
                     lambda x: -two * x * sq(inv(one + sq(x)))),
        ca.OP_ASIN: (lambda x: x.asin(), lambda x: one / sqrt(one - sq(x)),
                     lambda x: x * inv((one - sq(x)) * sqrt(one - sq(x)))),
    }


def _fabs(x: Affine) -> Affine:
    low, high = x.range()
    if low >= 0:
        return x
    if high <= 0:
        return _neg(x)
    alpha = min(max((high + low) / (high - low), -1.0), 1.0)
    top = _up(max(-low * (1.0 + alpha), high * (1.0 - alpha)))  # |x| - alpha x in [0, top]
    return _shift(_scale(x, alpha), 0.5 * top, 0.5 * top)


def _fmin(x: Affine, y: Affine) -> Affine:
    low, high = _sub(x, y).range()
    if high <= 0:
        return x
    if low >= 0:
        return y
    return _scale(_sub(_add(x, y), _fabs(_sub(x, y))), 0.5)


def _fmax(x: Affine, y: Affine) -> Affine:
    return _neg(_fmin(_neg(x), _neg(y)))


def _truth(x: Affine) -> bool:
    """A logical value that the form decides (exactly 0, or a range without 0)."""
    if x.is_constant() and x.c == 0.0:
        return False
    low, high = x.range()
    if low > 0 or high < 0:
        return True
    raise UndecidedError(f"a condition is undecided on its range [{low!r}, {high!r}]; "
                         "split the input set")


def _outward(low: float, high: float) -> tuple[float, float]:
    return math.nextafter(low, -math.inf), math.nextafter(high, math.inf)


def _bound_add(x: Affine, y: Affine) -> tuple[float, float]:
    (a, b), (c, d) = x.range(), y.range()
    return _outward(a + c, b + d)


def _bound_sub(x: Affine, y: Affine) -> tuple[float, float]:
    (a, b), (c, d) = x.range(), y.range()
    return _outward(a - d, b - c)


def _bound_mul(x: Affine, y: Affine) -> tuple[float, float]:
    (a, b), (c, d) = x.range(), y.range()
    if x is y:  # a square
        least = 0.0 if a <= 0 <= b else min(a * a, b * b)
        return max(math.nextafter(least, -math.inf), 0.0), math.nextafter(
            max(a * a, b * b), math.inf)
    products = (a * c, a * d, b * c, b * d)
    return _outward(min(products), max(products))


#: The interval bounds of + - * in doubles (round to nearest, then one step outward).
_FLOAT_BOUNDS = {ca.OP_ADD: _bound_add, ca.OP_SUB: _bound_sub, ca.OP_MUL: _bound_mul,
                 ca.OP_SQ: lambda x: _bound_mul(x, x)}


def _table_of(flint: Any) -> dict[int, Callable[..., Affine]]:
    """Operation code -> its function on affine forms."""
    elementary = _elementary(flint)
    arb = flint.arb

    def unary(op: int) -> Callable[[Affine], Affine]:
        f, slope, curvature = elementary[op]

        def evaluate(x: Affine) -> Affine:
            centre = arb(x.c)
            if x.is_constant():
                return _linearized(x, f(centre), arb(0), arb(0), arb(0))
            # the mean value point lies between c and x: c may be outside x's range
            # (a range narrowed by its bound), so the span holds both
            low, high = x.range()
            span = interval(min(low, x.c), max(high, x.c))
            return _linearized(x, f(centre), slope(span), slope(centre), curvature(span))
        return evaluate

    def const(x: Affine, value: float) -> Affine:
        return Affine.constant(value, x.a.size, x.ball)

    def compare(test: Callable[[float, float], tuple[bool, bool]]) -> Callable:
        def evaluate(x: Affine, y: Affine) -> Affine:
            surely, surely_not = test(*_sub(x, y).range())
            if not (surely or surely_not):
                raise UndecidedError("a comparison is undecided on the forms' ranges; "
                                     "split the input set")
            return const(x, 1.0 if surely else 0.0)
        return evaluate

    def power(x: Affine, y: Affine) -> Affine:
        if y.is_constant() and float(y.c).is_integer() and abs(y.c) <= 64:
            k = int(y.c)
            result = const(x, 1.0)
            for _ in range(abs(k)):
                result = _mul(result, x)
            return table[ca.OP_INV](result) if k < 0 else result
        return table[ca.OP_EXP](_mul(y, table[ca.OP_LOG](x)))

    def sign(x: Affine) -> Affine:
        if x.is_constant() and x.c == 0.0:
            return x
        low, high = x.range()
        if low > 0 or high < 0:
            return const(x, 1.0 if low > 0 else -1.0)
        raise UndecidedError(f"sign is undecided on [{low!r}, {high!r}]; split the input "
                             "set")

    def if_else_zero(condition: Affine, x: Affine) -> Affine:
        return x if _truth(condition) else const(x, 0.0)

    def bounded(op: int, form: Callable[..., Affine]) -> Callable[..., Affine]:
        # the form, and the interval arithmetic of the same node on the arguments'
        # ranges (it keeps what a first-order form loses: 1 + w^2 >= 1)
        enclose = balls[op]

        def evaluate(*xs: Affine) -> Affine:
            result = form(*xs)
            if result.is_constant():
                return result
            if op in _FLOAT_BOUNDS:  # + - * in floats, each end rounded outward
                result.bound = _FLOAT_BOUNDS[op](*xs)
            else:
                # the node's own operation on both ranges, even when both arguments are
                # one form (x / x, x^x, fmin(x, x): fabs, fmin, fmax and if_else return
                # their argument where the ranges decide them); a square is a product,
                # bounded in floats above
                ends = enclose(*(interval(*x.range()) for x in xs))
                if ends.is_finite():
                    # an Arb ball's end is rounded outward: a square root reaches below 0
                    low = max(lower(ends), 0.0) if op in _NONNEGATIVE else lower(ends)
                    result.bound = low, upper(ends)
            return result
        return evaluate

    balls = _table(flint)
    table: dict[int, Callable[..., Affine]] = {op: unary(op) for op in elementary}
    table.update({
        ca.OP_ADD: _add, ca.OP_SUB: _sub, ca.OP_MUL: _mul, ca.OP_NEG: _neg,
        ca.OP_TWICE: lambda x: _scale(x, 2.0), ca.OP_SQ: lambda x: _mul(x, x),
        ca.OP_DIV: lambda x, y: _mul(x, table[ca.OP_INV](y)),
        ca.OP_POW: power, ca.OP_CONSTPOW: power,
        ca.OP_FABS: _fabs, ca.OP_FMIN: _fmin, ca.OP_FMAX: _fmax, ca.OP_SIGN: sign,
        ca.OP_LT: compare(lambda lo, hi: (hi < 0, lo >= 0)),
        ca.OP_LE: compare(lambda lo, hi: (hi <= 0, lo > 0)),
        ca.OP_EQ: compare(lambda lo, hi: (lo == hi == 0, lo > 0 or hi < 0)),
        ca.OP_NE: compare(lambda lo, hi: (lo > 0 or hi < 0, lo == hi == 0)),
        ca.OP_NOT: lambda x: const(x, float(not _truth(x))),
        ca.OP_AND: lambda x, y: const(x, float(_truth(x) and _truth(y))),
        ca.OP_OR: lambda x, y: const(x, float(_truth(x) or _truth(y))),
        ca.OP_IF_ELSE_ZERO: if_else_zero,
    })
    for op in (*elementary, ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_SQ, ca.OP_DIV,
               ca.OP_POW, ca.OP_CONSTPOW, ca.OP_FABS, ca.OP_FMIN, ca.OP_FMAX):
        if op in balls:
            table[op] = bounded(op, table[op])
    return table


class AffineFunction:
    """A ``casadi.Function`` (SX) evaluated on affine forms.

    Parameters
    ----------
    function : casadi.Function
        An SX function; every operation in it must be one of those enclosed (see the
        module doc).
    symbols : int
        The number of noise symbols of the forms, 1 <= symbols <= :data:`MAX_SYMBOLS`.
    ball : int
        How many of them (the first) lie in the unit ball, 0 <= ball <= symbols.

    Raises
    ------
    EnclosureError
        When the function holds an operation that is not enclosed (named), before
        anything is evaluated, or for bad ``symbols`` or ``ball``.
    """

    def __init__(self, function: ca.Function, symbols: int, ball: int) -> None:
        if not function.is_a("SXFunction"):
            raise EnclosureError(f"`{function.name()}` must be an SX function to be "
                                 "evaluated on affine forms, got an MX function (expand it)")
        for name, value, top in (("symbols", symbols, MAX_SYMBOLS), ("ball", ball, symbols)):
            if isinstance(value, bool) or not isinstance(value, int) or not (
                    (name == "ball" or value >= 1) and 0 <= value <= top):
                raise EnclosureError(f"`{name}` must be an integer in [{int(name != 'ball')}"
                                     f", {top}], got {value!r}")
        self.function, self.symbols, self.ball = function, symbols, ball
        flint = arb_module()
        table = _table_of(flint)
        self._if_else_zero = table[ca.OP_IF_ELSE_ZERO]
        self._code = _compile(function, table,
                              lambda v: Affine.constant(v, symbols, ball), "affine arithmetic")
        self._sizes = [function.nnz_in(k) for k in range(function.n_in())]
        self._rows = [function.sparsity_out(k).get_triplet() for k in range(function.n_out())]

    def __call__(self, *inputs: Sequence) -> list[list[Affine]]:
        """The output forms at the input forms.

        Parameters
        ----------
        *inputs : sequences of Affine or float
            One flat sequence per input of the function, its nonzeros column-major; a
            float is the exact form of its binary value.

        Returns
        -------
        list of lists of Affine
            One flat list per output, column-major (structural zeros are exact 0).

        Raises
        ------
        UndecidedError
            When a comparison, sign or if_else is undecided on the input set.
        """
        if len(inputs) != len(self._sizes):
            raise EnclosureError(f"`{self.function.name()}` takes {len(self._sizes)} "
                                 f"inputs, got {len(inputs)}")
        n, ball = self.symbols, self.ball
        args = []
        for k, values in enumerate(inputs):
            forms = [v if isinstance(v, Affine) else Affine.constant(float(v), n, ball)
                     for v in values]
            if len(forms) != self._sizes[k] or any(
                    f.a.size != n or f.ball != ball for f in forms):
                raise EnclosureError(f"input {k} of `{self.function.name()}` takes "
                                     f"{self._sizes[k]} forms in {n} symbols ({ball} in "
                                     f"the ball), got {len(forms)}")
            args.append(forms)
        f = self.function
        zero = Affine.constant(0.0, n, ball)
        outputs = [[zero] * f.numel_out(k) for k in range(f.n_out())]
        work: list[Any] = [None] * f.sz_w()
        # an overflow (inf - inf, inf * 0) leaves NaN in a form, whose range is then its
        # bound (Affine.range): handled, not warned of
        with np.errstate(over="ignore", invalid="ignore"):
            for kind, a, b, c in self._code:
                if kind == _BINARY or (kind == _JUMP and len(c) == 2):
                    work[a] = b(work[c[0]], work[c[1]])
                elif kind == _BRANCH:  # if_else_zero(c, x) of an if_else: decided or refused
                    work[a] = self._if_else_zero(work[c[0]], work[c[1]])
                elif kind in (_UNARY, _JUMP):
                    work[a] = b(work[c[0]])
                elif kind == _INPUT:
                    work[a] = args[b][c]
                elif kind == _CONST:
                    work[a] = b
                elif kind == _MERGE:  # an if_else: its branches are decided, so a sum
                    work[a] = _add(work[c[1]], work[c[2]])
                else:
                    rows, cols = self._rows[b][0][c], self._rows[b][1][c]
                    outputs[b][rows + cols * f.size1_out(b)] = work[a]
        return outputs

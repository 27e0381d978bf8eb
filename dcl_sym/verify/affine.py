"""First-order affine forms on the toolkit's CasADi SX functions: rigorous enclosures
that keep what interval and ball arithmetic lose, the dependency between the inputs,
evaluated on a batch of input sets at once.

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

**Batches.**  An :class:`Affine` holds B forms at once, one per row (c and e of shape
(B,), a of shape (B, n)): B input sets (slices of time, cells of the ball) go through
the function's instructions together, each operation a few NumPy operations on the
rows, so that the cost of walking the instructions in Python is paid once per batch.
A form of one row (a constant) stands for the same form in every row.  The rows are
independent: what one row's ranges decide (a branch of fabs, fmin or an if_else) is
decided row by row, and a row that cannot be enclosed (see below) is *failed* without
touching the others (:meth:`AffineFunction.evaluate`).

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
  radius about c; the Arb balls are taken row by row.  A range outside the domain
  (sqrt or log of a range that reaches 0, 1/x of a range holding 0, asin beyond
  [-1, 1]) fails its row.
- fabs (a secant of slope alpha in [-1, 1]: |x| - alpha x is convex, 0 at 0 and largest
  at an end of the range), fmin and fmax through it.
- The comparisons, logic, sign and if_else: only where the ranges decide them; an
  undecided one fails its row (:class:`UndecidedError` from :meth:`AffineFunction.__call__`),
  so that a caller splits that input set (nothing is evaluated across a jump).

Every coefficient is a double computed with round-to-nearest; the rounding errors of
each operation are bounded (2^-52 per rounded result, a relative 2^-40 on every sum of
at most :data:`MAX_SYMBOLS` terms, 2^-1000 for an underflow) and added into e, and the
values of the elementary functions come from Arb balls (python-flint), so the form of an
output holds the function's value at every point of the input set.  Each node also keeps
an interval bound, its own operation on its arguments' ranges (in doubles rounded
outward for + - * /, fabs, fmin and fmax, in Arb balls for the others), and its range
is the intersection; a form that an overflow left NaN (inf - inf) has the range of its
bound alone, or (-inf, inf).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..core.calculus import op_name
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
#: The relative widening of a ball's end computed in doubles from its midpoint and
#: radius (the midpoint rounded to a double, one subtraction: 2^-52 covers both).
_END = 2.0 ** -50

#: The operations whose value is >= 0 wherever it is defined.
_NONNEGATIVE = (ca.OP_SQ, ca.OP_FABS, ca.OP_SQRT, ca.OP_EXP, ca.OP_COSH)

_INF = np.inf


class UndecidedError(EnclosureError):
    """A comparison, sign or if_else that the forms do not decide: the input set
    straddles a jump of the function (split it)."""


def _up(value: np.ndarray) -> np.ndarray:
    """``value`` (float sums of nonnegative terms) raised past their rounding error (0
    stays 0: a sum of nonnegative doubles is 0 only when every term is; NaN stays)."""
    return np.where(value != 0, value * (1.0 + _REL) + _TINY, 0.0)


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -_INF)


def _upward(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, _INF)


class Affine:
    """B affine forms c + a . eps + [-e, e], one per row (see the module doc).

    Parameters
    ----------
    centre : array_like, (B,)
        c.
    coefficients : numpy.ndarray, (B, n)
        a, one column per noise symbol.
    error : array_like, (B,)
        e >= 0, the remainder's half width.
    ball : int
        How many of the noise symbols (the first) lie in the unit ball; the rest lie
        in [-1, 1] each.
    """

    __slots__ = ("c", "a", "e", "ball", "_bound", "_linear", "_range")

    def __init__(self, centre: Any, coefficients: np.ndarray, error: Any,
                 ball: int) -> None:
        self.c = np.asarray(centre, dtype=float).reshape(-1)
        self.a = np.asarray(coefficients, dtype=float)
        self.e = np.asarray(error, dtype=float).reshape(-1)
        self.ball = ball
        self._bound: tuple[np.ndarray, np.ndarray] | None = None
        self._linear: np.ndarray | None = None  # linear_radius, once computed
        self._range: tuple[np.ndarray, np.ndarray] | None = None  # range, once computed

    @property
    def bound(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Intervals (low (B,), high (B,)) that also hold the values (the interval
        arithmetic of the same node), or None: the range is the intersection."""
        return self._bound

    @bound.setter
    def bound(self, ends: tuple[np.ndarray, np.ndarray] | None) -> None:
        self._bound, self._range = ends, None

    @classmethod
    def constant(cls, value: Any, symbols: int, ball: int) -> Affine:
        """The exact forms of doubles (a float: one row), with ``symbols`` noise
        symbols."""
        c = np.asarray(value, dtype=float).reshape(-1)
        return cls(c, np.zeros((c.size, symbols)), np.zeros(c.size), ball)

    @classmethod
    def symbol(cls, j: int, symbols: int, ball: int, centre: Any = 0.0,
               scale: Any = 1.0) -> Affine:
        """centre + scale eps_j, exact (doubles; arrays of B give B rows)."""
        c, s = np.broadcast_arrays(np.asarray(centre, dtype=float).reshape(-1),
                                   np.asarray(scale, dtype=float).reshape(-1))
        a = np.zeros((c.size, symbols))
        a[:, j] = s
        return cls(c, a, np.zeros(c.size), ball)

    @classmethod
    def interval(cls, low: Any, high: Any, j: int, symbols: int, ball: int) -> Affine:
        """Forms of [low, high] (doubles, low <= high; arrays of B give B rows) on the
        box symbol eps_j."""
        low, high = (np.asarray(v, dtype=float).reshape(-1) for v in (low, high))
        if not np.all(low <= high) or j < ball:
            raise EnclosureError(f"an interval form needs `low` <= `high` and a box "
                                 f"symbol (j >= {ball}), got [{low!r}, {high!r}], j = {j}")
        centre, half = 0.5 * low + 0.5 * high, 0.5 * high - 0.5 * low
        slack = np.maximum(np.maximum(centre - half - low, high - centre - half), 0.0)
        form = cls.symbol(j, symbols, ball, centre, half)
        form.e = _up(slack + _ROUND * (np.abs(centre) + half))
        return form

    @property
    def rows(self) -> int:
        """B, the number of forms."""
        return max(self.c.size, self.a.shape[0], self.e.size)

    def is_constant(self) -> bool:
        """True when every row is one exact double."""
        return not self.e.any() and not self.a.any()

    def linear_radius(self) -> np.ndarray:
        """Upper bounds of |a . eps| over the set: ||a_ball||_2 + ||a_box||_1, per row."""
        if self._linear is None:
            a, n = self.a, self.ball
            self._linear = _up(np.sqrt(np.einsum("ij,ij->i", a[:, :n], a[:, :n]))
                               + np.abs(a[:, n:]).sum(axis=1))
        return self._linear

    def _reach(self) -> np.ndarray:
        """The linear radius plus e, rounded up; inf where an overflow made it NaN (inf
        - inf): nothing is known of the form then but its bound."""
        r = _up(self.linear_radius() + self.e)
        return np.where(np.isnan(r), _INF, r)

    def radius(self) -> np.ndarray:
        """Upper bounds of |x - c| over the set (the linear radius plus e, or the
        distance from c to the farther end of the bound, the lesser), per row."""
        r = self._reach()
        if self.bound is None:
            return r
        low, high = self.bound
        far = _up(np.maximum(np.maximum(high - self.c, self.c - low), 0.0))
        return np.where(high > low, np.minimum(r, far), r)

    def range(self) -> tuple[np.ndarray, np.ndarray]:
        """Doubles (low, high), (B,) each, with low <= x <= high everywhere on each
        row's set (the bound, or (-inf, inf), where an overflow left the form NaN)."""
        if self._range is None:
            self._range = self._ends()
        return self._range

    def _ends(self) -> tuple[np.ndarray, np.ndarray]:
        r, c = self._reach(), self.c
        low = np.where(r == 0, c, _down(c - r))
        high = np.where(r == 0, c, _upward(c + r))
        unknown = np.isnan(low)  # c itself is NaN
        low, high = np.where(unknown, -_INF, low), np.where(unknown, _INF, high)
        if self.bound is not None:
            low, high = np.maximum(low, self.bound[0]), np.minimum(high, self.bound[1])
        low, high = np.broadcast_arrays(low, high)
        return low, high

    def __repr__(self) -> str:
        low, high = self.range()
        return f"Affine(rows={self.rows}, range=[{low!r}, {high!r}])"


def _norm1(a: np.ndarray) -> np.ndarray:
    """The rows' sums of |a| (a (B, n))."""
    return np.abs(a).sum(axis=1)


def _like(x: Affine, centre: np.ndarray, a: np.ndarray, error: np.ndarray) -> Affine:
    return Affine(centre, a, error, x.ball)


def _add(x: Affine, y: Affine) -> Affine:
    c, a = x.c + y.c, x.a + y.a
    return _like(x, c, a, _up(x.e + y.e + _ROUND * (np.abs(c) + _norm1(a))))


def _neg(x: Affine) -> Affine:
    return _like(x, -x.c, -x.a, x.e)


def _sub(x: Affine, y: Affine) -> Affine:
    return _add(x, _neg(y))


def _scale(x: Affine, s: Any) -> Affine:
    s = np.asarray(s, dtype=float).reshape(-1)
    c, a = s * x.c, s[:, None] * x.a
    return _like(x, c, a, _up(np.abs(s) * x.e + _ROUND * (np.abs(c) + _norm1(a))))


def _shift(x: Affine, centre: np.ndarray, error: np.ndarray) -> Affine:
    """x + centre + [-error, error]."""
    c = x.c + centre
    return _like(x, c, x.a, _up(x.e + error + _ROUND * np.abs(c)))


def _mul(x: Affine, y: Affine) -> Affine:
    if y.is_constant():
        return _scale(x, y.c)
    if x.is_constant():
        return _scale(y, x.c)
    n = x.ball
    p, q, P, Q = x.a[:, :n], y.a[:, :n], x.a[:, n:], y.a[:, n:]
    pq = np.einsum("ij,ij->i", *np.broadcast_arrays(p, q))
    norm_p, norm_q = np.sqrt(np.einsum("ij,ij->i", p, p)), np.sqrt(np.einsum("ij,ij->i", q, q))
    box_p, box_q = _norm1(P), _norm1(Q)
    Lx, Ly = _up(norm_p + box_p), _up(norm_q + box_q)
    c0 = x.c * y.c
    c = c0 + 0.5 * pq
    xa, ya = y.c[:, None] * x.a, x.c[:, None] * y.a
    a = ya + xa
    rounding = (_ROUND * (np.abs(c) + np.abs(c0) + 2 * (_norm1(ya) + _norm1(xa)))
                + 4 * _REL * _norm1(p * q))
    cross = 0.5 * norm_p * norm_q + norm_p * box_q + box_p * norm_q + box_p * box_q
    remainder = x.e * (np.abs(y.c) + Ly) + y.e * (np.abs(x.c) + Lx) + x.e * y.e
    return _like(x, c, a, _up(cross + remainder + rounding + _TINY))  # _TINY: underflow


def _select(mask: np.ndarray, x: Affine, y: Affine) -> Affine:
    """Row by row: x where ``mask``, else y."""
    if mask.all():
        return x
    if not mask.any():
        return y
    form = _like(x, np.where(mask, x.c, y.c), np.where(mask[:, None], x.a, y.a),
                 np.where(mask, x.e, y.e))
    if x.bound is not None or y.bound is not None:
        (xl, xh), (yl, yh) = (f.bound or (-_INF, _INF) for f in (x, y))
        form.bound = np.where(mask, xl, yl), np.where(mask, xh, yh)
    return form


def _linearized(x: Affine, radius: np.ndarray, value: np.ndarray, slope: np.ndarray,
                point_slope: np.ndarray, curvature: np.ndarray) -> Affine:
    """f(x) from enclosures, row by row, each (B, 3) (mid, low, high) (curvature: its
    low and high), of f(c) (``value``), f' over x's range (``slope``), f'(c)
    (``point_slope``) and f'' over x's range (``curvature``), ``radius`` x's
    (:meth:`Affine.radius`): the narrower of

    - the mean value form f(c) + alpha (x - c) + (f'(range) - alpha)(x - c), alpha the
      midpoint of f'(range), and
    - the second-order form f(c) + f'(c)(x - c) + f''(range)(x - c)^2 / 2, whose last
      term lies in [min(f'', 0), max(f'', 0)] R^2 / 2 (R the radius of x about c),
      where its enclosures are finite.
    """
    f0, f_low, f_high = value.T
    alpha, d_low, d_high = slope.T
    spread = np.maximum(f_high - f0, f0 - f_low)
    error = (np.abs(alpha) * x.e
             + np.maximum(np.maximum(d_high - alpha, alpha - d_low), 0.0) * radius)
    beta, b_low, b_high = point_slope.T
    _, k_low, k_high = curvature.T
    square = _up(radius * radius) / 2
    q_low, q_high = np.minimum(k_low, 0.0) * square, np.maximum(k_high, 0.0) * square
    shift = 0.5 * q_low + 0.5 * q_high
    second = (np.abs(beta) * x.e + np.maximum(b_high - beta, beta - b_low) * radius
              + np.maximum(q_high - shift, shift - q_low))
    finite = np.isfinite(second) & np.isfinite(beta) & np.isfinite(shift)
    better = finite & (second < error)
    error = np.where(better, second, error)
    alpha = np.where(better, beta, alpha)
    shift = np.where(better, shift, 0.0)
    a = alpha[:, None] * x.a
    centre = f0 + shift
    error = error + spread + _ROUND * (_norm1(a) + np.abs(centre))
    return _like(x, centre, a, _up(error))


def _elementary(flint: Any) -> dict[int, tuple[Callable, Callable, Callable]]:
    """op -> (f, f', f'') on Arb balls, from the ball module's table (1/x is enclosed in
    doubles instead: :func:`_inverse_rows`)."""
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
        ca.OP_ATAN: (ball[ca.OP_ATAN], lambda x: one / (one + sq(x)),
                     lambda x: -two * x * sq(inv(one + sq(x)))),
        ca.OP_ASIN: (lambda x: x.asin(), lambda x: one / sqrt(one - sq(x)),
                     lambda x: x * inv((one - sq(x)) * sqrt(one - sq(x)))),
    }


def _ends(mid: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """(B, 3) (mid, low, high) doubles from the doubles of Arb balls' midpoints and radii
    (the radius a double exactly, the midpoint rounded to nearest): low <= ball <= high,
    (nan, -inf, inf) for a ball that is not finite (NaN midpoint or infinite radius)."""
    widen = (np.abs(mid) + rad) * _END + _TINY
    low, high = mid - rad - widen, mid + rad + widen
    unknown = ~(np.isfinite(low) & np.isfinite(high))
    return np.stack([np.where(unknown, np.nan, mid), np.where(unknown, -_INF, low),
                     np.where(unknown, _INF, high)], axis=1)


def _arb_rows(balls: Callable[..., list], *columns: np.ndarray) -> list[np.ndarray]:
    """``balls`` (doubles of one row -> Arb balls) on every row of ``columns``, each
    ball as (B, 3) ends (:func:`_ends`)."""
    rows = np.broadcast_arrays(*columns)
    mids, rads = [], []
    for values in zip(*(r.tolist() for r in rows), strict=True):
        out = balls(*values)
        mids.append([float(b.mid()) for b in out])
        rads.append([float(b.rad()) if b.is_finite() else _INF for b in out])
    mid, rad = np.array(mids).reshape(rows[0].size, -1), np.array(rads).reshape(rows[0].size, -1)
    return [_ends(mid[:, k], rad[:, k]) for k in range(mid.shape[1])]


def _widened(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(B, 3) ends (:func:`_ends`) of [low, high] computed in doubles with at most three
    roundings each, widened past them."""
    low = low - np.abs(low) * _END - _TINY
    high = high + np.abs(high) * _END + _TINY
    return np.stack([0.5 * low + 0.5 * high, low, high], axis=1)


def _inverse_rows(c: np.ndarray, low: np.ndarray, high: np.ndarray, s_low: np.ndarray,
                  s_high: np.ndarray) -> list[np.ndarray]:
    """1/x's enclosures (those of the Arb rows, in the same order) in IEEE doubles: the
    quotient and products are rounded to nearest (each within 2^-53 of its value), and
    1/x, -1/x^2 and 2/x^3 are monotone on each side of 0, so their ranges lie between
    their values at the span's ends.  Rows whose span holds 0 are not finite."""
    m = np.minimum(np.abs(s_low), np.abs(s_high))
    big = np.maximum(np.abs(s_low), np.abs(s_high))
    point = 1.0 / c
    value = _widened(point, point)
    slope = _widened(-1.0 / (m * m), -1.0 / (big * big))
    at_centre = _widened(-(point * point), -(point * point))
    curvature = _widened(2.0 / (s_high * s_high * s_high), 2.0 / (s_low * s_low * s_low))
    hull = _widened(1.0 / high, 1.0 / low)
    clear = (s_low > 0) | (s_high < 0)  # false where c is NaN: the hull alone is known
    rows = [value, slope, at_centre, curvature, hull]
    where = [clear] * 4 + [(low > 0) | (high < 0)]
    return [np.where((ok & np.isfinite(r).all(axis=1))[:, None], r,
                     np.array([np.nan, -_INF, _INF])) for r, ok in zip(rows, where, strict=True)]


def _fabs(x: Affine) -> Affine:
    low, high = x.range()
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.clip((high + low) / (high - low), -1.0, 1.0)
    top = _up(np.maximum(-low * (1.0 + alpha), high * (1.0 - alpha)))  # |x| - alpha x
    secant = _shift(_scale(x, alpha), 0.5 * top, 0.5 * top)
    return _select(low >= 0, x, _select(high <= 0, _neg(x), secant))


def _fmin(x: Affine, y: Affine) -> Affine:
    d = _sub(x, y)
    low, high = d.range()
    if np.all(high <= 0):
        return x
    if np.all(low >= 0):
        return y
    middle = _scale(_sub(_add(x, y), _fabs(d)), 0.5)
    return _select(high <= 0, x, _select(low >= 0, y, middle))


def _fmax(x: Affine, y: Affine) -> Affine:
    return _neg(_fmin(_neg(x), _neg(y)))


def _outward(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _down(low), _upward(high)


def _bound_add(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    return _outward(a + c, b + d)


def _bound_sub(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    return _outward(a - d, b - c)


def _bound_mul(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    if x is y:  # a square
        least = np.where((a <= 0) & (0 <= b), 0.0, np.minimum(a * a, b * b))
        return np.maximum(_down(least), 0.0), _upward(np.maximum(a * a, b * b))
    products = (a * c, a * d, b * c, b * d)
    return _outward(np.minimum.reduce(products), np.maximum.reduce(products))


def _bound_div(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    quotients = (a / c, a / d, b / c, b / d)
    low, high = _outward(np.minimum.reduce(quotients), np.maximum.reduce(quotients))
    apart = (c > 0) | (d < 0)
    return np.where(apart, low, -_INF), np.where(apart, high, _INF)


def _bound_fabs(x: Affine) -> tuple[np.ndarray, np.ndarray]:
    low, high = x.range()
    return np.where(low > 0, low, np.where(high < 0, -high, 0.0)), np.maximum(-low, high)


def _bound_fmin(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    return np.minimum(a, c), np.minimum(b, d)


def _bound_fmax(x: Affine, y: Affine) -> tuple[np.ndarray, np.ndarray]:
    (a, b), (c, d) = x.range(), y.range()
    return np.maximum(a, c), np.maximum(b, d)


#: The interval bounds in doubles (round to nearest, then one step outward; fabs, fmin
#: and fmax exact).
_FLOAT_BOUNDS = {ca.OP_ADD: _bound_add, ca.OP_SUB: _bound_sub, ca.OP_MUL: _bound_mul,
                 ca.OP_SQ: lambda x: _bound_mul(x, x), ca.OP_DIV: _bound_div,
                 ca.OP_FABS: _bound_fabs, ca.OP_FMIN: _bound_fmin, ca.OP_FMAX: _bound_fmax}


class _Failures:
    """The rows an evaluation could not enclose, and why the first one failed."""

    def __init__(self, rows: int) -> None:
        self.rows = np.zeros(rows, dtype=bool)
        self.first: EnclosureError | None = None

    def add(self, rows: np.ndarray, error: EnclosureError) -> None:
        rows = np.broadcast_to(rows, self.rows.shape)
        if rows.any():
            self.rows |= rows
            if self.first is None:
                self.first = error


def _table_of(flint: Any, failures: Callable[[], _Failures]) -> dict[int, Callable[..., Affine]]:
    """Operation code -> its function on affine forms (``failures()``: the evaluation's
    record of failed rows)."""
    elementary = _elementary(flint)
    arb = flint.arb
    balls = _table(flint)

    def in_balls(op: int) -> Callable[..., list[np.ndarray]]:
        """The enclosures of :func:`_inverse_rows`, in that order, from Arb, row by row."""
        f, slope, curvature = elementary[op]

        def at_row(c: float, low: float, high: float, s_low: float, s_high: float) -> list:
            # f on the span (c and the range) and, where c is outside the range, on it
            centre, span = arb(c), arb(s_low).union(arb(s_high))
            hull = f(span) if (low, high) == (s_low, s_high) else f(interval(low, high))
            return [f(centre), slope(span), slope(centre), curvature(span), hull]
        return lambda *columns: _arb_rows(at_row, *columns)

    def unary(op: int, enclosures: Callable[..., list[np.ndarray]]
              ) -> Callable[[Affine], Affine]:
        def evaluate(x: Affine) -> Affine:
            # the mean value point lies between c and x: c may be outside x's range
            # (a range narrowed by its bound), so the span holds both
            low, high = x.range()
            c = np.broadcast_to(x.c, low.shape)
            value, slopes, point, curve, hull = enclosures(
                c, low, high, np.minimum(low, c), np.maximum(high, c))
            radius = x.radius()
            exact = (radius == 0)[:, None]  # a double: f(c) alone
            slopes, point, curve = (np.where(exact, 0.0, v) for v in (slopes, point, curve))
            linear = (np.isfinite(value[:, 1:]).all(axis=1)
                      & np.isfinite(slopes[:, 1:]).all(axis=1))
            known = np.isfinite(hull[:, 1:]).all(axis=1)
            bad = ~(linear | known)
            if bad.any():
                k = int(np.argmax(bad))
                failures().add(bad, EnclosureError(
                    f"{op_name(op)} is not finite (or not differentiable) on the range "
                    f"[{low[k]!r}, {high[k]!r}] of its argument"))
            result = _linearized(x, radius, value, slopes, point, curve)
            if not linear.all():  # the hull's interval where the linear form is not finite
                mid = 0.5 * hull[:, 1] + 0.5 * hull[:, 2]
                half = _up(np.maximum(hull[:, 2] - mid, mid - hull[:, 1]))
                result = _select(linear, result, _like(x, mid, np.zeros_like(x.a), half))
            if not result.is_constant():
                low = hull[:, 1]
                result.bound = (np.maximum(low, 0.0) if op in _NONNEGATIVE else low,
                                hull[:, 2])
            return result
        return evaluate

    def const(x: Affine, value: np.ndarray) -> Affine:
        return Affine.constant(value, x.a.shape[1], x.ball)

    def undecided(rows: np.ndarray, what: str) -> None:
        failures().add(rows, UndecidedError(f"{what} is undecided on the forms' ranges; "
                                            "split the input set"))

    def truth(x: Affine) -> np.ndarray:
        """The logical values the forms decide (exactly 0, or a range without 0)."""
        if x.is_constant():
            return x.c != 0
        low, high = x.range()
        true = (low > 0) | (high < 0)
        undecided(~true, "a condition")
        return true

    def compare(test: Callable[[np.ndarray, np.ndarray], tuple]) -> Callable:
        def evaluate(x: Affine, y: Affine) -> Affine:
            surely, surely_not = test(*_sub(x, y).range())
            undecided(~(surely | surely_not), "a comparison")
            return const(x, np.where(surely, 1.0, 0.0))
        return evaluate

    def power(x: Affine, y: Affine) -> Affine:
        k = y.c[0]
        if y.is_constant() and np.all(y.c == k) and float(k).is_integer() and abs(k) <= 64:
            result = const(x, 1.0)
            for _ in range(abs(int(k))):
                result = _mul(result, x)
            return table[ca.OP_INV](result) if k < 0 else result
        return table[ca.OP_EXP](_mul(y, table[ca.OP_LOG](x)))

    def sign(x: Affine) -> Affine:
        if x.is_constant():
            return const(x, np.sign(x.c))
        low, high = x.range()
        zero = (low == 0) & (high == 0)
        undecided(~((low > 0) | (high < 0) | zero), "sign")
        return const(x, np.where(low > 0, 1.0, np.where(zero, 0.0, -1.0)))

    def if_else_zero(condition: Affine, x: Affine) -> Affine:
        return _select(truth(condition), x, const(x, np.zeros(1)))

    def bounded(op: int, form: Callable[..., Affine]) -> Callable[..., Affine]:
        # the form, and the interval arithmetic of the same node on the arguments'
        # ranges (it keeps what a first-order form loses: 1 + w^2 >= 1)
        enclose = balls[op]

        def hull(*ends: float) -> list:
            return [enclose(*(interval(ends[k], ends[k + 1])
                              for k in range(0, len(ends), 2)))]

        def evaluate(*xs: Affine) -> Affine:
            result = form(*xs)
            if result.is_constant():
                return result
            if op in _FLOAT_BOUNDS:  # + - * /, fabs, fmin, fmax in doubles
                low, high = _FLOAT_BOUNDS[op](*xs)
            else:
                # the node's own operation on both ranges, even when both arguments are
                # one form (x^x: an operation on one form twice is no square)
                (ends,) = _arb_rows(hull, *(r for x in xs for r in x.range()))
                low, high = ends[:, 1], ends[:, 2]
                if op in _NONNEGATIVE:  # an Arb ball's end is rounded outward
                    low = np.maximum(low, 0.0)
            low = np.where(np.isnan(low), -_INF, low)
            high = np.where(np.isnan(high), _INF, high)
            if result.bound is not None:  # fabs, fmin, fmax may return an argument's form
                low, high = np.maximum(low, result.bound[0]), np.minimum(high, result.bound[1])
            result.bound = low, high
            return result
        return evaluate

    table: dict[int, Callable[..., Affine]] = {op: unary(op, in_balls(op)) for op in elementary}
    table[ca.OP_INV] = unary(ca.OP_INV, _inverse_rows)
    table.update({
        ca.OP_ADD: _add, ca.OP_SUB: _sub, ca.OP_MUL: _mul, ca.OP_NEG: _neg,
        ca.OP_TWICE: lambda x: _scale(x, 2.0), ca.OP_SQ: lambda x: _mul(x, x),
        ca.OP_DIV: lambda x, y: _mul(x, table[ca.OP_INV](y)),
        ca.OP_POW: power, ca.OP_CONSTPOW: power,
        ca.OP_FABS: _fabs, ca.OP_FMIN: _fmin, ca.OP_FMAX: _fmax, ca.OP_SIGN: sign,
        ca.OP_LT: compare(lambda lo, hi: (hi < 0, lo >= 0)),
        ca.OP_LE: compare(lambda lo, hi: (hi <= 0, lo > 0)),
        ca.OP_EQ: compare(lambda lo, hi: ((lo == 0) & (hi == 0), (lo > 0) | (hi < 0))),
        ca.OP_NE: compare(lambda lo, hi: ((lo > 0) | (hi < 0), (lo == 0) & (hi == 0))),
        ca.OP_NOT: lambda x: const(x, np.where(truth(x), 0.0, 1.0)),
        ca.OP_AND: lambda x, y: const(x, np.where(truth(x) & truth(y), 1.0, 0.0)),
        ca.OP_OR: lambda x, y: const(x, np.where(truth(x) | truth(y), 1.0, 0.0)),
        ca.OP_IF_ELSE_ZERO: if_else_zero,
    })
    for op in (ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_SQ, ca.OP_DIV, ca.OP_POW,
               ca.OP_CONSTPOW, ca.OP_FABS, ca.OP_FMIN, ca.OP_FMAX):
        table[op] = bounded(op, table[op])
    return table


class AffineFunction:
    """A ``casadi.Function`` (SX) evaluated on batches of affine forms.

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
        self._failures = _Failures(1)
        table = _table_of(arb_module(), lambda: self._failures)
        self._if_else_zero = table[ca.OP_IF_ELSE_ZERO]
        self._code = _compile(function, table,
                              lambda v: Affine.constant(v, symbols, ball), "affine arithmetic")
        self._sizes = [function.nnz_in(k) for k in range(function.n_in())]
        self._rows = [function.sparsity_out(k).get_triplet() for k in range(function.n_out())]

    def __call__(self, *inputs: Sequence) -> list[list[Affine]]:
        """The output forms of :meth:`evaluate`, every row enclosed.

        Raises
        ------
        UndecidedError
            When a comparison, sign or if_else is undecided on a row's input set.
        EnclosureError
            When an elementary function is not finite on a row's range (the first
            failure is the one raised).
        """
        outputs, failed = self.evaluate(*inputs)
        if failed.any():
            raise self._failures.first
        return outputs

    def evaluate(self, *inputs: Sequence) -> tuple[list[list[Affine]], np.ndarray]:
        """The output forms at the input forms, and the rows that failed.

        Parameters
        ----------
        *inputs : sequences of Affine or float
            One flat sequence per input of the function, its nonzeros column-major; a
            float is the exact form of its binary value.  The forms have one row or B
            rows each.

        Returns
        -------
        list of lists of Affine
            One flat list per output, column-major (structural zeros are exact 0).
        numpy.ndarray of bool, (B,)
            The rows that could not be enclosed (an undecided comparison, sign or
            if_else, an elementary function not finite on its argument's range): their
            forms hold nothing.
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
                    f.a.shape[1] != n or f.ball != ball for f in forms):
                raise EnclosureError(f"input {k} of `{self.function.name()}` takes "
                                     f"{self._sizes[k]} forms in {n} symbols ({ball} in "
                                     f"the ball), got {len(forms)}")
            args.append(forms)
        rows = {f.rows for forms in args for f in forms} - {1}
        if len(rows) > 1:
            raise EnclosureError(f"the inputs of `{self.function.name()}` must have one "
                                 f"row or the same number of rows, got {sorted(rows)}")
        self._failures = _Failures(rows.pop() if rows else 1)
        f = self.function
        zero = Affine.constant(0.0, n, ball)
        outputs = [[zero] * f.numel_out(k) for k in range(f.n_out())]
        work: list[Any] = [None] * f.sz_w()
        # an overflow (inf - inf, inf * 0) leaves NaN in a form, whose range is then its
        # bound (Affine.range): handled, not warned of; so is a failed row's NaN
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for kind, a, b, c in self._code:
                if kind == _BINARY or (kind == _JUMP and len(c) == 2):
                    work[a] = b(work[c[0]], work[c[1]])
                elif kind == _BRANCH:  # if_else_zero(c, x) of an if_else: decided or failed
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
                    rows_, cols = self._rows[b][0][c], self._rows[b][1][c]
                    outputs[b][rows_ + cols * f.size1_out(b)] = work[a]
        return outputs, self._failures.rows.copy()

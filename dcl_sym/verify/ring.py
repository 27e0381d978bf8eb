"""Exact arithmetic on factored values in a sparse polynomial quotient ring.

A value is ``c * prod(f_i**e_i)``: a rational ``c`` times integer powers of monic
polynomials with rational coefficients, each kept reduced modulo the relations
``s**2 == eps * (1 - c**2)`` of the (cos, sin) and (cosh, sinh) pairs.  This is the
arithmetic behind the canonical form of :mod:`.prover`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import reduce

import sympy
from sympy.polys.domains import QQ
from sympy.polys.orderings import lex
from sympy.polys.rings import PolyElement, PolyRing

__all__ = ["Angle", "Factored", "Pair", "RingContext", "Undefined"]

#: (rational coefficient, {monic non-constant reduced polynomial: nonzero integer exponent}).
Factored = tuple[object, dict[PolyElement, int]]


class Undefined(Exception):
    """The expression is undefined everywhere (zero denominator, ``nan``, ``oo``)."""


@dataclass(frozen=True)
class Angle:
    """Polynomial variables of one trigonometric base: ``cos(base/N)``, ``sin(base/N)``.

    ``cos``/``sin`` are Dummies, or integers when the values are exact integers
    (``base = pi`` with ``N <= 2``).  ``bad`` marks bases needing multiples larger
    than the prover expands; their trig functions stay atoms.
    """

    base: sympy.Expr
    n: int
    cos: sympy.Dummy | int
    sin: sympy.Dummy | int
    bad: bool


@dataclass(frozen=True)
class Pair:
    """Variables ``c``, ``s`` with ``s**2 == eps * (1 - c**2)``.

    ``eps = 1``: ``cos``/``sin`` of a trig base; ``eps = -1``: ``cosh``/``sinh`` of one
    canonical argument.
    """

    c: sympy.Dummy
    s: sympy.Dummy
    eps: int


class RingContext:
    """Arithmetic on factored values in one sparse polynomial ring.

    A value is ``coeff * prod(f**e)`` over monic, reduced, nonzero polynomials ``f``.
    Polynomials are reduced modulo ``s**2 - eps*(1 - c**2)`` for every pair; the
    quotient ring is an integral domain, so a value is zero iff its coefficient is.
    Sums are the only place where factors are multiplied out.
    """

    def __init__(self, gens: Sequence[sympy.Symbol], pairs: Iterable[Pair]):
        self.ring = PolyRing(tuple(gens), QQ, lex)
        self.gen = dict(zip(gens, self.ring.gens, strict=True))
        index = {g: i for i, g in enumerate(gens)}
        self.pairs = [(index[p.s], index[p.c], p.eps) for p in pairs if p.s in index]
        self.memo: dict[sympy.Basic, Factored] = {}
        self.multiples: dict[tuple[sympy.Expr, int], tuple[PolyElement, PolyElement]] = {}
        self.powers: dict[tuple[PolyElement, int], PolyElement] = {}

    # -- polynomials ------------------------------------------------------------------------
    def reduce(self, p: PolyElement) -> PolyElement:
        """Normal form of ``p`` modulo the pair relations (``s**2 -> eps*(1 - c**2)``)."""
        if not self.pairs or all(m[s] < 2 for m in p.itermonoms() for s, _, _ in self.pairs):
            return p
        out: dict[tuple[int, ...], object] = {}
        for mono, coeff in p.items():
            terms = [(list(mono), coeff)]
            for s, c, eps in self.pairs:
                half, rest = divmod(mono[s], 2)
                if not half:
                    continue
                expanded = []
                for m, value in terms:
                    for j in range(half + 1):
                        m2 = m.copy()
                        m2[s] = rest
                        m2[c] += 2 * j
                        expanded.append((m2, value * eps**half * (-1) ** j * math.comb(half, j)))
                terms = expanded
            for m, value in terms:
                key = tuple(m)
                total = out.get(key, 0) + value
                if total:
                    out[key] = total
                else:
                    out.pop(key, None)
        return self.ring.from_dict(out)

    def mul_poly(self, p: PolyElement, q: PolyElement) -> PolyElement:
        return self.reduce(p * q)

    def power_poly(self, p: PolyElement, n: int) -> PolyElement:
        key = (p, n)
        if key not in self.powers:
            result, base = self.ring.one, p
            while n:
                if n & 1:
                    result = self.mul_poly(result, base)
                n >>= 1
                if n:
                    base = self.mul_poly(base, base)
            self.powers[key] = result
        return self.powers[key]

    def expand(self, factors: dict[PolyElement, int]) -> PolyElement:
        """Multiply out factors with nonnegative exponents."""
        return reduce(
            self.mul_poly, (self.power_poly(f, e) for f, e in factors.items()), self.ring.one
        )

    # -- factored values --------------------------------------------------------------------
    def zero(self) -> Factored:
        return QQ.zero, {}

    def const(self, value: sympy.Rational) -> Factored:
        return QQ(int(value.p), int(value.q)), {}

    def poly(self, p: PolyElement) -> Factored:
        """Factored value of a reduced polynomial (constant, monomial content, rest)."""
        if not p:
            return self.zero()
        lc = p.LC
        content = [min(m[i] for m in p.itermonoms()) for i in range(self.ring.ngens)]
        factors = {self.ring.gens[i]: e for i, e in enumerate(content) if e}
        if factors:
            p = self.ring.from_dict(
                {tuple(a - b for a, b in zip(m, content, strict=True)): c for m, c in p.items()}
            )
        if not p.is_ground:
            factors[p.quo_ground(lc)] = 1
        return lc, factors

    def mul(self, a: Factored, b: Factored) -> Factored:
        (ca, fa), (cb, fb) = a, b
        if not ca or not cb:
            return self.zero()
        factors = dict(fa)
        for f, e in fb.items():
            total = factors.get(f, 0) + e
            if total:
                factors[f] = total
            else:
                del factors[f]
        return ca * cb, factors

    def pow(self, a: Factored, n: int) -> Factored:
        c, factors = a
        if not c and n < 0:
            raise Undefined
        if not n:
            return QQ.one, {}
        coeff = c**n if n > 0 else QQ.one / c ** (-n)
        return coeff, {f: e * n for f, e in factors.items()}

    def add(self, terms: Sequence[Factored]) -> Factored:
        terms = [t for t in terms if t[0]]
        if len(terms) <= 1:
            return terms[0] if terms else self.zero()
        keys = set().union(*(f for _, f in terms))
        common = {k: m for k in keys if (m := min(f.get(k, 0) for _, f in terms))}
        total = self.ring.zero
        for c, f in terms:
            rest = {k: e for k in keys if (e := f.get(k, 0) - common.get(k, 0))}
            total += self.expand(rest).mul_ground(c)
        if not total:
            return self.zero()
        return self.mul((QQ.one, common), self.poly(total))

    def fraction(self, a: Factored) -> tuple[PolyElement, PolyElement]:
        """Cancelled ``(numerator, denominator)`` of a factored value."""
        c, factors = a
        if not c:
            return self.ring.zero, self.ring.one
        num = self.expand({f: e for f, e in factors.items() if e > 0}).mul_ground(c)
        den = self.expand({f: -e for f, e in factors.items() if e < 0})
        return num.cancel(den)

    def divide(self, f: PolyElement, g: PolyElement) -> PolyElement | None:
        """Exact quotient ``f/g`` in the quotient ring, or None if ``g`` does not divide ``f``.

        Multiplying by the conjugates ``s -> -s`` of ``g`` turns the divisor into a
        polynomial free of every ``s``; over that sub-ring the quotient ring is free
        with the square-free monomials in the ``s`` as basis, so ordinary polynomial
        division decides divisibility.
        """
        if not self._may_divide(f, g):
            return None
        for s, _, _ in self.pairs:
            if any(m[s] for m in g.itermonoms()):
                conjugate = self.ring.from_dict({m: -c if m[s] % 2 else c for m, c in g.items()})
                f, g = self.mul_poly(f, conjugate), self.mul_poly(g, conjugate)
        quotient, remainder = f.div(g)
        return None if remainder else quotient

    def _may_divide(self, f: PolyElement, g: PolyElement) -> bool:
        """Cheap necessary test for ``g | f`` in the quotient ring.

        Every variable but one (not in a pair) is specialised to a rational number,
        pairs to rational points of their circle or hyperbola; this is a ring
        homomorphism, so divisibility must survive in one variable.
        """
        values = {}
        for k, (s, c, eps) in enumerate(self.pairs):
            m = k + 2  # Euclid: (m**2 - 1)**2 + (2*m)**2 == (m**2 + 1)**2
            leg, other, hyp = m * m - 1, 2 * m, m * m + 1
            values[c], values[s] = (
                (QQ(leg, hyp), QQ(other, hyp))
                if eps > 0
                else (
                    QQ(hyp, leg),
                    QQ(other, leg),
                )
            )
        free = [i for i in range(self.ring.ngens) if i not in values]
        main = max(free, key=g.degree, default=None)
        if main is None or not g.degree(main):
            return True
        point = [
            (x, values.get(i, QQ(3 + 2 * i))) for i, x in enumerate(self.ring.gens) if i != main
        ]
        if not point:
            return True
        f_main, g_main = f.evaluate(point), g.evaluate(point)
        return not g_main or not f_main.rem(g_main)

    def cancel(self, a: Factored) -> Factored:
        """Divide numerator factors by denominator factors wherever that is exact."""
        coeff, factors = a
        while True:
            pairs = (
                (f, g) for g, eg in factors.items() if eg < 0 for f, ef in factors.items() if ef > 0
            )
            for f, g in pairs:
                quotient = self.divide(f, g)
                if quotient is not None:
                    step = self.mul(self.poly(quotient), (QQ.one, {f: -1, g: 1}))
                    coeff, factors = self.mul((coeff, factors), step)
                    break
            else:
                return coeff, factors

    # -- trigonometry -----------------------------------------------------------------------
    def multiple(self, angle: Angle, m: int) -> tuple[PolyElement, PolyElement]:
        """``(cos(m*base/N), sin(m*base/N))`` as reduced polynomials."""
        key = (angle.base, m)
        if key not in self.multiples:
            if m < 0:
                c, s = self.multiple(angle, -m)
                self.multiples[key] = (c, -s)
            else:
                C = self._value(angle.cos)
                S = self._value(angle.sin)
                # Chebyshev: cos(m x) = T_m(C), sin(m x) = S * U_{m-1}(C).
                t_prev, t = self.ring.one, C
                u_prev, u = self.ring.zero, self.ring.one
                for _ in range(m - 1):
                    t_prev, t = t, 2 * C * t - t_prev
                    u_prev, u = u, 2 * C * u - u_prev
                cos_m = self.ring.one if m == 0 else t
                sin_m = self.ring.zero if m == 0 else self.mul_poly(S, u)
                self.multiples[key] = (cos_m, sin_m)
        return self.multiples[key]

    def _value(self, value: sympy.Dummy | int) -> PolyElement:
        if isinstance(value, int):
            return self.ring.ground_new(QQ(value))
        return self.gen[value]

"""Exact bridge from CasADi ``SX`` graphs to SymPy, and exact proof helpers.

The converter :func:`sx_to_sympy` walks the instruction list of a CasADi
``Function`` (no string parsing), so every CasADi operation maps to exactly one
SymPy construction.  The proof helpers decide, without any floating point,
whether a residual is identically zero (:func:`prove_zero`) or structurally
non-positive (:func:`prove_nonpositive`), and :func:`simplify_residual` prints
the canonical form that :func:`prove_zero` reasons about.

Canonical form used by :func:`prove_zero`
-----------------------------------------
* Every ``sin``/``cos``/``tan``/``cot``/``sec``/``csc`` whose argument is a
  rational linear combination of *bases* (symbols, monomials in symbols,
  ``pi``, the constant ``1``) is rewritten exactly as a polynomial in
  ``C = cos(base/N)`` and ``S = sin(base/N)``, with ``N`` the least common
  multiple of the denominators of all coefficients of that base in the whole
  expression (angle addition and Chebyshev multiple-angle formulas).  Trig
  functions of other arguments are atoms (below).
* ``sinh``/``cosh``/``tanh``/``coth``/``sech``/``csch`` become quotients of
  ``Ch = cosh(u)``, ``Sh = sinh(u)`` (one pair per canonical argument ``u``, up to
  sign), and ``exp(u)`` becomes ``E**(+-1)`` with one ``E`` per canonical ``u``
  up to sign, so ``exp(-u) == 1/exp(u)``.
* Every other non-rational sub-expression (``Abs``, ``Piecewise``, roots,
  ``atan``, ...) becomes an opaque *atom*: one fresh variable per application,
  where applications whose arguments have the same canonical form share the
  variable (a root ``b**(p/q)`` is ``R**p`` with the atom ``R = b**(1/q)``).
* Values are built bottom-up as ``c * prod(f_i**e_i)``: a rational ``c`` times
  integer powers of monic polynomials with rational coefficients, each kept
  reduced modulo ``S**2 + C**2 - 1`` and ``Sh**2 - Ch**2 + 1``
  (``S**2 -> 1 - C**2``, ``Sh**2 -> Ch**2 - 1``).  These relations form a
  Groebner basis, so the reduction is a normal form, and the quotient ring is an
  integral domain; factors are only multiplied out inside sums, and a value is
  zero exactly when its coefficient ``c`` is.  Atoms and pairs are treated as
  independent variables, which is sound for proving zero (and complete when
  they are algebraically independent).

Floats met by the proof helpers are used with their exact binary value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import reduce

import casadi
import sympy
from sympy.core.function import Application
from sympy.polys.domains import QQ
from sympy.polys.orderings import lex
from sympy.polys.rings import PolyElement, PolyRing

from ..core.calculus import op_name

__all__ = [
    "prove_nonpositive",
    "prove_zero",
    "simplify_residual",
    "sx_to_sympy",
]

# --------------------------------------------------------------------------------------------
# CasADi SX -> SymPy
# --------------------------------------------------------------------------------------------

#: Largest power-of-two denominator for which a float constant is taken as its exact
#: binary fraction (0.5, 0.25, 1.5, ...).
_MAX_DYADIC_DENOMINATOR = 2**20


def _bool(value: sympy.Basic) -> sympy.Basic:
    """Return ``value`` as a SymPy boolean (CasADi truth: nonzero)."""
    if isinstance(value, sympy.Expr):
        return sympy.Ne(value, 0)
    return value


def _num(value: sympy.Basic) -> sympy.Expr:
    """Return ``value`` as a SymPy number (CasADi booleans are 0/1)."""
    if isinstance(value, sympy.Expr):
        return value
    return sympy.Piecewise((sympy.Integer(1), value), (sympy.Integer(0), True))


def _copysign(x: sympy.Expr, y: sympy.Expr) -> sympy.Expr:
    return sympy.Piecewise((sympy.Abs(x), y >= 0), (-sympy.Abs(x), True))


#: Numeric operations: op code -> SymPy construction taking numbers.
_NUMERIC_OPS: dict[int, Callable[..., sympy.Expr]] = {
    casadi.OP_ADD: lambda x, y: x + y,
    casadi.OP_SUB: lambda x, y: x - y,
    casadi.OP_MUL: lambda x, y: x * y,
    casadi.OP_DIV: lambda x, y: x / y,
    casadi.OP_NEG: lambda x: -x,
    casadi.OP_SQ: lambda x: x**2,
    casadi.OP_TWICE: lambda x: 2 * x,
    casadi.OP_INV: lambda x: 1 / x,
    casadi.OP_SQRT: sympy.sqrt,
    casadi.OP_POW: lambda x, y: x**y,
    casadi.OP_CONSTPOW: lambda x, y: x**y,
    casadi.OP_EXP: sympy.exp,
    casadi.OP_EXPM1: lambda x: sympy.exp(x) - 1,
    casadi.OP_LOG: sympy.log,
    casadi.OP_LOG1P: lambda x: sympy.log(1 + x),
    casadi.OP_SIN: sympy.sin,
    casadi.OP_COS: sympy.cos,
    casadi.OP_TAN: sympy.tan,
    casadi.OP_ASIN: sympy.asin,
    casadi.OP_ACOS: sympy.acos,
    casadi.OP_ATAN: sympy.atan,
    casadi.OP_ATAN2: sympy.atan2,
    casadi.OP_SINH: sympy.sinh,
    casadi.OP_COSH: sympy.cosh,
    casadi.OP_TANH: sympy.tanh,
    casadi.OP_ASINH: sympy.asinh,
    casadi.OP_ACOSH: sympy.acosh,
    casadi.OP_ATANH: sympy.atanh,
    casadi.OP_FABS: sympy.Abs,
    casadi.OP_SIGN: sympy.sign,
    casadi.OP_COPYSIGN: _copysign,
    casadi.OP_FLOOR: sympy.floor,
    casadi.OP_CEIL: sympy.ceiling,
    casadi.OP_FMIN: sympy.Min,
    casadi.OP_FMAX: sympy.Max,
    casadi.OP_ERF: sympy.erf,
    casadi.OP_ERFINV: sympy.erfinv,
    casadi.OP_HYPOT: lambda x, y: sympy.sqrt(x**2 + y**2),
}

#: Comparisons: numbers in, SymPy boolean out.
_COMPARISON_OPS: dict[int, Callable[..., sympy.Basic]] = {
    casadi.OP_LT: sympy.Lt,
    casadi.OP_LE: sympy.Le,
    casadi.OP_EQ: sympy.Eq,
    casadi.OP_NE: sympy.Ne,
}

#: Logic: booleans in, SymPy boolean out.
_LOGIC_OPS: dict[int, Callable[..., sympy.Basic]] = {
    casadi.OP_NOT: sympy.Not,
    casadi.OP_AND: sympy.And,
    casadi.OP_OR: sympy.Or,
}


def _exact_constant(value: float) -> sympy.Expr:
    """Convert the float of an ``OP_CONST`` instruction (rules: :func:`sx_to_sympy`)."""
    if math.isnan(value):
        return sympy.nan
    if math.isinf(value):
        return sympy.oo if value > 0 else -sympy.oo
    if value.is_integer():
        return sympy.Integer(int(value))
    numerator, denominator = value.as_integer_ratio()
    if denominator <= _MAX_DYADIC_DENOMINATOR:
        return sympy.Rational(numerator, denominator)
    rational = sympy.nsimplify(value, rational=True)
    if float(rational) == value:
        return rational
    return sympy.Float(value)


def sx_to_sympy(
    expr: casadi.SX, inputs: Sequence[casadi.SX], positive: Iterable[str] = ()
) -> sympy.Matrix:
    """Convert a CasADi ``SX`` expression to a SymPy matrix, op by op.

    The expression is wrapped in ``casadi.Function("f", list(inputs), [expr])``
    and its instruction list is replayed on SymPy objects, so no string is
    parsed.  Comparisons and logic operations are kept as SymPy booleans and
    enter arithmetic as ``Piecewise((1, cond), (0, True))``.

    Parameters
    ----------
    expr : casadi.SX
        Expression of any shape, dense or sparse.
    inputs : sequence of casadi.SX
        Purely symbolic arguments containing every symbol of ``expr``.
    positive : iterable of str, optional
        Names of symbols to create with ``positive=True``; all other symbols are
        created with ``real=True``.

    Returns
    -------
    sympy.Matrix
        Matrix with the shape of ``expr``; structural zeros become ``0``.  SymPy
        symbol names are the CasADi element names, so equal names give equal
        symbols.  Constants are converted exactly where they are simple:
        integral floats to ``Integer``; dyadic fractions with a denominator of at
        most ``2**20`` (0.5, 0.25, 1.5, ...) to their exact ``Rational``; other
        floats to ``nsimplify(value, rational=True)`` if that converts back to
        exactly the same float (0.1 -> 1/10), else to ``Float(value)``;
        infinities and NaN to ``oo``, ``-oo`` and ``nan``.

    Raises
    ------
    ValueError
        If an input is not purely symbolic, or ``expr`` has symbols that are not
        in ``inputs``.
    NotImplementedError
        If the graph contains an operation without a SymPy counterpart; the
        message names the ``OP_*`` code.

    Notes
    -----
    ``OP_COPYSIGN`` becomes ``Piecewise((Abs(x), y >= 0), (-Abs(x), True))``,
    which differs from CasADi only for ``y = -0.0``.
    """
    expr = casadi.SX(expr)
    inputs = list(inputs)
    for index, arg in enumerate(inputs):
        if not arg.is_valid_input():
            raise ValueError(f"input {index} ({arg}) is not purely symbolic")
    try:
        function = casadi.Function("f", inputs, [expr])
    except RuntimeError as err:
        raise ValueError(f"cannot build a CasADi Function from expr and inputs: {err}") from err

    positive = {str(name) for name in positive}

    def symbol(name: str) -> sympy.Symbol:
        if name in positive:
            return sympy.Symbol(name, positive=True)
        return sympy.Symbol(name, real=True)

    symbols = [[symbol(arg.nz[j].name()) for j in range(arg.nnz())] for arg in inputs]
    sparsity = function.sparsity_out(0)
    rows, cols = sparsity.get_triplet()
    result = sympy.zeros(sparsity.size1(), sparsity.size2())
    work: dict[int, sympy.Basic] = {}
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        args = function.instruction_input(k)
        out = function.instruction_output(k)
        if op == casadi.OP_INPUT:
            work[out[0]] = symbols[args[0]][args[1]]
        elif op == casadi.OP_OUTPUT:
            result[rows[out[1]], cols[out[1]]] = _num(work[args[0]])
        elif op == casadi.OP_CONST:
            work[out[0]] = _exact_constant(function.instruction_constant(k))
        elif op in _NUMERIC_OPS:
            work[out[0]] = _NUMERIC_OPS[op](*(_num(work[i]) for i in args))
        elif op in _COMPARISON_OPS:
            work[out[0]] = _COMPARISON_OPS[op](*(_num(work[i]) for i in args))
        elif op in _LOGIC_OPS:
            work[out[0]] = _LOGIC_OPS[op](*(_bool(work[i]) for i in args))
        elif op == casadi.OP_IF_ELSE_ZERO:
            condition, value = _bool(work[args[0]]), _num(work[args[1]])
            work[out[0]] = sympy.Piecewise((value, condition), (sympy.Integer(0), True))
        else:
            raise NotImplementedError(f"CasADi operation {op_name(op)} is not supported")
    return result


# --------------------------------------------------------------------------------------------
# Shared helpers for the proofs
# --------------------------------------------------------------------------------------------


def _prepare(expr: object, positive: Iterable[str]) -> sympy.Expr:
    """Sympify a scalar and give its symbols real (or positive) assumptions."""
    expr = sympy.sympify(expr)
    if not isinstance(expr, sympy.Expr) or expr.is_Matrix:
        raise TypeError(f"expected a scalar SymPy expression, got {type(expr).__name__}")
    positive = {str(name) for name in positive}
    mapping = {}
    for sym in expr.free_symbols:
        if not isinstance(sym, sympy.Symbol):
            continue
        if sym.name in positive:
            if sym.is_positive is not True:
                mapping[sym] = _like(sym, positive=True)
        elif sym.is_real is not True:
            mapping[sym] = _like(sym, real=True)
    return expr.xreplace(mapping) if mapping else expr


def _like(sym: sympy.Symbol, **assumptions: bool) -> sympy.Symbol:
    """A symbol with the name of ``sym`` (a fresh one if ``sym`` is a Dummy)."""
    if isinstance(sym, sympy.Dummy):
        return sympy.Dummy(sym.name, **assumptions)
    return sympy.Symbol(sym.name, **assumptions)


# --------------------------------------------------------------------------------------------
# prove_zero / simplify_residual machinery
# --------------------------------------------------------------------------------------------

#: Largest multiple of ``base/N`` expanded by Chebyshev formulas; trig functions of a base
#: needing more stay opaque atoms.
_MAX_MULTIPLE = 64
#: Above this many terms a factor of the residual is printed unfactored.
_MAX_FACTOR_TERMS = 200

_TRIG = (sympy.sin, sympy.cos, sympy.tan, sympy.cot, sympy.sec, sympy.csc)
_HYPERBOLIC = (sympy.sinh, sympy.cosh, sympy.tanh, sympy.coth, sympy.sech, sympy.csch)
_BASE_NODES = (sympy.Symbol, sympy.Rational, sympy.NumberSymbol, sympy.Add, sympy.Mul, sympy.Pow)

#: (rational coefficient, {monic non-constant reduced polynomial: nonzero integer exponent}).
_Factored = tuple[object, dict[PolyElement, int]]


class _Undefined(Exception):
    """The expression is undefined everywhere (zero denominator, ``nan``, ``oo``)."""


@dataclass(frozen=True)
class _Angle:
    """Polynomial variables of one trigonometric base: ``cos(base/N)``, ``sin(base/N)``.

    ``cos``/``sin`` are Dummies, or integers when the values are exact integers
    (``base = pi`` with ``N <= 2``).  ``bad`` marks bases needing multiples larger
    than ``_MAX_MULTIPLE``; their trig functions stay atoms.
    """

    base: sympy.Expr
    n: int
    cos: sympy.Dummy | int
    sin: sympy.Dummy | int
    bad: bool


@dataclass(frozen=True)
class _Pair:
    """Variables ``c``, ``s`` with ``s**2 == eps * (1 - c**2)``.

    ``eps = 1``: ``cos``/``sin`` of a trig base; ``eps = -1``: ``cosh``/``sinh`` of one
    canonical argument.
    """

    c: sympy.Dummy
    s: sympy.Dummy
    eps: int


def _is_undefined_number(e: sympy.Basic) -> bool:
    return e.is_Number and (e is sympy.nan or bool(e.is_infinite))


class _RingContext:
    """Arithmetic on factored values in one sparse polynomial ring.

    A value is ``coeff * prod(f**e)`` over monic, reduced, nonzero polynomials ``f``.
    Polynomials are reduced modulo ``s**2 - eps*(1 - c**2)`` for every pair; the
    quotient ring is an integral domain, so a value is zero iff its coefficient is.
    Sums are the only place where factors are multiplied out.
    """

    def __init__(self, gens: Sequence[sympy.Symbol], pairs: Iterable[_Pair]):
        self.ring = PolyRing(tuple(gens), QQ, lex)
        self.gen = dict(zip(gens, self.ring.gens, strict=True))
        index = {g: i for i, g in enumerate(gens)}
        self.pairs = [(index[p.s], index[p.c], p.eps) for p in pairs if p.s in index]
        self.memo: dict[sympy.Basic, _Factored] = {}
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
    def zero(self) -> _Factored:
        return QQ.zero, {}

    def const(self, value: sympy.Rational) -> _Factored:
        return QQ(int(value.p), int(value.q)), {}

    def poly(self, p: PolyElement) -> _Factored:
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

    def mul(self, a: _Factored, b: _Factored) -> _Factored:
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

    def pow(self, a: _Factored, n: int) -> _Factored:
        c, factors = a
        if not c and n < 0:
            raise _Undefined
        if not n:
            return QQ.one, {}
        coeff = c**n if n > 0 else QQ.one / c ** (-n)
        return coeff, {f: e * n for f, e in factors.items()}

    def add(self, terms: Sequence[_Factored]) -> _Factored:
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

    def fraction(self, a: _Factored) -> tuple[PolyElement, PolyElement]:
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

    def cancel(self, a: _Factored) -> _Factored:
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
    def multiple(self, angle: _Angle, m: int) -> tuple[PolyElement, PolyElement]:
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


#: ``f(x) = num/den`` in terms of ``(cos x, sin x)`` (or ``(cosh x, sinh x)``): index 0 is
#: cos/cosh, 1 is sin/sinh, None is 1.
_QUOTIENTS = {
    sympy.sin: (1, None),
    sympy.cos: (0, None),
    sympy.tan: (1, 0),
    sympy.cot: (0, 1),
    sympy.sec: (None, 0),
    sympy.csc: (None, 1),
    sympy.sinh: (1, None),
    sympy.cosh: (0, None),
    sympy.tanh: (1, 0),
    sympy.coth: (0, 1),
    sympy.sech: (None, 0),
    sympy.csch: (None, 1),
}


class _Canonicaliser:
    """Rewrite an expression into factored polynomial values (see module notes)."""

    def __init__(self, expr: sympy.Expr):
        self.linear: dict[sympy.Expr, dict[sympy.Expr, sympy.Rational] | None] = {}
        self.angles: dict[sympy.Expr, _Angle] = {}
        self.pairs: list[_Pair] = []
        self.hyperbolas: dict[object, _Pair] = {}
        self.signed: dict[sympy.Basic, tuple[object, int] | None] = {}
        self.atom_of: dict[sympy.Basic, sympy.Dummy] = {}
        self.atoms: dict[object, sympy.Dummy] = {}
        self.source: dict[sympy.Dummy, sympy.Expr] = {}
        self._scan_angles(expr)

    # -- trigonometric bases ---------------------------------------------------------------
    def _linear(self, arg: sympy.Expr) -> dict[sympy.Expr, sympy.Rational] | None:
        """``arg`` as ``{base: rational coefficient}``, or None if it is not linear."""
        if arg not in self.linear:
            combination: dict[sympy.Expr, sympy.Rational] | None = {}
            for term in sympy.Add.make_args(sympy.expand(arg)):
                coeff, rest = term.as_coeff_Mul()
                if coeff.is_Float:
                    coeff = sympy.Rational(coeff)
                valid_rest = all(isinstance(n, _BASE_NODES) for n in sympy.preorder_traversal(rest))
                if not coeff.is_Rational or not valid_rest:
                    combination = None
                    break
                combination[rest] = combination.get(rest, 0) + coeff
            if combination is not None:
                combination = {b: c for b, c in combination.items() if c}
            self.linear[arg] = combination
        return self.linear[arg]

    def _scan_angles(self, expr: sympy.Expr) -> None:
        coefficients: dict[sympy.Expr, set[sympy.Rational]] = {}
        for node in _dag_nodes(expr):
            if isinstance(node, _TRIG):
                combination = self._linear(node.args[0])
                for base, coeff in (combination or {}).items():
                    coefficients.setdefault(base, set()).add(coeff)
        for base, coeffs in coefficients.items():
            n = reduce(math.lcm, (int(c.q) for c in coeffs), 1)
            bad = max(abs(c * n) for c in coeffs) > _MAX_MULTIPLE
            if base == sympy.pi and n <= 2:
                cos, sin = (-1, 0) if n == 1 else (0, 1)
            else:
                cos = sympy.Dummy(f"cos({base}/{n})")
                sin = sympy.Dummy(f"sin({base}/{n})")
                if not bad:
                    self.pairs.append(_Pair(cos, sin, 1))
            self.angles[base] = _Angle(base, n, cos, sin, bad)

    def _multiples(self, node: sympy.Basic) -> dict[_Angle, int] | None:
        """Integer multiples of each angle in a trig node's argument, or None (atom)."""
        if not isinstance(node, _TRIG):
            return None
        combination = self._linear(node.args[0])
        if combination is None or any(self.angles[b].bad for b in combination):
            return None
        return {self.angles[b]: int(c * self.angles[b].n) for b, c in combination.items()}

    def _signed_argument(self, node: sympy.Basic) -> tuple[object, int] | None:
        """Key of the canonical argument of ``node`` up to sign, and that sign."""
        if node not in self.signed:
            try:
                num, den = self._canonical_pair(node.args[0])
            except _Undefined:
                self.signed[node] = None
            else:
                sign = -1 if num and num.LC < 0 else 1
                self.signed[node] = (((sign * num).as_expr(), den.as_expr()), sign)
        return self.signed[node]

    def _hyperbola(self, node: sympy.Basic) -> tuple[_Pair, int] | None:
        """``(cosh/sinh pair, sign)`` with ``node``'s argument ``sign *`` the pair's."""
        if not isinstance(node, _HYPERBOLIC) or (signed := self._signed_argument(node)) is None:
            return None
        key, sign = signed
        if key not in self.hyperbolas:
            pair = _Pair(sympy.Dummy("cosh"), sympy.Dummy("sinh"), -1)
            self.source[pair.c] = sympy.cosh(sign * node.args[0])
            self.source[pair.s] = sympy.sinh(sign * node.args[0])
            self.hyperbolas[key] = pair
            self.pairs.append(pair)
        return self.hyperbolas[key], sign

    def _exponential(self, node: sympy.Basic) -> tuple[sympy.Dummy, int] | None:
        """``(atom E, sign)`` with ``node == E**sign``, so ``exp(-u) == 1/exp(u)``."""
        if not isinstance(node, sympy.exp) or (signed := self._signed_argument(node)) is None:
            return None
        key, sign = signed
        return self._atom(node, ("exp", key), sympy.exp(sign * node.args[0])), sign

    # -- atoms ------------------------------------------------------------------------------
    def _atom(self, node: sympy.Basic, key: object, source: sympy.Expr) -> sympy.Dummy:
        if key not in self.atoms:
            name = getattr(source, "func", type(source)).__name__
            self.atoms[key] = sympy.Dummy(name)
            self.source[self.atoms[key]] = source
        self.atom_of[node] = self.atoms[key]
        return self.atom_of[node]

    def _root(self, node: sympy.Pow) -> tuple[sympy.Dummy, int]:
        """Atom ``base**(1/q)`` and integer ``p`` with ``node == atom**p``."""
        base, exponent = node.args
        p, q = int(exponent.p), int(exponent.q)
        if node in self.atom_of:
            return self.atom_of[node], p
        root = base ** sympy.Rational(1, q)
        return self._atom(node, ("root", self._canon(base), q), root), p

    def _function_atom(self, node: sympy.Basic) -> sympy.Dummy:
        if node in self.atom_of:
            return self.atom_of[node]
        if isinstance(node, (sympy.Min, sympy.Max)):
            key = (node.func, frozenset(self._canon(a) for a in node.args))
        elif isinstance(node, (Application, sympy.Pow)):
            key = (node.func, tuple(self._canon(a) for a in node.args))
        else:
            key = node
        return self._atom(node, key, node)

    def _canonical_pair(self, arg: sympy.Expr) -> tuple[PolyElement, PolyElement]:
        context = self.context(arg)
        return context.fraction(self.convert(arg, context))

    def _canon(self, arg: sympy.Basic) -> object:
        """Hashable canonical form of a function argument (exact value semantics)."""
        if isinstance(arg, sympy.Expr):
            if arg.is_Symbol or arg.is_Rational:
                return arg
            try:
                num, den = self._canonical_pair(arg)
            except _Undefined:
                return arg
            return num.as_expr(), den.as_expr()
        if arg.args:
            return (arg.func, tuple(self._canon(a) for a in arg.args))
        return arg

    # -- conversion -------------------------------------------------------------------------
    def context(self, expr: sympy.Expr) -> _RingContext:
        """Ring context with the generators needed for ``expr`` (assigns atoms)."""
        gens: set[sympy.Symbol] = set()
        seen: set[sympy.Basic] = set()
        stack = [expr]
        while stack:
            node = stack.pop()
            if node in seen:
                continue
            seen.add(node)
            if _is_undefined_number(node):
                raise _Undefined
            if node.is_Symbol:
                gens.add(node)
            elif node.is_Rational or node.is_Float:
                continue
            elif node.is_Add or node.is_Mul:
                stack.extend(node.args)
            elif node.is_Pow and node.exp.is_Integer:
                stack.append(node.base)
            elif node.is_Pow and node.exp.is_Rational:
                gens.add(self._root(node)[0])
            elif (multiples := self._multiples(node)) is not None:
                for angle in multiples:
                    if not isinstance(angle.cos, int):
                        gens.update((angle.cos, angle.sin))
            elif (hyperbola := self._hyperbola(node)) is not None:
                gens.update((hyperbola[0].c, hyperbola[0].s))
            elif (exponential := self._exponential(node)) is not None:
                gens.add(exponential[0])
            else:
                gens.add(self._function_atom(node))
        return _RingContext(sorted(gens, key=sympy.default_sort_key), self.pairs)

    def convert(self, node: sympy.Expr, ctx: _RingContext) -> _Factored:
        """Factored value of ``node`` in the ring of ``ctx``."""
        if node in ctx.memo:
            return ctx.memo[node]
        if node.is_Symbol:
            result = ctx.poly(ctx.gen[node])
        elif node.is_Rational:
            result = ctx.const(node)
        elif node.is_Float:
            result = ctx.const(sympy.Rational(node))
        elif node.is_Add:
            result = ctx.add([self.convert(a, ctx) for a in node.args])
        elif node.is_Mul:
            result = reduce(ctx.mul, (self.convert(a, ctx) for a in node.args))
        elif node.is_Pow and node.exp.is_Integer:
            result = ctx.pow(self.convert(node.base, ctx), int(node.exp))
        elif node.is_Pow and node.exp.is_Rational:
            root, p = self._root(node)
            result = ctx.pow(ctx.poly(ctx.gen[root]), p)
        elif (multiples := self._multiples(node)) is not None:
            cos, sin = ctx.ring.one, ctx.ring.zero
            for angle, m in multiples.items():
                c, s = ctx.multiple(angle, m)
                cos, sin = (
                    ctx.mul_poly(cos, c) - ctx.mul_poly(sin, s),
                    ctx.mul_poly(sin, c) + ctx.mul_poly(cos, s),
                )
            result = self._quotient(node, (cos, sin), ctx)
        elif (hyperbola := self._hyperbola(node)) is not None:
            pair, sign = hyperbola
            cosh, sinh = ctx.gen[pair.c], ctx.gen[pair.s]
            result = self._quotient(node, (cosh, sign * sinh), ctx)
        elif (exponential := self._exponential(node)) is not None:
            atom, sign = exponential
            result = ctx.pow(ctx.poly(ctx.gen[atom]), sign)
        else:
            result = ctx.poly(ctx.gen[self._function_atom(node)])
        ctx.memo[node] = result
        return result

    @staticmethod
    def _quotient(node, values: tuple[PolyElement, PolyElement], ctx: _RingContext):
        num, den = _QUOTIENTS[node.func]
        top = ctx.const(sympy.Integer(1)) if num is None else ctx.poly(values[num])
        if den is None:
            return top
        return ctx.mul(top, ctx.pow(ctx.poly(values[den]), -1))

    def back_substitution(self) -> dict[sympy.Dummy, sympy.Expr]:
        """Map every auxiliary variable back to the expression it stands for."""
        mapping: dict[sympy.Dummy, sympy.Expr] = dict(self.source)
        for angle in self.angles.values():
            if not isinstance(angle.cos, int):
                mapping[angle.cos] = sympy.cos(angle.base / angle.n)
                mapping[angle.sin] = sympy.sin(angle.base / angle.n)
        return mapping


def _dag_nodes(expr: sympy.Basic) -> Iterable[sympy.Basic]:
    """Every distinct sub-expression of ``expr``, each visited once."""
    seen: set[sympy.Basic] = set()
    stack = [expr]
    while stack:
        node = stack.pop()
        if node in seen:
            continue
        seen.add(node)
        yield node
        stack.extend(node.args)


def _canonical(expr: object, positive: Iterable[str]):
    """Canonicaliser, ring context and factored value of ``expr``."""
    expr = _prepare(expr, positive)
    canon = _Canonicaliser(expr)
    context = canon.context(expr)
    return canon, context, canon.convert(expr, context)


def prove_zero(expr: object, positive: Iterable[str] = ()) -> bool:
    """Exactly prove that a scalar expression is identically zero.

    Parameters
    ----------
    expr : sympy.Expr
        Scalar expression.  Its symbols are taken real (symbols without a real
        assumption are replaced by real ones of the same name).
    positive : iterable of str, optional
        Names of symbols to treat as positive.

    Returns
    -------
    bool
        True only if ``expr`` is zero for all real values of its symbols
        (positive ones > 0) wherever it is defined.  False when the canonical
        form (module notes) is not zero, or when ``expr`` is undefined
        everywhere.  Atoms are treated as independent, so False means "not
        proven", e.g. ``cosh(x) - (exp(x) + exp(-x))/2`` gives False.

    Raises
    ------
    TypeError
        If ``expr`` is not a scalar SymPy expression.
    """
    try:
        _, _, (coeff, _) = _canonical(expr, positive)
    except _Undefined:
        return False
    return not coeff


def simplify_residual(expr: object, positive: Iterable[str] = ()) -> sympy.Expr:
    """Readable canonical form of a residual, as used by :func:`prove_zero`.

    Parameters
    ----------
    expr : sympy.Expr
        Scalar expression.
    positive : iterable of str, optional
        Names of symbols to treat as positive.

    Returns
    -------
    sympy.Expr
        The factored canonical value with the polynomial variables mapped back to
        ``cos(base/N)``, ``sin(base/N)``, ``cosh``/``sinh`` (so ``tanh(u)`` shows
        as ``sinh(u)/cosh(u)``) and the atoms to their original applications;
        ``0`` exactly when :func:`prove_zero` is True, ``nan`` if ``expr`` is
        undefined everywhere.  Each polynomial factor with at most 200 terms is
        factored further with :func:`sympy.factor`.
    """
    try:
        canon, context, value = _canonical(expr, positive)
    except _Undefined:
        return sympy.nan
    coeff, factors = context.cancel(value)

    def readable(p: PolyElement) -> sympy.Expr:
        e = p.as_expr()
        return sympy.factor(e) if len(p) <= _MAX_FACTOR_TERMS else e

    value = sympy.Rational(int(coeff.numerator), int(coeff.denominator))
    value *= sympy.Mul(*(readable(f) ** e for f, e in factors.items()))
    return value.xreplace(canon.back_substitution())


# --------------------------------------------------------------------------------------------
# prove_nonpositive
# --------------------------------------------------------------------------------------------

#: Odd functions with sign(f(a)) == sign(a).
_SIGN_PRESERVING = (sympy.tanh, sympy.atan, sympy.sinh, sympy.asinh, sympy.erf, sympy.sign)


def _is_odd(e: sympy.Expr) -> bool:
    return bool(e.is_integer and e.is_odd)


def _sign(e: sympy.Expr) -> int | None:
    """Sound sign of ``e``: 1 (>= 0), -1 (<= 0), 0 (== 0) or None (unknown)."""
    if e.is_zero:
        return 0
    if e.is_nonnegative:
        return 1
    if e.is_nonpositive:
        return -1
    if e.is_Add:
        signs = [_sign(term) for term in e.args]
        if None in signs:
            return None
        nonzero = set(signs) - {0}
        return nonzero.pop() if len(nonzero) == 1 else (0 if not nonzero else None)
    if e.is_Mul:
        return _product_sign(list(e.args))
    if e.is_Pow and e.exp.is_integer:
        if e.exp.is_even and e.base.is_extended_real:
            return 1
        if e.exp.is_odd:
            return _sign(e.base)
        return None
    if isinstance(e, _SIGN_PRESERVING):
        return _sign(e.args[0])
    return None


def _product_sign(factors: list[sympy.Expr]) -> int | None:
    """Sign of a product; a pair ``z**odd * f(c*z)**odd`` has the sign of ``c``."""
    signs: list[int | None] = []
    used: set[int] = set()
    for i, factor in enumerate(factors):
        func, p = factor.as_base_exp()
        if i in used or not isinstance(func, _SIGN_PRESERVING) or not _is_odd(p):
            continue
        for j, other in enumerate(factors):
            z, q = other.as_base_exp()
            if j == i or j in used or not _is_odd(q):
                continue
            ratio = sympy.cancel(func.args[0] / z)
            if ratio.is_nonnegative or ratio.is_nonpositive:
                used.update((i, j))
                signs.append(1 if ratio.is_nonnegative else -1)
                break
    signs.extend(_sign(f) for i, f in enumerate(factors) if i not in used)
    if None in signs:
        return None
    if 0 in signs:
        return 0
    return -1 if signs.count(-1) % 2 else 1


def prove_nonpositive(expr: object, positive: Iterable[str] = ()) -> bool:
    """Structurally prove that a scalar expression is ``<= 0``.

    The expression, and then its expansion, is checked recursively: sums of
    terms of one sign, products by the sign rule, even powers of real
    expressions, SymPy's own assumption system, sign-preserving odd functions
    (``tanh``, ``atan``, ``sinh``, ``asinh``, ``erf``, ``sign``), and the pattern
    ``z * tanh(c*z)``, which has the sign of ``c`` when ``c >= 0`` or ``c <= 0`` is
    provable (any of those functions, odd integer powers of both factors).

    Parameters
    ----------
    expr : sympy.Expr
        Scalar expression; its symbols are taken real.
    positive : iterable of str, optional
        Names of symbols to treat as positive.

    Returns
    -------
    bool
        True only if ``expr <= 0`` for all real values of its symbols
        (positive ones > 0) wherever it is defined; False when not proven.

    Raises
    ------
    TypeError
        If ``expr`` is not a scalar SymPy expression.
    """
    expr = _prepare(expr, positive)
    if _sign(expr) in (-1, 0):
        return True
    expanded = sympy.expand(expr)
    return expanded != expr and _sign(expanded) in (-1, 0)

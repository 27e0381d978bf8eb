"""Exact proofs on SymPy expressions, without any floating point.

:func:`prove_zero` decides whether a residual is identically zero,
:func:`prove_nonpositive` whether it is structurally non-positive, and
:func:`simplify_residual` prints the canonical form that :func:`prove_zero`
reasons about.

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
from collections.abc import Iterable
from functools import reduce

import sympy
from sympy.core.function import Application
from sympy.polys.rings import PolyElement

from .ring import Angle, Factored, Pair, RingContext, Undefined

__all__ = ["prove_nonpositive", "prove_zero", "simplify_residual"]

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
    for sym in _dag_nodes(expr):  # the symbols (no bound ones: no integrals, no lambdas)
        if not isinstance(sym, sympy.Symbol):
            continue
        if sym.name in positive:
            if sym.is_positive is not True:
                mapping[sym] = _like(sym, positive=True)
        elif sym.is_real is not True:
            mapping[sym] = _like(sym, real=True)
    return _replace(expr, mapping) if mapping else expr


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


def _is_undefined_number(e: sympy.Basic) -> bool:
    return e.is_Number and (e is sympy.nan or bool(e.is_infinite))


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
        self.angles: dict[sympy.Expr, Angle] = {}
        self.pairs: list[Pair] = []
        self.hyperbolas: dict[object, Pair] = {}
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
                    self.pairs.append(Pair(cos, sin, 1))
            self.angles[base] = Angle(base, n, cos, sin, bad)

    def _multiples(self, node: sympy.Basic) -> dict[Angle, int] | None:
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
            except Undefined:
                self.signed[node] = None
            else:
                sign = -1 if num and num.LC < 0 else 1
                self.signed[node] = (((sign * num).as_expr(), den.as_expr()), sign)
        return self.signed[node]

    def _hyperbola(self, node: sympy.Basic) -> tuple[Pair, int] | None:
        """``(cosh/sinh pair, sign)`` with ``node``'s argument ``sign *`` the pair's."""
        if not isinstance(node, _HYPERBOLIC) or (signed := self._signed_argument(node)) is None:
            return None
        key, sign = signed
        if key not in self.hyperbolas:
            pair = Pair(sympy.Dummy("cosh"), sympy.Dummy("sinh"), -1)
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
            except Undefined:
                return arg
            return num.as_expr(), den.as_expr()
        if arg.args:
            return (arg.func, tuple(self._canon(a) for a in arg.args))
        return arg

    # -- conversion -------------------------------------------------------------------------
    def context(self, expr: sympy.Expr) -> RingContext:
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
                raise Undefined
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
        return RingContext(sorted(gens, key=sympy.default_sort_key), self.pairs)

    def convert(self, node: sympy.Expr, ctx: RingContext) -> Factored:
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
    def _quotient(node, values: tuple[PolyElement, PolyElement], ctx: RingContext):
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


def _replace(expr: sympy.Basic, rules: dict) -> sympy.Basic:
    """``expr.xreplace(rules)``, each distinct sub-expression rebuilt once: the same
    result, in time linear in the expression's DAG rather than in its tree (the
    expressions from CasADi share sub-expressions many times over)."""
    memo: dict[sympy.Basic, sympy.Basic] = {}

    def rebuilt(node: sympy.Basic) -> sympy.Basic:
        if node in rules:
            return rules[node]
        if node in memo:
            return memo[node]
        args = []
        for arg in node.args:  # a loop, not a comprehension: one frame per level
            args.append(rebuilt(arg))
        changed = any(new is not old for new, old in zip(args, node.args, strict=True))
        memo[node] = node.func(*args) if changed else node
        return memo[node]

    return rebuilt(expr)


def _canonical(expr: object, positive: Iterable[str]):
    """Canonicaliser, ring context and factored value of ``expr``."""
    expr = _prepare(expr, positive)
    canon = _Canonicaliser(expr)
    context = canon.context(expr)
    return canon, context, canon.convert(expr, context)


def _zero_by_half_angles(expr: sympy.Expr) -> bool:
    """A sound shortcut of :func:`prove_zero`: every ``sin(a)``, ``cos(a)`` whose half
    angle ``a/2`` occurs too is rewritten as ``2 sin(a/2) cos(a/2)``, ``1 - 2
    sin(a/2)**2`` (exact identities); True if the result is then zero by SymPy's
    automatic simplification alone (identical terms cancel).  False proves nothing.
    It decides in a fraction of the canonical form's time the identities between a
    law and its compiled form, which differ by exactly these rewritings."""
    trig = {n for n in _dag_nodes(expr) if isinstance(n, (sympy.sin, sympy.cos))}
    rules = {}
    for node in trig:
        half = node.args[0] / 2
        if sympy.sin(half) in trig or sympy.cos(half) in trig:
            rules[node] = (2 * sympy.sin(half) * sympy.cos(half) if isinstance(node, sympy.sin)
                           else 1 - 2 * sympy.sin(half) ** 2)
    return bool(rules) and _replace(expr, rules) == 0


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
    if _zero_by_half_angles(_prepare(expr, positive)):
        return True
    try:
        _, _, (coeff, _) = _canonical(expr, positive)
    except Undefined:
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
    except Undefined:
        return sympy.nan
    coeff, factors = context.cancel(value)

    def readable(p: PolyElement) -> sympy.Expr:
        e = p.as_expr()
        return sympy.factor(e) if len(p) <= _MAX_FACTOR_TERMS else e

    value = sympy.Rational(int(coeff.numerator), int(coeff.denominator))
    value *= sympy.Mul(*(readable(f) ** e for f, e in factors.items()))
    return _replace(value, canon.back_substitution())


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

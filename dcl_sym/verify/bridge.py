"""Exact bridge from CasADi ``SX`` graphs to SymPy.

The converter :func:`sx_to_sympy` walks the instruction list of a CasADi
``Function`` (no string parsing), so every CasADi operation maps to exactly one
SymPy construction.  The exact proofs on its output are in :mod:`.prover`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import casadi
import sympy

from ..core.calculus import op_name

__all__ = ["sx_to_sympy"]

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
    inputs = list(inputs)
    function = _function_of(casadi.SX(expr), inputs)
    return _replay(function, _input_symbols(inputs, positive))


def _function_of(expr: casadi.SX, inputs: list[casadi.SX]) -> casadi.Function:
    """``Function("f", inputs, [expr])``; ValueError if an input is not a symbol."""
    for index, arg in enumerate(inputs):
        if not arg.is_valid_input():
            raise ValueError(f"input {index} ({arg}) is not purely symbolic")
    try:
        return casadi.Function("f", inputs, [expr])
    except RuntimeError as err:
        raise ValueError(f"cannot build a CasADi Function from expr and inputs: {err}") from err


def _input_symbols(
    inputs: list[casadi.SX], positive: Iterable[str]
) -> list[list[sympy.Symbol]]:
    """One SymPy symbol per nonzero of each input, with the CasADi element's name."""
    positive = {str(name) for name in positive}

    def symbol(name: str) -> sympy.Symbol:
        if name in positive:
            return sympy.Symbol(name, positive=True)
        return sympy.Symbol(name, real=True)

    return [[symbol(arg.nz[j].name()) for j in range(arg.nnz())] for arg in inputs]


def _replay(function: casadi.Function, symbols: list[list[sympy.Symbol]]) -> sympy.Matrix:
    """The output of ``function`` computed on SymPy values, instruction by instruction."""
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
        else:
            work[out[0]] = _operation(op, [work[i] for i in args])
    return result


def _operation(op: int, operands: Sequence[sympy.Basic]) -> sympy.Basic:
    """The SymPy value of the CasADi operation ``op`` on the values of its operands."""
    if op in _NUMERIC_OPS:
        return _NUMERIC_OPS[op](*(_num(value) for value in operands))
    if op in _COMPARISON_OPS:
        return _COMPARISON_OPS[op](*(_num(value) for value in operands))
    if op in _LOGIC_OPS:
        return _LOGIC_OPS[op](*(_bool(value) for value in operands))
    if op == casadi.OP_IF_ELSE_ZERO:
        condition, value = _bool(operands[0]), _num(operands[1])
        return sympy.Piecewise((value, condition), (sympy.Integer(0), True))
    raise NotImplementedError(f"CasADi operation {op_name(op)} is not supported")

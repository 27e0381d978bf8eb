"""Ball arithmetic on the toolkit's CasADi SX functions: rigorous enclosures.

:class:`BallFunction` walks a ``casadi.Function``'s instructions (the same walk as
:func:`dcl_sym.verify.stability.evaluate_exactly`, on other numbers) and evaluates each
operation on Arb balls (``flint.arb``, from python-flint): a midpoint and a radius, every
operation rounded outward, so that the ball of each output contains the value of the
function at every point of the input balls, the functions themselves (sin, tanh, ...)
included.  The operations the models use are all enclosed: + - * /, pow, sqrt, sin, cos,
tan, atan, atan2, tanh, exp, log, fabs, sign, fmin, fmax, the comparisons and the logic
of if_else.  A comparison whose balls overlap is *undecided*: its ball is [0, 1], and an
``if_else_zero`` with a condition that is neither surely true nor surely false returns
the union of its value and 0, so an ``if_else`` (CasADi's sum of two of them) encloses
both of its branches.  An operation outside this list is refused by
:class:`EnclosureError`, naming it: nothing is evaluated that is not enclosed.

Floats enter as balls of radius 0 at their binary value (a CasADi constant is a double;
the claims are about the parameters as doubles); an interval [lo, hi] as the ball that
contains both ends (:func:`interval`).  python-flint is imported when a ball is first
needed, so that ``import dcl_sym`` stays light.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca

from ..core.calculus import op_name
from ..errors import DclError

__all__ = ["PRECISION", "BallFunction", "EnclosureError", "arb_module", "box_balls",
           "interval", "upper", "lower"]

#: The working precision of the balls' midpoints [bits] (the radii track every rounding
#: error, so precision changes the width of an enclosure, never its validity).
PRECISION = 64

_INSTALL = "pip install 'python-flint==0.9.0'"


class EnclosureError(DclError, ValueError):
    """A function that ball arithmetic cannot enclose (an operation outside the list of
    :mod:`dcl_sym.verify.ball`), or python-flint missing."""


def arb_module() -> Any:
    """python-flint's module, imported on first use.

    Raises
    ------
    EnclosureError
        When python-flint is not installed (with the line that installs it).
    """
    try:
        import flint
    except ImportError as error:  # pragma: no cover - the dev install has it
        raise EnclosureError(f"ball arithmetic needs python-flint: {_INSTALL}") from error
    return flint


def interval(low: float, high: float) -> Any:
    """The ball that contains [low, high] (both ends exact doubles), low <= high."""
    if not (low <= high):
        raise EnclosureError(f"an interval needs `low` <= `high`, got [{low!r}, {high!r}]")
    arb = arb_module().arb
    return arb(low).union(arb(high))


def box_balls(box: Any) -> list[Any]:
    """The balls of a box, (n, 2) rows [lo, hi]: one :func:`interval` per row."""
    return [interval(float(lo), float(hi)) for lo, hi in box]


def upper(ball: Any) -> float:
    """A double >= every point of ``ball`` (inf for a ball that is not finite)."""
    if not ball.is_finite():
        return math.inf
    # Arb's end is itself a ball, and a double rounds to nearest: step up until proven
    value, arb = float(ball.upper()), arb_module().arb
    while not arb(value) >= ball:
        value = math.nextafter(value, math.inf)
    return value


def lower(ball: Any) -> float:
    """A double <= every point of ``ball`` (-inf for a ball that is not finite)."""
    if not ball.is_finite():
        return -math.inf
    value, arb = float(ball.lower()), arb_module().arb
    while not arb(value) <= ball:
        value = math.nextafter(value, -math.inf)
    return value


def _union(a: Any, b: Any) -> Any:
    return a.union(b)


def _least(a: Any, b: Any) -> Any:
    """The lesser of two exact balls (points)."""
    return a if a <= b else b


def _truth(flint: Any) -> tuple[Any, Any, Any]:
    """The balls of false, true and undecided ([0, 1])."""
    return flint.arb(0), flint.arb(1), flint.arb(0.5, 0.5)


def _table(flint: Any) -> dict[int, Callable[..., Any]]:
    """Operation code -> its ball function."""
    arb = flint.arb
    false, true, undecided = _truth(flint)

    def decide(surely: bool, surely_not: bool) -> Any:
        return true if surely else false if surely_not else undecided

    def nonzero(x: Any) -> bool:
        return not x.contains(0)

    def zero(x: Any) -> bool:
        return x == 0  # exact zero only

    def exact_power(v: Any, k: int) -> Any:
        return arb(0) if v == 0 else v ** k

    def integer_power(x: Any, k: int) -> Any:
        if k < 0:
            return 1 / integer_power(x, -k)  # not finite when the ball holds 0
        if k == 0 or x.is_exact():
            return x ** k if x != 0 else arb(k == 0)
        # from the ends (tighter than a product of balls; python-flint's ** is nan on a
        # ball that holds 0): x^k is monotone for odd k, and |x|^k for even k
        low, high = x.lower(), x.upper()
        if k % 2:
            return _union(exact_power(low, k), exact_power(high, k))
        least = arb(0) if x.contains(0) else fmin(fabs(low), fabs(high))
        return _union(exact_power(least, k), exact_power(fmax(-low, high), k))

    def power(x: Any, y: Any) -> Any:
        if y.is_exact() and y.is_integer():
            return integer_power(x, int(y.unique_fmpz()))
        if x > 0:
            return (y * x.log()).exp()
        raise EnclosureError(f"pow({x}, {y}): a non-integer exponent needs a base > 0")

    def increasing(name: str) -> Callable[[Any], Any]:
        # from the ends: Arb's own tanh, exp, sqrt of a wide ball bound the derivative
        # over it (tanh of [-1.7, 1.7] comes out [-29, 29], sqrt of [0.5, 1.5] holds -1.2)
        def enclose(x: Any) -> Any:
            if x.is_exact() or not x.is_finite():
                return getattr(x, name)()
            return getattr(x.lower(), name)().union(getattr(x.upper(), name)())
        return enclose

    def fmin(x: Any, y: Any) -> Any:
        if x <= y:
            return x
        if y <= x:
            return y
        return _union(_least(x.lower(), y.lower()), _least(x.upper(), y.upper()))

    def fmax(x: Any, y: Any) -> Any:
        return -fmin(-x, -y)

    def fabs(x: Any) -> Any:
        if x >= 0:
            return x
        if x <= 0:
            return -x
        return _union(arb(0), fmax(-x.lower(), x.upper()))

    def if_else_zero(c: Any, x: Any) -> Any:
        if nonzero(c):
            return x
        if zero(c):
            return arb(0)
        return _union(x, arb(0))

    return {
        ca.OP_ADD: lambda x, y: x + y, ca.OP_SUB: lambda x, y: x - y,
        ca.OP_MUL: lambda x, y: x * y, ca.OP_DIV: lambda x, y: x / y,
        ca.OP_NEG: lambda x: -x, ca.OP_SQ: lambda x: integer_power(x, 2),
        ca.OP_TWICE: lambda x: 2 * x,
        ca.OP_INV: lambda x: 1 / x, ca.OP_SQRT: increasing("sqrt"),
        ca.OP_POW: power, ca.OP_CONSTPOW: power,
        ca.OP_SIN: lambda x: x.sin(), ca.OP_COS: lambda x: x.cos(),
        ca.OP_TAN: lambda x: x.tan(), ca.OP_ATAN: increasing("atan"),
        ca.OP_ATAN2: lambda y, x: arb.atan2(y, x), ca.OP_TANH: increasing("tanh"),
        ca.OP_SINH: increasing("sinh"), ca.OP_COSH: lambda x: x.cosh(),
        ca.OP_EXP: increasing("exp"), ca.OP_LOG: increasing("log"),
        ca.OP_FABS: fabs, ca.OP_SIGN: lambda x: x.sgn(),
        ca.OP_FMIN: fmin, ca.OP_FMAX: fmax,
        ca.OP_LT: lambda x, y: decide(x < y, x >= y),
        ca.OP_LE: lambda x, y: decide(x <= y, x > y),
        ca.OP_EQ: lambda x, y: decide(x == y, not (x - y).contains(0)),
        ca.OP_NE: lambda x, y: decide(not (x - y).contains(0), x == y),
        ca.OP_NOT: lambda x: decide(zero(x), nonzero(x)),
        ca.OP_AND: lambda x, y: decide(nonzero(x) and nonzero(y), zero(x) or zero(y)),
        ca.OP_OR: lambda x, y: decide(nonzero(x) or nonzero(y), zero(x) and zero(y)),
        ca.OP_IF_ELSE_ZERO: if_else_zero,
    }


#: The kinds of compiled instructions (:func:`_compile`).
_UNARY, _BINARY, _INPUT, _OUTPUT, _CONST, _BRANCH, _MERGE, _JUMP = range(8)
#: The operations whose value may jump: counted where the balls leave them undecided.
_JUMPS = (ca.OP_IF_ELSE_ZERO, ca.OP_SIGN)


def _compile(function: ca.Function, table: dict[int, Callable[..., Any]],
             constant: Callable[[float], Any], what: str = "ball arithmetic") -> list[tuple]:
    """The instructions as (kind, output slot, payload, inputs), the payload of an
    operation its function in ``table`` and that of a constant ``constant(value)``, with
    CasADi's if_else (the sum if_else_zero(c, a) + if_else_zero(not c, b)) found and
    marked, so that an undecided c gives the union of a and b rather than that of a + 0,
    0 + b and a + b.

    Raises
    ------
    EnclosureError
        At the first operation that is not enclosed (``what`` names the arithmetic).
    """
    code: list[tuple] = []
    written: dict[int, int] = {}  # work slot -> the instruction that last wrote it
    negation: dict[int, int] = {}  # NOT instruction -> the one it negates
    condition: dict[int, int] = {}  # if_else_zero instruction -> its condition's
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        i, o = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            code.append((_INPUT, o[0], i[0], i[1]))
        elif op == ca.OP_OUTPUT:
            code.append((_OUTPUT, i[0], o[0], o[1]))
            continue
        elif op == ca.OP_CONST:
            code.append((_CONST, o[0], constant(function.instruction_constant(k)), None))
        elif op not in table:
            raise EnclosureError(
                f"`{function.name()}` uses {op_name(op)}, which {what} does not enclose "
                "here; rewrite the expression with the enclosed operations (see "
                "dcl_sym.verify.ball)")
        else:
            sources = [written.get(j) for j in i]
            if op == ca.OP_NOT:
                negation[k] = sources[0]
            elif op == ca.OP_IF_ELSE_ZERO:
                condition[k] = sources[0]
            elif op == ca.OP_ADD and all(j in condition for j in sources):
                first, second = (condition[j] for j in sources)
                if negation.get(first) == second or negation.get(second) == first:
                    for j in sources:  # the branches keep their values for the merge
                        _, slot, _, args = code[j]
                        code[j] = (_BRANCH, slot, j, args)
                    code.append((_MERGE, o[0], sources[0], (sources[1], *i)))
                    written[o[0]] = k
                    continue
            kind = _JUMP if op in _JUMPS else _UNARY if len(i) == 1 else _BINARY
            code.append((kind, o[0], table[op], tuple(i)))
        written[o[0]] = k
    return code


class BallFunction:
    """A ``casadi.Function`` (SX) evaluated in ball arithmetic.

    Parameters
    ----------
    function : casadi.Function
        An SX function; every operation in it must be one of those enclosed (see the
        module doc).
    precision : int, optional
        Working precision [bits], >= 16 (default :data:`PRECISION`).

    Raises
    ------
    EnclosureError
        When the function holds an operation that is not enclosed (named), before
        anything is evaluated.
    """

    def __init__(self, function: ca.Function, precision: int = PRECISION) -> None:
        if not function.is_a("SXFunction"):
            raise EnclosureError(f"`{function.name()}` must be an SX function to be "
                                 "evaluated in balls, got an MX function (expand it)")
        if isinstance(precision, bool) or not isinstance(precision, int) or precision < 16:
            raise EnclosureError(f"`precision` must be an integer >= 16 bits, got "
                                 f"{precision!r}")
        self.function, self.precision = function, precision
        flint = arb_module()
        self._code = _compile(function, _table(flint), flint.arb)
        self._if_else_zero = _table(flint)[ca.OP_IF_ELSE_ZERO]
        self._sizes = [function.nnz_in(k) for k in range(function.n_in())]
        self._rows = [function.sparsity_out(k).get_triplet() for k in range(function.n_out())]

    def __call__(self, *inputs: Sequence) -> list[list[Any]]:
        """The output balls of :meth:`evaluate`."""
        return self.evaluate(*inputs)[0]

    def evaluate(self, *inputs: Sequence) -> tuple[list[list[Any]], int]:
        """Enclose the outputs at the given input balls, and count the jumps.

        Parameters
        ----------
        *inputs : sequences of arb, float or int
            One flat sequence per input of the function, its nonzeros column-major;
            a float is the ball of radius 0 at its binary value.

        Returns
        -------
        list of lists of arb
            One flat list per output, column-major (structural zeros are exact 0).
        int
            The operations that may jump inside the input balls: an if_else whose
            condition is undecided, a sign of a ball that holds 0 (none: the function
            is continuous on the balls, as far as its operations go).
        """
        flint = arb_module()
        if len(inputs) != len(self._sizes):
            raise EnclosureError(f"`{self.function.name()}` takes {len(self._sizes)} "
                                 f"inputs, got {len(inputs)}")
        args = []
        for k, values in enumerate(inputs):
            balls = [v if isinstance(v, flint.arb) else flint.arb(v) for v in values]
            if len(balls) != self._sizes[k]:
                raise EnclosureError(f"input {k} of `{self.function.name()}` takes "
                                     f"{self._sizes[k]} values, got {len(balls)}")
            args.append(balls)
        f = self.function
        outputs = [[flint.arb(0)] * f.numel_out(k) for k in range(f.n_out())]
        work: list[Any] = [None] * f.sz_w()
        branches: dict[int, tuple[bool, Any]] = {}
        if_else_zero, jumps = self._if_else_zero, 0
        saved = flint.ctx.prec
        flint.ctx.prec = self.precision
        try:
            for kind, a, b, c in self._code:
                if kind == _BINARY:
                    work[a] = b(work[c[0]], work[c[1]])
                elif kind == _UNARY:
                    work[a] = b(work[c[0]])
                elif kind == _INPUT:
                    work[a] = args[b][c]
                elif kind == _CONST:
                    work[a] = b
                elif kind == _BRANCH:  # if_else_zero(c, x) that an if_else merges
                    cond, value = work[c[0]], work[c[1]]
                    branches[b] = cond.contains(0) and not cond == 0, value
                    jumps += branches[b][0]
                    work[a] = if_else_zero(cond, value)
                elif kind == _JUMP:  # if_else_zero(c, x) or sign(x): undecided at c, x = 0
                    decider = work[c[0]]
                    jumps += decider.contains(0) and not decider == 0
                    work[a] = b(*(work[j] for j in c))
                elif kind == _MERGE:  # if_else: the union of both branches if undecided
                    (open_1, x_1), (open_2, x_2) = branches[b], branches[c[0]]
                    work[a] = x_1.union(x_2) if open_1 and open_2 else work[c[1]] + work[c[2]]
                else:
                    rows, cols = self._rows[b][0][c], self._rows[b][1][c]
                    outputs[b][rows + cols * f.size1_out(b)] = work[a]
        finally:
            flint.ctx.prec = saved
        return outputs, jumps

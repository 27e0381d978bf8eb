"""The controller step as straight-line C: :func:`program` walks the SX instruction
list of a step and prints one C statement per instruction, with literals and math
functions of the chosen precision (CasADi's own code generator keeps double literals
and calls ``sin``/``cos`` in a float build).

The instructions are split three ways:

- *hoisted*: depend on the parameters p only; computed once by ``*_init`` into the
  caller-owned config struct (``h[]``);
- *body*: depend on the measurement, the reference, the controller state and dt;
- *tail*: depend on the controller state the torque is computed with (``xc_used``);
  evaluated once per call, and a second time only while the output saturates.

Values crossing from one part to a later one go through ``h[]`` (hoisted) and ``b[]``
(body).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...core.calculus import op_name
from .layout import StepLayout

__all__ = ["Program", "literal", "math_function", "program", "scalar_function_body"]

_HOIST, _BODY, _TAIL = 1, 2, 4


def literal(value: float, ctype: str) -> str:
    """``value`` as a C literal of ``ctype`` (``float``: with the ``f`` suffix), in
    parentheses when negative."""
    if not math.isfinite(value):
        raise ValueError(f"a constant of the controller is not finite: {value}")
    if ctype == "float":
        text = str(np.float32(value))
        if not math.isfinite(float(np.float32(value))):
            raise ValueError(f"the constant {value!r} overflows float")
    else:
        text = repr(float(value))
    if not any(c in text for c in ".en"):
        text += ".0"
    text += "f" if ctype == "float" else ""
    return f"({text})" if text.startswith("-") else text


def math_function(name: str, ctype: str) -> str:
    """The libm function ``name`` of ``ctype`` (``sinf`` for float)."""
    return name + ("f" if ctype == "float" else "")


def _power_of_two(value: float | None) -> bool:
    return value is not None and value != 0 and math.isfinite(value) and \
        math.frexp(abs(value))[0] == 0.5


#: Kernels used instead of newlib's: in float, for sinf, cosf and tanhf, whose
#: large-argument reduction (never reached here: arguments are reduced headings and
#: bounded sliding variables) would take more than 3 kB of flash, minimax polynomials of
#: the Cephes library (S. L. Moshier, sinf.c, cosf.c, expf.c) after a Cody-Waite
#: reduction, and tanh from exp; in double, for tanh, whose newlib form pulls expm1 and
#: errno (1 kB of .data), Cephes' tanh.c and exp.c.  ``tests/codegen/test_firmware.py``
#: measures their errors against libm.  Their C is ``templates/kernel_<name>.c.in``,
#: emitted in this order; per C type, the kernels a math function needs.
_KERNELS = {"float": ("sin_cos", "sin", "cos", "exp", "tanh"),
            "double": ("exp_f64", "tanh_f64")}
_NEEDS = {"float": {"sin": ("sin_cos", "sin"), "cos": ("sin_cos", "cos"),
                    "tanh": ("exp", "tanh")},
          "double": {"tanh": ("exp_f64", "tanh_f64")}}


#: CasADi operation -> C expression of its operands (a, b) for a math-name function m.
_C_OPS = {
    ca.OP_ADD: lambda a, b, m: f"{a} + {b}",
    ca.OP_SUB: lambda a, b, m: f"{a} - {b}",
    ca.OP_MUL: lambda a, b, m: f"{a} * {b}",
    ca.OP_DIV: lambda a, b, m: f"{a} / {b}",
    ca.OP_NEG: lambda a, b, m: f"-{a}",
    ca.OP_SQ: lambda a, b, m: f"{a} * {a}",
    ca.OP_TWICE: lambda a, b, m: f"{a} + {a}",
    ca.OP_INV: lambda a, b, m: f"{m('1')} / {a}",
    ca.OP_SQRT: lambda a, b, m: f"{m('sqrt')}({a})",
    ca.OP_EXP: lambda a, b, m: f"{m('exp')}({a})",
    ca.OP_LOG: lambda a, b, m: f"{m('log')}({a})",
    ca.OP_POW: lambda a, b, m: f"{m('pow')}({a}, {b})",
    ca.OP_CONSTPOW: lambda a, b, m: f"{m('pow')}({a}, {b})",
    ca.OP_SIN: lambda a, b, m: f"{m('sin')}({a})",
    ca.OP_COS: lambda a, b, m: f"{m('cos')}({a})",
    ca.OP_TAN: lambda a, b, m: f"{m('tan')}({a})",
    ca.OP_ATAN: lambda a, b, m: f"{m('atan')}({a})",
    ca.OP_ATAN2: lambda a, b, m: f"{m('atan2')}({a}, {b})",
    ca.OP_TANH: lambda a, b, m: f"{m('tanh')}({a})",
    ca.OP_FABS: lambda a, b, m: f"{m('fabs')}({a})",
    ca.OP_FMIN: lambda a, b, m: f"{m('fmin')}({a}, {b})",
    ca.OP_FMAX: lambda a, b, m: f"{m('fmax')}({a}, {b})",
    # CasADi's sign: -1, 1, or x itself for +-0 and NaN
    ca.OP_SIGN: lambda a, b, m: (f"({a} < {m('0')} ? -{m('1')} : "
                                 f"({a} > {m('0')} ? {m('1')} : {a}))"),
    ca.OP_LT: lambda a, b, m: f"({a} < {b} ? {m('1')} : {m('0')})",
    ca.OP_LE: lambda a, b, m: f"({a} <= {b} ? {m('1')} : {m('0')})",
    ca.OP_IF_ELSE_ZERO: lambda a, b, m: f"({a} != {m('0')} ? {b} : {m('0')})",
    ca.OP_EQ: lambda a, b, m: f"({a} == {b} ? {m('1')} : {m('0')})",
    ca.OP_NE: lambda a, b, m: f"({a} != {b} ? {m('1')} : {m('0')})",
    ca.OP_NOT: lambda a, b, m: f"({a} == {m('0')} ? {m('1')} : {m('0')})",
    ca.OP_AND: lambda a, b, m: f"({a} != {m('0')} && {b} != {m('0')} ? {m('1')} : {m('0')})",
    ca.OP_OR: lambda a, b, m: f"({a} != {m('0')} || {b} != {m('0')} ? {m('1')} : {m('0')})",
}


def _split_function(layout: StepLayout) -> ca.Function:
    """(q, nu, ref, xc, p, dt, xc_used) -> (xc_adv, tau, *extras): the state advanced
    over dt, and the outputs of the step computed with the state xc_used."""
    f = layout.step
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    xc_used = ca.SX.sym("xc_used", f.sparsity_in(3))
    advanced = f(*ins)[1]
    used = f(*ins[:3], xc_used, ins[4], 0)
    names_out = ["xc_adv"] + [f.name_out(i) for i in range(f.n_out()) if i != 1]
    return ca.Function(f"{f.name()}_split", [*ins, xc_used],
                       ca.cse([advanced, used[0], *used[2:]]),
                       [*(f.name_in(i) for i in range(f.n_in())), "xc_used"], names_out)


@dataclass(frozen=True)
class Program:
    """The C pieces of one precision: the statements of init (hoisted), body and tail,
    the sizes of ``h[]`` and ``b[]``, and the float kernels the statements call."""

    init: list[str]
    body: list[str]
    tail: list[str]
    n_hoisted: int
    n_body: int
    kernels: tuple[str, ...]


@dataclass
class _Walk:
    """The split function's instructions, classified: per instruction its class (0 for
    a constant), its C expression (operands as ``@<instruction>``) and operands; the
    outputs as (output, nonzero, instruction)."""

    cls: dict[int, int]
    code: dict[int, str]
    operands: dict[int, list[int]]
    outputs: list[tuple[int, int, int]]


#: The split step's inputs: (C name, class); ``dt`` is a scalar, the others arrays.
_STEP_INPUTS = (("q", _BODY), ("nu", _BODY), ("ref", _BODY), ("xc", _BODY), ("p", _HOIST),
                ("dt", _BODY), ("xu", _TAIL))


def _walk(f: ca.Function, ctype: str, m, inputs: Sequence[tuple[str, int]]) -> _Walk:
    """Classify and translate every instruction of ``f`` (math names through ``m``;
    input i is the C array ``inputs[i][0]`` of class ``inputs[i][1]``, a scalar if it
    has one entry)."""
    walk = _Walk({}, {}, {}, [])
    cls, code, operands = walk.cls, walk.code, walk.operands
    slot: dict[int, int] = {}  # work slot -> defining instruction
    constants: dict[int, float] = {}
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            walk.outputs.append((outs[0], outs[1], slot[ins[0]]))
            continue
        if op == ca.OP_INPUT:
            array, cls[k] = inputs[ins[0]]
            code[k] = array if f.numel_in(ins[0]) == 1 else f"{array}[{ins[1]}]"
        elif op == ca.OP_CONST:
            cls[k], constants[k] = 0, f.instruction_constant(k)
            code[k] = literal(constants[k], ctype)
        elif op == ca.OP_DIV and _power_of_two(constants.get(slot[ins[1]])):
            # x / 2^n as x * 2^-n: the same value, without a division
            a = slot[ins[0]]
            cls[k], operands[k] = cls[a] or _HOIST, [a]
            code[k] = f"@{a} * {literal(1 / constants[slot[ins[1]]], ctype)}"
        elif op in _C_OPS:
            args = [slot[i] for i in ins]
            cls[k] = max((cls[a] for a in args), default=0) or _HOIST
            operands[k] = args
            refs = [f"@{a}" for a in args] + [""]
            code[k] = _C_OPS[op](refs[0], refs[1], m)
        else:
            raise NotImplementedError(f"CasADi operation {op_name(op)} has no C emitter")
        slot[outs[0]] = k
    return walk


def _crossing(walk: _Walk) -> dict[int, dict[int, int]]:
    """The values crossing a boundary: hoisted -> config h[], body -> b[] (instruction
    -> index)."""
    cls = walk.cls
    crossing: dict[int, dict[int, int]] = {_HOIST: {}, _BODY: {}}
    for k, args in walk.operands.items():
        for a in args:
            if 0 < cls[a] < cls[k]:
                crossing[cls[a]].setdefault(a, len(crossing[cls[a]]))
    for _, _, a in walk.outputs:
        if cls[a] in crossing and cls[a] != _BODY:
            crossing[cls[a]].setdefault(a, len(crossing[cls[a]]))
    for o, _, a in walk.outputs:
        if o > 0 and cls[a] == _BODY:
            crossing[_BODY].setdefault(a, len(crossing[_BODY]))
    return crossing


def program(layout: StepLayout, name: str, ctype: str) -> Program:
    """The C statements of ``layout``'s step in ``ctype``, its kernels prefixed by
    ``name`` (see the module doc)."""
    f = _split_function(layout)
    numbers = {"0": literal(0.0, ctype), "1": literal(1.0, ctype)}
    used: set[str] = set()

    def m(fn: str) -> str:
        if fn in numbers:
            return numbers[fn]
        if fn in _NEEDS[ctype]:
            used.add(fn)
            return f"{name}_{fn}"
        return math_function(fn, ctype)

    walk = _walk(f, ctype, m, _STEP_INPUTS)
    cls, crossing = walk.cls, _crossing(walk)

    def ref(a: int, where: int) -> str:
        if cls[a] == 0:
            return walk.code[a]
        if cls[a] == where:
            return f"w{a}"
        return f"h[{crossing[_HOIST][a]}]" if cls[a] == _HOIST else f"b[{crossing[_BODY][a]}]"

    def render(k: int, where: int) -> str:
        text = walk.code[k]
        for a in sorted(set(walk.operands.get(k, ())), reverse=True):
            text = text.replace(f"@{a}", ref(a, where))
        return f"  const {ctype} w{k} = {text};"

    sections: dict[int, list[str]] = {_HOIST: [], _BODY: [], _TAIL: []}
    for k in sorted(cls):
        if cls[k]:
            sections[cls[k]].append(render(k, cls[k]))
    sections[_HOIST] += [f"  h[{j}] = w{a};" for a, j in crossing[_HOIST].items()]
    sections[_BODY] += [f"  b[{j}] = w{a};" for a, j in crossing[_BODY].items()]
    sections[_BODY] += [f"  xc_adv[{nz}] = {ref(a, _BODY)};"
                        for o, nz, a in walk.outputs if o == 0]
    names = [f.name_out(i) for i in range(f.n_out())]
    sections[_TAIL] += [f"  law->{names[o]}[{nz}] = {ref(a, _TAIL)};"
                        for o, nz, a in walk.outputs if o > 0]
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense():
            raise ValueError(f"output `{names[i]}` of the step must be dense")
    wanted = {k for u in used for k in _NEEDS[ctype][u]}
    return Program(sections[_HOIST], sections[_BODY], sections[_TAIL],
                   len(crossing[_HOIST]), len(crossing[_BODY]),
                   tuple(k for k in _KERNELS[ctype] if k in wanted))


def scalar_function_body(f: ca.Function, ctype: str) -> list[str]:
    """The statements of a C function computing the one scalar output of ``f`` from its
    inputs, C arrays named as ``f``'s inputs (a helper printed from its symbolic
    definition), ending in ``return``.  Libm functions of ``ctype`` only."""
    if f.n_out() != 1 or f.numel_out(0) != 1:
        raise ValueError(f"`{f.name()}` must have one scalar output to be printed as a "
                         f"C function, got {f.n_out()} outputs")
    numbers = {"0": literal(0.0, ctype), "1": literal(1.0, ctype)}
    inputs = [(f.name_in(i), _BODY) for i in range(f.n_in())]
    walk = _walk(f, ctype, lambda fn: numbers.get(fn) or math_function(fn, ctype), inputs)

    def ref(a: int) -> str:
        return walk.code[a] if walk.cls[a] == 0 else f"w{a}"

    lines = []
    for k in sorted(walk.cls):
        if walk.cls[k]:
            text = walk.code[k]
            for a in sorted(set(walk.operands.get(k, ())), reverse=True):
                text = text.replace(f"@{a}", ref(a))
            lines.append(f"  const {ctype} w{k} = {text};")
    (_, _, result), = walk.outputs
    return [*lines, f"  return {ref(result)};"]

"""Firmware-grade controller C (``generated/firmware/``): the controller step alone,
in ``float`` (``dcl_controller_f32``) and ``double`` (``dcl_controller_f64``).

The C is written here, not by CasADi's code generator (whose float build keeps double
literals and calls ``sin``/``cos``): :func:`emit_step` walks the SX instruction list of a
controller step and prints straight-line C with literals and math functions of the
chosen precision.  The instructions are split three ways:

- *hoisted*: depend on the parameters p only; computed once by ``*_init`` into the
  caller-owned config struct;
- *body*: depend on the measurement, the reference, the controller state and dt;
- *tail*: depend on the controller state the torque is computed with (``xc_used``);
  evaluated once per call, and a second time only while the output saturates.

Around any controller step with the project's signature
``(q, nu, ref, xc, p, dt) -> (tau, xc_new, *extras)`` (:class:`StepLayout` names the
integrators to protect and the heading period), the generic wrapper adds:

- input guards and a status code (:data:`STATUS`); on any error the torque is zero
  (the motors coast) and the state is left unchanged;
- heading on any branch: theta_e = theta_r - theta is kept continuous in the state
  (seeded with the principal value at the first call, then advanced by the principal
  value of its increment), and the step sees theta reduced to (-pi, pi] and theta_e
  reduced by the step's own period, so no trig argument grows with the turns made;
- per-wheel torque limits with conditional integration (anti-windup): when the torque
  computed with the advanced state exceeds a limit, the torque is recomputed with the
  protected integrators held, and the hold is kept if it lowers the excess over the
  limits.  With infinite limits (the default) nothing changes, bit for bit.  A law
  without integrators has no such path (its torque is just saturated), and a static law
  (no controller state) no state arrays at all: C99 has no empty array.

:class:`FirmwareController` compiles the firmware C for the host and steps it from
Python through ``ctypes``.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from ...controllers import CONTROLLERS, Controller
from ...controllers.closed_loop import REF_NAMES, controller_step_function
from ...core.calculus import op_name
from ...fileio import atomic_write_text
from ...version import __version__

__all__ = [
    "PRECISIONS",
    "STATUS",
    "DT_MAX",
    "HEADING_MAX",
    "TARGETS",
    "FIGURES_PATH",
    "Status",
    "StepLayout",
    "FirmwareSource",
    "controller_layout",
    "paper_layout",
    "emit_step",
    "firmware_sources",
    "write_firmware",
]

#: Precision tag -> C type.
PRECISIONS = {"f32": "float", "f64": "double"}
#: Default largest accepted sample time [s].
DT_MAX = 0.05
#: Largest accepted |theta|, |theta_r| and |theta_e| [rad] (about 15,900 turns).
HEADING_MAX = 1.0e5
#: Targets of the f32 step (issue 7): instructions per call, .text [B], stack [B].
TARGETS = {"instructions_per_call": 1500, "text_bytes": 4096, "stack_bytes": 512}
#: Status codes of ``*_init`` and ``*_step``: name -> (value, meaning).
STATUS = {
    "OK": (0, "success"),
    "NULL_POINTER": (1, "a pointer argument is NULL"),
    "INVALID_PARAMETER": (2, "a parameter, limit or dt_max is invalid, or the config was "
                             "not set by a successful init"),
    "NON_FINITE_INPUT": (3, "an input (q, nu, ref or dt) is NaN or infinite"),
    "DT_OUT_OF_RANGE": (4, "dt < 0 or dt > dt_max"),
    "HEADING_OUT_OF_RANGE": (5, "|theta|, |theta_r| or the tracked |theta_e| exceeds "
                                f"{HEADING_MAX:g} rad"),
    "NUMERICAL_ERROR": (6, "the law produced a non-finite value from valid inputs"),
}


class Status(IntEnum):
    """The status codes of the firmware step (:data:`STATUS`)."""

    OK = 0
    NULL_POINTER = 1
    INVALID_PARAMETER = 2
    NON_FINITE_INPUT = 3
    DT_OUT_OF_RANGE = 4
    HEADING_OUT_OF_RANGE = 5
    NUMERICAL_ERROR = 6


_TAG = 0x44434C31  # "DCL1": set in a config by a successful init

#: Units and documented ranges of the step's inputs (the ranges the step accepts; inputs
#: are guarded to be finite, dt and headings also to their ranges).
_UNITS = {
    "x": "m", "y": "m", "theta": "rad", "v": "m/s", "omega": "rad/s",
    "x_r": "m", "y_r": "m", "theta_r": "rad", "v_r": "m/s", "omega_r": "rad/s",
    "v_r_dot": "m/s^2", "omega_r_dot": "rad/s^2", "v_r_ddot": "m/s^3",
    "omega_r_ddot": "rad/s^4", "int_e_v": "m", "int_e_omega": "rad",
    "tau_hat_l": "N m", "tau_hat_r": "N m", "m": "kg", "I": "kg m^2", "R": "m", "r": "m",
    "d": "m", "dt": "s",
}
_UNITS["omega_r_ddot"] = "rad/s^3"
_RANGE_FINITE = "finite"
_RANGE_HEADING = f"any branch, |value| <= {HEADING_MAX:g}"


@dataclass(frozen=True)
class StepLayout:
    """What the generic firmware wrapper needs to know about a controller step.

    Parameters
    ----------
    step : casadi.Function
        ``(q, nu, ref, xc, p, dt) -> (tau, xc_new, *extras)``: q (3) the posture
        [m, m, rad], nu (2), ref (reference sample, ``ref[2]`` = theta_r), xc the
        controller state, p the parameters, dt [s]; tau (2) the wheel torques [N m]
        computed with xc_new = xc advanced over dt (with dt = 0, xc_new = xc).
    state_names : tuple of str
        Names of the entries of xc.
    integrators : tuple of str
        Entries of xc held while the torque saturates (anti-windup).
    heading_period_turns : int or None
        The step is periodic in theta_e = theta_r - theta with this period in turns
        (2 for a law in theta_e/2, 1 for one in theta_e); None: not periodic, the step
        sees the continuous theta_e.
    param_names : tuple of str
        Names of the entries of p.
    positive : frozenset of str
        Parameters that must be > 0 (the rest must be finite).
    ref_names : tuple of str
        Names of the entries of ref.
    """

    step: ca.Function
    state_names: tuple[str, ...]
    integrators: tuple[str, ...]
    heading_period_turns: int | None
    param_names: tuple[str, ...]
    positive: frozenset[str]
    ref_names: tuple[str, ...]

    def __post_init__(self) -> None:
        expected = ("q", "nu", "ref", "xc", "p", "dt")
        names = tuple(self.step.name_in(i) for i in range(self.step.n_in()))
        if names != expected:
            raise ValueError(f"`step` must take the inputs {expected}, got {names}")
        outs = tuple(self.step.name_out(i) for i in range(self.step.n_out()))
        if outs[:2] != ("tau", "xc_new"):
            raise ValueError(f"`step` must return (tau, xc_new, ...), got {outs}")
        sizes = {"q": 3, "nu": 2, "ref": len(self.ref_names), "xc": len(self.state_names),
                 "p": len(self.param_names), "dt": 1}
        for i, name in enumerate(expected):
            if self.step.numel_in(i) != sizes[name]:
                raise ValueError(f"`step` input `{name}` must have {sizes[name]} entries, "
                                 f"got {self.step.numel_in(i)}")
        unknown = set(self.integrators) - set(self.state_names)
        if unknown:
            raise ValueError(f"`integrators` must be entries of `state_names`, got "
                             f"{sorted(unknown)}")
        turns = self.heading_period_turns
        if turns is not None and (isinstance(turns, bool) or not isinstance(turns, int)
                                  or turns < 1):
            raise ValueError(f"`heading_period_turns` must be an integer >= 1 or None, "
                             f"got {turns!r}")

    @property
    def extras(self) -> tuple[tuple[str, int], ...]:
        """(name, size) of the step's outputs after tau and xc_new."""
        return tuple((self.step.name_out(i), self.step.numel_out(i))
                     for i in range(2, self.step.n_out()))


@cache
def controller_layout(controller: Controller) -> StepLayout:
    """The firmware layout of any controller, from its descriptor: its step
    (:func:`dcl_sym.closed_loop.controller_step_function`, named by its
    ``firmware_name``), its state and integrators, the period of its law in theta_e
    and the parameters that must be > 0 (the robot's m, I, R, r and its positive
    gains)."""
    turns = controller.heading_period / (2 * math.pi)
    return StepLayout(
        step=controller_step_function(controller, controller.firmware_name),
        state_names=controller.state_names,
        integrators=controller.integrators,
        heading_period_turns=round(turns) if abs(turns - round(turns)) < 1e-12 else None,
        param_names=controller.param_names,
        positive=frozenset({"m", "I", "R", "r"}) | controller.positive_gains,
        ref_names=REF_NAMES,
    )


def paper_layout() -> StepLayout:
    """The paper's controller with the toolkit's derived laws: the integral of e_nu and
    the disturbance estimate are protected; the law is 4 pi periodic in theta_e (it uses
    theta_e/2, eq. (9))."""
    return controller_layout(CONTROLLERS["paper"])


# --------------------------------------------------------------------------------------------
# The split function and its C
# --------------------------------------------------------------------------------------------

_HOIST, _BODY, _TAIL = 1, 2, 4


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


def _literal(value: float, ctype: str) -> str:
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


def _power_of_two(value: float | None) -> bool:
    return value is not None and value != 0 and math.isfinite(value) and \
        math.frexp(abs(value))[0] == 0.5


def _math(name: str, ctype: str) -> str:
    return name + ("f" if ctype == "float" else "")


#: Single-precision kernels used instead of newlib's sinf, cosf and tanhf, whose
#: large-argument reduction (never reached here: arguments are reduced headings and
#: bounded sliding variables) would take more than 3 kB of flash.  Minimax polynomials of
#: the Cephes library (S. L. Moshier, sinf.c, cosf.c, expf.c) after a Cody-Waite
#: reduction, and tanh from exp; ``tests/test_firmware.py`` measures their errors
#: against double.
_F32_KERNELS = {
    "sin_cos": """\
/* sin(x) (cos_wanted = 0) or cos(x) (1), |x| <= 8192: x = j pi/2 + r, |r| <= pi/4. */
static float @_sin_cos(float x, unsigned cos_wanted) {
  const float k = x * 0.636619772f;
  const long j = (long)(k + (k >= 0.0f ? 0.5f : -0.5f));
  const float fj = (float)j;
  const float r = ((x - fj * 1.5703125f) - fj * 4.83751297e-4f) - fj * 7.54978995e-8f;
  const float z = r * r;
  const float s = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * r
      + r;
  const float c = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z
      + 4.166664568298827e-2f) * z * z - 0.5f * z + 1.0f;
  const unsigned long quadrant = (unsigned long)j + cos_wanted;
  const float v = (quadrant & 1u) ? c : s;
  return (quadrant & 2u) ? -v : v;
}
""",
    "sin": """\
static float @_sin(float x) { return @_sin_cos(x, 0u); }
""",
    "cos": """\
static float @_cos(float x) { return @_sin_cos(x, 1u); }
""",
    "exp": """\
/* exp(x), 0 <= x <= 18: x = n ln 2 + r, exp(r) by a polynomial, 2^n from its bits. */
static float @_exp(float x) {
  const long n = (long)(x * 1.44269504f + 0.5f);
  const float fn = (float)n;
  const float r = (x - fn * 0.693359375f) + fn * 2.12194440e-4f;
  union { float f; uint32_t u; } scale;
  scale.u = (uint32_t)(n + 127) << 23;
  return ((((((1.9875691500e-4f * r + 1.3981999507e-3f) * r + 8.3334519073e-3f) * r
      + 4.1665795894e-2f) * r + 1.6666665459e-1f) * r + 5.0000001201e-1f) * (r * r) + r
      + 1.0f) * scale.f;
}
""",
    "tanh": """\
/* tanh(x) = sign(x) (1 - 2 / (exp(2|x|) + 1)) up to |x| = 9, +-1 beyond (where tanh
 * rounds to +-1 in float): absolute error below 2e-7 (the law needs tanh absolutely,
 * as sigma1 tanh(kappa S)). */
static float @_tanh(float x) {
  const float a = fabsf(x);
  const float t = a > 9.0f ? 1.0f : 1.0f - 2.0f / (@_exp(a + a) + 1.0f);
  return x < 0.0f ? -t : t;
}
""",
}
#: Kernels each kernel needs, emitted before it.
_F32_NEEDS = {"sin": ("sin_cos",), "cos": ("sin_cos",), "tanh": ("exp",)}


def _kernels(used: set[str], name: str) -> list[str]:
    """The single-precision kernels among ``used`` math names, with what they need."""
    wanted = {k for u in used for k in (*_F32_NEEDS.get(u, ()), u) if u in _F32_NEEDS}
    return [_F32_KERNELS[k].replace("@", name) for k in _F32_KERNELS if k in wanted]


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


@dataclass(frozen=True)
class _Program:
    """The C pieces of one precision: hoisted code (init), body, tail, and the sizes."""

    init: list[str]
    body: list[str]
    tail: list[str]
    n_hoisted: int
    n_body: int
    kernels: list[str]


def _program(layout: StepLayout, name: str, ctype: str) -> _Program:
    """Walk the split function's instructions and print its C (see the module doc)."""
    f = _split_function(layout)
    numbers = {"0": _literal(0.0, ctype), "1": _literal(1.0, ctype)}
    used: set[str] = set()

    def m(fn: str) -> str:
        if fn in numbers:
            return numbers[fn]
        if ctype == "float" and fn in _F32_NEEDS:
            used.add(fn)
            return f"{name}_{fn}"
        return _math(fn, ctype)

    kinds = {0: _BODY, 1: _BODY, 2: _BODY, 3: _BODY, 4: _HOIST, 5: _BODY, 6: _TAIL}
    input_arrays = {0: "q", 1: "nu", 2: "ref", 3: "xc", 4: "p", 5: "dt", 6: "xu"}
    slot: dict[int, int] = {}  # work slot -> defining instruction
    cls: dict[int, int] = {}  # instruction -> class (0 for a constant)
    code: dict[int, str] = {}  # instruction -> C expression (operands by instruction id)
    operands: dict[int, list[int]] = {}
    constants: dict[int, float] = {}
    outputs: list[tuple[int, int, int]] = []  # (output, nz, instruction or -1 for zero)
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            outputs.append((outs[0], outs[1], slot[ins[0]]))
            continue
        if op == ca.OP_INPUT:
            cls[k] = kinds[ins[0]]
            array = input_arrays[ins[0]]
            code[k] = array if array == "dt" else f"{array}[{ins[1]}]"
        elif op == ca.OP_CONST:
            cls[k], constants[k] = 0, f.instruction_constant(k)
            code[k] = _literal(constants[k], ctype)
        elif op == ca.OP_DIV and _power_of_two(constants.get(slot[ins[1]])):
            # x / 2^n as x * 2^-n: the same value, without a division
            a = slot[ins[0]]
            cls[k], operands[k] = cls[a] or _HOIST, [a]
            code[k] = f"@{a} * {_literal(1 / constants[slot[ins[1]]], ctype)}"
        elif op in _C_OPS:
            args = [slot[i] for i in ins]
            cls[k] = max((cls[a] for a in args), default=0) or _HOIST
            operands[k] = args
            refs = [f"@{a}" for a in args] + [""]
            code[k] = _C_OPS[op](refs[0], refs[1], m)
        else:
            raise NotImplementedError(f"CasADi operation {op_name(op)} has no C emitter")
        slot[outs[0]] = k
    # values crossing a boundary: hoisted -> config h[], body -> b[]
    crossing = {_HOIST: {}, _BODY: {}}
    for k, args in operands.items():
        for a in args:
            if 0 < cls[a] < cls[k]:
                crossing[cls[a]].setdefault(a, len(crossing[cls[a]]))
    for _, _, a in outputs:
        if cls[a] in crossing and cls[a] != _BODY:
            crossing[cls[a]].setdefault(a, len(crossing[cls[a]]))
    tail_outputs = [o for o in outputs if o[0] > 0]
    for _, _, a in tail_outputs:
        if cls[a] == _BODY:
            crossing[_BODY].setdefault(a, len(crossing[_BODY]))

    def ref(a: int, where: int) -> str:
        if cls[a] == 0:
            return code[a]
        if cls[a] == where:
            return f"w{a}"
        return f"h[{crossing[_HOIST][a]}]" if cls[a] == _HOIST else f"b[{crossing[_BODY][a]}]"

    def render(k: int, where: int) -> str:
        text = code[k]
        for a in sorted(set(operands.get(k, ())), reverse=True):
            text = text.replace(f"@{a}", ref(a, where))
        return f"  const {ctype} w{k} = {text};"

    sections = {_HOIST: [], _BODY: [], _TAIL: []}
    for k in sorted(cls):
        if cls[k]:
            sections[cls[k]].append(render(k, cls[k]))
    sections[_HOIST] += [f"  h[{j}] = w{a};" for a, j in crossing[_HOIST].items()]
    sections[_BODY] += [f"  b[{j}] = w{a};" for a, j in crossing[_BODY].items()]
    sections[_BODY] += [f"  xc_adv[{nz}] = {ref(a, _BODY)};" for o, nz, a in outputs if o == 0]
    names = [f.name_out(i) for i in range(f.n_out())]
    sections[_TAIL] += [f"  law->{names[o]}[{nz}] = {ref(a, _TAIL)};"
                        for o, nz, a in tail_outputs]
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense():
            raise ValueError(f"output `{names[i]}` of the step must be dense")
    return _Program(sections[_HOIST], sections[_BODY], sections[_TAIL],
                    len(crossing[_HOIST]), len(crossing[_BODY]), _kernels(used, name))


# --------------------------------------------------------------------------------------------
# The C files
# --------------------------------------------------------------------------------------------

#: Cody-Waite split of 2 pi per C type: (hi, lo); n * hi is exact for |n| < 2**16 (float)
#: and 2**20 (double), far above HEADING_MAX / (2 pi).
_TWO_PI_SPLIT = {
    "float": (6.28125, 2 * math.pi - 6.28125),
    "double": (6.28318530693650245667, 2.43084020260247689973e-10),
}


@dataclass(frozen=True)
class _Field:
    name: str
    kind: str  # "real", "int", "uint", "tag"
    count: int
    doc: str
    array: bool = True  # a C array even of one entry (False: a scalar, count 1)


def _entries(names: Sequence[str], ranges: dict[str, str] | None = None) -> str:
    ranges = ranges or {}
    return ", ".join(f"{n} [{_UNITS.get(n, '-')}]" + (f" ({ranges[n]})" if n in ranges else "")
                     for n in names)


def struct_fields(layout: StepLayout, n_hoisted: int) -> dict[str, list[_Field]]:
    """Fields of the four structs of the API (shared by the C and the ctypes binding)."""
    heading = {"theta": _RANGE_HEADING, "theta_r": _RANGE_HEADING}
    extras = [_Field(name, "real", size, _EXTRA_DOCS.get(name, name))
              for name, size in layout.extras]
    n_x = len(layout.state_names)
    return {
        "config": [
            _Field("h", "real", max(n_hoisted, 1),
                   "parameter-only subexpressions of the law, set by init"),
            _Field("tau_max", "real", 2, "torque limit per wheel, left and right [N m] (> 0, "
                   "may be +inf)"),
            _Field("dt_max", "real", 1, "largest accepted dt [s] (> 0, finite)", False),
            _Field("tag", "tag", 1, "set by a successful init; any other value is rejected",
                   False),
        ],
        "state": [
            # a static law (no controller state) has no xc at all: C has no empty array
            *([_Field("xc", "real", n_x, "controller state: "
                      + _entries(layout.state_names))] if n_x else []),
            _Field("theta_e", "real", 1, "continuous heading error theta_r - theta [rad]; "
                   "0 after reset, so the first step takes the principal value", False),
        ],
        "input": [
            _Field("q", "real", 3, "measured posture: " + _entries(("x", "y", "theta"), heading)),
            _Field("nu", "real", 2, "measured velocity: " + _entries(("v", "omega"))),
            _Field("ref", "real", len(layout.ref_names),
                   "reference sample: " + _entries(layout.ref_names, heading)),
            _Field("dt", "real", 1, "time since the previous call [s], 0 <= dt <= "
                   "config.dt_max (0 at the first call)", False),
        ],
        "output": [
            _Field("tau", "real", 2, "wheel torques to apply, tau_l, tau_r [N m], within "
                   "+-tau_max; zero on error"),
            _Field("tau_demand", "real", 2, "torques the law asked for, before the limits "
                   "[N m]"),
            *extras,
            _Field("theta_e", "real", 1, "continuous heading error [rad]", False),
            _Field("saturated", "uint", 1, "bit 0: left wheel at its limit, bit 1: right",
                   False),
            _Field("held", "uint", 1, "1 when the protected integrators were held, or "
                   "advanced only part of the way (anti-windup)"
                   + ("" if layout.integrators else "; always 0: no integrators"), False),
        ],
    }


_EXTRA_DOCS = {
    "q_e": "posture error x_e [m], y_e [m], theta_e [rad] (theta_e as the law saw it: "
           "reduced by the law's period)",
    "nu_c": "virtual velocity v_c [m/s], omega_c [rad/s]",
    "s": "sliding variable (11) [m/s, rad/s]",
    "e_nu": "velocity error nu_c - nu: e_v [m/s], e_omega [rad/s]",
    "e_wheel": "wheel-speed errors, left and right [rad/s]",
}


def _c_type(kind: str, ctype: str) -> str:
    return {"real": ctype, "int": "int", "uint": "unsigned", "tag": "unsigned long"}[kind]


def _c_struct(name: str, fields: list[_Field], ctype: str) -> list[str]:
    lines = ["typedef struct {"]
    for fld in fields:
        dim = f"[{fld.count}]" if fld.array else ""
        lines.append(f"  {_c_type(fld.kind, ctype)} {fld.name}{dim}; /* {fld.doc} */")
    return [*lines, f"}} {name};", ""]


@dataclass(frozen=True)
class FirmwareSource:
    """One firmware file pair: its name (``dcl_controller_f32``), precision, C source,
    header, and the sizes the ctypes binding needs."""

    name: str
    precision: str
    source: str
    header: str
    n_hoisted: int
    n_body: int

    @property
    def ctype(self) -> str:
        return PRECISIONS[self.precision]

    @property
    def version(self) -> str:
        """The version string compiled into the source."""
        return self.source.split(f"{self.name}_version[] = \"", 1)[1].split('"', 1)[0]


def _status_doc(prefix: str) -> list[str]:
    return [f" *   {prefix}_{name:<22} {value}  {meaning}"
            for name, (value, meaning) in STATUS.items()]


def _header(layout: StepLayout, name: str, ctype: str, fields: dict[str, list[_Field]]
            ) -> str:
    macro = name.upper()
    lines = [
        f"/* {name}.h: the dcl_sym controller step in {ctype}, for microcontrollers.",
        " * Generated by `make codegen` (dcl_sym); do not edit.  See README.md beside it.",
        " *",
        " * Plain C99, no dynamic memory, no static mutable state: everything lives in three",
        " * caller-owned structs.  Usage:",
        " *",
        f" *   {name}_config cfg;   {name}_state st;",
        f" *   {name}_input in;     {name}_output out;",
        f" *   {name}_init(p, tau_max, dt_max, &cfg);  once (precomputes from p)",
        f" *   {name}_reset(&st);                      before the first sample",
        f" *   each sample: fill in; status = {name}_step(&cfg, &st, &in, &out);",
        " *                apply out.tau (zero torque when status != OK).",
        " *",
        f" * p ({len(layout.param_names)}): " + _entries(layout.param_names) + ";",
        " *   all finite; " + ", ".join(sorted(layout.positive, key=layout.param_names.index))
        + " > 0.",
        " *",
        " * Status codes (init and step return them):",
        *_status_doc(macro),
        " * On any error the step writes zero torque (the motors coast; the last torque could",
        " * keep driving on a bad measurement), zero in every other output field, and leaves",
        " * the state unchanged.",
        " *",
        " * Heading: theta and theta_r may be given on any branch (wrapped to (-pi, pi] or",
        " * unwrapped); the step keeps theta_e continuous in the state, so successive samples",
        " * must differ by less than pi in theta_r - theta.",
        *([" * Limits: tau is saturated to +-tau_max per wheel; while it saturates, the",
           " * integrators (" + ", ".join(layout.integrators) + ")",
           " * are held when holding lowers the excess over the limits, or advanced only up to",
           " * the limit (conditional integration).  tau_max = +inf changes nothing."]
          if layout.integrators else
          [" * Limits: tau is saturated to +-tau_max per wheel (the law has no integrators:",
           " * nothing to hold).  tau_max = +inf changes nothing."]),
        " */",
        f"#ifndef {macro}_H",
        f"#define {macro}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define {macro}_N_PARAMS {len(layout.param_names)}",
        f"#define {macro}_N_STATE {len(layout.state_names)}",
        f"#define {macro}_N_REF {len(layout.ref_names)}",
        f"#define {macro}_HEADING_MAX {_literal(HEADING_MAX, ctype)} /* [rad] */",
        "",
        f"enum {name}_status {{",
        *[f"  {macro}_{n} = {v}," for n, (v, _) in STATUS.items()],
        "};",
        "",
        f"/* \"dcl_sym <version> {name} sha256:<hash of this file pair>\" */",
        f"extern const char {name}_version[];",
        "",
    ]
    for kind in ("config", "state", "input", "output"):
        lines += _c_struct(f"{name}_{kind}", fields[kind], ctype)
    lines += [
        f"/* Validate p ({macro}_N_PARAMS), tau_max[2] [N m] and dt_max [s], and precompute",
        " * the parameter-only subexpressions into *cfg. */",
        f"int {name}_init(const {ctype} p[{macro}_N_PARAMS], const {ctype} tau_max[2], "
        f"{ctype} dt_max,",
        f"    {name}_config *cfg);",
        "",
        "/* Zero the controller state; the next step seeds theta_e. */",
        f"int {name}_reset({name}_state *state);",
        "",
        "/* One controller sample: advance the state over in->dt from this measurement",
        " * (semi-implicit Euler), compute the torque, limit it. */",
        f"int {name}_step(const {name}_config *cfg, {name}_state *state,",
        f"    const {name}_input *in, {name}_output *out);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {macro}_H */",
        "",
    ]
    return "\n".join(lines)


def _anti_windup_helpers(name: str, ctype: str) -> list[str]:
    """The excess over the limits and the fraction of the integration step that keeps
    the torque within them (only for a law with integrators to protect)."""
    lit = lambda v: _literal(v, ctype)  # noqa: E731
    fabs = _math("fabs", ctype)
    return [
        f"static {ctype} {name}_excess(const {ctype} tau[2], const {ctype} tau_max[2]) {{",
        f"  {ctype} excess = {lit(0)};",
        "  int i;",
        "  for (i = 0; i < 2; ++i) {",
        f"    const {ctype} over = {fabs}(tau[i]) - tau_max[i];",
        f"    if (over > {lit(0)}) excess += over;",
        "  }",
        "  return excess;",
        "}",
        "",
        "/* The largest alpha in [0, 1] keeping held + alpha (adv - held) within the limits,",
        " * held within them (the torque taken as linear in the integrators). */",
        f"static {ctype} {name}_fraction(const {ctype} held[2], const {ctype} adv[2],",
        f"    const {ctype} tau_max[2]) {{",
        f"  {ctype} alpha = {lit(1)};",
        "  int i;",
        "  for (i = 0; i < 2; ++i) {",
        f"    if ({fabs}(adv[i]) > tau_max[i]) {{",
        f"      const {ctype} bound = adv[i] > {lit(0)} ? tau_max[i] : -tau_max[i];",
        f"      const {ctype} a = (bound - held[i]) / (adv[i] - held[i]);",
        "      if (a < alpha) alpha = a;",
        "    }",
        "  }",
        f"  return alpha > {lit(0)} ? alpha : {lit(0)};",
        "}",
        "",
    ]


def _source(layout: StepLayout, name: str, ctype: str, prog: _Program,
            fields: dict[str, list[_Field]]) -> str:
    macro = name.upper()
    lit = lambda v: _literal(v, ctype)  # noqa: E731
    fabs = _math("fabs", ctype)
    hi, lo = _TWO_PI_SPLIT[ctype]
    protected = [layout.state_names.index(n) for n in layout.integrators]
    # a static law (no state) has no state arrays at all; without integrators there is
    # nothing to hold while saturating: no anti-windup path, the torque is just saturated
    stateful = bool(layout.state_names)
    positive = ", ".join("1" if n in layout.positive else "0" for n in layout.param_names)
    extras = layout.extras
    turns = layout.heading_period_turns
    law_fields = [("tau", 2), *extras]
    out_fields = fields["output"]
    anti_windup = [
        "  /* anti-windup: hold the integrators when that lowers the excess over the limits */",
        f"  excess = {name}_excess(law.tau, cfg->tau_max);",
        f"  if (excess > {lit(0)}) {{",
        f"    for (i = 0; i < {macro}_N_STATE; ++i) xu[i] = xc_adv[i];",
        *[f"    xu[{i}] = state->xc[{i}];" for i in protected],
        f"    {name}_tail(cfg->h, b, xu, &held);",
        f"    held_excess = {name}_excess(held.tau, cfg->tau_max);",
        f"    if (held_excess > {lit(0)}) {{",
        "      /* saturated either way: hold if that saturates less, else integrate */",
        "      if (held_excess < excess) {",
        "        law = held;",
        f"        for (i = 0; i < {macro}_N_STATE; ++i) xc_adv[i] = xu[i];",
        "        hold = 1u;",
        "      }",
        "    } else {",
        "      /* the integration alone takes tau past a limit: integrate up to it */",
        f"      const {ctype} alpha = {name}_fraction(held.tau, law.tau, cfg->tau_max);",
        *[f"      xu[{i}] = state->xc[{i}] + alpha * (xc_adv[{i}] - state->xc[{i}]);"
          for i in protected],
        f"      {name}_tail(cfg->h, b, xu, &law);",
        f"      for (i = 0; i < {macro}_N_STATE; ++i) xc_adv[i] = xu[i];",
        "      hold = 1u;",
        "    }",
        "  }",
    ] if protected else []
    lines = [
        f"/* {name}.c: the dcl_sym controller step in {ctype} (see {name}.h).",
        " * Generated by `make codegen` (dcl_sym); do not edit. */",
        f'#include "{name}.h"',
        "",
        "#include <math.h>",
        "#include <stddef.h>",
        *(["#include <stdint.h>"] if any("uint32_t" in k for k in prog.kernels) else []),
        "",
        f'const char {name}_version[] = "@VERSION@";',
        "",
        *prog.kernels,
        "/* The law's outputs, before the limits. */",
        "typedef struct {",
        *[f"  {ctype} {n}[{size}];" for n, size in law_fields],
        f"}} {name}_law;",
        "",
        f"static const unsigned char {name}_positive[{macro}_N_PARAMS] = {{{positive}}};",
        "",
        "/* sum of 0 x[i]: 0, or NaN when an x[i] is NaN or infinite */",
        f"static {ctype} {name}_sum0(const {ctype} *x, int n) {{",
        f"  {ctype} sum = {lit(0)};",
        "  int i;",
        f"  for (i = 0; i < n; ++i) sum += x[i] * {lit(0)};",
        "  return sum;",
        "}",
        "",
        "/* x - 2 pi turns n, n the nearest integer to x / (2 pi turns): x reduced to",
        " * [-turns pi, turns pi], at a cost independent of |x| <= HEADING_MAX. */",
        f"static {ctype} {name}_reduce({ctype} x, {ctype} inv_period, {ctype} turns) {{",
        f"  const {ctype} k = x * inv_period;",
        f"  const {ctype} n = ({ctype})(long)(k + (k >= {lit(0)} ? {lit(0.5)} : {lit(-0.5)})) "
        "* turns;",
        f"  return (x - n * {lit(hi)}) - n * {lit(lo)};",
        "}",
        "",
        *(_anti_windup_helpers(name, ctype) if protected else []),
        f"static void {name}_safe({name}_output *out) {{",
        "  int i;",
        *[f"  for (i = 0; i < {f.count}; ++i) out->{f.name}[i] = {lit(0)};"
          for f in out_fields if f.kind == "real" and f.array],
        *[f"  out->{f.name} = {lit(0) if f.kind == 'real' else '0u'};"
          for f in out_fields if not f.array],
        "}",
        "",
        f"static void {name}_body(const {ctype} *h, const {ctype} *q, const {ctype} *nu,",
        (f"    const {ctype} *ref, const {ctype} *xc, {ctype} dt, {ctype} *b, {ctype} *xc_adv) {{"
         if stateful else f"    const {ctype} *ref, {ctype} dt, {ctype} *b) {{"),
        "  (void)h; (void)q; (void)nu; (void)ref; " + ("(void)xc; " if stateful else "")
        + "(void)dt; (void)b;",
        *prog.body,
        "}",
        "",
        (f"static void {name}_tail(const {ctype} *h, const {ctype} *b, const {ctype} *xu,"
         if stateful else f"static void {name}_tail(const {ctype} *h, const {ctype} *b,"),
        f"    {name}_law *law) {{",
        "  (void)h; (void)b;" + (" (void)xu;" if stateful else ""),
        *prog.tail,
        "}",
        "",
        f"int {name}_init(const {ctype} p[{macro}_N_PARAMS], const {ctype} tau_max[2], "
        f"{ctype} dt_max,",
        f"    {name}_config *cfg) {{",
        f"  {ctype} *h;",
        "  int i;",
        f"  if (cfg == NULL) return {macro}_NULL_POINTER;",
        "  cfg->tag = 0;",
        f"  if (p == NULL || tau_max == NULL) return {macro}_NULL_POINTER;",
        f"  for (i = 0; i < {macro}_N_PARAMS; ++i) {{",
        f"    if (!isfinite(p[i]) || ({name}_positive[i] && !(p[i] > {lit(0)}))) {{",
        f"      return {macro}_INVALID_PARAMETER;",
        "    }",
        "  }",
        f"  if (!(tau_max[0] > {lit(0)}) || !(tau_max[1] > {lit(0)}) || !isfinite(dt_max) ||",
        f"      !(dt_max > {lit(0)})) {{",
        f"    return {macro}_INVALID_PARAMETER;",
        "  }",
        "  h = cfg->h;",
        "  {",
        *["  " + line for line in prog.init],
        "  }",
        f"  if (!isfinite({name}_sum0(cfg->h, {max(prog.n_hoisted, 1)}))) "
        f"return {macro}_INVALID_PARAMETER;",
        "  cfg->tau_max[0] = tau_max[0];",
        "  cfg->tau_max[1] = tau_max[1];",
        "  cfg->dt_max = dt_max;",
        f"  cfg->tag = 0x{_TAG:08X}UL;",
        f"  return {macro}_OK;",
        "}",
        "",
        f"int {name}_reset({name}_state *state) {{",
        *(["  int i;"] if stateful else []),
        f"  if (state == NULL) return {macro}_NULL_POINTER;",
        *([f"  for (i = 0; i < {macro}_N_STATE; ++i) state->xc[i] = {lit(0)};"]
          if stateful else []),
        f"  state->theta_e = {lit(0)};",
        f"  return {macro}_OK;",
        "}",
        "",
        f"int {name}_step(const {name}_config *cfg, {name}_state *state,",
        f"    const {name}_input *in, {name}_output *out) {{",
        f"  {ctype} q[3], ref[{macro}_N_REF], "
        + (f"xc_adv[{macro}_N_STATE], " if stateful else "")
        + (f"xu[{macro}_N_STATE], " if protected else "") + f"b[{max(prog.n_body, 1)}];",
        f"  {ctype} theta_e" + (", excess, held_excess;" if protected else ";"),
        f"  {name}_law law" + (", held;" if protected else ";"),
        "  unsigned " + ("hold = 0u, " if protected else "") + "saturated = 0u;",
        "  int i;",
        f"  if (out == NULL) return {macro}_NULL_POINTER;",
        f"  {name}_safe(out);",
        f"  if (cfg == NULL || state == NULL || in == NULL) return {macro}_NULL_POINTER;",
        f"  if (cfg->tag != 0x{_TAG:08X}UL) return {macro}_INVALID_PARAMETER;",
        f"  if (!isfinite({name}_sum0(in->q, 3) + {name}_sum0(in->nu, 2) +",
        f"      {name}_sum0(in->ref, {macro}_N_REF) +"
        + (f" {name}_sum0(state->xc, {macro}_N_STATE) +" if stateful else ""),
        f"      in->dt * {lit(0)} + state->theta_e * {lit(0)})) {{",
        f"    return {macro}_NON_FINITE_INPUT;",
        "  }",
        f"  if (!(in->dt >= {lit(0)}) || in->dt > cfg->dt_max) return {macro}_DT_OUT_OF_RANGE;",
        f"  if ({fabs}(in->q[2]) > {macro}_HEADING_MAX || {fabs}(in->ref[2]) > "
        f"{macro}_HEADING_MAX) {{",
        f"    return {macro}_HEADING_OUT_OF_RANGE;",
        "  }",
        "  /* heading: theta on (-pi, pi], theta_e continuous, the law's period taken out */",
        "  for (i = 0; i < 3; ++i) q[i] = in->q[i];",
        f"  for (i = 0; i < {macro}_N_REF; ++i) ref[i] = in->ref[i];",
        f"  q[2] = {name}_reduce(in->q[2], {lit(1 / (2 * math.pi))}, {lit(1)});",
        "  theta_e = state->theta_e + "
        f"{name}_reduce((in->ref[2] - in->q[2]) - state->theta_e,",
        f"      {lit(1 / (2 * math.pi))}, {lit(1)});",
        f"  if ({fabs}(theta_e) > {macro}_HEADING_MAX) return {macro}_HEADING_OUT_OF_RANGE;",
        ("  ref[2] = q[2] + theta_e;" if turns is None else
         f"  ref[2] = q[2] + {name}_reduce(theta_e, {lit(1 / (2 * math.pi * turns))}, "
         f"{lit(turns)});"),
        (f"  {name}_body(cfg->h, q, in->nu, ref, state->xc, in->dt, b, xc_adv);" if stateful
         else f"  {name}_body(cfg->h, q, in->nu, ref, in->dt, b);"),
        f"  {name}_tail(cfg->h, b, " + ("xc_adv, " if stateful else "") + "&law);",
        *anti_windup,
        "  if (!isfinite("
        + (f"{name}_sum0(xc_adv, {macro}_N_STATE) + " if stateful else "")
        + " + ".join(f"{name}_sum0(law.{n}, {size})" for n, size in law_fields) + ")) {",
        f"    return {macro}_NUMERICAL_ERROR;",
        "  }",
        "  for (i = 0; i < 2; ++i) {",
        "    const " + ctype + " limit = cfg->tau_max[i];",
        "    out->tau_demand[i] = law.tau[i];",
        "    if (law.tau[i] > limit) {",
        "      out->tau[i] = limit;",
        "      saturated |= 1u << i;",
        "    } else if (law.tau[i] < -limit) {",
        "      out->tau[i] = -limit;",
        "      saturated |= 1u << i;",
        "    } else {",
        "      out->tau[i] = law.tau[i];",
        "    }",
        "  }",
        *[f"  for (i = 0; i < {size}; ++i) out->{n}[i] = law.{n}[i];" for n, size in extras],
        "  out->theta_e = theta_e;",
        "  out->saturated = saturated;",
        "  out->held = " + ("hold;" if protected else "0u;"),
        *([f"  for (i = 0; i < {macro}_N_STATE; ++i) state->xc[i] = xc_adv[i];"]
          if stateful else []),
        "  state->theta_e = theta_e;",
        f"  return {macro}_OK;",
        "}",
        "",
    ]
    return "\n".join(lines)


def emit_step(layout: StepLayout, precision: str) -> FirmwareSource:
    """The firmware C of ``layout``'s step in one precision (``"f32"`` or ``"f64"``)."""
    if precision not in PRECISIONS:
        raise ValueError(f"`precision` must be one of {tuple(PRECISIONS)}, got {precision!r}")
    ctype = PRECISIONS[precision]
    name = f"{layout.step.name()}_{precision}"
    prog = _program(layout, name, ctype)
    fields = struct_fields(layout, prog.n_hoisted)
    header = _header(layout, name, ctype, fields)
    source = _source(layout, name, ctype, prog, fields)
    digest = hashlib.sha256((header + source).encode()).hexdigest()[:16]
    version = f"dcl_sym {__version__} {name} sha256:{digest}"
    return FirmwareSource(name, precision, source.replace("@VERSION@", version), header,
                          prog.n_hoisted, prog.n_body)


@cache
def firmware_sources(layout: StepLayout | None = None) -> tuple[FirmwareSource, ...]:
    """The f32 and f64 firmware files of ``layout`` (default: :func:`paper_layout`)."""
    layout = layout or paper_layout()
    return tuple(emit_step(layout, precision) for precision in PRECISIONS)


# --------------------------------------------------------------------------------------------
# generated/firmware/
# --------------------------------------------------------------------------------------------

#: Figures measured by ``make firmware`` (``dcl-sym firmware --record`` rewrites the file;
#: the firmware README quotes them).
FIGURES_PATH = Path(__file__).with_name("figures.json")


def _figures_table() -> list[str]:
    import json

    if not FIGURES_PATH.exists():
        return ["(not measured yet: run `dcl-sym firmware --record`)"]
    figures = json.loads(FIGURES_PATH.read_text())
    rows = [
        "| | f32 (Cortex-M4F) | f64 (Cortex-M7, fpv5-d16) | f32 target |",
        "|---|---|---|---|",
    ]
    targets = {key: f"<= {value:,}" for key, value in TARGETS.items()}
    labels = {
        "instructions_per_call": "instructions per call (paper's inputs)",
        "instructions_per_call_1000_turns": "instructions per call, 1,000 turns",
        "instructions_per_call_saturated": "instructions per call, saturating "
                                           f"(tau_max = {figures['tau_max_saturated']:g} N m)",
        "text_bytes": ".text of the step and what it pulls in [B]",
        "text_bytes_with_init": ".text with init and reset [B]",
        "rodata_bytes": ".rodata [B]",
        "stack_bytes": "worst stack, measured [B]",
        "stack_bytes_static": "stack of the step by -fstack-usage [B]",
    }
    for key, label in labels.items():
        f32, f64 = figures["f32"][key], figures["f64"][key]
        rows.append(f"| {label} | {f32:,} | {f64:,} | {targets.get(key, '')} |")
    undefined = {p: ", ".join(figures[p]["undefined_symbols"]) or "none" for p in PRECISIONS}
    rows.append(f"| undefined symbols of the object | {undefined['f32']} | {undefined['f64']} "
                "| no double |")
    return [*rows, "", f"Toolchain: {figures['toolchain']}."]


def _readme(layout: StepLayout, sources: Sequence[FirmwareSource]) -> str:
    fields = struct_fields(layout, sources[0].n_hoisted)
    table = ["| struct | field | type | meaning, units, accepted range |", "|---|---|---|---|"]
    for kind in ("config", "state", "input", "output"):
        for fld in fields[kind]:
            dim = f"[{fld.count}]" if fld.array else ""
            ctype = _c_type(fld.kind, "real").replace("real", "T")
            table.append(f"| `{kind}` | `{fld.name}{dim}` | {ctype} | {fld.doc} |")
    status = [f"| `DCL_CONTROLLER_F32_{n}` / `_F64_{n}` | {v} | {m} |"
              for n, (v, m) in STATUS.items()]
    versions = [f"- `{s.name}`: `{s.version}`" for s in sources]
    return "\n".join([
        "# Firmware controller step — generated, do not edit",
        "",
        "Written by `make codegen` from the same symbolic step the verifier checks",
        "(`dcl_sym/firmware.py`). The controller step alone, in two precisions:",
        "",
        "- `dcl_controller_f32.c/.h`: all arithmetic in `float` (float literals, float",
        "  kernels for sin, cos and tanh, no double anywhere: clean under",
        "  `-Wdouble-promotion -Wfloat-conversion`), for a Cortex-M4F;",
        "- `dcl_controller_f64.c/.h`: `double`, libm's `sin`, `cos`, `tanh`, for a",
        "  double-precision FPU (Cortex-M7 `fpv5-d16`) or a host.",
        "",
        "Plain C99; no malloc, no static mutable state: three caller-owned structs.",
        "Both headers can be included in one file (every name carries its prefix).",
        "",
        *versions,
        "",
        "The other controllers of `dcl_sym.CONTROLLERS` have their pair beside these, with",
        "the same API, guards, limits and status under their own prefix:",
        "",
        *[f"- `{c.firmware_name}_f32/f64`: {c.description}"
          + (f" (integrators: {', '.join(c.integrators)})" if c.integrators
             else " (state: " + (", ".join(c.state_names) or "none") + ", no integrators)")
          for c in CONTROLLERS.values() if c.firmware_name != layout.step.name()],
        "",
        "A static law (no controller state) has no `state.xc` and `N_STATE` 0; a law",
        "without integrators has no anti-windup path (`out.held` is always 0): its torque",
        "is just saturated. The heading tracking (`state.theta_e`) is the same for all.",
        "Their f32 files use libm's float functions (`atan2f`, `fabsf`) for what the",
        "paper's law does not need; the targets and figures below are the paper's.",
        "",
        "```c",
        "dcl_controller_f32_config cfg;  dcl_controller_f32_state st;",
        "dcl_controller_f32_input in;    dcl_controller_f32_output out;",
        "float tau_max[2] = {INFINITY, INFINITY};",
        "dcl_controller_f32_init(p, tau_max, 0.05f, &cfg);  /* once: checks p, precomputes */",
        "dcl_controller_f32_reset(&st);",
        "for (;;) {  /* every sample */",
        "  /* fill in.q, in.nu, in.ref, in.dt (0 at the first call) */",
        "  if (dcl_controller_f32_step(&cfg, &st, &in, &out) != DCL_CONTROLLER_F32_OK) {",
        "    /* out.tau is zero, st unchanged */",
        "  }",
        "  /* apply out.tau until the next sample */",
        "}",
        "```",
        "",
        "`p` is the parameter vector of the controller: "
        + _entries(layout.param_names) + "; all finite, "
        + ", ".join(n for n in layout.param_names if n in layout.positive) + " > 0.",
        "`tau_max` [N m] per wheel (> 0; `INFINITY` for none), `dt_max` [s] (> 0, finite)",
        "bounds the accepted sample time.",
        "",
        "## Inputs, outputs and their ranges",
        "",
        "`T` is `float` in f32, `double` in f64.",
        "",
        *table,
        "",
        "## Status codes and the safe output",
        "",
        "| code | value | meaning |",
        "|---|---|---|",
        *status,
        "",
        "On any error the step writes zero torque and zero in every other output field,",
        "and leaves the state unchanged. Zero torque lets the wheels coast; holding the last",
        "torque would keep driving on a measurement known to be bad.",
        "",
        "## Heading on any branch",
        "",
        "theta and theta_r may be wrapped (to (-pi, pi], as an IMU gives them) or",
        f"unwrapped, up to |value| <= {HEADING_MAX:g} rad. The step keeps theta_e =",
        "theta_r - theta continuous in `state.theta_e`: the first call seeds it with the",
        "principal value of theta_r - theta, each later call adds the principal value of",
        "its change (so successive samples must differ by less than pi). The law sees theta",
        "reduced to (-pi, pi] and theta_e reduced by its own period (4 pi: eq. (9) uses",
        "theta_e/2): no trig argument grows with the number of turns, so neither does the",
        "cost, and a wrapped and an unwrapped heading give the torques of the",
        "continuous-heading run.",
        "",
        "## Torque limits and anti-windup",
        "",
        "`out.tau` is `out.tau_demand` saturated to +-tau_max per wheel (bits of",
        "`out.saturated`). Anti-windup is conditional integration: the step first advances",
        "its state over dt as without limits; if the torque computed with it exceeds a limit,",
        "it recomputes the torque with the integrators ("
        + ", ".join(layout.integrators) + ")",
        "held at their previous values. If that torque saturates too, the hold is kept when",
        "it lowers the total excess over the limits (else the integrators advance: they",
        "unwind); if it does not, the integrators advance only as far as the limit allows",
        "(the fraction found by linear interpolation between the two torques, the torque",
        "then recomputed), so an integration step larger than the headroom cannot freeze",
        "the integrators below the limit (`out.held` marks both). Why this scheme: it needs",
        "no extra gain to tune",
        "(back-calculation needs a tracking time constant per integrator, which would",
        "interact with the observer gain mu), it is exact for a MIMO law where each",
        "integrator moves both wheel torques (the test is on the torques themselves), it",
        "still lets the integrators unwind whenever that reduces saturation, and with an",
        "infinite limit the excess is never positive, so the paper's run is unchanged to the",
        "last bit. Holding the disturbance estimate tau_hat_d while the wheels cannot follow",
        "keeps it at the last value it was justified by, instead of integrating a torque",
        "deficit that is not a disturbance. Only the part of the law that depends on the",
        "controller state is evaluated again (once or twice), and only while saturating.",
        "",
        "Tests (`tests/test_firmware.py`): with the wheels held still for 2 s of the paper's",
        "run (tau_max = 80 N m), every state stays bounded and within 5 s of the release",
        "the robot is back within 0.01 (m, rad, m/s, rad/s) of the run without the stall;",
        "with tau_max = 80 N m, below the paper's peak of about 128 N m, it tracks as well as",
        "without a limit.",
        "",
        "## Measured (make firmware)",
        "",
        "`make firmware` (`dcl-sym firmware --out build/firmware.json`) cross-compiles both",
        "files with `arm-none-eabi-gcc -mthumb -mfloat-abi=hard -O2 -std=c99 -Wall -Wextra",
        "-Werror -pedantic -Wdouble-promotion -Wfloat-conversion` (`-mcpu=cortex-m4",
        "-mfpu=fpv4-sp-d16` for f32, `-mcpu=cortex-m7 -mfpu=fpv5-d16` for f64), links init +",
        "step into a minimal program with `--gc-sections`, and runs it under `qemu-arm -cpu",
        "max` counting executed instructions (`-singlestep -d exec,nochain`: calls on 32",
        "samples of the paper's run minus no call) and the stack painted before the calls.",
        "",
        *_figures_table(),
        "",
    ])


def write_firmware(folder: str | Path) -> list[Path]:
    """Write every controller's firmware files and their README into ``folder``
    (atomically): the paper's as ``dcl_controller_f32/f64``, the others beside them
    under their own prefix, with the same guards, limits and status."""
    folder = Path(folder)
    written = []
    for controller in CONTROLLERS.values():
        for src in firmware_sources(controller_layout(controller)):
            written.append(atomic_write_text(folder / f"{src.name}.c", src.source))
            written.append(atomic_write_text(folder / f"{src.name}.h", src.header))
    written.append(atomic_write_text(folder / "README.md",
                                     _readme(paper_layout(), firmware_sources())))
    return written

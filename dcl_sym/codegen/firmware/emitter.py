"""Firmware-grade controller C (``generated/firmware/``): the controller step alone,
in ``float`` (``dcl_controller_f32``) and ``double`` (``dcl_controller_f64``).

The files are rendered from the templates of ``templates/`` (:class:`string.Template`);
what differs between controllers and precisions is data computed here: the statements
of the law (:func:`dcl_sym.codegen.firmware.program.program`), the struct fields
(:func:`dcl_sym.codegen.firmware.layout.struct_fields`), literals and names.

Around any controller step with the project's signature
``(q, nu, ref, xc, p, dt) -> (tau, xc_new, *extras)`` (:class:`StepLayout` names the
integrators to protect and the heading period), the generic wrapper adds:

- input guards and a status code (:data:`STATUS`); on any error the torque is zero
  (the motors coast) and the state is left unchanged;
- heading on any branch: theta_e = theta_r - theta is kept continuous in the state
  (seeded with the principal value at the first call, then advanced by the principal
  value of its increment), and the step sees theta reduced to (-pi, pi] and theta_e
  reduced by the step's own period, so no trig argument grows with the turns made;
- per-wheel torque limits with conditional integration (anti-windup, the discrete form
  of the rule of :mod:`dcl_sym.controllers.anti_windup`, whose excess over the limits
  is printed into the C): when the torque computed with the advanced state exceeds a
  limit, the torque is recomputed with the protected integrators held, and the hold is
  kept if it lowers the excess over the limits.  With infinite limits (the default)
  nothing changes, bit for bit.  A law
  without integrators has no such path (its torque is just saturated), and a static law
  (no controller state) no state arrays at all: C99 has no empty array.

:class:`dcl_sym.runtime.firmware.FirmwareController` compiles the firmware C for the
host and steps it from Python through ``ctypes``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from string import Template

import numpy as np

from ...controllers import CONTROLLERS
from ...controllers.anti_windup import excess_function
from ...fileio import atomic_write_files
from ...version import __version__
from ..flags import check_strict
from .layout import (
    CONFIG_TAG,
    HEADING_MAX,
    LAGS,
    PRECISIONS,
    SAFETY,
    STATE_TAGS,
    STATUS,
    TARGETS,
    Field,
    StepLayout,
    controller_layout,
    entries,
    paper_layout,
    struct_fields,
)
from .plausibility import MARGIN
from .program import Program, literal, math_function, program, scalar_function_body

__all__ = ["FIGURES_PATH", "FirmwareSource", "emit_step", "firmware_sources",
           "write_firmware"]

#: Figures measured by ``make firmware`` (``dcl-sym firmware --record`` rewrites the file;
#: the firmware README quotes them).
FIGURES_PATH = Path(__file__).with_name("figures.json")

#: Cody-Waite split of 2 pi per C type: (hi, lo); n * hi is exact for |n| < 2**16 (float)
#: and 2**20 (double), far above HEADING_MAX / (2 pi).
_TWO_PI_SPLIT = {
    "float": (6.28125, 2 * math.pi - 6.28125),
    "double": (6.28318530693650245667, 2.43084020260247689973e-10),
}
#: Stands for the version string in the rendered source until the pair is hashed.
_VERSION_MARK = "@VERSION@"
#: A placeholder alone on its line: a block of lines.
_BLOCK = re.compile(r"^\$\{(\w+)\}\n", re.MULTILINE)


@cache
def _template(name: str) -> str:
    return resources.files(__package__).joinpath("templates", name).read_text()


def _render(template: str, /, **values: str | list[str]) -> str:
    """The template ``templates/<template>`` with ``values``: a string for a placeholder
    within a line, a list of lines for one alone on its line (an empty list removes the
    line)."""
    blocks = {key for key, value in values.items() if isinstance(value, list)}
    text = _BLOCK.sub(lambda m: f"${{{m[1]}}}" if m[1] in blocks else m[0], _template(template))
    return Template(text).substitute(
        {key: "".join(f"{line}\n" for line in value) if key in blocks else value
         for key, value in values.items()})


def _paragraphs(texts: Sequence[str]) -> list[str]:
    """The lines of each text, each text followed by an empty line."""
    return [line for text in texts for line in (*text.splitlines(), "")]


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


def _c_type(kind: str, ctype: str) -> str:
    return {"real": ctype, "int": "int", "uint": "unsigned", "tag": "uint32_t"}[kind]


def _dimension(fld: Field) -> str:
    return f"[{fld.count}]" if fld.array else ""


def _struct(name: str, fields: list[Field], ctype: str) -> str:
    members = [f"  {_c_type(f.kind, ctype)} {f.name}{_dimension(f)}; /* {f.doc} */"
               for f in fields]
    return _render("struct.h.in", type=name, members=members)


def _positive(layout: StepLayout) -> str:
    """The parameters that must be > 0 (and those that must be >= 0), in the order of
    p."""
    text = ", ".join(n for n in layout.param_names if n in layout.positive) + " > 0"
    nonnegative = ", ".join(n for n in layout.param_names if n in layout.nonnegative)
    return text + (f"; {nonnegative} >= 0" if nonnegative else "")


def _beyond(x: str, limit: str, n: int, name: str) -> str:
    """A C expression: 1 when some |x[i]| > limit[i] or x[i] is NaN (i < n), else 0;
    one ``<name>_beyond`` test per entry (``templates/beyond_<ctype>.c.in``), the first
    true one ending the evaluation."""
    return " ||\n      ".join(f"{name}_beyond(&{x}[{i}], &{limit}[{i}])" for i in range(n))


def _reals(values: Sequence[float], ctype: str) -> str:
    return ", ".join(literal(v, ctype) for v in values)


def _header(layout: StepLayout, name: str, ctype: str, fields: dict[str, list[Field]]
            ) -> str:
    macro = name.upper()
    limits = (_render("limits_held.h.in", integrators=", ".join(layout.integrators))
              if layout.integrators else _render("limits_saturated.h.in"))
    return _render(
        "step.h.in", name=name, macro=macro, ctype=ctype,
        n_params=str(len(layout.param_names)), params=entries(layout.param_names),
        positive=_positive(layout), description=layout.description, source=layout.source,
        state=entries(layout.state_names) or "none (a static law)",
        integrators=", ".join(layout.integrators)
        or "none (the torque is just saturated; out.held is always 0)",
        status_doc=[f" *   {macro}_{n:<22} {v}  {meaning}" for n, (v, meaning) in STATUS.items()],
        limits=limits.splitlines(),
        n_state=str(len(layout.state_names)), n_ref=str(len(layout.ref_names)),
        heading_max=literal(HEADING_MAX, ctype), n_lags=f"{LAGS}u",
        dt_stable=", ".join(f"{dt:.6g} s" for dt in layout.dt_stable),
        stable_for=layout.verified_for, stable_reference="figure-eight", safety=f"{SAFETY:g}",
        gains_check=[" * init refuses any other p (UNVERIFIED_GAINS): the periods hold for "
                     "these gains alone;", " * firmware for other gains is generated with "
                     "their own periods (README)."],
        xc_max_param=f", const {ctype} xc_max[{macro}_N_STATE]" if layout.state_names else "",
        status_enum=[f"  {macro}_{n} = {v}," for n, (v, _) in STATUS.items()],
        structs=_paragraphs([_struct(f"{name}_{kind}", fields[kind], ctype)
                             for kind in ("config", "state", "input", "output")]),
    )


def _literals(ctype: str) -> dict[str, str]:
    """The literals and math names every C template uses."""
    lit = lambda v: literal(v, ctype)  # noqa: E731
    hi, lo = _TWO_PI_SPLIT[ctype]
    return {"ctype": ctype, "zero": lit(0), "one": lit(1), "two_pi_hi": lit(hi),
            "two_pi_lo": lit(lo),
            "inv_two_pi": lit(1 / (2 * math.pi)), "fabs": math_function("fabs", ctype),
            "tag": f"0x{CONFIG_TAG:08X}u", "reset_tag": f"0x{STATE_TAGS['reset']:08X}u",
            "running_tag": f"0x{STATE_TAGS['running']:08X}u",
            "round_shift": lit(1.5 * 2.0 ** (23 if ctype == "float" else 52)),
            "max_real": "FLT_MAX" if ctype == "float" else "DBL_MAX",
            "jump_cap": lit(math.pi), "reseed_tag": f"0x{STATE_TAGS['reseed']:08X}u",
            **_build_probe(ctype)}


def _build_probe(ctype: str) -> dict[str, str]:
    """The inputs of init's build check and the values a build computing as the verified
    one gives: reduce(3) = 3 (n = 0: exact, while a reassociated rounding leaves about
    0); a = 1 + 2^-e, e = mantissa bits / 2 + 1 rounded up, so a * a = 1 + 2^(1 - e) +
    2^-2e rounds to 1 + 2^(1 - e) = -c and a * a + c is 0 rounded twice, 2^-2e fused;
    10 / 3 rounded once, which 10 times the rounded 1 / 3 is not (both tested)."""
    real = np.float32 if ctype == "float" else np.float64
    e = (np.finfo(real).nmant + 1) // 2 + 1
    a, c = 1.0 + 2.0 ** -e, -(1.0 + 2.0 ** (1 - e))
    nan = "NAN" if ctype == "float" else "(double)NAN"
    return {"probe_values": ", ".join([*(literal(v, ctype) for v in (3.0, a, c, 10.0)), nan]),
            "three": literal(3.0, ctype),
            "ten_thirds": literal(float(real(10.0) / real(3.0)), ctype)}


def _anti_windup(layout: StepLayout, common: dict[str, str]) -> dict[str, list[str]]:
    """The helpers and the block of the step that protect the integrators (none for a
    law without integrators)."""
    protected = [layout.state_names.index(n) for n in layout.integrators]
    if not protected:
        return {"anti_windup_helpers": [], "anti_windup": []}
    block = _render(
        "anti_windup.c.in", **common,
        hold=[f"    xu[{i}] = state->xc[{i}];" for i in protected],
        advance_partly=[f"      xu[{i}] = state->xc[{i}] + alpha * (xc_adv[{i}] - "
                        f"state->xc[{i}]);" for i in protected])
    excess = scalar_function_body(excess_function(), common["ctype"])
    helpers = _render("anti_windup_helpers.c.in", **common, excess=excess)
    return {"anti_windup_helpers": _paragraphs([helpers]), "anti_windup": block.splitlines()}


def _state_parts(layout: StepLayout, common: dict[str, str]) -> dict[str, str | list[str]]:
    """What the controller state (arrays xc, xc_adv) and protected integrators (xu) add
    to the source; a static law has none of it (C99 has no empty array)."""
    name, macro, ctype = common["name"], common["macro"], common["ctype"]
    protected, n_x = bool(layout.integrators), len(layout.state_names)
    parts: dict[str, str | list[str]] = {
        "xc_param": f"const {ctype} *xc, ", "xc_adv_param": f", {ctype} *xc_adv",
        "void_xc": "(void)xc; ", "xu_param": f" const {ctype} *xu,", "void_xu": " (void)xu;",
        "state_arrays": f"xc_adv[{macro}_N_STATE], "
                        + (f"xu[{macro}_N_STATE], " if protected else ""),
        "xc_max_default": [f"  static const {ctype} xc_max[{macro}_N_STATE] = "
                           f"{{{_reals(layout.plausible.xc_max, ctype)}}};"],
        "copy_xc_max": [f"  for (i = 0; i < {macro}_N_STATE; ++i) {{ cfg->xc_max[i] = "
                        "xc_max[i]; }"],
        "set_xc_max": [f"  for (i = 0; i < {macro}_N_STATE; ++i) {{ cfg->xc_max[i] = "
                       "xc_max[i]; }"],
        "xc_max_param": f", const {ctype} xc_max[{macro}_N_STATE]",
        "xc_max_null": " || xc_max == NULL",
        "xc_max_valid": f" ||\n      !{name}_limits_valid(xc_max, {macro}_N_STATE, "
                        f"{common['max_real']})",
        "check_state": [f"  if ({_beyond('state->xc', 'cfg->xc_max', n_x, name)}) {{",
                        f"    return {name}_fail(out, {name}_state_status(state->xc, "
                        f"{macro}_N_STATE, {macro}_NON_FINITE_INPUT));", "  }"],
        "check_advanced": [f"  if ({_beyond('xc_adv', 'cfg->xc_max', n_x, name)}) {{",
                           f"    return {name}_fail(out, {name}_state_status(xc_adv, "
                           f"{macro}_N_STATE, {macro}_NUMERICAL_ERROR));", "  }"],
        "xc_arg": "state->xc, ", "xc_adv_arg": ", xc_adv", "xu_arg": "xc_adv, ",
        # one store per entry: GCC turns a zeroing loop of 8 floats or more into a call of
        # memset, which the object would then need from the C library
        "reset_state": [f"  state->xc[{i}] = {common['zero']};" for i in range(n_x)],
        "store_state": [f"  for (i = 0; i < {macro}_N_STATE; ++i) {{ state->xc[i] = xc_adv[i]; }}"],
    }
    if not layout.state_names:
        return {key: [] if isinstance(value, list) else "" for key, value in parts.items()}
    return parts


def _source(layout: StepLayout, name: str, ctype: str, prog: Program,
            fields: dict[str, list[Field]]) -> str:
    macro = name.upper()
    common = {"name": name, "macro": macro, **_literals(ctype)}
    protected = bool(layout.integrators)
    turns = layout.heading_period_turns
    law_fields = [("tau", 2), *layout.extras]
    sums = [f"{name}_sum0(law.{n}, {size})" for n, size in law_fields]
    signs = ["1" if n in layout.positive else "2" if n in layout.nonnegative else "0"
             for n in layout.param_names]
    plausible = layout.plausible
    kernels = [_render(f"kernel_{k}.c.in", name=name) for k in prog.kernels]
    config = fields["config"]
    words = sum(f.count for f in config if f.kind == "real") * (2 if ctype == "double" else 1)
    words += sum(f.count for f in config[:[f.name for f in config].index("check")]
                 if f.kind == "tag")
    quads = words // 4
    tail = [(16 * start, count) for start, count in
            ((quads - quads % 2, 4 * (quads % 2)), (quads, words % 4)) if count]
    tail_lines = [line for offset, count in tail for line in (
        *(f"  (void)memcpy(&w[{i}], bytes + {offset + 4 * i}u, 4u);" for i in range(count)),
        "  sum = ((sum << 5) | (sum >> 27)) + " + " + ".join(f"w[{i}]" for i in range(count))
        + ";")]
    out_fields = fields["output"]
    return _render(
        "step.c.in", **common, **_state_parts(layout, common),
        beyond=_paragraphs([_render(f"beyond_{ctype}.c.in", name=name)]),
        **_anti_windup(layout, common), version=_VERSION_MARK,
        kernels=_paragraphs(kernels),
        law_members=[f"  {ctype} {n}[{size}];" for n, size in law_fields],
        beyond_inputs=" ||\n      ".join(
            _beyond(f"in->{x}", f"cfg->{x}_max", n, name)
            for x, n in (("q", 3), ("nu", 2), ("ref", len(layout.ref_names)))),
        n_words=str(words), n_pairs=str(quads // 2), checksum_tail=tail_lines,
        signs=", ".join(signs), dt_stable=_reals(layout.dt_stable, ctype),
        verified_p=_reals(layout.verified_p, ctype), verified_for=layout.verified_for,
        q_max=_reals(plausible.q_max, ctype), nu_max=_reals(plausible.nu_max, ctype),
        ref_max=_reals(plausible.ref_max, ctype), jump_max=literal(plausible.jump_max, ctype),
        clear_output=[f"  for (i = 0; i < {f.count}; ++i) {{ out->{f.name}[i] = "
                      f"{common['zero']}; }}" for f in out_fields if f.kind == "real" and f.array]
        + [f"  out->{f.name} = {common['zero'] if f.kind == 'real' else '0u'};"
           for f in out_fields if not f.array],
        body=prog.body, tail=prog.tail, law_fixed=prog.fixed,
        init=["  " + line for line in prog.init],
        n_h=str(max(prog.n_hoisted, 1)), n_b=str(max(prog.n_body, 1)),
        excess_declarations=", excess, held_excess" if protected else "",
        held_declaration=", held" if protected else "",
        hold_declaration="hold = 0u, " if protected else "",
        law_theta_e="theta_e" if turns is None else
        f"{name}_reduce(theta_e, {literal(1 / (2 * math.pi * turns), ctype)}, "
        f"{literal(turns, ctype)})",
        finite_sum=" + ".join(sums),
        copy_extras=[f"  for (i = 0; i < {size}; ++i) {{ out->{n}[i] = law.{n}[i]; }}"
                     for n, size in layout.extras],
        held="hold" if protected else "0u",
    )


def emit_step(layout: StepLayout, precision: str) -> FirmwareSource:
    """The firmware C of ``layout``'s step in one precision (``"f32"`` or ``"f64"``)."""
    if precision not in PRECISIONS:
        raise ValueError(f"`precision` must be one of {tuple(PRECISIONS)}, got {precision!r}")
    ctype = PRECISIONS[precision]
    name = f"{layout.step.name()}_{precision}"
    prog = program(layout, name, ctype)
    fields = struct_fields(layout, prog.n_hoisted)
    header = _header(layout, name, ctype, fields)
    source = _source(layout, name, ctype, prog, fields)
    digest = hashlib.sha256((header + source).encode()).hexdigest()[:16]
    version = f"dcl_sym {__version__} {name} sha256:{digest}"
    return FirmwareSource(name, precision, source.replace(_VERSION_MARK, version), header,
                          prog.n_hoisted, prog.n_body)


@cache
def firmware_sources(layout: StepLayout | None = None) -> tuple[FirmwareSource, ...]:
    """The f32 and f64 firmware files of ``layout`` (default: :func:`paper_layout`)."""
    layout = layout or paper_layout()
    return tuple(emit_step(layout, precision) for precision in PRECISIONS)


# --------------------------------------------------------------------------------------------
# generated/firmware/
# --------------------------------------------------------------------------------------------

_FIGURE_LABELS = {
    "instructions_typical": "instructions per call, typical (median over the run's samples)",
    "instructions_worst": "instructions per call, worst over every case",
    "cycles_m4_typical": "estimated Cortex-M4 cycles per call, typical",
    "cycles_m4_worst": "estimated Cortex-M4 cycles per call, worst",
    "cycles_m7_typical": "estimated Cortex-M7 cycles per call, typical",
    "cycles_m7_worst": "estimated Cortex-M7 cycles per call, worst",
    "instructions_init": "instructions of init",
    "text_bytes": ".text of the step and what it pulls in [B]",
    "text_bytes_with_init": ".text with init, reset and the setters [B]",
    "rodata_bytes": ".rodata [B]",
    "data_bytes": ".data [B]",
    "bss_bytes": ".bss [B]",
    "stack_bytes": "worst stack, measured [B]",
    "stack_bytes_static": "stack of the step by -fstack-usage [B]",
}
#: Targets of both precisions (the others, :data:`TARGETS`, are the f32 step's).
_BOTH_TARGETS = {"data_bytes": 0, "bss_bytes": 0}


def _figures_table() -> list[str]:
    if not FIGURES_PATH.exists():
        return ["(not measured yet: run `dcl-sym firmware --record`)"]
    figures = json.loads(FIGURES_PATH.read_text())
    rows = [
        "| | f32 (Cortex-M4F) | f64 (Cortex-M7, fpv5-d16) | target |",
        "|---|---|---|---|",
    ]
    targets = {**{key: f"f32 <= {value:,}" for key, value in TARGETS.items()},
               **{key: f"{value} in both" for key, value in _BOTH_TARGETS.items()}}
    for key, label in _FIGURE_LABELS.items():
        f32, f64 = (figures[p].get(key) for p in PRECISIONS)
        shown = [f"{v:,}" if v is not None else "-" for v in (f32, f64)]
        rows.append(f"| {label} | {shown[0]} | {shown[1]} | {targets.get(key, '')} |")
    undefined = {p: ", ".join(figures[p]["undefined_symbols"]) or "none" for p in PRECISIONS}
    rows.append(f"| undefined symbols of the object | {undefined['f32']} | {undefined['f64']} "
                "| no double in f32 |")
    cases = ["", "Worst instructions per branch (f32 / f64):", ""]
    cases += [f"- {label}: {figures['f32']['by_case'][label]['instructions']:,} / "
              f"{figures['f64']['by_case'][label]['instructions']:,}"
              for label in figures["f32"]["by_case"]]
    return [*rows, *cases, "", f"Cycle costs: {figures['cycle_tables']['m4']}; "
            f"{figures['cycle_tables']['m7']}.", "", f"Toolchain: {figures['toolchain']}."]


def _stable_table() -> list[str]:
    rows = ["| controller | stable dt_max [ms], lag 0 / 1 / 2 samples of nu |", "|---|---|"]
    for controller in CONTROLLERS.values():
        periods = controller_layout(controller).dt_stable
        rows.append(f"| `{controller.firmware_name}` | "
                    + " / ".join(f"{1e3 * dt:.4g}" for dt in periods) + " |")
    return rows


def _readme(layout: StepLayout, sources: Sequence[FirmwareSource]) -> str:
    fields = struct_fields(layout, sources[0].n_hoisted)
    return _render(
        "README.md.in",
        versions=[f"- `{s.name}`: `{s.version}`" for s in sources],
        params=entries(layout.param_names), positive=_positive(layout),
        fields=[f"| `{kind}` | `{f.name}{_dimension(f)}` | "
                f"{_c_type(f.kind, 'real').replace('real', 'T')} | {f.doc} |"
                for kind in ("config", "state", "input", "output") for f in fields[kind]],
        statuses=[f"| `DCL_CONTROLLER_F32_{n}` / `_F64_{n}` | {v} | {m} |"
                  for n, (v, m) in STATUS.items()],
        heading_max=f"{HEADING_MAX:g}", integrators=", ".join(layout.integrators),
        figures=_figures_table(), stable=_stable_table(), margin=f"{MARGIN:g}",
        safety=f"{SAFETY:g}",
        defaults=[f"| `{n}` | " + ", ".join(f"{v:.4g}" for v in getattr(layout.plausible, n))
                  + " |" for n in ("q_max", "nu_max", "ref_max", "xc_max")]
        + [f"| `jump_max` | {layout.plausible.jump_max:.4g} |"],
    )


def write_firmware(folder: str | Path) -> list[Path]:
    """Write every controller's firmware files and their README into ``folder``
    (together, each checked by the strict compile first: whole or not at all): the
    paper's as ``dcl_controller_f32/f64``, the others beside them under their own
    prefix, with the same guards, limits and status."""
    folder = Path(folder)
    files = {}
    for controller in CONTROLLERS.values():
        for src in firmware_sources(controller_layout(controller)):
            files[folder / f"{src.name}.c"] = src.source.encode()
            files[folder / f"{src.name}.h"] = src.header.encode()
    files[folder / "README.md"] = _readme(paper_layout(), firmware_sources()).encode()
    return atomic_write_files(files, check=check_strict)

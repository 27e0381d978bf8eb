"""Cross-compiling and measuring the firmware step (``make firmware``).

Both firmware files are compiled for their microcontroller (f32: Cortex-M4F,
``fpv4-sp-d16``; f64: Cortex-M7, ``fpv5-d16``) with warnings as errors and
``-fno-math-errno``, their undefined symbols listed, and init + step linked into a
minimal bare-metal program (``--gc-sections``, no C runtime: its own ``_start`` and
Linux system calls for output and exit); the .text, .rodata, .data and .bss of what is
linked are read from the linker map.  ``qemu-arm -cpu max`` runs the same Thumb-2 code
in user mode (a Cortex-M CPU would abort there) with ``-singlestep -d exec,nochain``
(one log line per executed instruction): each call is counted entry to return
(:mod:`.cycles`), init apart, over the samples of the paper's run and the adversarial
cases of :mod:`.firmware_cases` (every branch; each case's status is checked), typical
(the median of the samples) and worst, with cycles estimated from the trace by the
documented costs of :mod:`.cycles`.  The stack is painted before the calls and scanned
after.

The toolchain is Debian's: ``apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi
qemu-user``.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..codegen.firmware import (
    PRECISIONS,
    TARGETS,
    FirmwareSource,
    Status,
    controller_layout,
    firmware_sources,
)
from ..codegen.firmware.layout import STABLE_PERIODS_PATH
from ..codegen.flags import FIRMWARE_CFLAGS
from ..controllers import CONTROLLERS
from ..controllers.closed_loop import plant_rk4_step, reference_function, reference_input
from ..controllers.layout import PLANT_STATE
from ..core.reference import REFERENCES
from ..fileio import atomic_write_text
from ..runtime.firmware import FirmwareController, stable_rates
from ..sim.firmware_loop import first_output, run_firmware_loop
from ..sim.scenario_toml import paper_scenario
from .cycles import M4_CYCLES, M7_CYCLES, Call, calls, cycles, disassembly
from .firmware_cases import MODES, Case, adversarial_cases

__all__ = [
    "DEBIAN_PACKAGES",
    "TOOLS",
    "CPU_FLAGS",
    "WARNINGS",
    "ToolchainMissing",
    "missing_tools",
    "budget_rows",
    "budget_table",
    "cross_flags",
    "compile_object",
    "undefined_symbols",
    "measure",
    "measure_one",
    "measure_controllers",
    "measurement_samples",
    "missed_targets",
    "record_stable_periods",
    "summary",
    "write_figures",
]

DEBIAN_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-user")
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump", "qemu-arm")
#: Target CPU and FPU per precision.
CPU_FLAGS = {
    "f32": ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
    "f64": ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"),
}
WARNINGS = ("-O2", *FIRMWARE_CFLAGS)
#: Symbols that would mean double-precision code in the f32 object.
DOUBLE_SYMBOLS = re.compile(r"^(__aeabi_[dfl]2|__aeabi_d|sin$|cos$|tan$|tanh$|sqrt$|exp$|"
                            r"log$|pow$|atan2?$)")
_STACK_PAINT = 2048  # bytes painted below the caller's frame


class ToolchainMissing(RuntimeError):
    """The cross toolchain or qemu is not installed; the message says what to install."""


def missing_tools() -> str | None:
    """None when the toolchain is complete, else a message naming what to install."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if not missing:
        libm = subprocess.run(["arm-none-eabi-gcc", *CPU_FLAGS["f32"], "-print-file-name=libm.a"],
                              capture_output=True, text=True).stdout.strip()
        if not Path(libm).is_file():
            missing = ["newlib's libm.a"]
    if not missing:
        return None
    return (f"missing {', '.join(missing)}: install the Debian packages "
            f"`apt-get install {' '.join(DEBIAN_PACKAGES)}`")


def _require_tools() -> None:
    message = missing_tools()
    if message:
        raise ToolchainMissing(message)


def cross_flags(precision: str) -> list[str]:
    """The compiler flags of a firmware file for its target."""
    return [*CPU_FLAGS[precision], *WARNINGS, "-ffp-contract=off", "-fno-math-errno",
            "-ffunction-sections", "-fdata-sections"]


def _run(cmd: Sequence[str], **kwargs) -> subprocess.CompletedProcess:
    proc = subprocess.run(list(cmd), capture_output=True, text=True, **kwargs)
    if proc.returncode != 0:
        raise RuntimeError(f"`{' '.join(map(str, cmd))}` failed ({proc.returncode}):\n"
                           f"{proc.stderr.strip()}")
    return proc


def _write_sources(src: FirmwareSource, folder: Path) -> Path:
    (folder / f"{src.name}.h").write_text(src.header)
    path = folder / f"{src.name}.c"
    path.write_text(src.source)
    return path


def compile_object(src: FirmwareSource, folder: str | Path) -> tuple[Path, dict[str, int]]:
    """Cross-compile one firmware file in ``folder``: the object and the stack of each
    function by ``-fstack-usage`` [B]."""
    _require_tools()
    folder = Path(folder)
    c_file = _write_sources(src, folder)
    obj = folder / f"{src.name}.o"
    _run(["arm-none-eabi-gcc", *cross_flags(src.precision), "-fstack-usage", "-c",
          str(c_file), "-o", str(obj)], cwd=folder)
    stack = {}
    for line in (folder / f"{src.name}.su").read_text().splitlines():
        where, size, _ = line.split("\t")
        stack[where.rsplit(":", 1)[-1]] = int(size)
    return obj, stack


def undefined_symbols(obj: str | Path) -> list[str]:
    """The symbols an object needs from elsewhere (libm, libgcc, ...)."""
    out = _run(["arm-none-eabi-nm", "-u", str(obj)]).stdout
    return sorted(line.split()[-1] for line in out.splitlines() if line.strip())


def _array(values: Sequence[float], ctype: str) -> str:
    suffix = "f" if ctype == "float" else ""
    text = lambda v: ("NAN" if math.isnan(v) else f"{float(v)!r}{suffix}")  # noqa: E731
    return "{" + ", ".join(text(float(v)) for v in values) + "}"


def _case_rows(src: FirmwareSource, cases: Sequence[Case]) -> str:
    ctype = src.ctype
    rows = []
    for case in cases:
        state = (f"{_array(case.xc, ctype)}, " if len(case.xc) else "") + \
            f"{_array([case.theta_e], ctype)[1:-1]}, {case.tag}u"
        rows.append(f"  {{{{{_array(case.q, ctype)}, {_array(case.nu, ctype)}, "
                    f"{_array(case.ref, ctype)}, {_array([case.dt], ctype)[1:-1]}}}, "
                    f"{{{state}}}, {_array(case.tau_max, ctype)}, {MODES[case.mode]}}}")
    return ",\n".join(rows)


#: The harness's one way out: a Linux system call (write, exit) from Thumb code.
_SYS_CALL = """\
static long sys_call(long number, long a, long b, long c) {
  register long r0 __asm__("r0") = a;
  register long r1 __asm__("r1") = b;
  register long r2 __asm__("r2") = c;
  register long r7 __asm__("r7") = number;
  __asm__ volatile("svc #0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
  return r0;
}
"""


def _harness(src: FirmwareSource, cases: Sequence[Case], p: np.ndarray, dt_max: float) -> str:
    """A bare-metal program: init, then one step per case (its limits set first through
    the setter), each call from the harness function ``run``; prints one character per
    case (its status), then the stack used, and exits with 0."""
    pre, T = src.name, src.ctype
    return f"""\
#include <math.h>
#include <stdint.h>
#include "{pre}.h"

typedef struct {{
  {pre}_input in;
  {pre}_state state;
  {T} tau_max[2];
  unsigned char mode;
}} case_t;

#define N_CASES {len(cases)}
static const case_t cases[N_CASES] = {{
{_case_rows(src, cases)}
}};
static const {T} p[{pre.upper()}_N_PARAMS] = {_array(p, T)};
static {pre}_config cfg, other;
static {pre}_state state;
static {pre}_input in;
static {pre}_output out;
static char statuses[N_CASES + 1];
volatile {T} sink;

{_SYS_CALL}
__attribute__((noinline)) static void run(void) {{
  int k;
  for (k = 0; k < N_CASES; ++k) {{
    const {pre}_config *c = &cfg;
    int status;
    if ({pre}_set_tau_max(&cfg, cases[k].tau_max) != 0) sys_call(1, 3, 0, 0);
    in = cases[k].in;
    state = cases[k].state;
    if (cases[k].mode == 2) {{
      unsigned char *b = (unsigned char *)&other;
      unsigned i;
      for (i = 0; i < sizeof other; ++i) b[i] = 0;
      c = &other;
    }} else if (cases[k].mode == 3) {{
      other = cfg;
      ((unsigned char *)&other)[5] ^= 0x10u;
      c = &other;
    }}
    status = {pre}_step(c, &state, &in, cases[k].mode == 1 ? 0 : &out);
    statuses[k] = (char)('A' + status);
    sink = out.tau[0];
  }}
  statuses[N_CASES] = '\\n';
  sys_call(4, 1, (long)statuses, N_CASES + 1);
}}

void harness(void) {{
  char text[24];
  uint32_t *top, *low;
  unsigned used, n = 0, len = 0;
  const {T} limit[2] = {{({T})1e30, ({T})1e30}};
  if ({pre}_init(p, limit, ({T}){dt_max!r}, 0u, &cfg) != 0) sys_call(1, 2, 0, 0);
  __asm__ volatile("mov %0, sp" : "=r"(top));
  for (low = top - {_STACK_PAINT // 4}; low < top - 8; ++low) *low = 0xA5A5A5A5u;
  run();
  for (low = top - {_STACK_PAINT // 4}; low < top - 8 && *low == 0xA5A5A5A5u; ++low) {{}}
  used = (unsigned)((top - low) * 4);
  do {{ text[len++] = (char)('0' + used % 10); used /= 10; }} while (used);
  {{ char line[32]; while (len) line[n++] = text[--len]; line[n++] = '\\n';
    sys_call(4, 1, (long)line, (long)n); }}
  sys_call(1, 0, 0, 0);
}}

__asm__(".text\\n.global _start\\n.type _start, %function\\n.thumb_func\\n_start:\\n"
        "  bl harness\\n");
"""


def _trace(elf: Path, folder: Path) -> tuple[list[Call], str]:
    """The calls of one run of the harness (init and step, entry to return) and what it
    printed."""
    log = folder / "exec.log"
    proc = _run(["qemu-arm", "-cpu", "max", "-singlestep", "-d", "exec,nochain", "-D", str(log),
                 str(elf)])
    name = elf.stem.replace("harness_", "")
    with open(log, "rb") as fh:
        found = calls(fh, [f"{name}_init", f"{name}_step"], ["run", "harness"])
    log.unlink()
    return found, proc.stdout


#: An input section line of a linker map: name, (newline,) address, size, file.
_INPUT_SECTION = re.compile(
    r"^ (\.(?:text|rodata|data|bss)[\w.]*)\s*(?:\n\s+)?0x[0-9a-f]+\s+0x([0-9a-f]+)\s+(\S+)",
    re.MULTILINE)


def _pulled_sections(map_text: str, obj: Path, needs: Sequence[str]
                     ) -> dict[str, dict[str, int]]:
    """From a linker map: the sizes [B] of the .text, .rodata, .data and .bss input
    sections of ``obj`` and of every archive member linked for it (for one of its
    undefined symbols ``needs``, or for such a member), by section name (``name`` or
    ``member:name``)."""
    parts = map_text.split("Archive member included", 1)
    members = parts[1].split("\n\n", 2)[1] if len(parts) > 1 else ""
    found = re.findall(r"^(\S+)\n\s+(\S+) \((\S+)\)", members, re.MULTILINE)
    referrer = {member: by for member, by, _ in found}
    pulled = {str(obj)} | {member for member, _, symbol in found if symbol in needs}
    changed = True
    while changed:
        new = {m for m, by in referrer.items() if by in pulled} - pulled
        pulled |= new
        changed = bool(new)
    sections: dict[str, dict[str, int]] = {"text": {}, "rodata": {}, "data": {}, "bss": {}}
    for name, size, where in _INPUT_SECTION.findall(map_text):
        if where in pulled and int(size, 16):
            label = name if where == str(obj) else f"{where.rsplit('(', 1)[-1][:-1]}:{name}"
            sections[name[1:].split(".", 1)[0]][label] = int(size, 16)
    return sections


def _link(src: FirmwareSource, obj: Path, harness: str, folder: Path) -> tuple[Path, Path]:
    source = folder / f"harness_{src.name}.c"
    source.write_text(harness)
    elf, map_file = folder / f"harness_{src.name}.elf", folder / f"harness_{src.name}.map"
    _run(["arm-none-eabi-gcc", *CPU_FLAGS[src.precision], "-O2", "-std=c99",
          "-ffunction-sections", "-fdata-sections", "-nostartfiles", "-Wl,--gc-sections",
          f"-Wl,-Map={map_file}", f"-I{folder}", str(source), str(obj), "-lm", "-lc",
          "-lgcc", "-o", str(elf)], cwd=folder)
    return elf, map_file


def _call_figures(src: FirmwareSource, cases: Sequence[Case], found: list[Call],
                  code: dict) -> dict:
    """Instructions and estimated cycles per call: typical (the median of the run's
    samples), worst (over every case), per branch, and of init."""
    inits = [c for c in found if c.entry.endswith("_init")]
    steps = [c for c in found if c.entry.endswith("_step")]
    if len(inits) != 1 or len(steps) != len(cases):
        raise RuntimeError(f"the trace holds {len(inits)} init and {len(steps)} step calls, "
                           f"expected 1 and {len(cases)}")
    tables = {"m4": M4_CYCLES, "m7": M7_CYCLES} if src.precision == "f32" else \
        {"m7": M7_CYCLES}
    figures: dict = {"instructions_init": inits[0].instructions, "cases": len(cases)}
    by_case: dict[str, dict[str, int]] = {}
    for case, call in zip(cases, steps, strict=True):
        row = {"instructions": call.instructions,
               **{f"cycles_{k}": cycles(call, code, t) for k, t in tables.items()}}
        best = by_case.setdefault(case.label, dict.fromkeys(row, 0))
        for key, value in row.items():
            best[key] = max(best[key], value)
    typical = [(c, call) for c, call in zip(cases, steps, strict=True) if c.label == "typical"]
    for key in ("instructions", *(f"cycles_{k}" for k in tables)):
        values = [call.instructions if key == "instructions" else
                  cycles(call, code, tables[key.split("_")[1]]) for _, call in typical]
        figures[f"{key}_typical"] = int(np.median(values))
        figures[f"{key}_worst"] = max(row[key] for row in by_case.values())
        figures[f"{key}_worst_case"] = max(by_case, key=lambda label: by_case[label][key])
    figures["by_case"] = by_case
    return figures


def measure_one(src: FirmwareSource, cases: Sequence[Case], p: np.ndarray, dt_max: float,
                folder: Path) -> dict:
    """The figures of one firmware file (see :func:`measure`)."""
    obj, stack = compile_object(src, folder)
    undefined = undefined_symbols(obj)
    elf, map_file = _link(src, obj, _harness(src, cases, p, dt_max), folder)
    sections = _pulled_sections(map_file.read_text(), obj, undefined)
    text = sections["text"]
    step_text = {k: v for k, v in text.items()
                 if not k.endswith(("_init", "_build_ok", "_reset", "_reseed_heading",
                                    "_set_tau_max", "_set_dt_max", "_set_plausibility"))}
    found, printed = _trace(elf, folder)
    lines = printed.split()
    got = [Status(ord(ch) - ord("A")) for ch in lines[0]]
    wrong = [(c.label, c.status.name, s.name) for c, s in zip(cases, got, strict=True)
             if s != c.status]
    if wrong:
        raise RuntimeError(f"cases returned the wrong status (label, expected, got): {wrong}")
    code = disassembly(_run(["arm-none-eabi-objdump", "-d", str(elf)]).stdout)
    return {
        "cflags": cross_flags(src.precision),
        "undefined_symbols": undefined,
        "double_symbols": [s for s in undefined if DOUBLE_SYMBOLS.match(s)],
        "text_bytes": sum(step_text.values()),
        "text_bytes_with_init": sum(text.values()),
        "text_sections": dict(sorted(text.items())),
        **{f"{kind}_bytes": sum(sections[kind].values()) for kind in ("rodata", "data", "bss")},
        "data_sections": dict(sorted({**sections["data"], **sections["bss"]}.items())),
        "stack_bytes": int(lines[-1]),
        "stack_bytes_static": stack.get(f"{src.name}_step", 0),
        **_call_figures(src, cases, found, code),
    }


def _toolchain_version() -> str:
    gcc = _run(["arm-none-eabi-gcc", "--version"]).stdout.splitlines()[0]
    qemu = _run(["qemu-arm", "--version"]).stdout.splitlines()[0]
    return f"{gcc}; {qemu}"


def measure(samples: dict[str, np.ndarray], p: np.ndarray, tau_max: float,
            sources: Sequence[FirmwareSource] | None = None, controller: str = "paper",
            cache_dir: str | Path = "build/cache") -> dict:
    """Cross-compile, link and run both firmware files; the figures per precision.

    ``samples`` holds K inputs (``q`` (K, 3), ``nu`` (K, 2), ``ref`` (K, 9), ``dt`` (K,))
    with the controller state each was met with (``xc`` (K, n), ``theta_e`` (K,)); ``p``
    the parameters; ``tau_max`` the limit [N m] of the saturating cases; ``sources`` the
    firmware pair of ``controller`` (default: the paper's).  The calls counted are the
    samples and the adversarial cases of
    :func:`dcl_sym.studies.firmware_cases.adversarial_cases`, each checked for its status.
    """
    _require_tools()
    sources = sources or firmware_sources()
    host = FirmwareController("f64", controller=controller, cache_dir=cache_dir)
    cases = adversarial_cases(samples, host, tau_max)
    dt_max = host.layout.dt_stable[0]
    figures: dict = {"toolchain": _toolchain_version(), "tau_max_saturated": tau_max,
                     "cycle_tables": {"m4": M4_CYCLES.name, "m7": M7_CYCLES.name}}
    with tempfile.TemporaryDirectory(prefix="dcl_firmware_") as tmp:
        for src in sources:
            folder = Path(tmp, src.precision)
            folder.mkdir()
            figures[src.precision] = measure_one(src, cases, p, dt_max, folder)
    return figures


#: The memory budgets of both precisions: figure -> largest value (the others are the
#: f32 step's, :data:`dcl_sym.codegen.firmware.TARGETS`).
_MEMORY_TARGETS = {"data_bytes": 0, "bss_bytes": 0}


def budget_rows(figures: dict, precision: str = "f32") -> list[tuple[str, int, int]]:
    """(figure, value, target) of each budget of one precision of :func:`measure`'s
    figures: :data:`dcl_sym.codegen.firmware.TARGETS` for f32, no .data or .bss in
    either; a budget is met when value <= target."""
    targets = {**(TARGETS if precision == "f32" else {}), **_MEMORY_TARGETS}
    return [(key, figures[precision][key], limit) for key, limit in targets.items()]


def missed_targets(figures: dict) -> list[str]:
    """The targets the figures miss (:func:`budget_rows` of each precision measured; no
    double symbol in the f32 step), each as ``"<precision> <figure> = <value> >
    <target>"``."""
    failed = []
    for precision in (p for p in PRECISIONS if p in figures):
        failed += [f"{precision} {key} = {value} > {limit}"
                   for key, value, limit in budget_rows(figures, precision) if value > limit]
    if figures["f32"]["double_symbols"]:
        failed.append(f"f32 needs double symbols {figures['f32']['double_symbols']}")
    return failed


def measure_controllers(names: Sequence[str] | None = None, count: int = 32,
                        duration: float | None = None, tau_max: float = 10.0,
                        cache_dir: str | Path = "build/cache") -> dict[str, dict]:
    """The f32 step of each controller of ``names`` (default: every shipped one) at its
    defaults, measured as :func:`measure` measures the paper's: on ``count`` samples of
    the controller's own run of the paper's scenario (its first ``duration`` [s],
    default all of it) and the adversarial cases, ``tau_max`` [N m] the limit of the
    saturating ones.  Returns name -> figures (``"toolchain"``, ``"f32"``), which
    :func:`budget_rows`, :func:`missed_targets` and :func:`budget_table` read."""
    found = {}
    for name in names or list(CONTROLLERS):
        controller = CONTROLLERS[name]
        samples = measurement_samples(count, cache_dir, name, duration)
        f32 = firmware_sources(controller_layout(controller))[0]
        found[name] = measure(samples, controller.param_vector(), tau_max, [f32],
                              controller=name, cache_dir=cache_dir)
    return found


def budget_table(measured: dict[str, dict]) -> list[str]:
    """:func:`measure_controllers`' figures as a table, one line per controller: each
    budget's value and whether it is met (``dcl-sym firmware --every-controller``)."""
    rows = {name: budget_rows(figures) for name, figures in measured.items()}
    heads = [f"{key} <= {limit:,}" for key, _, limit in next(iter(rows.values()))]
    cells = {name: [f"{value:,} {'met' if value <= limit else 'MISSED'}"
                    for _, value, limit in row] for name, row in rows.items()}
    widths = [max(len(text) for text in column)
              for column in zip(heads, *cells.values(), strict=True)]
    first = max(map(len, ["controller", *rows]))
    return ["  ".join([label.ljust(first), *(text.ljust(w) for text, w in
                                             zip(texts, widths, strict=True))]).rstrip()
            for label, texts in [("controller", heads), *cells.items()]]


def summary(figures: dict) -> list[str]:
    """One line of figures per precision, as ``dcl-sym firmware`` prints them."""
    lines = []
    for precision in PRECISIONS:
        fig = figures[precision]
        estimates = ", ".join(f"{fig[f'cycles_{cpu}_typical']} / {fig[f'cycles_{cpu}_worst']} "
                              f"estimated {cpu.upper()} cycles" for cpu in ("m4", "m7")
                              if f"cycles_{cpu}_worst" in fig)
        lines.append(
            f"{precision}: {fig['instructions_typical']} instructions per call typical, "
            f"{fig['instructions_worst']} worst ({fig['instructions_worst_case']}); "
            f"{estimates}; init {fig['instructions_init']}; .text {fig['text_bytes']} B "
            f"({fig['text_bytes_with_init']} B with init and setters), .rodata "
            f"{fig['rodata_bytes']} B, .data {fig['data_bytes']} B, .bss {fig['bss_bytes']} B, "
            f"stack {fig['stack_bytes']} B, undefined: "
            f"{', '.join(fig['undefined_symbols']) or 'none'}")
    return lines


def record_stable_periods(path: str | Path | None = None) -> Path:
    """Record every controller's lowest stable rate per measurement lag (0 .. LAGS - 1
    samples of nu lag; :func:`dcl_sym.runtime.firmware.stable_rates`), which bound
    the firmware's dt_max (:func:`dcl_sym.codegen.firmware.layout.stable_periods`)."""
    recorded = {name: {"measurement": "nu", "lowest_stable_rate_hz": list(
        stable_rates(controller))} for name, controller in CONTROLLERS.items()}
    return atomic_write_text(path or STABLE_PERIODS_PATH,
                             json.dumps(recorded, indent=2, sort_keys=True) + "\n")


def write_figures(figures: dict, path: str | Path) -> Path:
    """Write the figures as JSON (atomically)."""
    return atomic_write_text(path, json.dumps(figures, indent=2, sort_keys=True) + "\n")


def measurement_samples(count: int = 32, cache_dir: str | Path = "build/cache",
                        controller: str = "paper", duration: float | None = None
                        ) -> dict[str, np.ndarray]:
    """``count`` inputs of the paper's run at 1 kHz under ``controller`` (its f64
    firmware step with its default gains, the plant and the reference as CasADi
    functions), evenly spread over the run (its first ``duration`` [s], default all of
    it), each with the controller state it was met with: what ``make firmware``
    measures the step on."""

    scenario = paper_scenario().with_controller(controller)
    if duration is not None:  # the disturbance steps starting later never act in it
        scenario = replace(scenario, T=duration, **{side: replace(
            getattr(scenario, side), steps=tuple(step for step in getattr(scenario, side).steps
                                                 if step[0] < duration))
            for side in ("left", "right")})
    ref_fun = reference_function(REFERENCES[scenario.reference])
    run = run_firmware_loop(FirmwareController("f64", cache_dir=cache_dir,
                                               controller=controller), scenario,
                            plant_rk4_step(REFERENCES[scenario.reference]), ref_fun)
    picks = np.linspace(1, len(run["t"]) - 1, count).astype(int)
    q, ref = [], []
    for k in picks:
        signals = first_output(ref_fun(run["t"][k]))
        Y = run["Y"][k]
        q.append(Y[PLANT_STATE["q"]])
        ref.append(reference_input(signals, Y[PLANT_STATE["theta_r"]]))
    return {"q": np.array(q), "nu": run["Y"][picks, PLANT_STATE["nu"]], "ref": np.array(ref),
            "dt": np.full(count, 1e-3), "xc": run["xc"][picks - 1],
            "theta_e": run["theta_e"][picks - 1]}

"""Cross-compiling and measuring the firmware step (``make firmware``).

Both firmware files are compiled for their microcontroller (f32: Cortex-M4F,
``fpv4-sp-d16``; f64: Cortex-M7, ``fpv5-d16``) with warnings as errors, their undefined
symbols listed, and init + step linked into a minimal bare-metal program
(``--gc-sections``, no C runtime: its own ``_start`` and Linux system calls for output and
exit).  ``qemu-arm -cpu max`` runs the same Thumb-2 code in user mode (a Cortex-M CPU
would abort there): executed instructions are counted with ``-singlestep -d
exec,nochain`` (one log line per instruction) for calls on samples of the paper's run
minus the same program making no call, and the stack is painted before the calls and
scanned after.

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
from pathlib import Path

import numpy as np

from ..codegen.firmware import FirmwareSource, firmware_sources
from ..codegen.flags import FIRMWARE_CFLAGS
from ..controllers.closed_loop import plant_rk4_step, reference_function, reference_input
from ..core.reference import REFERENCES
from ..fileio import atomic_write_text
from ..runtime.firmware import FirmwareController
from ..sim.firmware_loop import first_output, run_firmware_loop
from ..sim.scenario_toml import paper_scenario

__all__ = [
    "DEBIAN_PACKAGES",
    "TOOLS",
    "CPU_FLAGS",
    "WARNINGS",
    "ToolchainMissing",
    "missing_tools",
    "cross_flags",
    "compile_object",
    "undefined_symbols",
    "measure",
    "measure_one",
    "measurement_samples",
    "write_figures",
]

DEBIAN_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-user")
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-nm", "qemu-arm")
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
    return [*CPU_FLAGS[precision], *WARNINGS, "-ffunction-sections", "-fdata-sections"]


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
    return "{" + ", ".join(f"{float(v)!r}{suffix}" for v in values) + "}"


def _harness(src: FirmwareSource, samples: dict[str, np.ndarray], p: np.ndarray,
             tau_max: float) -> str:
    """A bare-metal program: init, then (argv[1]: 0 none, 1 the samples, 2 the samples
    turned 1,000 times, 3 the samples with a torque limit of ``tau_max``) one step per
    sample from its recorded state; prints the stack used and exits with 0."""
    n, ctype = len(samples["dt"]), src.ctype
    rows = []
    for k in range(n):
        rows.append("  {" + ", ".join(_array(samples[f][k], ctype) for f in ("q", "nu", "ref"))
                    + f", {float(samples['dt'][k])!r}" + ("f}" if ctype == "float" else "}"))
    states = ["  {" + _array(samples["xc"][k], ctype) + ", "
              + f"{float(samples['theta_e'][k])!r}" + ("f}" if ctype == "float" else "}")
              for k in range(n)]
    pre, T = src.name, ctype
    rows_text, states_text = ",\n".join(rows), ",\n".join(states)
    turns = f"{2000 * math.pi!r}" + ("f" if ctype == "float" else "")
    limit = f"{tau_max!r}" + ("f" if ctype == "float" else "")
    return f"""\
#include <stdint.h>
#include "{pre}.h"

#define N_SAMPLES {n}
static const {pre}_input samples[N_SAMPLES] = {{
{rows_text}
}};
static const {pre}_state states[N_SAMPLES] = {{
{states_text}
}};
static const {T} p[{pre.upper()}_N_PARAMS] = {_array(p, ctype)};
static {pre}_config cfg;
static {pre}_state state;
static {pre}_input in;
static {pre}_output out;
volatile {T} sink;

static long sys_call(long number, long a, long b, long c) {{
  register long r0 __asm__("r0") = a;
  register long r1 __asm__("r1") = b;
  register long r2 __asm__("r2") = c;
  register long r7 __asm__("r7") = number;
  __asm__ volatile("svc #0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
  return r0;
}}

__attribute__((noinline)) static void run(int mode) {{
  int k, i;
  for (k = 0; k < N_SAMPLES; ++k) {{
    in = samples[k];
    state = states[k];
    if (mode == 2) {{ in.q[2] += {turns}; in.ref[2] += {turns}; }}
    if ({pre}_step(&cfg, &state, &in, &out) != 0) sys_call(1, 10 + k, 0, 0);
    for (i = 0; i < 2; ++i) sink = out.tau[i];
  }}
}}

void harness(int argc, char **argv) {{
  const int mode = argc > 1 ? argv[1][0] - '0' : 0;
  char text[24];
  uint32_t *top, *low;
  unsigned used, n = 0, len = 0;
  {T} limit[2] = {{{limit}, {limit}}};
  if (mode != 3) limit[0] = limit[1] = ({T})1e30;
  if ({pre}_init(p, limit, ({T})0.05, &cfg) != 0) sys_call(1, 2, 0, 0);
  __asm__ volatile("mov %0, sp" : "=r"(top));
  for (low = top - {_STACK_PAINT // 4}; low < top - 8; ++low) *low = 0xA5A5A5A5u;
  if (mode > 0) run(mode);
  for (low = top - {_STACK_PAINT // 4}; low < top - 8 && *low == 0xA5A5A5A5u; ++low) {{}}
  used = (unsigned)((top - low) * 4);
  do {{ text[len++] = (char)('0' + used % 10); used /= 10; }} while (used);
  {{ char line[32]; while (len) line[n++] = text[--len]; line[n++] = '\\n';
    sys_call(4, 1, (long)line, (long)n); }}
  sys_call(1, 0, 0, 0);
}}

__asm__(".text\\n.global _start\\n.type _start, %function\\n.thumb_func\\n_start:\\n"
        "  ldr r0, [sp]\\n  add r1, sp, #4\\n  bl harness\\n");
"""


def _count(elf: Path, mode: int, folder: Path) -> tuple[int, int]:
    """(executed instructions, stack bytes) of one run of the harness."""
    log = folder / f"exec{mode}.log"
    proc = _run(["qemu-arm", "-cpu", "max", "-singlestep", "-d", "exec,nochain", "-D", str(log),
                 str(elf), str(mode)])
    with open(log, "rb") as fh:
        count = sum(chunk.count(b"Trace ") for chunk in iter(lambda: fh.read(1 << 20), b""))
    log.unlink()
    return count, int(proc.stdout.split()[-1])


#: An input section line of a linker map: name, (newline,) address, size, file.
_INPUT_SECTION = re.compile(
    r"^ (\.(?:text|rodata)[\w.]*)\s*(?:\n\s+)?0x[0-9a-f]+\s+0x([0-9a-f]+)\s+(\S+)",
    re.MULTILINE)


def _pulled_sections(map_text: str, obj: Path, needs: Sequence[str]
                     ) -> dict[str, dict[str, int]]:
    """From a linker map: the sizes [B] of the .text and .rodata input sections of ``obj``
    and of every archive member linked for it (for one of its undefined symbols ``needs``,
    or for such a member), by section name (``name`` or ``member:name``)."""
    members = map_text.split("Archive member included", 1)[1].split("\n\n", 2)[1]
    found = re.findall(r"^(\S+)\n\s+(\S+) \((\S+)\)", members, re.MULTILINE)
    referrer = {member: by for member, by, _ in found}
    pulled = {str(obj)} | {member for member, _, symbol in found if symbol in needs}
    changed = True
    while changed:
        new = {m for m, by in referrer.items() if by in pulled} - pulled
        pulled |= new
        changed = bool(new)
    sections: dict[str, dict[str, int]] = {"text": {}, "rodata": {}}
    for name, size, where in _INPUT_SECTION.findall(map_text):
        if where in pulled and int(size, 16):
            label = name if where == str(obj) else f"{where.rsplit('(', 1)[-1][:-1]}:{name}"
            sections["text" if name.startswith(".text") else "rodata"][label] = int(size, 16)
    return sections


def measure_one(src: FirmwareSource, samples: dict[str, np.ndarray], p: np.ndarray,
                tau_max: float, folder: Path) -> dict:
    """The figures of one firmware file (see :func:`measure`)."""
    obj, stack = compile_object(src, folder)
    undefined = undefined_symbols(obj)
    harness = folder / f"harness_{src.precision}.c"
    harness.write_text(_harness(src, samples, p, tau_max))
    elf = folder / f"harness_{src.precision}.elf"
    map_file = folder / f"harness_{src.precision}.map"
    _run(["arm-none-eabi-gcc", *CPU_FLAGS[src.precision], "-O2", "-std=c99",
          "-ffunction-sections", "-fdata-sections", "-nostartfiles", "-Wl,--gc-sections",
          f"-Wl,-Map={map_file}", f"-I{folder}", str(harness), str(obj), "-lm", "-lc",
          "-lgcc", "-o", str(elf)], cwd=folder)
    sections = _pulled_sections(map_file.read_text(), obj, undefined)
    text = sections["text"]
    step_text = {k: v for k, v in text.items() if not k.endswith(("_init", "_reset"))}
    n = len(samples["dt"])
    base, _ = _count(elf, 0, folder)
    counts = {mode: _count(elf, mode, folder) for mode in (1, 2, 3)}
    per_call = {mode: round((c - base) / n) for mode, (c, _) in counts.items()}
    return {
        "cflags": cross_flags(src.precision),
        "undefined_symbols": undefined,
        "double_symbols": [s for s in undefined if DOUBLE_SYMBOLS.match(s)],
        "text_bytes": sum(step_text.values()),
        "text_bytes_with_init": sum(text.values()),
        "text_sections": dict(sorted(text.items())),
        "rodata_bytes": sum(sections["rodata"].values()),
        "stack_bytes": max(s for _, s in counts.values()),
        "stack_bytes_static": stack.get(f"{src.name}_step", 0),
        "instructions_per_call": per_call[1],
        "instructions_per_call_1000_turns": per_call[2],
        "instructions_per_call_saturated": per_call[3],
        "samples": n,
    }


def _toolchain_version() -> str:
    gcc = _run(["arm-none-eabi-gcc", "--version"]).stdout.splitlines()[0]
    qemu = _run(["qemu-arm", "--version"]).stdout.splitlines()[0]
    return f"{gcc}; {qemu}"


def measure(samples: dict[str, np.ndarray], p: np.ndarray, tau_max: float,
            sources: Sequence[FirmwareSource] | None = None) -> dict:
    """Cross-compile, link and run both firmware files; the figures per precision.

    ``samples`` holds K inputs (``q`` (K, 3), ``nu`` (K, 2), ``ref`` (K, 9), ``dt`` (K,))
    with the controller state each was met with (``xc`` (K, n), ``theta_e`` (K,)); ``p``
    the parameters; ``tau_max`` the limit [N m] of the saturating run; ``sources`` the
    firmware pair of the controller measured (default: the paper's).
    """
    _require_tools()
    sources = sources or firmware_sources()
    figures: dict = {"toolchain": _toolchain_version(), "tau_max_saturated": tau_max}
    with tempfile.TemporaryDirectory(prefix="dcl_firmware_") as tmp:
        for src in sources:
            folder = Path(tmp, src.precision)
            folder.mkdir()
            figures[src.precision] = measure_one(src, samples, p, tau_max, folder)
    return figures


def write_figures(figures: dict, path: str | Path) -> Path:
    """Write the figures as JSON (atomically)."""
    return atomic_write_text(path, json.dumps(figures, indent=2, sort_keys=True) + "\n")


def measurement_samples(count: int = 32, cache_dir: str | Path = "build/cache",
                        controller: str = "paper") -> dict[str, np.ndarray]:
    """``count`` inputs of the paper's run at 1 kHz under ``controller`` (its f64
    firmware step with its default gains, the plant and the reference as CasADi
    functions), evenly spread over the run, each with the controller state it was met
    with: what ``make firmware`` measures the step on."""

    scenario = paper_scenario().with_controller(controller)
    ref_fun = reference_function(REFERENCES[scenario.reference])
    run = run_firmware_loop(FirmwareController("f64", cache_dir=cache_dir,
                                               controller=controller), scenario,
                            plant_rk4_step(REFERENCES[scenario.reference]), ref_fun)
    picks = np.linspace(1, len(run["t"]) - 1, count).astype(int)
    q, ref = [], []
    for k in picks:
        signals = first_output(ref_fun(run["t"][k]))
        Y = run["Y"][k]
        q.append(Y[0:3])
        ref.append(reference_input(signals, Y[5]))
    return {"q": np.array(q), "nu": run["Y"][picks, 3:5], "ref": np.array(ref),
            "dt": np.full(count, 1e-3), "xc": run["xc"][picks - 1],
            "theta_e": run["theta_e"][picks - 1]}

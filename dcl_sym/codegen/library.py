"""The generated C library (``make codegen``): what is generated, its docs and manifest.

Everything compiled is built from the same symbolic functions the verifier checks.
The C is plain C99 with caller-provided work memory (sizes from the ``*_work``
functions of the generated headers), one source pair per library, so that adding a
controller adds files and leaves every other generated file as it was:

- ``dcl_common.c/.h`` (double): what every controller shares, the reference generators
  and, per reference, the plant with the torque held (the sampled controller's
  zero-order hold) as a system and as one RK4 step;
- ``dcl_<controller>.c/.h`` (double), for every controller of
  :data:`dcl_sym.controllers.CONTROLLERS`: its continuous law, its discrete step and,
  for every reference, the closed-loop system (rate and recorded outputs in one call)
  with its constants (its subexpressions of the parameters alone, once per run), and
  for a controller with integrators the same under torque limits with anti-windup
  (:attr:`dcl_sym.controllers.closed_loop.ClosedLoop.system_name`);
- ``dcl_common.md``, ``dcl_<controller>.md``: each library's functions, their inputs and
  outputs with sizes and units; ``README.md`` the conventions they share, and
  ``manifest.json`` the index (CasADi version, flags, a SHA-256 of every file and
  function, the functions of each library);
- ``firmware/``: the controller step alone for microcontrollers, in float and double
  (:mod:`dcl_sym.codegen.firmware`).

CasADi's generated functions take every argument whether used or not; the generator
adds ``(void)`` casts so the files compile with ``-Wall -Wextra -Werror -pedantic``.
CasADi prefixes each file's helpers (``casadi_sq`` ...) with the file's name, so every
file compiles alone and any of them link together.  Compiling and loading back is
:mod:`dcl_sym.codegen.build`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca

from ..controllers import CONTROLLERS, Controller
from ..controllers.closed_loop import (
    PLANT_OUTPUT_NAMES,
    PLANT_PARAM_NAMES,
    PLANT_STATE_NAMES,
    REF_NAMES,
    ClosedLoop,
    controller_function,
    controller_step_function,
    output_layout,
    plant_rk4_step,
    plant_system,
    reference_function,
)
from ..controllers.layout import PLANT_WHEEL_PARAMS
from ..core.reference import REFERENCES, SIGNAL_NAMES
from ..errors import CodegenError
from ..fileio import atomic_write_files, disk_full
from .firmware.emitter import write_firmware
from .flags import STRICT_CFLAGS, check_strict
from .units import unit_table

__all__ = [
    "COMMON",
    "CodegenError",
    "GeneratedLibrary",
    "common_library",
    "controller_library",
    "find",
    "generate",
    "generated_library",
    "write_generated",
]

#: Name of the library every controller shares (references, plant).
COMMON = "dcl_common"


@dataclass(frozen=True)
class GeneratedLibrary:
    """One generated C library: its name, functions, the C source and header, and the
    controller it is of (None for one every controller shares)."""

    name: str
    functions: tuple[ca.Function, ...]
    source: str
    header: str
    real: str
    controller: Controller | None = None


_SIGNATURE = re.compile(
    r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w ]*?\b(\w+)\(([^()]*)\) \{$"
)


def _void_unused(source: str) -> str:
    """Add ``(void)name;`` for every parameter of every function definition, so that
    generated functions that ignore an argument compile under -Wextra -Werror."""
    out = []
    for line in source.splitlines(keepends=True):
        out.append(line)
        match = _SIGNATURE.match(line.rstrip("\n"))
        if not match or match.group(2).strip() in ("", "void"):
            continue
        names = [re.findall(r"\w+", param)[-1] for param in match.group(2).split(",")]
        out.append("  " + " ".join(f"(void){n};" for n in names) + "\n")
    return "".join(out)


def _generate(name: str, functions: Sequence[ca.Function], real: str,
              controller: Controller | None = None) -> GeneratedLibrary:
    opts = {"with_header": True, "casadi_real": real, "verbose": False}
    generator = ca.CodeGenerator(f"{name}.c", opts)
    for f in functions:
        generator.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        generator.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
        header = Path(tmp, f"{name}.h").read_text()
        _check_whole(name, generator.dump(), source, header, [f.name() for f in functions],
                     tmp)
    return GeneratedLibrary(name, tuple(functions), _void_unused(source), header, real,
                            controller)


def generated_library(name: str, functions: Sequence[ca.Function]) -> GeneratedLibrary:
    """A library of ``functions`` generated in double as the shipped ones are, for a
    function the package builds at run time rather than ships (e.g. the system of the
    exponential method, :mod:`dcl_sym.sim.expint`)."""
    return _generate(name, functions, "double")


#: How CasADi closes every file it writes (the end of its ``extern "C"`` block).
_CLOSING = '#ifdef __cplusplus\n} /* extern "C" */\n#endif\n'


def _check_whole(name: str, code: str, source: str, header: str, functions: list[str],
                 tmp: str) -> None:
    """CasADi writes its files without reporting a failed write: check that they are
    whole (the source holds all the code CasADi has in memory, both files end as CasADi
    ends them, the header declares every function), and name a full temporary folder."""
    whole = (code in source and source.endswith(_CLOSING) and header.endswith(_CLOSING)
             and all(f"int {f}(" in header for f in functions))
    if whole:
        return
    need = 2 * len(code.encode())  # the source, and its header (always smaller)
    if shutil.disk_usage(tmp).free < need:
        raise disk_full(Path(tmp).parent, f"generating `{name}.c` and `{name}.h`", need,
                        "free some space there or set TMPDIR to a folder with room")
    raise CodegenError(f"CasADi wrote an incomplete {name}.c or {name}.h in {tmp} "
                       f"({len(source)} and {len(header)} bytes, the code alone is "
                       f"{len(code)}); check the temporary folder (TMPDIR)")


@cache
def common_library() -> GeneratedLibrary:
    """What every controller shares: the reference generators and, per reference, the
    plant with the torque held, as a system and as one RK4 step (cached)."""
    functions = [reference_function(ref) for ref in REFERENCES.values()]
    for ref in REFERENCES.values():
        functions += [plant_system(ref), plant_rk4_step(ref), plant_system(ref, wheels=True)]
    return _generate(COMMON, functions, "double")


@cache
def controller_library(controller: Controller) -> GeneratedLibrary:
    """The library of one controller: its continuous law, its discrete step and its
    closed loop on every reference, without and (if it has integrators) with the
    anti-windup rule of a run under torque limits (cached per descriptor)."""
    name = f"dcl_{controller.name}"
    if name == COMMON:
        raise CodegenError(
            f"a controller cannot be named `{controller.name}`: {COMMON}.c holds what every "
            "controller shares; register it under another name")
    functions = [controller_function(controller), controller_step_function(controller)]
    if ClosedLoop.applies_limits(controller):
        functions.append(controller_step_function(controller, limited=True))
    # one loop per reference and limit rule (a controller without integrators has one)
    loops = dict.fromkeys(ClosedLoop(ref, controller, limited) for limited in (False, True)
                          for ref in REFERENCES.values())
    functions += [f for loop in loops for f in (loop.system(), loop.constants())]
    return _generate(name, functions, "double", controller)


def generate() -> tuple[GeneratedLibrary, ...]:
    """Every library of :data:`dcl_sym.controllers.CONTROLLERS` in memory: the shared one,
    then one per controller, in registry order (each generated once per process)."""
    return (common_library(), *map(controller_library, CONTROLLERS.values()))


def find(name: str) -> GeneratedLibrary:
    """The generated library that holds the function ``name``."""
    for lib in generate():
        if any(f.name() == name for f in lib.functions):
            return lib
    known = [f.name() for lib in generate() for f in lib.functions]
    raise KeyError(f"no generated function `{name}`; known: {', '.join(known)}")


def _io_table(f: ca.Function, which: str, controller: Controller | None) -> list[str]:
    n = f.n_in() if which == "in" else f.n_out()
    layout = {**_LAYOUT, **(_controller_layout(controller) if controller else {})}
    rows = []
    for i in range(n):
        name = f.name_in(i) if which == "in" else f.name_out(i)
        sp = f.sparsity_in(i) if which == "in" else f.sparsity_out(i)
        rows.append(f"| {i} | `{name}` | {sp.size1()}x{sp.size2()} | {layout.get(name, '')} |")
    return rows


def _controller_layout(controller: Controller) -> dict[str, str]:
    """The layouts that depend on the controller."""
    state = _layout(controller.state_names) or "(none)"
    return {
        "xc": state,
        "xc_dot": "rates of xc",
        "p": _layout(controller.param_names) + " (robot model used by the controller, then "
             "its gains)",
        "X": ", ".join([_layout(("x", "y", "theta", "v", "omega")), *(
            [state] if controller.state else []), _layout(("theta_r",))]),
        "y": "recorded outputs, stacked: " + ", ".join(
            f"{name} ({size})" for name, size in output_layout(controller)),
    }


def _layout(names: Sequence[str]) -> str:
    units = unit_table()
    return ", ".join(f"{n} [{units[n]}]" if n in units else n for n in names)


_LAYOUT = {
    "q": _layout(("x", "y", "theta")),
    "nu": _layout(("v", "omega")),
    "ref": _layout(REF_NAMES),
    "xc_new": "xc advanced to this sample, xc + dt xc_dot(now); pass it back next call",
    "p_plant": _layout(PLANT_PARAM_NAMES) + " (the simulated robot)",
    "p_wheels": _layout(PLANT_WHEEL_PARAMS.names) + " (the simulated robot, each wheel's "
                "radius)",
    "dt": "sample time [s]",
    "tau_max": "torque limits tau_max_l, tau_max_r [N m] (> 0, may be inf)",
    "tau": "wheel torques tau_l, tau_r [N m] (held over the step in dcl_plant_rk4_*)",
    "tau_d": "disturbance torques tau_dl, tau_dr [N m]",
    "q_e": "posture error x_e [m], y_e [m], theta_e [rad] (not wrapped)",
    "q_r": "reference posture x_r [m], y_r [m], theta_r [rad]",
    "nu_c": "virtual velocity v_c [m/s], omega_c [rad/s]",
    "s": "sliding variable (11), [m/s, rad/s]",
    "e_nu": "velocity error nu_c - nu [m/s, rad/s]",
    "e_wheel": "wheel-speed errors [rad/s]",
    "t": "time [s]",
    "h": "RK4 step [s] (0 leaves the state unchanged)",
    "X0": "initial X",
    "X_next": "X after one step",
    "X_dot": "time derivative of X",
    "signals": _layout(SIGNAL_NAMES),
    "Y": _layout(PLANT_STATE_NAMES) + " (plant state)",
    "Y_next": "Y after one step",
    "Y_dot": "time derivative of Y",
    "y": "recorded outputs, stacked: " + ", ".join(PLANT_OUTPUT_NAMES) + " (6)",
}


def _readme() -> str:
    """The conventions every library shares (nothing here names a controller, so adding
    one leaves this file as it is)."""
    return "\n".join([
        "# Generated C — do not edit",
        "",
        f"Written by `make codegen` (dcl_sym, CasADi {ca.__version__}). Regenerating on a",
        "clean clone rewrites these files byte for byte; `manifest.json` is their index: the",
        "CasADi version, the flags, a SHA-256 of every function and file, and the functions",
        "of each library.",
        "",
        "One source pair per library, and beside it a page of its functions' inputs and",
        "outputs with sizes and units:",
        "",
        f"- `{COMMON}.c/.h` (`{COMMON}.md`): what every controller shares, the reference",
        "  generators `dcl_reference_<reference>` and, per reference, the plant with the",
        "  torque held, as a system `dcl_plant_sys_<reference>` and as one RK4 step",
        "  `dcl_plant_rk4_<reference>`, and the system of a plant whose wheels differ",
        "  `dcl_plant_sys_wheels_<reference>` (each wheel's radius after p_plant);",
        "- `dcl_<name>.c/.h` (`dcl_<name>.md`) for every controller `<name>` of",
        "  `dcl_sym.CONTROLLERS`: its continuous law `dcl_controller_<name>`, its discrete",
        "  step `dcl_controller_step_<name>` and its closed loop `dcl_sys_<reference>_<name>`",
        "  on every reference, with `dcl_const_<reference>_<name>`, what the closed loop's",
        "  input `c` takes: its subexpressions of the parameters alone, computed once per",
        "  run (`c = dcl_const_...(p, p_plant)`) rather than at every evaluation; for a",
        "  controller with integrators also",
        "  `dcl_sys_limited_<reference>_<name>`, the closed loop a run with a finite torque",
        "  limit steps: the integrators follow the anti-windup rule of the firmware step",
        "  (conditional integration, `dcl_sym/controllers/anti_windup.py`), at about 2.5",
        "  times the operations (the torque's rates by AD); with infinite limits both give",
        "  the same values; and `dcl_controller_step_limited_<name>`, the discrete step",
        "  under the limits `tau_max` (its last input) with the firmware step's rule.",
        "",
        "Adding a controller adds its pair and its page, and here changes `manifest.json`",
        "alone. A simulation compiles the pair of its controller, `dcl_common` and the",
        "stepping and sampled loops (`dcl_sym/codegen/csrc/`) into one shared library.",
        "",
        "Plain C99 (casadi_real = double), no dynamic memory: every function `f` comes with",
        "`f_work(&sz_arg, &sz_res, &sz_iw, &sz_w)` giving the sizes of the caller-provided",
        "arrays `arg`, `res`, `iw`, `w`; call `f(arg, res, iw, w, 0)`. Matrices are",
        f"column-major. Each file compiles alone with `gcc {' '.join(STRICT_CFLAGS)} -O2`,",
        "and any of them link together (CasADi prefixes its helpers with the file's name):",
        "a program that runs the paper's controller on the generated plant builds with",
        f"`gcc {' '.join(STRICT_CFLAGS)} -O2 main.c {COMMON}.c dcl_paper.c -lm`.",
        "",
        "The discrete step `dcl_controller_step_<name>` is called at each sample with the",
        "measured q, nu and the state `xc` it returned last time; `dt` is the time since",
        "that call (0 at the first). It first advances its state from the current measurement",
        "(semi-implicit Euler; for the paper's controller int_e_nu += dt (nu_c - nu),",
        "tau_hat_d += dt mu (M_bar^-1)^T S, with nu_c and S of this sample), then computes tau",
        "with the advanced state; the caller holds tau until the next sample. For",
        "microcontrollers use `firmware/` (the step alone, float or",
        "double, with limits, guards and any branch of heading); `examples/c/track.c`",
        "shows its loop.",
        "",
    ])


def _summary(lib: GeneratedLibrary) -> str:
    controller = lib.controller
    if controller is None:
        return ("What every controller shares: the reference generators and, per reference, "
                "the plant with the torque held, as a system and as one RK4 step.")
    return (f"The controller `{controller.name}` of `dcl_sym.CONTROLLERS` "
            f"({controller.description}; {controller.source}): its continuous law, its "
            "discrete step and its closed loop on every reference"
            + (", without and with the anti-windup rule of torque limits."
               if ClosedLoop.applies_limits(controller) else "."))


def _doc(lib: GeneratedLibrary) -> str:
    """The page of one library: what it holds, then every function's inputs and outputs."""
    lines = [f"# `{lib.name}.c` / `{lib.name}.h` — generated, do not edit", "",
             _summary(lib), "",
             f"casadi_real = {lib.real}; the calling convention is in `README.md`.", ""]
    for f in lib.functions:
        lines += [f"### `{f.name()}`", "", "| in | name | size | layout |",
                  "|---|---|---|---|", *_io_table(f, "in", lib.controller), "",
                  "| out | name | size | layout |", "|---|---|---|---|",
                  *_io_table(f, "out", lib.controller), ""]
    return "\n".join(lines)


def _texts(libraries: Sequence[GeneratedLibrary]) -> dict[str, str]:
    """Every file of the libraries but the manifest, by name: sources, headers, pages,
    and the README."""
    texts = {}
    for lib in libraries:
        texts |= {f"{lib.name}.c": lib.source, f"{lib.name}.h": lib.header,
                  f"{lib.name}.md": _doc(lib)}
    return texts | {"README.md": _readme()}


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _manifest(libraries: Sequence[GeneratedLibrary], texts: dict[str, str]) -> str:
    payload = {
        "casadi_version": ca.__version__,
        "cflags": list(STRICT_CFLAGS),
        "files": {name: _sha256(text) for name, text in texts.items()},
        "functions": {f.name(): _sha256(f.serialize()) for lib in libraries
                      for f in lib.functions},
        "libraries": {lib.name: [f.name() for f in lib.functions] for lib in libraries},
    }
    return json.dumps(payload, indent=2, sort_keys=True) + "\n"


def _remove_stale(folder: Path, keep: set[str]) -> None:
    """Delete the files the folder's previous manifest lists and this one does not (a
    controller removed or renamed leaves no file behind)."""
    try:
        listed = json.loads((folder / "manifest.json").read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return
    for name in set(listed) - keep:
        if Path(name).name == name:  # a file of this folder, nothing else
            (folder / name).unlink(missing_ok=True)


def write_generated(folder: str | Path = "generated") -> list[Path]:
    """Write the generated libraries, their pages, README and manifest into ``folder``,
    and the firmware step into ``folder/firmware``; delete the files of libraries that
    are no longer generated (those the previous manifest lists).

    Parameters
    ----------
    folder : str or pathlib.Path
        The output folder.  Its files are written together and whole or not at all:
        each C file is checked by the strict compile first
        (:func:`dcl_sym.codegen.flags.check_strict`), and ``manifest.json`` goes in
        last (:func:`dcl_sym.fileio.atomic_write_files`).

    Returns
    -------
    list of pathlib.Path
        Every file written: each library's ``.c``, ``.h`` and ``.md``, ``README.md``,
        ``manifest.json``, then the firmware files.

    Examples
    --------
    >>> import tempfile
    >>> from dcl_sym import write_generated
    >>> names = {p.name for p in write_generated(tempfile.mkdtemp())}
    >>> {"manifest.json", "dcl_paper.c", "dcl_common.c"} <= names
    True
    """
    folder = Path(folder)
    libraries = generate()
    texts = _texts(libraries)
    _remove_stale(folder, {*texts, "manifest.json"})
    files = {folder / name: text.encode() for name, text in texts.items()}
    files[folder / "manifest.json"] = _manifest(libraries, texts).encode()
    return [*atomic_write_files(files, check=check_strict), *write_firmware(folder / "firmware")]

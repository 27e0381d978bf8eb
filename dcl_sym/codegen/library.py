"""C code generation (``make codegen``): what is generated, its README and manifest.

Everything compiled is built from the same symbolic functions the verifier checks.
The C is plain C99 with caller-provided work memory (sizes from the ``*_work``
functions of the generated header):

- ``dcl_sym.c`` (double): for every controller of :data:`dcl_sym.controllers.CONTROLLERS`
  its continuous law and its discrete step, the reference generators, for every
  (reference, controller) the closed-loop system (rate and recorded outputs in one call),
  and per reference the plant with the torque held (the sampled controller's zero-order
  hold) as a system and as one RK4 step.  The simulation library compiles it together
  with the hand-written stepping loop ``dcl_sym/codegen/csrc/dcl_integrate.c`` (adaptive
  Dormand-Prince 5(4) and fixed-step RK4, see :mod:`dcl_sym.sim.simulator`);
- ``firmware/``: the controller step alone for microcontrollers, in float and double
  (:mod:`dcl_sym.codegen.firmware`).

CasADi's generated functions take every argument whether used or not; the generator
adds ``(void)`` casts so the files compile with ``-Wall -Wextra -Werror -pedantic``.
Compiling and loading back is :mod:`dcl_sym.codegen.build`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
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
    closed_loop_system,
    controller_function,
    controller_step_function,
    output_layout,
    plant_rk4_step,
    plant_system,
    reference_function,
)
from ..core.reference import REFERENCES, SIGNAL_NAMES
from ..errors import CodegenError
from ..fileio import atomic_write_text
from .firmware.emitter import write_firmware
from .units import unit_table

__all__ = [
    "STRICT_CFLAGS",
    "CodegenError",
    "GeneratedLibrary",
    "generate",
    "write_generated",
]

#: Flags of the strict compile the generated files must pass.
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


@dataclass(frozen=True)
class GeneratedLibrary:
    """One generated C library: its name, functions, and the C source and header."""

    name: str
    functions: tuple[ca.Function, ...]
    source: str
    header: str
    real: str

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()


def _functions_double() -> list[ca.Function]:
    """Every controller's continuous law and step, the reference generators, the closed
    loop of every (reference, controller), and the plant alone per reference."""
    functions = []
    for controller in CONTROLLERS.values():
        functions += [controller_function(controller), controller_step_function(controller)]
    functions += [reference_function(ref) for ref in REFERENCES.values()]
    functions += [closed_loop_system(ref, controller) for ref in REFERENCES.values()
                  for controller in CONTROLLERS.values()]
    for ref in REFERENCES.values():
        functions += [plant_system(ref), plant_rk4_step(ref)]
    return functions


def _owner(f: ca.Function) -> Controller | None:
    """The controller a generated function belongs to (by its name's suffix)."""
    for controller in CONTROLLERS.values():
        if f.name().endswith(f"_{controller.name}"):
            return controller
    return None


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


def _generate(name: str, functions: Sequence[ca.Function], real: str) -> GeneratedLibrary:
    opts = {"with_header": True, "casadi_real": real, "verbose": False}
    generator = ca.CodeGenerator(f"{name}.c", opts)
    for f in functions:
        generator.add(f)
    with tempfile.TemporaryDirectory() as tmp:
        generator.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
        header = Path(tmp, f"{name}.h").read_text()
    return GeneratedLibrary(name, tuple(functions), _void_unused(source), header, real)


@cache
def generate() -> tuple[GeneratedLibrary, ...]:
    """Generate the libraries in memory (cached for the process)."""
    return (_generate("dcl_sym", _functions_double(), "double"),)


def _io_table(f: ca.Function, which: str) -> list[str]:
    n = f.n_in() if which == "in" else f.n_out()
    controller = _owner(f)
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
    "dt": "sample time [s]",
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


def _readme(libraries: Sequence[GeneratedLibrary]) -> str:
    lines = [
        "# Generated C — do not edit",
        "",
        f"Written by `make codegen` (dcl_sym, CasADi {ca.__version__}). Regenerating on a",
        "clean clone rewrites these files byte for byte; `manifest.json` records the CasADi",
        "version and a SHA-256 of every function and file.",
        "",
        "Plain C99, no dynamic memory: every function `f` comes with `f_work(&sz_arg, &sz_res,",
        "&sz_iw, &sz_w)` giving the sizes of the caller-provided arrays `arg`, `res`, `iw`, `w`;",
        "call `f(arg, res, iw, w, 0)`. Matrices are column-major. Compiles cleanly with",
        f"`gcc {' '.join(STRICT_CFLAGS)} -O2`.",
        "",
        "Every controller of `dcl_sym.CONTROLLERS` has its continuous law",
        "`dcl_controller_<name>`, its discrete step `dcl_controller_step_<name>` and its",
        "closed loop `dcl_sys_<reference>_<name>`. The step is called at each sample with",
        "the measured q, nu and the state `xc` it returned last time; `dt` is the time since",
        "that call (0 at the first). It first advances its state from the current measurement",
        "(semi-implicit Euler; for the paper's controller int_e_nu += dt (nu_c - nu),",
        "tau_hat_d += dt mu (M_bar^-1)^T S, with nu_c and S of this sample), then computes tau",
        "with the advanced state; the caller holds tau until the next sample. For",
        "microcontrollers use `firmware/` (the step alone, float or",
        "double, with limits, guards and any branch of heading); `examples/c/track.c`",
        "shows its loop.",
        "",
    ]
    for lib in libraries:
        lines += [f"## `{lib.name}.c` / `{lib.name}.h` (casadi_real = {lib.real})", ""]
        for f in lib.functions:
            lines += [f"### `{f.name()}`", "", "| in | name | size | layout |",
                      "|---|---|---|---|", *_io_table(f, "in"), "",
                      "| out | name | size | layout |", "|---|---|---|---|",
                      *_io_table(f, "out"), ""]
    return "\n".join(lines)


def _manifest(libraries: Sequence[GeneratedLibrary]) -> str:
    payload = {
        "casadi_version": ca.__version__,
        "cflags": list(STRICT_CFLAGS),
        "files": {},
        "functions": {},
    }
    for lib in libraries:
        payload["files"][f"{lib.name}.c"] = lib.sha256
        payload["files"][f"{lib.name}.h"] = hashlib.sha256(lib.header.encode()).hexdigest()
        for f in lib.functions:
            payload["functions"][f.name()] = hashlib.sha256(f.serialize().encode()).hexdigest()
    return json.dumps(payload, indent=2, sort_keys=True) + "\n"


def write_generated(folder: str | Path = "generated") -> list[Path]:
    """Write the generated libraries, their README and manifest into ``folder``, and the
    firmware step into ``folder/firmware``.

    Parameters
    ----------
    folder : str or pathlib.Path
        The output folder (files written atomically).

    Returns
    -------
    list of pathlib.Path
        Every file written: each library's ``.c`` and ``.h``, ``README.md``,
        ``manifest.json``, then the firmware files.
    """

    folder = Path(folder)
    libraries = generate()
    written = []
    for lib in libraries:
        written.append(atomic_write_text(folder / f"{lib.name}.c", lib.source))
        written.append(atomic_write_text(folder / f"{lib.name}.h", lib.header))
    written.append(atomic_write_text(folder / "README.md", _readme(libraries)))
    written.append(atomic_write_text(folder / "manifest.json", _manifest(libraries)))
    written += write_firmware(folder / "firmware")
    return written

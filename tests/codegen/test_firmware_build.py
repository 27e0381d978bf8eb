"""Builds that would change the firmware step's floating-point results: under GCC and
Clang, for the host and for the Cortex-M (run under qemu-arm), with every flag of the
fast-math family and the gnu dialects, each build of paper_robust's step either refuses
(#error at compile time, UNSAFE_BUILD at init) or gives bit for bit the torques of the
verified build (gcc -std=c99)."""

import math
import re
import shutil
import subprocess
from fractions import Fraction

import numpy as np
import pytest

from dcl_sym.codegen import firmware
from dcl_sym.codegen.firmware import Status
from dcl_sym.codegen.firmware.emitter import _build_probe
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.studies import firmware as crossbuild

LAYOUT = firmware.controller_layout(CONTROLLERS["paper_robust"])
SOURCES = {src.precision: src for src in firmware.firmware_sources(LAYOUT)}
CLANG = shutil.which("clang")
needs_clang = pytest.mark.skipif(CLANG is None, reason="needs clang: apt-get install clang")
MISSING = crossbuild.missing_tools()
toolchain = pytest.mark.skipif(MISSING is not None, reason=f"{MISSING}")

COMPILE, INIT, VERIFIED = "refused at compile time", "refused at init", "the verified torques"
#: The flags of the fast-math family (each alone), the gnu dialects (GCC contracts into
#: fused multiply-adds there by default), an FMA-capable host, and what each build does:
#: GCC names its unsafe flags (#error), Clang only -ffast-math and -ffinite-math-only.
_GCC_NAMED = ("-ffast-math",), ("-Ofast",), ("-ffinite-math-only",), \
    ("-funsafe-math-optimizations",), \
    ("-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math"), ("-freciprocal-math",)
_HARMLESS = ("-std=gnu11",), ("-std=gnu17",), ("-fno-signed-zeros",), ("-ffp-contract=fast",)
_CLANG_UNNAMED = _GCC_NAMED[3:]
_CLANG_HARMLESS = ("-fno-honor-infinities",), ("-fapprox-func",)
_HASWELL = ("-march=haswell", "-std=gnu17"), ("-march=haswell", "-ffp-contract=fast"), \
    ("-march=haswell", "-funsafe-math-optimizations")
HOST_F32 = [
    *(("gcc", f, COMPILE) for f in _GCC_NAMED), *(("gcc", f, VERIFIED) for f in _HARMLESS),
    *(("gcc", f, VERIFIED) for f in _HASWELL[:2]), ("gcc", _HASWELL[2], COMPILE),
    *(("clang", f, COMPILE) for f in [*_GCC_NAMED[:3], ("-ffp-model=fast",)]),
    *(("clang", f, INIT) for f in _CLANG_UNNAMED),
    *(("clang", f, VERIFIED) for f in [*_HARMLESS, *_CLANG_HARMLESS]),
    # the float guards compare bit patterns as integers: no NaN test for it to remove
    ("clang", ("-fno-honor-nans",), VERIFIED),
    ("clang", _HASWELL[0], VERIFIED), ("clang", _HASWELL[1], INIT), ("clang", _HASWELL[2], INIT),
]
HOST_F64 = [("clang", ("-fno-honor-nans",), INIT), ("gcc", _HASWELL[1], VERIFIED)]
ARM_F32 = [
    *(("gcc", f, COMPILE) for f in _GCC_NAMED[3:]), *(("gcc", f, VERIFIED) for f in _HARMLESS),
    ("clang", ("-ffast-math",), COMPILE), *(("clang", f, INIT) for f in _CLANG_UNNAMED),
    *(("clang", f, VERIFIED) for f in [*_HARMLESS, *_CLANG_HARMLESS, ("-fno-honor-nans",)]),
]
ARM_F64 = [
    ("gcc", ("-std=gnu17",), VERIFIED), ("gcc", ("-ffp-contract=fast",), VERIFIED),
    *(("clang", f, INIT) for f in _CLANG_UNNAMED),
    ("clang", ("-ffp-contract=fast",), INIT), ("clang", ("-fno-honor-nans",), INIT),
    ("clang", ("-std=gnu17",), VERIFIED),
]
K = 40  # samples per run

# --- the harness: one source for the host and the Cortex-M --------------------------------

_HARNESS = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "@P@.h"
#define PRE(x) @P@_##x
typedef @T@ real;
static const double rows[@K@][14] = {@ROWS@};
static const double pd[] = {@PARAMS@};
static char text[4096];
static unsigned used;
static void put_hex(uint32_t w) {
  int i;
  for (i = 7; i >= 0; --i) text[used++] = "0123456789abcdef"[(w >> (4 * i)) & 15u];
  text[used++] = ' ';
}
static void put_real(real x) {
  uint32_t w[2] = {0u, 0u};
  memcpy(w, &x, sizeof x);
  put_hex(w[0]);
  if (sizeof x > 4u) put_hex(w[1]);
}
#if defined(__arm__)
@SYS_CALL@#else
#include <stdio.h>
#endif
static void run(real limit) {
  PRE(config) cfg; PRE(state) st; PRE(input) in; PRE(output) out;
  real p[@M@_N_PARAMS], lim[2];
  int i, k;
  lim[0] = limit; lim[1] = limit;
  for (i = 0; i < @M@_N_PARAMS; ++i) p[i] = (real)pd[i];
  k = PRE(init)(p, lim, (real)1e-3, 0u, &cfg);
  put_hex((uint32_t)k);
  text[used++] = '\n';
  if (k != 0) return;
  (void)PRE(reset)(&st);
  for (k = 0; k < @K@; ++k) {
    for (i = 0; i < 3; ++i) in.q[i] = (real)rows[k][i];
    for (i = 0; i < 2; ++i) in.nu[i] = (real)rows[k][3 + i];
    for (i = 0; i < 9; ++i) in.ref[i] = (real)rows[k][5 + i];
    in.dt = k ? (real)1e-3 : (real)0;
    put_hex((uint32_t)PRE(step)(&cfg, &st, &in, &out));
    put_real(out.tau[0]);
    put_real(out.tau[1]);
    text[used++] = '\n';
  }
  in.nu[0] = (real)NAN;
  put_hex((uint32_t)PRE(step)(&cfg, &st, &in, &out));
  text[used++] = '\n';
}
int main(void) {
  run((real)INFINITY);
  run((real)2.0);  /* saturating: the anti-windup's paths */
#if defined(__arm__)
  sys_call(4, 1, (long)text, (long)used);
  sys_call(1, 0, 0, 0);
#else
  fwrite(text, 1, used, stdout);
#endif
  return 0;
}
#if defined(__arm__)
__asm__(".text\n.global _start\n.type _start, %function\n.thumb_func\n_start:\n  bl main\n");
#endif
"""


def _rows() -> str:
    """K samples of a tracking run, the second half with the headings turned 1,000 times
    (the reduction's rounding at n != 0)."""
    rows = []
    for k in range(K):
        t, turns = 1e-3 * k, (2000 * math.pi if k >= K // 2 else 0.0)
        ref = [math.sin(t), math.sin(t / 2), 0.3 + 0.5 * t + turns, 1.0, 0.5, 0.1, -0.2, 0.0,
               0.05]
        q = [ref[0] + 0.2, ref[1] - 0.2, ref[2] - 1.2 + 0.3 * t]
        rows.append("{" + ", ".join(repr(v) for v in [*q, 0.9 - 0.2 * t, 0.4 + t, *ref]) + "}")
    return ", ".join(rows)


def _harness(src) -> str:
    values = {"@P@": src.name, "@M@": src.name.upper(), "@T@": src.ctype, "@K@": str(K),
              "@ROWS@": _rows(), "@PARAMS@": ", ".join(repr(v) for v in LAYOUT.verified_p),
              "@SYS_CALL@": crossbuild._SYS_CALL}  # make firmware's own way out
    text = _HARNESS
    for key, value in values.items():
        text = text.replace(key, value)
    return text


_ARM = {"f32": crossbuild.CPU_FLAGS["f32"], "f64": crossbuild.CPU_FLAGS["f64"]}
_CLANG_ARM = {"f32": ("--target=arm-none-eabi", "-mcpu=cortex-m4", "-mthumb",
                      "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
              "f64": ("--target=arm-none-eabi", "-mcpu=cortex-m7", "-mthumb",
                      "-mfpu=fpv5-d16", "-mfloat-abi=hard")}


def _newlib_include() -> str:
    """The C library headers arm-none-eabi-gcc compiles with (Clang for the same target
    is given them)."""
    listing = subprocess.run(["arm-none-eabi-gcc", "-xc", "-E", "-v", "/dev/null"],
                             capture_output=True, text=True).stderr
    searched = listing.split("#include <...> search starts here:", 1)[1].splitlines()
    return next(line.strip() for line in searched
                if line.strip().endswith("arm-none-eabi/include"))


def _build_and_run(tmp_path, precision: str, compiler: str, flags, arm: bool) -> str:
    """'refused at compile time', or what the harness printed."""
    src = SOURCES[precision]
    (tmp_path / f"{src.name}.h").write_text(src.header)
    (tmp_path / f"{src.name}.c").write_text(src.source)
    (tmp_path / "main.c").write_text(_harness(src))
    obj, exe = tmp_path / "step.o", tmp_path / "run.elf"
    if arm:
        target = (*_CLANG_ARM[precision], "-isystem", _newlib_include()) \
            if compiler == "clang" else _ARM[precision]
        cc = "clang" if compiler == "clang" else "arm-none-eabi-gcc"
    else:
        target, cc = (), compiler
    proc = subprocess.run([cc, *target, "-O2", "-fno-math-errno", *flags, f"-I{tmp_path}", "-c",
                           str(tmp_path / f"{src.name}.c"), "-o", str(obj)],
                          capture_output=True, text=True)
    if proc.returncode:
        assert "must not be built with" in proc.stderr, proc.stderr
        return "refused at compile time"
    link = (["arm-none-eabi-gcc", *_ARM[precision], "-nostartfiles"] if arm else ["gcc"])
    subprocess.run([*link, "-O2", "-std=c99", f"-I{tmp_path}", str(tmp_path / "main.c"),
                    str(obj), "-lm", *(["-lc", "-lgcc"] if arm else []), "-o", str(exe)],
                   check=True, capture_output=True)
    run = ["qemu-arm", "-cpu", "max", str(exe)] if arm else [str(exe)]
    return subprocess.run(run, check=True, capture_output=True, text=True).stdout


def _statuses(out: str) -> list[Status]:
    """The status of each line: init, K steps, the NaN step; for each of the two runs."""
    return [Status(int(line.split()[0], 16)) for line in out.splitlines()]


def _verdict(out: str, verified: str) -> str:
    if out == "refused at compile time":
        return out
    if _statuses(out) == [Status.UNSAFE_BUILD] * 2:
        return "refused at init"
    assert out == verified, "a build that neither refuses nor gives the verified torques"
    return "the verified torques"


@pytest.fixture(scope="module")
def verified(tmp_path_factory):
    """What the verified build (gcc -std=c99) prints, per precision, on the host."""
    out = {p: _build_and_run(tmp_path_factory.mktemp(p), p, "gcc", ["-std=c99"], False)
           for p in SOURCES}
    for text in out.values():
        assert _statuses(text) == [Status.OK] * (K + 1) + [Status.NON_FINITE_INPUT] \
            + [Status.OK] * (K + 1) + [Status.NON_FINITE_INPUT]
    return out


def test_the_build_checks_inputs_tell_the_builds_apart():
    # the probes of init's check discriminate: fused, a * a + c is 2^-2e, not 0; ten times
    # the rounded 1 / 3 is not ten / 3 rounded once; the reduction's rounding trick gives
    # x exactly for |x| < pi (n = 0) and about 0 when its shift is folded away
    for ctype, real in (("float", np.float32), ("double", np.float64)):
        probe = _build_probe(ctype)["probe_values"].split(", ")
        a, c = (Fraction(float(v.strip("f()"))) for v in probe[1:3])
        assert real(real(a) * real(a)) + real(c) == 0
        assert a * a + c != 0
        assert real(10) * (real(1) / real(3)) != real(10) / real(3)
        x = real(3)
        folded = x - x * real(1 / (2 * math.pi)) * real(2 * math.pi)
        assert abs(folded) < 1e-5


def _cases(table, precision):
    return [pytest.param(precision, compiler, flags, expected,
                         marks=[needs_clang] if compiler == "clang" else [],
                         id=f"{precision} {compiler} {' '.join(flags)}")
            for compiler, flags, expected in table]


@pytest.mark.parametrize("precision,compiler,flags,expected",
                         _cases(HOST_F32, "f32") + _cases(HOST_F64, "f64"))
def test_every_host_build_refuses_or_gives_the_verified_torques(tmp_path, verified, precision,
                                                                compiler, flags, expected):
    out = _build_and_run(tmp_path, precision, compiler, flags, False)
    assert _verdict(out, verified[precision]) == expected


@pytest.fixture(scope="module")
def verified_arm(tmp_path_factory):
    """What the verified cross build (arm-none-eabi-gcc -std=c99) prints under qemu-arm."""
    return {p: _build_and_run(tmp_path_factory.mktemp(f"arm_{p}"), p, "gcc", ["-std=c99"], True)
            for p in SOURCES}


@toolchain
def test_the_cortex_m4_float_step_is_the_hosts_bit_for_bit(verified, verified_arm):
    assert verified_arm["f32"] == verified["f32"]


@toolchain
@pytest.mark.parametrize("precision,compiler,flags,expected",
                         _cases(ARM_F32, "f32") + _cases(ARM_F64, "f64"))
def test_every_cortex_m_build_refuses_or_gives_the_verified_torques(tmp_path, verified_arm,
                                                                    precision, compiler, flags,
                                                                    expected):
    out = _build_and_run(tmp_path, precision, compiler, flags, True)
    assert _verdict(out, verified_arm[precision]) == expected


@toolchain
def test_the_gnu_dialects_compile_to_the_c99_object(tmp_path):
    # GCC contracts 113 products and sums of this step into fused multiply-adds in gnu11
    # and gnu17 without the source's pragma; with it, the object is the c99 one
    src = SOURCES["f32"]
    (tmp_path / f"{src.name}.h").write_text(src.header)
    (tmp_path / f"{src.name}.c").write_text(src.source)

    def disassembly(*flags):
        obj = tmp_path / "step.o"
        subprocess.run(["arm-none-eabi-gcc", *_ARM["f32"], "-O2", "-fno-math-errno", *flags,
                        "-c", str(tmp_path / f"{src.name}.c"), "-o", str(obj)], check=True)
        text = subprocess.run(["arm-none-eabi-objdump", "-d", str(obj)], check=True,
                              capture_output=True, text=True).stdout
        return text.split("\n", 3)[3]  # without the file name

    verified = disassembly("-std=c99")
    assert disassembly("-std=gnu11") == verified and disassembly("-std=gnu17") == verified
    without = src.source.replace('#pragma GCC optimize("fp-contract=off")', "")
    (tmp_path / f"{src.name}.c").write_text(without)
    fused = re.findall(r"\tvf[mn]", disassembly("-std=gnu17"))
    assert len(fused) > 100

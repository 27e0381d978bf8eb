"""Processor in the loop (``dcl-sym pil``): the shipped f32 step in the SysTick interrupt
of an emulated STM32F405, in closed loop with the robot model.

The image is the ISR example of ``examples/c`` (``isr_paper_robust.c``, its start-up and
linker script: vector table, FPU enabled through CPACR, handlers on their own stack) on
the board of :mod:`dcl_sym.studies.pil` (``pil_board/pil_board.c``), which closes the loop
inside the image: the generated RK4 step of the plant (``dcl_common.c``, in double, as
:func:`dcl_sym.sim.firmware_loop.run_firmware_loop` steps it on the host) runs between
interrupts.  Compiled in rather than served from the host over semihosting or a UART,
the loop is one deterministic program: ``qemu-system-arm -M netduinoplus2 -icount
shift=0,sleep=off`` counts virtual time in instructions, so every run interrupts the same
instructions, no host scheduling enters, and the run needs no second process.

What the run reports:

- **bit-identity**: each sample's input and torque are logged by semihosting; the host
  build of the same step (:class:`dcl_sym.runtime.firmware.FirmwareController`, same
  init) is stepped on the logged inputs (the injected RAM faults flipped in its own
  structs, reset or initialized again where the target's policy did) and its torques
  and statuses compared bit for bit;
- **instructions per call** of the step in the interrupt, counted from qemu's execution
  trace (``-d exec,nochain``, one instruction per translation block, filtered to the
  address range of the ISR and the step) by :func:`dcl_sym.studies.cycles.calls`, with
  the Cortex-M4 cycle estimate of :mod:`.cycles` and the share of the sample period it
  takes at 168 MHz;
- **stack**: the high-water mark of the painted main stack, which only the handlers use
  (thread code runs on the process stack): the exception frame with the FP context, the
  handler and the step; the board's process stack too;
- **FP context**: while the board waits for each interrupt it holds known values in
  s0-s31 and FPSCR (round towards zero, flush to zero: not the handler's defaults) and
  counts those changed across it.

Tools (Debian): ``apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user
qemu-system-arm``.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import re
import shutil
import signal
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from string import Template

import numpy as np

from ..codegen.firmware import LAGS, Status, controller_layout, firmware_sources
from ..codegen.library import COMMON, common_library
from ..controllers import CONTROLLERS
from ..controllers.closed_loop import PLANT_STATE_NAMES, plant_state
from ..core.reference import SIGNAL_NAMES
from ..errors import DclError, ParameterError
from ..fileio import atomic_write_bytes, atomic_write_files
from ..runtime.firmware import FirmwareController
from ..sim.limits import scenario_params
from ..sim.simulator import initial_state
from ..sim.timeline import disturbance
from .cycles import M4_CYCLES, calls, cycles, disassembly
from .firmware import CPU_FLAGS, compile_object
from .firmware import DEBIAN_PACKAGES as FIRMWARE_PACKAGES
from .firmware import missing_tools as missing_toolchain

__all__ = [
    "CPU_HZ",
    "DEBIAN_PACKAGES",
    "EXAMPLE_DIR",
    "GLITCHES",
    "MAX_SAMPLES",
    "PilRequest",
    "PilToolchainMissing",
    "board_config",
    "build_image",
    "figures_json",
    "missing_tools",
    "pil_failures",
    "replay",
    "run_image",
    "run_pil",
    "samples_csv",
    "summary",
    "write_outputs",
]

#: The Debian packages the PIL needs: the firmware toolchain's and qemu-system-arm.
DEBIAN_PACKAGES = (*FIRMWARE_PACKAGES, "qemu-system-arm")
#: The STM32F405's processor clock in qemu's netduinoplus2 (SysTick counts it) [Hz].
CPU_HZ = 168_000_000
#: Samples a run may take: the trace of every call is held to count it (about 40 kB a
#: call in Python), and the emulation single-steps (some 30 ms a sample).
MAX_SAMPLES = 4_000
#: The ISR example (its start-up and linker script beside it), in the repository.
EXAMPLE_DIR = Path(__file__).resolve().parents[2] / "examples" / "c"
_EXAMPLE = ("isr_paper_robust.c", "isr_board.h", "stm32f405_startup.c", "stm32f405.ld")
_BOARD_DIR = Path(__file__).with_name("pil_board")
#: Consecutive samples without an OK step before the example's safe stop.
_FAULT_LIMIT = 50
#: The faults the board can inject, by name: their code in the board.
GLITCHES = {"nan": 1, "far": 2, "config": 3, "state": 4}
#: The byte of the config a "config" fault flips (in its first field).
_CONFIG_BYTE = 5
_ACTIONS = ("apply", "coast", "reset", "reinit", "stop")
_RECORD = np.dtype([("in", "<f4", 15), ("tau", "<f4", 2), ("status", "<i4"),
                    ("action", "<u4"), ("stale", "<u4"), ("fp_checked", "<u4"),
                    ("fp_changed", "<u4")])
_SUMMARY = np.dtype([("magic", "<u4"), ("samples", "<u4"), ("handler_stack", "<u4"),
                     ("handler_size", "<u4"), ("thread_stack", "<u4"),
                     ("thread_size", "<u4")])
_MAGIC = 0x50494C31


def _stable_period(controller: str, lag: int) -> float:
    """The stable sample period [s] the firmware of ``controller`` has for ``lag``."""
    return controller_layout(CONTROLLERS[controller]).dt_stable[lag]


class PilToolchainMissing(DclError):
    """The cross compiler, newlib or qemu-system-arm is missing; the message says what to
    install."""

    exit_code = 2


def missing_tools() -> str | None:
    """None when the PIL's tools are installed (the cross toolchain of ``make firmware``,
    :func:`.firmware.missing_tools`, and qemu-system-arm), else what to install."""
    toolchain = missing_toolchain()
    if shutil.which("qemu-system-arm") is None:
        return ("missing qemu-system-arm: install the Debian package `apt-get install "
                "qemu-system-arm`" + (f"; and {toolchain}" if toolchain else ""))
    return toolchain


@dataclass(frozen=True)
class PilRequest:
    """One PIL run, checked when made.

    Parameters
    ----------
    scenario : dcl_sym.Scenario
        Its controller (gains, robot), reference, initial state, disturbance and plant
        (the model's, with ideal sensors: the board measures the state as it is).
    samples : int
        Samples of the run, 1 .. :data:`MAX_SAMPLES`, at most the scenario's horizon.
    rate : float
        Sample rate [Hz] of the SysTick interrupt: a whole number of processor cycles
        (:data:`CPU_HZ`) per sample, at most 2**24 of them (SysTick's reload), and a
        period within the step's stable period of ``lag``.
    lag : int
        Samples of measurement lag given to init (it bounds dt_max).
    glitches : tuple of (int, str)
        Faults the board injects, (sample, kind) with kind one of :data:`GLITCHES`:
        ``"nan"`` a lost reading (v is NaN), ``"far"`` a wild one (x = 1e6 m, finite),
        ``"config"`` a bit of the controller's config flipped in RAM, ``"state"`` one of
        its state's tag; for the example's status policy to act on.
    """

    scenario: object
    samples: int
    rate: float
    lag: int = 0
    glitches: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        unmodelled = ([self.scenario.sensors.describe()] if not self.scenario.sensors.ideal
                      else []) + (['`plant.engine` = "mujoco"']
                                  if self.scenario.physics.engine == "mujoco" else [])
        if unmodelled:
            raise ParameterError(
                f"the PIL board measures the model's state as it is and steps the model's "
                f"plant, so it cannot run {' and '.join(unmodelled)}; drop them from the "
                "scenario (--set) to run the rest of it")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or \
                not 1 <= self.samples <= MAX_SAMPLES:
            raise ParameterError(f"`samples` must be a whole number in [1, {MAX_SAMPLES}], "
                                 f"got {self.samples!r}")
        wrong = [g for g in self.glitches if len(g) != 2 or g[1] not in GLITCHES
                 or isinstance(g[0], bool) or not isinstance(g[0], int)
                 or not 0 <= g[0] < self.samples]
        if wrong or len({g[0] for g in self.glitches}) != len(self.glitches):
            raise ParameterError(
                f"`glitches` must be distinct (sample, kind) pairs, sample in [0, "
                f"{self.samples - 1}] and kind one of {', '.join(GLITCHES)}, got "
                f"{list(wrong or self.glitches)}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ParameterError(f"`rate` must be > 0 Hz, got {self.rate}")
        ticks = CPU_HZ / self.rate
        if ticks != round(ticks) or not 2 <= ticks <= 2**24:
            raise ParameterError(
                f"`rate` must divide the {CPU_HZ / 1e6:g} MHz clock into a whole number "
                f"of 2 .. 2**24 cycles (SysTick's reload), got {self.rate:g} Hz "
                f"({ticks:.6g} cycles); e.g. 1000 Hz")
        horizon = math.floor(self.scenario.T * self.rate + 1e-9)
        if self.samples > horizon:
            raise ParameterError(f"`samples` must be at most the scenario's {horizon} samples "
                                 f"(T = {self.scenario.T:g} s at {self.rate:g} Hz), got "
                                 f"{self.samples}")
        if isinstance(self.lag, bool) or not isinstance(self.lag, int) or \
                not 0 <= self.lag < LAGS:
            raise ParameterError(f"`lag` must be a whole number in [0, {LAGS - 1}] samples, "
                                 f"got {self.lag!r}")
        stable = _stable_period(self.scenario.controller, self.lag)
        if 1.0 / self.rate > stable:
            raise ParameterError(
                f"`rate` must be at least {1 / stable:.6g} Hz, the lowest stable rate of "
                f"{self.scenario.controller} with a lag of {self.lag} samples, got "
                f"{self.rate:g} Hz")

    @property
    def period(self) -> float:
        """The sample period [s]."""
        return 1.0 / self.rate

    @property
    def dt_max(self) -> float:
        """dt_max given to init [s]: two periods, at most the stable period of the lag."""
        return min(2 * self.period, _stable_period(self.scenario.controller, self.lag))


def _hex(values: Sequence[float], suffix: str = "") -> str:
    """C literals of the exact values (hexadecimal; float32 values with ``suffix`` f)."""
    out = []
    for value in values:
        if math.isinf(value):
            out.append(("-" if value < 0 else "") + "INFINITY")
        else:
            out.append(float(value).hex() + suffix)
    return ", ".join(out)


def _f32(values) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float32).ravel()]


def board_config(request: PilRequest) -> str:
    """The ``board_config.h`` of a run: the step's deployment (p, limits, dt_max, lag,
    rate) and the world's tables (initial state, plant parameters, disturbance)."""
    scenario, period = request.scenario, request.period
    p, p_plant = scenario_params(scenario)
    X0 = initial_state(scenario)
    times = np.arange(request.samples) * period + period / 2
    tau_d = disturbance(scenario, times)
    template = Template(_BOARD_DIR.joinpath("board_config.h.in").read_text())
    return template.substitute(
        params=_hex(_f32(p), "f"), tau_max=_hex(_f32(scenario.tau_max), "f"),
        dt_max=_hex(_f32([request.dt_max]), "f"), lag=request.lag,
        rate=round(request.rate), cpu_hz=CPU_HZ, fault_limit=_FAULT_LIMIT, priority=0x80,
        samples=request.samples, period=_hex([period]), dt=_hex(_f32([period]), "f"),
        reference=scenario.reference, signal_names=", ".join(SIGNAL_NAMES),
        n_signals=len(SIGNAL_NAMES), plant_names=", ".join(PLANT_STATE_NAMES),
        n_plant=len(PLANT_STATE_NAMES), y0=_hex(plant_state(scenario.descriptor, X0)[0]),
        p_plant=_hex(p_plant),
        tau_d=", ".join("{" + _hex(row) + "}" for row in tau_d),
        glitches=", ".join(f"{{{k}u, {GLITCHES[kind]}u}}" for k, kind in
                           sorted(request.glitches)) + (", " if request.glitches else "")
        + "{0xFFFFFFFFu, 0u}")


def _run(cmd: Sequence[str], folder: Path) -> None:
    proc = subprocess.run(list(map(str, cmd)), capture_output=True, text=True, cwd=folder)
    if proc.returncode != 0:
        raise DclError(f"`{' '.join(map(str, cmd))}` failed ({proc.returncode}):\n"
                       f"{proc.stderr.strip()}")


def _example_source(name: str) -> str:
    """The ISR example for the firmware file ``name`` (written for dcl_paper_robust_f32)."""
    text = (EXAMPLE_DIR / "isr_paper_robust.c").read_text()
    return text.replace("dcl_paper_robust_f32", name).replace("DCL_PAPER_ROBUST_F32",
                                                              name.upper())


def _plant_object(flags: Sequence[str], folder: Path, cache_dir: str | Path) -> Path:
    """The plant's object (``dcl_common.c`` for the M4, the largest compile of the
    image), kept in ``cache_dir`` by the hash of its source, flags and compiler."""
    common = common_library()
    (folder / f"{COMMON}.h").write_text(common.header)
    version = subprocess.run(["arm-none-eabi-gcc", "-dumpfullversion"], capture_output=True,
                             text=True, check=True).stdout.strip()
    flags = [f for f in flags if not f.startswith("-I")]
    key = hashlib.sha256("\0".join([common.source, *flags, version]).encode()).hexdigest()
    cached = Path(cache_dir).resolve() / "pil" / f"{COMMON}-arm-{key[:16]}.o"
    if not cached.is_file():
        (folder / f"{COMMON}.c").write_text(common.source)
        _run(["arm-none-eabi-gcc", *flags, f"-I{folder}", "-c", f"{COMMON}.c", "-o",
              f"{COMMON}.o"], folder)
        atomic_write_bytes(cached, (folder / f"{COMMON}.o").read_bytes())
    return cached


def build_image(request: PilRequest, folder: Path, cache_dir: str | Path = "build/cache"
                ) -> tuple[Path, dict]:
    """Cross-compile the step (the shipped flags of :func:`.firmware.cross_flags`), the
    ISR example, its start-up, the PIL board and the plant into ``folder``; link with the
    example's linker script (the plant's object cached in ``cache_dir``).  Returns the
    ELF and what the build tells: the step's stack by ``-fstack-usage`` [B] and the
    names of the firmware file and of the example's functions."""
    missing = [f for f in _EXAMPLE if not (EXAMPLE_DIR / f).is_file()]
    if missing:
        raise DclError(f"the ISR example is missing ({', '.join(missing)} in {EXAMPLE_DIR}): "
                       "dcl-sym pil runs from a clone of the repository")
    layout = controller_layout(CONTROLLERS[request.scenario.controller])
    src = firmware_sources(layout)[0]
    step_obj, stack = compile_object(src, folder)
    (folder / "board_config.h").write_text(board_config(request))
    (folder / "isr_paper_robust.c").write_text(_example_source(src.name))
    for name in _EXAMPLE[1:]:
        shutil.copy(EXAMPLE_DIR / name, folder / name)
    shutil.copy(_BOARD_DIR / "pil_board.c", folder / "pil_board.c")
    flags = [*CPU_FLAGS["f32"], "-O2", "-std=c99", "-ffunction-sections", "-fdata-sections",
             "-fno-math-errno", f"-I{folder}"]
    strict = ["-Wall", "-Wextra", "-Werror", "-pedantic"]
    objects = [step_obj, _plant_object(flags, folder, cache_dir)]
    for name, extra in (("isr_paper_robust.c", strict), ("stm32f405_startup.c", strict),
                        ("pil_board.c", strict)):
        obj = folder / name.replace(".c", ".o")
        _run(["arm-none-eabi-gcc", *flags, *extra, "-c", name, "-o", obj], folder)
        objects.append(obj)
    elf = folder / "pil.elf"
    _run(["arm-none-eabi-gcc", *CPU_FLAGS["f32"], "-nostartfiles", "-T", "stm32f405.ld",
          "-Wl,--gc-sections", *objects, "-lm", "-lc", "-lgcc", "-o", elf], folder)
    nm = subprocess.run(["arm-none-eabi-nm", "--defined-only", str(folder / "isr_paper_robust.o")],
                        capture_output=True, text=True, check=True).stdout
    handlers = [line.split()[-1] for line in nm.splitlines() if line.split()[1] in "tT"]
    return elf, {"step": f"{src.name}_step", "isr": handlers,
                 "stack_bytes_static": stack.get(f"{src.name}_step", 0)}


def _symbols(elf: Path) -> dict[str, int]:
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    return {parts[2]: int(parts[0], 16) for parts in map(str.split, out.splitlines())
            if len(parts) == 3}


def _one_instruction_per_block() -> list[str]:
    """qemu-system-arm's option for one instruction per translation block (so that the
    exec trace has a line per instruction): ``-singlestep`` before QEMU 8.1, ``-accel
    tcg,one-insn-per-tb=on`` from 8.1, where ``-singlestep`` was deprecated."""
    text = subprocess.run(["qemu-system-arm", "--version"], capture_output=True,
                          text=True).stdout
    found = re.search(r"version (\d+)\.(\d+)", text)
    version = tuple(map(int, found.groups())) if found else (0, 0)
    return ["-accel", "tcg,one-insn-per-tb=on"] if version >= (8, 1) else ["-singlestep"]


def run_image(elf: Path, folder: Path, names: dict, timeout: float,
              fault_offsets: tuple[int, int] = (0, 0)) -> dict:
    """Run the image under qemu-system-arm (netduinoplus2, instruction-counted virtual
    time, semihosting), its execution trace filtered to the ISR and the step streamed
    into :func:`.cycles.calls`; killed after ``timeout`` [s] of wall time (a hung image:
    a fault handler's loop, an interrupt that never comes).  The addresses of the bytes
    its RAM faults flip (``fault_offsets`` into the example's ``cfg`` and ``state``) go
    on the semihosting command line.  Returns the records, the summary, the calls and
    the disassembly."""
    symbols = _symbols(elf)
    low, high = symbols["_control_start"], symbols["_control_end"]
    faults = [symbols[name] + offset for name, offset in zip(("cfg", "state"), fault_offsets,
                                                              strict=True)]
    cmd = ["qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
           "-serial", "none", "-semihosting-config",
           "enable=on,target=native,arg=pil," + ",".join(f"arg={a:x}" for a in faults),
           "-icount", "shift=0,sleep=off", *_one_instruction_per_block(), "-d", "exec,nochain",
           "-dfilter", f"0x{low:x}..0x{high - 1:x}", "-D", "/dev/stdout", "-kernel", elf.name]
    with open(folder / "qemu.err", "w+") as err:
        proc = subprocess.Popen(cmd, cwd=folder, stdout=subprocess.PIPE, stderr=err)
        watchdog = threading.Timer(timeout, proc.kill)
        watchdog.start()
        try:
            found = calls(proc.stdout, [names["step"]], names["isr"])
            code = proc.wait()
        finally:
            watchdog.cancel()
            proc.stdout.close()
        if code == -signal.SIGKILL:
            raise DclError(f"the PIL image did not finish within {timeout:g} s under "
                           "qemu-system-arm (it hangs: a fault, or no interrupt)")
        err.seek(0)
        message = err.read().strip()
    log = folder / "pil.bin"
    data = log.read_bytes() if log.is_file() else b""
    if code != 0 or len(data) < _SUMMARY.itemsize:
        raise DclError(f"the PIL image failed under qemu-system-arm (exit {code}, "
                       f"{len(data)} bytes logged){': ' + message if message else ''}")
    summary_ = np.frombuffer(data[-_SUMMARY.itemsize:], dtype=_SUMMARY)[0]
    records = np.frombuffer(data[:-_SUMMARY.itemsize], dtype=_RECORD)
    if summary_["magic"] != _MAGIC or summary_["samples"] != len(records):
        raise DclError(f"the PIL log is not whole: {len(records)} records, summary "
                       f"{summary_.tolist()}")
    stale = np.flatnonzero(records["stale"])
    if len(stale):
        raise DclError(
            f"the board's plant step overran the sample period before sample {stale[0]}: "
            f"the emulated world cannot keep up at this rate (it counts 1 ns an "
            f"instruction, and the plant steps in soft double); lower --rate")
    return {"records": records, "summary": summary_, "calls": found,
            "code": disassembly(subprocess.run(["arm-none-eabi-objdump", "-d", str(elf)],
                                               capture_output=True, text=True,
                                               check=True).stdout)}


def _host(request: PilRequest, cache_dir: str | Path) -> FirmwareController:
    """The host build of the step, initialized as the target's (the same floats)."""
    scenario = request.scenario
    return FirmwareController("f32", robot=scenario.robot, gains=scenario.gains,
                              controller=scenario.controller, tau_max=scenario.tau_max,
                              dt_max=float(np.float32(request.dt_max)), lag=request.lag,
                              cache_dir=cache_dir)


def _fault_offsets(host: FirmwareController) -> tuple[int, int]:
    """The bytes a RAM fault flips: one of the config (in its first field, under its
    checksum) and one of the state's tag, as offsets in their structs [B]."""
    return _CONFIG_BYTE, type(host.state).tag.offset


def _flip(struct, offset: int) -> None:
    (ctypes.c_ubyte * ctypes.sizeof(struct)).from_buffer(struct)[offset] ^= 0x10


def replay(request: PilRequest, records: np.ndarray, cache_dir: str | Path) -> dict:
    """The host build of the same step on the target's logged inputs, initialized as the
    target was, its RAM faults flipped in the host's structs, and reset or initialized
    again where the target's policy did: where its torques or statuses differ from the
    target's, bit for bit."""
    scenario = request.scenario
    host = _host(request, cache_dir)
    config_byte, state_tag = _fault_offsets(host)
    faults = {k: kind for k, kind in request.glitches if kind in ("config", "state")}
    p = scenario.descriptor.param_vector(scenario.robot, scenario.gains)
    zero = np.zeros(2, dtype=np.float32)
    differ = []
    for k, rec in enumerate(records):
        if faults.get(k) == "config":
            _flip(host.config, config_byte)
        elif faults.get(k) == "state":
            _flip(host.state, state_tag)
        if rec["status"] < 0:
            expected, status = zero, -1
        else:
            inp = rec["in"].astype(float)
            out = host.step(inp[0:3], inp[3:5], inp[5:14], inp[14])
            status = int(out.status)
            expected = out.tau.astype(np.float32) if out.status == Status.OK else zero
            if rec["action"] == _ACTIONS.index("reset"):
                host.reset()
            elif rec["action"] == _ACTIONS.index("reinit"):
                host.init(p, scenario.tau_max, float(np.float32(request.dt_max)), request.lag)
        if status != rec["status"] or expected.view(np.uint32).tolist() != \
                rec["tau"].view(np.uint32).tolist():
            differ.append({"sample": k, "status": [int(rec["status"]), status],
                           "tau": [rec["tau"].tolist(), expected.tolist()]})
    return {"bit_identical": not differ, "differing_samples": len(differ),
            "first_differences": differ[:5]}


def _call_figures(found: list, code: dict, request: PilRequest, records: np.ndarray
                  ) -> dict:
    """Instructions and estimated Cortex-M4 cycles per step call in the interrupt, and
    each sample's count under ``"instructions"`` ((N,), -1 where the ISR did not step)."""
    stepped = records["status"] >= 0
    if len(found) != stepped.sum():
        raise DclError(f"the trace holds {len(found)} step calls, the log {stepped.sum()} "
                       "stepped samples")
    per_sample = np.full(len(records), -1)
    if not found:
        return {"calls": 0, "instructions": per_sample}
    counts = np.array([call.instructions for call in found])
    per_sample[stepped] = counts
    m4 = np.array([cycles(call, code, M4_CYCLES) for call in found])
    period_cycles = CPU_HZ / request.rate
    return {"calls": len(found), "instructions_typical": int(np.median(counts)),
            "instructions_worst": int(counts.max()), "instructions_best": int(counts.min()),
            "cycles_m4_typical": int(np.median(m4)), "cycles_m4_worst": int(m4.max()),
            "isr_load_worst": float(m4.max() / period_cycles), "cycle_table": M4_CYCLES.name,
            "instructions": per_sample}


def run_pil(request: PilRequest, cache_dir: str | Path = "build/cache",
            timeout: float | None = None) -> dict:
    """Build and run the PIL image of ``request``; the figures (see the module doc), with
    the run's records under ``"records"`` (structured array, one row per sample) and the
    instructions of each sample's step under ``"instructions"``.
    ``timeout`` [s] bounds the emulation (default: 120 s and 0.5 s per sample)."""
    timeout = 120.0 + 0.5 * request.samples if timeout is None else timeout
    message = missing_tools()
    if message:
        raise PilToolchainMissing(message)
    with tempfile.TemporaryDirectory(prefix="dcl_pil_") as tmp:
        folder = Path(tmp)
        elf, names = build_image(request, folder, cache_dir)
        ran = run_image(elf, folder, names, timeout,
                        _fault_offsets(_host(request, cache_dir)))
    records, summary_ = ran["records"], ran["summary"]
    statuses = {}
    for value in records["status"]:
        label = "NOT_STEPPED" if value < 0 else Status(int(value)).name
        statuses[label] = statuses.get(label, 0) + 1
    checked = records["fp_checked"] == 1
    q, ref = records["in"][:, 0:2].astype(float), records["in"][:, 5:7].astype(float)
    scenario = request.scenario
    return {
        "toolchain": "; ".join(subprocess.run([tool, "--version"], capture_output=True,
                                              text=True).stdout.splitlines()[0]
                               for tool in ("arm-none-eabi-gcc", "qemu-system-arm")),
        "controller": scenario.controller, "reference": scenario.reference,
        "samples": request.samples, "rate_hz": request.rate, "lag": request.lag,
        "dt_max": request.dt_max, "cpu_hz": CPU_HZ,
        "machine": "qemu-system-arm -M netduinoplus2 (STM32F405, Cortex-M4F)",
        **replay(request, records, cache_dir),
        "statuses": statuses,
        "actions": {name: int((records["action"] == i).sum())
                    for i, name in enumerate(_ACTIONS) if (records["action"] == i).any()},
        "fp_interrupts_checked": int(checked.sum()),
        "fp_registers_changed": int(records["fp_changed"][checked].sum()),
        "handler_stack_bytes": int(summary_["handler_stack"]),
        "handler_stack_size": int(summary_["handler_size"]),
        "stack_bytes_static": names["stack_bytes_static"],
        "thread_stack_bytes": int(summary_["thread_stack"]),
        "thread_stack_size": int(summary_["thread_size"]),
        "position_error_max": float(np.hypot(*(ref - q).T).max()),
        **_call_figures(ran["calls"], ran["code"], request, records),
        "records": records,
    }


def pil_failures(figures: dict) -> list[str]:
    """What the run shows wrong: torques not bit-identical, a changed FP register, an
    interrupt never checked, a stack used up."""
    failed = []
    if not figures["bit_identical"]:
        failed.append(f"{figures['differing_samples']} samples differ from the host f32 step "
                      f"(first: {figures['first_differences'][0]})")
    if figures["fp_registers_changed"]:
        failed.append(f"{figures['fp_registers_changed']} FP registers changed across the "
                      "interrupts")
    if not figures["fp_interrupts_checked"]:
        failed.append("no interrupt came while the FP registers were held")
    for stack in ("handler", "thread"):
        if figures[f"{stack}_stack_bytes"] >= figures[f"{stack}_stack_size"]:
            failed.append(f"the {stack} stack ({figures[f'{stack}_stack_size']} B) is used up")
    return failed


def summary(figures: dict) -> list[str]:
    """The lines ``dcl-sym pil`` prints."""
    identical = "bit-identical to" if figures["bit_identical"] else \
        f"DIFFERENT from ({figures['differing_samples']} samples)"
    statuses = ", ".join(f"{k} {v}" for k, v in sorted(figures["statuses"].items()))
    lines = [
        f"{figures['controller']} f32 step in SysTick at {figures['rate_hz']:g} Hz on "
        f"{figures['machine']}, {figures['samples']} samples on {figures['reference']}",
        f"  torques {identical} the host f32 step on the same inputs; statuses: {statuses}",
    ]
    if figures["calls"]:
        lines.append(
            f"  {figures['instructions_typical']} instructions per call typical, "
            f"{figures['instructions_worst']} worst; {figures['cycles_m4_typical']} / "
            f"{figures['cycles_m4_worst']} estimated M4 cycles "
            f"({100 * figures['isr_load_worst']:.2g} % of the period at "
            f"{figures['cpu_hz'] / 1e6:g} MHz)")
    lines += [
        f"  handler stack {figures['handler_stack_bytes']} B of {figures['handler_stack_size']} B"
        f" (exception frame with FP context, ISR, step; the step alone "
        f"{figures['stack_bytes_static']} B by -fstack-usage); the board's thread stack "
        f"{figures['thread_stack_bytes']} B of {figures['thread_stack_size']} B",
        f"  FP context preserved: {figures['fp_registers_changed']} registers changed over "
        f"{figures['fp_interrupts_checked']} interrupts checked; largest position error "
        f"{figures['position_error_max']:.3g} m",
    ]
    return lines


def figures_json(figures: dict) -> str:
    """The figures as JSON text (the per-sample ones left out: see :func:`samples_csv`)."""
    return json.dumps({k: v for k, v in figures.items()
                       if k not in ("records", "instructions")}, indent=2,
                      sort_keys=True) + "\n"


def samples_csv(figures: dict) -> str:
    """One CSV line per sample: t [s], the step's input, the torque, status, action and
    the step's instructions (empty where it did not step)."""
    names = ["x", "y", "theta", "v", "omega", "x_r", "y_r", "theta_r", "v_r", "omega_r",
             "v_r_dot", "omega_r_dot", "v_r_ddot", "omega_r_ddot", "dt"]
    lines = [",".join(["t", *names, "tau_l", "tau_r", "status", "action", "instructions"])]
    for k, (rec, count) in enumerate(zip(figures["records"], figures["instructions"],
                                         strict=True)):
        values = [repr(float(v)) for v in (*rec["in"], *rec["tau"])]
        lines.append(",".join([repr(k / figures["rate_hz"]), *values, str(int(rec["status"])),
                               _ACTIONS[int(rec["action"])], str(count) if count >= 0 else ""]))
    return "\n".join(lines) + "\n"


def write_outputs(figures: dict, folder: str | Path) -> list[Path]:
    """``pil.json`` and ``pil_samples.csv`` into ``folder``, written together atomically."""
    folder = Path(folder)
    files = {folder / "pil.json": figures_json(figures).encode(),
             folder / "pil_samples.csv": samples_csv(figures).encode()}
    atomic_write_files(files)
    return list(files)

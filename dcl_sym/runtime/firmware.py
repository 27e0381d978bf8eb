"""The firmware step on the host: its C (:mod:`dcl_sym.codegen.firmware`) compiled as a
shared library and stepped from Python through ``ctypes``.

:class:`FirmwareController` is the binding the sampled simulation, the tests and
``make firmware`` use; its ``ctypes`` structures are built from the same field lists
the emitter prints (:func:`dcl_sym.codegen.firmware.struct_fields`), so the two
cannot drift apart.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from ..codegen.build import compile_library, load_library
from ..codegen.firmware import (
    LAGS,
    PRECISIONS,
    FirmwareSource,
    Plausibility,
    Status,
    StepLayout,
    controller_layout,
    firmware_sources,
    plausibility_limits,
    struct_fields,
)
from ..codegen.library import GeneratedLibrary
from ..controllers import CONTROLLERS, Controller
from ..core.params import RobotParams
from ..errors import ParameterError, ParameterTypeError
from ..verify.margins import lowest_stable_rate
from ..verify.operating_point import MarginOptions
from .compiled import ControllerStep, _Controller

__all__ = ["FirmwareController", "StepResult", "compile_host", "stable_rates",
           "verified_layout"]


@cache
def stable_rates(controller: Controller, robot: RobotParams | None = None, gains=None
                 ) -> tuple[float | None, ...]:
    """The lowest stable sample rate [Hz] of ``controller`` with ``robot`` and ``gains``
    (default: the paper's robot, its default gains) per lag 0 .. LAGS - 1 samples of nu
    (:func:`dcl_sym.verify.margins.lowest_stable_rate` on the figure-eight; None where no
    rate scanned is stable); a few seconds per lag, once per process."""
    options = MarginOptions(robot=robot or RobotParams(), gains=gains)
    return tuple(lowest_stable_rate(controller, lag, options=options) for lag in range(LAGS))


def verified_layout(controller: Controller, robot: RobotParams | None = None, gains=None
                    ) -> StepLayout:
    """The firmware layout of ``controller`` for ``robot`` and ``gains``, with their own
    stable sample periods: those recorded for the defaults, else :func:`stable_rates`.
    Its firmware's init refuses any other p (``UNVERIFIED_GAINS``).

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS
    >>> from dcl_sym.runtime.firmware import verified_layout
    >>> verified_layout(CONTROLLERS["paper_robust"]).verified_for
    'the default robot and gains'
    """
    if np.array_equal(controller.param_vector(robot, gains), controller.param_vector()):
        return controller_layout(controller)
    return controller_layout(controller, robot, gains, stable_rates(controller, robot, gains))


def compile_host(source: FirmwareSource, cache_dir: str | Path = "build/cache") -> Path:
    """The firmware file pair compiled for the host as a shared library (cached by content
    hash, with the strict flags of :data:`dcl_sym.codegen.flags.CFLAGS`)."""
    return compile_library(
        GeneratedLibrary(source.name, (), source.source, source.header, source.ctype),
        cache_dir)


_CTYPES_KIND = {"int": ctypes.c_int, "uint": ctypes.c_uint, "tag": ctypes.c_uint32}


def _ctypes_structs(layout: StepLayout, source: FirmwareSource) -> dict[str, type]:
    real = ctypes.c_float if source.ctype == "float" else ctypes.c_double
    structs = {}
    for kind, fields in struct_fields(layout, source.n_hoisted).items():
        members = []
        for fld in fields:
            base = real if fld.kind == "real" else _CTYPES_KIND[fld.kind]
            members.append((fld.name, base * fld.count if fld.array else base))
        structs[kind] = type(f"{source.name}_{kind}", (ctypes.Structure,),
                             {"_fields_": members})
    return structs


@dataclass(frozen=True)
class StepResult:
    """What one firmware step returned: the status and every output field (arrays)."""

    status: Status
    tau: np.ndarray
    tau_demand: np.ndarray
    extras: dict[str, np.ndarray]
    theta_e: float
    saturated: int
    held: bool


def _sized(values: Sequence[float], name: str, size: int) -> list[float]:
    """``values`` as a list of ``size`` entries, or a ParameterError naming ``name``."""
    try:
        values = list(values)
    except TypeError:
        raise ParameterTypeError(f"`{name}` must be a sequence of {size} numbers, got "
                                 f"{values!r}") from None
    if len(values) != size:
        raise ParameterError(f"`{name}` must have {size} values, got {len(values)}")
    return values


def _limits(tau_max: float | Sequence[float]) -> tuple[float, float]:
    values = np.broadcast_to(np.asarray(tau_max, dtype=float), (2,))
    if np.isnan(values).any() or not (values > 0).all():
        shown = float(values[0]) if np.ndim(tau_max) == 0 else values.tolist()
        raise ParameterError(f"`tau_max` must be > 0 (per wheel; inf for no limit), got {shown}")
    return float(values[0]), float(values[1])


class FirmwareController:
    """The generated firmware step compiled for the host, stepped through ``ctypes``.

    Parameters
    ----------
    precision : {"f32", "f64"}
        Which firmware file: float or double.
    robot : RobotParams, optional
        The controller's robot model (default: the paper's).
    gains : gains of ``controller``, optional
        Its gains (default: its own).  The firmware is generated for this robot and
        these gains, with their own stable sample periods (computed by the margins when
        they are not the defaults: a few seconds per lag, once per process).
    controller : str
        A name of :data:`dcl_sym.controllers.CONTROLLERS` (default: the paper's).
    tau_max : float or (2,) sequence
        Torque limit per wheel [N m], > 0; ``inf`` (the default) for none.
    dt_max : float, optional
        Largest accepted sample time [s], > 0 and at most the stable sample period of
        ``lag`` (default: that period).
    lag : int
        Samples of measurement lag of the deployment, 0 .. LAGS - 1.
    plausibility : Plausibility, optional
        Plausibility limits (default: those init sets, the layout's).
    cache_dir : path
        Where the compiled library is kept.

    Raises
    ------
    ParameterError
        A limit <= 0, a lag or dt_max out of range, or parameters the C init rejects
        (e.g. out of the float range in f32); the message names the field and the value.

    Examples
    --------
    >>> from dcl_sym import FirmwareController
    >>> step = FirmwareController("f64")  # compiled once into build/cache
    >>> ref = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x_r, y_r, theta_r, v_r, ...
    >>> out = step.step(q=[0.0, 0.0, 0.0], nu=[1.0, 0.0], ref=ref, dt=1e-3)
    >>> out.status.name, out.tau.shape
    ('OK', (2,))
    """

    def __init__(self, precision: str = "f32", robot: RobotParams | None = None,
                 gains=None, tau_max: float | Sequence[float] = math.inf,
                 dt_max: float | None = None, cache_dir: str | Path = "build/cache",
                 controller: str = "paper", lag: int = 0,
                 plausibility: Plausibility | None = None) -> None:
        if precision not in PRECISIONS:
            raise ParameterError(f"`precision` must be one of {tuple(PRECISIONS)}, "
                             f"got {precision!r}")
        limits = _limits(tau_max)
        if controller not in CONTROLLERS:
            raise ParameterError(f"unknown controller {controller!r}; known: "
                                 f"{', '.join(CONTROLLERS)}")
        descriptor = CONTROLLERS[controller]
        self.controller = controller
        self.precision = precision
        self.cache_dir = cache_dir
        self._load(verified_layout(descriptor, robot, gains))
        if isinstance(lag, bool) or not isinstance(lag, int) or not 0 <= lag < LAGS:
            raise ParameterError(f"`lag` must be an integer in [0, {LAGS - 1}] samples, got "
                                 f"{lag!r}")
        stable = self.layout.dt_stable[lag]
        dt_max = stable if dt_max is None else dt_max
        if not (math.isfinite(dt_max) and 0 < dt_max <= stable):
            raise ParameterError(f"`dt_max` must be > 0 and at most the stable sample period "
                                 f"{stable:.6g} s of {controller} with a lag of {lag} "
                                 f"samples, got {dt_max}")
        p = descriptor.param_vector(robot, gains)
        status = self.init(p, limits, dt_max, lag, plausibility)
        if status != Status.OK:
            raise ParameterError(f"the {precision} firmware init rejected the parameters "
                             f"({status.name}): p = {p.tolist()}, tau_max = {list(limits)}, "
                             f"dt_max = {dt_max}, lag = {lag}")
        self.reset()

    def _load(self, layout: StepLayout) -> None:
        """Compile and load the firmware of ``layout``, with fresh structures."""
        self.layout = layout
        self.source = firmware_sources(layout)[list(PRECISIONS).index(self.precision)]
        self.lib = load_library(compile_host(self.source, self.cache_dir))
        self.structs = _ctypes_structs(layout, self.source)
        self._real = ctypes.c_float if self.source.ctype == "float" else ctypes.c_double
        self.dtype = np.float32 if self.source.ctype == "float" else np.float64
        self.config = self.structs["config"]()
        self.state = self.structs["state"]()
        self._input = self.structs["input"]()
        self._output = self.structs["output"]()

    def _call(self, fn: str, *args) -> Status:
        return Status(getattr(self.lib, f"{self.source.name}_{fn}")(*args))

    def _reals(self, values: Sequence[float], name: str | None = None, size: int = 0):
        """``values`` as a C array; with a ``name``, refused unless it has ``size``
        entries (the C reads that many)."""
        values = _sized(values, name, size) if name else values
        return (self._real * len(values))(*values)

    def init(self, p: Sequence[float], tau_max: Sequence[float], dt_max: float, lag: int = 0,
             plausibility: Plausibility | None = None) -> Status:
        """Call the C init on ``self.config`` without Python-side checks of the values
        (for tests of the C guards; the lengths of ``p`` and ``tau_max`` are checked,
        as the C reads them whole), then, if given, the plausibility setter; returns the
        status."""
        status = self._call("init", self._reals(p, "p", len(self.layout.param_names)),
                            self._reals(tau_max, "tau_max", 2), self._real(dt_max),
                            ctypes.c_uint(lag), ctypes.byref(self.config))
        if status != Status.OK or plausibility is None:
            return status
        return self.set_plausibility(plausibility)

    def init_sampled(self, p: Sequence[float], tau_max: Sequence[float], period: float,
                     lag: int, robot: RobotParams, reference: str,
                     initial: Sequence[float]) -> Status:
        """Init for a sampled loop at ``period`` [s] with ``lag`` samples of measurement
        lag: dt_max two periods, at most the stable period of the lag (a period beyond
        it, or a lag the firmware does not know, is INVALID_PARAMETER); the
        plausibility limits of the robot, the shipped ``reference`` and the ``initial``
        (x_0, y_0, v_0, omega_0) (:func:`dcl_sym.codegen.firmware.plausibility_limits`).
        When p (``robot`` and the gains at its end) is not what this instance's firmware
        was generated for, the firmware of p is generated and loaded first, with its own
        stable periods (invalid gains are left to the C init to refuse)."""
        if not 0 <= lag < LAGS:
            return Status.INVALID_PARAMETER
        descriptor = CONTROLLERS[self.controller]
        if tuple(float(v) for v in p) != self.layout.verified_p:
            names = descriptor.gain_names
            try:
                gains = descriptor.gains(**dict(zip(names, p[len(p) - len(names):],
                                                    strict=True)))
            except ValueError:
                gains = None
            if gains is not None and np.array_equal(descriptor.param_vector(robot, gains), p):
                self._load(verified_layout(descriptor, robot, gains))
        dt_max = period if period > self.layout.dt_stable[lag] else \
            min(2 * period, self.layout.dt_stable[lag])
        limits = plausibility_limits(descriptor, robot, reference, dt_max, tuple(initial))
        return self.init(p, tau_max, dt_max, lag, limits)

    def set_tau_max(self, tau_max: Sequence[float]) -> Status:
        """The C setter of the torque limits (checked there); its status."""
        return self._call("set_tau_max", ctypes.byref(self.config), self._reals(tau_max))

    def set_dt_max(self, dt_max: float, lag: int = 0) -> Status:
        """The C setter of dt_max for a measurement lag (checked there); its status."""
        return self._call("set_dt_max", ctypes.byref(self.config), self._real(dt_max),
                          ctypes.c_uint(lag))

    def set_plausibility(self, limits: Plausibility) -> Status:
        """The C setter of the plausibility limits (checked there); its status."""
        xc_max = (self._reals(limits.xc_max),) if self.layout.state_names else ()
        return self._call("set_plausibility", ctypes.byref(self.config),
                          self._reals(limits.q_max), self._reals(limits.nu_max),
                          self._reals(limits.ref_max), self._real(limits.jump_max), *xc_max)

    def reset(self) -> Status:
        """Zero the controller state (the next step seeds theta_e)."""
        return self._call("reset", ctypes.byref(self.state))

    def reseed_heading(self) -> Status:
        """Keep the state, but let the next step re-branch theta_e whatever the jump of
        theta_r - theta (after a heading re-zero); its status."""
        return self._call("reseed_heading", ctypes.byref(self.state))

    def step(self, q: Sequence[float], nu: Sequence[float], ref: Sequence[float],
             dt: float) -> StepResult:
        """One firmware step on the measured q (3), nu (2), the reference sample ref (9)
        and dt [s]; inputs go to the C unchecked, the C's status comes back."""
        inp = self._input
        inp.q[:], inp.nu[:], inp.ref[:] = (_sized(values, name, len(getattr(inp, name)))
                                           for name, values in (("q", q), ("nu", nu),
                                                                ("ref", ref)))
        inp.dt = dt
        fn = getattr(self.lib, f"{self.source.name}_step")
        status = Status(fn(ctypes.byref(self.config), ctypes.byref(self.state),
                           ctypes.byref(inp), ctypes.byref(self._output)))
        out = self._output
        arr = lambda field: np.array(getattr(out, field)[:], dtype=float)  # noqa: E731
        return StepResult(status, arr("tau"), arr("tau_demand"),
                          {name: arr(name) for name, _ in self.layout.extras},
                          float(out.theta_e), int(out.saturated), bool(out.held))

    def controller_step(self, outputs: Sequence[str]) -> ControllerStep:
        """This step for the compiled sampled loop, on this instance's structures: its
        row is ``[tau, xc, nu_c, *outputs]`` (``outputs``: the controller's own, by name);
        ``reset`` zeroes the state."""
        inp, out = type(self._input), type(self._output)
        in_offsets = np.array([getattr(inp, name).offset for name in ("q", "nu", "ref", "dt")],
                              dtype=np.int_)
        extras = dict(self.layout.extras)
        fields = [(0, "tau", 2), *([(1, "xc", len(self.layout.state_names))]
                                   if self.layout.state_names else []),
                  *((0, name, extras[name]) for name in ("nu_c", *outputs))]
        pieces = np.array([(where, getattr(type(self.state) if where else out, name).offset,
                            count) for where, name, count in fields], dtype=np.int_)
        struct = _Controller(
            fw=ctypes.cast(getattr(self.lib, f"{self.source.name}_step"), ctypes.c_void_p),
            cfg=ctypes.addressof(self.config), state=ctypes.addressof(self.state),
            inp=ctypes.addressof(self._input), out=ctypes.addressof(self._output),
            real_size=ctypes.sizeof(self._real), in_offsets=in_offsets.ctypes.data,
            n_pieces=len(pieces), pieces=pieces.ctypes.data)
        return ControllerStep(struct, len(self.layout.state_names),
                              int(pieces[:, 2].sum()), self.reset, (in_offsets, pieces))

    @property
    def xc(self) -> np.ndarray:
        """The controller state xc (a copy; empty for a static law)."""
        if not self.layout.state_names:
            return np.zeros(0)
        return np.array(self.state.xc[:], dtype=float)

"""Direct calls of compiled generated functions on NumPy buffers, the compiled stepping
loop (:class:`Integrator`) and the compiled sampled loop (:class:`SampledLoop`, with the
controller step it calls: :func:`generated_step` or the firmware's).

:func:`dcl_sym.codegen.build.load` gives a :class:`casadi.Function` (``casadi.external``)
for any generated function; that is the general interface.  For the hot loops
(whole-horizon simulation, sweeps) this module calls the compiled libraries through
``ctypes``:
inputs and outputs are NumPy arrays used in place (no conversion to ``DM``), the work
arrays are allocated once per caller, and the GIL is released during the call, so
threads run simulations in parallel.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.build import load_library
from ..controllers.layout import PLANT_OUTPUTS, PLANT_STATE
from ..errors import LibraryError, ParameterError, ParameterTypeError

__all__ = ["METHODS", "CompiledFunction", "ControllerStep", "Integrator", "SampledLoop",
           "SampledSolution", "Solution", "check_layout", "generated_step"]

_C_REAL = {np.dtype(np.float64): ctypes.c_double, np.dtype(np.float32): ctypes.c_float}


class CompiledFunction:
    """A generated function of a compiled library, callable on NumPy arrays.

    Parameters
    ----------
    library : path
        The compiled shared library (from :func:`dcl_sym.codegen.build.compile_library`).
    function : casadi.Function
        The symbolic function it was generated from (names, shapes).
    dtype : numpy dtype
        ``float64`` for a library generated with casadi_real = double, ``float32`` for
        the float library.

    Not thread-safe per instance (the work arrays are shared); use one instance per
    thread (:meth:`clone`).
    """

    def __init__(self, library: str | Path, function: ca.Function,
                 dtype: np.dtype | type = np.float64) -> None:
        self.library = Path(library)
        self.function = function
        self.dtype = np.dtype(dtype)
        if self.dtype not in _C_REAL:
            raise ParameterError(f"`dtype` must be float64 or float32, got {self.dtype}")
        name = function.name()
        try:
            self._dll = load_library(self.library)
            self._call = getattr(self._dll, name)
            work = getattr(self._dll, f"{name}_work")
        except (OSError, AttributeError) as err:
            raise LibraryError(f"cannot load `{name}` from {self.library}: {err}; delete the "
                               "file to have it rebuilt") from err
        self._call.restype = ctypes.c_int
        sizes = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sizes]) != 0:
            raise LibraryError(f"{name}_work of {self.library} failed")
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sizes)
        # pointer arrays as void*: an address is stored without a ctypes cast per call
        self._arg = (ctypes.c_void_p * n_arg)()
        self._res = (ctypes.c_void_p * n_res)()
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1), dtype=self.dtype)
        self._iw_p, self._w_p = self._iw.ctypes.data, self._w.ctypes.data
        self.shapes_in = [function.size_in(i) for i in range(function.n_in())]
        self.shapes_out = [function.size_out(i) for i in range(function.n_out())]

    def clone(self) -> CompiledFunction:
        """A new instance with its own work arrays (for another thread)."""
        return CompiledFunction(self.library, self.function, self.dtype)

    def __call__(self, *args: np.ndarray, out: list[np.ndarray] | None = None
                 ) -> list[np.ndarray]:
        """Evaluate; each input must have the function's size (column-major data).

        Returns the outputs as arrays of shape (columns, rows): column k of a CasADi
        output is row k of the array.  ``out`` may pass preallocated such arrays.
        """
        if len(args) != len(self.shapes_in):
            raise ParameterTypeError(f"{self.function.name()} takes {len(self.shapes_in)} inputs, "
                            f"got {len(args)}")
        keep = []
        for i, (a, (rows, cols)) in enumerate(zip(args, self.shapes_in, strict=True)):
            arr = np.ascontiguousarray(a, dtype=self.dtype)
            if arr.size != rows * cols:
                raise ParameterError(
                    f"input `{self.function.name_in(i)}` of {self.function.name()} must have "
                    f"{rows}x{cols} = {rows * cols} values, got {arr.size}"
                )
            keep.append(arr)
            self._arg[i] = arr.ctypes.data
        if out is None:
            out = [np.empty((cols, rows), dtype=self.dtype) for rows, cols in self.shapes_out]
        for i, (o, (rows, cols)) in enumerate(zip(out, self.shapes_out, strict=True)):
            if not (o.flags.c_contiguous and o.dtype == self.dtype and o.size == rows * cols):
                raise ParameterError(f"output {i} of {self.function.name()} must be a contiguous "
                                 f"{self.dtype} array of {rows * cols} values")
            self._res[i] = o.ctypes.data
        status = self._call(self._arg, self._res, ctypes.c_void_p(self._iw_p),
                            ctypes.c_void_p(self._w_p), 0)
        if status != 0:
            raise LibraryError(f"{self.function.name()} of {self.library} returned {status}")
        return out


#: Methods of the compiled stepping loop (``dcl_sym/codegen/csrc/dcl_integrate.c``;
#: ``lawson5``: ``dcl_expint.c``, through :class:`dcl_sym.runtime.expint.LawsonIntegrator`).
METHODS = {"dopri5": 0, "rk4": 1, "lawson5": 2}
#: Status codes of ``dcl_integrate``.
OK, FULL, DIVERGED, STEP_UNDERFLOW, FN_FAILED = range(5)


def _grown(status: int, capacity: int, max_capacity: int | None) -> int | None:
    """The solution buffer of the loop's next attempt: four times larger, at most
    ``max_capacity``; None: no next attempt (the run ended, or filled the largest)."""
    if status != FULL or (max_capacity is not None and capacity >= max_capacity):
        return None
    return 4 * capacity if max_capacity is None else min(4 * capacity, max_capacity)


@dataclass
class Solution:
    """What one call of the stepping loop produced.

    ``t`` (N,), ``x`` (N, nx), ``y`` (N, ny): the solution samples (the start, then
    ``n_sub`` per accepted step); ``x_rec``, ``y_rec``: the record at the requested
    times; ``status`` (0 = OK, see :data:`OK` ...), ``t_reached`` and ``x_end`` where the
    run stopped; ``accepted``, ``rejected`` steps and ``evaluations`` of the system.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    x_rec: np.ndarray
    y_rec: np.ndarray
    status: int
    t_reached: float
    x_end: np.ndarray
    accepted: int
    rejected: int
    evaluations: int
    h_next: float


class Integrator:
    """The compiled stepping loop around one generated system function
    ``f(t, x, a_2, ...) -> (x_dot, y)`` of the same library.

    Parameters
    ----------
    system : CompiledFunction
        The system function (its work arrays are used by the loop), of a library compiled
        with the loop (:data:`dcl_sym.codegen.build.SIMULATION_SOURCES`).
    seg_arg : int
        Index of the argument that takes the per-segment input (constant between the
        breakpoints of a run, e.g. the disturbance torques).

    Not thread-safe per instance; use one per thread (:meth:`clone`).
    """

    def __init__(self, system: CompiledFunction, seg_arg: int) -> None:
        self.system, self.seg_arg = system, seg_arg
        f = system.function
        self.nx, self.ny = f.size1_out(0), (f.size1_out(1) if f.n_out() > 1 else 0)
        self.nu = f.size1_in(seg_arg)
        self._loop = _loop_symbol(system, "dcl_integrate", "stepping loop")
        self._fn = ctypes.cast(system._call, ctypes.c_void_p)
        self._work = np.zeros(16 * self.nx + self.ny)
        self._kept: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    #: The methods of :data:`METHODS` this loop runs.
    methods = ("dopri5", "rk4")

    def clone(self) -> Integrator:
        return Integrator(self.system.clone(), self.seg_arg)

    def run(self, x0: np.ndarray, breaks: np.ndarray, seg_u: np.ndarray,
            fixed: dict[int, np.ndarray], *, method: str = "dopri5", rtol: float = 1e-7,
            atol: float = 1e-9, h_max: float = np.inf, h: float = 0.0, n_sub: int = 1,
            x_limit: float = 1e8, t_rec: np.ndarray | None = None, capacity: int = 4096,
            max_capacity: int | None = None, keep_y: bool = True,
            reuse: bool = False) -> Solution:
        """Integrate from ``breaks[0]`` to ``breaks[-1]``; ``seg_u[k]`` is the
        per-segment input on [breaks[k], breaks[k+1]], ``fixed`` the other arguments by
        index.  The solution buffer grows (the run is repeated) if ``capacity`` samples
        do not suffice, up to ``max_capacity`` (None: no bound); a run that needs more
        ends with the status :data:`FULL`.

        With ``reuse=True`` the solution samples (``t``, ``x``, ``y``) are views of
        buffers this integrator keeps for its next runs (up to :data:`KEPT_BYTES`), valid
        until its next run: a caller copies what it keeps.  Memory written afresh costs
        a page fault per 4 kB, which for a short run is a fifth of its time."""
        if method not in self.methods:
            raise ParameterError(f"`method` of {type(self).__name__} must be one of "
                                 f"{self.methods}, got {method!r}")
        f = self.system
        breaks = np.ascontiguousarray(breaks, dtype=float)
        seg_u = np.ascontiguousarray(seg_u, dtype=float).reshape(len(breaks) - 1, self.nu)
        x0 = np.ascontiguousarray(x0, dtype=float)
        t_rec = np.zeros(0) if t_rec is None else np.ascontiguousarray(t_rec, dtype=float)
        keep = {i: np.ascontiguousarray(a, dtype=float) for i, a in fixed.items()}
        for i, a in keep.items():
            f._arg[i] = a.ctypes.data
        x_rec = np.zeros((len(t_rec), self.nx))
        y_rec = np.zeros((len(t_rec), self.ny))
        counts = np.zeros(4, dtype=np.int64)
        t_reached, h_next = ctypes.c_double(), ctypes.c_double()
        x_end = np.zeros(self.nx)
        capacity = min(capacity, max_capacity or capacity)
        while True:
            t_sol, x_sol, y_sol = self._samples(capacity, keep_y, reuse)
            status = self._loop(
                self._fn, f._arg, f._res, ctypes.c_void_p(f._iw_p), ctypes.c_void_p(f._w_p),
                self.nx, self.ny, self.seg_arg, self.nu,
                METHODS[method], ctypes.c_double(rtol), ctypes.c_double(atol),
                ctypes.c_double(h_max), ctypes.c_double(h), ctypes.byref(h_next), n_sub,
                ctypes.c_double(x_limit), _ptr(x0), len(breaks) - 1, _ptr(breaks),
                _ptr(seg_u), ctypes.c_long(len(t_rec)), _ptr(t_rec), _ptr(x_rec),
                _ptr(y_rec) if len(t_rec) else None, ctypes.c_long(capacity), _ptr(t_sol),
                _ptr(x_sol), None if y_sol is None else _ptr(y_sol), _ptr(counts),
                ctypes.byref(t_reached), _ptr(x_end), _ptr(self._work))
            capacity = _grown(status, capacity, max_capacity)
            if capacity is None:
                break
        n = int(counts[0])
        return Solution(t_sol[:n], x_sol[:n], y_sol[:n] if y_sol is not None else
                        np.zeros((n, 0)), x_rec, y_rec, int(status), t_reached.value,
                        x_end, int(counts[1]), int(counts[2]), int(counts[3]),
                        h_next.value)

    def _samples(self, capacity: int, keep_y: bool, reuse: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The solution buffers of ``capacity`` samples (t, x, y; y None without
        ``keep_y``): new ones, or with ``reuse`` those kept from an earlier run (new ones
        when those are smaller, kept in their place if no larger than
        :data:`KEPT_BYTES`)."""
        if not reuse:
            return (np.empty(capacity), np.empty((capacity, self.nx)),
                    np.empty((capacity, self.ny)) if keep_y else None)
        kept = self._kept
        if kept is None or len(kept[0]) < capacity:
            kept = (np.empty(capacity), np.empty((capacity, self.nx)),
                    np.empty((capacity, self.ny)))
            if sum(a.nbytes for a in kept) <= KEPT_BYTES:
                self._kept = kept
        return kept[0][:capacity], kept[1][:capacity], kept[2][:capacity] if keep_y else None


#: The most bytes of solution buffers an :class:`Integrator` keeps for its next runs
#: (``reuse=True``): a run that needs more has buffers of its own.
KEPT_BYTES = 16 * 2**20


class _Field(ctypes.Structure):
    """``dcl_field`` of ``dcl_fields.h``: one field of a C struct as the compiler lays
    it out."""

    _fields_ = [("name", ctypes.c_char_p), ("offset", ctypes.c_long), ("size", ctypes.c_long)]


def check_layout(library: ctypes.CDLL | str | Path, name: str,
                 struct: type[ctypes.Structure]) -> None:
    """Raise :class:`LibraryError` unless the C struct ``name`` of ``library`` and its
    ctypes twin ``struct`` have the same fields in the same order, each at the same byte
    offset with the same size, and the same size in all (``long <name>_layout(const
    dcl_field**)`` of the C, ``dcl_fields.h``): a hand copy of a C struct that drifted
    from it would read and write the wrong bytes."""
    if not isinstance(library, ctypes.CDLL):
        library = load_library(library)
    layout = getattr(library, f"{name}_layout")
    layout.restype = ctypes.c_long
    table = ctypes.POINTER(_Field)()
    size = layout(ctypes.byref(table))
    c_fields = []
    while table[len(c_fields)].name is not None:
        field = table[len(c_fields)]
        c_fields.append((field.name.decode(), field.offset, field.size))
    ours = [(field, getattr(struct, field).offset, getattr(struct, field).size)
            for field, *_ in struct._fields_]
    fix = f"in its ctypes structure {struct.__name__}: rebuild, or update the structure to the C"
    for k in range(max(len(c_fields), len(ours))):
        c, py = (fields[k] if k < len(fields) else None for fields in (c_fields, ours))
        if c is None or py is None or c[0] != py[0]:
            raise LibraryError(f"field {k} of `{name}` is {_field_name(c)} in the C but "
                               f"{_field_name(py)} {fix}")
        if c != py:
            raise LibraryError(f"`{name}.{c[0]}` is {c[2]} bytes at byte {c[1]} in the C but "
                               f"{py[2]} bytes at byte {py[1]} {fix}")
    if size != ctypes.sizeof(struct):
        raise LibraryError(f"`{name}` is {size} bytes in the C but {ctypes.sizeof(struct)} {fix}")


def _field_name(field: tuple | None) -> str:
    return "missing" if field is None else f"`{field[0]}`"


def _loop_symbol(function: CompiledFunction, name: str, what: str):
    """The loop ``name`` of the library of ``function`` (returning a C int)."""
    try:
        loop = getattr(function._dll, name)
    except AttributeError as err:
        raise LibraryError(f"{function.library} has no {what} `{name}`: compile it with "
                           "extra_sources=SIMULATION_SOURCES") from err
    loop.restype = ctypes.c_int
    return loop


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(a.ctypes.data)


#: Status codes of ``dcl_sampled`` besides those of ``dcl_integrate``: a firmware status
#: other than OK, a controller state not finite or beyond the limit, a run out of bounds.
FIRMWARE, STATE_DIVERGED, OUT_OF_BOUNDS = 5, 6, 7

_P, _INT, _LONG, _DOUBLE = ctypes.c_void_p, ctypes.c_int, ctypes.c_long, ctypes.c_double


class _Function(ctypes.Structure):
    """``dcl_function`` of ``dcl_integrate.h``: a generated function and its work arrays."""

    _fields_ = [("f", _P), ("arg", _P), ("res", _P), ("iw", _P), ("w", _P)]


def _function(f: CompiledFunction) -> _Function:
    return _Function(ctypes.cast(f._call, _P), ctypes.addressof(f._arg),
                     ctypes.addressof(f._res), f._iw_p, f._w_p)


class _Controller(ctypes.Structure):
    """``dcl_controller`` of ``dcl_sampled.c``."""

    _fields_ = [("step", _Function), ("n_out", _INT), ("sizes", _P), ("fw", _P), ("cfg", _P),
                ("state", _P), ("inp", _P), ("out", _P), ("real_size", _INT),
                ("in_offsets", _P), ("n_pieces", _INT), ("pieces", _P)]


class _SampledRun(ctypes.Structure):
    """``dcl_sampled_run`` of ``dcl_sampled.c``."""

    _fields_ = [
        ("plant", _Function), ("reference", _Function), ("controller", _P), ("sensors", _P),
        ("noise", _P), ("n_xc", _INT), ("width", _INT), ("method", _INT), ("rtol", _DOUBLE),
        ("atol", _DOUBLE), ("h_max", _DOUBLE), ("h", _DOUBLE), ("x_limit", _DOUBLE),
        ("bounds", _DOUBLE * 4), ("actuators", _P), ("n_samples", _LONG), ("samples", _P),
        ("skipped", _P), ("n_switches", _LONG), ("switches", _P), ("tau_d", _P),
        ("n_rec", _LONG), ("t_rec", _P), ("x_rec", _P), ("y_rec", _P), ("cap", _LONG),
        ("t_sol", _P), ("x_sol", _P), ("y_sol", _P), ("held", _P), ("sol_rows", _P),
        ("rec_rows", _P), ("y0", _P), ("xc", _P), ("scratch", _P), ("n_sol", _LONG),
        ("accepted", _LONG), ("failed", _LONG), ("first", _LONG), ("fw_status", _INT),
        ("t_reached", _DOUBLE), ("x_end", _P)]


@dataclass
class ControllerStep:
    """A controller step as the compiled sampled loop calls it: the generated CasADi step
    (:func:`generated_step`) or the shipped firmware step
    (:meth:`dcl_sym.runtime.firmware.FirmwareController.controller_step`).

    Each call gives the held row [tau (2), xc_new (n_xc), nu_c (2), the controller's own
    outputs] (``width`` values); ``reset`` restores its state before a run; ``keep``
    holds what the structure points into."""

    struct: _Controller
    n_xc: int
    width: int
    reset: Callable[[], object]
    keep: tuple = ()


def generated_step(step: CompiledFunction, p: np.ndarray,
                   tau_max: np.ndarray | None = None) -> ControllerStep:
    """The generated step ``(q, nu, ref, xc, p, dt[, tau_max]) -> (tau, xc_new, q_e, nu_c,
    *outputs)`` with the parameters ``p`` (and the torque limits ``tau_max`` [N m] of a
    limited step) for the sampled loop (its work arrays are used)."""
    p = np.ascontiguousarray(p, dtype=float)
    step._arg[4] = p.ctypes.data
    if tau_max is not None:
        tau_max = np.ascontiguousarray(tau_max, dtype=float)
        step._arg[6] = tau_max.ctypes.data
    sizes = np.array([rows * cols for rows, cols in step.shapes_out], dtype=np.intc)
    struct = _Controller(step=_function(step), n_out=len(sizes), sizes=sizes.ctypes.data)
    n_xc = int(sizes[1])
    return ControllerStep(struct, n_xc, int(sizes.sum() - sizes[2]), lambda: None,
                          (p, tau_max, sizes, step))


@dataclass
class SampledSolution:
    """What the compiled sampled loop produced (``dcl_sampled``).

    ``t`` (N,), ``x`` (N, 6), ``y`` (N, 6) (the layouts
    :data:`~dcl_sym.controllers.layout.PLANT_STATE` and ``PLANT_OUTPUTS``): the plant's
    solution (every accepted step; an interval's end is the next one's start);
    ``x_rec``, ``y_rec``: the record;
    ``held`` (n, width): the step's row at each of the n samples, ``sol_rows`` and
    ``rec_rows`` (n,): the rows of the solution and of the record in each sample
    interval.  ``status`` (:data:`OK`, or what stopped the run at sample ``failed``,
    whose interval's solution begins at row ``first``), ``fw_status`` (for
    :data:`FIRMWARE`), ``t_reached`` and ``x_end`` where it stopped, ``xc`` the last
    controller state, ``accepted`` steps."""

    status: int
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    x_rec: np.ndarray
    y_rec: np.ndarray
    held: np.ndarray
    sol_rows: np.ndarray
    rec_rows: np.ndarray
    failed: int
    first: int
    fw_status: int
    t_reached: float
    x_end: np.ndarray
    xc: np.ndarray
    accepted: int


class SampledLoop:
    """The compiled sampled loop (``dcl_sym/codegen/csrc/dcl_sampled.c``) around one
    generated plant system ``(t, Y, tau, tau_d, p_plant) -> (Y_dot, [q_e, q_r])`` (or
    ``p_wheels`` for a plant whose wheels differ) and
    its reference ``t -> signals``, of the same library.  Not thread-safe per instance
    (the work arrays of both functions are used)."""

    def __init__(self, plant: CompiledFunction, reference: CompiledFunction) -> None:
        self.plant, self.reference = plant, reference
        self._loop = _loop_symbol(plant, "dcl_sampled", "sampled loop")
        check_layout(plant._dll, "dcl_sampled_run", _SampledRun)
        check_layout(plant._dll, "dcl_controller", _Controller)
        if reference.shapes_out[0][0] * reference.shapes_out[0][1] > 16:
            raise LibraryError(f"{reference.function.name()} gives more than 16 signals")

    def run(self, step: ControllerStep, y0: np.ndarray, xc0: np.ndarray,
            samples: np.ndarray, switches: np.ndarray, tau_d: np.ndarray,
            p_plant: np.ndarray, *, method: str, rtol: float, atol: float, h_max: float,
            h: float, x_limit: float, bounds: Sequence[float], actuators: ctypes.Structure,
            skipped: np.ndarray | None = None,
            t_rec: np.ndarray | None = None, sensors: ctypes.Structure | None = None,
            noise: np.ndarray | None = None, width: int, capacity: int,
            max_capacity: int | None = None) -> SampledSolution:
        """Run the loop over the sample instants ``samples`` (n + 1), the disturbance
        ``tau_d`` ((len(switches) + 1, 2)) between the ``switches`` inside the run;
        ``actuators`` (a ``dcl_actuators`` structure at rest), ``skipped`` (n,) the
        samples whose step overran (None: none); ``sensors`` (a ``dcl_sensors``
        structure; None: the truth) and ``noise`` ((n, 5) standard normal draws, or
        None); ``width`` of the held row (the step's,
        and 5 measurements with sensors).  The solution buffer grows (the run is
        repeated, the step, the actuators and the sensors restored) if ``capacity`` rows
        do not suffice, up to ``max_capacity`` (None: no bound); a run that needs more
        ends with :data:`FULL`."""
        arrays = {name: np.ascontiguousarray(a, dtype=float) for name, a in (
            ("samples", samples), ("switches", switches), ("tau_d", tau_d), ("y0", y0),
            ("p_plant", p_plant), ("t_rec", np.zeros(0) if t_rec is None else t_rec))}
        n, n_rec = len(arrays["samples"]) - 1, len(arrays["t_rec"])
        self.plant._arg[4] = arrays["p_plant"].ctypes.data
        nx, ny = PLANT_STATE.width, PLANT_OUTPUTS.width
        x_rec, y_rec = np.zeros((n_rec, nx)), np.zeros((n_rec, ny))
        held, x_end = np.zeros((n, width)), np.zeros(nx)
        rows = np.zeros((2, n), dtype=np.int_)
        # DCL_WORK(NX, NY) + 2 n_switches + 64, as dcl_sampled_run.scratch asks
        scratch = np.zeros(16 * nx + ny + 2 * len(arrays["switches"]) + 64)
        noise = None if noise is None else np.ascontiguousarray(noise, dtype=float)
        skip = None if skipped is None else np.ascontiguousarray(skipped, dtype=np.int8)
        initial = None if sensors is None else bytes(sensors)
        at_rest = bytes(actuators)
        run = _SampledRun(
            plant=_function(self.plant), reference=_function(self.reference),
            controller=ctypes.addressof(step.struct),
            sensors=None if sensors is None else ctypes.addressof(sensors),
            noise=None if noise is None else noise.ctypes.data, n_xc=step.n_xc, width=width,
            method=METHODS[method], rtol=rtol, atol=atol, h_max=h_max, h=h, x_limit=x_limit,
            bounds=(_DOUBLE * 4)(*bounds), actuators=ctypes.addressof(actuators),
            n_samples=n, samples=arrays["samples"].ctypes.data,
            skipped=None if skip is None else skip.ctypes.data,
            n_switches=len(arrays["switches"]),
            switches=arrays["switches"].ctypes.data, tau_d=arrays["tau_d"].ctypes.data,
            n_rec=n_rec, t_rec=arrays["t_rec"].ctypes.data, x_rec=x_rec.ctypes.data,
            y_rec=y_rec.ctypes.data, held=held.ctypes.data, sol_rows=rows[0].ctypes.data,
            rec_rows=rows[1].ctypes.data, y0=arrays["y0"].ctypes.data,
            scratch=scratch.ctypes.data, x_end=x_end.ctypes.data)
        capacity = min(capacity, max_capacity or capacity)
        while True:
            xc = np.array(xc0, dtype=float)
            t_sol, x_sol, y_sol = (np.empty((capacity, k)) for k in (1, nx, ny))
            run.cap, run.xc = capacity, xc.ctypes.data
            run.t_sol, run.x_sol, run.y_sol = (a.ctypes.data for a in (t_sol, x_sol, y_sol))
            step.reset()
            ctypes.memmove(ctypes.addressof(actuators), at_rest, len(at_rest))
            if sensors is not None:
                ctypes.memmove(ctypes.addressof(sensors), initial, len(initial))
            status = self._loop(ctypes.byref(run))
            capacity = _grown(status, capacity, max_capacity)
            if capacity is None:
                break
        m = run.n_sol
        return SampledSolution(int(status), t_sol[:m, 0], x_sol[:m], y_sol[:m], x_rec, y_rec,
                               held, rows[0], rows[1], run.failed, run.first, run.fw_status,
                               run.t_reached, x_end, xc, run.accepted)

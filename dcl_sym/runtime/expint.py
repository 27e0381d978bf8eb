"""The exponential stepping loop (``dcl_sym/codegen/csrc/dcl_expint.c``): Lawson's
integrating-factor Dormand-Prince 5(4) for a system whose state block has a constant
linear part A, taken exactly (:class:`LawsonIntegrator`, method ``"lawson5"``).

A is given as a matrix; the loop receives its modal form, computed here once per run:
the eigenvalues lambda of A = V diag(lambda) W, one of each conjugate pair (A is real,
so the coordinates of a pair's modes are conjugate), and the real basis T of those
modes' coordinates y (the block v = T y, :func:`modal_form`).  A matrix that is not
diagonalizable in a well-conditioned basis (a defective or nearly defective A) is
refused: the modal form would lose the accuracy the method is for.
"""

from __future__ import annotations

import ctypes

import numpy as np

from ..errors import LibraryError, ParameterError
from .compiled import CompiledFunction, Integrator, _ptr

__all__ = ["MAX_CONDITION", "LawsonIntegrator", "modal_form"]

#: The largest condition number of the eigenvector basis V accepted.
MAX_CONDITION = 1e8
#: Doubles at the head of the loop's work array that hold the outputs function (LW_OUTPUTS).
_OUTPUTS = 16


class LawsonIntegrator(Integrator):
    """The stepping loop of :class:`~dcl_sym.runtime.compiled.Integrator`, with the
    linear part of a block of the state taken exactly (:meth:`set_linear_part` before
    :meth:`~dcl_sym.runtime.compiled.Integrator.run` with ``method="lawson5"``).

    ``outputs``: the function of y (the system's inputs; one output), called where y is
    recorded (the stages evaluate the rate alone); ``dense_outputs``: a cheaper one of
    y's leading entries (same inputs, one output of at most y's size), which the dense
    samples inside a step get instead (the rest of their y is not written, as the other
    loops leave it)."""

    methods = ("lawson5",)

    def __init__(self, system: CompiledFunction, seg_arg: int,
                 outputs: CompiledFunction | None = None,
                 dense_outputs: CompiledFunction | None = None) -> None:
        super().__init__(system, seg_arg)
        try:
            self._loop = system._dll.dcl_integrate_lawson
            self._size = system._dll.dcl_expint_work
            self._set_outputs = system._dll.dcl_expint_outputs
        except AttributeError as err:
            raise LibraryError(f"{system.library} has no exponential stepping loop "
                               "`dcl_integrate_lawson`: compile it with "
                               "extra_sources=SIMULATION_SOURCES") from err
        self._loop.restype = ctypes.c_int
        self._size.restype = ctypes.c_long
        self._set_outputs.restype = None
        self.outputs = outputs
        if outputs is not None:  # y from its own function, called where y is recorded
            if outputs.shapes_in != system.shapes_in or len(outputs.shapes_out) != 1:
                raise ParameterError(f"`outputs` {outputs.function.name()} must take the "
                                     f"inputs of {system.function.name()} and give one output")
            self.ny = outputs.function.size1_out(0)
        if dense_outputs is not None and (
                outputs is None or dense_outputs.shapes_in != system.shapes_in
                or len(dense_outputs.shapes_out) != 1
                or dense_outputs.function.size1_out(0) > self.ny):
            raise ParameterError(
                f"`dense_outputs` {dense_outputs.function.name()} must come with `outputs`, "
                f"take the inputs of {system.function.name()} and give one output, no "
                f"longer than y ({self.ny})")
        self.dense_outputs = dense_outputs
        self._work = np.zeros(0)
        self._linear: tuple[int, bytes] | None = None  # (offset, A) of the work's head

    def clone(self) -> LawsonIntegrator:
        return LawsonIntegrator(self.system.clone(), self.seg_arg,
                                *(None if g is None else g.clone()
                                  for g in (self.outputs, self.dense_outputs)))

    def set_linear_part(self, offset: int, A: np.ndarray) -> None:
        """The block x[offset : offset + m] has the linear part ``A`` (m x m): x_dot =
        A x_block + N(t, x).  Raises :class:`ParameterError` for a block outside the
        state, a non-finite A, or one whose eigenvector basis has a condition number
        above :data:`MAX_CONDITION`.  The modal form is kept while the block and A stay
        the same (a simulator's runs of one scenario)."""
        A = np.asarray(A, dtype=float)
        m = A.shape[0] if A.ndim == 2 else 0
        if A.ndim != 2 or A.shape != (m, m) or m < 1:
            raise ParameterError(f"`A` must be a square matrix, got shape {A.shape}")
        if not 0 <= offset <= self.nx - m:
            raise ParameterError(f"the block [{offset}, {offset + m}) must lie in the state "
                                 f"of {self.nx}, got offset {offset}")
        if not np.all(np.isfinite(A)):
            raise ParameterError("`A` must be finite")
        if self._linear == (offset, A.tobytes()):
            return
        lam, n_real, T = modal_form(A)
        head = np.concatenate([[offset, m, len(lam), n_real], _pairs(lam),
                               np.zeros(2 * (m - len(lam))), T.ravel(),
                               np.linalg.inv(T).ravel()])
        self._work = np.zeros(self._size(self.nx, self.ny, m))
        self._work[_OUTPUTS:_OUTPUTS + len(head)] = head
        for dense, g in enumerate((self.outputs, self.dense_outputs)):
            if g is not None:
                self._set_outputs(_ptr(self._work), dense,
                                  ctypes.cast(g._call, ctypes.c_void_p), g._arg, g._res,
                                  ctypes.c_void_p(g._iw_p), ctypes.c_void_p(g._w_p),
                                  len(g.shapes_in))
        self._linear = (offset, A.tobytes())

    def run(self, *args, **kwargs):
        if not len(self._work):
            raise ParameterError("set the linear part (set_linear_part) before a run")
        return super().run(*args, **kwargs)


def modal_form(A: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """The modes of the real matrix ``A`` (m x m) that the loop carries: ``(lam, n_real,
    T)``, the eigenvalues ``lam`` (the ``n_real`` real ones first, then the one of each
    conjugate pair with Im > 0) and the real basis T (m x m) with A = T D T^-1, D block
    diagonal: lambda for a real mode, [[Re, -Im], [Im, Re]] of lambda for a pair, whose
    coordinates y = T^-1 v are (Re, Im) of the mode's (the conjugate mode's are their
    conjugates, so v = T y).  Raises :class:`ParameterError` for a (nearly) defective A:
    an eigenvector basis of condition number above :data:`MAX_CONDITION`."""
    lam, V = np.linalg.eig(A)
    condition = np.linalg.cond(V)
    if not condition <= MAX_CONDITION:
        raise ParameterError(
            f"the linear part `A` is (nearly) defective: its eigenvector basis has the "
            f"condition number {condition:.3g} > {MAX_CONDITION:g}; use method 'dopri5'")
    real = np.flatnonzero(lam.imag == 0)
    upper = np.flatnonzero(lam.imag > 0)
    # v = V_r a + V_c zeta + conj(V_c zeta) = V_r a + 2 (Re V_c Re zeta - Im V_c Im zeta)
    pairs = np.stack([2 * V[:, upper].real, -2 * V[:, upper].imag], axis=2)
    T = np.column_stack([V[:, real].real, pairs.reshape(len(A), -1)])
    return np.concatenate([lam[real], lam[upper]]), len(real), T


def _pairs(z: np.ndarray) -> np.ndarray:
    """A complex array (row-major) as interleaved (re, im) doubles, C99's layout."""
    return np.ascontiguousarray(z, dtype=complex).view(float).ravel()

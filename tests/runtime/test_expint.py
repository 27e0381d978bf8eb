import casadi as ca
import numpy as np
import pytest

from dcl_sym.codegen import build, library
from dcl_sym.errors import ParameterError
from dcl_sym.runtime.compiled import OK, CompiledFunction
from dcl_sym.runtime.expint import LawsonIntegrator, modal_form
from tests.runtime.conftest import OMEGA, _exact

N_SUB = 3


@pytest.fixture(scope="module")
def lawson(oscillator):
    """The oscillator's system under the exponential loop."""
    return LawsonIntegrator(oscillator.system, seg_arg=2)


OSCILLATOR = np.array([[0.0, 1.0], [-OMEGA**2, 0.0]])
BREAKS, U = np.array([0.0, 0.7, 2.0]), np.array([[0.0], [5.0]])


def _run(loop, method, **options):
    t_rec = np.linspace(0, 2.0, 37)
    sol = loop.run([1.0, 0.0], BREAKS, U, {3: np.array([1.0])}, method=method, t_rec=t_rec,
                   n_sub=N_SUB, **options)
    x07 = _exact(np.array([0.7]), [1.0, 0.0], 0.0)[0]
    exact = np.where((t_rec <= 0.7)[:, None], _exact(t_rec, [1.0, 0.0], 0.0),
                     _exact(t_rec - 0.7, x07, 5.0))
    return sol, np.max(np.abs(sol.x_rec - exact))


def test_without_a_linear_part_it_is_dopri5(oscillator, lawson):
    # equal steps (every one accepted: the error control is out of the way, since its
    # rounding feeds back into the step sizes): the same tableau, the same dense output
    lawson.set_linear_part(0, np.zeros((2, 2)))
    options = {"rtol": 0.9, "atol": 0.9, "h": 0.01, "h_max": 0.01}
    ours, error = _run(lawson, "lawson5", **options)
    theirs, _ = _run(oscillator, "dopri5", **options)
    assert ours.status == OK and error < 1e-7
    assert ours.accepted == theirs.accepted == 200 and ours.rejected == 0
    assert np.array_equal(ours.t, theirs.t)
    assert np.allclose(ours.x, theirs.x, rtol=0, atol=1e-13)
    assert np.allclose(ours.x_rec, theirs.x_rec, rtol=0, atol=1e-13)
    assert np.allclose(ours.y_rec, theirs.y_rec, rtol=0, atol=1e-13)


def test_the_linear_part_is_taken_exactly(oscillator, lawson):
    # the whole oscillator is linear: N = (0, u) is constant per segment, so the step is
    # bounded by h_max alone (from the first step of 1 ms, tenfold per step: 1, 10, 100
    # ms, 0.5 s, the rest to 0.7 s; then 0.5, 0.5, 0.3 s) and the record (dense output)
    # is exact to rounding
    lawson.set_linear_part(0, OSCILLATOR)
    sol, error = _run(lawson, "lawson5", rtol=1e-10, atol=1e-12, h_max=0.5)
    assert sol.status == OK and sol.t_reached == 2.0 and 0.7 in sol.t
    assert sol.accepted == 8 and sol.rejected == 0 and error < 1e-12
    _, dopri_error = _run(oscillator, "dopri5", rtol=1e-10, atol=1e-12, h_max=0.5)
    steps = oscillator.run([1.0, 0.0], BREAKS, U, {3: np.array([1.0])}, rtol=1e-10,
                           atol=1e-12, h_max=0.5).accepted
    assert steps > 10 * sol.accepted and dopri_error < 1e-8


def test_a_new_linear_part_replaces_the_last(lawson):
    # the same A again keeps the modal form; another replaces it (no stale form)
    options = {"rtol": 1e-10, "atol": 1e-12, "h_max": 0.5}
    lawson.set_linear_part(0, OSCILLATOR)
    exact, _ = _run(lawson, "lawson5", **options)
    lawson.set_linear_part(0, OSCILLATOR.copy())
    again, _ = _run(lawson, "lawson5", **options)
    lawson.set_linear_part(0, np.zeros((2, 2)))
    none, _ = _run(lawson, "lawson5", **options)
    assert again.accepted == exact.accepted == 8 and np.array_equal(again.x, exact.x)
    assert none.accepted > 10 * exact.accepted


def test_order_five_on_a_nonlinear_remainder(lawson):
    # A holds half the spring, N the other half: the global error falls ~ steps^-5
    lawson.set_linear_part(0, OSCILLATOR / 2)
    errors, steps = [], []
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        sol, error = _run(lawson, "lawson5", rtol=tol, atol=tol)
        errors.append(error)
        steps.append(sol.accepted)
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert -6.5 < slope < -4.0, (slope, errors, steps)


def test_a_defective_or_misplaced_linear_part_is_refused(lawson, oscillator):
    with pytest.raises(ParameterError, match="nearly\\) defective"):
        lawson.set_linear_part(0, np.array([[0.0, 1.0], [0.0, 0.0]]))
    with pytest.raises(ParameterError, match=r"the block \[1, 3\) must lie in the state of 2"):
        lawson.set_linear_part(1, OSCILLATOR)
    with pytest.raises(ParameterError, match="must be a square matrix"):
        lawson.set_linear_part(0, np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="`method` of Integrator must be one of "
                                             r"\('dopri5', 'rk4'\), got 'lawson5'"):
        oscillator.run([1.0, 0.0], BREAKS, U, {3: np.array([1.0])}, method="lawson5")
    with pytest.raises(ParameterError, match="`method` of LawsonIntegrator must be one of"):
        lawson.run([1.0, 0.0], BREAKS, U, {3: np.array([1.0])}, method="dopri5")


def test_the_modal_form_carries_one_mode_of_each_conjugate_pair():
    # a real pair, a repeated real eigenvalue and two complex pairs, in a random basis:
    # A = T D T^-1 with D block diagonal in the modes carried (real ones first)
    rng = np.random.default_rng(3)
    basis = rng.standard_normal((6, 6))
    D = np.zeros((6, 6))
    D[0, 0] = D[1, 1] = -4.0
    for k, (re, im) in zip((2, 4), ((-2.5, 70.0), (-2.5, 527.0)), strict=True):
        D[k:k + 2, k:k + 2] = [[re, -im], [im, re]]
    A = basis @ D @ np.linalg.inv(basis)
    lam, n_real, T = modal_form(A)
    assert n_real == 2 and len(lam) == 4
    assert np.allclose(lam[:2], -4.0) and np.all(lam[2:].imag > 0)
    assert np.allclose(np.sort(lam[2:].imag), [70.0, 527.0])
    blocks = np.zeros((6, 6))
    blocks[0, 0], blocks[1, 1] = lam[0].real, lam[1].real
    for k, mode in zip((2, 4), lam[2:], strict=True):
        blocks[k:k + 2, k:k + 2] = [[mode.real, -mode.imag], [mode.imag, mode.real]]
    assert np.allclose(T @ blocks @ np.linalg.inv(T), A, rtol=0, atol=1e-9 * np.abs(A).max())


@pytest.fixture(scope="module")
def split_oscillator(tmp_path_factory):
    """The oscillator's rate, its outputs y = [x1 + x2, t] and y's first entry, as three
    functions of one library (as the closed loop's lawson5 system is)."""
    t, x, u, gain = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("gain")
    args, names = [t, x, u, gain], ["t", "x", "u", "gain"]
    functions = [ca.Function("osc_rate", args, [ca.vertcat(x[1], -OMEGA**2 * x[0] + gain * u)],
                             names, ["x_dot"]),
                 ca.Function("osc_y", args, [ca.vertcat(x[0] + x[1], t)], names, ["y"]),
                 ca.Function("osc_dense", args, [x[0] + x[1]], names, ["y0"])]
    lib = library.generated_library("osc_split", functions)
    path = build.compile_library(lib, tmp_path_factory.mktemp("osc_split"),
                                 extra_sources=build.SIMULATION_SOURCES)
    return [CompiledFunction(path, f) for f in lib.functions]


def test_outputs_apart_and_the_dense_samples_leading_outputs(oscillator, lawson,
                                                              split_oscillator):
    # y from its own function equals y as f's second output at the step ends and the
    # record; the dense samples inside a step get the dense function's entry alone
    rate, outputs, dense = split_oscillator
    split = LawsonIntegrator(rate, seg_arg=2, outputs=outputs, dense_outputs=dense)
    for loop in (lawson, split):
        loop.set_linear_part(0, OSCILLATOR / 2)
    whole, _ = _run(lawson, "lawson5", rtol=1e-8, atol=1e-8)
    apart, error = _run(split, "lawson5", rtol=1e-8, atol=1e-8)
    assert apart.status == OK and error < 1e-7
    assert np.array_equal(apart.t, whole.t) and np.array_equal(apart.x, whole.x)
    assert np.array_equal(apart.y_rec, whole.y_rec)
    ends = slice(0, None, N_SUB)
    assert np.array_equal(apart.y[ends], whole.y[ends])
    inside = np.arange(len(apart.t)) % N_SUB != 0
    assert np.allclose(apart.y[inside, 0], apart.x[inside].sum(axis=1), rtol=0, atol=1e-14)


def test_dense_outputs_must_fit_the_outputs(split_oscillator):
    rate, outputs, dense = split_oscillator
    with pytest.raises(ParameterError, match="`dense_outputs` osc_dense must come with "
                                             "`outputs`"):
        LawsonIntegrator(rate, seg_arg=2, dense_outputs=dense)
    with pytest.raises(ParameterError, match=r"give one output, no longer than y \(1\)"):
        LawsonIntegrator(rate, seg_arg=2, outputs=dense, dense_outputs=outputs)

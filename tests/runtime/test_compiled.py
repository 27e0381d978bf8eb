import numpy as np
import pytest

from dcl_sym.codegen import build
from dcl_sym.errors import LibraryError
from dcl_sym.runtime import compiled
from dcl_sym.runtime.compiled import DIVERGED, FULL, OK, CompiledFunction, Integrator
from tests.runtime.conftest import _exact, _oscillator_library


def test_compiled_function_matches_casadi(simulator, rng):
    fast = simulator.compiled("dcl_controller_step_paper")
    f = fast.function
    args = [rng.normal(size=f.size1_in(i)) for i in range(f.n_in())]
    for got, expected in zip(fast(*args), f(*args), strict=True):
        assert np.allclose(got.ravel(), np.array(expected).ravel(), rtol=1e-13, atol=1e-13)


def test_input_sizes_are_checked(simulator):
    fast = simulator.compiled("dcl_reference_circle")
    with pytest.raises(ValueError, match="input `t` of dcl_reference_circle must have 1x1"):
        fast(np.zeros(2))
    with pytest.raises(TypeError, match="takes 1 inputs, got 2"):
        fast(np.zeros(1), np.zeros(1))


def test_clones_have_their_own_work_memory(simulator):
    fast = simulator.compiled("dcl_sys_figure_eight_paper")
    other = fast.clone()
    assert isinstance(other, CompiledFunction) and other._w is not fast._w


def test_a_library_without_the_loop_cannot_step(tmp_path):
    lib = _oscillator_library()
    system = CompiledFunction(build.compile_library(lib, tmp_path), lib.functions[0])
    with pytest.raises(LibraryError, match="has no stepping loop `dcl_integrate`"):
        Integrator(system, seg_arg=2)


def test_dopri5_lands_on_every_break_and_records_the_dense_output(oscillator):
    breaks, u = np.array([0.0, 0.7, 2.0]), np.array([[0.0], [5.0]])
    t_rec = np.linspace(0, 2.0, 37)
    sol = oscillator.run([1.0, 0.0], breaks, u, {3: np.array([1.0])}, rtol=1e-10,
                         atol=1e-12, t_rec=t_rec, n_sub=3)
    assert sol.status == OK and sol.t_reached == 2.0
    assert 0.7 in sol.t and sol.t[0] == 0.0 and sol.t[-1] == 2.0
    x07 = _exact(np.array([0.7]), [1.0, 0.0], 0.0)[0]
    exact = np.where((t_rec <= 0.7)[:, None], _exact(t_rec, [1.0, 0.0], 0.0),
                     _exact(t_rec - 0.7, x07, 5.0))
    assert np.max(np.abs(sol.x_rec - exact)) < 1e-8
    # outputs at the record and at the step ends (every n_sub-th sample)
    assert np.allclose(sol.y_rec[:, 0], sol.x_rec.sum(axis=1), atol=1e-14)
    assert np.array_equal(sol.y_rec[:, 1], t_rec)
    ends = slice(0, None, 3)
    assert np.array_equal(sol.y[ends, 1], sol.t[ends])
    assert len(sol.t) == 3 * sol.accepted + 1


def test_dense_output_is_fourth_order(oscillator):
    # one step of h, interpolated at mid-step: the error falls ~ h^5
    errors, hs = [], np.array([0.2, 0.1, 0.05])
    for h in hs:
        sol = oscillator.run([1.0, 0.0], np.array([0.0, h]), np.zeros((1, 1)),
                             {3: np.array([1.0])}, rtol=0.9, atol=0.9, h=h, h_max=h,
                             t_rec=np.array([h / 2]))
        errors.append(np.abs(sol.x_rec[0] - _exact(np.array([h / 2]), [1.0, 0.0], 0)[0]).max())
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 4.5 < slope < 6.5, (slope, errors)


def test_rk4_takes_equal_steps_per_segment(oscillator):
    breaks = np.array([0.0, 0.25, 1.0])
    sol = oscillator.run([1.0, 0.0], breaks, np.zeros((2, 1)), {3: np.array([1.0])},
                         method="rk4", h=0.1)
    steps = np.diff(sol.t)
    assert sol.accepted == 3 + 8 and np.allclose(steps[:3], 0.25 / 3)
    assert np.allclose(steps[3:], 0.75 / 8)


def test_the_solution_buffer_grows(oscillator):
    sol = oscillator.run([1.0, 0.0], np.array([0.0, 5.0]), np.zeros((1, 1)),
                         {3: np.array([1.0])}, rtol=1e-9, atol=1e-9, capacity=2)
    assert sol.status == OK and len(sol.t) == sol.accepted + 1 > 2


def test_the_solution_buffer_grows_no_larger_than_its_bound(oscillator):
    sol = oscillator.run([1.0, 0.0], np.array([0.0, 5.0]), np.zeros((1, 1)),
                         {3: np.array([1.0])}, rtol=1e-9, atol=1e-9, capacity=64,
                         max_capacity=40)
    assert sol.status == FULL and len(sol.t) == 40 and 0 < sol.t_reached < 5.0
    grown = oscillator.run([1.0, 0.0], np.array([0.0, 5.0]), np.zeros((1, 1)),
                           {3: np.array([1.0])}, rtol=1e-9, atol=1e-9, capacity=2,
                           max_capacity=100_000)
    assert grown.status == OK and len(grown.t) > 40


def test_reused_buffers_give_the_same_run_and_are_kept_up_to_their_bound(oscillator,
                                                                         monkeypatch):
    def run(**options):
        return oscillator.run([1.0, 0.0], np.array([0.0, 2.0, 5.0]), np.array([[0.0], [1.0]]),
                              {3: np.array([1.0])}, rtol=1e-9, atol=1e-9, n_sub=3, **options)

    fresh = run()
    first = run(reuse=True, capacity=8)  # grows (the run repeats) into kept buffers
    again = run(reuse=True)
    for a, b in ((fresh.t, first.t), (fresh.x, first.x), (fresh.y[::3], again.y[::3])):
        assert np.array_equal(a, b)
    assert np.shares_memory(again.x, oscillator._kept[1])
    assert not np.shares_memory(fresh.x, oscillator._kept[1])
    monkeypatch.setattr(compiled, "KEPT_BYTES", 1024)  # larger runs get buffers of their own
    large = run(reuse=True, capacity=len(oscillator._kept[0]) + 1)
    assert np.array_equal(large.x, fresh.x) and not np.shares_memory(large.x,
                                                                     oscillator._kept[1])


def test_divergence_stops_the_loop_where_it_happens(oscillator):
    # RK4 beyond its stability limit (h omega = 6 > 2.8) grows by ~10 per step
    sol = oscillator.run([1.0, 0.0], np.array([0.0, 200.0]), np.zeros((1, 1)),
                         {3: np.array([1.0])}, method="rk4", h=2.0, x_limit=1e8)
    assert sol.status == DIVERGED and 0 < sol.t_reached < 200.0
    assert np.abs(sol.x_end).max() > 1e8

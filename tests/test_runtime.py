import numpy as np
import pytest

from dcl_sym.runtime import CompiledFunction


def test_compiled_function_matches_casadi(simulator, rng):
    fast = simulator.compiled("dcl_controller_step")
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
    fast = simulator.compiled("dcl_sim_figure_eight_derived")
    other = fast.clone()
    assert isinstance(other, CompiledFunction) and other._w is not fast._w

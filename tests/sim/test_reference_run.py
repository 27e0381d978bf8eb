"""Tests for :mod:`dcl_sym.sim.reference_run`: its arguments are checked before CasADi
sees them (its accuracy is tested with the simulator's, in test_simulator.py)."""

import numpy as np
import pytest

from dcl_sym.errors import ParameterError
from dcl_sym.sim.reference_run import reference_run
from dcl_sym.sim.scenario_toml import paper_scenario


@pytest.mark.parametrize("times, tol, message", [
    ([0.0, 2.0, 1.0], 1e-12, r"`times` must be sorted: times\[2\] = 1 s comes before "
                             r"times\[1\] = 2 s"),
    ([0.0, 20.0], 1e-12, r"`times` must lie in \[0, T\] = \[0, 12.5664\] s, got \[0, 20\] s"),
    ([[0.0, 1.0]], 1e-12, r"a 1-D array of finite times \[s\], got shape \(1, 2\)"),
    ([0.0, np.nan], 1e-12, "a 1-D array of finite times"),
    (["a"], 1e-12, r"`times` must be numbers \[s\], got \['a'\]"),
    ([0.0, 1.0], 0.0, r"`tol` must be in \(0, 1\), got 0.0"),
])
def test_bad_times_or_tolerance_are_a_parameter_error(times, tol, message):
    with pytest.raises(ParameterError, match=message):
        reference_run(paper_scenario(), times, tol)

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import ScenarioError
from dcl_sym.sim.reference_run import reference_run
from dcl_sym.sim.scenario_toml import with_overrides
from dcl_sym.sim.simulator import Simulator
from tests.sim.conftest import SHORT, order_regression


def test_lawson5_converges_at_order_five_on_the_closed_loop(simulator):
    # the regression of the dopri5 test: the steps follow the error control, local error
    # ~ h^5, so steps ~ tol^(-1/5) and the global error ~ steps^(-5); from tol 1e-7 on
    # (at 1e-6 the initial transient's error is 6 tol, outside the asymptotic range)
    base = replace(SHORT, method="lawson5", record_dt=0.01)
    tols = np.array([1e-7, 1e-8, 1e-9, 1e-10])
    errors, steps, steps_slope, error_slope = order_regression(simulator, base, tols)
    assert -0.25 < steps_slope < -0.15, steps_slope
    assert -7.5 < error_slope < -4.0, (error_slope, errors, steps)
    assert errors[0] <= 1e-6  # tol 1e-7 meets the accuracy target


def test_lawson5_meets_the_accuracy_target_in_fewer_steps(simulator):
    # the whole record from the dense output, at the tolerance that meets the target on
    # the paper's scenario (lawson5 1e-7; dopri5 1e-6), against the CVODES reference:
    # the posture within 1e-6, the velocity and the controller's state within 1e-5 of
    # their scale (measured: 4e-6; dopri5's are up to 9e-5), in fewer steps
    lawson = simulator.run(replace(SHORT, method="lawson5", rtol=1e-7, atol=1e-7,
                                   record_dt=0.01))
    dopri = simulator.run(replace(SHORT, rtol=1e-6, atol=1e-6), record=False)
    reference = reference_run(SHORT, lawson.t)[:, 0:9]
    error = np.max(np.abs(np.column_stack([lawson.q, lawson.nu, lawson.xc]) - reference),
                   axis=0)
    assert np.all(error[0:3] <= 1e-6), error
    assert np.all(error[3:] <= 1e-5 * np.max(np.abs(reference[:, 3:]), axis=0)), error
    assert lawson.steps < 0.7 * dopri.steps, (lawson.steps, dopri.steps)


def test_lawson5_follows_the_gains_from_run_to_run(simulator):
    # the loop keeps L and its modal form while the gains stay; new gains replace them:
    # the same run as a fresh simulator's
    base = replace(SHORT, method="lawson5", rtol=1e-7, atol=1e-7, record_dt=0.01)
    changed = with_overrides(base, ["gains.mu=500"])
    simulator.run(base)
    again = simulator.run(changed)
    fresh = Simulator(simulator.cache_dir).run(changed)
    assert again.steps == fresh.steps and np.array_equal(again.q, fresh.q)
    assert again.steps != simulator.run(base).steps


@pytest.mark.parametrize("overrides, message", [
    (["simulation.controller_rate=1000"], "integrates the continuous-time closed loop; a "
                                          "sampled controller"),
    (["actuators.tau_max=80"], "needs no torque limit"),
    (["plant.m=3.3"], r"the plant's `m` \(3.3\) differs from the controller's model \(3\)"),
    (["controller.name=kanayama_ct"], "the inner loop of `kanayama_ct` is not known"),
])
def test_lawson5_is_refused_where_the_structure_does_not_hold(overrides, message):
    with pytest.raises(ScenarioError, match=f"`method` = 'lawson5'.*{message}"):
        with_overrides(replace(SHORT, method="lawson5"), overrides)

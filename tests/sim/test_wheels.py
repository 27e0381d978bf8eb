"""Per-wheel radii: the plant's (torque scaled per wheel, encoders counting each wheel's
turn) and the controller's model (its odometry)."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import ScenarioError
from dcl_sym.sim.scenario_toml import with_overrides
from dcl_sym.sim.wheels import Wheels

from .sampled_cases import _CALM

ENCODERS = with_overrides(_CALM.with_controller("kanayama_ct"), ["sensors.encoder_ticks=1024"])


def test_a_radius_must_be_positive():
    with pytest.raises(ScenarioError, match=r"`r_left` must be a wheel radius > 0 \[m\], got 0"):
        Wheels(r_left=0)


def test_radii_equal_to_r_give_the_results_of_r_bit_for_bit(simulator):
    plain = simulator.run(ENCODERS, record=False)
    given = simulator.run(with_overrides(ENCODERS, [
        "plant.r_left=0.3", "plant.r_right=0.3", "robot.r_left=0.3", "robot.r_right=0.3"]),
        record=False)
    np.testing.assert_array_equal(given.q, plain.q)
    np.testing.assert_array_equal(given.tau, plain.tau)


def test_both_plant_wheels_of_another_radius_are_a_plant_of_that_r(simulator):
    """The torque scaled by r / r_i and the encoders counting with r_i are the model's
    plant with wheel radius r_i (massless wheels: r enters through the wheels alone)."""
    wheels = simulator.run(with_overrides(ENCODERS, ["plant.r_left=0.33",
                                                     "plant.r_right=0.33"]), record=False)
    plant = simulator.run(with_overrides(ENCODERS, ["plant.r=0.33"]), record=False)
    np.testing.assert_allclose(wheels.q, plant.q, rtol=0, atol=1e-9)
    assert np.abs(wheels.q - simulator.run(ENCODERS, record=False).q).max() > 1e-6


def test_unequal_wheels_turn_the_robot(simulator):
    """The same run on a plant whose left wheel is larger: the controller's odometry,
    told of it ([robot]), reads the turn right; not told, it reads it wrong."""
    plant = ["plant.r_left=0.306", "plant.r_right=0.297"]
    told = simulator.run(with_overrides(ENCODERS, [*plant, "robot.r_left=0.306",
                                                   "robot.r_right=0.297"]), record=False)
    untold = simulator.run(with_overrides(ENCODERS, plant), record=False)
    assert not np.array_equal(told.q, untold.q)
    measured, true = told.outputs["nu_meas"][10:], told.nu[10:]
    assert np.abs(measured - true).max() < np.abs(untold.outputs["nu_meas"][10:]
                                                 - untold.nu[10:]).max()


@pytest.mark.parametrize("settings, match", [
    (["robot.r_right=0.29", "simulation.controller_rate=0"],
     r"`robot.r_right` = 0.29 need a sampled controller"),
])
def test_unequal_wheels_are_refused_where_they_have_no_rule(settings, match):
    with pytest.raises(ScenarioError, match=match):
        with_overrides(replace(_CALM, controller_rate=1000.0), settings)

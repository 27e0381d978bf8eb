"""Tests for :mod:`dcl_sym.sim.limits`: the bounds of a run derived from its scenario,
where a run first leaves them, and the parameter vectors and reference values the
simulator and the up-front checks share."""

from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.sim.limits import (
    FACTOR,
    first_breach,
    reference_extremes,
    run_bounds,
    scenario_params,
)
from dcl_sym.sim.scenario import Disturbance
from dcl_sym.sim.scenario_toml import paper_scenario


def test_the_bounds_are_the_scenarios_own_scales_times_the_factor():
    paper = paper_scenario()
    low, high, omega = reference_extremes("figure_eight", paper.T)
    assert 0 < low < high and high == pytest.approx(np.sqrt(1.25), rel=1e-6)  # |p_dot(0)|
    bounds = run_bounds(paper)
    assert bounds.speed == FACTOR * high and bounds.turn_rate == FACTOR * omega
    assert bounds.torque == FACTOR * 55.0  # the right wheel's step
    assert bounds.heading_error == pytest.approx(np.pi / 2 + 2 * np.pi * FACTOR)
    # no disturbance, a slow reference: the floors of 1 N m, 1 m/s, 1 rad/s
    calm = replace(paper, reference="figure_eight_slow", left=Disturbance(),
                   right=Disturbance())
    assert (run_bounds(calm).speed, run_bounds(calm).torque) == (FACTOR, FACTOR)
    assert run_bounds(replace(paper, nu0=(3e3, 0.0))).speed == 3e3 * FACTOR


def test_the_first_breach_is_named_with_its_time_value_and_bound():
    bounds = run_bounds(paper_scenario())
    t = np.array([0.0, 0.1, 0.2, 0.3])
    nu, theta_e, tau = np.zeros((4, 2)), np.zeros(4), np.zeros((4, 2))
    assert first_breach(bounds, t, nu, theta_e, tau) is None
    tau[2, 1] = 1e6
    nu[3, 1] = 1e9
    assert first_breach(bounds, t, nu, theta_e, tau) == (
        "at t = 0.2 s: |tau| (a wheel's) is 1e+06 N m, beyond 5.5e+05 N m (10000 x its "
        "largest disturbance torque, 55 N m)")
    nu[1, 0] = np.nan  # not a number is out of every bound
    assert first_breach(bounds, t, nu, theta_e, tau).startswith("at t = 0.1 s: |v| is nan m/s")


def test_the_parameter_vectors_are_the_controllers_and_the_plants():
    mismatch = replace(paper_scenario(), plant=replace(paper_scenario().robot, m=4.0),
                       tau_max=(80.0, 90.0))
    p, p_plant = scenario_params(mismatch)
    assert p[0] == 3.0 and len(p) == 5 + len(mismatch.descriptor.gain_names)
    assert list(p_plant) == [4.0, 0.1, 0.25, 0.3, 0.1, 0.0, 80.0, 90.0]  # I_w 0: none

"""The times of a run: the disturbance on each segment between its switches, the
controller's sample instants and the record grid (shared by the plants: the model's
compiled loop in :mod:`dcl_sym.sim.simulator` and MuJoCo's in
:mod:`dcl_sym.sim.mujoco_run`)."""

from __future__ import annotations

import math

import numpy as np

from .scenario import Scenario
from .timing import jittered_instants

__all__ = ["disturbance", "record_times", "sample_times", "segments", "switches"]


def disturbance(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    """tau_d at the given times, (N, 2)."""
    return np.column_stack([scenario.left.at(times), scenario.right.at(times)])


def switches(scenario: Scenario, start: float, end: float) -> list[float]:
    """Disturbance switch times strictly inside (start, end), sorted."""
    times = scenario.left.switch_times() | scenario.right.switch_times()
    return sorted(b for b in times if start < b < end)


def segments(scenario: Scenario, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints start < switches < end and the disturbance on each segment."""
    breaks = np.array([start, *switches(scenario, start, end), end])
    return breaks, disturbance(scenario, (breaks[:-1] + breaks[1:]) / 2)


def record_times(scenario: Scenario) -> np.ndarray:
    """The record grid: t = k record_dt in [0, T], every disturbance switch, and T."""
    dt = scenario.record_dt
    grid = np.arange(math.floor(scenario.T / dt * (1 + 1e-12)) + 1) * dt
    grid = grid[grid <= scenario.T]
    return np.unique(np.concatenate([grid, switches(scenario, 0.0, scenario.T),
                                     [scenario.T]]))


def sample_times(scenario: Scenario) -> np.ndarray:
    """The sampled controller's instants: k / rate exactly (with the timing stage's
    jitter, :func:`dcl_sym.sim.timing.jittered_instants`), the last interval shortened
    to end at T.  A sample within rounding of a disturbance switch (7.5 s at 600 Hz is
    4500 * (1/600) = 7.500000000000001) is the switch: else the switch would cut a
    segment of one ulp, on which the adaptive step underflows."""
    period = 1.0 / scenario.controller_rate
    if scenario.timing.jitter:
        samples = jittered_instants(scenario.timing, period, scenario.T)
    else:
        n_samples = math.ceil(scenario.T / period - 1e-9)
        samples = np.minimum(np.arange(n_samples + 1) * period, scenario.T)
    inside = np.array(switches(scenario, 0.0, scenario.T))
    if len(inside):
        nearest = inside[np.argmin(np.abs(samples[:, None] - inside), axis=1)]
        close = np.abs(samples - nearest) <= 1e-9 * period
        samples = np.where(close, nearest, samples)
    return samples

"""The memory guard: what a run will hold, estimated before anything is allocated, and
the refusal of a run that would not fit."""

from __future__ import annotations

import math

import numpy as np

from ..controllers.closed_loop import output_layout, state_names
from ..errors import ScenarioError
from ..machine import check_fits
from .scenario import Scenario

__all__ = ["SAMPLES_PER_STEP", "check_memory", "memory_estimate", "steps_estimate"]

#: Solution samples per accepted step of the continuous run: the step end (state and
#: outputs) and SAMPLES_PER_STEP - 1 dense states inside, which resolve the observer's
#: fast transient for its metrics (overshoot, convergence) at no evaluation cost.
SAMPLES_PER_STEP = 4


def memory_estimate(scenario: Scenario, record: bool = True) -> int:
    """Bytes a run will hold, estimated before anything is allocated: the record (every
    array of every view), the solution buffers (steps from :func:`steps_estimate`, a
    sample per controller period at least) and, for a sampled run, its per-sample
    bookkeeping."""
    n_x = len(state_names(scenario.descriptor))
    n_y = sum(size for _, size in output_layout(scenario.descriptor))
    columns = 8 * (n_x + n_y) * 3  # values, the result's arrays, the merged views
    breaks = np.array([0.0, scenario.T])
    steps = steps_estimate(scenario, breaks)
    samples = math.ceil(scenario.T * scenario.controller_rate)
    rows = SAMPLES_PER_STEP * max(steps, samples)
    if record and scenario.record_dt > 0:
        rows += math.ceil(scenario.T / scenario.record_dt)
    return rows * columns + samples * 2048  # ~2 kB per sample of Python bookkeeping


def check_memory(scenario: Scenario, record: bool = True) -> None:
    """Refuse, before any work, a run whose estimate exceeds half the machine's memory,
    saying how much it would need and how to reduce it."""
    check_fits(memory_estimate(scenario, record), "this run",
               f": T = {scenario.T:g} s, record_dt = {scenario.record_dt:g} s, "
               f"controller_rate = {scenario.controller_rate:g} Hz",
               "shorten simulation.T, raise simulation.record_dt, or lower "
               "simulation.controller_rate", ScenarioError)


def steps_estimate(scenario: Scenario, breaks: np.ndarray) -> int:
    """Steps of a run: exact for RK4; for DOPRI5 one per millisecond, which the paper's
    scenarios stay below (a run that needs more repeats itself with a larger buffer)."""
    if scenario.method == "rk4":
        return int(sum(max(1, math.ceil((b - a) / scenario.h - 1e-9))
                       for a, b in zip(breaks[:-1], breaks[1:], strict=True)))
    return max(4096, math.ceil((breaks[-1] - breaks[0]) / 1e-3))

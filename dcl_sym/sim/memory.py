"""The memory guard: what a run will hold, estimated before anything is allocated, the
refusal of a run that would not fit, and the most steps a run may take.

The estimate counts one DOPRI5 step per millisecond; a run that needs more repeats itself
with a four times larger buffer.  A loop that chatters (a wheel's torque switching at the
limit, the anti-windup holding and releasing the integrators) can need millions of steps
for a few seconds, so the repeats are bounded by :func:`step_limit`: a run that needs more
stops (:class:`dcl_sym.errors.SimulationError`) instead of growing its buffers without
bound."""

from __future__ import annotations

import math
import os

import numpy as np

from ..controllers.closed_loop import output_layout, state_names
from ..errors import ScenarioError
from ..machine import check_fits, memory_budget
from .scenario import Scenario

__all__ = ["MIN_MEAN_STEP", "SAMPLES_PER_STEP", "check_memory", "memory_estimate",
           "step_limit", "steps_estimate"]

#: Solution samples per accepted step of the continuous run: the step end (state and
#: outputs) and SAMPLES_PER_STEP - 1 dense states inside, which resolve the observer's
#: fast transient for its metrics (overshoot, convergence) at no evaluation cost.
SAMPLES_PER_STEP = 4
#: The least mean step of a run [s]: a run over T takes at most T / MIN_MEAN_STEP steps
#: (1.5 million over the 15 s of a region-of-attraction run).
MIN_MEAN_STEP = 1e-5


def _row_bytes(scenario: Scenario) -> int:
    """Bytes of one row of the solution buffers: t, the state and the outputs."""
    n_x = len(state_names(scenario.descriptor))
    return 8 * (1 + n_x + sum(size for _, size in output_layout(scenario.descriptor)))


def memory_estimate(scenario: Scenario, record: bool = True) -> int:
    """Bytes a run will hold, estimated before anything is allocated: the record (every
    array of every view), the solution buffers (steps from :func:`steps_estimate`, a
    sample per controller period at least) and, for a sampled run, its per-sample
    bookkeeping."""
    columns = _row_bytes(scenario) * 3  # values, the result's arrays, the merged views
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


def step_limit(scenario: Scenario) -> int:
    """The most steps a run may take, >= :func:`steps_estimate`: T / :data:`MIN_MEAN_STEP`,
    and no more than the solution buffers that fit a core's share of the memory budget
    (a sweep runs one per core)."""
    fits = memory_budget() // (os.cpu_count() or 1) // (3 * SAMPLES_PER_STEP
                                                        * _row_bytes(scenario))
    least = steps_estimate(scenario, np.array([0.0, scenario.T]))
    return max(least, min(math.ceil(scenario.T / MIN_MEAN_STEP), fits))

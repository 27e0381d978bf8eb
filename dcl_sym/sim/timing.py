"""The timing stage of the sample chain (``[timing]``): when the controller step runs.

Nominal timing (the default) samples at k / rate exactly.  ``jitter`` draws each period
uniformly in ``period (1 +- jitter)`` (seeded, ``numpy.random.default_rng(seed)``), as a
firmware timer with a loose interrupt would; ``overrun_every = N`` makes every Nth step
(samples N - 1, 2N - 1, ...) overrun its period: that sample is skipped, the torque held
over it, and the next step handed the real elapsed time.  The sampled loops (the
compiled one of :mod:`dcl_sym.sim.simulator`, MuJoCo's of :mod:`dcl_sym.sim.mujoco_run`)
take the instants from :func:`dcl_sym.sim.timeline.sample_times` and the skipped samples
from :func:`skipped`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..errors import ScenarioError

__all__ = ["Timing", "jittered_instants", "skipped", "whole"]


def whole(name: str, value: Any, what: str = "") -> int:
    """``value`` as a whole number >= 0 (an integral float, as a sweep gives, is
    accepted); ``what`` it counts, for the message."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and float(value).is_integer() and value >= 0):
        raise ScenarioError(f"`{name}` must be a whole number {what}>= 0, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Timing:
    """When a sampled controller's step runs (``[timing]``); the defaults are nominal.

    Parameters
    ----------
    jitter : float
        Each sample period uniform in ``(1 +- jitter)`` times the nominal 1 / rate [s],
        in [0, 1) (0: every period nominal).
    overrun_every : int
        Every ``overrun_every``-th step overruns (0: none; otherwise >= 2): the sample
        is skipped, the torque held over it, the next step handed the real elapsed time.
    seed : int
        Seed of the jitter's generator, >= 0: the same seed gives the same instants.

    Examples
    --------
    >>> from dcl_sym import Timing
    >>> Timing().nominal, Timing(jitter=0.1).nominal
    (True, False)
    """

    jitter: float = 0.0
    overrun_every: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        jitter = self.jitter
        if isinstance(jitter, bool) or not isinstance(jitter, (int, float)) or not (
                0 <= jitter < 1):
            raise ScenarioError(f"`timing.jitter` must be a fraction of the period in "
                                f"[0, 1), got {jitter!r}")
        object.__setattr__(self, "jitter", float(jitter))
        every = whole("timing.overrun_every", self.overrun_every)
        if every == 1:
            raise ScenarioError("`timing.overrun_every` must be 0 (no overruns) or >= 2 (1 "
                                "would skip every step), got 1")
        object.__setattr__(self, "overrun_every", every)
        object.__setattr__(self, "seed", whole("timing.seed", self.seed))

    @property
    def nominal(self) -> bool:
        """True if every step runs on time (no jitter, no overruns)."""
        return self.jitter == 0 and self.overrun_every == 0

    def describe(self) -> str:
        """The settings that make it non-nominal, as ``timing.key = value``."""
        return ", ".join(f"`timing.{f.name}` = {getattr(self, f.name):g}" for f in fields(self)
                         if f.name != "seed" and getattr(self, f.name))


def jittered_instants(timing: Timing, period: float, T: float) -> np.ndarray:
    """The sample instants [s] of a run of horizon ``T`` [s] with nominal ``period`` [s]
    under ``timing``'s jitter: 0, then each period drawn uniform in
    ``period (1 +- jitter)``, the last interval shortened to end at T."""
    rng = np.random.default_rng(timing.seed)
    n = math.ceil(T / (period * (1 - timing.jitter))) + 1  # enough periods to reach T
    periods = period * (1 + timing.jitter * rng.uniform(-1.0, 1.0, n))
    instants = np.concatenate([[0.0], np.cumsum(periods)])
    last = int(np.searchsorted(instants, T * (1 - 1e-12)))  # the first instant >= T
    return np.concatenate([instants[:last], [T]])


def skipped(timing: Timing, n_samples: int) -> np.ndarray | None:
    """Per sample of ``n_samples``: True if its step overran (None: none does)."""
    if not timing.overrun_every:
        return None
    return np.arange(n_samples) % timing.overrun_every == timing.overrun_every - 1

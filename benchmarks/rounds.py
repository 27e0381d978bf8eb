"""Timing that survives a noisy machine: methods interleaved round by round, the load
recorded (not part of the package).

Every round runs each method once (a method with fewer runs sits out the last rounds),
the order rotating from round to round, so that a burst of load from elsewhere slows all
the methods alike instead of the one that happened to be running; each method's
minimum, median and spread are reported.  The machine's load is recorded beside them:
the load average, and the cores that other processes kept busy while the rounds ran
(from ``/proc/stat``, the whole machine's busy time less this process's own).
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

#: The shortest rounds [s] whose load from other processes is reported.
MIN_WALL = 1.0


@dataclass
class Timing:
    """The wall times of one method, one per round it ran in, and its last output."""

    times: list[float] = field(default_factory=list)
    out: object = None

    def summary(self) -> dict:
        """min, median, max [s], the spread (max - min) / median and the run count."""
        low, mid, high = min(self.times), statistics.median(self.times), max(self.times)
        return {"min_s": low, "median_s": mid, "max_s": high,
                "spread": (high - low) / mid, "runs": len(self.times)}


def _busy_seconds() -> float | None:
    """CPU seconds the whole machine has been busy since boot (None without /proc)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return None
    ticks = [int(v) for v in fields]
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)  # idle, iowait
    return (sum(ticks[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _own_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def interleaved(methods: dict[str, tuple[Callable[[], object], int]],
                order: list[str] | None = None,
                log: Callable[[str], None] = print) -> tuple[dict[str, Timing], dict]:
    """Time ``methods`` (name -> (run, number of runs)) round by round.

    Returns each method's :class:`Timing` (in ``methods``' order) and the machine's
    load while the rounds ran: ``cores``, ``loadavg_start``/``loadavg_end`` (1, 5,
    15 min), ``loadavg_1min_rounds`` (at the end of each round) and
    ``other_processes_cores`` (the mean number of cores that other processes kept busy;
    None where ``/proc/stat`` is not available or the rounds took under
    :data:`MIN_WALL`).  ``order`` receives the names in the
    order they ran (the test of the interleaving).
    """
    for name, (_, runs) in methods.items():
        if runs < 1:
            raise ValueError(f"`runs` of {name} must be >= 1, got {runs}")
    timings = {name: Timing() for name in methods}
    names = list(methods)
    load = {"cores": os.cpu_count(), "loadavg_start": list(os.getloadavg()),
            "loadavg_1min_rounds": []}
    busy0, own0, wall0 = _busy_seconds(), _own_seconds(), time.perf_counter()
    for r in range(max(runs for _, runs in methods.values())):
        rotated = names[r % len(names):] + names[:r % len(names)]
        for name in rotated:
            run, runs = methods[name]
            if r >= runs:
                continue
            start = time.perf_counter()
            out = run()
            timings[name].times.append(time.perf_counter() - start)
            timings[name].out = out
            if order is not None:
                order.append(name)
        load["loadavg_1min_rounds"].append(os.getloadavg()[0])
        log(f"  round {r + 1}: " + ", ".join(
            f"{name} {timings[name].times[-1]:.4g} s" for name in rotated
            if r < methods[name][1]))
    wall = time.perf_counter() - wall0
    busy1 = _busy_seconds()
    load["loadavg_end"] = list(os.getloadavg())
    # /proc/stat counts in clock ticks (10 ms): under a second of rounds says nothing,
    # and over longer ones the figure is known to a few ticks (kept within 0..cores)
    known = busy0 is not None and busy1 is not None and wall >= MIN_WALL
    others = (busy1 - busy0 - (_own_seconds() - own0)) / wall if known else None
    load["other_processes_cores"] = None if others is None else min(
        float(load["cores"] or 1), max(0.0, others))
    return timings, load

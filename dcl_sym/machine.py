"""What this machine offers, asked before the work starts: the memory a run, a sweep or
a verification may hold (half of the machine's), so that work that would not fit is
refused with its estimate before anything is allocated (exit 2), rather than failing
part way with an out-of-memory error."""

from __future__ import annotations

import os

from .errors import DclError

__all__ = ["check_fits", "memory_budget"]


def memory_budget() -> int:
    """The most the toolkit's work may hold [B]: half of the machine's physical memory."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2


def check_fits(need: int, what: str, detail: str, fix: str, error: type[DclError]) -> None:
    """Raise ``error`` if ``need`` bytes exceed :func:`memory_budget`: "``what`` would
    need about N GiB (more than half of the M GiB here)``detail``; ``fix``"."""
    limit = memory_budget()
    if need > limit:
        raise error(f"{what} would need about {need / 2**30:.1f} GiB (more than half of the "
                    f"{2 * limit / 2**30:.0f} GiB here){detail}; {fix}")

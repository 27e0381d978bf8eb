"""Everything of the paper's controller (Yue, Wang & Zhang) in one room: its gains
(:mod:`.gains`), its symbols (:mod:`.symbols`), the equations as printed
(:mod:`.printed`), the outer loop (:mod:`.motion`) and the inner loop (:mod:`.force`) as
derived, the Lyapunov functions (:mod:`.lyapunov`), the synthesized laws
(:mod:`.design`), its claims (:mod:`.claims`) and its two registry entries
(:mod:`.controller`).
"""

from __future__ import annotations

from .controller import PAPER, PAPER_PRINTED

__all__ = ["PAPER", "PAPER_PRINTED"]

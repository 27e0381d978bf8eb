"""The vocabulary of machine-checkable statements: a :class:`Claim` is a conjunction of
:class:`Check` objects.  Part of the core, so that every controller module states its
own claims without importing the verifier or another controller.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca

__all__ = ["Check", "Claim", "identity"]


@dataclass(frozen=True)
class Check:
    """One machine-checkable statement.

    Parameters
    ----------
    kind : {"zero", "nonpositive"}
        ``zero``: ``expr`` vanishes identically.  ``nonpositive``: ``expr <= 0``.
    what : str
        Short description of what holds if the check passes, in the claim's own terms
        (``"V1_dot = printed V1_dot"``, ``"V1 > 0 for q_e != 0"`` for the check that
        -V1 <= 0): a failed check's finding is "counterexample to" it.
    expr : casadi.SX
        Over the claim's primary symbols (states, reference signals, gains, robot).
    scale : casadi.SX, optional
        For ``zero``: magnitude of the two sides, for a relative tolerance.
    exact : casadi.SX, optional
        For ``zero``: an equivalent form for the exact proof (fewer symbols, e.g. omega_c
        kept free); default ``expr``.  For ``nonpositive``: the form whose sign is proven
        exactly, equal to ``expr`` by the claim's ``zero`` checks (so the sign proof
        counts only when those are proven); default ``expr``.
    definite_in : tuple of str
        For ``nonpositive``: the variables of the Lyapunov function; definiteness is
        classified with respect to them (empty: the sign over the whole box).
    strict : bool
        For ``nonpositive``: the claim is ``expr < 0`` away from the origin of
        ``definite_in`` (a zero there is a counterexample).
    """

    kind: str
    what: str
    expr: ca.SX
    scale: ca.SX | None = None
    exact: ca.SX | None = None
    definite_in: tuple[str, ...] = ()
    strict: bool = False


@dataclass(frozen=True)
class Claim:
    """A claim of the paper or of the toolkit's design.

    A conjunction of :class:`Check` objects, verified by
    :func:`dcl_sym.verify.verify_claim`.

    Parameters
    ----------
    id : str
        Short identifier, e.g. ``"eq5"`` (the claims table's first column).
    equations : str
        The paper's equations or sections the claim is about, e.g. ``"(2), (5)"``.
    statement : str
        The claim in words.
    checks : tuple of Check
        The checks that must all hold.
    relied_on : bool
        The toolkit's own design relies on the claim (marked ``*`` in the report; see
        :func:`dcl_sym.report.design_ok`).
    condition : tuple of (str, mapping of str to casadi.SX or float)
        The parts of the condition under which a claim that fails as stated is
        expected to hold: (text, substitutions) pairs, e.g. ``("d = 0", {"d": 0.0})``;
        the substitutions map symbol names to values in the symbol's own SI unit.
    exact_note : str
        A note on how the exact proof is done, shown in the report.
    box : mapping of str to (float, float)
        Overrides of the verifier's search box: symbol name -> (low, high), in the
        symbol's SI unit.
    display : mapping of str to casadi.SX
        Expressions the report simplifies and shows (e.g. how a synthesized law
        differs from the printed one), by label.
    positive : frozenset of str
        Further symbols the exact proofs take as positive (a controller's own gains,
        or ``v_r`` where the claim is stated for v_r > 0); keep the box of each within
        positive values.
    """

    @property
    def condition_text(self) -> str | None:
        """The condition in words, or None."""
        return " and ".join(text for text, _ in self.condition) or None

    id: str
    equations: str
    statement: str
    checks: tuple[Check, ...]
    relied_on: bool = False
    condition: tuple[tuple[str, Mapping[str, ca.SX | float]], ...] = ()
    exact_note: str = ""
    box: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    display: Mapping[str, ca.SX] = field(default_factory=dict)
    positive: frozenset[str] = frozenset()


def identity(what: str, lhs: ca.SX, rhs: ca.SX, exact: ca.SX | None = None) -> Check:
    """The check ``lhs = rhs`` for all values, with the two sides' magnitude as its scale
    (a relative tolerance) and, optionally, an ``exact`` residual for the exact proof."""
    return Check("zero", what, lhs - rhs, scale=ca.fabs(lhs) + ca.fabs(rhs), exact=exact)

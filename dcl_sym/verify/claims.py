"""Every claim the verifier is asked, in report order: each registered controller's own
claims (the paper's theorems and equations first), then the facts the toolkit's own
design relies on (:func:`claim_codegen_trig`); and each controller's margin claims
(:func:`margin_claims`), decided numerically by :mod:`dcl_sym.verify.margins`, and
each controller's region claims (:func:`region_claims`), decided by the search of
:mod:`dcl_sym.verify.region`.  Each claim carries the controller it is about
(``claim.controller``, from the registry), from which the verifier takes its search box
and positivity.
"""

from __future__ import annotations

import casadi as ca

from ..controllers import CONTROLLERS, Controller
from ..core import symbols as sym
from ..core.calculus import reduce_angle_trig
from ..core.checks import Claim, MarginClaim, RegionClaim, identity
from ..core.reference import REFERENCES, reference_signals

__all__ = ["FACT_BUILDERS", "all_claims", "claim_codegen_trig", "margin_claims",
           "region_claims"]



def claim_codegen_trig() -> Claim:
    """The compiled forms (sin/cos of theta_e from the half angle in every controller,
    of t from t/2 in the references) equal the derived ones."""
    checks = []
    for controller in CONTROLLERS.values():
        built = controller.built
        laws = ca.vertcat(*[ca.vec(e) for e in (built.tau, built.xc_dot, built.nu_c,
                                                 *built.outputs.values())])
        compiled = reduce_angle_trig([laws], sym.theta_e)[0]
        checks.append(identity(f"{controller.name}: compiled = derived", compiled, laws))
    for name, reference in REFERENCES.items():
        t, derived = reference_signals(reference, compiled_form=False)
        _, compiled = reference_signals(reference)
        checks.append(identity(f"{name} reference: compiled = derived", compiled, derived))
    return Claim(
        "codegen_trig", "(9)-(15), generated C",
        "the compiled forms (trigonometry of theta_e and of t through half angles) equal "
        "the derived expressions",
        tuple(checks), relied_on=True,
        box={n: b for c in CONTROLLERS.values() for n, b in c.search_box.items()},
        positive=frozenset().union(*(c.positive for c in CONTROLLERS.values())),
    )


#: Builders of the toolkit's own facts, in report order.
FACT_BUILDERS = (claim_codegen_trig,)


def all_claims() -> list[Claim]:
    """Every claim, in report order: each controller's own claims, under its name (the
    paper's first), then the toolkit's facts (:data:`FACT_BUILDERS`).

    Returns
    -------
    list of Claim
        The claims, each built afresh by its builder.

    Examples
    --------
    >>> from dcl_sym import all_claims
    >>> claims = all_claims()
    >>> [c.id for c in claims if c.id.startswith("thm1")]
    ['thm1', 'thm1_synth']
    """
    return [controller.own(claim) for controller in CONTROLLERS.values()
            for claim in controller.claims()] + [build() for build in FACT_BUILDERS]


def _declared(kind: str) -> list[tuple[Controller, MarginClaim | RegionClaim]]:
    """Every controller's claims of a descriptor field (``margin_claims``,
    ``region_claims``), each with the controller it is about (also its
    ``controller``), in registry order."""
    return [(controller, controller.own(claim))
            for controller in CONTROLLERS.values() for claim in getattr(controller, kind)]


def margin_claims() -> list[tuple[Controller, MarginClaim]]:
    """Every controller's margin claims (its descriptor's ``margin_claims``), each with
    the controller it is about, in registry order.

    Returns
    -------
    list of (Controller, MarginClaim)
        The claims, in report order.
    """
    return _declared("margin_claims")


def region_claims() -> list[tuple[Controller, RegionClaim]]:
    """Every controller's region claims (its descriptor's ``region_claims``), each with
    the controller it is about, in registry order.

    Returns
    -------
    list of (Controller, RegionClaim)
        The claims, in report order.
    """
    return _declared("region_claims")

"""Every claim the verifier is asked, in report order: each registered controller's own
claims (the paper's theorems and equations first), then the facts the toolkit's own
design relies on (:func:`claim_codegen_trig`); and each controller's margin claims
(:func:`margin_claims`), decided numerically by :mod:`dcl_sym.verify.margins`.
"""

from __future__ import annotations

import casadi as ca

from ..controllers import CONTROLLERS, Controller
from ..core import symbols as sym
from ..core.calculus import reduce_angle_trig
from ..core.checks import Claim, MarginClaim, identity
from ..core.reference import REFERENCES, reference_signals

__all__ = ["FACT_BUILDERS", "all_claims", "claim_codegen_trig", "margin_claims"]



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
        tuple(checks), relied_on=True, box=_controllers_box(CONTROLLERS.values()),
    )


def _controllers_box(controllers) -> dict[str, tuple[float, float]]:
    """A search box for the gains and states of any controller: each gain from a tenth
    to ten times its default (a default of 0: [-1, 1]), each state entry in [-2, 2]."""
    box: dict[str, tuple[float, float]] = {}
    for controller in controllers:
        defaults = controller.param_vector()[len(controller.param_names)
                                             - len(controller.gain_names):]
        for name, value in zip(controller.gain_names, defaults, strict=True):
            box[name] = (0.1 * value, 10 * value) if value > 0 else (-1.0, 1.0)
        box.update({name: (-2.0, 2.0) for name in controller.state_names})
    return box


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
    return [claim for controller in CONTROLLERS.values() for claim in controller.claims()
            ] + [build() for build in FACT_BUILDERS]


def margin_claims() -> list[tuple[Controller, MarginClaim]]:
    """Every controller's margin claims (its descriptor's ``margin_claims``), each with
    the controller it is about, in registry order.

    Returns
    -------
    list of (Controller, MarginClaim)
        The claims, in report order.
    """
    return [(controller, claim) for controller in CONTROLLERS.values()
            for claim in controller.margin_claims]

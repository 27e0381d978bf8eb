"""A controller's claims at given gains (``dcl-sym verify --config TUNED.toml``): its
descriptor's claims with those gains substituted, and its margin claims frozen along
the loop at those gains.

- :func:`claims_at_gains`: each claim of ``controller.claims()`` with every gain symbol
  of its checks replaced by the gain's value (the robot symbols stay free: the claims
  hold for every robot of the box or not at all); the claim's statement says at which
  gains.  A claim proven over the box of the gains is proven at any gains inside it;
  at gains outside the box, or for a claim falsified over the box, the claim at the
  gains is decided afresh.
- :func:`verify_at_gains`: those claims decided by
  :func:`dcl_sym.verify.decide.decide_all`, then each margin claim of the descriptor
  by :func:`dcl_sym.verify.margin_claims.verify_margin_claim` with
  :class:`dcl_sym.verify.operating_point.MarginOptions` at the gains.  Its region
  claims are not decided here (their search is made for the default gains).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import casadi as ca

from ..controllers import Controller
from ..core.checks import Claim
from ..core.params import RobotParams
from .decide import decide_all
from .engine import ClaimResult, VerifyOptions
from .margin_claims import verify_margin_claim
from .operating_point import MarginOptions

__all__ = ["claims_at_gains", "verify_at_gains"]


def _gain_values(controller: Controller, gains) -> tuple[ca.SX, ca.DM]:
    """(the gain symbols of the parameter vector, their values at ``gains``)."""
    values = controller.param_vector(RobotParams(), gains)
    index = [controller.param_names.index(name) for name in controller.gain_names]
    symbols = ca.vertcat(*(controller.p[k] for k in index))
    return symbols, ca.DM([float(values[k]) for k in index])


def claims_at_gains(controller: Controller, gains, label: str = "") -> list[Claim]:
    """The descriptor's claims of ``controller`` at ``gains`` (see the module doc).

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    gains : dataclass instance
        Its gains (its own gains dataclass).
    label : str
        Where the gains come from, for the statements (e.g. a file name).

    Returns
    -------
    list of Claim
        Its claims, in its order, ids unchanged, each check's expressions at the gains.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from dcl_sym import CONTROLLERS
    >>> from dcl_sym.verify.tuned import claims_at_gains
    >>> kanayama = CONTROLLERS["kanayama_ct"]
    >>> claims = claims_at_gains(kanayama, replace(kanayama.default_gains(), K_x=3.5))
    >>> claims[0].id, "K_x = 3.5" in claims[0].statement
    ('kanayama_Vdot', True)
    """
    symbols, values = _gain_values(controller, gains)
    words = ", ".join(f"{n} = {float(v):.6g}" for n, v in
                      zip(controller.gain_names, values.full().ravel(), strict=True))

    def at(expr):
        return None if expr is None else ca.substitute(expr, symbols, values)

    return [replace(claim, statement=f"{claim.statement} (at {label or 'the gains'}: "
                    f"{words})",
                    checks=tuple(replace(check, expr=at(check.expr), scale=at(check.scale),
                                         exact=at(check.exact)) for check in claim.checks))
            for claim in (controller.own(c) for c in controller.claims())]


def verify_at_gains(controller: Controller, gains, options: MarginOptions,
                    opts: VerifyOptions | None = None, jobs: int | None = None,
                    progress: Callable[[ClaimResult], None] | None = None,
                    label: str = "") -> list[ClaimResult]:
    """Decide the claims of ``controller`` at ``gains`` (see the module doc).

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    gains : dataclass instance
        Its gains.
    options : MarginOptions
        The margins' options (its ``gains`` and ``robot`` those of the design).
    opts : VerifyOptions, optional
        How hard to look.
    jobs : int, optional
        Worker processes of the symbolic claims.
    progress : callable, optional
        Called with each result as it is known.
    label : str
        Where the gains come from.

    Returns
    -------
    list of ClaimResult
        The symbolic claims' results, then the margin claims'.
    """
    results = decide_all(claims_at_gains(controller, gains, label), opts, jobs, None,
                         progress)
    for claim in controller.margin_claims:
        result = verify_margin_claim(controller, controller.own(claim), options)
        if progress:
            progress(result)
        results.append(result)
    return results

"""The vocabulary of machine-checkable statements: a :class:`Claim` is a conjunction of
:class:`Check` objects; a :class:`MarginClaim` states that a controller's loop is stable
at a sample rate and a measurement lag (decided numerically, by
:mod:`dcl_sym.verify.margins`); a :class:`RegionClaim` states an invariant sublevel set
under torque limits.  Part of the core, so that every controller module states its own
claims without importing the verifier or another controller.

A check's kind is a :class:`CheckKind` and a verdict a :class:`Status`: closed sets, so
a misspelt kind or status is refused where it is written, never read as another.
Every claim carries ``controller``, the descriptor of the controller it is about (set
by :mod:`dcl_sym.verify.claims` from the registry; None for a fact of the toolkit's own
design): the verifier takes the claim's search box and positivity from it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import casadi as ca

from ..errors import ParameterError

__all__ = ["MEASUREMENTS", "Check", "CheckKind", "Claim", "MarginClaim", "RegionClaim",
           "Status", "identity"]


class CheckKind(StrEnum):
    """What a :class:`Check` states of its expression.

    Examples
    --------
    >>> from dcl_sym.core.checks import CheckKind
    >>> CheckKind("zero") is CheckKind.ZERO, [k.value for k in CheckKind]
    (True, ['zero', 'nonpositive'])
    """

    #: The expression vanishes identically.
    ZERO = "zero"
    #: The expression is <= 0 (< 0 away from the origin when ``strict``).
    NONPOSITIVE = "nonpositive"


class Status(StrEnum):
    """The verdict on a claim (a string: ``Status.PROVEN == "proven"``); what ``proven``
    means depends on the claim's method (docs/guide/verification.md).

    Examples
    --------
    >>> from dcl_sym.core.checks import Status
    >>> Status("holds-numerically") is Status.HOLDS_NUMERICALLY, Status.PROVEN == "proven"
    (True, True)
    """

    #: Decided true by the claim's method: every check proven exactly (identities by
    #: SymPy, signs by structure), or a stability test that is exact.
    PROVEN = "proven"
    #: No counterexample found in the search, but no proof.
    HOLDS_NUMERICALLY = "holds-numerically"
    #: Fails as stated (a counterexample is given) but holds under the claim's condition.
    CONDITIONAL = "conditional"
    #: A counterexample: values of the symbols at which the claim fails, re-evaluated.
    FALSIFIED = "falsified"
    #: Neither: a numeric search that did not converge in its effort.
    UNDECIDED = "undecided"


def _enum(kind: type[StrEnum], what: str, value: object) -> StrEnum:
    """``value`` as a member of ``kind``; anything else refused, naming the choices."""
    try:
        return kind(value)
    except ValueError:
        choices = tuple(m.value for m in kind)
        raise ParameterError(f"`{what}` must be one of {choices}, got {value!r}") from None

#: What a measurement lag may delay: the measured velocity nu, the measured posture q,
#: or both (the simulator's ``sensors.delay`` delays both).
MEASUREMENTS = ("nu", "q", "both")


@dataclass(frozen=True)
class Check:
    """One machine-checkable statement.

    Parameters
    ----------
    kind : CheckKind or {"zero", "nonpositive"}
        ``zero``: ``expr`` vanishes identically.  ``nonpositive``: ``expr <= 0``.  A
        string is taken as the :class:`CheckKind` of that value; any other is refused
        (:class:`dcl_sym.errors.ParameterError`).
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

    Examples
    --------
    >>> import casadi as ca
    >>> from dcl_sym import Check
    >>> x = ca.SX.sym("x")
    >>> Check("nonpositive", "-x^2 <= 0", -x**2).kind
    <CheckKind.NONPOSITIVE: 'nonpositive'>
    """

    kind: CheckKind
    what: str
    expr: ca.SX
    scale: ca.SX | None = None
    exact: ca.SX | None = None
    definite_in: tuple[str, ...] = ()
    strict: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", _enum(CheckKind, f"check `{self.what}`: kind",
                                               self.kind))


@dataclass(frozen=True)
class Claim:
    """A claim of the paper or of the toolkit's design.

    A conjunction of :class:`Check` objects, verified by
    :func:`dcl_sym.verify.engine.verify_claim`.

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
        :func:`dcl_sym.verify.report.design_ok`).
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
        Further symbols the exact proofs take as positive (beyond the robot's and the
        controller's positive gains, e.g. ``v_r`` where the claim is stated for v_r >
        0); keep the box of each within positive values.
    controller : Controller or None
        The descriptor of the controller the claim is about
        (:class:`dcl_sym.controllers.Controller`): its search box and positive gains
        enter the checks.  Set by :func:`dcl_sym.all_claims` from the registry;
        None for a fact of the toolkit's own design.

    Examples
    --------
    >>> import casadi as ca
    >>> from dcl_sym import Check, Claim, verify_claim
    >>> x = ca.SX.sym("x")
    >>> claim = Claim("square", "-", "(x + 1)^2 = x^2 + 2x + 1",
    ...               (Check("zero", "the expansion", (x + 1)**2 - (x**2 + 2*x + 1)),))
    >>> verify_claim(claim).status.value
    'proven'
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
    controller: Any = field(default=None, repr=False, compare=False)


def identity(what: str, lhs: ca.SX, rhs: ca.SX, exact: ca.SX | None = None) -> Check:
    """The check ``lhs = rhs`` for all values, with the two sides' magnitude as its scale
    (a relative tolerance) and, optionally, an ``exact`` residual for the exact proof."""
    return Check("zero", what, lhs - rhs, scale=ca.fabs(lhs) + ca.fabs(rhs), exact=exact)


_MEASURED = {"nu": "velocity nu", "q": "posture q", "both": "posture q and velocity nu"}


@dataclass(frozen=True)
class MarginClaim:
    """A controller's claim that its loop is stable, decided numerically (eigenvalues,
    spectral radii and exact stability tests) by :mod:`dcl_sym.verify.margins`, not by
    symbolic checks.  A controller declares its own in its descriptor
    (:attr:`dcl_sym.controllers.Controller.margin_claims`), at the rates and lags it is
    designed for.

    Parameters
    ----------
    id : str
        Short identifier (the claims table's first column), unique among all claims.
    equations : str
        The equations the loop is made of, e.g. ``"(4), (11)-(15), sampled"``.
    rate : float
        0: the continuous velocity-error loop (e_nu and the controller state) linearized
        at zero error is Hurwitz.  > 0: the loop sampled at ``rate`` Hz (torque held, the
        controller step of the generated code) is stable along the reference: its
        step map's spectral radius is < 1 at every frozen point.
    delay : int
        Whole samples of lag on ``measurement`` (0 for ``rate = 0``).
    measurement : {"nu", "q", "both"}
        What the lag delays.
    relied_on : bool
        The toolkit's own design relies on the claim (see :class:`Claim`).
    controller : Controller or None
        The controller it is about (see :class:`Claim`); set by
        :func:`dcl_sym.verify.claims.margin_claims`.
    lag : float
        Time constant [s] of the wheels' first-order actuator lag (``[actuators] lag``),
        finite and >= 0 (0: none; > 0 needs ``rate > 0``): the lagged torque joins the
        sampled loop's state.
    jitter : float
        Timing jitter (``[timing] jitter``), a fraction of the period in [0, 1) (> 0
        needs ``rate > 0``): it adds at most (delay + 1) jitter / rate of delay, and the
        claim then also needs the delay margin above that bound
        (:func:`dcl_sym.verify.margins.delay_requirement`).

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS
    >>> claim = next(c for c in CONTROLLERS["paper"].margin_claims if c.delay == 1)
    >>> claim.id, claim.rate, claim.delay
    ('paper_1khz_lag1', 1000.0, 1)
    """

    id: str
    equations: str
    rate: float = 0.0
    delay: int = 0
    measurement: str = "nu"
    relied_on: bool = False
    controller: Any = field(default=None, repr=False, compare=False)
    lag: float = 0.0
    jitter: float = 0.0

    def __post_init__(self) -> None:
        for name, bound in (("lag", math.inf), ("jitter", 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not 0 <= value < bound:
                raise ValueError(f"margin claim `{self.id}`: `{name}` must be a finite "
                                 f"number >= 0{'' if name == 'lag' else ' and < 1'}, got "
                                 f"{value!r}")
            if self.rate == 0 and value:
                raise ValueError(f"margin claim `{self.id}`: `{name}` is claimed of the "
                                 f"sampled loop and needs a sample rate > 0, got rate 0 "
                                 f"and {name} {value}")
            object.__setattr__(self, name, float(value))
        if isinstance(self.rate, bool) or not isinstance(self.rate, (int, float)) \
                or not math.isfinite(self.rate) or self.rate < 0:
            raise ValueError(f"margin claim `{self.id}`: `rate` must be a finite number "
                             f">= 0 [Hz], got {self.rate!r}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int) or self.delay < 0:
            raise ValueError(f"margin claim `{self.id}`: `delay` must be a whole number of "
                             f"samples >= 0, got {self.delay!r}")
        if self.rate == 0 and self.delay:
            raise ValueError(f"margin claim `{self.id}`: a lag of whole samples needs a "
                             f"sample rate > 0, got rate 0 and delay {self.delay}")
        if self.measurement not in MEASUREMENTS:
            raise ValueError(f"margin claim `{self.id}`: `measurement` must be one of "
                             f"{MEASUREMENTS}, got {self.measurement!r}")

    @property
    def statement(self) -> str:
        """The claim in words."""
        if self.rate == 0:
            return ("the continuous velocity-error loop (e_nu and the controller state, "
                    "estimates as errors), linearized at zero error, is Hurwitz")
        samples = "one sample" if self.delay == 1 else f"{self.delay} samples"
        lag = ("measurements without lag" if self.delay == 0 else
               f"{samples} of lag on the measured {_MEASURED[self.measurement]}")
        if self.lag:
            lag += f", a {self.lag * 1e3:g} ms actuator lag"
        jitter = (f"; under +-{self.jitter:g} of the period of jitter, the delay margin "
                  "exceeds the delay bound" if self.jitter else "")
        return (f"sampled at {self.rate:g} Hz (torque held), {lag}, the closed loop is "
                "stable along the reference (spectral radius < 1 at every frozen point)"
                + jitter)

    @property
    def exact_note(self) -> str:
        """None: the method is stated in the result's detail (for the report)."""
        return ""


@dataclass(frozen=True)
class RegionClaim:
    """A controller's claim of a certified inner estimate of its region of attraction
    under torque limits: a sublevel set {W <= c} of a composite Lyapunov function W, with
    c (> 10 floor) the largest level below which the verifier's search
    (:mod:`dcl_sym.verify.region`) finds no point, outside the neighbourhood {W <
    floor} of the origin, where W_dot > 0 along the limited closed loop (saturated torque,
    the anti-windup rule) at the controller's default gains on the paper's robot, the
    reference ``reference`` over t in [0, span], the constant disturbance ``tau_d`` and
    the limits ``tau_max``.  Such a set is positively invariant: a run that starts in it
    stays in it.  A controller declares its own in its descriptor
    (:attr:`dcl_sym.controllers.Controller.region_claims`).

    Parameters
    ----------
    id : str
        Short identifier (the claims table's first column), unique among all claims.
    equations : str
        The equations the loop is made of.
    composite : str
        W in words (the report's statement).
    function : callable
        () -> casadi.SX, W [m^2] over the symbols of the controller's laws (q_e, nu, the
        reference signals nu_r, nu_r_dot, nu_r_ddot, its state and parameter symbols)
        and the disturbance tau_d.
    origin : callable
        () -> casadi.SX, (n,): the controller state at zero error, over tau_d (e.g. the
        estimate equal to the disturbance).
    half_widths : tuple of float
        Half widths of the searched box around zero error, in the coordinates (x_e
        [m], y_e [m], theta_e [rad], e_v [m/s], e_omega [rad/s], then the state less its
        ``origin``, in the state's units); the certified set lies inside it.
    reference : str
        A name of :data:`dcl_sym.core.reference.REFERENCES`.
    span : float
        The reference's times searched, [0, span] [s] (a period of it).
    tau_max : float
        The torque limit of each wheel [N m], > 0.
    tau_d : (float, float)
        The constant wheel disturbance [N m].
    floor : float
        The neighbourhood {W < floor} of the origin left out of the search, > 0 [m^2].
    relied_on : bool
        The toolkit's own design relies on the claim (see :class:`Claim`).
    controller : Controller or None
        The controller it is about (see :class:`Claim`); set by
        :func:`dcl_sym.verify.claims.region_claims`.
    quadratic : callable or None
        g -> dict: W_dot as a quadratic form phi^T Q phi + R where the wheels are within
        their limits and the integrators run, over the symbols of ``function`` (as
        :func:`dcl_sym.controllers.paper.claims.region_quadratic`, whose keys it
        returns), proven exactly by the verifier; None: the claim has none.
    """

    id: str
    equations: str
    composite: str
    function: Callable[[], ca.SX]
    origin: Callable[[], ca.SX]
    half_widths: tuple[float, ...]
    reference: str = "figure_eight"
    span: float = 4 * math.pi
    tau_max: float = 80.0
    tau_d: tuple[float, float] = (20.0, 25.0)
    floor: float = 1e-4
    relied_on: bool = False
    condition: tuple = ()
    controller: Any = field(default=None, repr=False, compare=False)
    quadratic: Callable[[ca.SX], tuple] | None = field(default=None, repr=False,
                                                      compare=False)

    def __post_init__(self) -> None:
        for name in ("span", "tau_max", "floor"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"region claim `{self.id}`: `{name}` must be a finite "
                                 f"number > 0, got {value!r}")
        if not all(math.isfinite(h) and h > 0 for h in self.half_widths):
            raise ValueError(f"region claim `{self.id}`: `half_widths` must be finite and "
                             f"> 0, got {self.half_widths}")

    @property
    def statement(self) -> str:
        """The claim in words."""
        return (f"{self.composite}: W_dot <= 0 on {{floor <= W <= c}}, c > 10 floor, along the "
                f"closed loop under tau_max = {self.tau_max:g} N m (saturated torque, "
                f"anti-windup), the {self.reference} reference, constant tau_d = "
                f"({self.tau_d[0]:g}, {self.tau_d[1]:g}) N m: {{W <= c}} is invariant")

    @property
    def exact_note(self) -> str:
        """None: the method is stated in the result's detail (for the report)."""
        return ""

"""The controller seam: a frozen :class:`Controller` descriptor per controller.

A controller is one module of this package: its gains (a frozen, validated dataclass in
the house style), its controller state (names and units), the builder of its laws in
error coordinates and its claims for the verifier.  Everything downstream (closed loop,
code generation, simulation, sweeps, metrics, figures, verification, firmware) takes
layouts, parameter vectors and names from the descriptor and never branches on a
controller's name.

**Laws in error coordinates** (:class:`Laws`) are SX expressions in

- the posture error ``q_e`` and the measured velocity ``nu`` (:mod:`dcl_sym.core.symbols`),
- the reference signals ``nu_r``, ``nu_r_dot``, ``nu_r_ddot``,
- the controller state (:attr:`Controller.state_symbols`),
- the robot model the controller uses (``m, I, R, r, d`` of :mod:`dcl_sym.core.symbols`) and
  the controller's own gain symbols (:attr:`Controller.gain_symbols`, one per field of
  its gains dataclass, named as the field).

The parameter vector of every compiled function of a controller is ``p = [m, I, R, r,
d, *gains]`` (:meth:`Controller.param_vector`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import casadi as ca
import numpy as np

from ..core import symbols as sym
from ..core.checks import MarginClaim, RegionClaim
from ..core.params import ROBOT_NAMES, RobotParams
from ..errors import ParameterError, ParameterTypeError

__all__ = ["Controller", "Laws", "ROBOT_NAMES", "ROBOT_POSITIVE"]


def _refused(instance, names: tuple[str, ...], value: float) -> frozenset[str]:
    """The fields of a validated frozen dataclass that it refuses at ``value`` (each in
    turn, the others as in ``instance``)."""
    refused = set()
    for name in names:
        try:
            replace(instance, **{name: value})
        except ValueError:
            refused.add(name)
    return frozenset(refused)


#: The robot parameters that :class:`dcl_sym.RobotParams` refuses at 0 (all but d).
ROBOT_POSITIVE: frozenset[str] = _refused(RobotParams(), ROBOT_NAMES, 0.0)


@dataclass(frozen=True)
class Laws:
    """A controller's laws in error coordinates (see the module doc).

    Parameters
    ----------
    tau : casadi.SX, (2,)
        Wheel torques [tau_l, tau_r] [N m].
    xc_dot : casadi.SX, (n,)
        Rate of the controller state (n may be 0).
    nu_c : casadi.SX, (2,)
        The virtual velocity [v_c m/s, omega_c rad/s] the inner loop tracks.
    outputs : mapping of str to casadi.SX
        Further signals recorded by a run (e.g. the sliding variable ``s``), each (2,).
    units : mapping of str to tuple of str
        The unit of each component of each output, for records and tables.

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS
    >>> laws = CONTROLLERS["kanayama_ct"].laws()
    >>> laws.tau.shape, laws.xc_dot.shape
    ((2, 1), (0, 1))
    """

    tau: ca.SX
    xc_dot: ca.SX
    nu_c: ca.SX
    outputs: Mapping[str, ca.SX] = field(default_factory=dict)
    units: Mapping[str, tuple[str, ...]] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)  # compared and hashed by identity: one per registry entry
class Controller:
    """One controller, as every part of the toolkit sees it.

    Parameters
    ----------
    name : str
        Registry key, a C identifier (it prefixes the generated functions).
    description : str
        One line.
    source : str
        The publication it implements, e.g. "Kanayama et al. (1990), eq. (4)".
    gains : type
        Frozen dataclass of the gains, validated in ``__post_init__`` (e.g. with
        :func:`dcl_sym.core.params.check_fields`); its defaults are
        the controller's published or standard tuning.
    state : tuple of (name, unit)
        The controller state, in order (empty for a static law).
    laws : callable
        ``laws() -> Laws``: builds the laws in error coordinates (called once).
    claims : callable
        ``claims() -> list[Claim]``: its claims for the verifier (may be empty).
    margin_claims : tuple of MarginClaim
        Its stability claims at the sample rates and measurement lags it is designed
        for, decided numerically by :mod:`dcl_sym.verify.margins` (may be empty).
    region_claims : tuple of RegionClaim
        Its certified inner estimates of the region of attraction under torque limits,
        decided by :mod:`dcl_sym.verify.region` (may be empty).
    integrators : tuple of str
        State entries that integrate an error or estimate a disturbance: protected from
        windup while the output saturates.
    estimate : tuple of str
        The state entries that estimate the wheel disturbances [tau_dl, tau_dr] (empty
        for a controller without an observer); the observer metrics follow them.
    adaptive : tuple of str
        The state entries that adapt an estimate of a constant of the plant (e.g. a
        wheel's radius) by a gradient law: an integrator of the error by design, whose
        mode a frozen-point linearization puts at the unit circle.  ``dcl-sym tune``
        decides its margins with them held (the frozen-parameter analysis of an adaptive
        loop); their convergence is the controller's Lyapunov claim's.
    heading_period : float
        Period [rad] of the laws in theta_e: 4 pi for the half-angle laws of the paper
        (theta_e kept continuous), 2 pi for laws in sin/cos of theta_e (or that wrap
        theta_e themselves).
    gain_bounds : mapping of str to (float, float)
        The range [low, high] of each gain ``dcl-sym tune`` may choose (in the gain's
        unit, 0 < low <= default <= high); a gain not named is kept at its scenario
        value by tuning.
    v_r_range : (float, float)
        The reference speeds v_r [m/s] its stability argument covers: the claims (or,
        for a law without claims, those of the law it is built on) hold for v_r in
        this open interval, e.g. (0, inf) for a law whose V_dot <= 0 needs v_r > 0.  A
        scenario whose v_r leaves it still runs; ``dcl-sym compare`` marks it.
    firmware_name : str
        Prefix of its firmware files and C identifiers (``generated/firmware/
        <firmware_name>_f32.c`` ...); default ``dcl_<name>``.
    symbols : tuple of casadi.SX
        The gain and state symbols the laws are written in (the module's own, or the
        paper's of :mod:`dcl_sym.controllers.paper.symbols`), each matched to the gain
        or state entry of its own name, so that each name is spelled once, where the
        symbol is made; every other gain or state entry gets a symbol of its own, named
        as it (:attr:`gain_symbols`, :attr:`state_symbols`).
    box : mapping of str to (float, float)
        The verifier's search box of the symbols its laws and claims are written in
        beyond the toolkit's shared ones (:data:`dcl_sym.verify.engine.BOX`): name -> (low,
        high) in the symbol's SI unit.  Entries not given: :attr:`search_box`'s defaults.
    derived : callable
        ``derived() -> dict[str, casadi.SX]``: expressions of its design the
        verification report shows, by LaTeX label (may be empty).
    structured_inner_loop : bool
        Its inner loop (derived torque and observer) is linear with constant
        coefficients up to its tanh, as :mod:`dcl_sym.controllers.inner_loop` integrates
        exactly (the simulator's method ``expint``); default False.

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS
    >>> paper = CONTROLLERS["paper"]
    >>> paper.name, [name for name, unit in paper.state]
    ('paper', ['int_e_v', 'int_e_omega', 'tau_hat_l', 'tau_hat_r'])
    >>> sorted(CONTROLLERS) == sorted(c.name for c in CONTROLLERS.values())
    True
    """

    name: str
    description: str
    source: str
    gains: type
    state: tuple[tuple[str, str], ...]
    laws: Callable[[], Laws]
    claims: Callable[[], list] = list
    margin_claims: tuple[MarginClaim, ...] = ()
    region_claims: tuple[RegionClaim, ...] = ()
    integrators: tuple[str, ...] = ()
    estimate: tuple[str, ...] = ()
    adaptive: tuple[str, ...] = ()
    heading_period: float = 4 * math.pi
    symbols: tuple[ca.SX, ...] = ()
    firmware_name: str = ""
    v_r_range: tuple[float, float] = (-math.inf, math.inf)
    box: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    derived: Callable[[], Mapping[str, ca.SX]] = dict
    structured_inner_loop: bool = False
    gain_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ParameterError(f"controller `name` must be an identifier, got {self.name!r}")
        if not self.firmware_name:
            object.__setattr__(self, "firmware_name", f"dcl_{self.name}")
        self._check_symbols()
        names = self.state_names
        for what, entries in (("integrators", self.integrators), ("estimate", self.estimate),
                              ("adaptive", self.adaptive)):
            unknown = [n for n in entries if n not in names]
            if unknown:
                raise ParameterError(f"controller `{self.name}`: {what} {unknown} are not in "
                                 f"its state {names}")
        low, high = self.v_r_range
        if not low < high:
            raise ParameterError(f"controller `{self.name}`: `v_r_range` must be (low, high) "
                             f"with low < high, got {self.v_r_range}")
        if not all(isinstance(c, MarginClaim) for c in self.margin_claims):
            raise ValueError(f"controller `{self.name}`: `margin_claims` must be "
                             f"MarginClaim objects, got {self.margin_claims!r}")
        if not all(isinstance(c, RegionClaim) for c in self.region_claims):
            raise ValueError(f"controller `{self.name}`: `region_claims` must be "
                             f"RegionClaim objects, got {self.region_claims!r}")
        self._check_gain_bounds()
        if self.estimate and len(self.estimate) != 2:
            raise ParameterError(f"controller `{self.name}`: `estimate` names the two wheels' "
                             f"entries, got {self.estimate}")

    def _check_gain_bounds(self) -> None:
        defaults = self.default_gains()
        for name, bounds in self.gain_bounds.items():
            if name not in self.gain_names:
                raise ParameterError(f"controller `{self.name}`: `gain_bounds` names "
                                     f"{name!r}, not a gain of it ({self.gain_names})")
            low, high = bounds
            if not (0 < low <= getattr(defaults, name) <= high < math.inf):
                raise ParameterError(
                    f"controller `{self.name}`: `gain_bounds[{name!r}]` must be finite with "
                    f"0 < low <= default ({getattr(defaults, name)}) <= high, got {bounds}")

    @property
    def gain_names(self) -> tuple[str, ...]:
        """The fields of the gains dataclass, in order."""
        return tuple(f.name for f in fields(self.gains))

    @property
    def param_names(self) -> tuple[str, ...]:
        """Layout of the parameter vector p: the robot model, then the gains."""
        return ROBOT_NAMES + self.gain_names

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.state)

    @cached_property
    def gain_symbols(self) -> ca.SX:
        """One SX symbol per gain, named as its field (column, in order)."""
        return ca.vertcat(*(self._symbol(n) for n in self.gain_names))

    def _check_symbols(self) -> None:
        """Each of :attr:`symbols` a scalar symbol naming a gain or state entry, once."""
        if isinstance(self.symbols, Mapping) or not all(
                isinstance(s, ca.SX) and s.is_symbolic() and s.numel() == 1
                for s in self.symbols):
            raise ParameterError(f"controller `{self.name}`: `symbols` must be scalar SX "
                                 "symbols, each named as its gain or state entry (e.g. "
                                 f"symbols=(K_x, K_y)), got {self.symbols!r}")
        names = [s.name() for s in self.symbols]
        entries = self.gain_names + self.state_names
        unknown = [n for n in names if n not in entries]
        twice = sorted({n for n in names if names.count(n) > 1})
        if unknown or twice:
            raise ParameterError(f"controller `{self.name}`: `symbols` must name its gains "
                                 f"or state entries {entries}, each once; got unknown "
                                 f"{unknown}, repeated {twice}")

    @cached_property
    def _named_symbols(self) -> dict[str, ca.SX]:
        return {s.name(): s for s in self.symbols}

    def _symbol(self, name: str) -> ca.SX:
        return self._named_symbols[name] if name in self._named_symbols else ca.SX.sym(name)

    @cached_property
    def state_symbols(self) -> ca.SX:
        """One SX symbol per state entry (column, in order; 0 x 1 for a static law)."""
        return ca.vertcat(*(self._symbol(n) for n in self.state_names)) if self.state \
            else ca.SX(0, 1)

    @cached_property
    def p(self) -> ca.SX:
        """The parameter vector p as symbols: robot (of :mod:`dcl_sym.core.symbols`), gains."""
        return ca.vertcat(*(sym.ROBOT_SYMBOLS[n] for n in ROBOT_NAMES), self.gain_symbols)

    @cached_property
    def built(self) -> Laws:
        """The laws (built once per process)."""
        laws = self.laws()
        for what, expr, size in (("tau", laws.tau, 2), ("nu_c", laws.nu_c, 2),
                                 ("xc_dot", laws.xc_dot, len(self.state))):
            if expr.numel() != size:
                raise ParameterError(f"controller `{self.name}`: `{what}` must have {size} "
                                 f"entries, got {expr.numel()}")
        return laws

    def _refusing(self, value: float) -> frozenset[str]:
        """The gains its gains dataclass refuses at ``value`` (the others at their
        defaults): its own validation is the one statement of each condition."""
        return _refused(self.default_gains(), self.gain_names, value)

    @cached_property
    def positive_gains(self) -> frozenset[str]:
        """The gains that must be > 0: those its gains dataclass refuses at 0."""
        return self._refusing(0.0)

    @cached_property
    def nonnegative_gains(self) -> frozenset[str]:
        """The gains that must be >= 0: refused at -1, accepted at 0."""
        return self._refusing(-1.0) - self.positive_gains

    @cached_property
    def positive(self) -> frozenset[str]:
        """The parameters the verifier's exact proofs take as positive: the robot's
        that :class:`dcl_sym.RobotParams` refuses at 0, and :attr:`positive_gains`."""
        return ROBOT_POSITIVE | self.positive_gains

    @cached_property
    def search_box(self) -> dict[str, tuple[float, float]]:
        """The verifier's search box of its gains, state and further symbols: each gain
        from a tenth to ten times its default (a default of 0: [-1, 1]), each state
        entry in [-2, 2], overridden by :attr:`box`."""
        defaults = self.param_vector()[len(ROBOT_NAMES):]
        box = {name: (0.1 * value, 10 * value) if value > 0 else (-1.0, 1.0)
               for name, value in zip(self.gain_names, defaults, strict=True)}
        box.update({name: (-2.0, 2.0) for name in self.state_names})
        return {**box, **self.box}

    @cached_property
    def defaults(self) -> dict[str, float]:
        """The robot's and the gains' default values, by name (the paper's robot)."""
        return dict(zip(self.param_names, map(float, self.param_vector()), strict=True))

    def own(self, claim):
        """The claim (a :class:`dcl_sym.Claim`, margin or region claim) as this
        controller's: its ``controller`` set to this descriptor, as
        :func:`dcl_sym.all_claims` states every controller's claims."""
        return replace(claim, controller=self)

    def covers(self, v_r_low: float, v_r_high: float) -> bool:
        """Whether reference speeds in [v_r_low, v_r_high] [m/s] lie inside
        :attr:`v_r_range` (open interval)."""
        low, high = self.v_r_range
        return low < v_r_low and v_r_high < high

    def default_gains(self):
        """The controller's own default gains."""
        return self.gains()

    def param_vector(self, robot: RobotParams | None = None, gains=None) -> np.ndarray:
        """``p = [m, I, R, r, d, *gains]`` as numbers; ``gains`` must be this controller's.

        Returns
        -------
        numpy.ndarray, shape (5 + number of gains,)
        """
        gains = self.default_gains() if gains is None else gains
        if not isinstance(gains, self.gains):
            raise ParameterTypeError(f"controller `{self.name}` takes {self.gains.__name__}, got "
                            f"{type(gains).__name__}")
        robot = robot or RobotParams()
        return np.array([*(getattr(robot, n) for n in ROBOT_NAMES),
                         *(getattr(gains, n) for n in self.gain_names)], dtype=float)

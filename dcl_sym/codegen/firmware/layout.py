"""What the firmware step of a controller looks like from outside: the layout of its
CasADi step (:class:`StepLayout`), the fields of the four structs of its C API
(:func:`struct_fields`, shared by the C and the ctypes binding), its status codes and
the constants of the generic wrapper.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from ...controllers import CONTROLLERS, Controller
from ...controllers.closed_loop import REF_NAMES, controller_step_function
from ...core.params import RobotParams
from ...errors import CodegenError
from ..units import unit_table
from .plausibility import Plausibility, plausibility_limits

__all__ = [
    "PRECISIONS",
    "STATUS",
    "DT_MAX",
    "HEADING_MAX",
    "TARGETS",
    "CONFIG_TAG",
    "STATE_TAGS",
    "LAGS",
    "SAFETY",
    "Status",
    "StepLayout",
    "Field",
    "controller_layout",
    "paper_layout",
    "stable_periods",
    "struct_fields",
    "entries",
]

#: Precision tag -> C type.
PRECISIONS = {"f32": "float", "f64": "double"}
#: Largest sample time [s] a config may accept whatever the margins allow.
DT_MAX = 0.05
#: Measurement lags [samples] whose stable sample period the firmware knows (``init``
#: takes the lag of the deployment, 0 to LAGS - 1).
LAGS = 3
#: The stable sample period a config accepts is 1 / (SAFETY x the lowest stable rate of
#: the sampled-data margins).  The margins linearize the loop at frozen points of the
#: undisturbed figure-eight; a loop with the paper's disturbance and its nonlinear
#: transient diverges earlier: paper_robust with one sample of lag, where the margins give
#: 8.5 ms, diverges at 7 ms (0.82 of it) and tracks at 6.5 ms (0.76).  A factor of 1.5
#: (0.67) stays 1.15 times below the longest period found to track, and keeps a skipped
#: sample at 1 kHz (dt = 2 ms, a timing overrun) within the period without lag of every
#: shipped controller (the paper's 2.4 ms); ``tests/codegen/
#: test_firmware_plausibility.py`` checks it independently: the firmware step with the
#: paper's disturbance and the lag tracks at the accepted period and the loop diverges at
#: the margins' period.
SAFETY = 1.5
#: Largest accepted |theta|, |theta_r| and |theta_e| [rad] (about 15,900 turns).
HEADING_MAX = 1.0e5
#: Targets of the f32 step: worst instructions per call (entry to return), estimated
#: Cortex-M4 cycles of the worst call, .text [B], stack [B].
TARGETS = {"instructions_worst": 1500, "cycles_m4_worst": 2500, "text_bytes": 4096,
           "stack_bytes": 512}
#: Status codes of ``*_init`` and ``*_step``: name -> (value, meaning).
STATUS = {
    "OK": (0, "success"),
    "NULL_POINTER": (1, "a pointer argument is NULL"),
    "INVALID_PARAMETER": (2, "a parameter, limit, lag or dt_max is invalid (dt_max beyond "
                             "the stable sample period of the lag), or the config was not "
                             "set by a successful init"),
    "NON_FINITE_INPUT": (3, "an input (q, nu, ref or dt) is NaN or infinite"),
    "DT_OUT_OF_RANGE": (4, "dt < 0 or dt > dt_max"),
    "HEADING_OUT_OF_RANGE": (5, "|theta|, |theta_r| or the tracked |theta_e| exceeds "
                                f"{HEADING_MAX:g} rad"),
    "NUMERICAL_ERROR": (6, "the law produced a non-finite value from valid inputs"),
    "IMPLAUSIBLE_INPUT": (7, "a finite input is beyond its plausibility limit (config), or "
                             "theta_r - theta changed by more than jump_max"),
    "STATE_OUT_OF_RANGE": (8, "a state entry (stored or advanced) is beyond its bound "
                              "xc_max, or the stored |theta_e| beyond the heading range"),
    "STATE_NOT_RESET": (9, "the state was never reset, or its tag is corrupted"),
    "CONFIG_CORRUPTED": (10, "the config changed after init or a setter (its checksum)"),
    "UNSAFE_BUILD": (11, "init's build check failed: the source was compiled with flags that "
                         "change its floating-point results (reassociation, reciprocals, "
                         "contraction into fused multiply-adds, NaN assumed away); build it "
                         "with the documented flags"),
    "UNVERIFIED_GAINS": (12, "p is not the robot and gains the stable sample periods of "
                             "this source were computed for: generate the firmware for "
                             "them (README: the stable dt range)"),
}
#: Set in a config by a successful init ("DCL2").
CONFIG_TAG = 0x44434C32
#: The tag of a state: after reset ("RST0"), after a successful step ("RUN1"), after
#: ``reseed_heading`` ("HDG2": the next step re-branches theta_e, whatever the jump).
STATE_TAGS = {"reset": 0x52535430, "running": 0x52554E31, "reseed": 0x48444732}


class Status(IntEnum):
    """The status codes of the firmware step (:data:`STATUS`)."""

    OK = 0
    NULL_POINTER = 1
    INVALID_PARAMETER = 2
    NON_FINITE_INPUT = 3
    DT_OUT_OF_RANGE = 4
    HEADING_OUT_OF_RANGE = 5
    NUMERICAL_ERROR = 6
    IMPLAUSIBLE_INPUT = 7
    STATE_OUT_OF_RANGE = 8
    STATE_NOT_RESET = 9
    CONFIG_CORRUPTED = 10
    UNSAFE_BUILD = 11
    UNVERIFIED_GAINS = 12


#: The documented range of a heading input (inputs are guarded to be finite, dt and
#: headings also to their ranges).
_RANGE_HEADING = f"any branch, |value| <= {HEADING_MAX:g}"


@dataclass(frozen=True)
class StepLayout:
    """What the generic firmware wrapper needs to know about a controller step.

    Parameters
    ----------
    step : casadi.Function
        ``(q, nu, ref, xc, p, dt) -> (tau, xc_new, *extras)``: q (3) the posture
        [m, m, rad], nu (2), ref (reference sample, ``ref[2]`` = theta_r), xc the
        controller state, p the parameters, dt [s]; tau (2) the wheel torques [N m]
        computed with xc_new = xc advanced over dt (with dt = 0, xc_new = xc).
    state_names : tuple of str
        Names of the entries of xc.
    integrators : tuple of str
        Entries of xc held while the torque saturates (anti-windup).
    heading_period_turns : int or None
        The step is periodic in theta_e = theta_r - theta with this period in turns
        (2 for a law in theta_e/2, 1 for one in theta_e); None: not periodic, the step
        sees the continuous theta_e.
    param_names : tuple of str
        Names of the entries of p.
    positive : frozenset of str
        Parameters that must be > 0 (the rest must be finite).
    nonnegative : frozenset of str
        Parameters that must be >= 0.
    ref_names : tuple of str
        Names of the entries of ref.
    description, source : str
        What the controller is (one line), and the publication it implements: the
        header says them.
    plausible : Plausibility
        The default plausibility limits ``init`` sets (:mod:`.plausibility`).
    dt_stable : tuple of float
        The stable sample period [s] per measurement lag 0 .. LAGS - 1 (0: none is),
        with the safety factor :data:`SAFETY`.
    verified_p : tuple of float
        The parameters (robot and gains) ``dt_stable`` was computed for: init refuses
        any other p (``UNVERIFIED_GAINS``).
    verified_for : str
        What ``verified_p`` is, for the header ("the default robot and gains").
    """

    step: ca.Function
    state_names: tuple[str, ...]
    integrators: tuple[str, ...]
    heading_period_turns: int | None
    param_names: tuple[str, ...]
    positive: frozenset[str]
    ref_names: tuple[str, ...]
    description: str
    source: str
    plausible: Plausibility
    dt_stable: tuple[float, ...]
    verified_p: tuple[float, ...]
    verified_for: str
    nonnegative: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        expected = ("q", "nu", "ref", "xc", "p", "dt")
        names = tuple(self.step.name_in(i) for i in range(self.step.n_in()))
        if names != expected:
            raise ValueError(f"`step` must take the inputs {expected}, got {names}")
        outs = tuple(self.step.name_out(i) for i in range(self.step.n_out()))
        if outs[:2] != ("tau", "xc_new"):
            raise ValueError(f"`step` must return (tau, xc_new, ...), got {outs}")
        sizes = {"q": 3, "nu": 2, "ref": len(self.ref_names), "xc": len(self.state_names),
                 "p": len(self.param_names), "dt": 1}
        for i, name in enumerate(expected):
            if self.step.numel_in(i) != sizes[name]:
                raise ValueError(f"`step` input `{name}` must have {sizes[name]} entries, "
                                 f"got {self.step.numel_in(i)}")
        unknown = set(self.integrators) - set(self.state_names)
        if unknown:
            raise ValueError(f"`integrators` must be entries of `state_names`, got "
                             f"{sorted(unknown)}")
        turns = self.heading_period_turns
        if turns is not None and (isinstance(turns, bool) or not isinstance(turns, int)
                                  or turns < 1):
            raise ValueError(f"`heading_period_turns` must be an integer >= 1 or None, "
                             f"got {turns!r}")
        if len(self.dt_stable) != LAGS or not all(0 <= dt <= DT_MAX for dt in self.dt_stable):
            raise ValueError(f"`dt_stable` must hold {LAGS} periods in [0, {DT_MAX}] s, got "
                             f"{self.dt_stable}")
        if len(self.verified_p) != len(self.param_names) or not all(
                math.isfinite(v) for v in self.verified_p):
            raise ValueError(f"`verified_p` must hold {len(self.param_names)} finite values, "
                             f"got {self.verified_p}")
        if len(self.plausible.xc_max) != len(self.state_names):
            raise ValueError(f"`plausible.xc_max` must have {len(self.state_names)} entries, "
                             f"got {len(self.plausible.xc_max)}")

    @property
    def extras(self) -> tuple[tuple[str, int], ...]:
        """(name, size) of the step's outputs after tau and xc_new."""
        return tuple((self.step.name_out(i), self.step.numel_out(i))
                     for i in range(2, self.step.n_out()))


@cache
def controller_layout(controller: Controller, robot: RobotParams | None = None,
                      gains=None, rates: tuple[float | None, ...] | None = None) -> StepLayout:
    """The firmware layout of any controller, from its descriptor: its step
    (:func:`dcl_sym.controllers.closed_loop.controller_step_function`, named by its
    ``firmware_name``), its state and integrators, the period of its law in theta_e,
    the parameters that must be > 0 (the robot's m, I, R, r and its positive gains),
    its description and source, and the stable sample periods of ``robot`` and
    ``gains`` (default: the paper's robot, the controller's default gains), which init
    then requires: from ``rates``, the lowest stable rate [Hz] per lag, for other gains
    than the defaults (:func:`dcl_sym.runtime.firmware.verified_layout` computes them).
    """
    turns = controller.heading_period / (2 * math.pi)
    dt_stable = stable_periods(controller, robot, gains, rates)
    if not max(dt_stable) > 0:
        p = [float(v) for v in controller.param_vector(robot, gains)]
        raise CodegenError(f"`{controller.name}` at p = {p} is stable at no sample rate "
                           f"scanned for any lag (0 to {LAGS - 1} samples): its firmware step "
                           "would accept no period")
    verified = controller.param_vector(robot, gains)
    default = bool(np.array_equal(verified, controller.param_vector()))
    return StepLayout(
        step=controller_step_function(controller, controller.firmware_name),
        state_names=controller.state_names,
        integrators=controller.integrators,
        heading_period_turns=round(turns) if abs(turns - round(turns)) < 1e-12 else None,
        param_names=controller.param_names,
        positive=frozenset({"m", "I", "R", "r"}) | controller.positive_gains,
        ref_names=REF_NAMES,
        description=controller.description,
        source=controller.source,
        # the longest period init accepts for any lag bounds the heading's change
        plausible=plausibility_limits(controller, robot, dt_max=max(dt_stable),
                                      heading_max=HEADING_MAX),
        dt_stable=dt_stable,
        verified_p=tuple(float(v) for v in verified),
        verified_for="the default robot and gains" if default else "the robot and gains "
        "of p = {" + ", ".join(f"{v:.17g}" for v in verified) + "}",
        nonnegative=controller.nonnegative_gains,
    )


#: The stable sample periods of every controller (default gains and robot, the
#: figure-eight), recorded by ``dcl-sym firmware --record`` from
#: :func:`dcl_sym.verify.margins.lowest_stable_rate`; ``tests/studies/test_firmware.py``
#: recomputes them.
STABLE_PERIODS_PATH = Path(__file__).with_name("stable_periods.json")


def _recorded_rates(controller: Controller, robot: RobotParams | None, gains
                    ) -> tuple[float | None, ...]:
    """The lowest stable rate [Hz] per lag recorded for the controller's defaults."""
    if not np.array_equal(controller.param_vector(robot, gains), controller.param_vector()):
        raise CodegenError(
            f"the stable sample periods of `{controller.name}` are recorded for its default "
            "robot and gains only: for others pass their lowest stable rates as `rates` "
            "(dcl_sym.runtime.firmware.verified_layout computes them by the margins)")
    recorded = json.loads(STABLE_PERIODS_PATH.read_text())
    if controller.name not in recorded:
        raise CodegenError(
            f"no stable sample periods recorded for controller `{controller.name}`, which "
            "its firmware's init needs: run `dcl-sym firmware --record`, then `make "
            "codegen`")
    return tuple(recorded[controller.name]["lowest_stable_rate_hz"])


def stable_periods(controller: Controller, robot: RobotParams | None = None, gains=None,
                   rates: tuple[float | None, ...] | None = None) -> tuple[float, ...]:
    """The stable sample period [s] of ``controller`` per lag (0 .. LAGS - 1 samples of
    nu lag): 1 / (:data:`SAFETY` x the lowest stable rate of
    :func:`dcl_sym.verify.margins.lowest_stable_rate` on the figure-eight), capped at
    :data:`DT_MAX`; 0 for a lag no rate scanned makes stable.  The rates: ``rates`` [Hz]
    when given, else those recorded in :data:`STABLE_PERIODS_PATH` for the default
    robot and gains.

    Raises
    ------
    CodegenError
        No rates given for other gains than the defaults, or none recorded for the
        defaults (a new controller): the message names what computes them.
    """
    if rates is None:
        rates = _recorded_rates(controller, robot, gains)
    if len(rates) != LAGS:
        raise CodegenError(f"`rates` must hold one rate per lag 0 .. {LAGS - 1}, got {rates}")
    return tuple(min(DT_MAX, 0.0 if rate is None else 1.0 / (SAFETY * rate)) for rate in rates)


def paper_layout() -> StepLayout:
    """The paper's controller with the toolkit's derived laws: the integral of e_nu and
    the disturbance estimate are protected; the law is 4 pi periodic in theta_e (it uses
    theta_e/2, eq. (9))."""
    return controller_layout(CONTROLLERS["paper"])


@dataclass(frozen=True)
class Field:
    """One field of a struct of the firmware API."""

    name: str
    kind: str  # "real", "int", "uint", "tag"
    count: int
    doc: str
    array: bool = True  # a C array even of one entry (False: a scalar, count 1)


def entries(names: Sequence[str], ranges: dict[str, str] | None = None) -> str:
    """``name [unit] (range)`` of each name, comma-separated (units of
    :func:`dcl_sym.codegen.units.unit_table`; ``[-]`` for none)."""
    ranges, units = ranges or {}, unit_table()
    return ", ".join(f"{n} [{units.get(n, '-')}]" + (f" ({ranges[n]})" if n in ranges else "")
                     for n in names)


_EXTRA_DOCS = {
    "q_e": "posture error x_e [m], y_e [m], theta_e [rad] (theta_e as the law saw it: "
           "reduced by the law's period)",
    "nu_c": "virtual velocity v_c [m/s], omega_c [rad/s]",
    "s": "sliding variable (11) [m/s, rad/s]",
    "e_nu": "velocity error nu_c - nu: e_v [m/s], e_omega [rad/s]",
    "e_wheel": "wheel-speed errors, left and right [rad/s]",
}


def struct_fields(layout: StepLayout, n_hoisted: int) -> dict[str, list[Field]]:
    """Fields of the four structs of the API (shared by the C and the ctypes binding)."""
    heading = {"theta": _RANGE_HEADING, "theta_r": _RANGE_HEADING}
    extras = [Field(name, "real", size, _EXTRA_DOCS.get(name, name))
              for name, size in layout.extras]
    n_x = len(layout.state_names)
    return {
        "config": [
            Field("h", "real", max(n_hoisted, 1),
                  "parameter-only subexpressions of the law, set by init"),
            Field("tau_max", "real", 2, "torque limit per wheel, left and right [N m] (> 0, "
                  "may be +inf)"),
            Field("dt_max", "real", 1, "largest accepted dt [s] (> 0, at most the stable "
                  "sample period of the lag given to init)", False),
            Field("q_max", "real", 3, "plausibility: largest |x|, |y| [m], |theta| [rad]"),
            Field("nu_max", "real", 2, "plausibility: largest |v| [m/s], |omega| [rad/s]"),
            Field("ref_max", "real", len(layout.ref_names),
                  "plausibility: largest |value| of each reference entry"),
            Field("jump_max", "real", 1, "plausibility: largest change of theta_r - theta "
                  "between samples [rad] (< pi)", False),
            *([Field("xc_max", "real", n_x, "bound of |xc[i]|, stored and advanced")]
              if n_x else []),
            Field("tag", "tag", 1, "set by a successful init; any other value is rejected",
                  False),
            Field("check", "tag", 1, "checksum of the fields above, set by init and the "
                  "setters, checked by every step", False),
        ],
        "state": [
            # a static law (no controller state) has no xc at all: C has no empty array
            *([Field("xc", "real", n_x, "controller state: "
                     + entries(layout.state_names))] if n_x else []),
            Field("theta_e", "real", 1, "continuous heading error theta_r - theta [rad]; "
                  "0 after reset, so the first step takes the principal value", False),
            Field("tag", "tag", 1, "set by reset (and by each successful step); any other "
                  "value is STATE_NOT_RESET", False),
        ],
        "input": [
            Field("q", "real", 3, "measured posture: " + entries(("x", "y", "theta"), heading)),
            Field("nu", "real", 2, "measured velocity: " + entries(("v", "omega"))),
            Field("ref", "real", len(layout.ref_names),
                  "reference sample: " + entries(layout.ref_names, heading)),
            Field("dt", "real", 1, "time since the previous call [s], 0 <= dt <= "
                  "config.dt_max (0 at the first call)", False),
        ],
        "output": [
            Field("tau", "real", 2, "wheel torques to apply, tau_l, tau_r [N m], within "
                  "+-tau_max; zero on error"),
            Field("tau_demand", "real", 2, "torques the law asked for, before the limits "
                  "[N m]"),
            *extras,
            Field("theta_e", "real", 1, "continuous heading error [rad]", False),
            Field("saturated", "uint", 1, "bit 0: left wheel at its limit, bit 1: right",
                  False),
            Field("held", "uint", 1, "1 when the protected integrators were held, or "
                  "advanced only part of the way (anti-windup)"
                  + ("" if layout.integrators else "; always 0: no integrators"), False),
        ],
    }

"""Synthesis of the inner-loop gains of ``paper_robust`` for a sample rate and a
measurement lag (``dcl-sym design``), from the margins of :mod:`dcl_sym.verify`.

The gains are the pole placement of
:func:`dcl_sym.controllers.paper.robust.pole_placement`, one bandwidth omega_b [rad/s] for
the whole inner loop; the synthesis chooses omega_b: the largest whose continuous loop
keeps a delay margin on the measured velocity
(:func:`dcl_sym.verify.delay_margin.delay_margin`, frozen along the reference) of
:data:`MARGIN_FACTOR` times the delay the sensor chain adds,

    D = (delay + 1) / rate:   ``delay`` samples of lag, half a sample of the encoders'
                              difference of counts, half a sample of the torque hold,

both for small signals (tanh(kappa S) at S = 0) and with tanh saturated (kappa -> 0, only
sigma2 left: the large-signal loop of the paper's caveat).  The margin shrinks as omega_b
grows (about 1 / omega_b; the saturated one also near the lowest bandwidth whose
saturated loop is Hurwitz), so omega_b is found by a scan and a bisection and rounded
down to a whole rad/s; the result is then checked on the sampled loop itself at the
rate with ``delay`` and ``delay + 1`` samples of lag
(:func:`dcl_sym.verify.margins.sampled_loop`).  Why the factor 3: at 1 kHz with one
sample of lag it gives omega_b = 160 rad/s, which meets every target of the measured
table of docs/guide/paper-robust.md; the margin is what is left for the quantized encoders (whose
difference of counts the margins do not model), model error and the posture's lag.
The learning rate of the observer is fixed by its convergence target, not by the lag.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..controllers import CONTROLLERS
from ..controllers.base import Controller
from ..controllers.paper.robust import (
    ESTIMATOR_RATIO,
    KAPPA,
    LEARNING_RATE,
    SIGMA1,
    SURFACE_RATIO,
    RobustGains,
    pole_placement,
)
from ..core.params import RobotParams
from ..errors import MarginError, ParameterTypeError
from ..verify.delay_margin import delay_margin
from ..verify.margins import MarginOptions, check_request, sampled_loop
from ..verify.operating_point import measurement_lags, nominal_run

__all__ = ["MARGIN_FACTOR", "MAX_EXACT_STATES", "Design", "check_analysis", "design_summary",
           "design_toml", "lowest_bandwidth", "synthesize"]

#: The delay margin asked for, as a multiple of the delay the sensor chain adds.
MARGIN_FACTOR = 3.0
#: The bandwidths searched: from twice the lowest bandwidth whose saturated loop is
#: Hurwitz (below), up to a quarter of the sample rate [rad/s] (the estimator's Euler
#: step l h = 2 omega_b / rate stays <= 1/2), scanned with 8 values per decade (the
#: saturated margin falls again near that lowest bandwidth), then bisection above the
#: largest that keeps the margin: at most 16 steps, ending once the bracket's ends have
#: the same whole rad/s (the result, rounded down, is then known).
_RATE_FRACTION, _SCAN_PER_DECADE, _BISECTIONS = 0.25, 8, 16
#: The kappa of the saturated loop (tanh flat: only sigma2 acts).
_FLAT = 1e-6
#: The most states of a sampled loop whose margins are computed: its verdict is the
#: exact Schur-Cohn test, in rational arithmetic, on the n x n Jacobian of the step
#: (:func:`dcl_sym.verify.margins.sampled_loop`), whose cost grows about as n^4
#: (measured on 2 shared cores: paper with 10 samples of nu lag, 29 states, 15 s; with
#: 20 samples, 49 states, 73 s).
MAX_EXACT_STATES = 49


@dataclass(frozen=True)
class Design:
    """A synthesized inner loop and the figures it was decided on.

    Parameters
    ----------
    rate : float
        Sample rate [Hz].
    delay : int
        Measurement lag [samples].
    robot : RobotParams
        The robot the margins were computed for.
    bandwidth : float
        omega_b [rad/s].
    gains : RobustGains
        The gains (the paper's outer loop, the synthesized inner loop).
    sensor_delay : float
        D = (delay + 1) / rate [s].
    delay_margin : float
        Of the continuous loop on the measured velocity [s], small signals.
    delay_margin_saturated : float
        The same with tanh(kappa S) saturated [s].
    sampled : dict
        :func:`dcl_sym.verify.margins.sampled_loop` at the rate with ``delay``, and
        with ``delay + 1`` samples of lag on q and nu (keys "delay", "delay_plus_1").
    """

    rate: float
    delay: int
    robot: RobotParams
    bandwidth: float
    gains: RobustGains
    sensor_delay: float
    delay_margin: float
    delay_margin_saturated: float
    sampled: dict

    @property
    def required_margin(self) -> float:
        """MARGIN_FACTOR times the sensor delay [s]."""
        return MARGIN_FACTOR * self.sensor_delay


def check_analysis(controller: Controller, rate: float, delay: int, measurement: str,
                   options: MarginOptions | None = None) -> None:
    """Refuse, before any work, a sampled analysis whose answer would mean nothing or
    never come: a rate above the margins' range (``options.max_rate``: the top of the
    lowest-stable-rate search, beyond which the sampled loop is the continuous one to
    within |lambda| / rate — its delay margin is the answer), a lag longer than the
    nominal run the lagged samples are taken from (settle + span), or a loop of more
    than :data:`MAX_EXACT_STATES` states once the lag's samples are counted.

    Parameters
    ----------
    controller : Controller
        The controller analysed.
    rate : float
        Sample rate [Hz].
    delay : int
        Lag [samples].
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        The analysis' settings (default: the defaults).

    Raises
    ------
    MarginError
        The reason, with the value and the bound.
    """
    check_request(rate, delay, measurement)
    options = options or MarginOptions()
    if rate > options.max_rate:
        raise MarginError(f"`rate` = {rate:g} Hz is above the {options.max_rate:g} Hz the "
                          "margins are computed up to (the top of the lowest-stable-rate "
                          "search; --max-rate for margins); there the sampled loop is the "
                          "continuous one: read its delay margin")
    run = options.settle + options.span
    if delay / rate > run:
        raise MarginError(f"`delay` = {delay} samples is {delay / rate:g} s at {rate:g} Hz, "
                          f"longer than the {run:.4g} s nominal run its samples are taken "
                          "from: a lag that long means nothing here")
    lags_nu, lags_q = measurement_lags(delay, measurement)
    states = 5 + len(controller.state) + 2 * lags_nu + 3 * lags_q
    if states > MAX_EXACT_STATES:
        most = max(0, (MAX_EXACT_STATES - 5 - len(controller.state))
                   // (2 * (measurement != "q") + 3 * (measurement != "nu")))
        raise MarginError(f"`delay` = {delay} samples of {measurement} lag makes the sampled "
                          f"loop of {controller.name} {states} states, more than the "
                          f"{MAX_EXACT_STATES} whose exact stability test is made (its cost "
                          f"grows as n^4): give at most {most} samples")


def _diverges(gains: RobustGains, robot: RobotParams) -> float | None:
    """The first time [s] the nominal run of paper_robust with ``gains`` on ``robot`` is
    not finite, or None when it is finite throughout."""
    nominal = nominal_run(CONTROLLERS["paper_robust"], MarginOptions(robot=robot, gains=gains))
    bad = ~np.isfinite(nominal.X).all(axis=1)
    return float(nominal.times[np.argmax(bad)]) if bad.any() else None


def lowest_bandwidth(learning_rate: float = LEARNING_RATE) -> float:
    """The bandwidth [rad/s] below which the pole placement's saturated loop (kappa -> 0)
    is not Hurwitz: (sigma2 + l) sigma2 l > mu (l + c)
    (:func:`dcl_sym.controllers.paper.robust.channel_polynomial`) reads, with l = a
    omega_b, c = b omega_b and mu of
    :func:`pole_placement`, (1 + a) a omega_b^2 - r a omega_b - r sigma1 kappa (a + b) > 0."""
    a, b, r = ESTIMATOR_RATIO, SURFACE_RATIO, learning_rate
    quadratic = (1 + a) * a
    return (r * a + math.sqrt((r * a) ** 2 + 4 * quadratic * r * SIGMA1 * KAPPA * (a + b))) \
        / (2 * quadratic)


def _gains(bandwidth: float, learning_rate: float) -> RobustGains:
    return RobustGains(**pole_placement(bandwidth, learning_rate))


def _margins(gains: RobustGains, robot: RobotParams) -> tuple[float, float]:
    """(small-signal, saturated) delay margins on nu [s] (inf: none; 0: a loop whose
    nominal run is not finite, which no lag can make worse)."""
    controller = CONTROLLERS["paper_robust"]

    def margin(g: RobustGains) -> float:
        if _diverges(g, robot) is not None:
            return 0.0
        found = delay_margin(controller, "nu", MarginOptions(robot=robot, gains=g))["seconds"]
        return math.inf if found is None else found

    return margin(gains), margin(replace(gains, kappa=_FLAT))


def synthesize(rate: float, delay: int, robot: RobotParams | None = None,
               learning_rate: float = LEARNING_RATE,
               log: Callable[[str], None] | None = None) -> Design:
    """The inner loop of ``paper_robust`` for ``rate`` [Hz] and ``delay`` samples of lag
    (see the module doc).

    Parameters
    ----------
    rate : float
        Sample rate [Hz], > 0.
    delay : int
        Measurement lag [samples], >= 0.
    robot : RobotParams, optional
        The robot (default: the paper's).
    learning_rate : float
        The observer's learning rate [1/s] (default 15: 5 % of a step in 0.2 s).
    log : callable, optional
        Called with a line for each bandwidth tried (progress).

    Returns
    -------
    Design

    Raises
    ------
    MarginError
        A bad rate or lag (:func:`check_analysis`, for the check with ``delay + 1``
        samples), a robot whose loop has no finite nominal run at the lowest bandwidth,
        or no bandwidth in the search range keeps the margin.
    """
    if not isinstance(robot, RobotParams | None):
        raise ParameterTypeError(f"`robot` must be a RobotParams, got {type(robot).__name__}")
    check_request(rate, delay, "both")
    robot = robot or RobotParams()
    check_analysis(CONTROLLERS["paper_robust"], rate, delay + 1, "both",
                   MarginOptions(robot=robot))
    sensor_delay = (delay + 1) / rate
    required = MARGIN_FACTOR * sensor_delay

    def keeps(bandwidth: float) -> bool:
        small, saturated = _margins(_gains(bandwidth, learning_rate), robot)
        if log:
            log(f"  omega_b = {bandwidth:.4g} rad/s: delay margin {_ms(small)} (saturated "
                f"{_ms(saturated)}), {'keeps' if min(small, saturated) >= required else 'below'}"
                f" {_ms(required)}")
        return min(small, saturated) >= required

    low, high = 2 * lowest_bandwidth(learning_rate), _RATE_FRACTION * rate
    if high <= low:
        raise MarginError(
            f"at {rate:g} Hz the estimator's Euler step allows a bandwidth of at most "
            f"{high:.3g} rad/s, below the {low:.3g} rad/s the saturated loop needs: sample "
            "faster")
    at = _diverges(_gains(low, learning_rate), robot)
    if at is not None:
        raise MarginError(
            f"the robot (m = {robot.m:g} kg, I = {robot.I:g} kg m^2, R = {robot.R:g} m, r = "
            f"{robot.r:g} m, d = {robot.d:g} m) gives the pole placement no finite answer: "
            f"the loop at the lowest bandwidth, {low:.4g} rad/s, is not finite from t = "
            f"{at:g} s of its nominal run; check the robot's values and units")
    count = max(2, math.ceil(_SCAN_PER_DECADE * math.log10(high / low)) + 1)
    grid = np.geomspace(low, high, count)
    feasible = [k for k, bandwidth in enumerate(grid) if keeps(float(bandwidth))]
    if not feasible:
        raise MarginError(
            f"no inner-loop bandwidth from {low:.3g} to {high:.3g} rad/s keeps a delay "
            f"margin of {MARGIN_FACTOR:g} x {sensor_delay * 1e3:.4g} ms at {rate:g} Hz "
            f"with {_samples(delay)} of lag: sample faster or reduce the lag")
    low = float(grid[feasible[-1]])
    if feasible[-1] < count - 1:
        high = float(grid[feasible[-1] + 1])
        for _ in range(_BISECTIONS):
            if math.floor(low) == math.floor(high):
                break  # the boundary lies in [low, high): its whole rad/s is known
            middle = math.sqrt(low * high)
            low, high = (middle, high) if keeps(middle) else (low, middle)
    bandwidth = float(math.floor(low))
    gains = _gains(bandwidth, learning_rate)
    small, saturated = _margins(gains, robot)
    options = MarginOptions(robot=robot, gains=gains)
    sampled = {key: sampled_loop(CONTROLLERS["paper_robust"], rate, lag, "both", options)
               for key, lag in (("delay", delay), ("delay_plus_1", delay + 1))}
    return Design(rate, delay, robot, bandwidth, gains, sensor_delay, small, saturated,
                  sampled)


def _samples(n: int) -> str:
    return "1 sample" if n == 1 else f"{n} samples"


def _ms(seconds: float) -> str:
    return "none" if math.isinf(seconds) else f"{seconds * 1e3:.4g} ms"


def design_summary(design: Design) -> list[str]:
    """The lines ``dcl-sym design`` prints (and the TOML's comments)."""
    lines = [
        f"paper_robust for {design.rate:g} Hz with {_samples(design.delay)} of lag "
        f"(robot m = {design.robot.m:g} kg, I = {design.robot.I:g} kg m^2, R = "
        f"{design.robot.R:g} m, r = {design.robot.r:g} m, d = {design.robot.d:g} m)",
        f"  sensor delay D = (delay + 1) / rate = {design.sensor_delay * 1e3:.4g} ms; "
        f"delay margin asked: {MARGIN_FACTOR:g} D = {design.required_margin * 1e3:.4g} ms",
        f"  bandwidth omega_b = {design.bandwidth:g} rad/s: delay margin on nu "
        f"{_ms(design.delay_margin)} (tanh saturated: {_ms(design.delay_margin_saturated)})",
    ]
    for key, lag in (("delay", design.delay), ("delay_plus_1", design.delay + 1)):
        found = design.sampled[key]
        lines.append(f"  sampled at {design.rate:g} Hz, {_samples(lag)} of q and nu lag: "
                     f"spectral radius {found['spectral_radius']:.6g}, "
                     f"{'stable' if found['stable'] else 'UNSTABLE'}")
    return lines


def design_toml(design: Design) -> str:
    """The gains as a scenario fragment, ``[gains.paper_robust]``, with the design's
    figures as comments: pass it to ``--config`` or paste it into a scenario."""
    head = ["# " + line.strip() for line in design_summary(design)]
    head.insert(1, "# synthesized by `dcl-sym design --rate "
                f"{design.rate:g} --delay {design.delay}`")
    body = [f"{name} = {value!r}" for name, value in asdict(design.gains).items()]
    return "\n".join([*head, "", "[gains.paper_robust]", *body]) + "\n"

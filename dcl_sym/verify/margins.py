"""Stability margins of every controller's loop, derived by AD (CasADi) from its
descriptor, decided by eigenvalues and by exact tests in rational arithmetic.

The loops are those of :mod:`dcl_sym.verify.loop_models`: the controller's robot model
as the plant, tau_d = 0, no torque limit, in error coordinates; the reference is
:attr:`MarginOptions.reference` (the paper's figure-eight).  Frozen-time analyses
linearize along the nominal trajectory at the frozen points of
:mod:`dcl_sym.verify.operating_point` and report the worst point; the delay margins are
in :mod:`dcl_sym.verify.delay_margin`.

- :func:`inner_loop`: the velocity-error loop z = [e_nu, xc], A = dz_dot/dz at z = 0.
  When dz_dot does not depend on the posture error or the reference (checked at random
  points) the loop is autonomous; for the paper's derived laws it is then exactly LTI
  once tanh(kappa S) is linearized at S = 0 (the only nonlinearity left), and A is
  evaluated in rational arithmetic (parameters as their decimal rationals) at q_e = 0 on
  a straight reference (v_r = 1 m/s) and Hurwitz-tested exactly.  Otherwise A is frozen
  along the nominal trajectory (worst point) and the verdict is numeric.
- :func:`continuous_loop`: the eigenvalues and damping of the whole closed loop [q_e, nu,
  xc], frozen.
- :func:`sampled_loop`: the spectral radius of the Jacobian of the sampled step map (the
  controller step of the generated code, the torque held over the sample, the plant by
  RK4, ``delay`` samples of lag as buffer states holding the nominal past samples).  The
  verdict is also given by the Schur-Cohn recursion on the characteristic polynomial of
  the computed Jacobian at the worst point, exactly (its float entries taken at their
  binary value); since the Jacobian itself is a float evaluation of an RK4 flow, the
  conclusion is numeric (``holds-numerically`` or ``falsified`` with the radius), with
  the radius at twice the substeps as a check of the flow's accuracy.
- :func:`lowest_stable_rate`: the lowest rate above which every rate is stable for a lag
  of d samples: the spectral radius on a geometric scan from
  :attr:`MarginOptions.min_rate` to :attr:`MarginOptions.max_rate` (8 rates per decade),
  then bisection above the highest unstable rate of the scan; None when the highest rate
  scanned is unstable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import numpy as np

from ..controllers import Controller
from ..controllers.closed_loop import error_state_layout
from ..controllers.layout import SIGNALS, error_loop_state
from ..errors import MarginError
from .delay_margin import delay_margin
from .loop_models import inner_loop_model, loop_model, loop_state_layout, step_map
from .operating_point import (
    MarginOptions,
    MarginPlant,
    Nominal,
    check_jitter,
    check_request,
    closed_loop_jacobian,
    largest_real_part,
    measurement_lags,
    nominal_run,
)
from .stability import (
    NotExact,
    StabilityTest,
    characteristic_polynomial,
    evaluate_exactly,
    hurwitz,
    rational,
    schur_cohn,
)

__all__ = [
    "MarginOptions",
    "MarginPlant",
    "analyze_margins",
    "check_request",
    "continuous_loop",
    "delay_margin",
    "delay_requirement",
    "frozen_inner_points",
    "frozen_state",
    "inner_loop",
    "is_stable",
    "jsonable",
    "lowest_stable_rate",
    "sampled_loop",
    "worst_radius",
]

#: Rates per decade of the scan of :func:`lowest_stable_rate`, and bisection steps.
_SCAN_PER_DECADE, _BISECTIONS = 8, 14
#: Random points of the decoupling check of :func:`inner_loop`, and its tolerance
#: relative to the size of A.
_DECOUPLING_POINTS, _DECOUPLING_TOL = 8, 1e-9


def _damping(eigenvalues: np.ndarray) -> float:
    """The least damping ratio -Re(lambda)/|lambda| of the nonzero eigenvalues."""
    nonzero = eigenvalues[np.abs(eigenvalues) > 0]
    return float(np.min(-nonzero.real / np.abs(nonzero))) if len(nonzero) else 0.0


def _pairs(eigenvalues: np.ndarray) -> list[list[float]]:
    """Eigenvalues as [re, im] pairs (JSON), the largest real part first."""
    ordered = sorted(eigenvalues, key=lambda z: (-z.real, z.imag))
    return [[float(z.real), float(z.imag)] for z in ordered]


# ---------------------------------------------------------------- continuous loops


def inner_loop(controller: Controller, options: MarginOptions | None = None) -> dict:
    """The velocity-error loop z = [e_nu, xc] linearized at zero error.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    options : MarginOptions, optional
        Where to freeze a loop that depends on the outer loop (default: the defaults).

    Returns
    -------
    dict
        ``state`` (names of z), ``decoupled`` (dz_dot independent of q_e and the
        reference at random points), ``coupling`` (the largest |dz_dot/d outer| found,
        relative to 1 + |A|), ``A`` (rows, 1/s), ``eigenvalues`` ([re, im] pairs,
        1/s), ``damping``, ``t`` (the frozen point [s]; None when decoupled),
        ``exact`` (the exact Hurwitz test's reason; None when A is not computed
        exactly) and ``hurwitz`` (exact when ``exact`` is given, else from the
        eigenvalues).
    """
    options = options or MarginOptions()
    model = inner_loop_model(controller)
    nominal = nominal_run(controller, options)
    coupling = _coupling(model.jacobians, len(model.names), nominal.p)
    exact: StabilityTest | None = None
    if coupling <= _DECOUPLING_TOL:
        point = (np.zeros(len(model.names)), np.zeros(3), np.array([1.0, 0, 0, 0, 0, 0]))
        A, t = np.array(model.jacobians(*point, nominal.p)[1]), None
        exact = _exact_hurwitz(model.jacobians, point, controller, options)
    else:
        A, t = _worst_inner(controller, options, nominal)
    eigenvalues = np.linalg.eigvals(A)
    return {
        "state": list(model.names), "decoupled": coupling <= _DECOUPLING_TOL,
        "coupling": coupling, "A": A.tolist(), "eigenvalues": _pairs(eigenvalues),
        "damping": _damping(eigenvalues), "t": t,
        "exact": exact.reason if exact else None,
        "hurwitz": exact.stable if exact else bool(np.max(eigenvalues.real) < 0),
    }


def _coupling(jacobians, n_z: int, p: np.ndarray) -> float:
    """The largest |dz_dot/d(q_e, reference)| at random points, relative to 1 + |A|."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(_DECOUPLING_POINTS):
        z = 0.1 * rng.standard_normal(n_z)
        q_e = rng.uniform(-0.5, 0.5, 3)
        nu_r = np.concatenate([[rng.uniform(0.2, 1.5)], rng.uniform(-1, 1, 5)])
        _, A, K = (np.array(m) for m in jacobians(z, q_e, nu_r, p))
        worst = max(worst, float(np.max(np.abs(K))) / (1 + float(np.max(np.abs(A)))))
    return worst


def _exact_hurwitz(jacobians, point, controller: Controller,
                   options: MarginOptions) -> StabilityTest | None:
    """The exact Hurwitz test of A at ``point``, every parameter the rational of its
    decimal value; None when A is not rational there."""
    values = controller.param_vector(options.robot, options.gains)
    try:
        _, A, _ = evaluate_exactly(jacobians, [*point, [rational(float(v)) for v in values]])
    except (NotExact, ZeroDivisionError):
        return None
    n = len(point[0])
    return hurwitz(characteristic_polynomial([[A[row + n * col] for col in range(n)]
                                              for row in range(n)]))


def frozen_inner_points(controller: Controller, options: MarginOptions, nominal: Nominal
                        ) -> list[tuple[float, tuple[np.ndarray, ...]]]:
    """(t [s], (z, q_e, nu_r6, p)) at each frozen point of the nominal run: the inputs of
    the inner loop's Jacobians (:func:`dcl_sym.verify.loop_models.inner_loop_model`)."""
    model = loop_model(controller, options.reference, options.actuator_lag)
    layout = error_state_layout(controller)
    found = []
    for t in nominal.points:
        X = nominal.at(t)
        nu_c = np.array(model.virtual_velocity(t, X, nominal.p)).ravel()
        z = np.concatenate([nu_c - X[layout["nu"]], X[layout["xc"]]])
        nu_r = np.array(model.signals(t)).ravel()[SIGNALS.through("nu_r", "nu_r_ddot")]
        found.append((float(t), (z, X[layout["q_e"]], nu_r, nominal.p)))
    return found


def _worst_inner(controller: Controller, options: MarginOptions, nominal: Nominal
                 ) -> tuple[np.ndarray, float]:
    """A frozen at each nominal point; the one whose eigenvalue has the largest real
    part, and its time [s]."""
    jacobians = inner_loop_model(controller).jacobians
    found: list[tuple[float, float, np.ndarray]] = []
    for t, inputs in frozen_inner_points(controller, options, nominal):
        A = np.array(jacobians(*inputs)[1])
        found.append((float(np.max(np.linalg.eigvals(A).real)), t, A))
    _, t, A = max(found, key=lambda item: item[0])
    return A, t


def continuous_loop(controller: Controller, options: MarginOptions | None = None) -> dict:
    """The whole continuous closed loop [q_e, nu, xc], frozen along the nominal run.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    options : MarginOptions, optional
        Reference and frozen points (default: the defaults).

    Returns
    -------
    dict
        ``max_real_part`` [1/s] (the largest real part of an eigenvalue over the
        points), ``t`` [s] (where), ``eigenvalues`` there ([re, im] pairs),
        ``damping`` (the least over the points) and ``hurwitz``.
    """
    options = options or MarginOptions()
    nominal = nominal_run(controller, options)
    found = []
    for t in nominal.points:
        A = closed_loop_jacobian(controller, options.reference, t, nominal.at(t), nominal.p,
                                 options.actuator_lag)
        eigenvalues = np.linalg.eigvals(A) if np.all(np.isfinite(A)) else np.array([])
        found.append((largest_real_part(A), float(t), eigenvalues))
    real, t, eigenvalues = max(found, key=lambda item: item[0])
    return {"max_real_part": real, "t": t, "eigenvalues": _pairs(eigenvalues),
            "damping": min(_damping(e) for _, _, e in found), "hurwitz": real < 0}


# ---------------------------------------------------------------- the sampled loop


def frozen_state(nominal: Nominal, t: float, h: float, lags_nu: int, lags_q: int
                 ) -> np.ndarray:
    """Z of :func:`dcl_sym.verify.loop_models.step_map` on the nominal run at t: X(t),
    then nu and q_e of the previous samples, latest first."""
    past = [nominal.at(t - k * h) for k in range(1, max(lags_nu, lags_q) + 1)]
    front = error_loop_state((), ())  # q_e and nu lead the state of every controller
    return np.concatenate([nominal.at(t), *(X[front["nu"]] for X in past[:lags_nu]),
                           *(X[front["q_e"]] for X in past[:lags_q])])


def _step_jacobians(controller: Controller, options: MarginOptions, rate: float,
                    lags: tuple[int, int], substeps: int) -> list[tuple[float, np.ndarray]]:
    """(t, J) at each frozen point: the Jacobian of the step map at rate [Hz]."""
    nominal = nominal_run(controller, options)
    step = step_map(controller, options.reference, *lags, substeps, options.actuator_lag,
                    plant=options.plant is not None)
    h, plant = 1.0 / rate, options.plant_inputs()
    xc = loop_state_layout(controller, options.actuator_lag)["xc"]
    unknown = [n for n in options.held if n not in controller.state_names]
    if unknown:
        raise MarginError(f"`held` names {unknown}, not in the state of `{controller.name}` "
                          f"{controller.state_names}")
    held = [xc.start + controller.state_names.index(n) for n in options.held]
    found = [(float(t), np.array(step(t, h, frozen_state(nominal, t, h, *lags),
                                       nominal.p, *plant)[1])) for t in nominal.points]
    if not held:
        return found
    kept = np.setdiff1d(np.arange(len(found[0][1])), held)  # the loop at those values
    return [(t, J[np.ix_(kept, kept)]) for t, J in found]


def _radius(J: np.ndarray) -> float:
    """The spectral radius (inf for a non-finite Jacobian: the step overflowed)."""
    return float(np.max(np.abs(np.linalg.eigvals(J)))) if np.all(np.isfinite(J)) else math.inf


def worst_radius(controller: Controller, options: MarginOptions, rate: float,
                  lags: tuple[int, int], substeps: int | None = None
                  ) -> tuple[float, float, np.ndarray]:
    """(spectral radius, t, J) at the worst frozen point of the sampled loop at ``rate``
    [Hz] with ``lags`` = (lags of nu, lags of q) [samples].

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    options : MarginOptions
        Reference, frozen points, substeps, actuator lag.
    rate : float
        Sample rate [Hz], > 0.
    lags : (int, int)
        Samples of lag on the velocity and on the posture, >= 0.
    substeps : int, optional
        RK4 steps per sample (default: ``options.substeps``).

    Returns
    -------
    (float, float, numpy.ndarray)
        The radius (inf: the step overflowed), the frozen point [s], the Jacobian there.
    """
    found = [(_radius(J), t, J) for t, J in _step_jacobians(
        controller, options, rate, lags, substeps or options.substeps)]
    return max(found, key=lambda item: item[0])


def sampled_loop(controller: Controller, rate: float, delay: int = 0,
                 measurement: str = "nu", options: MarginOptions | None = None) -> dict:
    """The sampled loop at ``rate`` with ``delay`` samples of lag on ``measurement``.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    rate : float
        Sample rate [Hz], > 0.
    delay : int
        Lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        Reference, frozen points, substeps (default: the defaults).

    Returns
    -------
    dict
        ``rate_hz``, ``delay_samples``, ``measurement``, ``spectral_radius`` (the worst
        over the frozen points), ``t`` [s] (where), ``decay_rate`` [1/s] (ln of the
        radius times the rate: the continuous-time equivalent, < 0 when stable),
        ``eigenvalues`` (the four of largest modulus there, [re, im]),
        ``spectral_radius_2x_substeps`` (the same with twice the RK4 substeps),
        ``stable`` (the exact Schur-Cohn verdict on the computed Jacobian at the worst
        point) and ``schur_cohn`` (its reason).
    """
    check_request(rate, delay, measurement)
    options = options or MarginOptions()
    lags = measurement_lags(delay, measurement)
    radius, t, J = worst_radius(controller, options, rate, lags)
    check, _, _ = worst_radius(controller, options, rate, lags, 2 * options.substeps)
    if math.isfinite(radius):
        test = schur_cohn(characteristic_polynomial([[Fraction(float(x)) for x in row]
                                                     for row in J]))
    else:
        test = StabilityTest(False, len(J), "the step overflowed: not finite")
    eigenvalues = np.linalg.eigvals(J) if math.isfinite(radius) else np.array([])
    largest = eigenvalues[np.argsort(-np.abs(eigenvalues))[:4]]
    return {
        "rate_hz": float(rate), "delay_samples": delay, "measurement": measurement,
        "spectral_radius": radius, "t": t,
        "decay_rate": math.log(radius) * rate if 0 < radius < math.inf else None,
        "eigenvalues": [[float(z.real), float(z.imag)] for z in largest],
        "spectral_radius_2x_substeps": check, "stable": test.stable,
        "schur_cohn": test.reason,
    }


def is_stable(controller: Controller, rate: float, delay: int, measurement: str = "nu",
              options: MarginOptions | None = None) -> bool:
    """Whether the sampled loop at ``rate`` with a lag of ``delay`` samples on
    ``measurement`` is stable at every frozen point: the worst point's spectral radius
    (:func:`worst_radius`) below 1, the test :func:`lowest_stable_rate` searches with.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    rate : float
        Sample rate [Hz], > 0.
    delay : int
        Lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        Reference, frozen points, substeps, actuator lag (default: the defaults).

    Returns
    -------
    bool
        True when the largest spectral radius of the step's Jacobian is < 1.
    """
    options = options or MarginOptions()
    return worst_radius(controller, options, rate, measurement_lags(delay, measurement))[0] < 1


def lowest_stable_rate(controller: Controller, delay: int, measurement: str = "nu",
                       options: MarginOptions | None = None) -> float | None:
    """The lowest sample rate above which every rate is stable, for a lag of ``delay``
    samples on ``measurement`` (see the module doc for the search).

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    delay : int
        Lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        Search range and the rest (default: the defaults).

    Returns
    -------
    float or None
        The rate [Hz] (``min_rate`` when every rate scanned is stable); None when the
        highest rate scanned, ``max_rate``, is unstable.
    """
    options = options or MarginOptions()
    check_request(options.min_rate, delay, measurement)

    def stable(rate: float) -> bool:
        return is_stable(controller, rate, delay, measurement, options)

    count = math.ceil(_SCAN_PER_DECADE * math.log10(options.max_rate / options.min_rate)) + 1
    rates = np.geomspace(options.min_rate, options.max_rate, count)
    verdicts = [stable(rate) for rate in rates]
    if not verdicts[-1]:
        return None
    unstable = [k for k, ok in enumerate(verdicts) if not ok]
    if not unstable:
        return float(options.min_rate)
    low, high = rates[unstable[-1]], rates[unstable[-1] + 1]
    for _ in range(_BISECTIONS):
        middle = math.sqrt(low * high)
        low, high = (low, middle) if stable(middle) else (middle, high)
    return float(high)


def delay_requirement(controller: Controller, rate: float, delay: int = 0,
                      measurement: str = "nu", jitter: float = 0.0,
                      options: MarginOptions | None = None) -> dict:
    """The timing's delay bound against the continuous loop's delay margin.

    A sampled loop whose lag is ``delay`` samples acts as a delay of ``delay`` periods
    T = 1 / rate on ``measurement`` (the state advanced from the current measurement
    makes up for the hold's half sample; see :func:`sampled_loop`).  Under a jitter of
    +- ``jitter`` of the period every interval lasts at most (1 + jitter) T, and the
    torque in use at any instant was computed from a measurement at most ``delay`` + 1
    intervals old, so the jitter adds at most (delay + 1) jitter T of delay (jitter T
    for a loop without lag): the requirement is that the delay margin on
    ``measurement`` exceed the bound (delay + (delay + 1) jitter) T.  The delay margin
    is a frozen, numeric analysis (:func:`dcl_sym.verify.delay_margin.delay_margin`)
    and a constant delay below it is no proof for a varying one: the requirement is a
    numeric test.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    rate : float
        Sample rate [Hz], > 0.
    delay : int
        Lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    jitter : float
        The timing jitter, a fraction of the period in [0, 1).
    options : MarginOptions, optional
        Reference, frozen points, actuator lag (default: the defaults).

    Returns
    -------
    dict
        ``jitter``, ``bound`` [s] (the delay bound), ``jitter_delay`` [s] (the part the
        jitter adds), ``margin`` [s] (the delay margin; None: no delay destabilizes) and
        ``holds`` (the margin exceeds the bound).
    """
    check_request(rate, delay, measurement)
    check_jitter(jitter)
    return _requirement(rate, delay, jitter, delay_margin(controller, measurement, options))


def _requirement(rate: float, delay: int, jitter: float, margin: dict) -> dict:
    """:func:`delay_requirement` from the delay margin ``margin`` already found."""
    extra = (delay + 1) * jitter / rate
    bound = delay / rate + extra
    seconds = margin["seconds"]
    return {"jitter": float(jitter), "bound": bound, "jitter_delay": extra,
            "margin": seconds, "holds": seconds is None or seconds > bound}


# ---------------------------------------------------------------- all of it


def analyze_margins(controller: Controller, rate: float, delay: int = 0,
                    measurement: str = "nu", options: MarginOptions | None = None,
                    jitter: float = 0.0, log: Callable[[str], None] | None = None) -> dict:
    """Every margin of ``controller``: what ``dcl-sym margins`` prints and writes.

    Parameters
    ----------
    controller : Controller
        Any registered controller.
    rate : float
        Sample rate [Hz] of the sampled analysis, > 0.
    delay : int
        Its lag [samples], >= 0.
    measurement : {"nu", "q", "both"}
        What the lag delays.
    options : MarginOptions, optional
        Reference, frozen points, search range, actuator lag (default: the defaults).
        The actuator lag enters every loop but the velocity-error loop.
    jitter : float
        The timing jitter, a fraction of the period in [0, 1): it enters as a delay
        bound (:func:`delay_requirement`).
    log : callable, optional
        Called with the name of each part before it is computed (progress).

    Returns
    -------
    dict
        ``controller``, ``reference``, ``points``, ``actuator_lag`` [s], ``inner_loop``
        (:func:`inner_loop`), ``continuous_loop`` (:func:`continuous_loop`),
        ``sampled`` (:func:`sampled_loop`), ``delay_margin`` (by measurement, nu and
        q: :func:`delay_margin`), ``delay_requirement`` (:func:`delay_requirement` at
        ``rate``, ``delay``, ``jitter``) and ``lowest_stable_rate`` (by lag "0", "1",
        "2" on ``measurement``: :func:`lowest_stable_rate`, [Hz] or None).

    Examples
    --------
    >>> from dcl_sym import CONTROLLERS, MarginOptions, analyze_margins
    >>> margins = analyze_margins(CONTROLLERS["kanayama_ct"], rate=1000.0, delay=1,
    ...                           options=MarginOptions(points=2))
    >>> margins["sampled"]["stable"]
    True
    """
    check_request(rate, delay, measurement)
    check_jitter(jitter)
    options = options or MarginOptions()
    found = {"controller": controller.name, "reference": options.reference,
             "points": options.points, "actuator_lag": options.actuator_lag}
    parts = {
        "inner_loop": lambda: inner_loop(controller, options),
        "continuous_loop": lambda: continuous_loop(controller, options),
        "sampled": lambda: sampled_loop(controller, rate, delay, measurement, options),
        "delay_margin": lambda: {m: delay_margin(controller, m, options) for m in ("nu", "q")},
        "delay_requirement": lambda: _requirement(
            rate, delay, jitter, found["delay_margin"].get(measurement)
            or delay_margin(controller, measurement, options)),
        "lowest_stable_rate": lambda: {str(d): lowest_stable_rate(controller, d, measurement,
                                                                  options) for d in (0, 1, 2)},
    }
    for name, part in parts.items():
        if log:
            log(name.replace("_", " "))
        found[name] = part()
    return found


def jsonable(value: Any) -> Any:
    """A result of this module for strict JSON: every non-finite float (an overflowed
    spectral radius) replaced by None, tuples as lists.

    Parameters
    ----------
    value : dict, list, tuple, float or other JSON value
        A result of :func:`analyze_margins` or of one of its parts.

    Returns
    -------
    object
        The same structure.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(item) for item in value]
    return value

"""Grey-box identification of the robot from its log, and the excitation plan that makes
its parameters identifiable.

The model is the toolkit's own (:func:`dcl_sym.core.model.plant_acceleration`, eqs
(1)-(4), the one the controllers use), with per-wheel radii, friction at each wheel and
a first-order actuator lag; every derivative is by CasADi's AD.  The parameters
(:data:`PARAMS`): m, I, d, the wheel radii r_left and r_right, the wheels' spin inertia
I_w, viscous (b) and Coulomb (c) friction per wheel and the lag; the half track R is the
scenario's.

- **Per-wheel radii.** Wheel i's torque pushes the robot with tau_i / r_i; the model of
  one radius r pushes with tau_i / r, so it is given tau_i r / r_i with r the mean of
  the two (the wheels' spin inertia then counts with the mean radius).
- **Friction.** Wheel i is braked by b_i phi_dot_i + c_i tanh(phi_dot_i / eps) [N m]
  (:data:`COULOMB_SMOOTHING` eps), phi_dot_i its rolling rate, as the disturbance
  tau_d of eq. (4).
- **Lag.** The torque a wheel gets follows the command held over each sample as
  a(s) = u + (a_0 - u) exp(-s / lag), exactly (lag = 0: the command itself).

The state [x, y, theta, v, omega, phi_l, phi_r, a_l, a_r] is integrated by one RK4 step
per sample, the applied torque a in closed form.  The log measures the posture (noise
``sensors.q_noise``) and the wheel angles (quantized: a standard deviation of a tick /
sqrt 12).  The fit is a weighted least squares by **multiple shooting**: a node every
:data:`SHOOTING_SAMPLES` samples, the nodes and the parameters the unknowns, continuity
the constraints, solved by IPOPT (``casadi.nlpsol``).

**Intervals and identifiability.** At the optimum the residuals' Jacobian with respect
to the initial state and the parameters (chained through the intervals, by AD) gives the
Fisher information; the initial state is marginalized out, the residuals' own scatter
scales it (s^2 = SSR / (n - p)), widened for residuals correlated in time
(:func:`_correlation_factor`: a model that misses some physics leaves them so), and each
parameter gets a 95 % interval (1.96 standard deviations). A parameter whose 95 %
half-width exceeds :data:`IDENTIFIABLE_SHARE` of its scale (:func:`parameter_scales`)
cannot be determined by the log: the worst is set aside (kept at the scenario's value,
said so), the information recomputed without it, and so on; then the rest are fitted
again with those fixed. Wheel spin inertia is never determinable from torques and motion
alone: it enters only as m + 2 I_w / r^2 and I + 2 I_w R^2 / r^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..core import model
from ..core import symbols as sym
from ..errors import LogError
from ..sim.robot_log import RobotLog
from ..sim.scenario import Scenario

__all__ = ["PARAMS", "ESTIMATED", "UNITS", "Estimate", "Identification", "identify", "prior",
           "identified_toml", "uncertainty",
           "parameter_scales", "excitation_plan", "plan_identifiability"]

#: The identified parameters, in order.
PARAMS = ("m", "I", "d", "r_left", "r_right", "I_w", "b_left", "b_right", "c_left",
          "c_right", "lag")
#: The parameters estimated unless asked otherwise: all but the lag, which is estimated
#: on request (``--lag``): at a lag of 0 the log's sensitivity to it vanishes (the
#: lagged torque's every derivative in it is 0 there), so a log without lag leaves it
#: flat and the fit without a direction.
ESTIMATED = tuple(n for n in PARAMS if n != "lag")
#: Their units.
UNITS = {"m": "kg", "I": "kg m^2", "d": "m", "r_left": "m", "r_right": "m", "I_w": "kg m^2",
         "b_left": "N m s/rad", "b_right": "N m s/rad", "c_left": "N m", "c_right": "N m",
         "lag": "s"}
#: The parameters that are >= 0 (the others but d are > 0).
_NONNEGATIVE = ("I_w", "b_left", "b_right", "c_left", "c_right", "lag")
#: eps of the smoothed Coulomb friction c tanh(phi_dot / eps) [rad/s].
COULOMB_SMOOTHING = 0.05
#: IPOPT's iterations at most, per fit.
MAX_ITERATIONS = 100
#: Samples per shooting interval.
SHOOTING_SAMPLES = 5
#: A parameter whose 95 % half-width exceeds this share of its scale is not identifiable.
IDENTIFIABLE_SHARE = 0.5
#: The prior's standard deviation, in scales, that keeps the first fit off the
#: directions the log does not determine (the intervals come from the log alone).
PRIOR_SCALES = 1.0
#: The standard deviation [N m] of the weak prior that the torque a wheel gets at a
#: shooting node is the command held before it.
TORQUE_PRIOR = 1.0
#: The smallest standard deviations of the pose noise [m, m, rad] the fit weighs with
#: (a log's pose is never exact: sensors.q_noise = 0 would weigh it infinitely).
POSE_NOISE_FLOOR = (1e-4, 1e-4, 1e-4)
_N_STATE, _N_OUT = 9, 5


def prior(scenario: Scenario, lag: float = 0.0) -> dict[str, float]:
    """The scenario's values of :data:`PARAMS`: ``[robot]`` m, I, d, r (both wheels),
    ``[plant]`` I_w, no friction, ``lag`` [s]."""
    robot = scenario.robot
    return {"m": robot.m, "I": robot.I, "d": robot.d, "r_left": robot.r, "r_right": robot.r,
            "I_w": scenario.physics.I_w, "b_left": 0.0, "b_right": 0.0, "c_left": 0.0,
            "c_right": 0.0, "lag": lag}


def parameter_scales(values: dict[str, float]) -> np.ndarray:
    """The scale each parameter is judged on (its 95 % half-width against
    :data:`IDENTIFIABLE_SHARE` of it): m, I and the radii their value; d at least 2 cm;
    I_w at least 1 % of m r^2; b at least 0.01 N m s/rad, c 0.01 N m, lag 5 ms."""
    r = (values["r_left"] + values["r_right"]) / 2
    floor = {"d": 0.02, "I_w": 0.01 * values["m"] * r**2, "b_left": 0.01, "b_right": 0.01,
             "c_left": 0.01, "c_right": 0.01, "lag": 0.005}
    return np.array([max(abs(values[n]), floor.get(n, 0.0)) for n in PARAMS])


def _step_function(R: float) -> ca.Function:
    """One sample: (x[9], u[2], dt, p[11]) -> (x_next[9], y_next[5]) by RK4."""
    x = ca.SX.sym("x", _N_STATE)
    u = ca.SX.sym("u", 2)
    dt = ca.SX.sym("dt")
    p = ca.SX.sym("p", len(PARAMS))
    P = dict(zip(PARAMS, ca.vertsplit(p), strict=True))
    radii = ca.vertcat(P["r_left"], P["r_right"])
    r_mean = (P["r_left"] + P["r_right"]) / 2
    values = {sym.m: P["m"], sym.I: P["I"], sym.d: P["d"], sym.R: R, sym.r: r_mean}
    q, nu, tau, tau_d = sym.q, sym.nu, sym.tau, sym.tau_d
    accel = model.plant_acceleration(q, nu, tau, tau_d, P["I_w"])
    accel = ca.substitute([accel], list(values), list(values.values()))[0]
    nu_dot_fun = ca.Function("nu_dot", [q, nu, tau, tau_d, p], [accel])
    a0 = x[7:9]

    def applied(t):  # the lagged torque at time t into the sample, exact
        return u + (a0 - u) * ca.exp(-t / (P["lag"] + 1e-9))

    def rhs(z, t):
        theta, v, omega = z[2], z[3], z[4]
        phi_dot = ca.vertcat(v - R * omega, v + R * omega) / radii
        friction = (ca.vertcat(P["b_left"], P["b_right"]) * phi_dot
                    + ca.vertcat(P["c_left"], P["c_right"]) * ca.tanh(phi_dot / COULOMB_SMOOTHING))
        scale = r_mean / radii  # the one-radius model given tau_i r / r_i
        nu_dot = nu_dot_fun(z[0:3], z[3:5], applied(t) * scale, friction * scale, p)
        return ca.vertcat(v * ca.cos(theta), v * ca.sin(theta), omega, nu_dot, phi_dot)

    z = x[0:7]
    k1 = rhs(z, 0)
    k2 = rhs(z + dt / 2 * k1, dt / 2)
    k3 = rhs(z + dt / 2 * k2, dt / 2)
    k4 = rhs(z + dt * k3, dt)
    z_next = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    x_next = ca.vertcat(z_next, applied(dt))
    y_next = ca.vertcat(z_next[0:3], z_next[5:7])
    return ca.Function("identify_step", [x, u, dt, p], [x_next, y_next],
                       ["x", "u", "dt", "p"], ["x_next", "y_next"])


def _interval_function(R: float, samples: int) -> ca.Function:
    """A shooting interval: (x0[9], U[2 x N], DT[1 x N], p) -> (x_end, Y[5 x N])."""
    step = _step_function(R)
    x = x0 = ca.SX.sym("x0", _N_STATE)
    U = ca.SX.sym("U", 2, samples)
    DT = ca.SX.sym("DT", 1, samples)
    p = ca.SX.sym("p", len(PARAMS))
    outputs = []
    for k in range(samples):  # unrolled: one SX graph, no call overhead per sample
        x, y = step(x, U[:, k], DT[k], p)
        outputs.append(y)
    return ca.Function("interval", [x0, U, DT, p], [x, ca.horzcat(*outputs)],
                       ["x0", "U", "DT", "p"], ["x_end", "Y"])


@dataclass(frozen=True)
class Estimate:
    """One parameter's estimate: its value, its 95 % interval (None if the log cannot
    determine it: it is then the scenario's value, kept), in its unit."""

    name: str
    value: float
    interval: tuple[float, float] | None
    unit: str

    @property
    def identified(self) -> bool:
        return self.interval is not None


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`.

    Parameters
    ----------
    estimates : dict of str to Estimate
        By the names of :data:`PARAMS`.
    rms : (5,) floats
        The fit's RMS residual [m, m, rad, rad, rad] (x, y, theta, phi_l, phi_r).
    condition : float
        The condition number of the identified parameters' scaled Fisher information.
    iterations : int
        IPOPT's iterations, both fits.
    fixed_reason : dict of str to str
        Why each parameter not identified is not (its relative half-width, or its bound).
    """

    estimates: dict[str, Estimate]
    rms: tuple[float, ...]
    condition: float
    iterations: int
    fixed_reason: dict[str, str] = field(default_factory=dict)

    @property
    def not_identifiable(self) -> list[str]:
        return [n for n, e in self.estimates.items() if not e.identified]

    def values(self) -> dict[str, float]:
        return {n: e.value for n, e in self.estimates.items()}

    def summary(self) -> str:
        """A table for a person: each parameter, its estimate and interval, or why not."""
        lines = [f"{'parameter':<10} {'estimate':>12}  {'95 % interval':<27} unit"]
        for name, e in self.estimates.items():
            span = (f"[{e.interval[0]:.6g}, {e.interval[1]:.6g}]" if e.identified
                    else f"not identifiable ({self.fixed_reason.get(name, '')})")
            lines.append(f"{name:<10} {e.value:>12.6g}  {span:<27} {e.unit}")
        lines.append(f"fit RMS: x {self.rms[0]:.3g} m, y {self.rms[1]:.3g} m, theta "
                     f"{self.rms[2]:.3g} rad, encoders {self.rms[3]:.3g}, {self.rms[4]:.3g} "
                     f"rad; condition of the identified set {self.condition:.3g}")
        return "\n".join(lines)


class _Problem:
    """The log cut into shooting intervals, the weights and the NLP's functions."""

    def __init__(self, log: RobotLog, scenario: Scenario, samples: int) -> None:
        ticks = scenario.sensors.encoder_ticks
        n = len(log.t)
        self.samples = N = max(1, min(samples, n - 1))
        self.K = K = math.ceil((n - 1) / N)
        pad = K * N - (n - 1)
        dt = np.concatenate([np.diff(log.t), np.zeros(pad)])
        u = np.vstack([log.tau[:-1], np.zeros((pad, 2))])
        phi = log.counts * (2 * math.pi / ticks)
        meas = np.column_stack([log.pose, phi])
        self.meas0 = meas[0]
        self.meas = np.vstack([meas[1:], np.zeros((pad, _N_OUT))])
        sigma = np.concatenate([np.maximum(scenario.sensors.q_noise, POSE_NOISE_FLOOR),
                                np.full(2, 2 * math.pi / ticks / math.sqrt(12))])
        self.weights = np.tile(1 / sigma, (K * N, 1))
        self.weights[n - 1:] = 0  # the padding
        self.w0 = 1 / sigma
        self.U = u.reshape(K, N, 2)
        self.DT = dt.reshape(K, N)
        self.interval = _interval_function(scenario.robot.R, N)
        self.n_residuals = n * _N_OUT
        self.t, self.tau, self.phi, self.log = log.t, log.tau, phi, log

    def node_guess(self, R: float, r: float) -> np.ndarray:
        """Nodes (9, K+1) from the log: pose, encoder angles, v and omega from the
        encoders' rates over the interval, the applied torque the command."""
        idx = np.minimum(np.arange(self.K + 1) * self.samples, len(self.t) - 1)
        rate = np.gradient(self.phi, self.t, axis=0)
        width = max(1, self.samples // 2)
        kernel = np.ones(2 * width + 1) / (2 * width + 1)
        rate = np.column_stack([np.convolve(rate[:, i], kernel, mode="same") for i in (0, 1)])
        v = r * rate.sum(axis=1) / 2
        omega = r * (rate[:, 1] - rate[:, 0]) / (2 * R)
        return np.vstack([self.log.pose[idx].T, v[idx], omega[idx], self.phi[idx].T,
                          self.tau[idx].T])

    def residual_exprs(self, nodes: ca.MX, p: ca.MX):
        mapped = self.interval.map(self.K)
        U = ca.DM(self.U.transpose(2, 0, 1).reshape(2, -1, order="C"))
        x_end, Y = mapped(nodes[:, :-1], U, ca.DM(self.DT.reshape(1, -1)), ca.repmat(p, 1,
                                                                                     self.K))
        return x_end, Y

    def fit(self, start: dict[str, float], free: list[str], nodes0: np.ndarray,
            scales: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """IPOPT on the multiple-shooting problem; returns (p, nodes, iterations)."""
        n_p = len(PARAMS)
        w_p = ca.MX.sym("p_scaled", n_p)
        w_x = ca.MX.sym("nodes", _N_STATE, self.K + 1)
        p = w_p * ca.DM(scales)
        x_end, Y = self.residual_exprs(w_x, p)
        wmask = ca.DM(self.weights.T)
        res = (Y - ca.DM(self.meas.T)) * wmask
        res0 = (ca.vertcat(w_x[0:3, 0], w_x[5:7, 0]) - ca.DM(self.meas0)) * ca.DM(self.w0)
        p0 = np.array([start[n] for n in PARAMS]) / scales
        # the applied torques at the nodes: near the command held before them (a weak
        # prior; without it they are free wherever the lag is short)
        held = ca.DM(np.vstack([self.tau[:1], self.tau[np.minimum(
            np.arange(1, self.K + 1) * self.samples, len(self.t) - 1) - 1]]).T)
        e = ca.vertcat(ca.vec(res), res0, (w_p - ca.DM(p0)) / PRIOR_SCALES,
                       ca.vec(w_x[7:9, :] - held) / TORQUE_PRIOR)
        w = ca.vertcat(w_p, ca.vec(w_x))
        g = ca.vec(w_x[:, 1:] - x_end)
        # Gauss-Newton: the Hessian of the Lagrangian is J^T J of the residuals (CasADi's
        # system-identification examples do the same)
        J = ca.jacobian(e, w)
        sigma = ca.MX.sym("sigma")
        hessian = ca.Function("nlp_hess_l", {"x": w, "lam_f": sigma,
                                             "hess_gamma_x_x": sigma * ca.triu(J.T @ J)},
                              ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        solver = ca.nlpsol("identify", "ipopt", {"x": w, "f": ca.sumsqr(e) / 2, "g": g}, {
            "hess_lag": hessian, "ipopt.print_level": 0, "print_time": False,
            "ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 3,
            "ipopt.max_iter": MAX_ITERATIONS, "ipopt.sb": "yes"})
        lower = np.full(n_p, -np.inf)
        upper = np.full(n_p, np.inf)
        for i, name in enumerate(PARAMS):
            if name in _NONNEGATIVE:
                lower[i] = 0
            elif name != "d":
                lower[i] = 1e-3 * p0[i]
            if name not in free:
                lower[i] = upper[i] = p0[i]
        lbx = np.concatenate([lower, np.full(nodes0.size, -np.inf)])
        ubx = np.concatenate([upper, np.full(nodes0.size, np.inf)])
        x0 = np.concatenate([np.clip(p0, lower, upper), nodes0.ravel(order="F")])
        sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        stats = solver.stats()
        if stats["return_status"] not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise LogError(f"the identification did not converge ({stats['return_status']}):"
                           " the log may not fit the model (wrong `sensors.encoder_ticks`, "
                           "`robot.R`, or a pose in another frame)")
        w = np.asarray(sol["x"]).ravel()
        p_opt = w[:n_p] * scales
        nodes = w[n_p:].reshape(_N_STATE, self.K + 1, order="F")
        return p_opt, nodes, int(stats["iter_count"])

    def fisher(self, p: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """The Fisher information of [x0, p] (20 x 20) at the optimum, the residuals'
        sum of squares (times :func:`_correlation_factor` of the residuals) and their
        RMS per output."""
        x0 = ca.MX.sym("x0", _N_STATE)
        U = ca.MX.sym("U", 2, self.samples)
        DT = ca.MX.sym("DT", 1, self.samples)
        pp = ca.MX.sym("p", len(PARAMS))
        x_end, Y = self.interval(x0, U, DT, pp)
        out = ca.vertcat(x_end, ca.vec(Y))
        jac = ca.Function("interval_jac", [x0, U, DT, pp],
                          [out, ca.jacobian(out, x0), ca.jacobian(out, pp)])
        Uall = ca.DM(self.U.transpose(2, 0, 1).reshape(2, -1))
        val, jx, jp = jac.map(self.K)(nodes[:, :-1], Uall, ca.DM(self.DT.reshape(1, -1)),
                                      ca.repmat(ca.DM(p), 1, self.K))
        val, jx, jp = np.asarray(val), np.asarray(jx), np.asarray(jp)
        n_p, ns, N = len(PARAMS), _N_STATE, self.samples
        S = np.hstack([np.eye(ns), np.zeros((ns, n_p))])  # d x_k / d [x0, p]
        E = np.hstack([np.zeros((n_p, ns)), np.eye(n_p)])
        select = np.zeros((_N_OUT, ns))
        select[[0, 1, 2, 3, 4], [0, 1, 2, 5, 6]] = 1
        J0 = (self.w0[:, None] * select) @ S
        F = J0.T @ J0
        r0 = (select @ nodes[:, 0] - self.meas0) * self.w0
        ssr = float(r0 @ r0)
        sq = r0**2
        series = [r0[None, :]]
        for k in range(self.K):
            A = jx[:, k * ns:(k + 1) * ns]
            B = jp[:, k * n_p:(k + 1) * n_p]
            rows = slice(ns, None)
            weights = self.weights[k * N:(k + 1) * N].ravel()
            Jk = weights[:, None] * (A[rows] @ S + B[rows] @ E)
            F += Jk.T @ Jk
            Yk = val[rows, k].reshape(N, _N_OUT)
            rk = (Yk - self.meas[k * N:(k + 1) * N]) * self.weights[k * N:(k + 1) * N]
            ssr += float((rk**2).sum())
            sq = sq + (rk**2).sum(axis=0)
            series.append(rk)
            S = A[:ns] @ S + B[:ns] @ E
        rms = np.sqrt(sq / (self.n_residuals / _N_OUT)) * (1 / self.w0)
        residuals = np.vstack(series)[:len(self.t)]
        return F, ssr * _correlation_factor(residuals), rms


def _correlation_factor(residuals: np.ndarray) -> float:
    """How much wider the intervals must be for residuals correlated in time (a model
    that misses some of the physics leaves them so, and the white-noise information
    then overstates the log): (1 + rho) / (1 - rho) for the largest lag-1
    autocorrelation rho of the outputs' residual series, (n, 5) (an AR(1) series' ratio
    of the variance of its mean to the white one); 1 for white residuals."""
    a, b = residuals[:-1], residuals[1:]
    rho = (a * b).sum(axis=0) / np.maximum((residuals**2).sum(axis=0), 1e-300)
    rho = float(np.clip(rho.max(), 0.0, 1 - 1 / len(residuals)))
    return (1 + rho) / (1 - rho)


def _marginal(F: np.ndarray) -> np.ndarray:
    """The parameters' information with the initial state marginalized out (Schur)."""
    ns = _N_STATE
    Fxx, Fxp, Fpp = F[:ns, :ns], F[:ns, ns:], F[ns:, ns:]
    return Fpp - Fxp.T @ np.linalg.solve(Fxx + 1e-12 * np.trace(Fxx) * np.eye(ns), Fxp)


def _covariance(info: np.ndarray, scales: np.ndarray, keep: list[int]) -> tuple[np.ndarray,
                                                                                float]:
    """Covariance of the kept parameters (relative to their scales) and the condition
    number of their scaled information."""
    sub = info[np.ix_(keep, keep)] * np.outer(scales[keep], scales[keep])
    eig = np.linalg.eigvalsh(sub)
    cond = float(eig[-1] / max(eig[0], eig[-1] * 1e-300)) if eig[-1] > 0 else math.inf
    reg = sub + np.eye(len(keep)) * max(eig[-1], 1e-300) * 1e-14
    return np.linalg.inv(reg), cond


def identify(log: RobotLog, scenario: Scenario, *, estimate: tuple[str, ...] = ESTIMATED,
             samples: int = SHOOTING_SAMPLES) -> Identification:
    """Identify :data:`PARAMS` from a validated log (:func:`dcl_sym.sim.robot_log.validate`).

    Parameters
    ----------
    log : RobotLog
        The log, n samples (counts as ``sensors.encoder_ticks`` per revolution).
    scenario : Scenario
        The prior (:func:`prior`), the half track R, the sensors' noise and ticks.
    estimate : tuple of str
        The parameters to estimate (the others stay at the prior).
    samples : int
        Samples per shooting interval.

    Returns
    -------
    Identification
        Estimates with 95 % intervals, or said not identifiable (module docstring).
    """
    unknown = [n for n in estimate if n not in PARAMS]
    if unknown:
        raise LogError(f"cannot estimate {', '.join(unknown)}: the parameters are "
                       f"{', '.join(PARAMS)}")
    dt = float(np.median(np.diff(log.t)))
    start = prior(scenario, lag=2 * dt if "lag" in estimate else 0.0)
    scales = parameter_scales(start)
    problem = _Problem(log, scenario, samples)
    nodes0 = problem.node_guess(scenario.robot.R, scenario.robot.r)
    free = list(estimate)
    fixed: list[str] = []
    reasons: dict[str, str] = {}
    values, nodes, iters = start, nodes0, 0
    while True:  # each round sets aside at least one parameter, or ends
        fitted = [n for n in free if n not in fixed]
        p, nodes, more = problem.fit(values, fitted, nodes, scales)
        iters += more
        keep, _, cond, hw = _identifiable(problem, p, nodes, scales, fitted, reasons)
        newly = [n for n in fitted if PARAMS.index(n) not in keep]
        if not newly:
            break
        fixed += newly
        values = {n: start[n] if n in fixed else float(p[i]) for i, n in enumerate(PARAMS)}
    _, _, rms = problem.fisher(p, nodes)
    for name in PARAMS:
        if name not in free:
            reasons.setdefault(name, "not estimated")
        elif name in fixed:
            reasons[name] += "; kept at the scenario's value"
    return Identification(_estimates(p, keep, hw), tuple(float(v) for v in rms), cond, iters,
                          reasons)


def _identifiable(problem: _Problem, p: np.ndarray, nodes: np.ndarray, scales: np.ndarray,
                  free: list[str], reasons: dict[str, str], scatter: bool = True):
    """Set aside, worst first, the parameters the log cannot determine; returns the
    kept indices, their covariance, condition and 95 % half-widths (in units).  With
    ``scatter`` the information is scaled by the residuals' own scatter s^2; without,
    the noise model alone judges (a planned log has no residuals)."""
    F, ssr, _ = problem.fisher(p, nodes)
    info = _marginal(F)
    keep = [PARAMS.index(n) for n in free]
    s2 = ssr / max(1, problem.n_residuals - len(keep) - _N_STATE) if scatter else 1.0
    while keep:
        cov, cond = _covariance(info, scales, keep)
        rel = 1.96 * np.sqrt(np.maximum(np.diag(cov), 0) * s2)
        worst = int(np.argmax(rel))
        if rel[worst] <= IDENTIFIABLE_SHARE:
            return keep, cov, cond, rel * scales[keep]
        name = PARAMS[keep[worst]]
        reasons[name] = (f"95 % half-width {rel[worst]:.3g} of its scale "
                         f"{scales[keep[worst]]:.3g} {UNITS[name]}")
        keep.pop(worst)
    return [], np.zeros((0, 0)), math.nan, np.zeros(0)


def _estimates(p: np.ndarray, keep: list[int], half: np.ndarray) -> dict[str, Estimate]:
    return {name: Estimate(name, float(p[i]), (float(p[i] - half[keep.index(i)]),
                                               float(p[i] + half[keep.index(i)]))
                           if i in keep else None, UNITS[name])
            for i, name in enumerate(PARAMS)}


def excitation_plan(scenario: Scenario, *, duration: float = 20.0, rate: float = 1000.0,
                    area: float = 2.0, period: float = 4.0) -> np.ndarray:
    """A torque plan [t, tau_l, tau_r] that keeps the scenario's robot (its model) inside
    a square of side ``area`` [m] centred on its start and excites every parameter.

    The planned motion: v = V_j sin(2 pi t / period) and omega = W_j sin(4 pi t / period)
    over period j, with amplitudes (V_j, W_j) cycling through four levels (so viscous
    and Coulomb friction separate) and a small square wave of period / 8 on top (the
    lag); with omega at twice v's frequency, each period's path closes (v cos theta and
    v sin theta have no mean), so the robot returns to its start each period.  V is the
    largest that keeps the path within 80 % of the area's half side, W 2 V / (2 R).  The
    torque is the model's inverse dynamics (eq. (4)), saturated to ``tau_max``.

    Parameters
    ----------
    scenario : Scenario
        The robot model ([robot], [plant] I_w) and the torque limit.
    duration, rate, area, period : float
        The plan's length [s], its sample rate [Hz], the square's side [m] and the
        period of the motion [s] (duration a whole number of periods, rounded up).

    Returns
    -------
    (n, 3) array
        Rows [t, tau_l, tau_r] [s, N m, N m].
    """
    for name, value in (("duration", duration), ("rate", rate), ("area", area),
                        ("period", period)):
        if not (math.isfinite(value) and value > 0):
            raise LogError(f"`--{name}` must be > 0, got {value}")
    robot = scenario.robot
    periods = max(1, math.ceil(duration / period - 1e-9))
    t = np.arange(round(periods * period * rate) + 1) / rate
    levels = np.array([[1.0, 1.0], [0.5, 1.0], [1.0, 0.4], [0.3, 0.3]])
    amp = levels[(t // period).astype(int) % len(levels)]
    w1 = 2 * math.pi / period

    def motion(V: float):
        W = 2 * V / (2 * robot.R)
        v = V * amp[:, 0] * np.sin(w1 * t)
        omega = W * amp[:, 1] * np.sin(2 * w1 * t)
        theta = np.concatenate([[0], np.cumsum((omega[1:] + omega[:-1]) / 2 / rate)])
        x = np.concatenate([[0], np.cumsum(v[:-1] * np.cos(theta[:-1]) / rate)])
        y = np.concatenate([[0], np.cumsum(v[:-1] * np.sin(theta[:-1]) / rate)])
        return v, omega, max(np.abs(x).max(), np.abs(y).max())

    V_lo, V_hi = 0.0, 5.0
    for _ in range(40):  # bisection on the speed: the path inside 80 % of the half side
        V = (V_lo + V_hi) / 2
        V_lo, V_hi = (V, V_hi) if motion(V)[2] <= 0.4 * area else (V_lo, V)
    v, omega, _ = motion(V_lo)
    nu = np.column_stack([v, omega])
    nu_dot = np.gradient(nu, t, axis=0)
    square = 0.1 * np.sign(np.sin(8 * w1 * t))
    tau = _inverse_dynamics(scenario, nu, nu_dot)
    tau = tau * (1 + square[:, None])
    tau = np.clip(tau, -np.asarray(scenario.tau_max), np.asarray(scenario.tau_max))
    return np.column_stack([t, tau])


def _inverse_dynamics(scenario: Scenario, nu: np.ndarray, nu_dot: np.ndarray) -> np.ndarray:
    """tau = M_bar nu_dot + V_bar nu of eq. (4) for the scenario's robot, row by row."""
    robot = scenario.robot
    M_bar = model.reduced_inertia(model.BODY_FRAME, scenario.physics.I_w)
    V_bar = model.reduced_coriolis(model.BODY_FRAME, sym.nu, scenario.physics.I_w)
    tau = M_bar @ sym.nu_c_dot + V_bar @ sym.nu
    values = [robot.m, robot.I, robot.R, robot.r, robot.d]
    fun = ca.Function("inverse_dynamics", [sym.nu, sym.nu_c_dot, ca.vertcat(
        sym.m, sym.I, sym.R, sym.r, sym.d)], [tau])
    return np.asarray(fun.map(len(nu))(nu.T, nu_dot.T, ca.repmat(ca.DM(values), 1,
                                                                  len(nu)))).T


def plan_identifiability(scenario: Scenario, plan: np.ndarray) -> Identification:
    """What a log of ``plan`` on the scenario's own model would identify: the plan run
    through the identification's model at the prior (:func:`prior`, a 10 ms lag), the
    sensors of the scenario, no noise drawn (the intervals scale with the noise model
    through the weights)."""
    start = prior(scenario, lag=0.01)
    p = np.array([start[k] for k in PARAMS])
    n = len(plan)
    steps = _step_function(scenario.robot.R).mapaccum("plan_steps", n - 1)
    X, Y = steps(np.zeros(_N_STATE), plan[:-1, 1:3].T, np.diff(plan[:, 0])[None, :],
                 ca.repmat(ca.DM(p), 1, n - 1))
    X = np.hstack([np.zeros((_N_STATE, 1)), np.asarray(X)])
    outs = np.vstack([np.zeros((1, _N_OUT)), np.asarray(Y).T])
    ticks = scenario.sensors.encoder_ticks
    log = RobotLog(t=plan[:, 0], tau=plan[:, 1:3], counts=outs[:, 3:5] * ticks / (2 * math.pi),
                   pose=outs[:, 0:3])
    problem = _Problem(log, scenario, SHOOTING_SAMPLES)
    nodes = X[:, np.minimum(np.arange(problem.K + 1) * problem.samples, n - 1)]
    reasons: dict[str, str] = {}
    keep, _, cond, hw = _identifiable(problem, p, nodes, parameter_scales(start),
                                      list(PARAMS), reasons, scatter=False)
    return Identification(_estimates(p, keep, hw), (0.0,) * _N_OUT, cond, 0, reasons)


#: The parameters of ``[uncertainty]``: (its key, the estimate's name).
UNCERTAINTY_KEYS = (("m", "m"), ("I", "I"), ("d", "d"), ("r_left", "r_left"),
                    ("r_right", "r_right"), ("lag", "lag"))


def uncertainty(result: Identification) -> dict[str, list[float]]:
    """``[uncertainty]``: for each identified parameter of :data:`UNCERTAINTY_KEYS` with
    a nonzero estimate, its 95 % interval relative to the estimate, [low, high] with
    low <= 0 <= high (the plant set is estimate * (1 + [low, high]))."""
    table = {}
    for key, name in UNCERTAINTY_KEYS:
        e = result.estimates[name]
        if e.identified and abs(e.value) > 1e-12:
            low, high = sorted(((e.interval[0] - e.value) / e.value,
                                (e.interval[1] - e.value) / e.value))
            table[key] = [min(low, 0.0), max(high, 0.0)]
    return table


def identified_toml(scenario: Scenario, result: Identification) -> str:
    """The scenario with ``[robot]`` and ``[plant]`` set to the estimates (r the mean of
    the two radii: the scenario has one) and an ``[uncertainty]`` table
    (:func:`uncertainty`); the whole identification as comments."""
    values = result.values()
    data = scenario.as_toml_dict()
    robot = {"m": values["m"], "I": values["I"], "R": scenario.robot.R,
             "r": (values["r_left"] + values["r_right"]) / 2, "d": values["d"]}
    data["robot"] = dict(robot)
    data["plant"] = {**data["plant"], **robot, "I_w": values["I_w"]}
    data["uncertainty"] = uncertainty(result)
    head = ["# identified by `dcl-sym identify` (docs/guide/identify.md): 95 % intervals;",
            "# [uncertainty] is each interval relative to its estimate, [low, high]",
            *("# " + line for line in result.summary().splitlines())]
    return "\n".join(head) + "\n\n" + _toml(data)


def _toml(data: dict, prefix: str = "") -> str:
    """A TOML document of nested dicts of numbers, strings and lists (inf as inf)."""
    scalars = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    text = (f"[{prefix}]\n" if prefix and scalars else "") + "".join(s + "\n" for s in scalars)
    for k, v in data.items():
        if isinstance(v, dict):
            text += ("\n" if text else "") + _toml(v, f"{prefix}.{k}" if prefix else k)
    return text


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'

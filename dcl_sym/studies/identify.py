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

**Speed.** A Gauss-Newton fit needs only the residuals' first derivatives.  One sample
with its forward sensitivities (:func:`_sample_function`, by CasADi's AD, its
subexpressions shared) is compiled to C once per machine and evaluated for all the
intervals at once (``Function.map``), sample by sample; the residuals' sparse Jacobian
J, the continuity constraints' and the Hessian J' J are assembled from its blocks, and
IPOPT is given them, so that nothing is differentiated twice (a 20 s log at 1 kHz:
``benchmarks/identify.py``, docs/guide/identify.md).  The model is evaluated at the
body-frame posture, where M_bar and V_bar are what they are at every posture
(:data:`dcl_sym.core.model.BODY_FRAME`).

**Intervals and identifiability.** At the optimum the residuals' Jacobian with respect
to the initial state and the parameters (chained through the intervals) gives the
Fisher information F.  A model that misses some of the physics leaves residuals
correlated in time, and the white F^-1 then overstates what the log says: the
covariance is the sandwich F^-1 M F^-1, M the long-run (HAC) covariance of the scores
J_t' r_t (:func:`_long_run`: Newey-West weights, Andrews' bandwidth), or the white
F^-1 s^2 (s^2 = SSR / (n - p)) where that is larger; the initial state is marginalized
out, and each parameter gets a 95 % interval (1.96 standard deviations).  A parameter
whose 95 % half-width exceeds :data:`IDENTIFIABLE_SHARE` of its scale
(:func:`parameter_scales`) cannot be determined by the log: the worst is set aside
(kept at the scenario's value, said so), the covariance recomputed without it, and so
on; then the rest are fitted again with those fixed. Wheel spin inertia is never
determinable from torques and motion (:data:`STRUCTURAL`, left out of the first fit)
alone: it enters only as m + 2 I_w / r^2 and I + 2 I_w R^2 / r^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.build import compile_library
from ..codegen.library import generated_library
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
#: The parameters the model can never separate from the others (module docstring),
#: left out of the first fit; their identifiability is judged all the same.
STRUCTURAL = ("I_w",)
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
#: The states the log measures: the posture and the wheel angles.
_OUTPUT_STATES = (0, 1, 2, 5, 6)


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


def _step_function() -> ca.Function:
    """One sample: (x[9], u[2], dt, p[11], R) -> (x_next[9], y_next[5]) by RK4 (R the
    half track [m])."""
    x = ca.SX.sym("x", _N_STATE)
    u = ca.SX.sym("u", 2)
    dt = ca.SX.sym("dt")
    p = ca.SX.sym("p", len(PARAMS))
    R = ca.SX.sym("R")
    P = dict(zip(PARAMS, ca.vertsplit(p), strict=True))
    radii = ca.vertcat(P["r_left"], P["r_right"])
    r_mean = (P["r_left"] + P["r_right"]) / 2
    values = {sym.m: P["m"], sym.I: P["I"], sym.d: P["d"], sym.R: R, sym.r: r_mean}
    nu, tau, tau_d = sym.nu, sym.tau, sym.tau_d
    # at the body-frame posture: M_bar and V_bar do not depend on it (model.BODY_FRAME)
    accel = model.plant_acceleration(model.BODY_FRAME, nu, tau, tau_d, P["I_w"])
    accel = ca.substitute([accel], list(values), list(values.values()))[0]
    nu_dot_fun = ca.Function("nu_dot", [nu, tau, tau_d, p, R], [accel])
    a0 = x[7:9]

    def applied(t):  # the lagged torque at time t into the sample, exact
        return u + (a0 - u) * ca.exp(-t / (P["lag"] + 1e-9))

    def rhs(z, t):
        theta, v, omega = z[2], z[3], z[4]
        phi_dot = ca.vertcat(v - R * omega, v + R * omega) / radii
        friction = (ca.vertcat(P["b_left"], P["b_right"]) * phi_dot
                    + ca.vertcat(P["c_left"], P["c_right"]) * ca.tanh(phi_dot / COULOMB_SMOOTHING))
        scale = r_mean / radii  # the one-radius model given tau_i r / r_i
        nu_dot = nu_dot_fun(z[3:5], applied(t) * scale, friction * scale, p, R)
        return ca.vertcat(v * ca.cos(theta), v * ca.sin(theta), omega, nu_dot, phi_dot)

    z = x[0:7]
    k1 = rhs(z, 0)
    k2 = rhs(z + dt / 2 * k1, dt / 2)
    k3 = rhs(z + dt / 2 * k2, dt / 2)
    k4 = rhs(z + dt * k3, dt)
    z_next = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    x_next = ca.vertcat(z_next, applied(dt))
    y_next = ca.vertcat(z_next[0:3], z_next[5:7])
    return ca.Function("identify_step", [x, u, dt, p, R], [x_next, y_next],
                       ["x", "u", "dt", "p", "R"], ["x_next", "y_next"])


def _sample_function() -> ca.Function:
    """One sample with its forward sensitivities, what the fit chains over each shooting
    interval (the parameters scaled, p = w s):

    (x[9], S (9 x 20), u[2], dt, w[11], s[11], R, z[5], v[5]) ->
    (x_next[9], S_next (9 x 20), r[5], Jr (5 x 20)): S = d x / d (x0, w) the
    sensitivity to the interval's first state and the parameters, S_next the same of
    x_next, r = (y_next - z) v the outputs' residual against the measurement z weighted
    by v [1/unit], Jr = d r / d (x0, w); subexpressions shared (``casadi.cse``).
    """
    step = _step_function()
    ns, n_p = _N_STATE, len(PARAMS)
    x = ca.SX.sym("x", ns)
    S = ca.SX.sym("S", ns, ns + n_p)
    u = ca.SX.sym("u", 2)
    dt = ca.SX.sym("dt")
    w = ca.SX.sym("w", n_p)
    s = ca.SX.sym("s", n_p)
    R = ca.SX.sym("R")
    z = ca.SX.sym("z", _N_OUT)
    v = ca.SX.sym("v", _N_OUT)
    x_next, y = step(x, u, dt, w * s, R)
    S_next = ca.jacobian(x_next, x) @ S + ca.horzcat(ca.SX(ns, ns), ca.jacobian(x_next, w))
    Jr = ca.diag(v) @ S_next[list(_OUTPUT_STATES), :]
    return ca.Function("identify_sample", [x, S, u, dt, w, s, R, z, v],
                       ca.cse([x_next, S_next, (y - z) * v, Jr]),
                       ["x", "S", "u", "dt", "w", "s", "R", "z", "v"],
                       ["x_next", "S_next", "r", "Jr"])


@cache
def _compiled_sample(cache_dir: str) -> ca.Function:
    """:func:`_sample_function` compiled into ``cache_dir`` (once per machine) and loaded:
    the fit evaluates it for every sample of the log, many times."""
    fun = _sample_function()
    path = compile_library(generated_library("dcl_identify", [fun]), cache_dir)
    return ca.external(fun.name(), str(path))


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

    def __init__(self, log: RobotLog, scenario: Scenario, samples: int,
                 scales: np.ndarray, cache_dir: str | Path) -> None:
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
        self.scales, self.R = scales, scenario.robot.R
        self.sample = _compiled_sample(str(cache_dir)).map(K)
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

    def chain(self, nodes, w_p):
        """Every interval from its node (nodes (9, K+1), the scaled parameters w_p; MX or
        numbers), all intervals at once sample by sample: their ends x_end (9, K) and
        d x_end / d (node, w_p) (9, 20 K), and per sample j of an interval the weighted
        residuals (5, K) and their Jacobians (5, 20 K) with respect to (node, w_p)."""
        K, N, ns = self.K, self.samples, _N_STATE
        x = nodes[:, :-1]
        S = ca.DM(np.tile(np.eye(ns, ns + len(PARAMS)), (1, K)))
        meas = self.meas.reshape(K, N, _N_OUT)
        weights = self.weights.reshape(K, N, _N_OUT)
        residuals, jacobians = [], []
        for j in range(N):
            x, S, r, Jr = self.sample(x, S, self.U[:, j].T, self.DT[:, j][None, :], w_p,
                                      self.scales, self.R, meas[:, j].T, weights[:, j].T)
            residuals.append(r)
            jacobians.append(Jr)
        return x, S, residuals, jacobians

    def fit(self, start: dict[str, float], free: list[str], nodes0: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, int]:
        """IPOPT on the multiple-shooting problem; returns (p, nodes, iterations).

        The residuals' Jacobian is assembled, sparse, from each sample's (of
        :func:`_sample_function`), and the Hessian is its Gauss-Newton J' J (CasADi's
        system-identification examples do the same): nothing is differentiated twice."""
        K, N, ns, n_p = self.K, self.samples, _N_STATE, len(PARAMS)
        nz = ns + n_p
        nw = n_p + ns * (K + 1)
        w = ca.MX.sym("w", nw)
        w_p, node_vars = w[:n_p], ca.reshape(w[n_p:], ns, K + 1)
        x_end, Jx, residuals, jacobians = self.chain(node_vars, w_p)
        k, row, col = np.meshgrid(np.arange(K), np.arange(ns), np.arange(nz), indexing="ij")
        # the columns of (node k, w_p) in w
        where = np.where(col < ns, n_p + ns * k + col, col - ns)
        # continuity g = x_{k+1} - x_end_k: its Jacobian, -Jx and the identity
        g = ca.vec(node_vars[:, 1:] - x_end)
        rows = np.concatenate([(ns * k + row).ravel(), np.arange(ns * K)])
        cols = np.concatenate([where.ravel(), n_p + ns + np.arange(ns * K)])
        source = np.concatenate([((nz * k + col) * ns + row).ravel(), ns * nz * K
                                 + np.arange(ns * K)])
        jac_g = _sparse(ca.vertcat(-ca.vec(Jx), ca.DM.ones(ns * K)), rows, cols, source,
                        (ns * K, nw))
        # the residuals of sample j of interval k, output o: row (j K + k) 5 + o
        k, o, col = np.meshgrid(np.arange(K), np.arange(_N_OUT), np.arange(nz), indexing="ij")
        where = np.where(col < ns, n_p + ns * k + col, col - ns)
        block = _N_OUT * nz * K
        rows = np.concatenate([(_N_OUT * (j * K + k) + o).ravel() for j in range(N)])
        cols = np.tile(where.ravel(), N)
        source = np.concatenate([(j * block + (nz * k + col) * _N_OUT + o).ravel()
                                 for j in range(N)])
        J = _sparse(ca.vertcat(*map(ca.vec, jacobians)), rows, cols, source,
                    (_N_OUT * K * N, nw))
        r = ca.vertcat(*map(ca.vec, residuals))
        A, b = self._linear_residuals(start, nw)
        e = A @ w - b
        f = (ca.sumsqr(r) + ca.sumsqr(e)) / 2
        empty = ca.MX.sym("p", 0, 1)
        sigma, lam = ca.MX.sym("sigma"), ca.MX.sym("lam_g", g.numel())
        grad_f = ca.densify(J.T @ r + A.T @ e)  # (IPOPT takes it dense)
        # the gradient of the Lagrangian, which IPOPT's interface would otherwise
        # differentiate the compiled sample for (its multipliers at the solution)
        grad = ca.Function("nlp_grad", [w, empty, sigma, lam], [
            f, g, ca.densify(sigma * grad_f + jac_g.T @ lam), ca.MX(0, 1)],
            ["x", "p", "lam:f", "lam:g"], ["f", "g", "grad:gamma:x", "grad:gamma:p"])
        options = {
            "cache": {"nlp_grad": grad},
            "grad_f": ca.Function("nlp_grad_f", [w, empty], [f, grad_f],
                                  ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("nlp_jac_g", [w, empty], [g, jac_g], ["x", "p"],
                                 ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [w, empty, sigma, lam], [
                sigma * (ca.triu(J.T @ J) + ca.DM(ca.triu(A.T @ A)))],
                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
            "ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-8,
            "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 3,
            "ipopt.max_iter": MAX_ITERATIONS, "ipopt.sb": "yes"}
        solver = ca.nlpsol("identify", "ipopt", {"x": w, "f": f, "g": g}, options)
        scales = self.scales
        p0 = np.array([start[n] for n in PARAMS]) / scales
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
        sol_w = np.asarray(sol["x"]).ravel()
        p_opt = sol_w[:n_p] * scales
        nodes = sol_w[n_p:].reshape(ns, K + 1, order="F")
        return p_opt, nodes, int(stats["iter_count"])

    def _linear_residuals(self, start: dict[str, float], nw: int) -> tuple[ca.DM, ca.DM]:
        """The residuals linear in w = (w_p, nodes), A w - b: the first measurement, the
        prior (:data:`PRIOR_SCALES`) and, at every node, the applied torque near the
        command held before it (:data:`TORQUE_PRIOR`; without it they are free wherever
        the lag is short)."""
        K, ns, n_p = self.K, _N_STATE, len(PARAMS)
        p0 = np.array([start[n] for n in PARAMS]) / self.scales
        held = np.vstack([self.tau[:1], self.tau[np.minimum(
            np.arange(1, K + 1) * self.samples, len(self.t) - 1) - 1]])  # (K+1, 2)
        node_col = n_p + ns * np.arange(K + 1)[:, None] + np.array([7, 8])
        cols = np.concatenate([n_p + np.array(_OUTPUT_STATES), np.arange(n_p),
                               node_col.ravel()])
        vals = np.concatenate([self.w0, np.full(n_p, 1 / PRIOR_SCALES),
                               np.full(2 * (K + 1), 1 / TORQUE_PRIOR)])
        b = np.concatenate([self.meas0 * self.w0, p0 / PRIOR_SCALES,
                            held.ravel() / TORQUE_PRIOR])
        A = ca.DM.triplet(list(range(len(cols))), cols.tolist(), vals.tolist(), len(cols), nw)
        return A, ca.DM(b)

    def fisher(self, p: np.ndarray, nodes: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the optimum, of theta = [x0, p] (20): the Fisher information F = sum J_t'
        J_t, a factor G of the long-run covariance M = G' G of the scores J_t' r_t
        (:func:`_long_run`; M is F for white residuals of the noise model's own
        scatter), and the residuals' RMS per output [m, m, rad, rad, rad]; J_t the log's
        sample t's weighted residuals' Jacobian chained through the intervals from the
        initial state."""
        ns, n_p, N, K = _N_STATE, len(PARAMS), self.samples, self.K
        nz = ns + n_p
        _, Jx, residuals, jacobians = self.chain(ca.DM(nodes), ca.DM(p / self.scales))
        Jx = np.asarray(Jx)
        r = np.stack([np.asarray(v) for v in residuals], axis=1)  # (5, N, K)
        Jr = np.stack([np.asarray(v).reshape(_N_OUT, K, nz) for v in jacobians],
                      axis=1)  # (5, N, K, 20)
        select = np.zeros((_N_OUT, ns))
        select[range(_N_OUT), list(_OUTPUT_STATES)] = 1
        T = np.eye(nz)  # d [node k, w_p] / d [x0, w_p]
        J0 = np.hstack([self.w0[:, None] * select, np.zeros((_N_OUT, n_p))])
        r0 = (select @ nodes[:, 0] - self.meas0) * self.w0
        rows, res = [J0], [r0]
        for k in range(K):
            rows.append((Jr[:, :, k] @ T).transpose(1, 0, 2).reshape(N * _N_OUT, nz))
            res.append(r[:, :, k].T.ravel())
            T = np.vstack([Jx[:, k * nz:(k + 1) * nz] @ T, T[ns:]])
        n = len(self.t)
        J = np.vstack(rows)[:n * _N_OUT]  # sample-major, without the padding
        res = np.concatenate(res)[:n * _N_OUT]
        unscale = np.concatenate([np.ones(ns), 1 / self.scales])
        J = J * unscale
        scores = (J * res[:, None]).reshape(n, _N_OUT, nz).sum(axis=1)
        rms = np.sqrt((res.reshape(n, _N_OUT)**2).mean(axis=0)) / self.w0
        return J.T @ J, _long_run(scores), rms


def _sparse(values: ca.MX, rows: np.ndarray, cols: np.ndarray, source: np.ndarray,
            shape: tuple[int, int]) -> ca.MX:
    """The sparse matrix of ``shape`` whose entry (rows[i], cols[i]) is the entry
    source[i] of the column ``values`` (each position once)."""
    order = np.lexsort((rows, cols))
    colind = np.searchsorted(cols[order], np.arange(shape[1] + 1))
    sparsity = ca.Sparsity(shape[0], shape[1], colind.tolist(), rows[order].tolist())
    return ca.sparsity_cast(values[source[order].tolist()], sparsity)


def _long_run(scores: np.ndarray) -> np.ndarray:
    """A factor G (G' G = M) of the long-run covariance M, the sum over lags l of sum_t
    g_t g_{t-l}' of the score series (n, 20), by Newey and West's Bartlett weights
    1 - |l| / (L + 1), the bandwidth L by
    Andrews' (1991) AR(1) plug-in rule 1.1447 (alpha n)^(1/3) (at most n / 2): a model
    that misses some of the physics leaves residuals correlated in time, and the white
    information F then overstates what the log says (the intervals, from F^-1 M F^-1,
    widen by as much).  For white scores L is about 0 and M is sum_t g_t g_t'."""
    n = len(scores)
    a, b = scores[:-1], scores[1:]
    var = (scores**2).sum(axis=0)
    rho = np.clip((a * b).sum(axis=0) / np.maximum(var, 1e-300), -0.99, 0.99)
    s4 = (var / n) ** 2
    alpha = (np.sum(4 * rho**2 * s4 / ((1 - rho) ** 6 * (1 + rho) ** 2))
             / max(np.sum(s4 / (1 - rho) ** 4), 1e-300))
    L = int(min(n // 2, 1.1447 * (alpha * n) ** (1 / 3)))
    # with H the sums of L + 1 consecutive scores (the series padded with zeros),
    # H' H = sum_{|l| <= L} (L + 1 - |l|) sum_t g_t g_{t+l}': Bartlett's sum, in O(n)
    sums = np.cumsum(np.vstack([np.zeros((1, scores.shape[1])), scores,
                                np.zeros((L, scores.shape[1]))]), axis=0)
    H = np.vstack([sums[1:L + 1], sums[L + 1:] - sums[:-(L + 1)]])
    return H / math.sqrt(L + 1)


def _marginal(F: np.ndarray) -> np.ndarray:
    """The parameters' information with the initial state marginalized out (Schur)."""
    ns = _N_STATE
    Fxx, Fxp, Fpp = F[:ns, :ns], F[:ns, ns:], F[ns:, ns:]
    return Fpp - Fxp.T @ np.linalg.solve(Fxx + 1e-12 * np.trace(Fxx) * np.eye(ns), Fxp)


def _covariance(F: np.ndarray, G: np.ndarray | None, scales: np.ndarray, keep: list[int]
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """Of the initial state and the kept parameters (relative to their scales), the
    parameters' block (the initial state marginalized out) of the white covariance
    F^-1 and of the sandwich F^-1 M F^-1 (M = G' G, the scores' long-run covariance;
    F^-1 again for G None), and the condition number of their scaled information."""
    ns = _N_STATE
    idx = [*range(ns), *(ns + i for i in keep)]
    D = np.concatenate([np.ones(ns), scales[keep]])
    Fs = F[np.ix_(idx, idx)] * np.outer(D, D)
    eig = np.linalg.eigvalsh(_marginal(Fs))
    cond = float(eig[-1] / max(eig[0], eig[-1] * 1e-300)) if eig[-1] > 0 else math.inf
    # the initial state's components the log says nothing of (the applied torque without
    # lag) are left out, and the rest regularized at the precision's edge
    seen = np.diag(Fs) > 1e-12 * np.diag(Fs).max()
    seen[ns:] = True
    lam, V = np.linalg.eigh(Fs[np.ix_(seen, seen)])
    Fi = (V / np.maximum(lam, lam[-1] * 1e-14)) @ V.T
    m = len(keep)
    white = Fi[-m:, -m:]
    if G is None:
        return white, white, cond
    B = (G[:, idx] * D)[:, seen] @ Fi
    return white, (B.T @ B)[-m:, -m:], cond


def identify(log: RobotLog, scenario: Scenario, *, estimate: tuple[str, ...] = ESTIMATED,
             samples: int = SHOOTING_SAMPLES,
             cache_dir: str | Path = "build/cache") -> Identification:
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
    cache_dir : str or Path
        Where the model's sample with its sensitivities (:func:`_sample_function`) is
        compiled, once per machine.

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
    problem = _Problem(log, scenario, samples, scales, cache_dir)
    nodes0 = problem.node_guess(scenario.robot.R, scenario.robot.r)
    free = list(estimate)
    # the first fit leaves out what the model can never separate (it would leave the
    # fit's Hessian singular); the identifiability is judged of every parameter asked
    judged, fitted = free, [n for n in free if n not in STRUCTURAL]
    reasons: dict[str, str] = {}
    values, nodes, iters = start, nodes0, 0
    while True:  # each round sets aside at least one parameter, or ends
        p, nodes, more = problem.fit(values, fitted, nodes)
        iters += more
        keep, _, cond, hw = _identifiable(problem, p, nodes, scales, judged, reasons)
        kept = [PARAMS[i] for i in keep]
        if sorted(kept) == sorted(fitted):
            break
        judged = fitted = kept
        values = {n: float(p[i]) if n in kept else start[n] for i, n in enumerate(PARAMS)}
    _, _, rms = problem.fisher(p, nodes)
    for name in PARAMS:
        if name not in free:
            reasons.setdefault(name, "not estimated")
        elif name not in kept:
            reasons[name] += "; kept at the scenario's value"
    return Identification(_estimates(p, keep, hw), tuple(float(v) for v in rms), cond, iters,
                          reasons)


def _identifiable(problem: _Problem, p: np.ndarray, nodes: np.ndarray, scales: np.ndarray,
                  free: list[str], reasons: dict[str, str], scatter: bool = True):
    """Set aside, worst first, the parameters the log cannot determine; returns the
    kept indices, their covariance, condition and 95 % half-widths (in units).  With
    ``scatter`` the residuals' own scatter and correlation judge (:func:`_covariance`);
    without, the noise model alone (a planned log has no residuals)."""
    F, G, rms = problem.fisher(p, nodes)
    keep = [PARAMS.index(n) for n in free]
    ssr = len(problem.t) * float(np.sum((rms * problem.w0) ** 2))
    while keep:
        white, cov, cond = _covariance(F, G if scatter else None, scales, keep)
        # the white variance scaled by the scatter s^2 = SSR / (n - p), or the
        # sandwich's, whichever is larger: the sandwich alone would take a direction
        # the log says nothing of (its scores vanish there too) for a certain one
        s2 = ssr / max(1, problem.n_residuals - len(keep) - _N_STATE) if scatter else 1.0
        rel = 1.96 * np.sqrt(np.maximum(np.maximum(np.diag(white) * s2, np.diag(cov)), 0))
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


def plan_identifiability(scenario: Scenario, plan: np.ndarray, *,
                         cache_dir: str | Path = "build/cache") -> Identification:
    """What a log of ``plan`` on the scenario's own model would identify: the plan run
    through the identification's model at the prior (:func:`prior`, a 10 ms lag), the
    sensors of the scenario, no noise drawn (the intervals scale with the noise model
    through the weights); ``cache_dir`` holds the compiled model (:func:`identify`)."""
    start = prior(scenario, lag=0.01)
    p = np.array([start[k] for k in PARAMS])
    n = len(plan)
    steps = _step_function().mapaccum("plan_steps", n - 1)
    X, Y = steps(np.zeros(_N_STATE), plan[:-1, 1:3].T, np.diff(plan[:, 0])[None, :],
                 ca.repmat(ca.DM(p), 1, n - 1), scenario.robot.R)
    X = np.hstack([np.zeros((_N_STATE, 1)), np.asarray(X)])
    outs = np.vstack([np.zeros((1, _N_OUT)), np.asarray(Y).T])
    ticks = scenario.sensors.encoder_ticks
    log = RobotLog(t=plan[:, 0], tau=plan[:, 1:3], counts=outs[:, 3:5] * ticks / (2 * math.pi),
                   pose=outs[:, 0:3])
    scales = parameter_scales(start)
    problem = _Problem(log, scenario, SHOOTING_SAMPLES, scales, cache_dir)
    nodes = X[:, np.minimum(np.arange(problem.K + 1) * problem.samples, n - 1)]
    reasons: dict[str, str] = {}
    keep, _, cond, hw = _identifiable(problem, p, nodes, scales, list(PARAMS), reasons,
                                      scatter=False)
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
    """The scenario with ``[robot]`` and ``[plant]`` set to the estimates, each wheel's
    radius as ``r_left``, ``r_right`` (r their mean) and an identified lag as
    ``[actuators] lag`` (both for a sampled controller, ``simulation.controller_rate``
    > 0, the only one they can be simulated with; otherwise r alone, the mean, and the
    lag left out, said in a comment), and an ``[uncertainty]`` table
    (:func:`uncertainty`); the whole identification as comments."""
    values = result.values()
    data = scenario.as_toml_dict()
    sampled = data["simulation"].get("controller_rate", 0) > 0
    robot = {"m": values["m"], "I": values["I"], "R": scenario.robot.R,
             "r": (values["r_left"] + values["r_right"]) / 2, "d": values["d"]}
    if sampled:
        robot.update(r_left=values["r_left"], r_right=values["r_right"])
    data["robot"] = dict(robot)
    data["plant"] = {**data["plant"], **robot, "I_w": values["I_w"]}
    lag = result.estimates["lag"]
    if sampled and lag.identified:
        data["actuators"] = {**data["actuators"], "lag": lag.value}
    data["uncertainty"] = uncertainty(result)
    head = ["# identified by `dcl-sym identify` (docs/guide/identify.md): 95 % intervals;",
            "# [uncertainty] is each interval relative to its estimate, [low, high]",
            *("# " + line for line in result.summary().splitlines())]
    if not sampled:
        head.append("# the wheels' radii are written as their mean r and the lag left out: "
                    "they need a sampled controller (simulation.controller_rate > 0)")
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

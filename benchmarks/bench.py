"""`make bench`: speed and accuracy of the paper scenario, by six implementations.

- adaptive: the compiled stepping loop, Dormand-Prince 5(4) (dcl_sym.sim.simulator, default);
- rk4: the same loop, fixed-step RK4;
- cvodes, cvodes_jit: CasADi's own ``integrator("cvodes")`` on the same symbolic
  right-hand side, evaluated by CasADi's virtual machine, or compiled (``jit``, gcc);
- scipy: scipy.integrate.solve_ivp (RK45) on a NumPy right-hand side emitted from the
  same function (numpy_baseline.py);
- numpy: plain Python/NumPy RK4 on that right-hand side, on the rk4 grid.

Every method integrates the same horizon with one integration per constant-disturbance
segment and delivers the state at the same output times (t = k 0.01 s, 1,257 of them,
plus the switches); accuracy is max |posture - reference| over those times against
CVODES at 1e-12.  Each method runs at its loosest tolerance (or largest step) that
reaches a max posture error <= 1e-6, so every ratio is at matched accuracy.  Times are
medians of several runs, all measured in this one run of the bench.  The C harness
timing.c gives ns per controller-step call and per system evaluation without Python.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
from numpy_baseline import compile_python
from numpy_baseline import simulate as numpy_simulate
from scipy.integrate import solve_ivp

from dcl_sym.controllers.closed_loop import closed_loop_rhs, state_names
from dcl_sym.core.reference import REFERENCES
from dcl_sym.core.tracking import error_transform
from dcl_sym.fileio import atomic_write_text
from dcl_sym.sim.limits import scenario_params
from dcl_sym.sim.reference_run import reference_run
from dcl_sym.sim.scenario_toml import paper_scenario
from dcl_sym.sim.simulator import Simulator, initial_state
from dcl_sym.sim.timeline import record_times, segments
from dcl_sym.studies.sweep import parse_variation, run_sweep

TARGET = 1e-6
TOLERANCES = (1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
STEPS = (1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5)
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: Targets of the issue: ratios at matched accuracy, and the 1,000-run sweep.
TARGETS = {"speedup_vs_cvodes_jit": 5.0, "speedup_vs_scipy": 150.0, "sweep_1000_s": 4.0}


def timed(fn, runs):
    times, out = [], None
    for _ in range(runs):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def loosest(name, make, settings, accuracy):
    """The first setting (loosest first) whose run meets the target, and the run."""
    for setting in settings:
        run = make(setting)
        err = accuracy(run())
        print(f"  {name} {setting:g}: max posture error {err:.2e}", flush=True)
        if err <= TARGET:
            return setting, run, err
    raise SystemExit(f"{name}: no setting reached the accuracy target {TARGET:g}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="build/bench.json")
    parser.add_argument("--runs", type=int, default=9, help="runs of the fast methods")
    parser.add_argument("--slow-runs", type=int, default=3, help="runs of the slow methods")
    args = parser.parse_args()

    base = replace(paper_scenario(), record_dt=0.01)
    times = record_times(base)
    sim = Simulator()
    reference = reference_run(base, times)
    path = REFERENCES[base.reference].path
    ts = ca.SX.sym("t")
    path_xy = np.array(ca.Function("p", [ts], [path(ts)]).map(len(times))(times)).T
    q, q_r = ca.SX.sym("q", 3), ca.SX.sym("q_r", 3)
    posture_error = ca.Function("q_e", [q, q_r], [error_transform(q, q_r)])

    def accuracy(X, which=slice(None)):
        """max posture error along the output times (or those of ``which``), in the error
        frame of the reference posture (q_e of the run minus q_e of the reference run)."""
        q_r = np.column_stack([path_xy, reference[:, 9]])[which]

        def q_e(Q):
            return np.array(posture_error.map(len(q_r))(Q[:, 0:3].T, q_r.T)).T

        return float(np.max(np.abs(q_e(X) - q_e(reference[which]))))

    def state(result):
        return np.column_stack([result.q, result.nu, result.xc, result.q_r[:, 2]])

    rows, settings = {}, {}

    # --- the compiled loop: adaptive, then RK4 --------------------------------------
    def adaptive(tol):
        scenario = replace(base, rtol=tol, atol=tol)
        return lambda: state(sim.run(scenario))

    tol, run, _ = loosest("adaptive, tol", adaptive, TOLERANCES, accuracy)
    settings["adaptive_tol"] = tol
    adaptive_run = sim.run(replace(base, rtol=tol, atol=tol))
    loop = sim.integrator(f"dcl_sys_{base.reference}_{base.controller}", 2)
    p, p_plant = scenario_params(base)
    breaks, tau_d = segments(base, 0.0, base.T)
    counted = loop.run(initial_state(base), breaks, tau_d, {3: p, 4: p_plant}, rtol=tol,
                       atol=tol, h_max=base.h_max, t_rec=times)
    t_adaptive, X = timed(run, args.runs)
    rows["adaptive"] = (t_adaptive, accuracy(X), args.runs)
    settings.update(adaptive_steps=adaptive_run.steps, adaptive_evaluations=counted.evaluations)

    def rk4(h):
        scenario = replace(base, method="rk4", h=h)
        return lambda: state(sim.run(scenario))

    h, run, _ = loosest("rk4, h", rk4, STEPS, accuracy)
    settings["rk4_h"] = h
    t_rk4, X = timed(run, args.runs)
    rows["rk4"] = (t_rk4, accuracy(X), args.runs)

    # --- CVODES on the symbolic right-hand side, VM and jit -------------------------
    rhs = closed_loop_rhs(REFERENCES[base.reference], base.descriptor)
    t = ca.SX.sym("t")
    n_x, n_p = len(state_names(base.descriptor)), rhs.size1_in(3)
    Xs = ca.SX.sym("X", n_x)
    P = ca.SX.sym("P", 2 + rhs.size1_in(3) + rhs.size1_in(4))
    ode = rhs(t, Xs, P[0:2], P[2:2 + n_p], P[2 + n_p:])
    X0 = initial_state(base)

    def cvodes(jit):
        def make(tol):
            opts = {"abstol": tol, "reltol": tol, "max_num_steps": 10**7}
            if jit:
                opts.update({"jit": True, "compiler": "shell",
                             "jit_options": {"flags": ["-O2"], "verbose": False}})
            parts = []
            for (a, b), u in zip(zip(breaks[:-1], breaks[1:], strict=True), tau_d,
                                 strict=True):
                inside = np.flatnonzero((times > a) & (times <= b))
                grid = list(times[inside])
                integrator = ca.integrator("c", "cvodes", {"x": Xs, "t": t, "p": P,
                                                           "ode": ode}, a, grid, opts)
                parts.append((integrator, inside, np.concatenate([u, p, p_plant])))

            def go():
                out = np.empty((len(times), n_x))
                out[0] = x = X0
                for integrator, inside, par in parts:
                    sol = np.array(integrator(x0=x, p=par)["xf"]).T
                    out[inside] = sol
                    x = sol[-1]
                return out
            return go
        return make

    # jit writes its sources and libraries into the working folder: a scratch folder
    # that outlives the integrators (their files are removed when they are)
    jit_folder = ROOT / "build" / "bench_jit"
    jit_folder.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    os.chdir(jit_folder)
    try:
        for name, jit in (("cvodes", False), ("cvodes_jit", True)):
            tol, run, _ = loosest(f"{name}, tol", cvodes(jit), TOLERANCES, accuracy)
            settings[f"{name}_tol"] = tol
            elapsed, X = timed(run, args.runs)
            rows[name] = (elapsed, accuracy(X), args.runs)
    finally:
        os.chdir(cwd)

    # --- solve_ivp and NumPy on a NumPy right-hand side -----------------------------
    rhs_py = compile_python(rhs)

    def scipy(tol):
        def go():
            out = np.empty((len(times), n_x))
            out[0] = x = X0
            for (a, b), u in zip(zip(breaks[:-1], breaks[1:], strict=True), tau_d,
                                 strict=True):
                inside = np.flatnonzero((times > a) & (times <= b))
                sol = solve_ivp(lambda tt, y, u=u: rhs_py(tt, y, u, p, p_plant)[0], (a, b),
                                x, method="RK45", t_eval=times[inside], rtol=tol, atol=tol)
                out[inside] = sol.y.T
                x = sol.y[:, -1]
            return out
        return go

    tol, run, _ = loosest("solve_ivp RK45, tol", scipy, TOLERANCES, accuracy)
    settings["scipy_tol"] = tol
    elapsed, X = timed(run, args.slow_runs)
    rows["scipy"] = (elapsed, accuracy(X), args.slow_runs)

    rk4_solution = sim.run(replace(base, method="rk4", h=settings["rk4_h"])).solution
    grid = rk4_solution.t
    midpoints = (grid[:-1] + grid[1:]) / 2
    tau_grid = np.column_stack([base.left.at(midpoints), base.right.at(midpoints)])
    # its accuracy at the output times that are on the RK4 grid (every switch, and the
    # multiples of 0.01 s in the segments whose steps divide them)
    shared = np.isin(np.round(times, 9), np.round(grid, 9))
    on_grid = np.searchsorted(np.round(grid, 9), np.round(times[shared], 9))

    def numpy_run():
        return numpy_simulate(rhs_py, grid, X0, tau_grid, p, p_plant)

    elapsed, X = timed(numpy_run, args.slow_runs)
    rows["numpy"] = (elapsed, accuracy(X[on_grid], shared), args.slow_runs)

    # --- the 1,000-run paper sweep on 2 workers --------------------------------------
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        _, sweep_rows = run_sweep(paper_scenario(), [parse_variation("gains.k4=1:8"),
                                                     parse_variation("gains.mu=100:5000")],
                                  Path(tmp, "sweep"), samples=1000, workers=2,
                                  progress=False)
        sweep_s = time.perf_counter() - start
    sweep_steps = sum(r["steps"] for r in sweep_rows)
    print(f"  sweep of {len(sweep_rows)} runs on 2 workers: {sweep_s:.2f} s", flush=True)

    # --- C harness: ns per controller call and per system evaluation -----------------
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp, "timing")
        subprocess.run(["gcc", "-std=c99", "-O2", "-fno-math-errno",
                        f"-I{ROOT / 'generated'}", str(HERE / "timing.c"),
                        str(ROOT / "generated" / "dcl_paper.c"), "-lm", "-o", str(exe)],
                       check=True)
        ns_controller, ns_eval_c = map(float, subprocess.run(
            [str(exe)], capture_output=True, text=True, check=True).stdout.split())

    report = {
        "scenario": "paper (figure-eight, T = 4 pi s, step disturbances), 1,257 output "
                    "times plus the switches",
        "accuracy_target": TARGET,
        **settings,
        **{f"{name}_s": elapsed for name, (elapsed, _, _) in rows.items()},
        **{f"{name}_max_posture_error": e for name, (_, e, _) in rows.items()},
        **{f"{name}_runs": n for name, (_, _, n) in rows.items()},
        "speedup_vs_cvodes": rows["cvodes"][0] / rows["adaptive"][0],
        "speedup_vs_cvodes_jit": rows["cvodes_jit"][0] / rows["adaptive"][0],
        "speedup_vs_scipy": rows["scipy"][0] / rows["adaptive"][0],
        "speedup_vs_numpy": rows["numpy"][0] / rows["adaptive"][0],
        "speedup_adaptive_vs_rk4": rows["rk4"][0] / rows["adaptive"][0],
        "ns_per_rhs_eval": rows["adaptive"][0] / settings["adaptive_evaluations"] * 1e9,
        "ns_per_rhs_eval_c": ns_eval_c,
        "ns_per_controller_call": ns_controller,
        "sweep_1000_s": sweep_s,
        "sweep_1000_steps": sweep_steps,
        "sweep_steps_per_s": sweep_steps / sweep_s,
    }
    report["targets"] = {key: {"target": target, "measured": report[key],
                               "met": report[key] <= target if key.endswith("_s")
                               else report[key] >= target}
                         for key, target in TARGETS.items()}
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")

    print(f"\npaper scenario, accuracy vs CVODES 1e-12 (target {TARGET:g}); adaptive tol "
          f"{settings['adaptive_tol']:g} ({settings['adaptive_steps']} steps), rk4 h "
          f"{settings['rk4_h']:g}, cvodes tol {settings['cvodes_tol']:g}, cvodes_jit tol "
          f"{settings['cvodes_jit_tol']:g}, solve_ivp tol {settings['scipy_tol']:g}")
    print(f"{'method':<12} {'median s':>10} {'runs':>5} {'max |q_e - ref|':>16}")
    for name, (elapsed, e, n) in rows.items():
        print(f"{name:<12} {elapsed:>10.4f} {n:>5} {e:>16.2e}")
    print(f"\nns per system evaluation: {report['ns_per_rhs_eval']:.0f} in the loop "
          f"(whole run / evaluations), {ns_eval_c:.0f} in C alone")
    print(f"ns per controller-step call: {ns_controller:.0f}")
    for key, row in report["targets"].items():
        verdict = "met" if row["met"] else "MISSED"
        ratio = (row["measured"] / row["target"] if key.endswith("_s")
                 else row["target"] / row["measured"])
        print(f"{key}: {row['measured']:.3g} (target {'<=' if key.endswith('_s') else '>='} "
              f"{row['target']:g}): {verdict}" + ("" if row["met"] else
                                                  f", short by a factor {ratio:.2f}"))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

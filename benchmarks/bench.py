"""`make bench`: speed and accuracy of the paper scenario, by five implementations.

- compiled: the generated C (RK4 chunks) called through ctypes (dcl_sym.simulate);
- casadi_vm: the same chunk functions evaluated by CasADi's virtual machine;
- python_loop: a Python loop calling the CasADi RK4-step function once per step;
- numpy: plain Python/NumPy RK4 on the same right-hand side (numpy_baseline.py);
- scipy: scipy.integrate.solve_ivp (RK45) on that NumPy right-hand side.

Each: median wall time of several runs (fewer for the slow ones, said so in the table),
and accuracy max |q_e - q_e,ref| against a CVODES run at tolerance 1e-12.  Fixed-step
methods use the largest step (and solve_ivp the loosest tolerance) that reaches a max
posture error <= 1e-6, so speedups are at matched accuracy.  The C harness timing.c
gives ns per controller-step call and per RK4 step without Python.
"""

from __future__ import annotations

import argparse
import json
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

from dcl_sym.closed_loop import closed_loop_rhs, rk4_step
from dcl_sym.codegen import CHUNK, chunk_function
from dcl_sym.fileio import atomic_write_text
from dcl_sym.reference import REFERENCES
from dcl_sym.scenario import paper_scenario
from dcl_sym.simulate import (
    Simulator,
    disturbance,
    initial_state,
    reference_run,
    scenario_params,
    time_grid,
)
from dcl_sym.sweep import parse_variation, run_sweep
from dcl_sym.tracking import error_transform

TARGET = 1e-6
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def posture_error(t, X, scenario):
    """q_e along states X (q, ..., theta_r) with the reference path at t."""
    path = REFERENCES[scenario.reference].path
    ts = ca.SX.sym("t")
    f = ca.Function("p", [ts], [path(ts)]).map(len(t))
    pos = np.array(f(t)).T
    q_r = np.column_stack([pos, X[:, 9]])
    q, qr = ca.SX.sym("q", 3), ca.SX.sym("qr", 3)
    g = ca.Function("e", [q, qr], [error_transform(q, qr)]).map(len(t))
    return np.array(g(X[:, 0:3].T, q_r.T)).T


def timed(fn, runs):
    times, out = [], None
    for _ in range(runs):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="build/bench.json")
    parser.add_argument("--runs", type=int, default=7, help="runs of the fast methods")
    parser.add_argument("--slow-runs", type=int, default=3, help="runs of the slow methods")
    args = parser.parse_args()

    base = paper_scenario()
    sim = Simulator()
    rows = {}

    # --- compiled: find the largest step meeting the target ----------------------------
    chosen = None
    for h in (5e-4, 2.5e-4, 1.25e-4, 6.25e-5):
        scenario = replace(base, h=h)
        result = sim.run(scenario)
        breaks = scenario.left.switch_times() | scenario.right.switch_times()
        grid = time_grid(scenario.T, h, breaks)
        ref = reference_run(scenario, result.t)
        err = float(np.max(np.abs(result.q_e - posture_error(result.t, ref, scenario))))
        print(f"  compiled RK4, h = {h:g} s: max posture error {err:.2e}", flush=True)
        if err <= TARGET:
            chosen = (scenario, grid, err)
            break
    if chosen is None:
        print("no step reached the accuracy target", file=sys.stderr)
        return 1
    scenario, grid, compiled_err = chosen
    steps = len(grid) - 1
    compiled_s, _ = timed(lambda: sim.run(scenario), args.runs)
    rows["compiled"] = (compiled_s, compiled_err, args.runs)

    # --- the same grid for the other fixed-step methods --------------------------------
    h = np.diff(grid)
    tau_d = disturbance(scenario, grid[:-1] + h / 2)
    p, p_plant = scenario_params(scenario)
    X0 = initial_state(scenario)
    ref_grid = reference_run(scenario, grid)
    q_e_ref = posture_error(grid, ref_grid, scenario)

    def accuracy(X):
        return float(np.max(np.abs(posture_error(grid, X, scenario) - q_e_ref)))

    step = rk4_step(closed_loop_rhs(REFERENCES[scenario.reference], scenario.law))
    chunk = chunk_function(step)

    def casadi_vm():
        X = np.empty((len(grid), 10))
        X[0] = X0
        for start in range(0, steps, CHUNK):
            n = min(CHUNK, steps - start)
            tk, hk, uk = np.zeros(CHUNK), np.zeros(CHUNK), np.zeros((2, CHUNK))
            tk[:n], hk[:n], uk[:, :n] = grid[start:start + n], h[start:start + n], \
                tau_d[start:start + n].T
            out = chunk(tk, X[start], uk, p, p_plant, hk).full()
            X[start + 1:start + n + 1] = out[:, :n].T
        return X

    vm_s, X = timed(casadi_vm, args.slow_runs)
    rows["casadi_vm"] = (vm_s, accuracy(X), args.slow_runs)
    print(f"  casadi_vm {vm_s:.3f} s", flush=True)

    def python_loop():
        X = np.empty((len(grid), 10))
        X[0] = x = X0
        for k in range(steps):
            x = step(grid[k], x, tau_d[k], p, p_plant, h[k])
            X[k + 1] = np.asarray(x).ravel()
        return X

    loop_s, X = timed(python_loop, args.slow_runs)
    rows["python_loop"] = (loop_s, accuracy(X), args.slow_runs)
    print(f"  python_loop {loop_s:.3f} s", flush=True)

    rhs_py = compile_python(closed_loop_rhs(REFERENCES[scenario.reference], scenario.law))
    numpy_s, X = timed(lambda: numpy_simulate(rhs_py, grid, X0, tau_d, p, p_plant),
                       args.slow_runs)
    rows["numpy"] = (numpy_s, accuracy(X), args.slow_runs)
    print(f"  numpy {numpy_s:.3f} s", flush=True)

    # --- solve_ivp: the loosest tolerance meeting the target ---------------------------
    breaks = sorted({0.0, scenario.T, *(b for b in scenario.left.switch_times()
                                          | scenario.right.switch_times())})

    def scipy_run(tol):
        X = np.empty((len(grid), 10))
        X[0] = x = X0
        for a, b in zip(breaks[:-1], breaks[1:], strict=True):
            inside = np.flatnonzero((grid > a) & (grid <= b))
            u = disturbance(scenario, np.array([(a + b) / 2]))[0]
            sol = solve_ivp(lambda t, y, u=u: rhs_py(t, y, u, p, p_plant)[0], (a, b), x,
                            method="RK45", t_eval=grid[inside], rtol=tol, atol=tol)
            X[inside] = sol.y.T
            x = sol.y[:, -1]
        return X

    scipy_tol = None
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        err = accuracy(scipy_run(tol))
        print(f"  solve_ivp RK45, tol {tol:g}: max posture error {err:.2e}", flush=True)
        if err <= TARGET:
            scipy_tol = tol
            break
    scipy_s, X = timed(lambda: scipy_run(scipy_tol), args.slow_runs)
    rows["scipy"] = (scipy_s, accuracy(X), args.slow_runs)

    # --- sweep throughput: 1 and 2 workers, the paper scenario at its own step ----------
    sweep_rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            _, sweep_rows = run_sweep(base, [parse_variation("gains.k4=1:8:100"),
                                             parse_variation("gains.mu=500,2000")],
                                      Path(tmp, "sweep"), workers=workers, progress=False)
            elapsed = time.perf_counter() - start
        sweep_rates[workers] = sum(r["steps"] for r in sweep_rows) / elapsed
        print(f"  sweep of {len(sweep_rows)} runs, {workers} worker(s): {elapsed:.2f} s, "
              f"{sweep_rates[workers] / 1e6:.2f} M steps/s", flush=True)

    # --- C harness: ns per controller call and per RK4 step ----------------------------
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp, "timing")
        subprocess.run(["gcc", "-std=c99", "-O2", "-fno-math-errno", f"-Ddcl_sym_CHUNK={CHUNK}",
                        f"-I{ROOT / 'generated'}", str(HERE / "timing.c"),
                        str(ROOT / "generated" / "dcl_sym.c"), "-lm", "-o", str(exe)],
                       check=True)
        ns_controller, ns_step_c = map(float, subprocess.run(
            [str(exe)], capture_output=True, text=True).stdout.split())

    report = {
        "scenario": "paper (figure-eight, T = 4 pi s, step disturbances)",
        "steps": steps,
        "h": float(scenario.h),
        "scipy_tol": scipy_tol,
        "accuracy_target": TARGET,
        **{f"{name}_s": t for name, (t, _, _) in rows.items()},
        **{f"{name}_max_posture_error": e for name, (_, e, _) in rows.items()},
        **{f"{name}_runs": n for name, (_, _, n) in rows.items()},
        "speedup_vs_numpy": rows["numpy"][0] / rows["compiled"][0],
        "speedup_vs_scipy": rows["scipy"][0] / rows["compiled"][0],
        "ns_per_step": rows["compiled"][0] / steps * 1e9,
        "ns_per_step_c": ns_step_c,
        "ns_per_controller_call": ns_controller,
        "sweep_steps_per_s": sweep_rates[2],
        "sweep_steps_per_s_1_worker": sweep_rates[1],
        "sweep_scaling_1_to_2": sweep_rates[2] / sweep_rates[1],
    }
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")

    print(f"\npaper scenario, {steps} RK4 steps of h = {scenario.h:g} s "
          f"(solve_ivp tol {scipy_tol:g}); accuracy vs CVODES 1e-12")
    print(f"{'method':<12} {'median s':>10} {'runs':>5} {'max |q_e - ref|':>16}")
    for name, (t, e, n) in rows.items():
        print(f"{name:<12} {t:>10.4f} {n:>5} {e:>16.2e}")
    print(f"\nspeedup of compiled C over solve_ivp: {report['speedup_vs_scipy']:.0f}x "
          "(target >= 100x)")
    print(f"speedup of compiled C over NumPy:     {report['speedup_vs_numpy']:.0f}x")
    print(f"ns per RK4 step: {report['ns_per_step']:.0f} from Python, {ns_step_c:.0f} in C "
          "(target <= 1000)")
    print(f"ns per controller-step call: {ns_controller:.0f} (target <= 200)")
    print(f"sweep: {sweep_rates[2] / 1e6:.2f} M RK4 steps/s on 2 workers (target >= 2), "
          f"{sweep_rates[1] / 1e6:.2f} on 1: scaling {sweep_rates[2] / sweep_rates[1]:.2f}x")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

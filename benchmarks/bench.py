"""`make bench`: speed and accuracy of the paper scenario, by seven implementations.

- adaptive: the compiled stepping loop, Dormand-Prince 5(4) (dcl_sym.sim.simulator, default);
- rk4: the same loop, fixed-step RK4;
- lawson5: the exponential loop that takes the inner loop's linear part exactly (dcl_expint.c);
- cvodes, cvodes_jit: CasADi's own ``integrator("cvodes")`` on the same symbolic
  right-hand side, evaluated by CasADi's virtual machine, or compiled (``jit``, gcc);
- scipy: scipy.integrate.solve_ivp (RK45) on a NumPy right-hand side emitted from the
  same function (numpy_baseline.py);
- numpy: plain Python/NumPy RK4 on that right-hand side, on the rk4 grid.

Every method integrates the same horizon with one integration per constant-disturbance
segment and delivers the state at the same output times (t = k 0.01 s, 1,257 of them,
plus the switches); accuracy is max |posture - reference| over those times against
CVODES at 1e-12.  Each method runs at its loosest tolerance (or largest step) that
reaches a max posture error <= 1e-6, so every ratio is at matched accuracy.

The timed runs are interleaved round by round (rounds.py): every round runs each method
once, in an order rotating from round to round, beside the paper's scenario sampled at
1 kHz (the generated controller step and the f32 firmware step) and the 1,000-run paper
sweep on 2 workers; each method's minimum, median and spread are reported, and the
machine's load while the rounds ran.  Ratios are given of the minima and of the
medians; a target counts as met when the ratio of the medians meets it.  The C harness
timing.c gives ns per controller-step call and per system evaluation without Python.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np
from numpy_baseline import compile_python
from numpy_baseline import simulate as numpy_simulate
from rounds import interleaved
from scipy.integrate import solve_ivp

from dcl_sym.controllers.closed_loop import ClosedLoop, state_names
from dcl_sym.core.reference import REFERENCES
from dcl_sym.core.tracking import error_transform
from dcl_sym.fileio import atomic_write_text
from dcl_sym.sim.limits import scenario_params
from dcl_sym.sim.memory import SAMPLES_PER_STEP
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
#: Targets: ratios (of the medians) at matched accuracy, and the 1,000-run sweep [s].
#: The moonshot: the structure-exploiting method (lawson5) over CVODES with jit; the
#: paper's scenario sampled at 1 kHz (generated and f32 firmware step) [s].
#: The fastest run's total over its evaluations (their count times the C harness's ns
#: each, of its quietest round).
TARGETS = {"speedup_vs_cvodes_jit": 5.0, "moonshot_speedup_vs_cvodes_jit": 10.0,
           "speedup_vs_scipy": 150.0, "sweep_1000_s": 4.0, "sampled_1khz_s": 0.025,
           "sampled_1khz_f32_s": 0.025, "run_over_evaluations": 1.3}
#: The targets that are upper bounds (the others are lower bounds).
AT_MOST = {"sweep_1000_s", "sampled_1khz_s", "sampled_1khz_f32_s", "run_over_evaluations"}
#: The methods compared at matched accuracy (the others: sampled runs, the sweep).
ACCURATE = ("adaptive", "rk4", "lawson5", "cvodes", "cvodes_jit", "scipy", "numpy")



def loosest(name, make, settings, accuracy):
    """The first setting (loosest first) whose run meets the target, and the run."""
    for setting in settings:
        run = make(setting)
        err = accuracy(run())
        print(f"  {name} {setting:g}: max posture error {err:.2e}", flush=True)
        if err <= TARGET:
            return setting, run, err
    raise SystemExit(f"{name}: no setting reached the accuracy target {TARGET:g}")


class Bench:
    """The paper scenario, its reference run and the accuracy measure shared by every
    method."""

    def __init__(self) -> None:
        self.base = replace(paper_scenario(), record_dt=0.01)
        self.times = record_times(self.base)
        self.sim = Simulator(Path("build/cache").resolve())  # the CVODES jit changes folder
        self.reference = reference_run(self.base, self.times)
        path = REFERENCES[self.base.reference].path
        ts = ca.SX.sym("t")
        self.path_xy = np.array(ca.Function("p", [ts], [path(ts)]).map(len(self.times))(
            self.times)).T
        q, q_r = ca.SX.sym("q", 3), ca.SX.sym("q_r", 3)
        self.posture_error = ca.Function("q_e", [q, q_r], [error_transform(q, q_r)])
        self.p, self.p_plant = scenario_params(self.base)
        # the compiled closed loop's fixed inputs: p, p_plant and their constants c
        loop = ClosedLoop(REFERENCES[self.base.reference], self.base.descriptor)
        (c,) = self.sim.compiled(loop.constants_name)(self.p, self.p_plant)
        self.fixed = {3: self.p, 4: self.p_plant, 5: c.ravel()}
        self.breaks, self.tau_d = segments(self.base, 0.0, self.base.T)
        self.X0 = initial_state(self.base)
        self.rhs = loop.rate()
        self.n_x = len(state_names(self.base.descriptor))

    def accuracy(self, X, which=slice(None)):
        """max posture error along the output times (or those of ``which``), in the error
        frame of the reference posture (q_e of the run minus q_e of the reference run)."""
        q_r = np.column_stack([self.path_xy, self.reference[:, 9]])[which]

        def q_e(Q):
            return np.array(self.posture_error.map(len(q_r))(Q[:, 0:3].T, q_r.T)).T

        return float(np.max(np.abs(q_e(X) - q_e(self.reference[which]))))

    def segments(self):
        """(start, end, disturbance torque, indices of the output times inside) of each
        constant-disturbance segment."""
        for (a, b), u in zip(zip(self.breaks[:-1], self.breaks[1:], strict=True), self.tau_d,
                             strict=True):
            yield a, b, u, np.flatnonzero((self.times > a) & (self.times <= b))


def state(result):
    return np.column_stack([result.q, result.nu, result.xc, result.q_r[:, 2]])


def compiled_methods(bench, settings, methods):
    """The compiled loop, adaptive and RK4, each at its loosest setting."""
    def adaptive(tol):
        scenario = replace(bench.base, rtol=tol, atol=tol)
        return lambda: state(bench.sim.run(scenario))

    tol, run, _ = loosest("adaptive, tol", adaptive, TOLERANCES, bench.accuracy)
    settings["adaptive_tol"] = tol
    settings["adaptive_steps"] = bench.sim.run(replace(bench.base, rtol=tol, atol=tol)).steps
    loop = bench.sim.integrator(f"dcl_sys_{bench.base.reference}_{bench.base.controller}", 2)

    def stepping(t_rec, tol=tol):  # (tol is bound here: lawson5's search rebinds it)
        """The run's stepping loop alone, as the simulator calls it (its solution
        samples, its buffers reused), with or without the record; its evaluations."""
        return lambda: loop.run(
            bench.X0, bench.breaks, bench.tau_d, bench.fixed, rtol=tol,
            atol=tol, h_max=bench.base.h_max, n_sub=SAMPLES_PER_STEP, t_rec=t_rec,
            capacity=4 * SAMPLES_PER_STEP * settings["adaptive_steps"], reuse=True).evaluations

    settings["adaptive_evaluations"] = stepping(bench.times)()
    settings["adaptive_evaluations_unrecorded"] = stepping(None)()
    methods["adaptive"] = run
    methods["adaptive_loop"] = stepping(None)
    methods["adaptive_loop_record"] = stepping(bench.times)

    def rk4(h):
        scenario = replace(bench.base, method="rk4", h=h)
        return lambda: state(bench.sim.run(scenario))

    settings["rk4_h"], methods["rk4"], _ = loosest("rk4, h", rk4, STEPS, bench.accuracy)

    def lawson5(tol):
        scenario = replace(bench.base, method="lawson5", rtol=tol, atol=tol)
        return lambda: state(bench.sim.run(scenario))

    tol, methods["lawson5"], _ = loosest("lawson5, tol", lawson5, TOLERANCES, bench.accuracy)
    settings["lawson5_tol"] = tol
    settings["lawson5_steps"] = bench.sim.run(replace(bench.base, method="lawson5", rtol=tol,
                                                      atol=tol)).steps


def cvodes_methods(bench, settings, methods):
    """CasADi's CVODES on the symbolic right-hand side, on its virtual machine and jit."""
    rhs, n_p = bench.rhs, bench.rhs.size1_in(3)
    t = ca.SX.sym("t")
    Xs = ca.SX.sym("X", bench.n_x)
    P = ca.SX.sym("P", 2 + n_p + rhs.size1_in(4))
    ode = rhs(t, Xs, P[0:2], P[2:2 + n_p], P[2 + n_p:])

    def cvodes(jit):
        def make(tol):
            opts = {"abstol": tol, "reltol": tol, "max_num_steps": 10**7}
            if jit:
                opts.update({"jit": True, "compiler": "shell",
                             "jit_options": {"flags": ["-O2"], "verbose": False}})
            parts = [(ca.integrator("c", "cvodes", {"x": Xs, "t": t, "p": P, "ode": ode}, a,
                                    list(bench.times[inside]), opts), inside,
                      np.concatenate([u, bench.p, bench.p_plant]))
                     for a, _, u, inside in bench.segments()]

            def go():
                out = np.empty((len(bench.times), bench.n_x))
                out[0] = x = bench.X0
                for integrator, inside, par in parts:
                    sol = np.array(integrator(x0=x, p=par)["xf"]).T
                    out[inside] = sol
                    x = sol[-1]
                return out
            return go
        return make

    for name, jit in (("cvodes", False), ("cvodes_jit", True)):
        tol, methods[name], _ = loosest(f"{name}, tol", cvodes(jit), TOLERANCES,
                                        bench.accuracy)
        settings[f"{name}_tol"] = tol


def python_methods(bench, settings, methods):
    """solve_ivp (RK45) and plain NumPy RK4 on a NumPy right-hand side; the NumPy run's
    accuracy measure (on the output times on its grid)."""
    rhs_py = compile_python(bench.rhs)
    p, p_plant = bench.p, bench.p_plant

    def scipy(tol):
        def go():
            out = np.empty((len(bench.times), bench.n_x))
            out[0] = x = bench.X0
            for a, b, u, inside in bench.segments():
                sol = solve_ivp(lambda tt, y, u=u: rhs_py(tt, y, u, p, p_plant)[0], (a, b),
                                x, method="RK45", t_eval=bench.times[inside], rtol=tol,
                                atol=tol)
                out[inside] = sol.y.T
                x = sol.y[:, -1]
            return out
        return go

    tol, methods["scipy"], _ = loosest("solve_ivp RK45, tol", scipy, TOLERANCES,
                                       bench.accuracy)
    settings["scipy_tol"] = tol
    grid = bench.sim.run(replace(bench.base, method="rk4", h=settings["rk4_h"])).solution.t
    midpoints = (grid[:-1] + grid[1:]) / 2
    tau_grid = np.column_stack([bench.base.left.at(midpoints), bench.base.right.at(midpoints)])
    # its accuracy at the output times that are on the RK4 grid (every switch, and the
    # multiples of 0.01 s in the segments whose steps divide them)
    shared = np.isin(np.round(bench.times, 9), np.round(grid, 9))
    on_grid = np.searchsorted(np.round(grid, 9), np.round(bench.times[shared], 9))
    methods["numpy"] = lambda: numpy_simulate(rhs_py, grid, bench.X0, tau_grid, p, p_plant)
    return lambda X: bench.accuracy(X[on_grid], shared)


def sampled_methods(bench, methods):
    """The paper's scenario with the controller sampled at 1 kHz: the generated step and
    the f32 firmware step (what a hardware study runs)."""
    for name, firmware in (("sampled_1khz", ""), ("sampled_1khz_f32", "f32")):
        scenario = replace(bench.base, controller_rate=1000.0, firmware=firmware)
        bench.sim.run(scenario)  # compiled (and the firmware built) before the rounds
        methods[name] = lambda scenario=scenario: bench.sim.run(scenario).steps


def sweep_1000(cache_dir):
    """The 1,000-run paper sweep on 2 workers; its total of adaptive steps."""
    with tempfile.TemporaryDirectory() as tmp:
        _, rows = run_sweep(paper_scenario(), [parse_variation("gains.k4=1:8"),
                                               parse_variation("gains.mu=100:5000")],
                            Path(tmp, "sweep"), samples=1000, workers=2, progress=False,
                            cache_dir=cache_dir)
    return sum(r["steps"] for r in rows)


def c_harness(folder, figures):
    """The C harness built in ``folder``: a run appends (ns per controller-step call, ns
    per system evaluation), in C alone, to ``figures``."""
    exe = Path(folder, "timing")
    subprocess.run(["gcc", "-std=c99", "-O2", "-fno-math-errno", f"-I{ROOT / 'generated'}",
                    str(HERE / "timing.c"), str(ROOT / "generated" / "dcl_paper.c"), "-lm",
                    "-o", str(exe)], check=True)

    def run():
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
        figures.append(tuple(map(float, out.split())))
    return run


def ratios(summary, key):
    """``key`` of every accurate method over the adaptive one's."""
    return {name: summary[name][key] / summary["adaptive"][key] for name in ACCURATE
            if name != "adaptive"}


def make_report(bench, settings, summary, errors, load, harness):
    # the C figures of the quietest round
    ns_controller, ns_eval_c = (min(column) for column in zip(*harness, strict=True))
    adaptive = summary["adaptive"]
    evaluations = settings["adaptive_evaluations"]
    by_median, by_min = ratios(summary, "median_s"), ratios(summary, "min_s")
    report_profile = {"evaluations": evaluations, "steps": settings["adaptive_steps"],
                      "evaluations_per_step": evaluations / settings["adaptive_steps"],
                      "ns_per_rhs_eval_c": ns_eval_c,
                      "ns_per_rhs_eval_in_run": adaptive["min_s"] / evaluations * 1e9,
                      "evaluation_share_of_run": evaluations * ns_eval_c * 1e-9
                      / adaptive["min_s"],
                      **breakdown(settings, summary, ns_eval_c)}
    report = {
        "scenario": "paper (figure-eight, T = 4 pi s, step disturbances), 1,257 output "
                    "times plus the switches",
        "accuracy_target": TARGET,
        "load": load,
        **settings,
        "methods": {name: {**row, **({"max_posture_error": errors[name]}
                                     if name in errors else {})}
                    for name, row in summary.items()},
        "speedup_median": by_median,
        "speedup_min": by_min,
        "speedup_vs_cvodes_jit": by_median["cvodes_jit"],
        "moonshot_speedup_vs_cvodes_jit": by_median["cvodes_jit"] / by_median["lawson5"],
        "speedup_vs_scipy": by_median["scipy"],
        "sweep_1000_s": summary["sweep_1000"]["median_s"],
        "sampled_1khz_s": summary["sampled_1khz"]["median_s"],
        "sampled_1khz_f32_s": summary["sampled_1khz_f32"]["median_s"],
        # the profile: how much of a run its evaluations of the system explain
        "profile": report_profile,
        "ns_per_controller_call": ns_controller,
        "ns_c_harness_rounds": harness,
        # the flat figures the documentation's benchmark page reads (medians)
        **{f"{name}_{key}": value for name in ACCURATE for key, value in (
            ("s", summary[name]["median_s"]), ("runs", summary[name]["runs"]),
            ("max_posture_error", errors[name]))},
        **{f"speedup_vs_{name}": by_median[name] for name in ("cvodes", "scipy", "numpy")},
        "speedup_adaptive_vs_rk4": by_median["rk4"],
        "ns_per_rhs_eval": report_profile["ns_per_rhs_eval_in_run"],
        "ns_per_rhs_eval_c": ns_eval_c,
        # of minima, as the harness's ns per evaluation is its quietest round's
        "run_over_evaluations": 1 / report_profile["evaluation_share_of_run"],
    }
    report["targets"] = {key: {"target": target, "measured": report[key],
                               "met": report[key] <= target if key in AT_MOST
                               else report[key] >= target}
                         for key, target in TARGETS.items()}
    return report


def breakdown(settings, summary, ns_eval_c):
    """Where the fastest adaptive run's time goes [ns], from the minima of the rounds:
    its evaluations (their count times the C harness's ns each); the stepping loop
    without the record less its evaluations (the stages' arithmetic, the error norm,
    the step control, the dense output of the solution's samples, the calls); the
    record (the loop with it less the loop without it, less the record's evaluations);
    and Python (the run less the loop with the record: parameters, checks, the result's
    views, the metrics)."""
    evaluations = settings["adaptive_evaluations"]
    unrecorded = settings["adaptive_evaluations_unrecorded"]
    loop, recorded = (summary[name]["min_s"] * 1e9 for name in ("adaptive_loop",
                                                                "adaptive_loop_record"))
    return {"evaluations_ns": evaluations * ns_eval_c,
            "stepping_ns": loop - unrecorded * ns_eval_c,
            "record_ns": recorded - loop - (evaluations - unrecorded) * ns_eval_c,
            "record_points": evaluations - unrecorded,
            "python_ns": summary["adaptive"]["min_s"] * 1e9 - recorded}


def print_report(report):
    load = report["load"]
    others = load["other_processes_cores"]
    print(f"\nmachine: {load['cores']} cores, load average {load['loadavg_start'][0]:.2f} at "
          f"the start, {load['loadavg_end'][0]:.2f} at the end; other processes kept "
          + ("(unknown)" if others is None else f"{others:.2f}") + " cores busy")
    print(f"paper scenario, accuracy vs CVODES 1e-12 (target {TARGET:g}); adaptive tol "
          f"{report['adaptive_tol']:g} ({report['adaptive_steps']} steps), rk4 h "
          f"{report['rk4_h']:g}, lawson5 tol {report['lawson5_tol']:g} "
          f"({report['lawson5_steps']} steps), cvodes tol {report['cvodes_tol']:g}, cvodes_jit tol "
          f"{report['cvodes_jit_tol']:g}, solve_ivp tol {report['scipy_tol']:g}")
    print(f"{'method':<17} {'min s':>9} {'median s':>9} {'spread':>7} {'runs':>5} "
          f"{'max |q_e - ref|':>16}")
    for name, row in report["methods"].items():
        error = row.get("max_posture_error")
        print(f"{name:<17} {row['min_s']:>9.4f} {row['median_s']:>9.4f} "
              f"{row['spread']:>6.0%} {row['runs']:>5} "
              + (f"{error:>16.2e}" if error is not None else f"{'':>16}"))
    print("\nspeed-up of adaptive (ratio of medians; of minima):")
    for name, ratio in report["speedup_median"].items():
        print(f"  vs {name:<11} {ratio:7.1f}x  ({report['speedup_min'][name]:.1f}x)")
    profile = report["profile"]
    print(f"\nprofile: {profile['evaluations']} evaluations ({profile['evaluations_per_step']:.1f}"
          f" per step) at {profile['ns_per_rhs_eval_c']:.0f} ns in C alone are "
          f"{profile['evaluation_share_of_run']:.0%} of the fastest run "
          f"({profile['ns_per_rhs_eval_in_run']:.0f} ns per evaluation over the whole run)")
    steps = profile["steps"]
    print(f"  of it: evaluations {profile['evaluations_ns'] / 1e3:.0f} us, stepping loop "
          f"{profile['stepping_ns'] / 1e3:.0f} us ({profile['stepping_ns'] / steps:.0f} ns "
          f"per step), record {profile['record_ns'] / 1e3:.0f} us "
          f"({profile['record_ns'] / profile['record_points']:.0f} ns per point besides its "
          f"evaluation), Python {profile['python_ns'] / 1e3:.0f} us (per run: views, checks, "
          "metrics)")
    print(f"ns per controller-step call: {report['ns_per_controller_call']:.0f}")
    for key, row in report["targets"].items():
        verdict = "met" if row["met"] else "MISSED"
        at_most = key in AT_MOST
        ratio = row["measured"] / row["target"] if at_most else row["target"] / row["measured"]
        print(f"{key}: {row['measured']:.3g} (target {'<=' if at_most else '>='} "
              f"{row['target']:g}): {verdict}" + ("" if row["met"] else
                                                  f", short by a factor {ratio:.2f}"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="build/bench.json")
    parser.add_argument("--runs", type=int, default=9, help="runs of the fast methods")
    parser.add_argument("--slow-runs", type=int, default=3,
                        help="runs of the slow methods (solve_ivp, NumPy, sampled runs)")
    parser.add_argument("--sweep-runs", type=int, default=3, help="runs of the 1,000-run sweep")
    args = parser.parse_args()

    bench, settings, methods = Bench(), {}, {}
    compiled_methods(bench, settings, methods)
    # jit writes its sources and libraries into the working folder: a scratch folder
    # that outlives the integrators (their files are removed when they are)
    jit_folder = ROOT / "build" / "bench_jit"
    jit_folder.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    os.chdir(jit_folder)
    try:
        cvodes_methods(bench, settings, methods)
        numpy_accuracy = python_methods(bench, settings, methods)
        sampled_methods(bench, methods)
        methods["sweep_1000"] = lambda: sweep_1000(bench.sim.cache_dir)
        harness = []
        methods["c_harness"] = c_harness(jit_folder, harness)
        slow = ("scipy", "numpy", "sampled_1khz", "sampled_1khz_f32", "c_harness")
        runs = {name: args.sweep_runs if name == "sweep_1000" else
                args.slow_runs if name in slow else args.runs for name in methods}
        print("timed rounds (each method once per round, the order rotating):", flush=True)
        timings, load = interleaved({name: (run, runs[name]) for name, run in methods.items()})
    finally:
        os.chdir(cwd)
    errors = {name: (numpy_accuracy if name == "numpy" else bench.accuracy)(timings[name].out)
              for name in ACCURATE}
    summary = {name: timing.summary() for name, timing in timings.items()
               if name != "c_harness"}  # its figures are in ns_per_*
    settings["sweep_1000_steps"] = timings["sweep_1000"].out
    report = make_report(bench, settings, summary, errors, load, harness)
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")
    print_report(report)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

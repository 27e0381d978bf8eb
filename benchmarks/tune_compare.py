"""Every registry controller tuned by the same requirements on real_robot, then compared
side by side with its default gains, on MuJoCo.

    .venv/bin/python benchmarks/tune_compare.py --out build/tune_compare

Each controller is tuned by ``dcl-sym tune``'s machinery with real_robot's own
[requirements], [uncertainty] and [tuning] (its tuned scenario written to
OUT/real_robot_<name>.toml); a controller for which no gains meet the requirements is
reported with the binding requirement. Then ``dcl-sym compare``'s machinery runs every
controller on real_robot twice: with its default gains (scenario ``real_robot``) and with
the gains tuned by requirements (scenario ``real_robot_tuned``), into OUT/compare.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.fileio import atomic_write_text
from dcl_sym.sim.simulator import Simulator
from dcl_sym.studies.compare import run_comparison
from dcl_sym.studies.compare_rows import shipped_scenario
from dcl_sym.studies.tune import load_problem, tune_design, write_tuned
from dcl_sym.studies.tune_spec import TuningInfeasible

ROOT = Path(__file__).resolve().parent.parent
REAL_ROBOT = ROOT / "dcl_sym" / "sim" / "scenarios" / "real_robot.toml"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="build/tune_compare")
    parser.add_argument("--cache", default="build/cache")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    simulator = Simulator(args.cache)
    report, tuned = {}, {}
    for name in args.controllers.split(","):
        began = time.perf_counter()
        problem = load_problem(REAL_ROBOT, name)
        try:
            result = tune_design(simulator, problem, log=lambda line, n=name: print(
                f"{n}: {line}", flush=True))
        except TuningInfeasible as err:
            report[name] = {"infeasible": str(err), "seconds": time.perf_counter() - began}
        else:
            write_tuned(out / f"real_robot_{name}.toml", result, problem)
            tuned[name] = result.scenario.gains
            own = result.own_plant
            report[name] = {"seconds": time.perf_counter() - began,
                            "rms_position_error_mm": 1e3 * own["rms_position_error"],
                            "limit_fraction": own["limit_fraction"],
                            "ipopt": result.refinement.status if result.refinement else None}
        atomic_write_text(out / "tuning.json", json.dumps(report, indent=2) + "\n")
    base = shipped_scenario("real_robot")
    kept = dict(base.other_gains)
    kept[base.controller] = base.gains
    kept.update(tuned)
    gains = kept.pop(base.controller)
    scenario = replace(base, gains=gains, other_gains=tuple(sorted(kept.items())))
    comparison = run_comparison(list(tuned), [("real_robot", base),
                                             ("real_robot_tuned", scenario)],
                                out=out / "compare", cache_dir=args.cache, figures=False,
                                log=print)
    for row in comparison.rows:
        print(row["scenario"], row["controller"], row["gains"], row["status"],
              f"{1e3 * row['rms_position_error']:.4g} mm", f"{row['limit_fraction']:.3%}")
    report["compare"] = [{k: row[k] for k in ("scenario", "controller", "gains", "status",
                                               "rms_position_error", "limit_fraction",
                                               "peak_torque", "torque_variation")}
                         for row in comparison.rows]
    atomic_write_text(out / "tuning.json", json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

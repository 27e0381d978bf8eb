"""paper_robust_i against paper_robust where the wheels are not the model's.

    .venv/bin/python benchmarks/radius_error.py --out build/radius_error.json
    .venv/bin/python benchmarks/radius_error.py --real-robot ...   # also on MuJoCo

On ``encoder_lag`` (1 kHz, 1024-tick encoders, one sample of lag, noise) with the
plant's wheels (``plant.r_left``, ``plant.r_right``) off the model's r = 0.3 m by 0, +-2
and +-5 % (both wheels), and one wheel +2 %, the other -2 %: the RMS position error
after 5 s [mm] (as ``dcl-sym compare``), the peak torque and the radius estimates at the
end.  With ``--real-robot`` also on ``real_robot`` (MuJoCo, 3 N m motors, its stages),
whose radius mismatch is on the model's side (``robot.r_left``, ``robot.r_right``: the
MuJoCo plant takes equal wheels): the shipped +-1 % and the model's wheels 2 % and 5 %
smaller than the plant's.  The controllers alternate plant by plant (interleaved); each
figure is one deterministic run.  The machine's load (``uptime``) is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from dcl_sym.fileio import atomic_write_text
from dcl_sym.sim.scenario_toml import with_overrides
from dcl_sym.sim.simulator import Simulator
from dcl_sym.studies.compare_rows import TRANSIENT, run_row, shipped_scenario

CONTROLLERS = ("paper_robust", "paper_robust_i")
R = 0.3  # m, the model's wheel radius in both scenarios
#: (label, left, right): each plant wheel's radius against the model's.
ENCODER_LAG = [("exact", 1.0, 1.0), ("+2%", 1.02, 1.02), ("-2%", 0.98, 0.98),
               ("+5%", 1.05, 1.05), ("-5%", 0.95, 0.95), ("+2%/-2%", 1.02, 0.98)]
#: (label, settings) of real_robot: the model's wheels (the plant's are r).
REAL_ROBOT = [("shipped (model +1%/-1%)", []),
              ("model -2%", [f"robot.r_left={R / 1.02!r}", f"robot.r_right={R / 1.02!r}"]),
              ("model -5%", [f"robot.r_left={R / 1.05!r}", f"robot.r_right={R / 1.05!r}"])]


def _figures(simulator, scenario) -> dict:
    row, _ = run_row(simulator, scenario, TRANSIENT, record=False)
    return {"status": row["status"],
            "rms_position_error_mm": 1e3 * row["rms_position_error"],
            "peak_torque": row["peak_torque"], "limit_fraction": row["limit_fraction"]}


def _compare(simulator, base, cases) -> list[dict]:
    rows = []
    for label, settings in cases:
        row = {"plant": label, "settings": settings}
        for name in CONTROLLERS:  # interleaved: both controllers on each plant in turn
            row[name] = _figures(simulator, with_overrides(base, [f"controller.name={name}",
                                                                  *settings]))
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="build/radius_error.json")
    parser.add_argument("--cache", default="build/cache")
    parser.add_argument("--real-robot", action="store_true",
                        help="also on real_robot (MuJoCo; minutes)")
    args = parser.parse_args()
    simulator = Simulator(args.cache)
    cases = [(label, [f"plant.r_left={R * left!r}", f"plant.r_right={R * right!r}"])
             for label, left, right in ENCODER_LAG]
    report = {"load_average": os.getloadavg(), "transient_s": TRANSIENT,
              "encoder_lag": _compare(simulator, shipped_scenario("encoder_lag"), cases)}
    if args.real_robot:
        report["real_robot"] = _compare(simulator, shipped_scenario("real_robot"), REAL_ROBOT)
    report["load_average_end"] = os.getloadavg()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

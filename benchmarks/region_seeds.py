"""The dependence of the certified level on the search's seed: the region claims'
search (:func:`dcl_sym.verify.region.certify_region`) at the default effort from each
of ``--seeds`` seeds; a level counts as converged when every seed's search converged and
the levels agree within the search's relative tolerance.  Writes a JSON record
(``--out``) and prints a line per seed.

    .venv/bin/python benchmarks/region_seeds.py --seeds 0,1,2,3,4 --out build/region_seeds.json
"""

from __future__ import annotations

import argparse
import json
import time

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.fileio import atomic_write_text
from dcl_sym.verify.region import RegionOptions, certify_region


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", default="paper")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--out", default="build/region_seeds.json")
    args = parser.parse_args()
    controller = CONTROLLERS[args.controller]
    claim = controller.region_claims[0]
    runs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        start = time.perf_counter()
        found = certify_region(controller, claim, RegionOptions(seed=seed))
        runs.append({"seed": seed, "level": found["level"], "converged": found["converged"],
                     "rounds": found["rounds"], "chains": found["chains"],
                     "seconds": time.perf_counter() - start})
        histories = "; ".join(", ".join(f"{c:.4g}" for c in chain["history"])
                              for chain in found["chains"])
        print(f"seed {seed}: c = {found['level']:.4g}, converged {found['converged']}, "
              f"{found['rounds']} rounds, c after each round of each chain: {histories}; "
              f"{runs[-1]['seconds']:.1f} s", flush=True)
    levels = [r["level"] for r in runs]
    spread = (max(levels) - min(levels)) / min(levels)
    agree = spread <= RegionOptions().tolerance and all(r["converged"] for r in runs)
    print(f"levels {min(levels):.4g} .. {max(levels):.4g}: spread {spread:.1%} of the least; "
          f"{'converged' if agree else 'NOT converged'} (tolerance "
          f"{RegionOptions().tolerance:.0%})")
    atomic_write_text(args.out, json.dumps({"claim": claim.id, "runs": runs,
                                            "spread": spread, "converged": agree}, indent=1))


if __name__ == "__main__":
    main()

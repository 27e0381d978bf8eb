"""The docs' generated tables (``docs/_ext/dcl_data.py``): what each directive makes of its
data file.  The site test renders the claims and the comparison from data the code makes;
the benchmark's file takes minutes to make, so its formatting is checked here on a
``bench.json`` of the shape ``benchmarks/bench.py`` writes."""

from __future__ import annotations

import sys

import pytest

from tests.docs.conftest import ROOT

sys.path.insert(0, str(ROOT / "docs" / "_ext"))
dcl_data = pytest.importorskip("dcl_data", reason="needs the docs extra (docutils, sphinx)")

METHODS = ("adaptive", "rk4", "cvodes", "cvodes_jit", "scipy", "numpy")


def _bench() -> dict:
    bench = {"adaptive_tol": 1e-6, "adaptive_steps": 4775, "rk4_h": 0.00025,
             "cvodes_tol": 1e-6, "cvodes_jit_tol": 1e-6, "scipy_tol": 3e-7,
             "sweep_1000_s": 5.25, "sweep_1000_steps": 5306782, "ns_per_rhs_eval": 310.7,
             "ns_per_rhs_eval_c": 139.3, "ns_per_controller_call": 85.1,
             "targets": {"speedup_vs_scipy": {"target": 150.0, "measured": 71.4, "met": False},
                         "sweep_1000_s": {"target": 4.0, "measured": 3.5, "met": True}}}
    for k, method in enumerate(METHODS):
        bench |= {f"{method}_s": 0.01 * (k + 1), f"{method}_runs": 9,
                  f"{method}_max_posture_error": 4e-7}
    for key, _ in dcl_data.SPEEDUPS:
        bench[key] = 2.0
    return bench


def test_the_benchmark_table_holds_every_row_and_target():
    text = "\n".join(dcl_data.bench_markdown(_bench()))
    assert "| compiled adaptive (DOPRI5 loop in C, the default) | tol 1e-06, 4,775 steps | 0.01 |" \
        in text
    assert "| plain NumPy RK4 | h = 0.25 ms | 0.06 | 9 | 4e-07 |" in text
    assert "| speedup_vs_scipy | 150 | 71.4 | **missed** |" in text
    assert "| sweep_1000_s | 4 | 3.5 | met |" in text
    assert dcl_data.bench_sweep(_bench()) in text
    assert "5.25 s, 5,306,782 adaptive steps" in dcl_data.bench_sweep(_bench())


def test_the_claims_table_counts_each_status():
    claims = [{"id": "eq5", "equations": "(2), (5)", "status": "proven", "detail": "a | b"},
              {"id": "thm1", "equations": "(10)", "status": "falsified", "detail": "x"}]
    lines = dcl_data.verify_markdown(claims)
    assert lines[2] == "| `eq5` | (2), (5) | proven | a \\| b |"
    assert lines[-1] == "2 claims: 1 falsified, 1 proven."
    # a finding's expressions are shown as printed, not read as Markdown
    marked = [{"id": "x", "equations": "(1)", "status": "proven", "detail": "2*d*k_1 $a$"}]
    assert dcl_data.verify_markdown(marked)[2] == "| `x` | (1) | proven | 2\\*d\\*k\\_1 \\$a\\$ |"


def test_the_claims_table_of_chosen_ids_names_those_it_lacks():
    claims = [{"id": "eq5", "equations": "(5)", "status": "proven", "detail": "d"},
              {"id": "thm1", "equations": "(10)", "status": "falsified", "detail": "x"}]
    lines = dcl_data.verify_markdown(claims, ["thm1", "nope", "eq5"])
    assert lines[2:4] == ["| `thm1` | (10) | falsified | x |", "| `eq5` | (5) | proven | d |"]
    assert lines[-1] == "Not in this `verify.json`: `nope`."

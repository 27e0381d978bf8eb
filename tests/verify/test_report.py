import json

import pytest

from dcl_sym.verify.decide import region_effort
from dcl_sym.verify.engine import VerifyOptions
from dcl_sym.verify.region import RegionOptions
from dcl_sym.verify.report import (
    TABLE_WIDTH,
    design_ok,
    design_summary,
    finding,
    format_table,
    run,
    status_summary,
    write_reports,
)
from tests.conftest import BUILD_CACHE

STATUSES = {"proven", "holds-numerically", "conditional", "falsified", "undecided"}

# The findings of the verifier on the paper, as established by the exact proofs and the
# counterexamples (see README): these are the reference values of the whole pipeline.
EXPECTED = {
    "SA_null": "proven", "Mbar_invariant": "proven", "Mbar_spd": "falsified",
    "eq5": "proven", "eq5_frame": "proven", "eq7": "proven", "omega_c_dot": "proven",
    "V1_dot_expansion": "proven", "V1_pd": "falsified", "thm1": "falsified",
    "thm1_synth": "proven", "eq13": "conditional", "eq12": "conditional",
    "thm2": "conditional", "thm2_synth": "proven", "eq14": "conditional", "eq15": "proven",
    "thm3": "conditional", "thm3_synth": "conditional", "paper_composite": "conditional",
    # the classic controllers' own claims (dcl_sym/controllers/), see README "Controllers"
    "kanayama_Vdot": "proven", "kanayama_reverse": "falsified",
    "fierro_lewis_ct": "proven", "fl_composite": "conditional",
    "fl_composite_bs": "proven",
    "deluca_Vdot": "proven", "deluca_sinc": "holds-numerically", "deluca_ct": "proven",
    "deluca_composite": "conditional", "deluca_comp_bs": "proven",
    # paper_robust: the paper's inner-loop theorems for its laws (dcl_sym/controllers/paper/)
    "robust_thm2": "proven", "robust_thm3": "conditional",
    # paper_robust_i: its extended outer loop and Theorem 2 on its model
    "robust_i_thm1": "proven", "robust_i_thm2": "proven",
    # the toolkit's own facts, after every controller's claims
    "codegen_trig": "proven",
    # the controllers' margin claims (dcl_sym.verify.margins), proven in ball arithmetic
    # at the frozen points (dcl_sym.verify.enclosed_margins)
    "paper_inner_lti": "proven", "paper_1khz": "proven",
    "paper_1khz_lag1": "falsified",
    "robust_inner": "proven", "robust_1khz_lag1": "proven",
    "robust_1khz_lag2": "proven", "robust_500_lag1": "proven",
    "robust_act2ms": "proven",
    # the radius estimates' slow mode sits on the unit circle at the figure-eight's
    # inflections (docs/guide/paper-robust.md)
    "robust_i_1khz_lag1": "falsified",
    # the controllers' region claims under torque limits (dcl_sym.verify.region)
    "paper_region": "proven", "kanayama_region": "falsified",
}


#: The claims decided numerically, whose entries carry their figures.
MARGIN_IDS = {"paper_inner_lti", "paper_1khz", "paper_1khz_lag1", "robust_inner",
              "robust_1khz_lag1", "robust_1khz_lag2", "robust_500_lag1",
              "robust_act2ms", "robust_i_1khz_lag1", "paper_region", "kanayama_region"}


@pytest.fixture(scope="module")
def results():
    # through the cache `make verify` and the verifier's study keep (each cached result
    # re-checked before use): the suite decides each claim once
    return run(VerifyOptions(samples=1000, starts=4), cache=BUILD_CACHE / "verify")


def test_statuses_are_the_established_findings(results):
    assert {r.claim.id: r.status for r in results} == EXPECTED
    assert design_ok(results)


def test_thm1_residual_and_synthesized_difference_are_reported(results):
    by_id = {r.claim.id: r for r in results}
    assert "omega_c - 1" in by_id["thm1"].detail
    assert "v_c - v_c(10) = 2*delta*k1*omega_c*x_e*(omega_c - 1)/(omega_c**2 + 1)" in \
        by_id["thm1_synth"].detail


def test_conditions_are_tested_part_by_part(results):
    thm2 = next(r for r in results if r.claim.id == "thm2")
    assert "d = 0: needed" in thm2.detail and "c1 = c2: needed" in thm2.detail


def test_json_report(results, tmp_path):
    write_reports(results, tmp_path, elapsed=1.0)
    payload = json.loads((tmp_path / "verify.json").read_text())
    assert [p["id"] for p in payload] == list(EXPECTED)
    for entry in payload:
        assert set(entry) == {"id", "equations", "statement", "status", "detail", "condition",
                              "counterexample", "numbers"}
        assert (entry["numbers"] is not None) == (entry["id"] in MARGIN_IDS)
        assert entry["status"] in STATUSES
        if entry["status"] in ("falsified", "conditional"):
            assert entry["counterexample"]
        assert (entry["condition"] is not None) == (entry["status"] == "conditional")
    thm1 = payload[[p["id"] for p in payload].index("thm1")]
    assert {"x_e", "y_e", "theta_e", "v_r", "omega_r", "k1", "delta"} <= set(thm1["counterexample"])


def test_markdown_and_latex_exports(results, tmp_path):
    write_reports(results, tmp_path, elapsed=1.0)
    md = (tmp_path / "verify.md").read_text()
    assert "## Derived expressions" in md and "$$" in md and "\\frac" in md
    tex = (tmp_path / "verify.tex").read_text()
    assert tex.startswith("\\documentclass") and tex.rstrip().endswith("\\end{document}")


def test_table_fits_100_columns_with_one_row_per_claim(results):
    lines = format_table(results).splitlines()
    assert max(len(line) for line in lines) <= TABLE_WIDTH == 100
    starts = [line[1:].split()[0] for line in lines[1:] if line[:2].strip()]
    assert starts == [r.claim.id for r in results]


def test_a_relied_on_conditional_claim_says_so_in_plain_words(results):
    thm3_synth = next(r for r in results if r.claim.id == "thm3_synth")
    assert finding(thm3_synth) == ("holds if tau_d is constant; the toolkit relies on it under "
                                   "that condition")
    assert finding(next(r for r in results if r.claim.id == "thm2")) == \
        "holds only if d = 0 and c1 = c2"
    summary = design_summary(results)
    assert " ".join(summary.split()) == ("the toolkit's own design checks out: every claim "
                                         "marked * holds (thm3_synth, robust_thm3 if tau_d is "
                                         "constant)")
    assert max(map(len, summary.splitlines())) <= TABLE_WIDTH
    assert "FAILS" not in format_table(results)


def test_a_false_claim_reads_as_the_counterexample_it_has(results):
    found = {r.claim.id: finding(r) for r in results if r.status == "falsified"}
    assert found["thm1"] == "counterexample to V1_dot = printed V1_dot"
    assert found["V1_pd"] == "counterexample to V1 > 0 for q_e != 0"
    assert found["Mbar_spd"] == "counterexample to z^T M_bar z > 0 for z != 0"
    summary = status_summary(results)
    assert summary.startswith(f"{len(results)} claims: ")
    assert max(map(len, summary.splitlines())) <= TABLE_WIDTH
    assert summary.endswith("* = relied on by the design")


def test_design_failure_is_detected(results):
    broken = [r for r in results]
    synth = next(r for r in broken if r.claim.id == "thm1_synth")
    synth.status = "falsified"
    assert not design_ok(broken)
    assert design_summary(broken) == "the toolkit's own design fails: thm1_synth"
    synth.status = "proven"


def test_the_region_search_looks_as_hard_as_the_verifier():
    # the defaults give the search's defaults; fewer samples, fewer points and rays; the
    # verifier's seed is the search's
    assert region_effort(None) == RegionOptions()
    assert region_effort(VerifyOptions()) == RegionOptions()
    half = region_effort(VerifyOptions(samples=1000, seed=3))
    assert (half.samples, half.rays, half.seed) == (1500, 150, 3)
    assert region_effort(VerifyOptions(samples=1)).rays == 1

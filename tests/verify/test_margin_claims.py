"""The margin claims (dcl_sym.verify.margin_claims): declared by the descriptors, decided
with their numbers (the paper's exact inner loop proven, 1 kHz without lag proven in
ball arithmetic at the frozen points, 1 kHz with one sample of velocity lag falsified;
paper_robust's proven at the rates and lags it is designed for), refused when declared
badly."""

from __future__ import annotations

import json
import math

import pytest

from dcl_sym import CONTROLLERS
from dcl_sym.core.checks import MarginClaim
from dcl_sym.verify.claims import all_claims, margin_claims
from dcl_sym.verify.margin_claims import verify_margin_claim
from dcl_sym.verify.margins import MarginOptions
from dcl_sym.verify.report import TABLE_WIDTH, format_row

#: Few frozen points: the paper's loop is the same along the reference to 1e-3.
FEW = MarginOptions(points=4)


def test_the_paper_declares_its_margin_claims_and_they_are_decided():
    declared = [(controller.name, claim.id) for controller, claim in margin_claims()]
    assert declared == [("paper", "paper_inner_lti"), ("paper", "paper_1khz"),
                        ("paper", "paper_1khz_lag1"), ("paper_robust", "robust_inner"),
                        ("paper_robust", "robust_1khz_lag1"),
                        ("paper_robust", "robust_1khz_lag2"),
                        ("paper_robust", "robust_500_lag1"),
                        ("paper_robust", "robust_act2ms"),
                        ("paper_robust_i", "robust_i_1khz_lag1")]
    assert not {claim.id for _, claim in margin_claims()} & {c.id for c in all_claims()}
    results = {claim.id: verify_margin_claim(controller, claim, FEW)
               for controller, claim in margin_claims()}
    assert {k: r.status for k, r in results.items()} == {
        "paper_inner_lti": "proven", "paper_1khz": "proven",
        "paper_1khz_lag1": "falsified", "robust_inner": "proven",
        "robust_1khz_lag1": "proven", "robust_1khz_lag2": "proven",
        "robust_500_lag1": "proven", "robust_act2ms": "proven",
        # at 4 frozen points; the report's points include the figure-eight's inflections,
        # where its estimates' frozen mode exceeds 1 by 1e-5 (falsified there)
        "robust_i_1khz_lag1": "proven"}
    lag = results["paper_1khz_lag1"]
    assert lag.summary.startswith("fails: spectral radius 1.117")
    assert lag.summary.endswith("proven in ball arithmetic")  # the enclosure's lower bound
    assert lag.numbers["enclosed"]["verdict"] == "refuted"
    # the proven radius is the numeric one, up to the enclosure's width
    sampled = results["paper_1khz"].numbers
    assert sampled["spectral_radius"] <= sampled["enclosed"]["worst_upper"] < 1
    assert sampled["enclosed"]["worst_upper"] - sampled["spectral_radius"] < 1e-9
    bound = sampled["enclosed"]["worst_upper"]
    assert f"proven: at most {bound:.6g}" in results["paper_1khz"].summary
    assert results["robust_inner"].numbers["enclosed"]["worst_upper"] < 0
    assert lag.counterexample["spectral_radius"] == pytest.approx(1.117, abs=2e-3)
    entry = json.loads(json.dumps(lag.as_json()))
    assert entry["numbers"]["spectral_radius"] > 1 and entry["numbers"]["rate_hz"] == 1000
    assert results["paper_inner_lti"].numbers["damping"] == pytest.approx(0.0522, abs=1e-4)
    for result in results.values():
        assert max(map(len, format_row(result).splitlines())) <= TABLE_WIDTH


@pytest.mark.parametrize("kwargs, match", [
    ({"rate": -1.0}, "`rate` must be a finite number >= 0"),
    ({"rate": 0.0, "delay": 1}, "needs a sample rate > 0"),
    ({"rate": 1000.0, "delay": 1.5}, "`delay` must be a whole number"),
    ({"rate": 1000.0, "measurement": "x"}, "`measurement` must be one of"),
    ({"rate": 1000.0, "lag": -0.002}, "`lag` must be a finite number >= 0, got -0.002"),
    ({"rate": 1000.0, "lag": math.inf}, "`lag` must be a finite number >= 0, got inf"),
    ({"rate": 1000.0, "jitter": 1.0}, "`jitter` must be a finite number >= 0 and < 1"),
    ({"lag": 0.002}, "`lag` is claimed of the sampled loop and needs a sample rate > 0"),
])
def test_margin_claims_refuse_bad_declarations(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MarginClaim("bad", "(4)", **kwargs)


def test_an_actuator_lag_and_a_jitter_are_decided_through_the_same_machinery():
    paper = CONTROLLERS["paper"]
    # the paper's velocity delay margin is 0.197 ms; at 10 kHz one sample of lag (0.1 ms)
    # is stable; +-10 % jitter adds at most 0.02 ms (bound 0.12 ms), +-50 % 0.1 ms (0.2 ms)
    two = MarginOptions(points=2)
    held = verify_margin_claim(paper, MarginClaim("j10", "(4)", rate=1e4, delay=1,
                                                  jitter=0.1), two)
    assert held.status == "holds-numerically"  # the delay margin is numeric
    assert held.numbers["delay_requirement"]["bound"] == pytest.approx(1.2e-4)
    assert "the margin exceeds it" in held.detail
    short = verify_margin_claim(paper, MarginClaim("j50", "(4)", rate=1e4, delay=1,
                                                   jitter=0.5), two)
    assert short.status == "falsified" and short.summary.startswith(
        "fails: the delay margin is below the delay bound of +-0.5 jitter")
    assert short.counterexample["delay_bound"] == pytest.approx(2e-4)
    assert short.counterexample["delay_margin"] == pytest.approx(1.97e-4, abs=1e-6)
    assert "a 2 ms actuator lag" in MarginClaim("a", "(4)", rate=1e3, lag=0.002).statement

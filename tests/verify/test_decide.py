"""The one interface that decides every kind of claim, its cache and its parallel run."""

from __future__ import annotations

import pickle
from dataclasses import replace

import casadi as ca
import pytest

from dcl_sym.core.checks import Check, CheckKind, Claim, Status
from dcl_sym.errors import ParameterError
from dcl_sym.verify.claims import all_claims, margin_claims
from dcl_sym.verify.decide import decide, decide_all
from dcl_sym.verify.engine import ClaimResult, VerifyOptions

FAST = VerifyOptions(samples=200, starts=1)
x = ca.SX.sym("x")


def _cheap():
    """Claims decided in well under a second: proven, falsified (with a counterexample)
    and conditional."""
    wanted = ("eq5", "Mbar_spd", "V1_pd", "eq13")
    by_id = {c.id: c for c in all_claims() if c.id in wanted}
    return [by_id[i] for i in wanted]


def test_check_kinds_are_a_closed_set():
    assert Check("zero", "x - x = 0", x - x).kind is CheckKind.ZERO
    with pytest.raises(ParameterError, match=r"check `typo`: kind` must be one of "
                                             r"\('zero', 'nonpositive'\), got 'nonpos'"):
        Check("nonpos", "typo", -x**2)


def test_a_status_outside_the_set_is_refused():
    claim = Claim("c", "-", "s", (Check("zero", "0 = 0", ca.SX(0)),))
    assert ClaimResult(claim, "proven", "").status is Status.PROVEN
    with pytest.raises(ValueError, match="'proved' is not a valid Status"):
        ClaimResult(claim, "proved", "")


def test_one_interface_decides_every_kind_and_refuses_others():
    square = Claim("sq", "-", "x^2 >= 0", (Check("nonpositive", "-x^2 <= 0", -x**2),))
    assert decide(square, FAST).status is Status.PROVEN
    _, margin = margin_claims()[0]
    assert margin.controller is not None
    with pytest.raises(ParameterError, match="names no controller"):
        decide(replace(margin, controller=None), FAST)
    with pytest.raises(ParameterError, match="no decision procedure for a claim of type str"):
        decide("eq5", FAST)


def test_an_unchanged_claim_is_taken_from_its_certificate(tmp_path, monkeypatch):
    claims = _cheap()
    first = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    stored = sorted(tmp_path.glob("*.pkl"))
    assert len(stored) == len(claims)
    import dcl_sym.verify.decide as module

    def searched(claim, opts):
        raise AssertionError(f"{claim.id} searched again")

    monkeypatch.setitem(module.PROCEDURES, Claim,
                        replace(module.PROCEDURES[Claim], decide=searched))
    shown = []
    again = decide_all(claims, FAST, jobs=1, cache=tmp_path, progress=shown.append)
    assert [r.as_json() for r in again] == [r.as_json() for r in first]
    assert [r.claim.id for r in shown] == [c.id for c in claims]


def test_a_certificate_that_fails_its_recheck_is_decided_afresh(tmp_path):
    claims = _cheap()[3:]  # eq13: conditional, its counterexample needs d != 0
    (first,) = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    assert first.counterexample["d"] != 0
    (path,) = tmp_path.glob("*.pkl")
    outcome = pickle.loads(path.read_bytes())
    failing = next(c for c in outcome.checks if not c.ok)
    for point in (failing.counterexample, outcome.counterexample):
        point["d"] = 0.0  # where (13) holds: no longer a counterexample
    path.write_bytes(pickle.dumps(outcome))
    (again,) = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    assert again.as_json() == first.as_json()
    outcome.status = Status.PROVEN  # a verdict that its failing check contradicts
    path.write_bytes(pickle.dumps(outcome))
    assert decide_all(claims, FAST, jobs=1, cache=tmp_path)[0].as_json() == first.as_json()
    path.write_bytes(b"not a pickle")
    (third,) = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    assert third.as_json() == first.as_json()


def test_a_changed_claim_has_another_key(tmp_path):
    (claim,) = _cheap()[:1]
    decide_all([claim], FAST, jobs=1, cache=tmp_path)
    changed = replace(claim, checks=(replace(claim.checks[0], expr=claim.checks[0].expr + 1e-3),))
    (result,) = decide_all([changed], FAST, jobs=1, cache=tmp_path)
    assert result.status is Status.FALSIFIED
    assert len(list(tmp_path.glob("*.pkl"))) == 2


def test_in_parallel_the_verdicts_are_the_same_in_report_order():
    claims = _cheap()
    serial = decide_all(claims, FAST, jobs=1)
    shown = []
    parallel = decide_all(claims, FAST, jobs=2, progress=shown.append)
    assert [r.as_json() for r in parallel] == [r.as_json() for r in serial]
    assert [r.claim.id for r in shown] == [c.id for c in claims]
    with pytest.raises(ParameterError, match="`jobs` must be an integer >= 1, got 0"):
        decide_all(claims, FAST, jobs=0)


def test_a_region_claim_s_quadratic_form_is_part_of_its_key():
    from dcl_sym.verify.claims import region_claims
    from dcl_sym.verify.decide import _key

    (claim,) = [c for _, c in region_claims() if c.quadratic is not None]

    def scaled(g):
        form = claim.quadratic(g)
        return {**form, "Q": 2 * form["Q"]}

    assert _key(claim, FAST) == _key(replace(claim), FAST)
    assert _key(claim, FAST) != _key(replace(claim, quadratic=scaled), FAST)


def test_the_torque_side_s_effort_is_the_verifier_s_and_part_of_the_key():
    from dcl_sym.verify.claims import region_claims
    from dcl_sym.verify.decide import _key, level_effort

    harder = replace(FAST, region_levels=(0.01, 0.005), region_evaluations=20000)
    effort = level_effort(harder)
    assert effort.torque_levels == (0.01, 0.005) and effort.torque_evaluations == 20000
    assert level_effort(None).torque_levels == VerifyOptions().region_levels == (0.003,)
    (claim,) = [c for _, c in region_claims() if c.quadratic is not None]
    assert _key(claim, FAST) != _key(claim, harder)


def test_a_margin_claim_that_contradicts_its_own_figures_is_decided_afresh(tmp_path):
    from dcl_sym.verify.margin_claims import recheck_margin_claim

    by_id = {c.id: c for _, c in margin_claims()}
    claims = [by_id["paper_1khz"], by_id["paper_inner_lti"]]  # sampled; continuous, exact
    first = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    assert [r.status for r in first] == [Status.PROVEN, Status.PROVEN]
    assert all(recheck_margin_claim(c, r) for c, r in zip(claims, first, strict=True))
    sampled = first[0]
    point = sampled.numbers["enclosed"]["points"][0]
    for broken in (
        replace(sampled, status=Status.FALSIFIED),  # a verdict its figures contradict
        replace(sampled, numbers={**sampled.numbers, "stable": False}),
        replace(sampled, numbers={**sampled.numbers, "enclosed": {
            **sampled.numbers["enclosed"],
            "points": [{**point, "radius_upper": 1.5}]}}),  # a bound above 1: not proven
        replace(sampled, numbers=None),
    ):
        assert not recheck_margin_claim(claims[0], broken)
    assert not recheck_margin_claim(claims[1], replace(first[1], counterexample={"t": 0.0}))
    (path,) = [p for p in tmp_path.glob("*.pkl")
               if pickle.loads(p.read_bytes()).numbers.get("rate_hz") == 1000.0]
    path.write_bytes(pickle.dumps(replace(sampled, claim=None, status=Status.FALSIFIED)))
    again = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    assert [r.as_json() for r in again] == [r.as_json() for r in first]


def test_a_second_run_on_the_same_cache_waits_and_takes_the_first_runs_results(
        tmp_path, monkeypatch):
    import fcntl
    import multiprocessing
    import time

    import dcl_sym.verify.decide as module

    claims = _cheap()[:1]
    real = module.decide

    def slow(claim, opts):  # the first run holds the cache for a while
        time.sleep(1.5)
        return real(claim, opts)

    def first_run():
        monkeypatch.setattr(module, "decide", slow)
        decide_all(claims, FAST, jobs=1, cache=tmp_path)

    child = multiprocessing.get_context("fork").Process(target=first_run)
    child.start()
    lock = tmp_path / "results.lock"
    held = False
    while child.is_alive() and not held:  # until the first run holds the lock
        if lock.exists():
            with open(lock, "a") as fh:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    fcntl.flock(fh, fcntl.LOCK_UN)
                except BlockingIOError:
                    held = True
        time.sleep(0.01)
    assert held, "the first run never held the cache's lock"
    decided = []
    monkeypatch.setattr(module, "decide", lambda c, o: decided.append(c) or real(c, o))
    (result,) = decide_all(claims, FAST, jobs=1, cache=tmp_path)
    child.join()
    assert child.exitcode == 0
    assert decided == []  # it waited, then took the stored result
    assert result.status is Status.PROVEN

import csv
import json
import math
import shlex
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.errors import SweepError
from dcl_sym.sim.limits import reference_start
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.studies import sweep as sweep_module
from dcl_sym.studies.roa import (
    BOX,
    certified_set,
    composite_at_starts,
    parse_box,
    run_roa,
    wilson_interval,
)
from dcl_sym.studies.sweep import Variation, plan

#: The paper's controller under an 80 N m limit, no disturbance steps, 4 s: some starts
#: of the default box settle in time, some do not.
PAPER = CONTROLLERS["paper"]
LIMITED = ["actuators.tau_max=80", "disturbance.left.steps=[]",
           "disturbance.right.steps=[]", "simulation.T=4"]


@pytest.fixture(scope="module")
def study(simulator, tmp_path_factory):
    out = tmp_path_factory.mktemp("roa")
    base = with_overrides(paper_scenario(), LIMITED)
    return out, base, run_roa(base, out, samples=6, grid=3, workers=1, progress=False,
                              cache_dir=simulator.cache_dir)


def test_the_box_defaults_and_takes_ranges():
    assert parse_box([]) == BOX == {"x_e": (-3.0, 3.0), "y_e": (-3.0, 3.0),
                                    "theta_e": (-3.1, 3.1)}
    assert parse_box(["theta_e=-1:1.5"])["theta_e"] == (-1.0, 1.5)


@pytest.mark.parametrize(("text", "message"), [
    ("z_e=0:1", "`--box` names one of x_e, y_e, theta_e, got 'z_e'"),
    ("x_e=0", r"`--box x_e` must be lo:hi \(numbers, m\), got '0'"),
    ("y_e=a:1", r"`--box y_e` must be lo:hi \(numbers, m\), got 'a:1'"),
    ("theta_e=1:1", "`--box theta_e` must be lo:hi with finite lo < hi, got '1:1'"),
    ("x_e=-inf:1", "finite lo < hi"),
])
def test_a_bad_box_is_refused_naming_it(text, message):
    with pytest.raises(SweepError, match=message):
        parse_box([text])


def test_a_range_given_twice_is_refused():
    with pytest.raises(SweepError, match="`--box x_e` is given twice \\('x_e=0:1' and "
                       "'x_e=0:2'\\)"):
        parse_box(["x_e=0:1", "theta_e=0:1", "x_e=0:2"])


def test_wilson_interval():
    # by hand from Wilson (1927), z = 1.96: 196 of 200, 0 of 10, 10 of 10
    assert wilson_interval(196, 200) == pytest.approx((0.94971, 0.99220), abs=1e-5)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27754), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72246, 1.0), abs=1e-5)
    with pytest.raises(ValueError, match="need 0 <= k <= n and n >= 1, got k = 3, n = 2"):
        wilson_interval(3, 2)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"samples": 0}, "`samples` must be an integer >= 1, got 0"),
    ({"samples": 2.5}, "`samples` must be an integer >= 1, got 2.5"),
    ({"samples": 4, "grid": 100_000}, "this study of 20,000,000,004 runs"),
    ({"samples": 2, "grid": 1}, r"`grid` must be an integer >= 2 \(points per axis\), got 1"),
    ({"samples": 2, "box": {"x_e": (0, 1)}}, "`box` must give the range of each of"),
])
def test_bad_study_settings_are_refused_before_any_run(tmp_path, kwargs, message):
    with pytest.raises(SweepError, match=message):
        run_roa(paper_scenario(), tmp_path, **kwargs)
    assert not any(tmp_path.iterdir())


def test_the_table_holds_every_run_and_the_summary_its_counts(study):
    out, base, result = study
    with open(out / "roa.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["part", "x_e [m]", "y_e [m]", "theta_e [rad]", "settled",
                             "settling_time [s]", "peak_torque [N m]", "reason"]
    parts = [r["part"] for r in rows]
    assert parts == ["box"] * 6 + ["slice_y_theta"] * 9 + ["slice_x_y"] * 9
    box = [r for r in rows if r["part"] == "box"]
    # the box's points are the sweep's Latin hypercube of the three errors (same seed)
    points, _ = plan(base, [Variation(f"initial.{n}", low=lo, high=hi)
                            for n, (lo, hi) in BOX.items()], samples=6)
    assert [float(r["x_e [m]"]) for r in box] == [p["initial.x_e"] for p in points]
    settled = [r["settled"] == "1" for r in box]
    assert sum(settled) == result.settled
    for r in rows:  # settled: a settling time within T; else none
        time = float(r["settling_time [s]"])
        assert (r["settled"] == "1") == (math.isfinite(time) and time <= base.T)
        assert float(r["peak_torque [N m]"]) <= 80.0
    summary = json.loads((out / "roa.json").read_text())
    assert summary["samples"] == 6 and summary["settled"] == result.settled
    assert summary["fraction"] == result.fraction
    assert summary["interval_95"] == list(wilson_interval(result.settled, 6))
    assert summary["tau_max"] == [80.0, 80.0] and summary["controller"] == "paper"


def test_each_slice_is_a_grid_through_the_middle_of_the_box(study):
    out, _, result = study
    with open(out / "roa.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    cuts = {"slice_y_theta": ("x_e [m]", ("y_e [m]", "theta_e [rad]"), BOX["y_e"]),
            "slice_x_y": ("theta_e [rad]", ("x_e [m]", "y_e [m]"), BOX["x_e"])}
    for part, (fixed, axes, span) in cuts.items():
        mine = [r for r in rows if r["part"] == part]
        assert {float(r[fixed]) for r in mine} == {0.0}
        assert sorted({float(r[axes[0]]) for r in mine}) == [span[0], 0.0, span[1]]
        stem = part.removeprefix("slice_")
        times = result.slices[stem]["settling_time"]
        assert times.shape == (3, 3)
        assert result.slices[stem]["settled"] == sum(r["settled"] == "1" for r in mine)
        # rows of the image along the second axis: cell (i, j) is (axes[0][j], axes[1][i])
        corner = next(r for r in mine if float(r[axes[0]]) == span[0]
                      and float(r[axes[1]]) == max(float(s[axes[1]]) for s in mine))
        assert (corner["settled"] == "1") == bool(np.isfinite(times[2, 0]))


def test_the_figures_are_written(study):
    out, _, result = study
    for stem in ("y_theta", "x_y"):
        path = out / f"roa_{stem}.png"
        assert path in result.paths and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_nothing_settles_in_too_short_a_run(simulator, tmp_path):
    base = with_overrides(paper_scenario(), [*LIMITED, "simulation.T=0.05"])
    result = run_roa(base, tmp_path, samples=3, grid=2, workers=1, progress=False,
                     cache_dir=simulator.cache_dir)
    assert result.settled == 0 and result.fraction == 0.0 and result.interval[0] == 0.0
    assert all(s["settled"] == 0 for s in result.slices.values())


def test_roa_command_prints_the_settled_fraction(simulator, tmp_path, capsys):
    argv = ["roa", *(a for s in LIMITED for a in ("--set", s)), "--controller", "kanayama_pi",
            "--samples", "3", "--grid", "2", "--box", "x_e=-0.5:0.5", "--workers", "1",
            "--no-progress", "--cache", str(simulator.cache_dir), "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "settled fraction of the box: " in out and " of 3 = " in out
    assert "slice (y_e, theta_e) at x_e = 0: " in out and "of 4 settle" in out
    summary = json.loads((tmp_path / "r" / "roa.json").read_text())
    assert summary["controller"] == "kanayama_pi" and summary["box"]["x_e"] == [-0.5, 0.5]
    assert main([*argv[:-1], str(tmp_path / "r2"), "--box", "y_e=1:0"]) == 2
    assert "`--box y_e` must be lo:hi with finite lo < hi, got '1:0'" in capsys.readouterr().err


def test_every_start_inside_the_certified_set_settles(simulator, tmp_path):
    # the paper's region claim (verify.region) at the level make verify reports, against
    # the sampled study at its settings: 80 N m, the base disturbances, the figure-eight,
    # the robot starting at the reference's velocity (inside the set the velocity error
    # is small); a box of small errors, so that some starts are inside the set
    base = with_overrides(paper_scenario(), LIMITED[:-1] + ["simulation.T=15"])
    base = replace(base, nu0=tuple(reference_start(base.reference)[2:4]))
    claim, level = certified_set(base)
    assert claim is PAPER.region_claims[0] and level > 10 * claim.floor
    box = {"x_e": (-0.1, 0.1), "y_e": (-0.1, 0.1), "theta_e": (-0.1, 0.1)}
    study = run_roa(base, tmp_path, samples=16, grid=3, box=box, workers=1, progress=False,
                    cache_dir=simulator.cache_dir, certified=(claim, level))
    with open(tmp_path / "roa.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["part"] == "box"]
    starts = [[float(r[k]) for k in ("x_e [m]", "y_e [m]", "theta_e [rad]")] for r in rows]
    inside = composite_at_starts(base, claim, starts) < level
    assert 0 < inside.sum() < len(rows)  # the check can fail: some starts are inside
    assert all(r["settled"] == "1" for r, i in zip(rows, inside, strict=True) if i)
    found = json.loads((tmp_path / "roa.json").read_text())["certified"]
    assert found["inside"] == found["inside_settled"] == study.certified["inside"] == \
        inside.sum()
    middle = study.slices["y_theta"]
    assert middle["W"].shape == (3, 3) and found["slices"]["y_theta"]["inside"] >= 1
    assert found["slices"]["y_theta"]["inside"] == found["slices"]["y_theta"]["inside_settled"]


@pytest.mark.parametrize(("setting", "message"), [
    ("actuators.tau_max=60", "actuators.tau_max = 80"),
    ("disturbance.left.base=10", "disturbance.left = 20, disturbance.right = 25 N m without steps"),
    ("gains.k1=3", "the default robot, plant and gains"),
    ("reference.name=circle", "reference.name = figure_eight"),
])
def test_the_certified_set_needs_the_claims_settings(setting, message):
    base = with_overrides(paper_scenario(), LIMITED[:-1] + [setting])
    with pytest.raises(SweepError, match=f"`--certified` needs the settings of `paper_region`: "
                       f".*{message}"):
        certified_set(base)
    robust = with_overrides(paper_scenario(), ["controller.name=kanayama_pi"])
    with pytest.raises(SweepError, match="controller `kanayama_pi` declares no region claim"):
        certified_set(robust)


def test_a_decided_level_is_taken_without_a_search_and_still_needs_the_settings(monkeypatch):
    from dcl_sym.studies import roa

    def no_search(*args, **kwargs):
        raise AssertionError("the search ran for a level that was given")

    monkeypatch.setattr(roa, "certify_region", no_search)
    base = with_overrides(paper_scenario(), LIMITED[:-1])
    assert certified_set(base, level=0.125) == (PAPER.region_claims[0], 0.125)
    with pytest.raises(SweepError, match="actuators.tau_max = 80"):
        certified_set(with_overrides(base, ["actuators.tau_max=60"]), level=0.125)


@pytest.mark.parametrize("stopped", [1, 2], ids=["in the box", "in the first slice"])
def test_an_interrupted_study_resumes_from_its_phase(study, simulator, tmp_path, capsys,
                                                     monkeypatch, stopped):
    out, _, _ = study
    real, calls = sweep_module.run_batch, []

    def interrupted(scenarios, sim):
        calls.append(1)
        if len(calls) == stopped:
            raise KeyboardInterrupt
        return real(scenarios, sim)

    monkeypatch.setattr(sweep_module, "run_batch", interrupted)
    argv = ["roa", *(a for s in LIMITED for a in ("--set", s)), "--samples", "6", "--grid",
            "3", "--workers", "1", "--no-progress", "--cache", str(simulator.cache_dir),
            "--out", str(tmp_path / "r")]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and "interrupted: the finished batches of its " in err
    command = err.strip().splitlines()[-1].split("to continue: ")[1]
    assert shlex.split(command)[1:] == [*argv, "--resume"]
    # not again without --resume, which says what to do
    monkeypatch.setattr(sweep_module, "run_batch", real)
    assert main(argv) == 2
    assert "already holds a study (its box" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    assert (tmp_path / "r" / "roa.csv").read_text() == (out / "roa.csv").read_text()


def test_nothing_to_resume_is_said_before_any_run(tmp_path):
    with pytest.raises(SweepError, match="nothing to resume in .*: no part of a study"):
        run_roa(paper_scenario(), tmp_path, samples=2, grid=2, resume=True)
    assert not any(tmp_path.iterdir())


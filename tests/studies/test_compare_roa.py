import csv

import pytest

from dcl_sym.cli import main
from dcl_sym.errors import SweepError
from dcl_sym.studies.compare import run_comparison
from dcl_sym.studies.compare_roa import ROA_SETTINGS, compare_regions, roa_base

#: The comparison's settings over 4 s instead of 15 (small studies of the tests).
SHORT = (*ROA_SETTINGS[:-1], "simulation.T=4")


def test_each_controller_gets_its_study_a_row_and_a_panel(simulator, tmp_path):
    studies, paths = compare_regions(["paper", "kanayama_ct"], tmp_path, samples=3, grid=2,
                                     settings=SHORT, cache_dir=simulator.cache_dir,
                                     workers=1)
    assert list(studies) == ["paper", "kanayama_ct"]
    assert paths == [tmp_path / "roa.csv", tmp_path / "roa_controllers.png"]
    with open(tmp_path / "roa.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["controller"] for r in rows] == ["paper", "kanayama_ct"]
    for row, study in zip(rows, studies.values(), strict=True):
        assert int(row["samples"]) == 3 and int(row["settled"]) == study.settled
        assert float(row["tau_max [N m]"]) == 80.0 and float(row["T [s]"]) == 4.0
        assert int(row["slice_runs"]) == 4
        assert float(row["low_95"]) <= float(row["fraction"]) <= float(row["high_95"])
    for name in studies:
        assert (tmp_path / "roa" / name / "roa.json").exists()
    assert (tmp_path / "roa_controllers.png").stat().st_size > 10_000


def test_the_base_is_the_papers_scenario_under_the_limit_with_the_controller():
    base = roa_base("deluca_ct")
    assert base.controller == "deluca_ct" and base.tau_max == (80.0, 80.0) and base.T == 15
    assert not base.left.steps and not base.right.steps
    assert (base.left.base, base.right.base) == (20.0, 25.0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"roa": -1}, r"`roa` must be an integer >= 0 \(starts per controller\), got -1"),
    ({"roa": 2, "roa_grid": 1}, "`roa_grid` must be an integer >= 2, got 1"),
])
def test_bad_roa_settings_are_refused_before_any_run(tmp_path, kwargs, message):
    with pytest.raises(SweepError, match=message):
        run_comparison("paper", "paper", tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()


def test_the_command_prints_each_controllers_region(simulator, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["compare", "--controllers", "kanayama_ct", "--scenarios", "paper", "--roa",
                 "2", "--roa-grid", "2", "--out", str(out), "--cache",
                 str(simulator.cache_dir)])
    assert code == 0, capsys.readouterr().err
    printed = capsys.readouterr().out
    assert "region of attraction, kanayama_ct" in printed and " of 2 starts settle" in printed
    assert (out / "roa_controllers.png").exists() and (out / "roa.csv").exists()

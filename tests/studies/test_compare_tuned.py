"""``dcl-sym compare --tuned-by``: every controller tuned by one scenario's requirements,
its row at the tuned gains or naming the binding requirement, the tunings kept and
reused for the same problem and made again for another (a tiny budget: the machinery,
not the designs)."""

import csv
import json
import math
import re
import tomllib

import pytest

from dcl_sym.cli import main
from dcl_sym.sim.scenario_toml import load_scenario

#: kanayama_ct (a static law: a small library) on 2 s at 500 Hz, one sample of lag, no
#: disturbance, its own gains alone (no exploration), the nominal plant alone.
CONFIG = """
controller = { name = "kanayama_ct" }
simulation = { T = 2.0, controller_rate = 500.0 }
disturbance = { left = { base = 0.0, steps = [] }, right = { base = 0.0, steps = [] } }
sensors = { delay = 1 }
actuators = { tau_max = 60.0 }
requirements = { transient = 1.0, margin_factor = 1.0 }
tuning = { candidates = 0, iterations = 0, points = 2, substeps = 1 }
"""


def _compare(config, out, cache, *extra):
    return main(["compare", "--controllers", "kanayama_ct", "--tuned-by", str(config),
                 "--transient", "1", "--out", str(out), "--cache", str(cache), "--no-figures",
                 *extra])


def _rows(out):
    with open(out / "compare.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    (path := tmp_path_factory.mktemp("tuned_by") / "small.toml").write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def first(config, tmp_path_factory, simulator):
    """The folder of a first comparison, its tuning made."""
    out = tmp_path_factory.mktemp("compare_tuned_by")
    assert _compare(config, out, simulator.cache_dir) == 0
    return out


def test_the_tuned_row_is_the_tunings_own_run(first, capsys):
    rows = _rows(first)
    assert [(r["scenario"], r["controller"], r["gains"], r["status"]) for r in rows] == [
        ("small", "kanayama_ct", "default", "ok"), ("small", "kanayama_ct", "tuned-by", "ok")]
    tuned = first / "tuned_by" / "kanayama_ct.toml"
    record = load_scenario(tuned)  # the tuned file is a scenario dcl-sym runs
    assert record.controller == "kanayama_ct"
    achieved = tomllib.loads(tuned.read_text())["tuning"]["record"]
    # compare's run at the gains read back from the file is the tuning's nominal run
    assert float(rows[1]["rms_position_error [m]"]) == achieved["nominal_rms_position_error"]
    assert float(rows[1]["peak_torque [N m]"]) == achieved["nominal_peak_torque"]
    kept = json.loads((first / "tuned_by" / "tuned_by.json").read_text())["controllers"]
    assert kept["kanayama_ct"]["status"] == "tuned"
    assert "tuned-by" in (first / "compare.md").read_text()


def test_a_rerun_reuses_the_tuning_and_another_requirement_tunes_again(config, first,
                                                                     simulator, capsys):
    tuned = first / "tuned_by" / "kanayama_ct.toml"
    before, stamp = _rows(first), tuned.stat().st_mtime_ns
    capsys.readouterr()
    assert _compare(config, first, simulator.cache_dir) == 0
    assert "kanayama_ct: tuned, kept from" in capsys.readouterr().out
    assert tuned.stat().st_mtime_ns == stamp and _rows(first) == before
    # the kept gains are read from the tuned file: other gains there, another row
    tuned.write_text(re.sub(r"\nK_x = [^\n]+\n", "\nK_x = 5.0\n", tuned.read_text(),
                            count=1))
    assert load_scenario(tuned).gains.K_x == 5.0
    assert _compare(config, first, simulator.cache_dir) == 0
    default, other = _rows(first)
    assert other["gains"] == "tuned-by" and "kept from" in capsys.readouterr().out
    assert other["rms_position_error [m]"] != default["rms_position_error [m]"]
    # a peak torque no run can keep: the row names the binding requirement
    assert _compare(config, first, simulator.cache_dir, "--tuned-by-set",
                    "requirements.peak_torque=0.5") == 0
    text = capsys.readouterr().out
    assert "kept from" not in text and "1 tunings by requirements infeasible" in text
    row = _rows(first)[1]
    assert (row["gains"], row["status"]) == ("tuned-by", "infeasible")
    assert "`requirements.peak_torque`" in row["note"]
    entry = json.loads((first / "tuned_by" / "tuned_by.json").read_text())[
        "controllers"]["kanayama_ct"]
    assert entry["binding"] == "requirements.peak_torque"
    assert math.isfinite(entry["best"]) and entry["best"] > 0.5  # the lowest peak torque
    assert "**infeasible** [1]" in (first / "compare.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--tuned-by-set", "tuning.candidates=1"], "--tuned-by-set needs --tuned-by"),
    (["--tuned-by", "no/such.toml"], "no/such.toml"),
])
def test_bad_tuned_by_input_is_one_message(tmp_path, capsys, argv, message):
    assert main(["compare", "--controllers", "kanayama_ct", "--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_bad_tuning_setting_is_refused_before_any_run(config, tmp_path, simulator,
                                                        capsys):
    assert _compare(config, tmp_path, simulator.cache_dir, "--tuned-by-set",
                    "tuning.candidates=-1") == 2
    assert "candidates" in capsys.readouterr().err
    assert not (tmp_path / "tuned_by").exists() and not (tmp_path / "compare.csv").exists()

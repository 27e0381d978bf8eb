"""Tests for :mod:`dcl_sym.sim.results`: the record saved as .npz and .csv."""

import json
from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.errors import OutputPathError
from dcl_sym.sim.results import check_record_path
from dcl_sym.sim.scenario import Disturbance
from tests.sim.conftest import SHORT


def test_save_npz_writes_every_array_the_metrics_and_their_units(simulator, tmp_path):
    result = simulator.run(SHORT)
    path = result.save(tmp_path / "run.npz")
    data = np.load(path)
    for name in result.ARRAYS:
        assert np.array_equal(data[name], getattr(result, name))
    assert json.loads(str(data["scenario"]))["gains"]["mu"] == 2000.0
    assert json.loads(str(data["metrics"]))["settling_time"] == result.metrics["settling_time"]
    assert json.loads(str(data["metric_units"]))["peak_torque"] == "N m"


def test_save_csv_has_a_header_with_units(simulator, tmp_path):
    result = simulator.run(replace(SHORT, record_dt=0.01))
    path = result.save(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["t [s]", "x [m]", "y [m]", "theta [rad]"]
    assert "tau_l [N m]" in header and "omega [rad/s]" in header
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (len(result.t), len(header))
    assert np.array_equal(table[:, 0], result.t)
    assert np.array_equal(table[:, header.index("tau_r [N m]")], result.tau[:, 1])
    side = json.loads((tmp_path / "run.csv.metrics.json").read_text())
    assert side["units"]["settling_time"] == "s" and "settling_time" in side["metrics"]


def test_other_extensions_are_refused(simulator, tmp_path):
    result = simulator.run(replace(SHORT, T=0.1, left=Disturbance(20.0), right=Disturbance(25.0)))
    with pytest.raises(OutputPathError, match=r"`.*run.txt` must end in .npz or .csv, got .txt"):
        result.save(tmp_path / "run.txt")
    assert not list(tmp_path.iterdir())


def test_the_suffix_is_compared_in_any_case(simulator, tmp_path):
    result = simulator.run(replace(SHORT, T=0.1, left=Disturbance(20.0), right=Disturbance(25.0)))
    with np.load(result.save(tmp_path / "run.NPZ")) as data:
        assert np.array_equal(data["t"], result.t)
    assert result.save(tmp_path / "run.Csv") == tmp_path / "run.Csv"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.Csv", "run.Csv.metrics.json",
                                                         "run.NPZ"]


def test_a_record_and_its_side_file_are_checked_together(tmp_path):
    (tmp_path / "run.csv.metrics.json").mkdir()
    with pytest.raises(OutputPathError, match=r"`.*run.csv.metrics.json`, where the metrics "
                                              r"of `.*run.csv` go, is not a file"):
        check_record_path(tmp_path / "run.csv")
    assert check_record_path(tmp_path / "run.npz") == (tmp_path / "run.npz",)

"""``dcl-sym pil``: its checks before any work, its outputs and its exit codes."""

import json

import pytest

from dcl_sym.cli import main
from dcl_sym.studies import pil

MISSING = pil.missing_tools()
pytestmark = pytest.mark.toolchain

#: The paper's scenario over 0.2 s (its disturbance steps start later).
SHORT = ["--set", "simulation.T=0.2", "--set", "disturbance.left.steps=[]",
         "--set", "disturbance.right.steps=[]"]


@pytest.mark.parametrize("argv, message", [
    (["--controller", "nope"], "`--controller` must be one of paper, "),
    (["--rate", "7"], "`rate` must divide the 168 MHz clock"),
    (["--samples", "500", *SHORT], "`samples` must be at most the scenario's 200 samples"),
    (["--glitch", "500:nan", "--samples", "20"], "`glitches` must be distinct"),
    (["--set", "robot.m=-1"], "`m` must be > 0"),
])
def test_a_bad_request_exits_2_before_any_work(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(pil, "run_pil", lambda *a, **k: pytest.fail("the run started"))
    assert main(["pil", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_bad_glitch_and_a_file_as_out_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["pil", "--glitch", "x", "--out", str(tmp_path)])
    assert stop.value.code == 2 and "must be SAMPLE:KIND" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main(["pil", "--out", str(tmp_path / "file")]) == 2
    assert "is a file; give a folder" in capsys.readouterr().err


def test_without_qemu_it_names_the_install_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    assert main(["pil", "--samples", "10", "--out", str(tmp_path)]) == 2
    assert "`apt-get install qemu-system-arm`" in capsys.readouterr().err


@pytest.mark.skipif(MISSING is not None, reason=f"{MISSING}")
def test_a_run_prints_the_figures_and_writes_them(tmp_path, capsys):
    out = tmp_path / "pil"
    assert main(["pil", "--samples", "30", *SHORT, "--glitch", "12:far", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "torques bit-identical to the host f32 step" in printed
    assert "IMPLAUSIBLE_INPUT 1, OK 29" in printed and f"wrote {out / 'pil.json'}" in printed
    figures = json.loads((out / "pil.json").read_text())
    assert figures["bit_identical"] and figures["samples"] == 30
    assert figures["actions"] == {"apply": 29, "coast": 1}
    assert len((out / "pil_samples.csv").read_text().splitlines()) == 31

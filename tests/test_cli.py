import errno
import hashlib
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dcl_sym.cli import main
from dcl_sym.codegen import library
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper import claims
from dcl_sym.controllers.paper import printed as paper
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.errors import (
    DclError,
    LibraryError,
    MarginError,
    OutputPathError,
    ParameterTypeError,
    ScenarioError,
    SweepError,
)
from dcl_sym.fileio import check_not_an_input
from dcl_sym.sim.scenario import Disturbance, Scenario
from dcl_sym.sim.scenario_toml import paper_scenario, with_overrides
from dcl_sym.sim.simulator import Simulator
from dcl_sym.studies import sweep as sweep_module
from dcl_sym.studies.design import check_analysis, synthesize
from dcl_sym.studies.roa import parse_box, run_roa
from dcl_sym.studies.sweep import parse_variation, run_sweep
from dcl_sym.verify import report
from dcl_sym.verify.claims import all_claims, margin_claims
from tests.conftest import ROOT, casadi_writes_cut_short

#: A short run of the paper's scenario (its steps removed: they start after T).
SHORT = ["--set", "simulation.T=0.2", "--set", "disturbance.left.steps=[]",
         "--set", "disturbance.right.steps=[]"]


@pytest.fixture(scope="session")
def cache(simulator):
    """The session's cache of compiled libraries, shared by the cases that simulate."""
    return simulator.cache_dir


def run(argv, capsys):
    """``dcl-sym argv`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_verify_prints_the_table_and_writes_the_report(tmp_path, capsys, monkeypatch):
    # every claim of the controllers, one margin claim and no region search: the whole
    # run is tests/verify/test_report.py's, the table and the files are this test's
    margins = [entry for entry in margin_claims() if entry[1].id == "paper_1khz_lag1"]
    monkeypatch.setattr(report, "margin_claims", lambda: margins)
    monkeypatch.setattr(report, "region_claims", lambda: [])
    code, out, _ = run(["verify", "--out", tmp_path, "--samples", "1000", "--starts", "2",
                        "--no-exact"], capsys)
    assert code == 0
    assert "thm1 " in out and "falsified" in out and "verified in" in out
    assert "the toolkit's own design checks out" in out
    table, rest = out.split("\n\n")
    assert len(table.splitlines()) > len(claims.CLAIM_BUILDERS)
    summary = [line for line in rest.splitlines() if not line.startswith("wrote ")]
    assert max(map(len, table.splitlines() + summary)) <= 100  # all but the paths written
    count = len(all_claims()) + len(margins)
    assert summary[0].startswith(f"{count} claims: ")
    # the legend ends the count's line, or takes a line of its own when both do not fit
    assert (summary[0].endswith("; * = relied on by the design")
            or summary[1] == "* = relied on by the design")
    assert f"wrote {tmp_path / 'verify.json'}, {tmp_path / 'verify.md'} (the details)" in rest
    assert "counterexample to V1 > 0 for q_e != 0" in table  # V1_pd, in its own terms
    assert "paper_1khz_lag1" in table and "spectral radius 1.117" in table
    assert len(json.loads((tmp_path / "verify.json").read_text())) == count


def test_verify_fails_when_a_relied_on_claim_fails(tmp_path, capsys, monkeypatch):
    def broken():
        # the toolkit compiling the printed (10) would rely on a false claim
        printed = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
        return [CONTROLLERS["paper"].own(claims.claim_thm1_synth(v_c_law=printed))]

    monkeypatch.setattr(report, "all_claims", broken)
    # the failing claim alone: the margin and region claims pass in the full run above
    monkeypatch.setattr(report, "margin_claims", lambda: [])
    monkeypatch.setattr(report, "region_claims", lambda: [])
    code, _, err = run(["verify", "--out", tmp_path, "--samples", "1000", "--starts", "2",
                        "--no-exact"], capsys)
    assert code == 1
    assert "the toolkit's own design fails: thm1_synth" in err


def test_simulate_with_overrides_and_plots(tmp_path, capsys, cache):
    out = tmp_path / "run.npz"
    code, text, _ = run(["simulate", "--set", "robot.d=0", "--set", "gains.mu=500", *SHORT,
                         "--set", "initial.x_e=0.1", "--out", out,
                         "--plots", tmp_path / "figs", "--cache", cache], capsys)
    assert code == 0 and "settling_time" in text and out.exists()
    assert len(list((tmp_path / "figs").glob("*.png"))) == 5
    # 0.2 s does not settle: said in words, as compare says it, not as nan
    assert "  settling_time        never\n" in text and " nan " not in text
    assert "  rms_position_error   - (the run never settles)\n" in text


def test_simulate_csv_with_a_record_spacing(tmp_path, capsys, cache):
    out = tmp_path / "run.csv"
    code = main(["simulate", "--set", "simulation.T=0.5", "--set", "disturbance.left.steps=[]",
                 "--set", "disturbance.right.steps=[]", "--record-dt", "0.01", "--out",
                 str(out), "--cache", str(cache)])
    text = capsys.readouterr().out
    assert code == 0 and "51 records" in text and "settling_time" in text
    assert " N m/s" in text and " s\n" in text  # metrics carry their units
    assert out.read_text().startswith("t [s],x [m],y [m],theta [rad],")
    assert len(out.read_text().splitlines()) == 52


@pytest.mark.parametrize("argv, message", [
    (["--out", "run.txt"], "`run.txt` must end in .npz or .csv, got .txt"),
    (["--out", "run.npz", "--record-dt", "-1"], "`record_dt` must be >= 0"),
    (["--out", "run.npz", "--set", "simulation.method=euler"], "`method` must be one of"),
    (["--out", "run.npz", "--set", "simulation.rtol=0"], "`rtol` must be in (0, 1), got 0.0"),
])
def test_simulate_bad_output_or_integrator_is_refused_before_any_work(argv, message, tmp_path,
                                                                    capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_diverging_run_keeps_the_previous_result(tmp_path, capsys, cache):
    out = tmp_path / "run.npz"
    out.write_bytes(b"previous")
    code, _, err = run(["simulate", "--set", "simulation.method=rk4", "--set",
                        "simulation.h=0.01", "--set", "simulation.T=1.0",
                        "--set", "disturbance.left.steps=[]", "--set",
                        "disturbance.right.steps=[]", "--out", out, "--cache", cache], capsys)
    assert code == 1 and "diverged at t =" in err
    assert out.read_bytes() == b"previous"


def test_codegen_command(tmp_path, capsys):
    code, out, _ = run(["codegen", "--out", tmp_path], capsys)
    assert code == 0 and (tmp_path / "dcl_common.c").exists() and "wrote" in out


def test_sweep_command(tmp_path, capsys, cache):
    code, out, _ = run(["sweep", *SHORT, "--vary", "gains.k4=2,3", "--samples", "3",
                        "--vary", "gains.mu=100:500", "--out", tmp_path / "s", "--no-progress",
                        "--cache", cache], capsys)
    assert code == 0 and "3 runs (0 diverged)" in out
    assert (tmp_path / "s" / "results.csv").exists()


def test_module_entry_point():
    proc = subprocess.run([sys.executable, "-m", "dcl_sym", "--help"], capture_output=True,
                          text=True)
    assert proc.returncode == 0 and "verify" in proc.stdout and "sweep" in proc.stdout
    assert "exit codes:" in proc.stdout and "130" in proc.stdout


# --- bad inputs and faults: exit code, one message, no traceback -------------------------

#: Files a case finds in its folder: name -> text (None: a folder; a callable makes it).
FILES = {
    "afile": "not a folder",
    "adir": None,
    "bad.toml": "[gains\n",
    "steps.toml": "[disturbance.left]\nsteps = 5\n",
    "table.toml": "[disturbance]\nleft = 5\n",
    "twice.toml": "[gains]\nmu = 500\n\n[gains.paper]\nmu = 100\n",
    "pipe.toml": os.mkfifo,  # no writer: reading it would block
    "m.csv.metrics.json": None,  # a folder where the metrics of m.csv go
    "old/sweep.json": json.dumps({"hash": "0" * 64}),
    "corrupt/sweep.json": '{"hash": "0',
    "s.toml": "[gains]\nmu = 500\n",
    "deep.toml": "a = " + "[" * 1000 + "]" * 1000 + "\n",
    "link.npz": lambda path: path.symlink_to("target.npz"),  # dangling until written
    "gone": lambda path: path.symlink_to("nowhere"),
    "study/box/sweep.json": json.dumps({"hash": "0" * 64}),
}

SIM = ["simulate", "--out", "{tmp}/x.npz"]
SWEEP = ["sweep", "--out", "{tmp}/s", "--no-progress"]
ROA = ["roa", "--out", "{tmp}/r", "--samples", "4", "--no-progress"]
FIRMWARE = ["firmware", "--out", "{tmp}/f.json"]


def _case(argv, code, message, env=None, patch=None, writes=(), id=None):
    """A case: ``dcl-sym argv`` exits with ``code`` and prints ``message`` (on stderr; for
    exit 0 on either); ``env`` and ``patch(monkeypatch, tmp_path, cache)`` set up the
    fault; the files of its folder afterwards are those before and ``writes``."""
    return pytest.param(argv, code, message, env or {}, patch, writes,
                        id=id or " ".join(argv)[-60:])


def _full_temporary_folder(monkeypatch, tmp_path, cache):
    """TMPDIR on a full file system: CasADi's files cut short, silently, as it writes
    them there, and no space left."""
    casadi_writes_cut_short(monkeypatch, 4096)
    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(
        65536, 65536, 0))
    library.common_library.cache_clear()  # generated again, into the full folder
    library.controller_library.cache_clear()


def _full_disk(monkeypatch, tmp_path, cache):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)


def _a_batch_copied_over_another(monkeypatch, tmp_path, cache):
    """A finished sweep of two batches, the second replaced by a copy of the first."""
    assert main(["sweep", *SHORT, "--vary", "gains.k4=2,3", "--batch", "1", "--out",
                 str(tmp_path / "s"), "--no-progress", "--cache", str(cache)]) == 0
    batches = tmp_path / "s" / "batches"
    shutil.copy(batches / "batch_00000.json", batches / "batch_00001.json")


BAD = [
    # arguments
    _case(["frobnicate"], 2, "invalid choice"),
    _case(["verify", "--samples", "0"], 2, "must be >= 1, got 0"),
    _case(["verify", "--region-levels", "0.01,0"], 2,
          "argument --region-levels: must be numbers > 0 separated by commas, got '0.01,0'"),
    _case(["verify", "--region-levels", "big"], 2, "must be numbers > 0 separated by commas"),
    _case(["verify", "--region-evaluations", "0"], 2, "must be >= 1, got 0"),
    _case(["simulate"], 2, "the following arguments are required: --out"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--workers", "0"], 2, "must be >= 1, got 0"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--batch", "-1"], 2, "must be >= 1, got -1"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--method", "sobol"], 2, "invalid choice"),
    # scenario values
    _case([*SIM, "--set", "gains.foo=1"], 2, "unknown key `gains.foo`"),
    _case([*SIM, "--set", "simulation.T=1e7"], 2, "this run would need about"),
    _case([*SIM, "--set", "simulation.controller_rate=1e9"], 2, "this run would need about"),
    _case([*SWEEP, "--vary", "simulation.T=20,1e7"], 2, "this run would need about"),
    _case([*SIM, "--set", "foo.bar=1"], 2, "unknown section `foo`"),
    _case([*SIM, "--set", "gains.mu=0"], 2, "`mu` must be > 0 (Theorem 3), got 0.0"),
    _case([*SIM, "--set", "gains.k1=nan"], 2, "`k1` must be finite, got nan"),
    _case([*SIM, "--set", "gains.k1=abc"], 2, "`k1` must be a real number, got 'abc'"),
    _case([*SIM, "--set", "robot.m=-3"], 2, "`m` must be > 0 (physics: mass), got -3.0"),
    _case([*SIM, "--set", "gains"], 2, "a setting must be section.key=value"),
    _case([*SIM, "--set", "gains.=1"], 2, "a setting must name section.key"),
    _case([*SIM, "--set", "simulation.T=-1"], 2, "`T` must be > 0, got -1.0"),
    _case([*SIM, "--set", "simulation.h=0"], 2, "`h` must be > 0, got 0.0"),
    _case([*SIM, "--set", "simulation.h=20"], 2, "`h` must be <= T ="),
    _case([*SIM, "--set", "controller.name=nope"], 2, "unknown controller 'nope'"),
    _case([*SIM, "--set", "gains.K_x=1"], 2, "not a gain of controller `paper`"),
    _case([*SIM, "--set", "reference.name=square"], 2, "`reference` must be one of"),
    _case([*SIM, "--set", "initial.q_e=[1, 2]"], 2, "`q_e0` must have 3 values, got 2"),
    _case([*SIM, "--set", "initial.q_e=5"], 2, "`initial.q_e` must be a list (3 numbers)"),
    _case([*SIM, "--set", "initial.x_e=abc"], 2, "must be a real number, got 'abc'"),
    _case([*SIM, "--set", "simulation.controller_rate=0.001"], 2,
          "`controller_rate` must be 0 (continuous) or >= 20 Hz"),
    _case([*SIM, "--set", "simulation.controller_rate=-1"], 2, "`controller_rate` must be >= 0"),
    _case([*SIM, "--set", "disturbance.left.steps=[[20, 30, 40]]"], 2,
          "disturbance steps must start before T = 12.5664 s"),
    _case([*SIM, "--set", "simulation.T=1"], 2, "--set disturbance.right.steps=[]"),
    _case([*SIM, "--set", "disturbance.left.steps=[[1, 5, 40], [3, 8, 60]]"], 2,
          "overlap on [3, 5) s"),
    _case([*SIM, "--set", "disturbance.left.steps=5"], 2,
          "`disturbance.left.steps` must be a list"),
    _case([*SIM, "--set", "disturbance.left=5"], 2, "`disturbance.left` must be a table"),
    _case([*SIM, "--set", "disturbance.left.steps=[[3, 1, 5]]"], 2, "0 <= start < end"),
    _case([*SIM, "--config", "{tmp}/missing.toml"], 2, "cannot read the scenario"),
    _case([*SIM, "--config", "{tmp}/bad.toml"], 2, "not valid TOML"),
    _case([*SIM, "--config", "{tmp}/steps.toml"], 2, "`disturbance.left.steps` must be a list"),
    _case([*SIM, "--config", "{tmp}/table.toml"], 2, "`disturbance.left` must be a table"),
    # output paths, checked before the work
    _case(["simulate", "--out", "{tmp}/adir"], 2, "is a folder; give a file name"),
    _case(["simulate", "--out", "{tmp}/x.txt"], 2, "must end in .npz or .csv, got .txt"),
    _case(["simulate", "--out", "{tmp}/afile/x.npz"], 2, "is a file, not a folder"),
    _case(["simulate", "--out", "/proc/dcl_sym/x.npz"], 2, "cannot write in `/proc`"),
    _case([*SIM, "--plots", "{tmp}/afile"], 2, "is a file; give a folder"),
    _case(["verify", "--out", "{tmp}/afile"], 2, "is a file; give a folder"),
    _case(["codegen", "--out", "{tmp}/afile"], 2, "is a file; give a folder"),
    _case(["codegen", "--out", "/proc/dcl_sym"], 2, "cannot write in `/proc`"),
    _case(["sweep", "--out", "{tmp}/afile", "--vary", "gains.k4=1,2"], 2, "is a file"),
    # sweeps
    _case([*SWEEP, "--vary", "gains.nope=1,2"], 2, "unknown key `gains.nope`"),
    _case([*SWEEP, "--vary", "gains.k4"], 2, "a variation must be FIELD=SPEC"),
    _case([*SWEEP, "--vary", "gains.k4=1:8"], 2, "a range lo:hi needs --samples"),
    _case([*SWEEP, "--vary", "gains.k4=1:8:3", "--samples", "5"], 2,
          "a grid lo:hi:n cannot be sampled (--samples)"),
    _case([*SWEEP, "--vary", "gains.k4=5:1"], 2, "range must have low <= high"),
    _case([*SWEEP, "--vary", "gains.k4=1,inf"], 2, "values must be finite"),
    _case([*SWEEP, "--vary", "gains.k4=1:2:x"], 2, "the count in lo:hi:n must be an integer"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--vary", "gains.k4=3"], 2, "varied twice"),
    _case([*SWEEP, "--vary", "gains.mu=1,-1"], 2,
          "run 1 ({'gains.mu': -1.0}): [gains] (controller `paper`) `mu`"),
    _case([*SWEEP, "--vary", "initial.x_e=0.1,nan"], 2, "values must be finite"),
    _case([*SWEEP, "--vary", "disturbance.left.step=1,2", "--set",
           "disturbance.left.steps=[]"], 2, "the left disturbance has no step"),
    _case([*SWEEP, "--vary", "simulation.controller_rate=1,1000"], 2,
          "`controller_rate` must be 0 (continuous) or >= 20 Hz"),
    _case(["sweep", "--out", "{tmp}/adir", "--resume", "--vary", "gains.k4=1,2"], 2,
          "nothing to resume in"),
    _case(["sweep", "--out", "{tmp}/old", "--vary", "gains.k4=1,2"], 2,
          "already holds a sweep; pass --resume"),
    _case(["sweep", "--out", "{tmp}/old", "--resume", "--vary", "gains.k4=1,2"], 2,
          "holds a different sweep"),
    _case(["sweep", "--out", "{tmp}/corrupt", "--resume", "--vary", "gains.k4=1,2"], 2,
          "sweep.json is corrupt"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--scheduler", "tcp://127.0.0.1:9"], 2,
          "--scheduler needs --backend dask, got --backend threads"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--backend", "dask", "--scheduler",
           "127.0.0.1:9"], 2, "`scheduler` must be an address PROTOCOL://HOST:PORT"),
    # issue 16, row by row: files whole or absent
    _case(["codegen", "--out", "{tmp}/gen"], 1, "for generating `dcl_common.c` and "
          "`dcl_common.h`: it needs about", patch=_full_temporary_folder),
    _case([*SIM, *SHORT, "--cache", "{cache}"], 1, "set TMPDIR to a folder with room",
          patch=_full_temporary_folder, id="simulate, TMPDIR full, warm cache"),
    _case(["simulate", "--out", "{tmp}/x.csv", *SHORT, "--cache", "{cache}"], 1,
          "for `x.csv.metrics.json` and `x.csv`: it needs about", patch=_full_disk),
    _case(["simulate", "--out", "{tmp}/m.csv", *SHORT], 2,
          "m.csv.metrics.json`, where the metrics of `"),
    _case(["sweep", *SHORT, "--vary", "gains.k4=2,3", "--batch", "1", "--out", "{tmp}/s",
           "--no-progress", "--cache", "{cache}", "--resume"], 0,
          "batch_00001.json holds other runs than batch 1 (it holds runs 0, batch 1 is runs 1)",
          patch=_a_batch_copied_over_another, id="sweep --resume, a batch copied over another"),
    # a diverged or runaway sampled run is never a result
    _case([*SIM, "--set", "simulation.controller_rate=20", "--set", "simulation.T=5",
           "--set", "disturbance.left.steps=[]", "--set", "disturbance.right.steps=[]"], 2,
          "`controller_rate` = 20 Hz cannot track this loop: its fastest mode is 527 rad/s"),
    _case([*SIM, "--set", "simulation.controller_rate=200", *SHORT, "--set",
           "simulation.T=1", "--cache", "{cache}"], 1,
          "the simulation diverged at t = 0."),
    _case([*SIM, "--set", "simulation.controller_rate=1000", "--set",
           "sensors.delay=1000000000000000000"], 2,
          "`sensors.delay` = 1000000000000000000 samples is 1e+15 s at 1000 Hz, as long as "
          "the run or longer"),
    _case([*SIM, "--set", "simulation.T=0.3", "--set", "disturbance.left.steps=[[0.1, 0.2, "
           "1e308]]", "--set", "disturbance.right.steps=[]", "--cache", "{cache}"], 1,
          "stalled (step size underflow) at t = 0.1 s: `omega` changes at inf rad/s^2 there, "
          "under the disturbance torque [1e+308, 25] N m"),
    # ambiguity, an empty list
    _case(["compare", "--controllers", "", "--out", "{tmp}/c"], 2, "no controller given"),
    _case(["compare", "--scenarios", ",", "--out", "{tmp}/c"], 2, "no scenario given"),
    _case([*SIM, "--config", "{tmp}/twice.toml"], 2,
          "`gains.mu` (500) and `gains.paper.mu` (100) both give `mu` of the scenario's "
          "controller `paper`"),
    # refused before reading or allocating
    _case([*SIM, "--config", "/dev/zero"], 2, "is a character device, not a regular file"),
    _case([*SIM, "--config", "{tmp}/pipe.toml"], 2, "is a pipe (FIFO), not a regular file"),
    _case([*SWEEP, "--vary", "gains.k4=1:8:1000", "--vary", "gains.k1=1:8:1000", "--vary",
           "gains.k2=1:8:1000"], 2, "this sweep of 1,000,000,000 runs (1000 x 1000 x 1000 "
          "grid values, about 4 kB each until the table is written) would need about"),
    _case([*SWEEP, "--vary", "gains.k4=1:8", "--samples", "1e12"], 2,
          "this sweep of 1,000,000,000,000 runs"),
    _case(["verify", "--samples", "1e10", "--out", "{tmp}/v"], 2,
          "10,000,000,000 samples per check (about 2048 B each) would need about"),
    # no traceback for a mistake
    _case(["simulate", "--out", "{tmp}/x.NPZ", *SHORT, "--cache", "{cache}"], 0, "wrote ",
          writes=["x.NPZ"]),
    # issue 29: the newer commands held to the same standard, before any work
    _case([*ROA, "--grid", "100000"], 2, "this study of 20,000,000,004 runs (4 samples and 2 "
          "slices of 100,000 x 100,000, about 4 kB each until the table is written) would "
          "need about"),
    _case([*ROA, "--box", "x_e=0:1", "--box", "x_e=0:2"], 2, "`--box x_e` is given twice"),
    _case([*ROA, "--seed", "-1"], 2, "argument --seed: must be >= 0, got -1"),
    _case([*ROA, "--resume"], 2, "nothing to resume in {tmp}/r: no part of a study"),
    _case(["roa", "--out", "{tmp}/study", "--samples", "4"], 2,
          "{tmp}/study already holds a study (its box); pass --resume"),
    _case(["roa", "--out", "{tmp}/gone", "--samples", "4"], 2,
          "`{tmp}/gone` is a link to `nowhere`, which does not exist"),
    _case(["design", "--rate", "1000", "--delay", "1", "--config", "{tmp}/s.toml", "--out",
           "{tmp}/s.toml"], 2, "`--out {tmp}/s.toml` is the input `{tmp}/s.toml`"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--method", "random"], 2,
          "`--method random` is for sampled sweeps: give --samples N"),
    _case([*SWEEP, "--vary", "gains.k4=1,2", "--seed", "3"], 2,
          "`--seed 3` is for sampled sweeps"),
    _case([*SWEEP, "--vary", "gains.mu=1:2:100000000000"], 2,
          "this sweep of 100,000,000,000 runs (100,000,000,000 grid values of `gains.mu`"),
    _case([*SIM, "--config", "{tmp}/deep.toml"], 2, "deep.toml: its tables or lists are "
          "nested too deep to read"),
    _case([*SIM, "--set", "initial.q_e=" + "[" * 1000 + "]" * 1000], 2,
          "`initial.q_e`: the value is nested too deep", id="--set, a value nested 1000 deep"),
    *(_case([*FIRMWARE, "--saturating-limit", limit], 2,
            f"`--saturating-limit` must be a torque [N m] > 0 that the f32 step can hold "
            f"(from 1.175e-38 to 3.403e+38; finite, for the measurement to saturate), got "
            f"{float(limit)!r}") for limit in ("-10", "0", "nan", "inf", "1e-300")),
    _case(["firmware", "--out", "{tmp}/adir"], 2, "is a folder; give a file name"),
    _case([*SIM, "--set", "controller.firmware=f32", "--set",
           "simulation.controller_rate=100", *SHORT, "--set", "simulation.T=1", "--cache",
           "{cache}"], 2, "`simulation.controller_rate` = 100 Hz is too slow "
          "for the f32 firmware step of paper: its longest period 0.01 s is beyond the "
          "0.00239858 s it is stable at with 0 samples of lag; sample at 417 Hz or faster",
          id="simulate, the f32 firmware step at 100 Hz"),
    _case([*SWEEP, *SHORT, "--vary", "gains.k4=2", "--cache", "{cache}"], 0,
          "1 run (0 diverged)", writes=["s", "s/batches", "s/batches/batch_00000.json",
                                        "s/results.csv", "s/results.npz", "s/sweep.json"],
          id="sweep of 1 run"),
    _case(["margins", "--rate", "1000", "--delay", "100000", "--out", "{tmp}/m.json"], 2,
          "`delay` = 100000 samples is 100 s at 1000 Hz, longer than the 22.57 s nominal run"),
    _case(["margins", "--rate", "1000", "--delay", "500", "--out", "{tmp}/m.json"], 2,
          "`delay` = 500 samples of nu lag makes the sampled loop of paper 1009 states, more "
          "than the 49 whose exact stability test is made (its cost grows as n^4): give at "
          "most 20 samples"),
    _case(["margins", "--rate", "2e5", "--out", "{tmp}/m.json"], 2,
          "`rate` = 200000 Hz is above the 100000 Hz the margins are computed up to"),
    _case(["design", "--rate", "1e9"], 2, "`rate` = 1e+09 Hz is above the 100000 Hz"),
    *(_case(["design", "--rate", "1000", "--set", setting], 2, "gives the pole placement no "
            "finite answer: the loop at the lowest bandwidth, 39.52 rad/s, is not finite from")
      for setting in ("robot.I=1e-9", "robot.m=1e9")),
    _case(["simulate", "--out", "{tmp}/link.npz", *SHORT, "--cache", "{cache}"], 0,
          "wrote {tmp}/target.npz", writes=["target.npz"], id="simulate --out, a dangling link"),
    _case(["simulate", "--out", "{tmp}/x.Csv", *SHORT, "--cache", "{cache}"], 0, "wrote ",
          writes=["x.Csv", "x.Csv.metrics.json"]),
    _case(["verify", "--seed", "-1"], 2, "argument --seed: must be >= 0, got -1"),
    _case([*SWEEP, "--vary", "gains.k4=1:8", "--samples", "2", "--seed", "-1"], 2,
          "argument --seed: must be >= 0, got -1"),
    _case(["compare", "--seed", "-1", "--out", "{tmp}/c"], 2,
          "argument --seed: must be >= 0, got -1"),
    _case([*SIM, *SHORT, "--cache", "{tmp}/cache"], 1, "`gcc -m32`", env={"CC": "gcc -m32"},
          id="CC='gcc -m32'"),
    _case([*SIM, *SHORT, "--cache", "{tmp}/cache"], 0, "wrote ", env={"CC": "env gcc"},
          writes=["x.npz"], id="CC='env gcc'"),
    # the environment: no compiler, a failing one, an unwritable cache
    _case([*SIM, *SHORT, "--cache", "{tmp}/cache"], 1, "no C compiler: `no-such-cc` is not on PATH",
          env={"CC": "no-such-cc"}),
    _case([*SIM, *SHORT, "--cache", "{tmp}/cache"], 1,
          "with `/bin/false` failed (exit 1): (it printed nothing)", env={"CC": "/bin/false"}),
    _case([*SIM, *SHORT, "--cache", "/proc/dcl_sym"], 1, "choose a writable cache folder"),
]


@pytest.mark.parametrize("argv, code, message, env, patch, writes", BAD)
def test_bad_inputs_and_faults_give_one_clear_message(argv, code, message, env, patch, writes,
                                                      tmp_path, capsys, monkeypatch, cache):
    for name, text in FILES.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.mkdir() if text is None else text(path) if callable(text) else \
            path.write_text(text)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    if patch:
        patch(monkeypatch, tmp_path, cache)
        capsys.readouterr()

    def outputs():  # all but the compiler's cache
        return sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")
                      if p.relative_to(tmp_path).parts[0] != "cache")

    before = outputs()
    message = message.replace("{tmp}", str(tmp_path))
    got, out, err = run([a.replace("{tmp}", str(tmp_path)).replace("{cache}", str(cache))
                         for a in argv], capsys)
    assert (got, message in (err if code else out + err)) == (code, True), out + err
    assert "Traceback" not in out + err
    # one message (ours, or argparse's), or none; a compiler's own output may follow it
    errors = sum(line.startswith(("error: ", "dcl-sym")) for line in err.splitlines())
    assert errors == (1 if code else 0)
    # nothing written, nothing half written (but what a successful case writes)
    assert outputs() == sorted([*before, *map(Path, writes)])


def test_enough_bad_input_cases_and_the_docs_count_them():
    assert len(BAD) >= 40
    # the guide's errors page states the count, and how to count them
    page = ROOT / "docs" / "guide" / "errors.md"
    assert f"{len(BAD)} cases of this table" in " ".join(page.read_text().split())


def test_debug_shows_the_traceback(tmp_path, capsys):
    code, _, err = run(["simulate", "--debug", "--set", "gains.mu=0", "--out",
                        tmp_path / "x.npz"], capsys)
    assert code == 2 and "Traceback" in err and "ScenarioError" in err


def test_full_disk_is_one_message(tmp_path, capsys, monkeypatch, cache):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    for name in ("x.npz", "x.csv"):
        code, _, err = run(["simulate", *SHORT, "--out", tmp_path / name, "--cache", cache],
                           capsys)
        assert code == 1 and "Traceback" not in err
        assert f"error: no space left in {tmp_path} for `{name}" in err
        assert "it needs about" in err and "free some space there or write elsewhere" in err
        assert list(tmp_path.iterdir()) == []  # neither the record nor its side file


def test_ctrl_c_keeps_the_batches_and_prints_the_resume_command(tmp_path, capsys,
                                                                monkeypatch, cache):
    real = sweep_module.run_batch
    calls = []

    def interrupted(scenarios, simulator):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(scenarios, simulator)

    monkeypatch.setattr(sweep_module, "run_batch", interrupted)
    argv = ["sweep", *SHORT, "--vary", "gains.k4=2,3,4", "--batch", "1", "--workers", "1",
            "--out", str(tmp_path / "s"), "--no-progress", "--cache", str(cache)]
    code, _, err = run(argv, capsys)
    assert code == 130 and "Traceback" not in err
    assert "interrupted: 1 of 3 batches are kept" in err
    command = err.strip().splitlines()[-1].split("to continue: ")[1]
    assert shlex.split(command) == ["dcl-sym", *argv, "--resume"]
    monkeypatch.setattr(sweep_module, "run_batch", real)
    code, out, _ = run(shlex.split(command)[1:], capsys)
    assert code == 0 and "3 runs (0 diverged)" in out


def test_a_failure_that_is_not_a_result_stops_the_sweep_and_resume_reruns_it(
        tmp_path, capsys, monkeypatch, cache):
    real = Simulator.run

    def broken(self, scenario, **options):
        if scenario.gains.k4 == 3.0:
            raise LibraryError("dcl_sys_figure_eight_paper returned 1")
        return real(self, scenario, **options)

    monkeypatch.setattr(Simulator, "run", broken)
    argv = ["sweep", *SHORT, "--vary", "gains.k4=2,3,4", "--batch", "1", "--workers", "1",
            "--out", tmp_path / "s", "--no-progress", "--cache", cache]
    code, _, err = run(argv, capsys)
    assert code == 1 and "Traceback" not in err
    assert "the sweep stopped at batch 1: LibraryError: dcl_sys_figure_eight_paper" in err
    assert "run the same command with --resume" in err
    assert not (tmp_path / "s" / "batches" / "batch_00001.json").exists()
    monkeypatch.setattr(Simulator, "run", real)
    code, out, _ = run([*argv, "--resume"], capsys)
    assert code == 0 and "3 runs (0 diverged)" in out


def test_a_corrupt_batch_file_is_named_and_rerun(tmp_path, capsys, cache):
    argv = ["sweep", *SHORT, "--vary", "gains.k4=2,3,4", "--batch", "1", "--out",
            tmp_path / "s", "--no-progress", "--cache", cache]
    assert run(argv, capsys)[0] == 0
    batch = tmp_path / "s" / "batches" / "batch_00001.json"
    good = batch.read_text()
    batch.write_text(good[:100])
    code, out, err = run([*argv, "--resume"], capsys)
    assert code == 0 and f"notice: {batch} is corrupt" in err and "done again" in err
    assert "3 runs (0 diverged)" in out
    assert json.loads(batch.read_text())["rows"] == json.loads(good)["rows"]


def test_a_batch_that_holds_other_runs_is_named_and_rerun(tmp_path, capsys, cache):
    argv = ["sweep", *SHORT, "--vary", "gains.k4=2,3,4", "--batch", "1", "--out",
            tmp_path / "s", "--no-progress", "--cache", cache]
    assert run(argv, capsys)[0] == 0
    batches = tmp_path / "s" / "batches"
    table = (tmp_path / "s" / "results.csv").read_text()
    # a copy of another batch of this sweep: valid JSON, the right number of rows
    shutil.copy(batches / "batch_00000.json", batches / "batch_00001.json")
    code, _, err = run([*argv, "--resume"], capsys)
    assert code == 0
    assert (f"notice: {batches / 'batch_00001.json'} holds other runs than batch 1 (it "
            "holds runs 0, batch 1 is runs 1)") in err
    assert (tmp_path / "s" / "results.csv").read_text() == table  # run 1's own metrics
    # the same batch of a sweep of another base: the right runs, other scenarios
    other = tmp_path / "other"
    assert run([*argv[:-5], "--set", "robot.m=4", "--out", other, "--no-progress",
                "--cache", cache], capsys)[0] == 0
    shutil.copy(other / "batches" / "batch_00002.json", batches / "batch_00002.json")
    code, _, err = run([*argv, "--resume"], capsys)
    assert code == 0 and "batch_00002.json holds other runs than batch 2 (the scenario of " \
        "run 2 is not the one it was run with)" in err
    assert (tmp_path / "s" / "results.csv").read_text() == table


# --- a damaged compiled library is rebuilt, never loaded ---------------------------------

def _cli(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "dcl_sym", *map(str, argv)],
                          capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow
def test_damaged_cached_library_is_rebuilt_for_simulate_and_sweep(tmp_path, simulator):
    cache = tmp_path / "cache"
    cache.mkdir()
    built = simulator.library(CONTROLLERS["paper"])
    library = cache / built.name
    shutil.copy(built, library)
    shutil.copy(f"{built}.sha256", f"{library}.sha256")
    good = library.read_bytes()
    damage = {"truncated": good[: len(good) // 2], "emptied": b"",
              "garbled": b"\x7fELF" + os.urandom(len(good) - 4)}
    # each damage once (a rebuild compiles the paper's library), both commands
    commands = {"truncated": ["simulate", "--out", tmp_path / "run.npz"],
                "emptied": ["sweep", "--vary", "gains.k4=2,3", "--out", tmp_path / "s0"],
                "garbled": ["sweep", "--vary", "gains.k4=2,3", "--out", tmp_path / "s1"]}
    for how, data in damage.items():
        command = commands[how]
        with open(library, "r+b") as fh:  # in place, as a disk or a user would
            fh.truncate(0)
            fh.write(data)
        proc = _cli(*command, *SHORT, "--cache", cache, cwd=tmp_path)
        assert proc.returncode == 0, (how, command[0], proc.stderr)
        assert "Traceback" not in proc.stderr
        assert f"notice: the cached library {library}" in proc.stderr, (how, proc.stderr)
        assert "rebuilding it" in proc.stderr
        # rebuilt and recorded (not loaded here: the next damage is done in place)
        recorded = Path(f"{library}.sha256").read_text().split()[0]
        assert hashlib.sha256(library.read_bytes()).hexdigest() == recorded
        if command[0] == "sweep":
            assert "2 runs (0 diverged)" in proc.stdout


# --- a broken or full standard output loses no result ------------------------------------

class _BrokenStream:
    """A standard output whose writes fail as a closed pipe's or a full device's do."""

    def __init__(self, code):
        self.code = code

    def write(self, text):
        raise OSError(self.code, os.strerror(self.code))

    flush = write


@pytest.mark.parametrize("code", [errno.EPIPE, errno.ENOSPC], ids=["| true", "> /dev/full"])
def test_a_broken_standard_output_is_not_an_error_of_the_run(code, tmp_path, capsys,
                                                              monkeypatch, cache):
    monkeypatch.setattr(sys, "stdout", _BrokenStream(code))
    assert main(["simulate", *SHORT, "--out", str(tmp_path / "o.npz"), "--cache",
                 str(cache)]) == 0
    assert (tmp_path / "o.npz").stat().st_size > 0
    err = capsys.readouterr().err
    assert "error" not in err and "Traceback" not in err
    # a pipe closed early is the reader's choice; a full stream is noted once
    assert err.count("notice: the standard output cannot be written") == (code != errno.EPIPE)


def test_a_closed_pipe_leaves_the_whole_result(tmp_path, cache):
    proc = subprocess.Popen([sys.executable, "-m", "dcl_sym", "simulate", *SHORT, "--out",
                             str(tmp_path / "o.npz"), "--cache", str(cache)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # `| true`: nobody reads
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and err == b"", err
    assert (tmp_path / "o.npz").stat().st_size > 0


# --- the API as strict as the command: a DclError naming the argument ---------------------

def _api(call, error, message, id):
    return pytest.param(call, error, message, id=id)


API = [
    _api(lambda: Simulator().run(None), ParameterTypeError, "`scenario` must be a Scenario, "
         "got None", "Simulator().run(None)"),
    _api(lambda: Scenario(robot={"m": 3}), ParameterTypeError, "`robot` must be a "
         "RobotParams, got {'m': 3}", "Scenario(robot={'m': 3})"),
    _api(lambda: Scenario(plant=5), ParameterTypeError, "`plant` must be a RobotParams or None",
         "Scenario(plant=5)"),
    _api(lambda: Scenario(left=20.0), ParameterTypeError, "`left` must be a Disturbance, got "
         "20.0", "Scenario(left=20.0)"),
    _api(lambda: Scenario(sensors="ideal"), ParameterTypeError, "`sensors` must be a Sensors",
         "Scenario(sensors='ideal')"),
    _api(lambda: Scenario(T="5"), ScenarioError, "`T` must be a real number, got '5'",
         "Scenario(T='5')"),
    _api(lambda: with_overrides(paper_scenario(), "gains.mu=5"), ParameterTypeError,
         "`settings` must be a list of 'section.key=value' strings, got 'gains.mu=5'",
         "with_overrides(sc, 'gains.mu=5')"),
    _api(lambda: with_overrides(None, []), ParameterTypeError, "`scenario` must be a "
         "Scenario, got NoneType", "with_overrides(None, [])"),
    _api(lambda: run_sweep(paper_scenario(), "gains.mu=100,200", "unused"), ParameterTypeError,
         "`variations` must be a list of Variation", "run_sweep(base, 'gains.mu=100,200')"),
    _api(lambda: run_sweep(None, [parse_variation("gains.mu=1,2")], "unused"),
         ParameterTypeError, "`base` must be a Scenario, got None", "run_sweep(None, ...)"),
    _api(lambda: parse_variation(5), ParameterTypeError, "a variation must be a string",
         "parse_variation(5)"),
    _api(lambda: run_roa(None, "unused", 3), ParameterTypeError, "`base` must be a Scenario",
         "run_roa(None, ...)"),
    _api(lambda: run_roa(paper_scenario(), "unused", "3"), SweepError,
         "`samples` must be an integer >= 1, got '3'", "run_roa(samples='3')"),
    _api(lambda: parse_box("x_e=0:1"), ParameterTypeError, "`texts` must be a list of "
         "'NAME=lo:hi' strings", "parse_box('x_e=0:1')"),
    _api(lambda: synthesize(1000.0, 1, {"m": 3}), ParameterTypeError, "`robot` must be a "
         "RobotParams, got dict", "synthesize(robot={'m': 3})"),
    _api(lambda: check_analysis(CONTROLLERS["paper"], 1000.0, 500, "nu"), MarginError,
         "1009 states, more than the 49", "check_analysis(delay=500)"),
    _api(lambda: check_not_an_input("s.toml", ["./s.toml"]), OutputPathError,
         "is the input", "check_not_an_input"),
]


@pytest.mark.parametrize("call, error, message", API)
def test_the_api_refuses_bad_arguments_naming_them(call, error, message, tmp_path,
                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(error, match=re.escape(message)):
        call()
    assert issubclass(error, DclError)
    assert not list(tmp_path.iterdir())


def test_numpy_reals_are_real_numbers():
    # np.float64 is a float; np.float32 and NumPy integers are real numbers too
    for T in (np.float32(5), np.int64(5), np.float64(5)):
        scenario = Scenario(T=T, left=Disturbance(), right=Disturbance())
        assert scenario.T == 5.0 and type(scenario.T) is float


def test_the_errors_guide_counts_the_api_cases():
    page = ROOT / "docs" / "guide" / "errors.md"
    assert f"{len(API)} cases of the API" in " ".join(page.read_text().split())

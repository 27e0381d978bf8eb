import json

import pytest

from dcl_sym import claims, paper, report
from dcl_sym import symbols as sym
from dcl_sym.cli import main


def test_verify_prints_the_table_and_writes_the_report(tmp_path, capsys):
    code = main(["verify", "--out", str(tmp_path), "--samples", "1000", "--starts", "2"])
    out = capsys.readouterr().out
    assert code == 0
    assert "thm1 " in out and "falsified" in out and "verified in" in out
    assert "the toolkit's own design checks out" in out
    assert len(json.loads((tmp_path / "verify.json").read_text())) == len(claims.CLAIM_BUILDERS)


def test_verify_fails_when_a_relied_on_claim_fails(tmp_path, capsys, monkeypatch):
    def broken():
        # the toolkit compiling the printed (10) would rely on a false claim
        printed = paper.eq10_v_c(sym.q_e, sym.nu_r, sym.omega_c, sym.omega_c_dot)
        return [claims.claim_thm1_synth(v_c_law=printed)]

    monkeypatch.setattr(report, "all_claims", broken)
    code = main(["verify", "--out", str(tmp_path), "--samples", "1000", "--starts", "2",
                 "--no-exact"])
    assert code == 1
    assert "the toolkit's own design fails: thm1_synth" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["verify", "--samples", "0"], "must be >= 1, got 0"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_arguments(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err

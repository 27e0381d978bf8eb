"""A controller's claims at given gains (dcl_sym/verify/tuned.py): the gains substituted
into every check, the statement saying so, the verdicts decided at them."""

from __future__ import annotations

import json
from dataclasses import replace

import casadi as ca
import numpy as np

from dcl_sym import CONTROLLERS
from dcl_sym.cli import main
from dcl_sym.verify.tuned import claims_at_gains

KANAYAMA = CONTROLLERS["kanayama_ct"]


def test_the_gains_are_substituted_in_every_check(rng):
    gains = replace(KANAYAMA.default_gains(), K_x=3.5, K_theta=7.0)
    claims = claims_at_gains(KANAYAMA, gains, "tuned.toml")
    assert [c.id for c in claims] == [c.id for c in KANAYAMA.claims()]
    symbols = ca.vertcat(*(KANAYAMA.p[KANAYAMA.param_names.index(n)]
                           for n in KANAYAMA.gain_names))
    values = [getattr(gains, n) for n in KANAYAMA.gain_names]
    for original, at in zip(KANAYAMA.claims(), claims, strict=True):
        assert "at tuned.toml: K_x = 3.5" in at.statement
        for before, after in zip(original.checks, at.checks, strict=True):
            assert not ca.depends_on(after.expr, symbols)
            free = ca.symvar(after.expr)
            point = {s.name(): rng.uniform(0.2, 1.0) for s in free}
            f_after = ca.Function("a", free, [after.expr])
            f_before = ca.Function("b", [*free, symbols], [before.expr])
            x = [point[s.name()] for s in free]
            np.testing.assert_allclose(np.array(f_after(*x)), np.array(f_before(*x, values)),
                                       rtol=1e-12, atol=1e-12)


def test_verify_config_decides_the_claims_at_the_scenarios_gains(tmp_path, capsys):
    config = tmp_path / "tuned.toml"
    config.write_text('[controller]\nname = "kanayama_ct"\n[gains.kanayama_ct]\nK_x = 3.5\n')
    out = tmp_path / "report"
    assert main(["verify", "--config", str(config), "--samples", "50", "--starts", "1",
                 "--no-exact", "--jobs", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"the claims of kanayama_ct at the gains of {config}" in printed
    report = json.loads((out / "verify.json").read_text())
    ids = [c["id"] for c in report]
    assert ids == [c.id for c in KANAYAMA.claims()]
    assert all("K_x = 3.5" in c["statement"] for c in report)

import math
from dataclasses import replace

import casadi as ca
import pytest

from dcl_sym.core.checks import RegionClaim

CLAIM = RegionClaim("demo", "(5)", "W = |q_e|^2 / 2", lambda: ca.SX(0), lambda: ca.SX(0, 1),
                    half_widths=(1.0, 1.0, 1.0, 1.0, 1.0))


def test_a_region_claim_states_its_settings():
    assert CLAIM.tau_max == 80.0 and CLAIM.tau_d == (20.0, 25.0) and CLAIM.floor == 1e-4
    assert CLAIM.span == pytest.approx(4 * math.pi) and CLAIM.reference == "figure_eight"
    assert CLAIM.statement.startswith("W = |q_e|^2 / 2: W_dot <= 0 on {floor <= W <= c}")
    assert "tau_max = 80 N m" in CLAIM.statement and "(20, 25) N m" in CLAIM.statement
    assert CLAIM.exact_note == "" and CLAIM.condition == ()


@pytest.mark.parametrize(("change", "message"), [
    ({"tau_max": 0}, "`tau_max` must be a finite number > 0, got 0"),
    ({"floor": math.inf}, "`floor` must be a finite number > 0, got inf"),
    ({"span": -1.0}, "`span` must be a finite number > 0, got -1.0"),
    ({"half_widths": (1.0, -1.0)}, r"`half_widths` must be finite and > 0, got \(1.0, -1.0\)"),
])
def test_bad_region_claim_settings_are_refused_naming_them(change, message):
    with pytest.raises(ValueError, match=f"region claim `demo`: {message}"):
        replace(CLAIM, **change)

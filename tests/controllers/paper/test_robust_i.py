"""paper_robust_i: paper_robust with each wheel's radius estimated on line."""

from dataclasses import asdict

import numpy as np
import pytest

import dcl_sym
from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.robust import RobustGains
from dcl_sym.controllers.paper.robust_i import PAPER_ROBUST_I, RobustIGains, claims
from dcl_sym.sim.metrics import errors_after
from dcl_sym.studies.compare_rows import TRANSIENT, shipped_scenario
from dcl_sym.verify.engine import VerifyOptions, verify_claim


def test_it_is_registered_beside_paper_robust_with_its_gains():
    assert CONTROLLERS["paper_robust_i"] is PAPER_ROBUST_I
    robust = CONTROLLERS["paper_robust"]
    assert PAPER_ROBUST_I.gain_names == (*robust.gain_names, "gamma", "e_i")
    assert PAPER_ROBUST_I.state_names == (*robust.state_names, "eps_hat_l", "eps_hat_r")
    assert {"eps_hat_l", "eps_hat_r"} <= set(PAPER_ROBUST_I.integrators)
    assert {"gamma", "e_i"} <= set(PAPER_ROBUST_I.gain_bounds)
    # the inner loop's defaults are paper_robust's
    assert {k: v for k, v in asdict(RobustIGains()).items() if k in asdict(RobustGains())} \
        == asdict(RobustGains())


def test_gains_are_validated_naming_the_condition():
    with pytest.raises(ValueError, match=r"`gamma` must be > 0 \(the extended Theorem 1\), "
                                         r"got 0.0"):
        RobustIGains(gamma=0.0)
    with pytest.raises(ValueError, match=r"`l_v` must be > 0"):
        RobustIGains(l_v=-1.0)


def test_the_claims_are_proven():
    opts = VerifyOptions(samples=300, starts=2)
    results = {c.id: verify_claim(PAPER_ROBUST_I.own(c), opts) for c in claims()}
    assert {k: r.status for k, r in results.items()} == {"robust_i_thm1": "proven",
                                                         "robust_i_thm2": "proven"}


@pytest.mark.slow
def test_a_radius_error_paper_robust_cannot_remove_is_estimated(simulator):
    # encoder_lag with both wheels 5 % larger than the model's, 8 s: paper_robust keeps
    # the steady error of the velocity bias (about 24 mm), paper_robust_i estimates the
    # radii (about 4 mm); one deterministic run each, a factor far beyond the noise's
    rms, estimates = {}, {}
    for name in ("paper_robust", "paper_robust_i"):
        scenario = dcl_sym.with_overrides(shipped_scenario("encoder_lag"), [
            f"controller.name={name}", "plant.r_left=0.315", "plant.r_right=0.315",
            "simulation.T=8.0"])
        result = simulator.run(scenario)
        rms[name] = errors_after(result.t, result.q_e, TRANSIENT)["rms_position_error"]
        estimates[name] = result.xc[-1, -2:]
    assert rms["paper_robust"] > 15e-3 and rms["paper_robust_i"] < 6e-3
    np.testing.assert_allclose(estimates["paper_robust_i"], 0.05, atol=0.02)

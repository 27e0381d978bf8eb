import casadi as ca
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper import symbols as sym
from dcl_sym.controllers.paper.claims import claim_composite
from dcl_sym.controllers.paper.force import observer_rate
from dcl_sym.controllers.paper.gains import PARAM_NAMES, param_vector
from dcl_sym.verify.claims import FACT_BUILDERS, all_claims
from dcl_sym.verify.engine import VerifyOptions, evaluate, verify_claim


def _verify(claim, opts):
    """The claim verified as `paper`'s, as :func:`dcl_sym.all_claims` states it."""
    return verify_claim(CONTROLLERS["paper"].own(claim), opts)


REQUIRED = {"eq5", "eq7", "omega_c_dot", "thm1", "thm1_synth", "Mbar_spd", "thm2", "thm3"}


def test_every_required_claim_is_there_once():
    ids = [c.id for c in all_claims()]
    own = [claim.id for c in CONTROLLERS.values() for claim in c.claims()]
    assert len(ids) == len(set(ids)) == len(own) + len(FACT_BUILDERS)
    assert REQUIRED <= set(ids)
    # each other controller's claims are reported under its name
    assert {"kanayama_Vdot", "fl_composite", "deluca_Vdot"} <= set(own)


def test_claims_are_well_formed():
    for claim in all_claims():
        assert claim.checks, claim.id
        for check in claim.checks:
            assert check.kind in ("zero", "nonpositive")
            assert isinstance(check.expr, ca.SX)
            if check.kind == "nonpositive":
                names = {s.name() for s in ca.symvar(check.expr)}
                # Lyapunov variables either appear or are deliberately absent (V3_dot
                # does not depend on tau_tilde_d: the observer cancels it)
                assert set(check.definite_in) <= names | {"tau_tilde_l", "tau_tilde_r"}


def test_the_toolkit_relies_on_its_own_laws_not_the_printed_ones():
    relied = {c.id for c in all_claims() if c.relied_on}
    assert {"thm1_synth", "thm2_synth", "thm3_synth", "eq5_frame", "Mbar_invariant"} <= relied
    assert not relied & {"thm1", "thm2", "thm3", "Mbar_spd"}


def test_conditions_name_their_parts():
    by_id = {c.id: c for c in all_claims()}
    assert by_id["thm2"].condition_text.startswith("d = 0")
    assert "c1 = c2" in by_id["thm2"].condition_text
    assert "tau_d is constant" in by_id["thm3_synth"].condition_text
    assert by_id["thm1_synth"].condition_text is None


def test_the_composite_over_the_whole_loop_fails_by_the_velocity_error():
    """By hand at y_e = theta_e = 0 (x_bar_e = x_e): V1_dot_printed = -k2 x_e^2, and the
    robot's velocity error enters through x_e_dot = -v + v_r: V_dot = -k2 x_e^2 + x_e e_v
    on S = 0, tau_tilde_d = 0 with e_omega = 0, > 0 for 0 < x_e < e_v / k2 however
    small the posture error; no weight w enters there."""
    check = claim_composite().checks[1]
    values = {**dict(zip(PARAM_NAMES, param_vector(), strict=True)), "y_e": 0.0,
              "theta_e": 0.0, "v_r": 1.0, "omega_r": 0.5, "e_omega": 0.0}
    names = {s.name() for s in ca.symvar(check.expr)}
    assert "w" not in names
    for x_e, e_v in ((0.01, 0.1), (0.001, 0.1), (0.01, 0.0)):
        point = {k: v for k, v in {**values, "x_e": x_e, "e_v": e_v}.items() if k in names}
        assert evaluate(check.expr, point)[0] == pytest.approx(-2 * x_e**2 + x_e * e_v,
                                                                abs=1e-15)


def test_the_composite_holds_only_where_the_robot_moves_at_nu_c():
    result = _verify(claim_composite(), VerifyOptions(samples=1000, starts=4))
    assert result.status == "conditional"
    assert result.claim.condition_text.startswith("nu = nu_c")
    assert result.checks[0].ok and result.checks[0].proven  # the decomposition
    assert not result.checks[1].ok and not result.checks[2].ok
    e = (result.counterexample["e_v"], result.counterexample["e_omega"])
    assert max(map(abs, e)) > 0 and "w" not in result.counterexample
    assert all(r.ok and r.proven for r in result.condition_checks)


def test_a_wrong_observer_breaks_the_composites_decomposition():
    observer = observer_rate(sym.q, sym.nu, sym.nu_c, sym.nu_c_dot, sym.int_e)
    result = _verify(claim_composite(observer=-observer),
                          VerifyOptions(samples=500, starts=0, exact=False))
    assert result.status == "falsified" and not result.checks[0].ok

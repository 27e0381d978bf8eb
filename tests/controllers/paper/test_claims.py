import casadi as ca

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.verify.claims import FACT_BUILDERS, all_claims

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

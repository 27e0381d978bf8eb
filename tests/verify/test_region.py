from dataclasses import replace

import numpy as np
import pytest

from dcl_sym.controllers import CONTROLLERS
from dcl_sym.controllers.paper.claims import REGION_WEIGHTS
from dcl_sym.errors import ParameterError
from dcl_sym.sim.limits import reference_start
from dcl_sym.verify.region import RegionOptions, certify_region, composite_function

PAPER = CONTROLLERS["paper"]
CLAIM = PAPER.region_claims[0]
QUICK = RegionOptions(samples=2000, rays=200, radii=16, starts=3)


def test_the_box_bounds_the_level_when_it_is_small():
    # a box whose faces are closer than the rising points: the level is the least W
    # on its faces, so the certified set lies inside the searched box
    small = replace(CLAIM, id="small", half_widths=(0.2, 0.2, 0.2, 0.5, 0.5, 0.1, 0.1, 5.0,
                                                    5.0))
    found = certify_region(PAPER, small, QUICK)
    assert found["bound"] == "box" and found["level"] == found["face_min"]
    assert found["level"] <= 0.2**2 / 2 + 1e-9  # V1 on the face y_e = 0.2 at most


def test_bad_settings_are_refused_naming_them():
    with pytest.raises(ParameterError, match="`rays` must be an integer >= 1, got 0"):
        RegionOptions(rays=0)
    with pytest.raises(ParameterError, match="`max_rounds` must be an integer >= 3, got 2"):
        RegionOptions(max_rounds=2)
    with pytest.raises(ParameterError, match=r"`tolerance` must be in \[0, 1\), got 1.5"):
        RegionOptions(tolerance=1.5)
    with pytest.raises(ParameterError, match="`half_widths` must give 9 values"):
        certify_region(PAPER, replace(CLAIM, half_widths=(1.0,) * 3), QUICK)


def test_the_composite_on_the_closed_loop_state():
    # on the reference (q = q_r, nu = nu_c = nu_r at zero error, int e_nu = 0) W is 0
    # with the estimate equal to the disturbance, w |tau_d|^2 / (2 mu) with it at 0
    W = composite_function(PAPER, CLAIM)
    r = reference_start("figure_eight")
    p = PAPER.param_vector()
    on = np.concatenate([[r[0], r[1], r[8]], r[2:4], [0.0, 0.0, 20.0, 25.0], [r[8]]])
    assert float(W(0.0, on, [20.0, 25.0], p)) == pytest.approx(0.0, abs=1e-12)
    on[7:9] = 0.0
    expected = REGION_WEIGHTS["w"] * (20.0**2 + 25.0**2) / (2 * 2000.0)
    assert float(W(0.0, on, [20.0, 25.0], p)) == pytest.approx(expected, rel=1e-12)


def test_the_limited_loop_is_the_law_s_where_alpha_is_1_and_no_wheel_saturates():
    import casadi as ca

    from dcl_sym.controllers.closed_loop import plant_vector
    from dcl_sym.verify.region import claim_search, search_expressions

    p = PAPER.param_vector()
    z, W, W_dot, load, alpha = search_expressions(
        PAPER, CLAIM, p, plant_vector(p[:5], 0.0, (CLAIM.tau_max, CLAIM.tau_max)))
    f = ca.Function("f", [z], [W, W_dot, load, alpha])
    search, _ = claim_search(PAPER, CLAIM)
    near = np.r_[1.0, 0.01 * np.ones(9)]
    # far from the limits the integrators run at their law's rates, exactly
    W_n, W_dot_n, load_n, alpha_n = (float(v) for v in f(near))
    assert load_n < 0.5 and alpha_n == 1.0
    assert [W_n, W_dot_n, load_n] == [float(v) for v in search(near)]
    # beyond a wheel's limit with integration raising the excess (a point where the
    # search found W_dot > 0), the anti-windup holds them; a limit it does not reach
    # (estimate errors alone, S small) leaves them running
    out = [1.3627, -0.808, -0.512, -0.2474, 0.0529, 0.0375, -0.00627, 0.00705, -3.37, -2.34]
    _, W_dot_o, load_o, alpha_o = (float(v) for v in f(out))
    assert load_o > 1 and alpha_o == 0.0 and W_dot_o > 0
    held = near.copy()
    held[8] = 120.0  # the left estimate 120 N m off: tau_l beyond 80 N m
    assert float(f(held)[2]) > 1 and float(f(held)[3]) == 1.0

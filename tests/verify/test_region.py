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

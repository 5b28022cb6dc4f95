"""Eqs. (3)-(5) (models/transmission.py), the inverse rule below 1, and the fixed gear."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.models import transmission as TR


@pytest.mark.parametrize("ratio, expected", [
    (1.0, 0.93),
    (2.0, -0.06 * math.log(2.0) + 0.93),     # 0.88841...
    (1.5, -0.06 * math.log(1.5) + 0.93),
    (27.0, -0.06 * math.log(27.0) + 0.93),   # fixed gear of Table III: 0.73225...
    # inverse rule: below 1 the inverse ratio goes into eq. (5)
    (0.57, -0.06 * math.log(1 / 0.57) + 0.93),
    (0.5, -0.06 * math.log(2.0) + 0.93),
    (0.05, -0.06 * math.log(20.0) + 0.93),   # the paper's 1:20 example
])
def test_eq5_hand_values(ratio, expected):
    assert TR.efficiency(ratio) == pytest.approx(expected, rel=1e-14), f"eq. (5) at GR = {ratio}"


def test_eq5_range_end_values():
    # Fig. 1 runs from 0.88841 (GR 2.0) over 0.93 (GR 1) to 0.89627 (GR 0.57)
    assert TR.efficiency(2.0) == pytest.approx(0.888411169, abs=1e-9), "Fig. 1 at GR = 2"
    assert TR.efficiency(0.57) == pytest.approx(0.896272, abs=1e-6), "Fig. 1 at GR = 0.57"


@pytest.mark.parametrize("ratio", [2.0, 20.0, 27.0, 1.25, 1.0 / 0.57])
def test_inverse_rule_is_exact(ratio):
    assert TR.efficiency(1.0 / ratio) == pytest.approx(TR.efficiency(ratio), rel=1e-15), \
        "eta(1/GR) == eta(GR)"


def test_inverse_rule_half_and_two_are_equal_exactly():
    assert TR.efficiency(0.5) == TR.efficiency(2.0), "eta(0.5) == eta(2), bit for bit"


def test_peak_efficiency_is_at_unity():
    ratios = np.geomspace(0.57, 2.0, 1001)
    eta = TR.efficiency(ratios)
    assert eta.max() <= 0.93 and TR.efficiency(1.0) == 0.93, "Fig. 1 peaks at GR = 1 with 0.93"


@pytest.mark.parametrize("ratio", [0.6, 0.9, 1.1, 2.0])
def test_fixed_gear_follows_the_same_law(ratio):
    # Section II-B: eta_F from (5) with GR_F in place of GR_CVT
    gr_f = 27.0 * ratio
    assert TR.efficiency(gr_f) == pytest.approx(0.93 - 0.06 * abs(math.log(gr_f)), rel=1e-14), "eta_F by (5)"


@pytest.mark.parametrize("s", [0.0, 0.3, math.log(2.0), 3.0])
def test_efficiency_from_log_magnitude_is_affine(s):
    assert TR.efficiency_from_log_magnitude(s) == pytest.approx(0.93 - 0.06 * s, rel=1e-15), \
        "epigraph form 0.93 - 0.06 s"


@pytest.mark.parametrize("w_in, ratio, expected", [(540.0, 27.0, 20.0), (100.0, 0.5, 200.0), (10.0, 2.0, 5.0)])
def test_eq3_output_speed(w_in, ratio, expected):
    assert TR.output_speed_rad_s(w_in, ratio) == pytest.approx(expected, rel=1e-15), "eq. (3): w_out = w_in / GR"


@settings(max_examples=200, deadline=None)
@given(ratio=st.floats(1e-3, 1e3))
def test_efficiency_in_unit_interval_for_any_real_gear(ratio):
    eta = TR.efficiency(ratio)
    assert 0.0 < eta <= 0.93, "0 < eta <= 0.93 for ratios in [1e-3, 1e3]"

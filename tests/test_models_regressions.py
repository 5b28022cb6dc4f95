import re
import sys

import pytest

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from test_models_powertrain import (DIRECT, GR_F, I0, K, MASS_DIRECT, N_MOTORS, RA, R_W, TABLE_I, W0,  # noqa
                                    eta5, make_cfg, paper_chain)

from cvtplan.messages import ConvergenceError, InputError
from cvtplan.models import resolve
from cvtplan.parameters import paper_preset
from cvtplan.models import powertrain as PT
from cvtplan.parameters.params import SizingParams, from_dict
from cvtplan.models.terrain import TERRAINS


def test_convergence_error_reports_the_real_last_change():
    # max_iterations = 1: the only pass moves the mass from 100 kg to 100 + 2 (m_motor + m_GB);
    # by eq. (17) at P_req = P_move(100 kg)/(2*0.93) = 333.4/1.86 = 179 W, m_motor = 1.53 kg, so the
    # change is at least 2 * 1.53 * 1.56 = 4.8 kg -- the message must not say 0.
    p_move = 100.0 * (1.18 * 2.5 + 0.15) + 0.01268 * 100.0 * 2.5**2.06
    m_motor = 0.0386 * (p_move / (2 * 0.93)) ** 0.7098
    with pytest.raises(ConvergenceError) as info:
        resolve(paper_preset().replace(sizing=SizingParams(max_iterations=1)))
    change = float(re.search(r"last change ([0-9.eE+-]+) kg", str(info.value)).group(1))
    assert change >= 2 * m_motor * 1.56, f"reported last change {change} kg"


@pytest.mark.parametrize("value", [[], {"a": 1}])
def test_non_string_preset_is_an_input_error(value):
    with pytest.raises(InputError, match="preset"):
        from_dict({"preset": value})


def test_braking_without_regeneration_takes_nothing_from_the_battery():
    # powertrain.py docstring: "when the load would drive the motor as a generator (I < 0), the
    # motor is unpowered ... so the battery supplies nothing to it".
    cfg = make_cfg(False, accessory=3.0)
    op = PT.operating_point(cfg, TERRAINS["asphalt"], 1.5, accel_m_s2=-3.0)
    assert op["battery_power_W"] == 3.0, "only the accessory load while braking"


def test_direct_drive_ignores_a_cvt_ratio_consistently():
    # drivetrain_efficiency ignores cvt_ratio when has_cvt is False; eq. (8) must then too:
    # w_m = V GR_F / r_w = 1.0 * 27 / 0.1 = 270 rad/s
    op = PT.operating_point(DIRECT, TERRAINS["asphalt"], 1.0, 1.7)
    assert op["motor_speed_rad_s"] == pytest.approx(270.0), "no CVT, no CVT ratio in eq. (8)"

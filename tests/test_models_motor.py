"""DC motor, eqs. (9)-(13) with R_h from (10) (models/motor.py).

The code works in torque and current; the expected values here come from the paper's
power form of eq. (9), V = V_emf + R_a / V_emf (P_m,out + V_emf^2 / R_h), and eq. (12),
P_m,in = V (V - V_emf) / R_a -- a different route to the same quantities.
"""
import math
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.models import motor as M
from cvtplan.parameters.params import MotorParams

# Table III.
K, I0, RA, W0 = 0.039, 1.04, 0.17, 714.0
TABLE3 = MotorParams(K, I0, RA, W0)
RH = K * W0 / I0  # eq. (10): 0.039 * 714 / 1.04 = 26.775 ohm


def paper_power_form(p_out_W, speed_rad_s, k=K, i0=I0, ra=RA, w0=W0):
    """Eqs. (9)-(13) exactly as printed (power form), for p_out > 0 and speed > 0."""
    rh = k * w0 / i0                                   # (10)
    emf = speed_rad_s * k                              # (11)
    v = emf + ra / emf * (p_out_W + emf**2 / rh)       # (9)
    p_in = v * (v - emf) / ra                          # (12)
    return {"voltage_V": v, "current_A": (v - emf) / ra, "input_power_W": p_in,
            "efficiency": p_out_W / p_in}              # (13)


def test_eq10_shunt_resistance_hand_value():
    assert M.shunt_resistance_ohm(TABLE3) == pytest.approx(26.775, rel=1e-14), "eq. (10): 0.039*714/1.04"
    assert TABLE3.shunt_resistance_ohm == pytest.approx(26.775, rel=1e-14), "MotorParams.shunt_resistance_ohm"


def test_eq11_back_emf_hand_value():
    assert M.back_emf_V(600.0, TABLE3) == pytest.approx(23.4, rel=1e-14), "eq. (11): 600 * 0.039"


def test_eq9_to_13_hand_values_at_300_W_600_rad_s():
    # P_out = 300 W at 600 rad/s (T = 0.5 N m), by hand:
    emf = 600.0 * 0.039                                          # 23.4 V
    v = emf + 0.17 / emf * (300.0 + emf**2 / 26.775)             # 25.728... V
    p_in = v * (v - emf) / 0.17                                  # 352.3... W
    op = M.operating_point(0.5, 600.0, TABLE3)
    assert op["voltage_V"] == pytest.approx(v, rel=1e-13), "eq. (9) voltage"
    assert op["current_A"] == pytest.approx((v - emf) / 0.17, rel=1e-13), "armature current (V - E)/Ra"
    assert op["input_power_W"] == pytest.approx(p_in, rel=1e-13), "eq. (12) input power"
    assert op["output_power_W"] == pytest.approx(300.0, rel=1e-15), "P_out = T w"
    assert op["efficiency"] == pytest.approx(300.0 / p_in, rel=1e-13), "eq. (13) efficiency"
    assert 0.85 < op["efficiency"] < 0.86, "about 85 % (hand: 300 / 352.3)"


@pytest.mark.parametrize("torque, speed", [(0.05, 700.0), (0.5, 600.0), (1.2, 300.0), (3.0, 50.0), (0.2, 5.0)])
def test_torque_form_equals_paper_power_form(torque, speed):
    ref = paper_power_form(torque * speed, speed)
    op = M.operating_point(torque, speed, TABLE3)
    for key in ("voltage_V", "current_A", "input_power_W", "efficiency"):
        assert op[key] == pytest.approx(ref[key], rel=1e-12), f"{key}: torque form vs eq. (9) power form"


@pytest.mark.parametrize("torque, speed", [(0.5, 600.0), (2.0, 100.0)])
def test_component_functions_compose(torque, speed):
    i = M.current_A(torque, speed, TABLE3)
    assert i == pytest.approx(torque / K + K * speed / RH, rel=1e-14), "I = T/K + V_emf/R_h"
    v = M.voltage_V(i, speed, TABLE3)
    assert v == pytest.approx(K * speed + RA * i, rel=1e-14), "V = V_emf + R_a I"
    assert M.input_power_W(i, speed, TABLE3) == pytest.approx(v * (v - K * speed) / RA, rel=1e-12), \
        "eq. (12) V (V - E)/Ra equals V I"


def test_no_load_current_at_no_load_speed():
    # at zero torque the current is the no-load current scaled with speed: I0 w / w0
    assert M.current_A(0.0, W0, TABLE3) == pytest.approx(I0, rel=1e-14), "I(T=0, w0) = I0"
    assert M.current_A(0.0, W0 / 2, TABLE3) == pytest.approx(I0 / 2, rel=1e-14), "I(T=0, w0/2) = I0/2"


def test_stall_point_is_finite():
    # w = 0, T = 0.5 N m: I = T/K = 12.82 A, V = Ra I, P_in = Ra I^2, eta = 0
    op = M.operating_point(0.5, 0.0, TABLE3)
    i = 0.5 / 0.039
    assert op["current_A"] == pytest.approx(i, rel=1e-14), "stall current T/K"
    assert op["voltage_V"] == pytest.approx(0.17 * i, rel=1e-14), "stall voltage Ra I"
    assert op["input_power_W"] == pytest.approx(0.17 * i * i, rel=1e-14), "stall power Ra I^2"
    assert op["efficiency"] == 0.0, "no output at stall"


def test_zero_torque_zero_speed_gives_zero_efficiency_not_nan():
    op = M.operating_point(0.0, 0.0, TABLE3)
    assert op["input_power_W"] == 0.0 and op["efficiency"] == 0.0, "0/0 handled as efficiency 0"


# A motor consistent with eq. (21) at V_max = 28.8 V, so that the full-voltage curve ends at w0.
V_MAX = 28.8
W0_21 = (I0 * RA - V_MAX) / (-K)   # eq. (21): (1.04*0.17 - 28.8)/(-0.039) = 733.93 rad/s
CONSISTENT = MotorParams(K, I0, RA, W0_21)


@pytest.mark.parametrize("speed", [100.0, 400.0, 650.0, 700.0])
def test_full_voltage_efficiency_hand_values(speed):
    rh = K * W0_21 / I0
    emf = K * speed
    i = (V_MAX - emf) / RA
    expected = (emf * i - emf**2 / rh) / (V_MAX * i)
    assert M.full_voltage_efficiency(speed, CONSISTENT, V_MAX) == pytest.approx(expected, rel=1e-13), \
        "full-voltage efficiency (E I - E^2/R_h) / (V I)"


def test_full_voltage_efficiency_vanishes_at_the_eq21_no_load_speed():
    # at w0 from (21) the current is I0 and the output E I0 - E^2/R_h = K w0 I0 - K w0 I0 = 0
    assert M.full_voltage_efficiency(W0_21, CONSISTENT, V_MAX) == pytest.approx(0.0, abs=1e-12), \
        "no output at the no-load speed"


def test_full_voltage_efficiency_maximum_is_the_analytic_one():
    # eta(x) = x - rho x^2 / (1 - x), x = E / V, rho = Ra / R_h; d eta / dx = 0 gives
    # x* = 1 - sqrt(rho / (1 + rho)).
    rho = RA / (K * W0_21 / I0)
    x = 1.0 - math.sqrt(rho / (1.0 + rho))
    w_star = x * V_MAX / K
    eta_star = x - rho * x * x / (1.0 - x)
    assert M.full_voltage_efficiency(w_star, CONSISTENT, V_MAX) == pytest.approx(eta_star, rel=1e-12), \
        "value at the analytic maximiser"
    for dw in (-5.0, -0.5, 0.5, 5.0):
        assert M.full_voltage_efficiency(w_star + dw, CONSISTENT, V_MAX) < eta_star, \
            f"analytic maximiser beats w* {dw:+} rad/s"


def test_motor_functions_accept_any_object_with_the_attributes():
    duck = SimpleNamespace(motor_constant_Nm_per_A=K, no_load_current_A=I0,
                           armature_resistance_ohm=RA, no_load_speed_rad_s=W0)
    assert M.operating_point(0.5, 600.0, duck)["input_power_W"] == pytest.approx(
        paper_power_form(300.0, 600.0)["input_power_W"], rel=1e-12), "duck-typed motor"


@settings(max_examples=300, deadline=None)
@given(torque=st.floats(1e-4, 20.0), speed=st.floats(1e-3, 2000.0))
def test_efficiency_in_unit_interval_while_driving(torque, speed):
    eta = M.operating_point(torque, speed, TABLE3)["efficiency"]
    assert 0.0 < eta <= 1.0, "0 < eta_m <= 1 for T > 0, w > 0"


@settings(max_examples=200, deadline=None)
@given(torque=st.floats(1e-3, 20.0), speed=st.floats(1e-2, 2000.0))
def test_input_power_exceeds_output_power_by_the_losses(torque, speed):
    op = M.operating_point(torque, speed, TABLE3)
    losses = RA * op["current_A"] ** 2 + (K * speed) ** 2 / RH   # copper + no-load (shunt) loss
    assert op["input_power_W"] == pytest.approx(torque * speed + losses, rel=1e-11), \
        "energy balance P_in = P_out + Ra I^2 + E^2/R_h"

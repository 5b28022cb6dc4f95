"""Peukert battery, eqs. (14)-(16), and the rate form dE/dt = P_R (P/P_R)^N (models/battery.py)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.models import battery as BAT
from cvtplan.parameters.params import BatteryParams

# Table II battery.
V_BAT, C_AH, R_H, N = 28.8, 7.2, 20.0, 1.1


def paper_step(power_W, dt_s, v=V_BAT, c=C_AH, r=R_H, n=N):
    """Eqs. (14)-(16) for one battery, typed in from the paper."""
    e_nom = v * c * 3600.0                      # energy of a full battery, J
    dt_h = dt_s / 3600.0
    k_b = v * c / r * dt_s * r ** (1.0 / n) * (dt_h * e_nom) ** (-1.0 / n)   # (14)
    e_sup = power_W * dt_s                      # (16)
    return (e_sup / k_b) ** n                   # (15)


def test_rated_power_hand_value():
    assert BAT.rated_power_W(V_BAT, C_AH, R_H) == pytest.approx(28.8 * 7.2 / 20.0, rel=1e-15), \
        "P_R = V C / R = 10.368 W"
    assert BAT.rated_power_W(V_BAT, C_AH, R_H, count=8) == pytest.approx(8 * 10.368, rel=1e-15), \
        "pack P_R = 8 V C / R = 82.944 W"


def test_nominal_energy_hand_value():
    assert BAT.nominal_energy_J(V_BAT, C_AH) == pytest.approx(28.8 * 7.2 * 3600.0, rel=1e-15), "E_nom = V C 3600"
    assert BAT.nominal_energy_J(V_BAT, C_AH, count=8) == pytest.approx(8 * 746496.0, rel=1e-15), "pack E_nom"


def test_eq14_step_constant_hand_value():
    # dt = 1 s: k_b = 10.368 * 1 * 20^(1/1.1) * (1/3600 * 746496)^(-1/1.1); 746496/3600 = 207.36
    expected = 10.368 * 20.0 ** (1 / 1.1) * 207.36 ** (-1 / 1.1)
    assert BAT.peukert_step_constant(V_BAT, C_AH, R_H, N, 1.0) == pytest.approx(expected, rel=1e-13), "eq. (14)"


@pytest.mark.parametrize("power, dt", [(10.368, 1.0), (50.0, 0.1), (200.0, 60.0), (1.0, 3600.0)])
def test_eq15_16_step_energy_matches_the_paper(power, dt):
    assert BAT.peukert_step_energy_J(power, V_BAT, C_AH, R_H, N, dt) == pytest.approx(
        paper_step(power, dt), rel=1e-12), "eqs. (14)-(16) as printed"


def test_eq15_at_rated_power_equals_the_electrical_energy():
    # at P = P_R, (P/P_R)^N = 1: the state-of-charge energy is P dt
    p_r = 28.8 * 7.2 / 20.0
    assert BAT.peukert_step_energy_J(p_r, V_BAT, C_AH, R_H, N, 10.0) == pytest.approx(p_r * 10.0, rel=1e-12), \
        "no Peukert penalty at the rated power"


def test_rate_form_hand_value():
    # pack of 8, 100 W: 82.944 (100 / 82.944)^1.1
    expected = 82.944 * (100.0 / 82.944) ** 1.1
    assert BAT.soc_rate_W(100.0, 82.944, 1.1) == pytest.approx(expected, rel=1e-14), "rate form by hand"


def test_full_pack_lasts_the_rating_time_at_rated_power():
    p_r = BAT.rated_power_W(V_BAT, C_AH, R_H, count=8)
    e_nom = BAT.nominal_energy_J(V_BAT, C_AH, count=8)
    assert e_nom / BAT.soc_rate_W(p_r, p_r, N) == pytest.approx(20.0 * 3600.0, rel=1e-13), \
        "R = 20 h at P = P_R"


@settings(max_examples=300, deadline=None)
@given(power=st.floats(1e-3, 5000.0), dt=st.floats(1e-4, 1e5), n=st.floats(1.0, 1.6))
def test_step_law_equals_rate_form_for_any_step_length(power, dt, n):
    step = BAT.peukert_step_energy_J(power, V_BAT, C_AH, R_H, n, dt)
    rate = BAT.soc_rate_W(power, BAT.rated_power_W(V_BAT, C_AH, R_H), n) * dt
    assert step == pytest.approx(rate, rel=1e-11), "eqs. (14)-(16) == dt P_R (P/P_R)^N"


@settings(max_examples=100, deadline=None)
@given(power=st.floats(1.0, 2000.0), dt=st.floats(1e-2, 1e4), pieces=st.integers(2, 50))
def test_splitting_a_step_does_not_change_the_energy(power, dt, pieces):
    whole = BAT.peukert_step_energy_J(power, V_BAT, C_AH, R_H, N, dt)
    split = pieces * BAT.peukert_step_energy_J(power, V_BAT, C_AH, R_H, N, dt / pieces)
    assert split == pytest.approx(whole, rel=1e-11), "the step length cancels out of (14)-(16)"


def test_steps_integrate_a_varying_power_like_the_rate_form():
    # P(t) = 40 + 30 sin(t / 50) W over 600 s, one battery; Riemann sums of (14)-(16) with
    # shrinking steps converge to the integral of the rate form (trapezoid on a fine grid).
    def power(t):
        return 40.0 + 30.0 * np.sin(t / 50.0)

    p_r = 28.8 * 7.2 / 20.0
    t_fine = np.linspace(0.0, 600.0, 600001)
    rate = p_r * (power(t_fine) / p_r) ** N
    reference = np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t_fine))
    errors = []
    for steps in (60, 600, 6000):
        dt = 600.0 / steps
        mid = (np.arange(steps) + 0.5) * dt
        total = sum(BAT.peukert_step_energy_J(power(t), V_BAT, C_AH, R_H, N, dt) for t in mid)
        errors.append(abs(total - reference) / reference)
    assert errors[-1] < 1e-7, "midpoint sum of Peukert steps converges to the rate-form integral"
    assert errors[0] > errors[1] > errors[2], "error shrinks with the step"


@pytest.mark.parametrize("count", [1, 2, 8, 13])
@pytest.mark.parametrize("power", [5.0, 82.944, 400.0])
def test_pack_of_count_batteries_sharing_the_load(count, power):
    # each battery sees P/count and follows (14)-(16); the pack's rate form uses count P_R1
    dt = 7.0
    per_battery = paper_step(power / count, dt)
    pack_rate = BAT.soc_rate_W(power, BAT.rated_power_W(V_BAT, C_AH, R_H, count=count), N)
    assert count * per_battery == pytest.approx(pack_rate * dt, rel=1e-12), \
        "count x per-battery step == pack rate form x dt"


def test_battery_params_pack_properties():
    b = BatteryParams()
    assert b.rated_power_W == pytest.approx(8 * 28.8 * 7.2 / 20.0, rel=1e-15), "BatteryParams.rated_power_W"
    assert b.nominal_energy_J == pytest.approx(8 * 28.8 * 7.2 * 3600.0, rel=1e-15), "BatteryParams.nominal_energy_J"


@settings(max_examples=300, deadline=None)
@given(ratio=st.floats(1.0, 50.0), n=st.floats(1.0, 1.6))
def test_soc_energy_at_least_electrical_above_rated_power(ratio, n):
    p_r = 82.944
    p = p_r * ratio
    assert BAT.soc_rate_W(p, p_r, n) >= p * (1 - 1e-14), "Peukert energy >= electrical above P_R"


@settings(max_examples=300, deadline=None)
@given(ratio=st.floats(1e-6, 1.0), n=st.floats(1.0, 1.6))
def test_soc_energy_at_most_electrical_below_rated_power(ratio, n):
    p_r = 82.944
    p = p_r * ratio
    assert BAT.soc_rate_W(p, p_r, n) <= p * (1 + 1e-14), "Peukert energy <= electrical below P_R"


@pytest.mark.parametrize("power", [0.0, -5.0])
def test_no_charge_and_no_nan_at_zero_or_negative_power(power):
    assert BAT.soc_rate_W(power, 82.944, 1.1) == 0.0, "rate form clipped at zero power"
    assert BAT.peukert_step_energy_J(power, V_BAT, C_AH, R_H, N, 1.0) == 0.0, "step law clipped at zero power"


def test_array_evaluation():
    p = np.array([0.0, 10.368, 100.0])
    expected = np.array([0.0, 10.368, 10.368 * (100.0 / 10.368) ** 1.1])
    np.testing.assert_allclose(BAT.soc_rate_W(p, 10.368, 1.1), expected, rtol=1e-14,
                               err_msg="rate form over an array")
    assert math.isfinite(float(BAT.soc_rate_W(1e-300, 10.368, 1.1))), "tiny power stays finite"

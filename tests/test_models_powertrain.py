"""The chain track -> gears -> motor -> battery (models/powertrain.py), eqs. (1)-(13) with the
ERRATA fixes of eqs. (6), (7) and (8).

Expected values come from ``paper_chain`` below: the paper's equations typed in, in their
power form (P_m,out = P_move / (eta_CVT eta_F) per motor, eq. (9) in powers), not the
code's torque/current form.
"""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cvtplan.models import powertrain as PT
from cvtplan.models import resolve
from cvtplan.models.design import Configuration
from cvtplan.models.terrain import TERRAINS
from cvtplan.parameters import paper_preset
from cvtplan.parameters.params import BatteryParams, CvtParams, MotorParams, RobotParams

K, I0, RA, W0 = 0.039, 1.04, 0.17, 714.0
GR_F = 27.0
R_W = 0.1
N_MOTORS = 2
FLOOR = 0.05
STANDSTILL = 0.001
MASS_DIRECT = 110.0
MASS_CVT = 110.0 + 2 * 3.8

TABLE_I = {"asphalt": (1.18, 0.15), "grass": (1.21, 0.11), "tile": (1.00, 0.20),
           "dirt": (1.12, 0.31), "gravel": (0.81, 0.01), "brush": (1.53, 0.66)}


def eta5(gr):
    return 0.93 - 0.06 * abs(math.log(gr))


def paper_chain(mass, terrain, v, gr_cvt=1.0, accessory=0.0, has_cvt=False):
    """Battery power etc. from the paper's equations (power form), steady state, v >= standstill."""
    k, b = TABLE_I[terrain]
    v_eff = max(v, FLOOR)                       # low-speed floor: force held at its floor value
    p_floor = mass * (k * v_eff + b) + 0.01268 * mass * v_eff**2.06   # eqs. (1) + (2) = (7)
    p_move = p_floor / v_eff * v
    eta = eta5(GR_F) * (eta5(gr_cvt) if has_cvt else 1.0)             # eq. (6), product (ERRATA)
    p_out = p_move / eta / N_MOTORS                                   # per motor
    w = v * gr_cvt * GR_F / R_W                                       # eq. (8), corrected
    emf = K * w                                                       # (11)
    rh = K * W0 / I0                                                  # (10)
    volt = emf + RA / emf * (p_out + emf**2 / rh)                     # (9)
    p_in = volt * (volt - emf) / RA                                   # (12)
    p_bat = N_MOTORS * p_in + accessory
    return {"track_power_W": p_move, "motor_speed_rad_s": w, "motor_voltage_V": volt,
            "motor_input_power_W": p_in, "motor_output_power_W": p_out,
            "battery_power_W": p_bat, "motor_efficiency": p_out / p_in,       # (13)
            "powertrain_efficiency": p_move / p_bat, "drivetrain_efficiency": eta}


def make_cfg(has_cvt, accessory=0.0, regen=False, inertia=0.0):
    robot = RobotParams(accessory_power_W=accessory, regenerative_braking=regen,
                        low_speed_floor_m_s=FLOOR, standstill_speed_m_s=STANDSTILL)
    motor = MotorParams(K, I0, RA, W0, 28.8, math.inf, inertia)
    return Configuration("cvt" if has_cvt else "direct", has_cvt, MASS_CVT if has_cvt else MASS_DIRECT,
                         motor, GR_F, robot, CvtParams(), BatteryParams(), None)


DIRECT = make_cfg(False)
CVT = make_cfg(True)


def test_eq6_corrected_is_a_product_of_efficiencies():
    expected = (0.93 - 0.06 * math.log(27.0)) * (0.93 - 0.06 * math.log(2.0))   # 0.7322 * 0.8884
    assert PT.drivetrain_efficiency(CVT, 2.0) == pytest.approx(expected, rel=1e-14), "eta_F * eta_CVT"
    assert PT.drivetrain_efficiency(CVT, 2.0) < 1.0, "a sum (the printed typo) would exceed 1"


def test_eq6_direct_drive_has_only_the_fixed_gear():
    assert PT.drivetrain_efficiency(DIRECT, 2.0) == pytest.approx(0.93 - 0.06 * math.log(27.0), rel=1e-14), \
        "direct drive: eta_F only, the CVT ratio is ignored"


def test_eq6_epigraph_variable_replaces_the_log_magnitude():
    expected = (0.93 - 0.06 * math.log(27.0)) * (0.93 - 0.06 * 0.4)
    assert PT.drivetrain_efficiency(CVT, 1.0, cvt_log_magnitude=0.4) == pytest.approx(expected, rel=1e-14), \
        "eta_F (0.93 - 0.06 s)"


@pytest.mark.parametrize("v, gr, expected", [
    (1.0, 1.0, 1.0 * 27.0 / 0.1),          # 270 rad/s
    (1.0, 2.0, 1.0 * 2.0 * 27.0 / 0.1),    # 540 rad/s
    (2.5, 0.57, 2.5 * 0.57 * 27.0 / 0.1),  # 384.75 rad/s
])
def test_eq8_corrected_motor_turns_faster_than_the_wheels(v, gr, expected):
    w = PT.motor_speed_rad_s(CVT, v, gr)
    assert w == pytest.approx(expected, rel=1e-14), "w_m = V GR_CVT GR_F / r_w"
    assert w > v / R_W, "the motor spins faster than the driving wheels"


def test_load_torque_per_motor():
    eta = eta5(27.0) * eta5(1.5)
    expected = 300.0 * 0.1 / (2 * 1.5 * 27.0 * eta)   # F r_w / (n GR_CVT GR_F eta)
    assert PT.motor_torque_Nm(CVT, 300.0, 1.5) == pytest.approx(expected, rel=1e-14), "driving torque"


def test_grade_force():
    # 10 % grade: sin(atan(0.1)) = 0.1 / sqrt(1.01)
    assert PT.grade_force_N(100.0, 10.0) == pytest.approx(100.0 * 9.80665 * 0.1 / math.sqrt(1.01), rel=1e-14), \
        "m g sin(theta)"


def test_traction_force_adds_inertia_and_grade():
    k, b = TABLE_I["grass"]
    m = MASS_DIRECT
    expected = (m * (k * 1.2 + b) + 0.01268 * m * 1.2**2.06) / 1.2 + m * 0.3 + m * 9.80665 * 0.05 / math.sqrt(1.0025)
    got = PT.traction_force_N(DIRECT, TERRAINS["grass"], 1.2, accel_m_s2=0.3, grade_percent=5.0)
    assert got == pytest.approx(expected, rel=1e-13), "F = P_move/V + m a + m g sin(theta)"


def test_motor_acceleration_from_eq8():
    # d/dt (V GR GR_F / r_w) = GR_F / r_w (a GR + V dGR/dt) = 270 (0.5 * 1.2 + 2 * 0.1)
    assert PT.motor_accel_rad_s2(CVT, 2.0, 0.5, 1.2, 0.1) == pytest.approx(270.0 * (0.6 + 0.2), rel=1e-14), \
        "d(w_m)/dt"


CHAIN_CASES = [(t, v, gr) for t in sorted(TABLE_I) for v in (0.02, 0.05, 0.16, 0.5, 1.3, 2.2)
               for gr in (0.57, 1.0, 1.7)]


@pytest.mark.parametrize("terrain, v, gr", CHAIN_CASES)
def test_cvt_chain_matches_the_paper_equations(terrain, v, gr):
    ref = paper_chain(MASS_CVT, terrain, v, gr, has_cvt=True)
    op = PT.operating_point(CVT, TERRAINS[terrain], v, gr)
    for key, want in ref.items():
        assert op[key] == pytest.approx(want, rel=1e-11), f"{key} at {terrain}, {v} m/s, GR {gr}"


@pytest.mark.parametrize("terrain", sorted(TABLE_I))
@pytest.mark.parametrize("v", [0.003, 0.05, 0.16, 1.0, 2.5])
def test_direct_chain_matches_the_paper_equations(terrain, v):
    ref = paper_chain(MASS_DIRECT, terrain, v)
    op = PT.operating_point(DIRECT, TERRAINS[terrain], v)
    for key, want in ref.items():
        assert op[key] == pytest.approx(want, rel=1e-11), f"{key} at {terrain}, {v} m/s"


def test_accessory_power_is_added_to_the_battery():
    cfg = make_cfg(False, accessory=25.0)
    ref = paper_chain(MASS_DIRECT, "asphalt", 1.0, accessory=25.0)
    assert PT.operating_point(cfg, TERRAINS["asphalt"], 1.0)["battery_power_W"] == pytest.approx(
        ref["battery_power_W"], rel=1e-12), "P_bat = n P_m,in + P_acc"


@pytest.mark.parametrize("v", [0.0, 1e-12, 1e-6, STANDSTILL * 0.999])
@pytest.mark.parametrize("cfg_name", ["direct", "cvt"])
def test_standstill_draws_only_the_accessory_power(v, cfg_name):
    cfg = make_cfg(cfg_name == "cvt", accessory=12.5)
    op = PT.operating_point(cfg, TERRAINS["brush"], v, 2.0)
    assert op["battery_power_W"] == 12.5, "standstill: battery power = accessory power"
    assert op["motor_current_A"] == 0.0 and op["motor_voltage_V"] == 0.0, "motors off"
    assert op["powertrain_efficiency"] == 0.0 and op["motor_efficiency"] == 0.0, "efficiency 0 at standstill"


def test_braking_with_regeneration_returns_power():
    cfg = make_cfg(False, regen=True)
    k, b = TABLE_I["asphalt"]
    m, v, a = MASS_DIRECT, 1.5, -3.0
    force = (m * (k * v + b) + 0.01268 * m * v**2.06) / v + m * a          # negative
    torque = force * R_W / (N_MOTORS * GR_F) * eta5(GR_F)                    # generator side
    w = v * GR_F / R_W
    i = torque / K + K * w / (K * W0 / I0)
    volt = K * w + RA * i
    op = PT.operating_point(cfg, TERRAINS["asphalt"], v, accel_m_s2=a)
    assert force < 0, "the case is a braking one"
    assert op["battery_power_W"] == pytest.approx(N_MOTORS * volt * i, rel=1e-12), "regenerated power by hand"
    assert op["battery_power_W"] < 0, "the battery is charged"


def test_rotor_inertia_adds_torque():
    j = 2e-4
    cfg = make_cfg(True, inertia=j)
    base = PT.operating_point(CVT, TERRAINS["tile"], 1.0, 1.2, accel_m_s2=0.4, cvt_ratio_rate_per_s=-0.2)
    with_j = PT.operating_point(cfg, TERRAINS["tile"], 1.0, 1.2, accel_m_s2=0.4, cvt_ratio_rate_per_s=-0.2)
    dw = 27.0 / 0.1 * (0.4 * 1.2 + 1.0 * -0.2)
    assert with_j["motor_torque_Nm"] - base["motor_torque_Nm"] == pytest.approx(j * dw, rel=1e-9), \
        "T gains J d(w_m)/dt"


# ---- properties on the paper robots -------------------------------------------------------

@pytest.fixture(scope="module")
def paper_robots():
    return resolve(paper_preset())


SPEEDS = st.one_of(st.just(0.0), st.floats(0.0, 1e-6), st.floats(0.0, 0.1), st.floats(0.0, 5.0))


@settings(max_examples=300, deadline=None)
@given(v=SPEEDS, gr=st.floats(0.57, 2.0), terrain=st.sampled_from(sorted(TABLE_I)),
       which=st.sampled_from(["direct", "cvt"]), accel=st.floats(-2.0, 2.0), grade=st.floats(-20.0, 20.0))
def test_no_nan_anywhere(paper_robots, v, gr, terrain, which, accel, grade):
    op = PT.operating_point(paper_robots[which], TERRAINS[terrain], v, gr, accel, grade)
    bad = [k for k, val in op.items() if not math.isfinite(float(val))]
    assert not bad, f"non-finite {bad}"


@settings(max_examples=300, deadline=None)
@given(v=st.one_of(st.floats(STANDSTILL, 0.1), st.floats(STANDSTILL, 5.0)), gr=st.floats(0.57, 2.0),
       terrain=st.sampled_from(sorted(TABLE_I)), which=st.sampled_from(["direct", "cvt"]))
def test_efficiencies_in_unit_interval_while_driving(paper_robots, v, gr, terrain, which):
    op = PT.operating_point(paper_robots[which], TERRAINS[terrain], v, gr)
    for key in ("motor_efficiency", "powertrain_efficiency", "drivetrain_efficiency"):
        assert 0.0 < op[key] <= 1.0, f"{key} in (0, 1]"
    assert op["powertrain_efficiency"] <= op["motor_efficiency"], "powertrain <= motor efficiency"


@settings(max_examples=200, deadline=None)
@given(v=st.one_of(st.just(0.0), st.floats(0.0, STANDSTILL, exclude_max=True)), gr=st.floats(0.57, 2.0),
       terrain=st.sampled_from(sorted(TABLE_I)), which=st.sampled_from(["direct", "cvt"]),
       accessory=st.floats(0.0, 200.0))
def test_standstill_property(paper_robots, v, gr, terrain, which, accessory):
    cfg = dataclasses.replace(paper_robots[which],
                              robot=dataclasses.replace(paper_robots[which].robot, accessory_power_W=accessory))
    op = PT.operating_point(cfg, TERRAINS[terrain], v, gr)
    assert op["battery_power_W"] == accessory, "below the standstill speed only the accessory load draws"


def test_numpy_evaluation_matches_scalar(paper_robots):
    v = np.array([0.0, 0.01, 0.3, 1.1, 2.4])
    ratio = np.array([2.0, 2.0, 1.5, 1.0, 0.8])
    arr = PT.operating_point(paper_robots["cvt"], TERRAINS["dirt"], v, ratio)
    for j in range(v.size):
        one = PT.operating_point(paper_robots["cvt"], TERRAINS["dirt"], float(v[j]), float(ratio[j]))
        assert arr["battery_power_W"][j] == pytest.approx(one["battery_power_W"], rel=1e-14), \
            "vectorised == scalar battery power"


# Battery power of the direct-drive robot is increasing with speed only above a terrain-dependent
# speed (0.22 m/s on asphalt to 0.51 m/s on brush, from eq. (1)'s b/V force and the copper loss),
# not from the low-speed floor on: see the report.  The property is checked from 0.6 m/s on.
@settings(max_examples=200, deadline=None)
@given(v1=st.floats(0.6, 2.6), dv=st.floats(1e-3, 2.0), terrain=st.sampled_from(sorted(TABLE_I)))
def test_direct_battery_power_increases_with_speed(paper_robots, v1, dv, terrain):
    cfg = paper_robots["direct"]
    v2 = v1 + dv
    hi = PT.operating_point(cfg, TERRAINS[terrain], v2)
    assume(hi["motor_voltage_V"] <= cfg.motor.max_voltage_V)   # feasible range
    lo = PT.operating_point(cfg, TERRAINS[terrain], v1)
    assert hi["battery_power_W"] > lo["battery_power_W"], "P_bat(v2) > P_bat(v1) for v2 > v1"

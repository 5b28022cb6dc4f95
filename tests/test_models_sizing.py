"""Motor and gearbox sizing, eqs. (17)-(26), and its fixed point (models/sizing.py, models/design.py)."""
import dataclasses
import math

import pytest

from cvtplan.messages import ConvergenceError, InfeasibleError, InputError
from cvtplan.models import resolve
from cvtplan.models import sizing as S
from cvtplan.parameters import paper_preset
from cvtplan.parameters.params import MotorSection, SizingParams, table3_preset

P = 230.0  # a required power near Table III's (ERRATA: 225-236 W)


def test_eq17_motor_mass():
    assert S.motor_mass_kg(P) == pytest.approx(0.0386 * 230.0**0.7098, rel=1e-14), "eq. (17)"
    assert 1.83 < S.motor_mass_kg(P) < 1.84, "about 1.83 kg at 230 W"


def test_eq18_motor_constant():
    expected = -1e-9 * 230.0**2 + 3e-5 * 230.0 + 0.0323   # = -5.29e-5 + 0.0069 + 0.0323 = 0.0391471
    assert S.motor_constant_Nm_per_A(P) == pytest.approx(expected, rel=1e-14), "eq. (18)"
    assert S.motor_constant_Nm_per_A(P) == pytest.approx(0.0391471, rel=1e-12), "eq. (18) by hand"


def test_eq19_no_load_current():
    # 5e-6 * 52900 + 0.0028 * 230 + 0.1589 = 0.2645 + 0.644 + 0.1589 = 1.0674
    assert S.no_load_current_A(P) == pytest.approx(1.0674, rel=1e-12), "eq. (19)"


def test_eq20_armature_resistance():
    assert S.armature_resistance_ohm(P) == pytest.approx(41.245 * 230.0**-1.005, rel=1e-14), "eq. (20)"
    assert 0.1745 < S.armature_resistance_ohm(P) < 0.1746, "41.245 / 236.3 = 0.17452 ohm at 230 W"


def test_eq21_no_load_speed():
    i0, ra, k = 1.0674, 41.245 * 230.0**-1.005, 0.0391471
    expected = (i0 * ra - 28.8) / (-k)   # (1.0674 * 0.17452 - 28.8) / (-0.0391471) = 730.9 rad/s
    assert S.no_load_speed_rad_s(i0, ra, k, 28.8) == pytest.approx(expected, rel=1e-14), "eq. (21)"
    assert 730 < expected < 732, "hand value"


@pytest.mark.parametrize("ratio, expected", [(27.0, 0.004 * 27 + 0.560), (1.0, 0.564), (0.0, 0.56)])
def test_eq24_gearbox_mass_fraction(ratio, expected):
    assert S.gearbox_mass_fraction(ratio) == pytest.approx(expected, rel=1e-14), "eq. (24)"


def test_eq25_gearbox_mass():
    assert S.gearbox_mass_kg(27.0, 1.8) == pytest.approx(0.668 * 1.8, rel=1e-14), "eq. (25): 0.668 * 1.8 kg"


@pytest.mark.parametrize("basis, expected", [
    ("track_total", 400.0),
    ("track_per_motor", 400.0 / 2),
    ("motor_output", 400.0 / (2 * 0.75)),
])
def test_required_power_bases(basis, expected):
    assert S.required_power_W(400.0, basis, 2, 0.75) == pytest.approx(expected, rel=1e-15), f"P_req on {basis}"


def analytic_max_efficiency_speed(k, i0, ra, w0, v_max):
    """Full-voltage efficiency eta(x) = x - rho x^2/(1-x), x = K w / V, rho = Ra / R_h: maximum at
    x* = 1 - sqrt(rho / (1 + rho)) (d eta/dx = 0), so w* = x* V / K."""
    rho = ra / (k * w0 / i0)
    return (1.0 - math.sqrt(rho / (1.0 + rho))) * v_max / k


def test_max_efficiency_speed_on_the_full_voltage_curve():
    k, i0, ra = 0.0391471, 1.0674, 41.245 * 230.0**-1.005
    w0 = (i0 * ra - 28.8) / (-k)
    mot = S.SizedMotor(k, i0, ra, w0)
    got = S.max_efficiency_speed_rad_s(mot, 28.8, "max_voltage")
    assert got == pytest.approx(analytic_max_efficiency_speed(k, i0, ra, w0, 28.8), rel=1e-8), \
        "omega_eff,max equals the analytic maximiser"


@pytest.fixture(scope="module")
def paper_direct():
    return resolve(paper_preset())["direct"]


def one_more_pass(res, base=100.0, n=2, v=2.5, r_w=0.1, v_max=28.8, k_t=1.18, b_t=0.15):
    """One pass of Section III by hand from the returned mass and gear ratio."""
    m = res.robot_mass_kg
    p_move = m * (k_t * v + b_t) + 0.01268 * m * v**2.06                       # (1) + (2)
    eta_f = 0.93 - 0.06 * math.log(res.fixed_gear_ratio)                       # (5)
    p_req = p_move / (n * eta_f)                                               # preset basis motor_output
    m_motor = 0.0386 * p_req**0.7098                                           # (17)
    k = -1e-9 * p_req**2 + 3e-5 * p_req + 0.0323                               # (18)
    i0 = 5e-6 * p_req**2 + 0.0028 * p_req + 0.1589                             # (19)
    ra = 41.245 * p_req**-1.005                                                # (20)
    w0 = (i0 * ra - v_max) / (-k)                                              # (21)
    w_eff = analytic_max_efficiency_speed(k, i0, ra, w0, v_max)
    gr = w_eff / (v / r_w)                                                     # (22)-(23)
    m_gb = (0.004 * gr + 0.560) * m_motor                                      # (24)-(25)
    mass = base + n * (m_motor + m_gb)                                         # (26), one per motor
    return {"required_power_W": p_req, "motor_constant_Nm_per_A": k, "no_load_current_A": i0,
            "armature_resistance_ohm": ra, "no_load_speed_rad_s": w0, "max_efficiency_speed_rad_s": w_eff,
            "fixed_gear_ratio": gr, "motor_mass_kg": m_motor, "gearbox_mass_kg": m_gb, "robot_mass_kg": mass}


@pytest.mark.parametrize("key", ["required_power_W", "motor_constant_Nm_per_A", "no_load_current_A",
                                 "armature_resistance_ohm", "no_load_speed_rad_s", "max_efficiency_speed_rad_s",
                                 "fixed_gear_ratio", "motor_mass_kg", "gearbox_mass_kg", "robot_mass_kg"])
def test_sizing_result_is_a_fixed_point(paper_direct, key):
    again = one_more_pass(paper_direct.sizing)
    assert getattr(paper_direct.sizing, key) == pytest.approx(again[key], rel=1e-7), \
        f"{key}: one more pass by hand reproduces it"


def test_sizing_reports_its_iterations(paper_direct):
    res = paper_direct.sizing
    assert res.iteration_count == len(res.iterations) >= 2, "iterations recorded"
    assert res.iterations[-1].robot_mass_kg == res.robot_mass_kg, "last iteration is the result"
    assert abs(res.iterations[-1].robot_mass_kg - res.iterations[-2].robot_mass_kg) < 1e-9, \
        "stopped when the mass settled (tolerance 1e-9 kg)"
    assert res.iteration_count <= 15, "converges within a few iterations (paper: usually five)"


def test_each_iteration_feeds_the_next(paper_direct):
    it = paper_direct.sizing.iterations
    for prev, nxt in zip(it[:-1], it[1:], strict=True):
        m = prev.robot_mass_kg
        p_move = m * (1.18 * 2.5 + 0.15) + 0.01268 * m * 2.5**2.06
        expected = p_move / (2 * (0.93 - 0.06 * math.log(prev.fixed_gear_ratio)))
        assert nxt.required_power_W == pytest.approx(expected, rel=1e-12), "P_req from the previous mass and gear"


def test_first_iteration_starts_from_the_base_mass(paper_direct):
    first = paper_direct.sizing.iterations[0]
    p_move = 100.0 * (1.18 * 2.5 + 0.15) + 0.01268 * 100.0 * 2.5**2.06
    assert first.required_power_W == pytest.approx(p_move / (2 * 0.93), rel=1e-12), \
        "first pass: base mass, gear efficiency of ratio 1 (0.93)"


TABLE_III = {
    "no_load_speed_rad_s": 714.0,
    "no_load_current_A": 1.04,
    "armature_resistance_ohm": 0.17,
    "motor_constant_Nm_per_A": 0.039,
}


@pytest.mark.parametrize("key", sorted(TABLE_III))
def test_table_iii_motor_within_5_percent(paper_direct, key):
    got = getattr(paper_direct.motor, key)
    assert got == pytest.approx(TABLE_III[key], rel=0.05), f"Table III {key}: {got} vs {TABLE_III[key]}"


def test_table_iii_fixed_gear_within_5_percent(paper_direct):
    assert paper_direct.fixed_gear_ratio == pytest.approx(27.0, rel=0.05), "Table III GR_F = 27"


def test_required_power_in_the_errata_window(paper_direct):
    assert 225.0 <= paper_direct.sizing.required_power_W <= 236.0, "ERRATA: P_req about 225-236 W"


def test_cvt_robot_shares_the_motor_and_carries_two_cvts():
    robots = resolve(paper_preset())
    assert robots["cvt"].motor == robots["direct"].motor, "preset cvt_motor = shared"
    assert robots["cvt"].fixed_gear_ratio == robots["direct"].fixed_gear_ratio, "same fixed gear"
    assert robots["cvt"].mass_kg == pytest.approx(robots["direct"].mass_kg + 2 * 3.8, rel=1e-14), \
        "m_cvt = m_direct + 2 x 3.8 kg"


def test_resized_cvt_robot_is_sized_with_its_cvt_mass():
    params = paper_preset().replace(sizing=SizingParams(cvt_motor="resized"))
    robots = resolve(params)
    res = robots["cvt"].sizing
    m = res.robot_mass_kg
    assert m == pytest.approx(100.0 + 7.6 + 2 * (res.motor_mass_kg + res.gearbox_mass_kg), rel=1e-12), \
        "eq. (26) with the CVT mass added"
    assert res.required_power_W > robots["direct"].sizing.required_power_W, "heavier robot, larger motor"


def test_given_motor_and_gear_skip_the_vendor_fits():
    robots = resolve(table3_preset())
    d = robots["direct"]
    assert (d.motor.motor_constant_Nm_per_A, d.motor.no_load_current_A, d.motor.armature_resistance_ohm,
            d.motor.no_load_speed_rad_s, d.fixed_gear_ratio) == (0.039, 1.04, 0.17, 714.0, 27.0), \
        "Table III motor and gear used as given"
    res = d.sizing
    assert res.robot_mass_kg == pytest.approx(100.0 + 2 * res.motor_mass_kg * (1 + 0.004 * 27 + 0.56), rel=1e-12), \
        "masses still follow (17), (24)-(26)"


def test_non_convergence_raises_a_convergence_error():
    params = paper_preset().replace(sizing=SizingParams(max_iterations=1))
    with pytest.raises(ConvergenceError, match=r"did not settle within 1 iterations"):
        resolve(params)


def test_impossible_voltage_raises_an_infeasible_error():
    # V_max = 0.1 V < I0 Ra (about 0.19 V): eq. (21) gives a negative no-load speed
    params = paper_preset().replace(motor=MotorSection(max_voltage_V=0.1))
    with pytest.raises(InfeasibleError, match=r"omega0=-.*must be > 0"):
        resolve(params)


def test_oversized_design_raises_an_infeasible_error():
    # a robot so heavy that P_req passes the root of eq. (18) (K < 0 above ~31 kW): 20 t at
    # 2.5 m/s on asphalt needs 3.18 W/kg, 34 kW per motor through GR_F = 1 (design speeds
    # are capped at 100 m/s, which 106 kg does not reach it with)
    params = paper_preset().replace(robot=dataclasses.replace(paper_preset().robot, base_mass_kg=20000.0))
    with pytest.raises(InfeasibleError, match=r"K=-"):
        resolve(params)


def test_error_types_are_the_documented_ones():
    assert issubclass(InputError, ValueError) and issubclass(InfeasibleError, ValueError), "ValueError family"
    assert issubclass(ConvergenceError, RuntimeError), "ConvergenceError is a RuntimeError"


def test_unknown_design_terrain_is_an_input_error():
    with pytest.raises(InputError, match=r"robot\.design_terrain.*'asfalt'.*did you mean 'asphalt'"):
        S.size_drive(100.0, 0.0, 0.1, 2, 2.5, "asfalt", 28.8, "motor_output", "max_voltage")

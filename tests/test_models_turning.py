"""Skid-steer turning (models/terrain.py, models/powertrain.py): the turning moment and power,
the side speeds and forces, each side's motor current, and the planner's symmetric equivalent.

Expected values are worked out here by hand from the equations (M_r = m c_t sign(omega),
P_turn = m c_t |omega|, v = V -+ omega W / 2, F = F / 2 -+ M_r / W, eq. (5)'s gear efficiency,
eq. (8)'s motor speed and eq. (9) I = T / K + K omega / R_h with R_h = K omega_0 / I_0), never
from the code's output.
"""
import math

import casadi as ca
import numpy as np
import pytest

from cvtplan.messages import InputError
from cvtplan.models import powertrain as PT
from cvtplan.models import terrain as T
from cvtplan.models.design import Configuration
from cvtplan.parameters.params import BatteryParams, CvtParams, MotorParams, RobotParams

# A robot with round numbers: K = 0.05 N m/A, I_0 = 1 A, R_a = 0.5 ohm, omega_0 = 500 rad/s
# (so R_h = K omega_0 / I_0 = 25 ohm and K omega / R_h = omega / 500), GR_F = 20, r_w = 0.1 m,
# two motors (one per side), 50 kg, track width 0.5 m, 10 W of accessories.
K, I0, RA, W0 = 0.05, 1.0, 0.5, 500.0
GR, RW, MASS, WIDTH, ACC = 20.0, 0.1, 50.0, 0.5, 10.0
C_T = 2.0                                   # m^2/s^2
ETA = 0.93 - 0.06 * math.log(20.0)          # eq. (5) for GR_F = 20: 0.75026...


def make_cfg(motor_count=2, accessory=ACC):
    robot = RobotParams(motor_count=motor_count, accessory_power_W=accessory, track_width_m=WIDTH,
                        low_speed_floor_m_s=0.05, standstill_speed_m_s=0.001)
    return Configuration("direct", False, MASS, MotorParams(K, I0, RA, W0, 48.0), GR, robot, CvtParams(),
                         BatteryParams(), None)


CFG = make_cfg()


def hand_current(side_speed, side_force, motors_per_side=1):
    """Eq. (9) for one motor of a side moving forwards: omega = v GR / r_w (eq. 8),
    T = F r_w / (n_side GR eta) driving, F r_w eta / (n_side GR) braking; I clipped at 0."""
    w = side_speed * GR / RW
    torque = side_force * RW / (motors_per_side * GR) * (1 / ETA if side_force >= 0 else ETA)
    return max(torque / K + K * w / (K * W0 / I0), 0.0), w


# ------------------------------------------------------------------ moment and power
@pytest.mark.parametrize("omega, moment, power", [
    (0.4, 50 * 2.0 * 1, 50 * 2.0 * 0.4),     # 100 N m, 40 W
    (-0.4, -100.0, 40.0),                    # the moment follows the turn, the power does not
    (0.0, 0.0, 0.0),                         # no turn, no moment
    (2.5, 100.0, 250.0),
])
def test_turning_moment_and_power(omega, moment, power):
    assert T.turning_moment_Nm(MASS, omega, C_T) == pytest.approx(moment, rel=1e-15)
    assert T.turning_power_W(MASS, omega, C_T) == pytest.approx(power, rel=1e-15)


def test_turning_power_is_moment_times_yaw_rate():
    omega = np.linspace(-3, 3, 13)
    assert np.allclose(T.turning_moment_Nm(MASS, omega, C_T) * omega, T.turning_power_W(MASS, omega, C_T),
                       rtol=1e-15, atol=0)


def test_turning_coefficient_from_friction():
    # uniform pressure on two tracks: mu g L / 4; four wheels at +-L/2: mu g L / 2
    assert T.turning_coefficient_m2_s2(0.5, 0.4) == pytest.approx(0.5 * 9.80665 * 0.4 / 4, rel=1e-15)
    assert T.turning_coefficient_m2_s2(0.5, 0.4, "wheels") == pytest.approx(0.980665, rel=1e-15)
    with pytest.raises(InputError, match="contact"):
        T.turning_coefficient_m2_s2(0.5, 0.4, "legs")


def test_terrain_turning_not_given():
    assert T.Terrain("x", 1.0, 0.1).turning_m2_s2 is None
    assert T.Terrain("x", 1.0, 0.1, float("nan")).turning_m2_s2 is None, "NaN means not given"
    assert not T.Terrain("x", 1.0, 0.1).has_turning and T.Terrain("x", 1.0, 0.1, 0.0).has_turning
    assert all(t.turning_m2_s2 is None for t in T.TERRAINS.values()), "Table I gives no turning coefficient"


# ------------------------------------------------------------------ sides
def test_side_speeds_and_forces_by_hand():
    v_l, v_r = PT.side_speeds_m_s(1.0, 0.4, WIDTH)
    assert (v_l, v_r) == pytest.approx((1.0 - 0.1, 1.0 + 0.1), rel=1e-15)     # omega W / 2 = 0.1
    f_l, f_r = PT.side_forces_N(60.0, MASS, 0.4, C_T, WIDTH)
    assert (f_l, f_r) == pytest.approx((30.0 - 200.0, 30.0 + 200.0), rel=1e-15)  # M_r / W = 100 / 0.5
    # -170 * 0.9 + 230 * 1.1 = 100 = F V + m c_t |omega| = 60 + 40
    assert f_l * v_l + f_r * v_r == pytest.approx(100.0, rel=1e-14)


def test_power_identity_on_arrays():
    rng = np.random.default_rng(19)
    v, omega, f = rng.uniform(-2, 2, 200), rng.uniform(-3, 3, 200), rng.uniform(-300, 300, 200)
    c, w = rng.uniform(0, 5, 200), rng.uniform(0.2, 1.5, 200)
    v_l, v_r = PT.side_speeds_m_s(v, omega, w)
    f_l, f_r = PT.side_forces_N(f, MASS, omega, c, w)
    assert np.allclose(f_l * v_l + f_r * v_r, f * v + MASS * c * np.abs(omega), rtol=1e-12, atol=1e-9)


def test_body_motion_inverts_the_side_speeds():
    v, omega = PT.body_motion(*PT.side_speeds_m_s(0.3, -0.7, 0.555), 0.555)
    assert (v, omega) == pytest.approx((0.3, -0.7), rel=1e-14)
    # a log's wheel speeds: turning on the spot at 0.0551 m/s per side, W = 0.555 m
    v, omega = PT.body_motion(-0.0551, 0.0551, 0.555)
    assert v == 0.0 and omega == pytest.approx(0.1102 / 0.555, rel=1e-14)


def test_body_traction_force_turns_the_resistance_against_the_motion():
    asphalt = T.TERRAINS["asphalt"]
    # eqs. (1)-(2) at 1 m/s: 50 (1.18 + 0.15) + 0.01268 * 50 = 67.134 N, against the motion
    assert PT.body_traction_force_N(CFG, asphalt, 1.0) == pytest.approx(67.134, rel=1e-12)
    assert PT.body_traction_force_N(CFG, asphalt, -1.0) == pytest.approx(-67.134, rel=1e-12)
    assert PT.body_traction_force_N(CFG, asphalt, 0.0) == 0.0, "turning on the spot: no rolling resistance"
    # m a and grade as in traction_force_N: 50 * 0.2 + 50 g 0.1 / sqrt(1.01)
    assert PT.body_traction_force_N(CFG, asphalt, 0.0, 0.2, 10.0) == pytest.approx(
        10.0 + 50 * 9.80665 * 0.1 / math.sqrt(1.01), rel=1e-12)
    assert PT.body_traction_force_N(CFG, asphalt, 0.7) == pytest.approx(PT.traction_force_N(CFG, asphalt, 0.7),
                                                                        rel=1e-15)


# ------------------------------------------------------------------ side currents
def test_pure_turning_draws_current_at_zero_speed():
    op = PT.side_operating_points(CFG, 0.0, 0.4, 0.0, C_T)
    # sides at -+0.1 m/s, forces -+200 N; the left side mirrored: 0.1 m/s, +200 N.
    # omega_m = 0.1 * 20 / 0.1 = 20 rad/s, T = 200 * 0.1 / (20 eta) = 1 / eta,
    # I = T / K + K omega / R_h = 20 / eta + 0.04 = 26.70 A, V = K omega + R_a I = 1 + I / 2
    current = 20.0 / ETA + 0.04
    volt = 1.0 + 0.5 * current
    for side in ("left", "right"):
        assert op[side]["motor_speed_rad_s"] == pytest.approx(20.0, rel=1e-15)
        assert op[side]["motor_current_A"] == pytest.approx(current, rel=1e-14)
        assert op[side]["motor_voltage_V"] == pytest.approx(volt, rel=1e-14)
        assert op[side]["battery_power_W"] == pytest.approx(volt * current, rel=1e-14)
    assert op["left"]["speed_m_s"] == pytest.approx(-0.1) and op["left"]["force_N"] == pytest.approx(-200.0)
    assert op["battery_power_W"] == pytest.approx(2 * volt * current + ACC, rel=1e-14)
    assert op["turning_moment_Nm"] == 100.0 and op["turning_power_W"] == pytest.approx(40.0, rel=1e-15)
    assert current > 20, "a turn on the spot costs current; the straight model gave 0"


def test_side_currents_while_driving_and_turning():
    op = PT.side_operating_points(CFG, 1.0, 0.4, 60.0, C_T)
    # left: 0.9 m/s pushing -170 N: braking torque, I = -17 eta + 0.36 < 0, clipped (no regeneration)
    assert op["left"]["motor_current_A"] == 0.0 and op["left"]["battery_power_W"] == 0.0
    # right: 1.1 m/s, 230 N: omega_m = 220 rad/s, T = 23 / (20 eta), I = 23 / eta + 0.44
    current = 23.0 / ETA + 0.44
    assert op["right"]["motor_speed_rad_s"] == pytest.approx(220.0, rel=1e-15)
    assert op["right"]["motor_current_A"] == pytest.approx(current, rel=1e-14)
    assert op["right"]["motor_voltage_V"] == pytest.approx(0.05 * 220 + 0.5 * current, rel=1e-14)
    assert op["right"]["motor_current_A"] == pytest.approx(hand_current(1.1, 230.0)[0], rel=1e-14)


def test_reverse_mirrors_forward():
    # backwards at 0.5 m/s pushing 40 N backwards: each side -0.5 m/s, -20 N, computed as +0.5, +20:
    # omega_m = 100 rad/s, T = 20 * 0.1 / (20 eta) = 0.1 / eta, I = 2 / eta + 0.2
    back = PT.side_operating_points(CFG, -0.5, 0.0, -40.0, C_T)
    fwd = PT.side_operating_points(CFG, 0.5, 0.0, 40.0, C_T)
    for side in ("left", "right"):
        assert back[side]["motor_current_A"] == pytest.approx(2.0 / ETA + 0.2, rel=1e-14)
        for key in ("motor_current_A", "motor_voltage_V", "motor_speed_rad_s", "battery_power_W",
                    "traction_power_W"):
            assert back[side][key] == pytest.approx(fwd[side][key], rel=1e-15), key
    # turning backwards mirrors turning forwards with the sides swapped
    back = PT.side_operating_points(CFG, -0.5, 0.4, -40.0, C_T)
    fwd = PT.side_operating_points(CFG, 0.5, -0.4, 40.0, C_T)
    assert back["left"]["motor_current_A"] == pytest.approx(fwd["left"]["motor_current_A"], rel=1e-15)
    assert back["right"]["motor_current_A"] == pytest.approx(fwd["right"]["motor_current_A"], rel=1e-15)


def test_straight_driving_sides_are_the_one_motor_chain():
    op = PT.side_operating_points(CFG, 0.7, 0.0, 80.0, C_T)
    chain = PT.operating_point_from_force(CFG, 0.7, 80.0)
    for side in ("left", "right"):
        assert op[side]["motor_current_A"] == pytest.approx(chain["motor_current_A"], rel=1e-15)
    assert op["battery_power_W"] == pytest.approx(chain["battery_power_W"], rel=1e-15)


def test_four_motors_share_a_side():
    cfg = make_cfg(motor_count=4)
    op = PT.side_operating_points(cfg, 0.0, 0.4, 0.0, C_T)
    # two motors per side: each carries 100 N of the side's 200 N: T = 0.5 / eta, I = 10 / eta + 0.04
    assert op["right"]["motor_current_A"] == pytest.approx(10.0 / ETA + 0.04, rel=1e-14)
    volt = 1.0 + 0.5 * (10.0 / ETA + 0.04)
    assert op["right"]["battery_power_W"] == pytest.approx(2 * volt * (10.0 / ETA + 0.04), rel=1e-14)


def test_odd_motor_count_is_refused():
    with pytest.raises(InputError, match=r"robot\.motor_count = 3: .*even"):
        PT.side_operating_points(make_cfg(motor_count=3), 0.0, 0.4, 0.0, C_T)


def test_a_side_at_standstill_draws_nothing():
    # turning about the left side: V = omega W / 2, v_L = 0
    op = PT.side_operating_points(CFG, 0.1, 0.4, 0.0, C_T)
    assert op["left"]["motor_current_A"] == 0.0 and op["right"]["motor_current_A"] > 0


def test_whole_log_as_arrays():
    v = np.array([0.0, 0.5, -0.5, 1.0, 0.0])
    omega = np.array([0.4, 0.0, 0.0, 0.4, 0.0])
    f = np.array([0.0, 40.0, -40.0, 60.0, 0.0])
    op = PT.side_operating_points(CFG, v, omega, f, C_T)
    right = op["right"]["motor_current_A"]
    assert right.shape == (5,)
    assert right[0] == pytest.approx(20.0 / ETA + 0.04, rel=1e-14)
    assert right[1] == pytest.approx(2.0 / ETA + 0.2, rel=1e-14) and right[2] == pytest.approx(right[1], rel=1e-15)
    assert right[3] == pytest.approx(23.0 / ETA + 0.44, rel=1e-14)
    assert right[4] == 0.0 and op["battery_power_W"][4] == pytest.approx(ACC), "standstill: accessories only"


# ------------------------------------------------------------------ the planner's equivalent
def test_turning_equivalent_by_hand():
    u, f = PT.turning_equivalent(1.0, 0.4, 60.0, MASS, C_T, WIDTH)
    assert (u, f) == pytest.approx((1.0, 60.0 + 40.0), rel=1e-15)       # max(1, 0.1); (F V + m c |w|) / u
    u, f = PT.turning_equivalent(0.0, 0.4, 0.0, MASS, C_T, WIDTH)
    assert (u, f) == pytest.approx((0.1, 400.0), rel=1e-14)             # 2 m c_t / W = 400 N
    u, f = PT.turning_equivalent(-0.5, 0.0, -40.0, MASS, C_T, WIDTH)
    assert (u, f) == pytest.approx((0.5, 40.0), rel=1e-15)              # reversing mirrored
    u, f = PT.turning_equivalent(0.0, 0.0, 25.0, MASS, C_T, WIDTH)
    assert (u, f) == (0.0, 25.0), "no motion: finite, F itself"


def test_turning_equivalent_speed_is_the_mean_side_speed():
    rng = np.random.default_rng(3)
    v, omega = rng.uniform(-2, 2, 500), rng.uniform(-4, 4, 500)
    u, f = PT.turning_equivalent(v, omega, 50.0, MASS, C_T, WIDTH)
    v_l, v_r = PT.side_speeds_m_s(v, omega, WIDTH)
    assert np.allclose(u, 0.5 * (np.abs(v_l) + np.abs(v_r)), rtol=1e-14, atol=0)
    assert np.allclose(f * u, 50.0 * v + MASS * C_T * np.abs(omega), rtol=1e-12, atol=1e-12), "power exact"


def test_turning_equivalent_is_exact_straight_and_on_the_spot():
    for v, omega, force in ((0.8, 0.0, 70.0), (0.0, 0.6, 0.0), (0.0, -0.6, 0.0)):
        u, f = PT.turning_equivalent(v, omega, force, MASS, C_T, WIDTH)
        one = PT.operating_point_from_force(CFG, u, f)
        sides = PT.side_operating_points(CFG, v, omega, force, C_T)
        for side in ("left", "right"):
            assert one["motor_current_A"] == pytest.approx(sides[side]["motor_current_A"], rel=1e-13)
        assert one["battery_power_W"] == pytest.approx(sides["battery_power_W"], rel=1e-13)


# ------------------------------------------------------------------ CasADi
def test_casadi_evaluation_equals_numpy():
    syms = [ca.SX.sym(n) for n in ("v", "w", "f", "c")]
    op = PT.side_operating_points(CFG, *syms)
    u, f_eq = PT.turning_equivalent(syms[0], syms[1], syms[2], MASS, syms[3], WIDTH)
    outs = [op["left"]["motor_current_A"], op["right"]["motor_current_A"], op["left"]["motor_voltage_V"],
            op["right"]["motor_voltage_V"], op["battery_power_W"], op["turning_power_W"], u, f_eq]
    fn = ca.Function("sides", syms, outs)
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(-1.5, 1.5, 60), rng.uniform(-2, 2, 60), rng.uniform(-150, 150, 60),
                           rng.uniform(0, 4, 60)])
    pts = np.vstack([pts, [[0.0, 0.4, 0.0, 2.0], [-0.5, 0.0, -40.0, 2.0], [0.0, 0.0, 10.0, 2.0],
                           [0.1, 0.4, 0.0, 2.0]]])
    v, w, f, c = pts.T
    num = PT.side_operating_points(CFG, v, w, f, c)
    nu, nf = PT.turning_equivalent(v, w, f, MASS, c, WIDTH)
    expected = [num["left"]["motor_current_A"], num["right"]["motor_current_A"], num["left"]["motor_voltage_V"],
                num["right"]["motor_voltage_V"], num["battery_power_W"], num["turning_power_W"], nu, nf]
    got = fn(*pts.T)
    for name, g, e in zip(("I_L", "I_R", "V_L", "V_R", "P_bat", "P_turn", "u", "F_eq"), got, expected, strict=True):
        assert np.allclose(np.asarray(g).ravel(), e, rtol=1e-12, atol=1e-12), name


# ------------------------------------------------------------------ the slip law (issue 26)
# m c_t = 100 N m; L = 0.5 m, s_0 = 0.1, v_f = 0.05 m/s.  Expected values worked out by hand:
# M_r = m c_t tanh(z), z = omega L / (2 s_0 u), u = sqrt(V^2 + v_f^2).
#   V = 0.2, omega = 0.1:   u = sqrt(0.0425) = 0.2061553,  z = 0.05 / 0.0412311 = 1.2126781,
#                           tanh z = 0.8374810 -> 83.74810 N m, P = 8.374810 W
#   V = 1.0, omega = 0.5:   u = 1.0012492, z = 1.2484404, tanh z = 0.8478457 -> 84.78457 N m
#   V = 0,   omega = 0.004: u = 0.05, z = 0.2, tanh 0.2 = 0.1973753 -> 19.73753 N m
#   V = 2.0, omega = 0.01:  u = 2.0006249, z = 0.0124961, tanh z = 0.0124954 -> 1.249545 N m
SLIP = T.TurningLaw("slip", wheelbase_m=0.5, slip_scale=0.1, speed_floor_m_s=0.05)


@pytest.mark.parametrize("speed, omega, moment", [
    (0.2, 0.1, 83.74810414), (1.0, 0.5, 84.78457326), (0.0, 0.004, 19.73753202), (2.0, 0.01, 1.249544519),
    (-0.2, 0.1, 83.74810414),        # reversing: the slip angle's magnitude is that of V's
])
def test_slip_law_hand_values(speed, omega, moment):
    assert T.turning_moment_Nm(MASS, omega, C_T, SLIP, speed) == pytest.approx(moment, rel=1e-9)
    assert T.turning_power_W(MASS, omega, C_T, SLIP, speed) == pytest.approx(moment * omega, rel=1e-9)
    assert T.slip_turning_fraction(omega, speed, 0.5, 0.1, 0.05) == pytest.approx(moment / 100.0, rel=1e-9)


def test_slip_law_is_odd_in_omega_and_even_in_speed():
    rng = np.random.default_rng(26)
    v, w = rng.uniform(-2, 2, 300), rng.uniform(-3, 3, 300)
    m = T.turning_moment_Nm(MASS, w, C_T, SLIP, v)
    assert np.allclose(T.turning_moment_Nm(MASS, -w, C_T, SLIP, v), -m, rtol=0, atol=1e-12)
    assert np.allclose(T.turning_moment_Nm(MASS, w, C_T, SLIP, -v), m, rtol=0, atol=1e-12)
    p = T.turning_power_W(MASS, w, C_T, SLIP, v)
    assert np.all(p >= 0) and np.allclose(p, T.turning_power_W(MASS, -w, C_T, SLIP, v), rtol=0, atol=1e-12)
    # never beyond Coulomb's moment, which it approaches
    assert np.all(np.abs(m) <= MASS * C_T)


def test_slip_law_limits():
    # straight: no moment at any speed
    for v in (0.0, 0.05, 0.3, -1.0):
        assert T.turning_moment_Nm(MASS, 0.0, C_T, SLIP, v) == 0.0
    # on the spot: the full Coulomb moment (today's saturated value) once omega L / 2 >> s_0 v_f
    for w in (0.3, 1.0, -2.0):
        coulomb = T.turning_moment_Nm(MASS, w, C_T)
        assert abs(coulomb) == 100.0
        assert T.turning_moment_Nm(MASS, w, C_T, SLIP, 0.0) == pytest.approx(coulomb, rel=1e-10)
        assert T.turning_power_W(MASS, w, C_T, SLIP, 0.0) == pytest.approx(T.turning_power_W(MASS, w, C_T),
                                                                           rel=1e-10)
    # a gentle curve at speed: linear, m c_t omega L / (2 s_0 V) = 100 * 0.02 * 0.5 / (0.2 * 2) = 2.5 N m
    assert T.turning_moment_Nm(MASS, 0.02, C_T, SLIP, 2.0) == pytest.approx(2.5, rel=2e-3)
    # the moment grows with the yaw rate and falls with the speed
    w = np.linspace(0.0, 2.0, 50)
    assert np.all(np.diff(T.turning_moment_Nm(MASS, w, C_T, SLIP, 0.5)) > 0)
    v = np.linspace(0.0, 2.0, 50)
    assert np.all(np.diff(T.turning_moment_Nm(MASS, 0.3, C_T, SLIP, v)) < 0)


def test_slip_law_is_smooth_at_rest_with_casadi():
    v, w = ca.SX.sym("v"), ca.SX.sym("w")
    m = T.turning_moment_Nm(MASS, w, C_T, SLIP, v)
    p = T.turning_power_W(MASS, w, C_T, SLIP, v)
    x = ca.vertcat(v, w)
    fn = ca.Function("law", [x], [ca.jacobian(ca.vertcat(m, p), x), ca.hessian(p, x)[0]])
    for at in ([0.0, 0.0], [0.0, 1e-9], [1e-9, 0.0], [0.3, -0.2]):
        jac, hess = (np.asarray(a) for a in fn(at))
        assert np.all(np.isfinite(jac)) and np.all(np.isfinite(hess)), at
    jac, hess = (np.asarray(a) for a in fn([0.0, 0.0]))
    # dM/domega at rest = m c_t L / (2 s_0 v_f) = 100 * 0.5 / 0.01 = 5000 N m s; dM/dV = 0
    assert jac[0, 1] == pytest.approx(5000.0, rel=1e-12) and jac[0, 0] == 0.0
    # P = M omega: d2P/domega2 = 2 dM/domega = 10000 at rest
    assert hess[1, 1] == pytest.approx(10000.0, rel=1e-12)
    # CasADi and numpy agree
    g = ca.Function("m", [v, w], [m])
    for a, b in ((0.2, 0.1), (0.0, 0.004), (-1.0, 0.7)):
        assert float(g(a, b)) == pytest.approx(T.turning_moment_Nm(MASS, b, C_T, SLIP, a), rel=1e-14)


def test_slip_law_in_the_sides_and_the_planner_equivalent():
    # V = 0.2, omega = 0.1, F = 60 N: M_r = 83.74810 N m, F_L,R = 30 -+ 83.74810 / 0.5
    f_l, f_r = PT.side_forces_N(60.0, MASS, 0.1, C_T, WIDTH, SLIP, 0.2)
    assert (f_l, f_r) == pytest.approx((30.0 - 167.4962083, 30.0 + 167.4962083), rel=1e-9)
    u, f = PT.turning_equivalent(0.2, 0.1, 60.0, MASS, C_T, WIDTH, SLIP)
    # u = max(0.2, 0.025); F_eq = (60 * 0.2 + 8.374810) / 0.2
    assert (u, f) == pytest.approx((0.2, (12.0 + 8.374810414) / 0.2), rel=1e-9)
    # the robot's own law by default: robot.turning_law = "slip"
    robot = RobotParams(motor_count=2, accessory_power_W=ACC, track_width_m=WIDTH, low_speed_floor_m_s=0.05,
                        standstill_speed_m_s=0.001, turning_law="slip", wheelbase_m=0.5, turning_slip_scale=0.1)
    assert T.turning_law(robot) == SLIP
    cfg = Configuration("direct", False, MASS, MotorParams(K, I0, RA, W0, 48.0), GR, robot, CvtParams(),
                        BatteryParams(), None)
    op = PT.side_operating_points(cfg, 0.2, 0.1, 60.0, C_T)
    assert op["turning_moment_Nm"] == pytest.approx(83.74810414, rel=1e-9)
    assert op["right"]["force_N"] == pytest.approx(197.4962083, rel=1e-9)
    # the default robot keeps Coulomb's law (every paper number stays)
    assert T.turning_law(RobotParams()).law == "coulomb"
    assert PT.side_operating_points(CFG, 0.2, 0.1, 60.0, C_T)["turning_moment_Nm"] == 100.0


# Falling friction (r_k = 0.4, v_d = 0.1 m/s, with SLIP's L = 0.5, s_0 = 0.1, v_f = 0.05), by hand:
# factor = r_k + (1 - r_k) exp(-(omega L / (2 v_d))^2)
#   V = 0,   omega = 1.0: z = 50, tanh = 1; q = 2.5, exp(-6.25) = 0.0019304541 -> 0.4011582725 -> 40.11582725 N m
#   V = 0.2, omega = 0.1: tanh z = 0.8374810414; q = 0.25, exp(-0.0625) = 0.9394130628
#                         -> 0.9636478377 -> 80.70367946 N m
FALLING = T.TurningLaw("slip", wheelbase_m=0.5, slip_scale=0.1, speed_floor_m_s=0.05, kinetic_ratio=0.4,
                       decay_speed_m_s=0.1)


@pytest.mark.parametrize("speed, omega, moment", [(0.0, 1.0, 40.11582725), (0.2, 0.1, 80.70367946),
                                                  (0.0, -1.0, -40.11582725)])
def test_falling_friction_hand_values(speed, omega, moment):
    assert T.turning_moment_Nm(MASS, omega, C_T, FALLING, speed) == pytest.approx(moment, rel=1e-9)
    assert T.turning_power_W(MASS, omega, C_T, FALLING, speed) == pytest.approx(moment * omega, rel=1e-9)
    assert T.falling_friction_factor(omega * 0.25, 0.4, 0.1) == pytest.approx(
        moment / (100.0 * np.tanh(omega * 0.5 / (0.2 * np.hypot(speed, 0.05)))), rel=1e-9)


def test_falling_friction_limits_and_default():
    # r_k = 1 (the default) is the slip law exactly; a fast spin tends to r_k of Coulomb's moment
    assert T.TurningLaw("slip", 0.5, 0.1, 0.05, 1.0, 0.1) == SLIP
    assert T.turning_law(RobotParams(turning_law="slip", wheelbase_m=0.5, turning_slip_scale=0.1)).kinetic_ratio == 1.0
    assert T.turning_moment_Nm(MASS, 5.0, C_T, FALLING, 0.0) == pytest.approx(40.0, rel=1e-12)
    # a spin on the spot: the moment falls with the spin rate once the wheels slide fast
    w = np.linspace(0.5, 2.0, 30)
    assert np.all(np.diff(T.turning_moment_Nm(MASS, w, C_T, FALLING, 0.0)) < 0)
    # straight: no moment; odd in omega
    assert T.turning_moment_Nm(MASS, 0.0, C_T, FALLING, 0.3) == 0.0
    with pytest.raises(InputError, match="robot.turning_kinetic_ratio"):
        RobotParams(turning_kinetic_ratio=1.5)
    with pytest.raises(InputError, match="robot.turning_decay_speed_m_s"):
        RobotParams(turning_decay_speed_m_s=0.0)


def test_falling_friction_reaches_the_sides_and_the_planner():
    # the robot's keys build the law that side_operating_points and turning_equivalent use
    robot = RobotParams(motor_count=2, accessory_power_W=ACC, track_width_m=WIDTH, low_speed_floor_m_s=0.05,
                        standstill_speed_m_s=0.001, turning_law="slip", wheelbase_m=0.5, turning_slip_scale=0.1,
                        turning_kinetic_ratio=0.4, turning_decay_speed_m_s=0.1)
    assert T.turning_law(robot) == FALLING
    # V = 0.2, omega = 0.1, F = 60 N: M_r = 80.70367946 N m; F_eq = (60 * 0.2 + 8.070367946) / 0.2
    u, f = PT.turning_equivalent(0.2, 0.1, 60.0, MASS, C_T, WIDTH, T.turning_law(robot))
    assert (u, f) == pytest.approx((0.2, 100.3518397), rel=1e-9)
    cfg = Configuration("direct", False, MASS, MotorParams(K, I0, RA, W0, 48.0), GR, robot, CvtParams(),
                        BatteryParams(), None)
    op = PT.side_operating_points(cfg, 0.2, 0.1, 60.0, C_T)
    assert op["turning_moment_Nm"] == pytest.approx(80.70367946, rel=1e-9)
    assert op["right"]["force_N"] == pytest.approx(30.0 + 80.70367946 / WIDTH, rel=1e-9)


def test_falling_friction_is_smooth_at_rest_with_casadi():
    v, w = ca.SX.sym("v"), ca.SX.sym("w")
    m = T.turning_moment_Nm(MASS, w, C_T, FALLING, v)
    p = T.turning_power_W(MASS, w, C_T, FALLING, v)
    x = ca.vertcat(v, w)
    fn = ca.Function("law", [x], [ca.jacobian(ca.vertcat(m, p), x), ca.hessian(p, x)[0]])
    for at in ([0.0, 0.0], [0.0, 1e-9], [1e-9, 0.0], [0.3, -0.2]):
        jac, hess = (np.asarray(a) for a in fn(at))
        assert np.all(np.isfinite(jac)) and np.all(np.isfinite(hess)), at
    # at rest the factor is 1 with zero slope: dM/domega = m c_t L / (2 s_0 v_f) = 5000 as without the fall
    jac, _ = (np.asarray(a) for a in fn([0.0, 0.0]))
    assert jac[0, 1] == pytest.approx(5000.0, rel=1e-12) and jac[0, 0] == 0.0
    g = ca.Function("m", [v, w], [m])
    assert float(g(0.2, 0.1)) == pytest.approx(80.70367946, rel=1e-9)


def test_turning_law_is_a_checked_key():
    with pytest.raises(InputError, match=r"robot.turning_law.*coulomb.*slip"):
        RobotParams(turning_law="slipp")
    with pytest.raises(InputError, match="robot.turning_slip_scale"):
        RobotParams(turning_slip_scale=0.0)
    with pytest.raises(InputError, match="robot.wheelbase_m"):
        RobotParams(wheelbase_m=-1.0)


# ------------------------------------------------------------------ rolling at each side's speed
def _side_rolling_cfg():
    robot = RobotParams(motor_count=2, accessory_power_W=ACC, track_width_m=WIDTH, low_speed_floor_m_s=0.05,
                        standstill_speed_m_s=0.001, side_rolling_resistance=True)
    return Configuration("direct", False, MASS, MotorParams(K, I0, RA, W0, 48.0), GR, robot, CvtParams(),
                         BatteryParams(), None)


def test_side_rolling_resistance_by_hand():
    """Asphalt (k 1.18, b 0.15), 50 kg, W = 0.5 m, Coulomb c_t = 2 (couple 100 / 0.5 = 200 N).
    On the spot at omega = 0.4 the sides roll at -+0.1 m/s: eqs. (1)-(2) at 0.1 m/s give
    (50 (1.18 * 0.1 + 0.15) + 0.01268 * 50 * 0.1^2.06) / 0.1 = 134.0552 N for the whole robot,
    67.0276 N per side against its motion; F_L,R = -+(67.0276 + 200)."""
    asphalt = T.TERRAINS["asphalt"]
    cfg = _side_rolling_cfg()
    f_l, f_r = PT.side_traction_forces_N(cfg, asphalt, 0.0, 0.4, 0.0, 0.0, C_T)
    assert (f_l, f_r) == pytest.approx((-267.0276, 267.0276), rel=1e-6)
    # the body's model rolls nothing on the spot: only the couple
    assert PT.side_traction_forces_N(CFG, asphalt, 0.0, 0.4, 0.0, 0.0, C_T) == pytest.approx((-200.0, 200.0),
                                                                                           rel=1e-15)
    # straight driving is the body's either way: F / 2 each, m a and grade included
    for cfg_ in (cfg, CFG):
        f = PT.body_traction_force_N(CFG, asphalt, 0.7, 0.3, 5.0)
        assert PT.side_traction_forces_N(cfg_, asphalt, 0.7, 0.0, 0.3, 5.0, C_T) == pytest.approx((f / 2, f / 2),
                                                                                                rel=1e-14)
    # the planner's equivalent has the sides' power: 2 x 0.1 x 267.0276 = 53.40552 W at u = 0.1
    res = (asphalt.k_m_s2, asphalt.b_m2_s3, 0.05)
    u, feq = PT.turning_equivalent(0.0, 0.4, 0.0, MASS, C_T, WIDTH, None, res)
    assert (u, feq) == pytest.approx((0.1, 534.0552), rel=1e-6)
    # and power is exact while driving and turning: F_L v_L + F_R v_R = F_eq u
    v, w = 0.3, 0.5
    f_l, f_r = PT.side_traction_forces_N(cfg, asphalt, v, w, 0.0, 0.0, C_T)
    v_l, v_r = PT.side_speeds_m_s(v, w, WIDTH)
    u, feq = PT.turning_equivalent(v, w, PT.body_traction_force_N(cfg, asphalt, v), MASS, C_T, WIDTH, None, res)
    assert feq * u == pytest.approx(f_l * v_l + f_r * v_r, rel=1e-12)


def test_side_rolling_makes_a_slow_spin_cost_more_force_than_a_fast_one():
    # eq. (1)'s m b is a power: the force m b / v falls with the side speed v = omega W / 2
    asphalt = T.TERRAINS["asphalt"]
    cfg = _side_rolling_cfg()
    slow = PT.side_traction_forces_N(cfg, asphalt, 0.0, 0.3, turning_m2_s2=0.0)[1]
    fast = PT.side_traction_forces_N(cfg, asphalt, 0.0, 0.9, turning_m2_s2=0.0)[1]
    # 25 (1.18 + 0.15 / 0.075) = 79.5 N against 25 (1.18 + 0.15 / 0.225) = 46.17 N (+ eq. 2's track loss)
    assert slow == pytest.approx(79.5 + 0.5 * 0.01268 * 50 * 0.075 ** 1.06, rel=1e-9)
    assert fast == pytest.approx(25 * (1.18 + 0.15 / 0.225) + 0.5 * 0.01268 * 50 * 0.225 ** 1.06, rel=1e-9)

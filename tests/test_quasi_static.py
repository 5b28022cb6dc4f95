"""Quasi-static optimum (ocp/verification/quasi_static.py): a true minimum against a brute-force scan, the
shapes of Figs. 2 and 4 with the paper preset, top speeds, and the limits."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cvtplan.models import powertrain as PT
from cvtplan.models import resolve
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.verification import quasi_static as Q
from cvtplan.parameters import paper_preset

# The brute-force candidates: a dense geometric grid of the CVT range plus exactly 1.0.
SCAN_RATIOS = np.unique(np.concatenate([np.geomspace(0.57, 2.0, 20001), [1.0]]))


@pytest.fixture(scope="module")
def robots():
    return resolve(paper_preset())


def scan(cfg, terrain, speed):
    """Least battery power over the scanned ratios that respect the voltage and current limits."""
    op = PT.operating_point(cfg, terrain, np.full(SCAN_RATIOS.shape, speed), SCAN_RATIOS)
    ok = op["motor_voltage_V"] <= cfg.motor.max_voltage_V
    if math.isfinite(cfg.motor.max_current_A):
        ok &= op["motor_current_A"] <= cfg.motor.max_current_A
    if not ok.any():
        return None, math.inf
    p = np.where(ok, op["battery_power_W"], np.inf)
    j = int(np.argmin(p))
    return float(SCAN_RATIOS[j]), float(p[j])


SCAN_SPEEDS = [0.01, 0.05, 0.16, 0.3, 0.5, 0.8, 1.2, 1.6, 1.7, 2.0, 2.4, 2.55, 2.8, 3.3, 3.9, 4.5]


@pytest.mark.parametrize("terrain", sorted(TERRAINS))
@pytest.mark.parametrize("speed", SCAN_SPEEDS)
def test_cvt_ratio_is_a_true_minimum(robots, terrain, speed):
    cfg, ter = robots["cvt"], TERRAINS[terrain]
    r_scan, p_scan = scan(cfg, ter, speed)
    st = Q.steady_state(cfg, ter, speed)
    if r_scan is None:
        assert not st["feasible"][0], "no scanned ratio is feasible, nor is the reported one"
        return
    assert st["feasible"][0], "a feasible ratio exists and is found"
    assert st["battery_power_W"][0] <= p_scan * (1 + 1e-12), "no scanned feasible ratio draws less power"
    assert st["cvt_ratio"][0] == pytest.approx(r_scan, rel=2e-3), "the optimal ratio is the scan's argmin"


@pytest.mark.parametrize("speed", [0.3, 1.0, 2.0])
def test_cvt_optimum_under_a_current_limit(robots, speed):
    base = robots["cvt"]
    # a current limit that binds at the unconstrained optimum
    free = Q.steady_state(base, TERRAINS["brush"], speed)
    limit = 0.9 * float(free["motor_current_A"][0])
    cfg = dataclasses.replace(base, motor=dataclasses.replace(base.motor, max_current_A=limit))
    r_scan, p_scan = scan(cfg, TERRAINS["brush"], speed)
    st = Q.steady_state(cfg, TERRAINS["brush"], speed)
    if r_scan is None:
        assert not st["feasible"][0], "infeasible under the current limit"
        return
    assert st["feasible"][0] and st["motor_current_A"][0] <= limit * (1 + 1e-12), "current limit respected"
    assert st["battery_power_W"][0] <= p_scan * (1 + 1e-12), "true minimum under the current limit"


@pytest.mark.parametrize("window", [1e-2, 1e-3, 1e-4])
def test_a_feasible_window_narrower_than_the_search_grid_is_found(robots, window):
    """Voltage and current limits that leave only a sliver of ratios (``window`` wide in ln
    GR, below the search grid's step): the optimum is found inside it, as a dense scan finds."""
    base, ter, speed = robots["cvt"], TERRAINS["brush"], 1.5
    op = PT.operating_point(base, ter, np.full(SCAN_RATIOS.shape, speed), SCAN_RATIOS)
    r0 = 1.4                                             # the window: [r0, r0 e^window]
    i_lim = float(np.interp(r0, SCAN_RATIOS, op["motor_current_A"]))
    v_lim = float(np.interp(r0 * math.exp(window), SCAN_RATIOS, op["motor_voltage_V"]))
    cur, volt = op["motor_current_A"], op["motor_voltage_V"]
    assert np.all(np.diff(cur[SCAN_RATIOS > 1.2]) < 0) and np.all(np.diff(volt[SCAN_RATIOS > 1.2]) > 0)
    cfg = dataclasses.replace(base, motor=dataclasses.replace(base.motor, max_current_A=i_lim, max_voltage_V=v_lim))
    st = Q.steady_state(cfg, ter, speed)
    assert st["feasible"][0], "the sliver of feasible ratios is found"
    r = float(st["cvt_ratio"][0])
    assert r0 * (1 - 1e-9) <= r <= r0 * math.exp(window) * (1 + 1e-9)
    assert st["motor_current_A"][0] <= i_lim * (1 + 1e-12) and st["motor_voltage_V"][0] <= v_lim * (1 + 1e-12)
    _, p_scan = scan(cfg, ter, speed)
    if math.isfinite(p_scan):
        assert st["battery_power_W"][0] <= p_scan * (1 + 1e-12)


def test_direct_drive_reports_ratio_one_and_voltage_feasibility(robots):
    cfg = robots["direct"]
    v = np.linspace(0.0, 3.0, 61)
    st = Q.steady_state(cfg, TERRAINS["asphalt"], v)
    assert np.all(st["cvt_ratio"] == 1.0), "direct drive has no CVT ratio to choose"
    assert np.array_equal(st["feasible"], st["motor_voltage_V"] <= cfg.motor.max_voltage_V), \
        "direct feasibility is V <= V_max"


@pytest.mark.parametrize("which", ["direct", "cvt"])
@pytest.mark.parametrize("terrain", sorted(TERRAINS))
def test_every_feasible_point_respects_the_voltage_limit(robots, which, terrain):
    cfg = robots[which]
    st = Q.steady_state(cfg, TERRAINS[terrain], np.linspace(0.0, 5.0, 201))
    volt = st["motor_voltage_V"][st["feasible"]]
    assert volt.size > 0, "some speeds are feasible"
    assert np.all(volt <= cfg.motor.max_voltage_V * (1 + 1e-12)), "V <= V_max wherever feasible"
    ratio = st["cvt_ratio"]
    assert np.all((ratio >= cfg.ratio_bounds[0]) & (ratio <= cfg.ratio_bounds[1])), "ratio within the range"


# ---- Fig. 4: the ratio along speed on asphalt -------------------------------------------

@pytest.mark.parametrize("speed", [0.05, 0.1, 0.2, 0.3, 0.4])
def test_fig4_ratio_at_upper_limit_at_low_speed(robots, speed):
    r, ok = Q.optimal_ratio(robots["cvt"], TERRAINS["asphalt"], speed)
    assert ok[0] and r[0] == pytest.approx(2.0, abs=1e-9), "GR_CVT = 2.0 at low speed"


@pytest.mark.parametrize("speed", np.round(np.arange(1.8, 2.4001, 0.05), 3).tolist())
def test_fig4_plateau_at_exactly_one(robots, speed):
    r, ok = Q.optimal_ratio(robots["cvt"], TERRAINS["asphalt"], speed)
    assert ok[0] and abs(r[0] - 1.0) <= 1e-6, "GR_CVT = 1 on the plateau (not a smoothed neighbourhood)"


def test_fig4_ratio_falls_monotonically_from_2_to_1(robots):
    v = np.linspace(0.05, 2.4, 200)
    r, _ = Q.optimal_ratio(robots["cvt"], TERRAINS["asphalt"], v)
    assert np.all(np.diff(r) <= 1e-9), "ratio non-increasing with speed up to the plateau"


@pytest.fixture(scope="module")
def top_speeds(robots):
    return {k: Q.top_speed_m_s(robots[k], TERRAINS["asphalt"]) for k in ("direct", "cvt")}


@pytest.mark.parametrize("share", [0.9, 0.97, 0.999])
def test_fig4_ratio_below_one_at_the_high_end(robots, top_speeds, share):
    r, ok = Q.optimal_ratio(robots["cvt"], TERRAINS["asphalt"], share * top_speeds["cvt"])
    assert ok[0] and r[0] < 1.0, "GR_CVT < 1 near the CVT's top speed"


# ---- Fig. 2: crossover of the powertrain efficiencies -----------------------------------

def test_fig2_crossover_between_04_and_07(robots):
    v = np.linspace(0.1, 2.4, 2301)
    d = Q.steady_state(robots["direct"], TERRAINS["asphalt"], v)["powertrain_efficiency"]
    c = Q.steady_state(robots["cvt"], TERRAINS["asphalt"], v)["powertrain_efficiency"]
    sign = np.sign(c - d)
    changes = np.nonzero(np.diff(sign))[0]
    assert changes.size == 1, "one crossover between 0.1 and 2.4 m/s"
    crossing = v[changes[0]]
    assert 0.4 < crossing < 0.7, f"crossover at {crossing:.3f} m/s (paper: near 0.5)"
    assert sign[0] > 0 and sign[-1] < 0, "CVT better below, direct better above"


def hand_powertrain_efficiency(cfg, terrain, v, cvt_ratio=None):
    """Fig. 2's efficiency P_track / P_bat by hand from the paper's equations, v above the
    low-speed floor, level ground, no rotor inertia, no accessory load: P_track from eqs.
    (1)-(2) and (7); eta from eqs. (5)-(6) (a product); omega from eq. (8) (corrected);
    I = P_out / V_emf + V_emf / R_h from eqs. (9)-(10); P_bat = n V I from eq. (12)."""
    m, mot, n = cfg.mass_kg, cfg.motor, cfg.robot.motor_count
    p_track = m * (terrain.k_m_s2 * v + terrain.b_m2_s3) + 0.01268 * m * v**2.06
    eta = 0.93 - 0.06 * abs(math.log(cfg.fixed_gear_ratio))
    if cvt_ratio is None:  # direct drive: no CVT in the chain, and the motor turns at the gear's speed
        cvt_ratio = 1.0
    else:
        eta *= 0.93 - 0.06 * abs(math.log(cvt_ratio))
    p_out = p_track / eta / n
    emf = mot.motor_constant_Nm_per_A * v * cvt_ratio * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m
    rh = mot.motor_constant_Nm_per_A * mot.no_load_speed_rad_s / mot.no_load_current_A
    current = p_out / emf + emf / rh
    volt = emf + mot.armature_resistance_ohm * current
    return p_track / (n * volt * current)


@pytest.mark.parametrize("name", ["direct", "cvt"])
@pytest.mark.parametrize("speed", [0.16, 1.0, 2.0])
def test_powertrain_efficiency_is_track_over_battery_power(robots, name, speed):
    """Against the paper's equations written out here, at the ratio the optimum chose (the
    direct-drive robot has no CVT: no eta_CVT, and omega from the fixed gear alone)."""
    cfg = robots[name]
    st = Q.steady_state(cfg, TERRAINS["asphalt"], np.array([speed]))
    ratio = float(st["cvt_ratio"][0]) if name == "cvt" else None
    assert cfg.robot.accessory_power_W == 0 and cfg.motor.rotor_inertia_kg_m2 == 0
    expected = hand_powertrain_efficiency(cfg, TERRAINS["asphalt"], speed, ratio)
    assert 0.05 < expected < 0.93
    assert float(st["powertrain_efficiency"][0]) == pytest.approx(expected, rel=1e-12)


# ---- top speeds --------------------------------------------------------------------------

def direct_voltage(cfg, terrain, v):
    """Motor voltage of the direct robot by the paper's power form (eqs. 1-2, 5-11), v > floor."""
    m, mot = cfg.mass_kg, cfg.motor
    p_move = m * (terrain.k_m_s2 * v + terrain.b_m2_s3) + 0.01268 * m * v**2.06
    p_out = p_move / (0.93 - 0.06 * math.log(cfg.fixed_gear_ratio)) / cfg.robot.motor_count
    emf = mot.motor_constant_Nm_per_A * v * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m
    rh = mot.motor_constant_Nm_per_A * mot.no_load_speed_rad_s / mot.no_load_current_A
    return emf + mot.armature_resistance_ohm / emf * (p_out + emf**2 / rh)


@pytest.mark.parametrize("terrain", sorted(TERRAINS))
def test_direct_top_speed_is_where_the_voltage_reaches_vmax(robots, terrain):
    cfg = robots["direct"]
    ter = TERRAINS[terrain]
    expected = brentq(lambda v: direct_voltage(cfg, ter, v) - cfg.motor.max_voltage_V, 0.5, 10.0, xtol=1e-13)
    assert Q.top_speed_m_s(cfg, ter) == pytest.approx(expected, rel=1e-9), "V(v_top) = V_max"


def test_cvt_top_speed_matches_a_brute_force_search(robots, top_speeds):
    cfg, ter = robots["cvt"], TERRAINS["asphalt"]
    lo, hi = 2.0, 6.0
    for _ in range(40):  # bisection on "some scanned ratio keeps V <= V_max"
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if scan(cfg, ter, mid)[0] is not None else (lo, mid)
    assert top_speeds["cvt"] == pytest.approx(lo, rel=1e-3), "CVT top speed from a dense ratio scan"


def test_cvt_top_speed_exceeds_direct(top_speeds):
    assert top_speeds["cvt"] > top_speeds["direct"], "the CVT raises the top speed"


def test_curves_bundle_both_robots(robots, top_speeds):
    v = np.array([0.16, 1.0])
    cv = Q.curves(robots, TERRAINS["asphalt"], v)
    assert cv.terrain == "asphalt" and np.array_equal(cv.speeds_m_s, v), "speeds and terrain echoed"
    assert cv.top_speed_cvt_m_s == top_speeds["cvt"] and cv.top_speed_direct_m_s == top_speeds["direct"], \
        "top speeds reported"
    assert np.all(cv.direct["cvt_ratio"] == 1.0) and cv.cvt["cvt_ratio"][0] == pytest.approx(2.0, abs=1e-9), \
        "per-robot ratios"

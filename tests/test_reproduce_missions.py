"""The paper's mission-level results in `cvtplan reproduce`: Section V (eq. 27), Fig. 5
(constant mass), Figs. 6-7 (added mass) and Fig. 8, against hand computations.

The hand chain below writes eqs. (1)-(2), (5)-(12) out again (with the ERRATA.md typo
fixes) from the resolved masses and motor constants; the Peukert pack life is the closed
form E_nom / (P_R (P / P_R)^N).  No expected value is read from the code under test.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar
from test_reproduce import REQUIRED_IDS  # noqa: E402  (the INTERFACE.md claim ids, listed once)

from cvtplan.messages.errors import InputError
from cvtplan.models.design import resolve
from cvtplan.models.terrain import terrain_by_name
from cvtplan.ocp.studies import claims as RC
from cvtplan.ocp.studies import effective as E
from cvtplan.ocp.studies import reproduce as R
from cvtplan.parameters.params import paper_preset

EXTRA_IDS = ["sec5.effective_efficiency_gain_percent", "fig7.crossover_speed_m_s"]

# Paper inputs, written out for the hand computations.
ASPHALT_K, ASPHALT_B = 1.18, 0.15  # Table I
TRACK_COEFF, TRACK_EXP = 0.01268, 2.06  # eq. (2)
WHEEL_RADIUS_M, MOTORS, V_MAX = 0.1, 2, 28.8
FLOOR_M_S, STANDSTILL_M_S = 0.05, 0.001  # the preset's low-speed floor and standstill
RATIO_MIN, RATIO_MAX = 0.57, 2.0
CVT_MASS_KG, BATTERY_MASS_KG = 3.8, 1.4
V_BAT, C_AH, R_H, PEUKERT_N = 28.8, 7.2, 20.0, 1.1  # Table II


# ---------------------------------------------------------------------------- hand chain
def eta_gear(ratio):
    """Eq. (5) with the inverse rule below 1."""
    return 0.93 - 0.06 * abs(math.log(ratio))


def track_power_W(mass_kg, v):
    """Eqs. (1)-(2) at and above the floor speed; below it the floor's force times v."""
    def p(u):
        return mass_kg * (ASPHALT_K * u + ASPHALT_B) + TRACK_COEFF * mass_kg * u**TRACK_EXP
    return p(v) if v >= FLOOR_M_S else p(FLOOR_M_S) / FLOOR_M_S * v


def battery_power_W(robot, v, cvt_ratio=None):
    """(P_bat, motor voltage) by eqs. (5)-(12), both motors; ``robot`` = (mass, motor, GR_F);
    ``cvt_ratio`` None for direct drive (no CVT in the chain)."""
    mass, mot, gr = robot
    eta_cvt = 1.0 if cvt_ratio is None else eta_gear(cvt_ratio)
    p_out = track_power_W(mass, v) / (eta_gear(gr) * eta_cvt) / MOTORS
    k, i0, ra, w0 = mot
    emf = k * v * (1.0 if cvt_ratio is None else cvt_ratio) * gr / WHEEL_RADIUS_M
    current = (p_out + emf**2 / (k * w0 / i0)) / emf
    volt = emf + ra * current
    return MOTORS * volt * current, volt


def best_cvt_power_W(robot, v):
    """The least battery power over ratios in [0.57, 2] (each side of the kink at 1)."""
    def f(x):
        return battery_power_W(robot, v, math.exp(x))[0]

    lo, hi = math.log(RATIO_MIN), math.log(RATIO_MAX)
    best = min((f(x), x) for x in (lo, 0.0, hi))
    for a, b in ((lo, 0.0), (0.0, hi)):
        r = minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        best = min(best, (r.fun, r.x))
    p, x = best
    assert battery_power_W(robot, v, math.exp(x))[1] <= V_MAX  # the voltage limit does not bind
    return p


def efficiency(robot, v, cvt):
    if v < STANDSTILL_M_S:
        return 0.0
    p = best_cvt_power_W(robot, v) if cvt else battery_power_W(robot, v)[0]
    return track_power_W(robot[0], v) / p


def bin_mean(robot, lo, hi, cvt):
    pts = [x for x in (STANDSTILL_M_S, FLOOR_M_S) if lo < x < hi]
    val, _ = quad(lambda v: efficiency(robot, v, cvt), lo, hi, points=pts or None,
                  epsabs=1e-12, epsrel=1e-10, limit=200)
    return val / (hi - lo)


def robot_of(cfg, mass_kg=None):
    m = cfg.motor
    return (cfg.mass_kg if mass_kg is None else mass_kg,
            (m.motor_constant_Nm_per_A, m.no_load_current_A, m.armature_resistance_ohm,
             m.no_load_speed_rad_s), cfg.fixed_gear_ratio)


def robot_from_json(entry):
    m = entry["motor"]
    return (entry["mass_kg"], (m["motor_constant_Nm_per_A"], m["no_load_current_A"],
                               m["armature_resistance_ohm"], m["no_load_speed_rad_s"]),
            entry["fixed_gear_ratio"])


def pack_life_s(power_W, count):
    """Closed form of the Peukert rate form at constant power."""
    p_r = count * V_BAT * C_AH / R_H
    e_nom = count * V_BAT * C_AH * 3600.0
    return e_nom / (p_r * (power_W / p_r) ** PEUKERT_N)


def recovered_percent(p_direct, p_cvt, count, removed):
    """Energy the CVT robot saves while its pack lasts, over the energy removed."""
    e1 = V_BAT * C_AH * 3600.0
    t_c = pack_life_s(p_cvt, count - removed)
    rate_d = count * e1 / pack_life_s(p_direct, count)
    saved = rate_d * t_c - (count - removed) * e1
    # the same as the offset minus the gap left between the packs at t_c
    gap = count * e1 - rate_d * t_c
    assert saved == pytest.approx(removed * e1 - gap, rel=1e-12)
    return 100.0 * saved / (removed * e1)


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def configs():
    return resolve(paper_preset())


@pytest.fixture(scope="module")
def asphalt():
    return terrain_by_name("asphalt")


# out, doc, claims: one reproduce run for the session (tests/conftest.py)


# ---------------------------------------------------------------------------- every claim
@pytest.mark.parametrize("cid", REQUIRED_IDS + EXTRA_IDS)
def test_claim_present_not_pending(claims, cid):
    c = claims[cid]
    assert c["computed"] is not None and math.isfinite(c["computed"])
    assert c["status"] in ("pass", "fail")
    assert "pending" not in c["assumption"] and len(c["assumption"]) > 100


def test_statuses_follow_the_tolerances(claims):
    for c in claims.values():
        err = abs(c["computed"] - c["paper"])
        if c["tolerance_kind"] == "relative":
            err /= abs(c["paper"])
        assert c["status"] == ("pass" if err <= c["tolerance"] else "fail"), c["id"]


# ---------------------------------------------------------------------------- eq. (27)
@pytest.mark.parametrize("name", ["direct", "cvt"])
def test_effective_efficiency_two_bins_by_hand(configs, asphalt, name):
    edges, shares, stand = (0.1, 0.2, 0.35), (0.6, 0.3), 0.1
    robot = robot_of(configs[name])
    cvt = name == "cvt"
    expected = 0.6 * bin_mean(robot, 0.1, 0.2, cvt) + 0.3 * bin_mean(robot, 0.2, 0.35, cvt)
    r = E.effective_efficiency(configs[name], asphalt, edges, shares, stand)
    assert r.effective_efficiency == pytest.approx(expected, rel=1e-6)
    assert r.undrivable_share == 0.0 and r.standstill_share == 0.1
    assert [b.time_share for b in r.bins] == [0.6, 0.3]


def test_effective_efficiency_zero_for_standstill(configs, asphalt):
    from cvtplan import missions
    h = missions.SpeedHistogram((0.0, 1.0), (0.0,), standstill_percent=100.0)
    assert E.from_percent_histogram(configs["cvt"], asphalt, h).effective_efficiency == 0.0
    # a bin of speeds below the standstill threshold: the motors are off, no motion
    r = E.effective_efficiency(configs["direct"], asphalt, (0.0, 0.9 * STANDSTILL_M_S), (1.0,))
    assert r.effective_efficiency == 0.0


def test_bin_above_top_speed_counts_zero(configs, asphalt):
    robot = robot_of(configs["direct"])
    top = brentq(lambda v: battery_power_W(robot, v)[1] - V_MAX, 1.0, 5.0, xtol=1e-13)
    assert 2.0 < top < 3.0
    r = E.effective_efficiency(configs["direct"], asphalt, (2.0, 3.0), (1.0,))
    (b,) = r.bins
    assert b.drivable_fraction == pytest.approx(top - 2.0, abs=1.0 / E.POINTS_PER_BIN)
    assert r.undrivable_share == pytest.approx(3.0 - top, abs=1.0 / E.POINTS_PER_BIN)
    expected = quad(lambda v: efficiency(robot, v, False), 2.0, top)[0] / 1.0
    assert r.effective_efficiency == pytest.approx(expected, abs=2.0 / E.POINTS_PER_BIN)


@pytest.mark.parametrize("edges,shares,stand,named", [
    ((0.0, 0.5), (0.5, 0.3), 0.0, "time_shares"),
    ((0.0, 0.5, 0.4), (0.5, 0.3), 0.0, "bin_edges_m_s"),
    ((0.0, 0.5), (0.8,), 0.3, "add up"),
    ((0.0, 0.5), (-0.1,), 0.0, "time_shares"),
    ((0.0, 0.5), (50.0,), 0.0, "add up"),  # percents where fractions are meant
])
def test_effective_efficiency_bad_input(configs, asphalt, edges, shares, stand, named):
    with pytest.raises(InputError, match=named):
        E.effective_efficiency(configs["direct"], asphalt, edges, shares, stand)


def test_section5_direct_by_hand_over_the_assumed_histogram(claims, configs):
    """The direct-drive claim recomputed with quad over every bin of the stated histogram."""
    from cvtplan import missions
    h = missions.EOD_PAPER_HISTOGRAM
    robot = robot_of(configs["direct"])
    e = h.bin_edges_m_s
    expected = sum(p / 100.0 * bin_mean(robot, a, b, False) for a, b, p in zip(e, e[1:], h.percents, strict=False))
    assert claims["sec5.effective_efficiency_direct"]["computed"] == pytest.approx(expected, rel=1e-5)


def test_section5_assumption_states_the_histogram(claims):
    from cvtplan import missions
    h = missions.EOD_PAPER_HISTOGRAM
    for cid in ("sec5.effective_efficiency_direct", "sec5.effective_efficiency_cvt"):
        text = claims[cid]["assumption"]
        assert "eod-paper" in text and "by construction" in text
        assert f"standstill {h.standstill_percent:g} %" in text
        e = h.bin_edges_m_s
        for a, b, p in zip(e, e[1:], h.percents, strict=False):
            assert f"{a:g}-{b:g} m/s {p:g} %" in text
    d, c = (claims[f"sec5.effective_efficiency_{k}"]["computed"] for k in ("direct", "cvt"))
    assert c > d  # the CVT wins where the mission spends its time, at low speed
    assert claims["sec5.effective_efficiency_gain_percent"]["computed"] == pytest.approx(
        100 * (c / d - 1), rel=1e-12)


# ---------------------------------------------------------------------------- Fig. 5
def _hand_powers(configs, removed):
    direct = robot_of(configs["direct"])
    d_mass = configs["direct"].mass_kg
    cvt = robot_of(configs["direct"], d_mass + MOTORS * CVT_MASS_KG - removed * BATTERY_MASS_KG)
    return battery_power_W(direct, 0.16)[0], best_cvt_power_W(cvt, 0.16)


@pytest.mark.parametrize("rule,removed", [("fractional", MOTORS * CVT_MASS_KG / BATTERY_MASS_KG),
                                          ("whole", 5.0), ("two_per_cvt", 4.0)])
@pytest.mark.parametrize("count", [8, 12])
def test_fig5_recovered_share_closed_form(configs, rule, removed, count):
    p_d, p_c = _hand_powers(configs, removed)
    expected = recovered_percent(p_d, p_c, count, removed)
    st = R.Study(paper_preset().with_values({"battery.count": count}))
    r = st.constant_mass(rule)
    assert r.removed_batteries == pytest.approx(removed, rel=1e-15)
    assert r.recovered_percent == pytest.approx(expected, rel=1e-8)
    assert r.cvt.empty_time_s == pytest.approx(pack_life_s(p_c, count - removed), rel=1e-9)
    assert r.direct.empty_time_s == pytest.approx(pack_life_s(p_d, count), rel=1e-9)


def test_fig5_claim_for_the_preset(claims, configs):
    removed = MOTORS * CVT_MASS_KG / BATTERY_MASS_KG
    p_d, p_c = _hand_powers(configs, removed)
    c = claims["fig5.offset_recovered_percent"]
    assert c["computed"] == pytest.approx(recovered_percent(p_d, p_c, 8, removed), rel=1e-8)
    assert "battery.count = 8" in c["assumption"] and "fractional" in c["assumption"]
    assert "Peukert" in c["assumption"]
    runs = c["details"]["runs"]
    assert set(runs) == {"fractional", "whole", "two_per_cvt"}
    assert runs["fractional"]["mass_difference_kg"] == pytest.approx(0.0, abs=1e-12)


def test_fig5_count_for_the_paper_share(configs):
    removed = MOTORS * CVT_MASS_KG / BATTERY_MASS_KG
    p_d, p_c = _hand_powers(configs, removed)
    st = R.Study(paper_preset())
    n = st.count_for_paper_share("fractional")
    assert recovered_percent(p_d, p_c, n, removed) == pytest.approx(36.0, abs=1e-6)
    # the share rises with the count: the paper's 36 % lies between two whole counts
    assert recovered_percent(p_d, p_c, math.floor(n), removed) < 36.0 < recovered_percent(
        p_d, p_c, math.ceil(n), removed)


def test_fig5_count_table_in_the_report(out, configs):
    md = (out / "reproduction.md").read_text()
    removed = MOTORS * CVT_MASS_KG / BATTERY_MASS_KG
    p_d, p_c = _hand_powers(configs, removed)
    rows = {}
    for line in md.splitlines():
        cells = [x.strip() for x in line.strip().strip("|").split("|")]
        if cells and cells[0].rstrip(" *").isdigit() and len(cells) == 4:
            rows[int(cells[0].rstrip(" *"))] = cells[1:]
    assert sorted(rows) == list(range(4, 21))
    assert rows[4][0] == "—" and rows[5][0] == "—"  # fewer batteries than the CVT mass replaces
    for n in (6, 8, 12, 20):
        assert float(rows[n][0]) == pytest.approx(recovered_percent(p_d, p_c, n, removed), abs=0.051)
    assert "36 %" in md and "The preset is not changed to match" in md


# ---------------------------------------------------------------------------- Figs. 6-7
def test_added_mass_robot_is_heavier_and_resized(doc):
    a = doc["added_mass"]
    d, c = a["direct"], a["cvt"]
    # more than the CVTs alone: the bigger motors and gearboxes of eqs. (17), (24)-(25)
    assert c["mass_kg"] > d["mass_kg"] + MOTORS * CVT_MASS_KG
    assert a["required_power_W"]["cvt"] > a["required_power_W"]["direct"]
    assert c["motor"] != d["motor"]
    assert d == doc["direct"]  # the direct-drive robot is the same in both scenarios


def test_fig7_crossover_by_hand(doc, claims):
    c = claims["fig7.crossover_speed_m_s"]
    x = c["computed"]
    assert 0.2 < x < 0.8
    direct = robot_from_json(doc["added_mass"]["direct"])
    cvt = robot_from_json(doc["added_mass"]["cvt"])

    def saving(v):
        return battery_power_W(direct, v)[0] - best_cvt_power_W(cvt, v)

    assert saving(x) == pytest.approx(0.0, abs=1e-6 * battery_power_W(direct, x)[0])
    assert saving(0.8 * x) > 0 > saving(1.5 * x)  # CVT lower below, higher above
    assert "resized" in c["assumption"]


def test_fig8_histogram_in_the_json(doc):
    from cvtplan import missions
    h = doc["speed_histogram"]
    ref = missions.EOD_PAPER_HISTOGRAM
    assert h["bin_edges_m_s"] == list(ref.bin_edges_m_s)
    assert h["assumed"]["percents"] == list(ref.percents)
    meas = h["measured"]
    assert meas["standstill_percent"] + sum(meas["percents"]) == pytest.approx(100.0, abs=0.5)
    np.testing.assert_allclose(meas["percents"], ref.percents, atol=1.0)


@pytest.mark.parametrize("values,reason", [({"battery.count": 4}, "no pack left"),
                                           ({"motor.max_current_A": 3.0}, "cannot drive 0.16 m/s")])
def test_fig5_claim_when_it_cannot_be_formed(values, reason):
    (spec,) = [s for s in RC.CLAIMS if s.id == "fig5.offset_recovered_percent"]
    (c,) = RC.run_claims(R.Study(paper_preset().with_values(values)), [spec])
    assert math.isnan(c.computed) and c.status == "fail" and reason in c.assumption

"""The infeasibility report: one vectorised search for all spans, bounded work, true hints."""
from __future__ import annotations

import numpy as np
import pytest

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.models.design import resolve
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp import plan as P
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters.params import MotorSection, paper_preset


def _brute_best_speed(cfg, terrain, accel, grade, asked):
    """Independent reference: a plain scan of speeds every 2 mm/s, no edge search.  The
    nearest drivable speed: the top speed when asked above it, else the slowest one."""
    v = np.arange(cfg.robot.standstill_speed_m_s, 6.0, 2e-3)
    ok = QS.optimal_ratio(cfg, TERRAINS[terrain], v, accel, grade)[1]
    if not ok.any():
        return 0.0
    top = v[np.flatnonzero(ok)[-1]]
    return top if asked >= top else v[np.flatnonzero(ok)[0]]


@pytest.mark.parametrize("current_A", [8.0, 20.0])
def test_best_speeds_match_a_brute_force_scan(current_A):
    cfg = resolve(paper_preset().replace(motor=MotorSection(max_current_A=current_A)))["cvt"]
    cases = [("asphalt", 0.0, 0.0, 5.0), ("grass", 0.1, 5.0, 0.01), ("asphalt", 0.3, 0.0, 0.02),
             ("brush", 0.0, 0.0, 0.03), ("asphalt", 3.0, 0.0, 1.0), ("grass", 0.0, 10.0, 4.5)]
    got = P.best_speeds(cfg, *zip(*cases, strict=True))
    checked = 0
    for (ter, a, g, asked), b in zip(cases, got, strict=True):
        if QS.optimal_ratio(cfg, TERRAINS[ter], np.array([asked]), a, g)[1][0]:
            continue  # only spans that cannot be driven are searched
        assert abs(b - _brute_best_speed(cfg, ter, a, g, asked)) <= 2.1e-3, (ter, a, g, asked, b)
        checked += 1
    assert checked >= 2


def _noisy(seconds=30.0, rate_hz=100.0):
    t = np.arange(0.0, seconds + 0.5 / rate_hz, 1.0 / rate_hz)
    v = np.clip(1.0 + np.random.default_rng(1).normal(0.0, 0.05, t.size), 0.0, None)
    return MissionData("noisy", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def test_a_noisy_log_reports_many_spans_with_bounded_analysis(monkeypatch):
    """Hundreds of spans: the drivable-speed search runs once, on the first spans only."""
    calls = []
    real = P.best_speeds
    monkeypatch.setattr(P, "best_speeds", lambda cfg, *a: calls.append(len(a[0])) or real(cfg, *a))
    with pytest.raises(InfeasibleError) as e:
        P.plan(_noisy(), paper_preset())
    msg = str(e.value)
    assert calls == [P.MAX_ANALYSED_SPANS]
    more = int(msg.split("; and ")[1].split(" more spans")[0])
    assert more > 100 and "best reachable" in msg


def test_spans_beyond_the_analysed_ones_have_no_best_speed():
    md = _noisy(10.0)
    cfg = resolve(paper_preset())["cvt"]
    from cvtplan.ocp.formulation.collocation import collocation_scheme
    from cvtplan.ocp.formulation.problem import point_data
    pts = point_data(cfg, md, collocation_scheme().tau)
    shape = pts.speed_m_s.shape
    r, ok = QS.optimal_ratio_for_force(cfg, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(),
                                       pts.accel_m_s2.ravel())
    rep = P.infeasible_report(cfg, md, pts, ok.reshape(shape), r.reshape(shape), analyse=3)
    assert len(rep) > 3
    assert all(s["best_speed_m_s"] is not None for s in rep[:3])
    assert all(s["best_speed_m_s"] is None for s in rep[3:])
    assert "relax a limit" in P.span_advice(rep[4])


def test_too_many_intervals_hint_names_a_max_interval_that_fits():
    t = np.array([0.0, 1e6])
    m = MissionData("long", t, np.array([0.0, 1.0]), ("asphalt",) * 2, np.zeros(2))
    with pytest.raises(InputError) as e:
        P.plan(m, paper_preset())
    msg = str(e.value)
    assert "--max-interval" in msg
    value = float(msg.split("to at least ")[1].split(" s")[0])
    # that value does fit, and a 1 % shorter one does not
    assert P.intervals_needed(np.diff(t), 1, value) <= P.MAX_INTERVALS
    assert P.intervals_needed(np.diff(t), 1, value * 0.99) > P.MAX_INTERVALS


def test_too_many_samples_does_not_suggest_max_interval():
    """1e6 rows: no --max-interval would help (the samples are kept), so it is not suggested."""
    n = P.MAX_INTERVALS + 10
    t = np.arange(n + 1) * 0.01
    m = MissionData("rows", t, np.ones(n + 1), ("asphalt",) * (n + 1), np.zeros(n + 1))
    with pytest.raises(InputError) as e:
        P.plan(m, paper_preset())
    msg = str(e.value)
    assert "--max-interval" not in msg and "--dt" in msg and "shorter missions" in msg


def test_refine_too_high_suggests_lowering_refine():
    t = np.arange(0.0, 60_001.0)
    m = MissionData("hour", t, np.ones(t.size), ("asphalt",) * t.size, np.zeros(t.size))
    with pytest.raises(InputError) as e:
        P.plan(m, paper_preset(), PlanOptions(refine=4))
    assert "--refine) to at most 3" in str(e.value)


# ------------------------------------------------------------------ issue 29 item 6: a start the current limit stops
def test_an_acceleration_over_the_current_limit_is_advised_by_its_need(capsys):
    """``motor.max_current_A = 19.33`` on eod-paper: the starts (0.05 m/s, 0.5 m/s^2) need
    19.35 A.  The advice used to be "slowest drivable 3.109 m/s ... drive at least that fast
    there" (no start passes 3 m/s); it must be the current the span needs, and a gentler
    acceleration.  Both checked independently with the quasi-static feasibility
    (:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio`) and by re-planning at the advised limit."""
    from cvtplan.missions import load_mission
    p = paper_preset().replace(motor=MotorSection(max_current_A=19.33))
    with pytest.raises(InfeasibleError) as e:
        P.plan(load_mission("eod-paper"), p)
    msg = str(e.value)
    first = msg.split("; t = ")[0]
    assert "0.05 m/s asked on asphalt accelerating 0.5 m/s^2 (motor current 19.35 A > max_current_A 19.33 A)" in first
    assert "drive at least" not in msg and "slowest drivable 3.1" not in msg
    need = float(first.split("raise motor.max_current_A to at least ")[1].split(" A")[0])
    amax = float(first.split("accelerate at most ")[1].split(" m/s^2")[0])
    assert need == pytest.approx(19.35, abs=0.015)          # the hand figure: 19.35 A
    assert 0.45 < amax < 0.5
    ok = [QS.optimal_ratio(resolve(paper_preset().replace(motor=MotorSection(max_current_A=i)))["cvt"],
                           TERRAINS["asphalt"], np.array([0.05]), 0.5, 0.0)[1][0] for i in (need, need - 0.02)]
    assert ok == [True, False]
    cfg = resolve(p)["cvt"]
    assert QS.optimal_ratio(cfg, TERRAINS["asphalt"], np.array([0.05]), amax, 0.0)[1][0]
    assert not QS.optimal_ratio(cfg, TERRAINS["asphalt"], np.array([0.05]), amax * 1.01 + 1e-3, 0.0)[1][0]
    res = P.plan(load_mission("eod-paper"), paper_preset().replace(motor=MotorSection(max_current_A=need)))
    assert res.cvt_feasible


def test_the_least_current_is_the_minimum_over_a_dense_ratio_scan():
    cfg = resolve(paper_preset())["cvt"]
    from cvtplan.models import powertrain as PT
    v, a = 0.4, 0.3
    f = PT.traction_force_N(cfg, TERRAINS["grass"], v, a, 5.0)
    ratios = np.linspace(*cfg.ratio_bounds, 20001)      # the test's own grid, linear, 50x denser
    op = PT.operating_point_from_force(cfg, np.full(ratios.size, v), np.full(ratios.size, f), ratios, a)
    ref = np.min(op["motor_current_A"][op["motor_voltage_V"] <= cfg.motor.max_voltage_V])
    got = P.least_current_A(cfg, TERRAINS["grass"], [v], [a], [5.0])[0]
    assert got == pytest.approx(ref, rel=2e-3) and got >= ref * (1 - 1e-9)

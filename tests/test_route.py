"""Routes (issue 20): format errors, the route OCP against an independent DP and the analytic
steady-state optimum speed, the speed-profile round trip, budget infeasibility, Pareto."""
from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions import load_csv, save_csv
from cvtplan.missions.route import Leg, Route, Stop, load_route, parse_route
from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.models.terrain import terrain_by_name
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, point_data
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.routes import route as R
from cvtplan.ocp.routes.route_dp import solve_route_dp
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters.params import paper_preset

PARAMS = paper_preset()
SMALL = R.RouteOptions(max_interval_m=5.0, min_interval_m=1.0)

GOOD = """
time_budget_s = 300.0
[[leg]]
length_m = 50.0
terrain = "asphalt"
max_speed_m_s = 1.5
[[stop]]
after_leg = 0
dwell_s = 5.0
[[leg]]
length_m = 40.0
terrain = "grass"
grade_percent = 3.0
max_speed_m_s = 1.0
"""


@pytest.mark.parametrize("edit, needle", [
    (("length_m = 50.0", "length_m = -5.0"), "leg[0].length_m = -5.0"),
    (("length_m = 40.0", "length_m = 0"), "leg[1].length_m = 0"),
    (("after_leg = 0", "after_leg = 7"), "stop[0].after_leg = 7"),
    (("dwell_s = 5.0", "dwell_s = 5.0\narrive_after_s = 50.0\narrive_before_s = 20.0"), "stop[0].arrive_before_s"),
    (("dwell_s = 5.0", "dwell_s = 5.0\narrive_after_s = 400.0"), "stop[0].arrive_after_s = 400"),
    (("max_speed_m_s = 1.0", "max_speed_m_s = 1.0\nspeed = 2"), "unknown key 'speed'"),
    (("time_budget_s = 300.0", "time_budget = 300.0"), "unknown key 'time_budget'"),
])
def test_bad_route_files_name_the_table_and_key(edit, needle):
    with pytest.raises(InputError) as e:
        parse_route(GOOD.replace(*edit), "r.toml")
    assert str(e.value).startswith("r.toml: ") and needle in str(e.value)


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace('terrain = "grass"', 'terrain = "moon_dust"'))
    assert main(["plan", str(f), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(f) in err[0] and "leg[1].terrain" in err[0] and "moon_dust" in err[0]


def test_builtin_routes_load_by_name():
    a, b = load_route("site-inspection-route"), load_route("patrol-hill-route")
    assert len(a.stops) == 3 and a.time_budget_s == 1500.0
    assert b.time_weight_W == 5.0 and sum(leg.grade_percent * leg.length_m for leg in b.legs) == 0.0


def _routes():
    return [
        Route("flat", (Leg(60.0, "asphalt", 1.5),), (), time_weight_W=20.0),
        Route("stop", (Leg(50.0, "asphalt", 1.5), Leg(40.0, "grass", 1.0, 3.0)), (Stop(0, 5.0),), time_weight_W=10.0),
        Route("hill", (Leg(40.0, "dirt", 1.0, 6.0), Leg(40.0, "dirt", 1.2, -6.0)), (), time_weight_W=30.0),
    ]


def _pointwise_energy(cfg, md):
    """Energy of the CVT with its pointwise-optimal ratio on a profile (no rate limit)."""
    sch = collocation_scheme()
    pts = point_data(cfg, md, sch.tau)
    r, _ = QS.optimal_ratio_for_force(cfg, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(), pts.accel_m_s2.ravel())
    op = PT.operating_point_from_force(cfg, pts.speed_m_s, pts.traction_force_N, r.reshape(pts.speed_m_s.shape),
                                       pts.accel_m_s2)
    soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
    return float(np.sum(sch.B[:, None] * pts.interval_s[None, :] * soc))


@pytest.mark.parametrize("route", _routes(), ids=lambda r: r.name)
def test_dp_over_distance_and_speed_is_above_the_ocp_within_its_grid_error(route):
    res = R.plan_route(route, PARAMS, SMALL)
    for r in (res.direct, res.cvt):
        vk = R.knot_vmax(res.mesh, R.clipped_limits(route, r.config, PARAMS, r.name, warn=False))
        dp = solve_route_dp(r.config, route, res.mesh, vk, levels=11)
        ocp = res.objective_J(r.name)
        gap = dp.objective_J - ocp
        assert gap <= dp.grid_error_J, (r.name, gap, dp.grid_error_J)
        if r.plan is None:   # direct drive: the DP is a restriction of the same problem
            assert gap >= -1e-6 * ocp
        else:                # CVT: the pointwise ratio relaxes the OCP's; bounded on the OCP's own profile
            relax = r.battery_energy_J - _pointwise_energy(r.config, r.mission_data)
            assert relax >= 0 and gap >= -(relax + 1e-6 * ocp) - dp.grid_error_J


def test_long_flat_leg_cruises_at_the_analytic_steady_state_optimum():
    weight = 10.0
    route = Route("long", (Leg(3000.0, "asphalt", 4.0),), (), time_weight_W=weight)
    res = R.plan_route(route, PARAMS, R.RouteOptions(max_interval_m=50.0))
    ter = terrain_by_name("asphalt")
    cfgs = resolve(PARAMS)
    for name in ("direct", "cvt"):
        cfg = cfgs[name]

        def per_metre(v, ratio=1.0, cfg=cfg):
            op = PT.operating_point(cfg, ter, v, ratio)
            if op["motor_voltage_V"] > cfg.motor.max_voltage_V:
                return 1e12
            soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
            return (soc + weight) / v

        def best(v, cfg=cfg, per_metre=per_metre):
            if not cfg.has_cvt:
                return per_metre(v)
            lo, hi = cfg.ratio_bounds
            return minimize_scalar(lambda lx: per_metre(v, math.exp(lx)), bounds=(math.log(lo), math.log(hi)),
                                   method="bounded", options={"xatol": 1e-10}).fun

        grid = np.linspace(0.1, 3.9, 200)
        v0 = grid[int(np.argmin([best(v) for v in grid]))]
        v_star = minimize_scalar(best, bounds=(v0 - 0.02, v0 + 0.02), method="bounded", options={"xatol": 1e-8}).x
        sol = getattr(res, name).solution
        mid = sol.speed_m_s[res.mesh.distance_m.size // 2]
        assert mid == pytest.approx(v_star, rel=2e-3), (name, mid, v_star)


def test_speed_profile_planned_again_as_a_speed_mission_gives_the_same_schedule(tmp_path):
    route = load_route("site-inspection-route")
    res = R.plan_route(route, PARAMS)
    path = tmp_path / "profile.csv"
    save_csv(res.cvt.mission, path)
    again = plan(MissionData.from_mission(load_csv(path)), PARAMS, PlanOptions(tol=None, max_interval_s=1e9))
    e0 = res.cvt.battery_energy_J
    assert abs(again.cvt.battery_energy_J - e0) <= 1e-6 * e0
    assert np.max(np.abs(again.knot_ratio - res.cvt.knot_ratio)) <= 1e-6
    # the route NLP's own ratio optimum is that sub-problem's up to its regularisation weight
    # (both by the collocation quadrature: plan reports the dense check's integral)
    sch = collocation_scheme()
    e0_quadrature = again.cvt_check.collocation_energy_J
    assert abs(R.solution_energy(res.cvt.config, sch, res.mesh, res.cvt.solution) - e0_quadrature) <= 1e-4 * e0


def test_plan_json_of_a_route(tmp_path):
    out = tmp_path / "p.json"
    assert main(["plan", "patrol-hill-route", "-q", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["mission"]["kind"] == "route"
    for robot in ("cvt", "direct"):
        sp = doc[robot]["speed_profile"]
        assert set(sp) == {"time_s", "distance_m", "speed_m_s"}
        assert sp["distance_m"][-1] == pytest.approx(1200.0) and sp["speed_m_s"][0] == 0.0
        # the profile's distance is the integral of its speed (linear in time between samples)
        assert np.trapezoid(sp["speed_m_s"], sp["time_s"]) == pytest.approx(1200.0, rel=1e-9)
    assert doc["mission"]["trip_time_s"] == pytest.approx(doc["cvt"]["speed_profile"]["time_s"][-1])


def test_budget_shorter_than_the_fastest_trip_exits_2_naming_it(capsys):
    assert main(["plan", "site-inspection-route", "-q", "--time-budget", "300"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--time-budget = 300" in err and "fastest feasible trip" in err
    times = [float(x) for x in re.findall(r"([0-9.]+) s for", err)]
    assert len(times) == 2
    route = load_route("site-inspection-route")
    assert min(times) >= route.length_m / 1.5 + route.dwell_s     # no faster than the speed limits allow
    budget = max(times) * 1.01
    ok = R.plan_route(route, PARAMS, time_budget_s=budget)
    assert max(ok.cvt.trip_time_s, ok.direct.trip_time_s) <= budget * (1 + 1e-6)


def test_arrival_window_earlier_than_the_fastest_arrival_is_refused():
    route = parse_route(GOOD.replace("dwell_s = 5.0", "dwell_s = 5.0\narrive_before_s = 20.0"), "w.toml")
    with pytest.raises(InputError, match=r"w.toml: stop\[0\].arrive_before_s = 20: cannot be met"):
        R.plan_route(route, PARAMS, SMALL)


def test_pareto_front_is_monotone():
    route = dataclasses.replace(_routes()[1], time_weight_W=0.0)
    front = R.pareto_front(route, PARAMS, SMALL, 5)
    for name in ("cvt", "direct"):
        pts = front[name]
        assert len(pts) == 5
        t = [p["trip_time_s"] for p in pts]
        e = [p["battery_energy_J"] for p in pts]
        assert all(b > a for a, b in zip(t, t[1:], strict=False))
        assert all(b <= a * (1 + 1e-6) for a, b in zip(e, e[1:], strict=False))

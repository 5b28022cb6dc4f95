"""``cvtplan optimize`` with routes as missions (issue 20, section 5): the bilevel search of
the design around the route planner, checked against independent re-plans of the written
parameter files with :func:`cvtplan.ocp.routes.route.plan_route` and a grid of trial gears."""
from __future__ import annotations

import contextlib
import io
import json
import tomllib

import pytest
from shared_inputs import SHORT_MISSION_CSV, YARD_LOOP_ROUTE

from cvtplan.cli.main import main
from cvtplan.missions.route import load_route
from cvtplan.ocp.routes.route import RouteOptions, plan_route
from cvtplan.ocp.studies import optimize as D
from cvtplan.parameters import params as P

ROUTE = YARD_LOOP_ROUTE.replace("{budget}", "120.0")
#: the route's reference duration in the mix: its time budget (docs/optimize.md)
ROUTE_S = 120.0
MISSION = SHORT_MISSION_CSV
MISSION_S = 80.0
CONFIG = """
[parameters]
motor = {{ max_current_A = 60.0 }}
{missions}
[design.direct]
"fixed_gear.ratio" = {{ min = 10.0, max = 60.0 }}
[design.cvt]
"fixed_gear.ratio" = {{ min = 10.0, max = 60.0 }}
"""
ROUTE_ONLY = '[[mission]]\nmission = "route.toml"\nweight = 1.0\n'
MIX = ROUTE_ONLY.replace("1.0", "0.25") + '[[mission]]\nmission = "short.csv"\nweight = 0.75\n'
#: the written design's route energy against plan_route on the written file (TOML round trip)
REPLAN_RTOL = 1e-6


def _setup(tmp_path, missions, terrain="grass"):
    (tmp_path / "route.toml").write_text(ROUTE.format(terrain=terrain))
    (tmp_path / "short.csv").write_text(MISSION)
    cfg = tmp_path / "opt.toml"
    cfg.write_text(CONFIG.format(missions=missions))
    return cfg


def _written(result, robot):
    """The optimised robot's parameters as its optimized-*.toml file reads back."""
    return P.from_dict(tomllib.loads(P.to_toml(result.robots_params[robot])), where="optimized.toml: ")


@pytest.fixture(scope="module")
def route_only(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("opt-route")
    cfg = _setup(tmp, ROUTE_ONLY)
    return tmp, D.optimize(cfg, break_even=False)


def test_route_energy_is_no_higher_than_the_base_design_and_equals_the_replan(route_only):
    tmp, res = route_only
    doc = res.to_dict()
    route = load_route(tmp / "route.toml")
    base = plan_route(route, res.config.params, RouteOptions())
    for r in D.ROBOTS:
        entry = doc[r]["missions"][0]
        replan = getattr(plan_route(route, _written(res, r), RouteOptions()), r)
        assert entry["battery_energy_J"] == pytest.approx(replan.battery_energy_J, rel=REPLAN_RTOL)
        assert entry["trip_time_s"] == pytest.approx(replan.trip_time_s, rel=REPLAN_RTOL)
        assert entry["trip_time_s"] <= ROUTE_S
        assert replan.battery_energy_J <= getattr(base, r).battery_energy_J * (1 + 1e-9)
        # the mix's mean power is the route's energy over its budget (hand rule)
        assert doc[r]["mean_power_W"] == pytest.approx(replan.battery_energy_J / ROUTE_S, rel=REPLAN_RTOL)
        assert doc[r]["design"]["fixed_gear.ratio"]["multiplier"] is None   # bilevel: no multipliers


#: the bounded search's optimum against a grid of gears: within this share of the best grid value
GRID_RTOL = 2e-3


def test_the_search_optimum_is_no_worse_than_a_grid_of_gears(route_only):
    """Each grid point re-plans the route with plan_route on the written file's motor and
    that gear (the grid is independent of the search's trial points)."""
    tmp, res = route_only
    route = load_route(tmp / "route.toml")
    doc = res.to_dict()
    for r in D.ROBOTS:
        p = _written(res, r)
        grid = []
        for g in (12.0, 20.0, 28.0, 36.0, 44.0, 52.0, 60.0):
            try:
                grid.append(getattr(plan_route(route, p.with_values({"fixed_gear.ratio": g}), RouteOptions()),
                                    r).battery_energy_J)
            except Exception:   # a gear that cannot drive the route is no competitor
                continue
        assert grid
        assert doc[r]["missions"][0]["battery_energy_J"] <= min(grid) * (1 + GRID_RTOL)


def test_a_mix_of_a_speed_mission_and_a_route(tmp_path):
    cfg = _setup(tmp_path, MIX)
    res = D.optimize(cfg, break_even=False)
    doc = res.to_dict()
    route = load_route(tmp_path / "route.toml")
    for r in D.ROBOTS:
        route_entry, speed_entry = doc[r]["missions"]
        assert "trip_time_s" in route_entry and "trip_time_s" not in speed_entry
        replan = getattr(plan_route(route, _written(res, r), RouteOptions()), r)
        assert route_entry["battery_energy_J"] == pytest.approx(replan.battery_energy_J, rel=REPLAN_RTOL)
        power = 0.25 * route_entry["battery_energy_J"] / ROUTE_S + 0.75 * speed_entry["battery_energy_J"] / MISSION_S
        assert doc[r]["mean_power_W"] == pytest.approx(power, rel=1e-12)
        # the optimum is no worse than the parameter file's own design on the same mix
        assert doc[r]["objective"] <= doc["paper_design"][r]["objective"] * (1 + 1e-6)


def test_a_route_file_with_an_error_exits_2_naming_file_and_key(tmp_path):
    cfg = _setup(tmp_path, ROUTE_ONLY, terrain="moon_dust")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert main(["optimize", str(cfg), "-q"]) == 2
    text = err.getvalue()
    assert str(cfg) in text and "route.toml" in text and "leg[1].terrain" in text


def test_design_json_keeps_its_keys_with_a_route(route_only, tmp_path):
    _, res = route_only
    doc = json.loads(json.dumps(res.to_dict()))
    for r in D.ROBOTS:
        assert {"design", "objective", "mean_power_W", "endurance_h", "missions", "requirements",
                "solver"} <= set(doc[r])
        assert set(doc[r]["missions"][0]) >= {"name", "weight", "duration_s", "battery_energy_J",
                                              "endurance_h", "reason", "trip_time_s"}


def test_design_profile_with_a_route_pins_the_variable_and_has_its_minimum_at_the_optimum(route_only):
    """design.png's profile with a route: each value pinned (a bounds' span of zero) and the
    route re-planned there; none of them beats the optimum beyond the search's tolerance."""
    _, res = route_only
    rd = res.designs["direct"]
    prof = D.profile(res.config, rd, "fixed_gear.ratio", n=3)
    vals = [o for o in prof["objective"] if o is not None]
    assert len(vals) >= 3
    assert min(vals) >= rd.inner.objective * (1 - GRID_RTOL)
    at = prof["values"].index(prof["optimum"])
    assert prof["objective"][at] == pytest.approx(rd.inner.objective, rel=1e-6)

"""Receding-horizon control on a route (ocp.controllers.route_mpc, ``cvtplan mpc ROUTE
--horizon-m D``): the expected values are the full-route optimum of ``plan_route``."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions.route import parse_route
from cvtplan.ocp.controllers.route_mpc import run_route_mpc
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.routes import route as R
from cvtplan.parameters.params import paper_preset

PARAMS = paper_preset()
SMALL = R.RouteOptions(max_interval_m=5.0, min_interval_m=1.0)
BUDGET_S = 50.0   # binding: both robots' unbudgeted optima take 57-62 s, the fastest trips 40-41 s
ROUTE = """
time_budget_s = {budget}
[[leg]]
length_m = 40.0
terrain = "asphalt"
max_speed_m_s = 3.0
[[stop]]
after_leg = 0
dwell_s = 3.0
[[leg]]
length_m = 30.0
terrain = "grass"
grade_percent = 3.0
max_speed_m_s = 2.5
"""


def _route(budget=BUDGET_S):
    return parse_route(ROUTE.format(budget=budget), "r.toml")


@pytest.fixture(scope="module")
def optimum():
    return R.plan_route(_route(), PARAMS, SMALL)


def _nlp_energy(res, name):
    r = getattr(res, name)
    sol = r.solution
    return R.solution_evaluation(r.config, collocation_scheme(SMALL.scheme, SMALL.degree), res.mesh,
                                 sol.speed_m_s, sol.time_s, sol.ratio).battery_energy_J


def test_a_horizon_covering_the_route_is_the_optimum(optimum):
    """Window = the whole route, then its tails from states on the optimum (Bellman): the
    NLPs coincide, so the applied trip is plan_route's to 1e-6."""
    m = run_route_mpc(_route(), PARAMS, 1000.0, SMALL, optimum=optimum)
    assert m.direct.battery_energy_J == pytest.approx(optimum.direct.battery_energy_J, rel=1e-6)
    assert m.cvt.battery_energy_J == pytest.approx(_nlp_energy(optimum, "cvt"), rel=1e-6)
    for name in ("cvt", "direct"):
        r = getattr(m, name)
        assert r.trip_time_s == pytest.approx(getattr(optimum, name).trip_time_s, rel=1e-6)
        np.testing.assert_allclose(r.speed_m_s, getattr(optimum, name).solution.speed_m_s, atol=1e-5)


@pytest.mark.parametrize("horizon_m", [5.0, 15.0])
def test_a_shorter_horizon_costs_energy_and_keeps_the_budget_and_limits(optimum, horizon_m):
    m = run_route_mpc(_route(), PARAMS, horizon_m, SMALL, optimum=optimum)
    s = optimum.mesh.distance_m
    # the file's limits, by hand: leg 0 (0-40 m) 3.0 m/s, leg 1 (40-70 m) 2.5, at rest at 0, 40 and 70 m
    vmax = np.where(s < 40.0 - 1e-9, 3.0, 2.5)
    at_rest = np.isclose(s, 0.0) | np.isclose(s, 40.0) | np.isclose(s, 70.0)
    for name in ("cvt", "direct"):
        r = getattr(m, name)
        assert r.battery_energy_J >= _nlp_energy(optimum, name) * (1 - 1e-6)
        assert r.trip_time_s <= BUDGET_S * (1 + 1e-6)
        assert np.all(r.speed_m_s <= vmax * (1 + 1e-7))
        np.testing.assert_allclose(r.speed_m_s[at_rest], 0.0, atol=1e-9)
        assert np.all(np.diff(r.time_s) > 0)
        assert r.feasible
        if r.ratio is not None:
            lo, hi = getattr(optimum, name).config.ratio_bounds   # IPOPT relaxes bounds by 1e-8
            assert np.all((r.ratio >= lo * (1 - 1e-7)) & (r.ratio <= hi * (1 + 1e-7)))
    # a 5 m preview is myopic: it spends more than the optimum (not a replay of it)
    if horizon_m == 5.0:
        assert m.direct.battery_energy_J > optimum.direct.battery_energy_J * (1 + 1e-4)


@pytest.mark.parametrize("bad", [0.0, -3.0, float("nan")])
def test_a_bad_horizon_is_an_input_error(bad):
    with pytest.raises(InputError, match="--horizon-m"):
        run_route_mpc(_route(), PARAMS, bad, SMALL)


def _write(tmp_path, budget=BUDGET_S):
    p = tmp_path / "r.toml"
    p.write_text(ROUTE.format(budget=budget))
    return p


def test_cli_writes_mpc_json_for_a_route(tmp_path, capsys):
    p = _write(tmp_path)
    out = tmp_path / "out"
    assert main(["mpc", str(p), "--horizon-m", "15", "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "mpc.json").read_text())
    assert doc["mission"]["kind"] == "route"
    assert doc["horizon_m"] == 15.0
    ref = R.plan_route(_route(), PARAMS)   # the command's default mesh
    for name in ("cvt", "direct"):
        r = doc[name]
        assert r["optimum"]["trip_time_s"] == pytest.approx(getattr(ref, name).trip_time_s, rel=1e-6)
        assert r["optimum"]["plan_battery_energy_J"] == pytest.approx(getattr(ref, name).battery_energy_J, rel=1e-6)
        assert r["battery_energy_J"] >= r["optimum"]["battery_energy_J"] * (1 - 1e-6)
        assert r["trip_time_s"] <= BUDGET_S * (1 + 1e-6)
    assert doc["direct"]["optimum"]["battery_energy_J"] == pytest.approx(ref.direct.battery_energy_J, rel=1e-6)
    assert "direct drive" in capsys.readouterr().out


@pytest.mark.parametrize("args, budget, needles", [
    (["--horizon-m", "0"], BUDGET_S, ["--horizon-m 0", "> 0"]),
    (["--horizon-m", "-2"], BUDGET_S, ["--horizon-m -2", "> 0"]),
    ([], BUDGET_S, ["--horizon-m", "required for a route"]),
    (["--horizon-s", "5"], BUDGET_S, ["--horizon-s", "--horizon-m"]),
    (["--horizon-m", "10"], 30.0, ["time_budget_s = 30", "fastest feasible trip"]),
])
def test_cli_bad_route_input_exits_2_naming_the_key(tmp_path, capsys, args, budget, needles):
    p = _write(tmp_path, budget)
    assert main(["mpc", str(p), *args, "-q"]) == 2
    err = capsys.readouterr().err
    for n in needles:
        assert n in err


def test_cli_horizon_m_on_a_speed_mission_is_refused(capsys):
    assert main(["mpc", "site-inspection", "--horizon-m", "10", "-q"]) == 2
    assert "--horizon-m" in capsys.readouterr().err
    assert main(["mpc", "site-inspection", "-q"]) == 2
    assert "--horizon-s" in capsys.readouterr().err


def test_on_a_time_weighted_route_the_objective_is_never_below_the_optimum():
    """No budget, energy + 5 W x trip time: a short preview may save energy by ending
    sooner, never objective (plan_route's optimum is the minimum of that objective)."""
    route = parse_route(ROUTE.replace("time_budget_s = {budget}", "time_weight_W = 5.0"), "w.toml")
    res = R.plan_route(route, PARAMS, SMALL)
    m = run_route_mpc(route, PARAMS, 8.0, SMALL, optimum=res)
    for name in ("cvt", "direct"):
        r = getattr(m, name)
        best = _nlp_energy(res, name) + 5.0 * getattr(res, name).trip_time_s
        assert r.optimum_objective_J == pytest.approx(best, rel=1e-9)
        assert r.objective_J >= best * (1 - 1e-6)
        assert r.objective_J == pytest.approx(r.battery_energy_J + 5.0 * r.trip_time_s, rel=1e-12)

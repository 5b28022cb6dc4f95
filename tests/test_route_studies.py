"""Routes in the studies (issue 20, section 5): ``check`` requirements on a route (its trip
time, its energy and endurance) and ``sweep`` over the route's time budget."""
from __future__ import annotations

import json

import pytest
from shared_inputs import YARD_LOOP_ROUTE

from cvtplan.cli.main import main
from cvtplan.models.design import resolve
from cvtplan.ocp.studies.check import load_config, run_check
from cvtplan.parameters.params import paper_preset

ROUTE = YARD_LOOP_ROUTE
#: the kinematic bound: every leg at its speed limit, plus the dwell
FASTEST_BOUND_S = 30.0 / 1.5 + 30.0 / 1.0 + 5.0


def _route(tmp_path, budget=120.0, terrain="grass", name="route.toml"):
    f = tmp_path / name
    f.write_text(ROUTE.format(budget=budget, terrain=terrain))
    return f


def _check(tmp_path, requirements: str):
    cfg = tmp_path / "check.toml"
    cfg.write_text(requirements)
    return cfg


def test_check_requires_trip_time_energy_and_endurance_on_a_route(tmp_path):
    _route(tmp_path, budget=120.0)
    cfg = _check(tmp_path, """
[[requirement]]
quantity = "trip_time_s"
mission = "route.toml"
robot = "cvt"
max = 120.0
[[requirement]]
quantity = "trip_time_s"
mission = "route.toml"
robot = "direct"
max = 50.0
[[requirement]]
quantity = "battery_energy_Wh"
mission = "route.toml"
robot = "direct"
max = 1000.0
[[requirement]]
quantity = "endurance_h"
mission = "route.toml"
min = 0.0
[[requirement]]
quantity = "saving_percent"
mission = "route.toml"
min = -100.0
""")
    doc = run_check(load_config(cfg))
    r = doc["requirements"]
    # the budget holds (to the solver's tolerance) and no plan beats the speed limits
    assert r[0]["pass"] and FASTEST_BOUND_S <= r[0]["value"] <= 120.0 * (1 + 1e-6)
    assert r[0]["margin"] == pytest.approx(120.0 - r[0]["value"])
    # 50 s is below any feasible trip: fails by its margin, not with a reason
    assert not r[1]["pass"] and r[1]["reason"] is None and r[1]["margin"] < 0
    assert r[1]["value"] >= FASTEST_BOUND_S
    # endurance = (pack energy / trip energy) trips of the planned trip time
    cfg_cvt = resolve(paper_preset())["cvt"]
    assert all(q["reason"] is None for q in r)
    # the CVT's energy from a requirement-free path: a second config asking for it
    cfg2 = _check(tmp_path, """
[[requirement]]
quantity = "battery_energy_Wh"
mission = "route.toml"
max = 1000.0
[[requirement]]
quantity = "trip_time_s"
mission = "route.toml"
max = 1000.0
""")
    r2 = run_check(load_config(cfg2))["requirements"]
    e_cvt_J = r2[0]["value"] * 3600.0
    expected_h = cfg_cvt.battery.nominal_energy_J / e_cvt_J * r2[1]["value"] / 3600.0
    assert r[3]["value"] == pytest.approx(expected_h, rel=1e-9)
    assert r[4]["value"] == pytest.approx(100.0 * (r[2]["value"] - r2[0]["value"]) / r[2]["value"], rel=1e-6)


def test_check_builtin_route_by_name(tmp_path):
    cfg = _check(tmp_path, """
[[requirement]]
quantity = "trip_time_s"
mission = "site-inspection-route"
robot = "direct"
max = 1500.0
""")
    js = tmp_path / "out.json"
    assert main(["check", str(cfg), "--quiet", "--json", str(js)]) == 0
    assert json.loads(js.read_text())["requirements"][0]["value"] <= 1500.0 * (1 + 1e-6)


def test_budget_below_the_fastest_trip_fails_the_requirement_with_the_reason(tmp_path):
    _route(tmp_path, budget=20.0)
    cfg = _check(tmp_path, """
[[requirement]]
quantity = "battery_energy_Wh"
mission = "route.toml"
max = 1000.0
""")
    assert main(["check", str(cfg), "--quiet"]) == 3
    r = run_check(load_config(cfg))["requirements"][0]
    assert not r["pass"] and "fastest feasible trip" in r["reason"]


@pytest.mark.parametrize("req, needle", [
    ('quantity = "trip_time_s"\nmission = "eod-paper"\nmax = 100.0', "requirement[1].quantity = 'trip_time_s'"),
    ('quantity = "mission_feasible"\nmission = "route.toml"\nequals = true', "requirement[1].quantity"),
    ('quantity = "trip_time_s"\nmission = "bad.toml"\nmax = 100.0', "leg[1].terrain"),
])
def test_check_bad_route_input_exits_2_naming_file_and_key(tmp_path, capsys, req, needle):
    _route(tmp_path)
    _route(tmp_path, terrain="moon_dust", name="bad.toml")
    cfg = _check(tmp_path, "[[requirement]]\n" + req + "\n")
    assert main(["check", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and needle in err


# ------------------------------------------------------------------------------- sweep
def test_sweep_over_the_time_budget_re_plans_the_route(tmp_path):
    # fast legs: the energy optimum is slower than the tightest budget, so every budget binds
    (tmp_path / "route.toml").write_text(ROUTE.format(budget=1000.0, terrain="asphalt")
                                         .replace("max_speed_m_s = 1.5", "max_speed_m_s = 3.0")
                                         .replace("max_speed_m_s = 1.0", "max_speed_m_s = 3.0"))
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('missions = ["route.toml"]\nout = "out"\n[grid]\n"route.time_budget_s" = [40.0, 50.0, 70.0]\n')
    assert main(["sweep", str(cfg), "--quiet"]) == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert [r["status"] for r in rows] == ["ok"] * 3
    rows.sort(key=lambda r: r["values"]["route.time_budget_s"])
    budgets = [r["values"]["route.time_budget_s"] for r in rows]
    assert budgets == [40.0, 50.0, 70.0] and len({r["id"] for r in rows}) == 3
    for name in ("cvt", "direct"):
        t = [r["route"][name]["trip_time_s"] for r in rows]
        e = [r["route"][name]["battery_energy_J"] for r in rows]
        assert all(30.0 / 3.0 * 2 + 5.0 <= ti <= b * (1 + 1e-6) for ti, b in zip(t, budgets, strict=True))
        # a longer budget allows every slower plan: the energy does not grow
        assert all(b <= a * (1 + 1e-6) for a, b in zip(e, e[1:], strict=False)), (name, e)
        assert e[-1] < e[0]
    assert rows[0]["route"]["time_budget_s"] == 40.0
    summary = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    head = summary[0].split(",")
    assert "route.time_budget_s" in head and "cvt_trip_time_s" in head and len(summary) == 4


def test_sweep_budget_below_the_fastest_trip_fails_that_case_naming_the_key(tmp_path):
    _route(tmp_path, budget=1000.0, terrain="asphalt")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('missions = ["route.toml"]\nout = "out"\n[grid]\n"route.time_budget_s" = [30.0]\n')
    assert main(["sweep", str(cfg), "--quiet"]) == 0   # every case ran (sweep exit codes)
    rec = json.loads((tmp_path / "out" / "results.jsonl").read_text())
    assert rec["status"] == "failed" and "route.time_budget_s = 30: shorter than the fastest feasible trip" in rec["error"]


def test_sweep_time_budget_on_a_speed_mission_exits_2(tmp_path, capsys):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('missions = ["eod-paper"]\n[grid]\n"route.time_budget_s" = [60.0]\n')
    assert main(["sweep", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "route.time_budget_s" in err and "'eod-paper' is a speed mission" in err

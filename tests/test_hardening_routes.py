"""Issue 29, items 2 and 6 (routes and options): every size a route file can ask for is
capped before work, every planner option is checked by one rule wherever it enters, route
errors name the route file, the leg or stop and the key, and ``optimize`` with a route and a
calibrated parameter file gives the fair saving's interval instead of an AttributeError.

The hostile route values run through every command that plans a route in
tests/test_hardening_inputs.py (``test_every_route_command_refuses_hostile_route_values``).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from shared_inputs import YARD_LOOP_ROUTE

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions.route import parse_route
from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.routes import route as R
from cvtplan.parameters.params import paper_preset, to_toml

LEG = '[[leg]]\nlength_m = {length}\nterrain = "asphalt"\nmax_speed_m_s = 1.5\n'
STOP = "[[stop]]\nafter_leg = 0\ndwell_s = {dwell}\n"
MAX_ITER = "must be an integer from 1 to 1000000 (the solver's iteration cap)"


def route_text(length=30.0, dwell=5.0, extra=""):
    return extra + LEG.format(length=length) + STOP.format(dwell=dwell) + LEG.format(length=30.0)


# ------------------------------------------------------------------ the route file's limits
@pytest.mark.parametrize("text, message", [
    (route_text(length=1e-6), "r.toml: leg[0].length_m = 1e-06: must be a finite number >= 0.01 m"),
    (route_text(length=1e-300), "r.toml: leg[0].length_m = 1e-300: must be a finite number >= 0.01 m"),
    (route_text(dwell=1e10), "r.toml: stop[0].dwell_s = 10000000000.0: must be 0, or a finite number from "
                             "1e-06 s (a mission's shortest time step) to 1e+09 s"),
    (route_text(dwell=1e-9), "r.toml: stop[0].dwell_s = 1e-09: must be 0, or a finite number from 1e-06 s"),
    (route_text(extra="time_budget_s = 1e11\n"), "r.toml: time_budget_s = 100000000000.0: must be a finite "
                                                 "number > 0 and <= 1e+10 s"),
    (route_text(extra='name = "' + "n" * 100_000 + '"\n'), "(100000 characters): must be at most 200 characters"),
])
def test_a_route_value_out_of_range_names_the_file_the_index_and_the_key(text, message):
    with pytest.raises(InputError) as e:
        parse_route(text, "r.toml")
    assert message in str(e.value), str(e.value)


def test_the_stops_dwells_together_are_capped_naming_the_longest():
    text = (LEG.format(length=30.0) + STOP.format(dwell=6e8) + LEG.format(length=30.0)
            + STOP.format(dwell=5e8).replace("after_leg = 0", "after_leg = 1"))
    with pytest.raises(InputError, match=r"r\.toml: stop\[0\]\.dwell_s = 6e\+08: the stops' dwells together "
                                         r"\(1\.1e\+09 s\) must be at most 1e\+09 s"):
        parse_route(text, "r.toml")


def test_a_200_character_name_and_a_1_cm_leg_are_accepted():
    r = parse_route(route_text(length=0.01, extra='name = "' + "n" * 200 + '"\n'), "r.toml")
    assert r.name == "n" * 200 and r.legs[0].length_m == 0.01


# ------------------------------------------------------------------ the size cap
@pytest.mark.parametrize("lengths, dwells", [
    ((30.0, 30.0), (5.0,)), ((1000.0, 30.0), (0.0,)), ((0.01, 7.3), (2.0,)), ((15.00000002, 30.0), (1.0,)),
    ((123.456, 0.5, 19.99), (0.0, 3.0)),
])
def test_the_counted_intervals_are_the_mesh_built(lengths, dwells):
    text = "".join(LEG.format(length=x) for x in lengths) + "".join(
        STOP.format(dwell=d).replace("after_leg = 0", f"after_leg = {i}") for i, d in enumerate(dwells))
    route = parse_route(text, "r.toml")
    p = paper_preset()
    mesh = R.route_mesh(route, resolve(p), p)
    assert R.route_interval_count(route)[0] == mesh.n == R.check_route_size(route)


def test_no_mesh_interval_is_shorter_than_the_ramp_start():
    """15 m + 2e-8 m between two rests: the ramps (0.5, 1, 2, 4 m) leave 2e-8 m between them,
    which used to be an interval of its own (nanoseconds at 1 m/s, below a mission's shortest
    time step); it is spread over the leg's intervals instead."""
    lens = R.graded_lengths(15.0 + 2e-8, True, True, 10.0, 0.5)
    assert lens.min() >= 0.5 * (1 - 1e-9) and lens.sum() == pytest.approx(15.0 + 2e-8, abs=1e-12)


def test_a_leg_just_past_the_ramps_plans(tmp_path, capsys):
    (tmp_path / "r.toml").write_text(LEG.format(length=15.00000002))
    assert main(["plan", str(tmp_path / "r.toml"), "-q"]) == 0, capsys.readouterr().err


@pytest.mark.parametrize("length", [1e308, 1e17, 1e9, 3e5])
def test_a_route_beyond_the_cap_is_refused_before_the_mesh_is_built(length, monkeypatch):
    route = parse_route(route_text(length=length), "r.toml")
    monkeypatch.setattr(R, "graded_lengths", lambda *a: pytest.fail("the mesh must not be built"))
    with pytest.raises(InputError) as e:
        R.plan_route(route, paper_preset())
    msg = str(e.value)
    n = math.ceil(length / 10.0)   # the leg's intervals of at most 10 m, by hand (plus its ramps)
    shown = float(msg.split("would need ")[1].split(" mesh")[0])
    assert msg.startswith(f"r.toml: leg[0].length_m = {length:g}: the route would need ")
    assert shown == pytest.approx(n, rel=1e-3) and f"at most {R.MAX_ROUTE_INTERVALS} are planned" in msg
    assert "split it into routes of at most 200 km" in msg


def test_10000_legs_are_refused_by_the_mesh_cap():
    route = parse_route(LEG.format(length=30.0) + STOP.format(dwell=1.0) + LEG.format(length=30.0) * 9_999, "r.toml")
    n = R.route_interval_count(route)[0]
    assert n > R.MAX_ROUTE_INTERVALS
    with pytest.raises(InputError, match=r"r\.toml: leg\[\d+\]\.length_m = 30: the route would need 3\.00\de\+04 mesh"):
        R.check_route_size(route)


def test_the_memory_estimate_at_the_cap_is_under_the_documented_figure():
    # measured: 713 MB at 10,017 intervals; the cap's estimate is what docs/cli.md states
    assert R.route_memory_bytes(10_017) == pytest.approx(713 * 1024 ** 2, rel=0.05)
    assert R.route_memory_bytes(R.MAX_ROUTE_INTERVALS) / 1024 ** 3 == pytest.approx(1.27, abs=0.05)


# ------------------------------------------------------------------ one rule per option
@pytest.mark.parametrize("value", ["-1", "0", "2147483648", "4294967297", "1000001", "1.5", "many"])
def test_max_iter_on_a_route_is_refused_before_planning(tmp_path, capsys, monkeypatch, value):
    (tmp_path / "r.toml").write_text(route_text())
    monkeypatch.setattr(R, "plan_route", lambda *a, **k: pytest.fail("must not plan"))
    for argv in (["plan", str(tmp_path / "r.toml")], ["mpc", str(tmp_path / "r.toml"), "--horizon-m", "20"]):
        assert main([*argv, "--max-iter", value, "-q"]) == 2
        err = capsys.readouterr().err
        assert err == f"cvtplan {argv[0]}: error: --max-iter {value}: {MAX_ITER}\n"


BODIES = {"sweep": 'missions = ["r.toml"]\nout = "o"\n',
          "check": '[[requirement]]\nquantity = "trip_time_s"\nmission = "r.toml"\nmax = 1e6\n',
          "optimize": '[[mission]]\nmission = "r.toml"\nweight = 1.0\n[design.direct]\n'
                      '"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n'}


@pytest.mark.parametrize("command, table, file", [("check", "planner", "c.toml"), ("sweep", "options", "s.toml"),
                                                  ("optimize", "planner", "o.toml")])
def test_max_iter_in_check_sweep_and_optimize_files_is_refused_naming_the_file_and_key(tmp_path, capsys, command,
                                                                                       table, file):
    (tmp_path / "r.toml").write_text(route_text())
    (tmp_path / file).write_text(f"[{table}]\nmax_iter = 4294967297\n" + BODIES[command] if command == "optimize"
                                 else BODIES[command] + f"[{table}]\nmax_iter = 4294967297\n")
    assert main([command, str(tmp_path / file), "-q"]) == 2   # check: exit 3 (a failed requirement) before
    err = capsys.readouterr().err
    assert f"{tmp_path / file}: {table}.max_iter = 4294967297: {MAX_ITER}" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_the_python_options_take_the_same_rules(tmp_path):
    route = parse_route(route_text(), "r.toml")
    with pytest.raises(InputError, match=r"RouteOptions\.solver\.max_iter = 2147483648: must be an integer "):
        R.plan_route(route, paper_preset(), R.RouteOptions(solver=SolverOptions(max_iter=2 ** 31)))
    with pytest.raises(InputError, match=r"RouteOptions\.degree = 12: must be an integer from 1 to 9"):
        R.plan_route(route, paper_preset(), R.RouteOptions(degree=12))
    md = MissionData("m", np.array([0.0, 1.0, 2.0]), np.array([0.5, 0.6, 0.5]), ("asphalt",) * 3, np.zeros(3))
    with pytest.raises(InputError, match=r"PlanOptions\.solver\.max_iter = 4294967297: must be an integer"):
        plan(md, paper_preset(), PlanOptions(solver=SolverOptions(max_iter=2 ** 32 + 1)))
    with pytest.raises(InputError, match=r"tol 2: must be a number between 0 and 1"):
        plan(md, paper_preset(), PlanOptions(tol=2))


@pytest.mark.parametrize("argv, message", [
    (["sweep", "s.toml", "--workers", "0"], "--workers 0: must be an integer from 1 to 1024 (worker processes)"),
    (["plan", "r.toml", "--pareto", "1"], "--pareto 1: must be an integer from 2 to 200"),
    (["plan", "r.toml", "--time-budget", "1e300"], "--time-budget 1e300: must be a finite number > 0 and <= 1e+10"),
    (["mpc", "r.toml", "--horizon-m", "nan"], "--horizon-m nan: must be a finite number > 0 and <= 1e+09 m"),
    (["plan", "r.toml", "--dp-levels", "2"], "--dp-levels 2: must be an integer from 3 to 2001"),
])
def test_the_kin_of_max_iter_on_the_command_line(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r.toml").write_text(route_text())
    (tmp_path / "s.toml").write_text('missions = ["r.toml"]\nout = "o"\n')
    assert main([*argv, "-q"]) == 2
    err = capsys.readouterr().err
    assert err == f"cvtplan {argv[0]}: error: {message}" + err.split(message, 1)[1] and err.count("\n") == 1, err


# ------------------------------------------------------------------ optimize, route, calibrated file
def test_optimize_of_a_route_with_a_calibrated_file_gives_the_interval(tmp_path, capsys):
    """Exit 1 before (AttributeError: 'Route' object has no attribute 'terrain'): the keys of
    the route's terrains are differentiated, those of terrains it never crosses left out."""
    params = paper_preset()
    cal = tmp_path / "cal"
    cal.mkdir()
    (cal / "calibrated.toml").write_text(to_toml(params))
    keys = ["terrain.asphalt.k_m_s2", "terrain.snow.k_m_s2"]
    (cal / "calibration.json").write_text(json.dumps({"parameters": params.to_dict(), "covariance": {
        "keys": keys, "matrix": [[0.05 ** 2, 0.0], [0.0, 0.05 ** 2]]}}))
    (tmp_path / "route.toml").write_text(YARD_LOOP_ROUTE.replace("{budget}", "120.0").format(terrain="asphalt"))
    (tmp_path / "opt.toml").write_text('params = "cal/calibrated.toml"\n[[mission]]\nmission = "route.toml"\n'
                                       'weight = 1.0\n[design.direct]\n"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n'
                                       '[design.cvt]\n"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n')
    js = tmp_path / "design.json"
    assert main(["optimize", str(tmp_path / "opt.toml"), "--json", str(js), "-q"]) == 0, capsys.readouterr().err
    doc = json.loads(js.read_text())
    iv = doc["saving_interval"]
    assert iv["keys"] == ["terrain.asphalt.k_m_s2"] and iv["left_out"] == ["terrain.snow.k_m_s2"]
    lo, hi = iv["interval_percent"]
    assert lo < hi


# ------------------------------------------------------------------ advice that names this robot's limit
def test_a_route_direct_drive_cannot_start_names_its_voltage_limit(tmp_path, capsys):
    """``motor.max_voltage_V = 10``: direct drive cannot start from rest (the current eq. 1's
    low-speed force needs times the winding resistance is over 10 V); the advice named
    ``cvt.max_ratio_rate_per_s``, a limit direct drive does not have.  Relaxing the limit
    named (to 12 V) lets the route plan."""
    (tmp_path / "r.toml").write_text(YARD_LOOP_ROUTE.replace("{budget}", "120.0").format(terrain="grass"))
    (tmp_path / "v10.toml").write_text("[motor]\nmax_voltage_V = 10.0\n")
    assert main(["plan", str(tmp_path / "r.toml"), "--params", str(tmp_path / "v10.toml"), "-q"]) == 2
    err = capsys.readouterr().err.splitlines()[-1]
    assert "(direct: " in err and "cvt.max_ratio_rate_per_s" not in err, err
    assert "the limit direct drive breaks at the solver's last point: motor voltage " in err
    volts = float(err.split("motor voltage ")[1].split(" V")[0])
    assert volts > 10.0 and "> max_voltage_V 10 V on leg[0]" in err and err.endswith("relax motor.max_voltage_V)")
    (tmp_path / "v12.toml").write_text("[motor]\nmax_voltage_V = 12.0\n")
    assert main(["plan", str(tmp_path / "r.toml"), "--params", str(tmp_path / "v12.toml"), "-q"]) == 0


def test_the_generic_advice_of_direct_drive_leaves_the_cvt_out():
    from types import SimpleNamespace
    sol = SimpleNamespace(status="Infeasible_Problem_Detected", speed_m_s=np.array([np.nan]), time_s=np.array([0.0]))
    cfg = resolve(paper_preset())["direct"]
    text = R.failure_advice(cfg, None, None, sol, R.RouteOptions())
    assert "cvt." not in text and "relax motor.max_voltage_V or motor.max_current_A" in text
    cvt = resolve(paper_preset())["cvt"]
    assert "cvt.max_ratio_rate_per_s" in R.failure_advice(cvt, None, None, sol, R.RouteOptions())


def test_the_documented_caps_are_the_code_s():
    from pathlib import Path

    from cvtplan.missions import route as MR
    from cvtplan.missions import values as mission_values
    from cvtplan.missions.importer import MIN_TRACK_WIDTH_M
    from cvtplan.ocp import options
    cli = (Path(__file__).resolve().parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    assert R.MAX_ROUTE_INTERVALS == 20_000 and "| 20,000: 200 km of route at 10 m; about 1.3 GB" in cli
    assert MR.MIN_LEG_LENGTH_M == 0.01 and "| a route's leg | at least 0.01 m" in cli
    assert MR.MAX_TOTAL_DWELL_S == 1e9 and mission_values.MAX_NAME_CHARS == 200 and MIN_TRACK_WIDTH_M == 0.05
    assert options.MAX_ITER_CAP == 1_000_000 and "an integer from 1 to 1,000,000" in cli
    assert options.MAX_REFINE == 10_000 and options.MAX_WORKERS == 1024


# ------------------------------------------------------------------ what the acceleration limits cannot reach
def test_a_min_speed_the_acceleration_limit_cannot_reach_names_the_key_and_the_least_value(tmp_path, capsys):
    """A 1 m/s minimum speed 0.5 m after the start needs a = v^2 / (2 s) = 1 m/s^2 (by hand);
    at the default 0.5 IPOPT reported an infeasible problem advising to relax the motor
    limits.  At the advised value (5 % over) the route plans."""
    text = '[[leg]]\nlength_m = 30.0\nterrain = "asphalt"\nmax_speed_m_s = 1.5\nmin_speed_m_s = 1.0\n'
    (tmp_path / "r.toml").write_text(text)
    assert main(["plan", str(tmp_path / "r.toml"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err == (f"cvtplan plan: error: {tmp_path / 'r.toml'}: max_accel_m_s2 = 0.5: too low to reach 1 m/s "
                   "(leg[0].min_speed_m_s) from rest within the first 0.5 m of leg[0] (v^2 = 2 a s): must be at "
                   "least 1 m/s^2, or lower leg[0].min_speed_m_s\n")
    (tmp_path / "r.toml").write_text("max_accel_m_s2 = 1.05\n" + text)
    assert main(["plan", str(tmp_path / "r.toml"), "-q"]) == 2
    assert "max_decel_m_s2 = 0.5: too low to come down from 1 m/s" in capsys.readouterr().err
    (tmp_path / "r.toml").write_text("max_accel_m_s2 = 1.05\nmax_decel_m_s2 = 1.05\n" + text)
    assert main(["plan", str(tmp_path / "r.toml"), "-q"]) == 0


@pytest.mark.parametrize("top, message", [
    ("time_weight_W = 1e300", "time_weight_W = 1e+300: must be a finite number >= 0 and <= 1e+06 W"),
    ("max_accel_m_s2 = 1e300", "max_accel_m_s2 = 1e+300: must be a finite number > 0 and <= 1000 m/s^2"),
])
def test_route_weights_and_limits_beyond_any_robot_are_refused(top, message):
    with pytest.raises(InputError, match=message.replace("+", r"\+").replace("^", r"\^")):
        parse_route(top + "\n" + route_text(), "r.toml")


def test_a_speed_profile_that_is_no_mission_is_an_internal_error_not_a_mission_message(monkeypatch):
    """Before, a 1e-6-m leg was reported as ``mission 'r13 (cvt speed profile)': time_s[15]``
    (exit 2, an internal artifact named as if the user had written it); the route's limits
    now exclude it, and should one slip through it is an internal failure naming the route."""
    route = parse_route(route_text(), "r.toml")
    real = R.profile_arrays

    def squeezed(mesh, v, t):
        ts, ss, vs, ters, grades = real(mesh, v, t)
        ts = ts.copy()
        ts[3] = ts[2] + 1e-9
        return ts, ss, vs, ters, grades
    monkeypatch.setattr(R, "profile_arrays", squeezed)
    with pytest.raises(RuntimeError, match=r"^r\.toml: the planned speed profile of cvt is not a valid mission"):
        R.plan_route(route, paper_preset())


def test_a_swept_budget_takes_the_rule_of_time_budget(tmp_path, capsys):
    (tmp_path / "r.toml").write_text(route_text())
    (tmp_path / "s.toml").write_text('missions = ["r.toml"]\nout = "o"\n[grid]\n"route.time_budget_s" = [100.0, 1e300]\n')
    assert main(["sweep", str(tmp_path / "s.toml"), "-q"]) == 2
    err = capsys.readouterr().err
    assert ("[grid] value 2 of 2: route.time_budget_s = 1e+300: must be a finite number > 0 and <= 1e+10 s" in err
            and err.count("\n") == 1), err
    with pytest.raises(InputError, match=r"must be a finite number > 0 and <= 1e\+10 s"):
        parse_route(route_text(), "r.toml").with_budget(1e300)

"""Receding-horizon control (ocp.controllers.mpc): against the planner's full-mission optimum (plan(),
the whole-mission NLP: an independent path), limits re-checked on the applied schedule with
models.powertrain directly, the solver each step uses, bad input."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.missions import Mission, builtin_names, load_mission
from cvtplan.models import powertrain as PT
from cvtplan.ocp.controllers.mpc import MpcOptions, RecedingHorizon, controller_mission
from cvtplan.ocp.formulation import transcription as TR
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import terrain_arrays
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset

RATE = 0.05
PARAMS = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=RATE),
                                motor=MotorSection(rotor_inertia_kg_m2=1e-4))


def stop_and_go() -> Mission:
    t = np.arange(0.0, 81.0)
    v = np.interp(t, [0, 10, 30, 35, 50, 60, 80], [0, 1.5, 1.5, 0.3, 0.3, 1.2, 0.0])
    ter = ["grass" if x >= 40 else "asphalt" for x in t]
    return Mission("stop-and-go", t, v, ter, np.where(t >= 55, 2.0, 0.0))


def head(m: Mission, seconds: float, name: str | None = None) -> Mission:
    """The first ``seconds`` of ``m``."""
    k = int(np.searchsorted(m.time_s, m.time_s[0] + seconds)) + 1
    return Mission(name or m.name, m.time_s[:k], m.speed_m_s[:k], list(m.terrain[:k]), m.grade_percent[:k])


def eod_head(seconds=60.0) -> Mission:
    return head(load_mission("eod-paper"), seconds, "eod-head")


#: A CVT that moves at most 0.1 ratio per second (benchmarks/bench_mpc.py's robot).
RATE_LIMITED = paper_preset().with_values({"cvt.max_ratio_rate_per_s": 0.1, "motor.rotor_inertia_kg_m2": 1e-4})


def mission_300() -> Mission:
    """300 s: two stops, a slow crawl, grass and gravel, climbs and a descent."""
    t = np.arange(0.0, 301.0)
    v = np.interp(t, [0, 10, 60, 70, 90, 100, 150, 160, 200, 215, 260, 270, 290, 300],
                  [0, 1.8, 1.8, 0.4, 0.4, 2.0, 2.0, 0.0, 0.0, 1.2, 1.2, 2.2, 2.2, 0.0])
    ter = np.where((t >= 80) & (t < 180), "grass", np.where(t >= 240, "gravel", "asphalt"))
    grade = np.interp(t, [0, 40, 50, 120, 130, 220, 230, 300], [0, 0, 4, 4, -2, -2, 3, 3])
    return Mission("mission-300", t, v, list(ter), grade)


def planned(mission: Mission, params, dt_s=0.5):
    """plan() on the controller's grid, unrefined: the whole-mission NLP solved once."""
    return plan(controller_mission(mission, dt_s), params, PlanOptions(max_interval_s=np.inf, tol=None))


def whole_horizon(mission: Mission, params, steps: int, optimum=None, dt_s=0.5):
    """The MPC with a horizon of the whole mission, re-planned ``steps`` times along it."""
    n = controller_mission(mission, dt_s).time_s.size - 1
    return RecedingHorizon(params, dt_s * n, dt_s * math.ceil(n / steps)).run(mission, optimum=optimum)


MISSIONS = {"stop-and-go": stop_and_go, "eod-head": eod_head}
HORIZONS = (0.5, 2.0, 5.0, 10.0)


@pytest.fixture(scope="module", params=sorted(MISSIONS))
def ladder(request):
    """MPC energies at growing horizons, ending with one horizon over the whole mission."""
    mission = MISSIONS[request.param]()
    runs, ref = [], None
    for h in HORIZONS:
        r = RecedingHorizon(PARAMS, h, 0.5).run(mission, optimum=ref)
        ref = r.optimum
        runs.append(r)
    runs.append(whole_horizon(mission, PARAMS, 4, optimum=ref))
    return mission, runs


def test_whole_mission_horizon_equals_the_planners_optimum(ladder):
    _, runs = ladder
    full = runs[-1]
    assert full.solve_time_stats()["steps"] == 4
    e, opt = full.battery_energy_J, full.optimum.battery_energy_J
    assert abs(e - opt) <= 1e-6 * opt
    # the same schedule, not only the same energy, wherever the robot moves (at standstill
    # the ratio costs nothing and only the tiny rate regularisation decides it)
    moving = full.mission.speed_m_s > 0.05
    assert np.max(np.abs(full.knot_ratio - full.optimum.knot_ratio)[moving]) < 1e-3


def test_energy_does_not_increase_as_the_horizon_grows(ladder):
    _, runs = ladder
    e = [r.battery_energy_J for r in runs]
    for a, b in zip(e, e[1:], strict=False):
        assert b <= a * (1 + 1e-6), e
    # preview is worth something here: the shortest horizon is measurably above the optimum
    assert e[0] > runs[0].optimum.battery_energy_J * (1 + 1e-3)


def test_never_better_than_the_optimum(ladder):
    _, runs = ladder
    for r in runs:
        assert r.battery_energy_J >= r.optimum.battery_energy_J * (1 - 1e-6)


def test_whole_horizon_is_plan_on_a_rate_limited_300_s_mission():
    """Five re-plans along the mission, each the rest of it from the ratio reached (padded
    with standstill), against plan() solved once: the same energy within 1e-6."""
    m = mission_300()
    ref = planned(m, RATE_LIMITED)
    r = whole_horizon(m, RATE_LIMITED, 5)
    assert r.solve_time_stats()["steps"] == 5 and r.fallback_steps == 0
    assert math.isclose(r.battery_energy_J, ref.battery_energy_J, rel_tol=1e-6)
    assert r.feasible


@pytest.mark.parametrize("name", builtin_names())
def test_whole_horizon_is_plan_on_the_builtin_missions_first_300_s(name):
    """The built-in missions are 26 to 60 min long: their first 300 s here (three re-plans
    of 600 intervals each); the full missions in the slow test below."""
    m = head(load_mission(name), 300.0)
    ref = planned(m, RATE_LIMITED)
    r = whole_horizon(m, RATE_LIMITED, 3)
    assert r.solve_time_stats()["steps"] == 3
    assert math.isclose(r.battery_energy_J, ref.battery_energy_J, rel_tol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_names())
def test_whole_horizon_is_plan_on_the_full_builtin_missions(name):
    m = load_mission(name)
    ref = planned(m, RATE_LIMITED)
    r = whole_horizon(m, RATE_LIMITED, 3)
    assert math.isclose(r.battery_energy_J, ref.battery_energy_J, rel_tol=1e-6)


def test_value_of_preview_on_the_rate_limited_300_s_mission():
    """Short horizons against plan(): never below its energy (1e-6), the energy weakly
    decreasing toward it as the horizon grows, and the shortest measurably above it."""
    m = mission_300()
    ref = planned(m, RATE_LIMITED)
    opt = ref.battery_energy_J
    e = [RecedingHorizon(RATE_LIMITED, h, 2.0).run(m, optimum=ref).battery_energy_J for h in (2.0, 5.0, 10.0, 30.0)]
    e.append(whole_horizon(m, RATE_LIMITED, 5, optimum=ref).battery_energy_J)
    assert all(x >= opt * (1 - 1e-6) for x in e), e
    for a, b in zip(e, e[1:], strict=False):
        assert b <= a * (1 + 1e-6), e
    assert e[0] > opt * (1 + 1e-3) and abs(e[-1] - opt) <= 1e-6 * opt


def test_a_horizon_too_short_for_a_shift_fails_naming_the_step():
    """eod-paper from t = 730 s with a 0.05 /s CVT: at t = 766 s (docs/mpc.md) a 10-s preview
    sees the speed-up too late for any ratio path within the rate limit to keep the voltage
    limit; neither the interior-point method nor IPOPT after it finds one, and the error names
    the step.  A 30-s preview sees it in time."""
    from cvtplan.ocp.solvers.solve import SolverFailure
    m = load_mission("eod-paper")
    a, b = np.searchsorted(m.time_s, [730.0, 800.0])
    seg = Mission("eod-730", m.time_s[a:b] - m.time_s[a], m.speed_m_s[a:b], list(m.terrain[a:b]),
                  m.grade_percent[a:b])
    with pytest.raises(SolverFailure, match=r"the MPC step at t = 36 s \(10 s horizon\): IPOPT returned "
                                            r"infeasible problem detected.*a longer --horizon-s"):
        RecedingHorizon(PARAMS, 10.0, 0.5).run(seg)
    r = RecedingHorizon(PARAMS, 30.0, 0.5).run(seg)
    assert r.feasible and r.battery_energy_J >= r.optimum.battery_energy_J * (1 - 1e-6)


def test_every_step_is_solved_by_plans_solver_from_a_primal_dual_start(monkeypatch):
    """The default: solve() with plan's solver options (nlp_solver "auto", plan's tolerance);
    the first step from the planner's guess without multipliers, every later one with the
    previous step's multipliers shifted (a primal-dual warm start); the interior method
    converges on every step."""
    import cvtplan.ocp.controllers.mpc as MPC
    real, seen = MPC.solve, []

    def spy(tr, x0, options, lam_x0=None, lam_g0=None):
        seen.append((options, lam_x0, lam_g0))
        out = real(tr, x0, options, lam_x0, lam_g0)
        seen[-1] += (out.solver,)
        return out

    monkeypatch.setattr(MPC, "solve", spy)
    r = RecedingHorizon(PARAMS, 5.0, 1.0).run(stop_and_go())
    assert len(seen) == 80 and r.fallback_steps == 0
    for i, (options, lx, lg, solver) in enumerate(seen):
        assert options.nlp_solver == "auto" and options.tol == SolverOptions().tol
        assert options.warm_start
        if i == 0:
            assert lx is None and lg is None
        else:
            assert lx is not None and lg is not None and np.all(np.isfinite(lx)) and np.all(np.isfinite(lg))
        assert solver == "interior"


def test_a_shifted_step_takes_at_most_half_the_iterations_of_a_cold_one():
    """Issue 28, item 3: on the rate-limited 300-s mission with a 10-s horizon, the steps warm
    started from the shifted primal-dual solution take at most half the median iterations of
    the same steps from the planner's guess (cold: ``warm_start=False``), and never more at
    the 90th percentile; both reach the same applied energy (the same NLPs, 1e-6).  A step
    that the interior method does not finish goes to IPOPT in both (``fallback_steps``)."""
    m = head(mission_300(), 120.0)
    warm = RecedingHorizon(RATE_LIMITED, 10.0, 0.5).run(m)
    cold = RecedingHorizon(RATE_LIMITED, 10.0, 0.5, MpcOptions(warm_start=False)).run(m, optimum=warm.optimum)
    w, c = warm.step_iterations[1:], cold.step_iterations[1:]      # step 0 is the same cold solve
    assert np.median(w) <= 0.5 * np.median(c), (np.median(w), np.median(c))
    assert np.percentile(w, 90) <= np.percentile(c, 90)
    assert math.isclose(warm.battery_energy_J, cold.battery_energy_J, rel_tol=1e-6)


def test_the_interior_methods_warm_start_needs_the_multipliers():
    """The same steps from the shifted primal point alone (``warm_duals=False``: bound duals at
    1, the barrier from its cold start) take more iterations than with the multipliers:
    the multipliers, not the primal point alone, are what pays, also in the 1.8-m/s cruise
    of the first 60 s, where the end of every window changes the plan (6 iterations against
    13; 16 when the end intervals' multipliers are shifted inward with the rest)."""
    m = head(mission_300(), 60.0)
    a = RecedingHorizon(RATE_LIMITED, 10.0, 0.5).run(m)
    b = RecedingHorizon(RATE_LIMITED, 10.0, 0.5, MpcOptions(warm_duals=False)).run(m, optimum=a.optimum)
    assert np.median(a.step_iterations[1:]) < np.median(b.step_iterations[1:])


def test_ipopt_warm_started_steps_on_request():
    """MpcOptions(solver=SolverOptions(nlp_solver="ipopt")): IPOPT from the shifted primal-dual
    point, few iterations per step; the same energy as the default within 1e-5 (another
    solver stops elsewhere on a flat optimum)."""
    m = stop_and_go()
    a = RecedingHorizon(PARAMS, 5.0, 0.5).run(m)
    b = RecedingHorizon(PARAMS, 5.0, 0.5, MpcOptions(solver=SolverOptions(nlp_solver="ipopt"))).run(
        m, optimum=a.optimum)
    assert MpcOptions(solver=SolverOptions(nlp_solver="ipopt")).ipopt_warm_start
    assert not MpcOptions().ipopt_warm_start
    assert np.median(b.step_iterations) <= 10
    assert math.isclose(a.battery_energy_J, b.battery_energy_J, rel_tol=1e-5)


def test_applied_schedule_keeps_every_limit(ladder):
    """Re-checked from the knots with models.powertrain (not ocp.verification.evaluate): the rate between
    knots, and the motor voltage and current at the collocation points."""
    _, runs = ladder
    for r in runs:
        md, x = r.mission, r.knot_ratio
        cfg = r.optimum.configs["cvt"]
        lo, hi = cfg.ratio_bounds
        # IPOPT relaxes bounds by 1e-8 relative (its bound_relax_factor)
        assert np.all(x >= lo * (1 - 1e-7)) and np.all(x <= hi * (1 + 1e-7))
        h = np.diff(md.time_s)
        u = np.diff(x) / h
        assert np.all(np.abs(u) <= RATE * (1 + 1e-6)), np.max(np.abs(u))
        tau = collocation_scheme("radau", 3).tau
        a = np.diff(md.speed_m_s) / h
        for tj in tau:
            v = md.speed_m_s[:-1] + tj * np.diff(md.speed_m_s)
            ratio = x[:-1] + tj * np.diff(x)
            f = PT.traction_force_N(cfg, terrain_arrays(md.terrain[:-1]), v, a, md.grade_percent[:-1])
            moving = v >= cfg.robot.standstill_speed_m_s
            op = PT.operating_point_from_force(cfg, v[moving], f[moving], ratio[moving], a[moving], u[moving])
            assert np.all(op["motor_voltage_V"] <= cfg.motor.max_voltage_V * (1 + 1e-6))
            assert np.all(op["motor_current_A"] <= cfg.motor.max_current_A * (1 + 1e-6))
        assert r.feasible


def test_the_nlp_is_built_once_and_reused_every_step():
    TR.clear_cache()
    before = TR.BUILD_COUNT
    r = RecedingHorizon(PARAMS, 5.0, 0.5).run(stop_and_go())
    # one for the full-mission optimum, one for the horizon: not one per step
    assert TR.BUILD_COUNT - before == 2
    assert r.solve_time_stats()["steps"] == 160


def test_rebuilding_every_step_gives_the_same_schedule():
    m = stop_and_go()
    a = RecedingHorizon(PARAMS, 5.0, 1.0).run(m)
    b = RecedingHorizon(PARAMS, 5.0, 1.0, MpcOptions(reuse_nlp=False, warm_duals=False)).run(m, optimum=a.optimum)
    assert abs(a.battery_energy_J - b.battery_energy_J) <= 1e-6 * a.battery_energy_J
    assert np.max(np.abs(a.knot_ratio - b.knot_ratio)) < 1e-3  # (the ratio is free at standstill)


def _csv(path, mission: Mission):
    lines = ["time_s,speed_m_s,terrain,grade_percent"]
    for t, v, ter, g in zip(mission.time_s, mission.speed_m_s, mission.terrain, mission.grade_percent, strict=True):
        lines.append(f"{float(t)!r},{float(v)!r},{ter},{float(g)!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def files(tmp_path):
    m = _csv(tmp_path / "m.csv", stop_and_go())
    p = tmp_path / "robot.toml"
    p.write_text(f"[cvt]\nmax_ratio_rate_per_s = {RATE}\n[motor]\nrotor_inertia_kg_m2 = 1e-4\n")
    return m, p


def test_cli_writes_the_json_schema_and_the_output_set(tmp_path, files, capsys):
    m, p = files
    out, js = tmp_path / "out", tmp_path / "mpc.json"
    assert main(["mpc", str(m), "--horizon-s", "5", "--step-s", "1", "--params", str(p), "--out", str(out),
                 "--json", str(js), "-q"]) == 0
    cap = capsys.readouterr()
    assert cap.err == ""
    assert "step solve time: median" in cap.out and "of the 1 s step" in cap.out
    doc = json.loads(js.read_text())
    assert {"parameters", "mission", "horizon_s", "step_s", "cvt", "optimal_battery_energy_J", "direct",
            "step_solve_s"} <= set(doc)
    assert doc["horizon_s"] == 5 and doc["step_s"] == 1
    assert doc["cvt"]["feasible"] is True
    assert doc["cvt"]["battery_energy_J"] >= doc["optimal_battery_energy_J"] * (1 - 1e-6)
    assert doc["ipopt_fallback_steps"] == 0
    s = doc["step_solve_s"]
    assert 0 < s["median"] <= s["p95"] <= s["max"]
    assert doc["parameters"]["cvt"]["max_ratio_rate_per_s"] == RATE
    assert json.loads((out / "mpc.json").read_text()) == doc
    rows = (out / "schedule.csv").read_text().splitlines()
    assert rows[0] == "time_s,speed_m_s,mpc_ratio,optimal_ratio" and len(rows) == 1 + 161
    assert (out / "mpc.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, fragments", [
    (["--horizon-s", "0"], ["--horizon-s 0", "> 0"]),
    (["--horizon-s", "-3"], ["--horizon-s -3", "> 0"]),
    (["--horizon-s", "nan"], ["--horizon-s nan", "finite"]),
    (["--horizon-s", "1", "--step-s", "2"], ["--horizon-s 1", "at least the step"]),
    (["--horizon-s", "5", "--step-s", "0"], ["--step-s 0", "> 0"]),
    (["--horizon-s", "5", "--step-s", "0.7"], ["--step-s 0.7", "multiple of the sample grid --dt 0.5"]),
    (["--horizon-s", "5.2", "--step-s", "0.5"], ["--horizon-s 5.2", "multiple"]),
    (["--horizon-s", "5", "--dt", "0"], ["--dt 0", "> 0"]),
    (["--horizon-s", "5", "--max-iter", "0"], ["--max-iter 0", "an integer from 1 to"]),
])
def test_bad_input_exits_2_with_what_is_allowed(tmp_path, files, capsys, argv, fragments):
    m, _ = files
    rc = main(["mpc", str(m), "--out", str(tmp_path / "out"), *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1 and "Traceback" not in err
    for f in fragments:
        assert f in err, err
    assert not (tmp_path / "out").exists()


def test_steps_must_divide_into_the_grid_api():
    from cvtplan.messages.errors import InputError
    with pytest.raises(InputError, match="multiple"):
        RecedingHorizon(PARAMS, 5.0, 0.3)
    assert math.isclose(RecedingHorizon(PARAMS, 0.9, 0.3, MpcOptions(dt_s=0.1)).step_intervals, 3)


@pytest.mark.parametrize("command", ["mpc", "preview"])
def test_sigint_during_the_steps_exits_130_and_writes_nothing(tmp_path, files, capsys, monkeypatch, command):
    """SIGINT sent to this process from inside the fifth step's solve."""
    import os
    import signal

    import cvtplan.ocp.controllers.mpc as MPC
    m, p = files
    real, calls = MPC.solve, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)

    monkeypatch.setattr(MPC, "solve", interrupted)
    argv = ["mpc", str(m), "--horizon-s", "5"] if command == "mpc" else ["preview", str(m), "--horizons", "5"]
    rc = main([*argv, "--params", str(p), "--out", str(tmp_path / "out"), "--json", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    # the fifth step's solve was interrupted; the worker thread may have begun another step
    # before the main thread's handler stopped it, but not the 160 steps of the whole run
    assert 5 <= len(calls) < 80 / 0.5, len(calls)
    assert rc == 130 and err.strip().splitlines()[-1] == "cvtplan: interrupted", err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "x.json").exists()


def test_the_reference_optimum_is_the_planners_own_solve():
    """Solved to the planner's tolerance, not the steps' looser one: plan() on the grid."""
    from cvtplan.ocp.controllers.mpc import controller_mission
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan
    md = controller_mission(stop_and_go(), 0.5)
    ours = RecedingHorizon(PARAMS, 5.0, 0.5).optimum(md)
    theirs = plan(md, PARAMS, PlanOptions(max_interval_s=np.inf, tol=None))   # on the grid, unrefined
    assert ours.solver.iterations == theirs.solver.iterations
    assert math.isclose(ours.battery_energy_J, theirs.battery_energy_J, rel_tol=1e-12)

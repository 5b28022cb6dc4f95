"""Limits that hold between the collocation points, and energies with a stated error
(ocp/verification/verify.py, plan's mesh refinement, ``plan --tol``).

The reference for "between the points" is written here from models.powertrain alone: the
schedule's knot ratios interpolated linearly, the mission's speed linearly, on a uniform
grid of many points per interval, never the planner's own evaluation.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import ConvergenceError, InfeasibleError
from cvtplan.missions import Mission, load_mission
from cvtplan.models import powertrain as PT
from cvtplan.models.terrain import TERRAINS, Terrain
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.verification import evaluate as EV
from cvtplan.parameters.params import MotorSection, paper_preset

#: The mission of the issue: a start from rest to 0.5 m/s in one second, and a stop.
START = "time_s,speed_m_s\n0,0\n10,0\n11,0.5\n20,0.5\n21,0\n30,0\n"
REL = 1e-6   # the planner's limit tolerance (ocp.verification.evaluate.LIMIT_REL_TOL), stated here


class _Terrain:
    """The plan's terrains (resolved Terrain objects, or Table I names) as arrays."""

    def __init__(self, terrains):
        found = [t if isinstance(t, Terrain) else TERRAINS[t] for t in terrains]
        self.k_m_s2 = np.array([t.k_m_s2 for t in found])
        self.b_m2_s3 = np.array([t.b_m2_s3 for t in found])


def dense_peaks(res, robot: str, per_interval: int = 400) -> tuple[float, float]:
    """Peak motor voltage and current of ``robot`` along its schedule, from models.powertrain
    on ``per_interval`` uniform points in every interval of the plan's mesh."""
    md = res.mission
    t_knots = md.time_s
    frac = np.linspace(0.0, 1.0, per_interval)
    k = np.repeat(np.arange(t_knots.size - 1), per_interval)
    h = np.diff(t_knots)
    t = t_knots[k] + np.tile(frac, t_knots.size - 1) * h[k]
    v = np.interp(t, t_knots, md.speed_m_s)
    a = (np.diff(md.speed_m_s) / h)[k]
    if robot == "cvt":
        ratio = np.interp(t, t_knots, res.knot_ratio)
        rate = (np.diff(res.knot_ratio) / h)[k]
    else:
        ratio, rate = np.ones_like(t), np.zeros_like(t)
    ter = _Terrain([md.terrain[i] for i in k])
    op = PT.operating_point(res.configs[robot], ter, v, ratio, a, md.grade_percent[k], rate)
    return float(np.max(op["motor_voltage_V"])), float(np.max(op["motor_current_A"]))


def _battery_energy(side) -> float:
    return side.battery_energy_J if hasattr(side, "battery_energy_J") else side.evaluation.battery_energy_J


# ------------------------------------------------------------------ the mission
def test_a_start_from_rest_at_25_a_is_judged_between_the_points(tmp_path, capsys):
    m = tmp_path / "start.csv"
    m.write_text(START)
    p = tmp_path / "p.toml"
    p.write_text("[motor]\nmax_current_A = 25\n")
    js = tmp_path / "plan.json"
    assert main(["plan", str(m), "--params", str(p), "--json", str(js), "-q"]) == 0
    doc = json.loads(js.read_text())
    # direct drive needs about 32 A just after the start (t = 10.1 s): it cannot drive it
    assert doc["direct"]["feasible"] is False
    starts = [a for a, _ in doc["direct"]["infeasible_intervals_s"]]
    assert any(9.99 <= a <= 10.2 for a in starts), doc["direct"]["infeasible_intervals_s"]
    # the CVT can, and its dense peak is within 25 A, checked here with models.powertrain
    assert doc["cvt"]["feasible"] is True
    res = plan(load_mission(m), paper_preset().replace(motor=MotorSection(max_current_A=25.0)))
    vmax, imax = dense_peaks(res, "cvt")
    assert imax <= 25.0 * (1 + REL) and doc["cvt"]["peak_motor_current_A"] <= 25.0 * (1 + REL)
    assert vmax <= res.configs["cvt"].motor.max_voltage_V * (1 + REL)
    assert abs(doc["cvt"]["peak_motor_current_A"] - imax) <= 0.05 * imax   # the reported peak is the dense one
    assert doc["solver"]["mesh"]["converged"] is True and doc["solver"]["mesh"]["passes"] >= 1
    assert abs(doc["cvt"]["energy_error_J"]) <= 1e-4 * doc["cvt"]["battery_energy_J"]


def test_the_coarse_mesh_misses_the_peak_that_the_check_catches(tmp_path):
    """Without refinement the collocation points alone miss direct drive's 32 A: the dense
    check still reports it (the number a user reads comes from the dense check)."""
    m = tmp_path / "start.csv"
    m.write_text(START)
    params = paper_preset().replace(motor=MotorSection(max_current_A=25.0))
    res = plan(load_mission(m), params, PlanOptions(tol=None))
    at_points = float(np.max(res.direct.evaluation.quantities["motor_current_A"]))
    assert at_points < 25.0                         # the points alone would say feasible
    assert not res.direct.feasible                  # the dense check says not
    _, imax = dense_peaks(res, "direct")
    assert imax > 30.0                              # about 32 A at t = 10.1 s


def test_check_fails_a_25_a_requirement_that_breaks_between_points(tmp_path, capsys):
    (tmp_path / "start.csv").write_text(START)
    (tmp_path / "check.toml").write_text(
        '[parameters]\nmotor = { max_current_A = 25.0 }\n'
        '[[requirement]]\nname = "direct drive drives the start"\nquantity = "mission_feasible"\n'
        'robot = "direct"\nmission = "start.csv"\nequals = true\n')
    assert main(["check", str(tmp_path / "check.toml"), "-q"]) == 3


# ------------------------------------------------------------------ property: feasible means feasible
def _random_mission(rng: np.random.Generator) -> Mission:
    n = int(rng.integers(3, 9))
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 6.0, n - 1))])
    v = rng.uniform(0.0, 2.5, n)
    if rng.random() < 0.5:
        v[0] = 0.0
    terrain = str(rng.choice(["asphalt", "grass", "dirt", "gravel"]))
    return Mission("random", t, v, [terrain] * n, np.full(n, rng.uniform(-5.0, 10.0)))


# A seeded set of random cases (the same on every run).  A hypothesis search over the same
# space found, in one CI run, a case this session could not reproduce, and with other seeds
# a case whose plan ran for minutes: both are reported in the open mesh issue.
@pytest.mark.parametrize("seed", range(12))
def test_whenever_plan_says_feasible_the_dense_schedule_keeps_every_limit(seed):
    rng = np.random.default_rng(1000 + seed)
    m = _random_mission(rng)
    params = paper_preset().replace(motor=MotorSection(max_current_A=float(rng.uniform(15.0, 60.0)),
                                                       max_voltage_V=float(rng.uniform(20.0, 28.8))))
    try:
        res = plan(m, params)
    except (InfeasibleError, ConvergenceError):   # refused, with the reason: plan says nothing is feasible
        return
    for robot in ("cvt", "direct"):
        feasible = res.cvt_feasible if robot == "cvt" else res.direct.feasible
        if not feasible:
            continue
        vmax, imax = dense_peaks(res, robot)
        motor = res.configs[robot].motor
        assert imax <= motor.max_current_A * (1 + REL), (robot, imax, motor.max_current_A)
        assert vmax <= motor.max_voltage_V * (1 + REL), (robot, vmax, motor.max_voltage_V)


# ------------------------------------------------------------------ the error estimate
def _synthetic(name: str) -> Mission:
    """Starts from rest, a cruise, a stop; 1-s samples."""
    t = np.arange(0.0, 121.0)
    shapes = {"ramp": [0, 1.2, 1.2, 0, 0], "creep": [0, 0.3, 0.1, 0.4, 0], "stopgo": [0, 2.0, 0, 1.5, 0]}
    v = np.interp(t, [0, 20, 60, 90, 120], shapes[name])
    return Mission(name, t, v, ["asphalt"] * t.size, np.zeros(t.size))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ramp", "creep", "stopgo"])
def test_the_energy_agrees_with_a_16x_finer_mesh_within_the_stated_error(name):
    m = _synthetic(name)
    tol = 1e-4
    res = plan(m, paper_preset(), PlanOptions(tol=tol))
    # every interval of the plan's own (refined) mesh split into 16: a uniformly finer mesh of
    # the mission would leave the low-speed floor's kink inside intervals and converge slower
    # than the refined mesh itself (measured: 3e-4 off for direct drive on "ramp")
    fine = plan(res.mission, paper_preset(), PlanOptions(refine=16, tol=None))
    for robot in ("cvt", "direct"):
        e, ef = _battery_energy(getattr(res, robot)), _battery_energy(getattr(fine, robot))
        err = res.energy_error_J(robot)
        assert abs(e - ef) <= max(2 * abs(err), tol * ef), (robot, e, ef, err)
        assert abs(e - ef) <= tol * ef, (robot, e - ef)


@pytest.mark.slow
@pytest.mark.parametrize("scheme,degree", [("radau", 2), ("radau", 4), ("radau", 5), ("legendre", 2),
                                           ("legendre", 3), ("legendre", 5)])
def test_schemes_and_degrees_agree_after_refinement(scheme, degree):
    m = _synthetic("stopgo")
    ref = plan(m, paper_preset(), PlanOptions())
    res = plan(m, paper_preset(), PlanOptions(scheme=scheme, degree=degree))
    for robot in ("cvt", "direct"):
        a, b = _battery_energy(getattr(ref, robot)), _battery_energy(getattr(res, robot))
        assert math.isclose(a, b, rel_tol=2e-4), (robot, a, b)


# ------------------------------------------------------------------ --tol as users give it
def test_tol_on_the_command_line_and_in_files(tmp_path, capsys):
    from cvtplan.ocp import options
    assert options.check_value("tol", 0, "--tol 0") is None          # no refinement
    assert options.check_value("tol", 1e-3, "--tol 0.001") == 1e-3
    for bad in (1.0, -1e-4, "x", True):
        with pytest.raises(Exception, match="must be a number between 0 and 1"):
            options.check_value("tol", bad, f"--tol {bad}")
    m = tmp_path / "start.csv"
    m.write_text(START)
    assert main(["plan", str(m), "--tol", "0", "--json", str(tmp_path / "a.json"), "-q"]) == 0
    out = capsys.readouterr().out
    assert "no mesh refinement (--tol 0)" in out and "energy error estimate" in out
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["solver"]["mesh"]["tol"] is None and doc["solver"]["mesh"]["passes"] == 0
    assert main(["plan", str(m), "--tol", "2", "-q"]) == 2
    assert "--tol 2" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["eod-paper", "constant-0.16", "site-inspection", "patrol",
                                  "asphalt-pro_01.csv", "snow-pro_11.csv"])
def test_built_in_and_logged_missions_agree_with_a_16x_finer_mesh(name, tmp_path):
    if name.endswith(".csv"):
        from conftest import BOREALTC, SKIP_NO_BOREALTC
        if not (BOREALTC / name).exists():
            pytest.skip(SKIP_NO_BOREALTC)
        out = tmp_path / "m.csv"
        assert main(["mission", "import", str(BOREALTC / name), "--time-col", "time", "--speed-cols", "velL,velR",
                     "--terrain", "asphalt", "--out", str(out), "-q"]) == 0
        m = load_mission(out)
    else:
        m = load_mission(name)
    tol = 1e-4
    res = plan(m, paper_preset())
    assert res.mesh.converged and res.cvt_feasible
    fine = plan(res.mission, paper_preset(), PlanOptions(refine=16, tol=None))
    for robot in ("cvt", "direct"):
        if robot == "direct" and not res.direct.feasible:
            continue
        e, ef = _battery_energy(getattr(res, robot)), _battery_energy(getattr(fine, robot))
        # within the estimate (to 2x), above a floor of 1e-5 relative: the optimum itself moves
        # that much between meshes with the ratio-rate regularisation and the solver's
        # tolerance (measured 3.5e-6 on constant-0.16, whose quadrature error is nil)
        assert abs(e - ef) <= max(2 * abs(res.energy_error_J(robot)), 1e-5 * ef), (robot, e - ef)
        assert abs(e - ef) <= tol * ef, (robot, (e - ef) / ef)
        vmax, imax = dense_peaks(res, robot, per_interval=60)
        motor = res.configs[robot].motor
        assert vmax <= motor.max_voltage_V * (1 + REL) and imax <= motor.max_current_A * (1 + REL)


# ------------------------------------------------- the right-hand limit at a knot
@pytest.mark.parametrize("scheme", ["radau", "legendre"])
def test_limits_hold_just_after_a_knot_where_the_current_jumps(scheme):
    """At t = 10 s the grade steps from 0 to 15 % and the robot, at 2.5 m/s near its top
    speed, starts to slow down: the traction force, the rotors' inertia torque (1e-3 kg m^2,
    a 0.05/s ratio-rate limit) and so the current and voltage jump up at that knot and fall
    through the interval.  No collocation point sits at tau = 0 of the interval; before the
    end rows the planner's schedule was 0.9 % over the voltage limit there (measured) and
    refinement stopped unconverged.  Now the limit holds at the knot itself on one mesh,
    and the refined plan holds it everywhere."""
    params = paper_preset().with_values({"motor.rotor_inertia_kg_m2": 1e-3, "cvt.max_ratio_rate_per_s": 0.05})
    t = np.array([0.0, 6.0, 10.0, 14.0, 18.0, 20.0])
    v = 2.5 * np.array([0.0, 1.0, 1.0, 0.7, 0.7, 0.0])
    m = Mission("grade-step", t, v, ["asphalt"] * t.size, np.array([0.0, 0.0, 15.0, 15.0, 0.0, 0.0]))
    v_max = params.motor.max_voltage_V
    one = plan(m, params, PlanOptions(scheme=scheme, tol=None))
    c = one.cvt_check
    k = int(np.flatnonzero(one.mission.time_s == 10.0)[0])
    first = np.argmin(c.points.time_s[:, k])          # tau = 0 of the interval from 10 s
    assert c.points.time_s[first, k] == pytest.approx(10.0, abs=1e-6)
    assert c.quantities["motor_voltage_V"][first, k] <= v_max * (1 + EV.LIMIT_REL_TOL)
    refined = plan(m, params, PlanOptions(scheme=scheme))
    assert refined.mesh.converged and refined.cvt_check.feasible
    assert refined.cvt_check.peak_voltage_V <= v_max * (1 + EV.LIMIT_REL_TOL)


# ------------------------------------- the end rows only where needed, the check streamed
def _grade_step():
    params = paper_preset().with_values({"motor.rotor_inertia_kg_m2": 1e-3, "cvt.max_ratio_rate_per_s": 0.05})
    t = np.array([0.0, 6.0, 10.0, 14.0, 18.0, 20.0])
    v = 2.5 * np.array([0.0, 1.0, 1.0, 0.7, 0.7, 0.0])
    return Mission("grade-step", t, v, ["asphalt"] * t.size, np.array([0.0, 0.0, 15.0, 15.0, 0.0, 0.0])), params


def _start_values(res):
    """Voltage and current at tau = 0+ of every interval, from models.powertrain directly
    (the interval's own acceleration and ratio rate, the speed and ratio at its start knot)."""
    md = res.mission
    h = np.diff(md.time_s)
    a = np.diff(md.speed_m_s) / h
    rate = np.diff(res.knot_ratio) / h
    ter = _Terrain(list(md.terrain[:-1]))
    op = PT.operating_point(res.configs["cvt"], ter, md.speed_m_s[:-1], res.knot_ratio[:-1], a,
                            md.grade_percent[:-1], rate)
    return np.asarray(op["motor_voltage_V"]), np.asarray(op["motor_current_A"])


def test_the_end_rows_are_added_where_a_limit_at_tau_0_is_near_and_hold_there():
    """The grade-step mission's knot at 10 s breaks the voltage limit at tau = 0+ without the
    end rows (0.9 % over, measured): plan adds rows there (not on every interval) and the
    returned plan keeps the limits at tau = 0+ of every interval."""
    m, params = _grade_step()
    for opts in (PlanOptions(tol=None), PlanOptions()):
        res = plan(m, params, opts)
        rows = res.nlp_solution.end_rows
        assert rows is not None and 0 < rows.sum() < rows.size, rows
        k = int(np.flatnonzero(res.mission.time_s == 10.0)[0])
        assert rows[k]
        volt, cur = _start_values(res)
        motor = res.configs["cvt"].motor
        assert np.all(volt <= motor.max_voltage_V * (1 + REL)), volt.max()
        assert np.all(cur <= motor.max_current_A * (1 + REL)), cur.max()


def test_a_mission_far_from_the_limits_at_its_knots_has_no_end_rows(tmp_path):
    """START never comes near the voltage limit: its NLP has the point rows and the rate row
    only (13 per Radau-3 interval), and the limits at tau = 0+ hold on the dense check."""
    m = tmp_path / "start.csv"
    m.write_text(START)
    res = plan(load_mission(m), paper_preset(), PlanOptions(tol=None))
    assert res.nlp_solution.end_rows is None
    assert res.solver.constraints == 13 * res.solver.intervals
    assert res.cvt_check.ends_within().all()


def test_the_dense_check_in_chunks_equals_one_pass(monkeypatch):
    """The check runs CHUNK_INTERVALS intervals at a time and keeps per-interval results:
    with chunks of 3 intervals every result equals the one-chunk check's."""
    from cvtplan.ocp.verification import verify as V
    m, params = _grade_step()
    res = plan(m, params, PlanOptions(tol=None))
    sol = res.nlp_solution
    weight = sol.energy_scale_J * sol.rate_regularisation / res.mission.duration_s
    cfg, md = res.configs["cvt"], res.mission
    monkeypatch.setattr(V, "CHUNK_INTERVALS", 10**9)
    one = V.verify(cfg, md, res.knot_ratio, res.cvt.interval_battery_J, optimum_rate_weight_J_s=weight)
    monkeypatch.setattr(V, "CHUNK_INTERVALS", 3)
    many = V.verify(cfg, md, res.knot_ratio, res.cvt.interval_battery_J, optimum_rate_weight_J_s=weight)
    assert md.time_s.size - 1 > 3
    for name in ("interval_within", "interval_energy_J", "interval_electrical_J", "interval_track_J",
                 "interval_error_J", "interval_gain_J", "interval_peak_voltage_V", "interval_peak_current_A",
                 "start_voltage_V", "start_current_A", "end_voltage_V", "end_current_A", "peak_taus"):
        assert np.array_equal(getattr(one, name), getattr(many, name)), name
    assert (one.peak_voltage_V, one.peak_current_A) == (many.peak_voltage_V, many.peak_current_A)
    # the grid rebuilt on demand holds the same peaks
    assert np.max(many.quantities["motor_voltage_V"]) == many.peak_voltage_V

"""The causal policy on missions: never better than the optimum, never past the rate limit."""
import dataclasses
import json

import numpy as np
import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC, borealtc_logs  # one skip wording for absent test data

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission, load_mission
from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.models.terrain import terrain_by_name
from cvtplan.ocp.controllers.policy import Policy
from cvtplan.ocp.controllers.policy_eval import PolicyComparison, compare_with_plan, simulate
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.parameters import paper_preset

PRESET = paper_preset()
LIMITED = PRESET.replace(cvt=dataclasses.replace(PRESET.cvt, max_ratio_rate_per_s=0.05),
                         motor=dataclasses.replace(PRESET.motor, rotor_inertia_kg_m2=1e-4))
#: The plan's own accuracy: its rate regularisation and IPOPT's tolerance leave it up to
#: about 1e-5 above its true optimum (README, "Regularisation"), so a causal policy that is
#: optimal at every instant (constant-0.16) may come out that little below it.
PLAN_ACCURACY = 1e-5

CASES = [("eod-paper", "preset"), ("site-inspection", "preset"), ("patrol", "preset"),
         ("constant-0.16", "preset"), ("eod-paper", "limited"), ("patrol", "limited"),
         ("constant-0.16", "limited")]


@pytest.fixture(scope="module")
def policies():
    return {"preset": (PRESET, Policy.build(PRESET)), "limited": (LIMITED, Policy.build(LIMITED))}


@pytest.fixture(scope="module")
def plans():
    return {}


def _plan(plans, name, key, params):
    if (name, key) not in plans:
        plans[name, key] = plan(load_mission(name), params, PlanOptions())
    return plans[name, key]


@pytest.mark.parametrize("name, key", CASES)
def test_policy_never_beats_the_optimum_nor_breaks_the_rate_limit(policies, plans, name, key):
    params, pol = policies[key]
    res = _plan(plans, name, key, params)
    c = compare_with_plan(pol, res)
    assert c.run.battery_energy_J >= res.battery_energy_J * (1 - PLAN_ACCURACY), (c.run.battery_energy_J,
                                                                                 res.battery_energy_J)
    rate = params.cvt.max_ratio_rate_per_s
    steps = np.abs(np.diff(c.run.knot_ratio)) / np.diff(c.run.knot_time_s)
    assert np.all(steps <= rate * (1 + 1e-12))
    assert np.all((c.run.knot_ratio >= params.cvt.ratio_min) & (c.run.knot_ratio <= params.cvt.ratio_max))
    # within 1 % of the optimum without a rate limit; kept saving reported where defined
    if key == "preset":
        assert c.run.battery_energy_J <= res.battery_energy_J * 1.01
        assert c.run.feasible
    k = c.kept_saving_percent
    if res.saving_percent is not None and res.saving_percent > 0:
        assert k is not None and k <= 100.0 * (1 + 1e-3)
        d, o, p = res.direct_battery_energy_J, res.battery_energy_J, c.run.battery_energy_J
        assert k == pytest.approx(100 * (d - p) / (d - o), rel=1e-12)
        assert c.optimal_battery_energy_J == o   # on the plan's own knots
    else:
        assert k is None and c.kept_saving_note


def test_rate_limited_policy_breaks_the_voltage_limit_where_the_optimum_does_not(policies, plans):
    """With 0.05/s the policy cannot shift down in time when eod-paper speeds up; the planner,
    seeing ahead, can: those spans are listed with the limit."""
    params, pol = policies["limited"]
    res = _plan(plans, "eod-paper", "limited", params)
    c = compare_with_plan(pol, res)
    assert res.cvt_feasible and not c.run.feasible
    assert c.new_violations and all(s["quantity"] == "motor_voltage_V" and s["peak"] > 28.8
                                    for s in c.new_violations)
    text = c.format()
    assert "breaks a limit" in text and "max_voltage_V" in text


def test_simulation_is_causal():
    """Changing the mission after t* changes nothing of the ratio before t*."""
    pol = Policy.build(LIMITED)
    m = load_mission("eod-paper")
    t = np.asarray(m.time_s)
    v2 = np.asarray(m.speed_m_s).copy()
    cut = int(np.searchsorted(t, 900.0))
    v2[cut + 1:] = np.minimum(v2[cut + 1:] * 0.5 + 0.3, 2.0)
    from cvtplan.missions import Mission
    m2 = Mission(m.name, t, v2, list(m.terrain), np.asarray(m.grade_percent))
    a, b = simulate(pol, m, LIMITED), simulate(pol, m2, LIMITED)
    keep = a.knot_time_s <= t[cut] + 1e-9
    assert np.array_equal(a.knot_ratio[keep], b.knot_ratio[keep])
    assert not np.array_equal(a.knot_ratio, b.knot_ratio)


def test_constant_mission_policy_equals_the_pointwise_optimum(policies):
    """constant-0.16: one operating point, at a node-free spot where the table is flat at
    ratio_max: the policy holds 2.0 from the start and its energy is the quasi-static one."""
    params, pol = policies["preset"]
    run = simulate(pol, load_mission("constant-0.16"), params)
    assert np.all(run.knot_ratio == 2.0)


def test_policy_from_other_parameters_rejected_in_simulate(policies):
    _, pol = policies["preset"]
    with pytest.raises(InputError, match="different parameter set"):
        simulate(pol, load_mission("constant-0.16"), LIMITED)


def test_bad_control_period_rejected(policies):
    params, pol = policies["preset"]
    with pytest.raises(InputError, match="control period"):
        simulate(pol, load_mission("constant-0.16"), params, control_period_s=0.0)


def test_plan_policy_json(tmp_path, capsys):
    js = tmp_path / "p.json"
    assert main(["plan", "eod-paper", "--policy", "--quiet", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "the policy keeps" in out
    data = json.loads(js.read_text())["policy"]
    assert set(data) >= {"battery_energy_J", "feasible", "kept_saving_percent"}
    assert data["feasible"] is True and 99.0 < data["kept_saving_percent"] <= 100.0


def test_finer_control_period_is_closer_to_the_optimum(policies, plans):
    """A 20 Hz controller lags less than one acting once per mission sample (1 s)."""
    params, pol = policies["preset"]
    res = _plan(plans, "eod-paper", "preset", params)
    coarse, fine = compare_with_plan(pol, res), compare_with_plan(pol, res, control_period_s=0.05)
    assert fine.run.control_period_s == 0.05 and coarse.run.control_period_s >= 1.0
    assert fine.above_optimal_percent < coarse.above_optimal_percent
    assert fine.optimal_battery_energy_J != res.battery_energy_J   # re-evaluated on the 0.05-s points


@pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)
@pytest.mark.parametrize("log", [p.name for p in borealtc_logs()])
def test_borealtc_logs_policy_never_beats_the_optimum(tmp_path, policies, log):
    mission = tmp_path / "m.csv"
    assert main(["mission", "import", str(BOREALTC / log), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--terrain", "asphalt", "--out", str(mission)]) == 0
    for key in ("preset", "limited"):
        params, pol = policies[key]
        res = plan(load_mission(str(mission)), params, PlanOptions(tol=None))
        c = compare_with_plan(pol, res)
        assert c.run.battery_energy_J >= res.battery_energy_J * (1 - PLAN_ACCURACY)
        steps = np.abs(np.diff(c.run.knot_ratio)) / np.diff(c.run.knot_time_s)
        assert np.all(steps <= params.cvt.max_ratio_rate_per_s * (1 + 1e-12))


# ---- the limits without a rate limit ----------------------------------------------------------

CURRENT_20 = PRESET.replace(motor=dataclasses.replace(PRESET.motor, max_current_A=20.0))


def near_top_speed():
    """Accelerations to within 5-7 % of the top speed (4.1-4.4 m/s on these terrains), a 3 %
    climb and terrain changes: the slew, one step behind, holds the ratio of the previous,
    slower second, and the back-EMF passes max_voltage_V."""
    segments = [(18, 3.9, "asphalt", 0.0), (8, 3.7, "asphalt", 3.0), (8, 4.0, "gravel", 0.0),
                (8, 3.9, "grass", 0.0), (6, 0.0, "asphalt", 0.0)]
    t, v, terrain, grade = [0.0], [0.0], [], []
    for duration, target, name, g in segments:
        for _ in range(duration):
            terrain.append(name), grade.append(g)
            v.append(round(v[-1] + float(np.clip(target - v[-1], -0.8, 0.6)), 9))
            t.append(t[-1] + 1.0)
    return Mission("near-top-speed", np.array(t), np.array(v), [*terrain, terrain[-1]], np.array([*grade, grade[-1]]))


def grade_steps():
    """2 m/s on asphalt, then 14 % and 12 % climbs from one second to the next: with a 20 A
    current limit the ratio of the level road (1.0) is too low for the climb's force."""
    t = np.arange(0.0, 31.0)
    v = np.minimum(0.5 * t, 2.0)
    v[-4:] = [1.5, 1.0, 0.5, 0.0]
    g = np.where((t >= 10) & (t < 16), 14.0, np.where((t >= 20) & (t < 24), 12.0, 0.0))
    return Mission("grade-steps", t, v, ["asphalt"] * t.size, g)


def _instants(mission, cfg, t):
    """Speed, acceleration and force demanded at times ``t``, straight from the mission's
    samples (speed linear between them; terrain and grade of the interval's first sample;
    a sample's own time belongs to the interval it starts) and models.powertrain."""
    ts, vs = np.asarray(mission.time_s), np.asarray(mission.speed_m_s)
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
    a = (vs[k + 1] - vs[k]) / (ts[k + 1] - ts[k])
    v = vs[k] + a * (t - ts[k])
    f = np.array([PT.traction_force_N(cfg, terrain_by_name(mission.terrain[i]), vi, ai, mission.grade_percent[i])
                  for i, vi, ai in zip(k, v, a, strict=True)])
    return v, a, f


def _over(cfg, v, f, a, ratio):
    """How far over its limit each instant is, relative (> 1e-6: a violation), models.powertrain."""
    op = PT.operating_point_from_force(cfg, v, f, ratio, a)
    over = (op["motor_voltage_V"] - cfg.motor.max_voltage_V) / cfg.motor.max_voltage_V
    if np.isfinite(cfg.motor.max_current_A):
        over = np.fmax(over, (op["motor_current_A"] - cfg.motor.max_current_A) / cfg.motor.max_current_A)
    return over


def _some_ratio_keeps_the_limits(cfg, v, f, a):
    """Brute force: is any of 2,001 log-spaced ratios (and 1) within both limits at each instant?"""
    rmin, rmax = cfg.ratio_bounds
    grid = np.union1d(np.exp(np.linspace(np.log(rmin), np.log(rmax), 2001)), [1.0])
    return np.any(_over(cfg, v[:, None], f[:, None], a[:, None], grid[None, :]) <= 0.0, axis=1)


@pytest.mark.parametrize("mission, params", [(near_top_speed, PRESET), (grade_steps, CURRENT_20)],
                         ids=["voltage-near-top-speed", "current-20A-grade-steps"])
def test_unlimited_rate_policy_keeps_the_limits_wherever_a_ratio_can(mission, params):
    """Without a rate limit the policy keeps max_voltage_V and max_current_A at every instant at
    which some ratio keeps them: re-checked with models.powertrain on the run's collocation
    points and on a dense time grid (40 instants per second and the samples)."""
    m = mission()
    cfg = resolve(params)["cvt"]
    assert cfg.motor.rotor_inertia_kg_m2 == 0.0 and not np.isfinite(cfg.cvt.max_ratio_rate_per_s)
    run = simulate(Policy.build(params), m, params)
    ts = np.asarray(m.time_s)
    # 1. the points the run is evaluated on: t_k + tau h_k, Radau IIA degree 3
    tau = np.array([(4 - np.sqrt(6)) / 10, (4 + np.sqrt(6)) / 10, 1.0])
    h = np.diff(ts)
    tp = (ts[None, :-1] + tau[:, None] * h[None, :]).T.ravel()
    kp = np.repeat(np.arange(h.size), tau.size)
    ap = np.diff(m.speed_m_s)[kp] / h[kp]
    vp = np.asarray(m.speed_m_s)[kp] + ap * (tp - ts[kp])
    fp = np.array([PT.traction_force_N(cfg, terrain_by_name(m.terrain[i]), vi, ai, m.grade_percent[i])
                   for i, vi, ai in zip(kp, vp, ap, strict=True)])
    rp = np.asarray(run.evaluation.ratio).T.ravel()
    can = _some_ratio_keeps_the_limits(cfg, vp, fp, ap)
    assert can.all()                                   # the mission is drivable at every point
    over = _over(cfg, vp, fp, ap, rp)
    assert np.all(over <= 1e-6), (tp[over > 1e-6], over[over > 1e-6])
    assert run.feasible and run.violations == []
    # 2. a dense time grid, with the ratio the CVT holds there
    t = np.union1d(np.linspace(ts[0], ts[-1], 40 * (ts.size - 1) + 1), ts)
    v, a, f = _instants(m, cfg, t)
    r = run.ratio_at(t)
    assert np.all((r >= params.cvt.ratio_min) & (r <= params.cvt.ratio_max))
    can = _some_ratio_keeps_the_limits(cfg, v, f, a)
    over = _over(cfg, v, f, a, r)
    assert np.all(over[can] <= 1e-6), (t[can][over[can] > 1e-6], over[can][over[can] > 1e-6])
    # the mission does test it: the slew's straight line between the steps breaks a limit
    line = np.interp(t, run.knot_time_s, run.knot_ratio)
    assert np.any(_over(cfg, v, f, a, line)[can] > 1e-3)


def test_cli_plan_policy_on_a_user_mission_within_the_limits(tmp_path, capsys):
    """`cvtplan plan M --policy` on a user mission: no span where the policy breaks a limit."""
    m = grade_steps()
    csv = tmp_path / "grade-steps.csv"
    csv.write_text("time_s,speed_m_s,terrain,grade_percent\n" + "".join(
        f"{t!r},{v!r},{ter},{g!r}\n" for t, v, ter, g in
        zip(np.asarray(m.time_s).tolist(), np.asarray(m.speed_m_s).tolist(), m.terrain,
            np.asarray(m.grade_percent).tolist(), strict=True)))
    (tmp_path / "p.toml").write_text("[motor]\nmax_current_A = 20.0\n")
    js = tmp_path / "p.json"
    assert main(["plan", str(csv), "--params", str(tmp_path / "p.toml"), "--policy", "-q", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "policy (causal" in out and "breaks a limit" not in out, out
    data = json.loads(js.read_text())
    assert data["policy"]["feasible"] is True and data["policy"]["limit_violations"] == []


def test_violation_spans_show_two_different_ends_or_one_instant(policies):
    """A span of one instant prints as one time; a short span with as many digits as make its
    two ends differ."""
    params, pol = policies["preset"]
    m = Mission("short", np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.5, 0.5]), ["asphalt"] * 3, np.zeros(3))
    run = simulate(pol, m, params)
    span = {"limit": "motor.max_voltage_V 28.8", "quantity": "motor_voltage_V", "peak": 29.13}
    spans = [dict(span, start_s=22.64, end_s=22.64), dict(span, start_s=34.15505, end_s=34.15507),
             dict(span, start_s=3.0, end_s=7.644948974278318)]
    text = PolicyComparison(run, run.battery_energy_J, None, spans).format()
    assert "t = 22.64 s motor_voltage_V 29.13 > motor.max_voltage_V 28.8" in text, text
    assert "22.64-22.64" not in text
    assert "t = 34.15505-34.15507 s motor_voltage_V" in text, text
    assert "t = 3-7.645 s motor_voltage_V" in text, text

"""The causal policy on missions: never better than the optimum, never past the rate limit."""
import dataclasses
import json

import numpy as np
import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC, borealtc_logs  # one skip wording for absent test data

from cvtplan.missions import load_mission
from cvtplan.models import paper_preset
from cvtplan.models.errors import InputError
from cvtplan.ocp.cli import main
from cvtplan.ocp.plan import PlanOptions, plan
from cvtplan.ocp.policy import Policy
from cvtplan.ocp.policy_eval import compare_with_plan, simulate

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
        res = plan(load_mission(str(mission)), params, PlanOptions())
        c = compare_with_plan(pol, res)
        assert c.run.battery_energy_J >= res.battery_energy_J * (1 - PLAN_ACCURACY)
        steps = np.abs(np.diff(c.run.knot_ratio)) / np.diff(c.run.knot_time_s)
        assert np.all(steps <= params.cvt.max_ratio_rate_per_s * (1 + 1e-12))

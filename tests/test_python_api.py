"""Issue 30 item 2: a Python interface as complete as the command line.

Every command is one call of ``cvtplan`` returning a result whose ``.to_json()`` is the JSON
document the command's ``--json`` writes.  Both ways, for every command: the CLI's output
file equals the call's ``.to_json()`` once the timing fields (build and solve times, wall
clocks, dates) are masked; everything else (energies, iterations, key order) must be equal.
The inputs are short (a 15-s mission, two 20-s synthetic logs) so that each test takes seconds.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import OUTSIDE_CWD
from shared_inputs import YARD_LOOP_ROUTE

import cvtplan
from cvtplan.cli.main import main

SHORT = "time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n"
ROUTE = YARD_LOOP_ROUTE.format(budget=90, terrain="grass")
CHECK = """[parameters]
motor = { max_current_A = 40.0 }
[[requirement]]
quantity = "top_speed_m_s"
robot = "cvt"
terrain = "asphalt"
min = 3.0
[[requirement]]
quantity = "mass_kg"
robot = "cvt"
max = 120.0
[[requirement]]
quantity = "saving_percent"
mission = "short.csv"
min = 5.0
"""
OPTIMIZE = """[parameters]
motor = { max_current_A = 60.0 }
[[mission]]
mission = "short.csv"
weight = 1.0
[objective]
kind = "energy"
"""
SWEEP = 'name = "tiny"\nmissions = ["short.csv"]\n[grid]\n"cvt.mass_kg" = [2.0, 3.8]\n'

#: Fields that measure time, not the result: masked before comparing.
TIMING = {"build_s", "solve_s", "wall_s", "run_s", "started_at", "finished_at", "sum_case_run_s",
          "step_solve_s", "median_step_solve_s", "timing"}


def masked(x):
    if isinstance(x, dict):
        return {k: "<time>" if k in TIMING else masked(v) for k, v in x.items()}
    if isinstance(x, list):
        return [masked(v) for v in x]
    return x


def same_document(cli_text: str, api_text: str) -> None:
    a, b = json.loads(cli_text), json.loads(api_text)
    assert masked(a) == masked(b)
    assert json.dumps(masked(a)) == json.dumps(masked(b))   # the same keys in the same order


@pytest.fixture
def inputs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "short.csv").write_text(SHORT)
    (tmp_path / "route.toml").write_text(ROUTE)
    return tmp_path


def cli_json(tmp_path, *argv, rc=0) -> str:
    out = tmp_path / f"cli-{len(list(tmp_path.glob('cli-*')))}.json"
    assert main([*argv, "-q", "--json", str(out)]) == rc
    return out.read_text()


def test_plan_both_ways_with_endurance_and_break_even(inputs):
    api = cvtplan.plan("short.csv", endurance=True, break_even=True)
    same_document(cli_json(inputs, "plan", "short.csv", "--endurance", "--break-even"), api.to_json())
    doc = json.loads(api.to_json())
    assert set(doc) >= {"endurance", "break_even"} and api.break_even is not None
    # the report is the plan: its attributes are the PlanResult's
    assert api.battery_energy_J == api.result.battery_energy_J == doc["cvt"]["battery_energy_J"]
    assert api.to_csv() == api.result.to_csv()


def test_plan_takes_a_name_a_path_or_a_mission_and_params_as_a_file_or_an_object(inputs):
    from cvtplan.parameters.params import to_toml
    p = cvtplan.paper_preset().with_values({"robot.base_mass_kg": 90.0})
    (inputs / "p.toml").write_text(to_toml(p))
    by_path = cvtplan.plan(inputs / "short.csv", "p.toml")
    by_object = cvtplan.plan(cvtplan.load_mission("short.csv"), p)
    assert masked(json.loads(by_path.to_json())) == masked(json.loads(by_object.to_json()))
    same_document(cli_json(inputs, "plan", "short.csv", "--params", "p.toml"), by_path.to_json())
    assert json.loads(by_path.to_json())["parameters"]["robot"]["base_mass_kg"] == 90.0
    with pytest.raises(cvtplan.InputError, match="time_budget_s: only for a route"):
        cvtplan.plan("short.csv", time_budget_s=100.0)


def test_plan_with_a_policy_both_ways(inputs):
    api = cvtplan.plan("short.csv", policy=True)
    same_document(cli_json(inputs, "plan", "short.csv", "--policy"), api.to_json())
    assert "policy" in json.loads(api.to_json()) and api.policy_text


def test_plan_with_a_calibrated_parameter_file_carries_the_saving_interval(inputs):
    from cvtplan.parameters.params import paper_preset, to_toml
    d = inputs / "cal"
    d.mkdir()
    params = paper_preset()
    (d / "calibrated.toml").write_text(to_toml(params))
    (d / "calibration.json").write_text(json.dumps({"parameters": params.to_dict(), "covariance": {
        "keys": ["terrain.asphalt.k_m_s2", "robot.base_mass_kg"], "matrix": [[1e-4, 0.0], [0.0, 4.0]]}}))
    api = cvtplan.plan("short.csv", d / "calibrated.toml")
    assert "saving_interval" in json.loads(api.to_json())
    same_document(cli_json(inputs, "plan", "short.csv", "--params", str(d / "calibrated.toml")), api.to_json())
    # without the file (a Parameters object) there is no interval
    assert "saving_interval" not in json.loads(cvtplan.plan("short.csv", params).to_json())


def test_a_route_is_a_mission_for_plan_both_ways(inputs):
    api = cvtplan.plan("route.toml", pareto=2)
    doc = json.loads(api.to_json())
    assert doc["mission"]["kind"] == "route" and "pareto" in doc and api.is_route
    same_document(cli_json(inputs, "plan", "route.toml", "--pareto", "2"), api.to_json())
    with pytest.raises(cvtplan.InputError, match="break_even: not for a route"):
        cvtplan.plan("route.toml", break_even=True)


def test_check_both_ways(inputs):
    (inputs / "check.toml").write_text(CHECK)
    api = cvtplan.check("check.toml")
    cli = cli_json(inputs, "check", "check.toml", rc=0 if api["all_pass"] else 3)
    same_document(cli, api.to_json())
    assert len(api["requirements"]) == 3


def test_sweep_both_ways(inputs):
    (inputs / "sweep.toml").write_text(SWEEP)
    api = cvtplan.sweep("sweep.toml", inputs / "api-out")
    assert main(["sweep", "sweep.toml", "-q", "--out", str(inputs / "cli-out")]) == 0
    same_document((inputs / "cli-out" / "sweep.json").read_text(), api.to_json())
    assert len(api.rows()) == 2


def test_optimize_both_ways(inputs):
    (inputs / "optimize.toml").write_text(OPTIMIZE)
    api = cvtplan.optimize("optimize.toml")
    same_document(cli_json(inputs, "optimize", "optimize.toml"), api.to_json())
    assert set(api.texts) == {"direct", "cvt"}


def test_mpc_and_preview_both_ways(inputs):
    api = cvtplan.mpc("short.csv", horizon_s=2.0, step_s=1.0)
    same_document(cli_json(inputs, "mpc", "short.csv", "--horizon-s", "2", "--step-s", "1"), api.to_json())
    pv = cvtplan.preview(["short.csv"], horizons_s=[2.0], step_s=1.0)
    same_document(cli_json(inputs, "preview", "short.csv", "--horizons", "2", "--step-s", "1"), pv.to_json())
    with pytest.raises(cvtplan.InputError, match="horizon_s: required"):
        cvtplan.mpc("short.csv")


def test_route_mpc_both_ways(inputs):
    api = cvtplan.mpc("route.toml", horizon_m=20.0)
    same_document(cli_json(inputs, "mpc", "route.toml", "--horizon-m", "20"), api.to_json())


def test_sensitivity_curves_design_both_ways(inputs):
    s = cvtplan.sensitivity("short.csv", names=None)
    same_document(cli_json(inputs, "sensitivity", "short.csv"), s.to_json())
    assert s["robot.base_mass_kg"] == json.loads(s.to_json())["sensitivities"]["robot.base_mass_kg"]
    c = cvtplan.curves(speeds_m_s=[0.5, 1.0, 2.0])
    same_document(cli_json(inputs, "curves", "--speeds", "0.5,1,2"), c.to_json())
    d = cvtplan.design()
    same_document(cli_json(inputs, "design"), d.to_json())
    assert d["cvt"].mass_kg == json.loads(d.to_json())["cvt"]["mass_kg"]


def test_policy_both_ways(inputs):
    forces = [-100.0 + 20.0 * k for k in range(16)]
    pol = cvtplan.policy(speeds=16, forces=forces)
    assert main(["policy", "short.csv", "-q", "--out", "pol", "--speeds", "16",
                 "--forces=" + ",".join(map(repr, forces))]) == 0
    same_document((inputs / "pol" / "policy.json").read_text(), pol.to_json())
    assert pol.shape == (16, 16)


def _logs(tmp_path) -> list[str]:
    names = []
    for k, a in enumerate((0.6, 0.8)):
        t = np.arange(0.0, 20.5, 0.5)
        v = np.where(t < 5, t / 5 * a, np.where(t < 15, a, np.maximum(0.0, a * (20 - t) / 5)))
        cur = 2.0 + 3.0 * v + 0.5 * np.sin(t)
        p = tmp_path / f"log{k}.csv"
        p.write_text("time_s,speed_m_s,terrain,current_A\n"
                     + "".join(f"{float(x)!r},{float(y)!r},asphalt,{float(c)!r}\n"
                             for x, y, c in zip(t, v, cur, strict=True)))
        names.append(p.name)
    return names


def test_calibrate_and_validate_both_ways(inputs):
    logs = _logs(inputs)
    cal = cvtplan.calibrate(logs, "terrain")
    same_document(cli_json(inputs, "calibrate", *logs, "--fit", "terrain", "--out", "cal"), cal.to_json())
    val = cvtplan.validate(logs, "cal/calibrated.toml")
    cli = cli_json(inputs, "validate", *logs, "--params", "cal/calibrated.toml", rc=0 if val.all_inside else 3)
    same_document(cli, val.to_json())


def test_import_cvtplan_stays_light_and_names_every_command():
    code = ("import sys, cvtplan; print(sorted(m for m in sys.modules if m.startswith('cvtplan')));"
            "print(all(callable(getattr(cvtplan, n)) for n in ('plan', 'mpc', 'preview', 'calibrate', 'validate',"
            " 'optimize', 'check', 'sweep', 'curves', 'design', 'sensitivity', 'policy', 'reproduce')))")
    r = subprocess.run([sys.executable, "-c", code], cwd=OUTSIDE_CWD, capture_output=True, text=True, check=True)
    first, second = r.stdout.splitlines()
    assert first == "['cvtplan', 'cvtplan._version']" and second == "True"

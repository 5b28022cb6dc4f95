"""Issue 19, item 6: the CVT saving with the calibration's parameter uncertainty.

A calibrated parameter file (calibrated.toml with its calibration.json beside it, here made
by hand: the parameters and a covariance of chosen keys) makes ``plan`` report the saving's
95 % interval and whether the verdict can flip inside it.  Checked against central finite
differences that the test computes with its own plans, and at the two extremes (a tiny and
a huge variance).
"""
from __future__ import annotations

import json
import math

import pytest

from cvtplan.cli.main import main
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import paper_preset, to_toml

MISSION = "time_s,speed_m_s\n0,0\n5,0.8\n40,0.8\n45,0\n50,0\n55,1.2\n80,1.2\n85,0\n"
KEYS = ["terrain.asphalt.k_m_s2", "robot.base_mass_kg"]


def calibrated_dir(tmp_path, cov, keys=KEYS):
    params = paper_preset()
    d = tmp_path / "cal"
    d.mkdir()
    (d / "calibrated.toml").write_text(to_toml(params))
    (d / "calibration.json").write_text(json.dumps({"parameters": params.to_dict(),
                                                     "covariance": {"keys": keys, "matrix": cov}}))
    (tmp_path / "m.csv").write_text(MISSION)
    return d


def planned(tmp_path, d, capsys):
    js = tmp_path / "p.json"
    assert main(["plan", str(tmp_path / "m.csv"), "--params", str(d / "calibrated.toml"), "--json", str(js)]) == 0
    return json.loads(js.read_text()), capsys.readouterr().out


def test_the_interval_is_the_linearised_covariance_of_the_saving(tmp_path, capsys):
    var_k, var_m, cov_km = 0.05 ** 2, 4.0 ** 2, 0.5 * 0.05 * 4.0
    d = calibrated_dir(tmp_path, [[var_k, cov_km], [cov_km, var_m]])
    doc, out = planned(tmp_path, d, capsys)
    iv = doc["saving_interval"]
    s0 = doc["saving_percent"] if "saving_percent" in doc else iv["saving_percent"]
    # the test's own gradient: central differences, each a plan on the same mesh
    from cvtplan.missions import load_mission
    base = plan(load_mission(tmp_path / "m.csv"), paper_preset())
    fixed = PlanOptions(tol=None, max_interval_s=math.inf)
    grad = []
    for key, var in zip(KEYS, (var_k, var_m), strict=True):
        h = math.sqrt(var)
        v = paper_preset().value(key)
        up = plan(base.mission, paper_preset().with_values({key: v + h}), fixed).saving_percent
        down = plan(base.mission, paper_preset().with_values({key: v - h}), fixed).saving_percent
        grad.append((up - down) / (2 * h))
    g0, g1 = grad
    half = 1.959964 * math.sqrt(g0 * g0 * var_k + 2 * g0 * g1 * cov_km + g1 * g1 * var_m)
    lo, hi = iv["interval_percent"]
    assert s0 == pytest.approx(base.saving_percent, abs=1e-9)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.05), (iv, half)
    assert lo < s0 < hi and iv["keys"] == KEYS and iv["verdict_can_flip"] is False
    assert "CVT saving with the calibration's uncertainty" in out and "the verdict holds" in out
    # stdout says which uncertainty it is: this hand-made file has no prediction intervals
    assert "from the parameter covariance;" in out and "no run-to-run part" in out


def test_a_huge_variance_says_the_verdict_can_flip(tmp_path, capsys):
    d = calibrated_dir(tmp_path, [[30.0 ** 2]], keys=["cvt.mass_kg"])   # 3.8 kg +- 30 kg per CVT
    doc, out = planned(tmp_path, d, capsys)
    lo, hi = doc["saving_interval"]["interval_percent"]
    assert lo < 0 < hi and doc["saving_interval"]["verdict_can_flip"] is True
    assert "the verdict can flip inside it" in out


def test_terrain_keys_of_terrains_the_mission_never_crosses_are_left_out(tmp_path, capsys):
    d = calibrated_dir(tmp_path, [[0.01, 0.0], [0.0, 0.01]], keys=["terrain.snow.k_m_s2", "terrain.asphalt.k_m_s2"])
    doc, _ = planned(tmp_path, d, capsys)
    assert doc["saving_interval"]["keys"] == ["terrain.asphalt.k_m_s2"]
    assert doc["saving_interval"]["left_out"] == ["terrain.snow.k_m_s2"]


def test_an_edited_calibrated_file_gets_no_interval_and_a_note(tmp_path, capsys):
    d = calibrated_dir(tmp_path, [[0.01, 0.0], [0.0, 1.0]])
    (d / "calibrated.toml").write_text(to_toml(paper_preset().with_values({"battery.count": 9})))
    doc, out = planned(tmp_path, d, capsys)
    assert "saving_interval" not in doc
    assert "is for other parameters" in out


def test_optimize_carries_the_interval_into_the_fair_saving(tmp_path, capsys):
    """The fair saving's interval, by the envelope theorem at the optimised designs, against
    the test's own central differences: each optimised robot (optimized-*.toml) re-planned
    with the key moved both ways; one mission of weight 1, so the objective (mean battery
    power) is the energy over the duration and the saving is (E_direct - E_cvt) / E_direct."""
    import shutil

    from cvtplan.missions import load_mission
    from cvtplan.parameters.params import load

    var = 0.05 ** 2
    d = calibrated_dir(tmp_path, [[var]], keys=["terrain.asphalt.k_m_s2"])
    shutil.copy(tmp_path / "m.csv", d / "m.csv")
    (d / "opt.toml").write_text('params = "calibrated.toml"\n[[mission]]\nmission = "m.csv"\n'
                                '[design.direct]\n"fixed_gear.ratio" = {min = 15, max = 45}\n')
    assert main(["optimize", str(d / "opt.toml"), "--out", str(tmp_path / "design"), "-q"]) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "design" / "design.json").read_text())
    iv = doc["saving_interval"]
    assert iv["keys"] == ["terrain.asphalt.k_m_s2"] and "with the calibration's uncertainty" in out
    m = load_mission(tmp_path / "m.csv")
    h = math.sqrt(var)
    # each robot's mesh held (as the code does: the refinement's own steps are as large as
    # one standard error's effect), from a plan of its optimised design
    mesh = {robot: plan(m, load(tmp_path / "design" / f"optimized-{robot}.toml")).mission
            for robot in ("direct", "cvt")}
    fixed = PlanOptions(tol=None, max_interval_s=math.inf)

    def saving(step):
        e = {}
        for robot in ("direct", "cvt"):
            p = load(tmp_path / "design" / f"optimized-{robot}.toml")
            p = p.with_values({"terrain.asphalt.k_m_s2": p.value("terrain.asphalt.k_m_s2") + step})
            r = plan(mesh[robot], p, fixed)
            e[robot] = r.direct.evaluation.battery_energy_J if robot == "direct" else r.cvt.battery_energy_J
        return 100.0 * (e["direct"] - e["cvt"]) / e["direct"]

    g = (saving(h) - saving(-h)) / (2 * h)
    lo, hi = iv["interval_percent"]
    assert (hi - lo) / 2 == pytest.approx(1.959964 * abs(g) * h, rel=0.05), (iv, g)
    assert lo <= doc["saving_percent"] <= hi


# ------------------------------------------------------------------------------ issue 29: files checked whole
def _doc(keys=KEYS, matrix=None, **extra):
    params = paper_preset()
    return {"parameters": params.to_dict(), "covariance": {"keys": keys, "matrix": matrix}, **extra}


BIG = 10 ** 400
MALFORMED = {
    "a string": ("covariance", "oops"),
    "a list": ("covariance", [[1.0]]),
    "a dict matrix": ("matrix", {"a": 1}),
    "ragged rows": ("matrix", [[0.01, 0.0], [0.0]]),
    "a 400-digit integer": ("matrix", [[BIG, 0.0], [0.0, 1.0]]),
    "a non-numeric entry": ("matrix", [["x", 0.0], [0.0, 1.0]]),
    "an unknown key": ("keys", ["terrain.asphalt.k_m_s2", "robot.bogus_kg"]),
    "a non-numeric key": ("keys", ["terrain.asphalt.k_m_s2", "robot.turning"]),
    "not positive semi-definite": ("matrix", [[0.01, 1.0], [1.0, 1.0]]),
    "1e4 everywhere (a standard error of 100 for k in [0, 100])": ("matrix", [[1e4, 1e4], [1e4, 1e4]]),
    "1e300": ("matrix", [[1e300, 0.0], [0.0, 1e300]]),
    "asymmetric": ("matrix", [[0.01, 0.02], [0.0, 1.0]]),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_covariance_is_refused_before_the_plan_naming_the_file(tmp_path, capsys, monkeypatch, case):
    where, value = MALFORMED[case]
    doc = _doc(matrix=[[0.01, 0.0], [0.0, 1.0]])
    if where == "covariance":
        doc["covariance"] = value
    else:
        doc["covariance"][where] = value
    d = calibrated_dir(tmp_path, [[0.01, 0.0], [0.0, 1.0]])
    (d / "calibration.json").write_text(json.dumps(doc))
    import cvtplan.cli.plan_command as PC

    def no_plan(*_a, **_k):
        raise AssertionError("the plan started before calibration.json was checked")
    monkeypatch.setattr(PC, "plan", no_plan)
    code = main(["plan", str(tmp_path / "m.csv"), "--params", str(d / "calibrated.toml")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and str(d / "calibration.json") in err and "Traceback" not in err, err


@pytest.mark.parametrize("text, where", [('{"parameters": {"preset": "paper"}, "covariance": {"keys": [', "1:"),
                                         ('{"covariance": {"keys": ["robot.base_mass_kg"], "matrix": [[NaN]]}}', "1:")])
def test_a_truncated_or_nan_calibration_json_says_so_with_line_and_column(tmp_path, capsys, text, where):
    d = calibrated_dir(tmp_path, [[0.01, 0.0], [0.0, 1.0]])
    (d / "calibration.json").write_text(text)
    code = main(["plan", str(tmp_path / "m.csv"), "--params", str(d / "calibrated.toml")])
    err = capsys.readouterr().err
    assert code == 2 and f"{d / 'calibration.json'}:{where}" in err, err
    assert "truncated" in err or "NaN is not a JSON number" in err
    assert "other parameters" not in err


def test_validate_refuses_a_400_digit_integer_naming_its_place(tmp_path):
    from cvtplan.parameters.params import paper_preset as pp
    d = tmp_path / "cal"
    d.mkdir()
    (d / "calibrated.toml").write_text(to_toml(pp()))
    doc = {"parameters": pp().to_dict(), "prediction_interval": {"asphalt": {"relative": [-0.1, BIG], "logs": 3}}}
    (d / "calibration.json").write_text(json.dumps(doc))
    (tmp_path / "m.csv").write_text("time_s,speed_m_s,current_A\n0,0,1\n1,0.5,2\n2,0.5,2\n3,0.5,2\n4,0.5,2\n"
                                    "5,0.5,2\n6,0.5,2\n7,0.5,2\n8,0.5,2\n9,0,1\n10,0,1\n")
    import subprocess
    import sys
    from pathlib import Path
    exe = Path(sys.executable).with_name("cvtplan")
    r = subprocess.run([str(exe), "validate", str(tmp_path / "m.csv"), "--params", str(d / "calibrated.toml")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "prediction_interval.asphalt.relative[1]" in r.stderr and "401 digits" in r.stderr, r.stderr


def test_a_perturbed_plan_that_cannot_drive_gives_an_unknown_end_not_an_exit_2(tmp_path, capsys):
    """A mass standard error so large (40 t on the paper robot) that the plan at +1 standard
    error cannot be driven: the mission is drivable, so plan exits 0, and the interval says which
    end is unknown and why."""
    d = calibrated_dir(tmp_path, [[40000.0 ** 2]], keys=["robot.base_mass_kg"])
    js = tmp_path / "p.json"
    assert main(["plan", str(tmp_path / "m.csv"), "--params", str(d / "calibrated.toml"), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    iv = json.loads(js.read_text())["saving_interval"]
    assert None in iv["interval_percent"] and iv["unknown"], iv
    assert "unknown" in out and "robot.base_mass_kg +1 standard error" in out, out
    if iv["interval_percent"][0] is None:
        assert "the CVT robot cannot drive the mission" in iv["unknown"][0] or "plan failed" in iv["unknown"][0]


def test_the_run_to_run_part_widens_the_interval_and_stdout_names_it(tmp_path, capsys):
    """With the terrain's prediction interval in calibration.json the verdict's interval has a
    run-to-run part: the terrain resistance scaled to the interval's two ends and re-planned;
    the text names both sources."""
    d = calibrated_dir(tmp_path, [[1e-6, 0.0], [0.0, 1e-6]])
    doc = json.loads((d / "calibration.json").read_text())
    doc["prediction_interval"] = {"asphalt": {"relative": [-0.3, 0.4], "logs": 5}}
    (d / "calibration.json").write_text(json.dumps(doc))
    doc2, out = planned(tmp_path, d, capsys)
    iv = doc2["saving_interval"]
    rr = iv["run_to_run"]
    assert rr["terrain"] == "asphalt" and rr["log_interval"] == pytest.approx([math.log(0.7), math.log(1.4)])
    lo, hi = iv["interval_percent"]
    s = iv["saving_percent"]
    # the parameter part is negligible here: the ends are the re-planned run-to-run ends
    assert hi - lo == pytest.approx(max(rr["saving_percent"]) - min(rr["saving_percent"]), rel=0.05, abs=1e-3)
    assert lo <= s <= hi and "asphalt's run-to-run prediction interval" in out


def test_the_verdict_with_an_unknown_end():
    from cvtplan.ocp.studies.uncertainty import SavingInterval

    def flip(s, lo, hi):
        return SavingInterval(s, (lo, hi), (), (), ()).verdict_can_flip
    assert flip(-10, None, -5) is False           # the CVT loses whatever the lower end
    assert flip(-1, None, 2) is True              # -1 < 0 < 2 is inside already
    assert flip(3, None, 5) is None               # the unknown lower end decides
    assert flip(4, 2, None) is False and flip(1, -2, None) is True and flip(-1, -2, None) is None
    assert flip(1, None, None) is None and flip(1, -1, 2) is True and flip(1, 0.5, 2) is False


def test_optimize_refuses_a_malformed_calibration_before_it_optimises(tmp_path, capsys, monkeypatch):
    d = calibrated_dir(tmp_path, [[0.01, 0.0], [0.0]])     # ragged
    (d / "m.csv").write_text(MISSION)
    (d / "opt.toml").write_text('params = "calibrated.toml"\n[[mission]]\nmission = "m.csv"\n'
                                '[design.direct]\n"fixed_gear.ratio" = {min = 15, max = 45}\n')
    import cvtplan.ocp.studies.optimize as O

    def no_work(*_a, **_k):
        raise AssertionError("optimised before calibration.json was checked")
    monkeypatch.setattr(O, "optimize_robot", no_work)
    code = main(["optimize", str(d / "opt.toml"), "--out", str(tmp_path / "design"), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and str(d / "calibration.json") in err and "covariance.matrix" in err, err
    assert not (tmp_path / "design").exists()

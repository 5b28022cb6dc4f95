"""`cvtplan plan` as a user runs it: outputs, the JSON contract, and every failure path."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import BOREALTC, borealtc_logs, needs_borealtc

from cvtplan.cli.main import main


def write_csv(path: Path, t, v, terrain=None):
    lines = ["time_s,speed_m_s" + (",terrain" if terrain else "")]
    for i, (a, b) in enumerate(zip(t, v, strict=True)):
        lines.append(f"{float(a)!r},{float(b)!r}" + (f",{terrain[i]}" if terrain else ""))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def small_mission(tmp_path):
    t = np.arange(0.0, 121.0)
    v = np.interp(t, [0, 10, 60, 70, 120], [0, 1.2, 1.2, 0.2, 0.2])
    return write_csv(tmp_path / "m.csv", t, v)


def test_plan_writes_outputs_and_contract(tmp_path, small_mission, capsys):
    out = tmp_path / "out"
    js = tmp_path / "plan.json"
    rc = main(["plan", str(small_mission), "--out", str(out), "--json", str(js), "--quiet", "--endurance"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "battery energy [J]" in printed and "battery energy [Wh]" in printed and "Verdict" in printed
    for name in ("plan.json", "schedule.csv", "plan.png"):
        assert (out / name).stat().st_size > 100
    data = json.loads(js.read_text())
    assert data == json.loads((out / "plan.json").read_text())
    for key in ("parameters", "mission", "cvt", "direct", "saving_percent", "quasi_static_bound_J", "solver"):
        assert key in data
    assert set(data["mission"]) >= {"name", "duration_s", "distance_m"}
    assert data["mission"]["duration_s"] == 120.0
    # distance by the trapezoid rule on the piecewise-linear profile, by hand:
    # 0-10 s ramp to 1.2 (6 m) + 50 s at 1.2 (60 m) + 10 s ramp to 0.2 (7 m) + 50 s at 0.2 (10 m)
    assert data["mission"]["distance_m"] == pytest.approx(83.0)
    for conf in ("cvt", "direct"):
        c = data[conf]
        assert set(c) >= {"battery_energy_J", "electrical_energy_J", "feasible", "mass_kg", "motor",
                          "fixed_gear_ratio"}
        assert set(c["motor"]) >= {"motor_constant_Nm_per_A", "no_load_current_A", "armature_resistance_ohm",
                                   "no_load_speed_rad_s", "max_voltage_V"}
    assert data["direct"]["infeasible_intervals_s"] == []
    assert data["cvt"]["mass_kg"] == pytest.approx(data["direct"]["mass_kg"] + 2 * 3.8)
    assert set(data["solver"]) >= {"status", "iterations", "build_s", "solve_s", "variables"}
    assert data["solver"]["status"] == "Solve_Succeeded"
    assert data["parameters"]["cvt"]["ratio_min"] == 0.57
    e_c, e_d = data["cvt"]["battery_energy_J"], data["direct"]["battery_energy_J"]
    assert data["saving_percent"] == pytest.approx(100 * (e_d - e_c) / e_d)
    assert data["quasi_static_bound_J"] <= e_c * (1 + 5e-4)
    # endurance: a full pack (8 x 28.8 V x 7.2 Ah x 3600 s/h) over the mission's energy
    e_nom = 8 * 28.8 * 7.2 * 3600
    assert data["endurance"]["cvt"]["repetitions"] == pytest.approx(e_nom / e_c)
    rows = (out / "schedule.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert header[:3] == ["time_s", "speed_m_s", "cvt_cvt_ratio"]
    last = dict(zip(header, (float(x) for x in rows[-1].split(",")), strict=True))
    # the schedule's running energy ends at plan.json's totals
    assert last["cvt_battery_energy_J"] == pytest.approx(e_c, rel=1e-12)
    assert last["direct_battery_energy_J"] == pytest.approx(e_d, rel=1e-12)
    # the parameter echo loads back as the same parameter set
    from cvtplan.parameters.params import from_dict, paper_preset
    assert from_dict(data["parameters"]) == paper_preset()


def test_mission_at_rest_has_no_saving_and_no_crash(tmp_path, capsys):
    m = tmp_path / "rest.csv"
    m.write_text("time_s,speed_m_s\n0,0\n100,0\n")
    js = tmp_path / "p.json"
    assert main(["plan", str(m), "--json", str(js), "--quiet"]) == 0
    data = json.loads(js.read_text())
    assert data["saving_percent"] is None and "never moves" in data["saving_note"]
    assert data["cvt"]["battery_energy_J"] == 0.0 and data["direct"]["battery_energy_J"] == 0.0
    assert "no comparison" in capsys.readouterr().out


def test_plan_builtin_mission_runs(tmp_path):
    assert main(["plan", "constant-0.16", "--json", str(tmp_path / "p.json"), "--quiet"]) == 0
    data = json.loads((tmp_path / "p.json").read_text())
    # at 0.16 m/s the CVT robot saves energy (Fig. 2: it is far more efficient there)
    assert data["saving_percent"] > 10


def expect_error(capsys, argv, *fragments, tmp_path=None):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, err
    if tmp_path is not None:
        assert not (tmp_path / "out").exists()
    return err


def test_infeasible_mission_exit_2(tmp_path, capsys):
    t = np.arange(0.0, 61.0)
    v = np.where((t >= 20) & (t <= 30), 7.0, 0.5)
    m = write_csv(tmp_path / "fast.csv", t, v)
    expect_error(capsys, ["plan", str(m), "--out", str(tmp_path / "out"), "--quiet"],
                 "t = 19-31 s", "7 m/s asked", "best reachable", "max_voltage_V", tmp_path=tmp_path)


def test_iteration_cap_exit_2(tmp_path, small_mission, capsys):
    expect_error(capsys, ["plan", str(small_mission), "--max-iter", "1", "--out", str(tmp_path / "out"), "--quiet"],
                 "iteration cap (1)", "--max-iter", tmp_path=tmp_path)


def test_nan_in_mission_exit_2(tmp_path, capsys):
    m = tmp_path / "nan.csv"
    m.write_text("time_s,speed_m_s\n0,0.5\n1,nan\n2,0.5\n")
    expect_error(capsys, ["plan", str(m), "--out", str(tmp_path / "out"), "--quiet"], "nan.csv", "3",
                 tmp_path=tmp_path)


def test_one_sample_mission_exit_2(tmp_path, capsys):
    m = tmp_path / "one.csv"
    m.write_text("time_s,speed_m_s\n0,0.5\n")
    expect_error(capsys, ["plan", str(m), "--out", str(tmp_path / "out"), "--quiet"], "one.csv",
                 tmp_path=tmp_path)


def test_bad_params_exit_2(tmp_path, small_mission, capsys):
    p = tmp_path / "p.toml"
    p.write_text("[cvt]\nratio_mni = 0.5\n")
    expect_error(capsys, ["plan", str(small_mission), "--params", str(p), "--out", str(tmp_path / "out"),
                          "--quiet"], "ratio_mni", "ratio_min", tmp_path=tmp_path)


def test_unknown_mission_name_exit_2(tmp_path, capsys):
    expect_error(capsys, ["plan", "eod-papr", "--quiet"], "eod-paper")


def test_rate_limit_from_params_is_respected(tmp_path, small_mission):
    p = tmp_path / "p.toml"
    p.write_text("[cvt]\nmax_ratio_rate_per_s = 0.02\n[motor]\nrotor_inertia_kg_m2 = 1e-4\n")
    out = tmp_path / "out"
    assert main(["plan", str(small_mission), "--params", str(p), "--out", str(out), "--quiet"]) == 0
    rows = (out / "schedule.csv").read_text().splitlines()
    cols = rows[0].split(",")
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    t, r = data[:, cols.index("time_s")], data[:, cols.index("cvt_cvt_ratio")]
    assert np.max(np.abs(np.diff(r) / np.diff(t))) <= 0.02 * (1 + 1e-6)
    js = json.loads((out / "plan.json").read_text())
    assert js["parameters"]["cvt"]["max_ratio_rate_per_s"] == 0.02
    assert math.isclose(js["cvt"]["motor"]["rotor_inertia_kg_m2"], 1e-4)


@needs_borealtc
@pytest.mark.slow
@pytest.mark.parametrize("log", [p.name for p in borealtc_logs()])
def test_every_borealtc_log_imports_and_plans(tmp_path, log, capsys):
    src = BOREALTC / log
    mission = tmp_path / "m.csv"
    assert main(["mission", "import", str(src), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--terrain", "asphalt", "--out", str(mission)]) == 0
    js = tmp_path / "p.json"
    assert main(["plan", str(mission), "--json", str(js), "--quiet"]) == 0
    data = json.loads(js.read_text())
    assert data["solver"]["status"] == "Solve_Succeeded"
    # The distance the robot covers, straight from the log: |mean of the two sides| integrated.
    raw = np.genfromtxt(src, delimiter=",", names=True)
    distance_m = np.trapezoid(np.abs((raw["velL"] + raw["velR"]) / 2), raw["time"])
    if distance_m > 1.0:
        assert data["cvt"]["battery_energy_J"] > 0 and data["direct"]["battery_energy_J"] > 0
    else:
        # Pure turning on the spot (ice-pro_04, sandy_loam-pro_02, snow-pro_02) with the paper's
        # robot, which has no turning load (robot.turning = false): nothing moves, nothing is
        # drawn, and the importer says how to plan the turning.
        assert data["cvt"]["battery_energy_J"] == 0 and data["direct"]["battery_energy_J"] == 0
        assert "its energy is planned with the turning rate kept" in capsys.readouterr().out


@needs_borealtc
@pytest.mark.parametrize("log", ["sandy_loam-pro_02.csv", "snow-pro_02.csv", "ice-pro_04.csv"])
def test_pure_turning_on_the_spot_costs_energy_with_the_turning_model(tmp_path, log):
    """The skid-steer turning load (robot.turning = true, examples/husky.toml) on a log kept
    with its turning rate: both robots draw the turning power m c_t |omega| through the
    drive, so the energy is at least that power's integral (a lossless drive's)."""
    from conftest import CHECKOUT

    from cvtplan.parameters.params import load

    src = BOREALTC / log
    mission = tmp_path / "m.csv"
    terrain = log.split("-")[0]
    assert main(["mission", "import", str(src), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--track-width-m", "0.555", "--terrain", terrain, "--out", str(mission), "-q"]) == 0
    husky = CHECKOUT / "examples" / "husky.toml"
    js = tmp_path / "p.json"
    assert main(["plan", str(mission), "--params", str(husky), "--json", str(js), "--quiet"]) == 0
    data = json.loads(js.read_text())
    params = load(husky)
    c_t = params.terrain(terrain).turning_m2_s2
    raw = np.genfromtxt(src, delimiter=",", names=True)
    yaw = (raw["velR"] - raw["velL"]) / 0.555
    mass = data["direct"]["mass_kg"]
    turning_J = np.trapezoid(mass * c_t * np.abs(yaw), raw["time"])
    assert turning_J > 100.0
    for robot in ("cvt", "direct"):
        e = data[robot]["battery_energy_J"]
        assert e is not None and e > 0.9 * turning_J, (robot, e, turning_J)


@needs_borealtc
@pytest.mark.slow
def test_borealtc_terrain_labels_are_planned_through_the_mapping(tmp_path):
    """mixed-pro_00 carries a terrain column: import it by its labels, not --terrain."""
    src = BOREALTC / "mixed-pro_00.csv"
    mission = tmp_path / "m.csv"
    assert main(["mission", "import", str(src), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--terrain-col", "terrain", "--out", str(mission)]) == 0
    terrains = {line.split(",")[2] for line in mission.read_text().splitlines()[1:]}
    from cvtplan.models.terrain import known_terrain_names
    assert len(terrains) > 1 and terrains <= set(known_terrain_names())
    js = tmp_path / "p.json"
    assert main(["plan", str(mission), "--json", str(js), "--quiet"]) == 0
    assert json.loads(js.read_text())["solver"]["status"] == "Solve_Succeeded"


@pytest.mark.parametrize("bad", ["dir", "file-as-dir"])
def test_bad_json_path_rejected_before_any_work(tmp_path, small_mission, capsys, bad):
    """A --json that cannot be written stops the command before planning: no --out files."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    target = tmp_path / "adir" if bad == "dir" else tmp_path / "afile" / "p.json"
    expect_error(capsys, ["plan", str(small_mission), "--out", str(tmp_path / "out"), "--json", str(target),
                          "--quiet"], "--json", tmp_path=tmp_path)


def test_out_naming_a_file_is_rejected(tmp_path, small_mission, capsys):
    (tmp_path / "afile").write_text("x")
    err = expect_error(capsys, ["plan", str(small_mission), "--out", str(tmp_path / "afile"), "--quiet"], "--out")
    assert "not a folder" in err


@pytest.mark.parametrize("step", ["5e-324", "1e-300", "1e-7"])
def test_tiny_time_step_is_a_clean_input_error(tmp_path, capfd, step):
    """Below the 1e-6 s minimum step: exit 2, one line naming file:line:column, no numpy or
    CasADi warning text."""
    m = tmp_path / "tiny.csv"
    m.write_text(f"time_s,speed_m_s\n0,0\n{step},1\n10,1\n")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc = main(["plan", str(m), "--out", str(tmp_path / "out"), "--quiet"])
    out, err = capfd.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1, err
    assert f"tiny.csv:3:1: value '{step}' in column time_s: must be at least 1e-06 s" in err
    assert not (tmp_path / "out").exists()


def test_plan_profile_names_the_array_index():
    from cvtplan.messages.errors import InputError
    from cvtplan.ocp.plan import plan_profile
    with pytest.raises(InputError, match=r"time_s\[1\] = 1e-300: must be at least 1e-06 s"):
        plan_profile([0.0, 1e-300, 10.0], [0.0, 1.0, 1.0])

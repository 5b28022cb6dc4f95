"""cvt.efficiency_model: "paper" (eq. 5, today's numbers), "constant" and "table" (CSV).

Independent references: main's plan energies on eod-paper (hard-coded from commit 1241b07,
before the models existed), a hand-written chain minimised by scipy, a brute-force ratio
grid, and the identity constant == flat table.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cvtplan.cli.main import main
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.plan import plan_profile
from cvtplan.ocp.studies.sensitivity import sensitivities
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters.params import CvtParams, from_dict, load, paper_preset, table3_preset, to_toml

T = np.arange(0.0, 121.0)
V = np.clip(0.8 + 0.7 * np.sin(2 * np.pi * T / 60), 0.0, None)


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def table_file(tmp_path, rows, name="eta.csv", header="ratio,efficiency"):
    p = tmp_path / name
    p.write_text(header + "\n" + "".join(f"{r}\n" for r in rows), encoding="utf-8")
    return p


def with_cvt(params, **kw):
    return params.replace(cvt=CvtParams(**{**params.cvt.__dict__, **kw}))


# ------------------------------------------------------------------ "paper": today's numbers
#: ``cvtplan plan eod-paper --json`` on main at commit 1241b07 (before efficiency models).
MAIN_EOD_PAPER = {"cvt": 214545.86081376695, "direct": 305942.6746697067, "bound": 214529.3660835092}


def test_paper_model_reproduces_main_on_eod_paper(tmp_path, capsys):
    js = tmp_path / "plan.json"
    # on the mission's own mesh (--tol 0): these are the figures of main before mesh refinement
    rc, _, err = run(["plan", "eod-paper", "-q", "--tol", "0", "--json", str(js)], capsys)
    assert rc == 0, err
    doc = json.loads(js.read_text())
    assert doc["parameters"]["cvt"]["efficiency_model"] == "paper"
    # main's figures were the collocation quadrature; plan now reports the dense check's integral
    # of the same schedule (ocp.verification.verify): the quadrature of the planned schedules is compared
    from cvtplan.missions import load_mission
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan
    res = plan(load_mission("eod-paper"), paper_preset(), PlanOptions(tol=None))
    # 1e-9: the sizing loop's maximum-efficiency speed is now a golden-section search (was
    # scipy's bounded Brent), the same maximiser within 1e-9 rad/s (models.sizing)
    assert res.direct_check.collocation_energy_J == pytest.approx(MAIN_EOD_PAPER["direct"], rel=1e-9)
    assert doc["cvt"]["battery_energy_J"] == pytest.approx(res.cvt_check.energy_J, rel=1e-12)
    # the CVT's NLP now solves without the limit rows at tau = 0+ where no limit is near there
    # (ocp.plan): another iteration path to the same optimum, within the solver's tolerance
    assert res.cvt_check.collocation_energy_J == pytest.approx(MAIN_EOD_PAPER["cvt"], rel=1e-6)
    assert doc["quasi_static_bound_J"] == pytest.approx(MAIN_EOD_PAPER["bound"], rel=1e-9)


# ------------------------------------------------------------------ constant == flat table
@pytest.mark.parametrize("eta", [1.0, 0.9])
def test_constant_and_flat_table_give_identical_plans(tmp_path, eta):
    csv = table_file(tmp_path, [f"{r},{eta}" for r in (0.5, 0.9, 1.3, 1.7, 2.1)])
    const = with_cvt(paper_preset(), efficiency_model="constant", efficiency=eta)
    table = with_cvt(paper_preset(), efficiency_model="table", efficiency_table=str(csv))
    a, b = plan_profile(T, V, params=const), plan_profile(T, V, params=table)
    assert b.cvt.battery_energy_J == pytest.approx(a.cvt.battery_energy_J, rel=1e-9)
    assert b.cvt.electrical_energy_J == pytest.approx(a.cvt.electrical_energy_J, rel=1e-9)
    assert b.bound.battery_energy_J == pytest.approx(a.bound.battery_energy_J, rel=1e-9)
    assert b.direct_battery_energy_J == a.direct_battery_energy_J  # direct drive has no CVT


def test_constant_model_differs_from_paper_where_it_should():
    """Efficiency 1 beats eq. (5) (<= 0.93) everywhere; 0.5 loses to it."""
    e_paper = plan_profile(T, V).cvt.battery_energy_J
    e_one = plan_profile(T, V, params=with_cvt(paper_preset(), efficiency_model="constant",
                                               efficiency=1.0)).cvt.battery_energy_J
    e_half = plan_profile(T, V, params=with_cvt(paper_preset(), efficiency_model="constant",
                                                efficiency=0.5)).cvt.battery_energy_J
    assert e_one < e_paper < e_half


# ------------------------------------------------------------------ constant: hand computation
def _hand_battery_power_W(params, mass_kg, speed, ratio, eta_cvt):
    """The chain written out by hand for Table III's motor and gear (steady, level asphalt)."""
    K, I0, Ra, w0 = 0.039, 1.04, 0.17, 714.0
    GRF, r, n = 27.0, params.robot.wheel_radius_m, params.robot.motor_count
    ter = TERRAINS["asphalt"]
    force = mass_kg * (ter.k_m_s2 * speed + ter.b_m2_s3) / speed + 0.01268 * mass_kg * speed ** 1.06
    eta = (0.93 - 0.06 * math.log(GRF)) * eta_cvt
    omega = speed * ratio * GRF / r
    torque = force * r / (n * ratio * GRF * eta)
    Rh = K * w0 / I0
    current = torque / K + K * omega / Rh
    volt = K * omega + Ra * current
    return n * volt * current, volt


@pytest.mark.parametrize("eta_cvt", [0.9, 0.75])
def test_constant_model_against_hand_chain_on_constant_speed(eta_cvt):
    params = with_cvt(table3_preset(), efficiency_model="constant", efficiency=eta_cvt)
    speed, duration = 1.3, 60.0
    t = np.linspace(0.0, duration, 31)
    res = plan_profile(t, np.full(t.size, speed), params=params)
    mass = res.configs["cvt"].mass_kg
    best = minimize_scalar(lambda g: _hand_battery_power_W(params, mass, speed, g, eta_cvt)[0],
                           bounds=(params.cvt.ratio_min, params.cvt.ratio_max), method="bounded",
                           options={"xatol": 1e-12})
    p_bat, volt = _hand_battery_power_W(params, mass, speed, best.x, eta_cvt)
    assert volt < params.motor.max_voltage_V  # the voltage limit does not bind here
    b = params.battery
    pr = b.count * b.voltage_V * b.capacity_Ah / b.rating_time_h
    expected_J = duration * pr * (p_bat / pr) ** b.peukert_exponent
    assert res.cvt.battery_energy_J == pytest.approx(expected_J, rel=1e-7)
    op = QS.steady_state(res.configs["cvt"], TERRAINS["asphalt"], np.array([speed]))
    assert op["battery_power_W"][0] == pytest.approx(p_bat, rel=1e-10)
    assert op["cvt_ratio"][0] == pytest.approx(best.x, rel=1e-5)


# ------------------------------------------------------------------ table: smooth, brute force
def test_table_spline_interpolates_and_is_smooth_for_floats_arrays_and_symbols(tmp_path):
    import casadi as ca

    rows = [(0.5, 0.80), (0.8, 0.88), (1.1, 0.92), (1.5, 0.90), (2.1, 0.84)]
    csv = table_file(tmp_path, [f"{r},{e}" for r, e in rows])
    cvt = CvtParams(efficiency_model="table", efficiency_table=str(csv))
    tab = cvt.table
    for r, e in rows:  # passes through the rows
        assert tab(r) == pytest.approx(e, abs=1e-12)
    x = np.linspace(0.57, 2.0, 7)
    sym = ca.SX.sym("r")
    f = ca.Function("f", [sym], [tab(sym), ca.jacobian(tab(sym), sym)])
    assert np.allclose(tab(x), [float(f(xi)[0]) for xi in x], rtol=0, atol=1e-15)
    # continuous first derivative across a knot (cubic B-spline)
    d_left, d_right = float(f(1.1 - 1e-7)[1]), float(f(1.1 + 1e-7)[1])
    assert d_left == pytest.approx(d_right, abs=1e-4)


def test_table_quasi_static_optimum_against_brute_force_grid(tmp_path):
    rows = [(0.5, 0.70), (0.8, 0.80), (1.1, 0.93), (1.5, 0.78), (2.1, 0.72)]
    csv = table_file(tmp_path, [f"{r},{e}" for r, e in rows])
    params = with_cvt(table3_preset(), efficiency_model="table", efficiency_table=str(csv))
    from cvtplan.models import powertrain as PT
    from cvtplan.models.design import resolve

    cfg = resolve(params)["cvt"]
    speeds = np.array([0.3, 0.8, 1.4, 2.0])
    op = QS.steady_state(cfg, TERRAINS["asphalt"], speeds)
    grid = np.exp(np.linspace(np.log(0.57), np.log(2.0), 20001))
    for v, p_qs in zip(speeds, op["battery_power_W"], strict=True):
        g = PT.operating_point(cfg, TERRAINS["asphalt"], np.full(grid.size, v), grid)
        ok = g["motor_voltage_V"] <= cfg.motor.max_voltage_V
        p_grid = np.min(np.where(ok, g["battery_power_W"], np.inf))
        assert p_qs <= p_grid * (1 + 1e-12)
        assert p_qs == pytest.approx(p_grid, rel=1e-6)


# ------------------------------------------------------------------ parameter files
def test_table_path_is_relative_to_the_parameter_file_and_the_echo_reads_back(tmp_path, monkeypatch):
    sub = tmp_path / "robot"
    sub.mkdir()
    table_file(sub, [f"{r},0.9" for r in (0.5, 1.0, 1.5, 2.5)])
    toml = sub / "p.toml"
    toml.write_text('[cvt]\nefficiency_model = "table"\nefficiency_table = "eta.csv"\n')
    monkeypatch.chdir(tmp_path)  # elsewhere than the parameter file
    params = load(toml)
    assert params.cvt.efficiency_table == str((sub / "eta.csv").absolute())
    assert from_dict(json.loads(json.dumps(params.to_dict()))) == params
    again = tmp_path / "again.toml"
    again.write_text(to_toml(params))
    assert load(again) == params


def _table_error(tmp_path, capsys, rows, header="ratio,efficiency", extra=""):
    csv = table_file(tmp_path, rows, header=header)
    toml = tmp_path / "p.toml"
    toml.write_text(f'[cvt]\nefficiency_model = "table"\nefficiency_table = "eta.csv"\n{extra}')
    rc, out, err = run(["plan", "eod-paper", "-q", "--params", str(toml)], capsys)
    assert rc == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    return err, csv


@pytest.mark.parametrize("rows, where, words", [
    (["0.5,0.9", "1.0,0.9", "0.9,0.9", "2.5,0.9"], "4:1", "strictly increasing"),   # not monotonic
    (["0.5,0.9", "1.0,0.9", "1.0,0.9", "2.5,0.9"], "4:1", "strictly increasing"),   # repeated ratio
    (["0.5,0.9", "1.0,1.2", "1.5,0.9", "2.5,0.9"], "3:5", ">= 0.01 and <= 1"),          # efficiency > 1
    (["0.5,0.9", "1.0,0", "1.5,0.9", "2.5,0.9"], "3:5", ">= 0.01 and <= 1"),            # efficiency 0
    (["0.5,0.9", "1.0,-0.3", "1.5,0.9", "2.5,0.9"], "3:5", ">= 0.01 and <= 1"),         # negative
    (["0.6,0.9", "1.0,0.9", "1.5,0.9", "2.5,0.9"], "2:1", "cvt.ratio_min"),          # starts above 0.57
    (["0.5,0.9", "1.0,0.9", "1.5,0.9", "1.9,0.9"], "5:1", "cvt.ratio_max"),          # ends below 2
    (["0.5,0.9", "1.0,abc", "1.5,0.9", "2.5,0.9"], "3:5", "must be a finite number"),  # bad number
    (["0.5,0.9", "x1,0.9", "1.5,0.9", "2.5,0.9"], "3:1", "must be a finite number"),
    (["0.5,0.9", "1.0,nan", "1.5,0.9", "2.5,0.9"], "3:5", "must be a finite number"),
    (["0.5,0.9", "1.0", "1.5,0.9", "2.5,0.9"], "3:1", "expected 2"),
    (["0.5,0.9", "2.5,0.9"], "3:1", "at least 4"),
])
def test_table_errors_exit_2_with_file_line_column(tmp_path, capsys, rows, where, words):
    err, csv = _table_error(tmp_path, capsys, rows)
    assert f"{csv.absolute()}:{where}:" in err and words in err


def test_table_bad_header_and_missing_table(tmp_path, capsys):
    err, csv = _table_error(tmp_path, capsys, ["0.5,0.9"] * 4, header="ratio,eta")
    assert f"{csv.absolute()}:1:1:" in err and "ratio,efficiency" in err
    toml = tmp_path / "q.toml"
    toml.write_text('[cvt]\nefficiency_model = "table"\n')
    rc, _, err = run(["plan", "eod-paper", "-q", "--params", str(toml)], capsys)
    assert rc == 2 and "cvt.efficiency_table" in err and "q.toml" in err
    toml.write_text('[cvt]\nefficiency_model = "table"\nefficiency_table = "nowhere.csv"\n')
    rc, _, err = run(["plan", "eod-paper", "-q", "--params", str(toml)], capsys)
    assert rc == 2 and "nowhere.csv" in err and "not found" in err


@pytest.mark.parametrize("text, key", [
    ('efficiency_model = "belt"', "cvt.efficiency_model"),
    ("efficiency = 1.2", "cvt.efficiency"),
    ("efficiency = 0", "cvt.efficiency"),
    ('efficiency = "high"', "cvt.efficiency"),
])
def test_bad_model_keys_exit_2_naming_the_key(tmp_path, capsys, text, key):
    toml = tmp_path / "p.toml"
    toml.write_text(f"[cvt]\n{text}\n")
    rc, _, err = run(["plan", "eod-paper", "-q", "--params", str(toml)], capsys)
    assert rc == 2 and key in err and "Traceback" not in err


# ------------------------------------------------------------------ sensitivity
@pytest.mark.parametrize("eta", [0.9, 1.0])
def test_sensitivity_to_constant_efficiency_against_re_solved_plans(eta):
    params = with_cvt(paper_preset(), efficiency_model="constant", efficiency=eta)
    res = plan_profile(T, V, params=params)
    (s,) = sensitivities(res, names=["cvt.efficiency"])
    h = 1e-3
    hi = min(eta + h, 1.0)
    e_hi = plan_profile(T, V, params=params.with_values({"cvt.efficiency": hi})).battery_energy_J
    e_lo = plan_profile(T, V, params=params.with_values({"cvt.efficiency": eta - h})).battery_energy_J
    fd = (e_hi - e_lo) / (hi - (eta - h))
    assert fd < 0
    assert s.derivative_J_per_unit == pytest.approx(fd, rel=1e-2)


def test_sensitivity_skips_the_model_choice_and_the_table_with_reasons():
    from cvtplan.ocp.studies.sensitivity import SKIPPED, parameter_names

    assert "cvt.efficiency" in parameter_names(paper_preset())
    assert "not a number" in SKIPPED["cvt.efficiency_model"]
    assert "not a number" in SKIPPED["cvt.efficiency_table"]


# ------------------------------------------------------------------ 2-D table: ratio x input torque
RATIOS_2D = (0.5, 0.9, 1.3, 1.7, 2.1)
TORQUES_2D = (0.0, 0.2, 0.5, 1.0, 3.0)


def _table_2d(tmp_path, eta, name="eta2.csv"):
    rows = [f"{r},{t},{eta(r, t)}" for r in RATIOS_2D for t in TORQUES_2D]
    return table_file(tmp_path, rows, name=name, header="ratio,input_torque_Nm,efficiency")


def test_2d_table_flat_in_torque_equals_the_1d_table(tmp_path):
    def eta(r, t):
        return 0.95 - 0.05 * (math.log(r)) ** 2
    one = table_file(tmp_path, [f"{r},{eta(r, 0)}" for r in RATIOS_2D])
    two = _table_2d(tmp_path, eta)
    a = plan_profile(T, V, params=with_cvt(paper_preset(), efficiency_model="table", efficiency_table=str(one)))
    b = plan_profile(T, V, params=with_cvt(paper_preset(), efficiency_model="table", efficiency_table=str(two)))
    assert b.cvt.battery_energy_J == pytest.approx(a.cvt.battery_energy_J, rel=1e-9)


def test_2d_table_quasi_static_optimum_against_brute_force_grid(tmp_path):
    from cvtplan.models import powertrain as PT
    from cvtplan.models.design import resolve

    def eta(r, t):  # a CVT that is poor at light load
        return 0.93 - 0.04 * abs(math.log(r)) - 0.25 * math.exp(-3.0 * t)
    csv = _table_2d(tmp_path, eta)
    params = with_cvt(table3_preset(), efficiency_model="table", efficiency_table=str(csv))
    cfg = resolve(params)["cvt"]
    tab = cfg.cvt.table
    for r in RATIOS_2D:  # passes through the grid
        for t in TORQUES_2D:
            assert tab(r, t) == pytest.approx(eta(r, t), abs=1e-12)
    assert tab(1.3, 10.0) == pytest.approx(eta(1.3, 3.0), abs=1e-12)  # held at the last torque
    speeds = np.array([0.3, 0.8, 1.4, 2.0])
    op = QS.steady_state(cfg, TERRAINS["asphalt"], speeds)
    grid = np.exp(np.linspace(np.log(0.57), np.log(2.0), 20001))
    for v, p_qs in zip(speeds, op["battery_power_W"], strict=True):
        g = PT.operating_point(cfg, TERRAINS["asphalt"], np.full(grid.size, v), grid)
        ok = g["motor_voltage_V"] <= cfg.motor.max_voltage_V
        p_grid = np.min(np.where(ok, g["battery_power_W"], np.inf))
        assert p_qs <= p_grid * (1 + 1e-12) and p_qs == pytest.approx(p_grid, rel=1e-6)
    # and the plan stays above its quasi-static bound, close to it on this smooth profile
    res = plan_profile(T, V, params=params)
    assert res.cvt.battery_energy_J >= res.bound.battery_energy_J * (1 - 1e-6)


@pytest.mark.parametrize("rows, where, words", [
    (["0.5,0,0.9", "0.5,0.5,0.9", "0.5,0.3,0.9"], "4:5", "strictly increasing"),
    (["0.5,-1,0.9"], "2:5", ">= 0"),
    ([f"{r},{t},0.9" for r in RATIOS_2D for t in TORQUES_2D if (r, t) != (1.3, 1.0)], "", "a full grid"),
    ([f"{r},{t},0.9" for r in RATIOS_2D for t in TORQUES_2D[:3]], "2:1", "at least 4"),
])
def test_2d_table_errors_exit_2_with_file_line_column(tmp_path, capsys, rows, where, words):
    err, csv = _table_error(tmp_path, capsys, rows, header="ratio,input_torque_Nm,efficiency")
    assert f"{csv.absolute()}:{where}" in err and words in err


def test_table_paths_in_sweep_and_check_files_are_relative_to_those_files(tmp_path, monkeypatch):
    """Inline [params]/[parameters] and grid values resolve a table against the config's
    folder, and a table named in a params file against that file's folder."""
    from cvtplan.ocp.studies.check import load_config as load_check
    from cvtplan.ocp.studies.sweep_config import load_sweep

    cfgdir, robotdir = tmp_path / "cfg", tmp_path / "robot"
    cfgdir.mkdir()
    robotdir.mkdir()
    table_file(cfgdir, [f"{r},0.9" for r in (0.5, 1.0, 1.5, 2.5)])
    table_file(cfgdir, [f"{r},0.8" for r in (0.5, 1.0, 1.5, 2.5)], name="eta8.csv")
    table_file(robotdir, [f"{r},0.7" for r in (0.5, 1.0, 1.5, 2.5)])
    monkeypatch.chdir(tmp_path)  # elsewhere than either file
    (cfgdir / "sweep.toml").write_text(
        'missions = ["constant-0.16"]\n[params.cvt]\nefficiency_model = "table"\nefficiency_table = "eta.csv"\n'
        '[grid]\n"cvt.efficiency_table" = ["eta.csv", "eta8.csv"]\n')
    sw = load_sweep(cfgdir / "sweep.toml")
    assert sw.base_params.cvt.efficiency_table == str((cfgdir / "eta.csv").absolute())
    assert [c.params.cvt.efficiency_table for c in sw.cases] == [str((cfgdir / n).absolute())
                                                                 for n in ("eta.csv", "eta8.csv")]
    (robotdir / "p.toml").write_text('[cvt]\nefficiency_model = "table"\nefficiency_table = "eta.csv"\n')
    req = '[[requirement]]\nquantity = "top_speed_m_s"\nmin = 1.0\n'
    (cfgdir / "c1.toml").write_text('params = "../robot/p.toml"\n[parameters.robot]\nbase_mass_kg = 90.0\n' + req)
    (cfgdir / "c2.toml").write_text('[parameters.cvt]\nefficiency_model = "table"\nefficiency_table = "eta.csv"\n'
                                    + req)
    assert Path(load_check(cfgdir / "c1.toml").params.cvt.efficiency_table).resolve() == (robotdir / "eta.csv").resolve()
    assert load_check(cfgdir / "c2.toml").params.cvt.efficiency_table == str((cfgdir / "eta.csv").absolute())

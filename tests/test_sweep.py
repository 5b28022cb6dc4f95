"""`cvtplan sweep`: results against independent plans, resume, workers, failures, config errors."""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cvtplan import ocp
from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.ocp.studies import sweep as S
from cvtplan.parameters.params import paper_preset

REPO = Path(__file__).resolve().parents[1]

CONFIG = """\
name = "test-sweep"
out = "out"
missions = ["m.csv"]

[grid]
"cvt.mass_kg" = [2.0, 3.8]
robot.base_mass_kg = [80.0, 100.0]

[options]
degree = 2
"""
#: The grid's cases in run order: the first grid key varies slowest.
GRID = [(2.0, 80.0), (2.0, 100.0), (3.8, 80.0), (3.8, 100.0)]


def write_mission(path: Path) -> Path:
    """90 s at 1 s: a ramp to 1.2 m/s, a cruise, a slow-down to a crawl."""
    t = np.arange(0.0, 91.0)
    v = np.interp(t, [0, 10, 40, 50, 90], [0, 1.2, 1.2, 0.2, 0.2])
    path.write_text("time_s,speed_m_s\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, v, strict=True)))
    return path


def make_project(folder: Path, config: str = CONFIG) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_mission(folder / "m.csv")
    (folder / "sweep.toml").write_text(config)
    return folder / "sweep.toml"


def lines_of(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()]


def rows_of(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def energies(rec: dict) -> tuple:
    p = rec["plan"]
    return p["cvt"]["battery_energy_J"], p["direct"]["battery_energy_J"], p["saving_percent"]


class Counter:
    """A progress callback that remembers which cases were run."""

    def __init__(self):
        self.ids, self.calls = [], []

    def __call__(self, rec, done, total):
        self.ids.append(rec["id"])
        self.calls.append((done, total))


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The 2x2 sweep run once in this process: (config path, SweepResult, progress calls)."""
    cfg = make_project(tmp_path_factory.mktemp("serial"))
    counter = Counter()
    result = S.run_sweep(cfg, progress=counter)
    return cfg, result, counter


# ---- results -----------------------------------------------------------------------------

CONSTANT_SPEED_M_S, CONSTANT_DURATION_S = 0.8, 60.0


def steady_state_energy_J(params, kind: str) -> float:
    """The battery energy of ``kind`` ("cvt" or "direct") at a constant 0.8 m/s on flat asphalt
    for 60 s, in closed form: the quasi-static battery power P (the best ratio for the CVT,
    the fixed gear for direct drive) through Peukert's rate form, E = T P_R (P / P_R)^n,
    P_R = count V C / R.  At constant speed, starting in motion and with no rate limit, the
    optimal schedule holds the steady-state optimum, so no collocation is involved here."""
    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import TERRAINS
    from cvtplan.ocp.verification.quasi_static import steady_state

    cfg = resolve(params)[kind]
    p_w = float(steady_state(cfg, TERRAINS["asphalt"], np.array([CONSTANT_SPEED_M_S]))["battery_power_W"][0])
    b = params.battery
    p_rated = b.count * b.voltage_V * b.capacity_Ah / b.rating_time_h
    return CONSTANT_DURATION_S * p_rated * (p_w / p_rated) ** b.peukert_exponent


@pytest.fixture(scope="module")
def constant(tmp_path_factory):
    """The 2x2 grid on a constant-speed mission: (config path, SweepResult)."""
    folder = tmp_path_factory.mktemp("constant")
    cfg = make_project(folder, CONFIG.replace('"m.csv"', '"c.csv"'))
    t = np.arange(0.0, CONSTANT_DURATION_S + 1.0)
    (folder / "c.csv").write_text("time_s,speed_m_s\n" + "".join(f"{float(a)!r},{CONSTANT_SPEED_M_S!r}\n" for a in t))
    return cfg, S.run_sweep(cfg)


@pytest.mark.parametrize("i", range(len(GRID)))
def test_each_case_matches_the_steady_state_closed_form(constant, i):
    """Each case's energies against the closed form above (an independent route: quasi-static
    operating point and Peukert's law, no OCP), so a sweep that passed the wrong parameters to
    a case, or mixed up two cases' results, fails; the summary row says the same."""
    cfg, result = constant
    rec = {r["id"]: r for r in lines_of(cfg.parent / "out" / "results.jsonl")}[result.sweep.cases[i].id]
    mass, base = GRID[i]
    assert rec["values"] == {"cvt.mass_kg": mass, "robot.base_mass_kg": base}
    assert rec["status"] == "ok" and rec["error"] is None
    params = paper_preset().with_values({"cvt.mass_kg": mass, "robot.base_mass_kg": base})
    assert rec["parameters"] == json.loads(json.dumps(S.clean(params.to_dict())))
    cvt_J, direct_J = steady_state_energy_J(params, "cvt"), steady_state_energy_J(params, "direct")
    got_cvt, got_direct, saving = energies(rec)
    assert got_direct == pytest.approx(direct_J, rel=1e-6)
    assert got_cvt == pytest.approx(cvt_J, rel=1e-5)
    assert saving == pytest.approx(100.0 * (1.0 - got_cvt / got_direct), rel=1e-9)
    assert rec["plan"]["solver"]["degree"] == 2
    # the summary row says the same, in config order
    rows = rows_of(cfg.parent / "out" / "summary.csv")
    row = rows[i]
    assert (row["case_id"], row["mission"], row["status"]) == (rec["id"], "c.csv", "ok")
    assert (float(row["cvt.mass_kg"]), float(row["robot.base_mass_kg"])) == (mass, base)
    assert float(row["cvt_battery_energy_J"]) == got_cvt
    assert float(row["direct_battery_energy_J"]) == got_direct
    assert float(row["saving_percent"]) == saving
    assert row["direct_feasible"] == "true" and row["error"] == ""
    assert row["solver_status"] == "Solve_Succeeded" and int(row["iterations"]) == rec["solver"]["iterations"]


def test_heavier_cases_cost_more(constant):
    """A relation between the cases: more mass, more energy, for both drives."""
    _, result = constant
    e = {tuple(r["values"].values()): energies(r) for r in result.records}
    for mass in (2.0, 3.8):
        assert e[(mass, 100.0)][0] > e[(mass, 80.0)][0] and e[(mass, 100.0)][1] > e[(mass, 80.0)][1]
    for base in (80.0, 100.0):
        assert e[(3.8, base)][0] > e[(2.0, base)][0]  # the CVT's own mass


def test_outputs_and_counts(serial):
    cfg, result, counter = serial
    out = cfg.parent / "out"
    assert result.counts == {"total": 4, "ok": 4, "failed": 0, "error": 0, "pending": 0, "ran": 4, "resumed": 0}
    assert counter.calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert len(lines_of(out / "results.jsonl")) == 4
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert header == ["case_id", "mission", "cvt.mass_kg", "robot.base_mass_kg", "status",
                      "cvt_battery_energy_J", "direct_battery_energy_J", "saving_percent", "direct_feasible",
                      "cvt_mass_kg", "direct_mass_kg", "solver_status", "iterations", "solve_s", "run_s", "error"]
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["name"] == "test-sweep" and meta["complete"] is True
    assert meta["counts"]["ok"] == 4 and meta["failed_cases"] == []
    assert meta["grid"] == {"cvt.mass_kg": [2.0, 3.8], "robot.base_mass_kg": [80.0, 100.0]}
    assert meta["options"] == {"scheme": "radau", "degree": 2, "refine": 1, "max_iter": 3000, "max_interval_s": 2.0,
                               "tol": 1e-4}
    assert meta["config"]["missions"] == ["m.csv"]
    assert [c["id"] for c in meta["cases"]] == [c.id for c in result.sweep.cases]
    assert meta["timing"]["wall_s"] >= meta["timing"]["sum_case_run_s"] > 0
    assert (out / "saving.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the mass the CVTs add is what the case set: two CVTs of cvt.mass_kg each
    for rec, (mass, _) in zip(result.records, GRID, strict=True):
        assert rec["plan"]["cvt"]["mass_kg"] - rec["plan"]["direct"]["mass_kg"] == pytest.approx(2 * mass)


def test_case_ids_are_stable_and_mean_the_whole_case(tmp_path):
    cfg = make_project(tmp_path)
    ids = [c.id for c in S.load_sweep(cfg).cases]
    assert ids == [c.id for c in S.load_sweep(cfg).cases] and len(set(ids)) == 4
    assert all(re.fullmatch(r"[0-9a-f]{16}", i) for i in ids)
    # integers are coerced as the TOML reader does; reordering values keeps each case's id
    other = CONFIG.replace("[2.0, 3.8]", "[3.8, 2]").replace("[80.0, 100.0]", "[100, 80.0]")
    assert {c.id for c in S.load_sweep(make_project(tmp_path / "b", other)).cases} == set(ids)
    # a changed base parameter or planner option makes every case a new one
    changed = CONFIG.replace('out = "out"', 'out = "out"\nparams = {battery = {count = 6}}')
    assert not {c.id for c in S.load_sweep(make_project(tmp_path / "c", changed)).cases} & set(ids)
    changed = CONFIG.replace("degree = 2", "degree = 3")
    assert not {c.id for c in S.load_sweep(make_project(tmp_path / "d", changed)).cases} & set(ids)


# ---- resume ------------------------------------------------------------------------------

def test_resume_skips_finished_cases(serial, tmp_path):
    cfg, result, _ = serial
    shutil.copytree(cfg.parent, tmp_path / "p")
    before = (tmp_path / "p" / "out" / "results.jsonl").read_bytes()
    counter = Counter()
    again = S.run_sweep(tmp_path / "p" / "sweep.toml", resume=True, progress=counter)
    assert counter.ids == [] and again.ran == 0 and again.resumed == 4
    assert (tmp_path / "p" / "out" / "results.jsonl").read_bytes() == before
    assert [energies(r) for r in again.records] == [energies(r) for r in result.records]


def test_resume_reruns_a_truncated_line_and_internal_errors(serial, tmp_path):
    cfg, result, _ = serial
    shutil.copytree(cfg.parent, tmp_path / "p")
    path = tmp_path / "p" / "out" / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    first = json.loads(lines[0])
    first["status"] = "error"  # an internal failure is run again; a finished case is not
    path.write_text(json.dumps(first) + "\n" + lines[1] + lines[2][: len(lines[2]) // 2])
    counter = Counter()
    again = S.run_sweep(tmp_path / "p" / "sweep.toml", resume=True, progress=counter)
    ids = [json.loads(x)["id"] for x in lines]
    assert sorted(counter.ids) == sorted([ids[0], ids[2], ids[3]])
    assert again.resumed == 1 and again.counts["ok"] == 4
    recs = lines_of(path)  # every line parses: the cut line is gone, not glued to the next
    assert len(recs) == 4 + 1 and {r["id"] for r in recs} == set(ids)
    assert [energies(r) for r in again.records] == [energies(r) for r in result.records]
    meta = json.loads((tmp_path / "p" / "out" / "sweep.json").read_text())
    assert meta["resume"]["partial_line_cut"] is True


def test_existing_results_need_resume(serial, tmp_path, capsys):
    cfg, _, _ = serial
    shutil.copytree(cfg.parent, tmp_path / "p")
    before = {p.name: p.read_bytes() for p in (tmp_path / "p" / "out").iterdir()}
    assert main(["sweep", str(tmp_path / "p" / "sweep.toml"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "results.jsonl exists" in err and "--resume" in err and "\n" not in err
    assert {p.name: p.read_bytes() for p in (tmp_path / "p" / "out").iterdir()} == before


# ---- parallel ----------------------------------------------------------------------------

def test_two_workers_give_the_same_results(serial, tmp_path):
    cfg, result, _ = serial
    counter = Counter()
    par = S.run_sweep(cfg, tmp_path / "par", workers=2, progress=counter)
    assert sorted(counter.ids) == sorted(c.id for c in result.sweep.cases)
    assert [r["id"] for r in par.records] == [r["id"] for r in result.records]
    np.testing.assert_allclose([energies(r) for r in par.records], [energies(r) for r in result.records],
                               rtol=1e-9, atol=0)
    pids = {r["pid"] for r in par.records}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2  # spawned worker processes did the work
    assert (tmp_path / "par" / "summary.csv").read_text().splitlines()[1:] != []


def test_a_plain_script_runs_a_parallel_sweep_without_a_main_guard(tmp_path):
    """The README's ``cvtplan.run_sweep("sweep.toml", "out", workers=2)`` as the whole of a
    script: the spawned workers must not run the script (and so the sweep) again."""
    cfg = make_project(tmp_path / "proj", CONFIG.replace("[2.0, 3.8]", "[3.8]"))
    script = tmp_path / "run.py"
    script.write_text("import cvtplan\n"
                      f"res = cvtplan.run_sweep({str(cfg)!r}, {str(tmp_path / 'out')!r}, workers=2)\n"
                      "print('ROWS', len(res.rows()))\n")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split()[-1] == "2" and "ROWS" in r.stdout
    assert len(lines_of(tmp_path / "out" / "results.jsonl")) == 2


@pytest.mark.slow
def test_dask_scheduler_gives_the_same_results(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg, result, _ = serial
    # a real scheduler with two worker processes (each its own interpreter, one thread)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, protocol="tcp",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cluster:
        worker_pids = set(distributed.Client(cluster).run(os.getpid).values())
        res = S.run_sweep(cfg, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert len(worker_pids) == 2 and os.getpid() not in worker_pids
    assert res.counts["ok"] == 4 and {r["pid"] for r in res.records} <= worker_pids
    assert [r["id"] for r in res.records] == [r["id"] for r in result.records]
    np.testing.assert_allclose([energies(r) for r in res.records], [energies(r) for r in result.records],
                               rtol=1e-9, atol=0)


def test_scheduler_without_dask_says_what_to_install(tmp_path, capsys, monkeypatch):
    cfg = make_project(tmp_path)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert main(["sweep", str(cfg), "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    err = capsys.readouterr().err.strip()
    assert 'pip install "dask[distributed]"' in err and "\n" not in err
    assert not (tmp_path / "out").exists()


# ---- failures ----------------------------------------------------------------------------

def test_an_infeasible_case_is_recorded_and_the_rest_run(tmp_path, capsys):
    cfg = make_project(tmp_path, CONFIG.replace('"cvt.mass_kg" = [2.0, 3.8]\nrobot.base_mass_kg = [80.0, 100.0]',
                                                '"motor.max_voltage_V" = [28.8, 3.0]'))
    assert main(["sweep", str(cfg)]) == 0
    cap = capsys.readouterr()
    progress = [x for x in cap.err.splitlines() if x.startswith("[")]
    assert len(progress) == 2
    assert re.fullmatch(r"\[1/2\] m\.csv motor\.max_voltage_V=28\.8: saving -?\d+\.\d % \(\d+\.\d s\)", progress[0])
    assert progress[1].startswith("[2/2] m.csv motor.max_voltage_V=3.0: FAILED InfeasibleError: ")
    assert "2 cases: 1 ok, 1 failed" in cap.out and "Failed cases:" in cap.out
    ok, bad = lines_of(tmp_path / "out" / "results.jsonl")
    assert ok["status"] == "ok" and bad["status"] == "failed" and bad["plan"] is None
    assert bad["error_type"] == "InfeasibleError" and "max_voltage_V" in bad["error"]
    rows = rows_of(tmp_path / "out" / "summary.csv")
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert rows[1]["saving_percent"] == "" and "cannot drive" in rows[1]["error"]
    meta = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert meta["counts"]["failed"] == 1 and meta["failed_cases"][0]["id"] == bad["id"]


def test_a_solver_that_does_not_converge_is_recorded(tmp_path):
    cfg = make_project(tmp_path, CONFIG.replace("degree = 2", "degree = 2\nmax_iter = 1"))
    res = S.run_sweep(cfg)
    assert res.counts["failed"] == 4 and res.counts["ok"] == 0
    rec = res.records[0]
    assert rec["error_type"] == "SolverFailure" and "iteration cap" in rec["error"]
    assert rec["solver"] == {"status": "Maximum_Iterations_Exceeded", "iterations": 1,
                             "solve_s": rec["solver"]["solve_s"]}
    row = rows_of(tmp_path / "out" / "summary.csv")[0]
    assert row["solver_status"] == "Maximum_Iterations_Exceeded" and row["status"] == "failed"
    assert not (tmp_path / "out" / "saving.png").exists()  # no saving to draw


def test_an_internal_error_is_exit_1_and_resume_reruns_it(tmp_path, capsys, monkeypatch):
    cfg = make_project(tmp_path)
    real = ocp.plan.plan

    def broken(mission, params, options):
        if params.cvt.mass_kg == 3.8 and params.robot.base_mass_kg == 80.0:
            raise ZeroDivisionError("a bug")
        return real(mission, params, options)

    monkeypatch.setattr(ocp.plan, "plan", broken)
    assert main(["sweep", str(cfg), "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "3 ok, 0 failed, 1 internal errors" in out and "error: ZeroDivisionError: a bug" in out
    recs = lines_of(tmp_path / "out" / "results.jsonl")
    err = [r for r in recs if r["status"] == "error"]
    assert len(recs) == 4 and len(err) == 1 and "ZeroDivisionError: a bug" in err[0]["traceback"]
    monkeypatch.setattr(ocp.plan, "plan", real)
    counter = Counter()
    again = S.run_sweep(cfg, resume=True, progress=counter)
    assert counter.ids == [err[0]["id"]] and again.counts["ok"] == 4


# ---- the config --------------------------------------------------------------------------

BAD_CONFIGS = {
    "unknown top-level key": ('gird = {}\nmissions = ["m.csv"]', ["'gird'", "did you mean 'grid'"]),
    "unknown parameter": ('missions = ["m.csv"]\n[grid]\n"cvt.mass" = [1.0]', ["cvt.mass", "cvt.mass_kg"]),
    "unknown dotted parameter": ('missions = ["m.csv"]\n[grid]\nrobot.base_mas_kg = [1.0]',
                                 ["robot.base_mas_kg", "robot.base_mass_kg"]),
    "unknown section": ('missions = ["m.csv"]\n[grid]\n"cvtt.mass_kg" = [1.0]', ["cvtt.mass_kg", "cvt.mass_kg"]),
    "bad grid value": ('missions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = [2.0, -1.0]',
                       ["value 2 of 2", "cvt.mass_kg = -1.0", ">= 0"]),
    "string for a number": ('missions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = ["heavy"]',
                            ["cvt.mass_kg", "must be a number"]),
    "grid value not a list": ('missions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = 2.0', ["cvt.mass_kg", "list"]),
    "empty grid list": ('missions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = []', ["cvt.mass_kg", "non-empty"]),
    "duplicate grid value": ('missions = ["m.csv"]\n[grid]\n"battery.count" = [4, 4.0]',
                             ["battery.count", "twice"]),
    "bad combination": ('missions = ["m.csv"]\n[grid]\n"cvt.ratio_min" = [0.5, 1.5]\n"cvt.ratio_max" = [1.0, 2.0]',
                        ["combination", "cvt.ratio_min = 1.5", "cvt.ratio_max = 1.0"]),
    "partial motor constants": ('missions = ["m.csv"]\n[grid]\n"motor.motor_constant_Nm_per_A" = [0.04]',
                                ["motor_constant_Nm_per_A", "give all four"]),
    "no missions": ('[grid]\n"cvt.mass_kg" = [2.0]', ["missions", "missing"]),
    "unknown built-in mission": ('missions = ["eod-papr"]', ["eod-papr", "did you mean 'eod-paper'"]),
    "missing mission file": ('missions = ["nope.csv"]', ["nope.csv", "not found"]),
    "mission listed twice": ('missions = ["m.csv", "m.csv"]', ["m.csv", "twice"]),
    "unknown option": ('missions = ["m.csv"]\n[options]\ndegre = 3', ["options.degre", "degree"]),
    "bad degree": ('missions = ["m.csv"]\n[options]\ndegree = 12', ["degree", "1 to 9"]),
    "bad scheme": ('missions = ["m.csv"]\n[options]\nscheme = "euler"', ["euler", "radau"]),
    "missing params file": ('params = "robot.toml"\nmissions = ["m.csv"]', ["robot.toml", "not found"]),
    "bad inline params": ('missions = ["m.csv"]\n[params.cvt]\nmass_kgs = 1.0', ["[params]", "mass_kgs"]),
    "unknown case key": ('missions = ["m.csv"]\n[[case]]\nmisson = "m.csv"', ["[[case]] 1", "misson", "mission"]),
    "bad case value": ('missions = ["m.csv"]\n[[case]]\n"battery.count" = 0', ["[[case]] 1", "battery.count"]),
    "not TOML": ('missions = ["m.csv"\n', ["not valid TOML"]),
}


@pytest.mark.parametrize("name", BAD_CONFIGS)
def test_config_errors_exit_2_and_write_nothing(tmp_path, capsys, name):
    text, fragments = BAD_CONFIGS[name]
    cfg = make_project(tmp_path, 'out = "out"\n' + text + "\n")
    assert main(["sweep", str(cfg)]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert err.startswith("cvtplan sweep: error: ") and "\n" not in err, err
    assert str(cfg) in err, err
    for f in fragments:
        assert f in err, (f, err)
    assert cap.out == "" and not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, fragment", [(["--workers", "0"], "--workers 0"),
                                            (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
                                             "--workers and --scheduler")])
def test_run_option_errors(tmp_path, capsys, argv, fragment):
    cfg = make_project(tmp_path)
    assert main(["sweep", str(cfg), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_explicit_cases_besides_the_grid(tmp_path):
    cfg = make_project(tmp_path, """\
missions = ["m.csv"]
params = { cvt = { max_ratio_rate_per_s = 0.05 } }
[grid]
"cvt.mass_kg" = [2.0, 3.8]
[[case]]                     # the reference: the base parameter set itself
mission = "constant-0.16"
[[case]]                     # the same as a grid case: run once
"cvt.mass_kg" = 2.0
[[case]]
cvt.mass_kg = 0.0
robot.base_mass_kg = 60.0
""")
    sw = S.load_sweep(cfg)
    assert sw.out_dir == tmp_path / "sweep-out" and sw.name == "sweep"
    assert [(c.mission, c.values, c.origin) for c in sw.cases] == [
        ("m.csv", {"cvt.mass_kg": 2.0}, "grid"), ("m.csv", {"cvt.mass_kg": 3.8}, "grid"),
        ("constant-0.16", {}, "case 1"),
        ("m.csv", {"cvt.mass_kg": 0.0, "robot.base_mass_kg": 60.0}, "case 3")]
    assert sw.varied == ("cvt.mass_kg", "robot.base_mass_kg")
    assert all(c.params.cvt.max_ratio_rate_per_s == 0.05 for c in sw.cases)
    assert list(sw.missions) == ["m.csv", "constant-0.16"]


def test_a_dict_config_without_an_output_folder_is_an_error(tmp_path):
    write_mission(tmp_path / "m.csv")
    sw = S.load_sweep({"missions": ["m.csv"]}, base_dir=tmp_path)
    assert [c.values for c in sw.cases] == [{}]  # no grid, no case: the base set on each mission
    with pytest.raises(InputError, match="no output folder"):
        S.run_sweep(sw)


def test_the_example_config_is_valid():
    sw = S.load_sweep(REPO / "examples" / "sweep.toml")
    assert len(sw.cases) == 2 * 3 * 3 + 1 and sw.out_dir == REPO / "examples" / "sweep-out"

"""Solver paths and reuse: same energies on every path, one NLP build per structure."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC  # one skip wording for absent test data

from cvtplan.ocp.formulation import transcription as T
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset


def _mission(seconds=180.0):
    t = np.arange(0.0, seconds + 0.5)
    v = np.clip(0.9 + 0.6 * np.sin(2 * np.pi * t / 60.0), 0.0, None)
    v[:5] = np.linspace(0.0, v[5], 5)
    return MissionData("wave", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def test_a_sweep_of_20_cases_of_one_mission_builds_its_nlp_once(tmp_path):
    """Rate and current limits are bounds, not graph numbers: one NLP for all 20 cases."""
    from cvtplan.missions import Mission, save_csv
    from cvtplan.ocp.studies.sweep import load_sweep, run_sweep
    md = _mission(120.0)
    save_csv(Mission("wave", md.time_s, md.speed_m_s, list(md.terrain), md.grade_percent), tmp_path / "m.csv")
    T.clear_cache()
    before = T.BUILD_COUNT
    config = {"name": "reuse", "out": str(tmp_path / "out"), "missions": ["m.csv"],
              "params": {"motor": {"rotor_inertia_kg_m2": 1e-4}},
              "grid": {"cvt.max_ratio_rate_per_s": [0.02, 0.04, 0.06, 0.08, 0.1],
                       "motor.max_current_A": [20.0, 25.0, 30.0, 40.0]},
              "options": {"tol": 0}}   # each case on the mission's own mesh (refined meshes differ)
    sweep = load_sweep(config, base_dir=tmp_path)
    assert len(sweep.cases) == 20
    res = run_sweep(sweep)
    assert T.BUILD_COUNT - before == 1
    assert res.counts["ok"] == 20
    energies = [r["plan"]["cvt"]["battery_energy_J"] for r in res.records]
    assert len(set(np.round(energies, 3))) >= 5  # the cases really differ


BOREAL = BOREALTC


#: The solver paths are compared on the first minutes of each mission: agreement to 1e-6
#: needs the mission's features (its terrains, grades, stops, creeping and noise), not its
#: whole length (the full built-ins are planned end to end in test_plan, test_mesh, test_mpc).
HEAD_S = {"builtin": 600.0, "borealtc": 120.0}


def head(mission, seconds: float):
    """The first ``seconds`` of ``mission`` (its samples up to the first at or past it)."""
    from cvtplan.missions import Mission
    k = int(np.searchsorted(mission.time_s, mission.time_s[0] + seconds)) + 1
    return Mission(mission.name, mission.time_s[:k], mission.speed_m_s[:k], list(mission.terrain[:k]),
                   mission.grade_percent[:k])


def test_head_keeps_the_first_samples_only():
    from cvtplan.missions import Mission
    m = Mission("m", np.array([0.0, 1.0, 2.5, 4.0]), np.array([0.0, 1.0, 2.0, 0.0]),
                ["asphalt", "grass", "dirt", "dirt"], np.array([0.0, 1.0, 2.0, 3.0]))
    h = head(m, 2.0)
    assert h.time_s.tolist() == [0.0, 1.0, 2.5] and list(h.terrain) == ["asphalt", "grass", "dirt"]
    assert h.grade_percent.tolist() == [0.0, 1.0, 2.0] and head(m, 10.0).time_s.size == 4


def _builtin(name):
    from cvtplan.missions import load_mission
    return head(load_mission(name), HEAD_S["builtin"])


def _boreal(name, tmp_path):
    from cvtplan.cli.main import main
    out = tmp_path / "m.csv"
    assert main(["mission", "import", str(BOREAL / name), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--terrain", "asphalt", "--out", str(out)]) == 0
    from cvtplan.missions import load_mission
    return head(load_mission(out), HEAD_S["borealtc"])


def _energies_on_every_path(mission, params):
    """CVT battery energy on each solver path: the banded interior-point method (the
    default), IPOPT with the derivative blocks, and IPOPT with CasADi's own AD of the same
    NLP (the reference); with and without a fresh NLP build."""
    out = {}
    T.clear_cache()

    def energy(**solver):
        res = plan(mission, params, PlanOptions(solver=SolverOptions(**solver)))
        want = "ipopt" if solver else "interior"
        assert res.solver.nlp_solver == want, (res.solver.nlp_solver, solver)  # no silent fallback
        return res.cvt.battery_energy_J

    out["interior"] = energy()
    out["interior, reused NLP"] = energy()
    out["ipopt, blocks"] = energy(nlp_solver="ipopt")
    out["ipopt, blocks, reused NLP"] = energy(nlp_solver="ipopt")
    out["ipopt, casadi AD"] = energy(nlp_solver="ipopt", derivatives="casadi")
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["eod-paper", "patrol", "site-inspection", "constant-0.16"])
def test_every_solver_path_gives_the_same_energy_on_the_builtin_missions(name):
    e = _energies_on_every_path(_builtin(name), paper_preset())
    ref = e["ipopt, casadi AD"]
    for path, v in e.items():
        assert abs(v / ref - 1) < 1e-6, (path, v, ref)


@pytest.mark.slow
@pytest.mark.skipif(not BOREAL.is_dir(), reason=SKIP_NO_BOREALTC)
@pytest.mark.parametrize("log", ["asphalt-pro_01.csv", "snow-pro_11.csv"])
def test_every_solver_path_gives_the_same_energy_on_borealtc_logs(log, tmp_path):
    p = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.05),
                               motor=MotorSection(rotor_inertia_kg_m2=1e-4))
    e = _energies_on_every_path(_boreal(log, tmp_path), p)
    ref = e["ipopt, casadi AD"]
    for path, v in e.items():
        assert abs(v / ref - 1) < 1e-6, (path, v, ref)


def test_rate_limited_plan_with_inertia_same_on_both_derivative_paths():
    p = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.03),
                               motor=MotorSection(rotor_inertia_kg_m2=1e-4))
    e = _energies_on_every_path(_mission(), p)
    assert max(e.values()) / min(e.values()) - 1 < 1e-6
    assert math.isfinite(e["interior"])


def test_the_nlp_is_rebuilt_exactly_when_its_graph_differs():
    """Same length and robot: reused; a number inside the graph (the voltage limit) or
    another length: rebuilt.  A reused NLP gives the energy of a fresh build."""
    md = _mission(60.0)
    p = _params_rate(0.05)
    fixed = PlanOptions(tol=None)   # the mission's own mesh (a refined mesh is another length)
    T.clear_cache()
    n0 = T.BUILD_COUNT
    e1 = plan(md, p, fixed).cvt.battery_energy_J
    e2 = plan(md, _params_rate(0.03), fixed).cvt.battery_energy_J   # a bound only: reused
    assert T.BUILD_COUNT - n0 == 1
    plan(md, p.replace(motor=MotorSection(rotor_inertia_kg_m2=1e-4, max_voltage_V=30.0)), fixed)
    assert T.BUILD_COUNT - n0 == 2
    plan(_mission(50.0), p, fixed)
    assert T.BUILD_COUNT - n0 == 3
    T.clear_cache()
    assert plan(md, _params_rate(0.03), fixed).cvt.battery_energy_J == pytest.approx(e2, rel=1e-9)
    assert e1 < e2  # the looser rate limit is cheaper: the bound really changed


def _params_rate(rate):
    return paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=rate),
                                  motor=MotorSection(rotor_inertia_kg_m2=1e-4))

"""Solver paths and reuse: same energies on every path, one NLP build per structure."""
from __future__ import annotations

import math

import numpy as np
import pytest

from models.params import CvtParams, MotorSection, paper_preset
from ocp import transcription as T
from ocp.plan import PlanOptions, plan
from ocp.problem import MissionData
from ocp.solve import SolverOptions


def _mission(seconds=180.0):
    t = np.arange(0.0, seconds + 0.5)
    v = np.clip(0.9 + 0.6 * np.sin(2 * np.pi * t / 60.0), 0.0, None)
    v[:5] = np.linspace(0.0, v[5], 5)
    return MissionData("wave", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def test_a_sweep_of_20_cases_of_one_mission_builds_its_nlp_once(tmp_path):
    """Rate and current limits are bounds, not graph numbers: one NLP for all 20 cases."""
    from missions import Mission, save_csv
    from ocp.sweep import load_sweep, run_sweep
    md = _mission(120.0)
    save_csv(Mission("wave", md.time_s, md.speed_m_s, list(md.terrain), md.grade_percent), tmp_path / "m.csv")
    T.clear_cache()
    before = T.BUILD_COUNT
    config = {"name": "reuse", "out": str(tmp_path / "out"), "missions": ["m.csv"],
              "params": {"motor": {"rotor_inertia_kg_m2": 1e-4}},
              "grid": {"cvt.max_ratio_rate_per_s": [0.02, 0.04, 0.06, 0.08, 0.1],
                       "motor.max_current_A": [20.0, 25.0, 30.0, 40.0]}}
    sweep = load_sweep(config, base_dir=tmp_path)
    assert len(sweep.cases) == 20
    res = run_sweep(sweep)
    assert T.BUILD_COUNT - before == 1
    assert res.counts["ok"] == 20
    energies = [r["plan"]["cvt"]["battery_energy_J"] for r in res.records]
    assert len(set(np.round(energies, 3))) >= 5  # the cases really differ

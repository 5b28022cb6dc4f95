"""Static design parameters of the transcription (ocp.formulation.problem.StaticParameter): pinned at a
value, the NLP's optimum is the planner's on the configuration with that value."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, StaticParameter, point_data
from cvtplan.ocp.formulation.transcription import static_guess, transcribe
from cvtplan.ocp.options import SolverOptions
from cvtplan.ocp.solvers.solve import solve
from cvtplan.parameters.params import paper_preset


def _mission() -> MissionData:
    t = np.arange(0.0, 61.0)
    v = np.clip(0.8 + 0.5 * np.sin(t / 7.0), 0.0, None)
    v[:3] = 0.0
    return MissionData("m", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def _solve(problem, cfg_points, scheme, md):
    pts = point_data(cfg_points, md, scheme.tau)
    tr = transcribe(problem, scheme, pts, energy_scale_J=1e4, reuse=False)
    n = pts.interval_s.size
    guess = {"ratio": np.ones((1, n + 1)), "log_ratio_magnitude": 0.0, "current_scaled": 0.5,
             **static_guess(problem)}
    x0 = np.clip(tr.layout.stack(guess), tr.lbx, tr.ubx)
    out = solve(tr, x0, SolverOptions(tol=1e-10, nlp_solver="ipopt"))
    assert out.success, out.status
    return out


@pytest.mark.parametrize("factor", [1.0, 1.15])
def test_pinned_static_parameters_give_the_planners_optimum(factor):
    cfg = resolve(paper_preset())["cvt"]
    scheme = collocation_scheme("radau", 2)
    md = _mission()
    gear, mass = cfg.fixed_gear_ratio * factor, cfg.mass_kg * factor
    moved = dataclasses.replace(cfg, fixed_gear_ratio=gear, mass_kg=mass)
    ref = _solve(RatioProblem(moved), moved, scheme, md)
    static = (StaticParameter("fixed_gear_ratio", gear, gear, gear), StaticParameter("mass_kg", mass, mass, mass))
    # the point data at the configuration's own mass: the static mass scales the force
    got = _solve(RatioProblem(cfg, static=static), cfg, scheme, md)
    assert got.objective == pytest.approx(ref.objective, rel=1e-7)


def test_a_free_static_parameter_is_a_variable_and_goes_to_ipopt():
    cfg = resolve(paper_preset())["cvt"]
    scheme = collocation_scheme("radau", 2)
    problem = RatioProblem(cfg, static=(StaticParameter("fixed_gear_ratio", 10.0, 60.0, cfg.fixed_gear_ratio),))
    pts = point_data(cfg, _mission(), scheme.tau)
    tr = transcribe(problem, scheme, pts, energy_scale_J=1e4, reuse=False)
    assert not tr.structure.banded and tr.layout.shape("static") == (1, 1)
    with pytest.raises(ValueError, match="banded"):
        solve(tr, np.clip(tr.layout.stack({"ratio": 1.0, "log_ratio_magnitude": 0.0, "current_scaled": 0.5,
                                           **static_guess(problem)}), tr.lbx, tr.ubx),
              SolverOptions(nlp_solver="interior"))
    with pytest.raises(ValueError, match="static parameter"):
        StaticParameter("motor_constant", 0.0, 1.0, 0.5)

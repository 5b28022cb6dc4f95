"""The banded interior-point method on the planner's NLP (ocp.solvers.interior through
ocp.solvers.planner_nlp): the band it factorises, its optimum against IPOPT's, and the
fallback to IPOPT.  (Its derivatives: tests/test_derivatives.py; the method on other
problems: tests/test_interior_problems.py.)"""
from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.solvers import interior as IP
from cvtplan.ocp.solvers import planner_nlp as PN
from cvtplan.ocp.solvers import solve as SOLVE
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset


def _mission(seconds=40.0, stop=True):
    t = np.arange(0.0, seconds + 0.5)
    v = np.clip(0.9 + 0.6 * np.sin(2 * np.pi * t / 25.0), 0.0, None)
    if stop:
        v[:6] = 0.0                      # a standstill at the start: a free initial ratio
    return MissionData("wave", t, v, ("asphalt",) * t.size, np.zeros(t.size))


PARAMS = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.05),
                                motor=MotorSection(rotor_inertia_kg_m2=1e-4))


@pytest.fixture(scope="module")
def captured():
    """The transcription and start point plan() hands the solver, and IPOPT's plan."""
    seen = {}
    real = SOLVE.solve

    def spy(tr, x0, options, **kw):
        seen["tr"], seen["x0"] = tr, x0
        return real(tr, x0, options, **kw)

    mp = pytest.MonkeyPatch()
    import cvtplan.ocp.plan as P
    mp.setattr(P, "solve", spy)
    res = plan(_mission(), PARAMS, PlanOptions(solver=SOLVE.SolverOptions(nlp_solver="ipopt"), tol=None))
    mp.undo()
    return seen["tr"], seen["x0"], res


def _dense(m):
    return np.array(ca.densify(m))


def test_the_band_is_h_plus_jt_sigma_j_in_the_interval_order(captured):
    """The band the Cholesky factor sees is the whole Newton matrix H(y) + J' diag(sigma) J,
    nothing outside it: its second-order part against central differences of the
    Lagrangian's gradient (grad f + J' y from the first derivatives), the band layout
    against the matrix permuted into the interval order (``pos``)."""
    tr, x0, _ = captured
    nlp = PN.PlannerNlp(tr)
    rng = np.random.default_rng(2)
    x = np.clip(x0 + 0.01 * rng.standard_normal(x0.size), tr.lbx, tr.ubx)
    y = rng.standard_normal(nlp.ng)
    sigma = rng.random(nlp.ng)
    ev = nlp.evaluate(x, y, sigma)
    ab = nlp.band(ev)
    assert ab.shape == (nlp.bandwidth + 1, nlp.nx)

    def lag_grad(v):
        e = nlp.evaluate(v, y, sigma)
        return e.grad + e.J.T @ y

    H = np.empty((nlp.nx, nlp.nx))
    for i in range(nlp.nx):
        h = 1e-5 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        H[:, i] = (lag_grad(xp) - lag_grad(xm)) / (2 * h)
    Jd = ev.J.toarray()
    M = 0.5 * (H + H.T) + Jd.T @ np.diag(sigma) @ Jd
    order = np.argsort(nlp.pos)                     # banded index -> global index
    assert sorted(nlp.pos) == list(range(nlp.nx))   # a permutation
    Mb = M[np.ix_(order, order)]
    u = nlp.bandwidth
    scale = np.abs(Mb).max()
    assert np.abs(np.triu(Mb, u + 1)).max() <= 1e-6 * scale     # banded, half-bandwidth 2d+1
    B = np.zeros_like(Mb)
    for j in range(nlp.nx):
        for i in range(max(0, j - u), j + 1):
            B[i, j] = ab[u + i - j, j]
    B = np.triu(B) + np.triu(B, 1).T
    np.testing.assert_allclose(B, Mb, rtol=0, atol=1e-6 * scale)


def test_the_optimum_is_ipopts_and_satisfies_the_kkt_conditions(captured):
    """Same energy as IPOPT within 1e-9 here; primal feasible; the multipliers have
    CasADi's signs (grad f + J' lam_g + lam_x = 0 at the solution)."""
    tr, x0, res = captured
    out = PN.solve_interior(tr, x0, tol=1e-10)
    assert out.status == IP.SUCCESS
    assert out.objective * tr.objective_scale_J == pytest.approx(res.nlp_objective_J, rel=1e-9)
    assert np.all(out.g <= tr.ubg + 1e-7) and np.all(out.g >= tr.lbg - 1e-7)
    assert np.all(out.x <= tr.ubx + 1e-7) and np.all(out.x >= tr.lbx - 1e-7)
    fn = tr.structure.functions
    _, grad = fn["grad_f"](out.x, tr.p)
    _, jac = fn["jac_g"](out.x, tr.p)
    stat = np.asarray(grad).ravel() + _dense(jac).T @ out.lam_g + out.lam_x
    assert np.max(np.abs(stat)) < 1e-6
    upper = out.lam_x > 1e-6                          # positive multiplier: at an upper bound
    assert np.all(np.abs(out.x[upper] - tr.ubx[upper]) < 1e-6)


def test_plan_names_the_solver_and_both_agree_within_1e_6():
    md = _mission(60.0)
    a = plan(md, PARAMS)
    b = plan(md, PARAMS, PlanOptions(solver=SOLVE.SolverOptions(nlp_solver="ipopt")))
    assert a.solver.nlp_solver == "interior" and b.solver.nlp_solver == "ipopt"
    assert a.cvt.battery_energy_J == pytest.approx(b.cvt.battery_energy_J, rel=1e-6)
    assert a.cvt.feasible.all()


def test_auto_falls_back_to_ipopt_when_the_interior_point_method_stops_short(monkeypatch):
    """The interior-point method held to 2 iterations cannot converge: IPOPT then solves the
    same NLP, the result says so, and its energy is IPOPT's."""
    real = IP.solve
    monkeypatch.setattr(IP, "solve", lambda nlp, x0, **kw: real(nlp, x0, **{**kw, "max_iter": 2}))
    md = _mission(30.0)
    res = plan(md, PARAMS)
    assert res.solver.nlp_solver == "ipopt (interior: Maximum_Iterations_Exceeded)"
    monkeypatch.undo()
    ref = plan(md, PARAMS, PlanOptions(solver=SOLVE.SolverOptions(nlp_solver="ipopt")))
    assert res.cvt.battery_energy_J == pytest.approx(ref.cvt.battery_energy_J, rel=1e-12)


def test_the_interior_method_alone_reports_its_failure_in_plan_terms(tmp_path, capsys):
    (tmp_path / "m.toml").write_text('[[segment]]\nduration_s = 30\nspeed_m_s = 0.8\nterrain = "asphalt"\n')
    rc = main(["plan", str(tmp_path / "m.toml"), "--nlp-solver", "interior", "--max-iter", "2", "--quiet",
               "--json", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "the interior-point method returned maximum iterations exceeded" in err
    assert "raise --max-iter" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize("choice, expected", [(None, "interior"), ("ipopt", "ipopt"), ("interior", "interior")])
def test_plan_json_says_which_solver_ran(tmp_path, capsys, choice, expected):
    (tmp_path / "m.toml").write_text('[[segment]]\nduration_s = 20\nspeed_m_s = 0.8\nterrain = "asphalt"\n')
    argv = ["plan", str(tmp_path / "m.toml"), "--quiet", "--json", str(tmp_path / "p.json")]
    if choice:
        argv += ["--nlp-solver", choice]
    assert main(argv) == 0
    table = capsys.readouterr().out
    data = json.loads((tmp_path / "p.json").read_text())
    assert data["solver"]["nlp_solver"] == expected
    assert ("interior point" if expected == "interior" else "IPOPT") in table


def test_an_unknown_nlp_solver_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", "eod-paper", "--nlp-solver", "fatrop"])
    assert e.value.code == 2
    assert "--nlp-solver" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["eod-paper", "site-inspection"])
def test_where_the_solvers_part_the_default_is_not_the_worse(name):
    """With a 0.05/s rate limit and rotor inertia, IPOPT stops at another local optimum of
    this non-convex problem on the built-in missions (measured 6e-6 to 1.3e-5 higher).  The
    default's schedule is feasible and at least as good, and the DP schedule (a feasible
    grid schedule, exact energy) stays above it."""
    from cvtplan.missions import load_mission
    from cvtplan.ocp.verification.dp import solve_dp
    md = load_mission(name)
    params = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.05),
                                    motor=MotorSection(rotor_inertia_kg_m2=1e-4))
    ours = plan(md, params)
    ref = plan(md, params, PlanOptions(solver=SOLVE.SolverOptions(nlp_solver="ipopt")))
    assert ours.solver.nlp_solver == "interior" and ours.cvt.feasible.all()
    assert ours.cvt.battery_energy_J <= ref.cvt.battery_energy_J * (1 + 1e-9)
    dp = solve_dp(ours.configs["cvt"], ours.mission, n_ratios=161, initial_ratio=float(ours.knot_ratio[0]))
    assert ours.cvt.battery_energy_J <= dp.battery_energy_J * (1 + 2e-5)

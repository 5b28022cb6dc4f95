"""The planner NLP's derivatives against an independent reference (dymos' check_partials).

The reference is one global CasADi SX expression of the objective and every constraint,
written here from the problem statement (ocp.formulation.problem's docstring, ocp.formulation.transcription's
docstring) over all intervals with a symbolic global x: the ratio linear on each interval,
the rate (x_{k+1} - x_k) / h_k, the powertrain chain of ``RatioProblem.physics`` at the
collocation points t_k + tau_j h_k, the four scaled path rows, the current and voltage
limits at the interval ends that are not points (tau = 0; Gauss-Legendre also tau = 1) with
the interval's own rate, the quadrature
sum_j B_j h_k of the eps-shifted Peukert rate P_R ((P + eps)/P_R)^N - P_R (eps/P_R)^N, and
the regularisation w sum_k h_k u_k^2 / T.  It uses none of ocp.formulation.transcription's interval
blocks, maps or derivative functions (only its Layout / RowLayout, to put the entries in
the same order).  CasADi's ``jacobian``/``hessian`` of that expression is then compared,
at random points and random multipliers, with

  (a) what the interior-point solver uses: ``PlannerNlp(tr).evaluate`` (f, g, grad f, J) and
      the banded H + J^T diag(sigma) J it factorises (``PlannerNlp.band``);
  (b) what IPOPT gets: ``tr.structure.functions`` (grad_f, jac_g, hess_lag) and ``tr.nlp``;

and, a third witness, central finite differences of the solver's own f, g and Lagrangian
gradient along a random direction against its gradient, Jacobian and Hessian.

Cases: Radau and Gauss-Legendre, eq. (5)'s CVT efficiency (the epigraph variable s in
the objective) and a constant one, the CVT robot with the direct-drive robot's motor
(``sizing.cvt_motor = "shared"``) and with its own resized motor, rotor inertia, a finite
ratio-rate limit, the turning model on and off, a free and a given initial ratio.  (The
direct-drive robot itself has no NLP: its ratio is fixed, ocp.verification.evaluate evaluates it.)
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cvtplan.models.design import resolve
from cvtplan.models.terrain import Terrain
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, point_data
from cvtplan.ocp.formulation.transcription import transcribe
from cvtplan.ocp.solvers.planner_nlp import PlannerNlp
from cvtplan.parameters.params import CvtParams, MotorSection, RobotParams, SizingParams, paper_preset

ENERGY_SCALE_J = 1234.5
REGULARISATION = 0.37          # large, so that a wrong regularisation term shows


def _mission(turning: bool, from_rest: bool) -> MissionData:
    """12 s: (optionally) a first second at standstill, a speed ramp and a wave, a grade
    change, and a turning rate that crosses zero."""
    t = np.arange(0.0, 12.5, 1.0)
    v = 0.4 + 0.8 * np.abs(np.sin(t / 3.0))
    if from_rest:
        v[:3] = [0.0, 0.0, 0.3]
    grade = np.where(t < 6, 0.0, 4.0)
    yaw = np.where(t >= 2.0, 0.6 * np.sin(t / 2.0), 0.0) if turning else None
    return MissionData("d", t, v, ("asphalt",) * t.size, grade, yaw)


#: (scheme, degree, CVT efficiency model, CVT motor, turning, from rest)
CASES = [
    ("radau", 3, "paper", "shared", True, True),
    ("legendre", 2, "paper", "resized", False, False),
    ("legendre", 3, "constant", "shared", False, True),
    ("radau", 2, "constant", "resized", True, False),
]


def _case(scheme_name, degree, eff, motor, turning, from_rest):
    params = paper_preset().replace(
        cvt=CvtParams(max_ratio_rate_per_s=0.05, efficiency_model=eff),
        motor=MotorSection(rotor_inertia_kg_m2=2e-4),
        robot=RobotParams(turning=turning),
        sizing=SizingParams(cvt_motor=motor),
        terrains=(Terrain("asphalt", 1.18, 0.15, 0.4),) if turning else ())
    cfg = resolve(params)["cvt"]
    md = _mission(turning, from_rest).resolved(params)
    assert md.turning_active(cfg) == turning
    scheme = collocation_scheme(scheme_name, degree)
    pts = point_data(cfg, md, scheme.tau)
    problem = RatioProblem(cfg)
    tr = transcribe(problem, scheme, pts, ENERGY_SCALE_J, REGULARISATION,
                    initial_ratio=None if from_rest else 1.3, reuse=False)
    return cfg, problem, scheme, pts, tr


def _reference(problem: RatioProblem, scheme, pts, tr) -> ca.Function:
    """x, lam_f, lam_g -> f, g, grad f, jac g, the Lagrangian Hessian (full, symmetric), all
    from one global SX expression of the NLP written from its definition."""
    cfg = problem.cfg
    d, n = scheme.degree, pts.interval_s.size
    lay, rows = tr.layout, tr.rows
    x = ca.SX.sym("x", lay.size)
    knot = lay.indices("ratio")[0]
    S, IP = lay.indices("log_ratio_magnitude"), lay.indices("current_scaled")
    i_scale, v_max = problem.current_scale_A, cfg.motor.max_voltage_V
    p_r, expo = cfg.battery.rated_power_W, cfg.battery.peukert_exponent
    eps = 1e-6 * p_r                               # ocp.formulation.problem: eps = 1e-6 P_R
    duration = float(np.sum(pts.interval_s))
    g = [None] * rows.size
    energy, reg = 0, 0
    for k in range(n):
        h = float(pts.interval_s[k])
        xa, xb = x[int(knot[k])], x[int(knot[k + 1])]
        u = (xb - xa) / h
        for j in range(d):
            xj = xa + float(scheme.tau[j]) * (xb - xa)
            s, ip = x[int(S[j, k])], x[int(IP[j, k])]
            ph = problem.physics(xj, u, s, ip * i_scale, float(pts.speed_m_s[j, k]),
                                 float(pts.accel_m_s2[j, k]), float(pts.traction_force_N[j, k]),
                                 float(pts.moving[j, k]))
            g[rows.indices("current")[j, k]] = (ph["current_raw_A"] - ip * i_scale) / i_scale
            g[rows.indices("voltage")[j, k]] = (ph["voltage_V"] - v_max) / v_max
            g[rows.indices("log_upper")[j, k]] = ca.log(xj) - s
            g[rows.indices("log_lower")[j, k]] = -ca.log(xj) - s
            p = ph["battery_power_W"]
            rate = p_r * ((p + eps) / p_r) ** expo - p_r * (eps / p_r) ** expo
            energy += float(scheme.B[j]) * h * rate
        # the limits at the interval ends that are no point (Radau: tau = 0; Gauss: 0 and 1),
        # the ratio there and this interval's rate; eq. (5)'s |ln GR| as both of its branches
        ends = [0.0] if scheme.scheme == "radau" else [0.0, 1.0]
        branches = 2 if cfg.cvt.efficiency_model == "paper" else 1
        for e, te in enumerate(ends):
            xe = xa + te * (xb - xa)
            data = (float(pts.ends.speed_m_s[e, k]), float(pts.ends.accel_m_s2[e, k]),
                    float(pts.ends.traction_force_N[e, k]), float(pts.ends.moving[e, k]))
            for b, lm in enumerate([ca.log(xe), -ca.log(xe)][:branches]):
                i_raw = problem.physics(xe, u, lm, 0.0, *data)["current_raw_A"]
                g[rows.indices("end_current")[e * branches + b, k]] = i_raw / i_scale
                volt = problem.physics(xe, u, lm, i_raw, *data)["voltage_V"]
                g[rows.indices("end_voltage")[e * branches + b, k]] = (volt - v_max) / v_max
            emf = problem.physics(xe, u, ca.log(xe), 0.0, *data)["voltage_V"]
            g[rows.indices("end_emf")[e, k]] = (emf - v_max) / v_max
        g[rows.indices("rate")[0, k]] = u
        reg += h * u ** 2
    assert all(e is not None for e in g)
    gv = ca.vertcat(*g)
    f = energy / ENERGY_SCALE_J + REGULARISATION / duration * reg
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", rows.size)
    hess = ca.hessian(lam_f * f + ca.dot(lam_g, gv), x)[0]
    return ca.Function("reference", [x, lam_f, lam_g],
                       [f, gv, ca.gradient(f, x), ca.jacobian(gv, x), hess])


def _dense(m) -> np.ndarray:
    return np.array(ca.densify(m), dtype=float)


def _close(actual, expected, what, rtol=1e-10, atol_of_largest=1e-13):
    """Entrywise |actual - expected| <= rtol |expected| + atol_of_largest max|expected|
    (derivative entries span decades: a small entry is held to its own size)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape, what
    scale = max(np.max(np.abs(expected)), 1e-300)
    bad = np.abs(actual - expected) > rtol * np.abs(expected) + atol_of_largest * scale
    assert not bad.any(), (f"{what}: {np.count_nonzero(bad)} of {bad.size} entries differ, e.g. "
                           f"{actual[bad].ravel()[:3]} for {expected[bad].ravel()[:3]}")


def _symmetric_from_band(nlp: PlannerNlp, ab: np.ndarray) -> np.ndarray:
    """The symmetric matrix (global order) held in LAPACK upper banded storage ``ab``."""
    u = nlp.bandwidth
    ab = ab.reshape(u + 1, nlp.nx)
    B = np.zeros((nlp.nx, nlp.nx))
    for j in range(nlp.nx):
        for i in range(max(0, j - u), j + 1):
            B[i, j] = ab[u + i - j, j]
    B = np.triu(B) + np.triu(B, 1).T
    return B[np.ix_(nlp.pos, nlp.pos)]         # banded index pos[i] of global index i


@pytest.fixture(scope="module", params=CASES, ids=lambda c: "-".join(str(v) for v in c))
def case(request):
    cfg, problem, scheme, pts, tr = _case(*request.param)
    rng = np.random.default_rng(CASES.index(request.param))
    ref = _reference(problem, scheme, pts, tr)
    # random points inside the bounds (the epigraph variables anywhere in theirs), and
    # random multipliers of both signs
    lo, hi = tr.lbx, np.where(np.isfinite(tr.ubx), tr.ubx, tr.lbx + 1.0)
    points = [lo + (hi - lo) * rng.random(lo.size) for _ in range(2)]
    return tr, ref, points, rng


def test_the_case_exercises_what_it_says(case):
    """Each case holds what its derivatives must cover: a finite rate limit, rotor inertia
    (the current rows then depend on the rate), free and fixed variables, and standstill
    points exactly in the cases that start from rest."""
    tr, ref, points, _ = case
    rate_rows = tr.rows.indices("rate").ravel()
    assert np.all(np.isfinite(tr.lbg[rate_rows])) and np.all(tr.lbg[rate_rows] < 0)
    assert tr.structure.blocks is not None
    free = tr.lbx < tr.ubx
    assert free.any() and (~free).any()
    from_rest = tr.lbx[tr.layout.indices("ratio")[0, 0]] < tr.ubx[tr.layout.indices("ratio")[0, 0]]
    standstill = tr.ubx[tr.layout.indices("current_scaled")] == 0.0
    assert standstill.any() == from_rest


def test_objective_and_constraints_equal_the_reference(case):
    tr, ref, points, rng = case
    nlp = PlannerNlp(tr)
    fn = tr.structure.functions
    for x in points:
        f_ref, g_ref, *_ = ref(x, 1.0, np.zeros(tr.rows.size))
        f_ref, g_ref = float(f_ref), np.asarray(g_ref).ravel()
        f_a, g_a = nlp.values(x)
        assert f_a == pytest.approx(f_ref, rel=1e-12)
        _close(g_a, g_ref, "g (interior)", 1e-12)
        glob = ca.Function("nlp", [tr.nlp["x"]], [tr.nlp["f"], tr.nlp["g"]])
        f_b, g_b = glob(x)
        assert float(f_b) == pytest.approx(f_ref, rel=1e-12)
        _close(np.asarray(g_b).ravel(), g_ref, "g (IPOPT's nlp)", 1e-12)
        f_c, _ = fn["grad_f"](x, tr.p)
        g_c, _ = fn["jac_g"](x, tr.p)
        assert float(f_c) == pytest.approx(f_ref, rel=1e-12)
        _close(np.asarray(g_c).ravel(), g_ref, "g (IPOPT's jac_g)", 1e-12)


def test_the_interior_solvers_derivatives_equal_the_reference(case):
    """grad f, J, and the banded Newton matrix H(y) + J^T diag(sigma) J (lam_f = 1)."""
    tr, ref, points, rng = case
    nlp = PlannerNlp(tr)
    for x in points:
        y = rng.standard_normal(nlp.ng)
        sigma = rng.random(nlp.ng) * 10.0
        _, _, grad_r, jac_r, hess_r = ref(x, 1.0, y)
        grad_r, jac_r, hess_r = np.asarray(grad_r).ravel(), _dense(jac_r), _dense(hess_r)
        ev = nlp.evaluate(x, y, sigma)
        _close(ev.grad, grad_r, "grad f")
        _close(ev.J.toarray(), jac_r, "jac g")
        # sigma = 0: the band holds the Lagrangian Hessian alone
        ev0 = nlp.evaluate(x, y, np.zeros(nlp.ng))
        _close(_symmetric_from_band(nlp, nlp.band(ev0)), hess_r, "Hessian (band)")
        newton = hess_r + jac_r.T @ np.diag(sigma) @ jac_r
        _close(_symmetric_from_band(nlp, nlp.band(ev)), newton, "H + J' sigma J (band)")


def test_ipopts_derivative_functions_equal_the_reference(case):
    tr, ref, points, rng = case
    fn = tr.structure.functions
    for x in points:
        lam_f = float(rng.uniform(0.5, 2.0))
        y = rng.standard_normal(tr.rows.size)
        _, _, grad_r, jac_r, hess_r = ref(x, lam_f, y)
        _, grad = fn["grad_f"](x, tr.p)
        _, jac = fn["jac_g"](x, tr.p)
        hess = _dense(fn["hess_lag"](x, tr.p, lam_f, y))
        # grad f is the objective's alone (lam_f multiplies only the Hessian)
        _close(np.asarray(grad).ravel(), np.asarray(grad_r).ravel(), "grad_f")
        _close(_dense(jac), _dense(jac_r), "jac_g")
        assert np.all(np.tril(hess, -1) == 0.0)           # IPOPT takes the upper triangle
        _close(hess, np.triu(_dense(hess_r)), "hess_lag")


def test_finite_differences_agree_with_the_solvers_derivatives(case):
    """Central differences along a random direction (the fixed variables held): f and g
    against grad f . v and J v, and the Lagrangian gradient against H v."""
    tr, ref, points, rng = case
    nlp = PlannerNlp(tr)
    free = tr.lbx < tr.ubx
    x = points[0]
    v = np.where(free, rng.standard_normal(x.size), 0.0)
    y = rng.standard_normal(nlp.ng)
    t = 1e-6
    ev = nlp.evaluate(x, y, np.zeros(nlp.ng))
    f_p, g_p = nlp.values(x + t * v)
    f_m, g_m = nlp.values(x - t * v)
    assert (f_p - f_m) / (2 * t) == pytest.approx(ev.grad @ v, rel=1e-6)
    _close((g_p - g_m) / (2 * t), ev.J @ v, "J v by differences", 1e-6, 1e-7)

    def lagrangian_gradient(z):
        e = nlp.evaluate(z, y, np.zeros(nlp.ng))
        return e.grad + e.J.T @ y

    hv = _symmetric_from_band(nlp, nlp.band(ev)) @ v
    fd = (lagrangian_gradient(x + t * v) - lagrangian_gradient(x - t * v)) / (2 * t)
    _close(fd, hv, "H v by differences", 1e-6, 1e-7)


# ------------------------------------------------------------------ the bordered variants
# The co-design (ocp.studies.optimize.CoDesign: several missions' intervals, the design
# variables shared by all, the sizing fixed point) and the route NLP (ocp.routes.route: distance the
# independent variable, time a state) reach the interior method as a bordered band
# (ocp.solvers.bordered_nlp.BorderedNlp, built from the same interval blocks through IPOPT's
# functions).  Reference: CasADi differentiating each NLP's global graph (f, g of x and p)
# itself, and central differences of that graph.

def _codesign(tmp_path, extra: str = ""):
    from shared_inputs import SHORT_MISSION_CSV

    from cvtplan.ocp.studies import optimize as D
    (tmp_path / "short.csv").write_text(SHORT_MISSION_CSV)
    (tmp_path / "opt.toml").write_text(
        '[parameters]\nmotor = { max_current_A = 60.0 }\n[[mission]]\nmission = "short.csv"\nweight = 1.0\n'
        '[[requirement]]\nquantity = "top_speed_m_s"\nrobot = "cvt"\nterrain = "asphalt"\nmin = 2.0\n' + extra +
        '[design.cvt]\n"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n"cvt.ratio_min" = { min = 0.3, max = 1.0 }\n'
        '"cvt.ratio_max" = { min = 1.0, max = 3.0 }\n')
    cfgd = D.load_config(tmp_path / "opt.toml")
    cd = D.CoDesign(cfgd, "cvt", D.frozen_params(cfgd.params, "cvt", {}), {})
    return cd.tr, cd.guess()


def test_a_codesign_with_a_row_over_a_whole_mission_goes_to_ipopt(tmp_path):
    """An endurance requirement is one row over the mission's energy: no narrow band (its
    J^T J is dense), so the interior method refuses it before forming it and IPOPT solves."""
    from cvtplan.ocp.options import SolverOptions
    from cvtplan.ocp.solvers.solve import interior_structure, solve
    tr, x0 = _codesign(tmp_path, '[[requirement]]\nquantity = "endurance_h"\nrobot = "cvt"\n'
                                 'mission = "short.csv"\nmin = 1.0\n')
    assert interior_structure(tr) is None
    out = solve(tr, x0, SolverOptions(tol=1e-9))
    assert out.solver == "ipopt" and out.success


def _route(monkeypatch):
    from cvtplan.missions.route import Leg, Route, Stop
    from cvtplan.ocp.routes import route as R
    seen = []

    def stop(tr, x0, options, *a, **k):
        seen.append((tr, x0))
        raise KeyboardInterrupt

    monkeypatch.setattr(R, "solve", stop)
    route = Route("stop", (Leg(50.0, "asphalt", 1.5), Leg(40.0, "grass", 1.0, 3.0)), (Stop(0, 5.0),),
                  time_weight_W=10.0)
    with pytest.raises(KeyboardInterrupt):
        R.plan_route(route, paper_preset(), R.RouteOptions())
    monkeypatch.undo()
    return seen[0]


@pytest.fixture(params=["codesign", "route"])
def bordered(request, tmp_path, monkeypatch):
    from cvtplan.ocp.solvers.solve import interior_structure
    tr, x0 = _codesign(tmp_path) if request.param == "codesign" else _route(monkeypatch)
    nlp = interior_structure(tr)
    assert nlp is not None and type(nlp).__name__ == "BorderedNlp"
    rng = np.random.default_rng(7)
    lo, hi = np.asarray(tr.lbx, float), np.asarray(tr.ubx, float)
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    x = np.clip(np.asarray(x0, float) + 0.01 * span * rng.standard_normal(x0.size), lo, hi)
    x = np.where(lo < hi, np.clip(x, lo + 1e-3 * span, hi - 1e-3 * span), lo)
    y = rng.standard_normal(nlp.ng)
    sigma = rng.random(nlp.ng) * 3.0
    g = tr.structure.nlp
    ref = ca.Function("ref", [g["x"], g["p"]], [g["f"], g["g"], ca.gradient(g["f"], g["x"]), ca.jacobian(g["g"], g["x"])])
    yy = ca.MX.sym("y", nlp.ng)
    H = ca.Function("H", [g["x"], g["p"], yy], [ca.hessian(g["f"] + ca.dot(yy, g["g"]), g["x"])[0]])
    return request.param, tr, nlp, x, y, sigma, ref, H


def test_the_bordered_nlps_derivatives_equal_casadis_of_the_graph(bordered):
    name, tr, nlp, x, y, sigma, ref, H = bordered
    f, g, grad, J = ref(x, tr.p)
    ev = nlp.evaluate(x, y, sigma)
    _close(ev.f, float(f), f"{name} f")
    _close(ev.g, np.asarray(g).ravel(), f"{name} g")
    _close(ev.grad, np.asarray(grad).ravel(), f"{name} grad f")
    _close(_dense(ev.J), _dense(J), f"{name} J")
    Jd = _dense(J)
    M = _dense(H(x, tr.p, y)) + Jd.T @ np.diag(sigma) @ Jd
    # the band and the border columns, back in the variables' order
    nb, u, pos = nlp.nx - nlp.border, nlp.bandwidth, nlp.pos
    ab, cols = nlp.band(ev), nlp.border_columns(ev)
    B = np.zeros((nlp.nx, nlp.nx))
    for k in range(u + 1):
        i = np.arange(nb - k)
        B[i, i + k] = ab[u - k, k:]
        B[i + k, i] = ab[u - k, k:]
    B[:, nb:] = cols
    B[nb:, :] = cols.T
    _close(B[np.ix_(pos, pos)], M, f"{name} H + J' S J")
    # nothing of M lies outside the band and the border
    P = M[np.ix_(np.argsort(pos), np.argsort(pos))][:nb, :nb]
    r, c = np.nonzero(P)
    assert np.all(np.abs(r - c) <= u)
    if name == "codesign":
        assert nlp.border >= 4 and np.any(tr.lbg == tr.ubg)       # gear, mass, range, req ratio; the sizing row
    else:
        assert nlp.border == 0 and np.any(tr.lbg == tr.ubg)       # time continuity


def test_central_differences_agree_with_the_bordered_nlps_derivatives(bordered):
    name, tr, nlp, x, y, sigma, ref, H = bordered
    ev = nlp.evaluate(x, y, sigma)
    rng = np.random.default_rng(11)
    v = rng.standard_normal(x.size) * (tr.lbx < tr.ubx)
    eps = 1e-6
    fp, gp = nlp.values(x + eps * v)
    fm, gm = nlp.values(x - eps * v)
    assert (fp - fm) / (2 * eps) == pytest.approx(ev.grad @ v, rel=1e-5, abs=1e-8)
    np.testing.assert_allclose((gp - gm) / (2 * eps), ev.J @ v, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(ev.J @ v).max()))

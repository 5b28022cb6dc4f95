"""The banded interior-point method (ocp.solvers.interior) as a solver of its own, on problems
that are not the planner's, posed through ocp.solvers.banded.CasadiNlp.

The Hock-Schittkowski problems (W. Hock, K. Schittkowski, Test Examples for Nonlinear
Programming Codes, Springer 1981; the optimal values as listed there), random banded
convex QPs against scipy's SLSQP and their KKT conditions, and the paths a planner solve
seldom takes: inertia correction, second-order corrections, invalid numbers, equality
rows, the free-to-monotone switch of the barrier parameter, the bound push and the
fraction-to-the-boundary rule with hand-computed values.  Every problem is also solved by
IPOPT (CasADi's nlpsol, same tolerance): same optimum, iteration counts within a factor 2.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy import optimize

from cvtplan.ocp.solvers import interior as IP
from cvtplan.ocp.solvers.banded import BandedNlp, CasadiNlp, dense_to_band

TOL = 1e-8
INF = np.inf


# ------------------------------------------------------------------ the test problems
def hs21():
    x = ca.SX.sym("x", 2)
    return dict(x=x, f=0.01 * x[0] ** 2 + x[1] ** 2 - 100, g=10 * x[0] - x[1] - 10, lbg=0, ubg=INF,
                lbx=[2, -50], ubx=[50, 50], x0=[-1, -1], f_star=-99.96)


def hs35():
    x = ca.SX.sym("x", 3)
    f = (9 - 8 * x[0] - 6 * x[1] - 4 * x[2] + 2 * x[0] ** 2 + 2 * x[1] ** 2 + x[2] ** 2 + 2 * x[0] * x[1]
         + 2 * x[0] * x[2])
    return dict(x=x, f=f, g=x[0] + x[1] + 2 * x[2], lbg=-INF, ubg=3, lbx=0, ubx=INF, x0=[0.5] * 3, f_star=1 / 9)


def hs43():
    """Rosen-Suzuki."""
    x = ca.SX.sym("x", 4)
    x1, x2, x3, x4 = (x[i] for i in range(4))
    f = x1 ** 2 + x2 ** 2 + 2 * x3 ** 2 + x4 ** 2 - 5 * x1 - 5 * x2 - 21 * x3 + 7 * x4
    g = ca.vertcat(8 - x1 ** 2 - x2 ** 2 - x3 ** 2 - x4 ** 2 - x1 + x2 - x3 + x4,
                   10 - x1 ** 2 - 2 * x2 ** 2 - x3 ** 2 - 2 * x4 ** 2 + x1 + x4,
                   5 - 2 * x1 ** 2 - x2 ** 2 - x3 ** 2 - 2 * x1 + x2 + x4)
    return dict(x=x, f=f, g=g, lbg=0, ubg=INF, x0=[0.0] * 4, f_star=-44.0)


def hs65():
    x = ca.SX.sym("x", 3)
    x1, x2, x3 = (x[i] for i in range(3))
    return dict(x=x, f=(x1 - x2) ** 2 + (x1 + x2 - 10) ** 2 / 9 + (x3 - 5) ** 2, g=48 - x1 ** 2 - x2 ** 2 - x3 ** 2,
                lbg=0, ubg=INF, lbx=[-4.5, -4.5, -5], ubx=[4.5, 4.5, 5], x0=[-5, 5, 0], f_star=0.9535288567)


def hs76():
    x = ca.SX.sym("x", 4)
    f = (x[0] ** 2 + 0.5 * x[1] ** 2 + x[2] ** 2 + 0.5 * x[3] ** 2 - x[0] * x[2] + x[2] * x[3] - x[0] - 3 * x[1]
         + x[2] - x[3])
    g = ca.vertcat(x[0] + 2 * x[1] + x[2] + x[3], 3 * x[0] + x[1] + 2 * x[2] - x[3], x[1] + 4 * x[2])
    # x* = (3/11, 23/11, 0, 6/11): f* = -103/22
    return dict(x=x, f=f, g=g, lbg=[-INF, -INF, 1.5], ubg=[5, 4, INF], lbx=0, ubx=INF, x0=[0.5] * 4,
                f_star=-103 / 22)


def hs100():
    x = ca.SX.sym("x", 7)
    x1, x2, x3, x4, x5, x6, x7 = (x[i] for i in range(7))
    f = ((x1 - 10) ** 2 + 5 * (x2 - 12) ** 2 + x3 ** 4 + 3 * (x4 - 11) ** 2 + 10 * x5 ** 6 + 7 * x6 ** 2 + x7 ** 4
         - 4 * x6 * x7 - 10 * x6 - 8 * x7)
    g = ca.vertcat(127 - 2 * x1 ** 2 - 3 * x2 ** 4 - x3 - 4 * x4 ** 2 - 5 * x5,
                   282 - 7 * x1 - 3 * x2 - 10 * x3 ** 2 - x4 + x5,
                   196 - 23 * x1 - x2 ** 2 - 6 * x6 ** 2 + 8 * x7,
                   -4 * x1 ** 2 - x2 ** 2 + 3 * x1 * x2 - 2 * x3 ** 2 - 5 * x6 + 11 * x7)
    return dict(x=x, f=f, g=g, lbg=0, ubg=INF, x0=[1, 2, 0, 4, 0, 1, 1], f_star=680.6300573)


def hs113(x0=(2, 3, 5, 5, 1, 2, 7, 3, 6, 10)):
    x = ca.SX.sym("x", 10)
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10 = (x[i] for i in range(10))
    f = (x1 ** 2 + x2 ** 2 + x1 * x2 - 14 * x1 - 16 * x2 + (x3 - 10) ** 2 + 4 * (x4 - 5) ** 2 + (x5 - 3) ** 2
         + 2 * (x6 - 1) ** 2 + 5 * x7 ** 2 + 7 * (x8 - 11) ** 2 + 2 * (x9 - 10) ** 2 + (x10 - 7) ** 2 + 45)
    g = ca.vertcat(105 - 4 * x1 - 5 * x2 + 3 * x7 - 9 * x8, -10 * x1 + 8 * x2 + 17 * x7 - 2 * x8,
                   8 * x1 - 2 * x2 - 5 * x9 + 2 * x10 + 12,
                   -3 * (x1 - 2) ** 2 - 4 * (x2 - 3) ** 2 - 2 * x3 ** 2 + 7 * x4 + 120,
                   -5 * x1 ** 2 - 8 * x2 - (x3 - 6) ** 2 + 2 * x4 + 40,
                   -x1 ** 2 - 2 * (x2 - 2) ** 2 + 2 * x1 * x2 - 14 * x5 + 6 * x6,
                   -0.5 * (x1 - 8) ** 2 - 2 * (x2 - 4) ** 2 - 3 * x5 ** 2 + x6 + 30,
                   3 * x1 - 6 * x2 - 12 * (x9 - 8) ** 2 + 7 * x10)
    return dict(x=x, f=f, g=g, lbg=0, ubg=INF, x0=list(x0), f_star=24.3062091)


def hs118():
    """15 variables, 29 linear rows: the rows couple x_i with x_{i+3}, so H + J' S J is banded
    with half-bandwidth 3 in the given order (CasadiNlp checks it)."""
    x = ca.SX.sym("x", 15)
    f = sum(2.3 * x[3 * k] + 1e-4 * x[3 * k] ** 2 + 1.7 * x[3 * k + 1] + 1e-4 * x[3 * k + 1] ** 2
            + 2.2 * x[3 * k + 2] + 1.5e-4 * x[3 * k + 2] ** 2 for k in range(5))
    g, lg, ug = [], [], []
    for j in range(1, 5):
        for i, up in ((0, 13), (1, 14), (2, 13)):
            g.append(x[3 * j + i] - x[3 * j - 3 + i] + 7)
            lg.append(0)
            ug.append(up)
    for k, lo in enumerate((60, 50, 70, 85, 100)):
        g.append(x[3 * k] + x[3 * k + 1] + x[3 * k + 2])
        lg.append(lo)
        ug.append(INF)
    return dict(x=x, f=f, g=ca.vertcat(*g), lbg=lg, ubg=ug, lbx=[8, 43, 3] + [0, 0, 0] * 4,
                ubx=[21, 57, 16] + [90, 120, 60] * 4, x0=[20, 55, 15] + [20, 60, 20] * 4, f_star=664.8204500,
                bandwidth=3)


def maratos(x0=(0.8, 0.6)):
    """The Maratos-effect example (Conn, Gould & Toint, Trust-Region Methods, 2000, on
    min 2 (x1^2 + x2^2 - 1) - x1 on the unit circle) with the circle as the active
    inequality x1^2 + x2^2 >= 1: the optimum (1, 0), f* = -1, multiplier 3/2; a full
    Newton step along the circle raises the violation, so the filter rejects it and a
    second-order correction is taken."""
    x = ca.SX.sym("x", 2)
    return dict(x=x, f=2 * (x[0] ** 2 + x[1] ** 2 - 1) - x[0], g=x[0] ** 2 + x[1] ** 2, lbg=1, ubg=INF,
                x0=list(x0), f_star=-1.0)


def concave():
    """A concave objective on a box: H = -2 I, so H + Sigma is indefinite at the start and
    the inertia correction must act; the minimum is the vertex farthest from (0.1, -0.2):
    (-1, 1), f* = -(1.1^2 + 1.2^2) = -2.65."""
    x = ca.SX.sym("x", 2)
    return dict(x=x, f=-(x[0] - 0.1) ** 2 - (x[1] + 0.2) ** 2, g=None, lbx=-1, ubx=1, x0=[0, 0], f_star=-2.65)


def pseudo_huber():
    """min sqrt(1 + (x - 1)^2) s.t. sqrt(x) >= 0.1, x free: the Newton step from x = 3 is
    -(x - 1)(1 + (x - 1)^2) = -10, to x = -7 where sqrt(x) is NaN: the line search must cut
    the step back (to x = 0.5).  The row is inactive at the optimum x* = 1, f* = 1."""
    x = ca.SX.sym("x", 1)
    return dict(x=x, f=ca.sqrt(1 + (x[0] - 1) ** 2), g=ca.sqrt(x[0]), lbg=0.1, ubg=INF, x0=[3.0], f_star=1.0)


PROBLEMS = {"hs21": hs21, "hs35": hs35, "hs43": hs43, "hs65": hs65, "hs76": hs76, "hs100": hs100, "hs113": hs113,
            "hs118": hs118, "maratos": maratos, "concave": concave, "pseudo_huber": pseudo_huber}


def _nlp(P, **kw) -> CasadiNlp:
    g = P["g"] if P["g"] is not None else ca.SX(0, 1)
    return CasadiNlp(P["x"], P["f"], g, P.get("lbx"), P.get("ubx"), P.get("lbg"), P.get("ubg"),
                     bandwidth=kw.get("bandwidth", P.get("bandwidth")))


def _ipopt(P, oracle="probing"):
    """IPOPT on the same NLP: (f, x, iterations, status)."""
    g = P["g"] if P["g"] is not None else ca.SX(0, 1)
    opts = {"tol": TOL, "print_level": 0, "sb": "yes", "mu_strategy": "adaptive", "mu_oracle": oracle}
    S = ca.nlpsol("reference", "ipopt", {"x": P["x"], "f": P["f"], "g": g}, {"ipopt": opts, "print_time": False})
    kw = {k: P[k] for k in ("lbx", "ubx", "lbg", "ubg") if P.get(k) is not None}
    sol = S(x0=P["x0"], **kw)
    st = S.stats()
    return float(sol["f"]), np.asarray(sol["x"]).ravel(), int(st["iter_count"]), st["return_status"]


def _solve(P, **kw) -> IP.InteriorOutcome:
    return IP.solve(_nlp(P), np.asarray(P["x0"], float), tol=TOL, **kw)


# ------------------------------------------------------------------ the optimum, against IPOPT
@pytest.fixture(scope="module")
def table():
    rows = {}
    for name, make in PROBLEMS.items():
        P = make()
        out = _solve(P)
        f_pr, x_pr, it_pr, st_pr = _ipopt(P, "probing")
        _, _, it_qf, st_qf = _ipopt(P, "quality-function")
        rows[name] = dict(P=P, out=out, f_ipopt=f_pr, x_ipopt=x_pr, it_ipopt=it_pr, st_ipopt=st_pr, it_qf=it_qf,
                          st_qf=st_qf)
    print("\nproblem        f*             interior f       it  IPOPT(probing) it  IPOPT(quality-function) it")
    for name, r in rows.items():
        print(f"{name:12s} {r['P']['f_star']:14.8g} {r['out'].objective:16.10g} {r['out'].iterations:4d}"
              f" {r['f_ipopt']:16.10g} {r['it_ipopt']:4d} {r['it_qf']:6d}")
    return rows


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_each_problem_reaches_its_known_optimum_as_ipopt_does(table, name):
    r = table[name]
    out, f_star = r["out"], r["P"]["f_star"]
    assert out.status == IP.SUCCESS
    assert r["st_ipopt"] == "Solve_Succeeded" and r["st_qf"] == "Solve_Succeeded"
    # the HS values are printed to 8-10 digits; the barrier's offset at tol 1e-8 is below 1e-7
    assert out.objective == pytest.approx(f_star, rel=1e-7, abs=1e-7)
    assert out.objective == pytest.approx(r["f_ipopt"], rel=1e-8, abs=1e-8)
    np.testing.assert_allclose(out.x, r["x_ipopt"], rtol=1e-5, atol=1e-5)
    P = r["P"]
    lbg = np.broadcast_to(np.asarray(P.get("lbg", -INF), float), out.g.shape)
    ubg = np.broadcast_to(np.asarray(P.get("ubg", INF), float), out.g.shape)
    # within the bounds as relaxed (1e-8 max(1, |bound|), W&B eq. (35)) and tol
    assert np.all(out.g >= lbg - 1e-8 * np.maximum(1, np.abs(lbg)) - TOL)
    assert np.all(out.g <= ubg + 1e-8 * np.maximum(1, np.abs(ubg)) + TOL)


def test_the_iteration_counts_are_ipopts_within_a_factor_2(table):
    """Against IPOPT with the same oracle (mu_oracle probing): ours <= 2 x IPOPT's and
    IPOPT's <= 2 x ours, on every problem."""
    for name, r in table.items():
        it, ref = r["out"].iterations, r["it_ipopt"]
        assert it <= 2 * ref and ref <= 2 * it, (name, it, ref)


def test_hs76_meets_its_kkt_conditions_by_hand():
    """x* = (3/11, 23/11, 0, 6/11): only row 1 (<= 5) active, multiplier 5/11; x3 at its
    bound with multiplier -19/11 (CasADi's sign: negative at a lower bound)."""
    out = _solve(hs76())
    np.testing.assert_allclose(out.x, [3 / 11, 23 / 11, 0, 6 / 11], atol=1e-7)
    np.testing.assert_allclose(out.lam_g, [5 / 11, 0, 0], atol=1e-6)
    np.testing.assert_allclose(out.lam_x, [0, 0, -19 / 11, 0], atol=1e-6)


def test_hs118_with_its_bandwidth_stated_and_a_too_narrow_one_refused():
    P = hs118()
    nlp = _nlp(P)
    assert nlp.bandwidth == 3 and isinstance(nlp, BandedNlp)
    assert _nlp(P, bandwidth=None).bandwidth == 14                 # dense
    with pytest.raises(ValueError, match="beyond the bandwidth 2"):
        _nlp(P, bandwidth=2)


# ------------------------------------------------------------------ random banded convex QPs
def _banded_qp(seed: int, n: int = 40, fixed: int = 0):
    """min 1/2 z'Qz + c'z s.t. l <= A z <= u, -1 <= z <= 1: Q diagonally dominant with
    half-bandwidth 2, A's rows over 3 consecutive variables (A'SA half-bandwidth 2), the
    variables z = x[order] in a shuffled order x; ``fixed`` variables held by equal bounds."""
    rng = np.random.default_rng(seed)
    Q = np.diag(2.0 + rng.random(n))
    for k in (1, 2):
        off = rng.uniform(-0.5, 0.5, n - k)
        Q += np.diag(off, k) + np.diag(off, -k)
    c = 2.0 * rng.standard_normal(n)
    m = n // 2
    A = np.zeros((m, n))
    for i in range(m):
        A[i, 2 * i:2 * i + 3] = rng.standard_normal(min(3, n - 2 * i))
    lo = -rng.random(m) * 0.5
    up = lo + rng.random(m) * 0.8
    lbz, ubz = -np.ones(n), np.ones(n)
    for i in rng.choice(n, fixed, replace=False):
        lbz[i] = ubz[i] = rng.uniform(-0.5, 0.5)
    order = rng.permutation(n)                       # z_k = x[order[k]]
    return Q, c, A, lo, up, lbz, ubz, order


def _qp_nlp(Q, c, A, lo, up, lbz, ubz, perm, **kw):
    """The QP in x, z = x[perm] (``kw``: CasadiNlp's bandwidth and order)."""
    n = Q.shape[0]
    x = ca.SX.sym("x", n)
    z = ca.vertcat(*[x[int(i)] for i in perm])
    lbx, ubx = np.empty(n), np.empty(n)
    lbx[perm], ubx[perm] = lbz, ubz
    f = 0.5 * ca.dot(z, ca.mtimes(ca.DM(Q), z)) + ca.dot(ca.DM(c), z)
    return CasadiNlp(x, f, ca.mtimes(ca.DM(A), z), lbx, ubx, lo, up, **kw)


def _slsqp(Q, c, A, lo, up, lbz, ubz):
    """scipy's SLSQP on the QP in z (dense): the independent reference."""
    res = optimize.minimize(lambda z: 0.5 * z @ Q @ z + c @ z, np.clip(np.zeros(Q.shape[0]), lbz, ubz),
                            jac=lambda z: Q @ z + c, method="SLSQP", bounds=list(zip(lbz, ubz, strict=True)),
                            constraints=[{"type": "ineq", "fun": lambda z: A @ z - lo, "jac": lambda z: A},
                                         {"type": "ineq", "fun": lambda z: up - A @ z, "jac": lambda z: -A}],
                            options={"ftol": 1e-12, "maxiter": 1000})
    assert res.success, res.message
    return res.x, res.fun


@pytest.mark.parametrize("seed, fixed", [(0, 0), (1, 0), (4, 5)])
def test_random_banded_qps_match_slsqp_and_their_kkt_conditions(seed, fixed):
    Q, c, A, lo, up, lbz, ubz, order = _banded_qp(seed, fixed=fixed)
    nlp = _qp_nlp(Q, c, A, lo, up, lbz, ubz, order, bandwidth=2, order=order)
    out = IP.solve(nlp, np.zeros(Q.shape[0]), tol=TOL)
    assert out.status == IP.SUCCESS
    z = out.x[order]
    z_ref, f_ref = _slsqp(Q, c, A, lo, up, lbz, ubz)
    assert out.objective == pytest.approx(f_ref, rel=1e-7, abs=1e-8)
    np.testing.assert_allclose(z, z_ref, atol=2e-5)
    # KKT in z, by hand: Qz + c + A' lam_g + lam_z = 0, multipliers of CasADi's signs
    lam_z = out.lam_x[order]
    np.testing.assert_allclose(Q @ z + c + A.T @ out.lam_g + lam_z, 0.0, atol=1e-6)
    Az = A @ z
    assert np.all(Az >= lo - 1e-7) and np.all(Az <= up + 1e-7)
    at_up, at_lo = out.lam_g > 1e-6, out.lam_g < -1e-6              # complementarity
    assert at_up.any() or at_lo.any()
    assert np.all(np.abs(Az[at_up] - up[at_up]) < 1e-6) and np.all(np.abs(Az[at_lo] - lo[at_lo]) < 1e-6)
    free = lbz < ubz
    assert np.all(np.abs(z[free & (lam_z > 1e-6)] - 1.0) < 1e-6)
    assert np.all(np.abs(z[free & (lam_z < -1e-6)] + 1.0) < 1e-6)
    np.testing.assert_array_equal(z[~free], lbz[~free])          # fixed variables stay put


def test_an_infeasible_qp_ends_in_a_failure_status():
    """Seed 2 with 5 variables fixed has no feasible point (scipy's linprog says so): the
    line search finds no step (there is no restoration phase, module docstring)."""
    Q, c, A, lo, up, lbz, ubz, order = _banded_qp(2, fixed=5)
    lp = optimize.linprog(np.zeros(40), A_ub=np.vstack([A, -A]), b_ub=np.concatenate([up, -lo]),
                          bounds=list(zip(lbz, ubz, strict=True)))
    assert lp.status == 2                                           # infeasible
    out = IP.solve(_qp_nlp(Q, c, A, lo, up, lbz, ubz, order, bandwidth=2, order=order), np.zeros(40), tol=TOL)
    assert out.status == "Search_Direction_Becomes_Too_Small"


def test_a_shuffled_qp_is_refused_without_its_order():
    Q, c, A, lo, up, lbz, ubz, order = _banded_qp(0)
    with pytest.raises(ValueError, match="beyond the bandwidth"):
        _qp_nlp(Q, c, A, lo, up, lbz, ubz, order, bandwidth=2)


def test_dense_to_band_is_lapacks_upper_storage():
    M = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 5.0], [3.0, 5.0, 6.0]])
    np.testing.assert_array_equal(dense_to_band(M, 1), [[0.0, 2.0, 5.0], [1.0, 4.0, 6.0]])
    np.testing.assert_array_equal(dense_to_band(M, 2), [[0.0, 0.0, 3.0], [0.0, 2.0, 5.0], [1.0, 4.0, 6.0]])


# ------------------------------------------------------------------ the seldom paths
def test_an_indefinite_hessian_is_regularised():
    """W&B Algorithm IC.  At the start x = (0, 0) every bound is at distance 1 (+ the 1e-8
    relaxation) with dual 1: H + Sigma_x = -2 + 2 / (1 + 1e-8) < 0 on the diagonal, so the
    first factorisation fails and delta_w^0 = 1e-4 makes it positive definite."""
    out = _solve(concave())
    assert out.status == IP.SUCCESS
    np.testing.assert_allclose(out.x, [-1, 1], atol=1e-7)
    assert out.trace[0].delta_w == IP.DELTA_W0
    assert out.regularised >= 1 and out.delta_w_max >= IP.DELTA_W0


def test_a_convex_qp_needs_no_regularisation():
    Q, c, A, lo, up, lbz, ubz, order = _banded_qp(1)
    out = IP.solve(_qp_nlp(Q, c, A, lo, up, lbz, ubz, order, bandwidth=2, order=order), np.zeros(40), tol=TOL)
    assert out.regularised == 0 and out.delta_w_max == 0.0


@pytest.mark.parametrize("x0", [(0.8, 0.6), (np.cos(1.0), np.sin(1.0))])
def test_the_maratos_example_takes_second_order_corrections(x0):
    out = _solve(maratos(x0))
    assert out.status == IP.SUCCESS
    np.testing.assert_allclose(out.x, [1, 0], atol=1e-7)
    assert out.lam_g[0] == pytest.approx(-1.5, abs=1e-6)           # CasADi's sign at a lower bound
    assert out.soc_steps >= 1 and any(r.soc for r in out.trace)


def test_a_convex_qp_takes_no_second_order_correction():
    """Linear rows: a full step never raises the violation."""
    assert _solve(hs35()).soc_steps == 0


def test_a_nan_at_a_trial_point_cuts_the_step_back():
    out = _solve(pseudo_huber())
    assert out.status == IP.SUCCESS
    assert out.invalid_trials >= 1
    assert out.x[0] == pytest.approx(1.0, abs=1e-6)


def test_a_nan_at_the_start_is_a_clean_status():
    x = ca.SX.sym("x", 1)
    out = IP.solve(CasadiNlp(x, ca.sqrt(x[0]) - x[0]), np.array([-1.0]), tol=TOL)
    assert out.status == "Invalid_Number_Detected"
    assert out.iterations == 0


# ------------------------------------------------------------------ the barrier parameter
MU_MIN = min(IP.MU_MIN, TOL / 10)            # the solve's floor of mu


def _monotone_chain(mu: float, mu_min: float = MU_MIN, steps: int = 60) -> list[float]:
    """W&B eq. (7) applied repeatedly from mu."""
    out = [mu]
    for _ in range(steps):
        mu = max(mu_min, min(IP.KAPPA_MU * mu, mu ** IP.THETA_MU))
        out.append(mu)
    return out


def _follows_eq7(mus, mu_min=MU_MIN) -> bool:
    """Each change of mu is one or more applications of W&B eq. (7)."""
    for a, b in zip(mus, mus[1:], strict=False):
        if b != a and not any(np.isclose(b, v, rtol=1e-15) for v in _monotone_chain(a, mu_min)[1:]):
            return False
    return True


def test_the_monotone_mode_follows_eq_7_from_mu_0():
    out = _solve(hs113(), adaptive=False)
    assert out.status == IP.SUCCESS and out.monotone_at == -1
    mus = [r.mu for r in out.trace]
    assert not any(r.free_mode for r in out.trace)
    assert mus[0] in _monotone_chain(IP.MU_INIT)
    assert _follows_eq7(mus)
    assert np.all(np.diff(mus) <= 0)
    # the hand-computed start of the chain: 0.1 -> min(0.02, 0.1^1.5 = 0.0316) = 0.02
    assert _monotone_chain(0.1, 1e-9)[1] == pytest.approx(0.02) and \
        _monotone_chain(0.02, 1e-9)[1] == pytest.approx(0.02 ** 1.5)


def test_the_free_mode_ends_in_the_monotone_mode():
    """From this start of HS 113 an iterate improves on no earlier free-mode iterate in
    objective or violation (IPOPT switches elsewhere): the monotone mode from then on,
    with eq. (7), and the solve still converges."""
    out = _solve(hs113((1.569, 6.149, 3.702, 2.794, 1.25, 3.547, 7.644, 1.829, 1.306, 2.292)))
    assert out.status == IP.SUCCESS
    assert out.objective == pytest.approx(24.3062091, rel=1e-7)
    k = out.monotone_at
    assert k > 0
    assert all(r.free_mode for r in out.trace if r.iteration < k)
    assert not any(r.free_mode for r in out.trace if r.iteration >= k)
    assert _follows_eq7([r.mu for r in out.trace if r.iteration >= k])


class _Stub:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def _point(adaptive=True):
    x = ca.SX.sym("x", 2)
    ip = IP.InteriorPoint(CasadiNlp(x, ca.sumsqr(x), x[0] + x[1], lbx=0, ubx=5, lbg=-INF, ubg=1), TOL, adaptive)
    return ip


def test_the_switch_rule_and_the_monotone_start_by_hand():
    """No progress against a history entry (f >= f_j - gamma_phi theta_j and theta >=
    (1 - gamma_theta) theta_j): the monotone mode from mu = 0.8 mean(d Z) = 0.8 x 0.5."""
    ip = _point()
    ip.history = [(1.0, 0.5)]
    d, Z = np.array([1.0, 2.0]), np.array([0.5, 0.25])
    opt = _Stub(error=lambda mu: 1e9)                      # the barrier problem not solved: no eq. (7) cut
    ip.update_mu(None, 2.0, np.array([0.6]), d, Z, opt)
    assert not ip.free_mode and ip.mu == pytest.approx(0.4)


def test_the_probing_rule_by_hand():
    """Progress in objective: the free mode stays, mu = sigma mean(d Z) with sigma =
    (mu_aff / mu_avg)^3; an affine step halving every d and Z gives mu_aff = mu_avg / 4,
    sigma = 1/64, mu = 0.5 / 64."""
    ip = _point()
    ip.history = [(1.0, 0.5)]
    d, Z = np.array([1.0, 2.0]), np.array([0.5, 0.25])
    aff = _Stub(a_pri=0.5, a_dual=0.5, dd=-d, dZ=-Z)
    newton = _Stub(direction=lambda r3, mu, tau: aff)
    ip.update_mu(newton, 0.5, np.array([0.6]), d, Z, _Stub(error=lambda mu: 1e9))
    assert ip.free_mode
    assert ip.mu == pytest.approx(0.5 / 64, rel=1e-15)
    assert ip.mu_max == pytest.approx(IP.MU_MAX_FACTOR * 0.5)


# ------------------------------------------------------------------ the pieces, by hand
def test_the_bound_push_of_section_3_6():
    """p_L = min(kappa_1 max(1, |x_L|), kappa_2 (x_U - x_L)), kappa_1 = kappa_2 = 0.01."""
    v = np.array([-1.0, 5.0, 0.599, 0.3, 7.0])
    lo = np.array([2.0, -INF, 0.0, -INF, -INF])
    hi = np.array([50.0, 5.0, 0.6, INF, INF])
    # 2 + min(0.02, 0.48); 5 - min(0.05, inf); 0.6 - min(0.01, 0.006); free; free
    np.testing.assert_allclose(IP.push_inside(v, lo, hi), [2.02, 4.95, 0.594, 0.3, 7.0], rtol=1e-15)
    # a large bound: the push is relative to it (0.01 x 200)
    np.testing.assert_allclose(IP.push_inside(np.array([150.0]), np.array([-INF]), np.array([200.0])), [150.0])
    np.testing.assert_allclose(IP.push_inside(np.array([199.0]), np.array([-INF]), np.array([200.0])), [198.0])


def test_the_fraction_to_the_boundary_rule_of_eq_15():
    v, dv = np.array([1.0, 2.0, 0.5]), np.array([-2.0, 1.0, -0.1])
    # min(1, 0.99 x 1 / 2, 0.99 x 0.5 / 0.1) = 0.495
    assert IP.max_step(v, dv, 0.99) == pytest.approx(0.495, rel=1e-15)
    assert IP.max_step(v, np.array([0.0, 1.0, 3.0]), 0.99) == 1.0
    assert IP.max_step(v, np.array([-0.1, 0.0, 0.0]), 0.99) == 1.0            # 9.9 capped at 1
    # the step lands at (1 - tau) of the distance
    a = IP.max_step(v, dv, 0.99)
    assert np.min((v + a * dv) / v) == pytest.approx(0.01, rel=1e-12)

"""The solver contract, for every NLP solver of the project (the banded interior-point method
of ocp.solvers.interior, plain and bordered, and IPOPT through CasADi):

* on return, the scaled optimality error of Wächter & Biegler 2006 eq. (5) (s_max = 100,
  eq. (6)), computed here from the returned x and multipliers alone (not the solver's own
  figure), is within the tolerance asked for;
* the iteration counts are IPOPT's within a factor 2 on the textbook set (Hock &
  Schittkowski's problems with equality rows here; tests/test_interior_problems.py has the
  inequality ones);
* a warm start (the previous solution's primal-dual point) is never worse than a cold
  start from the same primal point, and a shifted receding-horizon step warm-started takes
  at most half a cold step's iterations.

The equality rows and the bordered band (the Schur complement of the banded block) are
new paths of the interior method: the HS problems with equality rows (W. Hock, K.
Schittkowski, Test Examples for Nonlinear Programming Codes, Springer 1981; the optimal
values as listed there) are solved with the plain band and with every variable in the
border (the Schur complement is then the whole matrix), and a banded QP with two variables
coupled to all others against scipy's SLSQP.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy import optimize

from cvtplan.ocp.solvers import interior as IP
from cvtplan.ocp.solvers.banded import CasadiNlp

TOL = 1e-8
INF = np.inf
S_MAX = 100.0           # W&B, after eq. (6)
RELAX = 1e-8            # W&B eq. (35): bounds relaxed by 1e-8 max(1, |bound|) (IPOPT's bound_relax_factor)


# ------------------------------------------------------------------ problems with equality rows
def hs6():
    x = ca.SX.sym("x", 2)
    return dict(x=x, f=(1 - x[0]) ** 2, g=10 * (x[1] - x[0] ** 2), lbg=0, ubg=0, x0=[-1.2, 1], f_star=0.0)


def hs7():
    x = ca.SX.sym("x", 2)
    return dict(x=x, f=ca.log(1 + x[0] ** 2) - x[1], g=(1 + x[0] ** 2) ** 2 + x[1] ** 2 - 4, lbg=0, ubg=0,
                x0=[2, 2], f_star=-np.sqrt(3))


def hs39():
    x = ca.SX.sym("x", 4)
    return dict(x=x, f=-x[0], g=ca.vertcat(x[1] - x[0] ** 3 - x[2] ** 2, x[0] ** 2 - x[1] - x[3] ** 2), lbg=0,
                ubg=0, x0=[2] * 4, f_star=-1.0)


def hs40():
    x = ca.SX.sym("x", 4)
    return dict(x=x, f=-x[0] * x[1] * x[2] * x[3],
                g=ca.vertcat(x[0] ** 3 + x[1] ** 2 - 1, x[0] ** 2 * x[3] - x[2], x[3] ** 2 - x[1]), lbg=0, ubg=0,
                x0=[0.8] * 4, f_star=-0.25)


def hs42():
    x = ca.SX.sym("x", 4)
    return dict(x=x, f=(x[0] - 1) ** 2 + (x[1] - 2) ** 2 + (x[2] - 3) ** 2 + (x[3] - 4) ** 2,
                g=ca.vertcat(x[0] - 2, x[2] ** 2 + x[3] ** 2 - 2), lbg=0, ubg=0, x0=[1] * 4,
                f_star=28 - 10 * np.sqrt(2))


def hs48():
    x = ca.SX.sym("x", 5)
    return dict(x=x, f=(x[0] - 1) ** 2 + (x[1] - x[2]) ** 2 + (x[3] - x[4]) ** 2,
                g=ca.vertcat(ca.sum1(x) - 5, x[2] - 2 * (x[3] + x[4]) + 3), lbg=0, ubg=0, x0=[3, 5, -3, 2, -2],
                f_star=0.0)


def hs61():
    x = ca.SX.sym("x", 3)
    return dict(x=x, f=4 * x[0] ** 2 + 2 * x[1] ** 2 + 2 * x[2] ** 2 - 33 * x[0] + 16 * x[1] - 24 * x[2],
                g=ca.vertcat(3 * x[0] - 2 * x[1] ** 2 - 7, 4 * x[0] - x[2] ** 2 - 11), lbg=0, ubg=0, x0=[0] * 3,
                f_star=-143.6461422)


def hs71():
    """Inequality, equality and bounds together."""
    x = ca.SX.sym("x", 4)
    return dict(x=x, f=x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2],
                g=ca.vertcat(x[0] * x[1] * x[2] * x[3], ca.sumsqr(x)), lbg=[25, 40], ubg=[INF, 40], lbx=1, ubx=5,
                x0=[1, 5, 5, 1], f_star=17.0140173)


def hs77():
    x = ca.SX.sym("x", 5)
    return dict(x=x, f=(x[0] - 1) ** 2 + (x[0] - x[1]) ** 2 + (x[2] - 1) ** 2 + (x[3] - 1) ** 4 + (x[4] - 1) ** 6,
                g=ca.vertcat(x[0] ** 2 * x[3] + ca.sin(x[3] - x[4]) - 2 * np.sqrt(2),
                             x[1] + x[2] ** 4 * x[3] ** 2 - 8 - np.sqrt(2)), lbg=0, ubg=0, x0=[2] * 5,
                f_star=0.24150513)


def hs79():
    x = ca.SX.sym("x", 5)
    return dict(x=x, f=(x[0] - 1) ** 2 + (x[0] - x[1]) ** 2 + (x[1] - x[2]) ** 2 + (x[2] - x[3]) ** 4
                + (x[3] - x[4]) ** 4,
                g=ca.vertcat(x[0] + x[1] ** 2 + x[2] ** 3 - 2 - 3 * np.sqrt(2), x[1] - x[2] ** 2 + x[3] + 2
                             - 2 * np.sqrt(2), x[0] * x[4] - 2), lbg=0, ubg=0, x0=[2] * 5, f_star=0.0787768209)


def hs76():
    """Inequality rows only (for the contract on both kinds of row)."""
    x = ca.SX.sym("x", 4)
    f = (x[0] ** 2 + 0.5 * x[1] ** 2 + x[2] ** 2 + 0.5 * x[3] ** 2 - x[0] * x[2] + x[2] * x[3] - x[0] - 3 * x[1]
         + x[2] - x[3])
    g = ca.vertcat(x[0] + 2 * x[1] + x[2] + x[3], 3 * x[0] + x[1] + 2 * x[2] - x[3], x[1] + 4 * x[2])
    return dict(x=x, f=f, g=g, lbg=[-INF, -INF, 1.5], ubg=[5, 4, INF], lbx=0, ubx=INF, x0=[0.5] * 4,
                f_star=-103 / 22)


PROBLEMS = {"hs6": hs6, "hs7": hs7, "hs39": hs39, "hs40": hs40, "hs42": hs42, "hs48": hs48, "hs61": hs61,
            "hs71": hs71, "hs76": hs76, "hs77": hs77, "hs79": hs79}


def _bounds(P, key, n, fill):
    return np.broadcast_to(np.asarray(P.get(key, fill) if P.get(key) is not None else fill, float), (n,)).copy()


def _arrays(P):
    n, m = int(P["x"].numel()), int(P["g"].numel())
    return (_bounds(P, "lbx", n, -INF), _bounds(P, "ubx", n, INF), _bounds(P, "lbg", m, -INF),
            _bounds(P, "ubg", m, INF))


# ------------------------------------------------------------------ the solvers, one interface
def _interior(P, border=False, warm=None, x0=None):
    n = int(P["x"].numel())
    lbx, ubx, lbg, ubg = _arrays(P)
    nlp = CasadiNlp(P["x"], P["f"], P["g"], lbx, ubx, lbg, ubg, border=n if border else 0)
    out = IP.solve(nlp, np.asarray(P["x0"] if x0 is None else x0, float), tol=TOL, warm=warm)
    return dict(x=out.x, lam_x=out.lam_x, lam_g=out.lam_g, f=out.objective, iterations=out.iterations,
                ok=out.status == IP.SUCCESS)


def _ipopt(P, warm=None, x0=None):
    opts = {"tol": TOL, "print_level": 0, "sb": "yes", "mu_strategy": "adaptive", "mu_oracle": "probing"}
    kw = {}
    if warm is not None:
        opts |= {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                 "warm_start_slack_bound_push": 1e-6, "mu_init": 1e-6}
        kw = {"lam_x0": warm[0], "lam_g0": warm[1]}
    S = ca.nlpsol("reference", "ipopt", {"x": P["x"], "f": P["f"], "g": P["g"]}, {"ipopt": opts, "print_time": False})
    lbx, ubx, lbg, ubg = _arrays(P)
    sol = S(x0=P["x0"] if x0 is None else x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kw)
    st = S.stats()
    return dict(x=np.asarray(sol["x"]).ravel(), lam_x=np.asarray(sol["lam_x"]).ravel(),
                lam_g=np.asarray(sol["lam_g"]).ravel(), f=float(sol["f"]), iterations=int(st["iter_count"]),
                ok=st["return_status"] == "Solve_Succeeded")


SOLVERS = {"interior": _interior, "interior-bordered": lambda P, **kw: _interior(P, border=True, **kw),
           "ipopt": _ipopt}


def scaled_optimality_error(P, x, lam_x, lam_g) -> float:
    """W&B eq. (5) with mu = 0 at (x, lam_x, lam_g), from the problem's own derivatives:
    max(dual infeasibility / s_d, primal infeasibility, complementarity / s_c), s_d and s_c of
    eq. (6) (s_max = 100).  Multipliers in CasADi's signs (lam > 0 at an upper bound); the
    bounds as relaxed by W&B eq. (35) (what both solvers solve); each side's complementarity
    is its part of the multiplier times its distance to that side."""
    xs, f, g = P["x"], P["f"], P["g"]
    grad = np.asarray(ca.Function("gr", [xs], [ca.gradient(f, xs)])(x)).ravel()
    J = np.asarray(ca.Function("J", [xs], [ca.jacobian(g, xs)])(x))
    gx = np.asarray(ca.Function("g", [xs], [g])(x)).ravel()
    lbx, ubx, lbg, ubg = _arrays(P)
    eq = lbg == ubg
    relax = (lambda b, sign: np.where(np.isfinite(b), b + sign * RELAX * np.maximum(1.0, np.abs(b)), b))
    lbx_r, ubx_r = relax(lbx, -1), relax(ubx, +1)
    lbg_r, ubg_r = np.where(eq, lbg, relax(lbg, -1)), np.where(eq, ubg, relax(ubg, +1))
    dual = np.max(np.abs(grad + J.T @ lam_g + lam_x), initial=0.0)
    primal = max(np.max(np.maximum(gx - ubg_r, 0.0), initial=0.0), np.max(np.maximum(lbg_r - gx, 0.0), initial=0.0),
                 np.max(np.abs(gx - lbg)[eq], initial=0.0))
    zl, zu = np.maximum(-lam_x, 0.0), np.maximum(lam_x, 0.0)
    yl, yu = np.maximum(-lam_g, 0.0), np.maximum(lam_g, 0.0)
    with np.errstate(invalid="ignore"):
        comp = [np.where(np.isfinite(lbx_r), zl * (x - lbx_r), 0.0), np.where(np.isfinite(ubx_r), zu * (ubx_r - x), 0.0),
                np.where(np.isfinite(lbg_r) & ~eq, yl * (gx - lbg_r), 0.0),
                np.where(np.isfinite(ubg_r) & ~eq, yu * (ubg_r - gx), 0.0)]
    n_bounds = int(np.sum(np.isfinite(lbx)) + np.sum(np.isfinite(ubx)) + np.sum(np.isfinite(lbg) & ~eq)
                   + np.sum(np.isfinite(ubg) & ~eq))
    z_sum = float(np.sum(np.abs(lam_x)) + np.sum(np.abs(lam_g[~eq])))
    s_d = max(S_MAX, (np.sum(np.abs(lam_g)) + np.sum(np.abs(lam_x))) / max(lam_g.size + n_bounds, 1)) / S_MAX
    s_c = max(S_MAX, z_sum / max(n_bounds, 1)) / S_MAX
    compl = max((float(np.max(np.abs(c), initial=0.0)) for c in comp), default=0.0)
    return max(dual / s_d, primal, compl / s_c)


@pytest.fixture(scope="module")
def runs():
    return {(name, s): SOLVERS[s](make()) for name, make in PROBLEMS.items() for s in SOLVERS}


@pytest.mark.parametrize("solver", list(SOLVERS))
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_on_return_the_scaled_optimality_error_is_within_tol(runs, name, solver):
    r = runs[(name, solver)]
    P = PROBLEMS[name]()
    assert r["ok"]
    # IPOPT checks its own error on its gradient-scaled problem (nlp_scaling_method): allowed 10x here
    limit = TOL * (10.0 if solver == "ipopt" else 1.0) * (1.0 + 1e-6)
    assert scaled_optimality_error(P, r["x"], r["lam_x"], r["lam_g"]) <= limit
    assert r["f"] == pytest.approx(P["f_star"], rel=1e-7, abs=1e-7)


@pytest.mark.parametrize("solver", ["interior", "interior-bordered"])
def test_the_iterations_are_ipopts_within_a_factor_2(runs, solver):
    for name in PROBLEMS:
        it, ref = runs[(name, solver)]["iterations"], runs[(name, "ipopt")]["iterations"]
        assert it <= 2 * ref and ref <= 2 * it, (name, it, ref)


def test_the_bordered_band_takes_the_same_steps_as_the_band(runs):
    """Every variable in the border: the Schur complement is the whole matrix; the iterates
    differ only by rounding, so the optimum is the same to the tolerance."""
    for name in PROBLEMS:
        a, b = runs[(name, "interior")], runs[(name, "interior-bordered")]
        np.testing.assert_allclose(a["x"], b["x"], atol=1e-6, err_msg=name)


def test_the_multiplier_of_an_equality_row_by_hand():
    """HS 42's first row x1 = 2: with x1 fixed the rest is min (x3 - 3)^2 + (x4 - 4)^2 on the
    circle x3^2 + x4^2 = 2, x* = (2, 2, 3 sqrt(2)/5, 4 sqrt(2)/5); stationarity in x1 gives
    2 (x1 - 1) + y1 = 0, y1 = -2; in x3: 2 (x3 - 3) + 2 y2 x3 = 0, y2 = 3 / x3 - 1 = 5/sqrt(2) - 1."""
    r = _interior(hs42())
    np.testing.assert_allclose(r["x"], [2, 2, 0.6 * np.sqrt(2), 0.8 * np.sqrt(2)], atol=1e-8)
    np.testing.assert_allclose(r["lam_g"], [-2.0, 5 / np.sqrt(2) - 1], atol=1e-7)


# ------------------------------------------------------------------ a bordered QP against SLSQP
def _bordered_qp(seed: int, n: int = 30, nz: int = 2):
    """min 1/2 x'Qx + c'x + 1/2 |z|^2 + z' B x s.t. l <= A x + E z <= u, -1 <= x, z <= 1,
    A x + E z = e on the last row: Q tridiagonal and diagonally dominant, A's rows over 2
    consecutive x, B and E dense (z couples every variable: the border)."""
    rng = np.random.default_rng(seed)
    Q = np.diag(3.0 + rng.random(n)) + np.diag(rng.uniform(-0.5, 0.5, n - 1), 1)
    Q = np.triu(Q) + np.triu(Q, 1).T
    c = 2.0 * rng.standard_normal(n)
    B = 0.3 * rng.standard_normal((nz, n))
    m = n // 2
    A = np.zeros((m, n))
    for i in range(m):
        A[i, 2 * i:2 * i + 2] = rng.standard_normal(2)
    E = 0.5 * rng.standard_normal((m, nz))
    lo = -rng.random(m) * 0.5
    up = lo + 0.2 + rng.random(m) * 0.6
    lo[-1] = up[-1] = 0.1                               # one equality row
    K = np.block([[Q, B.T], [B, np.eye(nz)]])
    C = np.hstack([A, E])
    return K, np.concatenate([c, np.zeros(nz)]), C, lo, up


def test_a_bordered_qp_matches_slsqp():
    K, c, C, lo, up = _bordered_qp(3)
    n = K.shape[0]
    x = ca.SX.sym("x", n)
    f = 0.5 * ca.dot(x, ca.mtimes(ca.DM(K), x)) + ca.dot(ca.DM(c), x)
    nlp = CasadiNlp(x, f, ca.mtimes(ca.DM(C), x), -1.0, 1.0, lo, up, bandwidth=1, border=2)
    assert nlp.bandwidth == 1 and nlp.border == 2
    out = IP.solve(nlp, np.zeros(n), tol=TOL)
    assert out.status == IP.SUCCESS
    eq = lo == up
    res = optimize.minimize(lambda z: 0.5 * z @ K @ z + c @ z, np.zeros(n), jac=lambda z: K @ z + c, method="SLSQP",
                            bounds=[(-1, 1)] * n,
                            constraints=[{"type": "ineq", "fun": lambda z: (C @ z - lo)[~eq], "jac": lambda z: C[~eq]},
                                         {"type": "ineq", "fun": lambda z: (up - C @ z)[~eq], "jac": lambda z: -C[~eq]},
                                         {"type": "eq", "fun": lambda z: (C @ z - lo)[eq], "jac": lambda z: C[eq]}],
                            options={"ftol": 1e-13, "maxiter": 1000})
    assert res.success
    np.testing.assert_allclose(out.x, res.x, atol=2e-6)
    assert out.objective == pytest.approx(res.fun, rel=1e-7)          # SLSQP's own accuracy (ftol)
    # KKT by hand: K x + c + C' lam_g + lam_x = 0
    np.testing.assert_allclose(K @ out.x + c + C.T @ out.lam_g + out.lam_x, 0.0, atol=1e-7)
    assert abs(C[-1] @ out.x - 0.1) < 1e-9


def test_a_too_narrow_band_with_a_border_is_refused():
    K, c, C, lo, up = _bordered_qp(3)
    x = ca.SX.sym("x", K.shape[0])
    f = 0.5 * ca.dot(x, ca.mtimes(ca.DM(K), x)) + ca.dot(ca.DM(c), x)
    with pytest.raises(ValueError, match="beyond the bandwidth"):
        CasadiNlp(x, f, ca.mtimes(ca.DM(C), x), -1.0, 1.0, lo, up, bandwidth=1, border=1)


# ------------------------------------------------------------------ warm never worse than cold
@pytest.mark.parametrize("solver", list(SOLVERS))
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_a_warm_start_is_never_worse_than_a_cold_one(runs, name, solver):
    """From the solution: with its multipliers (warm) at most the cold start's iterations
    from the same primal point, and the same optimum."""
    P = PROBLEMS[name]()
    r = runs[(name, solver)]
    if solver == "ipopt":
        warm = _ipopt(P, warm=(r["lam_x"], r["lam_g"]), x0=r["x"])
        cold = _ipopt(P, x0=r["x"])
    else:
        w = IP.WarmStart(r["lam_x"], r["lam_g"])
        warm = SOLVERS[solver](P, warm=w, x0=r["x"])
        cold = SOLVERS[solver](P, x0=r["x"])
    assert warm["ok"] and cold["ok"]
    assert warm["iterations"] <= cold["iterations"], (warm["iterations"], cold["iterations"])
    assert warm["f"] == pytest.approx(r["f"], rel=1e-8, abs=1e-8)


def test_a_warm_start_keeps_the_multipliers_it_is_given_inside():
    """WarmStart: the bound duals start at the split of lam_x pushed to at least mult_push and
    mu_init / distance, x only bound_push inside its bounds: a start at the solution of
    min (x1 - 2)^2 + (x2 + 3)^2 on x1 <= 1, x2 >= -1 (x* = (1, -1), lam_x = (2, -4)) converges
    in one or two iterations, fewer than from the cold start at the same point."""
    x = ca.SX.sym("x", 2)
    nlp = CasadiNlp(x, (x[0] - 2) ** 2 + (x[1] + 3) ** 2, None, [-INF, -1.0], [1.0, INF])
    cold = IP.solve(nlp, np.array([1.0, -1.0]), tol=TOL)
    warm = IP.solve(nlp, np.array([1.0, -1.0]), tol=TOL, warm=IP.WarmStart(np.array([2.0, -4.0]), np.zeros(0)))
    assert cold.status == warm.status == IP.SUCCESS
    np.testing.assert_allclose(warm.x, [1.0, -1.0], atol=1e-8)
    np.testing.assert_allclose(warm.lam_x, [2.0, -4.0], rtol=1e-7)
    assert warm.iterations <= 2 and warm.iterations <= cold.iterations

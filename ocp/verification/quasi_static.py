"""Quasi-static analysis: steady driving at each speed, no ratio-rate limit, no inertia.

For the direct-drive robot the ratio is fixed; for the CVT robot the ratio in
[ratio_min, ratio_max] that minimises battery power under the voltage and current limits
is found exactly: eq. (5) has a kink at GR = 1 (|ln GR|), so each smooth branch
[ratio_min, 1] and [1, ratio_max] is searched on its own (a log-spaced grid, then a
Brent-style refinement, parabolic steps safeguarded by golden-section ones, to 1e-10 in
ln GR, with the constraint boundary located by bisection when it binds), and GR = 1 itself is a candidate.  A ratio reported as 1.0 on
the plateau of Fig. 4 is exactly 1.0.  Everything is vectorised over the speeds.
With another CVT efficiency model (``cvt.efficiency_model`` "constant" or "table") no kink
is assumed: one bounded search over the whole ratio range (:func:`_any_model_optimum`).

The pointwise optimum is also the lower bound the optimal control problem is checked
against (``quasi_static_bound_J`` in plan.json).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.models.terrain import Terrain

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_STEP = 1.0 - _GOLDEN      # a golden-section step: this fraction of the larger side
_MAX_REFINE = 40
_FINE_POINTS = 65     # the fine grid across two grid steps where no grid point is feasible
_GRID_PER_BRANCH = 24
_TOL_LOG = 1e-10


def _evaluate(cfg, speed, ratio, force, accel):
    op = PT.operating_point_from_force(cfg, speed, force, ratio, accel)
    i_max = cfg.motor.max_current_A
    v_max = cfg.motor.max_voltage_V
    violation = np.fmax(op["motor_voltage_V"] - v_max, 0.0) / v_max
    if np.isfinite(i_max):
        violation = violation + np.fmax(op["motor_current_A"] - i_max, 0.0) / i_max
    return op["battery_power_W"], violation


def _objective(cfg, speed, ratio, force, accel):
    """Battery power, +inf where a limit is violated (ratios broadcast against speeds)."""
    p, viol = _evaluate(cfg, speed, ratio, force, accel)
    return np.where(viol > 0, np.inf, p), viol


def _branch_optimum(cfg, v, f, a, lo_log, hi_log, refine=True):
    """Best feasible ln(ratio) on [lo_log, hi_log] for each speed (vectorised).

    Returns (log_ratio, power) with power = inf where the branch has no feasible ratio.
    """
    return _branch_optimum_grid(cfg, v, f, a, lo_log, hi_log, _GRID_PER_BRANCH, refine)


def _branch_optimum_grid(cfg, v, f, a, lo_log, hi_log, points, refine=True):
    """:func:`_branch_optimum` with ``points`` grid points (``refine`` False: the best grid
    point, which decides feasibility the same way)."""
    n = v.size
    grid = np.linspace(lo_log, hi_log, points)
    vv, ff, aa = (np.broadcast_to(x[:, None], (n, grid.size)) for x in (v, f, a))
    pw, viol = _objective(cfg, vv, np.exp(grid)[None, :], ff, aa)
    k = np.argmin(pw, axis=1)
    best = pw[np.arange(n), k]
    x_best = grid[k]
    lo = grid[np.clip(k - 1, 0, grid.size - 1)]
    hi = grid[np.clip(k + 1, 0, grid.size - 1)]
    # A feasible window narrower than the grid step lies next to the grid point of least
    # violation: where no grid point is feasible, fine grids zoom in around the least
    # violation (each across two steps of the previous one) until a feasible point shows
    # or the step is below _TOL_LOG, so feasibility does not depend on the grid's spacing.
    none = np.flatnonzero(~np.isfinite(best))
    if none.size:
        kv = np.argmin(viol[none], axis=1)
        a0, a1 = grid[np.clip(kv - 1, 0, grid.size - 1)], grid[np.clip(kv + 1, 0, grid.size - 1)]
        span = np.linspace(0.0, 1.0, _FINE_POINTS)[None, :]
        while none.size and np.max(a1 - a0) > _TOL_LOG:
            fine = a0[:, None] + (a1 - a0)[:, None] * span
            pf, vf = _objective(cfg, v[none, None], np.exp(fine), f[none, None], a[none, None])
            rows = np.arange(none.size)
            kf = np.argmin(pf, axis=1)
            found = np.isfinite(pf[rows, kf])
            idx, kk = none[found], kf[found]
            best[idx] = pf[found, kk]
            x_best[idx] = fine[found, kk]
            lo[idx] = fine[found, np.clip(kk - 1, 0, _FINE_POINTS - 1)]
            hi[idx] = fine[found, np.clip(kk + 1, 0, _FINE_POINTS - 1)]
            kv = np.argmin(vf[~found], axis=1)
            fine, keep = fine[~found], np.arange((~found).sum())
            a0, a1 = fine[keep, np.clip(kv - 1, 0, _FINE_POINTS - 1)], fine[keep, np.clip(kv + 1, 0, _FINE_POINTS - 1)]
            none = none[~found]
    ok = np.isfinite(best)
    if not refine:
        return np.where(ok, x_best, np.nan), np.where(ok, best, np.inf)

    def feasible(x, i=slice(None)):
        return np.isfinite(_objective(cfg, v[i], np.exp(x), f[i], a[i])[0])

    # Where a neighbour is infeasible, move that end of the bracket to the limit boundary
    # (bisection on just those points).
    for end in ("lo", "hi"):
        e = lo if end == "lo" else hi
        bad = np.flatnonzero(ok & ~feasible(e))
        if bad.size:
            inner, outer = x_best[bad], e[bad]
            for _ in range(60):
                mid = 0.5 * (inner + outer)
                ok_mid = feasible(mid, bad)
                inner = np.where(ok_mid, mid, inner)
                outer = np.where(ok_mid, outer, mid)
            e = e.copy()
            e[bad] = inner
        if end == "lo":
            lo = e
        else:
            hi = e

    # Brent-style refinement on each bracket (objective unimodal there): successive
    # parabolic interpolation through the three best points, a golden-section step where
    # the parabola is unusable, on the points not yet converged (step or bracket below
    # _TOL_LOG, or the bracket's values equal to rounding).
    # Where a bracket end is already the best of the three (the optimum on a limit
    # boundary found by the bisection, or a branch end), that end is the answer.
    f1 = _objective(cfg, v, np.exp(lo), f, a)[0]
    f3 = _objective(cfg, v, np.exp(hi), f, a)[0]
    f2 = np.where(ok, best, np.inf)
    x2 = x_best.copy()
    # a bracket end as good as the middle: probe _TOL_LOG inside that end; no better there
    # means the minimum is within the tolerance of the end (unimodal), else that probe is
    # the bracket's new middle
    end_lo, end_hi = ok & (f1 <= f2) & (f1 <= f3), ok & (f3 <= f2) & (f3 < f1)
    for end, flag in (("lo", end_lo), ("hi", end_hi)):
        idx = np.flatnonzero(flag)
        if idx.size:
            e = (lo if end == "lo" else hi)[idx]
            probe = e + (_TOL_LOG if end == "lo" else -_TOL_LOG)
            fp = _objective(cfg, v[idx], np.exp(probe), f[idx], a[idx])[0]
            fe = (f1 if end == "lo" else f3)[idx]
            inner = fp < fe
            x2[idx] = np.where(inner, probe, e)
            f2[idx] = np.where(inner, fp, fe)
            flag[idx] = ~inner                       # done at the end
    with np.errstate(invalid="ignore"):          # inf - inf where a point has no feasible ratio
        flat0 = np.maximum(f1, f3) - f2 <= 8 * np.finfo(float).eps * np.abs(f2)
    act = np.flatnonzero(ok & ~end_lo & ~end_hi & (hi - lo > _TOL_LOG) & ~flat0)
    x1, x3, y1, y2, y3, xm = lo[act], hi[act], f1[act], f2[act], f3[act], x2[act]
    for _ in range(_MAX_REFINE):
        if act.size == 0:
            break
        d1, d3 = xm - x1, xm - x3
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # unusable: golden below
            num = d1 * d1 * (y2 - y3) - d3 * d3 * (y2 - y1)
            den = d1 * (y2 - y3) - d3 * (y2 - y1)
            xp = xm - 0.5 * num / den
        wide_right = x3 - xm > xm - x1
        golden = xm + _GOLDEN_STEP * np.where(wide_right, x3 - xm, x1 - xm)
        xn = np.where(np.isfinite(xp) & (xp > x1) & (xp < x3), xp, golden)
        small = np.abs(xn - xm) < 0.5 * _TOL_LOG
        xn = np.where(small, xm + np.where(wide_right, 0.5, -0.5) * _TOL_LOG, xn)
        fn = _objective(cfg, v[act], np.exp(xn), f[act], a[act])[0]
        better, left = fn < y2, xn < xm
        # the new bracket: (x1, xn, xm) or (xn, xm, x3) left of xm; (xm, xn, x3) or (x1, xm, xn) right
        x1, y1 = (np.where(left & ~better, xn, np.where(~left & better, xm, x1)),
                  np.where(left & ~better, fn, np.where(~left & better, y2, y1)))
        x3, y3 = (np.where(left & better, xm, np.where(~left & ~better, xn, x3)),
                  np.where(left & better, y2, np.where(~left & ~better, fn, y3)))
        xm, y2 = np.where(better, xn, xm), np.where(better, fn, y2)
        x2[act], f2[act] = xm, y2
        # done: a tiny step, a tiny bracket, or a bracket flat to rounding (no parabola or
        # golden step can then place the minimum better: standstill, or converged)
        with np.errstate(invalid="ignore"):
            flat = np.maximum(y1, y3) - y2 <= 8 * np.finfo(float).eps * np.abs(y2)
        keep = ~(small | (x3 - x1 < _TOL_LOG) | flat)
        act, x1, x3, y1, y2, y3, xm = act[keep], x1[keep], x3[keep], y1[keep], y2[keep], y3[keep], xm[keep]
    x, px = x2, f2                  # the refinement's best point and its value (tracked)
    # keep the grid point if refinement did not improve (e.g. flat or boundary cases)
    use_grid = ~(px <= best)
    x = np.where(use_grid, x_best, x)
    px = np.where(use_grid, best, px)
    return np.where(ok, x, np.nan), np.where(ok, px, np.inf)


def optimal_ratio(cfg: Configuration, terrain: Terrain, speed_m_s, accel_m_s2=0.0, grade_percent=0.0):
    """The battery-power-minimising CVT ratio at each speed, and whether any ratio is feasible.

    Returns (ratio, feasible); where infeasible the ratio is the one of least limit
    violation (so an initial guess or a report can still use it).
    """
    v = np.atleast_1d(np.asarray(speed_m_s, dtype=float))
    a = np.broadcast_to(np.asarray(accel_m_s2, dtype=float), v.shape).astype(float)
    g = np.broadcast_to(np.asarray(grade_percent, dtype=float), v.shape).astype(float)
    force = np.broadcast_to(PT.traction_force_N(cfg, terrain, v, a, g), v.shape).astype(float)
    return optimal_ratio_for_force(cfg, v, force, a)


def optimal_ratio_for_force(cfg: Configuration, speed_m_s, force_N, accel_m_s2=0.0, refine: bool = True):
    """:func:`optimal_ratio` for given traction forces (1-D arrays of equal length).

    ``accel_m_s2`` enters only the rotor-inertia term (pass 0 for the inertia-free bound).
    ``refine`` False: the best point of the log-spaced grid only (the same feasibility,
    the ratio within one grid step; for a feasibility check or a starting point).
    """
    v = np.asarray(speed_m_s, dtype=float).ravel()
    f = np.broadcast_to(np.asarray(force_N, dtype=float), v.shape).astype(float).ravel()
    a = np.broadcast_to(np.asarray(accel_m_s2, dtype=float), v.shape).astype(float).ravel()
    if v.size > _CHUNK:  # in chunks: the (points x grid) temporaries stay in cache (1.5x faster)
        parts = [_optimal_ratio_1d(cfg, v[i:i + _CHUNK], f[i:i + _CHUNK], a[i:i + _CHUNK], refine)
                 for i in range(0, v.size, _CHUNK)]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    return _optimal_ratio_1d(cfg, v, f, a, refine)


#: Points per vectorised call of the optimum (measured best between 2k and 60k).
_CHUNK = 8192


def _optimal_ratio_1d(cfg: Configuration, v, f, a, refine=True):
    rmin, rmax = cfg.ratio_bounds
    if not cfg.has_cvt:
        _, viol = _evaluate(cfg, v, 1.0, f, a)
        return np.ones_like(v), viol <= 0
    cands_x, cands_p = [], []
    lo, hi = np.log(rmin), np.log(rmax)
    if cfg.cvt.efficiency_model != "paper":
        return _any_model_optimum(cfg, v, f, a, lo, hi, refine)
    if lo < 0:
        x, p = _branch_optimum(cfg, v, f, a, lo, min(hi, 0.0), refine)
        cands_x.append(x), cands_p.append(p)
    if hi > 0:
        x, p = _branch_optimum(cfg, v, f, a, max(lo, 0.0), hi, refine)
        cands_x.append(x), cands_p.append(p)
    if lo <= 0 <= hi:
        p1, _ = _objective(cfg, v, 1.0, f, a)
        cands_x.append(np.zeros_like(v)), cands_p.append(p1)
    X, P = np.array(cands_x), np.array(cands_p)
    k = np.argmin(P, axis=0)
    if lo <= 0 <= hi:
        # prefer exactly 1.0 (last candidate) when it ties with a branch end to rounding
        p_one = P[-1]
        near = np.isfinite(p_one) & (p_one <= P.min(axis=0) * (1 + 1e-13) + 1e-12)
        k = np.where(near, P.shape[0] - 1, k)
    best_x = X[k, np.arange(v.size)]
    feasible = np.isfinite(P[k, np.arange(v.size)])
    if (~feasible).any():
        grid = np.linspace(lo, hi, 400)
        idx = np.where(~feasible)[0]
        _, viol = _evaluate(cfg, v[idx, None], np.exp(grid)[None, :], f[idx, None], a[idx, None])
        best_x[idx] = grid[np.argmin(viol, axis=1)]
    ratio = np.exp(best_x)
    ratio[best_x == 0.0] = 1.0
    return ratio, feasible


#: Grid points over the whole ratio range for a CVT efficiency other than eq. (5)'s.
_GRID_ANY_MODEL = 2 * _GRID_PER_BRANCH


def _any_model_optimum(cfg: Configuration, v, f, a, lo, hi, refine=True):
    """The optimum for any CVT efficiency model (a constant, a table): no kink is assumed.

    A bounded search over ln(ratio) in [lo, hi]: a grid of :data:`_GRID_ANY_MODEL` points,
    then the golden-section refinement of :func:`_branch_optimum` around the best grid
    point (the objective is assumed unimodal between the best point's grid neighbours).
    """
    x, p = _branch_optimum_grid(cfg, v, f, a, lo, hi, _GRID_ANY_MODEL, refine)
    feasible = np.isfinite(p)
    if (~feasible).any():
        grid = np.linspace(lo, hi, 400)
        idx = np.where(~feasible)[0]
        _, viol = _evaluate(cfg, v[idx, None], np.exp(grid)[None, :], f[idx, None], a[idx, None])
        x = x.copy()
        x[idx] = grid[np.argmin(viol, axis=1)]
    return np.exp(x), feasible


def steady_state(cfg: Configuration, terrain: Terrain, speed_m_s, accel_m_s2=0.0, grade_percent=0.0):
    """The operating point with the best ratio (direct drive: its only ratio) at each speed.

    Adds ``cvt_ratio`` and ``feasible`` to the dict of :func:`cvtplan.models.powertrain.operating_point`.
    """
    v = np.atleast_1d(np.asarray(speed_m_s, dtype=float))
    ratio, feasible = optimal_ratio(cfg, terrain, v, accel_m_s2, grade_percent)
    op = PT.operating_point(cfg, terrain, v, ratio, accel_m_s2, grade_percent)
    op = {k: np.asarray(np.broadcast_to(val, v.shape), dtype=float) for k, val in op.items()}
    op["cvt_ratio"] = ratio
    op["feasible"] = feasible
    return op


def last_true(pred, inside: float, outside: float, points: int = 129, tol: float = 1e-11) -> float:
    """The edge of ``pred`` between ``inside`` (true) and ``outside`` (false).

    A vectorised bisection: each round evaluates ``pred`` at ``points`` speeds across the
    bracket at once (one call of the vectorised optimum) and keeps the sub-interval where
    it turns false; ``pred`` is assumed to change once in the bracket.  Returns the last
    point known true, within ``tol`` of the edge.
    """
    for _ in range(40):
        if abs(outside - inside) <= tol:
            break
        x = np.linspace(inside, outside, points)
        ok = np.asarray(pred(x), dtype=bool)
        ok[0] = True  # inside is true by construction
        if ok.all():  # the edge is at ``outside`` itself, or pred is not monotone here
            return float(outside)
        k = int(np.argmin(ok))
        inside, outside = float(x[k - 1]), float(x[k])
    return float(inside)


#: Speeds scanned between the low-speed floor and ``upper_m_s`` by :func:`top_speed_m_s`.
TOP_SPEED_SCAN_POINTS = 257
#: The highest speed any top-speed or drivable-speed search looks at (m/s): half the
#: missions' 100 m/s cap, far beyond any ground robot this model describes.
TOP_SPEED_CAP_M_S = 50.0


def top_speed_m_s(cfg: Configuration, terrain: Terrain, grade_percent=0.0, upper_m_s=TOP_SPEED_CAP_M_S,
                  accel_m_s2=0.0):
    """The highest steady speed drivable within the voltage and current limits (0 if none).

    ``accel_m_s2`` asks instead for the highest speed at which that acceleration is
    possible (used to report infeasible mission spans).

    A scan of :data:`TOP_SPEED_SCAN_POINTS` speeds from ``robot.low_speed_floor_m_s`` to
    ``upper_m_s`` in one vectorised call of :func:`optimal_ratio`, then :func:`last_true`
    between the last feasible scanned speed and the next one (to 1e-12 m/s): about 8
    calls of the optimum instead of 60 bisection steps.  The scan copes with a robot that
    cannot crawl at the floor speed but can drive faster (a current limit against the
    large low-speed force of eq. (1)), where a bisection from the floor would report 0.
    It assumes feasibility does not come back between two scanned speeds beyond the last
    feasible one (one feasible band at the high end, as the voltage limit gives).
    """
    def feasible(v):
        v = np.asarray(v, dtype=float)
        return optimal_ratio(cfg, terrain, v, accel_m_s2, grade_percent)[1]

    grid = np.linspace(cfg.robot.low_speed_floor_m_s, upper_m_s, TOP_SPEED_SCAN_POINTS)
    ok = np.asarray(feasible(grid), dtype=bool)
    if not ok.any():
        return 0.0
    k = int(np.flatnonzero(ok)[-1])
    if k == grid.size - 1:
        return float(upper_m_s)
    return last_true(feasible, float(grid[k]), float(grid[k + 1]), tol=1e-12)


@dataclass(frozen=True)
class Curves:
    """Quasi-static curves of both robots on one terrain (the data of Figs. 2-4)."""

    terrain: str
    speeds_m_s: np.ndarray
    direct: dict
    cvt: dict
    top_speed_direct_m_s: float
    top_speed_cvt_m_s: float


def curves(configs: dict[str, Configuration], terrain: Terrain, speeds_m_s) -> Curves:
    v = np.asarray(speeds_m_s, dtype=float)
    return Curves(
        terrain=terrain.name,
        speeds_m_s=v,
        direct=steady_state(configs["direct"], terrain, v),
        cvt=steady_state(configs["cvt"], terrain, v),
        top_speed_direct_m_s=top_speed_m_s(configs["direct"], terrain),
        top_speed_cvt_m_s=top_speed_m_s(configs["cvt"], terrain),
    )

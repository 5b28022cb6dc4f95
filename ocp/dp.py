"""Dynamic programming over a ratio grid: an independent check of the collocation optimum.

The schedule is piecewise linear between the mission's time knots with knot ratios on a
grid of ``n_ratios`` values (1.0 always among them, the kink of eq. 5).  The cost of a
transition r_i -> r_j over interval k is the Peukert energy of that linear segment,
integrated with ``quadrature_points`` Gauss-Legendre points (independent of the
collocation scheme), +inf if it breaks the rate, voltage or current limit at any of them.
Backward recursion over the intervals, vectorised over (from, to) pairs.  The DP optimum
is the best schedule on the grid, so it is an upper bound on the continuous optimum that
tightens as the grid is refined.

Grid error.  With levels spaced dlog = ln(ratio_max / ratio_min) / (n_ratios - 1) in ln GR,
the DP optimum exceeds the continuous one by O(dlog^2) relative where the optimum is
interior (a smooth minimum), and by O(dlog) where the grid cannot follow a rate-limited
ramp exactly; measured on the test missions: < 1e-4 relative at 161 levels without rate
limit and < 2e-3 with a 0.05 /s limit (:data:`GRID_ERROR_NOTE`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import battery as BAT
from models import powertrain as PT
from models.design import Configuration

from .problem import MissionData, terrain_arrays

#: The grid error the tests hold the DP to (relative, above the collocation optimum).
GRID_ERROR_NOTE = "DP on a ratio grid: above the continuous optimum by < 1e-4 (161 levels, no rate limit), " \
                  "< 2e-3 (rate-limited)"


@dataclass(frozen=True)
class DPResult:
    battery_energy_J: float
    knot_ratio: np.ndarray
    ratio_grid: np.ndarray


def ratio_grid(cfg: Configuration, n_ratios: int) -> np.ndarray:
    lo, hi = np.log(cfg.cvt.ratio_min), np.log(cfg.cvt.ratio_max)
    g = np.exp(np.linspace(lo, hi, n_ratios))
    return np.unique(np.concatenate([g, [1.0]]) if lo < 0 < hi else g)


#: Intervals whose transition costs are evaluated in one numpy call (memory ~ chunk x
#: levels x window x quadrature points x 8 bytes x the temporaries of the physics).
_CHUNK_POINTS = 2_000_000


def solve_dp(cfg: Configuration, mission: MissionData, n_ratios: int = 81,
             quadrature_points: int = 4, initial_ratio: float | None = None) -> DPResult:
    """The best knot schedule on the ratio grid (exact segment energies, see module doc).

    Vectorised: the ratio-rate limit allows from level i only the levels within a window
    of +-w levels (w from the smallest level spacing and the longest interval), so the
    transition costs of a chunk of intervals are one (intervals, levels, window, points)
    evaluation of the physics, and the backward recursion is a sliding-window minimum
    over the levels per interval.  Without a rate limit the window is every level.
    """
    grid = ratio_grid(cfg, n_ratios)
    if initial_ratio is not None:
        grid = np.unique(np.concatenate([grid, [initial_ratio]]))
    G = grid.size
    xg, wg = np.polynomial.legendre.leggauss(quadrature_points)
    tau, wq = 0.5 * (xg + 1.0), 0.5 * wg
    t, v = mission.time_s, mission.speed_m_s
    n = t.size - 1
    h = np.diff(t)
    acc = np.diff(v) / h
    ter = terrain_arrays(mission.terrain[:-1])
    rate_max = cfg.cvt.max_ratio_rate_per_s
    if np.isfinite(rate_max):  # the most levels any level can reach within one interval
        reach = rate_max * float(np.max(h)) * (1 + 1e-12)
        up = np.searchsorted(grid, grid + reach, side="right") - 1 - np.arange(G)
        down = np.arange(G) - np.searchsorted(grid, grid - reach, side="left")
        w = int(max(up.max(), down.max()))
    else:
        w = G - 1
    if 2 * w + 1 >= G:  # the window covers every level: all pairs
        to = np.broadcast_to(np.arange(G)[None, :], (G, G))
    else:
        to = np.arange(G)[:, None] + np.arange(-w, w + 1)[None, :]    # (G, W) destination level
    W = to.shape[1]
    valid = (to >= 0) & (to < G)
    to_c = np.clip(to, 0, G - 1)
    r_from = grid[:, None]
    r_to = grid[to_c]
    chunk = max(1, _CHUNK_POINTS // (G * W * tau.size))
    cost_to_go = np.zeros(G)
    choice = np.zeros((n, G), dtype=np.int32)
    for c1 in range(n, 0, -chunk):
        ks = np.arange(max(0, c1 - chunk), c1)
        stage = _stage_costs(cfg, ter, mission, v, h, acc, ks, tau, wq, r_from, r_to, rate_max)
        stage = np.where(valid[None], stage, np.inf)
        for i in range(ks.size - 1, -1, -1):
            total = stage[i] + cost_to_go[to_c]                       # (G, W)
            best = np.argmin(total, axis=1)
            choice[ks[i]] = to_c[np.arange(G), best]
            cost_to_go = total[np.arange(G), best]
    if initial_ratio is None:
        start = int(np.argmin(cost_to_go))
    else:  # the planner's given initial ratio (ocp.problem), put on the grid
        start = int(np.argmin(np.abs(grid - initial_ratio)))
    if not np.isfinite(cost_to_go[start]):
        raise ValueError("dynamic programming found no feasible schedule on this ratio grid")
    path = np.empty(n + 1, dtype=np.int64)
    path[0] = start
    for k in range(n):
        path[k + 1] = choice[k, path[k]]
    return DPResult(float(cost_to_go[start]), grid[path], grid)


def _stage_costs(cfg, ter, mission, v, h, acc, ks, tau, wq, r_from, r_to, rate_max):
    """Peukert energy of the linear segment r_from -> r_to over each interval of ``ks``,
    +inf where a limit breaks at a quadrature point: shape (len(ks), G, W)."""
    K = ks.size
    hk = h[ks][:, None, None, None]
    vp = (v[ks][:, None] + tau[None, :] * (v[ks + 1] - v[ks])[:, None])[:, None, None, :]   # (K,1,1,q)
    ak = acc[ks][:, None, None, None]
    gk = mission.grade_percent[ks][:, None, None, None]
    tk = _Rows(ter.k_m_s2[ks][:, None, None, None], ter.b_m2_s3[ks][:, None, None, None])
    force = PT.traction_force_N(cfg, tk, vp, ak, gk)
    rf, rt = r_from[None, :, :, None], r_to[None, :, :, None]
    r = rf + tau[None, None, None, :] * (rt - rf)                     # (1,G,W,q)
    u = (rt - rf) / hk                                                # (K,G,W,1)
    op = PT.operating_point_from_force(cfg, vp, force, r, ak, u)
    ok = op["motor_voltage_V"] <= cfg.motor.max_voltage_V
    if np.isfinite(cfg.motor.max_current_A):
        ok = ok & (op["motor_current_A"] <= cfg.motor.max_current_A)
    soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
    soc = np.broadcast_to(soc, (K,) + r.shape[1:3] + (tau.size,))
    stage = hk[..., 0] * np.sum(wq * soc, axis=-1)
    stage = np.where(np.broadcast_to(ok, soc.shape).all(axis=-1), stage, np.inf)
    if np.isfinite(rate_max):
        stage = np.where(np.abs(u[..., 0]) <= rate_max * (1 + 1e-12), stage, np.inf)
    return stage


@dataclass(frozen=True)
class _Rows:
    k_m_s2: np.ndarray
    b_m2_s3: np.ndarray


class _Scalar:
    """Terrain constants of one interval, from the arrays of all intervals."""

    def __init__(self, ter, k):
        self.k_m_s2 = float(ter.k_m_s2[k])
        self.b_m2_s3 = float(ter.b_m2_s3[k])

"""Dynamic programming over a ratio grid: an independent check of the collocation optimum.

The schedule is piecewise linear between the mission's time knots with knot ratios on a
grid of ``n_ratios`` values (1.0 always among them, the kink of eq. 5).  The cost of a
transition r_i -> r_j over interval k is the Peukert energy of that linear segment,
integrated with ``quadrature_points`` Gauss-Legendre points (independent of the
collocation scheme), +inf if it breaks the rate, voltage or current limit at any of them.
Backward recursion over the intervals, vectorised over (from, to) pairs.  The DP optimum
is the best schedule on the grid, so it is an upper bound on the continuous optimum that
tightens as the grid is refined.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models import battery as BAT
from models import powertrain as PT
from models.design import Configuration

from .problem import MissionData, terrain_arrays


@dataclass(frozen=True)
class DPResult:
    battery_energy_J: float
    knot_ratio: np.ndarray
    ratio_grid: np.ndarray


def ratio_grid(cfg: Configuration, n_ratios: int) -> np.ndarray:
    lo, hi = np.log(cfg.cvt.ratio_min), np.log(cfg.cvt.ratio_max)
    g = np.exp(np.linspace(lo, hi, n_ratios))
    return np.unique(np.concatenate([g, [1.0]]) if lo < 0 < hi else g)


def solve_dp(cfg: Configuration, mission: MissionData, n_ratios: int = 81,
             quadrature_points: int = 4, initial_ratio: float | None = None) -> DPResult:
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
    r_from = grid[:, None, None]
    r_to = grid[None, :, None]
    cost_to_go = np.zeros(G)
    choice = np.zeros((n, G), dtype=np.int64)
    rate_max = cfg.cvt.max_ratio_rate_per_s
    for k in range(n - 1, -1, -1):
        vp = v[k] + tau * (v[k + 1] - v[k])                       # (q,)
        force = PT.traction_force_N(cfg, _Scalar(ter, k), vp, acc[k], mission.grade_percent[k])
        r = r_from + tau[None, None, :] * (r_to - r_from)          # (G, G, q)
        u = (r_to - r_from) / h[k]
        op = PT.operating_point_from_force(cfg, vp[None, None, :], force[None, None, :], r, acc[k], u)
        ok = op["motor_voltage_V"] <= cfg.motor.max_voltage_V
        if np.isfinite(cfg.motor.max_current_A):
            ok &= op["motor_current_A"] <= cfg.motor.max_current_A
        soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
        stage = h[k] * np.sum(wq * soc, axis=-1)
        stage = np.where(ok.all(axis=-1), stage, np.inf)
        if np.isfinite(rate_max):
            stage = np.where(np.abs(u[..., 0]) <= rate_max * (1 + 1e-12), stage, np.inf)
        total = stage + cost_to_go[None, :]
        choice[k] = np.argmin(total, axis=1)
        cost_to_go = total[np.arange(G), choice[k]]
    if initial_ratio is None:
        start = int(np.argmin(cost_to_go))
    else:  # the planner's given initial ratio (ocp.problem), put on the grid
        start = int(np.argmin(np.abs(grid - initial_ratio)))
    if not np.isfinite(cost_to_go[start]):
        raise ValueError("dynamic programming found no feasible schedule on this ratio grid")
    path = [start]
    for k in range(n):
        path.append(int(choice[k, path[-1]]))
    return DPResult(float(cost_to_go[start]), grid[np.array(path)], grid)


class _Scalar:
    """Terrain constants of one interval, from the arrays of all intervals."""

    def __init__(self, ter, k):
        self.k_m_s2 = float(ter.k_m_s2[k])
        self.b_m2_s3 = float(ter.b_m2_s3[k])

"""Dynamic programming over a ratio grid: an independent check of the collocation optimum.

The schedule is piecewise linear between the mission's time knots with knot ratios on a
grid of ``n_ratios`` values (1.0 always among them, the kink of eq. 5), each step within
the ratio-rate limit.  Two recursions (``method``):

* ``"nodes"`` (the default): the cost of interval k's segment r_i -> r_j is the
  trapezoid h_k (c_k^+(r_i) + c_k^-(r_j)) / 2 of the Peukert power at its two ends
  (the interval's speeds there, its acceleration, no ratio change), +inf where a limit
  breaks at an end; with rotor inertia plus the first-order cost of the ratio change,
  h_k (c_u^+(r_i) + c_u^-(r_j)) / 2 * u with c_u the power's slope in the ratio rate
  (a finite difference) and u = (r_j - r_i) / h_k.  So 2 N G physics evaluations (4 with
  inertia) and one windowed minimum per step.  Intervals into or out of standstill,
  where the motors switch on inside the segment, take the exact segment cost below.
  Where the end costs do not depend on the ratio (standstill), a 1e-9 J tie-breaker
  per level changed keeps the ratio still.  The chosen schedule's energy is then
  integrated exactly (``quadrature_points`` Gauss-Legendre points per segment, with the
  ratio rate and rotor inertia): that is the reported energy, the true energy of a
  feasible schedule.  Against the exact recursion on the same grid: within 5e-5 on the
  test missions (tests/test_dp.py);
* ``"segments"``: the exact segment energy of every transition (that quadrature, +inf if
  a limit breaks at any of its points) in the recursion itself, vectorised over
  (from, to) pairs: the best schedule on the grid by the exact energy, G W q physics
  evaluations per interval (W the reachable levels).

Either way the DP optimum is an upper bound on the continuous optimum that tightens as
the grid is refined.

Grid error.  With levels spaced dlog = ln(ratio_max / ratio_min) / (n_ratios - 1) in ln GR,
the DP optimum exceeds the continuous one by O(dlog^2) relative where the optimum is
interior (a smooth minimum), and by O(dlog) where the grid cannot follow a rate-limited
ramp exactly; measured on the test missions: < 1e-4 relative at 161 levels without rate
limit and < 2e-3 with a 0.05 /s limit (:data:`GRID_ERROR_NOTE`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.ocp.formulation.problem import MissionData, terrain_arrays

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


#: Physics points (intervals x levels x window x quadrature points) evaluated in one numpy
#: call by the exact segment costs; memory ~ this x 8 bytes x the temporaries of the physics
#: (about 25).  One interval with more points than this is evaluated in blocks of levels.
CHUNK_POINTS = 1_000_000

#: Memory the DP may use, in bytes: a larger problem is refused before any work
#: (:func:`check_dp_size`), naming its estimate, this cap and the option to lower.
MAX_DP_BYTES = 2 * 1024 ** 3
#: What one (levels x window) cell of the recursion holds at once (its index, mask, bias,
#: ratio-change, total and slope arrays and their temporaries), bytes; with
#: :data:`FIXED_BYTES` (the chunked physics evaluations) and the choice table (levels x
#: intervals, 2 bytes each) it is :func:`dp_memory_bytes`.  Measured peaks (ru_maxrss
#: above the process before the DP) are below this estimate (tests/test_hardening_inputs.py).
_CELL_BYTES = 96
FIXED_BYTES = 400 * 1024 ** 2


def _levels_window(cfg: Configuration, mission: MissionData, n_ratios: int,
                   initial_ratio: float | None) -> tuple[int, int]:
    """(levels G, window W) of :func:`solve_dp` on this problem, without building anything."""
    grid = ratio_grid(cfg, n_ratios)
    if initial_ratio is not None:
        grid = np.unique(np.concatenate([grid, [initial_ratio]]))
    w = _window(grid, cfg.cvt.max_ratio_rate_per_s, np.diff(mission.time_s))
    return int(grid.size), 2 * w + 1


def dp_memory_bytes(levels: int, window: int, intervals: int) -> int:
    """The DP's memory estimate for ``levels`` ratio levels (G), a reachable window of
    ``window`` levels (W, at most 2 G - 1) and ``intervals`` intervals (N), in bytes:
    G W x :data:`_CELL_BYTES` + N (G + 1) x 2 (the choice table and the backtracked path)
    + N x 4 quadrature points x 8 bytes x 30 (the exact energy of the chosen schedule)
    + :data:`FIXED_BYTES`."""
    return int(levels * window * _CELL_BYTES + intervals * (levels + 1) * 2 + intervals * 4 * 8 * 30
               + FIXED_BYTES)


def _gb(n: float) -> str:
    return f"{n / 1024 ** 3:.2f} GB" if n < 1024 ** 4 else f"{n / 1024 ** 4:.3g} TB"


def check_dp_size(cfg: Configuration, mission: MissionData, n_ratios: int,
                  initial_ratio: float | None = None) -> int:
    """The memory estimate (bytes) of :func:`solve_dp` on this problem; an InputError naming
    it, the cap :data:`MAX_DP_BYTES` and the largest ``--dp-levels`` that fits when it is
    over the cap.  Cheap: nothing of the size of the problem is built."""
    n = int(mission.time_s.size - 1)
    G, W = _levels_window(cfg, mission, n_ratios, initial_ratio)
    need = dp_memory_bytes(G, W, n)
    if need <= MAX_DP_BYTES:
        return need
    lo, hi = 2, int(n_ratios)  # the largest level count within the cap (the window grows with it)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        g, w = _levels_window(cfg, mission, mid, initial_ratio)
        lo, hi = (mid, hi) if dp_memory_bytes(g, w, n) <= MAX_DP_BYTES else (lo, mid)
    fits = (f"lower --dp-levels (PlanOptions.dp_levels) to at most {lo}" if lo >= 3 else
            "no level count fits: plan fewer intervals (a shorter mission, or a larger --max-interval)")
    raise InputError(f"--method dp: {int(n_ratios)} ratio levels on {n} intervals need about {_gb(need)} of "
                     f"memory, more than the DP's cap of {_gb(MAX_DP_BYTES)}: {fits}, or use the "
                     "collocation method (the default)")


def solve_dp(cfg: Configuration, mission: MissionData, n_ratios: int = 81,
             quadrature_points: int = 4, initial_ratio: float | None = None,
             method: str = "nodes") -> DPResult:
    """The best knot schedule on the ratio grid (see the module docstring for ``method``).

    ``method="nodes"``: :func:`_solve_nodes`.  ``method="segments"``, below:
    Vectorised: the ratio-rate limit allows from level i only the levels within a window
    of +-w levels (w from the smallest level spacing and the longest interval), so the
    transition costs of a chunk of intervals are one (intervals, levels, window, points)
    evaluation of the physics, and the backward recursion is a sliding-window minimum
    over the levels per interval.  Without a rate limit the window is every level.
    """
    check_dp_size(cfg, mission, n_ratios, initial_ratio)
    grid = ratio_grid(cfg, n_ratios)
    if initial_ratio is not None:
        grid = np.unique(np.concatenate([grid, [initial_ratio]]))
    if method == "nodes":
        return _solve_nodes(cfg, mission, grid, quadrature_points, initial_ratio)
    if method != "segments":
        raise ValueError(f"method {method!r}: must be 'nodes' or 'segments'")
    G = grid.size
    xg, wg = np.polynomial.legendre.leggauss(quadrature_points)
    tau, wq = 0.5 * (xg + 1.0), 0.5 * wg
    t, v = mission.time_s, mission.speed_m_s
    n = t.size - 1
    h = np.diff(t)
    acc = np.diff(v) / h
    ter = terrain_arrays(mission.terrain[:-1])
    rate_max = cfg.cvt.max_ratio_rate_per_s
    w = _window(grid, rate_max, h)
    if 2 * w + 1 >= G:  # the window covers every level: all pairs
        to = np.broadcast_to(np.arange(G)[None, :], (G, G))
    else:
        to = np.arange(G)[:, None] + np.arange(-w, w + 1)[None, :]    # (G, W) destination level
    W = to.shape[1]
    valid = (to >= 0) & (to < G)
    to_c = np.clip(to, 0, G - 1)
    r_from = grid[:, None]
    r_to = grid[to_c]
    chunk = max(1, CHUNK_POINTS // (G * W * tau.size))
    cost_to_go = np.zeros(G)
    choice = np.zeros((n, G), dtype=np.int16 if G < 32000 else np.int32)
    for c1 in range(n, 0, -chunk):
        ks = np.arange(max(0, c1 - chunk), c1)
        stage = _exact_stages(cfg, ter, mission, v, h, acc, ks, tau, wq, r_from, r_to, rate_max)
        stage[:, ~valid] = np.inf
        for i in range(ks.size - 1, -1, -1):
            total = stage[i] + cost_to_go[to_c]                       # (G, W)
            best = np.argmin(total, axis=1)
            choice[ks[i]] = to_c[np.arange(G), best]
            cost_to_go = total[np.arange(G), best]
    cost, knots = _backtrack(cost_to_go, choice, grid, initial_ratio)
    return DPResult(cost, knots, grid)


def _window(grid: np.ndarray, rate_max: float, h: np.ndarray) -> int:
    """The most levels any level can reach within one interval under the rate limit (all
    of them without one)."""
    G = grid.size
    if not np.isfinite(rate_max):
        return G - 1
    reach = rate_max * float(np.max(h)) * (1 + 1e-12)
    up = np.searchsorted(grid, grid + reach, side="right") - 1 - np.arange(G)
    down = np.arange(G) - np.searchsorted(grid, grid - reach, side="left")
    return min(int(max(up.max(), down.max())), G - 1)


def _backtrack(cost_to_go: np.ndarray, choice: np.ndarray, grid: np.ndarray,
               initial_ratio: float | None) -> tuple[float, np.ndarray]:
    """The optimal start (the given initial ratio put on the grid, else the best level),
    its cost and the knot ratios of the recursion's choices from there."""
    if initial_ratio is None:
        start = int(np.argmin(cost_to_go))
    else:  # the planner's given initial ratio (ocp.formulation.problem), on the grid
        start = int(np.argmin(np.abs(grid - initial_ratio)))
    if not np.isfinite(cost_to_go[start]):
        raise ValueError("dynamic programming found no feasible schedule on this ratio grid")
    path = np.empty(choice.shape[0] + 1, dtype=np.int64)
    path[0] = start
    for k in range(choice.shape[0]):
        path[k + 1] = choice[k, path[k]]
    return float(cost_to_go[start]), grid[path]


def _within_limits(cfg: Configuration, op: dict) -> np.ndarray:
    """Voltage (and, when set, current) within the motor's limits at each operating point."""
    ok = op["motor_voltage_V"] <= cfg.motor.max_voltage_V
    if np.isfinite(cfg.motor.max_current_A):
        ok = ok & (op["motor_current_A"] <= cfg.motor.max_current_A)
    return ok


def _soc_rate_W(cfg: Configuration, op: dict):
    """The Peukert state-of-charge power of each operating point (eqs. 14-16)."""
    return BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)


#: Knots x levels evaluated in one numpy call by the node recursion.
_CHUNK_NODES = 400_000
#: Bytes of the per-step-length reach masks the node recursion keeps (at least one); a
#: mission with more distinct interval lengths recomputes the others at each step.
_MASK_CACHE_BYTES = 64 * 1024 ** 2

#: The node recursion's tie-breaker, J per level changed in one step: where the end costs
#: do not depend on the ratio (standstill) every level ties, and without it the schedule
#: would wander there and then ramp from an arbitrary ratio into motion.  Far above the
#: rounding of the cost-to-go (1e-16 of it) and far below the energies the grid resolves.
TIE_J_PER_LEVEL = 1e-9

#: The ratio-rate step (1/s) of the finite difference d(power)/d(rate) (rotor inertia).
_DU = 1e-4


def _nearest_min(V: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """For every level i: the j minimising V[j] + lam |i - j|, and that minimum (O(G):
    prefix and suffix minima of V[j] -+ lam j)."""
    G = V.size
    j = np.arange(G)
    a = V - lam * j                                     # j <= i: a[j] + lam i
    ca_ = np.minimum.accumulate(a)
    arg_a = np.maximum.accumulate(np.where(a <= ca_, j, 0))
    b = (V + lam * j)[::-1]                             # j >= i: b[j] - lam i
    cb = np.minimum.accumulate(b)[::-1]
    rj = j[::-1]
    arg_b = np.minimum.accumulate(np.where(b <= np.minimum.accumulate(b), rj, G - 1))[::-1]
    left, right = ca_ + lam * j, cb - lam * j
    use_left = left <= right
    return np.where(use_left, arg_a, arg_b), np.where(use_left, left, right)


def _node_costs(cfg, ter, mission, v, acc, ks, speed_at, grid, rate_per_s):
    """Peukert power (W) at the level ratios, for intervals ``ks`` with the speed at one end
    (``speed_at`` = 0: start, 1: end) and the ratio rate ``rate_per_s``; +inf where a limit
    breaks: (K, G)."""
    vk = (v[ks] if speed_at == 0 else v[ks + 1])[:, None]
    ak = acc[ks][:, None]
    tk = _Rows(ter.k_m_s2[ks][:, None], ter.b_m2_s3[ks][:, None])
    force = PT.traction_force_N(cfg, tk, vk, ak, mission.grade_percent[ks][:, None])
    op = PT.operating_point_from_force(cfg, vk, force, grid[None, :], ak, rate_per_s)
    ok = _within_limits(cfg, op)
    return np.where(ok, np.broadcast_to(_soc_rate_W(cfg, op), ok.shape), np.inf)


def _solve_nodes(cfg, mission, grid, quadrature_points, initial_ratio) -> DPResult:
    """The node recursion of the module docstring, then the chosen schedule's exact energy."""
    G = grid.size
    t, v = mission.time_s, mission.speed_m_s
    n = t.size - 1
    h = np.diff(t)
    acc = np.diff(v) / h
    ter = terrain_arrays(mission.terrain[:-1])
    rate_max = cfg.cvt.max_ratio_rate_per_s
    limited = np.isfinite(rate_max)
    inertia = cfg.motor.rotor_inertia_kg_m2 > 0.0
    # the reachable levels of each level: a window of offsets -w..w, masked per step length
    w = _window(grid, rate_max, h)
    to = np.arange(G)[:, None] + np.arange(-w, w + 1)[None, :]                # (G, W)
    to_c = np.clip(to, 0, G - 1)
    inside = (to >= 0) & (to < G)
    bias = TIE_J_PER_LEVEL * np.abs(np.arange(-w, w + 1))[None, :]         # see TIE_J_PER_LEVEL
    dgrid = grid[to_c] - grid[:, None]                                      # (G, W) ratio change
    step_masks: dict = {}
    # intervals where two end values do not describe the segment, into or out of standstill
    # (the motors switch on inside): exact segment costs there
    vs = cfg.robot.standstill_speed_m_s
    exact = (np.minimum(v[:-1], v[1:]) < vs) & (np.maximum(v[:-1], v[1:]) >= vs)
    xg, wg = np.polynomial.legendre.leggauss(quadrature_points)
    tau, wq = 0.5 * (xg + 1.0), 0.5 * wg
    choice = np.zeros((n, G), dtype=np.int16 if G < 32000 else np.int32)
    cost_to_go = np.zeros(G)
    rows = np.arange(G)
    chunk = max(1, _CHUNK_NODES // G)
    per_call = max(1, CHUNK_POINTS // (G * min(G, to.shape[1]) * tau.size))  # exact intervals per call

    def exact_stages(group):
        """The exact segment costs of intervals ``group`` on the window, (len, G, W); a window
        wider than the grid (no rate limit) evaluates each (from, to) pair once."""
        if to.shape[1] <= G:
            return _exact_stages(cfg, ter, mission, v, h, acc, group, tau, wq, grid[:, None], grid[to_c], rate_max)
        pairs = _exact_stages(cfg, ter, mission, v, h, acc, group, tau, wq, grid[:, None],
                              np.broadcast_to(grid[None, :], (G, G)), rate_max)
        return pairs[:, rows[:, None], to_c]
    max_masks = max(1, _MASK_CACHE_BYTES // (8 * G * to.shape[1]))
    for c1 in range(n, 0, -chunk):
        ks = np.arange(max(0, c1 - chunk), c1)
        c_start = _node_costs(cfg, ter, mission, v, acc, ks, 0, grid, 0.0)
        c_end = _node_costs(cfg, ter, mission, v, acc, ks, 1, grid, 0.0)
        if inertia:  # d(power)/d(ratio rate) at the ends: the rotor inertia of a ratio change
            d_start = _slope(_node_costs(cfg, ter, mission, v, acc, ks, 0, grid, _DU), c_start)
            d_end = _slope(_node_costs(cfg, ter, mission, v, acc, ks, 1, grid, _DU), c_end)
        # this chunk's exact intervals, latest first, evaluated a few at a time as the
        # recursion reaches them (all at once they could take gigabytes)
        pending = ks[exact[ks]][::-1].tolist()
        stages: dict = {}
        for i in range(ks.size - 1, -1, -1):
            k = ks[i]
            base = step_masks.get(h[k])
            if base is None:                     # the tie-breaker, +inf where out of reach
                reach = rate_max * h[k] * (1 + 1e-12) if limited else np.inf
                base = np.where(inside & (np.abs(dgrid) <= reach), bias, np.inf)
                if len(step_masks) < max_masks:  # kept for the next step of this length
                    step_masks[h[k]] = base
            if exact[k]:
                if k not in stages:
                    group = np.array(pending[:per_call])
                    del pending[:per_call]
                    stages = dict(zip(group.tolist(), exact_stages(group), strict=True))
                tot = stages.pop(k) + base
                tot += cost_to_go[to_c]
                offset = 0.0
            elif not limited and not inertia:
                half = 0.5 * h[k]
                best, value = _nearest_min(half * c_end[i] + cost_to_go, TIE_J_PER_LEVEL)
                choice[k] = best
                cost_to_go = half * c_start[i] + value
                continue
            else:
                half = 0.5 * h[k]
                tot = np.take(half * c_end[i] + cost_to_go, to_c)
                tot += base
                if inertia:  # h/2 (dP/du(start) + dP/du(end)) u, with u = dgrid / h
                    slope = np.take(0.5 * d_end[i], to_c)
                    slope += 0.5 * d_start[i][:, None]
                    slope *= dgrid
                    tot += slope
                offset = half * c_start[i]       # the same for every destination
            best = np.argmin(tot, axis=1)
            choice[k] = to_c[rows, best]
            cost_to_go = tot[rows, best] + offset
    _, knots = _backtrack(cost_to_go, choice, grid, initial_ratio)
    energy = path_energy_J(cfg, mission, knots, quadrature_points)
    if not np.isfinite(energy):  # a limit breaks inside a chosen segment: the exact recursion
        return solve_dp(cfg, mission, G, quadrature_points, initial_ratio, method="segments")
    return DPResult(energy, knots, grid)


def _slope(c_du: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """(c_du - c0) / _DU where both are finite (an infeasible end keeps its +inf cost), else 0."""
    ok = np.isfinite(c_du) & np.isfinite(c0)
    return np.where(ok, (np.where(ok, c_du, 0.0) - np.where(ok, c0, 0.0)) / _DU, 0.0)


def path_energy_J(cfg: Configuration, mission: MissionData, knots: np.ndarray, quadrature_points: int = 4) -> float:
    """The exact energy of the piecewise-linear schedule ``knots`` (the segment rule of the
    module docstring); +inf if it breaks a limit at any quadrature point."""
    xg, wg = np.polynomial.legendre.leggauss(quadrature_points)
    tau, wq = 0.5 * (xg + 1.0), 0.5 * wg
    t, v = mission.time_s, mission.speed_m_s
    h = np.diff(t)
    acc = np.diff(v) / h
    ter = terrain_arrays(mission.terrain[:-1])
    vp = v[:-1, None] + tau[None, :] * np.diff(v)[:, None]                  # (N, q)
    tk = _Rows(ter.k_m_s2[:, None], ter.b_m2_s3[:, None])
    force = PT.traction_force_N(cfg, tk, vp, acc[:, None], mission.grade_percent[:-1, None])
    u = (np.diff(knots) / h)[:, None]
    r = knots[:-1, None] + tau[None, :] * np.diff(knots)[:, None]
    op = PT.operating_point_from_force(cfg, vp, force, r, acc[:, None], u)
    ok = _within_limits(cfg, op)
    rate_max = cfg.cvt.max_ratio_rate_per_s
    if not ok.all() or (np.isfinite(rate_max) and np.any(np.abs(u) > rate_max * (1 + 1e-12))):
        return float("inf")
    return float(np.sum(h * np.sum(wq * np.broadcast_to(_soc_rate_W(cfg, op), r.shape), axis=1)))


def _exact_stages(cfg, ter, mission, v, h, acc, ks, tau, wq, r_from, r_to, rate_max):
    """:func:`_stage_costs` of intervals ``ks``, (len(ks), G, W), evaluated in pieces of at
    most :data:`CHUNK_POINTS` physics points: several intervals per call, or one interval
    in blocks of levels when it alone has more."""
    G, W = r_to.shape
    q = tau.size
    out = np.empty((ks.size, G, W))
    per_interval = G * W * q
    if per_interval <= CHUNK_POINTS:
        step = CHUNK_POINTS // per_interval
        for a in range(0, ks.size, step):
            out[a:a + step] = _stage_costs(cfg, ter, mission, v, h, acc, ks[a:a + step], tau, wq, r_from, r_to,
                                           rate_max)
        return out
    rows = max(1, CHUNK_POINTS // (W * q))
    for i in range(ks.size):
        for a in range(0, G, rows):
            out[i, a:a + rows] = _stage_costs(cfg, ter, mission, v, h, acc, ks[i:i + 1], tau, wq,
                                              r_from[a:a + rows], r_to[a:a + rows], rate_max)[0]
    return out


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
    ok = _within_limits(cfg, op)
    soc = np.broadcast_to(_soc_rate_W(cfg, op), (K,) + r.shape[1:3] + (tau.size,))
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

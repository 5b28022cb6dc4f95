"""Direct-collocation transcription of :class:`ocp.problem.RatioProblem` into an NLP.

The mission's own time grid gives the N intervals.  Per interval k the decision
variables are the ratio at its start x_k, the ratio at the d collocation points X_kj, one
piecewise-constant rate u_k (so the rate bound holds everywhere, not only at points),
and the epigraph variables S_kj, I+_kj.  One interval's equations are a single SX
function, mapped over all N intervals (``casadi.Function.map``) and called once on the
matrices of decision variables, so building the NLP costs O(1) Python work and the graph
has one node per block instead of one per interval (benchmarks/bench_plan.py measures it).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .collocation import CollocationScheme, Layout
from .problem import PointData, RatioProblem


@dataclass
class Transcription:
    """An NLP ready for ``nlpsol`` plus what is needed to read its solution back."""

    nlp: dict
    layout: Layout
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    objective_scale_J: float
    n_intervals: int
    scheme: CollocationScheme
    build_s: float
    constraint_groups: dict  # name -> (start, stop) rows in g, for diagnosing infeasibility


def interval_function(problem: RatioProblem, scheme: CollocationScheme) -> ca.Function:
    """One interval's collocation residuals, continuity end value, path constraints, energy."""
    d = scheme.degree
    x0 = ca.SX.sym("x0")
    xc = ca.SX.sym("xc", d)
    u = ca.SX.sym("u")
    s = ca.SX.sym("s", d)
    ip = ca.SX.sym("ip", d)
    data = ca.SX.sym("data", 4, d)
    h = ca.SX.sym("h")
    point = problem.point_function()
    xs = ca.vertcat(x0, xc)
    col, g, energy = [], [], 0
    for j in range(d):
        # x' = u: sum_m C[m, j] x_m = h u
        col.append(ca.dot(ca.DM(scheme.C[:, j]), xs) - h * u)
        gj, rate = point(xc[j], u, s[j], ip[j], data[:, j])
        g.append(gj)
        energy += scheme.B[j] * h * rate
    x_end = ca.dot(ca.DM(scheme.D), xs)
    return ca.Function(
        "interval", [x0, xc, u, s, ip, data, h],
        [ca.vertcat(*col), x_end, ca.vertcat(*g), energy],
        ["x0", "xc", "u", "s", "ip", "data", "h"], ["col", "x_end", "g", "energy"])


#: Weight of the ratio-rate regularisation, relative to the energy scale, per (1/s)^2 s
#: over the mission duration.  It only decides where the energy is indifferent to the
#: ratio (standstill, coasting); its effect on the energy is tested to stay < 0.01 %.
RATE_REGULARISATION = 1e-2


def transcribe(problem: RatioProblem, scheme: CollocationScheme, pts: PointData,
               energy_scale_J: float, rate_regularisation: float = RATE_REGULARISATION,
               initial_ratio: float | None = None) -> Transcription:
    """Build the NLP for the collocation points ``pts`` (from :func:`ocp.problem.point_data`).

    Objective: energy / energy_scale_J + w * sum_k h_k u_k^2 / T, with T the duration.
    """
    t0 = time.perf_counter()
    d = scheme.degree
    n = pts.interval_s.size
    lay = Layout()
    X0 = lay.add("ratio_start", 1, n + 1)
    XC = lay.add("ratio", d, n)
    U = lay.add("ratio_rate_per_s", 1, n)
    S = lay.add("log_ratio_magnitude", d, n)
    IP = lay.add("current_scaled", d, n)

    data = np.stack([pts.speed_m_s, pts.accel_m_s2, pts.traction_force_N, pts.moving], axis=0)
    # the mapped function takes (4, d) per interval; map stacks intervals horizontally
    data_h = ca.DM(data.transpose(0, 2, 1).reshape(4, n * d))
    fmap = interval_function(problem, scheme).map(n, "serial")
    col, x_end, g_path, energy = fmap(X0[:, :n], XC, U, S, IP, data_h, ca.DM(pts.interval_s).T)

    cont = X0[:, 1:] - x_end
    g = ca.vertcat(ca.vec(col), ca.vec(cont), ca.vec(g_path))
    groups = {}
    r = 0
    for name, size in (("collocation", d * n), ("continuity", n), ("path", 4 * d * n)):
        groups[name] = (r, r + size)
        r += size
    lbg = np.concatenate([np.zeros(d * n), np.zeros(n), np.full(4 * d * n, -np.inf)])
    ubg = np.zeros(g.shape[0])

    rmin, rmax = problem.ratio_bounds
    rate = problem.max_rate if np.isfinite(problem.max_rate) else np.inf
    imax = problem.cfg.motor.max_current_A / problem.current_scale_A
    # the initial ratio is given (see ocp.problem); None leaves it free
    start_lb, start_ub = np.full((1, n + 1), rmin), np.full((1, n + 1), rmax)
    if initial_ratio is not None:
        start_lb[0, 0] = start_ub[0, 0] = initial_ratio
    lb = {"ratio_start": start_lb, "ratio": rmin, "ratio_rate_per_s": -rate,
          "log_ratio_magnitude": 0.0, "current_scaled": 0.0}
    ub = {"ratio_start": start_ub, "ratio": rmax, "ratio_rate_per_s": rate,
          "log_ratio_magnitude": problem.log_bound, "current_scaled": imax}
    # Standstill points: motors off, current fixed at zero.
    ub_i = np.where(pts.moving > 0, imax, 0.0)
    ub["current_scaled"] = ub_i
    duration = float(np.sum(pts.interval_s))
    h_row = ca.DM(pts.interval_s).T
    f = ca.sum2(energy) / energy_scale_J + rate_regularisation * ca.sum2(h_row * U**2) / duration
    nlp = {"x": lay.vector, "f": f, "g": g}
    return Transcription(nlp, lay, lay.stack(lb), lay.stack(ub), lbg, ubg, energy_scale_J, n,
                         scheme, time.perf_counter() - t0, groups)

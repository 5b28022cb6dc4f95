"""Dynamic programming over (distance, speed): the route OCP's independent check.

On the route OCP's own distance mesh (:func:`cvtplan.ocp.routes.route.route_mesh`), the speed at
every knot takes one of ``levels`` values evenly spaced within the knot's bounds (0 at a
rest knot).  A transition v_k -> v_{k+1} over ds_k has constant acceleration (as the OCP:
h = 2 ds / (v_k + v_{k+1})); its cost is the exact Peukert energy (eqs. 14-16) by the
scheme's quadrature at its collocation points, the ratio there being direct drive's 1 or
the CVT's pointwise optimum (:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio_for_force`, no
rate limit, rotor inertia at the interval's acceleration), plus ``time_weight_W`` x h.  A
transition breaking the acceleration limits, or a motor limit at a point, is excluded.
The stops' dwell adds a constant.  Bellman's recursion over the knots (forward, O(N L^2)).

Grid error.  The DP's speeds are restricted to the grid, so for direct drive its optimum is
above the OCP's (the same mesh and quadrature; the OCP's smoothing of the Peukert law,
1e-6 relative, aside).  :func:`solve_route_dp` solves on ``levels`` and on ``2 levels - 1``
(the finer grid holds the coarser) and states the fine grid's error as their difference
(first-order convergence in the grid step) plus :data:`GRID_FLOOR_REL` of the objective:
next to a rest knot the acceleration limit pins the best speed between grid levels on
both grids alike, which the difference does not see (measured at up to 3e-4 relative on
the test routes).  For the CVT the pointwise ratio is a
relaxation of the OCP's continuous ratio (linear in time on each interval): the DP's CVT
energy may then lie below the OCP's by that relaxation (tests bound it on the OCP's own
profile).  This uses the physics of :mod:`cvtplan.models.powertrain` in numpy, not the
route NLP's CasADi graph.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.missions.route import Route
from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.routes.route import RouteMesh
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import within_limit

#: The part of the stated grid error the two grids share (module docstring), relative.
GRID_FLOOR_REL = 1e-3


@dataclass(frozen=True)
class RouteDp:
    objective_J: float          # energy + time_weight x trip time, on the fine grid
    battery_energy_J: float
    trip_time_s: float
    speed_m_s: np.ndarray       # per knot
    grid_error_J: float         # coarse - fine: the stated error of the fine grid's optimum
    levels: int


def _transition_costs(cfg: Configuration, route: Route, mesh: RouteMesh, k: int, va, vb, scheme, time_weight_W):
    """(energy, time) of every pair (va[i], vb[j]) over interval k; inf where infeasible."""
    A, Bv = np.meshgrid(va, vb, indexing="ij")
    ssum = A + Bv
    ok = ssum > 0
    h = np.where(ok, 2 * mesh.interval_m[k] / np.where(ok, ssum, 1.0), np.inf)
    acc = np.where(ok, (Bv * Bv - A * A) / (2 * mesh.interval_m[k]), 0.0)
    ok &= (acc <= route.max_accel_m_s2 * (1 + 1e-12)) & (acc >= -route.max_decel_m_s2 * (1 + 1e-12))
    ter = mesh.terrain[k]
    energy = np.zeros(A.shape)
    for j, tau in enumerate(scheme.tau):
        v = A + tau * (Bv - A)
        f = PT.traction_force_N(cfg, ter, v, acc, mesh.grade_percent[k])
        flat = (v.ravel(), f.ravel(), acc.ravel())
        ratio, feas = QS.optimal_ratio_for_force(cfg, *flat) if cfg.has_cvt else (np.ones(v.size), None)
        op = PT.operating_point_from_force(cfg, flat[0], flat[1], ratio, flat[2])
        good = within_limit(op["motor_voltage_V"], cfg.motor.max_voltage_V)
        if np.isfinite(cfg.motor.max_current_A):
            good &= within_limit(op["motor_current_A"], cfg.motor.max_current_A)
        if feas is not None:
            good &= feas
        soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
        energy = energy + scheme.B[j] * h * soc.reshape(A.shape)
        ok &= good.reshape(A.shape)
    return np.where(ok, energy, np.inf), np.where(ok, h, np.inf), time_weight_W


def _dp(cfg, route, mesh, vmax_knot, levels, scheme, time_weight_W):
    grids = []
    for k in range(mesh.n + 1):
        lo, hi = mesh.vmin[k], min(mesh.vmax[k], vmax_knot[k])
        grids.append(np.zeros(1) if mesh.rest[k] else np.linspace(lo, hi, levels))
    cost = np.zeros(1)
    e_acc, t_acc = np.zeros(1), np.zeros(1)
    back = []
    for k in range(mesh.n):
        e, h, w = _transition_costs(cfg, route, mesh, k, grids[k], grids[k + 1], scheme, time_weight_W)
        total = cost[:, None] + e + w * h
        arg = np.argmin(total, axis=0)
        cols = np.arange(grids[k + 1].size)
        cost = total[arg, cols]
        e_acc = e_acc[arg] + e[arg, cols]
        t_acc = t_acc[arg] + h[arg, cols]
        back.append(arg)
    idx = [0]
    for k in range(mesh.n - 1, -1, -1):
        idx.append(int(back[k][idx[-1]]))
    idx = idx[::-1]
    speeds = np.array([grids[k][i] for k, i in enumerate(idx)])
    dwell = float(np.sum(mesh.dwell_s))
    acc_soc = BAT.soc_rate_W(np.asarray(cfg.robot.accessory_power_W, float), cfg.battery.rated_power_W,
                             cfg.battery.peukert_exponent)
    e_total = float(e_acc[0]) + float(acc_soc) * dwell
    t_total = float(t_acc[0]) + dwell
    return e_total + time_weight_W * t_total, e_total, t_total, speeds


def solve_route_dp(cfg: Configuration, route: Route, mesh: RouteMesh, vmax_knot: np.ndarray, levels: int = 21,
                   scheme: str = "radau", degree: int = 3) -> RouteDp:
    """The DP optimum on ``2 levels - 1`` speed levels and its stated grid error (module
    docstring).  No time budget (the route's ``time_weight_W`` prices time)."""
    sch = collocation_scheme(scheme, degree)
    coarse = _dp(cfg, route, mesh, vmax_knot, levels, sch, route.time_weight_W)
    fine = _dp(cfg, route, mesh, vmax_knot, 2 * levels - 1, sch, route.time_weight_W)
    if not np.isfinite(fine[0]):
        raise ValueError("no speed sequence on the grid drives the route within the limits")
    err = max(float(coarse[0] - fine[0]), 0.0) + GRID_FLOOR_REL * abs(float(fine[0]))
    return RouteDp(fine[0], fine[1], fine[2], fine[3], err, 2 * levels - 1)

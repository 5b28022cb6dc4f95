"""Receding-horizon control on a route: speed and ratio replanned with a preview of the
route ahead (issue 20, section 5; ``cvtplan mpc ROUTE.toml --horizon-m D``, docs/mpc.md).

The controller steps in **distance**, one knot of the route's mesh
(:func:`cvtplan.ocp.routes.route.route_mesh`, intervals of at most ``max_interval_m``) per step.
At knot k, from the measured state (position s_k, speed v_k, time used t_k and, for the
CVT robot, the ratio x_k) it solves the route OCP of :mod:`cvtplan.ocp.routes.route` (the same
NLP builder, :func:`cvtplan.ocp.routes.route.solve_route` on :func:`cvtplan.ocp.routes.route.window_mesh`)
over the knots from s_k to the first knot at or beyond s_k + D (at least one interval),
with the legs, speed limits, stops and arrival windows inside that window, and applies
its first interval: (v, t, x) at knot k+1 becomes the next measured state.  The plant is
the model itself (no disturbance), so the figures measure what the limited preview costs.

Terminal treatment (a window ending before the route's end, knot k1):

* **time**: t(k1) <= T*(k1), the full-route optimum's (:func:`cvtplan.ocp.routes.route.plan_route`)
  passing time at that knot.  That keeps the rest of the trip feasible in the sense that
  matters (the controller is never behind the schedule that meets the budget and every
  arrival window), and it is the time share the optimum itself gives the window: a
  pro-rata share by distance would ask the same pace of a hill and a flat, which the
  optimum does not.  A window reaching the route's end takes the route's own budget.
* **speed**: v(k1) free within the knot's limits (the legs' max and min speed there, the
  next leg's limit included as the knot's bound is the tighter of the two legs beside it).
  Fixing it to the optimum's would make the controller replay the optimum by
  construction; leaving it free lets a short preview spend the window's kinetic energy
  (it has no value beyond the window), which is the myopia a short horizon costs.  The
  time bound of the next window makes it pay that back.

With a horizon covering the whole route the first window *is* the full-route NLP (same
mesh, same scales, :func:`cvtplan.ocp.routes.route.route_scales`, so the same ratio-rate
regularisation weight), and every later window is the tail of it from a state on the
optimum: by Bellman's principle of optimality the applied trip is the optimum (the tests
check 1e-6).  A shorter horizon can only cost energy (the applied trip is feasible for the
full-route problem, whose optimum is the minimum), which the tests check too.

Energies: the exact physics (:func:`cvtplan.ocp.routes.route.solution_evaluation`) of the applied
knot speeds, times and ratios, against the same evaluation of the full-route NLP optimum
(``optimum_energy_J``).  For direct drive that is plan_route's energy; for the CVT,
plan_route reports the ratio re-planned by :func:`cvtplan.ocp.plan.plan` on the optimum's
speed profile (``plan_energy_J``, a few hundredths of a percent lower on the test routes),
so the like-for-like comparison is with the NLP's own ratios.  Both robots (direct drive
replans its speed only).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.missions.route import Route
from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.routes import route as R
from cvtplan.ocp.solvers.solve import describe_status
from cvtplan.parameters.params import Parameters
from cvtplan.runtime.progress import Progress

#: Relative slack on the time bounds of a window (the optimum's passing time is itself a
#: solver output, met to IPOPT's tolerance).
TIME_SLACK = 1e-9


def check_horizon_m(horizon_m: float, flag: str = "--horizon-m") -> float:
    """The preview distance (m): finite and > 0, or an InputError naming ``flag``."""
    try:
        h = float(horizon_m)
    except (TypeError, ValueError):
        raise InputError(f"{flag} {horizon_m!r}: must be a distance in metres") from None
    if not math.isfinite(h):
        raise InputError(f"{flag} {horizon_m!r}: must be finite")
    if h <= 0:
        raise InputError(f"{flag} {horizon_m:g}: must be > 0 (metres of route previewed)")
    return h


@dataclass(frozen=True)
class RouteMpcRobot:
    """One robot's applied trip (knot speeds, passing times, ratios) against its optimum."""

    name: str
    distance_m: np.ndarray
    speed_m_s: np.ndarray
    time_s: np.ndarray
    ratio: np.ndarray | None
    battery_energy_J: float
    trip_time_s: float
    optimum_energy_J: float
    optimum_trip_time_s: float
    plan_energy_J: float        # plan_route's figure (the CVT: the ratio re-planned by plan() on the profile)
    feasible: bool              # voltage and current limits on the applied trip (evaluate)
    step_solve_s: np.ndarray
    step_iterations: np.ndarray
    time_weight_W: float = 0.0

    @property
    def objective_J(self) -> float:
        """Energy + time weight x trip time (the route's objective; the energy under a budget)."""
        return self.battery_energy_J + self.time_weight_W * self.trip_time_s

    @property
    def optimum_objective_J(self) -> float:
        return self.optimum_energy_J + self.time_weight_W * self.optimum_trip_time_s

    @property
    def excess_percent(self) -> float:
        return 100.0 * (self.battery_energy_J - self.optimum_energy_J) / self.optimum_energy_J

    def to_dict(self) -> dict:
        out = {"battery_energy_J": self.battery_energy_J, "trip_time_s": self.trip_time_s,
               "objective_J": self.objective_J,
               "optimum": {"battery_energy_J": self.optimum_energy_J, "trip_time_s": self.optimum_trip_time_s,
                           "objective_J": self.optimum_objective_J, "plan_battery_energy_J": self.plan_energy_J},
               "excess_percent": self.excess_percent, "feasible": self.feasible,
               "steps": int(self.step_solve_s.size),
               "step_solve_s": {"median": float(np.median(self.step_solve_s)),
                                "max": float(np.max(self.step_solve_s))},
               "applied": {"distance_m": self.distance_m.tolist(), "time_s": self.time_s.tolist(),
                           "speed_m_s": self.speed_m_s.tolist()}}
        if self.ratio is not None:
            out["applied"]["ratio"] = self.ratio.tolist()
        return out


@dataclass(frozen=True)
class RouteMpcResult:
    route: Route
    params: Parameters
    horizon_m: float
    optimum: R.RouteResult
    cvt: RouteMpcRobot
    direct: RouteMpcRobot

    def to_dict(self) -> dict:
        rt = self.route
        return {"parameters": self.params.to_dict(),
                "mission": {"name": rt.name, "kind": "route", "distance_m": rt.length_m, "legs": len(rt.legs),
                            "stops": len(rt.stops), "time_budget_s": rt.time_budget_s,
                            "time_weight_W": rt.time_weight_W, "trip_time_s": self.cvt.trip_time_s},
                "horizon_m": self.horizon_m, "step": "one mesh interval",
                "mesh": {"intervals": self.optimum.mesh.n, "max_interval_m": self.optimum.options.max_interval_m},
                "cvt": self.cvt.to_dict(), "direct": self.direct.to_dict()}


def _window_end(mesh: R.RouteMesh, k: int, horizon_m: float) -> int:
    """The first knot at or beyond s_k + D (at least k + 1, at most the route's end)."""
    s = mesh.distance_m
    k1 = int(np.searchsorted(s, s[k] + horizon_m * (1 - 1e-12), side="left"))
    return min(max(k1, k + 1), mesh.n)


def _slice_x(full: R.RouteSolution, full_index: dict, win_index: dict, k0: int, k1: int, d: int) -> np.ndarray:
    """The full-route solution's variables on knots k0..k1, in the window NLP's layout (a start)."""
    x = np.zeros(win_index["size"])
    x[win_index["v"]] = full.x[full_index["v"]][k0:k1 + 1]
    x[win_index["t"]] = full.x[full_index["t"]][k0:k1 + 1]
    for name in ("s", "ip"):
        if name in win_index:
            x[win_index[name]] = full.x[full_index[name]].reshape(d, -1, order="F")[:, k0:k1].ravel(order="F")
    if "x" in win_index:
        x[win_index["x"]] = full.x[full_index["x"]][k0:k1 + 1]
    return x


def _run_robot(name: str, route: Route, res: R.RouteResult, horizon_m: float, vmax: np.ndarray,
               scales: tuple[float, float], progress: Progress | None) -> RouteMpcRobot:
    robot = getattr(res, name)
    cfg, mesh, opts = robot.config, res.mesh, res.options
    scheme = collocation_scheme(opts.scheme, opts.degree)
    full = robot.solution
    d, n, t_scale = scheme.degree, mesh.n, scales[1]
    full_index = R.variable_index(n, d, cfg.has_cvt)
    budget = route.time_budget_s
    v, t, x = np.zeros(n + 1), np.zeros(n + 1), (np.zeros(n + 1) if cfg.has_cvt else None)
    solve_s, iters = [], []
    for k in range(n):
        k1 = _window_end(mesh, k, horizon_m)
        win = R.window_mesh(mesh, k, k1)
        last = k1 == n

        def adjust(nlp, k=k, k1=k1, last=last):
            i = nlp.index
            if k > 0:   # the measured state (at k = 0: at rest at time 0, the ratio free as in plan_route)
                nlp.lbx[i["v"][0]] = nlp.ubx[i["v"][0]] = v[k]
                nlp.lbx[i["t"][0]] = nlp.ubx[i["t"][0]] = t[k] / t_scale
                if x is not None:
                    nlp.lbx[i["x"][0]] = nlp.ubx[i["x"][0]] = x[k]
            if not last:   # terminal: not behind the optimum's passing time at the window's end
                nlp.ubx[i["t"][-1]] = min(nlp.ubx[i["t"][-1]], full.time_s[k1] * (1 + TIME_SLACK) / t_scale)

        x0 = _slice_x(full, full_index, R.variable_index(win.n, d, cfg.has_cvt), k, k1, d)
        t0 = time.perf_counter()
        sol = R.solve_route(cfg, route, win, vmax[k:k1 + 1], opts, budget if last else None, route.time_weight_W,
                            scales=scales, adjust=adjust, x0=x0)
        solve_s.append(time.perf_counter() - t0)
        iters.append(sol.iterations)
        if not sol.success:
            raise InfeasibleError(route.where(
                f"mpc ({name}), step at {mesh.distance_m[k]:.6g} m (knot {k}, window to {mesh.distance_m[k1]:.6g} m): "
                + describe_status(sol.status, opts.solver.max_iter) + "; a longer --horizon-m may help"))
        if k == 0:
            v[0], t[0] = sol.speed_m_s[0], sol.time_s[0]
            if x is not None:
                x[0] = sol.ratio[0]
        v[k + 1], t[k + 1] = sol.speed_m_s[1], sol.time_s[1]
        if x is not None:
            x[k + 1] = sol.ratio[1]
        if progress and (k % 25 == 0 or k == n - 1):
            progress(f"cvtplan mpc: {name}: step {k + 1}/{n} at {mesh.distance_m[k + 1]:.1f} m")
    ev = R.solution_evaluation(cfg, scheme, mesh, v, t, x)
    opt = R.solution_evaluation(cfg, scheme, mesh, full.speed_m_s, full.time_s, full.ratio)
    return RouteMpcRobot(name, mesh.distance_m.copy(), v, t, x, ev.battery_energy_J,
                         float(t[-1] + mesh.dwell_s[-1]), opt.battery_energy_J, full.trip_time_s,
                         robot.battery_energy_J,
                         bool(ev.feasible.all()), np.array(solve_s), np.array(iters), route.time_weight_W)


def run_route_mpc(route: Route, params: Parameters, horizon_m: float, options: R.RouteOptions | None = None,
                  optimum: R.RouteResult | None = None) -> RouteMpcResult:
    """Both robots driven over ``route`` by the receding-horizon controller (module
    docstring) with a ``horizon_m`` preview; ``optimum`` the full-route
    :func:`cvtplan.ocp.routes.route.plan_route` result (computed if None: a budget it cannot
    meet is its InputError)."""
    horizon_m = check_horizon_m(horizon_m)
    res = optimum if optimum is not None else R.plan_route(route, params, options or R.RouteOptions())
    route = res.route
    configs = resolve(params)
    label = {"cvt": "the CVT robot", "direct": "direct drive"}
    robots = {}
    for name in ("cvt", "direct"):
        vmax = R.knot_vmax(res.mesh, R.clipped_limits(route, configs[name], params, label[name], warn=None))
        scales = R.route_scales(configs[name], route, res.mesh, vmax, res.options, route.time_budget_s)
        robots[name] = _run_robot(name, route, res, horizon_m, vmax, scales, res.options.progress)
    return RouteMpcResult(route, params, horizon_m, res, robots["cvt"], robots["direct"])

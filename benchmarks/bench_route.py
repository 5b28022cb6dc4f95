"""Benchmark the route planner (ocp.routes.route): a 10-km route, 20 legs, 5 stops, both robots.

    python benchmarks/bench_route.py [--repeats 3]

The route (:func:`bench_route`) alternates asphalt, gravel, grass and dirt legs of 300-700 m
with grades of -6..6 %, speed limits of 0.8-2.0 m/s, five stops of 30 s and a time budget
15 % above the kinematic minimum.  Timed: :func:`cvtplan.ocp.routes.route.plan_route` (both
robots' route NLPs, the CVT's ratio sub-problem by ``plan``, direct drive's evaluation),
median of ``--repeats`` runs after one warm-up run (the NLP structures are cached per
robot and mesh size: a re-plan of the same route reuses them); the route NLPs are solved by
the banded interior-point method (time continuity as equality rows), against the same
NLPs by IPOPT (``nlp_solver="ipopt"``) in the same run.  Baseline: the same NLPs
with CasADi's own derivatives of the expanded SX graph (``RouteOptions(expand=True)``,
the reference path), same IPOPT.  Machines are shared and noisy: compare within one run.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from cvtplan.missions.route import Leg, Route, Stop
from cvtplan.ocp.options import SolverOptions
from cvtplan.ocp.routes import route as R
from cvtplan.parameters.params import paper_preset


def bench_route() -> Route:
    terrains = ("asphalt", "gravel", "grass", "dirt")
    grades = (0.0, 4.0, -2.0, 6.0, -6.0, 2.0, -4.0, 0.0)
    lengths = (300.0, 700.0, 500.0, 400.0, 600.0)
    legs = tuple(Leg(lengths[i % 5], terrains[i % 4], (0.8, 1.2, 1.6, 2.0)[i % 4], grades[i % 8]) for i in range(20))
    scale = 10_000.0 / sum(leg.length_m for leg in legs)
    legs = tuple(dataclasses.replace(leg, length_m=leg.length_m * scale) for leg in legs)
    stops = tuple(Stop(after_leg=i, dwell_s=30.0) for i in (3, 7, 11, 15, 19))
    return Route("bench-10km", legs, stops, source="bench_route")


def run(route, params, options, repeats):
    R.plan_route(route, params, options)   # warm-up (structures built)
    ts, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = R.plan_route(route, params, options)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    params = paper_preset()
    route = bench_route()
    t_cold0 = time.perf_counter()
    free = R.plan_route(route, params)
    t_cold = time.perf_counter() - t_cold0
    budget = 1.15 * R._kinematic_min_time(free.mesh, free.mesh.vmax, route)   # 15 % above the kinematic minimum
    route = dataclasses.replace(route, time_budget_s=budget)
    t_med, res = run(route, params, R.RouteOptions(), args.repeats)
    print(f"route: {route.length_m:.0f} m, {len(route.legs)} legs, {len(route.stops)} stops, "
          f"budget {budget:.0f} s; mesh {res.mesh.n} intervals")
    print(f"first plan (cold, unbudgeted, builds the NLPs): {t_cold:.2f} s")
    for r in (res.cvt, res.direct):
        print(f"  {r.name:6s}: {r.battery_energy_J:,.0f} J, trip {r.trip_time_s:.1f} s, NLP {r.solution.status} "
              f"{r.solution.iterations} it, solve {r.solution.solve_s:.2f} s, build {r.solution.build_s:.2f} s")
    print(f"plan_route, both robots (median of {args.repeats}): {t_med:.2f} s")
    t_ip, ip = run(route, params, R.RouteOptions(solver=SolverOptions(nlp_solver="ipopt")), args.repeats)
    print(f"--nlp-solver ipopt (the same NLPs by IPOPT): {t_ip:.2f} s; ratio IPOPT / interior {t_ip / t_med:.2f}; "
          f"energies agree to {abs(ip.cvt.battery_energy_J - res.cvt.battery_energy_J) / res.cvt.battery_energy_J:.1e} "
          f"(CVT), {abs(ip.direct.battery_energy_J - res.direct.battery_energy_J) / res.direct.battery_energy_J:.1e} "
          "(direct)")
    t_base, base = run(route, params, R.RouteOptions(expand=True), args.repeats)
    print(f"baseline (expanded SX graph, CasADi derivatives): {t_base:.2f} s; ratio {t_med / t_base:.2f}; "
          f"energies agree to {abs(base.cvt.battery_energy_J - res.cvt.battery_energy_J) / res.cvt.battery_energy_J:.1e} "
          f"(CVT), {abs(base.direct.battery_energy_J - res.direct.battery_energy_J) / res.direct.battery_energy_J:.1e} "
          "(direct)")


if __name__ == "__main__":
    main()

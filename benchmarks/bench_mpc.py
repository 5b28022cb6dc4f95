"""Benchmark the receding horizon: is a 10-s-horizon step real time on a 0.5-s period?

    python benchmarks/bench_mpc.py [--horizon-s 10] [--step-s 0.5] [--head-s 120]

The eod-paper mission (30 min) on the controller's 0.5 s grid, a robot with a ratio-rate
limit of 0.1 /s and rotor inertia 1e-4 kg m^2 (the paper preset's unlimited rate makes
the preview worthless;
0.05 /s is too slow for a 10-s preview there: at t = 766 s no ratio path within the rate
limit keeps the voltage limit once the need is seen).  Every step's wall time (parameters, bounds, warm start,
solve: plan's solver, the banded interior-point method) is measured over the whole mission;
its median, 95th percentile and maximum are printed as a fraction of the step period
(goal: median and p95 below 10 %).

In the same run, on the first ``--head-s`` seconds of the mission, the median step time of
the default (NLP reused: built once, re-solved with new parameters and bounds; interior
point from the shifted previous solution and its multipliers) against: the shifted primal
point alone (``warm_duals=False``); IPOPT warm-started from the shifted
primal-dual point (``MpcOptions(solver=SolverOptions(nlp_solver="ipopt"))``, the steps'
solver before they used plan's); the interior method from the planner's guess on every
window (no warm start); and a new NLP built every step.  The ratios of the median step
times are printed (machines are shared and noisy: compare ratios).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np  # noqa: E402

from cvtplan.missions import Mission, load_mission  # noqa: E402
from cvtplan.ocp.controllers.mpc import MpcOptions, RecedingHorizon  # noqa: E402
from cvtplan.ocp.options import SolverOptions  # noqa: E402
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset  # noqa: E402

PARAMS = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.1),
                                motor=MotorSection(rotor_inertia_kg_m2=1e-4))


def head(m: Mission, seconds: float) -> Mission:
    k = int(np.searchsorted(m.time_s, m.time_s[0] + seconds)) + 1
    return Mission(m.name, m.time_s[:k], m.speed_m_s[:k], list(m.terrain[:k]), m.grade_percent[:k])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon-s", type=float, default=10.0)
    ap.add_argument("--step-s", type=float, default=0.5)
    ap.add_argument("--head-s", type=float, default=120.0)
    a = ap.parse_args()
    m = load_mission("eod-paper")
    t0 = time.perf_counter()
    r = RecedingHorizon(PARAMS, a.horizon_s, a.step_s).run(m)
    s = r.solve_time_stats()
    print(f"eod-paper, {a.horizon_s:g} s horizon ({r.horizon_intervals} intervals), {a.step_s:g} s step: "
          f"{s['steps']} steps in {time.perf_counter() - t0:.1f} s (with the full-mission optimum)")
    print(f"  energy {r.battery_energy_J:,.0f} J, optimum {r.optimum.battery_energy_J:,.0f} J "
          f"({r.excess_percent:+.3f} %), limits {'respected' if r.feasible else 'BROKEN'}")
    print(f"  step solve time: median {1e3 * s['median']:.2f} ms ({100 * s['median'] / a.step_s:.2f} % of the "
          f"step), p95 {1e3 * s['p95']:.2f} ms ({100 * s['p95'] / a.step_s:.2f} %), max {1e3 * s['max']:.2f} ms "
          f"({100 * s['max'] / a.step_s:.2f} %); iterations median {np.median(r.step_iterations):.0f}, "
          f"{r.fallback_steps} steps solved by the IPOPT fallback")
    goal = s["median"] < 0.1 * a.step_s and s["p95"] < 0.1 * a.step_s
    print(f"  goal (median and p95 below 10 % of the step): {'met' if goal else 'NOT met'}")

    short = head(m, a.head_s)
    variants = {
        "interior point, primal-dual warm start (default)": MpcOptions(),
        "interior point, primal warm start (warm_duals=False)": MpcOptions(warm_duals=False),
        "IPOPT, primal-dual warm start": MpcOptions(solver=SolverOptions(nlp_solver="ipopt")),
        "interior point, no warm start": MpcOptions(warm_start=False),
        "interior point, new NLP every step": MpcOptions(reuse_nlp=False),
    }
    med, ref = {}, None
    for name, opts in variants.items():
        rr = RecedingHorizon(PARAMS, a.horizon_s, a.step_s, opts).run(short, optimum=ref)
        ref = rr.optimum
        med[name] = float(np.median(rr.step_solve_s))
        print(f"  first {a.head_s:g} s, {name}: median step {1e3 * med[name]:.2f} ms, "
              f"iterations median {np.median(rr.step_iterations):.0f}, energy {rr.battery_energy_J:,.1f} J "
              f"({rr.excess_percent:+.5f} %)")
    base = med["interior point, primal-dual warm start (default)"]
    print(f"  interior point / IPOPT warm start = {base / med['IPOPT, primal-dual warm start']:.2f}x; "
          f"no warm start / warm start = {med['interior point, no warm start'] / base:.2f}x; "
          f"primal / primal-dual warm start = {med['interior point, primal warm start (warm_duals=False)'] / base:.2f}x; "
          f"rebuilding every step / reusing = {med['interior point, new NLP every step'] / base:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark ocp.verification.dp: the node recursion (the default) against the exact segment recursion.

    python benchmarks/bench_dp.py [--repeats 3] [--hours 1,6] [--levels 81,287]

The missions and robot of bench_plan.py (stop-and-go at 1 s, rate limit 0.05/s), with the
rotor inertia of bench_plan (1e-4 kg m^2) and without it.  The exact recursion is timed
on the 10-min mission only (it costs levels x window x 4 physics evaluations per
interval); its energy there shows the node recursion's grid error on the same grid.
Prints medians; machines are shared and noisy, so compare within one run.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_plan import PARAMS, mission  # noqa: E402

from cvtplan.models.design import resolve  # noqa: E402
from cvtplan.ocp.verification.dp import solve_dp  # noqa: E402
from cvtplan.parameters.params import MotorSection  # noqa: E402


def timed(repeats, *args, **kwargs):
    """Median time of solve_dp(*args, **kwargs) over ``repeats`` runs, and its result."""
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = solve_dp(*args, **kwargs)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hours", default="1,6")
    ap.add_argument("--levels", default="81,287")
    args = ap.parse_args()
    levels = [int(x) for x in args.levels.split(",")]
    robots = {"inertia 1e-4": PARAMS, "inertia 0": PARAMS.replace(motor=MotorSection(rotor_inertia_kg_m2=0.0))}
    print(f"{'robot':14s} {'mission':>8s} {'levels':>6s} {'method':>9s} {'median s':>9s} {'energy J':>14s}")
    for name, params in robots.items():
        cfg = resolve(params)["cvt"]
        short = mission(600.0)
        for g in levels:
            t_n, r_n = timed(args.repeats, cfg, short, n_ratios=g)
            t_s, r_s = timed(1, cfg, short, n_ratios=g, method="segments")
            print(f"{name:14s} {'10 min':>8s} {g:6d} {'nodes':>9s} {t_n:9.3f} {r_n.battery_energy_J:14.2f}")
            print(f"{name:14s} {'10 min':>8s} {g:6d} {'segments':>9s} {t_s:9.3f} {r_s.battery_energy_J:14.2f}"
                  f"   (nodes above by {r_n.battery_energy_J / r_s.battery_energy_J - 1:.1e})")
        for h in [float(x) for x in args.hours.split(",")]:
            md = mission(h * 3600.0)
            for g in levels:
                t, r = timed(args.repeats, cfg, md, n_ratios=g)
                print(f"{name:14s} {f'{h:g} h':>8s} {g:6d} {'nodes':>9s} {t:9.3f} {r.battery_energy_J:14.2f}",
                      flush=True)


if __name__ == "__main__":
    main()

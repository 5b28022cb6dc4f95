"""Benchmark the mesh refinement: the benchmark mission of bench_plan.py planned with the
default ``--tol 1e-4`` (dense check, error estimate, refinement passes) against ``--tol 0``
(the mission's own mesh, the check and the estimate only), alternating in one process.

    python benchmarks/bench_mesh.py [--repeats 3] [--hours 1]

Prints the median wall time of each, their ratio (machines are shared and noisy: compare
ratios), the refinement passes, the mesh sizes, both robots' energies and error estimates.
"""
from __future__ import annotations

import argparse
import statistics
import time

from bench_plan import PARAMS, mission

from cvtplan.ocp.plan import PlanOptions, plan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hours", type=float, default=1.0)
    a = ap.parse_args()
    md = mission(a.hours * 3600.0)
    plan(md, PARAMS, PlanOptions(tol=None))  # warm the process (imports, first builds)
    times = {"--tol 0": [], "--tol 1e-4": []}
    results = {}
    for _ in range(a.repeats):
        for label, tol in (("--tol 0", None), ("--tol 1e-4", 1e-4)):
            t0 = time.perf_counter()
            results[label] = plan(md, PARAMS, PlanOptions(tol=tol))
            times[label].append(time.perf_counter() - t0)
    base = statistics.median(times["--tol 0"])
    print(f"mission: {a.hours:g} h, {md.time_s.size - 1} intervals; median of {a.repeats}")
    for label, ts in times.items():
        r = results[label]
        m = r.mesh
        print(f"  {label:<11} {statistics.median(ts):7.2f} s  x{statistics.median(ts) / base:4.2f}  "
              f"passes {m.passes}, intervals {m.start_intervals} -> {m.intervals}, converged {m.converged}; "
              f"CVT {r.cvt.battery_energy_J:,.1f} J (error estimate {r.energy_error_J('cvt'):+.3g} J), "
              f"direct {r.direct.evaluation.battery_energy_J:,.1f} J "
              f"(error estimate {r.energy_error_J('direct') or 0.0:+.3g} J)")


if __name__ == "__main__":
    main()

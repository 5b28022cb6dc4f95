"""Benchmark the mesh refinement: the benchmark mission of bench_plan.py planned with the
default ``--tol 1e-4`` (dense check, error estimate, refinement passes) against ``--tol 0``
(the mission's own mesh, the check and the estimate only) and against the planner as it was
before the dense check existed (``--tol 0`` with the check switched off in this process:
the baseline of issue 17's "at most 1.5x"), alternating in one process.

    python benchmarks/bench_mesh.py [--repeats 3] [--hours 1]

Prints the median wall time of each, their ratio (machines are shared and noisy: compare
ratios), the refinement passes, the mesh sizes, both robots' energies and error estimates.
"""
from __future__ import annotations

import argparse
import statistics
import time

from bench_plan import PARAMS, mission

from cvtplan.ocp import plan as plan_module
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan

CHECKED = plan_module._verified


def unchecked(res):
    """The result as the planner returned it before the dense check (no check, no estimate)."""
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hours", type=float, default=1.0)
    a = ap.parse_args()
    md = mission(a.hours * 3600.0)
    plan(md, PARAMS, PlanOptions(tol=None))  # warm the process (imports, first builds)
    runs = (("no check", None, unchecked), ("--tol 0", None, CHECKED), ("--tol 1e-4", 1e-4, CHECKED))
    times = {label: [] for label, _, _ in runs}
    results = {}
    for _ in range(a.repeats):
        for label, tol, check in runs:
            plan_module._verified = check
            try:
                t0 = time.perf_counter()
                results[label] = plan(md, PARAMS, PlanOptions(tol=tol))
                times[label].append(time.perf_counter() - t0)
            finally:
                plan_module._verified = CHECKED
    base = statistics.median(times["no check"])
    print(f"mission: {a.hours:g} h, {md.time_s.size - 1} intervals; median of {a.repeats}; "
          f"ratios against the planner without the dense check")
    for label, ts in times.items():
        r = results[label]
        if r.cvt_check is None:
            print(f"  {label:<11} {statistics.median(ts):7.2f} s  x{statistics.median(ts) / base:4.2f}  "
                  f"CVT {r.cvt.battery_energy_J:,.1f} J, direct {r.direct.evaluation.battery_energy_J:,.1f} J")
            continue
        m = r.mesh
        print(f"  {label:<11} {statistics.median(ts):7.2f} s  x{statistics.median(ts) / base:4.2f}  "
              f"passes {m.passes}, intervals {m.start_intervals} -> {m.intervals}, converged {m.converged}; "
              f"CVT {r.cvt.battery_energy_J:,.1f} J (error estimate {r.energy_error_J('cvt'):+.3g} J), "
              f"direct {r.direct.evaluation.battery_energy_J:,.1f} J "
              f"(error estimate {r.energy_error_J('direct') or 0.0:+.3g} J)")


if __name__ == "__main__":
    main()

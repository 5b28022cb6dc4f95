"""Benchmark the infeasibility report on a noisy log (issue: 0.1-0.18 s per span before).

    python benchmarks/bench_report.py [--minutes 10] [--rate-hz 100]

A synthetic 100 Hz log of 10 minutes: 1 m/s cruising with speed noise of 0.05 m/s per
sample (as a wheel-odometry log without filtering), so the accelerations between samples
reach several m/s^2 and thousands of short spans are out of the motors' reach.  Times
``plan`` until it raises the InfeasibleError with its report (the pre-check, the report
and the message), and the report alone.
"""
from __future__ import annotations

import argparse
import time

import numpy as np  # noqa: E402

from cvtplan.messages.errors import InfeasibleError  # noqa: E402
from cvtplan.models.design import resolve  # noqa: E402
from cvtplan.ocp.formulation.collocation import collocation_scheme  # noqa: E402
from cvtplan.ocp.formulation.problem import MissionData, point_data  # noqa: E402
from cvtplan.ocp.options import PlanOptions  # noqa: E402
from cvtplan.ocp.plan import infeasible_report, plan
from cvtplan.ocp.verification import quasi_static as QS  # noqa: E402
from cvtplan.parameters.params import paper_preset  # noqa: E402


def noisy_log(minutes: float = 10.0, rate_hz: float = 100.0, seed: int = 1) -> MissionData:
    t = np.arange(0.0, minutes * 60.0 + 0.5 / rate_hz, 1.0 / rate_hz)
    rng = np.random.default_rng(seed)
    v = np.clip(1.0 + 0.3 * np.sin(2 * np.pi * t / 60.0) + rng.normal(0.0, 0.05, t.size), 0.0, None)
    return MissionData(f"noisy-{minutes:g}min-{rate_hz:g}Hz", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate-hz", type=float, default=100.0)
    args = ap.parse_args()
    md = noisy_log(args.minutes, args.rate_hz)
    params = paper_preset()
    t0 = time.perf_counter()
    try:
        plan(md, params, PlanOptions())
        print("unexpected: the noisy log was planned")
        msg = ""
    except InfeasibleError as e:
        msg = str(e)
    total = time.perf_counter() - t0
    cvt = resolve(params)["cvt"]
    sch = collocation_scheme("radau", 3)
    pts = point_data(cvt, md, sch.tau)
    shape = pts.speed_m_s.shape
    r, ok = QS.optimal_ratio_for_force(cvt, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(),
                                       pts.accel_m_s2.ravel())
    t1 = time.perf_counter()
    rep = infeasible_report(cvt, md, pts, ok.reshape(shape), r.reshape(shape))
    report_s = time.perf_counter() - t1
    print(f"{md.name}: {md.time_s.size - 1} intervals, {len(rep)} infeasible spans")
    print(f"plan until the InfeasibleError: {total:.2f} s; the report alone: {report_s:.2f} s "
          f"({report_s / max(len(rep), 1) * 1e3:.3f} ms per span)")
    print(f"message: {msg[:300]}{'...' if len(msg) > 300 else ''}")


if __name__ == "__main__":
    main()

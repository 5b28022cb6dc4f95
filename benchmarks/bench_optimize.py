"""Benchmark the co-design: one optimize NLP against one plan of the same mission.

    python benchmarks/bench_optimize.py [--hours 1] [--repeats 1]

The 1-h stop-and-go mission of bench_plan.py (1 s samples, asphalt).  ``plan`` is the
whole call (pre-check, bound, guess, build, solve, evaluation); the co-design is the CVT
robot with three continuous design variables (``fixed_gear.ratio``, ``cvt.ratio_min``,
``cvt.ratio_max``) and a top-speed requirement, one NLP over the mission
(:class:`cvtplan.ocp.studies.optimize.CoDesign`: build and solve), in the same process.  Goal: the
co-design takes at most 3x the plan.  Prints both times and the ratio (measured: 18.7 s against
11.4 s, 1.6x, on the shared 2-core machine).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np  # noqa: E402

from cvtplan.missions import load_mission  # noqa: E402
from cvtplan.models.params import paper_preset  # noqa: E402
from cvtplan.ocp.plan import PlanOptions, plan  # noqa: E402
from cvtplan.ocp.studies import optimize as D  # noqa: E402

CONFIG = """
[[mission]]
mission = "bench.csv"
weight = 1.0
[[requirement]]
quantity = "top_speed_m_s"
robot = "cvt"
terrain = "asphalt"
min = 2.5
[design.cvt]
"fixed_gear.ratio" = { min = 10.0, max = 60.0 }
"cvt.ratio_min" = { min = 0.3, max = 1.0 }
"cvt.ratio_max" = { min = 1.0, max = 3.0 }
"""


def write_mission(folder: Path, hours: float) -> Path:
    t = np.arange(0.0, hours * 3600 + 0.5)
    v = 0.9 + 0.6 * np.sin(2 * np.pi * t / 240) + 0.35 * np.sin(2 * np.pi * t / 53 + 1.0)
    v = np.clip(v, 0.0, 2.2)
    v[(t % 900) < 60] = 0.0
    for _ in range(3):
        v[1:-1] = 0.25 * v[:-2] + 0.5 * v[1:-1] + 0.25 * v[2:]
    path = folder / "bench.csv"
    path.write_text("time_s,speed_m_s\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, v, strict=True)))
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        mpath = write_mission(folder, args.hours)
        (folder / "opt.toml").write_text(CONFIG)
        cfgd = D.load_config(folder / "opt.toml")
        mission = load_mission(mpath)
        plans, codes = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = plan(mission, paper_preset(), PlanOptions())
            plans.append(time.perf_counter() - t0)
            fp = D.frozen_params(cfgd.params, "cvt", {})
            t0 = time.perf_counter()
            cd = D.CoDesign(cfgd, "cvt", fp, {})
            inner = cd.solve()
            codes.append(time.perf_counter() - t0)
            assert inner.success, inner.status
        p, c = statistics.median(plans), statistics.median(codes)
        print(f"mission {args.hours:g} h, {res.solver.intervals} intervals")
        print(f"plan:      {p:8.2f} s (IPOPT {res.solver.iterations} iterations)")
        print(f"co-design: {c:8.2f} s (IPOPT {inner.iterations} iterations, 3 design variables; "
              f"design {', '.join(f'{k} = {v:.4g}' for k, v in inner.design.items())})")
        print(f"ratio co-design / plan: {c / p:.2f} (goal <= 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

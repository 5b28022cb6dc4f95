"""Paired benchmark of bench_plan's planner runs: a baseline commit against this checkout.

    git -C REPO archive BASE | tar -x -C /tmp/base/src
    mkdir -p /tmp/base/pkg && cp -r /tmp/base/src/cvtplan /tmp/base/pkg/cvtplan && \\
      for d in models ocp missions; do cp -r /tmp/base/src/$d /tmp/base/pkg/cvtplan/$d; done
    python benchmarks/bench_plan_paired.py --baseline /tmp/base/pkg --seconds 3600 --repeats 6

Each run is ``bench_plan.py --child ours SECONDS`` in a fresh process, the baseline's with
``PYTHONPATH=BASELINE`` (run from a folder that holds no ``cvtplan``), alternating baseline
and checkout (and which goes first) so that the load of a shared machine weighs on both
alike.  Prints every run and the medians' ratios: the plan call (``total``), the whole
process's wall and CPU time, and its peak RSS (getrusage of the child).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

BENCH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bench_plan.py")


def run(baseline: str | None, seconds: str) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if baseline:
        env["PYTHONPATH"] = baseline
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, BENCH, "--child", "ours", seconds], cwd=tempfile.gettempdir(), env=env,
                         capture_output=True, text=True, check=True).stdout
    wall = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    d = json.loads(out.strip().splitlines()[-1])
    d["process_wall_s"] = wall
    d["process_cpu_s"] = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    return d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=True, help="a package tree of the baseline commit (see the docstring)")
    ap.add_argument("--seconds", default="3600", help="mission duration in seconds (bench_plan's missions)")
    ap.add_argument("--repeats", type=int, default=6)
    args = ap.parse_args()
    res = {"baseline": [], "checkout": []}
    for r in range(args.repeats):
        for name in (("baseline", "checkout") if r % 2 == 0 else ("checkout", "baseline")):
            d = run(args.baseline if name == "baseline" else None, args.seconds)
            res[name].append(d)
            print(name, json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in d.items()}), flush=True)
    for k in ("total", "process_wall_s", "process_cpu_s", "rss_mb"):
        a = statistics.median(x[k] for x in res["baseline"])
        b = statistics.median(x[k] for x in res["checkout"])
        print(f"{k}: baseline {a:.3f}, checkout {b:.3f}, baseline / checkout {a / b:.3f}")
    ea, eb = res["baseline"][0]["energy"], res["checkout"][0]["energy"]
    print(f"energy: baseline {ea!r}, checkout {eb!r}, relative {eb / ea - 1:+.2e}")


if __name__ == "__main__":
    main()

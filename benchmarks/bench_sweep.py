"""Benchmark parallel sweeps: the README's sweep (examples/sweep.toml, 19 cases on eod-paper and
site-inspection) run serially and with ``--workers 2``, in the same process, alternating.

    python benchmarks/bench_sweep.py [--repeats 1] [--workers 2]

Prints the median wall time of each and their ratio (machines are shared and noisy: compare
ratios).  Each run writes into a fresh temporary folder.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from cvtplan.ocp.studies.sweep import run_sweep

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "sweep.toml"


def timed(workers: int) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run_sweep(CONFIG, Path(d) / "out", workers=workers)
        return time.perf_counter() - t0, len(res.records)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    serial, parallel = [], []
    for _ in range(a.repeats):
        s, n = timed(1)
        p, _ = timed(a.workers)
        serial.append(s)
        parallel.append(p)
    ms, mp = statistics.median(serial), statistics.median(parallel)
    print(f"sweep {CONFIG.name}: {n} cases, median of {a.repeats}")
    print(f"  serial            {ms:8.1f} s")
    print(f"  --workers {a.workers:<2}      {mp:8.1f} s")
    print(f"  speed-up          {ms / mp:8.2f} x")


if __name__ == "__main__":
    main()

"""Benchmark `cvtplan calibrate`: three terrains from twelve BorealTC logs, `--fit terrain` on
examples/husky.toml (k, b and the turning coefficient of each: 9 keys), the fit and the
leave-one-log-out cross-validation (12 refits).  Issue 19's target: under 30 s.

    python benchmarks/bench_calibrate.py [--repeats 3] [--data DIR] [--terrains snow,ice,flooring] [--blas-threads N]

The logs are the BorealTC runs of the terrains named (snow 5, ice 4, flooring 3: the twelve-log
choice of three terrains with the most data, 25 min of driving, 9,991 samples of both sides; the
twenty logs hold 52 min in all), imported as `cvtplan mission import` does (current, track
0.555 m, the label as the terrain).  Prints the median wall time of the calibration alone
(:func:`cvtplan.ocp.studies.calibrate.calibrate`) and of the whole command in this process
(parsing the missions, the calibration, the report and the six output files with their three
figures), each over ``--repeats`` runs after one warm-up.  ``--data`` (default: the BorealTC folder
the tests use) is read, never copied.  ``--blas-threads N`` sets OPENBLAS_NUM_THREADS (and
OMP_NUM_THREADS) to N before numpy loads: the fit's linear algebra is on tall, narrow matrices
(rows x 9), where OpenBLAS's threads cost more than they give on a busy machine.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if "--blas-threads" in sys.argv:   # before numpy loads OpenBLAS, which reads it once
    _n = sys.argv[sys.argv.index("--blas-threads") + 1]
    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = _n

from cvtplan.cli.main import main as cli_main
from cvtplan.missions import load_mission, save_csv
from cvtplan.missions.importer import import_log
from cvtplan.ocp.studies import calibrate as C
from cvtplan.parameters import params as P

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("CVTPLAN_BOREALTC_DIR") or ROOT.parent / "shared" / "data" / "borealtc")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--terrains", default="snow,ice,flooring")
    ap.add_argument("--blas-threads", default=None, help="OPENBLAS_NUM_THREADS for this run (default: as set)")
    a = ap.parse_args()
    terrains = a.terrains.split(",")
    files = [f for t in terrains for f in sorted(a.data.glob(f"{t}-*.csv"))]
    if not files:
        print(f"no BorealTC logs of {a.terrains} in {a.data}", file=sys.stderr)
        return 2
    husky = ROOT / "examples" / "husky.toml"
    params = P.load(husky)
    with tempfile.TemporaryDirectory(prefix="bench-calibrate-") as tmp:
        paths = []
        for f in files:
            m, _ = import_log(f, "time", ["velL", "velR"], terrain=f.stem.split("-pro")[0], name=f.stem,
                              current_cols=["curL", "curR"], track_width_m=0.555)
            paths.append(Path(tmp) / f"{f.stem}.csv")
            save_csv(m, paths[-1])
        logs = [C.log_from_mission(load_mission(p), str(p)) for p in paths]
        keys = C.fit_keys("terrain", params, logs)
        duration = sum(g.duration_s for g in logs)
        print(f"{len(logs)} logs of {', '.join(terrains)}: {duration:.0f} s of driving, "
              f"{sum(g.sample_count for g in logs):,} samples, {len(keys)} keys")
        engine, command = [], []
        for k in range(a.repeats + 1):
            t0 = time.perf_counter()
            cal = C.calibrate(params, logs, keys)
            t1 = time.perf_counter()
            out = Path(tmp) / f"out{k}"
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                rc = cli_main(["calibrate", *map(str, paths), "--params", str(husky), "--fit", "terrain",
                               "--out", str(out), "-q"])
            t2 = time.perf_counter()
            assert rc == 0, rc
            if k:   # the first run warms the process (imports, caches)
                engine.append(t1 - t0)
                command.append(t2 - t1)
            print(f"  run {k}{' (warm-up)' if not k else ''}: calibration {t1 - t0:.2f} s "
                  f"({cal.fit.evaluations} evaluations in the full fit), whole command {t2 - t1:.2f} s")
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}")
    print(f"median of {a.repeats}: calibration {statistics.median(engine):.2f} s, whole command "
          f"{statistics.median(command):.2f} s (target: under 30 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

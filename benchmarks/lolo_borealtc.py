"""Leave-one-log-out table of `cvtplan calibrate` on the BorealTC logs (issue 26, item 2).

    python benchmarks/lolo_borealtc.py [--data DIR] [--params examples/husky.toml] [--fit terrain]
                                       [--blas-threads N] [--dump FILE.npz]

Imports every ``*.csv`` of ``--data`` (default: the BorealTC folder the tests use; read, never
copied) as `cvtplan mission import` does (time, velL/velR, curL/curR, track 0.555 m, the file's
label as the terrain), calibrates ``--fit`` (default ``terrain``) on ``--params`` (default
examples/husky.toml) with :func:`cvtplan.ocp.studies.calibrate.calibrate`, whose cross-validation
refits the keys without each log in turn, and prints each held-out log's measured and predicted
charge and error, then the median |charge error| per terrain (by the log's terrain) and over all
logs, and the wall time of the calibration (one run; CPU time beside it).  ``--dump`` saves every
sample's kinematics, measured and calibrated current (for residual analysis).  The error is
predicted / measured - 1 (the issue's convention; ``calibration.json``'s relative error is
measured / predicted - 1).  The script uses only the calibration's public functions of before
issue 26 too: the "before" table of docs/calibrate.md is this script run in an install of the
commit before (e801f61) with its examples/husky.toml.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

if "--blas-threads" in sys.argv:   # before numpy loads OpenBLAS, which reads it once
    _n = sys.argv[sys.argv.index("--blas-threads") + 1]
    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = _n

import numpy as np

from cvtplan.missions import load_mission, save_csv
from cvtplan.missions.importer import import_log
from cvtplan.ocp.studies import calibrate as C
from cvtplan.parameters import params as P

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("CVTPLAN_BOREALTC_DIR") or ROOT.parent / "shared" / "data" / "borealtc")


def load_logs(data: Path, tmp: Path) -> list:
    logs = []
    for f in sorted(data.glob("*.csv")):
        m, _ = import_log(f, "time", ["velL", "velR"], terrain=f.stem.split("-pro")[0], name=f.stem,
                          current_cols=["curL", "curR"], track_width_m=0.555)
        p = tmp / f"{f.stem}.csv"
        save_csv(m, p)
        logs.append(C.log_from_mission(load_mission(p), str(p)))
    return logs


def table(cal) -> str:
    rows = [f"{'log':<20} {'terrain':<11} {'measured C':>11} {'held out C':>11} {'error':>8}"]
    by: dict[str, list[float]] = {}
    for g in cal.logs:
        c = g.cv_predicted_charge_C
        e = None if c is None else (c / g.measured_charge_C - 1.0)
        rows.append(f"{g.name:<20} {g.terrain:<11} {g.measured_charge_C:11.1f} "
                    f"{'-' if c is None else f'{c:11.1f}':>11} {'-' if e is None else f'{100 * e:+7.1f}%':>8}")
        if e is not None:
            by.setdefault(g.terrain, []).append(abs(e))
    rows.append("")
    rows.append(f"{'terrain':<11} {'logs':>4} {'median |error|':>15} {'max |error|':>12}")
    for t, es in sorted(by.items()):
        rows.append(f"{t:<11} {len(es):4d} {100 * np.median(es):14.1f}% {100 * max(es):11.1f}%")
    allv = [x for es in by.values() for x in es]
    rows.append(f"{'all':<11} {len(allv):4d} {100 * np.median(allv):14.1f}% {100 * max(allv):11.1f}%")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--params", type=Path, default=ROOT / "examples" / "husky.toml")
    ap.add_argument("--fit", default="terrain")
    ap.add_argument("--blas-threads", default=None)
    ap.add_argument("--dump", type=Path, default=None)
    a = ap.parse_args()
    if not a.data.is_dir():
        print(f"no BorealTC logs in {a.data}", file=sys.stderr)
        return 2
    params = P.load(a.params)
    with tempfile.TemporaryDirectory(prefix="lolo-") as tmp:
        logs = load_logs(a.data, Path(tmp))
        keys = C.fit_keys(a.fit, params, logs)
        print(f"{a.params.name}, --fit {a.fit}: {len(logs)} logs, {sum(g.duration_s for g in logs):.0f} s, "
              f"{len(keys)} keys")
        t0, c0 = time.perf_counter(), time.process_time()
        cal = C.calibrate(params, logs, keys)
        t1, c1 = time.perf_counter(), time.process_time()
        print(table(cal))
        print(f"calibration with {len(logs)} cross-validation refits: {t1 - t0:.1f} s wall, {c1 - c0:.1f} s CPU")
        if a.dump is not None:
            out = {}
            for g, r in zip(logs, cal.logs, strict=True):
                out[g.name] = np.column_stack([g.time_s, g.v_left, g.v_right, g.a_left, g.a_right,
                                               g.measured, r.predicted_A])
            np.savez(a.dump, **out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

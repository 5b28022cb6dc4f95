"""Benchmark the co-design on the interior method against IPOPT, side by side in one process.

    python benchmarks/bench_optimize.py [--config examples/optimize.toml] [--repeats 3] [--hours 0]
                                        [--husky-logs 0]

Three measurements, each with the NLP solver of the whole study set to ``auto`` (the
banded interior-point method: the co-design as a bordered band, the Schur complement of
its banded block; IPOPT as fallback) and to ``ipopt`` (``--nlp-solver ipopt``: every NLP,
co-design and re-plans, by IPOPT), alternating, medians of ``--repeats``:

* the co-design NLPs of ``--config`` (one :class:`cvtplan.ocp.studies.optimize.CoDesign`
  per robot at the frozen start design: build + solve) and the designs' largest difference;
* the whole study (:func:`cvtplan.ocp.studies.optimize.optimize`: the designs, the
  re-planned missions, break-even);
* ``--hours H`` > 0: the co-design of the 1-h stop-and-go mission of bench_plan.py (CVT
  robot, three design variables, a top-speed requirement);
* ``--husky-logs K`` > 0: a Husky co-design over the first K BorealTC logs (the directory
  in $CVTPLAN_BOREALTC_DIR), the wall time of the whole study.

Machines are shared and noisy: compare the ratios printed (ipopt / auto).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cvtplan.ocp.studies import optimize as D

CONFIG_1H = """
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


def with_solver(cfgd: D.DesignConfig, nlp_solver: str) -> D.DesignConfig:
    """The study with every NLP (co-design, re-plans) solved by ``nlp_solver``."""
    pl = cfgd.check.planner
    pl = dataclasses.replace(pl, solver=dataclasses.replace(pl.solver, nlp_solver=nlp_solver))
    return dataclasses.replace(cfgd, check=dataclasses.replace(cfgd.check, planner=pl))


def codesigns(cfgd: D.DesignConfig) -> tuple[float, dict]:
    """Build and solve each robot's co-design NLP at the frozen start: (seconds, designs)."""
    t0 = time.perf_counter()
    out = {}
    for robot in cfgd.design:
        cd = D.CoDesign(cfgd, robot, D.frozen_params(cfgd.params, robot, {}), {})
        inner = cd.solve()
        assert inner.success, inner.status
        out[robot] = (inner.design, inner.objective, inner.iterations)
    return time.perf_counter() - t0, out


def side_by_side(label: str, fn, repeats: int) -> dict:
    times = {"auto": [], "ipopt": []}
    last = {}
    for _ in range(repeats):
        for solver in ("auto", "ipopt"):
            dt, res = fn(solver)
            times[solver].append(dt)
            last[solver] = res
    a, i = statistics.median(times["auto"]), statistics.median(times["ipopt"])
    print(f"{label}: interior {a:8.2f} s, IPOPT {i:8.2f} s, ratio {i / a:5.2f}x")
    return last


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(Path(__file__).resolve().parent.parent / "examples" / "optimize.toml"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hours", type=float, default=0.0)
    ap.add_argument("--husky-logs", type=int, default=0)
    ap.add_argument("--whole", action=argparse.BooleanOptionalAction, default=True,
                    help="also time the whole study (default on)")
    args = ap.parse_args()
    base = D.load_config(args.config)
    D.optimize(with_solver(base, "auto"))               # warm-up: imports, caches
    last = side_by_side(f"co-design NLPs of {Path(args.config).name}",
                        lambda s: codesigns(with_solver(base, s)), args.repeats)
    for robot in last["auto"]:
        da, db = last["auto"][robot][0], last["ipopt"][robot][0]
        diff = max(abs(da[k] - db[k]) / max(abs(db[k]), 1.0) for k in da)
        print(f"  {robot}: design {', '.join(f'{k} = {v:.7g}' for k, v in da.items())}; largest relative "
              f"difference to IPOPT's {diff:.2e}; objective {last['auto'][robot][1]:.9g} vs "
              f"{last['ipopt'][robot][1]:.9g}; iterations {last['auto'][robot][2]} vs {last['ipopt'][robot][2]}")
    if args.whole:
        def whole(s):
            t0 = time.perf_counter()
            r = D.optimize(with_solver(base, s))
            return time.perf_counter() - t0, r
        side_by_side(f"whole study {Path(args.config).name}", whole, args.repeats)
    if args.hours > 0:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            write_mission(folder, args.hours)
            (folder / "opt.toml").write_text(CONFIG_1H)
            cfg1 = D.load_config(folder / "opt.toml")
            side_by_side(f"co-design NLP, {args.hours:g}-h mission", lambda s: codesigns(with_solver(cfg1, s)),
                         args.repeats)
    if args.husky_logs > 0:
        husky(args.husky_logs)
        husky(args.husky_logs, "ipopt")
    return 0


def husky(k: int, nlp_solver: str = "auto") -> None:
    """A Husky co-design on k BorealTC logs (asphalt-pro_00 and sandy_loam-pro_00 first),
    imported as `cvtplan mission import` does, with examples/husky.toml's parameters:
    the wall time of the whole study on the default path (interior)."""
    from cvtplan.cli.main import main as cli

    folder = Path(os.environ.get("CVTPLAN_BOREALTC_DIR", ""))
    names = ["asphalt-pro_00", "sandy_loam-pro_00", "asphalt-pro_01", "sandy_loam-pro_01"][:k]
    if not all((folder / f"{n}.csv").exists() for n in names):
        print(f"husky: the logs {names} are not in {folder} (set CVTPLAN_BOREALTC_DIR)")
        return
    husky_toml = Path(__file__).resolve().parent.parent / "examples" / "husky.toml"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for n in names:
            assert cli(["mission", "import", str(folder / f"{n}.csv"), "--time-col", "time", "--speed-cols",
                    "velL,velR", "--track-width-m", "0.555", "--terrain", n.split("-")[0],
                    "--out", str(tmp / f"{n}.csv"), "-q"]) == 0
        missions = "".join(f'[[mission]]\nmission = "{n}.csv"\nweight = 1.0\n' for n in names)
        cfg = tmp / "husky-opt.toml"
        cfg.write_text(f'params = "{husky_toml}"\n{missions}[design.direct]\n"fixed_gear.ratio" = {{ min = 10.0, '
                       f'max = 60.0 }}\n[design.cvt]\n"fixed_gear.ratio" = {{ min = 10.0, max = 60.0 }}\n')
        t0 = time.perf_counter()
        D.optimize(with_solver(D.load_config(cfg), nlp_solver))
        print(f"husky co-design on {k} BorealTC logs: {time.perf_counter() - t0:.1f} s (whole study, {nlp_solver})")


if __name__ == "__main__":
    sys.exit(main())

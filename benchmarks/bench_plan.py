"""Benchmark the planner: build and solve times, IPOPT iterations, against a baseline.

    python benchmarks/bench_plan.py [--repeats 3] [--skip-6h]

Missions of 10 min, 1 h and 6 h at 1 s samples (a deterministic stop-and-go profile on
asphalt, max ratio rate 0.05 /s, rotor inertia 1e-4 kg m^2).  The baseline builds the same
1-h problem the straightforward way, in the same process: a Python loop creating one SX
expression per collocation point, the battery energy as a collocated state, one flat
SX NLP.  Prints medians and ratios (machines are shared and noisy: compare ratios).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from models.design import resolve  # noqa: E402
from models.params import CvtParams, MotorSection, paper_preset  # noqa: E402
from ocp.collocation import collocation_scheme  # noqa: E402
from ocp.plan import PlanOptions, plan  # noqa: E402
from ocp.problem import MissionData, RatioProblem, point_data, smooth_soc_rate_W  # noqa: E402


def mission(duration_s: float) -> MissionData:
    t = np.arange(0.0, duration_s + 0.5)
    v = 0.9 + 0.6 * np.sin(2 * np.pi * t / 240) + 0.35 * np.sin(2 * np.pi * t / 53 + 1.0)
    v = np.clip(v, 0.0, 2.2)
    v[(t % 900) < 60] = 0.0  # a one-minute stop every 15 min
    # bounded acceleration: smooth the steps
    for _ in range(3):
        v[1:-1] = 0.25 * v[:-2] + 0.5 * v[1:-1] + 0.25 * v[2:]
    return MissionData(f"bench-{duration_s:g}s", t, v, ("asphalt",) * t.size, np.zeros(t.size))


PARAMS = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.05),
                                motor=MotorSection(rotor_inertia_kg_m2=1e-4))


def run_ours(md: MissionData):
    res = plan(md, PARAMS, PlanOptions())
    return res.solver.build_s, res.solver.solve_s, res.solver.iterations, res.cvt.battery_energy_J


def run_baseline(md: MissionData):
    """Straightforward: one SX expression per point in a Python loop; energy as a state."""
    t0 = time.perf_counter()
    cfg = resolve(PARAMS)["cvt"]
    sch = collocation_scheme("radau", 3)
    pts = point_data(cfg, md, sch.tau)
    prob = RatioProblem(cfg)
    d, n = sch.degree, pts.interval_s.size
    w, lbw, ubw, g, lbg, ubg = [], [], [], [], [], []
    rmin, rmax = cfg.ratio_bounds
    rate = cfg.cvt.max_ratio_rate_per_s
    x = ca.SX.sym("x0")
    e = ca.SX.sym("e0")
    w += [x, e]
    lbw += [rmin, 0.0]
    ubw += [rmax, 0.0]
    scale = 1e5
    for k in range(n):
        u = ca.SX.sym(f"u{k}")
        w.append(u), lbw.append(-rate), ubw.append(rate)
        xs, es, ss, iis = [x], [e], [], []
        for j in range(d):
            xj, ej, sj, ij = (ca.SX.sym(f"{nm}{k}_{j}") for nm in ("x", "e", "s", "i"))
            w += [xj, ej, sj, ij]
            lbw += [rmin, -np.inf, 0.0, 0.0]
            ubw += [rmax, np.inf, prob.log_bound, np.inf if pts.moving[j, k] else 0.0]
            xs.append(xj), es.append(ej), ss.append(sj), iis.append(ij)
        h = pts.interval_s[k]
        for j in range(d):
            xj, sj, ij = xs[j + 1], ss[j], iis[j]
            ph = prob.physics(xj, u, sj, ij * prob.current_scale_A, pts.speed_m_s[j, k], pts.accel_m_s2[j, k],
                              pts.traction_force_N[j, k], pts.moving[j, k])
            g += [(ph["current_raw_A"] - ij * prob.current_scale_A) / prob.current_scale_A,
                  (ph["voltage_V"] - cfg.motor.max_voltage_V) / cfg.motor.max_voltage_V,
                  ca.log(xj) - sj, -ca.log(xj) - sj]
            lbg += [-np.inf] * 4
            ubg += [0.0] * 4
            rate_e = smooth_soc_rate_W(ph["battery_power_W"], prob.rated_power_W, prob.peukert_exponent) / scale
            g.append(sum(sch.C[m, j] * xs[m] for m in range(d + 1)) - h * u)
            g.append(sum(sch.C[m, j] * es[m] for m in range(d + 1)) - h * rate_e)
            lbg += [0.0, 0.0]
            ubg += [0.0, 0.0]
        x = ca.SX.sym(f"x{k + 1}")
        e = ca.SX.sym(f"e{k + 1}")
        w += [x, e]
        lbw += [rmin, -np.inf]
        ubw += [rmax, np.inf]
        g += [x - xs[-1], e - es[-1]]
        lbg += [0.0, 0.0]
        ubg += [0.0, 0.0]
    nlp = {"x": ca.vertcat(*w), "f": e, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("baseline", "ipopt", nlp, {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-8,
                                                            "mu_strategy": "adaptive"},
                                                  "print_time": False})
    build = time.perf_counter() - t0
    x0 = np.clip(np.where(np.isfinite(lbw), lbw, 0.0), lbw, ubw)
    x0 = np.array([1.0 if (lo > 0.5 and hi <= 2.0) else v for v, lo, hi in zip(x0, lbw, ubw)])
    t1 = time.perf_counter()
    sol = solver(x0=x0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    solve = time.perf_counter() - t1
    return build, solve, int(solver.stats()["iter_count"]), float(sol["f"]) * scale


def median_runs(fn, md, repeats):
    runs = [fn(md) for _ in range(repeats)]
    return [statistics.median(r[i] for r in runs) for i in range(4)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-6h", action="store_true")
    args = ap.parse_args()
    rows = []
    durations = [600.0, 3600.0] + ([] if args.skip_6h else [21600.0])
    for dur in durations:
        md = mission(dur)
        reps = args.repeats if dur <= 3600 else 1
        b, s, it, e = median_runs(run_ours, md, reps)
        rows.append((f"mapped blocks, {dur / 60:g} min", md.time_s.size - 1, b, s, it, e))
        print(f"{rows[-1][0]:28s} N={rows[-1][1]:6d} build {b:7.3f} s  solve {s:7.3f} s  iters {it:4.0f}  "
              f"E {e:,.1f} J", flush=True)
    md = mission(3600.0)
    b, s, it, e = median_runs(run_baseline, md, max(1, args.repeats // 2))
    rows.append(("baseline loop SX, 60 min", md.time_s.size - 1, b, s, it, e))
    print(f"{rows[-1][0]:28s} N={rows[-1][1]:6d} build {b:7.3f} s  solve {s:7.3f} s  iters {it:4.0f}  "
          f"E {e:,.1f} J", flush=True)
    ours_1h = rows[1]
    base = rows[-1]
    print()
    print(f"1-h build ratio (baseline / ours): {base[2] / ours_1h[2]:.1f}x")
    print(f"1-h build+solve ratio (baseline / ours): {(base[2] + base[3]) / (ours_1h[2] + ours_1h[3]):.1f}x")
    print(f"1-h energy difference ours vs baseline: {abs(ours_1h[5] / base[5] - 1):.2e} (relative)")
    for r in rows[:len(durations)]:
        per = (r[2] + r[3]) / r[1] * 1e3
        print(f"cost per interval, {r[0]}: {per:.3f} ms (build+solve), {r[3] / max(r[4], 1) * 1e3:.1f} ms per iteration")


if __name__ == "__main__":
    main()

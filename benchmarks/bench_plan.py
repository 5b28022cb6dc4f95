"""Benchmark the planner: build and solve times, IPOPT iterations, against a baseline.

    python benchmarks/bench_plan.py [--repeats 3] [--hours 0.1667,1,6,24]

The planner runs as users run it (the banded interior-point method, ocp.solvers.interior); the
same transcription solved by IPOPT (--nlp-solver ipopt) is measured beside it.
Missions of 10 min, 1 h, 6 h and 24 h at 1 s samples (a deterministic stop-and-go profile on
asphalt, max ratio rate 0.05 /s, rotor inertia 1e-4 kg m^2).  The baseline builds the same
1-h problem the straightforward way, in the same process: a Python loop creating one SX
expression per collocation point, the battery energy as a collocated state, one flat
SX NLP.  Every measurement runs in a fresh process (cold build, its own peak RSS); the
total is the whole ``plan`` call (pre-check, bound, guess, build, solve, evaluation), not
imports.  Prints medians and ratios (machines are shared and noisy: compare ratios).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from cvtplan.models.design import resolve  # noqa: E402
from cvtplan.ocp.formulation.collocation import collocation_scheme  # noqa: E402
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, point_data, smooth_soc_rate_W  # noqa: E402
from cvtplan.ocp.options import PlanOptions  # noqa: E402
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset  # noqa: E402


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
    """The planner as users run it: the banded interior-point method (the default)."""
    res = plan(md, PARAMS, PlanOptions())
    assert res.solver.nlp_solver == "interior", res.solver.nlp_solver
    return res.solver.build_s, res.solver.solve_s, res.solver.iterations, res.cvt.battery_energy_J


def run_ipopt(md: MissionData):
    """The same transcription solved by IPOPT with the derivative blocks (--nlp-solver ipopt)."""
    from cvtplan.ocp.options import SolverOptions
    res = plan(md, PARAMS, PlanOptions(solver=SolverOptions(nlp_solver="ipopt")))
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
    x0 = np.array([1.0 if (lo > 0.5 and hi <= 2.0) else v for v, lo, hi in zip(x0, lbw, ubw, strict=True)])
    t1 = time.perf_counter()
    sol = solver(x0=x0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    solve = time.perf_counter() - t1
    return build, solve, int(solver.stats()["iter_count"]), float(sol["f"]) * scale


def run_reference(md: MissionData):
    """The same transcription with CasADi differentiating the mapped graph (no blocks)."""
    from cvtplan.ocp.options import SolverOptions
    res = plan(md, PARAMS, PlanOptions(solver=SolverOptions(derivatives="casadi", nlp_solver="ipopt")))
    return res.solver.build_s, res.solver.solve_s, res.solver.iterations, res.cvt.battery_energy_J


RUNNERS = {"ours": run_ours, "ipopt": run_ipopt, "baseline": run_baseline, "reference": run_reference}


def child(which: str, duration_s: float) -> None:
    """One measurement in a fresh process: prints a JSON line (peak RSS of this process)."""
    import json
    import resource
    md = mission(duration_s)
    t0 = time.perf_counter()
    b, s, it, e = RUNNERS[which](md)
    total = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"build": b, "solve": s, "total": total, "iters": it, "energy": e, "rss_mb": rss_mb,
                      "n": int(md.time_s.size - 1)}))


def measure(which: str, duration_s: float, repeats: int) -> dict:
    import json
    import subprocess
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, __file__, "--child", which, str(duration_s)], check=True,
                             capture_output=True, text=True).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hours", default="0.1667,1,6,24", help="mission durations in hours (comma-separated)")
    ap.add_argument("--child", nargs=2, metavar=("WHICH", "DURATION_S"), help=argparse.SUPPRESS)
    ap.add_argument("--no-reference", action="store_true", help="skip the CasADi-AD reference path")
    ap.add_argument("--ipopt-hours", default="1", help="durations (h) also planned with --nlp-solver ipopt")
    args = ap.parse_args()
    if args.child:
        child(args.child[0], float(args.child[1]))
        return
    import platform
    print(f"machine: {platform.node()}, {platform.processor() or platform.machine()}, "
          f"{__import__('os').cpu_count()} cores; each run in a fresh process; medians of {args.repeats} "
          "(1 run beyond 1 h)")
    head = (f"{'case':34s} {'N':>6s} {'build s':>8s} {'solve s':>8s} {'total s':>8s} {'iters':>5s} "
            f"{'peak RSS MB':>11s} {'kB/int':>7s} {'energy J':>14s}")
    print(head)
    rows = {}

    def show(name, r):
        print(f"{name:34s} {r['n']:6d} {r['build']:8.3f} {r['solve']:8.3f} {r['total']:8.3f} {r['iters']:5.0f} "
              f"{r['rss_mb']:11.0f} {r['rss_mb'] * 1024 / r['n']:7.1f} {r['energy']:14.4f}", flush=True)

    hours = [float(h) for h in args.hours.split(",")]
    # the 1-h comparison interleaved (planner, baseline, reference per repeat), so that the
    # load of a shared machine weighs on all three alike
    which = ["ours", "ipopt", "baseline"] + ([] if args.no_reference else ["reference"])
    one_h = {w: [] for w in which}
    for _ in range(args.repeats):
        for w in which:
            one_h[w].append(measure(w, 3600.0, 1))
    med = {w: {k: statistics.median(r[k] for r in one_h[w]) for k in one_h[w][0]} for w in which}
    for hr in hours:
        if hr == 1.0:
            rows[hr] = med["ours"]
        else:
            rows[hr] = measure("ours", round(hr * 3600.0), args.repeats if hr <= 1 else 1)
        show(f"planner (interior point), {hr:g} h", rows[hr])
    ipopt_rows = {}
    for hr in [float(h) for h in args.ipopt_hours.split(",") if h]:
        ipopt_rows[hr] = med["ipopt"] if hr == 1.0 else measure("ipopt", round(hr * 3600.0), 1)
        show(f"planner (--nlp-solver ipopt), {hr:g} h", ipopt_rows[hr])
    base = med["baseline"]
    show("baseline loop SX, 1 h", base)
    ref = med.get("reference")
    if ref:
        show("reference (CasADi AD), 1 h", ref)
    print()
    if 1.0 in rows:
        ours = rows[1.0]
        print(f"1-h total ratio (baseline / planner): {base['total'] / ours['total']:.1f}x "
              f"(build {base['build'] / max(ours['build'], 1e-9):.1f}x, solve {base['solve'] / ours['solve']:.1f}x)")
        print(f"1-h energy, planner vs baseline: {abs(ours['energy'] / base['energy'] - 1):.2e} relative")
        ip = med["ipopt"]
        print(f"1-h total ratio (--nlp-solver ipopt / planner): {ip['total'] / ours['total']:.1f}x "
              f"(solve {ip['solve'] / ours['solve']:.1f}x); energy {ours['energy'] / ip['energy'] - 1:+.2e} relative")
        if ref:
            print(f"1-h total ratio (reference / planner): {ref['total'] / ours['total']:.1f}x; energy "
                  f"{ours['energy'] / ref['energy'] - 1:+.2e} relative")
    for hr, ip in ipopt_rows.items():
        if hr != 1.0 and hr in rows:
            print(f"{hr:g}-h: --nlp-solver ipopt / planner {ip['total'] / rows[hr]['total']:.1f}x; "
                  f"energy {rows[hr]['energy'] / ip['energy'] - 1:+.2e} relative")
    if len(hours) >= 2:
        lo, hi = rows[hours[0]], rows[hours[-1]]
        expo = np.log(hi["total"] / lo["total"]) / np.log(hi["n"] / lo["n"])
        print(f"cost exponent {hours[0]:g} h -> {hours[-1]:g} h: {expo:.2f}")


if __name__ == "__main__":
    main()

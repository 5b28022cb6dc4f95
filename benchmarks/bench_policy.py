"""The policy's accuracy and its value against the optimum (docs/policy.md).

    python benchmarks/bench_policy.py [--logs DIR] [--figure PNG]

1. Grid study: the interpolation's effect on each built-in mission's energy (no rate
   limit, against the pointwise optimum) for grids of N x N nodes, default spacing and
   uniform spacing.
2. Value of preview, policy column: the causal policy's battery energy beside the optimal
   schedule and direct drive, on the built-in missions and the robot logs of ``--logs``
   (BorealTC CSV files with time, velL, velR; terrain asphalt, or the file's terrain
   column), with the paper preset (no rate limit) and with a 0.05/s rate limit and rotor
   inertia 1e-4 kg m^2.  The policy acts at the planner's knots (its own problem), and at
   20 Hz (the optimum re-evaluated there).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from cvtplan.missions import builtin_names, import_log, load_mission  # noqa: E402
from cvtplan.ocp.controllers.policy import Policy, cvt_configuration, default_forces, default_speeds  # noqa: E402
from cvtplan.ocp.controllers.policy_eval import compare_with_plan, interpolation_check  # noqa: E402
from cvtplan.ocp.options import PlanOptions  # noqa: E402
from cvtplan.ocp.plan import plan
from cvtplan.parameters import paper_preset  # noqa: E402


def grid_study(params) -> list[str]:
    cfg = cvt_configuration(params)
    missions = {n: load_mission(n) for n in builtin_names()}
    rows = ["| nodes | spacing | " + " | ".join(missions) + " |", "|---|---|" + "---|" * len(missions)]
    for n in (16, 24, 32, 48, 64, 96):
        for spacing in ("default", "uniform"):
            if spacing == "default":
                pol = Policy.build(params, default_speeds(cfg, n), default_forces(cfg, n))
            else:
                d = Policy.build(params, default_speeds(cfg, 16), default_forces(cfg, 16))
                pol = Policy.build(params, np.linspace(0, d.speeds_m_s[-1], n),
                                   np.linspace(d.forces_N[0], d.forces_N[-1], n))
            cells = [f"{100 * interpolation_check(pol, m, params)['relative_change']:+.4f} %"
                     for m in missions.values()]
            rows.append(f"| {n} x {n} | {spacing} | " + " | ".join(cells) + " |")
    return rows


def _missions(logs: Path | None):
    out = [(n, load_mission(n)) for n in builtin_names()]
    if logs is not None and logs.is_dir():
        for p in sorted(logs.glob("*.csv")):
            header = p.read_text().splitlines()[0].split(",")
            kw = {"terrain_col": "terrain"} if "terrain" in header else {"terrain": "asphalt"}
            m, _ = import_log(p, "time", ["velL", "velR"], **kw)
            out.append((p.stem, m))
    return out


def value_table(logs: Path | None):
    preset = paper_preset()
    limited = preset.replace(cvt=dataclasses.replace(preset.cvt, max_ratio_rate_per_s=0.05),
                             motor=dataclasses.replace(preset.motor, rotor_inertia_kg_m2=1e-4))
    rows = ["| mission | robot | direct drive [J] | optimal CVT [J] | policy, planner's knots [J] | kept saving "
            "| policy, 20 Hz [J] | kept saving | policy within limits |",
            "|---|---|---|---|---|---|---|---|---|"]
    fig_data = []
    for label, params in (("preset", preset), ("0.05/s, J 1e-4", limited)):
        pol = Policy.build(params)
        for name, m in _missions(logs):
            res = plan(m, params, PlanOptions())
            a, b = compare_with_plan(pol, res), compare_with_plan(pol, res, control_period_s=0.05)
            d = res.direct_battery_energy_J

            def kept(c):
                k = c.kept_saving_percent
                return "-" if k is None else f"{k:.2f} %"
            rows.append(f"| {name} | {label} | {'-' if d is None else f'{d:,.0f}'} | {res.battery_energy_J:,.0f} | "
                        f"{a.run.battery_energy_J:,.0f} | {kept(a)} | {b.run.battery_energy_J:,.0f} | {kept(b)} | "
                        f"{'yes' if a.run.feasible and b.run.feasible else 'no'} |")
            fig_data.append((f"{name} ({'preset' if label == 'preset' else 'rate-limited'})", d, res.battery_energy_J, a.run.battery_energy_J))
            print(rows[-1], flush=True)
    return rows, fig_data


def figure(fig_data, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(11, 5))
    x = np.arange(len(fig_data))
    for k, (what, off) in enumerate((("optimal CVT", -0.2), ("policy (planner's knots)", 0.2))):
        vals = [100 * ((o if k == 0 else p) / d - 1) if d else np.nan for _, d, o, p in fig_data]
        ax.bar(x + off, vals, 0.4, label=what)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, [f[0] for f in fig_data], fontsize=7, rotation=55, ha="right")
    ax.set_ylabel("battery energy vs direct drive [%]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--logs", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data" / "borealtc")
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--skip-grid", action="store_true")
    args = ap.parse_args()
    if not args.skip_grid:
        print("\n".join(grid_study(paper_preset())), flush=True)
    rows, data = value_table(args.logs)
    print("\n".join(rows))
    if args.figure:
        figure(data, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())

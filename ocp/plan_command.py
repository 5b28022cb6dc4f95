"""``cvtplan plan MISSION``: the optimal CVT schedule against direct drive, as a user sees it."""
from __future__ import annotations

import sys

from models.params import load as load_params

from ._io import check_output_dir, check_output_file, write_json_atomic, write_text_atomic
from .plan import PlanOptions, plan
from .solve import SolverOptions


def endurance(res) -> dict:
    """How long each robot runs the mission, repeated, on a full pack.

    With the Peukert rate form the state-of-charge energy of identical repetitions adds
    up, so the pack lasts E_nom / E_mission repetitions (a fractional last one counted
    pro rata in time).
    """
    out = {}
    for name, energy in (("cvt", res.cvt.battery_energy_J), ("direct", res.direct.evaluation.battery_energy_J)):
        cfg = res.configs[name]
        feasible = name == "cvt" or res.direct.feasible
        if not feasible or energy <= 0:
            out[name] = {"repetitions": None, "endurance_s": None, "endurance_h": None}
            continue
        reps = cfg.battery.nominal_energy_J / energy
        out[name] = {"repetitions": reps, "endurance_s": reps * res.mission.duration_s,
                     "endurance_h": reps * res.mission.duration_s / 3600.0}
    return out


def format_table(res, endurance_info=None) -> str:
    c, d = res.cvt, res.direct.evaluation
    rows = [
        ("", "CVT (optimal)", "direct drive"),
        ("battery energy [J]", f"{c.battery_energy_J:,.0f}", f"{d.battery_energy_J:,.0f}"),
        ("battery energy [Wh]", f"{c.battery_energy_J / 3600:.3f}", f"{d.battery_energy_J / 3600:.3f}"),
        ("electrical energy [Wh]", f"{c.electrical_energy_J / 3600:.3f}", f"{d.electrical_energy_J / 3600:.3f}"),
        ("mean powertrain efficiency", f"{res.mean_powertrain_efficiency(c):.3f}",
         f"{res.mean_powertrain_efficiency(d):.3f}"),
        ("robot mass [kg]", f"{res.configs['cvt'].mass_kg:.2f}", f"{res.configs['direct'].mass_kg:.2f}"),
        ("drives the whole mission", "yes" if res.cvt_feasible else "NO (limits exceeded)",
         "yes" if res.direct.feasible else "NO (energy: drivable part)"),
    ]
    if endurance_info:
        def fmt(e):
            return "-" if e["endurance_h"] is None else f"{e['endurance_h']:.2f} h ({e['repetitions']:.2f} missions)"
        rows.append(("endurance on a full pack", fmt(endurance_info["cvt"]), fmt(endurance_info["direct"])))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    lines = [f"{r[0]:<{w0}}  {r[1]:>{w1}}  {r[2]}" for r in rows]
    md = res.mission
    head = f"Mission {md.name!r}: {md.duration_s:g} s, {md.distance_m:.1f} m"
    sv = res.saving_percent
    if sv is None and res.direct.feasible:
        verdict = f"Verdict: no comparison: {res.saving_note}"
    elif sv is None:
        verdict = ("Verdict: direct drive cannot drive all of this mission; the CVT can "
                   f"({len(res.direct.infeasible_spans)} span(s) out of reach: "
                   + ", ".join(f"{s['start_s']:g}-{s['end_s']:g} s" for s in res.direct.infeasible_spans[:5]) + ")")
    elif sv > 0:
        verdict = f"Verdict: the CVT saves {sv:.2f} % of the battery energy on this mission"
    else:
        verdict = f"Verdict: the CVT costs {-sv:.2f} % more battery energy than direct drive on this mission"
    s = res.solver
    tail = (f"quasi-static bound {res.bound.battery_energy_J:,.0f} J; solver: IPOPT {s.status}, "
            f"{s.iterations} iterations, build {s.build_s:.2f} s, solve {s.solve_s:.2f} s, "
            f"{s.variables} variables ({s.scheme} degree {s.degree}, {s.intervals} intervals)")
    return "\n".join([head, *lines, verdict, tail])


def plan_command(args) -> int:
    from missions import load_mission

    out_dir = check_output_dir(args.out, "--out")      # every output checked before any work
    json_path = check_output_file(args.json, "--json")
    if out_dir is not None:
        for name in ("plan.json", "schedule.csv", "plan.png"):
            check_output_file(out_dir / name, "--out")
    params = load_params(args.params)
    mission = load_mission(args.mission)
    opts = PlanOptions(scheme=args.scheme, degree=args.degree, refine=args.refine,
                       max_interval_s=args.max_interval,
                       solver=SolverOptions(max_iter=args.max_iter), progress=not args.quiet,
                       method=getattr(args, "method", "collocation"), dp_levels=getattr(args, "dp_levels", 81))
    if args.max_iter < 1:
        from models.errors import InputError
        raise InputError(f"--max-iter {args.max_iter}: must be >= 1")
    res = plan(mission, params, opts)
    data = res.to_dict()
    endu = endurance(res) if args.endurance else None
    if endu:
        data["endurance"] = endu
    print(format_table(res, endu))
    if out_dir is not None:
        if not args.quiet:
            print(f"cvtplan: writing {out_dir}/plan.json, schedule.csv, plan.png", file=sys.stderr)
        write_json_atomic(out_dir / "plan.json", data)
        write_text_atomic(out_dir / "schedule.csv", res.to_csv())
        res.plot(out_dir / "plan.png")
    if json_path is not None:
        write_json_atomic(json_path, data)
    return 0

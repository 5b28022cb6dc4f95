"""``cvtplan mpc MISSION`` (a speed mission, or a route: ``--horizon-m``) and ``cvtplan preview
MISSION...`` (docs/mpc.md)."""
from __future__ import annotations

import argparse
import sys

from cvtplan.messages.errors import InputError
from cvtplan.messages.shown import count, fixed
from cvtplan.ocp.controllers.mpc import MpcOptions, MpcResult, check_horizon
from cvtplan.ocp.options import SolverOptions
from cvtplan.ocp.outputs.output import OutputSet, check_figure_path, write_figure, write_json, write_schedule_outputs
from cvtplan.ocp.studies.commands import mpc_options, mpc_study, preview_study, route_mpc_study
from cvtplan.parameters.params import load as load_params
from cvtplan.runtime import interrupts


def _options(args: argparse.Namespace) -> MpcOptions:
    return mpc_options(args.dt, args.max_iter, None if args.quiet else interrupts.say, "--max-iter")   # as cvtplan.mpc


def format_mpc(res: MpcResult) -> str:
    s = res.solve_time_stats()
    d = res.to_dict()["direct"]["battery_energy_J"]
    lines = [
        f"Mission {res.mission.name!r} on a {res.dt_s:g} s grid: {res.mission.duration_s:g} s, "
        f"{res.mission.distance_m:.1f} m",
        f"MPC, {res.horizon_s:g} s preview, {res.step_s:g} s step: {res.battery_energy_J:,.0f} J "
        f"({fixed(res.excess_percent, 4, sign=True)} % against the optimum)",
        f"optimum (whole mission known):   {res.optimum.battery_energy_J:,.0f} J",
        "direct drive:                    " + ("cannot drive the whole mission" if d is None else f"{d:,.0f} J"),
        "limits (voltage, current, rate): " + ("respected" if res.feasible else "BROKEN on the applied schedule"),
        f"step solve time: median {1e3 * s['median']:.1f} ms, p95 {1e3 * s['p95']:.1f} ms, max "
        f"{1e3 * s['max']:.1f} ms over {s['steps']} steps = {100 * s['median'] / res.step_s:.1f} % / "
        f"{100 * s['p95'] / res.step_s:.1f} % / {100 * s['max'] / res.step_s:.1f} % of the {res.step_s:g} s step",
    ]
    if res.fallback_steps:
        lines.append(f"solver: the interior-point method on every step but {res.fallback_steps}, solved by IPOPT "
                     "after it (as plan falls back)")
    return "\n".join(lines)


def format_route_mpc(res) -> str:
    rt = res.route
    lines = [f"Route {rt.name!r}: {rt.length_m:.1f} m, {count(len(rt.legs), 'leg')}, {count(len(rt.stops), 'stop')}"
             + (f", time budget {rt.time_budget_s:g} s" if rt.time_budget_s is not None else ""),
             f"MPC, {res.horizon_m:g} m preview, one mesh interval (<= {res.optimum.options.max_interval_m:g} m) "
             "per step:",
             f"{'':14}{'energy (J)':>14}{'optimum (J)':>14}{'excess':>10}{'trip (s)':>10}{'optimum (s)':>13}"]
    for name, label in (("cvt", "CVT"), ("direct", "direct drive")):
        r = getattr(res, name)
        lines.append(f"{label:14}{r.battery_energy_J:>14,.0f}{r.optimum_energy_J:>14,.0f}{fixed(r.excess_percent, 4, sign=True):>9s}%"
                     f"{r.trip_time_s:>10.2f}{r.optimum_trip_time_s:>13.2f}")
    ok = res.cvt.feasible and res.direct.feasible
    lines.append("limits (voltage, current): " + ("respected" if ok else "BROKEN on an applied trip"))
    return "\n".join(lines)


def route_mpc_command(args: argparse.Namespace, route) -> int:
    from cvtplan.ocp.controllers.route_mpc import check_horizon_m
    from cvtplan.ocp.routes.route import RouteOptions

    if args.horizon_s is not None:
        raise InputError(f"--horizon-s: not for a route ({route.source}): give the preview in metres, --horizon-m")
    if args.horizon_m is None:
        raise InputError(f"--horizon-m: required for a route ({route.source}): the preview distance in metres")
    horizon_m = check_horizon_m(args.horizon_m)
    if args.max_iter < 1:
        raise InputError(f"--max-iter {args.max_iter}: must be >= 1")
    outputs = OutputSet()
    out_dir = outputs.folder(args.out, "--out", ("mpc.json",))
    json_path = outputs.file(args.json, "--json")
    params = load_params(args.params)
    opts = RouteOptions(progress=None if args.quiet else interrupts.say, solver=SolverOptions(max_iter=args.max_iter))
    report = interrupts.responsive(route_mpc_study, route, params, horizon_m, opts)   # cvtplan.mpc
    res, data = report.result, report.data
    with outputs.writing() as w:
        if out_dir is not None:
            write_json(w, out_dir / "mpc.json", data)
        if json_path is not None:
            write_json(w, json_path, data)
    print(format_route_mpc(res))
    return 0


def mpc_command(args: argparse.Namespace) -> int:
    from cvtplan.missions import load_mission
    from cvtplan.missions.route import route_or_none

    route = route_or_none(args.mission)
    if route is not None:
        return route_mpc_command(args, route)
    if args.horizon_m is not None:
        raise InputError(f"--horizon-m: for a route; {args.mission} is a speed mission: give --horizon-s")
    if args.horizon_s is None:
        raise InputError("--horizon-s: required for a speed mission: the preview horizon in seconds")
    outputs = OutputSet()
    out_dir = outputs.folder(args.out, "--out", ("mpc.json", "schedule.csv", "mpc.png"))
    json_path = outputs.file(args.json, "--json")
    opts = _options(args)
    check_horizon(args.horizon_s, args.step_s, args.dt)
    params = load_params(args.params)
    mission = load_mission(args.mission)
    # long stretches inside CasADi, LAPACK and IPOPT (C/C++): in a worker thread, so signals are answered at once
    report = interrupts.responsive(mpc_study, mission, params, args.horizon_s, args.step_s, opts)   # cvtplan.mpc
    res, data = report.result, report.data
    write_schedule_outputs(outputs, out_dir, "mpc", data, res, json_path)
    print(format_mpc(res))
    return 0


def _horizons(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise InputError(f"--horizons {text!r}: must be comma-separated seconds, e.g. 2,5,10,30") from None
    if not vals:
        raise InputError(f"--horizons {text!r}: give at least one horizon in seconds")
    return vals


def preview_command(args: argparse.Namespace) -> int:
    from cvtplan.missions.catalog import load_speed_mission
    from cvtplan.ocp.studies import preview as PV

    outputs = OutputSet()
    out_dir = outputs.folder(args.out, "--out", ("preview.json", "preview.csv", "preview.png"))
    json_path = outputs.file(args.json, "--json")
    plot_path = outputs.file(args.plot, "--plot", check=check_figure_path)
    opts = _options(args)
    horizons = _horizons(args.horizons)
    for h in horizons:
        check_horizon(h, args.step_s, args.dt, "--horizons")
    params = load_params(args.params)
    missions = [load_speed_mission(m, "cvtplan preview") for m in args.missions]
    report = interrupts.responsive(preview_study, missions, params, horizons, args.step_s, opts.dt_s, opts.solver,
                                   progress=None if args.quiet else interrupts.say)   # cvtplan.preview
    rows, data = report.rows, report.data
    if not args.quiet:
        print("cvtplan preview: writing the outputs", file=sys.stderr)
    with outputs.writing() as w:
        if out_dir is not None:
            write_json(w, out_dir / "preview.json", data)
            w.text(out_dir / "preview.csv", PV.to_csv(rows))
            write_figure(w, PV.plot(rows), out_dir / "preview.png")
        if plot_path is not None:
            write_figure(w, PV.plot(rows), plot_path)
        if json_path is not None:
            write_json(w, json_path, data)
    print(PV.format_table(rows))
    return 0

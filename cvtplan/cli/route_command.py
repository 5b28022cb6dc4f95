"""``cvtplan plan ROUTE``: speed and ratio planned together over a route (ocp.routes.route)."""
from __future__ import annotations

import argparse
import sys

from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs.output import OutputSet, write_figure, write_json
from cvtplan.parameters.params import load as load_params
from cvtplan.runtime import interrupts

#: plan's options that a route does not take (the route has its own distance mesh).
_SPEED_ONLY = (("refine", "--refine"), ("max_interval", "--max-interval"), ("method", "--method"),
               ("dp_levels", "--dp-levels"), ("endurance", "--endurance"), ("policy", "--policy"),
               ("policy_file", "--policy-file"), ("break_even", "--break-even"))


def route_plan_command(args: argparse.Namespace, route) -> int:
    import dataclasses

    from cvtplan.ocp.options import SolverOptions
    from cvtplan.ocp.routes.route import RouteOptions
    from cvtplan.ocp.routes.route_output import (
        format_route_table,
        pareto_csv,
        pareto_figure,
        route_figure,
        route_schedule_csv,
    )
    from cvtplan.ocp.studies.plan_study import prepare_plan, route_calibration_note

    for dest, flag in _SPEED_ONLY:
        if getattr(args, dest, None) not in (None, False):
            raise InputError(f"{flag}: not for a route ({route.source}): a route is meshed in distance")
    outputs = OutputSet()
    names = ("plan.json", "schedule.csv", "plan.png") + (("pareto.csv", "pareto.png") if args.pareto else ())
    out_dir = outputs.folder(args.out, "--out", names)
    json_path = outputs.file(args.json, "--json")
    params = load_params(args.params)
    opts = RouteOptions(progress=None if args.quiet else interrupts.say)
    if args.degree is not None:
        opts = dataclasses.replace(opts, degree=int(args.degree))
    if args.scheme is not None:
        opts = dataclasses.replace(opts, scheme=args.scheme)
    if args.max_iter is not None:
        opts = dataclasses.replace(opts, solver=SolverOptions(max_iter=int(args.max_iter)))
    job = prepare_plan(route, params, opts, time_budget_s=args.time_budget, pareto=args.pareto)  # cvtplan.plan
    report = interrupts.responsive(job.run)
    res, data = report.result, report.data
    if out_dir is not None and not args.quiet:
        print(f"cvtplan: writing {out_dir}/" + ", ".join(names), file=sys.stderr)
    with outputs.writing() as w:
        if out_dir is not None:
            write_json(w, out_dir / "plan.json", data)
            w.text(out_dir / "schedule.csv", route_schedule_csv(res))
            write_figure(w, route_figure(res), out_dir / "plan.png")
            if res.pareto is not None:
                w.text(out_dir / "pareto.csv", pareto_csv(res.pareto))
                write_figure(w, pareto_figure(res.pareto), out_dir / "pareto.png")
        if json_path is not None:
            write_json(w, json_path, data)
    print(format_route_table(res))
    note = route_calibration_note(args.params)   # report.uncertainty_text of cvtplan.plan
    if note:
        print(note)
    return 0


"""``cvtplan plan MISSION``: the optimal CVT schedule against direct drive, as a user sees it."""
from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import TYPE_CHECKING

from cvtplan.missions import load_mission
from cvtplan.ocp.options import check_dp_levels, cli_plan_options
from cvtplan.ocp.outputs.output import OutputSet, write_schedule_outputs
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import load as load_params
from cvtplan.runtime import interrupts

if TYPE_CHECKING:
    from cvtplan.ocp.outputs.result import PlanResult
    from cvtplan.ocp.studies.break_even import BreakEven


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def format_table(res: PlanResult, endurance_info: dict | None = None) -> str:
    """The result table and verdict ``cvtplan plan`` prints.

    Numbers are right-aligned in their columns.  A value that is undefined (direct drive's
    totals on a mission it cannot drive in full, an efficiency or endurance when nothing is
    drawn) is ``-`` with a note mark, and the notes under the table say why.
    """
    c, d, direct = res.cvt, res.direct.evaluation, res.direct
    ok = direct.feasible
    marks = {"cvt": " [2]", "direct": " [2]" if ok else " [1]"}

    def cells(fmt, cvt_value, direct_value):
        return tuple("-" + marks[name] if v is None else format(v, fmt)
                     for name, v in (("cvt", cvt_value), ("direct", direct_value)))

    def wh(x):
        return None if x is None else x / 3600

    e_d = res.direct_battery_energy_J
    el_d = d.electrical_energy_J if ok else None
    rows = [
        ("", "CVT (optimal)", "direct drive"),
        ("battery energy [J]", *cells(",.0f", c.battery_energy_J, e_d)),
        ("battery energy [Wh]", *cells(".3f", wh(c.battery_energy_J), wh(e_d))),
        ("electrical energy [Wh]", *cells(".3f", wh(c.electrical_energy_J), wh(el_d))),
        ("mean powertrain efficiency", *cells(".3f", res.mean_powertrain_efficiency(c),
                                              res.mean_powertrain_efficiency(d) if ok else None)),
        ("robot mass [kg]", *cells(".2f", res.configs["cvt"].mass_kg, res.configs["direct"].mass_kg)),
        ("drives the whole mission", "yes" if res.cvt_feasible else "NO (limits exceeded)",
         "yes" if ok else "NO" + marks["direct"]),
    ]
    if endurance_info:
        def fmt(name):
            e = endurance_info[name]
            if e["endurance_h"] is None:
                return "-" + marks[name]
            return f"{e['endurance_h']:.2f} h ({e['repetitions']:.2f} missions)"
        rows.append(("endurance on a full pack", fmt("cvt"), fmt("direct")))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}".rstrip() for r in rows]
    notes = []
    if not ok:
        part = (f"the {direct.drivable_s:.4g} s of it that it can drive draw {d.battery_energy_J:,.0f} J"
                if direct.drivable_s > 0 else "it can drive no part of it")
        notes.append(f"[1] {direct.undefined_reason}; {part}")
    if any(cell.endswith("[2]") for r in rows for cell in r):
        notes.append("[2] undefined: the mission draws no battery energy")
    md = res.mission
    head = f"Mission {md.name!r}: {md.duration_s:g} s, {md.distance_m:.1f} m"
    sv = res.saving_percent
    if not res.cvt_feasible:
        where = res.cvt_violation_spans()
        at = ("" if not where else " at t = " + ", ".join(f"{a:.6g}-{b:.6g} s" for a, b in where[:5])
              + (f" and {len(where) - 5} more" if len(where) > 5 else ""))
        verdict = (f"Verdict: the CVT schedule exceeds a motor limit{at} by more than the planner's tolerance; "
                   "no comparison (try a smaller --max-interval, more --refine, --degree 2 or a larger --max-iter)")
    elif sv is None and ok:
        verdict = f"Verdict: no comparison: {res.saving_note}"
    elif sv is None:
        spans = direct.infeasible_spans
        verdict = ("Verdict: direct drive cannot drive all of this mission; the CVT can "
                   f"({_plural(len(spans), 'span')} out of reach: "
                   + ", ".join(f"{s['start_s']:g}-{s['end_s']:g} s" for s in spans[:5])
                   + (f" and {len(spans) - 5} more" if len(spans) > 5 else "") + ")")
    elif sv > 0:
        verdict = f"Verdict: the CVT saves {sv:.2f} % of the battery energy on this mission"
    else:
        verdict = f"Verdict: the CVT costs {-sv:.2f} % more battery energy than direct drive on this mission"
    s = res.solver
    if s.method == "dp":
        tail = (f"quasi-static bound {res.bound.battery_energy_J:,.0f} J; solver: {s.status}, "
                f"solve {s.solve_s:.2f} s ({_plural(s.intervals, 'interval')}, evaluated on {s.scheme} degree "
                f"{s.degree} points)")
    else:
        name = {"interior": "interior point", "ipopt": "IPOPT"}.get(s.nlp_solver, s.nlp_solver or "IPOPT")
        tail = (f"quasi-static bound {res.bound.battery_energy_J:,.0f} J; solver: {name} {s.status}, "
                f"{_plural(s.iterations, 'iteration')}, build {s.build_s:.2f} s, solve {s.solve_s:.2f} s, "
                f"{_plural(s.variables, 'variable')} ({s.scheme} degree {s.degree}, "
                f"{_plural(s.intervals, 'interval')})")
    return "\n".join([head, *lines, *notes, verdict, tail, *_accuracy_lines(res)])


def _passes(n: int) -> str:
    return f"{n} pass{'' if n == 1 else 'es'}"


def _accuracy_lines(res: PlanResult) -> list[str]:
    """The energy error estimate of each robot and what the mesh refinement did."""
    parts = []
    for robot, label in (("cvt", "CVT"), ("direct", "direct drive")):
        err = res.energy_error_J(robot)
        if err is None:
            continue
        e = res.cvt.battery_energy_J if robot == "cvt" else res.direct.evaluation.battery_energy_J
        rel = f" ({abs(err) / e:.1e} relative)" if e > 0 else ""
        parts.append(f"{label} {abs(err):,.3g} J{rel}")
    if not parts:
        return []
    line = "energy error estimate (dense check between the collocation points): " + ", ".join(parts)
    m = res.mesh
    if m is None or m.tol is None:
        return [line + "; no mesh refinement (--tol 0)"]
    line += (f"; mesh refined in {_passes(m.passes)} ({m.start_intervals} -> {m.intervals} intervals, "
             f"--tol {m.tol:g})")
    if m.converged:
        return [line]
    from cvtplan.ocp.plan import MESH_GROWTH_CAP, MESH_GROWTH_FREE
    return [line, f"warning: the mesh refinement stopped after {_passes(m.passes)} (the caps are {m.max_passes} "
                  f"passes and {MESH_GROWTH_CAP}x the first mesh's intervals plus {MESH_GROWTH_FREE}) before the error estimate was "
                  f"within --tol {m.tol:g} and every limit held between the points: the figures above carry "
                  "the error shown (a higher --degree or a smaller --max-interval helps)"]


def plan_command(args: argparse.Namespace) -> int:
    from cvtplan.missions.route import route_or_none
    from cvtplan.ocp.studies.plan_study import load_calibration, prepare_plan, resolve_policy

    route = route_or_none(args.mission)
    if route is not None:
        from cvtplan.cli.route_command import route_plan_command
        return route_plan_command(args, route)
    for flag, value in (("--time-budget", getattr(args, "time_budget", None)), ("--pareto", getattr(args, "pareto", None))):
        if value is not None:
            from cvtplan.messages.errors import InputError
            raise InputError(f"{flag}: only for a route ({args.mission} is a speed mission)")

    outputs = OutputSet()                               # every output checked before any work
    out_dir = outputs.folder(args.out, "--out", ("plan.json", "schedule.csv", "plan.png"))
    json_path = outputs.file(args.json, "--json")
    params = load_params(args.params)
    mission = load_mission(args.mission)
    # a --policy-file from other parameters, or a faulty calibration.json beside --params, fails before planning
    policy = resolve_policy(args.policy_file if getattr(args, "policy_file", None) is not None else args.policy, params)
    calibration = load_calibration(args.params, params)
    opts = cli_plan_options(args, progress=None if args.quiet else interrupts.say)
    if args.method is not None:
        opts = dataclasses.replace(opts, method=args.method)
    if args.dp_levels is not None:
        opts = dataclasses.replace(opts, dp_levels=check_dp_levels(args.dp_levels, f"--dp-levels {args.dp_levels}"))
    if args.nlp_solver is not None:
        opts = dataclasses.replace(opts, solver=dataclasses.replace(opts.solver, nlp_solver=args.nlp_solver))
    # the library call behind cvtplan.plan, with the calibration.json beside --params
    job = dataclasses.replace(prepare_plan(mission, params, opts, endurance=bool(args.endurance), policy=policy,
                                           break_even=bool(getattr(args, "break_even", False)), calibration=False,
                                           progress=None if args.quiet else interrupts.say),
                              calibration=calibration, planner=lambda m, p, o: plan(m, p, o))

    # the planner spends seconds inside C++ calls on a long mission, where Python runs no
    # signal handler: it runs in a worker thread, and SIGINT/SIGTERM are answered at once
    report = interrupts.responsive(job.run)
    res, data, endu = report.result, report.data, report.endurance
    if out_dir is not None and not args.quiet:
        print(f"cvtplan: writing {out_dir}/plan.json, schedule.csv, plan.png", file=sys.stderr)
    write_schedule_outputs(outputs, out_dir, "plan", data, res, json_path)  # all in place at the end, or none
    print(format_table(res, endu))                      # only once the outputs are in place
    if report.policy_text is not None:
        print(report.policy_text)
    if report.break_even:
        print("\n".join(format_break_even(*report.break_even)))
    if report.uncertainty_text is not None:
        print(report.uncertainty_text)
    return 0


def format_break_even(mass: BreakEven, eff: BreakEven) -> list[str]:
    """The break-even lines under the plan table: value (or '-') and the verdict of each."""
    def value(b, fmt):
        return "-" if b.value is None else format(b.value, fmt)
    return [f"break-even CVT mass [kg per CVT]: {value(mass, '.4g')}. {mass.verdict}",
            f"break-even constant CVT efficiency: {value(eff, '.4f')}. {eff.verdict}"]

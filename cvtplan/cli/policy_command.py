"""``cvtplan policy``: build the ratio table, report its accuracy, write policy.csv/.json/.h.

The plan command's ``--policy`` drives the table causally over the planned mission and reports
it beside the optimum (:func:`cvtplan.ocp.studies.plan_study.add_plan_policy`).
"""
from __future__ import annotations

import sys

from cvtplan.ocp.controllers.policy_limits import (
    DEFAULT_FORCE_POINTS,
    DEFAULT_SPEED_POINTS,
    MAX_POINTS,
    MAX_POINTS_PER_AXIS,
    MIN_POINTS_PER_AXIS,
)

#: The aim for the table: interpolation moves a mission's energy by less than this (relative).
INTERPOLATION_TOLERANCE = 5e-4


#: ``cvtplan policy --help``: what the command makes, and for whom.
DESCRIPTION = (
    "Tabulate the battery-optimal CVT ratio against wheel speed and traction force, for the "
    "engineers who program a robot's transmission controller: writes policy.csv, policy.json "
    "and the C99 header policy.h, and reports how close the table comes to the pointwise "
    "optimum, in mission energy, on the missions given (by default the built-in ones). "
    "'cvtplan plan MISSION --policy' drives it over a mission (docs/policy.md).")


def add_subcommand(sub) -> None:
    """The ``policy`` subparser (its handler imports the numerical modules only when run)."""
    p = sub.add_parser("policy", help="the optimal ratio as a table of speed and force, for a controller "
                                      "(policy.csv, policy.json, policy.h)",
                       description=DESCRIPTION)
    p.add_argument("missions", nargs="*", metavar="MISSION",
                   help="mission files or built-in names on which to report the table's accuracy "
                        "(default: the built-in missions)")
    p.add_argument("--params", metavar="F",
                   help="parameter TOML file (docs/parameters.md; default: the paper preset)")
    p.add_argument("--out", default="policy", metavar="DIR",
                   help="write policy.csv, policy.json and policy.h here (default: policy)")
    nodes = (f"a node count N ({MIN_POINTS_PER_AXIS} to {MAX_POINTS_PER_AXIS}, the default spacing) or the "
             "nodes themselves, comma-separated and strictly increasing")
    total = f"at most {MAX_POINTS:,} points in all"
    p.add_argument("--speeds", default=None, metavar="N|V1,V2,...",
                   help=f"speed nodes in m/s (default {DEFAULT_SPEED_POINTS}): {nodes}, from 0 or more; {total}")
    p.add_argument("--forces", default=None, metavar="N|F1,F2,...",
                   help=f"traction force nodes in N (default {DEFAULT_FORCE_POINTS}): {nodes}; a list that "
                        f"starts with a negative force needs the = form, --forces=-200,-100,...; {total}")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress messages (the table and its accuracy are still reported)")
    p.set_defaults(handler=policy_command)


def policy_command(args) -> int:
    from cvtplan.missions.catalog import load_speed_mission
    from cvtplan.ocp.controllers.policy import (
        FILES,
        Policy,
        cvt_configuration,
        default_forces,
        default_speeds,
        parse_axis,
    )
    from cvtplan.parameters.params import load as load_params
    from cvtplan.runtime.files import OutputSet

    OutputSet().folder(args.out, "--out", FILES)  # checked before any work (written by Policy.write)
    out_dir = args.out
    params = load_params(args.params)
    cfg = cvt_configuration(params)
    speeds = parse_axis(args.speeds, "--speeds", "m/s",
                        lambda n: default_speeds(cfg, DEFAULT_SPEED_POINTS if n is None else n), nonnegative=True)
    forces = parse_axis(args.forces, "--forces", "N",
                        lambda n: default_forces(cfg, DEFAULT_FORCE_POINTS if n is None else n))
    given = list(getattr(args, "missions", None) or [])
    missions = [(name, load_speed_mission(name, "cvtplan policy")) for name in given]   # a bad mission fails before any work
    if not args.quiet:
        print("cvtplan: building the table", file=sys.stderr)
    pol = Policy.build(params, speeds, forces)
    ns, nf = pol.shape
    if not args.quiet:
        which = f"{len(given)} given mission{'s' if len(given) != 1 else ''}" if given else "the built-in missions"
        print(f"cvtplan: checking the table's accuracy on {which}", file=sys.stderr)
    report = accuracy_report(pol, params, missions or None)
    paths = pol.write(out_dir)
    print(f"policy: {ns} speeds ({speeds[0]:g} to {speeds[-1]:.4g} m/s) x {nf} forces ({forces[0]:.4g} to "
          f"{forces[-1]:.4g} N), {int(pol.drivable.sum()):,} of {ns * nf:,} points drivable")
    print(f"ratio range {pol.ratio_min:g}-{pol.ratio_max:g}, rate limit {pol.max_ratio_rate_per_s:g}/s; "
          f"parameters_sha256 {pol.parameters_sha256}")
    print(report)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def accuracy_report(pol, params, missions=None) -> str:
    """The interpolation's effect on each mission's energy (no rate limit), against the
    pointwise optimum: on ``missions`` (``(name, mission)`` pairs, the user's), or by default
    on the built-in missions.  The line says which."""
    from cvtplan.missions import builtin_names, load_mission
    from cvtplan.ocp.controllers.policy_eval import interpolation_check

    if missions is None:
        missions, which = [(name, load_mission(name)) for name in builtin_names()], "the built-in missions"
    else:
        which = "the given mission" + ("s" if len(missions) != 1 else "")
    parts, worst, checked = [], 0.0, 0
    for name, mission in missions:
        c = interpolation_check(pol, mission, params)
        if not c["bound_feasible"]:  # this robot cannot drive the mission: no optimum to compare with
            parts.append(f"{name} not drivable")
            continue
        checked += 1
        worst = max(worst, abs(c["relative_change"]))
        parts.append(f"{name} {100 * c['relative_change']:+.4f} %")
    if checked:
        verdict = ("within" if worst < INTERPOLATION_TOLERANCE else "NOT within") + \
            f" {100 * INTERPOLATION_TOLERANCE:g} %"
    else:
        verdict = "not checked: no mission is drivable by this robot"
    return f"interpolation against the pointwise optimum (energy, on {which}): " + ", ".join(parts) + \
        f": {verdict}"


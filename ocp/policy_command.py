"""``cvtplan policy``: build the ratio table, report its accuracy, write policy.csv/.json/.h.

The plan command's ``--policy`` (:func:`plan_policy`) drives the table causally over the
planned mission and reports it beside the optimum (:mod:`cvtplan.ocp.policy_eval`).
"""
from __future__ import annotations

import sys

from .policy_limits import (
    DEFAULT_FORCE_POINTS,
    DEFAULT_SPEED_POINTS,
    MAX_POINTS,
    MAX_POINTS_PER_AXIS,
    MIN_POINTS_PER_AXIS,
)

#: The aim for the table: interpolation moves a mission's energy by less than this (relative).
INTERPOLATION_TOLERANCE = 5e-4


def add_subcommand(sub) -> None:
    """The ``policy`` subparser (its handler imports the numerical modules only when run)."""
    p = sub.add_parser("policy", help="the optimal ratio as a table of speed and force, for a controller "
                                      "(policy.csv, policy.json, policy.h)")
    p.add_argument("--params", metavar="F",
                   help="parameter TOML file (docs/parameters.md; default: the paper preset)")
    p.add_argument("--out", default="policy", metavar="DIR",
                   help="write policy.csv, policy.json and policy.h here (default: policy)")
    grid = (f"a node count N ({MIN_POINTS_PER_AXIS} to {MAX_POINTS_PER_AXIS}, the default spacing) or the "
            f"nodes themselves, comma-separated and increasing (--forces=-200,... when the first is negative); at most {MAX_POINTS:,} points in all")
    p.add_argument("--speeds", default=None, metavar="N|V1,V2,...",
                   help=f"speed nodes in m/s (default {DEFAULT_SPEED_POINTS}): {grid}")
    p.add_argument("--forces", default=None, metavar="N|F1,F2,...",
                   help=f"traction force nodes in N (default {DEFAULT_FORCE_POINTS}): {grid}")
    p.add_argument("-q", "--quiet", action="store_true", help="no accuracy report, no progress output")
    p.set_defaults(handler=policy_command)


def policy_command(args) -> int:
    from cvtplan.models.files import OutputSet
    from cvtplan.models.params import load as load_params

    from .policy import FILES, Policy, _cvt, default_forces, default_speeds, parse_axis

    OutputSet().folder(args.out, "--out", FILES)  # checked before any work (written by Policy.write)
    out_dir = args.out
    params = load_params(args.params)
    cfg = _cvt(params)
    speeds = parse_axis(args.speeds, "--speeds", "m/s",
                        lambda n: default_speeds(cfg, DEFAULT_SPEED_POINTS if n is None else n), nonnegative=True)
    forces = parse_axis(args.forces, "--forces", "N",
                        lambda n: default_forces(cfg, DEFAULT_FORCE_POINTS if n is None else n))
    pol = Policy.build(params, speeds, forces)
    ns, nf = pol.shape
    print(f"policy: {ns} speeds ({speeds[0]:g} to {speeds[-1]:.4g} m/s) x {nf} forces ({forces[0]:.4g} to "
          f"{forces[-1]:.4g} N), {int(pol.drivable.sum()):,} of {ns * nf:,} points drivable")
    print(f"ratio range {pol.ratio_min:g}-{pol.ratio_max:g}, rate limit {pol.max_ratio_rate_per_s:g}/s; "
          f"parameters_sha256 {pol.parameters_sha256}")
    if not args.quiet:
        print(accuracy_report(pol, params))
    paths = pol.write(out_dir)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def accuracy_report(pol, params) -> str:
    """The interpolation's effect on each built-in mission's energy (no rate limit), against
    the pointwise optimum."""
    from cvtplan.missions import builtin_names, load_mission

    from .policy_eval import interpolation_check

    parts, worst = [], 0.0
    for name in builtin_names():
        c = interpolation_check(pol, load_mission(name), params)
        if not c["bound_feasible"]:  # this robot cannot drive the mission: no optimum to compare with
            parts.append(f"{name} not drivable")
            continue
        worst = max(worst, abs(c["relative_change"]))
        parts.append(f"{name} {100 * c['relative_change']:+.4f} %")
    verdict = ("within" if worst < INTERPOLATION_TOLERANCE else "NOT within") + \
        f" {100 * INTERPOLATION_TOLERANCE:g} %"
    return "interpolation against the pointwise optimum (energy, built-in missions): " + ", ".join(parts) + \
        f": {verdict}"


def plan_policy(args, params):
    """The policy ``cvtplan plan --policy [--policy-file F]`` evaluates (None without the
    options); a policy file from another parameter set fails here, before any planning."""
    from .policy_eval import policy_for_args
    return policy_for_args(args, params)


def add_plan_policy(res, policy, data: dict, quiet: bool = False) -> str:
    """Drive ``policy`` over the plan's mission; put plan.json's ``"policy"`` entry into
    ``data`` and return the comparison's text (printed after the plan's table)."""
    from .policy_eval import compare_with_plan

    if not quiet:
        print("cvtplan: driving the causal policy over the mission", file=sys.stderr)
    cmp_ = compare_with_plan(policy, res)
    data["policy"] = cmp_.to_dict()
    return cmp_.format()

"""``cvtplan sensitivity MISSION``: d(optimal CVT battery energy)/d(parameter)."""
from __future__ import annotations

import argparse
import sys

from cvtplan.ocp.options import cli_plan_options
from cvtplan.ocp.outputs.output import OutputSet, write_json
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies.commands import sensitivity_document, sensitivity_names
from cvtplan.ocp.studies.sensitivity import sensitivities
from cvtplan.parameters.params import load as load_params
from cvtplan.runtime import interrupts


def sensitivity_command(args: argparse.Namespace) -> int:
    from cvtplan.missions.catalog import load_speed_mission

    outputs = OutputSet()
    json_path = outputs.file(args.json, "--json")  # checked before any work
    params = load_params(args.params)
    mission = load_speed_mission(args.mission, "cvtplan sensitivity")
    res = plan(mission, params, cli_plan_options(args, ("max_iter", "max_interval_s"), progress=None if args.quiet else interrupts.say))
    if not args.quiet:
        print("cvtplan: sensitivities by the envelope theorem (two NLP builds per parameter)", file=sys.stderr)

    def progress(name):
        if not args.quiet:
            print(f"  {name}", file=sys.stderr, flush=True)

    names, unused = sensitivity_names(params)   # as cvtplan.sensitivity (ocp.studies.commands)
    sens = sensitivities(res, names=names, progress=progress)
    e = res.battery_energy_J
    if json_path is not None:
        data = sensitivity_document(res, params, sens, unused)
        with outputs.writing() as w:
            write_json(w, json_path, data)
    # the table only once the output is in place
    print(f"Mission {res.mission.name!r}: optimal CVT battery energy {e:,.0f} J ({e / 3600:.3f} Wh)")
    print(f"{'parameter':34s} {'value':>12s} {'dE/dp [J per unit]':>20s} {'elasticity [%/%]':>17s}")
    for s in sorted(sens, key=lambda s: -abs(s.elasticity) if s.elasticity == s.elasticity else 0):
        el = s.elasticity / e if e > 0 and s.value not in (float("inf"),) else 0.0
        print(f"{s.name:34s} {s.value:12.6g} {s.derivative_J_per_unit:20.6g} {el:17.4f}")
    for name in unused:
        section, key = name.split(".")
        print(f"{name:34s} {getattr(getattr(params, section), key):12.6g} {'not used':>20s} {'-':>17s}")
    for name, why in unused.items():
        print(f"{name} {why}")
    return 0

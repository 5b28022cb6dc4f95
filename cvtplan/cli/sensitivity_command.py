"""``cvtplan sensitivity MISSION``: d(optimal CVT battery energy)/d(parameter)."""
from __future__ import annotations

import argparse
import sys

from cvtplan.models.params import load as load_params
from cvtplan.ocp.options import cli_plan_options
from cvtplan.ocp.output import OutputSet, write_json
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies.sensitivity import SKIPPED, parameter_names, sensitivities, unused_parameters


def sensitivity_command(args: argparse.Namespace) -> int:
    from cvtplan.missions.catalog import load_speed_mission

    outputs = OutputSet()
    json_path = outputs.file(args.json, "--json")  # checked before any work
    params = load_params(args.params)
    mission = load_speed_mission(args.mission, "cvtplan sensitivity")
    res = plan(mission, params, cli_plan_options(args, ("max_iter", "max_interval_s"), progress=not args.quiet))
    if not args.quiet:
        print("cvtplan: sensitivities by the envelope theorem (two NLP builds per parameter)", file=sys.stderr)

    def progress(name):
        if not args.quiet:
            print(f"  {name}", file=sys.stderr, flush=True)

    unused = unused_parameters(params)   # listed as "not used", not as a measured zero
    sens = sensitivities(res, names=[n for n in parameter_names(params) if n not in unused], progress=progress)
    e = res.battery_energy_J
    if json_path is not None:
        data = {
            "parameters": params.to_dict(),
            "mission": {"name": res.mission.name, "duration_s": res.mission.duration_s,
                        "distance_m": res.mission.distance_m},
            "battery_energy_J": e,
            "sensitivities": {**{s.name: s.derivative_J_per_unit for s in sens},
                              **{name: None for name in {**SKIPPED, **unused}}},
            "not_differentiated": {**SKIPPED, **unused},
            "elasticities": {s.name: (s.elasticity / e if e > 0 and s.value != float("inf") else 0.0)
                             for s in sens},
            "values": {s.name: s.value for s in sens},
            "method": "envelope theorem: Lagrangian partial derivatives at the optimum, central differences "
                      "of the re-transcribed problem (sizing loop included)",
            "cvt": res.configs["cvt"].resolved(),
            "direct": res.configs["direct"].resolved(),
        }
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

"""The ``curves``, ``design`` and ``reproduce`` commands (docs/cli.md, docs/outputs.md).

Each ``<name>_command(args)`` validates all of its input before it writes anything (a bad
value leaves no output file), prints a readable report on stdout, progress on stderr, and
returns the exit code.  Bad input raises :class:`cvtplan.messages.errors.InputError`, which the CLI
turns into one line and exit code 2.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.missions.mission import MAX_SPEED_M_S, SPEED_ALLOWED
from cvtplan.models import sizing as S
from cvtplan.models.design import Configuration, resolve
from cvtplan.models.terrain import terrain_by_name
from cvtplan.ocp.outputs import output as _io
from cvtplan.ocp.studies.commands import curves_study, design_json
from cvtplan.ocp.verification import quasi_static as Q
from cvtplan.parameters import params as P
from cvtplan.runtime import interrupts


def _progress(msg: str) -> None:
    interrupts.say(msg)


def output_path(value: str | None, option: str) -> Path | None:
    """Check an output file path up front: :func:`cvtplan.ocp.outputs.output.check_output_file`, kept for
    the check command with its former wording for a folder ("is a directory"); new code calls
    ``_io.check_output_file`` directly."""
    if value is not None and Path(value).is_dir():
        raise InputError(f"{option} {value!r}: is a directory; give a file name")
    return _io.check_output_file(value, option)


def _parameters_and_configs(args):
    params = P.load(getattr(args, "params", None))
    return params, resolve(params)


# ------------------------------------------------------------------------------ curves
def parse_speeds(text: str) -> np.ndarray:
    """``"0.1,0.5,1"`` -> speeds in m/s; each a finite number from 0 to the mission speed cap
    (:data:`cvtplan.missions.mission.MAX_SPEED_M_S`, 100 m/s)."""
    items = text.split(",")
    speeds = []
    for item in items:
        s = item.strip()
        if not s:
            raise InputError(f"--speeds {text!r}: empty entry; give speeds in m/s separated by "
                             "commas, e.g. --speeds 0.1,0.5,1")
        try:
            v = float(s)
        except ValueError:
            raise InputError(f"--speeds: {s!r} is not a number; give speeds in m/s separated by "
                             "commas, e.g. --speeds 0.1,0.5,1") from None
        if not (math.isfinite(v) and 0 <= v <= MAX_SPEED_M_S):
            raise InputError(f"--speeds: {s!r} is not allowed; each speed must be {SPEED_ALLOWED}")
        speeds.append(v)
    return np.array(speeds, dtype=float)


def _cell(x, fmt, ok=True, width=8):
    if not ok or x is None or not math.isfinite(x):
        return "-".rjust(width)
    return format(x, fmt).rjust(width)


def curves_table(configs: dict[str, Configuration], curves: Q.Curves) -> str:
    d, c = curves.direct, curves.cvt
    L = [f"Quasi-static curves on {curves.terrain}: direct drive (fixed gear "
         f"{configs['direct'].fixed_gear_ratio:.2f}, {configs['direct'].mass_kg:.2f} kg) and CVT "
         f"({configs['cvt'].mass_kg:.2f} kg).",
         f"Top speed: direct {curves.top_speed_direct_m_s:.3f} m/s, CVT {curves.top_speed_cvt_m_s:.3f} m/s "
         f"(V_max = {configs['direct'].motor.max_voltage_V:g} V).  '-' = infeasible.",
         "",
         "   speed |  powertrain eff % |  motor eff %      |   CVT |  motor voltage V  | "
         "battery power W   | feasible",
         "     m/s |   direct      CVT |   direct      CVT | ratio |   direct      CVT | "
         "  direct      CVT | dir cvt",
         "-" * 112]
    for i, v in enumerate(curves.speeds_m_s):
        fd, fc = bool(d["feasible"][i]), bool(c["feasible"][i])
        L.append(
            f"{v:8.3f} |{_cell(100 * d['powertrain_efficiency'][i], '.1f', fd, 9)}"
            f"{_cell(100 * c['powertrain_efficiency'][i], '.1f', fc, 9)} |"
            f"{_cell(100 * d['motor_efficiency'][i], '.1f', fd, 9)}"
            f"{_cell(100 * c['motor_efficiency'][i], '.1f', fc, 9)} |"
            f"{_cell(c['cvt_ratio'][i], '.3f', fc, 6)} |"
            f"{_cell(d['motor_voltage_V'][i], '.2f', fd, 9)}{_cell(c['motor_voltage_V'][i], '.2f', fc, 9)} |"
            f"{_cell(d['battery_power_W'][i], '.1f', fd, 9)}{_cell(c['battery_power_W'][i], '.1f', fc, 9)} |"
            f"  {'yes' if fd else ' no'} {'yes' if fc else ' no'}")
    return "\n".join(L)


def curves_command(args: argparse.Namespace) -> int:
    outputs = _io.OutputSet()                     # every output checked before any work
    json_path = outputs.file(getattr(args, "json", None), "--json")
    plot_path = outputs.file(getattr(args, "plot", None), "--plot", check=_io.check_figure_path)
    speeds = parse_speeds(args.speeds) if getattr(args, "speeds", None) is not None else None
    params = P.load(getattr(args, "params", None))
    terrain = args.terrain if getattr(args, "terrain", None) is not None else params.robot.design_terrain
    terrain_by_name(terrain, "--terrain")         # checked before the work
    study = curves_study(params, terrain, speeds, "--terrain", configs=resolve(params))   # cvtplan.curves
    configs, curves = study.configs, study.result
    with outputs.writing() as w:                  # all in place at the end, or none
        if json_path is not None:
            _io.write_json(w, json_path, study.data)
        if plot_path is not None:
            from cvtplan.ocp.outputs import quasi_static_figures as figures
            _io.write_figure(w, figures.curves_figure(curves), plot_path)
    print(curves_table(configs, curves))          # only once the outputs are in place
    if json_path is not None:
        print(f"\nwrote {json_path}")
    if plot_path is not None:
        print(f"wrote {plot_path}")
    return 0


# ------------------------------------------------------------------------------ design
_TABLE3 = {"motor_constant_Nm_per_A": 0.039, "no_load_current_A": 1.04,
           "armature_resistance_ohm": 0.17, "no_load_speed_rad_s": 714.0, "fixed_gear_ratio": 27.0}


def _sizing_report(name: str, cfg: Configuration, params) -> list[str]:
    s = cfg.sizing
    n = params.robot.motor_count
    given = params.motor.is_given
    L = [f"{name}", ""]
    head = "  iter   P_req W  m_motor kg   m_GB kg     GR_F  m_robot kg"
    if not given:
        head += "   K N m/A     I0 A   Ra ohm  w0 rad/s"
    L += [head, "  " + "-" * (len(head) - 2)]
    for k, it in enumerate(s.iterations):
        row = (f"  {k + 1:4d} {it.required_power_W:9.3f} {it.motor_mass_kg:11.5f} "
               f"{it.gearbox_mass_kg:9.5f} {it.fixed_gear_ratio:8.4f} {it.robot_mass_kg:11.6f}")
        if not given:
            p = it.required_power_W
            k_, i0, ra = S.motor_constant_Nm_per_A(p), S.no_load_current_A(p), S.armature_resistance_ohm(p)
            w0 = S.no_load_speed_rad_s(i0, ra, k_, params.motor.max_voltage_V)
            row += f" {k_:9.5f} {i0:8.4f} {ra:8.5f} {w0:9.2f}"
        L.append(row)
    last_change = (abs(s.iterations[-1].robot_mass_kg - s.iterations[-2].robot_mass_kg)
                   if len(s.iterations) > 1 else float("nan"))
    final = s.iterations[-1].robot_mass_kg
    within_g = next(k + 1 for k, it in enumerate(s.iterations) if abs(it.robot_mass_kg - final) < 1e-3)
    L += ["", f"  converged after {s.iteration_count} iterations (last mass change "
              f"{last_change:.2e} kg < tolerance {params.sizing.tolerance_kg:g} kg); within 1 g of "
              f"the final mass after {within_g} (the paper: 'usually within five')", ""]
    m = cfg.motor
    src = "given in [motor]" if given else "sized, eqs. (18)-(21)"
    gsrc = "given in [fixed_gear]" if params.fixed_gear.ratio is not None else "eqs. (22)-(23)"
    rows = [
        ("required power P_req", f"{s.required_power_W:.2f} W per motor ({params.sizing.power_basis})", None),
        ("motor mass", f"{n} x {s.motor_mass_kg:.4f} kg (eq. 17)", None),
        ("gearbox mass", f"{n} x {s.gearbox_mass_kg:.4f} kg (eqs. 24-25)", None),
        ("robot mass", f"{cfg.mass_kg:.4f} kg (eq. 26)", None),
        ("motor constant K", f"{m.motor_constant_Nm_per_A:.5f} N m/A ({src})", "motor_constant_Nm_per_A"),
        ("no-load current I0", f"{m.no_load_current_A:.4f} A", "no_load_current_A"),
        ("armature resistance Ra", f"{m.armature_resistance_ohm:.5f} ohm", "armature_resistance_ohm"),
        ("no-load speed w0", f"{m.no_load_speed_rad_s:.2f} rad/s", "no_load_speed_rad_s"),
        ("max-efficiency speed w_eff", f"{s.max_efficiency_speed_rad_s:.2f} rad/s "
                                       f"({params.sizing.efficiency_point})", None),
        ("fixed gear ratio GR_F", f"{cfg.fixed_gear_ratio:.4f} ({gsrc})", "fixed_gear_ratio"),
    ]
    for label, text, key in rows:
        extra = ""
        if key is not None:
            val = cfg.fixed_gear_ratio if key == "fixed_gear_ratio" else getattr(m, key)
            ref = _TABLE3[key]
            extra = f"   [paper Table III {ref:g}, {100 * (val - ref) / ref:+.1f} %]"
        L.append(f"  {label:<28s} {text}{extra}")
    return L


def design_report(params: P.Parameters, configs: dict[str, Configuration]) -> str:
    p = params
    L = [f"Sizing loop (eqs. 17-26), preset {p.preset}: design speed {p.robot.design_speed_m_s:g} m/s "
         f"on {p.robot.design_terrain}, P_req basis {p.sizing.power_basis}, max-efficiency point "
         f"{p.sizing.efficiency_point}, V_max {p.motor.max_voltage_V:g} V, {p.robot.motor_count} motors", ""]
    L += _sizing_report("direct drive", configs["direct"], params)
    L.append("")
    cvt = configs["cvt"]
    if p.sizing.cvt_motor == "shared":
        L += ["CVT", "",
              "  shares the direct-drive motor and fixed gear (sizing.cvt_motor = \"shared\", "
              "the paper's Figs. 2-4);",
              f"  mass {configs['direct'].mass_kg:.4f} + {p.robot.motor_count} x {p.cvt.mass_kg:g} kg CVT "
              f"= {cvt.mass_kg:.4f} kg; ratio range {p.cvt.ratio_min:g}-{p.cvt.ratio_max:g}"]
    else:
        L += _sizing_report(f"CVT (re-sized with {p.robot.motor_count} x {p.cvt.mass_kg:g} kg of CVTs)",
                            cvt, params)
    return "\n".join(L)


def design_command(args: argparse.Namespace) -> int:
    outputs = _io.OutputSet()
    json_path = outputs.file(getattr(args, "json", None), "--json")
    params, configs = _parameters_and_configs(args)
    report = design_report(params, configs)
    with outputs.writing() as w:
        if json_path is not None:
            _io.write_json(w, json_path, design_json(params, configs))
    print(report)
    if json_path is not None:
        print(f"\nwrote {json_path}")
    return 0


# ------------------------------------------------------------------------------ reproduce
#: Every file ``reproduce --out DIR`` may write (fig5 only when its discharge can be run).
REPRODUCE_FILES = ("reproduction.json", "reproduction.md", "fig1_cvt_efficiency.png",
                   "fig2_powertrain_efficiency.png", "fig3_motor_efficiency.png", "fig4_cvt_ratio.png",
                   "fig5_constant_mass_discharge.png", "fig6_added_mass_move_power.png",
                   "fig7_added_mass_motor_power.png", "fig8_speed_histogram.png")


def reproduce_command(args: argparse.Namespace) -> int:
    outputs = _io.OutputSet()
    out = outputs.folder(args.out, "--out", REPRODUCE_FILES)
    params = P.load(getattr(args, "params", None))

    def log(msg):
        _progress(f"reproduce: {msg}")

    from cvtplan.ocp.studies import reproduction_report

    claims, figs, doc, report = reproduction_report.reproduction(params, log)
    log(f"writing {out}/")
    with outputs.writing() as w:        # all in place at the end, or none
        for name, fig in figs.items():
            _io.write_figure(w, fig, out / name)
        _io.write_json(w, out / "reproduction.json", doc)
        w.text(out / "reproduction.md", report)

    print(f"{'claim':<50s} {'paper':>9s} {'computed':>11s}  unit    status")
    for c in claims:
        comp = "—" if c.computed is None else f"{c.computed:.5g}"
        print(f"{c.id:<50s} {c.paper:>9g} {comp:>11s}  {c.unit:<7s} {c.status}")
    print(f"\nwrote {out}/reproduction.json, {out}/reproduction.md and {len(figs)} figures")
    return 0

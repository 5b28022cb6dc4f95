"""``cvtplan optimize CONFIG [--out DIR] [--json F]``: the outputs of :mod:`cvtplan.ocp.studies.optimize`.

Every output is checked before any work and written all-or-nothing (:class:`cvtplan.ocp.outputs.output.OutputSet`):
``design.json``, ``optimized-direct.toml``, ``optimized-cvt.toml`` (parameter files every
command loads), ``design.md`` (the file's own design, each optimised design and the fair
saving side by side) and ``design.png`` (the objective against each design variable
through the optimum, both robots, where no design meets the requirements shaded).
Before anything is written, each parameter file's text is read back and checked with
``cvtplan check``'s own evaluation: every requirement must hold on it.
"""
from __future__ import annotations

from cvtplan.ocp.outputs.output import OutputSet, write_figure, write_json
from cvtplan.ocp.studies import optimize as D
from cvtplan.ocp.studies.commands import optimize_study
from cvtplan.runtime import interrupts

#: The robots as the figure's legend names them.
ROBOT_NAMES = {"direct": "direct drive", "cvt": "CVT"}
OUT_FILES = ("design.json", "optimized-direct.toml", "optimized-cvt.toml", "design.md", "design.png")


def _fmt(x, spec=".4g", unit=""):
    if x is None:
        return "-"
    return f"{x:{spec}}{(' ' + unit) if unit else ''}"


def _count(n):
    return "-" if n is None else str(n)


def undetermined_text(robot_doc: dict) -> str:
    """``cvt.ratio_min undetermined: any value in 0.3-0.4087 gives this objective`` for each
    design variable the optimum does not determine (design.json's ``undetermined``), joined
    by "; "; "" when there is none."""
    return "; ".join(f"{k} undetermined: any value in {v['undetermined'][0]:.4g}-{v['undetermined'][1]:.4g} "
                     "gives this objective"
                     for k, v in robot_doc["design"].items() if v.get("undetermined"))


def break_even_text(label: str, value, unit: str, reason, verdict) -> str:
    """``label: value unit.`` then the verdict sentence (or the reason there is no value);
    one full stop at the end whatever the reason and the verdict end with."""
    text = f"{label}: " + (_fmt(value, unit=unit) if value is not None else "none")
    if reason and not (value is None and verdict):
        text += f" ({reason.rstrip('.')})"
    text += "."
    if verdict:
        text += " " + verdict.rstrip(".") + "."
    return text


def design_markdown(doc: dict) -> str:
    """design.md: the parameter file's design and both optimised designs side by side."""
    kind, unit = doc["objective"]["kind"], doc["objective"]["unit"]
    pd, d, c = doc["paper_design"], doc["direct"], doc["cvt"]
    lines = [f"# Design study: objective {kind} ({unit})", "",
             "Missions: " + ", ".join(f"{m['name']} (weight {m['weight']:.3g})" for m in doc["missions"]), "",
             "| | file's direct | file's CVT | optimised direct | optimised CVT |", "|---|---|---|---|---|"]

    def row(label, a, b, e, f):
        lines.append(f"| {label} | {a} | {b} | {e} | {f} |")

    row(f"objective ({unit})", _fmt(pd["direct"]["objective"]), _fmt(pd["cvt"]["objective"]),
        _fmt(d["objective"]), _fmt(c["objective"]))
    row("mean battery power (W)", _fmt(pd["direct"]["mean_power_W"]), _fmt(pd["cvt"]["mean_power_W"]),
        _fmt(d["mean_power_W"]), _fmt(c["mean_power_W"]))
    row("endurance on the mix (h)", _fmt(pd["direct"]["endurance_h"]), _fmt(pd["cvt"]["endurance_h"]),
        _fmt(d["endurance_h"]), _fmt(c["endurance_h"]))
    row("mass (kg)", _fmt(pd["direct"]["mass_kg"]), _fmt(pd["cvt"]["mass_kg"]), _fmt(d["mass_kg"]),
        _fmt(c["mass_kg"]))
    row("fixed gear ratio", _fmt(pd["direct"]["fixed_gear_ratio"]), _fmt(pd["cvt"]["fixed_gear_ratio"]),
        _fmt(d["fixed_gear_ratio"]), _fmt(c["fixed_gear_ratio"]))
    rr = pd["cvt"]["ratio_range"]
    row("CVT ratio range", "-", f"{rr[0]:.4g}-{rr[1]:.4g}", "-",
        f"{c['ratio_range'][0]:.4g}-{c['ratio_range'][1]:.4g}"
        + (f" ({undetermined_text(c)})" if undetermined_text(c) else ""))
    row("battery count", _count(pd["direct"].get("battery_count")), _count(pd["cvt"].get("battery_count")),
        _count(d["battery_count"]), _count(c["battery_count"]))
    row("design speed (m/s)", _fmt(pd["direct"].get("design_speed_m_s")), _fmt(pd["cvt"].get("design_speed_m_s")),
        _fmt(d["design_speed_m_s"]), _fmt(c["design_speed_m_s"]))
    lines += ["", f"**Fair saving of the CVT** (each robot optimised): {_fmt(doc['saving_percent'], '.2f')} %", ""]
    if doc.get("saving_interval"):
        iv = doc["saving_interval"]
        lo, hi = (_end(x) for x in iv["interval_percent"])
        lines += [f"With the calibration's uncertainty (95 %, from {' and '.join(iv.get('sources', []))}; linearised "
                  f"over {', '.join(iv['keys']) or 'no key'}): {lo} to {hi} %; {_verdict(iv)}.",
                  *(f"- {u}" for u in iv.get("unknown", [])), *(f"- note: {n}" for n in iv.get("notes", [])), ""]
    be = doc["break_even"]
    lines.append(break_even_text("Break-even CVT mass", be["cvt_mass_kg"], "kg per CVT",
                                 be.get("cvt_mass_reason"), be.get("verdict")))
    lines.append("")
    lines.append(break_even_text("Break-even CVT efficiency (constant model)", be["cvt_efficiency"], "",
                                 be.get("cvt_efficiency_reason"), be.get("efficiency_verdict")))
    for robot in ("direct", "cvt"):
        r = doc[robot]
        lines += ["", f"## {robot}: requirements", "",
                  "| requirement | value | margin | binding | multiplier |", "|---|---|---|---|---|"]
        for q in r["requirements"]:
            lines.append(f"| {q['name']} | {_fmt(q['value'])} | {_fmt(q['margin'])} | "
                         f"{'yes' if q['binding'] else 'no'} | "
                         f"{_fmt(q['multiplier'])} {q['multiplier_unit'] if q['multiplier'] is not None else ''} |")
        for k, v in r["design"].items():
            value = _fmt(v["value"]) + (" (undetermined: {:.4g}-{:.4g})".format(*v["undetermined"])
                                        if v.get("undetermined") else "")
            lines.append(f"| bound of {k} ({v['min']:g}-{v['max']:g}) | {value} | | "
                         f"{v['binding'] or 'no'} | {_fmt(v['multiplier'])} |")
    return "\n".join(lines) + "\n"


def design_figure(doc: dict, prof: dict):
    """The objective against each design variable through the optimum, both robots; the
    values where no design meets the requirements shaded."""
    import matplotlib.pyplot as plt

    keys = list(prof) or ["(no smooth design variable)"]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.4), squeeze=False)
    colors = {"direct": "tab:blue", "cvt": "tab:orange"}
    for ax, key in zip(axes[0], keys, strict=True):
        for robot, pr in prof.get(key, {}).items():
            xs, ys = pr["values"], pr["objective"]
            ax.plot(xs, [float("nan") if y is None else y for y in ys], "-", color=colors[robot],
                    label=ROBOT_NAMES[robot])
            ax.plot([pr["optimum"]], [pr["optimum_objective"]], "o", color=colors[robot])
            labelled = False
            for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
                if y is None:   # shaded halfway to each neighbour; one legend entry per robot
                    a = 0.5 * (xs[i - 1] + x) if i > 0 else x
                    b = 0.5 * (xs[i + 1] + x) if i + 1 < len(xs) else x
                    ax.axvspan(a, b, color=colors[robot], alpha=0.12, lw=0,
                               label="_nolegend_" if labelled else f"{ROBOT_NAMES[robot]}: infeasible")
                    labelled = True
        for robot in prof.get(key, {}):   # a bound the optimum does not determine (docs/optimize.md)
            flat = doc.get(robot, {}).get("design", {}).get(key, {}).get("undetermined")
            if flat:
                ax.axvspan(flat[0], flat[1], facecolor="none", edgecolor=colors[robot], hatch="//", alpha=0.35,
                           lw=0, label=f"{ROBOT_NAMES[robot]}: undetermined (same objective)")
        ax.ticklabel_format(axis="y", useOffset=False)
        ys = [y for pr in prof.get(key, {}).values() for y in pr["objective"] if y is not None]
        if ys and max(ys) - min(ys) < 1e-4 * abs(max(ys)):   # flat: no solver-noise zoom
            mid = 0.5 * (max(ys) + min(ys))
            ax.set_ylim(mid * 0.99, mid * 1.01)
        ax.set_xlabel(key)
        ax.set_ylabel(f"{doc['objective']['kind']} objective ({doc['objective']['unit']})")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:   # nothing to name when no variable was profiled
            ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def summary(doc: dict, path) -> str:
    """What optimize prints once its outputs are in place: each robot's design, the fair
    saving (and its interval), both break-even values and verdicts."""
    out: list[str] = []
    unit = doc["objective"]["unit"]
    out.append(f"Design study {path}: objective {doc['objective']['kind']} ({unit})")
    for r in D.ROBOTS:
        x = doc[r]
        out.append(f"  {r:6s}: objective {x['objective']:.6g} {unit}, mass {x['mass_kg']:.4g} kg, "
              f"fixed gear {x['fixed_gear_ratio']:.4g}"
              + (f", CVT range {x['ratio_range'][0]:.4g}-{x['ratio_range'][1]:.4g}" if x["ratio_range"] else "")
              + (f" ({undetermined_text(x)})" if undetermined_text(x) else "")
              + ", binding: " + (", ".join([q["name"] for q in x["requirements"] if q["binding"]]
                                          + [f"{k} {v['binding']}" for k, v in x["design"].items() if v["binding"]])
                                 or "none"))
    sv = doc["saving_percent"]
    out.append(f"  fair CVT saving: {sv:.2f} %" if sv is not None else "  fair CVT saving: undefined")
    if doc.get("saving_interval"):
        iv = doc["saving_interval"]
        lo, hi = (_end(x) for x in iv["interval_percent"])
        out.append(f"  with the calibration's uncertainty: [{lo}, {hi}] % (95 %, from "
                   f"{' and '.join(iv.get('sources', []))}; linearised over {len(iv['keys'])} fitted keys); "
                   f"{_verdict(iv)}")
        out.extend(f"    {u}" for u in iv.get("unknown", []))
        out.extend(f"    note: {n}" for n in iv.get("notes", []))
    be = doc["break_even"]
    for label, key, unit, reason, verdict in (
            ("CVT mass", "cvt_mass_kg", "kg per CVT", "cvt_mass_reason", "verdict"),
            ("CVT efficiency (constant model)", "cvt_efficiency", "", "cvt_efficiency_reason",
             "efficiency_verdict")):
        value = be.get(key)
        out.append(f"  break-even {label}: "
              + (_fmt(value, unit=unit) if value is not None else f"none ({be.get(reason) or 'no reason given'})"))
        if be.get(verdict):
            out.append(f"    {be[verdict]}")
    return "\n".join(out)


def optimize_command(args) -> int:
    outputs = OutputSet()
    out_dir = outputs.folder(args.out, "--out", OUT_FILES)
    json_path = outputs.file(args.json, "--json")
    config = D.load_config(args.config)

    def progress(msg):
        if not args.quiet:
            interrupts.say(msg)   # from the worker thread: nothing after an interrupt

    # The study spends minutes inside CasADi and IPOPT (C++), where Python runs no signal
    # handler: it runs in a worker thread, and SIGINT/SIGTERM are answered at once.
    study = interrupts.responsive(optimize_study, config, progress, out_dir is not None)   # cvtplan.optimize
    doc, texts, prof = study.data, study.texts, study.profiles
    with outputs.writing() as w:
        if out_dir is not None:
            write_json(w, out_dir / "design.json", doc)
            for r in D.ROBOTS:
                w.text(out_dir / f"optimized-{r}.toml", texts[r])
            w.text(out_dir / "design.md", design_markdown(doc))
            write_figure(w, design_figure(doc, prof), out_dir / "design.png")
        if json_path is not None:
            write_json(w, json_path, doc)
    print(summary(doc, config.path))
    return 0


def _end(x: float | None) -> str:
    """An end of the saving interval: 'unknown' where a perturbed plan failed."""
    return "unknown" if x is None else f"{x:.2f}"


def _verdict(iv: dict) -> str:
    flip = iv.get("verdict_can_flip")
    return ("the verdict can flip inside it" if flip else "the verdict holds inside it" if flip is False
            else "whether the verdict holds is unknown")

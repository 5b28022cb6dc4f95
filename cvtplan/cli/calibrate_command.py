"""``cvtplan calibrate M.csv... --fit KEYS --out DIR`` and ``cvtplan validate M.csv... --params
DIR/calibrated.toml``: the report, the outputs and the figures of :mod:`cvtplan.ocp.studies.calibrate`
(docs/calibrate.md).

``calibrate`` writes, all or nothing (:class:`cvtplan.ocp.outputs.output.OutputSet`), into ``DIR``:
``calibrated.toml`` (the full parameter set with the fitted values, loadable by every command),
``calibration.json`` (docs/outputs.md), ``calibration.md`` (the fitted terrains in the layout of
the paper's Table I), ``current.png`` (measured and predicted current of each log over time),
``parity.png`` (predicted against measured current) and ``charge.png`` (each log's held-out
charge error with its terrain's prediction interval), ``heldout.png`` (measured against held-out
charge, with the intervals) and ``residuals.png`` (each log's held-out current residual over time;
:mod:`cvtplan.cli.calibrate_figures`; ``validate --out DIR`` writes the same two).  The parameter schema has no table for a
prediction interval, so the intervals live in ``calibration.json`` beside ``calibrated.toml``;
``validate`` reads them from the folder of the ``--params`` file it is given.
"""
from __future__ import annotations

import argparse
import math
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from cvtplan.cli import calibrate_figures as F
from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs.output import OutputSet, write_figure, write_json
from cvtplan.ocp.studies import calibrate as C
from cvtplan.ocp.studies.commands import validation_document
from cvtplan.parameters import params as P
from cvtplan.runtime import interrupts

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: What ``calibrate --out DIR`` writes.
OUT_FILES = ("calibrated.toml", "calibration.json", "calibration.md", "current.png", "parity.png", "charge.png",
             "heldout.png", "residuals.png")
#: What ``validate --out DIR`` writes.
VALIDATE_FILES = ("heldout.png", "residuals.png")
#: The calibration document ``validate`` reads beside its ``--params`` file.
CALIBRATION_JSON = "calibration.json"
#: ``validate``'s exit code when a log is outside its interval (as ``check``'s on a failure).
EXIT_OUTSIDE = 3
#: The three terrain constants as the paper's Table I names them (and turning).
TABLE_COLUMNS = (("k_m_s2", "k (m/s^2)"), ("b_m2_s3", "b (m^2/s^3)"), ("turning_m2_s2", "turning (m^2/s^2)"))


def _progress(args: argparse.Namespace) -> Callable[[str], None]:
    def say(msg: str) -> None:
        if not args.quiet:
            interrupts.say(msg)   # from the worker thread: nothing after an interrupt
    return say


def _load_logs(paths: list[str]) -> list[C.Log]:
    from cvtplan.missions.catalog import load_speed_mission

    return [C.log_from_mission(load_speed_mission(p, "a log of calibrate or validate"), str(p)) for p in paths]


def _num(x: float | None, spec: str = ".4g") -> str:
    """A number for the report: 4 significant digits; below 1e-9 in magnitude (a value at a bound
    of 0, to the solver's tolerance) as 0."""
    if x is None or not math.isfinite(x):
        return "-" if x is None or math.isnan(x) else ("inf" if x > 0 else "-inf")
    return f"{0.0 if abs(x) < 1e-9 else x:{spec}}"


def _est(f: C.Fit, j: int) -> str:
    """Key j's value and interval, 'v [lo, hi]'; a value within 1e-4 of its interval's width of 0 (a
    bound of 0, to the solver's tolerance) shows as 0."""
    v, lo, hi = f.values[j], f.ci95[j, 0], f.ci95[j, 1]
    if math.isfinite(hi - lo) and abs(v) < 1e-4 * (hi - lo):
        v = 0.0
    return f"{_num(v)} [{_num(lo)}, {_num(hi)}]"


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:+.1f} %"


def _terrain_rows(cal: C.Calibration) -> list[tuple[str, list[str]]]:
    """Per terrain of the logs: its three constants, 'value [lo, hi]' when fitted, else the value."""
    f = cal.fit
    where = {k: j for j, k in enumerate(f.keys)}
    rows = []
    for terrain in dict.fromkeys(t for g in cal.logs for t in [g.terrain]):
        cells = []
        for key, _ in TABLE_COLUMNS:
            dotted = f"terrain.{terrain}.{key}"
            j = where.get(dotted)
            if j is None:
                v = cal.params.value(dotted)
                cells.append("-" if v is None else f"{v:.4g} (not fitted)")
            else:
                mark = " (unidentifiable)" if dotted in f.unidentifiable else ""
                cells.append(f"{_est(f, j)}{mark}")
        rows.append((terrain, cells))
    return rows


def _other_keys(cal: C.Calibration) -> list[int]:
    """The fitted keys outside the Table I layout: robot and motor keys, and terrain keys other
    than its columns (a terrain's ``slip_scale``)."""
    table = {key for key, _ in TABLE_COLUMNS}
    return [j for j, k in enumerate(cal.fit.keys) if not (k.startswith("terrain.") and k.rpartition(".")[2] in table)]


def _interval_text(cal: C.Calibration, terrain: str) -> str:
    iv = cal.intervals.get(terrain)
    if iv is None:
        n = cal.terrain_logs().get(terrain, 0)
        return f"none ({n} log{'s' if n != 1 else ''}; an interval needs at least 2)"
    df = "inf" if not math.isfinite(iv.df) else f"{iv.df:.3g}"
    detail = "" if not math.isfinite(iv.scale) else f" (run-to-run scale {iv.scale:.3g} of ln charge, t df {df})"
    return f"[{_pct(iv.relative[0])}, {_pct(iv.relative[1])}] from {iv.logs} log{'s' if iv.logs != 1 else ''}{detail}"


def coverage_lines(cal: C.Calibration) -> list[str]:
    """The leave-one-out check of the intervals: per terrain, runs inside the interval built
    without them, and the median width (a share of the prediction)."""
    if not cal.coverage:
        return []
    lines = ["", "Interval check (each log against the interval built from the other logs' held-out errors):",
             f"  {'terrain':12s} {'runs':>4s} {'inside':>6s} {'coverage':>8s} {'median width':>12s}"]
    for row in cal.coverage:
        cov = "-" if not row.runs else f"{100 * row.inside / row.runs:.0f} %"
        width = "-" if not math.isfinite(row.median_width) else f"{100 * row.median_width:.0f} %"
        lines.append(f"  {row.terrain:12s} {row.runs:4d} {row.inside:6d} {cov:>8s} {width:>12s}")
    return lines


def report(cal: C.Calibration, params_source: str) -> str:
    """The stdout report of ``calibrate``."""
    f = cal.fit
    total = sum(g.duration_s for g in cal.logs)
    lines = [f"Calibration of {len(f.keys)} keys on {len(cal.logs)} logs ({total:,.0f} s, {f.rows:,} current "
             f"samples) from {params_source}: weighted least squares, {f.evaluations} model evaluations, "
             f"residual sd {math.sqrt(f.s2):.3g} A",
             "", "Terrains (fitted value [95 % confidence interval, delete-one-log jackknife]):"]
    rows = _terrain_rows(cal)
    width = max([len("terrain"), *(len(t) for t, _ in rows)])
    cw = [max(len(h), *(len(r[1][c]) for r in rows)) if rows else len(h) for c, (_, h) in enumerate(TABLE_COLUMNS)]
    lines.append("  " + "  ".join([f"{'terrain':{width}s}", *(f"{h:{w}s}" for (_, h), w in zip(TABLE_COLUMNS, cw,
                                                                                             strict=True))]))
    for t, cells in rows:
        lines.append("  " + "  ".join([f"{t:{width}s}", *(f"{c:{w}s}" for c, w in zip(cells, cw, strict=True))]))
    others = _other_keys(cal)
    if others:
        lines += ["", "Other keys:"]
        for j in others:
            lines.append(f"  {f.keys[j]} = {f.values[j]:.6g} [{_num(f.ci95[j, 0])}, {_num(f.ci95[j, 1])}] "
                         f"(from {f.start[j]:.6g})")
    lines += ["", "Logs (calibrated parameters; CV: predicted with the log held out, error = measured / "
                  "predicted - 1):"]
    nw = max([len("log"), *(len(g.name) for g in cal.logs)])
    tw = max([len("terrain"), *(len(g.terrain) for g in cal.logs)])
    lines.append(f"  {'log':{nw}s}  {'terrain':{tw}s}  {'R^2':>6s}  {'RMS A':>6s}  {'measured C':>10s}  "
                 f"{'predicted C':>11s}  {'CV pred. C':>10s}  {'CV error':>9s}")
    for g in cal.logs:
        lines.append(f"  {g.name:{nw}s}  {g.terrain:{tw}s}  {_num(g.r2, '.3f'):>6s}  {g.rms_current_A:6.2f}  "
                     f"{g.measured_charge_C:10.1f}  {g.predicted_charge_C:11.1f}  "
                     f"{_num(g.cv_predicted_charge_C, '.1f'):>10s}  {_pct(g.cv_relative_error):>9s}")
    lines += ["", "Prediction intervals of a new run's charge (95 %, measured / predicted - 1; random-effects model "
                  "of the held-out ln(measured / predicted), terrains pooled; docs/calibrate.md):"]
    for terrain in cal.intervals:
        lines.append(f"  {terrain}: {_interval_text(cal, terrain)}")
    lines += coverage_lines(cal)
    if f.unidentifiable:
        lines += ["", "Unidentifiable from these logs (values kept at their start where singular, interval the "
                      "accepted range): " + ", ".join(f.unidentifiable)]
    notes = [n for n in cal.notes if not n.startswith("unidentifiable")]
    if notes:
        lines += ["", "Notes:", *(f"  {n}" for n in notes)]
    return "\n".join(lines)


def markdown(cal: C.Calibration, params_source: str) -> str:
    """calibration.md: the fitted terrains in the layout of the paper's Table I, then the rest."""
    f = cal.fit
    lines = [f"# Calibration from {len(cal.logs)} logs", "",
             f"Parameters: `{params_source}`; keys fitted: {len(f.keys)}; weighted least squares on the measured "
             f"motor current ({f.rows:,} samples, residual sd {math.sqrt(f.s2):.3g} A). Method: docs/calibrate.md.",
             "", "## Terrains (Table I layout; fitted value [95 % confidence interval])", "",
             "| terrain | " + " | ".join(h for _, h in TABLE_COLUMNS) + " | logs |",
             "|---|" + "---|" * (len(TABLE_COLUMNS) + 1)]
    counts = cal.terrain_logs()
    for t, cells in _terrain_rows(cal):
        lines.append(f"| {t} | " + " | ".join(cells) + f" | {counts.get(t, 0)} |")
    others = _other_keys(cal)
    if others:
        lines += ["", "## Other keys", "", "| key | start | fitted | 95 % interval |", "|---|---|---|---|"]
        for j in others:
            lines.append(f"| `{f.keys[j]}` | {f.start[j]:.6g} | {f.values[j]:.6g} | "
                         f"[{_num(f.ci95[j, 0])}, {_num(f.ci95[j, 1])}] |")
    lines += ["", "## Logs", "", "| log | terrain | duration (s) | R^2 | RMS current (A) | measured charge (C) | "
              "predicted (C) | held-out prediction (C) | held-out error |", "|---|---|---|---|---|---|---|---|---|"]
    for g in cal.logs:
        lines.append(f"| {g.name} | {g.terrain} | {g.duration_s:.1f} | {_num(g.r2, '.3f')} | {g.rms_current_A:.2f} | "
                     f"{g.measured_charge_C:.1f} | {g.predicted_charge_C:.1f} | {_num(g.cv_predicted_charge_C, '.1f')} | "
                     f"{_pct(g.cv_relative_error)} |")
    lines += ["", "## Prediction intervals", "",
              "Relative charge error measured / predicted - 1 of a new log, 95 %, from a random-effects model of the "
              "leave-one-log-out ln(measured / predicted), terrains pooled (docs/calibrate.md).", "", "| terrain | interval | logs |", "|---|---|---|"]
    for terrain, iv in cal.intervals.items():
        lines.append(f"| {terrain} | {_interval_text(cal, terrain) if iv is None else f'[{_pct(iv.relative[0])}, {_pct(iv.relative[1])}]'} "
                     f"| {counts.get(terrain, 0)} |")
    if cal.coverage:
        lines += ["", "Interval check: each log against the interval built from the other logs' held-out errors.", "",
                  "| terrain | runs | inside | median width |", "|---|---|---|---|"]
        for row in cal.coverage:
            width = "-" if not math.isfinite(row.median_width) else f"{100 * row.median_width:.0f} %"
            lines.append(f"| {row.terrain} | {row.runs} | {row.inside} | {width} |")
    if f.unidentifiable:
        lines += ["", "Unidentifiable from these logs: " + ", ".join(f"`{k}`" for k in f.unidentifiable) + "."]
    if cal.notes:
        lines += ["", "## Notes", "", *(f"- {n}" for n in cal.notes)]
    return "\n".join(lines) + "\n"


def calibrated_toml(cal: C.Calibration) -> str:
    """calibrated.toml: the full parameter set, a header saying what was fitted and where the
    intervals are; read back and checked equal before it is written."""
    text = P.to_toml(cal.params)
    back = P.from_dict(tomllib.loads(text), where="calibrated.toml: ")
    if back != cal.params:   # pragma: no cover - to_toml's own contract
        raise RuntimeError("calibrated.toml does not read back to the calibrated parameters")
    f = cal.fit
    head = ["# Calibrated by `cvtplan calibrate` from " + ", ".join(g.name for g in cal.logs) + ".",
            "# Fitted (value [95 % confidence interval]):"]
    head += [f"#   {k} = {f.values[j]:.6g} [{_num(f.ci95[j, 0])}, {_num(f.ci95[j, 1])}]" for j, k in enumerate(f.keys)]
    head += ["# The prediction intervals of the charge are in calibration.json beside this file (the parameter",
             "# schema has no table for them); `cvtplan validate LOG... --params THIS_FILE` reads them there.", ""]
    return "\n".join(head) + text


# ------------------------------------------------------------------------------ figures
def _terrain_colors(names) -> dict[str, str]:
    import matplotlib.pyplot as plt

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {t: cycle[i % len(cycle)] for i, t in enumerate(dict.fromkeys(names))}


def current_figure(cal: C.Calibration) -> Figure:
    """Measured and predicted current (both sides summed) of each log over time."""
    import matplotlib.pyplot as plt

    n = len(cal.logs)
    cols = 1 if n == 1 else 2
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 2.1 * rows + 0.6), squeeze=False)
    colors = _terrain_colors(g.terrain for g in cal.logs)
    for ax, g in zip(axes.flat, cal.logs, strict=False):
        t = g.time_s - g.time_s[0]
        ax.plot(t, g.measured_A.sum(axis=1), color="0.55", lw=0.7, label="measured")
        ax.plot(t, g.predicted_A.sum(axis=1), color=colors[g.terrain], lw=1.0, label="predicted")
        ax.set_title(f"{g.name} ({g.terrain}), R^2 {_num(g.r2, '.2f')}", fontsize=9)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel("current (A)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def parity_figure(cal: C.Calibration) -> Figure:
    """Predicted against measured current, every sample and side, by terrain."""
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    colors = _terrain_colors(g.terrain for g in cal.logs)
    top = 0.0
    labelled = set()
    for g in cal.logs:
        y, f = g.measured_A.ravel(), g.predicted_A.ravel()
        top = max(top, float(np.max(y)), float(np.max(f)))
        ax.scatter(y, f, s=3, alpha=0.35, color=colors[g.terrain], lw=0,
                   label=None if g.terrain in labelled else g.terrain)
        labelled.add(g.terrain)
    ax.plot([0, top], [0, top], color="k", lw=0.8, label="predicted = measured")
    ax.set_xlabel("measured current (A)")
    ax.set_ylabel("predicted current (A)")
    ax.set_title("Parity: every sample and side")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, markerscale=3, loc="upper left")
    fig.tight_layout()
    return fig


def charge_figure(cal: C.Calibration) -> Figure:
    """Each log's relative charge error (calibrated and held out), with its terrain's interval."""
    import matplotlib.pyplot as plt

    logs = sorted(cal.logs, key=lambda g: list(cal.intervals).index(g.terrain))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.45 * len(logs) + 2.0), 4.2))
    colors = _terrain_colors(g.terrain for g in logs)
    x = list(range(len(logs)))
    for terrain in dict.fromkeys(g.terrain for g in logs):
        idx = [i for i, g in enumerate(logs) if g.terrain == terrain]
        iv = cal.intervals.get(terrain)
        if iv is not None:
            ax.fill_between([idx[0] - 0.4, idx[-1] + 0.4], 100 * iv.relative[0], 100 * iv.relative[1],
                            color=colors[terrain], alpha=0.15, lw=0)
    fit_err = [100 * (g.measured_charge_C / g.predicted_charge_C - 1) if g.predicted_charge_C else float("nan")
               for g in logs]
    cv_err = [float("nan") if g.cv_relative_error is None else 100 * g.cv_relative_error for g in logs]
    ax.scatter(x, fit_err, marker="o", facecolors="none", edgecolors="0.3", label="calibrated on every log")
    ax.scatter(x, cv_err, marker="D", color=[colors[g.terrain] for g in logs], label="held out (cross-validation)")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels([g.name for g in logs], rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("charge error, measured / predicted - 1 (%)")
    ax.set_title("Charge per log; shaded: the terrain's 95 % prediction interval", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def heldout_points(cal: C.Calibration) -> list[F.ChargePoint]:
    """Each cross-validated log's measured charge against its held-out prediction, with its
    terrain's prediction interval (when the calibration gives one)."""
    out = []
    for g in cal.logs:
        c = g.cv_predicted_charge_C
        if c is None:
            continue
        iv = cal.intervals.get(g.terrain)
        out.append(F.ChargePoint(g.name, g.terrain, g.measured_charge_C, c,
                                 None if iv is None else iv.charge_interval_C(c)))
    return out


def heldout_traces(cal: C.Calibration) -> list[F.Trace]:
    """Each log's summed current, measured and held out (the calibrated prediction when the log
    has no held-out one)."""
    return [F.Trace(g.name, g.terrain, g.time_s, g.measured_A.sum(axis=1),
                    (g.predicted_A if g.cv_predicted_A is None else g.cv_predicted_A).sum(axis=1))
            for g in cal.logs]


# ------------------------------------------------------------------------------ commands
def calibrate_command(args: argparse.Namespace) -> int:
    """``cvtplan calibrate M.csv... --params F --fit KEYS --out DIR [--json F]``."""
    outputs = OutputSet()
    out_dir = outputs.folder(args.out, "--out", OUT_FILES)
    json_path = outputs.file(args.json, "--json")
    params = P.load(args.params)
    logs = _load_logs(args.logs)
    C.check_logs(params, logs)
    keys = C.fit_keys(args.fit, params, logs)
    # seconds of numpy and scipy: in a worker thread, so that a signal is answered at once
    cal = interrupts.responsive(C.calibrate, params, logs, keys, _progress(args))
    source = args.params or "the paper preset"
    doc = cal.to_dict()
    toml_text = calibrated_toml(cal)
    with outputs.writing() as w:
        if out_dir is not None:
            w.text(out_dir / "calibrated.toml", toml_text)
            write_json(w, out_dir / "calibration.json", doc)
            w.text(out_dir / "calibration.md", markdown(cal, source))
            write_figure(w, current_figure(cal), out_dir / "current.png")
            write_figure(w, parity_figure(cal), out_dir / "parity.png")
            write_figure(w, charge_figure(cal), out_dir / "charge.png")
            write_figure(w, F.heldout_figure(heldout_points(cal), "Held out (leave one log out)"),
                         out_dir / "heldout.png")
            write_figure(w, F.residual_figure(heldout_traces(cal), "Residual current of each log, held out "
                                                                   "(measured - predicted, both sides)"),
                         out_dir / "residuals.png")
        if json_path is not None:
            write_json(w, json_path, doc)
    if cal.fit.unidentifiable:
        print("cvtplan calibrate: warning: unidentifiable from these logs (near-singular information): "
              + ", ".join(cal.fit.unidentifiable), file=sys.stderr)
    print(report(cal, source))
    if out_dir is not None and not args.quiet:
        print(f"cvtplan calibrate: wrote {', '.join(OUT_FILES)} in {out_dir}", file=sys.stderr)
    return 0


def _read_calibration(params_path: Path, params: P.Parameters) -> dict[str, C.Interval | None]:
    return C.intervals_from_dict(C.read_calibration_doc(params_path, params),
                                 str(params_path.parent / CALIBRATION_JSON))


def validation_report(v: C.Validation, params_path: str) -> str:
    nw = max([len("log"), *(len(x.name) for x in v.logs)])
    tw = max([len("terrain"), *(len(x.terrain) for x in v.logs)])
    lines = [f"Validation of {len(v.logs)} log{'s' if len(v.logs) != 1 else ''} with {params_path} (95 % prediction "
             "intervals of the charge from its calibration):",
             f"  {'log':{nw}s}  {'terrain':{tw}s}  {'measured C':>10s}  {'predicted C':>11s}  {'interval C':>21s}  "
             "inside"]
    for x in v.logs:
        lo, hi = x.interval_C
        lines.append(f"  {x.name:{nw}s}  {x.terrain:{tw}s}  {x.measured_charge_C:10.1f}  {x.predicted_charge_C:11.1f}  "
                     f"{f'[{lo:.1f}, {hi:.1f}]':>21s}  {'yes' if x.inside else 'NO'}")
    outside = [x.name for x in v.logs if not x.inside]
    lines.append("all logs inside their intervals" if not outside
                 else f"{len(outside)} outside their interval: {', '.join(outside)}")
    return "\n".join(lines)


def validate_command(args: argparse.Namespace) -> int:
    """``cvtplan validate M.csv... --params DIR/calibrated.toml [--json F]``; exit 3 when a log is
    outside its interval."""
    outputs = OutputSet()
    json_path = outputs.file(args.json, "--json")
    out_dir = outputs.folder(getattr(args, "out", None), "--out", VALIDATE_FILES)
    if args.params is None:
        raise InputError("--params is required: give the calibrated.toml that `cvtplan calibrate --out DIR` wrote "
                         "(its calibration.json beside it holds the prediction intervals)")
    params_path = Path(args.params)
    params = P.load(params_path)
    intervals = _read_calibration(params_path, params)
    logs = _load_logs(args.logs)
    v = interrupts.responsive(C.validate, params, intervals, logs, str(params_path.parent / CALIBRATION_JSON))
    doc = validation_document(params, v)   # as cvtplan.validate
    traces = ([F.Trace(g.name, g.terrain, g.time_s, g.measured.sum(axis=1),
                       C.predicted_current_A(params, g).sum(axis=1)) for g in logs] if out_dir is not None else [])
    with outputs.writing() as w:
        if json_path is not None:
            write_json(w, json_path, doc)
        if out_dir is not None:
            points = [F.ChargePoint(x.name, x.terrain, x.measured_charge_C, x.predicted_charge_C, x.interval_C)
                      for x in v.logs]
            write_figure(w, F.heldout_figure(points, f"Validated with {params_path.name}"), out_dir / "heldout.png")
            write_figure(w, F.residual_figure(traces, "Residual current of each log (measured - predicted, both "
                                                      "sides)"), out_dir / "residuals.png")
    print(validation_report(v, str(params_path)))
    return 0 if v.all_inside else EXIT_OUTSIDE


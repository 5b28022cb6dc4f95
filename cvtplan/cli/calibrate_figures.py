"""The figures of held-out prediction (issue 26): ``heldout.png``, the parity of each log's
measured charge against its held-out prediction (with the prediction interval where there is
one), and ``residuals.png``, each log's current residual over time.  Written by ``cvtplan
calibrate --out DIR`` (the leave-one-log-out predictions) and ``cvtplan validate --out DIR`` (the
calibrated model's predictions of new logs); drawn with matplotlib's Agg backend
(:func:`cvtplan.ocp.outputs.output.write_figure`).  docs/calibrate.md describes them.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The residual traces are smoothed by a centred moving average over this span (s) for the
#: bold line (the raw residual is drawn thin beside it).
RESIDUAL_SMOOTH_S = 5.0


@dataclass(frozen=True)
class ChargePoint:
    """One log in the parity plot: measured and predicted charge (C), its terrain, and the
    interval where its measured charge was expected (None: no interval)."""

    name: str
    terrain: str
    measured_C: float
    predicted_C: float
    interval_C: tuple[float, float] | None = None


@dataclass(frozen=True)
class Trace:
    """One log's current over time: measured and predicted (both sides summed, A)."""

    name: str
    terrain: str
    time_s: np.ndarray
    measured_A: np.ndarray
    predicted_A: np.ndarray


def _colors(names) -> dict[str, str]:
    import matplotlib.pyplot as plt

    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {t: cycle[i % len(cycle)] for i, t in enumerate(dict.fromkeys(names))}


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def heldout_figure(points: Sequence[ChargePoint], title: str) -> Figure:
    """Measured against predicted charge of each log, log-log, by terrain; a vertical bar is the
    interval where the measured charge was expected; the dashed lines are +-10 %.  The title
    gives the median |predicted / measured - 1| over the logs."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 5.6))
    colors = _colors(p.terrain for p in points)
    vals = [v for p in points for v in (p.measured_C, p.predicted_C) if v > 0]
    lo, hi = (min(vals) / 1.6, max(vals) * 1.6) if vals else (1.0, 10.0)
    labelled: set[str] = set()
    for p in points:
        if p.measured_C <= 0 or p.predicted_C <= 0:
            continue
        c = colors[p.terrain]
        if p.interval_C is not None:
            a, b = max(p.interval_C[0], lo), p.interval_C[1]
            ax.plot([p.predicted_C, p.predicted_C], [a, b], color=c, alpha=0.45, lw=3, solid_capstyle="butt")
        ax.scatter([p.predicted_C], [p.measured_C], color=c, s=28, edgecolors="k", linewidths=0.4, zorder=3,
                   label=None if p.terrain in labelled else p.terrain)
        labelled.add(p.terrain)
    x = np.geomspace(lo, hi, 20)
    ax.plot(x, x, color="k", lw=0.8, label="measured = predicted")
    ax.plot(x, 1.1 * x, color="k", lw=0.6, ls="--", label="+-10 %")
    ax.plot(x, x / 1.1, color="k", lw=0.6, ls="--")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("predicted charge (C)")
    ax.set_ylabel("measured charge (C)")
    errs = [abs(p.predicted_C / p.measured_C - 1) for p in points if p.measured_C > 0]
    med = f"; median |error| {_pct(float(np.median(errs)))}" if errs else ""
    has_iv = any(p.interval_C is not None for p in points)
    ax.set_title(f"{title}{med}" + ("\nbars: the 95 % prediction interval of the measured charge" if has_iv else ""),
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def _smooth(t: np.ndarray, y: np.ndarray, span_s: float) -> np.ndarray:
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    k = int(round(0.5 * span_s / dt)) if dt > 0 else 0
    if k < 1 or y.size <= 2:
        return y
    kernel = np.ones(2 * k + 1)
    return np.convolve(y, kernel, mode="same") / np.convolve(np.ones_like(y), kernel, mode="same")


def residual_figure(traces: Sequence[Trace], title: str) -> Figure:
    """Each log's residual, measured - predicted current (both sides summed), over time: thin, as
    sampled; bold, smoothed over :data:`RESIDUAL_SMOOTH_S`.  Each panel's title gives the log's
    charge error predicted / measured - 1."""
    import matplotlib.pyplot as plt

    n = len(traces)
    cols = 1 if n == 1 else 2
    rows = max((n + cols - 1) // cols, 1)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 1.9 * rows + 0.8), squeeze=False)
    colors = _colors(g.terrain for g in traces)
    for ax, g in zip(axes.flat, traces, strict=False):
        t = g.time_s - g.time_s[0]
        r = g.measured_A - g.predicted_A
        ax.plot(t, r, color="0.6", lw=0.5)
        ax.plot(t, _smooth(t, r, RESIDUAL_SMOOTH_S), color=colors[g.terrain], lw=1.2)
        ax.axhline(0.0, color="k", lw=0.6)
        q = float(np.sum(0.5 * (g.measured_A[1:] + g.measured_A[:-1]) * np.diff(g.time_s)))
        f = float(np.sum(0.5 * (g.predicted_A[1:] + g.predicted_A[:-1]) * np.diff(g.time_s)))
        err = f"charge error {100 * (f / q - 1):+.1f} %" if q > 0 else ""
        ax.set_title(f"{g.name} ({g.terrain}) {err}", fontsize=8)
        ax.set_ylabel("residual (A)", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig

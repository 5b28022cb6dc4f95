"""Figures of the quasi-static results (the paper's Figs. 1-4, and ``curves --plot``).

Plain functions of the data that return a :class:`matplotlib.figure.Figure`; no pyplot
state, so they are safe in tests and in parallel runs.  Saving is left to
:func:`cvtplan.ocp.outputs.output.save_figure_atomic`.  Infeasible points (beyond a top speed) are not
drawn: each curve ends at its robot's top speed, which is marked.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from cvtplan.models import transmission as TR

DIRECT_STYLE = {"color": "tab:blue", "label": "direct drive"}
CVT_STYLE = {"color": "tab:orange", "label": "CVT"}
_FIGSIZE = (7.0, 4.4)


def _new(figsize=_FIGSIZE):
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def _feasible(values, state) -> np.ndarray:
    return np.where(np.asarray(state["feasible"], dtype=bool), np.asarray(values, dtype=float), np.nan)


def _mark_top_speeds(ax, curves, y_text, with_text=True, limits=None):
    """Dotted verticals at each robot's top speed, labelled with the limit that binds there
    (``limits = {"direct": "V = V$_{max}$", "cvt": ...}``)."""
    limits = limits or {}
    for v, style, name, dy in ((curves.top_speed_direct_m_s, DIRECT_STYLE, "direct", 0.0),
                               (curves.top_speed_cvt_m_s, CVT_STYLE, "CVT", 0.17)):
        ax.axvline(v, color=style["color"], ls=":", lw=1.2)
        if with_text:  # the CVT label sits lower, so that close top speeds stay legible
            limit = limits.get(name.lower(), "limit")
            ax.text(v, y_text - dy, f"{name} top speed \n{v:.2f} m/s \n({limit}) ",
                    color=style["color"], fontsize=8, va="top", ha="right",
                    transform=ax.get_xaxis_transform())


def cvt_efficiency_figure(ratio_min: float, ratio_max: float) -> Figure:
    """Fig. 1: eq. (5) with the inverse rule below 1, over the CVT's ratio range."""
    fig, ax = _new((6.4, 4.0))
    pad = 0.08 * (ratio_max - ratio_min)
    r = np.linspace(max(ratio_min - pad, 1e-3), ratio_max + pad, 800)
    r = np.unique(np.append(r, 1.0))
    inside = (r >= ratio_min) & (r <= ratio_max)
    eta = TR.efficiency(r)
    ax.plot(r, np.where(inside, eta, np.nan) * 100, color="tab:orange", lw=2,
            label=r"$\eta_{CVT} = 0.93 - 0.06\,|\ln GR_{CVT}|$ (eq. 5)")
    ax.plot(r, np.where(inside, np.nan, eta) * 100, color="tab:orange", lw=1, ls="--", alpha=0.5,
            label="outside the CVT's range")
    for b, name in ((ratio_min, "ratio_min"), (ratio_max, "ratio_max")):
        ax.axvline(b, color="grey", ls=":", lw=1)
        ax.text(b, 0.03, f" {name} = {b:g}\n η = {100 * TR.efficiency(b):.1f} %", fontsize=8,
                color="grey", transform=ax.get_xaxis_transform(),
                ha="left" if b == ratio_min else "right")
    ax.plot([1.0], [93.0], "o", color="tab:orange")
    ax.annotate("peak 93 % at GR = 1\n(kink of |ln GR|)", (1.0, 93.0), xytext=(1.25, 92.2),
                fontsize=8, arrowprops={"arrowstyle": "->", "color": "grey"})
    ax.set_xlabel(r"CVT gear ratio $GR_{CVT} = \omega_{in}/\omega_{out}$ (–)")
    ax.set_ylabel("CVT efficiency (%)")
    ax.set_title("Fig. 1: modelled CVT efficiency over its ratio range")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def powertrain_efficiency_figure(curves, crossover_m_s: float | None, limits=None) -> Figure:
    """Fig. 2: track power / battery power against speed for both robots."""
    fig, ax = _new()
    v = curves.speeds_m_s
    for st, style in ((curves.direct, DIRECT_STYLE), (curves.cvt, CVT_STYLE)):
        ax.plot(v, _feasible(st["powertrain_efficiency"], st) * 100, lw=2, **style)
    if crossover_m_s is not None:
        y = np.interp(crossover_m_s, v, np.nan_to_num(curves.direct["powertrain_efficiency"])) * 100
        ax.plot([crossover_m_s], [y], "ko", ms=5)
        ax.annotate(f"crossover {crossover_m_s:.3f} m/s\nCVT better below, direct above",
                    (crossover_m_s, y), xytext=(crossover_m_s + 0.35, y - 22), fontsize=8,
                    arrowprops={"arrowstyle": "->"})
    _mark_top_speeds(ax, curves, 0.35, limits=limits)
    ax.set_xlim(0, v[-1])
    ax.set_ylim(0, 70)
    ax.set_xlabel("robot speed (m/s)")
    ax.set_ylabel("powertrain efficiency,\ntrack power / battery power (%)")
    ax.set_title(f"Fig. 2: powertrain efficiency on {curves.terrain}")
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    return fig


def motor_efficiency_figure(curves, peak_efficiency: float, band: float,
                            share_percent: float | None = None, limits=None) -> Figure:
    """Fig. 3: motor efficiency against speed (full range, and a zoom on the peak band)."""
    fig = Figure(figsize=(7.0, 6.4), layout="constrained")
    ax, zoom = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 1.0))
    v = curves.speeds_m_s
    lo, hi = 100 * (peak_efficiency - band), 100 * peak_efficiency
    label = f"within {100 * band:g} point of the CVT motor's peak ({hi:.1f} %)"
    if share_percent is not None:
        label += f":\nthe CVT motor is there over {share_percent:.0f} % of [0, CVT top speed]"
    for a in (ax, zoom):
        a.axhspan(lo, hi, color="tab:green", alpha=0.18, label=label)
        for st, style in ((curves.direct, DIRECT_STYLE), (curves.cvt, CVT_STYLE)):
            a.plot(v, _feasible(st["motor_efficiency"], st) * 100, lw=2, **style)
        a.set_xlim(0, v[-1])
        a.grid(alpha=0.3)
        a.set_ylabel("DC motor efficiency (%)")
    _mark_top_speeds(ax, curves, 0.72, limits=limits)
    _mark_top_speeds(zoom, curves, 0.0, with_text=False)
    ax.set_ylim(0, 100)
    zoom.set_ylim(hi - 6 * 100 * band, hi + 1.5 * 100 * band)
    zoom.set_title("zoom on the peak band", fontsize=9)
    zoom.set_xlabel("robot speed (m/s)")
    ax.set_title(f"Fig. 3: motor efficiency on {curves.terrain}")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def cvt_ratio_figure(curves, ratio_min: float, ratio_max: float, plateau=None,
                     voltage_band=None) -> Figure:
    """Fig. 4: the battery-power-optimal CVT ratio, its bounds, the plateau at 1."""
    fig, ax = _new()
    v = curves.speeds_m_s
    moving = np.asarray(curves.cvt["motor_speed_rad_s"]) > 0
    r = np.where(moving, _feasible(curves.cvt["cvt_ratio"], curves.cvt), np.nan)
    for b, name in ((ratio_max, "ratio_max"), (ratio_min, "ratio_min")):
        ax.axhline(b, color="grey", ls="--", lw=1)
        ax.text(0.5 * v[-1], b, f"{name} = {b:g}", color="grey", fontsize=8, ha="center",
                va="bottom")
    if voltage_band is not None:
        ax.axvspan(voltage_band.start_m_s, voltage_band.end_m_s, color="tab:red", alpha=0.10,
                   label="motor at V$_{max}$: ratio falls to hold it")
    if plateau is not None:
        ax.plot([plateau.start_m_s, plateau.end_m_s], [1.0, 1.0], color="tab:green", lw=6, alpha=0.5,
                solid_capstyle="butt",
                label=f"plateau at exactly 1: {plateau.start_m_s:.2f}–{plateau.end_m_s:.2f} m/s")
    ax.plot(v, r, lw=2, **CVT_STYLE)
    ax.axvline(curves.top_speed_cvt_m_s, color=CVT_STYLE["color"], ls=":", lw=1.2)
    ax.text(curves.top_speed_cvt_m_s, 0.5, f"CVT top speed \n{curves.top_speed_cvt_m_s:.2f} m/s ",
            color=CVT_STYLE["color"], fontsize=8, ha="right", transform=ax.get_xaxis_transform())
    ax.set_xlim(0, v[-1])
    ax.set_ylim(0.4, 2.2)
    ax.set_xlabel("robot speed (m/s)")
    ax.set_ylabel(r"CVT gear ratio $GR_{CVT}$ (–)")
    ax.set_title(f"Fig. 4: CVT ratio minimising battery power on {curves.terrain}")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    return fig


def curves_figure(curves) -> Figure:
    """``cvtplan curves --plot``: the four quantities of the table, both robots."""
    fig = Figure(figsize=(10, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    v = curves.speeds_m_s
    marker = "o" if v.size <= 40 else None
    panels = (("powertrain_efficiency", 100, "powertrain efficiency (%)"),
              ("motor_efficiency", 100, "motor efficiency (%)"),
              ("cvt_ratio", 1, r"CVT ratio $GR_{CVT}$ (–)"),
              ("battery_power_W", 1, "battery power (W)"))
    for ax, (key, scale, label) in zip(axes.flat, panels, strict=True):
        for st, style in ((curves.direct, DIRECT_STYLE), (curves.cvt, CVT_STYLE)):
            if key == "cvt_ratio" and st is curves.direct:
                continue
            y = _feasible(st[key], st) * scale
            if key == "cvt_ratio":  # at standstill the motors are off: no ratio to show
                y = np.where(np.asarray(st["motor_speed_rad_s"]) > 0, y, np.nan)
            ax.plot(v, y, marker=marker, ms=3, lw=1.6, **style)
        _mark_top_speeds(ax, curves, 0.95, with_text=False)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("robot speed (m/s)")
    axes[0, 0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"Quasi-static curves on {curves.terrain} (dotted: top speeds, "
                 f"direct {curves.top_speed_direct_m_s:.2f} m/s, CVT {curves.top_speed_cvt_m_s:.2f} m/s)")
    return fig


# ------------------------------------------------------------------ mission-level figures
_HOURS = 1.0 / 3600.0
_WH = 1.0 / 3600.0


def constant_mass_figure(recovery, speed_m_s: float, terrain: str, rule_text: str) -> Figure:
    """Fig. 5: remaining state-of-charge energy of both packs at constant speed, the initial
    offset (the removed batteries) and the part of it recovered when the CVT pack is empty.

    ``recovery`` is a :class:`cvtplan.ocp.studies.reproduce.OffsetRecovery`.
    """
    fig, ax = _new((7.6, 4.8))
    d, c = recovery.direct, recovery.cvt
    t_end = max(d.empty_time_s, c.empty_time_s)
    for run, style, what in ((d, DIRECT_STYLE, "direct drive"), (c, CVT_STYLE, "CVT")):
        tr = np.linspace(0.0, run.empty_time_s, 300)
        ax.plot(tr * _HOURS, run.remaining_J(tr) * _WH, lw=2, color=style["color"],
                label=f"{what}: {run.battery_count:.3g} batteries, {run.battery_power_W:.1f} W, "
                      f"empty after {run.empty_time_s * _HOURS:.2f} h")
        ax.plot([run.empty_time_s * _HOURS], [0.0], "o", color=style["color"], ms=5)
    # the initial offset, at t = 0
    e_d0, e_c0 = d.nominal_energy_J * _WH, c.nominal_energy_J * _WH
    off = recovery.offset_J * _WH
    x0 = 0.012 * t_end * _HOURS
    ax.annotate("", (x0, e_c0), (x0, e_d0), arrowprops={"arrowstyle": "<->", "color": "k"})
    ax.text(x0 * 2.2, 0.5 * (e_c0 + off),
            f"initial offset {recovery.offset_J * _WH:.0f} Wh\n"
            f"({recovery.removed_batteries:.3g} batteries removed)", fontsize=8, va="center")
    # at the CVT pack's end: the offset split into still open and recovered
    tc = recovery.time_s * _HOURS
    gap = float(d.remaining_J(recovery.time_s)) * _WH
    ax.plot([tc, tc], [0.0, gap], color="tab:red", lw=5, alpha=0.35, solid_capstyle="butt",
            label=f"offset still open when the CVT pack is empty: {gap:.0f} Wh")
    ax.plot([tc, tc], [gap, off], color="tab:green", lw=5, alpha=0.6, solid_capstyle="butt",
            label=f"recovered: {recovery.recovered_J * _WH:.0f} Wh = "
                  f"{recovery.recovered_percent:.1f} % of the offset")
    ax.hlines(off, 0, tc, color="grey", ls=":", lw=1)
    ax.text(tc, off, " initial offset", color="grey", fontsize=7, va="center", ha="left")
    ax.set_xlim(0, t_end * _HOURS * 1.02)
    ax.set_ylim(0, e_d0 * 1.08)
    ax.set_xlabel("time (h)")
    ax.set_ylabel("remaining state-of-charge energy (Wh)")
    ax.set_title(f"Fig. 5: constant mass, {speed_m_s:g} m/s on {terrain} (Peukert rate form)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7.5, title=f"removal: {rule_text}", title_fontsize=7.5)
    return fig


def _added_mass_curves(ax, study, key_fn, with_crossover, top_speed_text=True):
    c = study.curves
    v = c.speeds_m_s
    masses = {"direct": study.direct.mass_kg, "cvt": study.cvt.mass_kg}
    for name, st, style in (("direct", c.direct, DIRECT_STYLE), ("cvt", c.cvt, CVT_STYLE)):
        cfg = study.configs[name]
        y = _feasible(key_fn(cfg, st), st)
        label = (f"{style['label']} ({masses[name]:.1f} kg, P$_{{req}}$ "
                 f"{cfg.sizing.required_power_W:.0f} W/motor)")
        ax.plot(v, y, lw=2, color=style["color"], label=label)
    limits = {name: study.binding_limit(name) for name in ("direct", "cvt")}
    _mark_top_speeds(ax, c, 0.97, with_text=top_speed_text, limits=limits)
    if with_crossover is not None:
        x = with_crossover
        cfg = study.direct
        y = float(np.interp(x, v, np.nan_to_num(key_fn(cfg, c.direct))))
        ax.plot([x], [y], "ko", ms=5)
        ax.annotate(f"crossover {x:.3f} m/s\nCVT needs less below, more above", (x, y),
                    xytext=(x + 0.3, y * 0.35), fontsize=8, arrowprops={"arrowstyle": "->"})
    ax.set_xlim(0, v[-1])
    ax.set_ylim(bottom=0)
    ax.set_xlabel("robot speed (m/s)")
    ax.grid(alpha=0.3)


def added_mass_move_power_figure(study) -> Figure:
    """Fig. 6: power to move the robot (track power, eqs. 1-2) against speed, added mass.

    ``study`` is the added-mass :class:`cvtplan.ocp.studies.reproduce.Study` (CVT robot re-sized)."""
    fig, ax = _new()
    _added_mass_curves(ax, study, lambda cfg, st: np.asarray(st["track_power_W"], dtype=float), None)
    ax.set_ylabel("power to move the robot,\ntrack power (W)")
    ax.set_title(f"Fig. 6: power to move, added mass, on {study.terrain.name}")
    ax.legend(loc="lower right", fontsize=8)
    return fig


def added_mass_motor_power_figure(study, crossover_m_s: float | None, zoom_m_s: float = 1.0) -> Figure:
    """Fig. 7: power into the motors (n V I, eq. 12) against speed, added mass, with the
    crossover; a second panel zooms on the low speeds where the CVT robot needs less."""
    fig = Figure(figsize=(7.0, 6.6), layout="constrained")
    ax, zoom = fig.subplots(2, 1)

    def key(cfg, st):
        return cfg.robot.motor_count * np.asarray(st["motor_input_power_W"], dtype=float)

    _added_mass_curves(ax, study, key, crossover_m_s)
    _added_mass_curves(zoom, study, key, crossover_m_s, top_speed_text=False)
    upper = max(zoom_m_s, 2.0 * (crossover_m_s or 0.0))
    v = study.curves.speeds_m_s
    inside = v <= upper
    both = np.concatenate([_feasible(key(study.configs[n], st), st)[inside]
                           for n, st in (("direct", study.curves.direct), ("cvt", study.curves.cvt))])
    zoom.set_xlim(0, upper)
    if np.isfinite(both).any() and np.nanmax(both) > 0:  # nothing to scale to if nothing drives
        zoom.set_ylim(0, 1.15 * np.nanmax(both))
    for a in (ax, zoom):
        a.set_ylabel("power into the motors,\nn V I (W)")
    ax.set_title(f"Fig. 7: power into the motors, added mass, on {study.terrain.name}")
    zoom.set_title(f"zoom on 0-{upper:g} m/s (the peak at the low-speed floor: eq. (1)'s "
                   "large force at a crawl)", fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def speed_histogram_figure(histogram, measured_standstill_percent: float, measured_percents,
                           mission_name: str) -> Figure:
    """Fig. 8: percent of mission time per speed bin, the assumed histogram beside the one
    measured from the synthesised mission."""
    fig, ax = _new((7.6, 4.4))
    e = histogram.bin_edges_m_s
    labels = ["standstill\n(0 m/s)"] + [f"{a:g}–{b:g}" for a, b in zip(e, e[1:], strict=False)]
    assumed = np.concatenate([[histogram.standstill_percent], histogram.percents])
    measured = np.concatenate([[measured_standstill_percent], np.asarray(measured_percents, dtype=float)])
    x = np.arange(len(labels))
    w = 0.4
    b1 = ax.bar(x - w / 2, assumed, w, color="tab:grey", label="assumed histogram (Fig. 8 stand-in)")
    b2 = ax.bar(x + w / 2, measured, w, color="tab:purple", alpha=0.8,
                label=f"measured from the synthesised mission {mission_name!r}")
    ax.bar_label(b1, fmt="%.0f", fontsize=7, padding=1)
    ax.bar_label(b2, fmt="%.1f", fontsize=7, padding=1)
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_xlabel("robot speed bin (m/s)")
    ax.set_ylabel("share of mission time (%)")
    ax.set_ylim(0, 1.15 * max(assumed.max(), measured.max()))
    ax.set_title("Fig. 8: speed histogram of the mission (assumed: the paper gives no numbers)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(loc="upper right", fontsize=8)
    return fig

"""A route plan as ``cvtplan plan ROUTE`` shows it: the table and verdict, the figure of
speed and ratio along the route for both robots, and the Pareto front's CSV and figure.
(matplotlib is imported only by the figure functions.)"""
from __future__ import annotations

import csv
import io

import numpy as np

from cvtplan.messages.shown import count
from cvtplan.ocp.routes.route import RouteResult


def format_route_table(res: RouteResult) -> str:
    """The table and verdict of a route plan (the rows of a speed mission's table, plus the
    trip time and the mean moving speed: each robot drives its own optimal speed profile)."""
    rt = res.route
    c, d = res.cvt, res.direct

    def both(fmt, f):
        return tuple(format(f(r), fmt) for r in (c, d))

    def mean_speed(r):
        return rt.length_m / max(r.trip_time_s - rt.dwell_s, 1e-300)

    def eff(r):
        ev = r.evaluation
        track = ev.track_energy_J
        return track / ev.electrical_energy_J if ev.electrical_energy_J > 0 else float("nan")

    rows = [("", "CVT (own speeds)", "direct drive (own speeds)"),
            ("battery energy [J]", *both(",.0f", lambda r: r.battery_energy_J)),
            ("battery energy [Wh]", *both(".3f", lambda r: r.battery_energy_J / 3600)),
            ("electrical energy [Wh]", *both(".3f", lambda r: r.evaluation.electrical_energy_J / 3600)),
            ("mean powertrain efficiency", *both(".3f", eff)),
            ("trip time [s]", *both(".1f", lambda r: r.trip_time_s)),
            ("mean moving speed [m/s]", *both(".3f", mean_speed)),
            ("robot mass [kg]", *both(".2f", lambda r: r.config.mass_kg)),
            ("drives the whole route", *("yes" if r.feasible else "NO (limits exceeded)" for r in (c, d)))]
    if rt.time_weight_W:
        rows.insert(6, (f"energy + {rt.time_weight_W:g} W x time [J]",
                        *both(",.0f", lambda r: r.battery_energy_J + rt.time_weight_W * r.trip_time_s)))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}".rstrip() for r in rows]
    budget = f", time budget {rt.time_budget_s:g} s" if rt.time_budget_s is not None else ""
    head = (f"Route {rt.name!r}: {rt.length_m:.1f} m, {count(len(rt.legs), 'leg')}, {count(len(rt.stops), 'stop')} "
            f"({rt.dwell_s:g} s dwell){budget}; each robot plans its own speed profile")
    sv = res.saving_percent
    if sv is None:
        verdict = "Verdict: no comparison: a robot's plan exceeds a motor limit or draws no energy"
    elif sv > 0:
        verdict = f"Verdict: the CVT saves {sv:.2f} % of the battery energy on this route"
    else:
        verdict = f"Verdict: the CVT costs {-sv:.2f} % more battery energy than direct drive on this route"
    tail = (f"route NLP (IPOPT): CVT {c.solution.status}, {c.solution.iterations} iterations, "
            f"{c.solution.solve_s:.2f} s; direct drive {d.solution.status}, {d.solution.iterations} iterations, "
            f"{d.solution.solve_s:.2f} s; {res.mesh.n} intervals ({res.options.scheme} degree {res.options.degree}, "
            f"at most {res.options.max_interval_m:g} m)")
    out = [head, *lines, verdict, tail]
    if res.pareto is not None:
        for name, label in (("cvt", "CVT"), ("direct", "direct drive")):
            pts = res.pareto[name]
            if pts:
                out.append(f"Pareto front, {label}: {len(pts)} points, {pts[0]['trip_time_s']:.1f} s "
                           f"{pts[0]['battery_energy_J']:,.0f} J to {pts[-1]['trip_time_s']:.1f} s "
                           f"{pts[-1]['battery_energy_J']:,.0f} J")
    return "\n".join(out)


def route_schedule_csv(res: RouteResult) -> str:
    """Both robots' profiles at their knots: time, distance, speed (and the CVT's ratio)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["robot", "time_s", "distance_m", "speed_m_s", "cvt_ratio"])
    for r in (res.cvt, res.direct):
        ratio = r.knot_ratio
        for t, s, v, x in zip(r.mission_data.time_s, r.distance_m, r.mission_data.speed_m_s, ratio, strict=True):
            w.writerow([r.name, repr(float(t)), repr(float(s)), repr(float(v)), repr(float(x))])
    return buf.getvalue()


def pareto_csv(pareto: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["robot", "trip_time_s", "battery_energy_J"])
    for name in ("cvt", "direct"):
        for p in pareto[name]:
            w.writerow([name, repr(p["trip_time_s"]), repr(p["battery_energy_J"])])
    return buf.getvalue()


def route_figure(res: RouteResult, path=None):
    """Speed and CVT ratio against distance along the route, both robots."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for r, style in ((res.cvt, "-"), (res.direct, "--")):
        ax1.plot(r.distance_m, r.mission_data.speed_m_s, style, label=f"{'CVT' if r.plan else 'direct drive'}")
    s = res.mesh.distance_m
    ax1.step(s, np.where(res.mesh.rest, np.nan, res.mesh.vmax), where="mid", color="0.6", lw=0.8,
             label="speed limit")
    ax1.set_ylabel("speed [m/s]")
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(f"Route {res.route.name!r}: each robot's optimal speed, and the CVT ratio")
    ax2.plot(res.cvt.distance_m, res.cvt.knot_ratio, "-", label="CVT ratio")
    ax2.axhline(1.0, color="0.6", lw=0.8, ls="--", label="direct drive (1)")
    ax2.set_ylabel("CVT ratio")
    ax2.set_xlabel("distance [m]")
    ax2.legend(loc="best", fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def pareto_figure(pareto: dict, path=None):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, label, style in (("cvt", "CVT", "o-"), ("direct", "direct drive", "s--")):
        pts = pareto[name]
        ax.plot([p["trip_time_s"] for p in pts], [p["battery_energy_J"] / 3600 for p in pts], style, label=label)
    ax.set_xlabel("trip time [s]")
    ax.set_ylabel("battery energy [Wh]")
    ax.set_title("Energy against trip time, each robot at its optimal speeds")
    ax.legend()
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig

"""Value of preview: battery energy against the controller's horizon (docs/mpc.md).

For each mission, on the controller's grid (:func:`cvtplan.ocp.controllers.mpc.controller_mission`): the
receding horizon (:class:`cvtplan.ocp.controllers.mpc.RecedingHorizon`) at each horizon, and the planner's
full-mission optimum (a horizon of the whole mission) as the yardstick.  Horizon 0 is
the causal policy (no preview, :mod:`cvtplan.ocp.controllers.policy`) when that module is available.  Each
row gives the energy, its excess over the optimum and the share of the optimal saving
against direct drive that it keeps.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.shown import fixed
from cvtplan.ocp.controllers.mpc import MpcOptions, RecedingHorizon, check_horizon, controller_mission
from cvtplan.ocp.solvers.solve import SolverFailure
from cvtplan.parameters.params import Parameters
from cvtplan.runtime.progress import Progress

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DEFAULT_HORIZONS_S = (2.0, 5.0, 10.0, 30.0)
#: A controller's energy at most this much (relative) below the full-mission optimum is the
#: two solves' stopping points, not a controller beating the optimum: the tests hold every
#: controller to the optimum within it (tests/test_mpc.py).  Its saving kept is 100 %, not
#: 100.0000015 %.
SAME_AS_OPTIMUM_REL = 1e-6


@dataclass(frozen=True)
class PreviewRow:
    mission: str
    horizon: str            # "policy", "<H> s" or "full mission"
    horizon_s: float | None  # 0 for the policy, None for the full mission
    battery_energy_J: float | None   # None: the controller cannot keep the limits (note)
    optimal_battery_energy_J: float
    direct_battery_energy_J: float | None
    feasible: bool
    median_step_solve_s: float | None
    note: str = ""

    @property
    def excess_percent(self) -> float | None:
        if self.battery_energy_J is None:
            return None
        e = self.optimal_battery_energy_J
        return 100.0 * (self.battery_energy_J - e) / e if e > 0 else 0.0

    @property
    def saving_kept_percent(self) -> float | None:
        """Share of the optimum's saving against direct drive that this controller keeps."""
        d, e, opt = self.direct_battery_energy_J, self.battery_energy_J, self.optimal_battery_energy_J
        if d is None or d <= opt or e is None:
            return None
        if opt * (1.0 - SAME_AS_OPTIMUM_REL) <= e < opt:   # solver noise below the optimum
            e = opt
        return 100.0 * (d - e) / (d - opt)

    def to_dict(self) -> dict:
        return {"mission": self.mission, "horizon": self.horizon, "horizon_s": self.horizon_s,
                "battery_energy_J": self.battery_energy_J,
                "optimal_battery_energy_J": self.optimal_battery_energy_J,
                "direct_battery_energy_J": self.direct_battery_energy_J,
                "excess_over_optimum_percent": self.excess_percent,
                "saving_kept_percent": self.saving_kept_percent, "feasible": self.feasible,
                "median_step_solve_s": self.median_step_solve_s, "note": self.note}


def _policy_row(md, params, ref, cache: dict) -> PreviewRow | None:
    """Horizon 0: the causal policy (:mod:`cvtplan.ocp.controllers.policy`, its table built once per study)
    simulated on the same grid, acting at every grid knot (:func:`cvtplan.ocp.controllers.policy_eval.simulate`);
    None where that module is not installed."""
    try:
        from cvtplan.ocp.controllers.policy import Policy
        from cvtplan.ocp.controllers.policy_eval import simulate
    except ImportError:
        return None
    if "policy" not in cache:
        cache["policy"] = Policy.build(params)
    run = simulate(cache["policy"], md, params)
    note = "" if run.feasible else "breaks " + ", ".join(sorted({v["limit"] for v in run.violations}))
    return PreviewRow(md.name, "policy", 0.0, run.battery_energy_J, ref.battery_energy_J, _direct(ref),
                      run.feasible, None, note)


def _direct(ref) -> float | None:
    return ref.direct.evaluation.battery_energy_J if ref.direct.feasible else None


def preview_study(missions: Sequence, params: Parameters, horizons_s: Sequence[float] = DEFAULT_HORIZONS_S,
                  step_s: float = 0.5,
                  options: MpcOptions | None = None, progress: Progress | None = None) -> list[PreviewRow]:
    """Rows for every mission: the policy (horizon 0, when available), every horizon, and
    the full-mission optimum.  A horizon longer than a mission is run as given (the
    preview then covers the rest of the mission at every step)."""
    options = options if options is not None else MpcOptions()
    for h in horizons_s:
        check_horizon(h, step_s, options.dt_s, "--horizons")
    rows, cache = [], {}
    for mission in missions:
        md = controller_mission(mission, options.dt_s)
        if progress:
            progress(f"cvtplan preview: {md.name!r}: the full-mission optimum")
        ref = RecedingHorizon(params, max(horizons_s), step_s, options).optimum(md)
        pol = _policy_row(md, params, ref, cache)
        if pol is not None:
            rows.append(pol)
        for h in sorted(horizons_s):
            if progress:
                progress(f"cvtplan preview: {md.name!r}: {h:g} s horizon")
            try:
                r = RecedingHorizon(params, h, step_s, options).run(md, optimum=ref)
            except SolverFailure as e:  # a step with no schedule within the limits
                rows.append(PreviewRow(md.name, f"{h:g} s", float(h), None, ref.battery_energy_J, _direct(ref),
                                       False, None, str(e).split(":")[0]))
                continue
            rows.append(PreviewRow(md.name, f"{h:g} s", float(h), r.battery_energy_J, ref.battery_energy_J,
                                   _direct(ref), r.feasible, float(np.median(r.step_solve_s))))
        rows.append(PreviewRow(md.name, "full mission", None, ref.battery_energy_J, ref.battery_energy_J,
                               _direct(ref), ref.cvt_feasible, None))
    return rows


def format_table(rows: list[PreviewRow]) -> str:
    head = ("mission", "horizon", "battery energy [J]", "above optimum [%]", "saving kept [%]", "limits")
    body = [(r.mission, r.horizon, "-" if r.battery_energy_J is None else f"{r.battery_energy_J:,.0f}",
             "-" if r.excess_percent is None else fixed(r.excess_percent, 4),
             "-" if r.saving_kept_percent is None else f"{r.saving_kept_percent:.2f}",
             "ok" if r.feasible else ("no schedule" if r.battery_energy_J is None else "BROKEN")) for r in rows]
    table = [head, *body]
    w = [max(len(r[i]) for r in table) for i in range(len(head))]
    lines = ["  ".join(f"{c:<{w[i]}}" if i < 2 else f"{c:>{w[i]}}" for i, c in enumerate(r)).rstrip()
             for r in table]
    if any(r.saving_kept_percent is None and r.battery_energy_J is not None for r in rows):
        lines.append("saving kept '-': direct drive cannot drive the mission, or the CVT saves nothing against it")
    for r in rows:
        if r.battery_energy_J is None:
            lines.append(f"no schedule: {r.mission}, {r.horizon}: {r.note}: no ratio path within the rate limit "
                         "keeps the motor limits once the preview shows the need")
    return "\n".join(lines)


def to_csv(rows: list[PreviewRow]) -> str:
    keys = list(rows[0].to_dict()) if rows else []
    out = [",".join(keys)]
    for r in rows:
        out.append(",".join("" if v is None else (f"{v:.9g}" if isinstance(v, float) else str(v))
                            for v in r.to_dict().values()))
    return "\n".join(out) + "\n"


def plot(rows: list[PreviewRow]) -> Figure:
    """Energy above the optimum against the horizon, one line per mission."""
    from matplotlib.figure import Figure

    labels = list(dict.fromkeys(r.horizon for r in sorted(
        rows, key=lambda r: (np.inf if r.horizon_s is None else r.horizon_s))))
    pos = {h: i for i, h in enumerate(labels)}
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot(111)
    for name in dict.fromkeys(r.mission for r in rows):
        rs = sorted((r for r in rows if r.mission == name), key=lambda r: pos[r.horizon])
        # a horizon with no schedule breaks the line (NaN) and is marked x on the axis
        y = [np.nan if r.excess_percent is None else max(r.excess_percent, 0.0) for r in rs]
        x = [pos[r.horizon] for r in rs]
        line, = ax.plot(x, y, marker="o", label=name)
        c = line.get_color()
        bad = [pos[r.horizon] for r in rs if r.excess_percent is None]
        if bad:
            ax.plot(bad, [0.0] * len(bad), ls="none", marker="x", ms=9, color=c)
        broken = [(pos[r.horizon], max(r.excess_percent, 0.0)) for r in rs
                  if r.excess_percent is not None and not r.feasible]
        if broken:  # breaks a limit: drawn hollow
            ax.plot(*zip(*broken, strict=True), ls="none", marker="o", ms=10, mfc="white", color=c)
    ax.set_xticks(range(len(labels)), labels)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("preview horizon")
    ax.set_ylabel("battery energy above the optimum [%]")
    ax.set_title("Value of preview: receding-horizon CVT control against the full-mission optimum\n"
                 "(x: no schedule within the limits at that horizon; hollow: breaks a limit)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return fig

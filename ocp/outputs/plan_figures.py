"""Figures of a plan: speed, ratio with its bounds, voltage with its limit, battery energy.

The backend is the user's: this module does not choose one (the command line chooses Agg).
With a ``path`` the figure is saved and closed; without one it is returned open, so that
a notebook or an interactive session shows it.
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvtplan.ocp.outputs.output import save_figure_atomic

#: Legends to the right of their panel, outside the axes, so that none sits on a curve or
#: on a limit line (ratio bounds at the panel's edges, V_max near its top).
_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0, "fontsize": 8}


def plan_figure(res, path=None):
    md = res.mission
    n = max(2000, md.time_s.size)
    t = np.linspace(md.time_s[0], md.time_s[-1], min(n, 20000))
    s = res.sample(t)
    cvt = res.configs["cvt"]
    fig, ax = plt.subplots(4, 1, figsize=(12, 10), sharex=True)
    ax[0].plot(t, s["speed_m_s"], color="k", lw=1)
    ax[0].set_ylabel("speed (m/s)")
    ax[0].set_title(f"Mission {md.name!r}: optimal CVT schedule vs direct drive")
    ax[1].plot(t, s["cvt"]["cvt_ratio"], color="C0", lw=1.2, label="CVT ratio (optimal)")
    ax[1].axhline(cvt.cvt.ratio_max, color="C3", ls="--", lw=0.8, label="ratio bounds")
    ax[1].axhline(cvt.cvt.ratio_min, color="C3", ls="--", lw=0.8)
    ax[1].axhline(1.0, color="0.6", ls=":", lw=0.8, label="ratio 1 (kink of eq. 5)")
    ax[1].set_ylabel("CVT ratio (–)")
    ax[1].legend(**_OUTSIDE)
    ax[2].plot(t, s["cvt"]["motor_voltage_V"], color="C0", lw=1, label="CVT")
    ax[2].plot(t, s["direct"]["motor_voltage_V"], color="C1", lw=1, label="direct drive")
    ax[2].axhline(cvt.motor.max_voltage_V, color="C3", ls="--", lw=0.8, label="max voltage")
    ax[2].set_ylabel("motor voltage (V)")
    ax[2].legend(**_OUTSIDE)
    e_c = s["cvt"]["battery_energy_J"] / 3600
    e_d = s["direct"]["battery_energy_J"] / 3600
    ax[3].plot(t, e_c, color="C0", label=f"CVT: {res.cvt.battery_energy_J / 3600:.2f} Wh")
    ax[3].plot(t, e_d, color="C1", label=f"direct drive: {res.direct.evaluation.battery_energy_J / 3600:.2f} Wh"
               + ("" if res.direct.feasible else " (drivable part)"))
    for sp in res.direct.infeasible_spans:
        for a in ax:
            a.axvspan(sp["start_s"], sp["end_s"], color="C1", alpha=0.15, lw=0)
    ax[3].set_ylabel("battery energy used (Wh)")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(**_OUTSIDE)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    if path is not None:
        save_figure_atomic(fig, path)
        plt.close(fig)
    return fig

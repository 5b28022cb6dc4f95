"""Re-simulate a schedule by an independent adaptive integration (scipy), as dymos does.

The knot ratios are interpolated linearly (the schedule the planner returns), the speed
linearly between mission samples; dE_soc/dt = P_R (P_bat / P_R)^N is integrated with
``scipy.integrate.solve_ivp`` (DOP853) over each mission interval, with the exact physics
of :mod:`cvtplan.models.powertrain` evaluated at whatever times the integrator chooses.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.terrain import terrain_by_name


def resimulate_energy_J(cfg, mission, knot_ratio, rtol=1e-9, atol=1e-6) -> dict:
    """Battery (Peukert) and electrical energy of the schedule over the mission (straight
    driving: a turning rate is not integrated here)."""
    t, v = mission.time_s, mission.speed_m_s
    r = np.asarray(knot_ratio, float)
    total = np.zeros(2)
    for k in range(t.size - 1):
        h = t[k + 1] - t[k]
        a = (v[k + 1] - v[k]) / h
        u = (r[k + 1] - r[k]) / h
        ter = terrain_by_name(mission.terrain[k])   # a resolved Terrain passes through
        grade = mission.grade_percent[k]

        def rhs(tt, _y, k=k, a=a, u=u, ter=ter, grade=grade):
            s = tt - t[k]
            vv = v[k] + a * s
            rr = r[k] + u * s
            f = PT.traction_force_N(cfg, ter, vv, a, grade)
            p = PT.operating_point_from_force(cfg, vv, f, rr, a, u)["battery_power_W"]
            return [BAT.soc_rate_W(p, cfg.battery.rated_power_W, cfg.battery.peukert_exponent), p]

        sol = solve_ivp(rhs, (t[k], t[k + 1]), [0.0, 0.0], method="DOP853", rtol=rtol, atol=atol)
        total += sol.y[:, -1]
    return {"battery_energy_J": float(total[0]), "electrical_energy_J": float(total[1])}

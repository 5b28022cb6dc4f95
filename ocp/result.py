"""The planner's result: the schedule, its physics, energies and the comparison.

The result knows nothing of IPOPT beyond the :class:`SolverInfo` summary.  The ratio is
piecewise linear between the mission's knots (the collocated x' = u with u constant per
interval), so :meth:`PlanResult.sample` gives it, and every physical quantity derived from
it with :mod:`models.powertrain`, on any time grid.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from models import powertrain as PT
from models.design import Configuration
from models.params import Parameters

from .evaluate import Evaluation
from .problem import MissionData, terrain_arrays


@dataclass(frozen=True)
class SolverInfo:
    status: str
    success: bool
    iterations: int
    build_s: float
    solve_s: float
    variables: int
    constraints: int
    scheme: str
    degree: int
    intervals: int


@dataclass(frozen=True)
class NlpSolution:
    """The transcribed problem's primal-dual solution (for sensitivities and warm starts)."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    energy_scale_J: float
    rate_regularisation: float
    given_initial_ratio: float | None = None   # PlanOptions.initial_ratio (None: by rule)


@dataclass(frozen=True)
class DirectResult:
    """Direct drive on the same mission: energy over the drivable part, and the rest."""

    evaluation: Evaluation
    infeasible_spans: list
    config: Configuration

    @property
    def feasible(self) -> bool:
        return not self.infeasible_spans


SAMPLED = ("cvt_ratio", "motor_speed_rad_s", "motor_voltage_V", "motor_current_A", "battery_power_W",
           "motor_efficiency", "powertrain_efficiency", "drivetrain_efficiency")


@dataclass(frozen=True)
class PlanResult:
    mission: MissionData
    params: Parameters
    configs: dict
    scheme: object
    points: object
    knot_ratio: np.ndarray         # ratio at the mission's time knots (N+1)
    knot_rate_per_s: np.ndarray    # ratio rate per interval (N)
    cvt: Evaluation
    direct: DirectResult
    bound: Evaluation
    solver: SolverInfo
    nlp_objective_J: float
    nlp_solution: NlpSolution | None = None

    # ---- headline numbers -------------------------------------------------------------
    @property
    def battery_energy_J(self) -> float:
        return self.cvt.battery_energy_J

    @property
    def saving_percent(self) -> float | None:
        """Battery energy saved by the CVT against direct drive.

        None when direct drive cannot drive the whole mission, or when it draws nothing
        (a mission spent at rest with no accessory load): see :attr:`saving_note`.
        """
        d = self.direct.evaluation.battery_energy_J
        if not self.direct.feasible or d <= 0.0:
            return None
        return 100.0 * (d - self.cvt.battery_energy_J) / d

    @property
    def saving_note(self) -> str:
        if not self.direct.feasible:
            return "direct drive cannot drive the whole mission"
        if self.direct.evaluation.battery_energy_J <= 0.0:
            return "neither robot draws energy on this mission (it never moves)"
        return ""

    @property
    def cvt_feasible(self) -> bool:
        """The optimal schedule within every limit at every point (to 1e-6 relative)."""
        return bool(self.cvt.feasible.all())

    @staticmethod
    def mean_powertrain_efficiency(ev: Evaluation) -> float:
        """Track energy over electrical energy (positive traction power, drivable points)."""
        return ev.track_energy_J / ev.electrical_energy_J if ev.electrical_energy_J > 0 else 0.0

    # ---- sampling ---------------------------------------------------------------------
    def ratio_at(self, t_s) -> np.ndarray:
        return np.interp(np.asarray(t_s, float), self.mission.time_s, self.knot_ratio)

    def sample(self, t_s=None) -> dict:
        """Every schedule quantity at the times ``t_s`` (default: the mission's samples).

        Speed is linear between mission samples, terrain and grade those of the interval's
        first sample.  ``battery_energy_J`` is the planner's own running state-of-charge
        energy (its quadrature, interval by interval; undrivable direct-drive spans count
        nothing, as in plan.json), exact at the mission's samples and linear between them,
        so the last value equals the reported total.
        """
        md = self.mission
        t = md.time_s if t_s is None else np.asarray(t_s, float)
        k = np.clip(np.searchsorted(md.time_s, t, side="right") - 1, 0, md.time_s.size - 2)
        v = np.interp(t, md.time_s, md.speed_m_s)
        a = np.diff(md.speed_m_s)[k] / np.diff(md.time_s)[k]
        out = {"time_s": t, "speed_m_s": v}
        for name, cfg, ratio, rate in (("cvt", self.configs["cvt"], self.ratio_at(t), self.knot_rate_per_s[k]),
                                       ("direct", self.configs["direct"], np.ones_like(t), np.zeros_like(t))):
            ter = terrain_arrays([md.terrain[i] for i in k])
            op = PT.operating_point(cfg, ter, v, ratio, a, md.grade_percent[k], rate)
            op = {key: np.broadcast_to(np.asarray(val, float), t.shape) for key, val in op.items()}
            op["cvt_ratio"] = np.asarray(ratio, float)
            ev = self.cvt if name == "cvt" else self.direct.evaluation
            running = np.concatenate([[0.0], np.cumsum(ev.interval_battery_J)])
            op["battery_energy_J"] = np.interp(t, md.time_s, running)
            out[name] = op
        return out

    def on_collocation_grid(self) -> dict:
        """The schedule at the collocation points, in time order (flat arrays)."""
        flat = {"time_s": self.points.time_s.T.ravel(), "speed_m_s": self.points.speed_m_s.T.ravel(),
                "cvt_ratio": self.cvt.ratio.T.ravel()}
        for q in SAMPLED[1:]:
            if q in self.cvt.quantities:
                flat[q] = np.asarray(self.cvt.quantities[q]).T.ravel()
        return flat

    # ---- outputs ----------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = self.direct.evaluation
        direct = self.direct
        return {
            "parameters": self.params.to_dict(),
            "mission": {"name": self.mission.name, "duration_s": self.mission.duration_s,
                        "distance_m": self.mission.distance_m},
            "cvt": {"battery_energy_J": self.cvt.battery_energy_J,
                    "electrical_energy_J": self.cvt.electrical_energy_J, "feasible": self.cvt_feasible,
                    "initial_rotor_energy_J": self.cvt.initial_rotor_energy_J,
                    "battery_energy_Wh": self.cvt.battery_energy_J / 3600.0,
                    "mean_powertrain_efficiency": self.mean_powertrain_efficiency(self.cvt),
                    **self.configs["cvt"].resolved()},
            "direct": {"battery_energy_J": d.battery_energy_J, "electrical_energy_J": d.electrical_energy_J,
                       "feasible": direct.feasible,
                       "initial_rotor_energy_J": d.initial_rotor_energy_J,
                       "infeasible_intervals_s": [[s["start_s"], s["end_s"]] for s in direct.infeasible_spans],
                       "infeasible_detail": direct.infeasible_spans,
                       "energy_covers": "whole mission" if direct.feasible else "drivable part only",
                       "battery_energy_Wh": d.battery_energy_J / 3600.0,
                       "mean_powertrain_efficiency": self.mean_powertrain_efficiency(d),
                       **self.configs["direct"].resolved()},
            "saving_percent": self.saving_percent,
            "saving_note": self.saving_note,
            "quasi_static_bound_J": self.bound.battery_energy_J,
            "solver": {"status": self.solver.status, "iterations": self.solver.iterations,
                       "build_s": self.solver.build_s, "solve_s": self.solver.solve_s,
                       "variables": self.solver.variables, "constraints": self.solver.constraints,
                       "scheme": self.solver.scheme, "degree": self.solver.degree,
                       "intervals": self.solver.intervals, "nlp_objective_J": self.nlp_objective_J},
        }

    def to_json(self) -> str:
        from ._io import to_json_text
        return to_json_text(self.to_dict())

    def to_csv(self, t_s=None) -> str:
        """The schedule on the mission's samples (or ``t_s``): one row per time."""
        s = self.sample(t_s)
        cols = ["time_s", "speed_m_s"]
        rows = [s["time_s"], s["speed_m_s"]]
        for name in ("cvt", "direct"):
            for q in ("cvt_ratio", "motor_speed_rad_s", "motor_voltage_V", "motor_current_A",
                      "battery_power_W", "battery_energy_J", "motor_efficiency", "powertrain_efficiency"):
                if name == "direct" and q == "cvt_ratio":
                    continue
                cols.append(f"{name}_{q}")
                rows.append(s[name][q])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for row in zip(*rows):
            w.writerow([repr(float(x)) for x in row])
        return buf.getvalue()

    def plot(self, path=None):
        from .plan_figures import plan_figure
        return plan_figure(self, path)

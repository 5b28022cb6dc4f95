"""The planner's result: the schedule, its physics, energies and the comparison.

The result knows nothing of IPOPT beyond the :class:`SolverInfo` summary.  The ratio is
piecewise linear between the mission's knots (the collocated x' = u with u constant per
interval), so :meth:`PlanResult.sample` gives it, and every physical quantity derived from
it with :mod:`cvtplan.models.powertrain`, on any time grid.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.ocp.formulation.problem import MissionData, terrain_arrays
from cvtplan.ocp.verification.evaluate import Evaluation, at_limit
from cvtplan.ocp.verification.verify import Verification
from cvtplan.parameters.params import Parameters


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
    method: str = "collocation"   # or "dp" (PlanOptions.method): which solver produced the schedule
    #: for the collocation method, which NLP solver produced it (ocp.solvers.solve.SolveOutcome.solver)
    nlp_solver: str = ""


@dataclass(frozen=True)
class MeshInfo:
    """How the mesh was refined (:func:`cvtplan.ocp.plan.plan`, ``PlanOptions.tol``)."""

    passes: int            # re-solves on a refined mesh
    start_intervals: int   # intervals of the first mesh
    intervals: int         # intervals of the final mesh
    tol: float | None      # the relative energy error asked (None: no refinement)
    converged: bool        # the limits hold on the dense check and both errors are within tol
    max_passes: int

    def to_dict(self) -> dict:
        return {"passes": self.passes, "start_intervals": self.start_intervals, "intervals": self.intervals,
                "tol": self.tol, "converged": self.converged, "max_passes": self.max_passes}


@dataclass(frozen=True)
class NlpSolution:
    """The transcribed problem's primal-dual solution (for sensitivities and warm starts)."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    energy_scale_J: float
    rate_regularisation: float
    given_initial_ratio: float | None = None   # PlanOptions.initial_ratio (None: by rule)
    #: (N,) bool: the intervals whose limits at tau = 0+ had rows in the NLP solved (the rest
    #: were held on the dense check, :func:`cvtplan.ocp.plan.plan`); None: no end rows at all
    end_rows: np.ndarray | None = None


@dataclass(frozen=True)
class DirectResult:
    """Direct drive on the same mission: energy over the drivable part, and the rest."""

    evaluation: Evaluation
    infeasible_spans: list
    config: Configuration

    @property
    def feasible(self) -> bool:
        return not self.infeasible_spans

    @property
    def drivable_s(self) -> float:
        """Time of the mission direct drive can drive (the quadrature weight of its feasible points)."""
        return float(np.sum(self.evaluation.weights_s * self.evaluation.feasible))

    @property
    def undefined_reason(self) -> str | None:
        """Why direct drive's mission totals are undefined (None when it drives all of it)."""
        if self.feasible:
            return None
        n = len(self.infeasible_spans)
        where = ", ".join(f"{s['start_s']:g}-{s['end_s']:g} s" for s in self.infeasible_spans[:3])
        more = f" and {n - 3} more" if n > 3 else ""
        return (f"direct drive cannot drive {n} span{'' if n == 1 else 's'} of the mission "
                f"(t = {where}{more}): its totals for the mission are undefined")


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
    #: both robots checked between the collocation points (:mod:`cvtplan.ocp.verification.verify`)
    cvt_check: Verification | None = None
    direct_check: Verification | None = None
    mesh: MeshInfo | None = None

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
        """The optimal schedule within every limit at every collocation point and on the dense
        check between them (to :data:`cvtplan.ocp.verification.evaluate.LIMIT_REL_TOL` relative)."""
        return bool(self.cvt.feasible.all()) and (self.cvt_check is None or self.cvt_check.feasible)

    def energy_error_J(self, robot: str) -> float | None:
        """The estimated error of ``robot``'s reported battery energy (dense Gauss-Legendre
        integral of the schedule minus the collocation quadrature, :mod:`cvtplan.ocp.verification.verify`);
        None for direct drive on a mission it cannot drive, or without a check."""
        check = self.cvt_check if robot == "cvt" else self.direct_check
        if check is None or (robot == "direct" and not self.direct.feasible):
            return None
        return check.energy_error_J

    def cvt_violation_spans(self) -> list[tuple[float, float]]:
        """Time spans where the CVT schedule breaks a limit on the dense check."""
        from cvtplan.ocp.verification.evaluate import spans
        c = self.cvt_check
        if c is None or c.feasible:
            return []
        t = c.points.time_s.T.ravel()
        return [(float(t[i0]), float(t[i1])) for i0, i1 in spans(t, ~c.within.T.ravel())]

    @property
    def direct_battery_energy_J(self) -> float | None:
        """Direct drive's battery energy for the mission; None when it cannot drive all of it
        (:attr:`DirectResult.undefined_reason`; the drivable part's energy is in plan.json's
        ``direct.drivable_part``)."""
        return self.direct.evaluation.battery_energy_J if self.direct.feasible else None

    @staticmethod
    def mean_powertrain_efficiency(ev: Evaluation) -> float | None:
        """Track energy over electrical energy (positive traction power, drivable points);
        None when no electrical energy is drawn (the ratio is then undefined)."""
        return ev.track_energy_J / ev.electrical_energy_J if ev.electrical_energy_J > 0 else None

    def peak(self, robot: str, quantity: str) -> float | None:
        """The largest ``motor_voltage_V`` or ``motor_current_A`` of ``robot`` ("cvt" or
        "direct") over the collocation points and the dense check between them; None for direct drive on a mission it cannot
        drive.  A peak above the motor's limit by no more than LIMIT_REL_TOL is reported as
        the limit (:func:`cvtplan.ocp.verification.evaluate.at_limit`): the schedule rides it."""
        if robot == "direct" and not self.direct.feasible:
            return None
        ev = self.cvt if robot == "cvt" else self.direct.evaluation
        motor = self.configs[robot].motor
        limit = {"motor_voltage_V": motor.max_voltage_V, "motor_current_A": motor.max_current_A}[quantity]
        value = float(np.max(ev.quantities[quantity]))
        check = self.cvt_check if robot == "cvt" else self.direct_check
        if check is not None:   # the peak between the points, not only at them
            value = max(value, check.peak_voltage_V if quantity == "motor_voltage_V" else check.peak_current_A)
        return at_limit(value, limit)

    def endurance(self) -> dict:
        """How long each robot runs the mission, repeated, on a full pack.

        With the Peukert rate form (eqs. 14-16) the state-of-charge energy of identical
        repetitions adds up, so the pack lasts E_nom / E_mission repetitions (a fractional
        last one counted pro rata in time).  Per robot ``{"repetitions", "endurance_s",
        "endurance_h", "reason"}``: the values are None, and ``reason`` says why, when the
        robot cannot drive the mission or the mission draws no energy.
        """
        out = {}
        for name, energy in (("cvt", self.cvt.battery_energy_J), ("direct", self.direct_battery_energy_J)):
            if energy is None:
                reason = self.direct.undefined_reason
            elif energy <= 0:
                reason = "the mission draws no battery energy"
            else:
                reps = self.configs[name].battery.nominal_energy_J / energy
                out[name] = {"repetitions": reps, "endurance_s": reps * self.mission.duration_s,
                             "endurance_h": reps * self.mission.duration_s / 3600.0, "reason": None}
                continue
            out[name] = {"repetitions": None, "endurance_s": None, "endurance_h": None, "reason": reason}
        return out

    # ---- sampling ---------------------------------------------------------------------
    def ratio_at(self, t_s) -> np.ndarray:
        return np.interp(np.asarray(t_s, float), self.mission.time_s, self.knot_ratio)

    def sample(self, t_s=None) -> dict:
        """Every schedule quantity at the times ``t_s`` (default: the mission's samples).

        Speed is linear between mission samples, terrain and grade those of the interval's
        first sample.  ``battery_energy_J`` is the planner's own running state-of-charge
        energy (its quadrature, interval by interval; undrivable direct-drive spans count
        nothing, as in plan.json's ``direct.drivable_part``), exact at the mission's samples and linear between them,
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
        """plan.json.  Undefined values are None (JSON null) with the reason beside them:
        direct drive's mission totals when it cannot drive all of the mission (``undefined_reason``;
        the energy of the part it can drive is then in ``drivable_part``), a mean efficiency
        when nothing is drawn, the saving (``saving_note``)."""
        c, d = self.cvt, self.direct.evaluation
        direct = self.direct
        ok = direct.feasible
        drivable = None
        if not ok and direct.drivable_s > 0:
            drivable = {"battery_energy_J": d.battery_energy_J, "electrical_energy_J": d.electrical_energy_J,
                        "duration_s": direct.drivable_s}
        return {
            "parameters": self.params.to_dict(),
            "mission": {"name": self.mission.name, "duration_s": self.mission.duration_s,
                        "distance_m": self.mission.distance_m},
            "cvt": {"battery_energy_J": c.battery_energy_J,
                    "electrical_energy_J": c.electrical_energy_J, "feasible": self.cvt_feasible,
                    "initial_rotor_energy_J": c.initial_rotor_energy_J,
                    "battery_energy_Wh": c.battery_energy_J / 3600.0,
                    "mean_powertrain_efficiency": self.mean_powertrain_efficiency(c),
                    "peak_motor_voltage_V": self.peak("cvt", "motor_voltage_V"),
                    "peak_motor_current_A": self.peak("cvt", "motor_current_A"),
                    "energy_error_J": self.energy_error_J("cvt"),
                    "limit_violations_s": [list(sp) for sp in self.cvt_violation_spans()],
                    **self.configs["cvt"].resolved()},
            "direct": {"battery_energy_J": d.battery_energy_J if ok else None,
                       "electrical_energy_J": d.electrical_energy_J if ok else None,
                       "feasible": ok,
                       "undefined_reason": direct.undefined_reason,
                       "initial_rotor_energy_J": d.initial_rotor_energy_J,
                       "infeasible_intervals_s": [[s["start_s"], s["end_s"]] for s in direct.infeasible_spans],
                       "infeasible_detail": direct.infeasible_spans,
                       "drivable_part": drivable,
                       "battery_energy_Wh": d.battery_energy_J / 3600.0 if ok else None,
                       "mean_powertrain_efficiency": self.mean_powertrain_efficiency(d) if ok else None,
                       "peak_motor_voltage_V": self.peak("direct", "motor_voltage_V"),
                       "peak_motor_current_A": self.peak("direct", "motor_current_A"),
                       "energy_error_J": self.energy_error_J("direct"),
                       **self.configs["direct"].resolved()},
            "saving_percent": self.saving_percent,
            "saving_note": self.saving_note,
            "quasi_static_bound_J": self.bound.battery_energy_J,
            "solver": {"status": self.solver.status, "iterations": self.solver.iterations,
                       "build_s": self.solver.build_s, "solve_s": self.solver.solve_s,
                       "variables": self.solver.variables, "constraints": self.solver.constraints,
                       "scheme": self.solver.scheme, "degree": self.solver.degree,
                       "intervals": self.solver.intervals, "method": self.solver.method,
                       "nlp_solver": self.solver.nlp_solver,
                       "nlp_objective_J": self.nlp_objective_J,
                       "mesh": self.mesh.to_dict() if self.mesh is not None else None},
        }

    def to_json(self) -> str:
        from cvtplan.ocp.outputs.output import to_json_text
        return to_json_text(self.to_dict())

    def to_csv(self, t_s=None) -> str:
        """The schedule on the mission's samples (or ``t_s``): one row per time.

        ``direct_battery_energy_J`` (the running mission energy) is empty when direct drive
        cannot drive the whole mission: its total is undefined (plan.json says why).
        """
        s = self.sample(t_s)
        cols = ["time_s", "speed_m_s"]
        rows = [s["time_s"], s["speed_m_s"]]
        blank = [None] * len(s["time_s"])
        for name in ("cvt", "direct"):
            for q in ("cvt_ratio", "motor_speed_rad_s", "motor_voltage_V", "motor_current_A",
                      "battery_power_W", "battery_energy_J", "motor_efficiency", "powertrain_efficiency"):
                if name == "direct" and q == "cvt_ratio":
                    continue
                cols.append(f"{name}_{q}")
                undefined = name == "direct" and q == "battery_energy_J" and not self.direct.feasible
                rows.append(blank if undefined else s[name][q])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for row in zip(*rows, strict=True):
            w.writerow(["" if x is None else repr(float(x)) for x in row])
        return buf.getvalue()

    def plot(self, path=None):
        from cvtplan.ocp.outputs.plan_figures import plan_figure
        return plan_figure(self, path)

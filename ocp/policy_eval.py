"""The causal policy driven over a mission with the planner's physics, against the optimum.

:func:`simulate` runs the controller of :mod:`cvtplan.ocp.policy` as it would run on the robot.  By
default it acts at the mission's own samples (for :func:`compare_with_plan`, the planner's
knots: the samples, split so none is longer than ``--max-interval``); with
``control_period_s`` the intervals are split further so that none is longer than that
period (a 20 Hz controller: 0.05).  At the start t_k of each interval the controller

  1. measures the wheel speed V_k and the traction force demanded for the next interval,
     F_k = F_res(V_k; terrain) + m a_k + m g sin(theta_k)
     (:func:`cvtplan.models.powertrain.traction_force_N`, a_k the interval's acceleration: what the
     speed controller asks for now, nothing of the future);
  2. reads the table, GR*_k = policy.ratio_at(V_k, F_k);
  3. commands the slew GR_{k+1} = policy.slew(GR_k, GR*_k, h_k), which the CVT follows at
     the constant rate (GR_{k+1} - GR_k) / h_k over the interval (the planner's own control
     parameterisation: a piecewise-linear ratio, piecewise-constant rate, within the limit).

The first ratio is the table's value at the first measurement.  The schedule is then
evaluated exactly as the planner evaluates its own (:func:`cvtplan.ocp.evaluate.evaluate` on
Radau collocation points, degree 3): rotor inertia J d(omega_m)/dt including the ratio
rate, the voltage and current limits (to :data:`cvtplan.ocp.evaluate.LIMIT_REL_TOL`), the Peukert
state-of-charge energy (eqs. 14-16).

On the planner's own knots the policy's schedule is a candidate of the planner's own
problem, on the same points and the same quadrature, so it can use no less energy than the
optimum (to the planner's tolerance) unless it breaks a limit; the difference is only the
causality and the table.  On a finer control period the optimum is re-evaluated on the
policy's points for the comparison; it then carries the planner's discretisation error
(about 1e-4: a fine-grid policy may come out that little below it).

:func:`interpolation_check` is the table's accuracy test: the mission energy with the
interpolated ratio at every point (no rate limit, no inertia) against the pointwise
quasi-static bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.models.errors import InputError
from cvtplan.models.params import Parameters

from . import quasi_static as QS
from .collocation import collocation_scheme
from .evaluate import evaluate, spans, within_limit
from .policy import Policy
from .problem import MissionData, point_data, terrain_arrays


@dataclass(frozen=True)
class PolicyRun:
    """The causal policy on one mission: its schedule, energy and the limits it breaks."""

    mission: MissionData          # refined to the control period
    knot_time_s: np.ndarray       # (N+1,)
    knot_ratio: np.ndarray        # (N+1,) the ratio the CVT holds at each controller step
    target_ratio: np.ndarray      # (N,) the table's value at each step
    rate_per_s: np.ndarray        # (N,)
    evaluation: object            # ocp.evaluate.Evaluation
    violations: list              # [{"start_s", "end_s", "limit", "peak", "max"}]
    control_period_s: float       # the longest controller step

    @property
    def battery_energy_J(self) -> float:
        return self.evaluation.battery_energy_J

    @property
    def feasible(self) -> bool:
        return bool(self.evaluation.feasible.all())

    @property
    def max_abs_rate_per_s(self) -> float:
        return float(np.max(np.abs(self.rate_per_s))) if self.rate_per_s.size else 0.0


def _mission_data(mission) -> MissionData:
    return mission if isinstance(mission, MissionData) else MissionData.from_mission(mission)


def measured_force_N(cfg, md: MissionData) -> np.ndarray:
    """The force demand at the start of each interval: resistance at its first sample's speed
    and terrain, plus m a of the interval and the climbing force of its grade."""
    h = np.diff(md.time_s)
    a = np.diff(md.speed_m_s) / h
    ter = terrain_arrays(md.terrain[:-1])
    return np.asarray(PT.traction_force_N(cfg, ter, md.speed_m_s[:-1], a, md.grade_percent[:-1]), float)


def _violations(cfg, pts, ev) -> list[dict]:
    t = pts.time_s.T.ravel()
    out = []
    limits = [("motor_voltage_V", cfg.motor.max_voltage_V, "max_voltage_V")]
    if np.isfinite(cfg.motor.max_current_A):
        limits.append(("motor_current_A", cfg.motor.max_current_A, "max_current_A"))
    for q, lim, key in limits:
        x = np.asarray(ev.quantities[q]).T.ravel()
        bad = ~within_limit(x, lim)
        for i0, i1 in spans(t, bad):
            out.append({"start_s": float(t[i0]), "end_s": float(t[i1]), "limit": f"motor.{key} {lim:g}",
                        "quantity": q, "peak": float(np.max(x[i0:i1 + 1]))})
    return sorted(out, key=lambda s: s["start_s"])


def simulate(policy: Policy, mission, params: Parameters, control_period_s: float | None = None,
             time_constant_s: float = 0.0, rate_limit: bool = True) -> PolicyRun:
    """The causal policy on ``mission`` (module docstring).  ``rate_limit=False`` drops the
    ratio-rate limit (the table applied at each step as fast as it changes)."""
    policy.check_parameters(params)
    if control_period_s is not None and not (isinstance(control_period_s, (int, float))
                                             and np.isfinite(control_period_s) and control_period_s > 0):
        raise InputError(f"control period {control_period_s!r} s: must be a finite number > 0")
    if not (np.isfinite(time_constant_s) and time_constant_s >= 0):
        raise InputError(f"time constant {time_constant_s!r} s: must be a finite number >= 0")
    cfg = resolve(params)["cvt"]
    md = _mission_data(mission)
    if md.time_s.size < 2:
        raise InputError("the mission has one sample: a policy run needs at least two (a duration)")
    if control_period_s is not None:
        md = md.refined(1, control_period_s)
    h = np.diff(md.time_s)
    target = policy.ratio_at(md.speed_m_s[:-1], measured_force_N(cfg, md))
    stepper = policy if rate_limit else Policy(policy.speeds_m_s, policy.forces_N, policy.ratio, policy.drivable,
                                                policy.ratio_min, policy.ratio_max, np.inf,
                                                policy.parameters_sha256, policy.parameters)
    knots = np.empty(md.time_s.size)
    knots[0] = target[0]
    for k in range(h.size):   # causal: each step sees only its own measurement
        knots[k + 1] = stepper.slew(knots[k], target[k], h[k], time_constant_s)
    rate = np.diff(knots) / h
    scheme = collocation_scheme("radau", 3)
    pts = point_data(cfg, md, scheme.tau)
    ratio_pts = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    ev = evaluate(cfg, scheme, pts, ratio_pts, rate[None, :], inertia=True, initial_ratio=float(knots[0]))
    period = float(np.max(h)) if control_period_s is None else float(control_period_s)
    return PolicyRun(md, md.time_s, knots, target, rate, ev, _violations(cfg, pts, ev), period)


def interpolation_check(policy: Policy, mission, params: Parameters, max_interval_s: float = 2.0) -> dict:
    """The table's interpolation error on a mission: energy with the interpolated ratio at
    every collocation point (Radau degree 3 on the planner's default grid; no rate limit, no
    rotor inertia) against the pointwise quasi-static optimum there (the bound)."""
    policy.check_parameters(params)
    cfg = resolve(params)["cvt"]
    md = _mission_data(mission).refined(1, max_interval_s)
    scheme = collocation_scheme("radau", 3)
    pts = point_data(cfg, md, scheme.tau)
    shape = pts.speed_m_s.shape
    b, _ = QS.optimal_ratio_for_force(cfg, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(), 0.0)
    ev_b = evaluate(cfg, scheme, pts, b.reshape(shape), 0.0, inertia=False)
    ev_p = evaluate(cfg, scheme, pts, policy.ratio_at(pts.speed_m_s, pts.traction_force_N), 0.0, inertia=False)
    e_b, e_p = ev_b.battery_energy_J, ev_p.battery_energy_J
    return {"bound_J": e_b, "policy_J": e_p,
            "relative_change": (e_p - e_b) / e_b if e_b > 0 else 0.0,
            "policy_feasible": bool(ev_p.feasible.all()), "bound_feasible": bool(ev_b.feasible.all())}


@dataclass(frozen=True)
class PolicyComparison:
    """The policy's run beside the optimal plan and direct drive on the same mission."""

    run: PolicyRun
    optimal_battery_energy_J: float   # the optimal schedule on the policy's points (default: the plan's)
    direct_battery_energy_J: float | None
    new_violations: list          # spans where the policy breaks a limit the optimum respects
    plan_battery_energy_J: float | None = None   # the optimal schedule on the plan's own points

    @property
    def kept_saving_percent(self) -> float | None:
        """100 (E_direct - E_policy) / (E_direct - E_optimal); None when direct drive cannot
        drive the mission or the optimum saves nothing."""
        d, o = self.direct_battery_energy_J, self.optimal_battery_energy_J
        if d is None or d - o <= 0:
            return None
        return 100.0 * (d - self.run.battery_energy_J) / (d - o)

    @property
    def above_optimal_percent(self) -> float | None:
        o = self.optimal_battery_energy_J
        return 100.0 * (self.run.battery_energy_J - o) / o if o > 0 else None

    @property
    def kept_saving_note(self) -> str:
        if self.direct_battery_energy_J is None:
            return "direct drive cannot drive the whole mission: no saving to keep"
        if self.direct_battery_energy_J - self.optimal_battery_energy_J <= 0:
            return "the optimal CVT schedule saves nothing against direct drive here"
        return ""

    def to_dict(self) -> dict:
        r = self.run
        return {"battery_energy_J": r.battery_energy_J, "feasible": r.feasible,
                "kept_saving_percent": self.kept_saving_percent, "kept_saving_note": self.kept_saving_note,
                "above_optimal_percent": self.above_optimal_percent,
                "optimal_battery_energy_J": self.optimal_battery_energy_J,
                "electrical_energy_J": r.evaluation.electrical_energy_J,
                "control_period_s": r.control_period_s, "max_abs_ratio_rate_per_s": r.max_abs_rate_per_s,
                "limit_violations": self.new_violations}

    def format(self) -> str:
        r = self.run
        lines = [f"policy (causal, steps up to {r.control_period_s:.3g} s): battery energy {r.battery_energy_J:,.0f} J, "
                 f"{self.above_optimal_percent:+.3f} % against the optimal schedule"
                 if self.above_optimal_percent is not None else
                 f"policy (causal): battery energy {r.battery_energy_J:,.0f} J"]
        k = self.kept_saving_percent
        lines.append(f"Policy: the policy keeps {k:.2f} % of the optimal saving" if k is not None
                     else f"Policy: no kept saving: {self.kept_saving_note}")
        if self.new_violations:
            shown = "; ".join(f"t = {s['start_s']:.4g}-{s['end_s']:.4g} s {s['quantity']} {s['peak']:.4g} > "
                              f"{s['limit']}" for s in self.new_violations[:5])
            more = f"; and {len(self.new_violations) - 5} more" if len(self.new_violations) > 5 else ""
            lines.append(f"Policy breaks a limit the optimal schedule respects: {shown}{more}")
        return "\n".join(lines)


def compare_with_plan(policy: Policy, res, control_period_s: float | None = None) -> PolicyComparison:
    """:func:`simulate` on the plan's mission, beside the plan (an :class:`cvtplan.ocp.result.PlanResult`).

    By default the controller acts at the plan's knots and the optimum's energy is the plan's.
    With ``control_period_s`` the optimum's energy is its schedule (piecewise linear between
    its knots) re-evaluated on the policy's finer points.  Direct drive's is the plan's (None
    when it cannot drive the whole mission)."""
    run = simulate(policy, res.mission, res.params, control_period_s)
    new = []
    cfg = res.configs["cvt"]
    e_opt = res.battery_energy_J
    if control_period_s is not None:
        scheme = collocation_scheme("radau", 3)
        pts = point_data(cfg, run.mission, scheme.tau)
        k = np.clip(np.searchsorted(res.mission.time_s, run.mission.time_s[:-1], side="right") - 1, 0,
                    res.mission.time_s.size - 2)
        e_opt = evaluate(cfg, scheme, pts, res.ratio_at(pts.time_s), res.knot_rate_per_s[k][None, :],
                         inertia=True, initial_ratio=float(res.knot_ratio[0])).battery_energy_J
    for s in run.violations:
        tt = np.linspace(s["start_s"], s["end_s"], 9)
        q = res.sample(tt)["cvt"][s["quantity"]]
        lim = cfg.motor.max_voltage_V if s["quantity"] == "motor_voltage_V" else cfg.motor.max_current_A
        if np.all(within_limit(q, lim)):
            new.append(s)
    return PolicyComparison(run, e_opt, res.direct_battery_energy_J, new, res.battery_energy_J)


def policy_for_args(args, params: Parameters) -> Policy | None:
    """The policy ``cvtplan plan --policy`` evaluates: ``--policy-file F`` (checked against the
    parameters before any planning) or the default table; None without either option."""
    path = getattr(args, "policy_file", None)
    if path is not None:
        return Policy.load(path, params)
    if getattr(args, "policy", False):
        return Policy.build(params)
    return None

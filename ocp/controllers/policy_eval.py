"""The causal policy driven over a mission with the planner's physics, against the optimum.

:func:`simulate` runs the controller of :mod:`cvtplan.ocp.controllers.policy` as it would run on the robot.  By
default it acts at the mission's own samples (for :func:`compare_with_plan`, the planner's
knots: the samples, split so none is longer than ``--max-interval``); with
``control_period_s`` the intervals are split further so that none is longer than that
period (a 20 Hz controller: 0.05).  At the start t_k of each interval the controller

  1. measures the wheel speed V_k and the traction force demanded for the next interval,
     F_k = F_res(V_k; terrain) + m a_k + m g sin(theta_k)
     (:func:`cvtplan.models.powertrain.traction_force_N`, a_k the interval's acceleration: what the
     speed controller asks for now, nothing of the future);
  2. reads the table and clamps its value into the window of ratios that keep the motor
     voltage and current within their limits at that measurement,
     GR*_k = feasible_ratio(policy.ratio_at(V_k, F_k)) (:func:`feasible_ratio`, the chain of
     :mod:`cvtplan.models.powertrain`; next to the drivable boundary a bilinear value mixes a
     drivable node with one holding the ratio of least violation, and can land just outside);
  3. commands the slew GR_{k+1} = policy.slew(GR_k, GR*_k, h_k), which the CVT follows at
     the constant rate (GR_{k+1} - GR_k) / h_k over the interval (the planner's own control
     parameterisation: a piecewise-linear ratio, piecewise-constant rate, within the limit).

Without a ratio-rate limit (``cvt.max_ratio_rate_per_s = inf``) the CVT can follow any
ratio, so the controller also limits the ratio between its steps: at every instant the
applied ratio is the slew's ratio clamped into that instant's window, from the speed and
force demanded then (a voltage and current limiter; causal, it uses nothing of the future).
The slew alone lags one step behind: while the robot speeds up near its top speed, or
where the grade, terrain or acceleration changes at a sample, the ratio chosen for the
previous measurement is too high or too low for the present one.  So the unlimited-rate
policy keeps both limits wherever some ratio keeps them at that instant; where none does,
it applies the ratio of least violation (:meth:`PolicyRun.ratio_at` gives the ratio at any
time).  With a rate limit the controller cannot follow a window that moves faster than the
rate, and the slew's ratio is applied as it is: it then may break a limit, and the run
lists the spans.

The first ratio is the table's value at the first measurement.  The schedule is then
evaluated exactly as the planner evaluates its own (:func:`cvtplan.ocp.verification.evaluate.evaluate` on
Radau collocation points, degree 3): rotor inertia J d(omega_m)/dt including the ratio
rate, the voltage and current limits (to :data:`cvtplan.ocp.verification.evaluate.LIMIT_REL_TOL`), the Peukert
state-of-charge energy (eqs. 14-16).

On the planner's own knots the policy's schedule is a candidate of the planner's own
problem, on the same points and the same quadrature, so it can use no less energy than the
optimum (to the planner's tolerance) unless it breaks a limit; the difference is only the
causality and the table.  Where the limiter acts the ratio is no longer linear between the
knots, as the planner's is: riding a limit at every instant, it may then come out a little
below the optimum, which must keep the limit with one straight line per interval.  On a
finer control period the optimum is re-evaluated on the policy's points for the
comparison; it then carries the planner's discretisation error (about 1e-4: a fine-grid
policy may come out that little below it).

:func:`interpolation_check` is the table's accuracy test: the mission energy with the
interpolated ratio at every point (no rate limit, no inertia) against the pointwise
quasi-static bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.ocp.controllers.policy import Policy
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, PointData, point_data, terrain_arrays
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import evaluate, spans, within_limit
from cvtplan.parameters.params import Parameters

#: Log-spaced ratios over [ratio_min, ratio_max] on which :func:`feasible_ratio` looks for the
#: nearest feasible ratio before bisecting to the window's edge.
WINDOW_GRID_POINTS = 257
#: Bisection steps to a window's edge (in ln ratio: 2^-60 of a grid step).
WINDOW_BISECTIONS = 60


@dataclass(frozen=True)
class PolicyRun:
    """The causal policy on one mission: its schedule, energy and the limits it breaks."""

    mission: MissionData          # refined to the control period
    knot_time_s: np.ndarray       # (N+1,)
    knot_ratio: np.ndarray        # (N+1,) the ratio the CVT holds at each controller step
    target_ratio: np.ndarray      # (N,) the table's value at each step
    rate_per_s: np.ndarray        # (N,)
    evaluation: object            # ocp.verification.evaluate.Evaluation
    violations: list              # [{"start_s", "end_s", "limit", "peak", "max"}]
    control_period_s: float       # the longest controller step
    limiter: bool = False         # True without a rate limit: the ratio is clamped into each instant's window
    config: object = None         # the resolved CVT robot (models.design.Configuration)

    @property
    def battery_energy_J(self) -> float:
        return self.evaluation.battery_energy_J

    @property
    def feasible(self) -> bool:
        return bool(self.evaluation.feasible.all())

    @property
    def max_abs_rate_per_s(self) -> float:
        return float(np.max(np.abs(self.rate_per_s))) if self.rate_per_s.size else 0.0

    def ratio_at(self, time_s) -> np.ndarray:
        """The ratio the CVT holds at any time(s) of the mission: the slew's straight line
        between the controller's steps, clamped into that instant's window when the rate is
        unlimited (:attr:`limiter`).  A step's own time belongs to the interval it starts
        (its conditions: its acceleration, terrain and grade); the mission's end to the last.
        With rotor inertia the window is the one at the slew's rate (the evaluation clamps the
        points where the limiter acts once more, at the clamped ratio's own rate)."""
        t = np.asarray(time_s, float)
        md = self.mission
        k = np.clip(np.searchsorted(md.time_s, t, side="right") - 1, 0, md.time_s.size - 2)
        tau = np.clip((t - md.time_s[k]) / np.diff(md.time_s)[k], 0.0, 1.0)
        return _applied_ratio(self.config, md, self.knot_ratio, k, tau, self.limiter)


def _mission_data(mission) -> MissionData:
    return mission if isinstance(mission, MissionData) else MissionData.from_mission(mission)


def measured_force_N(cfg, md: MissionData) -> np.ndarray:
    """The force demand at the start of each interval: resistance at its first sample's speed
    and terrain, plus m a of the interval and the climbing force of its grade."""
    h = np.diff(md.time_s)
    a = np.diff(md.speed_m_s) / h
    ter = terrain_arrays(md.terrain[:-1])
    return np.asarray(PT.traction_force_N(cfg, ter, md.speed_m_s[:-1], a, md.grade_percent[:-1]), float)


def _strictly_within(cfg, v, f, a, r, u) -> np.ndarray:
    """Voltage and current within their limits, with no tolerance (models.powertrain)."""
    op = PT.operating_point_from_force(cfg, v, f, r, a, u)
    ok = np.asarray(op["motor_voltage_V"] <= cfg.motor.max_voltage_V)
    if np.isfinite(cfg.motor.max_current_A):
        ok = ok & np.asarray(op["motor_current_A"] <= cfg.motor.max_current_A)
    return np.broadcast_to(ok, np.broadcast(v, f, a, r, u).shape)


def feasible_ratio(cfg, speed_m_s, force_N, accel_m_s2, ratio, rate_per_s=0.0) -> tuple[np.ndarray, np.ndarray]:
    """``ratio`` clamped into the window of ratios that keep the limits at each instant.

    At each (speed, force demanded, acceleration) the window is the set of ratios in
    [ratio_min, ratio_max] at which the motor voltage and current are within
    ``max_voltage_V`` and ``max_current_A`` (:func:`cvtplan.models.powertrain.operating_point_from_force`;
    with rotor inertia, at the acceleration and the ratio rate ``rate_per_s`` given).  A ratio
    already within the limits (to :data:`cvtplan.ocp.verification.evaluate.LIMIT_REL_TOL`) is kept; any other
    becomes the window's ratio nearest to it (in ln ratio; the window's edge to
    :data:`WINDOW_BISECTIONS` bisections, on the inside).  Where the window is empty, the
    ratio of least limit violation (:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio_for_force`).

    Returns (ratio, window_exists), arrays of the broadcast shape.
    """
    v, f, a, r, u = (np.array(x, float) for x in np.broadcast_arrays(speed_m_s, force_N, accel_m_s2, ratio,
                                                                     rate_per_s))
    shape = v.shape
    v, f, a, r, u = v.ravel(), f.ravel(), a.ravel(), r.ravel(), u.ravel()
    rmin, rmax = cfg.ratio_bounds
    r = np.clip(r, rmin, rmax)
    out = r.copy()
    exists = np.ones(r.size, bool)
    op = PT.operating_point_from_force(cfg, v, f, r, a, u)
    ok = within_limit(op["motor_voltage_V"], cfg.motor.max_voltage_V)
    if np.isfinite(cfg.motor.max_current_A):
        ok &= within_limit(op["motor_current_A"], cfg.motor.max_current_A)
    bad = np.flatnonzero(~np.broadcast_to(ok, r.shape))
    if bad.size == 0:
        return out.reshape(shape), exists.reshape(shape)
    vb, fb, ab, rb, ub = v[bad], f[bad], a[bad], r[bad], u[bad]
    r_opt, has = QS.optimal_ratio_for_force(cfg, vb, fb, ab)   # feasible where ``has``, else least violation
    if cfg.motor.rotor_inertia_kg_m2 > 0:  # QS's optimum is at rate 0: is it within the limits at this rate?
        has = has & _strictly_within(cfg, vb, fb, ab, r_opt, ub)
    # candidates in ln ratio: a grid over the range, and the optimum where it is within the limits
    grid = np.linspace(np.log(rmin), np.log(rmax), WINDOW_GRID_POINTS)
    if rmin <= 1.0 <= rmax:
        grid = np.union1d(grid, [0.0])
    cand = np.concatenate([np.broadcast_to(grid, (bad.size, grid.size)), np.log(r_opt)[:, None]], axis=1)
    feas = _strictly_within(cfg, vb[:, None], fb[:, None], ab[:, None], np.exp(cand), ub[:, None]).copy()
    feas[:, -1] = has
    found = feas.any(axis=1)
    exists[bad] = found
    out[bad] = r_opt                              # where no ratio is found: the least violation
    idx = np.flatnonzero(found)
    if idx.size:
        cand, feas, x = cand[idx], feas[idx], np.log(rb[idx])
        vb, fb, ab, ub = vb[idx], fb[idx], ab[idx], ub[idx]
        dist = np.where(feas, np.abs(cand - x[:, None]), np.inf)
        near = cand[np.arange(idx.size), np.argmin(dist, axis=1)]   # the nearest feasible candidate
        # between it and x: the next candidate toward x (infeasible, or it would be nearer) or x itself
        right = np.min(np.where(cand > near[:, None], cand, np.inf), axis=1)
        left = np.max(np.where(cand < near[:, None], cand, -np.inf), axis=1)
        lo, hi = near, np.where(x > near, np.minimum(right, x), np.maximum(left, x))
        for _ in range(WINDOW_BISECTIONS):      # lo feasible, hi not: to the edge between them
            mid = 0.5 * (lo + hi)
            m_ok = _strictly_within(cfg, vb, fb, ab, np.exp(mid), ub)
            lo, hi = np.where(m_ok, mid, lo), np.where(m_ok, hi, mid)
        out[bad[idx]] = np.clip(np.exp(lo), rmin, rmax)
    return out.reshape(shape), exists.reshape(shape)


def _conditions(cfg, md: MissionData, k: np.ndarray, tau: np.ndarray):
    """Speed, acceleration and force demanded at t_k + tau h_k, interval ``k``'s terrain and grade."""
    h = np.diff(md.time_s)[k]
    dv = np.diff(md.speed_m_s)[k]
    v = md.speed_m_s[k] + tau * dv
    a = dv / h
    ter = terrain_arrays([md.terrain[i] for i in np.ravel(k)])
    ter = type(ter)(ter.k_m_s2.reshape(np.shape(k)), ter.b_m2_s3.reshape(np.shape(k)))
    f = PT.traction_force_N(cfg, ter, v, a, md.grade_percent[k])
    return v, a, np.broadcast_to(np.asarray(f, float), np.shape(v))


def _applied_ratio(cfg, md: MissionData, knots: np.ndarray, k: np.ndarray, tau: np.ndarray, limiter: bool):
    """The slew's straight line at t_k + tau h_k, clamped into the instant's window with ``limiter``."""
    k, tau = np.broadcast_arrays(np.asarray(k, int), np.asarray(tau, float))
    r = knots[k] + tau * (knots[k + 1] - knots[k])
    if not limiter:
        return r
    v, a, f = _conditions(cfg, md, k, tau)
    return feasible_ratio(cfg, v, f, a, r, (knots[k + 1] - knots[k]) / np.diff(md.time_s)[k])[0]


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
    force = measured_force_N(cfg, md)
    # the table's value, clamped into the window that keeps the limits at the measurement
    target = feasible_ratio(cfg, md.speed_m_s[:-1], force, np.diff(md.speed_m_s) / h,
                            policy.ratio_at(md.speed_m_s[:-1], force))[0]
    stepper = policy if rate_limit else Policy(policy.speeds_m_s, policy.forces_N, policy.ratio, policy.drivable,
                                                policy.ratio_min, policy.ratio_max, np.inf,
                                                policy.parameters_sha256, policy.parameters)
    knots = np.empty(md.time_s.size)
    knots[0] = target[0]
    for k in range(h.size):   # causal: each step sees only its own measurement
        knots[k + 1] = stepper.slew(knots[k], target[k], h[k], time_constant_s)
    rate = np.diff(knots) / h
    limiter = not np.isfinite(stepper.max_ratio_rate_per_s)
    scheme = collocation_scheme("radau", 3)
    pts = point_data(cfg, md, scheme.tau)
    ratio_pts, rate_pts = _applied_on_points(cfg, md, pts, knots, rate, scheme.tau, limiter)
    ev = evaluate(cfg, scheme, pts, ratio_pts, rate_pts, inertia=True, initial_ratio=float(knots[0]))
    ev = _dense_energies(cfg, md, knots, rate, limiter, ev)
    period = float(np.max(h)) if control_period_s is None else float(control_period_s)
    return PolicyRun(md, md.time_s, knots, target, rate, ev, _violations(cfg, pts, ev), period, limiter, cfg)


def _dense_energies(cfg, md: MissionData, knots, rate, limiter: bool, ev):
    """``ev`` with the energies of the applied schedule integrated as plan integrates its
    schedules (:mod:`cvtplan.ocp.verification.verify`'s Gauss-Legendre panels, cut at the speed kinks and
    where the ratio crosses 1), so that the policy and the optimum are judged by one
    evaluation.  With the limiter the ratio is clamped into each panel point's window at the
    slew's rate (the inertia correction of the rate where the clamp acts, made on the
    collocation points, is left out: a second-order effect on the energy)."""
    import dataclasses

    from cvtplan.models import battery as BAT
    from cvtplan.ocp.formulation.problem import motion_at
    from cvtplan.ocp.verification.verify import CHUNK_INTERVALS, dense_taus

    tau_all, wt_all = dense_taus(md, cfg, knots)
    n = md.time_s.size - 1
    soc, el, track = np.zeros(n), np.zeros(n), np.zeros(n)
    for s in range(0, n, CHUNK_INTERVALS):
        cols = np.arange(s, min(s + CHUNK_INTERVALS, n))
        tau, wt = tau_all[:, cols], wt_all[:, cols]
        pts = motion_at(cfg, md, tau, cols)
        ratio = knots[None, cols] + tau * (knots[cols + 1] - knots[cols])[None, :]
        r = np.broadcast_to(rate[None, cols], tau.shape)
        if limiter:
            ratio = feasible_ratio(cfg, pts.speed_m_s, pts.traction_force_N, pts.accel_m_s2, ratio, r)[0]
        op = PT.operating_point_from_force(cfg, pts.speed_m_s, pts.traction_force_N, ratio, pts.accel_m_s2, r)
        p = np.broadcast_to(np.asarray(op["battery_power_W"], float), tau.shape)
        hk = pts.interval_s
        soc[cols] = np.sum(wt * BAT.soc_rate_W(p, cfg.battery.rated_power_W, cfg.battery.peukert_exponent),
                           axis=0) * hk
        el[cols] = np.sum(wt * p, axis=0) * hk
        track[cols] = np.sum(wt * np.fmax(np.broadcast_to(op["traction_power_W"], tau.shape), 0.0), axis=0) * hk
    return dataclasses.replace(ev, battery_energy_J=float(np.sum(soc)), electrical_energy_J=float(np.sum(el)),
                               track_energy_J=float(np.sum(track)), interval_battery_J=soc, interval_electrical_J=el)


def _applied_on_points(cfg, md: MissionData, pts: PointData, knots, rate, tau, limiter: bool):
    """The applied ratio and its rate on the collocation points (shape (d, N)).

    The slew's straight line and its constant rate; with the limiter, the ratio clamped into
    each point's window.  Where the clamp acts on a robot with rotor inertia, the rate is the
    clamped ratio's (a central difference in time, one-sided at the interval's end), and the
    ratio is clamped once more at that rate, whose inertia torque moves the window a little."""
    ramp = knots[None, :-1] + tau[:, None] * np.diff(knots)[None, :]
    rate_pts = np.broadcast_to(rate[None, :], ramp.shape).copy()
    if not limiter:
        return ramp, rate_pts
    ratio = feasible_ratio(cfg, pts.speed_m_s, pts.traction_force_N, pts.accel_m_s2, ramp, rate_pts)[0]
    moved = np.argwhere(ratio != ramp)
    if moved.size and cfg.motor.rotor_inertia_kg_m2 > 0:
        j, k = moved[:, 0], moved[:, 1]
        d = 1e-6
        t_hi, t_lo = np.minimum(tau[j] + d, 1.0), tau[j] - d
        r_hi = _applied_ratio(cfg, md, knots, k, t_hi, True)
        r_lo = _applied_ratio(cfg, md, knots, k, t_lo, True)
        rate_pts[j, k] = (r_hi - r_lo) / ((t_hi - t_lo) * np.diff(md.time_s)[k])
        ratio[j, k] = feasible_ratio(cfg, pts.speed_m_s[j, k], pts.traction_force_N[j, k], pts.accel_m_s2[j, k],
                                     ratio[j, k], rate_pts[j, k])[0]
    return ratio, rate_pts


def interpolation_check(policy: Policy, mission, params: Parameters, max_interval_s: float = 2.0) -> dict:
    """The table's interpolation error on a mission: energy with the interpolated ratio at
    every collocation point (Radau degree 3 on the planner's default grid; no rate limit, no
    rotor inertia) against the pointwise quasi-static optimum there (the bound).

    The interpolated ratio is applied as the controller applies it, clamped into the window
    that keeps the limits (:func:`feasible_ratio`); ``clamped_points`` counts the points
    where the interpolation fell outside it (next to the drivable boundary)."""
    policy.check_parameters(params)
    cfg = resolve(params)["cvt"]
    md = _mission_data(mission).refined(1, max_interval_s)
    scheme = collocation_scheme("radau", 3)
    pts = point_data(cfg, md, scheme.tau)
    shape = pts.speed_m_s.shape
    b, _ = QS.optimal_ratio_for_force(cfg, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(), 0.0)
    ev_b = evaluate(cfg, scheme, pts, b.reshape(shape), 0.0, inertia=False)
    table = policy.ratio_at(pts.speed_m_s, pts.traction_force_N)
    applied = feasible_ratio(cfg, pts.speed_m_s, pts.traction_force_N, 0.0, table)[0]
    ev_p = evaluate(cfg, scheme, pts, applied, 0.0, inertia=False)
    e_b, e_p = ev_b.battery_energy_J, ev_p.battery_energy_J
    return {"bound_J": e_b, "policy_J": e_p,
            "relative_change": (e_p - e_b) / e_b if e_b > 0 else 0.0,
            "policy_feasible": bool(ev_p.feasible.all()), "bound_feasible": bool(ev_b.feasible.all()),
            "clamped_points": int(np.sum(applied != table))}


def span_text(start_s: float, end_s: float) -> str:
    """``t = A-B s`` for a span, with as many digits as it takes (4 at least) for its two ends
    to differ; ``t = A s`` for a span of one instant."""
    a, b = float(start_s), float(end_s)
    if a == b:
        return f"t = {a:.4g} s"
    for digits in range(4, 18):
        sa, sb = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if sa != sb:
            break
    return f"t = {sa} to {sb} s" if a < 0 or b < 0 else f"t = {sa}-{sb} s"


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
            shown = "; ".join(f"{span_text(s['start_s'], s['end_s'])} {s['quantity']} {s['peak']:.4g} > "
                              f"{s['limit']}" for s in self.new_violations[:5])
            more = f"; and {len(self.new_violations) - 5} more" if len(self.new_violations) > 5 else ""
            lines.append(f"Policy breaks a limit the optimal schedule respects: {shown}{more}")
        return "\n".join(lines)


def compare_with_plan(policy: Policy, res, control_period_s: float | None = None) -> PolicyComparison:
    """:func:`simulate` on the plan's mission, beside the plan (an :class:`cvtplan.ocp.outputs.result.PlanResult`).

    By default the controller acts at the plan's knots and the optimum's energy is the plan's.
    With ``control_period_s`` the optimum's energy is its schedule (piecewise linear between
    its knots) re-evaluated on the policy's finer points.  Direct drive's is the plan's (None
    when it cannot drive the whole mission)."""
    run = simulate(policy, res.mission, res.params, control_period_s)
    new = []
    cfg = res.configs["cvt"]
    e_opt = res.battery_energy_J
    if control_period_s is not None:
        # the optimum's schedule (linear between its knots, so also between the finer knots)
        # integrated as plan's is, on the policy's mesh (:mod:`cvtplan.ocp.verification.verify`)
        from cvtplan.ocp.verification.verify import verify
        md = run.mission
        e_opt = verify(cfg, md, res.ratio_at(md.time_s), np.zeros(md.time_s.size - 1)).energy_J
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

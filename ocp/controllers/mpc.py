"""Receding-horizon (model-predictive) ratio control with a known speed preview.

A controller on the robot knows the commanded speed only ``horizon_s`` seconds ahead.
:class:`RecedingHorizon` runs the planner's own problem (:mod:`cvtplan.ocp.formulation.problem`, the
condensed collocation of :mod:`cvtplan.ocp.formulation.transcription`) with the planner's own solver as a
controller would:

1. **Grid.**  The mission is resampled on the uniform grid ``k dt_s``
   (:meth:`missions.Mission.resampled`: speed linear, terrain and grade held; a tail
   shorter than ``dt_s`` is dropped).  Steps and horizons are whole numbers of grid
   intervals (``step_s`` and ``horizon_s`` must be multiples of ``dt_s``).  The reference
   optimum (:meth:`RecedingHorizon.optimum`) is :func:`cvtplan.ocp.plan.plan` on this same
   grid (no mesh refinement: ``tol=None``), with plan's default solver and tolerance, so
   the two are compared on one mission.
2. **One NLP.**  The horizon's NLP (``horizon_s / dt_s`` intervals, at most the mission's)
   is built once (:func:`cvtplan.ocp.formulation.transcription.cached_nlp`); every step re-solves it
   with new parameters (the window's speeds, accelerations, forces, interval lengths) and
   bounds (the measured ratio fixed through lbx = ubx on the first knot).
3. **End of the mission.**  Past the mission's end the preview is padded with standstill
   (speed 0, motors off, ``dt_s`` intervals).  Standstill costs no energy at any ratio and
   the padded knots are free, so the padding's optimum is the last ratio held (no rate, no
   regularisation): the same problem as a horizon shrinking to the mission's end, with
   the same free final ratio as the full-mission plan, and the NLP keeps its size.
4. **Objective.**  The window's energy plus the planner's rate regularisation with the
   same weight per second as the full plan.  The transcription's objective is
   E / E_s + w sum h u^2 / T (E_s the energy scale, T the window's duration); with
   E_s = P T, P the quasi-static bound's mean power over the whole mission, the weight
   per second w E_s / T = w P is the plan's (which has E_s = P T_mission), and a window of
   the whole mission has plan's very scale.
5. **Solver and start.**  Each step is solved by :func:`cvtplan.ocp.solvers.solve.solve` with
   plan's default (``nlp_solver="auto"``: the banded interior-point method, IPOPT from
   the same start if it does not converge) to plan's tolerance (:data:`STEP_TOL`).  The
   first step starts from the planner's own initial guess (the quasi-static ratio made
   rate-feasible, and its currents; held over the padding); each later step from the
   previous solution shifted by one step, a primal-dual warm start
   (:class:`cvtplan.ocp.solvers.interior.WarmStart`): the shifted point, its newly
   previewed tail continued from the last knot (rate-feasible toward the quasi-static
   target, held at standstill, its currents from the powertrain model), and the previous
   multipliers shifted (the last three intervals' kept at the end, the one before them
   repeated on the new intervals: :func:`_shift_hold`); the interior
   method keeps its barrier near the start's complementarity instead of restarting it at
   0.1.  ``warm_duals=False``: the shifted primal point alone (bound duals at 1, the
   barrier from its cold start); ``warm_start=False``: every window from the planner's
   guess (the benchmark's cold reference).  ``MpcOptions(solver=SolverOptions(nlp_solver=
   "ipopt"))`` solves the steps with IPOPT warm-started from the same primal-dual point,
   a different solver from plan's, which stops elsewhere on a flat optimum: a
   whole-mission horizon of tests/test_mpc.py's 300-s mission ends 1.2e-6 above plan's
   energy with it (7.3e-4 with this module's earlier defaults: IPOPT warm-started to
   tolerance 1e-6, from a slightly different guess; the interior method from that guess
   ends within 1e-14 of plan).
6. **Apply.**  The first ``step_s`` of the window's schedule is applied; the ratio it
   ends at is the next step's measured ratio (the model is the plant: no disturbance).

Why a horizon over the whole mission is plan: its first window is plan's NLP (same
points, scale, weight, initial ratio, free final ratio), from plan's start, by plan's
solver to plan's tolerance: the same solve.  Each later window is the rest of the mission
from the ratio reached, padded with standstill that costs nothing (3); by the principle
of optimality its optimum is the rest of the first solution, so the applied schedule is
plan's (tested within 1e-6 of plan's energy, several steps per mission).  A shorter
horizon solves a truncated problem and does not do better than plan's optimum except
through the regularisation (the objective holds w sum h u^2, the energy comparison does
not), the solver's tolerance, or another local optimum (the NLP is not convex): measured
at most 1e-8 below plan's energy on the 300-s mission (tests hold it to 1e-6).

The applied schedule (knots of every step's first ``step_s``) is re-evaluated with the
planner's exact physics (:func:`cvtplan.ocp.verification.evaluate.evaluate`, exact Peukert law, as plan
evaluates its own), and its limits checked: voltage and current (to
:data:`cvtplan.ocp.verification.evaluate.LIMIT_REL_TOL`) and the rate limit.  The time of every step
(parameters, bounds, warm start and solve) is recorded.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.messages.shown import distinct, short
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, PointData, RatioProblem
from cvtplan.ocp.formulation.transcription import RATE_REGULARISATION, Transcription, build_nlp, cached_nlp, transcribe
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.outputs.result import PlanResult
from cvtplan.ocp.plan import initial_ratio, plan, rate_feasible
from cvtplan.ocp.solvers.solve import RETRYABLE, SolverFailure, describe_status, solve
from cvtplan.ocp.verification.evaluate import Evaluation, evaluate
from cvtplan.parameters.params import Parameters
from cvtplan.runtime.progress import Progress

_POINT_FIELDS = ("time_s", "speed_m_s", "accel_m_s2", "traction_force_N", "moving")

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cvtplan.missions import Mission

#: Default sample grid of the controller (s).
DEFAULT_DT_S = 0.5
#: Most intervals in one horizon (the NLP is re-solved every step).
MAX_HORIZON_INTERVALS = 20_000
#: Solver tolerance of each step: the planner's (``SolverOptions().tol``), so that a horizon
#: over the whole mission is the planner's solve.  At 1e-6 the interior-point method took
#: as many iterations on the 10-s horizon of tests/test_mpc.py's 300-s mission (median 14,
#: 95th percentile 21) and a whole-mission step stopped 1.5e-6 above plan's energy.
STEP_TOL = 1e-8
#: Relative slack of "a multiple of dt" (floating-point input such as 0.3 / 0.1).
_MULTIPLE_TOL = 1e-9


@dataclass(frozen=True)
class MpcOptions:
    """How the receding horizon is transcribed and solved (see the module docstring)."""

    dt_s: float = DEFAULT_DT_S
    scheme: str = "radau"
    degree: int = 3
    rate_regularisation: float = RATE_REGULARISATION
    #: The planner's solver (``nlp_solver="auto"``: the interior-point method, IPOPT if it
    #: does not converge), from the primal warm start (module docstring, 5).
    solver: SolverOptions = field(default_factory=lambda: SolverOptions(tol=STEP_TOL))
    #: Each step starts from the previous step's solution shifted by one step; False: from
    #: the planner's initial guess on the window (a cold start, the benchmark's reference).
    warm_start: bool = True
    #: With ``warm_start``: the previous multipliers too (a primal-dual warm start:
    #: the interior method's :class:`cvtplan.ocp.solvers.interior.WarmStart`, IPOPT's
    #: ``warm_start_init_point``); False: the shifted primal point alone.
    warm_duals: bool = True
    #: False: build a new NLP and IPOPT solver every step (the benchmark's reference).
    reuse_nlp: bool = True
    #: Progress lines go to this callback (:mod:`cvtplan.runtime.progress`); None: none.
    progress: Progress | None = None

    @property
    def ipopt_warm_start(self) -> bool:
        """Each step is IPOPT's primal-dual warm start (``nlp_solver="ipopt"``, ``warm_duals``)."""
        return self.solver.nlp_solver == "ipopt" and self.warm_duals and self.warm_start


def _multiple(value: float, dt: float) -> int | None:
    """value / dt when it is a whole number (to _MULTIPLE_TOL), else None."""
    k = round(value / dt)
    return k if k >= 1 and abs(value - k * dt) <= _MULTIPLE_TOL * max(value, dt) else None


def _seconds(v) -> str:
    """An option's value as given, short (``0``, ``1e+300``), never hundreds of digits."""
    return short(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else repr(v)


def check_horizon(horizon_s: float, step_s: float, dt_s: float,
                  horizon_option: str = "--horizon-s") -> tuple[int, int]:
    """(horizon, step) in grid intervals; InputError naming the value and what is allowed.

    ``horizon_option`` names the horizon in the messages: ``--horizon-s`` (mpc) or
    ``--horizons`` (preview)."""
    from cvtplan.missions.mission import MIN_TIME_STEP_S

    for name, v in (("--dt", dt_s), ("--step-s", step_s), (horizon_option, horizon_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} {_seconds(v)}: must be a finite number of seconds > 0")
    if dt_s < MIN_TIME_STEP_S:
        raise InputError(f"--dt {_seconds(dt_s)}: must be at least {MIN_TIME_STEP_S:g} s (the shortest time "
                         "step of a mission)")
    if horizon_s < step_s:
        h, s = distinct(horizon_s, step_s, 6)
        raise InputError(f"{horizon_option} {h}: must be at least the step (--step-s {s} s): "
                         "the applied part of a plan must lie inside its preview")
    if horizon_s / dt_s > MAX_HORIZON_INTERVALS * (1 + _MULTIPLE_TOL):
        raise InputError(f"{horizon_option} {_seconds(horizon_s)}: {horizon_s / dt_s:.4g} intervals of "
                         f"{_seconds(dt_s)} s; at most {MAX_HORIZON_INTERVALS} per horizon (raise --dt or "
                         "shorten the horizon)")
    m = _multiple(step_s, dt_s)
    if m is None:
        raise InputError(f"--step-s {_seconds(step_s)}: must be a whole multiple of the sample grid "
                         f"--dt {_seconds(dt_s)} s")
    nh = _multiple(horizon_s, dt_s)
    if nh is None:
        raise InputError(f"{horizon_option} {_seconds(horizon_s)}: must be a whole multiple of the sample grid "
                         f"--dt {_seconds(dt_s)} s")
    return nh, m


@dataclass(frozen=True)
class MpcResult:
    """The applied schedule, its exact energy and limits, the optimum and the step times."""

    mission: MissionData            # the mission on the controller's grid
    params: Parameters
    horizon_s: float
    step_s: float
    dt_s: float
    knot_ratio: np.ndarray          # applied ratio at the grid knots (N+1)
    knot_rate_per_s: np.ndarray     # applied rate per interval (N)
    cvt: Evaluation                 # the applied schedule, exact physics
    optimum: PlanResult             # the planner's full-mission optimum on the same grid
    step_solve_s: np.ndarray        # wall time of every step (parameters + warm start + IPOPT)
    step_iterations: np.ndarray
    horizon_intervals: int
    #: steps the interior-point method did not converge on and IPOPT solved (module docstring, 5)
    fallback_steps: int = 0

    @property
    def battery_energy_J(self) -> float:
        """The applied schedule's energy as plan reports its optimum's: the dense check's
        integral (:mod:`cvtplan.ocp.verification.verify`), so the two compare like for like."""
        return self.dense_check.energy_J

    @property
    def rate_ok(self) -> bool:
        r = self.optimum.configs["cvt"].cvt.max_ratio_rate_per_s
        return bool(np.all(np.abs(self.knot_rate_per_s) <= r * (1 + 1e-6) + 1e-12))

    @functools.cached_property
    def dense_check(self):
        """The applied schedule checked between the collocation points
        (:func:`cvtplan.ocp.verification.verify.verify`, as plan's are)."""
        from cvtplan.ocp.verification.verify import verify
        return verify(self.optimum.configs["cvt"], self.mission, self.knot_ratio, self.cvt.interval_battery_J)

    @property
    def feasible(self) -> bool:
        """Within the voltage, current and rate limits everywhere: at the collocation points
        and on the dense check between them."""
        return bool(self.cvt.feasible.all()) and self.rate_ok and self.dense_check.feasible

    @property
    def excess_percent(self) -> float:
        """Energy above the optimum, in % of the optimum."""
        e = self.optimum.battery_energy_J
        return 100.0 * (self.battery_energy_J - e) / e if e > 0 else 0.0

    def solve_time_stats(self) -> dict:
        t = self.step_solve_s
        return {"median": float(np.median(t)), "p95": float(np.percentile(t, 95)), "max": float(np.max(t)),
                "steps": int(t.size)}

    def to_dict(self) -> dict:
        """mpc.json (docs/mpc.md)."""
        d = self.optimum.direct
        return {
            "parameters": self.params.to_dict(),
            "mission": {"name": self.mission.name, "duration_s": self.mission.duration_s,
                        "distance_m": self.mission.distance_m, "grid_dt_s": self.dt_s},
            "horizon_s": self.horizon_s, "step_s": self.step_s,
            "cvt": {"battery_energy_J": self.battery_energy_J, "feasible": self.feasible,
                    "excess_over_optimum_percent": self.excess_percent},
            "optimal_battery_energy_J": self.optimum.battery_energy_J,
            "direct": {"battery_energy_J": d.evaluation.battery_energy_J if d.feasible else None},
            "step_solve_s": {**self.solve_time_stats(), "step_period_s": self.step_s,
                             "median_fraction_of_step": float(np.median(self.step_solve_s)) / self.step_s},
            "ipopt_fallback_steps": self.fallback_steps,
        }

    def to_csv(self) -> str:
        opt = self.optimum.knot_ratio
        lines = ["time_s,speed_m_s,mpc_ratio,optimal_ratio"]
        for t, v, r, o in zip(self.mission.time_s, self.mission.speed_m_s, self.knot_ratio, opt, strict=True):
            lines.append(f"{t:.6g},{v:.6g},{r:.9g},{o:.9g}")
        return "\n".join(lines) + "\n"

    def plot(self) -> Figure:
        from matplotlib.figure import Figure
        fig = Figure(figsize=(8, 4))
        ax = fig.add_subplot(111)
        t = self.mission.time_s
        ax.plot(t, self.optimum.knot_ratio, lw=1.2, label="optimal (whole mission known)")
        ax.plot(t, self.knot_ratio, lw=1.0, ls="--", label=f"MPC, {self.horizon_s:g} s preview")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("CVT ratio")
        ax.set_title(f"{self.mission.name}: MPC {self.battery_energy_J:,.0f} J, optimum "
                     f"{self.optimum.battery_energy_J:,.0f} J")
        ax.legend()
        return fig


def _shift(a: np.ndarray, m: int, tail: np.ndarray) -> np.ndarray:
    """Columns of ``a`` moved left by ``m``, the last ``m`` taken from ``tail``."""
    return np.concatenate([a[:, m:], tail], axis=1)


def _plan_guess(cvt, scheme, problem: RatioProblem, md: MissionData, pts: PointData,
                x_start: float | None) -> tuple[dict, np.ndarray]:
    """The planner's initial guess on the mission (:func:`cvtplan.ocp.plan.plan`, its step 5, on
    the same points): the quasi-static ratio (the grid's best point when the rotor has
    inertia, as there), made rate-feasible from ``x_start``, and the currents it draws.  A
    horizon over the whole mission then starts where the planner starts.  Also returns the
    quasi-static target at the knots."""
    from cvtplan.ocp.verification import quasi_static as QS
    shape = pts.speed_m_s.shape
    qs, _ = QS.optimal_ratio_for_force(cvt, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(),
                                       pts.accel_m_s2.ravel(), refine=cvt.motor.rotor_inertia_kg_m2 == 0.0)
    target = np.interp(md.time_s, np.asarray(pts.time_s).T.ravel(), qs.reshape(shape).T.ravel())
    rmin, rmax = cvt.ratio_bounds
    knots = rate_feasible(md.time_s, target, cvt.cvt.max_ratio_rate_per_s, rmin, rmax, start=x_start)
    xc = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    ev = evaluate(cvt, scheme, pts, xc, (np.diff(knots) / pts.interval_s)[None, :], initial_ratio=float(knots[0]))
    return {"ratio": knots[None, :], "log_ratio_magnitude": np.abs(np.log(xc)),
            "current_scaled": ev.quantities["motor_current_A"] / problem.current_scale_A}, target


def _tail_guess(cvt, scheme, problem: RatioProblem, ext: dict, ext_h: np.ndarray, knot_t: np.ndarray,
                target: np.ndarray, k: int, m: int, last_ratio: float) -> dict:
    """The guess on intervals k .. k+m-1 of the padded mission, continuing a schedule that
    ends at ``last_ratio`` on knot k: the knots rate-feasible from there toward the quasi-static
    target (:func:`cvtplan.ocp.plan.rate_feasible`, as the planner's guess), and the currents
    they draw at those points (:func:`cvtplan.models.powertrain.operating_point_from_force`),
    so that the warm start's new tail satisfies its own rows as the shifted part does."""
    from cvtplan.models import powertrain as PT
    rmin, rmax = cvt.ratio_bounds
    sl = slice(k, k + m)
    if not np.any(ext["moving"][:, sl]):
        knots = np.full(m + 1, last_ratio)       # standstill: the ratio held (the padding's optimum)
    else:
        knots = rate_feasible(knot_t[k:k + m + 1], target[k:k + m + 1], cvt.cvt.max_ratio_rate_per_s, rmin, rmax,
                              start=last_ratio)
    rate = np.diff(knots) / ext_h[k:k + m]
    xc = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    op = PT.operating_point_from_force(cvt, ext["speed_m_s"][:, sl], ext["traction_force_N"][:, sl], xc,
                                       ext["accel_m_s2"][:, sl], rate[None, :])
    current = np.broadcast_to(np.asarray(op["motor_current_A"], float), xc.shape)
    return {"ratio": knots[None, 1:], "log_ratio_magnitude": np.abs(np.log(xc)),
            "current_scaled": current / problem.current_scale_A}


#: Intervals at the end of a window whose multipliers are kept at the end when the window
#: moves (:func:`_shift_hold`).  Measured on tests/test_mpc.py's missions (10-s horizon, 0.5-s
#: step) among 1, 2, 3, 5 and 10: median / 90th percentile of a step's iterations on the
#: 300-s mission's 1.8-m/s cruise 16 / 17, 11 / 13, 6 / 9, 6 / 10, 6 / 11; on its first
#: 120 s 7 / 17, 10 / 13, 6 / 10, 6 / 10, 7 / 11; eod-paper's first 120 s 1 / 7 throughout.
END_LAYER_INTERVALS = 3


def _shift_hold(a: np.ndarray, m: int, layer: int = END_LAYER_INTERVALS) -> np.ndarray:
    """The multipliers of a receding horizon shifted by ``m`` intervals: the columns moved
    left by ``m``, except the last ``layer`` ones, which stay at the end; the new intervals
    before them repeat the column before the layer.  The multipliers of the last few
    intervals carry the end of the horizon (the free final ratio: a boundary layer of the
    optimum), so they stay where the end is instead of moving inward with the rest; the
    intervals before the layer are the same rows and bounds one step further on.  Without
    the layer (the last column shifted inward and repeated) a step of the 300-s mission's
    cruise takes as many iterations as from the planner's guess (docs/mpc.md)."""
    n = a.shape[1]
    if n <= m + layer:
        return np.concatenate([a[:, m:], np.repeat(a[:, -1:], m, axis=1)], axis=1)
    return np.concatenate([a[:, m:n - layer], np.repeat(a[:, n - layer - 1:n - layer], m, axis=1), a[:, n - layer:]],
                          axis=1)


def _padded(guess: dict, intervals: int) -> dict:
    """``guess`` continued over ``intervals`` standstill intervals: the last ratio held (no
    rate, no energy: the padding's optimum), no current."""
    last = guess["ratio"][:, -1:]
    d = guess["current_scaled"].shape[0]
    return {"ratio": np.concatenate([guess["ratio"], np.repeat(last, intervals, axis=1)], axis=1),
            "log_ratio_magnitude": np.concatenate([guess["log_ratio_magnitude"],
                                                   np.repeat(np.abs(np.log(last)), d, axis=0).repeat(intervals, 1)],
                                                  axis=1),
            "current_scaled": np.concatenate([guess["current_scaled"], np.zeros((d, intervals))], axis=1)}


def controller_mission(mission: Mission | MissionData, dt_s: float) -> MissionData:
    """The mission on the controller's grid ``k dt_s`` (module docstring, 1)."""
    if isinstance(mission, MissionData):
        from cvtplan.missions import Mission as _Mission
        channels = {} if mission.yaw_rate_rad_s is None else {"yaw_rate_rad_s": mission.yaw_rate_rad_s}
        mission = _Mission(mission.name, mission.time_s, mission.speed_m_s,
                           [getattr(t, "name", t) for t in mission.terrain], mission.grade_percent,
                           channels=channels)
    if mission.duration_s < dt_s:
        dt, duration = distinct(dt_s, mission.duration_s, 6)
        raise InputError(f"--dt {dt}: longer than the mission ({duration} s)")
    return MissionData.from_mission(mission.resampled(dt_s, option="--dt"))


class RecedingHorizon:
    """Receding-horizon control of the CVT ratio (module docstring).

    ``RecedingHorizon(params, horizon_s, step_s, options).run(mission) -> MpcResult``.
    """

    def __init__(self, params: Parameters, horizon_s: float, step_s: float, options: MpcOptions = MpcOptions()):
        self.params = params
        self.horizon_s, self.step_s = float(horizon_s), float(step_s)
        self.options = options
        self.horizon_intervals, self.step_intervals = check_horizon(horizon_s, step_s, options.dt_s)

    def _log(self, msg: str) -> None:
        if self.options.progress:
            self.options.progress(msg)

    def optimum(self, md: MissionData) -> PlanResult:
        """The planner's full-mission optimum on the controller's grid (no further splitting, no
        mesh refinement: ``tol=None``; its dense check is still made), solved by the planner's
        default solver and tolerance, whatever the steps use."""
        o = self.options
        solver = SolverOptions(max_iter=o.solver.max_iter)
        return plan(md, self.params, PlanOptions(scheme=o.scheme, degree=o.degree, max_interval_s=np.inf,
                                                 rate_regularisation=o.rate_regularisation, solver=solver,
                                                 tol=None))   # the controller's grid, not refined

    def run(self, mission: Mission | MissionData, optimum: PlanResult | None = None) -> MpcResult:
        o = self.options
        md = controller_mission(mission, o.dt_s).resolved(self.params)
        self._log(f"cvtplan mpc: mission {md.name!r} on a {o.dt_s:g} s grid: {md.duration_s:g} s, "
                  f"{md.time_s.size - 1} intervals; planning the full-mission optimum")
        ref = optimum if optimum is not None else self.optimum(md)
        cvt = ref.configs["cvt"]
        scheme = collocation_scheme(o.scheme, o.degree)
        problem = RatioProblem(cvt)
        pts: PointData = ref.points
        n = pts.interval_s.size
        nh = min(self.horizon_intervals, n)
        m = self.step_intervals
        d = scheme.degree

        # mission data padded past the end with standstill (module docstring, 3)
        pad = np.zeros((d, nh))
        ext = {name: np.concatenate([getattr(pts, name), pad], axis=1) for name in _POINT_FIELDS}
        # and at the interval ends that are not points (their limit rows, ocp.formulation.transcription)
        ext_end = {name: np.concatenate([getattr(pts.ends, name), np.zeros((pts.ends.time_s.shape[0], nh))], axis=1)
                   for name in _POINT_FIELDS}
        ext_h = np.concatenate([pts.interval_s, np.full(nh, o.dt_s)])
        knot_v = np.concatenate([md.speed_m_s, np.zeros(nh)])
        # energy scale: the bound's mean power (the full plan's objective per second)
        mean_power_W = max(ref.bound.battery_energy_J, 1.0) / md.duration_s

        # the planner's own initial guess on the mission, held over the padding (module docstring, 5)
        x_start = initial_ratio(cvt, md, None)
        guess, target = _plan_guess(cvt, scheme, problem, md, pts, x_start)
        guess = _padded(guess, nh)
        target = np.concatenate([target, np.repeat(target[-1:], nh)])       # the padding: hold
        knot_t = np.concatenate([md.time_s, md.time_s[-1] + o.dt_s * np.arange(1, nh + 1)])

        structure = cached_nlp(problem, scheme, nh)[0] if o.reuse_nlp else None
        duals = o.warm_duals and o.warm_start
        sopts = dataclasses.replace(o.solver, warm_start=duals, progress=None)
        applied = np.empty(n + 1)
        applied[0] = np.nan
        times, iters, fallbacks = [], [], 0
        x_now = x_start
        prev = None  # (x, lam_x, lam_g) of the previous step, split by block
        steps = -(-n // m)
        report_every = max(1, steps // 10)
        for j in range(steps):
            k0 = j * m
            t0 = time.perf_counter()
            sl = slice(k0, k0 + nh)
            pw = PointData(ext["time_s"][:, sl], ext["speed_m_s"][:, sl], ext["accel_m_s2"][:, sl],
                           ext["traction_force_N"][:, sl], ext["moving"][:, sl], ext_h[sl], float(knot_v[k0]),
                           PointData(*(ext_end[name][:, sl] for name in _POINT_FIELDS), ext_h[sl],
                                     float(knot_v[k0])))
            dur = float(np.sum(ext_h[sl]))
            st = structure if structure is not None else build_nlp(problem, scheme, nh)
            tr = transcribe(problem, scheme, pw, energy_scale_J=mean_power_W * dur,
                            rate_regularisation=o.rate_regularisation, initial_ratio=x_now, structure=st)
            lay, rows = tr.layout, tr.rows
            if prev is None or not o.warm_start:
                x0 = lay.stack({k: v[:, k0:k0 + nh + (k == "ratio")] for k, v in guess.items()})
                lx0 = lg0 = None
            else:
                # the previous solution shifted by one step, its new tail continued from its
                # last knot (module docstring, 5); the multipliers shifted, the tail's the last's
                px, plx, plg = prev
                gtail = _tail_guess(cvt, scheme, problem, ext, ext_h, knot_t, target, k0 + nh - m, m,
                                    float(px["ratio"][0, -1]))
                x0 = lay.stack({k: _shift(px[k], m, gtail[k]) for k in px})
                lx0 = lay.stack({k: _shift_hold(v, m) for k, v in plx.items()})
                lg0 = rows.stack({k: _shift_hold(v, m) for k, v in plg.items()})
            x0 = np.clip(x0, tr.lbx, tr.ubx)
            out = solve(tr, x0, sopts, lx0 if duals else None, lg0 if duals else None)
            if not out.success:
                out = self._retry(tr, x0, out, md, k0)
            times.append(time.perf_counter() - t0)
            iters.append(out.iterations)
            fallbacks += out.solver.startswith("ipopt (interior")
            parts = lay.split(out.x)
            knots = parts["ratio"].ravel()
            k1 = min(k0 + m, n)
            applied[k0:k1 + 1] = knots[:k1 - k0 + 1]
            x_now = float(knots[min(m, k1 - k0)])
            prev = (parts, lay.split(out.lam_x), rows.split(out.lam_g))
            if (j + 1) % report_every == 0 or j + 1 == steps:
                self._log(f"cvtplan mpc: step {j + 1}/{steps} (t = {md.time_s[k1]:g} s), median step "
                          f"{1e3 * float(np.median(times)):.1f} ms")
        rate = np.diff(applied) / pts.interval_s
        xc = applied[None, :-1] + scheme.tau[:, None] * np.diff(applied)[None, :]
        ev = evaluate(cvt, scheme, pts, xc, rate[None, :], initial_ratio=float(applied[0]))
        return MpcResult(md, self.params, self.horizon_s, self.step_s, o.dt_s, applied, rate, ev, ref,
                         np.array(times), np.array(iters), nh, fallbacks)

    def _retry(self, tr: Transcription, x0, out, md: MissionData, k0: int):
        """A failed step (after the interior-point method's IPOPT fallback, if any): once more
        from the same start with IPOPT's monotone barrier, as plan does; then the failure in
        the user's terms (where, and what to change)."""
        first, solver = out.status, "interior" if out.solver == "interior" else "ipopt"
        max_iter = self.options.solver.max_iter
        if solver == "ipopt" and (first in RETRYABLE or first == "Maximum_Iterations_Exceeded"):
            out = solve(tr, x0, dataclasses.replace(self.options.solver, mu_strategy="monotone", nlp_solver="ipopt",
                                                    warm_start=False, progress=None))
            if out.success:
                return out
        where = f"the MPC step at t = {md.time_s[k0]:g} s ({self.horizon_s:g} s horizon)"
        again = "" if out.status == first else f" (first attempt: {first.replace('_', ' ').lower()})"
        raise SolverFailure(f"{where}: {describe_status(out.status, max_iter, solver)}{again}; a longer "
                            "--horizon-s lets the controller see a needed shift in time", out)


def run_mpc(mission: Mission | MissionData, params: Parameters, horizon_s: float, step_s: float,
            options: MpcOptions = MpcOptions()) -> MpcResult:
    """``RecedingHorizon(params, horizon_s, step_s, options).run(mission)``."""
    return RecedingHorizon(params, horizon_s, step_s, options).run(mission)

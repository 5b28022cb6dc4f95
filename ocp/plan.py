"""Plan the optimal CVT schedule over a mission and compare it with direct drive.

``plan(mission, params)`` runs, in order:
  1. resolve the two robots (sizing loop as needed);
  2. a feasibility pre-check with the quasi-static model: time spans that no ratio within
     [ratio_min, ratio_max] can drive under the voltage and current limits stop the
     planner with an :class:`~messages.errors.InfeasibleError` naming the spans;
  3. direct drive on the same collocation points (its energy covers the drivable part);
  4. the quasi-static bound (pointwise optimum, no rate limit, no rotor inertia);
  5. the initial guess: the quasi-static ratio made rate-feasible;
  6. the direct-collocation NLP (the condensed transcription of :mod:`cvtplan.ocp.formulation.transcription`,
     reused across plans of the same structure) solved by the banded interior-point
     method of :mod:`cvtplan.ocp.solvers.interior`, with IPOPT as the fallback and the reference
     (``SolverOptions.nlp_solver``, :mod:`cvtplan.ocp.solvers.solve`); a failure raises
     :class:`~ocp.solvers.solve.SolverFailure` with the status in words.  With
     ``method="dp"`` instead dynamic programming on a ratio grid (:mod:`cvtplan.ocp.verification.dp`): a
     quick feasible schedule, above the optimum by the grid error, planned on the same first
     mesh as the NLP (the mission's samples and its speed kinks);
  7. both schedules checked between the collocation points (:mod:`cvtplan.ocp.verification.verify`): the
     limits, the peaks and every reported energy come from that one evaluation (the
     collocation quadrature is the NLP's objective, not a reported number).  The NLP is
     solved first without the limit rows at tau = 0+ (:data:`END_ROW_BAND`): where the check
     finds a limit broken there, it is re-solved with those rows where a limit is near.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.messages.shown import compared, distinct
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration, resolve
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, end_taus, point_data, terrain_arrays
from cvtplan.ocp.formulation.transcription import transcribe
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.outputs.result import DirectResult, MeshInfo, NlpSolution, PlanResult, SolverInfo
from cvtplan.ocp.solvers.solve import RETRYABLE, SolverFailure, describe_status, solve
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import evaluate, spans
from cvtplan.parameters.params import Parameters

#: The mesh refinement stops (not converged, with a warning) rather than let the mesh grow
#: beyond this many times the first mesh's intervals (plus MESH_GROWTH_FREE): a low-degree scheme (Radau 1) may
#: need far more intervals than the error is worth.
MESH_GROWTH_CAP = 4
#: ... plus this many intervals, which a short mission may always add.
MESH_GROWTH_FREE = 500

#: The most collocation intervals one plan builds (a 24-h mission at 1 s is 86,400; peak
#: memory per interval at 24 h is in benchmarks/README.md).
MAX_INTERVALS = 200_000


def _log(opts: PlanOptions, msg: str) -> None:
    if opts.progress:
        opts.progress(msg)


def _flat(a: np.ndarray) -> np.ndarray:
    """(d, N) point array in time order."""
    return np.asarray(a).T.ravel()


def _binding_limit(cfg: Configuration, v, f, a, ratio) -> str:
    op = PT.operating_point_from_force(cfg, v, f, ratio, a)
    if op["motor_voltage_V"] > cfg.motor.max_voltage_V:
        return compared(float(op["motor_voltage_V"]), ">", cfg.motor.max_voltage_V, "V",
                        left="motor voltage ", right="max_voltage_V ")
    return compared(float(op["motor_current_A"]), ">", cfg.motor.max_current_A, "A",
                    left="motor current ", right="max_current_A ")


#: Spans whose drivable speed is searched (the slow part of a report); spans beyond these
#: are listed with their times, speeds and binding limit, and ``best_speed_m_s`` None.
MAX_ANALYSED_SPANS = 20

#: Highest speed searched for the drivable speed of a span (m/s): the one search cap.
_SEARCH_TOP_M_S = QS.TOP_SPEED_CAP_M_S


def _edge(pred, inside: np.ndarray, outside: np.ndarray, tol: float, points: int = 65) -> np.ndarray:
    """Per row, the last point where ``pred`` holds between ``inside`` (true) and ``outside``
    (false), within ``tol``: :func:`cvtplan.ocp.verification.quasi_static.last_true` for many brackets at once.
    ``pred`` takes an (S, P) array of speeds and returns (S, P) booleans."""
    inside, outside = inside.astype(float).copy(), outside.astype(float).copy()
    frac = np.linspace(0.0, 1.0, points)[None, :]
    for _ in range(40):
        live = np.abs(outside - inside) > tol
        if not live.any():
            break
        x = inside[:, None] + (outside - inside)[:, None] * frac
        ok = np.asarray(pred(x), dtype=bool)
        ok[:, 0] = True
        all_ok = ok.all(axis=1)
        k = np.argmin(ok, axis=1)
        rows = np.arange(x.shape[0])
        new_in = np.where(all_ok, outside, x[rows, np.maximum(k - 1, 0)])
        new_out = np.where(all_ok, outside, x[rows, k])
        inside = np.where(live, new_in, inside)
        outside = np.where(live, new_out, outside)
    return inside


def best_speeds(cfg: Configuration, terrains, accels, grades, asked_m_s) -> np.ndarray:
    """The drivable speed nearest to the one asked, per span (all spans in one search).

    Too fast: the top speed (highest speed at which that acceleration is possible on that
    terrain and grade, as :func:`cvtplan.ocp.verification.quasi_static.top_speed_m_s`).  Too slow (a current
    limit against the large low-speed force of eq. 1): the slowest drivable speed, found
    by a scan and an edge search.  Every step is one vectorised quasi-static call over
    all spans and speeds together.
    """
    accels = np.asarray(accels, float)
    grades = np.asarray(grades, float)
    asked = np.asarray(asked_m_s, float)
    ter = terrain_arrays(list(terrains))
    S = accels.size
    if S == 0:
        return np.zeros(0)

    def feasible(v, rows=slice(None)):
        v = np.asarray(v, float)
        a = np.broadcast_to(accels[rows, None], v.shape)
        g = np.broadcast_to(grades[rows, None], v.shape)
        t = _TerrainRows(ter.k_m_s2[rows, None], ter.b_m2_s3[rows, None])
        f = np.broadcast_to(PT.traction_force_N(cfg, t, v, a, g), v.shape)
        ok = QS.optimal_ratio_for_force(cfg, v.ravel(), f.ravel(), a.ravel())[1]
        return ok.reshape(v.shape)

    n = QS.TOP_SPEED_SCAN_POINTS
    grid = np.broadcast_to(np.linspace(cfg.robot.low_speed_floor_m_s, _SEARCH_TOP_M_S, n), (S, n))
    ok = feasible(grid)
    anyok = ok.any(axis=1)
    last = n - 1 - np.argmax(ok[:, ::-1], axis=1)
    top = np.where(last == n - 1, _SEARCH_TOP_M_S, 0.0)
    inner = anyok & (last < n - 1)
    if inner.any():
        idx = np.flatnonzero(inner)
        top[idx] = _edge(lambda x: feasible(x, idx), grid[idx, last[idx]], grid[idx, last[idx] + 1], 1e-12)
    top = np.where(anyok, top, 0.0)
    out = top.copy()
    slow = (top > 0.0) & (asked < top)
    if slow.any():
        idx = np.flatnonzero(slow)
        g2 = cfg.robot.standstill_speed_m_s + (top[idx, None] - cfg.robot.standstill_speed_m_s) * \
            np.linspace(0.0, 1.0, n)[None, :]
        ok2 = feasible(g2, idx)
        first = np.argmax(ok2, axis=1)
        edge = first > 0
        if edge.any():
            j = idx[edge]
            fj = first[edge]
            rows = np.flatnonzero(edge)
            out[j] = _edge(lambda x: feasible(x, j), g2[rows, fj], g2[rows, fj - 1], 1e-9)
    return out


@dataclass(frozen=True)
class _TerrainRows:
    """Table I constants as (S, 1) columns, broadcast against (S, P) speeds."""

    k_m_s2: np.ndarray
    b_m2_s3: np.ndarray


def _best_speed(cfg: Configuration, terrain: str, accel: float, grade: float, asked_m_s: float) -> float:
    """:func:`best_speeds` for one span."""
    return float(best_speeds(cfg, [terrain], [accel], [grade], [asked_m_s])[0])


#: Ratios over which the least current of a point is searched (log-spaced over the CVT's range).
_NEED_RATIOS = 401


def least_current_A(cfg: Configuration, terrain, speed_m_s: np.ndarray, accel_m_s2: np.ndarray,
                    grade_percent: np.ndarray) -> np.ndarray:
    """Per point, the least motor current (A) with which ``cfg`` drives that speed at that
    acceleration on ``terrain`` and grade, the voltage limit held: over the CVT's ratio range
    (:data:`_NEED_RATIOS` log-spaced ratios) or at direct drive's one ratio; inf where no
    ratio keeps the voltage.  The chain is eq. (1)'s force
    (:func:`cvtplan.models.powertrain.traction_force_N`) and
    :func:`cvtplan.models.powertrain.operating_point_from_force` (eqs. 2-9): what a current
    limit must be for the point to be drivable."""
    v = np.asarray(speed_m_s, float).ravel()[:, None]
    a = np.broadcast_to(np.asarray(accel_m_s2, float).ravel()[:, None], v.shape)
    g = np.broadcast_to(np.asarray(grade_percent, float).ravel()[:, None], v.shape)
    ratios = np.geomspace(*cfg.ratio_bounds, _NEED_RATIOS)[None, :] if cfg.has_cvt else np.ones((1, 1))
    f = PT.traction_force_N(cfg, terrain, v, a, g)
    vv, ff, aa, rr = np.broadcast_arrays(v, f, a, ratios)
    op = PT.operating_point_from_force(cfg, vv, ff, rr, aa)
    current = np.where(op["motor_voltage_V"] <= cfg.motor.max_voltage_V, op["motor_current_A"], np.inf)
    return current.min(axis=1)


def largest_accel_m_s2(cfg: Configuration, terrain, speed_m_s: float, accel_m_s2: float, grade_percent: float) -> float:
    """The largest acceleration up to ``accel_m_s2`` at which ``speed_m_s`` is drivable within
    the current limit (:func:`least_current_A`, bisection to 1e-4 relative); 0 when not even
    a steady speed is."""
    def ok(a: float) -> bool:
        return bool(least_current_A(cfg, terrain, [speed_m_s], [a], [grade_percent])[0] <= cfg.motor.max_current_A)
    if not ok(0.0):
        return 0.0
    lo, hi = 0.0, float(accel_m_s2)
    while hi - lo > 1e-4 * accel_m_s2:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


#: Points of a span at which the current it needs is computed (evenly picked beyond these).
_NEED_POINTS = 200


def _current_need(cfg: Configuration, terrain, v: np.ndarray, a: np.ndarray, grade: float) -> tuple[float, float]:
    """(the least current limit that drives every point of an accelerating span, within
    :data:`_NEED_POINTS` of its points; the largest acceleration drivable at its neediest
    point within the limit there is)."""
    pick = np.unique(np.linspace(0, v.size - 1, min(v.size, _NEED_POINTS)).round().astype(int))
    need = least_current_A(cfg, terrain, v[pick], a[pick], np.full(pick.size, grade))
    k = int(np.argmax(need))
    return float(need[k]), largest_accel_m_s2(cfg, terrain, float(v[pick][k]), float(a[pick][k]), grade)


def infeasible_report(cfg: Configuration, md: MissionData, pts, feasible: np.ndarray, ratio,
                      analyse: int = MAX_ANALYSED_SPANS) -> list[dict]:
    """Spans of infeasible points: times, speed asked, binding limit, and for the first
    ``analyse`` spans the best reachable speed (None beyond them: the search is the costly
    part, and a message shows only the first few)."""
    t = _flat(pts.time_s)
    bad = ~_flat(feasible)
    out = []
    k_of_point = np.repeat(np.arange(pts.interval_s.size), pts.time_s.shape[0])
    speed = _flat(pts.speed_m_s)
    accel = _flat(pts.accel_m_s2)
    force = _flat(pts.traction_force_N)
    ratio_flat = _flat(np.broadcast_to(np.asarray(ratio, float), pts.speed_m_s.shape))
    standstill = cfg.robot.standstill_speed_m_s
    for i0, i1 in spans(t, bad):
        sl = slice(i0, i1 + 1)
        v = speed[sl]
        acc = np.abs(accel[sl])
        # the representative point: the fastest, and among near-fastest the steadiest
        near = v >= v.max() * 0.99
        j = i0 + int(np.flatnonzero(near)[np.argmin(acc[near])])
        k = int(k_of_point[j])
        a = float(accel[j])
        k0, k1 = int(k_of_point[i0]), int(k_of_point[i1])
        out.append({
            "start_s": float(md.time_s[k0]),
            "end_s": float(md.time_s[k1 + 1]),
            "speed_m_s": float(v.max()),
            "touches_standstill": bool(np.min(md.speed_m_s[k0:k1 + 2]) < standstill),
            "best_speed_m_s": None,
            "terrain": getattr(md.terrain[k], "name", md.terrain[k]), "grade_percent": float(md.grade_percent[k]),
            "accel_m_s2": a, "_terrain": md.terrain[k],
            "limit": _binding_limit(cfg, float(speed[j]), float(force[j]), a, float(ratio_flat[j])),
        })
        if a > 1e-9 and out[-1]["limit"].startswith("motor current") and len(out) <= analyse:
            # an acceleration the current limit does not allow: what the limit must be there,
            # and how hard the robot may accelerate within it (not a speed to drive at)
            need, amax = _current_need(cfg, md.terrain[k], v, np.maximum(accel[sl], 0.0), float(md.grade_percent[k]))
            out[-1]["need_current_A"], out[-1]["max_accel_m_s2"] = need, amax
    head = out[:analyse]
    if head:
        best = best_speeds(cfg, [s["_terrain"] for s in head], [s["accel_m_s2"] for s in head],
                           [s["grade_percent"] for s in head], [s["speed_m_s"] for s in head])
        for s, b in zip(head, best, strict=True):
            s["best_speed_m_s"] = float(b)
    for s in out:
        del s["_terrain"]      # the resolved terrain: for best_speeds only, the name is reported
    return out


def span_advice(s: dict) -> str:
    """What the user can change for one infeasible span (the drivable speed shown with the
    digits that tell it from the speed asked, :func:`cvtplan.messages.shown.distinct`)."""
    if s["best_speed_m_s"] is None:
        return "slow the mission down there or relax a limit"
    if s["best_speed_m_s"] <= 0.0:
        if s["accel_m_s2"] > 0:
            return f"no speed allows accelerating at {s['accel_m_s2']:.2g} m/s^2 here: accelerate more gently"
        return "no speed is drivable here: lower the grade or raise the limit"
    if s.get("need_current_A") is not None:
        need = s["need_current_A"]
        raise_to = ("no current limit is enough at these speeds (the voltage limit binds first)"
                    if not math.isfinite(need) else
                    f"needs {math.ceil(need * 100) / 100:.2f} A there: raise motor.max_current_A to at least "
                    f"{math.ceil(need * 100) / 100:.2f} A")
        gentler = (f"accelerate at most {math.floor(s['max_accel_m_s2'] * 1000) / 1000:.3g} m/s^2 there"
                   if s["max_accel_m_s2"] > 0 else "no acceleration is drivable there within the limit")
        return f"{raise_to}, or {gentler}"
    best = distinct(s["speed_m_s"], s["best_speed_m_s"])[1]
    if s["speed_m_s"] < s["best_speed_m_s"]:
        msg = (f"slowest drivable {best} m/s (creeping needs more torque than the limit "
               "allows, eq. 1's low-speed force)")
        if s.get("touches_standstill"):
            return msg + (": a start or stop must pass through these speeds, so raise motor.max_current_A "
                          "(or robot.low_speed_floor_m_s, the speed below which the force is held)")
        return msg + ": drive at least that fast there"
    return f"best reachable {best} m/s: slow the mission down there"


def span_text(s: dict) -> str:
    """One span of :func:`infeasible_report` as plan reports it: its times, the speed asked
    and where, the binding limit, and what to change."""
    start, end = distinct(s["start_s"], s["end_s"], 6)
    asked = distinct(s["speed_m_s"], s["best_speed_m_s"])[0] if s["best_speed_m_s"] else f"{s['speed_m_s']:.4g}"
    return (f"t = {start}-{end} s: {asked} m/s asked on {s['terrain']}"
            + (f" at {s['grade_percent']:g} % grade" if s["grade_percent"] else "")
            + (f" accelerating {s['accel_m_s2']:.2g} m/s^2" if abs(s["accel_m_s2"]) > 1e-9 else "")
            + f" ({s['limit']}); {span_advice(s)}")


def format_spans(report: list[dict], what: str, limit_n: int = 5) -> str:
    """``what: span; span; ...`` for the first ``limit_n`` spans of :func:`infeasible_report`
    (:func:`span_text`), and how many more there are."""
    lines = [span_text(s) for s in report[:limit_n]]
    more = f"; and {len(report) - limit_n} more spans" if len(report) > limit_n else ""
    return f"{what}: " + "; ".join(lines) + more


def infeasible_text(cfg: Configuration, report: list[dict]) -> str:
    """Why ``cfg`` cannot drive the mission, from its :func:`infeasible_report`: the message
    of plan's InfeasibleError for the CVT robot, and the same words for direct drive."""
    if cfg.has_cvt:
        return (format_spans(report, "the CVT robot cannot drive the mission within its limits")
                + ". Or raise motor.max_voltage_V / motor.max_current_A, or widen the CVT ratio range")
    return format_spans(report, "direct drive cannot drive the mission within its limits")


def rate_feasible(times: np.ndarray, target: np.ndarray, max_rate: float, lo: float, hi: float,
                  start: float | None = None) -> np.ndarray:
    """Closest-to-target knot ratios with |dGR/dt| <= max_rate (forward then backward clamp).

    With ``start`` the first knot is that value (a last forward pass keeps it so).
    """
    x = np.clip(np.asarray(target, float).copy(), lo, hi)
    if start is not None:
        x[0] = start
    if not np.isfinite(max_rate):
        return x
    h = np.diff(times)

    def forward():
        for k in range(1, x.size):
            x[k] = np.clip(x[k], x[k - 1] - max_rate * h[k - 1], x[k - 1] + max_rate * h[k - 1])

    forward()
    for k in range(x.size - 2, -1, -1):
        x[k] = np.clip(x[k], x[k + 1] - max_rate * h[k], x[k + 1] + max_rate * h[k])
    if start is not None and x[0] != start:
        x[0] = start
        forward()
    return x


def initial_ratio(cvt: Configuration, md: MissionData, given: float | None = None) -> float | None:
    """The ratio the schedule must start at (see :mod:`cvtplan.ocp.formulation.problem`), None if free.

    ``given`` if set; from rest None (free); in motion the quasi-static optimum at the first
    sample (steady, no rotor inertia).
    """
    rmin, rmax = cvt.ratio_bounds
    if given is not None:
        if not rmin <= given <= rmax:
            raise InputError(f"initial ratio {given!r}: must be within cvt.ratio_min "
                             f"{rmin:g} and cvt.ratio_max {rmax:g}")
        return float(given)
    if md.speed_m_s[0] < cvt.robot.standstill_speed_m_s:
        return None
    f0 = point_data(cvt, md, np.array([0.0])).traction_force_N[0, 0]
    return float(QS.optimal_ratio_for_force(cvt, np.array([md.speed_m_s[0]]), np.array([f0]), 0.0)[0][0])


def intervals_needed(h: np.ndarray, refine: int, max_interval_s: float) -> int:
    return int(np.sum(np.maximum(refine, np.ceil(h / max_interval_s - 1e-9))))


def _too_many_intervals_hint(h: np.ndarray, options: PlanOptions) -> str:
    """What would bring the interval count under MAX_INTERVALS; only options that would help.

    The mission's own samples are always kept, so a longer maximum interval helps only
    while the count with no splitting at all (``refine`` per sample) is within the cap.
    """
    if intervals_needed(h, options.refine, np.inf) > MAX_INTERVALS:
        if options.refine > 1 and h.size <= MAX_INTERVALS:
            return (f"lower refine (plan --refine) to at most {MAX_INTERVALS // h.size}, or plan a "
                    "shorter mission")
        return (f"the mission has {h.size} intervals between its own samples: split it into shorter "
                f"missions or resample it at a coarser time step (mission import --dt)")
    lo, hi = float(options.max_interval_s), float(np.max(h))  # hi always fits (count = refine * N)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if intervals_needed(h, options.refine, mid) > MAX_INTERVALS:
            lo = mid
        else:
            hi = mid
    return f"raise --max-interval to at least {hi * (1 + 1e-9):.4g} s, or plan a shorter mission"


def check_interval_cap(md: MissionData, options: PlanOptions) -> int:
    """The planner's size pre-check, before anything is built: the collocation intervals
    ``md`` needs under ``options`` (``refine``, ``max_interval_s``), or an InputError saying
    what would bring them under :data:`MAX_INTERVALS`.  Every command that builds a
    collocation NLP applies it (plan, sensitivity, check, sweep, optimize)."""
    from cvtplan.ocp.options import check_python_options
    check_python_options(options, "PlanOptions")   # the option rules (ocp.options.RULES)
    if not options.max_interval_s > 0:
        raise InputError(f"max interval {options.max_interval_s!r} s: must be > 0")
    h = np.diff(md.time_s)
    n_split = intervals_needed(h, options.refine, options.max_interval_s)
    if n_split > MAX_INTERVALS:
        raise InputError(f"the mission would need {n_split} collocation intervals ({md.duration_s:g} s at "
                         f"most {options.max_interval_s:g} s each, refine {options.refine}); at most "
                         f"{MAX_INTERVALS} are planned: {_too_many_intervals_hint(h, options)}")
    return n_split


def plan(mission, params: Parameters, options: PlanOptions = PlanOptions()) -> PlanResult:
    """Optimal CVT schedule over ``mission`` and direct drive on the same mission, on a mesh
    refined until its limits hold between the collocation points and its energy error
    estimate is within ``options.tol`` (:class:`PlanOptions`, :mod:`cvtplan.ocp.verification.verify`).
    A route (:func:`cvtplan.load_mission` of a route's name) is planned by
    :func:`cvtplan.ocp.routes.route.plan_route` instead: InputError here."""
    from cvtplan.missions.route import Route
    if isinstance(mission, Route):
        raise InputError(f"{mission.source}: a route, not a speed mission: plan it with "
                         "cvtplan.ocp.routes.route.plan_route(route, params) (the command `cvtplan plan` takes either)")
    if options.tol is not None and not (isinstance(options.tol, float | int) and not isinstance(options.tol, bool)
                                        and 0 < options.tol < 1):
        raise InputError(f"tol {options.tol!r}: must be a number between 0 and 1 (relative energy error)")
    if not (isinstance(options.max_mesh_passes, int) and 0 <= options.max_mesh_passes <= 50):
        raise InputError(f"max mesh passes {options.max_mesh_passes!r}: must be an integer from 0 to 50")
    if options.tol is not None:
        # knots where the speed crosses the low-speed floor or standstill: the two kinks
        # the mission alone tells (the CVT ratio crossing 1 is found after a solve); the DP
        # plans on this same first mesh (its schedule evaluated as collocation's is)
        from cvtplan.ocp.verification.verify import speed_kink_times, with_knots
        md0 = (mission if isinstance(mission, MissionData) else MissionData.from_mission(mission)).resolved(params)
        valid = (md0.time_s.size >= 2 and isinstance(options.refine, int) and options.refine >= 1
                 and options.max_interval_s > 0 and not params.robot.regenerative_braking)
        if valid and intervals_needed(np.diff(md0.time_s), options.refine, options.max_interval_s) <= MAX_INTERVALS:
            md0 = md0.refined(options.refine, options.max_interval_s)
            kinks = speed_kink_times(md0, resolve(params)["cvt"])
            if kinks.size and md0.time_s.size - 1 + kinks.size <= MAX_INTERVALS:
                mission = with_knots(md0, kinks)
                options = dataclasses.replace(options, refine=1, max_interval_s=np.inf)
    res = _hold_start_limits(_plan_on_mesh(mission, params, options, None), options)
    first = res
    passes, start_n = 0, res.solver.intervals
    while options.method == "collocation" and options.tol is not None:
        flagged = _intervals_to_split(res, float(options.tol))
        if not flagged.any() or passes >= options.max_mesh_passes:
            break
        passes += 1
        from cvtplan.ocp.verification.verify import split_points, with_knots
        md2 = with_knots(res.mission, split_points(res.mission, res.configs["cvt"], res.knot_ratio, flagged,
                                                   res.cvt_check.violating_intervals))
        if md2.time_s.size - 1 > min(MAX_INTERVALS, MESH_GROWTH_CAP * start_n + MESH_GROWTH_FREE):
            passes -= 1
            break
        _log(options, f"cvtplan: mesh pass {passes}: {int(flagged.sum())} intervals split "
                      f"({res.solver.intervals} -> {md2.time_s.size - 1}); re-solving, warm started")
        res = _hold_start_limits(_plan_on_mesh(md2, params, dataclasses.replace(options, refine=1,
                                                                                max_interval_s=np.inf),
                                               (res.mission.time_s, res.knot_ratio), _carried_end_rows(res, md2)),
                                 options)
    converged = options.tol is None or not _intervals_to_split(res, float(options.tol)).any()
    res = _direct_energies_of_first_mesh(res, first)
    return dataclasses.replace(res, mesh=MeshInfo(passes=passes, start_intervals=start_n,
                                                  intervals=res.solver.intervals, tol=options.tol,
                                                  converged=converged, max_passes=options.max_mesh_passes))


#: The limit rows at tau = 0+ (the interval ends that are not collocation points, where the
#: ratio rate and the mission's acceleration step) are added to the NLP only where they are
#: needed: plan solves without them, and where its dense check finds the voltage or current
#: at tau = 0+ of an interval beyond its limit, re-solves (warm started, same mesh) with rows
#: on every interval whose tau = 0+ value is within END_ROW_BAND of its limit.  After
#: END_ROW_PASSES - 1 such re-solves the last one puts rows on every interval (as before this
#: rule), so the limits hold at tau = 0+ of every interval of the returned plan.  The rows
#: cost about a third of the NLP's constraints; the schedule they shape is the same.
END_ROW_BAND = 5e-3
END_ROW_PASSES = 3


def _hold_start_limits(res: PlanResult, options: PlanOptions) -> PlanResult:
    """``res`` re-solved with end rows (:data:`END_ROW_BAND`) until its dense check keeps the
    limits at tau = 0+ of every interval (a collocation plan; the DP's schedule is its own)."""
    if res.nlp_solution is None:
        return res
    ends = tuple(float(e) for e in end_taus(res.scheme.tau))
    for attempt in range(END_ROW_PASSES):
        have = res.nlp_solution.end_rows
        cur = np.zeros(res.knot_rate_per_s.size, bool) if have is None else have
        c = res.cvt_check
        if not (~c.ends_within(ends=ends) & ~cur).any():
            return res
        new = (np.ones_like(cur) if attempt == END_ROW_PASSES - 1
               else cur | ~c.ends_within(END_ROW_BAND, ends))
        _log(options, f"cvtplan: the limits at tau = 0+ of {int(np.sum(~c.ends_within(ends=ends) & ~cur))} intervals "
                      f"need their rows; re-solving with rows on {int(new.sum())} intervals, warm started")
        cvt = res.configs["cvt"]
        x_start = initial_ratio(cvt, res.mission, options.initial_ratio)
        res = _solve_nlp(res.mission, res.params, options, res.configs, res.scheme, res.points, res.direct,
                         res.bound, x_start, res.knot_ratio, new)
    return res


def _carried_end_rows(res: PlanResult, md2: MissionData) -> np.ndarray | None:
    """The end rows of ``res``'s mesh carried to the finer mesh ``md2``: an interval of
    ``md2`` has them when the interval of ``res`` it starts in had them."""
    have = None if res.nlp_solution is None else res.nlp_solution.end_rows
    if have is None:
        return None
    t_old = res.mission.time_s
    k = np.clip(np.searchsorted(t_old, md2.time_s[:-1], side="right") - 1, 0, have.size - 1)
    return have[k]


def _relative_error(check, energy_J: float) -> float:
    return abs(check.energy_error_J) / energy_J if energy_J > 0 else 0.0


def _intervals_to_split(res: PlanResult, tol: float) -> np.ndarray:
    """Intervals to split: every one where the CVT schedule breaks a limit between its points,
    and, while a robot's estimated energy error is above ``tol``, the intervals with the
    largest errors until what is left of the error is within a quarter of it."""
    c, d = res.cvt_check, res.direct_check
    flagged = c.violating_intervals.copy()
    err = np.abs(c.interval_error_J) + np.abs(d.interval_error_J)
    for check, energy in ((c, res.cvt.battery_energy_J), (d, res.direct.evaluation.battery_energy_J)):
        if _relative_error(check, energy) > tol:
            order = np.argsort(-err)
            remaining = np.sum(err) - np.cumsum(err[order])
            count = int(np.searchsorted(-remaining, -0.25 * tol * energy)) + 1
            flagged[order[:count]] = True
    return flagged


def _plan_on_mesh(mission, params: Parameters, options: PlanOptions, warm,
                  end: np.ndarray | None = None) -> PlanResult:
    """:func:`plan` on one mesh; ``warm`` (times, knot ratios) of a previous mesh's optimum
    starts the solve there."""
    if params.robot.regenerative_braking:
        raise InputError("robot.regenerative_braking = true: the planner does not model charging the "
                         "battery; set it to false")
    md = (mission if isinstance(mission, MissionData) else MissionData.from_mission(mission)).resolved(params)
    if md.time_s.size < 2:
        raise InputError("the mission has one sample: a plan needs at least two (a duration)")
    check_interval_cap(md, options)
    n_given = md.time_s.size - 1
    md = md.refined(options.refine, options.max_interval_s)
    if md.time_s.size - 1 != n_given:
        _log(options, f"cvtplan: {n_given} mission intervals split into {md.time_s.size - 1} "
                      f"(refine {options.refine}, at most {options.max_interval_s:g} s each)")
    _log(options, f"cvtplan: mission {md.name!r}: {md.duration_s:g} s, {md.distance_m:.1f} m, "
                  f"{md.time_s.size - 1} intervals")
    configs = resolve(params)
    cvt, direct = configs["cvt"], configs["direct"]
    scheme = collocation_scheme(options.scheme, options.degree)

    # 2. feasibility pre-check (quasi-static, with the rotor inertia of the speed profile)
    pts = point_data(cvt, md, scheme.tau)
    shape = pts.speed_m_s.shape
    inertia_free = cvt.motor.rotor_inertia_kg_m2 == 0.0
    # with rotor inertia this pass is a feasibility check and a starting point only (the
    # bound below is its own pass), so the grid's best point is enough
    qs_ratio, qs_ok = QS.optimal_ratio_for_force(cvt, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(),
                                                 pts.accel_m_s2.ravel(), refine=inertia_free)
    qs_ratio, qs_ok = qs_ratio.reshape(shape), qs_ok.reshape(shape)
    if not qs_ok.all():
        raise InfeasibleError(infeasible_text(cvt, infeasible_report(cvt, md, pts, qs_ok, qs_ratio)))

    # 3. direct drive on the same points
    pts_d = point_data(direct, md, scheme.tau)
    ev_d0 = evaluate(direct, scheme, pts_d, 1.0, 0.0)
    ev_d = evaluate(direct, scheme, pts_d, 1.0, 0.0, mask=ev_d0.feasible)
    d_report = infeasible_report(direct, md, pts_d, ev_d.feasible, 1.0) if not ev_d.feasible.all() else []
    direct_result = DirectResult(ev_d, d_report, direct)

    # 4. quasi-static bound: pointwise optimum without rotor inertia or rate limit
    if inertia_free:  # the pre-check's pass is already inertia-free (and refined)
        b_ratio = qs_ratio.ravel()
    else:
        b_ratio, _ = QS.optimal_ratio_for_force(cvt, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(), 0.0)
    ev_bound = evaluate(cvt, scheme, pts, b_ratio.reshape(shape), 0.0, inertia=False)

    # 5. initial guess
    rmin, rmax = cvt.ratio_bounds
    knots_t = md.time_s
    target = np.interp(knots_t, _flat(pts.time_s), _flat(qs_ratio))
    x_start = initial_ratio(cvt, md, options.initial_ratio)
    x_knots = rate_feasible(knots_t, target, cvt.cvt.max_ratio_rate_per_s, rmin, rmax, start=x_start)
    if warm is not None:   # the previous mesh's optimum, on the new knots (same rates, same bounds)
        x_knots = np.clip(np.interp(knots_t, warm[0], warm[1]), rmin, rmax)
        if x_start is not None:
            x_knots[0] = x_start

    if options.method == "dp":
        return _plan_dp(md, params, options, configs, scheme, pts, direct_result, ev_bound, x_start)
    if options.method != "collocation":
        raise InputError(f"method {options.method!r}: must be 'collocation' or 'dp'")
    return _solve_nlp(md, params, options, configs, scheme, pts, direct_result, ev_bound, x_start, x_knots, end)


def _solve_nlp(md, params, options, configs, scheme, pts, direct_result, ev_bound, x_start, x_knots,
               end: np.ndarray | None) -> PlanResult:
    """Step 6: the collocation NLP from the knot ratios ``x_knots``, solved and verified.
    ``end``: the intervals whose limits at tau = 0+ (the interval ends that are not points)
    have rows (:func:`cvtplan.ocp.formulation.transcription.transcribe`'s ``end_intervals``); None: no
    end rows (:func:`_hold_start_limits` adds them where the dense check needs them)."""
    cvt = configs["cvt"]
    u0 = np.diff(x_knots) / pts.interval_s
    xc0 = x_knots[None, :-1] + scheme.tau[:, None] * (np.diff(x_knots))[None, :]
    problem = RatioProblem(cvt, end_limits=end is not None)
    ev0 = evaluate(cvt, scheme, pts, xc0, u0[None, :], initial_ratio=float(x_knots[0]))
    i0 = ev0.quantities["motor_current_A"] / problem.current_scale_A
    guess = {"ratio": x_knots[None, :], "log_ratio_magnitude": np.abs(np.log(xc0)), "current_scaled": i0}

    # 6. transcribe and solve
    _log(options, f"cvtplan: building the collocation NLP ({options.scheme} degree {options.degree})")
    tr = transcribe(problem, scheme, pts, energy_scale_J=max(ev_bound.battery_energy_J, 1.0),
                    rate_regularisation=options.rate_regularisation, initial_ratio=x_start, end_intervals=end)
    x0 = np.clip(tr.layout.stack(guess), tr.lbx, tr.ubx)
    _log(options, f"cvtplan: NLP graph built in {tr.build_s:.2f} s; solving "
                  f"(--nlp-solver {options.solver.nlp_solver})")
    sopts = dataclasses.replace(options.solver, progress=options.progress)
    out = solve(tr, x0, sopts)
    if not out.solver.startswith("ipopt") and not out.success:
        raise SolverFailure(describe_status(out.status, options.solver.max_iter, "interior")
                            + _violation_summary(tr, out, md, pts), out)
    if not out.success and out.status in RETRYABLE and sopts.mu_strategy != "monotone":
        _log(options, f"cvtplan: IPOPT {out.status}; retrying with the monotone barrier strategy")
        first = out.status
        out = solve(tr, x0, dataclasses.replace(sopts, mu_strategy="monotone", nlp_solver="ipopt"))
        if not out.success:
            raise SolverFailure(describe_status(out.status, options.solver.max_iter)
                                + f" (first attempt: {first.replace('_', ' ').lower()})"
                                + _violation_summary(tr, out, md, pts), out)
    info = SolverInfo(out.status, out.success, out.iterations, tr.build_s + out.setup_s, out.solve_s,
                      out.variables, out.constraints, options.scheme, options.degree, tr.n_intervals,
                      nlp_solver=out.solver)
    if not out.success:
        raise SolverFailure(describe_status(out.status, options.solver.max_iter)
                            + _violation_summary(tr, out, md, pts), out)
    knots = tr.layout.split(out.x)["ratio"].ravel()
    rate = np.diff(knots) / pts.interval_s
    xc = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    ev = evaluate(cvt, scheme, pts, xc, rate[None, :], initial_ratio=float(knots[0]))
    _log(options, f"cvtplan: {out.solver} {out.status} in {out.iterations} iterations, {out.solve_s:.2f} s")
    return _verified(PlanResult(mission=md, params=params, configs=configs, scheme=scheme, points=pts,
                                knot_ratio=knots, knot_rate_per_s=rate, cvt=ev, direct=direct_result,
                                bound=ev_bound, solver=info, nlp_objective_J=out.objective,
                                nlp_solution=NlpSolution(out.x, out.lam_x, out.lam_g, tr.objective_scale_J,
                                                         options.rate_regularisation, options.initial_ratio,
                                                         end_rows=None if end is None else np.asarray(end, bool))))


def _verified(res: PlanResult) -> PlanResult:
    """``res`` with both robots checked between the collocation points (:mod:`cvtplan.ocp.verification.verify`).
    Direct drive's undrivable spans are those of the dense check: a start from rest can
    break a limit between two points that both keep it."""
    from cvtplan.ocp.verification.verify import verify
    md, direct = res.mission, res.direct
    sol = res.nlp_solution
    weight = (None if sol is None else
              sol.energy_scale_J * sol.rate_regularisation / max(md.duration_s, 1e-300))
    c = verify(res.configs["cvt"], md, res.knot_ratio, res.cvt.interval_battery_J, optimum_rate_weight_J_s=weight)
    drivable = direct.evaluation.feasible.all(axis=0)
    d = verify(res.configs["direct"], md, None, direct.evaluation.interval_battery_J, mask_intervals=drivable)
    report = (infeasible_report(res.configs["direct"], md, d.points, d.within, 1.0) if not d.feasible
              else direct.infeasible_spans)
    direct = DirectResult(_dense_energies(direct.evaluation, d), report, direct.config)
    return dataclasses.replace(res, cvt=_dense_energies(res.cvt, c), direct=direct, cvt_check=c, direct_check=d)


def _direct_energies_of_first_mesh(res: PlanResult, first: PlanResult) -> PlanResult:
    """``res`` with direct drive's energies those of the first mesh's dense check (``first``).

    Direct drive's schedule has no decision, so the mesh the CVT's refinement adds knots to
    does not re-evaluate it: its energies are the dense integral on the mesh every method
    starts from (the mission's samples and its speed kinks), the same for ``--method dp``,
    which plans on that mesh, to the last digit.  (Re-integrated on the finer mesh they
    would move by the panels' own error, 1e-8 relative where an unlisted kink such as the
    current crossing zero lies inside a panel.)  The finer mesh's per-interval energies are
    scaled, within each first-mesh interval, to sum to its energy (the running energy of
    schedule.csv then ends at the reported total); its feasibility verdict stays the finer
    mesh's (more points checked)."""
    if res.mission.time_s.size == first.mission.time_s.size:
        return res
    t0, t1 = first.mission.time_s, res.mission.time_s
    parent = np.clip(np.searchsorted(t0, t1[:-1], side="right") - 1, 0, t0.size - 2)
    ev, ev0 = res.direct.evaluation, first.direct.evaluation
    h = np.diff(t1)

    def carried(fine, coarse):
        total = np.bincount(parent, weights=fine, minlength=t0.size - 1)
        share = np.where(total[parent] != 0, fine / np.where(total[parent] != 0, total[parent], 1.0),
                         h / np.bincount(parent, weights=h, minlength=t0.size - 1)[parent])
        return coarse[parent] * share

    ev = dataclasses.replace(ev, battery_energy_J=ev0.battery_energy_J, electrical_energy_J=ev0.electrical_energy_J,
                             track_energy_J=ev0.track_energy_J,
                             interval_battery_J=carried(ev.interval_battery_J, ev0.interval_battery_J),
                             interval_electrical_J=carried(ev.interval_electrical_J, ev0.interval_electrical_J))
    return dataclasses.replace(res, direct=dataclasses.replace(res.direct, evaluation=ev))


def _dense_energies(ev, check):
    """``ev`` (the collocation-point evaluation) with the energies of the dense check: every
    energy a command reports about a schedule is the Gauss-Legendre integral of
    :mod:`cvtplan.ocp.verification.verify` (the same for the NLP's schedule, the DP's and direct drive,
    whatever the mesh), not the collocation quadrature, which is the NLP's objective and the
    reference of the error estimate (``check.interval_error_J``)."""
    return dataclasses.replace(ev, battery_energy_J=check.energy_J, electrical_energy_J=check.electrical_energy_J,
                               track_energy_J=check.track_energy_J, interval_battery_J=check.interval_energy_J,
                               interval_electrical_J=check.interval_electrical_J)


def _plan_dp(md, params, options, configs, scheme, pts, direct_result, ev_bound, x_start) -> PlanResult:
    """Step 6 by dynamic programming on a ratio grid instead of the NLP (``--method dp``)."""
    import time

    from cvtplan.ocp.options import check_dp_levels
    from cvtplan.ocp.verification.dp import GRID_ERROR_NOTE, check_dp_size, solve_dp
    check_dp_levels(options.dp_levels, f"dp levels {options.dp_levels!r}")
    cvt = configs["cvt"]
    if md.turning_active(cvt):
        raise InputError("--method dp does not model turning (robot.turning = true on a mission with a "
                         "turning rate): use the default collocation method, or set robot.turning = false")
    check_dp_size(cvt, md, options.dp_levels, x_start)  # too big: an InputError (not infeasible)
    t0 = time.perf_counter()
    try:
        dp = solve_dp(cvt, md, n_ratios=options.dp_levels, initial_ratio=x_start)
    except ValueError as e:
        raise InfeasibleError(f"{e}: raise the number of levels or use the collocation method") from None
    solve_s = time.perf_counter() - t0
    knots = dp.knot_ratio
    rate = np.diff(knots) / pts.interval_s
    xc = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    ev = evaluate(cvt, scheme, pts, xc, rate[None, :], initial_ratio=float(knots[0]))
    info = SolverInfo(f"DP optimum on {dp.ratio_grid.size} ratio levels ({GRID_ERROR_NOTE})", True, 0, 0.0,
                      solve_s, int(knots.size), 0, options.scheme, options.degree, int(rate.size), method="dp")
    return _verified(PlanResult(mission=md, params=params, configs=configs, scheme=scheme, points=pts,
                                knot_ratio=knots, knot_rate_per_s=rate, cvt=ev, direct=direct_result,
                                bound=ev_bound, solver=info, nlp_objective_J=dp.battery_energy_J,
                                nlp_solution=None))


def plan_profile(time_s, speed_m_s, terrain="asphalt", grade_percent=0.0, params: Parameters | None = None,
                 options: PlanOptions = PlanOptions(), name: str = "profile") -> PlanResult:
    """:func:`plan` for plain arrays: times, speeds, one terrain or one per sample, grades.

    The arrays are validated as a mission file would be (finite, strictly increasing
    times, non-negative speeds, Table I terrains); bad values raise InputError.
    """
    from cvtplan.missions import Mission
    from cvtplan.parameters.params import paper_preset

    t = np.asarray(time_s, dtype=float)
    ter = [terrain] * t.size if isinstance(terrain, str) else list(terrain)
    grade = np.broadcast_to(np.asarray(grade_percent, dtype=float), t.shape)
    mission = Mission(name, t, np.asarray(speed_m_s, dtype=float), ter, grade)
    return plan(mission, params or paper_preset(), options)


def _violation_summary(tr, out, md: MissionData, pts) -> str:
    """Where the last iterate breaks a limit, in time spans (for an infeasible solve)."""
    viol_v = tr.rows.split(out.g)["voltage"] > 1e-6
    if not viol_v.any():
        return ""
    t = _flat(pts.time_s)
    parts = [f"{t[i0]:.0f}-{t[i1]:.0f} s" for i0, i1 in spans(t, _flat(viol_v))[:5]]
    return "; at its last iterate the voltage limit is exceeded at t = " + ", ".join(parts)

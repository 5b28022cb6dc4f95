"""The route OCP: speed and ratio planned together over a route (issue 20).

Formulation.  The route is meshed in **distance** (:func:`route_mesh`): every leg end is
a knot, each leg is split into intervals of at most ``max_interval_m``, graded finer
(from ``min_interval_m``, doubling) next to every rest knot (the start, each stop, the
end).  The decision variables are, per knot k, the speed v_k, the time t_k at which the
robot passes it (time as a state) and, for the CVT robot, the ratio x_k; per interval
the epigraph variables of :class:`cvtplan.ocp.formulation.problem.RatioProblem` at the collocation
points (I+ >= I, I+ >= 0 for both robots; s >= |ln GR| for the CVT).

Within interval k (length ds_k) the acceleration is constant, so the speed is linear
in *time*, exactly as a speed mission between two samples (:mod:`cvtplan.ocp.formulation.problem`):

    h_k = 2 ds_k / (v_k + v_{k+1}),   a_k = (v_{k+1} - v_k) / h_k = (v_{k+1}^2 - v_k^2) / (2 ds_k),

and the speed at the point t_k + tau_j h_k is v_k + tau_j (v_{k+1} - v_k).  Both are
explicit in the two knot speeds: no dense coupling, no 1/v singularity at a stop (a knot
at rest has v = 0; the intervals beside it have h finite because the knot on their other
side is inside a leg, with speed >= :data:`SPEED_FLOOR_M_S` or the leg's min speed).  The
ratio is linear in time on each interval as in :mod:`cvtplan.ocp.formulation.transcription` (rate
u_k = (x_{k+1} - x_k) / h_k).  Time is the state t_{k+1} = t_k + d_k + h_k (d_k the dwell
of a stop at knot k), so the time budget is a bound on the final time and an arrival
window a bound on t at the stop's knot: the problem stays banded.  Since the speed is
linear in time on every interval, the planned speed profile sampled at the knots
(:attr:`RouteRobot.mission`, plan.json's ``speed_profile``) *is* a speed mission whose
ratio sub-problem is the same: :func:`plan_route` solves that sub-problem with
:func:`cvtplan.ocp.plan.plan` itself (``tol=None``, the knots kept), so planning the
profile again as a speed mission gives the same ratio schedule and energy.

Physics and limits: :meth:`RatioProblem.physics` (the one chain of
:mod:`cvtplan.models.powertrain`; for direct drive it is called with the direct-drive
configuration, ratio 1 and rate 0), the traction force of
:func:`cvtplan.models.powertrain.traction_force_N`, the smoothed Peukert rate of
:func:`cvtplan.ocp.formulation.problem.smooth_soc_rate_W`, the Radau/Legendre points and weights of
:mod:`cvtplan.ocp.formulation.collocation`; limits: motor voltage and current, ratio range and
ratio rate (the CVT), the leg's speed limits at the knots (so everywhere: the speed is
linear between knots), and the route's acceleration and deceleration limits
(``max_accel_m_s2``, ``max_decel_m_s2``, :mod:`cvtplan.missions.route`: the parameter file
has none).  No jerk limit: the acceleration is piecewise constant on the mesh.

Objective: battery energy + ``time_weight_W`` x trip time (+ for the CVT the ratio-rate
regularisation of the speed planner, :data:`cvtplan.ocp.formulation.transcription.TR.RATE_REGULARISATION`).

Speed limit above what a robot can reach: **clipped with a warning** (stderr, naming the
leg and the key and the robot's top steady speed there,
:func:`cvtplan.ocp.verification.quasi_static.top_speed_m_s`); a leg the robot cannot drive at its
``min_speed_m_s`` (or at all) is an InputError.

Solver: :func:`cvtplan.ocp.solvers.solve.solve` with the planner's SolverOptions: the banded
interior-point method (the NLP as a plain band of its own interval blocks,
:mod:`cvtplan.ocp.solvers.bordered_nlp`; time continuity is an equality row), IPOPT as its
fallback and with ``nlp_solver="ipopt"`` (the same status words and failure advice).  A time budget shorter than the fastest trip is an InputError
naming the fastest feasible trip time (found by the same NLP minimising the trip time,
:func:`fastest_trip`); an arrival window earlier than the fastest arrival likewise.
"""
from __future__ import annotations

import dataclasses
import math
import time
import types
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.missions.mission import Mission
from cvtplan.missions.route import Route
from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration, resolve
from cvtplan.ocp.formulation import transcription as TR
from cvtplan.ocp.formulation.collocation import CollocationScheme, collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, point_data, smooth_soc_rate_W
from cvtplan.ocp.options import SolverOptions
from cvtplan.ocp.solvers.solve import describe_status, solve
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import Evaluation, evaluate
from cvtplan.parameters.params import Parameters
from cvtplan.runtime import interrupts
from cvtplan.runtime.progress import Progress

#: The lowest speed (m/s) inside a leg (any knot not at rest): keeps every interval's
#: duration finite.  Far below any speed an energy optimum picks (the low-speed force of
#: eq. 1 makes creeping expensive), and above robot.standstill_speed_m_s at every
#: collocation point of a start from rest (tau_1 x 0.02 m/s > 1 mm/s).
SPEED_FLOOR_M_S = 0.02
#: Objective weight on the trip time of the fastest-trip problem, per energy unit: the
#: energy is kept in the objective only to make the minimum-time optimum unique.
_FASTEST_ENERGY_WEIGHT = 1e-4


@dataclass(frozen=True)
class RouteOptions:
    """How a route is meshed and solved."""

    max_interval_m: float = 10.0
    min_interval_m: float = 0.5
    scheme: str = "radau"
    degree: int = 3
    rate_regularisation: float = TR.RATE_REGULARISATION
    solver: SolverOptions = field(default_factory=SolverOptions)
    #: Progress lines go to this callback (:mod:`cvtplan.runtime.progress`); None: none.
    progress: Progress | None = None
    #: Warnings (a leg's speed limit clipped to what the robot reaches) go to this callback;
    #: by default the command line's stderr printer, also under ``-q``; None: none.
    warn: Progress | None = interrupts.say
    #: True: the NLP as one expanded SX graph (CasADi's derivatives of the whole graph, the
    #: reference and the benchmark's baseline); False: the MX map of the SX interval function.
    expand: bool = False


@dataclass(frozen=True)
class RouteMesh:
    """The distance mesh: knots s (N+1), per interval its length, leg, terrain and grade,
    per knot its speed bounds, its dwell and the stop it is (-1: none)."""

    distance_m: np.ndarray
    interval_m: np.ndarray
    leg: np.ndarray
    rest: np.ndarray
    dwell_s: np.ndarray
    stop: np.ndarray
    vmin: np.ndarray
    vmax: np.ndarray
    grade_percent: np.ndarray
    terrain: tuple

    @property
    def n(self) -> int:
        return int(self.interval_m.size)


def _ramp(limit: float, dmax: float, dmin: float) -> list[float]:
    """The interval lengths next to a rest end: ``dmin``, doubling, below ``dmax``, at most ``limit`` in all."""
    out, total, d = [], 0.0, dmin
    while d < dmax and total + d <= limit:
        out.append(d)
        total += d
        d *= 2
    return out


def _middle_count(length: float, a: list, b: list, dmax: float, dmin: float) -> tuple[float, float]:
    """(the length between the ramps, how many intervals of at most ``dmax`` it gets, as a
    float so that a huge leg is counted without overflowing).  A remainder shorter than
    ``dmin`` beside a ramp gets none: it is spread over the leg's other intervals (an
    interval of 1e-8 m would take nanoseconds, below a mission's shortest time step)."""
    middle = length - sum(a) - sum(b)
    n_mid = max(math.ceil(middle / dmax - 1e-9), 0 if (a or b) else 2)
    if middle > 1e-9 and n_mid == 0:
        n_mid = 1
    if (a or b) and middle < dmin:
        n_mid = 0
    return middle, float(n_mid)


def leg_interval_count(length: float, rest_a: bool, rest_b: bool, dmax: float, dmin: float) -> float:
    """How many intervals :func:`graded_lengths` makes of one leg, counted without making them."""
    half = 0.5 * length
    a = _ramp(half, dmax, dmin) if rest_a else []
    b = _ramp(half, dmax, dmin) if rest_b else []
    _, n_mid = _middle_count(length, a, b, dmax, dmin)
    return max(len(a) + len(b) + n_mid, 2.0)


def graded_lengths(length: float, rest_a: bool, rest_b: bool, dmax: float, dmin: float) -> np.ndarray:
    """Interval lengths of one leg: at most ``dmax``, doubling from ``dmin`` at a rest end."""
    half = 0.5 * length
    a = _ramp(half, dmax, dmin) if rest_a else []
    b = _ramp(half, dmax, dmin) if rest_b else []
    middle, n_mid = _middle_count(length, a, b, dmax, dmin)
    n_mid = int(n_mid)
    mid = [middle / n_mid] * n_mid if n_mid else []
    lens = np.array(a + mid + b[::-1], float)
    if lens.size < 2:    # a leg always has a knot inside it (finite durations, module docstring)
        lens = np.full(2, length / 2)
    return lens * (length / lens.sum())


#: The most distance-mesh intervals one route plan builds: 200 km of route at the default
#: 10 m (as many as a receding horizon's window may hold, ocp.controllers.mpc).
MAX_ROUTE_INTERVALS = 20_000
#: The route planner's peak memory, measured (peak resident size of ``cvtplan plan`` on
#: routes of 117, 1,017, 3,017 and 10,017 intervals: 98, 153, 279 and 713 MB): a base and
#: a share per interval (the NLP of both robots, IPOPT's factors, the ratio sub-plan).
ROUTE_BASE_BYTES = 90 * 1024 ** 2
ROUTE_BYTES_PER_INTERVAL = 62 * 1024


def route_memory_bytes(intervals: float) -> float:
    """The route planner's memory estimate for a mesh of ``intervals`` intervals (bytes)."""
    return ROUTE_BASE_BYTES + ROUTE_BYTES_PER_INTERVAL * float(intervals)


def _rest_ends(route: Route) -> list[bool]:
    n_legs = len(route.legs)
    return [route.stop_after(i) is not None or i == n_legs - 1 for i in range(n_legs)]


def route_interval_count(route: Route, options: RouteOptions = RouteOptions()) -> tuple[float, list[float]]:
    """(the intervals :func:`route_mesh` makes of ``route``, per leg), counted without
    making them (floats: a 1e308-m leg is counted, not built)."""
    rest_end = _rest_ends(route)
    per_leg = [leg_interval_count(leg.length_m, i == 0 or rest_end[i - 1], rest_end[i], options.max_interval_m,
                                  min(options.min_interval_m, leg.length_m / 8))
               for i, leg in enumerate(route.legs)]
    return float(sum(per_leg)), per_leg


def check_route_size(route: Route, options: RouteOptions = RouteOptions()) -> int:
    """The route planner's size pre-check, before anything is built: the number of mesh
    intervals of ``route`` (and the options, by the rules of :mod:`cvtplan.ocp.options`,
    and what the acceleration limits cannot reach, :func:`check_reachable`), or an
    InputError naming the route file, the longest leg and the cap
    (:data:`MAX_ROUTE_INTERVALS`, with the memory estimate of :func:`route_memory_bytes`).
    Every command that plans a route applies it where the route enters (plan, mpc, check,
    sweep, optimize) and :func:`route_mesh` again."""
    from cvtplan.ocp.options import check_python_options
    check_python_options(options, "RouteOptions")
    n, per_leg = route_interval_count(route, options)
    if n <= MAX_ROUTE_INTERVALS:
        check_reachable(route, options)
        return int(n)
    i = int(np.argmax(per_leg))
    gb = (ROUTE_BASE_BYTES / 1024 ** 3) + (n / 1024 ** 3) * ROUTE_BYTES_PER_INTERVAL   # no overflow at 1e307
    longest_km = MAX_ROUTE_INTERVALS * options.max_interval_m / 1000
    raise InputError(route.where(
        f"leg[{i}].length_m = {route.legs[i].length_m:g}: the route would need {n:.4g} mesh intervals "
        f"(at most {options.max_interval_m:g} m each, about {gb:.3g} GB of memory); at most {MAX_ROUTE_INTERVALS} are "
        f"planned (about {route_memory_bytes(MAX_ROUTE_INTERVALS) / 1024 ** 3:.2g} GB): split it into routes "
        f"of at most {longest_km:g} km"))


def check_reachable(route: Route, options: RouteOptions = RouteOptions()) -> None:
    """What the route's acceleration limits cannot do on its mesh: reach a leg's lowest speed
    (its ``min_speed_m_s``, at least :data:`SPEED_FLOOR_M_S`) at the first knot after a rest
    (v^2 <= 2 a ds, the acceleration constant on an interval), or stop from it at the last
    knot before one (the deceleration limit likewise).  An InputError naming the key and the
    least value that would do (without it IPOPT reported an infeasible problem and advised
    relaxing the motor limits).  From the route alone (the mesh's interval lengths,
    :func:`graded_lengths`): it runs where the route enters, with :func:`check_route_size`."""
    rest_end = _rest_ends(route)
    for i, leg in enumerate(route.legs):
        rest_a, rest_b = i == 0 or rest_end[i - 1], rest_end[i]
        if not (rest_a or rest_b):
            continue
        lens = graded_lengths(leg.length_m, rest_a, rest_b, options.max_interval_m,
                       min(options.min_interval_m, leg.length_m / 8))
        vmin = max(leg.min_speed_m_s, SPEED_FLOOR_M_S)
        for on, key, lim, ds in ((rest_a, "max_accel_m_s2", route.max_accel_m_s2, float(lens[0])),
                                 (rest_b, "max_decel_m_s2", route.max_decel_m_s2, float(lens[-1]))):
            need = vmin ** 2 / (2 * ds)
            if not on or lim >= need * (1 + 1e-9):
                continue
            what = f"leg[{i}].min_speed_m_s" if leg.min_speed_m_s > SPEED_FLOOR_M_S else \
                "the planner's lowest speed inside a leg"
            where = (f"from rest within the first {ds:.3g} m of leg[{i}]" if key == "max_accel_m_s2" else
                     f"to rest within the last {ds:.3g} m of leg[{i}]")
            verb = "reach" if key == "max_accel_m_s2" else "come down from"
            raise InputError(route.where(
                f"{key} = {lim:g}: too low to {verb} {vmin:g} m/s ({what}) {where} (v^2 = 2 a s): must be at "
                f"least {need * (1 + 1e-6):.3g} m/s^2"
                + (f", or lower leg[{i}].min_speed_m_s" if leg.min_speed_m_s > SPEED_FLOOR_M_S else "")))


def route_mesh(route: Route, cfgs: dict, params: Parameters, options: RouteOptions = RouteOptions()) -> RouteMesh:
    """The distance mesh of ``route`` (module docstring).  ``cfgs`` are the robots whose top
    speeds clip the legs' speed limits (the lowest one wins: both robots plan on one mesh
    with bounds per robot set in :func:`solve_route`)."""
    check_route_size(route, options)
    n_legs = len(route.legs)
    rest_end = _rest_ends(route)
    s_knots, lens_all, leg_of = [0.0], [], []
    for i, leg in enumerate(route.legs):
        lens = graded_lengths(leg.length_m, i == 0 or rest_end[i - 1], rest_end[i], options.max_interval_m,
                       min(options.min_interval_m, leg.length_m / 8))
        lens_all.append(lens)
        leg_of += [i] * lens.size
        s_knots += list(s_knots[-1] + np.cumsum(lens))
    ds = np.concatenate(lens_all)
    n = ds.size
    leg_of = np.array(leg_of)
    knot_leg_end = np.cumsum([x.size for x in lens_all])    # knot index at each leg's end
    rest = np.zeros(n + 1, bool)
    rest[0] = True
    dwell = np.zeros(n + 1)
    stop = np.full(n + 1, -1)
    for j, st in enumerate(route.stops):
        k = knot_leg_end[st.after_leg]
        rest[k] = True
        dwell[k] = st.dwell_s
        stop[k] = j
    rest[n] = True
    vmax_leg = np.array([leg.max_speed_m_s for leg in route.legs])
    vmin_leg = np.array([max(leg.min_speed_m_s, SPEED_FLOOR_M_S) for leg in route.legs])
    # a knot's bounds: those of the legs beside it (the tighter max, the looser min)
    left = np.concatenate([[leg_of[0]], leg_of])
    right = np.concatenate([leg_of, [leg_of[-1]]])
    vmax = np.minimum(vmax_leg[left], vmax_leg[right])
    vmin = np.minimum(vmin_leg[left], vmin_leg[right])
    vmin = np.minimum(vmin, vmax)
    vmax = np.where(rest, 0.0, vmax)
    vmin = np.where(rest, 0.0, vmin)
    ters = tuple(params.terrain(route.legs[i].terrain, where=route.where(f"leg[{i}].terrain"), need_turning=False)
                 for i in range(n_legs))
    mesh = RouteMesh(np.array(s_knots), ds, leg_of, rest, dwell, stop, vmin, vmax,
                     np.array([route.legs[i].grade_percent for i in leg_of], float),
                     tuple(ters[i] for i in leg_of))
    return mesh


def clipped_limits(route: Route, cfg: Configuration, params: Parameters, label: str,
                   warn: Progress | None = None) -> np.ndarray:
    """Per leg the max speed ``cfg`` plans with: the file's, clipped to the robot's top
    steady speed there (a warning to ``warn`` says so, when given), or an InputError when the leg's min speed
    (or any speed) is beyond the robot."""
    out = []
    for i, leg in enumerate(route.legs):
        ter = params.terrain(leg.terrain, where=route.where(f"leg[{i}].terrain"), need_turning=False)
        top = float(QS.top_speed_m_s(cfg, ter, leg.grade_percent, upper_m_s=max(leg.max_speed_m_s * 1.01, 1e-3)))
        if top <= max(leg.min_speed_m_s, SPEED_FLOOR_M_S):
            raise InputError(route.where(f"leg[{i}]: {label} cannot drive this leg "
                                         f"({leg.terrain} at {leg.grade_percent:g} % grade"
                                         + (f", min_speed_m_s = {leg.min_speed_m_s:g}" if leg.min_speed_m_s else "")
                                         + f"): its top steady speed there is {top:.3g} m/s within the motor "
                                         "limits"))
        if leg.max_speed_m_s > top:
            if warn is not None:
                warn(route.where(f"leg[{i}].max_speed_m_s = {leg.max_speed_m_s:g}: above what {label} "
                                           f"can reach there; planned with its top steady speed {top:.4g} m/s"))
            out.append(top * (1 - 1e-6))
        else:
            out.append(leg.max_speed_m_s)
    return np.array(out)


# ----------------------------------------------------------------------------------- NLP
def _physics(cfg: Configuration, ratio, rate, log_mag, current_pos, speed, accel, force):
    """:meth:`RatioProblem.physics` for either robot (direct drive: ratio 1, rate 0)."""
    if cfg.has_cvt:
        return RatioProblem(cfg).physics(ratio, rate, log_mag, current_pos, speed, accel, force, 1.0)
    return RatioProblem.physics(types.SimpleNamespace(cfg=cfg), 1.0, 0.0, 0.0, current_pos, speed, accel, force, 1.0)


def _interval_function(cfg: Configuration, scheme: CollocationScheme, current_scale_A: float) -> ca.Function:
    """One interval: w = (v_a, v_b, t_a, t_b[, x_a, x_b, s(d)], i+(d)); q = (ds, dwell_a,
    k_m_s2, b_m2_s3, grade); weights = (1/E_scale, W/E_scale, t_scale, reg weight) -> (g, f):
    the inputs of :func:`cvtplan.ocp.formulation.transcription.interval_blocks`."""
    d = scheme.degree
    cvt = cfg.has_cvt
    va, vb, ta, tb = (ca.SX.sym(n) for n in ("va", "vb", "ta", "tb"))
    xa, xb = ca.SX.sym("xa"), ca.SX.sym("xb")
    s = ca.SX.sym("s", d)
    ip = ca.SX.sym("ip", d)
    q = ca.SX.sym("q", 5)
    weights = ca.SX.sym("weights", 4)
    ds, dwell, k_t, b_t, grade = (q[i] for i in range(5))
    inv_e, w_time, t_scale, reg = (weights[i] for i in range(4))
    h = 2 * ds / (va + vb)
    acc = (vb - va) / h
    ter = types.SimpleNamespace(k_m_s2=k_t, b_m2_s3=b_t)
    rate = (xb - xa) / h if cvt else 0.0
    rows_i, rows_v, rows_lu, rows_ll = [], [], [], []
    energy = 0
    for j in range(d):
        tau = float(scheme.tau[j])
        vj = va + tau * (vb - va)
        fj = PT.traction_force_N(cfg, ter, vj, acc, grade)
        xj = xa + tau * (xb - xa) if cvt else 1.0
        ipj = ip[j] * current_scale_A
        ph = _physics(cfg, xj, rate, s[j] if cvt else 0.0, ipj, vj, acc, fj)
        rows_i.append((ph["current_raw_A"] - ipj) / current_scale_A)
        rows_v.append((ph["voltage_V"] - cfg.motor.max_voltage_V) / cfg.motor.max_voltage_V)
        if cvt:
            rows_lu.append(ca.log(xj) - s[j])
            rows_ll.append(-ca.log(xj) - s[j])
        energy += float(scheme.B[j]) * h * smooth_soc_rate_W(ph["battery_power_W"], cfg.battery.rated_power_W,
                                                           cfg.battery.peukert_exponent)
    g = [*rows_i, *rows_v, *rows_lu, *rows_ll, (tb - ta) - (dwell + h) / t_scale, acc]
    if cvt:
        g.append(rate)
    f = inv_e * energy + w_time * h + (reg * h * rate**2 if cvt else 0.0)
    w = [va, vb, ta, tb] + ([xa, xb] + [s[j] for j in range(d)] if cvt else []) + [ip[j] for j in range(d)]
    return ca.Function("route_interval", [ca.vertcat(*w), q, weights], [ca.vertcat(*g), f])


@dataclass
class RouteNlp(TR.Transcription):
    """The route NLP: a :class:`cvtplan.ocp.formulation.transcription.Transcription` whose structure has
    no planner blocks but a global graph of its own interval blocks and an empty border
    (:func:`cvtplan.ocp.solvers.solve.solve` gives it to the interior method as a band,
    :mod:`cvtplan.ocp.solvers.bordered_nlp`, IPOPT as fallback), plus its variable map."""

    index: dict
    n: int
    cvt: bool
    t_scale_s: float

    @property
    def layout(self):
        return types.SimpleNamespace(size=int(self.lbx.size))


def variable_index(n: int, d: int, cvt: bool) -> dict:
    """Positions of the variables: v (n+1), t (n+1), [x (n+1), s (d, n)], ip (d, n)."""
    idx, start = {}, 0
    for name, size in (("v", n + 1), ("t", n + 1)) + ((("x", n + 1), ("s", d * n)) if cvt else ()) + (("ip", d * n),):
        idx[name] = np.arange(start, start + size)
        start += size
    idx["size"] = start
    return idx


_NLP_CACHE: dict = {}
#: Per-interval data (ds, dwell, terrain k and b, grade) and shared weights of the interval function.
_NQ, _NW = 5, 4


def build_route_nlp(cfg: Configuration, scheme: CollocationScheme, mesh: RouteMesh, vmax: np.ndarray,
                    route: Route, energy_scale_J: float, t_scale_s: float, time_weight_W: float,
                    budget_s: float | None, windows: bool = True, rate_regularisation: float = TR.RATE_REGULARISATION,
                    duration_guess_s: float = 1.0, expand: bool = False) -> RouteNlp:
    """The NLP of one robot over ``mesh`` (module docstring); ``vmax`` per knot."""
    t0 = time.perf_counter()
    d, n, cvt = scheme.degree, mesh.n, cfg.has_cvt
    current_scale_A = 10.0
    key = (cfg, scheme.scheme, d, n, expand)
    hit = _NLP_CACHE.get(key)
    idx = variable_index(n, d, cvt)
    if hit is None:
        loc = _interval_function(cfg, scheme, current_scale_A)
        sym = ca.SX if expand else ca.MX
        X = sym.sym("x", idx["size"])
        p_flat = sym.sym("p", _NQ * n + _NW)
        P, WT = ca.reshape(p_flat[:_NQ * n], _NQ, n), p_flat[_NQ * n:]
        iw = [idx["v"][:-1][None, :], idx["v"][1:][None, :], idx["t"][:-1][None, :], idx["t"][1:][None, :]]
        if cvt:
            iw += [idx["x"][:-1][None, :], idx["x"][1:][None, :], idx["s"].reshape(d, n, order="F")]
        iw.append(idx["ip"].reshape(d, n, order="F"))
        iw = np.vstack(iw)
        ngl = int(loc.size1_out(0))
        if expand:   # one SX graph; CasADi differentiates it (the reference)
            W = ca.reshape(X[iw.ravel(order="F").tolist()], iw.shape[0], n)
            G, F = loc.map(n, "serial")(W, P, WT)
            nlp, functions = {"x": X, "p": p_flat, "f": ca.sum2(F), "g": ca.vec(G)}, {}
        else:        # the planner's interval blocks, mapped and scattered (ocp.formulation.transcription)
            blocks = TR.interval_blocks(loc)
            ig = np.arange(ngl * n).reshape(ngl, n, order="F")   # interval k's rows follow interval k-1's
            lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ngl * n)
            f, g, f2, g2, grad_f, jac_g, hess_l = TR.assemble_blocks([TR.BlockPiece(blocks, n, iw, ig, P, WT)],
                                                                     X, lf, lg, ngl * n)
            nlp = {"x": X, "p": p_flat, "f": f, "g": g}
            functions = TR.ipopt_functions(X, p_flat, lf, lg, f2, grad_f, g2, jac_g, hess_l)
        # no variable is shared by every interval: a plain band for the interior method
        # (:mod:`cvtplan.ocp.solvers.bordered_nlp`; time continuity is an equality row)
        hit = types.SimpleNamespace(nlp=nlp, functions=functions, solvers={}, blocks=None, ng=ngl * n,
                                    rows_per=ngl, banded=False, border=None if expand else np.zeros(0, dtype=np.int64))
        while len(_NLP_CACHE) >= 16:  # a few structures kept (both robots, Pareto, MPC windows reuse them)
            _NLP_CACHE.pop(next(iter(_NLP_CACHE)))
        _NLP_CACHE[key] = hit
    st = hit
    # time-weight term: W h / E_scale on every interval sums to W (trip - dwell) / E_scale
    terrain_k = np.array([t.k_m_s2 for t in mesh.terrain])
    terrain_b = np.array([t.b_m2_s3 for t in mesh.terrain])
    q = np.vstack([mesh.interval_m, mesh.dwell_s[:-1], terrain_k, terrain_b, mesh.grade_percent])
    weights = [1.0 / energy_scale_J, time_weight_W / energy_scale_J, t_scale_s,
               rate_regularisation / max(duration_guess_s, 1e-9)]
    lbx, ubx = np.full(idx["size"], -np.inf), np.full(idx["size"], np.inf)
    lbx[idx["v"]], ubx[idx["v"]] = mesh.vmin, np.minimum(mesh.vmax, vmax)
    lbx[idx["t"]], ubx[idx["t"]] = 0.0, np.inf
    lbx[idx["t"][0]] = ubx[idx["t"][0]] = 0.0
    end_dwell = float(mesh.dwell_s[-1])
    if budget_s is not None:
        ubx[idx["t"][-1]] = (budget_s - end_dwell) / t_scale_s
    if windows:
        for k in np.flatnonzero(mesh.stop >= 0):
            st_ = route.stops[mesh.stop[k]]
            if st_.arrive_after_s is not None:
                lbx[idx["t"][k]] = st_.arrive_after_s / t_scale_s
            if st_.arrive_before_s is not None:
                ubx[idx["t"][k]] = min(ubx[idx["t"][k]], st_.arrive_before_s / t_scale_s)
    imax = cfg.motor.max_current_A / current_scale_A
    lbx[idx["ip"]], ubx[idx["ip"]] = 0.0, imax
    if cvt:
        rmin, rmax = cfg.ratio_bounds
        lbx[idx["x"]], ubx[idx["x"]] = rmin, rmax
        lbx[idx["s"]] = 0.0
        ubx[idx["s"]] = max(abs(np.log(rmin)), abs(np.log(rmax)))
    r = st.rows_per
    lg, ug = np.full((r, n), -np.inf), np.zeros((r, n))
    npt = (4 if cvt else 2) * d
    lg[npt, :] = 0.0                                          # time continuity (equality)
    lg[npt + 1, :], ug[npt + 1, :] = -route.max_decel_m_s2, route.max_accel_m_s2
    if cvt:
        rate = cfg.cvt.max_ratio_rate_per_s
        lg[npt + 2, :], ug[npt + 2, :] = -rate, rate
    return RouteNlp(st, np.concatenate([q.ravel(order="F"), weights]), lbx, ubx, lg.ravel(order="F"), ug.ravel(order="F"),
                    energy_scale_J, time.perf_counter() - t0, idx, n, cvt, t_scale_s)


# ------------------------------------------------------------------------------- solution
@dataclass(frozen=True)
class RouteSolution:
    """One robot's NLP optimum on the mesh: knot speeds, times and ratios."""

    speed_m_s: np.ndarray
    time_s: np.ndarray          # passing time at each knot (arrival, before a dwell)
    ratio: np.ndarray | None
    trip_time_s: float
    objective: float
    status: str
    success: bool
    iterations: int
    solve_s: float
    build_s: float
    variables: int
    x: np.ndarray


def _guess(cfg: Configuration, mesh: RouteMesh, vmax: np.ndarray, route: Route, budget_s: float | None,
           nlp: RouteNlp, scheme: CollocationScheme) -> np.ndarray:
    """A start: 70 % of each knot's max speed, ramped at 80 % of the acceleration limits
    next to rest knots, faster (up to the limits) while the trip would overrun the budget."""
    s = mesh.distance_m
    rest_s = s[mesh.rest]
    acc = 0.8 * min(route.max_accel_m_s2, route.max_decel_m_s2)
    dist = np.min(np.abs(s[:, None] - rest_s[None, :]), axis=1)
    ramp = np.sqrt(2 * acc * dist)
    top = np.minimum(mesh.vmax, vmax)
    frac = 0.7
    for _ in range(12):
        v = np.where(mesh.rest, 0.0, np.clip(np.minimum(frac * top, ramp), mesh.vmin, top))
        h = 2 * mesh.interval_m / (v[:-1] + v[1:])
        t = np.concatenate([[0.0], np.cumsum(h + mesh.dwell_s[:-1])])
        if budget_s is None or t[-1] + mesh.dwell_s[-1] <= 0.97 * budget_s or frac >= 0.999:
            break
        frac = min(0.999, frac + 0.5 * (1 - frac))
    x = np.zeros(nlp.index["size"])
    x[nlp.index["v"]] = v
    x[nlp.index["t"]] = t / nlp.t_scale_s
    # physics at the points for the epigraph starts
    md = _mission_data(mesh, v, t, "guess")
    pts = point_data(cfg, md, scheme.tau)
    if cfg.has_cvt:
        vp = np.maximum(v, SPEED_FLOOR_M_S)
        f0 = PT.traction_force_N(cfg, types.SimpleNamespace(
            k_m_s2=np.array([mesh.terrain[min(k, mesh.n - 1)].k_m_s2 for k in range(mesh.n + 1)]),
            b_m2_s3=np.array([mesh.terrain[min(k, mesh.n - 1)].b_m2_s3 for k in range(mesh.n + 1)])),
            vp, 0.0, np.concatenate([mesh.grade_percent, mesh.grade_percent[-1:]]))
        xr, _ = QS.optimal_ratio_for_force(cfg, vp, f0, 0.0, refine=False)
        xr = np.clip(xr, *cfg.ratio_bounds)
        x[nlp.index["x"]] = xr
        xc = xr[None, :-1] + scheme.tau[:, None] * np.diff(xr)[None, :]
        ev = evaluate(cfg, scheme, _points_only(md, mesh)(pts), xc, 0.0)
        x[nlp.index["s"]] = np.abs(np.log(xc)).ravel(order="F")
    else:
        ev = evaluate(cfg, scheme, _points_only(md, mesh)(pts), 1.0, 0.0)
    x[nlp.index["ip"]] = (np.minimum(ev.quantities["motor_current_A"], cfg.motor.max_current_A) / 10.0).ravel(order="F")
    return np.clip(x, nlp.lbx, nlp.ubx)


def _points_only(md, mesh):
    """The point data of the moving intervals (a guess's dwell intervals dropped)."""
    moving = _moving_intervals(mesh)

    def pick(pts):
        return dataclasses.replace(pts, **{k: getattr(pts, k)[:, moving] for k in
                                           ("time_s", "speed_m_s", "accel_m_s2", "traction_force_N", "moving")},
                                   interval_s=pts.interval_s[moving])
    return pick


def _moving_intervals(mesh: RouteMesh) -> np.ndarray:
    """Column positions of the mesh intervals among the profile's intervals (dwells between)."""
    cols, c = [], 0
    for k in range(mesh.n):
        if mesh.dwell_s[k] > 0:
            c += 1
        cols.append(c)
        c += 1
    return np.array(cols)


def profile_arrays(mesh: RouteMesh, v: np.ndarray, t: np.ndarray):
    """The speed profile at the knots with each stop's dwell as a standstill interval:
    (time, distance, speed, terrain, grade) per sample."""
    ts, ss, vs, ters, grades = [], [], [], [], []
    for k in range(mesh.n + 1):
        ter_k = mesh.terrain[min(k, mesh.n - 1)]
        gr_k = float(mesh.grade_percent[min(k, mesh.n - 1)])
        ts.append(float(t[k]))
        ss.append(float(mesh.distance_m[k]))
        vs.append(float(v[k]))
        ters.append(ter_k)
        grades.append(gr_k)
        if mesh.dwell_s[k] > 0:
            ts.append(float(t[k] + mesh.dwell_s[k]))
            ss.append(float(mesh.distance_m[k]))
            vs.append(0.0)
            ters.append(ter_k)
            grades.append(gr_k)
    return np.array(ts), np.array(ss), np.array(vs), ters, np.array(grades)


def _mission_data(mesh: RouteMesh, v, t, name: str) -> MissionData:
    ts, _, vs, ters, grades = profile_arrays(mesh, v, t)
    return MissionData(name, ts, vs, tuple(ters), grades)


def route_scales(cfg: Configuration, route: Route, mesh: RouteMesh, vmax_knot: np.ndarray, options: RouteOptions,
                 budget_s: float | None, windows: bool = True) -> tuple[float, float]:
    """(energy scale J, time scale s) of the NLP over ``mesh``: the energy and duration of a
    first guess.  They weigh the ratio-rate regularisation against the energy, so a window
    of the route (:mod:`cvtplan.ocp.controllers.route_mpc`) passes the whole route's."""
    scheme = collocation_scheme(options.scheme, options.degree)
    v_guess = np.where(mesh.rest, 0.0, np.clip(0.7 * np.minimum(mesh.vmax, vmax_knot), mesh.vmin, None))
    h_guess = 2 * mesh.interval_m / np.maximum(v_guess[:-1] + v_guess[1:], 1e-9)
    t_scale = float(np.sum(h_guess) + np.sum(mesh.dwell_s))
    probe = build_route_nlp(cfg, scheme, mesh, vmax_knot, route, 1.0, t_scale, 0.0, None, windows,
                            expand=options.expand)
    x_probe = _guess(cfg, mesh, vmax_knot, route, budget_s, probe, scheme)
    return max(_energy_of(cfg, scheme, mesh, probe, x_probe), 1.0), t_scale


def window_mesh(mesh: RouteMesh, k0: int, k1: int) -> RouteMesh:
    """Knots ``k0..k1`` of ``mesh`` (intervals k0..k1-1) as a mesh of their own, every
    knot's bounds, dwell and stop kept (a receding-horizon window)."""
    if not 0 <= k0 < k1 <= mesh.n:
        raise ValueError(f"window_mesh: knots {k0}..{k1} outside 0..{mesh.n}")
    kn, iv = slice(k0, k1 + 1), slice(k0, k1)
    return RouteMesh(mesh.distance_m[kn], mesh.interval_m[iv], mesh.leg[iv], mesh.rest[kn], mesh.dwell_s[kn],
                     mesh.stop[kn], mesh.vmin[kn], mesh.vmax[kn], mesh.grade_percent[iv], mesh.terrain[iv])


def solve_route(cfg: Configuration, route: Route, mesh: RouteMesh, vmax_knot: np.ndarray, options: RouteOptions,
                budget_s: float | None, time_weight_W: float, fastest: bool = False, windows: bool = True,
                warm: RouteSolution | None = None, scales: tuple[float, float] | None = None,
                adjust=None, x0: np.ndarray | None = None) -> RouteSolution:
    """One robot's optimum over ``mesh``; ``fastest``: the minimum trip time instead.

    ``scales`` (energy J, time s) replace :func:`route_scales` of ``mesh``; ``adjust(nlp)``
    edits the bounds ``nlp.lbx``/``nlp.ubx`` (in the NLP's variables, ``nlp.index``,
    times divided by ``nlp.t_scale_s``) before the solve; ``x0`` is a start in those
    variables (clipped to the bounds).  The last three are the receding-horizon window's
    (:mod:`cvtplan.ocp.controllers.route_mpc`): start state, window-end bounds."""
    scheme = collocation_scheme(options.scheme, options.degree)
    e_scale, t_scale = scales if scales is not None else \
        route_scales(cfg, route, mesh, vmax_knot, options, budget_s, windows)
    if fastest:
        w_eff = e_scale / t_scale / _FASTEST_ENERGY_WEIGHT
        nlp = build_route_nlp(cfg, scheme, mesh, vmax_knot, route, e_scale, t_scale, w_eff, None, windows,
                              options.rate_regularisation, t_scale, options.expand)
    else:
        nlp = build_route_nlp(cfg, scheme, mesh, vmax_knot, route, e_scale, t_scale, time_weight_W, budget_s,
                              windows, options.rate_regularisation, t_scale, options.expand)
    if adjust is not None:
        adjust(nlp)
    if x0 is None:
        x0 = _guess(cfg, mesh, vmax_knot, route, budget_s, nlp, scheme) if warm is None else warm.x
    x0 = np.clip(x0, nlp.lbx, nlp.ubx)
    out = solve(nlp, x0, dataclasses.replace(options.solver, progress=options.progress))
    xs = out.x
    v = xs[nlp.index["v"]]
    t = xs[nlp.index["t"]] * t_scale
    ratio = xs[nlp.index["x"]] if cfg.has_cvt else None
    return RouteSolution(v, t, ratio, float(t[-1] + mesh.dwell_s[-1]), out.objective, out.status, out.success,
                         out.iterations, out.solve_s, nlp.build_s + out.setup_s, out.variables, xs)


def _energy_of(cfg, scheme, mesh, nlp, x) -> float:
    v = x[nlp.index["v"]]
    t = x[nlp.index["t"]] * nlp.t_scale_s
    md = _mission_data(mesh, v, t, "probe")
    pts = point_data(cfg, md, scheme.tau)
    return evaluate(cfg, scheme, pts, 1.0 if not cfg.has_cvt else 1.0, 0.0).battery_energy_J


# ---------------------------------------------------------------------------------- plan
@dataclass(frozen=True)
class RouteRobot:
    """One robot over the route with its own optimal speed profile.

    ``mission`` is that profile as a speed mission (the knots, dwells as standstill
    intervals); ``evaluation`` the exact physics on it (for the CVT: the ratio schedule of
    :func:`cvtplan.ocp.plan.plan` on ``mission``, ``plan``); ``solution`` the route NLP's
    optimum (speeds, times and, for the CVT, the NLP's own ratios).
    """

    name: str
    config: Configuration
    mission: Mission
    mission_data: MissionData
    distance_m: np.ndarray      # per profile sample
    evaluation: Evaluation
    solution: RouteSolution
    plan: object | None         # PlanResult (CVT) or None (direct drive)
    feasible: bool

    @property
    def trip_time_s(self) -> float:
        return float(self.mission_data.time_s[-1])

    @property
    def battery_energy_J(self) -> float:
        return self.evaluation.battery_energy_J

    @property
    def knot_ratio(self) -> np.ndarray:
        return np.ones(self.mission_data.time_s.size) if self.plan is None else self.plan.knot_ratio

    def speed_profile(self) -> dict:
        return {"time_s": self.mission_data.time_s.tolist(), "distance_m": self.distance_m.tolist(),
                "speed_m_s": self.mission_data.speed_m_s.tolist()}


@dataclass(frozen=True)
class RouteResult:
    route: Route
    params: Parameters
    mesh: RouteMesh
    cvt: RouteRobot
    direct: RouteRobot
    options: RouteOptions
    pareto: dict | None = None

    @property
    def saving_percent(self) -> float | None:
        ed = self.direct.battery_energy_J
        if not (self.cvt.feasible and self.direct.feasible) or ed <= 0:
            return None
        return 100.0 * (ed - self.cvt.battery_energy_J) / ed

    def objective_J(self, robot: str) -> float:
        r = getattr(self, robot)
        return r.battery_energy_J + self.route.time_weight_W * r.trip_time_s

    def to_dict(self) -> dict:
        """plan.json for a route (docs/outputs.md, section routes)."""
        rt = self.route

        def robot(r: RouteRobot) -> dict:
            ev = r.evaluation
            out = {"battery_energy_J": ev.battery_energy_J, "battery_energy_Wh": ev.battery_energy_J / 3600.0,
                   "electrical_energy_J": ev.electrical_energy_J, "feasible": r.feasible,
                   "trip_time_s": r.trip_time_s,
                   "objective_J": r.battery_energy_J + rt.time_weight_W * r.trip_time_s,
                   "mean_speed_m_s": rt.length_m / max(r.trip_time_s - rt.dwell_s, 1e-300),
                   "peak_motor_voltage_V": float(np.max(ev.quantities["motor_voltage_V"])),
                   "peak_motor_current_A": float(np.max(ev.quantities["motor_current_A"])),
                   "speed_profile": r.speed_profile(),
                   "route_nlp": {"status": r.solution.status, "iterations": r.solution.iterations,
                                 "solve_s": r.solution.solve_s, "build_s": r.solution.build_s,
                                 "variables": r.solution.variables, "objective_J": r.solution.objective},
                   **r.config.resolved()}
            if r.plan is not None:
                out["ratio_schedule"] = {"time_s": r.mission_data.time_s.tolist(), "ratio": r.knot_ratio.tolist()}
            return out

        doc = {
            "parameters": self.params.to_dict(),
            "mission": {"name": rt.name, "kind": "route", "trip_time_s": self.cvt.trip_time_s,
                        "distance_m": rt.length_m, "duration_s": self.cvt.trip_time_s,
                        "legs": len(rt.legs), "stops": len(rt.stops), "dwell_s": rt.dwell_s,
                        "time_budget_s": rt.time_budget_s, "time_weight_W": rt.time_weight_W,
                        "max_accel_m_s2": rt.max_accel_m_s2, "max_decel_m_s2": rt.max_decel_m_s2},
            "cvt": robot(self.cvt),
            "direct": robot(self.direct),
            "saving_percent": self.saving_percent,
            "mesh": {"intervals": self.mesh.n, "max_interval_m": self.options.max_interval_m,
                     "min_interval_m": self.options.min_interval_m, "scheme": self.options.scheme,
                     "degree": self.options.degree},
        }
        if self.pareto is not None:
            doc["pareto"] = self.pareto
        return doc


def _robot_result(name: str, cfg: Configuration, route: Route, mesh: RouteMesh, sol: RouteSolution,
                  params: Parameters, options: RouteOptions) -> RouteRobot:
    ts, ss, vs, ters, grades = profile_arrays(mesh, sol.speed_m_s, sol.time_s)
    try:
        mission = Mission(f"{route.name} ({name} speed profile)", ts, vs, [t.name for t in ters], grades)
    except InputError as e:   # the route's limits (missions.route, check_route_size) exclude this: a bug
        raise RuntimeError(f"{route.source}: the planned speed profile of {name} is not a valid mission "
                           f"({e})") from e
    md = MissionData(mission.name, ts, vs, tuple(ters), grades)
    scheme = collocation_scheme(options.scheme, options.degree)
    if cfg.has_cvt:
        from cvtplan.ocp.options import PlanOptions
        from cvtplan.ocp.plan import plan
        res = plan(md, params, PlanOptions(scheme=options.scheme, degree=options.degree, refine=1,
                                           max_interval_s=math.inf, tol=None, solver=options.solver,
                                           rate_regularisation=options.rate_regularisation))
        return RouteRobot(name, cfg, mission, res.mission, ss, res.cvt, sol, res, bool(res.cvt_feasible))
    pts = point_data(cfg, md, scheme.tau)
    ev = evaluate(cfg, scheme, pts, 1.0, 0.0)
    return RouteRobot(name, cfg, mission, md, ss, ev, sol, None, bool(ev.feasible.all()))


def _kinematic_min_time(mesh: RouteMesh, vmax_knot: np.ndarray, route: Route) -> float:
    """A lower bound on the trip time: the speed limits and the acceleration limits alone."""
    v = np.minimum(mesh.vmax, vmax_knot)
    for _ in range(2):   # forward (acceleration) and backward (deceleration) passes
        for k in range(1, v.size):
            v[k] = min(v[k], math.sqrt(v[k - 1] ** 2 + 2 * route.max_accel_m_s2 * mesh.interval_m[k - 1]))
        for k in range(v.size - 2, -1, -1):
            v[k] = min(v[k], math.sqrt(v[k + 1] ** 2 + 2 * route.max_decel_m_s2 * mesh.interval_m[k]))
    return float(np.sum(2 * mesh.interval_m / np.maximum(v[:-1] + v[1:], 1e-300)) + np.sum(mesh.dwell_s))


def fastest_trip(cfg: Configuration, route: Route, mesh: RouteMesh, vmax_knot, options: RouteOptions,
                 windows: bool = False) -> RouteSolution:
    """The minimum trip time of ``cfg`` over the route (the NLP with the trip time as the
    objective, no budget; ``windows`` False: the stops' arrival windows left out)."""
    sol = solve_route(cfg, route, mesh, vmax_knot, options, None, 0.0, fastest=True, windows=windows)
    if not sol.success:
        raise InfeasibleError(route.where(f"no trip over the route within the limits was found ({cfg.name}: "
                                          + failure_advice(cfg, route, mesh, sol, options) + ")"))
    return sol


_LABELS = {"cvt": "the CVT robot", "direct": "direct drive"}


def binding_limit(cfg: Configuration, route: Route, mesh: RouteMesh, sol: RouteSolution,
                  options: RouteOptions) -> str | None:
    """Which of ``cfg``'s own limits the solver's last point breaks most, relatively, with
    where (the leg) and what to relax: the motor voltage (eq. 9) or current of the exact
    physics on that point (:func:`solution_evaluation`), or, for the CVT, its ratio rate;
    None when it breaks none (the solver failed for another reason) or the point is not
    finite."""
    if not (np.all(np.isfinite(sol.speed_m_s)) and np.all(np.isfinite(sol.time_s))
            and np.all(np.diff(sol.time_s) > 0)):
        return None
    scheme = collocation_scheme(options.scheme, options.degree)
    with np.errstate(all="ignore"):
        ev = solution_evaluation(cfg, scheme, mesh, sol.speed_m_s, sol.time_s, sol.ratio)
    moving = _moving_intervals(mesh)
    m = cfg.motor
    found = []   # (relative excess, text, key)
    for q, lim, unit, key in (("motor_voltage_V", m.max_voltage_V, "V", "motor.max_voltage_V"),
                              ("motor_current_A", m.max_current_A, "A", "motor.max_current_A")):
        vals = np.asarray(ev.quantities[q], float)[:, moving]
        if not np.isfinite(lim) or not np.all(np.isfinite(vals)):
            continue
        col = int(np.argmax(vals.max(axis=0)))
        j = int(np.argmax(vals[:, col]))
        peak = float(vals[j, col])
        speed = float(sol.speed_m_s[col] + scheme.tau[j] * (sol.speed_m_s[col + 1] - sol.speed_m_s[col]))
        if peak > lim * (1 + 1e-6):
            found.append((peak / lim - 1, f"{q.split('_')[1]} {peak:.4g} {unit} > {key.split('.')[1]} {lim:g} {unit} "
                                          f"on leg[{int(mesh.leg[col])}] at {speed:.3g} m/s", key,
                          int(mesh.leg[col]), speed))
    if cfg.has_cvt and sol.ratio is not None:
        rate = np.abs(np.diff(sol.ratio) / np.diff(sol.time_s))
        lim = cfg.cvt.max_ratio_rate_per_s
        k = int(np.argmax(rate))
        if np.isfinite(lim) and rate[k] > lim * (1 + 1e-6):
            found.append((rate[k] / lim - 1, f"CVT ratio rate {rate[k]:.4g} /s > max_ratio_rate_per_s {lim:g} /s "
                                             f"on leg[{int(mesh.leg[k])}]", "cvt.max_ratio_rate_per_s",
                          int(mesh.leg[min(k, mesh.n - 1)]), None))
    if not found:
        return None
    _, text, key, leg, speed = max(found, key=lambda x: x[0])
    fast = speed is not None and speed >= 0.9 * route.legs[leg].max_speed_m_s
    return (f"the limit {_LABELS.get(cfg.name, cfg.name)} breaks at the solver's last point: "
            + ("motor " if not key.startswith("cvt") else "") + text + f"; relax {key}"
            + (f", or lower leg[{leg}].max_speed_m_s" if fast else ""))


def failure_advice(cfg: Configuration, route: Route, mesh: RouteMesh, sol: RouteSolution,
                   options: RouteOptions) -> str:
    """Why a route NLP of ``cfg`` failed, in words: the solver's status, and for an
    infeasible problem the limit of this robot that binds (:func:`binding_limit`) instead
    of the generic list (direct drive has no ``cvt.max_ratio_rate_per_s`` to relax)."""
    status = describe_status(sol.status, options.solver.max_iter)
    if sol.status in ("Infeasible_Problem_Detected", "Restoration_Failed"):
        why = binding_limit(cfg, route, mesh, sol, options)
        if why is not None:
            return f"IPOPT returned {sol.status.replace('_', ' ').lower()}: {why}"
        if not cfg.has_cvt:
            status = status.replace("relax cvt.max_ratio_rate_per_s, motor.max_voltage_V or motor.max_current_A",
                                    "relax motor.max_voltage_V or motor.max_current_A")
    return status


def knot_vmax(mesh: RouteMesh, leg_vmax: np.ndarray) -> np.ndarray:
    """Per knot the max speed of a robot: the tighter of the two legs' (``leg_vmax``) beside it."""
    left = np.concatenate([[mesh.leg[0]], mesh.leg])
    right = np.concatenate([mesh.leg, [mesh.leg[-1]]])
    return np.minimum(leg_vmax[left], leg_vmax[right])


def _infeasible_message(route: Route, budget: float | None, fast: dict, label: dict,
                        key: str = "time_budget_s") -> str:
    """Why no plan exists: the budget against each robot's fastest trip, or a stop's window."""
    if budget is not None:
        worst = max(fast, key=lambda r: fast[r].trip_time_s)
        if budget < fast[worst].trip_time_s * (1 + 1e-6):
            return route.where(f"{key} = {budget:g}: shorter than the fastest feasible trip, "
                               + ", ".join(f"{fast[r].trip_time_s:.6g} s for {label[r]}" for r in fast)
                               + " (stops' dwell included)")
    for r, sol in fast.items():
        for j, st in enumerate(route.stops):
            if st.arrive_before_s is not None:
                earliest = _arrival(route, sol, j)
                if st.arrive_before_s < earliest * (1 - 1e-9):
                    return route.where(f"stop[{j}].arrive_before_s = {st.arrive_before_s:g}: cannot be met: the "
                                       f"earliest arrival of {label[r]} there is {earliest:.6g} s")
    return route.where("the arrival windows and the time budget cannot all be met "
                       + "(fastest trips: " + ", ".join(f"{label[r]} {fast[r].trip_time_s:.6g} s" for r in fast)
                       + "): widen a window or the budget")


_ARRIVALS: dict = {}


def _arrival(route: Route, sol: RouteSolution, stop_index: int) -> float:
    return _ARRIVALS[id(sol)][stop_index]


def plan_route(route: Route, params: Parameters, options: RouteOptions = RouteOptions(),
               time_budget_s: float | None = None, pareto_points: int = 0) -> RouteResult:
    """Both robots over ``route``, each with its own optimal speed profile (module docstring).

    ``time_budget_s`` overrides the route's.  ``pareto_points`` > 1 adds the energy against
    trip-time front of both robots (:func:`pareto_front`)."""
    check_route_size(route, options)
    if params.robot.regenerative_braking:
        raise InputError("robot.regenerative_braking = true: the planner does not model charging the battery")
    key = "time_budget_s" if time_budget_s is None else "--time-budget"
    route = route.with_budget(time_budget_s, f"--time-budget {time_budget_s!r}")
    budget = route.time_budget_s
    configs = resolve(params)
    label = {"cvt": "the CVT robot", "direct": "direct drive"}
    vmax_leg = {r: clipped_limits(route, configs[r], params, label[r], options.warn) for r in ("cvt", "direct")}
    mesh = route_mesh(route, configs, params, options)
    vmax = {r: knot_vmax(mesh, vmax_leg[r]) for r in vmax_leg}
    if budget is not None:
        lower = min(_kinematic_min_time(mesh, vmax[r], route) for r in vmax)
        if budget < lower:   # certainly infeasible: say how fast it can be done
            fast = {r: _fastest_with_arrivals(configs[r], route, mesh, vmax[r], options) for r in vmax}
            raise InputError(_infeasible_message(route, budget, fast, label, key))
    sols = {}
    for r in ("cvt", "direct"):
        if options.progress:
            options.progress(f"cvtplan: route {route.name!r}: planning speed"
                           + (" and ratio" if r == "cvt" else "") + f" for {label[r]} ({mesh.n} intervals)")
        sol = solve_route(configs[r], route, mesh, vmax[r], options, budget, route.time_weight_W)
        if not sol.success:
            fast = {q: _fastest_with_arrivals(configs[q], route, mesh, vmax[q], options) for q in vmax}
            msg = _infeasible_message(route, budget, fast, label, key)
            if "cannot all be met" not in msg or sol.status == "Infeasible_Problem_Detected":
                raise InputError(msg)
            raise InfeasibleError(route.where(f"{label[r]}: " + failure_advice(configs[r], route, mesh, sol, options)))
        sols[r] = sol
    robots = {r: _robot_result(r, configs[r], route, mesh, sols[r], params, options) for r in sols}
    res = RouteResult(route, params, mesh, robots["cvt"], robots["direct"], options)
    if pareto_points:
        res = dataclasses.replace(res, pareto=pareto_front(route, params, options, pareto_points, mesh=mesh,
                                                           configs=configs, vmax=vmax))
    return res


def plan_route_robot(route: Route, params: Parameters, robot: str,
                     options: RouteOptions = RouteOptions(), warn: bool = True) -> RouteRobot:
    """One robot (``"cvt"`` or ``"direct"``) over ``route``, exactly as :func:`plan_route`
    plans it (the same mesh of both robots' configurations, clipped limits, NLP and the
    ratio sub-problem by :func:`cvtplan.ocp.plan.plan`), without planning the other robot:
    the bilevel co-design of :mod:`cvtplan.ocp.studies.optimize` re-plans a route this way
    at every trial design.  Errors as :func:`plan_route` (InputError for a budget or window
    the robot cannot meet, naming the fastest trip); ``warn`` False: no warning for a
    clipped speed limit."""
    check_route_size(route, options)
    if params.robot.regenerative_braking:
        raise InputError("robot.regenerative_braking = true: the planner does not model charging the battery")
    configs = resolve(params)
    label = {"cvt": "the CVT robot", "direct": "direct drive"}[robot]
    vmax_leg = clipped_limits(route, configs[robot], params, label, options.warn if warn else None)
    mesh = route_mesh(route, configs, params, options)
    vmax = knot_vmax(mesh, vmax_leg)
    budget = route.time_budget_s
    if budget is not None and budget < _kinematic_min_time(mesh, vmax, route):
        fast = {robot: _fastest_with_arrivals(configs[robot], route, mesh, vmax, options)}
        raise InputError(_infeasible_message(route, budget, fast, {robot: label}, "time_budget_s"))
    sol = solve_route(configs[robot], route, mesh, vmax, options, budget, route.time_weight_W)
    if not sol.success:
        fast = {robot: _fastest_with_arrivals(configs[robot], route, mesh, vmax, options)}
        msg = _infeasible_message(route, budget, fast, {robot: label}, "time_budget_s")
        if "cannot all be met" not in msg or sol.status == "Infeasible_Problem_Detected":
            raise InputError(msg)
        raise InfeasibleError(route.where(f"{label}: " + failure_advice(configs[robot], route, mesh, sol, options)))
    return _robot_result(robot, configs[robot], route, mesh, sol, params, options)


def _fastest_with_arrivals(cfg, route, mesh, vmax, options) -> RouteSolution:
    sol = fastest_trip(cfg, route, mesh, vmax, options, windows=False)
    _ARRIVALS[id(sol)] = {int(mesh.stop[k]): float(sol.time_s[k]) for k in np.flatnonzero(mesh.stop >= 0)}
    return sol


def pareto_front(route: Route, params: Parameters, options: RouteOptions, points: int, mesh=None, configs=None,
                 vmax=None) -> dict:
    """``points`` optima of energy against trip time for each robot: the robot's fastest trip
    itself (:func:`fastest_trip`, the trip a too-short budget's error names), then budgets
    spaced evenly from there to the trip time of its unbudgeted energy optimum (time weight
    0), each solved warm from the previous.  Returns
    ``{"cvt": [{"trip_time_s", "battery_energy_J"}, ...], "direct": [...]}`` in growing
    trip time (the energies are the exact re-evaluation of each optimum)."""
    if not (isinstance(points, int) and 2 <= points <= 200):
        raise InputError(f"--pareto {points!r}: must be an integer from 2 to 200")
    configs = configs or resolve(params)
    route = dataclasses.replace(route, time_budget_s=None, time_weight_W=0.0)
    if mesh is None:
        label = {"cvt": "the CVT robot", "direct": "direct drive"}
        vmax_leg = {r: clipped_limits(route, configs[r], params, label[r], warn=None) for r in ("cvt", "direct")}
        mesh = route_mesh(route, configs, params, options)
        vmax = {r: knot_vmax(mesh, vmax_leg[r]) for r in vmax_leg}
    scheme = collocation_scheme(options.scheme, options.degree)
    out = {}
    for r in ("cvt", "direct"):
        cfg = configs[r]
        fast = fastest_trip(cfg, route, mesh, vmax[r], options, windows=True)
        free = solve_route(cfg, route, mesh, vmax[r], options, None, 0.0)
        t_hi = max(free.trip_time_s, fast.trip_time_s * 1.004)
        # the front starts at the fastest trip (its budgeted NLP would sit on the edge of
        # feasibility): the minimum-time optimum is that point, its energy the least at that time
        rows = [{"trip_time_s": fast.trip_time_s, "battery_energy_J": solution_energy(cfg, scheme, mesh, fast)}]
        warm = fast
        for T in np.linspace(fast.trip_time_s, t_hi, points)[1:]:
            sol = free if t_hi <= T else solve_route(cfg, route, mesh, vmax[r], options, float(T), 0.0, warm=warm)
            if not sol.success:
                continue
            warm = sol
            rows.append({"trip_time_s": sol.trip_time_s, "battery_energy_J": solution_energy(cfg, scheme, mesh, sol)})
        out[r] = rows
    return out


def solution_energy(cfg, scheme, mesh, sol: RouteSolution) -> float:
    """The exact energy of an NLP optimum (its own ratios for the CVT)."""
    return solution_evaluation(cfg, scheme, mesh, sol.speed_m_s, sol.time_s, sol.ratio).battery_energy_J


def solution_evaluation(cfg: Configuration, scheme: CollocationScheme, mesh: RouteMesh, speed_m_s: np.ndarray,
                        time_s: np.ndarray, ratio: np.ndarray | None) -> Evaluation:
    """The exact physics (:func:`cvtplan.ocp.verification.evaluate.evaluate`) of knot speeds, passing
    times and (the CVT) ratios over ``mesh``: the speed and the ratio linear in time on
    each interval, a dwell at rest holding the ratio."""
    md = _mission_data(mesh, speed_m_s, time_s, "pareto")
    pts = point_data(cfg, md, scheme.tau)
    if ratio is None:
        return evaluate(cfg, scheme, pts, 1.0, 0.0)
    ts, _, _, _, _ = profile_arrays(mesh, speed_m_s, time_s)
    knots = np.interp(ts, time_s, ratio)   # a dwell holds the ratio
    xc = knots[None, :-1] + scheme.tau[:, None] * np.diff(knots)[None, :]
    return evaluate(cfg, scheme, pts, xc, (np.diff(knots) / np.diff(ts))[None, :])


def soc_energy_J(cfg: Configuration, power_W, weights_s) -> float:
    """The Peukert energy of powers on quadrature weights (eqs. 14-16)."""
    return float(np.sum(weights_s * BAT.soc_rate_W(power_W, cfg.battery.rated_power_W, cfg.battery.peukert_exponent)))

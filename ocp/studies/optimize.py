"""``cvtplan optimize CONFIG``: each powertrain designed at its best for the user's missions.

Formulation (simultaneous co-design)
------------------------------------
The smooth design variables (``fixed_gear.ratio``, ``cvt.ratio_min``, ``cvt.ratio_max``)
are decision variables of ONE direct-collocation NLP spanning every mission of the mix.
Each mission is the planner's own transcription (:func:`cvtplan.ocp.formulation.transcription.transcribe`
of :class:`cvtplan.ocp.formulation.problem.RatioProblem`, eqs. 1-16: the same interval function, rows,
current scale, rate regularisation :data:`~cvtplan.ocp.formulation.transcription.RATE_REGULARISATION`)
with two static parameters (:class:`cvtplan.ocp.formulation.problem.StaticParameter`, as dymos'
``add_parameter(opt=True)``): the fixed gear ratio GR_F and the robot mass m, inputs of every
interval.  :class:`cvtplan.ocp.formulation.transcription.JointNlp` joins the missions' transcriptions into
one NLP sharing GR_F and m; the direct-drive robot is the same transcription without ratio
variables (ratio 1).  Mission k's objective is the planner's with the energy scale T_k P_s
(P_s = 10 % of the battery's rated power, at least 1 W), weighted by its share w_k, so the
sum is the mix's mean power / P_s plus the planner's regularisation.  The mass depends on
the gear through the gearbox mass: the sizing fixed point of eqs. (17), (24)-(26) is an
equality row,

    m = m_base + m_extra + n m_motor(P_req(m, eta_F(GR_F))) (1 + 0.004 GR_F + 0.560),

with the motor constants held (the motor is sized by the outer loop below), so that every
trial gear is judged with the mass a plan of that gear would carry.  The CVT's ratio range
(two variables of the co-design's own) enters as rows rmin <= x_k <= rmax on every mission's
knot ratios (the ratio is linear between knots, so knots suffice); the knots' bounds are the
widest range the design bounds allow.

The co-design adds only these rows, the requirements below and the objective; the interval
derivatives are the planner's blocks (:func:`cvtplan.ocp.formulation.transcription.assemble_blocks`), and
it is solved by :func:`cvtplan.ocp.solvers.solve.solve` with the planner's solver options
(tolerance :data:`CODESIGN_TOL`): the banded interior-point method of
:mod:`cvtplan.ocp.solvers.interior` with the design variables as the dense border of the
band (:attr:`cvtplan.ocp.formulation.transcription.Nlp.border`, the Schur complement of the banded block),
IPOPT as fallback and with ``nlp_solver="ipopt"``.

Requirements are constraints of the same NLP:
  * ``top_speed_m_s`` (min v): one extra steady point at speed v on the requirement's
    terrain and grade, with its own ratio variable for the CVT (the best admissible
    ratio), under the voltage and current limits;
  * ``max_grade_percent_at`` (min g): the same point at the given speed and grade g;
  * ``mass_kg`` (max): m <= max;
  * ``endurance_h`` (min) and ``battery_energy_Wh`` (max) on a mission of the mix: a
    bound on that mission's energy.
Mission feasibility is the planner's own path constraints.  Every other requirement is
judged after the solve by :func:`cvtplan.ocp.studies.check.run_check` on the written parameter file.
The requirement values are NLP parameters, so IPOPT's ``lam_p`` is the objective's
sensitivity to each: the multiplier reported (what one unit of relaxation buys).

Integer and non-smooth variables are an outer loop: ``battery.count`` by enumeration,
``robot.design_speed_m_s`` (which re-runs the motor sizing loop of eqs. 17-26, so the
motor itself is designed) by scipy's bounded scalar search; each inner NLP is warm-started
from the last solution.

Routes as missions (bilevel): a route (:mod:`cvtplan.missions.route`) is planned by the route
OCP (:func:`cvtplan.ocp.routes.route.plan_route_robot`, each robot with its own optimal speed
profile), whose interval function is built from a numeric configuration; so with a route in
the mix the smooth design is searched by an outer bounded method (:func:`_bilevel`: scipy's
bounded Brent for one variable, bounded Powell for several) whose every evaluation solves
the speed missions' NLP with the design pinned and re-plans every route
(:func:`_bilevel_trial`).  A route counts in the mix with its design-independent
:func:`reference_duration_s`.  No multipliers come from this search.

Objectives: ``energy`` (least time-weighted mean battery state-of-charge power over the
missions, eqs. 14-16), ``mass`` (lightest robot meeting every requirement; the energy as
a small tie-break), ``endurance`` (longest endurance on the mix, the pack count a design
variable; the pack's mass beyond the parameter file's count is added to the robot mass
as ``battery.unit_mass_kg`` each, since the base mass carries the file's pack).
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from cvtplan.messages.errors import InfeasibleError, InputError, reject_unknown_keys, suggest
from cvtplan.messages.shown import short
from cvtplan.models import motor as M
from cvtplan.models import powertrain as PT
from cvtplan.models import sizing as SZ
from cvtplan.models import terrain as TER
from cvtplan.models import transmission as TR
from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, RatioProblem, StaticParameter, point_data
from cvtplan.ocp.formulation.transcription import RATE_REGULARISATION, JointNlp, transcribe
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import MAX_INTERVALS, check_interval_cap
from cvtplan.ocp.solvers.solve import solve
from cvtplan.ocp.studies import check as CK
from cvtplan.parameters import params as P
from cvtplan.parameters.params import read_toml

if TYPE_CHECKING:
    from cvtplan.missions.route import Route
    from cvtplan.ocp.routes.route import RouteOptions
    from cvtplan.ocp.studies.break_even import BreakEven

#: A progress callback: takes one message (stderr lines of the command).
Progress = Callable[[str], None]


def _quiet(msg: str) -> None:
    pass

ROBOTS = ("direct", "cvt")
OBJECTIVES = ("energy", "mass", "endurance")
#: Design variables, robots they apply to, and whether they are integers.
DESIGN_KEYS = {
    "fixed_gear.ratio": (("direct", "cvt"), False),
    "cvt.ratio_min": (("cvt",), False),
    "cvt.ratio_max": (("cvt",), False),
    "battery.count": (("direct", "cvt"), True),
    "robot.design_speed_m_s": (("direct", "cvt"), False),
}
SMOOTH_KEYS = ("fixed_gear.ratio", "cvt.ratio_min", "cvt.ratio_max")
TOP_KEYS = CK.TOP_KEYS + ("mission", "objective", "design")
#: Requirements written as constraints of the co-design NLP.
NLP_QUANTITIES = ("top_speed_m_s", "max_grade_percent_at", "mass_kg", "endurance_h", "battery_energy_Wh")
#: A requirement or bound is reported binding when its multiplier is above this share of
#: the objective per unit of relaxation, or its margin is below BINDING_MARGIN relative.
BINDING_MARGIN = 1e-6
#: The NLP holds each requirement this much (relative) inside its limit, so that the
#: quasi-static searches of ``check`` (bisection to 1e-12) find it met on the written file.
REQUIREMENT_BACKOFF = 1e-7
#: Expand the mapped MX graph into one SX graph before IPOPT (measured slower on the 1-h
#: benchmark, 82 s against 40 s: off unless CVTPLAN_CODESIGN_EXPAND=1).
EXPAND = os.environ.get("CVTPLAN_CODESIGN_EXPAND", "0") == "1"
#: IPOPT gets the intervals' mapped derivative blocks (default); CVTPLAN_CODESIGN_BLOCKS=0:
#: CasADi differentiates the whole graph itself (the reference path, same optimum).
DERIVATIVE_BLOCKS = os.environ.get("CVTPLAN_CODESIGN_BLOCKS", "1") == "1"


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class DesignVariable:
    key: str
    min: float
    max: float
    integer: bool = False


@dataclass(frozen=True)
class MissionEntry:
    name: str
    key: tuple
    mission: object
    weight: float          # normalised: the weights sum to 1

    @property
    def is_route(self) -> bool:
        """A route (:mod:`cvtplan.missions.route`): its speeds are planned, not given."""
        return self.key[0] == "route"


@dataclass(frozen=True)
class DesignConfig:
    path: Path
    check: CK.CheckConfig
    missions: tuple[MissionEntry, ...]
    objective: str
    design: dict            # robot -> tuple[DesignVariable]

    @property
    def params(self) -> P.Parameters:
        return self.check.params


def _bounds(path, robot: str, key: str, spec, params: P.Parameters) -> DesignVariable:
    at = f"{path}: design.{robot}.{key}"
    if key not in DESIGN_KEYS:
        raise InputError(f"{at}: unknown design variable{suggest(key, DESIGN_KEYS)}; "
                         f"known: {', '.join(DESIGN_KEYS)}")
    robots, integer = DESIGN_KEYS[key]
    if robot not in robots:
        raise InputError(f"{at}: {key} is a variable of the {' and '.join(robots)} robot only, "
                         f"not of the {robot} robot")
    if not isinstance(spec, dict) or set(spec) != {"min", "max"}:
        raise InputError(f"{at} = {spec!r}: must be a table {{ min = .., max = .. }}")
    lo, hi = spec["min"], spec["max"]
    for name, v in (("min", lo), ("max", hi)):
        if integer:
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{at}.{name} = {v!r}: {key} is an integer; give an integer bound")
        else:
            CK.parse_number(f"{at}.{name}", v)
    if not lo < hi:
        raise InputError(f"{at}: min = {lo!r} >= max = {hi!r}: min must be below max")
    for name, v in (("min", lo), ("max", hi)):
        if integer:
            ilo, ihi = P.INT_RANGES[key]
            if not ilo <= v <= ihi:
                raise InputError(f"{at}.{name} = {v!r}: outside {key}'s range: an integer >= {ilo} "
                                 f"and <= {ihi}")
        else:
            problem = P.range_problem(key, float(v))
            if problem is not None:
                raise InputError(f"{at}.{name} = {v!r}: outside {key}'s range: must be {problem}")
    if key == "robot.design_speed_m_s" and params.motor.is_given:
        raise InputError(f"{at}: the design speed sizes the motor, but the [motor] constants are given; "
                         "leave them out to have the sizing loop design the motor")
    return DesignVariable(key, float(lo) if not integer else lo, float(hi) if not integer else hi, integer)


def load_config(path: str | os.PathLike) -> DesignConfig:
    """Read and validate an optimize config; every error is an InputError naming its key."""
    path = Path(path)
    data = read_toml(path, "optimize config")
    reject_unknown_keys(data, TOP_KEYS, f"{path}: ", label="known")
    params = CK.parse_parameters(path, data)
    planner = CK.parse_planner(path, data.get("planner"))
    cache: dict = {}
    reqs = data.get("requirement", [])
    if not isinstance(reqs, list):
        raise InputError(f"{path}: requirement must be an array of tables: write [[requirement]]")
    parsed = tuple(CK.parse_requirement(path, i, t, params, cache) for i, t in enumerate(reqs, start=1))
    mlist = data.get("mission")
    if mlist is None or (isinstance(mlist, list) and not mlist):
        raise InputError(f"{path}: mission: no [[mission]] tables: give at least one, "
                         "with mission = a built-in name or a file and weight > 0")
    if not isinstance(mlist, list):
        raise InputError(f"{path}: mission must be an array of tables: write [[mission]]")
    entries, total = [], 0.0
    for i, t in enumerate(mlist, start=1):
        at = f"{path}: mission[{i}]"
        if not isinstance(t, dict):
            raise InputError(f"{at}: must be a table ([[mission]])")
        reject_unknown_keys(t, ("mission", "weight"), f"{at}: ", prefix="", label="known")
        if "mission" not in t:
            raise InputError(f"{at}: no mission; give mission = a built-in name or a .csv/.toml file")
        key = CK.parse_mission(path, f"{at}.mission", t["mission"], cache)
        w = CK.parse_number(f"{at}.weight", t.get("weight", 1.0), "a finite number > 0 (share of operating time)")
        if w <= 0:
            raise InputError(f"{at}.weight = {t.get('weight')!r}: must be a finite number > 0 "
                             "(share of operating time)")
        entries.append((str(t["mission"]), key, w))
        total += w
    missions = tuple(MissionEntry(n, k, cache[k], w / total) for n, k, w in entries)
    for i, e in enumerate(missions, start=1):   # a route's terrains meet the parameters: exit 2 now
        if e.is_route:
            for j, leg in enumerate(e.mission.legs):
                try:
                    params.terrain(leg.terrain, where=e.mission.where(f"leg[{j}].terrain"), need_turning=False)
                except InputError as err:
                    raise InputError(f"{path}: mission[{i}]: {err}") from None
    obj = data.get("objective", {})
    if not isinstance(obj, dict):
        raise InputError(f"{path}: objective = {obj!r}: must be a table ([objective])")
    reject_unknown_keys(obj, ("kind",), f"{path}: ", prefix="objective.", label="known")
    kind = obj.get("kind", "energy")
    if kind not in OBJECTIVES:
        raise InputError(f"{path}: objective.kind = {kind!r}: must be one of {', '.join(OBJECTIVES)}"
                         f"{suggest(str(kind), OBJECTIVES)}")
    design = data.get("design", {})
    if not isinstance(design, dict):
        raise InputError(f"{path}: design = {design!r}: must be tables [design.direct] and [design.cvt]")
    reject_unknown_keys(design, ROBOTS, f"{path}: ", prefix="design.", label="known")
    dv = {}
    for robot in ROBOTS:
        table = design.get(robot, {})
        if not isinstance(table, dict):
            raise InputError(f"{path}: design.{robot} = {table!r}: must be a table of key = {{ min, max }}")
        dv[robot] = tuple(_bounds(path, robot, k, v, params) for k, v in table.items())
        if kind == "endurance" and "battery.count" not in [v.key for v in dv[robot]]:
            raise InputError(f"{path}: objective.kind = \"endurance\" makes the pack a design variable: "
                             f"give design.{robot}.battery.count = {{ min = .., max = .. }}")
    _check_ratio_range(path, dv["cvt"], params)
    _check_size(path, missions, planner)
    cfg = CK.CheckConfig(path, params, parsed, cache, planner)
    return DesignConfig(path, cfg, missions, kind, dv)


def _check_ratio_range(path, variables: tuple[DesignVariable, ...], params: P.Parameters) -> None:
    """The CVT's ratio range must be able to hold ratio_min < ratio_max within the bounds (the
    ratio knots are bounded below by ratio_min's lowest value and above by ratio_max's highest)."""
    dv = {v.key: v for v in variables}
    names = []
    for key, side, given in (("cvt.ratio_min", "min", params.cvt.ratio_min),
                             ("cvt.ratio_max", "max", params.cvt.ratio_max)):
        if key in dv:
            value = getattr(dv[key], side)
            names.append((f"design.cvt.{key}.{side} = {short(value)}", value))
        else:
            names.append((f"{key} = {short(given)} (the parameters)", given))
    (a, lo), (b, hi) = names
    if not lo < hi:
        raise InputError(f"{path}: {a} and {b} cannot both hold: the CVT's ratio_min must stay below its "
                         "ratio_max; lower the first or raise the second")


def _check_size(path, missions: tuple[MissionEntry, ...], planner: PlanOptions) -> None:
    """The planner's size cap (:func:`cvtplan.ocp.plan.check_interval_cap`, as plan, check and
    sweep apply it) on every mission, and on the one co-design NLP spanning them all, before
    anything is built: a sparse 10^6-s mission is refused at once, not after gigabytes."""
    total = 0
    for i, e in enumerate(missions, start=1):
        if e.is_route:   # meshed in distance by the route planner (bilevel: not in the one NLP)
            from cvtplan.ocp.routes.route import check_route_size
            try:
                check_route_size(e.mission, route_options_of(planner))
            except InputError as err:
                raise InputError(f"{path}: mission[{i}] ({e.name}): {err}") from None
            continue
        try:
            total += check_interval_cap(MissionData.from_mission(e.mission), planner)
        except InputError as err:
            raise InputError(f"{path}: mission[{i}] ({e.name}): {CK.in_check_terms(str(err))}") from None
    if total > MAX_INTERVALS:
        raise InputError(f"{path}: the missions together would need {total} collocation intervals in the one "
                         f"co-design NLP; at most {MAX_INTERVALS} are built: give fewer or shorter missions, "
                         "or raise [planner] max_interval_s for sparse ones")


# ----------------------------------------------------------------------- the inner NLP
def frozen_params(params: P.Parameters, robot: str, outer: dict) -> P.Parameters:
    """The parameter set with the outer variables set and the robot's motor sized and then
    held as given constants (the NLP varies the gear at fixed motor)."""
    p = params.with_values({k: v for k, v in outer.items()})
    if p.motor.is_given:
        if p.fixed_gear.ratio is None:
            cfg = resolve(p)[robot]
            p = p.with_values({"fixed_gear.ratio": float(cfg.fixed_gear_ratio)})
        return p
    cfg = resolve(p)[robot]
    m = cfg.motor
    motor = dataclasses.replace(p.motor, motor_constant_Nm_per_A=m.motor_constant_Nm_per_A,
                                no_load_current_A=m.no_load_current_A,
                                armature_resistance_ohm=m.armature_resistance_ohm,
                                no_load_speed_rad_s=m.no_load_speed_rad_s)
    return p.replace(motor=motor).with_values({"fixed_gear.ratio": float(cfg.fixed_gear_ratio)})


def mass_residual(params: P.Parameters, robot: str, mass: float | ca.SX | ca.MX, gear: float | ca.SX | ca.MX,
                  battery_extra_kg: float = 0.0) -> float | ca.SX | ca.MX:
    """Eq. (26) with (17), (24)-(25) at fixed motor: the fixed point m - m(m, GR_F) (any backend).

    On the CVT robot the CVTs are added mass (``sizing.cvt_motor = "resized"`` carries them
    inside the fixed point, ``"shared"`` on top of direct drive's), as :func:`cvtplan.models.design.resolve`.
    """
    r, s = params.robot, params.sizing
    ter = TER.terrain_by_name(r.design_terrain)
    cvt_mass = r.motor_count * params.cvt.mass_kg if robot == "cvt" else 0.0
    inside = cvt_mass if s.cvt_motor == "resized" else 0.0
    on_top = cvt_mass - inside
    m_fp = mass - on_top - battery_extra_kg
    p_track = TER.move_power_W(m_fp, r.design_speed_m_s, ter.k_m_s2, ter.b_m2_s3)
    p_req = SZ.required_power_W(p_track, s.power_basis, r.motor_count, TR.efficiency(gear))
    m_motor = SZ.motor_mass_kg(p_req)
    new = r.base_mass_kg + inside + r.motor_count * (m_motor + SZ.gearbox_mass_kg(gear, m_motor))
    return (m_fp - new) / max(r.base_mass_kg, 1.0)


@dataclass
class Inner:
    """One solved co-design NLP."""

    design: dict            # key -> value (smooth variables)
    mass_kg: float
    objective: float        # in user units (W, kg or h)
    energies_J: list
    status: str
    success: bool
    iterations: int
    solve_s: float
    multipliers: dict       # requirement index -> objective change per unit relaxation
    bound_multipliers: dict  # key -> (side, per unit)
    x: np.ndarray
    margins: dict
    #: route missions (bilevel, :func:`_bilevel`): name -> {battery_energy_J, trip_time_s}
    routes: dict = field(default_factory=dict)
    #: True when the design was found by the outer search around plan_route (no multipliers)
    bilevel: bool = False
    #: the lowest and highest ratio the optimum uses (every mission's knots and the
    #: requirements' steady points; the ratio is linear between knots): None without a CVT
    ratio_used: tuple[float, float] | None = None


def _steady_point(problem: RatioProblem, cfg_sym, terrain, speed, grade, ratio, log_mag) -> list:
    """Current and voltage rows (<= 0) at a steady point (top speed or grade requirement), with
    the planner's physics (:meth:`cvtplan.ocp.formulation.problem.RatioProblem.physics`) on ``cfg_sym``."""
    force = PT.traction_force_N(cfg_sym, terrain, speed, 0.0, grade)
    cvt = problem.has_cvt
    ph = problem.physics(ratio if cvt else 1.0, 0.0, log_mag if cvt else 0.0, 0.0, speed, 0.0, force, 1.0,
                         cfg_sym)
    i = ph["current_raw_A"]
    volt = M.voltage_V(i, ph["motor_speed_rad_s"], cfg_sym.motor)
    rows = [(volt - cfg_sym.motor.max_voltage_V) / cfg_sym.motor.max_voltage_V]
    if math.isfinite(cfg_sym.motor.max_current_A):
        rows.append((i - cfg_sym.motor.max_current_A) / cfg_sym.motor.max_current_A)
    return rows


#: IPOPT's tolerance on the co-design NLP (tighter than the planner's: the design's
#: multipliers are reported, and the break-even searches difference optimised objectives).
CODESIGN_TOL = 1e-9


class CoDesign:
    """The co-design NLP of one robot over the mission mix, for one frozen parameter set:
    the planner's transcription of each mission (:func:`cvtplan.ocp.formulation.transcription.transcribe`
    with the fixed gear ratio and the mass as static parameters) joined into one NLP that
    shares them (:class:`cvtplan.ocp.formulation.transcription.JointNlp`), plus the CVT's ratio range,
    the requirements, the sizing fixed point and the objective (module docstring).  Solved
    by :func:`cvtplan.ocp.solvers.solve.solve`: the interior method on the bordered band
    (the static parameters and the co-design's own variables the border), IPOPT as fallback."""

    def __init__(self, cfgd: DesignConfig, robot: str, params: P.Parameters, smooth: dict,
                 battery_extra_kg: float = 0.0):
        self.cfgd, self.robot, self.params, self.smooth = cfgd, robot, params, smooth
        self.battery_extra_kg = battery_extra_kg
        opts = cfgd.check.planner
        self.scheme = collocation_scheme(opts.scheme, opts.degree)
        self.cfg = resolve(params)[robot]
        self.has_cvt = robot == "cvt"
        self.power_scale_W = max(self.cfg.battery.rated_power_W * 0.1, 1.0)
        self.options = dataclasses.replace(opts.solver, tol=CODESIGN_TOL, expand=EXPAND, progress=None,
                                           derivatives="blocks" if DERIVATIVE_BLOCKS else "casadi",
                                           warm_start=False)
        self._design_bounds()
        self.problem = RatioProblem(self.cfg, static=(
            StaticParameter("fixed_gear_ratio", self.dlo[0], self.dhi[0], self.g0[0]),
            StaticParameter("mass_kg", self.mass_min_kg, np.inf, self.cfg.mass_kg)))
        # route missions are planned around this NLP (bilevel, :func:`_bilevel`)
        self.missions = [self._mission(e, opts) for e in cfgd.missions if not e.is_route]
        reqs = [r for r in cfgd.check.requirements
                if r.quantity.name in NLP_QUANTITIES and r.robot == robot
                and (r.mission_key is None or any(r.mission_key == e.key for e in cfgd.missions
                                                  if not e.is_route))]
        self.reqs = [r for r in reqs if _nlp_direction(r) is not None]   # the directions the NLP writes
        self._build()

    # -- structure ------------------------------------------------------------------
    def _design_bounds(self) -> None:
        """Bounds and start of the smooth design (gear, ratio_min, ratio_max), of the knots
        (every ratio the range may reach) and of the mass (at least the base and the CVTs:
        P_req of eq. 17 stays positive)."""
        dv = {v.key: v for v in self.cfgd.design[self.robot] if v.key in SMOOTH_KEYS}
        cur = [self.cfg.fixed_gear_ratio, self.cfg.cvt.ratio_min, self.cfg.cvt.ratio_max]
        self.keys = list(SMOOTH_KEYS)
        self.dlo = np.array([dv[k].min if k in dv else c for k, c in zip(self.keys, cur, strict=True)])
        self.dhi = np.array([dv[k].max if k in dv else c for k, c in zip(self.keys, cur, strict=True)])
        self.g0 = np.clip(cur, self.dlo, self.dhi)
        for i, k in enumerate(self.keys):
            if k in self.smooth:
                self.g0[i] = np.clip(self.smooth[k], self.dlo[i], self.dhi[i])
        self.knot_range = (self.dlo[1], self.dhi[2])
        self.log_bound = max(abs(np.log(self.dlo[1])), abs(np.log(self.dhi[2])), abs(np.log(self.dhi[1])),
                             abs(np.log(self.dlo[2])))
        cvt_total = self.params.robot.motor_count * self.params.cvt.mass_kg if self.has_cvt else 0.0
        self.mass_min_kg = self.params.robot.base_mass_kg + cvt_total

    def _mission(self, e: MissionEntry, opts: PlanOptions) -> tuple:
        """(entry, mission data, points, intervals, the planner's transcription of it): the
        energy scale is the mission's duration times the power scale (the objective is a mean
        power), the initial ratio free, the knots within every ratio the range may reach."""
        md = MissionData.from_mission(e.mission, self.params).refined(opts.refine, opts.max_interval_s)
        pts = point_data(self.cfg, md, self.scheme.tau)
        tr = transcribe(self.problem, self.scheme, pts, energy_scale_J=md.duration_s * self.power_scale_W,
                        rate_regularisation=RATE_REGULARISATION, initial_ratio=None)
        if self.has_cvt:
            for name, lo, hi in (("ratio", *self.knot_range), ("log_ratio_magnitude", 0.0, self.log_bound)):
                idx = tr.layout.indices(name)
                tr.lbx[idx], tr.ubx[idx] = lo, hi
        return e, md, pts, pts.interval_s.size, tr

    def _build(self) -> None:
        tie = 1e-3 if self.cfgd.objective == "mass" else 1.0   # energy: the mass objective's tie-break
        jn = JointNlp({f"m{k}": m[4] for k, m in enumerate(self.missions)},
                      {f"m{k}": tie * m[0].weight for k, m in enumerate(self.missions)})
        if self.has_cvt:
            jn.add_variable("ratio_range", 2, 1, self.dlo[1:, None], self.dhi[1:, None])
        for r in self.reqs:
            if self.has_cvt and r.quantity.name in ("top_speed_m_s", "max_grade_percent_at"):
                jn.add_variable(f"req_ratio{r.index}", 1, 1, *self.knot_range)
                jn.add_variable(f"req_logmag{r.index}", 1, 1, 0.0, self.log_bound)
        gear, mass = jn.static_var("fixed_gear_ratio"), jn.static_var("mass_kg")
        # the sizing fixed point (eq. 26 with 17, 24-25)
        jn.add_rows("mass", mass_residual(self.params, self.robot, mass, gear, self.battery_extra_kg), 0.0, 0.0)
        if self.has_cvt:
            rmin, rmax = jn.var("ratio_range")[0], jn.var("ratio_range")[1]
            for k in range(len(self.missions)):
                xr = jn.var(f"m{k}.ratio")
                jn.add_rows(f"rmax{k}", xr - rmax, -np.inf, 0.0)
                jn.add_rows(f"rmin{k}", rmin - xr, -np.inf, 0.0)
        self.energy_exprs = [jn.energy_J(f"m{k}") for k in range(len(self.missions))]
        self._requirements(jn, gear, mass)
        if self.cfgd.objective == "mass":
            jn.add_objective(mass / max(self.cfg.mass_kg, 1.0))
        self.joint = jn
        self.tr = jn.transcription()
        self.lay = self.tr.layout
        self.energy_fn = ca.Function("energies", [self.tr.structure.nlp["x"], self.tr.structure.nlp["p"]],
                                     self.energy_exprs)

    def _requirements(self, jn: JointNlp, gear, mass) -> None:
        """The requirements as rows; their values NLP parameters held a hair inside the limit
        (REQUIREMENT_BACKOFF), so check's own search passes too."""
        cmx = self.problem.with_static([gear, mass])
        for r in self.reqs:
            qn, v = r.quantity.name, _req_value(r)
            pr = jn.add_parameter(f"req{r.index}", v + (1.0 if _nlp_direction(r) == "min" else -1.0)
                                  * REQUIREMENT_BACKOFF * max(abs(v), 1.0))
            if qn in ("top_speed_m_s", "max_grade_percent_at"):
                speed = pr if qn == "top_speed_m_s" else r.speed_m_s
                grade = r.grade_percent if qn == "top_speed_m_s" else pr
                rr = jn.var(f"req_ratio{r.index}") if self.has_cvt else 1.0
                rs = jn.var(f"req_logmag{r.index}") if self.has_cvt else 0.0
                jn.add_rows(f"req{r.index}", ca.vertcat(*_steady_point(self.problem, cmx, r.terrain, speed, grade,
                                                                         rr, rs)), -np.inf, 0.0)
                if self.has_cvt:
                    rmin, rmax = jn.var("ratio_range")[0], jn.var("ratio_range")[1]
                    jn.add_rows(f"req{r.index}_range", ca.vertcat(rr - rmax, rmin - rr, ca.log(rr) - rs,
                                                                  -ca.log(rr) - rs), -np.inf, 0.0)
            elif qn == "mass_kg":
                jn.add_rows(f"req{r.index}", (mass - pr) / max(r.max, 1.0), -np.inf, 0.0)
            else:
                k = next(i for i, m in enumerate(self.missions) if m[0].key == r.mission_key)
                E, md = self.energy_exprs[k], self.missions[k][1]
                if qn == "battery_energy_Wh":       # E <= max
                    jn.add_rows(f"req{r.index}", (E / 3600.0 - pr) / max(abs(r.max), 1.0), -np.inf, 0.0)
                else:                               # endurance: E_nom T / E >= L h  <=> E L 3600 <= E_nom T
                    enom = self.cfg.battery.nominal_energy_J
                    jn.add_rows(f"req{r.index}", (E * pr * 3600.0 - enom * md.duration_s) / enom, -np.inf, 0.0)

    # -- numbers --------------------------------------------------------------------
    def guess(self, x_prev: np.ndarray | None = None) -> np.ndarray:
        """The start: the frozen design and a unit ratio, or the previous solution with this
        trial's design (warm start)."""
        lay, g0 = self.lay, self.g0
        if x_prev is not None:
            sp = lay.split(np.asarray(x_prev, float))
            sp["static"][0, 0] = g0[0]
            if self.has_cvt:
                sp["ratio_range"] = g0[1:, None]
            return np.clip(lay.stack(sp), self.tr.lbx, self.tr.ubx)
        x0 = {"static": np.array([[g0[0]], [self.cfg.mass_kg]]), "ratio_range": g0[1:, None]}
        r1 = np.clip(1.0, g0[1], g0[2])
        for k, m in enumerate(self.missions):
            x0 |= {f"m{k}.ratio": r1, f"m{k}.log_ratio_magnitude": abs(np.log(r1)),
                   f"m{k}.current_scaled": np.minimum(1.0, m[4].ubx[m[4].layout.indices("current_scaled")])}
        for r in self.reqs:
            x0 |= {f"req_ratio{r.index}": 1.0, f"req_logmag{r.index}": 0.0}
        return np.clip(lay.stack(x0), self.tr.lbx, self.tr.ubx)

    def _design_indices(self) -> list[int]:
        lay = self.lay
        rr = lay.indices("ratio_range").ravel().tolist() if self.has_cvt else []
        return [int(lay.indices("static")[0, 0])] + rr

    def solve(self, x_prev: np.ndarray | None = None) -> Inner:
        tr = self.tr
        out = solve(tr, self.guess(x_prev), self.options)
        xs, sp = out.x, self.lay.split(out.x)
        Es = [float(e) for e in self.energy_fn.call([xs, tr.p])]
        mass = float(sp["static"][1, 0])
        mean_power = sum(m[0].weight * E / m[1].duration_s for m, E in zip(self.missions, Es, strict=True))
        kind, enom = self.cfgd.objective, self.cfg.battery.nominal_energy_J
        scale = max(self.cfg.mass_kg, 1.0) if kind == "mass" else self.power_scale_W
        if kind == "endurance":   # W less -> h more: d(E_nom / P) = E_nom dP / P^2
            scale *= enom / (3600.0 * mean_power**2)
        obj = {"mass": mass, "endurance": enom / mean_power / 3600.0}.get(kind, mean_power)
        # lam_p = -d f / d p (CasADi's sign; a finite difference in the tests agrees), f
        # scaled: the objective's improvement per unit of relaxation, in user units
        mult = {r.index: float(out.lam_p[self.joint.parameter_index(f"req{r.index}")]) * scale * _relax_sign(r)
                for r in self.reqs}
        idx = self._design_indices()
        bmult = {k: float(out.lam_x[i]) * scale if i is not None else 0.0
                 for k, i in zip(self.keys, idx + [None] * (3 - len(idx)), strict=True)}
        # IPOPT may end a hair outside a bound (bound_relax_factor): the design is within them
        values = [float(np.clip(xs[i], tr.lbx[i], tr.ubx[i])) for i in idx]
        values += [float(self.g0[j]) for j in range(len(idx), 3)]   # direct drive: the range held
        design = dict(zip(self.keys, values, strict=True))
        used = None
        if self.has_cvt:
            ratios = np.concatenate([np.ravel(sp[f"m{k}.ratio"]) for k in range(len(self.missions))]
                                    + [np.ravel(sp[f"req_ratio{r.index}"]) for r in self.reqs
                                       if f"req_ratio{r.index}" in sp])
            used = (float(ratios.min()), float(ratios.max())) if ratios.size else None
        return Inner(design, mass, obj, Es, out.status, out.success, out.iterations, out.solve_s,
                     mult, bmult, xs, {}, ratio_used=used)


def _req_value(r) -> float:
    qn = r.quantity.name
    if qn in ("top_speed_m_s", "max_grade_percent_at", "endurance_h"):
        return float(r.min)
    return float(r.max)


def _nlp_direction(r):
    qn = r.quantity.name
    if qn in ("top_speed_m_s", "max_grade_percent_at", "endurance_h"):
        return "min" if r.min is not None and r.max is None else None
    if qn in ("mass_kg", "battery_energy_Wh"):
        return "max" if r.max is not None and r.min is None else None
    return None


def _relax_sign(r) -> float:
    """Relaxing a min requirement lowers its value, a max one raises it: the change of the
    objective per unit of relaxation is -df/dp for a min, +df/dp for a max."""
    return -1.0 if _nlp_direction(r) == "min" else 1.0


# ----------------------------------------------------------------------- outer loop
def _outer_points(cfgd: DesignConfig, robot: str):
    dv = {v.key: v for v in cfgd.design[robot]}
    counts = (list(range(dv["battery.count"].min, dv["battery.count"].max + 1))
              if "battery.count" in dv else [None])
    speed = dv.get("robot.design_speed_m_s")
    return counts, speed


def _with_outer(params: P.Parameters, count, speed) -> dict:
    out = {}
    if count is not None:
        out["battery.count"] = int(count)
        # the base mass carries the parameter file's pack: the other batteries add their mass
        out["robot.base_mass_kg"] = params.robot.base_mass_kg + (count - params.battery.count) * \
            params.battery.unit_mass_kg
    if speed is not None:
        out["robot.design_speed_m_s"] = float(speed)
    return out


def _better(kind: str, a: float, b: float) -> bool:
    return a > b if kind == "endurance" else a < b


@dataclass
class RobotDesign:
    robot: str
    params: P.Parameters            # the written parameter file's content
    inner: Inner
    outer: dict
    trials: int


class NoFeasibleDesign(InputError):
    """No design within the bounds meets the requirements (exit 2, naming them)."""


def _infeasible_message(cfgd: DesignConfig, robot: str, params: P.Parameters, inner: Inner, reqs) -> str:
    """Which requirement cannot be met, with the best margin reached over a grid of the
    smooth design variables within their bounds (quasi-static quantities of ocp.studies.check)."""
    dv = [v for v in cfgd.design[robot] if v.key in SMOOTH_KEYS]
    grids = [np.linspace(v.min, v.max, 9 if len(dv) > 1 else 41) for v in dv]
    best: dict = {}
    static = [r for r in reqs if not r.quantity.mission]
    for combo in (np.array(np.meshgrid(*grids)).reshape(len(dv), -1).T if dv else [()]):
        vals = {v.key: float(c) for v, c in zip(dv, combo, strict=True)}
        try:
            p = params.with_values(vals)
            confs = resolve(p)
        except (InputError, InfeasibleError, ValueError):
            continue
        for r in static:
            value, reason, _ = CK.static_value(r, confs)
            if value is None:
                continue
            margin = CK.judge(r, value)["margin"]
            if margin is not None and (r.index not in best or margin > best[r.index][0]):
                best[r.index] = (margin, vals)
    bad = [(r, best.get(r.index)) for r in static if r.index not in best or best[r.index][0] < 0]
    if bad:
        parts = []
        for r, b in bad:
            if b is None:
                parts.append(f"requirement[{r.index}] ({r.label}): no design within the bounds gives a value")
            else:
                at = ", ".join(f"{k} = {v:.4g}" for k, v in b[1].items())
                parts.append(f"requirement[{r.index}] ({r.label}): best margin {b[0]:.4g} "
                             f"{r.quantity.unit} reached (at {at})")
        return (f"{cfgd.path}: no {robot} design within the design.{robot} bounds meets "
                + "; ".join(parts) + ": widen the bounds or relax the requirement")
    return (f"{cfgd.path}: no {robot} design within the design.{robot} bounds meets the requirements "
            f"and drives every mission together (IPOPT: {inner.status.replace('_', ' ').lower()}): "
            "widen the bounds, relax a requirement or a motor limit")


# ------------------------------------------------------------- routes: the bilevel search
def has_routes(cfgd: DesignConfig) -> bool:
    """Whether the mix holds a route (then the smooth design is searched by :func:`_bilevel`)."""
    return any(e.is_route for e in cfgd.missions)


def route_options(cfgd: DesignConfig) -> RouteOptions:
    """The route planner's options from the config's [planner] (as ``check`` plans a route)."""
    return route_options_of(cfgd.check.planner)


def route_options_of(o: PlanOptions) -> RouteOptions:
    """The route planner's options of the planner options ``o`` (scheme, degree, solver)."""
    from cvtplan.ocp.routes.route import RouteOptions

    return RouteOptions(scheme=o.scheme, degree=o.degree, solver=o.solver)


def reference_duration_s(route: Route) -> float:
    """The share of operating time a route stands for in the mix, design-independent: its
    ``time_budget_s``, or without one the trip at every leg's speed limit plus the stops'
    dwell.  A route's mean power in the objective is its energy per trip over this duration,
    so the design minimises the energy per trip (a slower trip is not a lower mean power)."""
    if route.time_budget_s is not None:
        return float(route.time_budget_s)
    return float(sum(leg.length_m / leg.max_speed_m_s for leg in route.legs) + route.dwell_s)


def route_plans(cfgd: DesignConfig, robot: str, params: P.Parameters) -> tuple[dict | None, str | None]:
    """Every route mission of the mix planned for ``robot`` on ``params`` with its own optimal
    speed profile (:func:`cvtplan.ocp.routes.route.plan_route_robot`, exactly as ``plan_route``):
    ({mission index: {battery_energy_J, trip_time_s}}, None), or (None, reason) when a route
    cannot be driven within its budget, windows or the robot's limits."""
    from cvtplan.ocp.routes.route import plan_route_robot

    out = {}
    for k, e in enumerate(cfgd.missions):
        if not e.is_route:
            continue
        try:
            rr = plan_route_robot(e.mission, params, robot, route_options(cfgd), warn=False)
        except (InfeasibleError, InputError) as err:
            return None, f"mission[{k + 1}] ({e.name}): {err}"
        if not rr.feasible:
            return None, f"mission[{k + 1}] ({e.name}): the {robot} robot's plan is not within its limits"
        out[k] = {"battery_energy_J": rr.battery_energy_J, "trip_time_s": rr.trip_time_s,
                  "objective_J": rr.battery_energy_J + e.mission.time_weight_W * rr.trip_time_s}
    return out, None


def _static_requirements_fail(cfgd: DesignConfig, robot: str, params: P.Parameters) -> str | None:
    """A mix of routes only has no co-design NLP: its quasi-static requirements (top speed,
    grade, mass) are judged on each trial design with ``check``'s own values."""
    confs = resolve(params)
    for r in cfgd.check.requirements:
        if r.robot != robot or r.quantity.mission:
            continue
        value, reason, _ = CK.static_value(r, confs)
        if value is None or not CK.judge(r, value)["pass"]:
            return f"requirement[{r.index}] ({r.label}) not met" + (f": {reason}" if reason else "")
    return None


def _bilevel_trial(cfgd: DesignConfig, robot: str, fp: P.Parameters, vals: dict,
                   x_prev: np.ndarray | None) -> tuple[Inner | None, str | None]:
    """One trial of the bilevel search at the smooth design ``vals``: the speed missions'
    co-design NLP with the design pinned (its mass fixed point, requirements and path
    constraints: the planner's transcriptions) and every route re-planned with that design;
    the objective is the mix's (route k's mean power E_k / T_k, T_k its
    :func:`reference_duration_s`, E_k + time_weight_W x trip time its plan's objective)."""
    pinned = tuple(DesignVariable(v.key, vals[v.key], vals[v.key]) if v.key in vals else v
                   for v in cfgd.design[robot])
    c2 = dataclasses.replace(cfgd, design={**cfgd.design, robot: pinned})
    t0 = time.perf_counter()
    if any(not e.is_route for e in cfgd.missions):
        cd = CoDesign(c2, robot, fp, vals)
        inner = cd.solve(x_prev if x_prev is not None and x_prev.size == cd.lay.size else None)
        if not inner.success:
            inner = cd.solve(None)
        if not inner.success:
            return None, f"the speed missions' NLP: {inner.status.replace('_', ' ').lower()}"
        speed_power = sum(m[0].weight * E / m[1].duration_s
                          for m, E in zip(cd.missions, inner.energies_J, strict=True))
    else:
        cfg = resolve(fp.with_values(vals))[robot]
        design = dict(zip(SMOOTH_KEYS, (cfg.fixed_gear_ratio, cfg.cvt.ratio_min, cfg.cvt.ratio_max), strict=True))
        design.update(vals)
        why = _static_requirements_fail(cfgd, robot, fp.with_values(design))
        if why is not None:
            return None, why
        inner = Inner(design, cfg.mass_kg, 0.0, [], "Solve_Succeeded", True, 0, 0.0, {}, {}, np.zeros(0), {})
        speed_power = 0.0
    routes, why = route_plans(cfgd, robot, fp.with_values(inner.design))
    if routes is None:
        return None, why
    # the planner's route objective (energy + time_weight_W x trip time) per reference duration
    power = speed_power + sum(cfgd.missions[k].weight * r["objective_J"] / reference_duration_s(cfgd.missions[k].mission)
                              for k, r in routes.items())
    enom = resolve(fp)[robot].battery.nominal_energy_J
    obj = {"mass": inner.mass_kg, "endurance": enom / power / 3600.0 if power > 0 else math.inf}.get(
        cfgd.objective, power)
    return dataclasses.replace(inner, objective=obj, multipliers={}, bound_multipliers={}, routes=routes,
                               bilevel=True, solve_s=time.perf_counter() - t0), None


#: The bilevel search's tolerance on each smooth design variable, relative to its bounds' span.
BILEVEL_XTOL = 1e-3


def _bilevel(cfgd: DesignConfig, robot: str, fp: P.Parameters, start: dict, x_prev: np.ndarray | None,
             progress: Progress = _quiet) -> tuple[Inner | None, str | None, int]:
    """The smooth design of ``robot`` for a mix with routes (bilevel): an outer bounded search
    over the smooth design variables (scipy's bounded Brent method for one, Powell's method
    with bounds on the variables scaled to [0, 1] for several), each evaluation
    :func:`_bilevel_trial` (the routes re-planned with the trial design: every robot on its own
    optimal speed profile).  The start (the file's design, or the last optimum) is evaluated
    first and the best trial is kept, so the result is never worse than the start.  Returns
    (best Inner or None, the last failure, evaluations)."""
    from scipy.optimize import minimize, minimize_scalar

    smooth = [v for v in cfgd.design[robot] if v.key in SMOOTH_KEYS]
    pinned = {v.key: float(v.min) for v in smooth if not v.max > v.min}   # a profile's pinned variable
    dv = [v for v in smooth if v.max > v.min]
    cfg = resolve(fp)[robot]
    cur = {"fixed_gear.ratio": cfg.fixed_gear_ratio, "cvt.ratio_min": cfg.cvt.ratio_min,
           "cvt.ratio_max": cfg.cvt.ratio_max}
    lo = np.array([v.min for v in dv])
    span = np.array([v.max - v.min for v in dv])
    z0 = np.clip([(start.get(v.key, cur[v.key]) - v.min) / (v.max - v.min) for v in dv], 0.0, 1.0)
    st = {"best": None, "fail": None, "n": 0, "x": x_prev}
    sign = -1.0 if cfgd.objective == "endurance" else 1.0

    def f(z) -> float:
        z = np.clip(np.atleast_1d(np.asarray(z, float)), 0.0, 1.0)
        vals = {**pinned, **{v.key: float(lo[i] + z[i] * span[i]) for i, v in enumerate(dv)}}
        inner, why = _bilevel_trial(cfgd, robot, fp, vals, st["x"])
        st["n"] += 1
        if inner is None:
            st["fail"] = why
            return math.inf
        if inner.x.size:
            st["x"] = inner.x
        if st["best"] is None or _better(cfgd.objective, inner.objective, st["best"].objective):
            st["best"] = inner
        return sign * inner.objective

    f(z0)
    if len(dv) == 1:
        minimize_scalar(f, bounds=(0.0, 1.0), method="bounded", options={"xatol": BILEVEL_XTOL})
    elif len(dv) > 1:
        minimize(f, z0, method="Powell", bounds=[(0.0, 1.0)] * len(dv),
                 options={"xtol": BILEVEL_XTOL, "ftol": 1e-9, "maxfev": 60 * len(dv)})
    return st["best"], st["fail"], st["n"]


def optimize_robot(cfgd: DesignConfig, robot: str, progress: Progress = _quiet,
                   params: P.Parameters | None = None) -> RobotDesign:
    """The best design of one robot: enumeration of battery.count, bounded scalar search of
    the design speed, and the co-design NLP inside (warm-started from the last solve)."""
    from scipy.optimize import minimize_scalar

    params = params or cfgd.params
    counts, speed = _outer_points(cfgd, robot)
    kind = cfgd.objective
    state = {"x": None, "smooth": {}, "best": None, "trials": 0, "last_fail": None}

    def run(count, v):
        outer = _with_outer(params, count, v)
        try:
            fp = frozen_params(params, robot, outer)
        except (InfeasibleError, InputError) as e:
            state["last_fail"] = str(e)
            return None
        first = state["trials"] == 0
        if has_routes(cfgd):
            if first:
                progress(f"cvtplan optimize: {robot}: bilevel search of the design around the route plans")
            inner, why, n = _bilevel(cfgd, robot, fp, state["smooth"], state["x"], progress)
            state["trials"] += n
            if inner is None:
                state["last_fail"] = ("bilevel", why)
                return None
            progress(f"cvtplan optimize: {robot}: trial {state['trials']} "
                     + ", ".join(f"{k} = {v:g}" for k, v in {**outer, **inner.design}.items()
                                 if k != "robot.base_mass_kg")
                     + f": objective {inner.objective:.6g}")
            if inner.x.size:
                state["x"] = inner.x
            state["smooth"] = inner.design
            rd = RobotDesign(robot, fp.with_values(inner.design), inner, outer, state["trials"])
            if state["best"] is None or _better(kind, inner.objective, state["best"].inner.objective):
                state["best"] = rd
            return inner.objective
        if first:
            progress(f"cvtplan optimize: {robot}: building the co-design NLP over "
                     f"{len(cfgd.missions)} mission{'s' if len(cfgd.missions) > 1 else ''}")
        cd = CoDesign(cfgd, robot, fp, state["smooth"])
        if first:
            progress(f"cvtplan optimize: {robot}: solving it ({sum(m[3] for m in cd.missions)} intervals, "
                     f"{cd.lay.size} variables)")
        inner = cd.solve(state["x"] if state["x"] is not None and state["x"].size == cd.lay.size else None)
        if not inner.success:   # a cold start before giving up
            inner = cd.solve(None)
        state["trials"] += 1
        progress(f"cvtplan optimize: {robot}: trial {state['trials']} "
                 + ", ".join(f"{k} = {v:g}" for k, v in {**outer, **inner.design}.items()
                             if k != "robot.base_mass_kg")
                 + f": {inner.status}, objective {inner.objective:.6g}")
        if not inner.success:
            state["last_fail"] = (cd, inner, fp)
            return None
        state["x"], state["smooth"] = inner.x, inner.design
        design_params = fp.with_values(inner.design)
        rd = RobotDesign(robot, design_params, inner, outer, state["trials"])
        if state["best"] is None or _better(kind, inner.objective, state["best"].inner.objective):
            state["best"] = rd
        return inner.objective

    for count in counts:
        if speed is None:
            run(count, None)
            continue
        sign = -1.0 if kind == "endurance" else 1.0

        def f(v, count=count, sign=sign):
            o = run(count, v)
            return np.inf if o is None else sign * o
        minimize_scalar(f, bounds=(speed.min, speed.max), method="bounded",
                        options={"xatol": 1e-4 * (speed.max - speed.min)})
    if state["best"] is None:
        fail = state["last_fail"]
        if isinstance(fail, tuple) and fail[0] == "bilevel":
            raise NoFeasibleDesign(f"{cfgd.path}: no {robot} design within the design.{robot} bounds meets the "
                                   f"requirements and drives every mission ({fail[1]}): widen the bounds, relax "
                                   "a requirement, a route's budget or a motor limit")
        if isinstance(fail, tuple):
            cd, inner, fp = fail
            raise NoFeasibleDesign(_infeasible_message(cfgd, robot, fp, inner, cd.reqs
                                                       + [r for r in cfgd.check.requirements
                                                          if r.robot == robot and r not in cd.reqs]))
        raise NoFeasibleDesign(f"{cfgd.path}: no {robot} design within the bounds could be sized: {fail}")
    best = state["best"]
    best.trials = state["trials"]
    return best


# ------------------------------------------------------------------- the whole study
def robot_check(cfgd: DesignConfig, robot: str, params: P.Parameters, progress: Progress) -> dict:
    """``cvtplan check`` of this robot's requirements on its written parameter set."""
    reqs = tuple(r for r in cfgd.check.requirements
                 if r.quantity.name != "saving_percent" and r.robot in (None, robot))
    keys = {r.mission_key for r in reqs if r.mission_key is not None}
    cc = CK.CheckConfig(cfgd.path, params, reqs, {k: cfgd.check.missions[k] for k in keys},
                        cfgd.check.planner)
    if not reqs:
        return {"requirements": [], "all_pass": True}
    return CK.run_check(cc, progress)


def robot_missions(cfgd: DesignConfig, robot: str, params: P.Parameters, meshes: list | None = None,
                    planned: list | None = None) -> list[dict]:
    """Each mission planned with ``plan`` on the design (the numbers a user's plan shows).
    ``meshes``: each mission's mesh to plan on as it is (no refinement; the mesh a
    previous plan refined to); ``planned``: a list that receives each PlanResult."""
    from cvtplan.ocp.plan import plan

    out = []
    fixed = dataclasses.replace(cfgd.check.planner, tol=None, refine=1, max_interval_s=math.inf)
    for k, e in enumerate(cfgd.missions):
        if e.is_route:   # each robot on its own optimal speed profile (plan_route's)
            from cvtplan.ocp.routes.route import plan_route_robot

            rr = plan_route_robot(e.mission, params, robot, route_options(cfgd))
            if planned is not None:
                planned.append(rr)
            energy, trip = rr.battery_energy_J, rr.trip_time_s
            ok = rr.feasible and energy > 0
            out.append({"name": e.name, "weight": e.weight, "duration_s": reference_duration_s(e.mission),
                        "trip_time_s": trip,
                        "battery_energy_J": energy if rr.feasible else None,
                        "endurance_h": rr.config.battery.nominal_energy_J / energy * trip / 3600.0 if ok else None,
                        "reason": None if ok else "the plan over the route is not within the robot's limits"})
            continue
        res = (plan(e.mission, params, cfgd.check.planner) if meshes is None
               else plan(meshes[k], params, fixed))
        if planned is not None:
            planned.append(res)
        energy = res.cvt.battery_energy_J if robot == "cvt" else res.direct_battery_energy_J
        endu = res.endurance()[robot]
        out.append({"name": e.name, "weight": e.weight, "duration_s": res.mission.duration_s,
                    "battery_energy_J": energy, "endurance_h": endu["endurance_h"],
                    "reason": endu["reason"]})
    return out


def mix_totals(missions: list[dict], battery: P.BatteryParams) -> tuple[float | None, float | None]:
    """Time-weighted mean state-of-charge power (W) and the endurance on the mix (h)."""
    if any(m["battery_energy_J"] is None for m in missions):
        return None, None
    power = sum(m["weight"] * m["battery_energy_J"] / m["duration_s"] for m in missions)
    return power, (battery.nominal_energy_J / power / 3600.0 if power > 0 else None)


def objective_value(kind: str, power: float | None, endurance_h: float | None, mass: float) -> float | None:
    """The objective ``kind``'s value: mean power (W), endurance (h) or mass (kg)."""
    return {"energy": power, "endurance": endurance_h, "mass": mass}[kind]


UNITS = {"energy": "W", "endurance": "h", "mass": "kg"}
#: A CVT ratio bound is undetermined when its multiplier is at most this share of the
#: objective per unit and the values that give the same objective span more than
#: UNDETERMINED_SPAN of its design range (:func:`undetermined_interval`).
UNDETERMINED_MULTIPLIER = 1e-6
UNDETERMINED_SPAN = 1e-3


def undetermined_interval(key: str, v: DesignVariable, multiplier: float | None, objective: float,
                          ratio_used: tuple[float, float] | None) -> list[float] | None:
    """The values of ``cvt.ratio_min`` (``cvt.ratio_max``) that all give the optimum's
    objective, when the optimum does not determine it; else None.

    In the co-design NLP a ratio bound enters no term of the objective and no row but
    ``bound <= ratio`` (``ratio <= bound``) of every knot and requirement point.  When its
    multiplier (what relaxing it buys) is zero within UNDETERMINED_MULTIPLIER of the
    objective per unit, no such row binds, so every value from the design range's min up to
    the lowest ratio the optimum uses (for ratio_max: from the highest ratio used up to the
    range's max) keeps the optimum feasible and optimal: the objective is flat there (the
    flat profile of design.png) and the value IPOPT stops at is arbitrary."""
    if key not in ("cvt.ratio_min", "cvt.ratio_max") or multiplier is None or ratio_used is None:
        return None
    if abs(multiplier) > UNDETERMINED_MULTIPLIER * max(abs(objective), 1e-12):
        return None
    lo, hi = (v.min, min(max(ratio_used[0], v.min), v.max)) if key == "cvt.ratio_min" else \
        (max(min(ratio_used[1], v.max), v.min), v.max)
    return [lo, hi] if hi - lo > UNDETERMINED_SPAN * (v.max - v.min) else None


def robot_report(cfgd: DesignConfig, rd: RobotDesign, progress: Progress = _quiet) -> dict:
    """The design.json entry of one robot, checked with plan and check on its parameters."""
    params = rd.params
    confs = resolve(params)
    cfg = confs[rd.robot]
    missions = robot_missions(cfgd, rd.robot, params)
    power, endu = mix_totals(missions, params.battery)
    chk = robot_check(cfgd, rd.robot, params, progress)
    inner = rd.inner
    design = {}
    for v in cfgd.design[rd.robot]:
        value = {"fixed_gear.ratio": params.fixed_gear.ratio, "cvt.ratio_min": params.cvt.ratio_min,
                 "cvt.ratio_max": params.cvt.ratio_max, "battery.count": params.battery.count,
                 "robot.design_speed_m_s": params.robot.design_speed_m_s}[v.key]
        at = ("min" if abs(value - v.min) <= 1e-7 * max(abs(v.min), 1.0)
              else "max" if abs(value - v.max) <= 1e-7 * max(abs(v.max), 1.0) else None)
        entry = {"value": value, "min": v.min, "max": v.max, "binding": at}
        if inner.bilevel:   # the outer search has no multipliers (docs/optimize.md, routes)
            entry["multiplier"] = None
        elif v.key in inner.bound_multipliers and at is not None:
            # KKT: grad f = -lam_x, so relaxing an active max bound (lam_x > 0) improves the
            # objective by lam_x per unit, an active min bound (lam_x < 0) by -lam_x
            lam = inner.bound_multipliers[v.key]
            entry["multiplier"] = lam if at == "max" else -lam
        else:
            entry["multiplier"] = 0.0 if v.key in SMOOTH_KEYS else None
        entry["undetermined"] = undetermined_interval(v.key, v, entry["multiplier"], inner.objective,
                                                      inner.ratio_used)
        design[v.key] = entry
    reqs = []
    for r in chk["requirements"]:
        mult = inner.multipliers.get(r["index"])
        rel = r.get("relative_margin")
        binding = (mult is not None and abs(mult) > 1e-6 * max(abs(inner.objective), 1e-12)) or \
            (rel is not None and abs(rel) < 1e-5)
        reqs.append({"name": r["label"], "index": r["index"], "quantity": r["quantity"], "value": r["value"],
                     "min": r["min"], "max": r["max"], "margin": r["margin"], "pass": r["pass"],
                     "binding": bool(binding), "multiplier": mult,
                     "multiplier_unit": f"{UNITS[cfgd.objective]} per {r['unit'] or 'unit'}"})
    return {
        "design": design,
        "objective": objective_value(cfgd.objective, power, endu, cfg.mass_kg),
        "mean_power_W": power, "endurance_h": endu,
        "nlp_objective": inner.objective,
        "mass_kg": cfg.mass_kg,
        "fixed_gear_ratio": cfg.fixed_gear_ratio,
        "ratio_range": list(cfg.ratio_bounds) if rd.robot == "cvt" else None,
        "motor": cfg.resolved()["motor"],
        "battery_count": params.battery.count,
        "design_speed_m_s": params.robot.design_speed_m_s,
        "missions": missions,
        "requirements": reqs,
        "all_pass": chk["all_pass"],
        "solver": {"status": inner.status, "iterations": inner.iterations, "solve_s": inner.solve_s,
                   "trials": rd.trials},
    }


def saving_percent(kind: str, direct: float, cvt: float) -> float:
    """The CVT's gain over direct drive on the objective, percent (positive: CVT better)."""
    if kind == "endurance":
        return 100.0 * (cvt - direct) / direct
    return 100.0 * (direct - cvt) / direct


def replanned_objective(cfgd: DesignConfig, robot: str, params: P.Parameters) -> float | None:
    """``robot``'s objective on the design ``params`` as the report gives it: each mission
    planned with ``plan`` (:func:`robot_missions`, the dense check's energies), the mix's mean
    power, endurance or mass (:func:`objective_value`); None when a mission cannot be driven."""
    missions = robot_missions(cfgd, robot, params)
    power, endu = mix_totals(missions, params.battery)
    return objective_value(cfgd.objective, power, endu, resolve(params)[robot].mass_kg)


def _robot_gap(cfgd: DesignConfig, direct_objective: float, label: str, progress,
               at_start: tuple[float, float] | None = None):
    """gap(params) = the CVT robot's optimised objective against direct drive's, signed so
    that a negative gap means the CVT wins (+inf when no CVT design meets the requirements).

    Both objectives are those the report prints: the design the co-design NLP finds at each
    trial value, re-planned (:func:`replanned_objective`), against ``direct_objective``,
    direct drive's re-planned objective (the NLP's own objective sits on the missions' own
    meshes, up to 2 % off the plans).  ``at_start`` (value, objective): the CVT robot's
    re-planned objective already known at that trial value (the report's design: the gap
    there is the table's to the last digit)."""
    kind = cfgd.objective

    def gap(p: P.Parameters, value: float) -> float:
        if at_start is not None and value == at_start[0]:
            o = at_start[1]
        else:
            try:
                rd = optimize_robot(cfgd, "cvt", lambda msg: None, params=p)
            except NoFeasibleDesign:
                return math.inf
            try:
                o = replanned_objective(cfgd, "cvt", rd.params)
            except (InfeasibleError, InputError):
                return math.inf
        if o is None:
            return math.inf
        progress(f"cvtplan optimize: break-even: {label} {value:.6g}: objective {o:.6g}")
        return (direct_objective - o) if kind == "endurance" else (o - direct_objective)

    return gap


#: What the gap between the two robots' objectives is, per objective (for the verdicts).
GAP_WHAT = {"energy": "mean battery power", "endurance": "endurance on the mix", "mass": "mass"}


def _amount(x: float) -> str:
    """A gap for a sentence: three significant digits (7.7, 0.0123, 123), whole from 1000 (1,234)."""
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.3g}"


def break_even_verdict(be: BreakEven, kind: str, wins_below: bool) -> str:
    """One sentence for a break-even of the co-design, the gap at the file's value given in
    the objective's own unit (W of mean battery power for ``energy``, h of endurance for
    ``endurance``): :func:`cvtplan.ocp.studies.break_even.find_break_even`'s own verdict
    counts the gap in joules, which is the unit of ``plan``'s gap, not of this one."""
    unit_s = f" {be.unit}" if be.unit else ""
    g0 = be.gap_at_start
    side0 = "ties" if g0 == 0 else "wins" if g0 < 0 else "loses"
    at = (f"; at {be.start:.6g}{unit_s} it {side0}"
          + (f" by {_amount(abs(g0))} {UNITS[kind]} of {GAP_WHAT[kind]}" if math.isfinite(g0) and g0 != 0 else ""))
    if be.value is None:
        if not math.isfinite(g0) or g0 == 0:
            return be.verdict
        return be.verdict.rstrip(".") + at + "."
    below, above = ("wins", "loses") if wins_below else ("loses", "wins")
    return (f"The CVT breaks even at {be.what} {be.value:.6g}{unit_s}: it {below} below and {above} above"
            + (" (there the losing robot can no longer drive the missions)" if be.edge else "") + at + ".")


def break_even_mass(cfgd: DesignConfig, direct_objective: float, progress: Progress = _quiet,
                    cvt_objective: float | None = None) -> tuple[float | None, str | None, str | None]:
    """The CVT mass (kg per CVT) at which the optimised CVT robot's objective equals the
    optimised direct drive's (the CVT robot re-optimised at each trial mass and re-planned;
    :func:`cvtplan.ocp.studies.break_even.find_break_even`).  ``direct_objective``: direct
    drive's re-planned objective (the report's); ``cvt_objective``: the CVT robot's at the
    file's mass when known (the report's).  Returns (mass or None, reason or None, verdict)."""
    from cvtplan.ocp.studies.break_even import MASS_RANGE_KG, find_break_even

    if cfgd.objective == "mass":
        return None, "the mass objective compares masses directly: no break-even mass", None
    base = cfgd.params
    x0 = base.cvt.mass_kg
    gap = _robot_gap(cfgd, direct_objective, "CVT mass", progress,
                     None if cvt_objective is None else (x0, cvt_objective))
    be = find_break_even(lambda m: gap(base.with_values({"cvt.mass_kg": float(m)}), m),
                         MASS_RANGE_KG[0], min(MASS_RANGE_KG[1], P.RANGES["cvt.mass_kg"].high), start=x0,
                         increasing=True, rtol=1e-6, what="CVT mass", unit="kg per CVT",
                         first_step=max(0.5 * x0, 1.0))
    return be.value, be.reason, break_even_verdict(be, cfgd.objective, wins_below=True)


def break_even_efficiency(cfgd: DesignConfig, direct_objective: float,
                          progress: Progress = _quiet) -> tuple[float | None, str | None, str | None]:
    """The constant CVT efficiency (``cvt.efficiency_model = "constant"``) at which the
    optimised CVT robot's objective equals the optimised direct drive's (both re-planned, as
    :func:`break_even_mass`).  Returns (efficiency or None, reason or None, verdict)."""
    from cvtplan.ocp.studies.break_even import EFFICIENCY_RANGE, find_break_even

    if cfgd.objective == "mass":
        return None, "the mass objective does not depend on the CVT's efficiency", None
    base = cfgd.params
    gap = _robot_gap(cfgd, direct_objective, "constant CVT efficiency", progress)
    be = find_break_even(
        lambda e: gap(base.with_values({"cvt.efficiency_model": "constant", "cvt.efficiency": float(e)}), e),
        *EFFICIENCY_RANGE, start=base.cvt.efficiency, increasing=False, rtol=1e-6,
        what="constant CVT efficiency", unit="", first_step=0.05)
    return be.value, be.reason, break_even_verdict(be, cfgd.objective, wins_below=False)


@dataclass
class DesignResult:
    config: DesignConfig
    robots: dict
    paper: dict
    saving_percent: float | None
    break_even: dict
    solve_s: float
    designs: dict = field(default_factory=dict)
    saving_interval: object = None   # uncertainty.SavingInterval with a calibrated params file

    @property
    def robots_params(self) -> dict:
        """The parameter set of each optimised robot (the optimized-*.toml files)."""
        return {r: self.designs[r].params for r in ROBOTS}

    def to_dict(self) -> dict:
        c = self.config
        st = [self.robots[r]["solver"] for r in ROBOTS]
        return {
            "parameters": c.params.to_dict(),
            "objective": {"kind": c.objective, "unit": UNITS[c.objective]},
            "missions": [{"name": e.name, "weight": e.weight} for e in c.missions],
            "direct": self.robots["direct"], "cvt": self.robots["cvt"],
            "paper_design": self.paper,
            "saving_percent": self.saving_percent,
            **({"saving_interval": self.saving_interval.to_dict()} if self.saving_interval is not None else {}),
            "break_even": self.break_even,
            "solver": {"status": " / ".join(s["status"] for s in st),
                       "iterations": sum(s["iterations"] for s in st), "solve_s": self.solve_s},
        }


def paper_design(cfgd: DesignConfig) -> dict:
    """The parameter file's own design (the sized motor and gear) on the same missions."""
    out = {}
    for robot in ROBOTS:
        cfg = resolve(cfgd.params)[robot]
        try:
            ms = robot_missions(cfgd, robot, cfgd.params)
            power, endu = mix_totals(ms, cfgd.params.battery)
        except (InfeasibleError, InputError) as e:
            ms, power, endu = [], None, None
            out[robot] = {"reason": str(e)}
        obj = objective_value(cfgd.objective, power, endu, cfg.mass_kg)
        out[robot] = {**out.get(robot, {}), "objective": obj, "mean_power_W": power, "endurance_h": endu,
                      "mass_kg": cfg.mass_kg, "fixed_gear_ratio": cfg.fixed_gear_ratio,
                      "ratio_range": list(cfg.ratio_bounds) if robot == "cvt" else None,
                      "battery_count": cfgd.params.battery.count,
                      "design_speed_m_s": cfgd.params.robot.design_speed_m_s,
                      "missions": ms}
    return out


def optimize(config: str | os.PathLike | DesignConfig, progress: Progress = _quiet,
             break_even: bool = True) -> DesignResult:
    """Both robots at their best for the config's missions and requirements (module docstring)."""
    cfgd = config if isinstance(config, DesignConfig) else load_config(config)
    calibration = _calibration(cfgd)   # checked whole before any work
    t0 = time.perf_counter()
    designs = {r: optimize_robot(cfgd, r, progress) for r in ROBOTS}
    solve_s = time.perf_counter() - t0
    progress("cvtplan optimize: checking the optimised designs with plan and check")
    robots = {r: robot_report(cfgd, designs[r], progress) for r in ROBOTS}
    for r in ROBOTS:
        if not robots[r]["all_pass"]:
            bad = [q["name"] for q in robots[r]["requirements"] if not q["pass"]]
            raise NoFeasibleDesign(f"{cfgd.path}: the optimised {r} design fails check on "
                                   + ", ".join(bad) + " (a requirement the NLP does not model within "
                                   "the bounds): widen the bounds or relax it")
    od, oc = robots["direct"]["objective"], robots["cvt"]["objective"]
    saving = saving_percent(cfgd.objective, od, oc) if od and oc else None
    interval = _fair_saving_interval(cfgd, designs, saving, calibration, progress)
    be = {"cvt_mass_kg": None, "cvt_mass_reason": "not computed", "cvt_efficiency": None,
          "cvt_efficiency_reason": "not computed"}
    if break_even and robots["direct"]["objective"] is None:
        why = "no break-even: the optimised direct drive cannot drive the missions"
        be = {"cvt_mass_kg": None, "cvt_mass_reason": why, "cvt_efficiency": None, "cvt_efficiency_reason": why}
    elif break_even:
        # the report's own numbers: direct drive's re-planned objective, and at the file's
        # CVT mass the CVT robot's (its optimised design, the one the table shows)
        d_obj = robots["direct"]["objective"]
        m, why, verdict = break_even_mass(cfgd, d_obj, progress, cvt_objective=robots["cvt"]["objective"])
        be["cvt_mass_kg"], be["cvt_mass_reason"], be["verdict"] = m, why, verdict
        e, why_e, verdict_e = break_even_efficiency(cfgd, d_obj, progress)
        be["cvt_efficiency"], be["cvt_efficiency_reason"], be["efficiency_verdict"] = e, why_e, verdict_e
    paper = paper_design(cfgd)
    return DesignResult(cfgd, robots, paper, saving, be, solve_s, designs, interval)


def _calibration(cfgd: DesignConfig):
    """The checked calibration.json beside the config's ``params`` file (an InputError naming
    it when it is malformed, before any work); None without one or when it is of other
    parameters (:mod:`cvtplan.ocp.studies.calibration_doc`)."""
    src = read_toml(cfgd.path, "optimize config").get("params")
    if not isinstance(src, str):
        return None
    file = cfgd.path.parent / src
    if not (file.parent / "calibration.json").is_file():
        return None
    from cvtplan.ocp.studies import calibration_doc
    try:
        return calibration_doc.load(file, P.load(file), flag=f"{cfgd.path}: params")
    except calibration_doc.CalibrationMismatch:
        return None


def _fair_saving_interval(cfgd: DesignConfig, designs: dict, saving, calibration, progress):
    """With a calibrated parameter file as the config's ``params`` (its calibration.json beside
    it, checked by :func:`_calibration`), the fair saving's interval
    (:func:`cvtplan.ocp.studies.uncertainty.fair_saving_interval`); None otherwise."""
    if calibration is None:
        return None
    from cvtplan.ocp.studies import uncertainty as U
    progress("cvtplan optimize: the fair saving's interval from the calibration's covariance and prediction intervals")
    model = U.DesignModel(ROBOTS, robot_missions, mix_totals, objective_value, resolve, saving_percent)
    return U.fair_saving_interval(cfgd, designs, saving, calibration, model, lambda m: progress(f"cvtplan optimize: {m}"))


def profile(cfgd: DesignConfig, rd: RobotDesign, key: str, n: int = 21) -> dict:
    """The objective with one smooth design variable pinned at ``n`` values across its
    bounds and the others re-optimised (None where no design meets the requirements)."""
    v = next(x for x in cfgd.design[rd.robot] if x.key == key)
    opt = rd.inner.design[key]
    near = np.linspace(max(v.min, opt * 0.8), min(v.max, opt * 1.2), n // 2)  # detail at the optimum
    values = np.unique(np.concatenate([np.linspace(v.min, v.max, n), near, [opt]]))
    objective, x_prev = [], rd.inner.x
    for val in values:
        pinned = tuple(DesignVariable(x.key, val, val) if x.key == key else x for x in cfgd.design[rd.robot])
        c2 = dataclasses.replace(cfgd, design={**cfgd.design, rd.robot: pinned})
        if rd.inner.bilevel:
            inner, _, _ = _bilevel(c2, rd.robot, rd.params, {**rd.inner.design, key: float(val)}, x_prev)
            objective.append(None if inner is None else inner.objective)
            if inner is not None and inner.x.size:
                x_prev = inner.x
            continue
        cd = CoDesign(c2, rd.robot, rd.params, {**rd.inner.design, key: float(val)})
        inner = cd.solve(x_prev)
        if inner.success:
            x_prev = inner.x
        objective.append(inner.objective if inner.success else None)
    return {"key": key, "values": values.tolist(), "objective": objective,
            "optimum": rd.inner.design[key], "optimum_objective": rd.inner.objective}


def profiles(result: DesignResult, n: int = 21, progress: Progress = _quiet) -> dict:
    """:func:`profile` for every smooth design variable of both robots."""
    out: dict = {}
    for robot in ROBOTS:
        for v in result.config.design[robot]:
            if v.key in SMOOTH_KEYS:
                progress(f"cvtplan optimize: objective profile of {robot} {v.key}")
                out.setdefault(v.key, {})[robot] = profile(result.config, result.designs[robot], v.key, n)
    return out

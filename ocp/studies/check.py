"""``cvtplan check CONFIG``: design requirements, each pass/fail with its margin.

Exit codes (docs/cli.md): 0 when every requirement holds, 3 when any fails, 2 for a bad
config (nothing is computed and no file is written), 1 for an internal failure.

The config file (TOML)
----------------------
::

    params = "robot.toml"        # optional: a parameter file, relative to this file;
                                 # left out: the paper preset
    [parameters]                 # optional: overrides in the parameter TOML schema
    robot = { base_mass_kg = 110.0 }   # (same sections and keys), applied on top of
    cvt = { mass_kg = 3.0 }            # `params`; a `preset` here replaces the file's

    [planner]                    # optional: how missions are planned (as `cvtplan plan`;
                                 # ocp.options; the values shown are the defaults)
    scheme = "radau"             # or "legendre"
    degree = 3                   # collocation degree, 1 to 9
    max_iter = 3000              # IPOPT iteration cap
    max_interval_s = 2.0         # split mission intervals longer than this (s)
    refine = 1                   # split every mission interval into this many

    [[requirement]]
    name = "reach 3 m/s on asphalt"   # optional label (default: made from the keys)
    quantity = "top_speed_m_s"        # one of QUANTITIES below
    robot = "cvt"                     # "cvt" (default) or "direct"
    terrain = "asphalt"               # default: robot.design_terrain
    grade_percent = 0.0               # default: level
    min = 3.0                         # and/or max = ...; in the quantity's unit

    [[requirement]]
    quantity = "saving_percent"
    mission = "eod-paper"             # a built-in name, or a .csv/.toml file relative
    min = 10.0                        # to this file

Requirements are numbered from 1 in file order; errors name them as
``requirement[N].key``.  A key that does not apply to the quantity (``terrain`` on a
mission quantity, ``speed_m_s`` on ``top_speed_m_s``, ...) is an error rather than being
silently ignored.

Quantities
----------
Quasi-static (steady driving, :mod:`cvtplan.ocp.verification.quasi_static`; keys ``robot``, ``terrain``,
``grade_percent``, and ``speed_m_s`` for the ``_at`` ones):

- ``top_speed_m_s``: the highest steady speed within the voltage and current limits.
- ``mass_kg``: total robot mass (sizing loop, eqs. 17-26; the CVTs on the CVT robot).
- ``powertrain_efficiency_at``: track power / battery power at ``speed_m_s`` (Fig. 2),
  with the best ratio on the CVT robot.  Dimensionless (0-1).
- ``battery_power_W_at``: battery power at ``speed_m_s``, best ratio on the CVT robot.
- ``max_grade_percent_at``: the steepest steady grade drivable at ``speed_m_s`` (no
  ``grade_percent`` key).  Feasibility falls monotonically with the climbing force, so
  the edge is found by bisection on the slope angle within the mission grade cap
  (+-100 %, 45 degrees, :data:`cvtplan.missions.mission.MAX_ABS_GRADE_PERCENT`); a value of 100
  (with a note) means "at least as steep as any mission may be".

``grade_percent`` keys obey the same cap as mission files (within +-100 %).

Mission-level (key ``mission``, required; ``robot`` except for ``saving_percent``).  Each
distinct mission is planned once (:func:`cvtplan.ocp.plan.plan`; one plan gives both robots, and a
config has one parameter set) and the plan serves every requirement on it; likewise each
distinct quasi-static question (quantity, robot, terrain, grade, speed) is computed once:

- ``battery_energy_Wh``: the Peukert-weighted battery energy of the mission.
- ``saving_percent``: the CVT's saving against direct drive (no ``robot``).
- ``endurance_h``: how long the robot runs the mission repeated on a full pack
  (:meth:`cvtplan.ocp.outputs.result.PlanResult.endurance`).
- ``peak_motor_voltage_V``, ``peak_motor_current_A``: the largest value over the
  collocation points and the dense check between them (:mod:`cvtplan.ocp.verification.verify`; a start
  from rest peaks between two points).  A plan that rides a motor limit may compute a peak a hair above
  it; a peak within the planner's tolerance (:data:`cvtplan.ocp.verification.evaluate.LIMIT_REL_TOL`, 1e-6
  relative, the same test that makes the plan feasible) is reported as the limit itself,
  with a note giving the computed value, so ``max = 28.8`` on a 28.8 V motor passes
  exactly when the plan is feasible.
- ``mission_feasible``: whether the robot drives every span of the mission within its
  limits, judged on the dense check between the collocation points (the planner's own
  feasibility test; needs no solve).  A boolean: give
  ``equals = true`` (or ``false``), or ``min = 1``.

Routes (docs/missions.md, "Routes"): ``mission`` may name a route (a built-in route name or
a route .toml file with ``[[leg]]`` tables).  Both robots are then planned with their own
optimal speed profiles (:func:`cvtplan.ocp.routes.route.plan_route`, with the [planner] scheme,
degree and max_iter), and the requirements on it are ``trip_time_s`` (the planned trip,
stops' dwell included; a route quantity only: on a speed mission it is a config error),
``battery_energy_Wh``, ``saving_percent``, ``endurance_h`` (the trip repeated on a full
pack), ``peak_motor_voltage_V`` and ``peak_motor_current_A`` (over the collocation points),
all of the route plan.  ``mission_feasible`` does not apply to a route.  A route's terrains
are checked against the parameters on loading (exit 2); a time budget or arrival window
the design cannot meet fails the requirements on that route with the planner's reason
(the fastest feasible trip).

A mission the CVT robot cannot drive (the planner's InfeasibleError) makes every
mission-level requirement on it fail with that reason, except ``mission_feasible``, which
is then simply false.  A false ``mission_feasible`` carries a ``note`` saying why as
``cvtplan plan`` does: the time spans out of reach, the limit each breaks, and the
drivable speed there ("best reachable" or "slowest drivable").  On a mission that direct
drive cannot drive in full, its energy, endurance and peaks, and the saving, are
undefined: those requirements fail and say why, in the same words.

Margins
-------
``margin`` is ``value - min`` or ``max - value`` in the quantity's unit (with both
limits, the smaller of the two, and ``binding`` says which); ``relative_margin`` is the
margin over the limit's magnitude (null for a limit of 0).  A requirement passes when
its margin is >= 0.  A boolean counts as 1 (true) or 0 (false).  A requirement whose
value cannot be had (a speed beyond reach, an undrivable mission) fails with a
``reason``; a value at the edge of a search range carries a ``note``.

``--json F`` writes ``{"config", "parameters", "direct", "cvt", "requirements": [...],
"all_pass"}``, with ``direct`` and ``cvt`` the resolved configurations (docs/outputs.md).
"""
from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import ConvergenceError, InfeasibleError, InputError, reject_unknown_keys, suggest
from cvtplan.messages.shown import compared, distinct
from cvtplan.missions.mission import GRADE_ALLOWED, MAX_ABS_GRADE_PERCENT, MAX_SPEED_M_S, SPEED_ALLOWED
from cvtplan.models.design import Configuration, resolve
from cvtplan.models.terrain import Terrain, terrain_by_name
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import CLI_FLAGS, KEYS, PlanOptions, plan_options
from cvtplan.ocp.plan import infeasible_report, infeasible_text, plan, span_text
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import LIMIT_REL_TOL
from cvtplan.ocp.verification.verify import dense_points, verify
from cvtplan.parameters import params as P
from cvtplan.parameters.params import read_toml

ROBOTS = ("cvt", "direct")
#: Requirement keys every quantity accepts.
COMMON_KEYS = ("name", "quantity", "min", "max")
TOP_KEYS = ("params", "parameters", "planner", "requirement")
#: The [planner] keys (:data:`cvtplan.ocp.options.KEYS`).
PLANNER_KEYS = KEYS
#: ``cvtplan plan`` options named in the planner's hints, and the [planner] keys that do the same here.
PLAN_OPTION_KEYS = {flag: f"[planner] {key}" for key, flag in CLI_FLAGS.items()}
#: The steepest slope angle :func:`max_grade_percent` searches (degrees either way): the
#: mission grade cap, +-100 %.
MAX_GRADE_ANGLE_DEG = math.degrees(math.atan(MAX_ABS_GRADE_PERCENT / 100.0))
#: The highest speed a top-speed search looks at (:data:`cvtplan.ocp.verification.quasi_static.TOP_SPEED_CAP_M_S`).
TOP_SPEED_CAP_M_S = QS.TOP_SPEED_CAP_M_S


@dataclass(frozen=True)
class Quantity:
    """One checkable quantity: its unit, whether it needs a mission, and its keys."""

    name: str
    unit: str
    mission: bool
    keys: tuple[str, ...]          # keys beyond COMMON_KEYS that apply
    required: tuple[str, ...] = ()
    boolean: bool = False


QUANTITIES: dict[str, Quantity] = {q.name: q for q in (
    Quantity("top_speed_m_s", "m/s", False, ("robot", "terrain", "grade_percent")),
    Quantity("mass_kg", "kg", False, ("robot",)),
    Quantity("powertrain_efficiency_at", "", False, ("robot", "terrain", "grade_percent", "speed_m_s"),
             ("speed_m_s",)),
    Quantity("battery_power_W_at", "W", False, ("robot", "terrain", "grade_percent", "speed_m_s"),
             ("speed_m_s",)),
    Quantity("max_grade_percent_at", "%", False, ("robot", "terrain", "speed_m_s"), ("speed_m_s",)),
    Quantity("battery_energy_Wh", "Wh", True, ("robot", "mission"), ("mission",)),
    Quantity("saving_percent", "%", True, ("mission",), ("mission",)),
    Quantity("endurance_h", "h", True, ("robot", "mission"), ("mission",)),
    Quantity("mission_feasible", "", True, ("robot", "mission", "equals"), ("mission",), boolean=True),
    Quantity("peak_motor_voltage_V", "V", True, ("robot", "mission"), ("mission",)),
    Quantity("peak_motor_current_A", "A", True, ("robot", "mission"), ("mission",)),
    Quantity("trip_time_s", "s", True, ("robot", "mission"), ("mission",)),
)}
#: The mission quantities a route (:mod:`cvtplan.missions.route`) answers: its plan chooses the
#: speeds, so ``mission_feasible`` (of given speeds) does not apply; ``trip_time_s`` only applies to it.
ROUTE_QUANTITIES = ("battery_energy_Wh", "saving_percent", "endurance_h", "peak_motor_voltage_V",
                    "peak_motor_current_A", "trip_time_s")
REQUIREMENT_KEYS = tuple(dict.fromkeys(COMMON_KEYS + sum((q.keys for q in QUANTITIES.values()), ())))


# ---------------------------------------------------------------------------- the config
@dataclass(frozen=True)
class Requirement:
    """One parsed ``[[requirement]]`` table (numbered from 1)."""

    index: int
    name: str | None
    quantity: Quantity
    robot: str | None = None
    terrain: Terrain | None = None
    grade_percent: float | None = None
    speed_m_s: float | None = None
    mission: str | None = None          # as written in the config
    mission_key: tuple | None = None    # identifies the mission file or built-in
    min: float | None = None
    max: float | None = None
    equals: bool | None = None

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        q = self.quantity
        parts = [p for p in (self.robot,) if p]
        if self.terrain is not None:
            parts.append(self.terrain.name)
        if self.grade_percent:
            parts.append(f"{self.grade_percent:g} % grade")
        if self.speed_m_s is not None:
            parts.append(f"at {self.speed_m_s:g} m/s")
        if self.mission is not None:
            parts.append(f"on {self.mission}")
        return f"{q.name} ({', '.join(parts)})" if parts else q.name


@dataclass(frozen=True)
class CheckConfig:
    path: Path
    params: P.Parameters
    requirements: tuple[Requirement, ...]
    missions: dict = field(default_factory=dict)   # mission_key -> Mission
    planner: PlanOptions = field(default_factory=PlanOptions)


def parse_number(where: str, value: object, allowed: str = "a finite number") -> float:
    """``value`` as a float, or an InputError naming ``where`` and what is ``allowed``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{where} = {value!r}: must be {allowed}")
    return float(value)


def parse_parameters(path: Path, data: dict) -> P.Parameters:
    """The `params` file (or the preset) with the inline `[parameters]` on top."""
    src = data.get("params")
    inline = data.get("parameters", {})
    if src is not None and not isinstance(src, str):
        raise InputError(f"{path}: params = {src!r}: must be a parameter file path (a string); "
                         "inline values go in a [parameters] table")
    if not isinstance(inline, dict):
        raise InputError(f"{path}: parameters = {inline!r}: must be a table ([parameters]) in the "
                         "parameter TOML schema")
    raw: dict = {}
    base = P.paper_preset()
    if src is not None:
        file = path.parent / src
        try:
            base = P.load(file)  # validates the file on its own, errors naming it
        except InputError as e:
            raise InputError(f"{path}: params = {src!r}: {e}") from None
        raw = read_toml(file, "parameter file")
        if isinstance(raw.get("cvt"), dict) and "efficiency_table" in raw["cvt"]:
            raw["cvt"]["efficiency_table"] = base.cvt.efficiency_table  # resolved against the file's folder
    if not inline:
        return base
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    for section, table in inline.items():
        if isinstance(table, dict) and isinstance(merged.get(section), dict):
            merged[section].update(table)
        else:
            merged[section] = table
    where = f"{path}: [parameters]" + (f" on top of {src}" if src else "") + ": "
    return P.from_dict(merged, where=where, base_dir=path.parent)  # inline paths: the config's folder


def parse_planner(path: Path, data: object) -> PlanOptions:
    """The [planner] table (:func:`cvtplan.ocp.options.plan_options`; absent: the defaults)."""
    return plan_options(data, f"{path}: ", "planner")


def in_check_terms(message: str) -> str:
    """A planner message with each ``cvtplan plan`` option it suggests named as the check
    config's [planner] key that does the same (:data:`PLAN_OPTION_KEYS`)."""
    return re.sub(r"--[a-z][a-z-]*", lambda m: PLAN_OPTION_KEYS.get(m.group(0), m.group(0)), message)


def parse_mission(path: Path, where: str, value: object, cache: dict) -> tuple:
    """The key of a built-in mission or route, or a file relative to the config; loads it
    into ``cache`` (a route's key begins with ``"route"``)."""
    from cvtplan.missions import builtin_names, load_mission
    from cvtplan.missions.catalog import MISSION_SUFFIXES
    from cvtplan.missions.route import builtin_route_names, route_or_none

    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where} = {value!r}: must be a built-in mission name or a .csv/.toml path")
    file = (path.parent / value).resolve()
    if value in builtin_route_names() or (Path(value).suffix.lower() == ".toml" and file.is_file()):
        target = value if value in builtin_route_names() else file
        key = ("route", str(target))
        if key in cache:
            return key
        try:
            route = route_or_none(target)
            if route is not None:   # the size cap where the route enters (ocp.routes.route.check_route_size)
                from cvtplan.ocp.routes.route import check_route_size
                check_route_size(route)
        except InputError as e:
            raise InputError(f"{where} = {value!r}: {e}") from None
        if route is not None:
            cache[key] = route
            return key
    if Path(value).suffix.lower() in MISSION_SUFFIXES:
        file = (path.parent / value).resolve()
        key = ("file", str(file))
        target = file
    else:
        key = ("builtin", value)
        target = value
        if value not in builtin_names():
            raise InputError(f"{where} = {value!r}: unknown built-in mission{suggest(value, builtin_names())}; "
                             f"built-in missions: {', '.join(builtin_names())}; or give a .csv or .toml file "
                             f"(relative to {path})")
    if key not in cache:
        try:
            cache[key] = load_mission(target)
        except InputError as e:
            raise InputError(f"{where} = {value!r}: {e}") from None
    return key


def parse_requirement(path: Path, i: int, table: object, params: P.Parameters, missions: dict) -> Requirement:
    """The ``i``-th [[requirement]] table, validated (missions it names loaded into ``missions``)."""
    at = f"{path}: requirement[{i}]"
    if not isinstance(table, dict):
        raise InputError(f"{at}: must be a table ([[requirement]])")
    reject_unknown_keys(table, REQUIREMENT_KEYS, f"{at}: ")
    if "quantity" not in table:
        raise InputError(f"{at}: no quantity; give quantity = one of {', '.join(QUANTITIES)}")
    qn = table["quantity"]
    if not isinstance(qn, str) or qn not in QUANTITIES:
        raise InputError(f"{at}.quantity = {qn!r}: unknown quantity{suggest(str(qn), QUANTITIES)}; "
                         f"known: {', '.join(QUANTITIES)}")
    q = QUANTITIES[qn]
    for k in table:
        if k not in COMMON_KEYS and k not in q.keys:
            raise InputError(f"{at}.{k}: does not apply to quantity {qn!r} (its keys: "
                             f"{', '.join(COMMON_KEYS + q.keys)})")
    for k in q.required:
        if k not in table:
            hint = ("a built-in mission name or a .csv/.toml file" if k == "mission"
                    else "a speed in m/s")
            raise InputError(f"{at} ({qn}): no {k}; give {k} = {hint}")
    name = table.get("name")
    if name is not None and not isinstance(name, str):
        raise InputError(f"{at}.name = {name!r}: must be a string")
    kw: dict = {}
    if "robot" in q.keys:
        robot = table.get("robot", "cvt")
        if robot not in ROBOTS:
            raise InputError(f"{at}.robot = {robot!r}: must be \"cvt\" or \"direct\"{suggest(str(robot), ROBOTS)}")
        kw["robot"] = robot
    if "terrain" in q.keys:
        kw["terrain"] = terrain_by_name(table.get("terrain", params.robot.design_terrain),
                                        where=f"{at}.terrain")
    if "grade_percent" in q.keys:
        g = parse_number(f"{at}.grade_percent", table.get("grade_percent", 0.0), GRADE_ALLOWED)
        if abs(g) > MAX_ABS_GRADE_PERCENT:   # the mission cap: one limit for missions and check
            raise InputError(f"{at}.grade_percent = {g!r}: must be {GRADE_ALLOWED}")
        kw["grade_percent"] = g
    if "speed_m_s" in q.keys:
        v = parse_number(f"{at}.speed_m_s", table["speed_m_s"], "a finite number >= 0 (m/s)")
        if v > MAX_SPEED_M_S:
            raise InputError(f"{at}.speed_m_s = {v!r}: must be {SPEED_ALLOWED}")
        if v < 0 or (qn == "max_grade_percent_at" and v <= 0):
            raise InputError(f"{at}.speed_m_s = {v!r}: must be "
                             + ("> 0 m/s (at a standstill the motors are off)" if qn == "max_grade_percent_at"
                                else ">= 0 m/s"))
        kw["speed_m_s"] = v
    if "mission" in q.keys:
        kw["mission"] = table["mission"]
        kw["mission_key"] = parse_mission(path, f"{at}.mission", table["mission"], missions)
        is_route = kw["mission_key"][0] == "route"
        if qn == "trip_time_s" and not is_route:
            raise InputError(f"{at}.quantity = 'trip_time_s': mission {table['mission']!r} is a speed mission "
                             "(its samples give its time); a trip-time requirement needs a route (a built-in "
                             "route name or a route .toml file, docs/missions.md)")
        if is_route and qn not in ROUTE_QUANTITIES:
            raise InputError(f"{at}.quantity = {qn!r}: does not apply to route {table['mission']!r} (its speeds "
                             f"are planned); on a route: {', '.join(ROUTE_QUANTITIES)}")
    number = f"a finite number ({q.unit or 'dimensionless'})"
    lo = None if "min" not in table else parse_number(f"{at}.min", table["min"], number)
    hi = None if "max" not in table else parse_number(f"{at}.max", table["max"], number)
    eq = table.get("equals")
    if eq is not None and not isinstance(eq, bool):
        raise InputError(f"{at}.equals = {eq!r}: must be true or false")
    if eq is not None and (lo is not None or hi is not None):
        raise InputError(f"{at}: equals with min or max: give one of them")
    if lo is None and hi is None and eq is None:
        unit = f" (in {q.unit})" if q.unit else ""
        what = "equals = true, or min = 1" if q.boolean else f"min = ... and/or max = ...{unit}"
        raise InputError(f"{at} ({qn}): no limit; give {what}")
    if lo is not None and hi is not None and lo > hi:
        raise InputError(f"{at}: {compared(lo, '>', hi, left='min = ', right='max = ')}: no value can pass")
    return Requirement(i, name, q, min=lo, max=hi, equals=eq, **kw)


def load_config(path: str | os.PathLike) -> CheckConfig:
    """Read and validate a check config; every error is an InputError naming its place."""
    path = Path(path)
    data = read_toml(path, "check config")
    reject_unknown_keys(data, TOP_KEYS, f"{path}: ", label="known")
    params = parse_parameters(path, data)
    planner = parse_planner(path, data.get("planner"))
    reqs = data.get("requirement")
    if reqs is None:
        raise InputError(f"{path}: no [[requirement]] tables: nothing to check")
    if not isinstance(reqs, list):
        raise InputError(f"{path}: requirement must be an array of tables: write [[requirement]]")
    if not reqs:
        raise InputError(f"{path}: no [[requirement]] tables: nothing to check")
    missions: dict = {}
    parsed = tuple(parse_requirement(path, i, t, params, missions) for i, t in enumerate(reqs, start=1))
    for key, route in missions.items():   # a route's terrains meet the parameters now: exit 2 before any plan
        if key[0] == "route":
            for i, leg in enumerate(route.legs):
                try:
                    params.terrain(leg.terrain, where=route.where(f"leg[{i}].terrain"), need_turning=False)
                except InputError as e:
                    raise InputError(f"{path}: {e}") from None
    return CheckConfig(path, params, parsed, missions, planner)


# ------------------------------------------------------------------------- evaluation
def max_grade_percent(cfg: Configuration, terrain: Terrain, speed_m_s: float) -> float | None:
    """The steepest steady grade (percent) drivable at ``speed_m_s``; None if none is.

    Bisection (:func:`cvtplan.ocp.verification.quasi_static.last_true`) on the slope angle: a steeper slope
    only adds climbing force, so feasibility is monotone in the angle.
    """
    edge = math.radians(MAX_GRADE_ANGLE_DEG)

    def feasible(theta):
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        v = np.full(theta.shape, float(speed_m_s))
        return QS.optimal_ratio(cfg, terrain, v, 0.0, 100.0 * np.tan(theta))[1]

    ok_lo, ok_hi = feasible([-edge, edge])
    if not ok_lo:
        return None
    if ok_hi:
        return MAX_ABS_GRADE_PERCENT
    return 100.0 * math.tan(QS.last_true(feasible, -edge, edge, tol=1e-12))


def static_value(req: Requirement, configs: dict) -> tuple[object, str | None, str | None]:
    """(value, reason it could not be had, note) for a quasi-static quantity."""
    cfg = configs[req.robot]
    q = req.quantity.name
    if q == "mass_kg":
        return cfg.mass_kg, None, None
    if q == "top_speed_m_s":
        top = QS.top_speed_m_s(cfg, req.terrain, req.grade_percent, TOP_SPEED_CAP_M_S)
        if top <= 0:
            return top, "cannot drive steadily at any speed", None
        return top, None, (f"at the search cap of {TOP_SPEED_CAP_M_S:g} m/s: faster than that"
                           if top >= TOP_SPEED_CAP_M_S else None)
    if q == "max_grade_percent_at":
        g = max_grade_percent(cfg, req.terrain, req.speed_m_s)
        if g is None:
            return None, f"cannot drive {req.speed_m_s:g} m/s at any grade", None
        return g, None, (f"at the search cap of {MAX_ABS_GRADE_PERCENT:g} % ({MAX_GRADE_ANGLE_DEG:g} degrees), "
                         "the steepest grade a mission may have: the drive climbs at least that "
                         "(traction is not modelled)" if g >= MAX_ABS_GRADE_PERCENT else None)
    op = QS.steady_state(cfg, req.terrain, req.speed_m_s, 0.0, req.grade_percent)
    if not bool(op["feasible"][0]):
        top = QS.top_speed_m_s(cfg, req.terrain, req.grade_percent, TOP_SPEED_CAP_M_S)
        asked, shown_top = distinct(req.speed_m_s, top)
        return None, (f"cannot drive {asked} m/s steadily on {req.terrain.name} at "
                      f"{req.grade_percent:g} % grade (top speed {shown_top} m/s)"), None
    key = {"powertrain_efficiency_at": "powertrain_efficiency", "battery_power_W_at": "battery_power_W"}[q]
    return float(op[key][0]), None, None


class _MissionCase:
    """One mission with the config's parameters: planned at most once, on first need."""

    def __init__(self, mission, params: P.Parameters, configs: dict, options: PlanOptions, progress):
        self.mission, self.params, self.configs, self.options = mission, params, configs, options
        self.progress = progress
        self._plan = None
        self._feasible = None

    def result(self):
        """(PlanResult, None), or (None, reason) when the CVT robot cannot drive it."""
        if self._plan is None:
            self.progress(f"cvtplan check: planning mission {self.mission.name!r}")
            try:
                self._plan = (plan(self.mission, self.params, self.options), None)
            except InfeasibleError as e:
                self._plan = (None, in_check_terms(str(e)))
            except ConvergenceError as e:  # not a verdict on the design: exit 2, say which mission
                raise ConvergenceError(f"mission {self.mission.name!r}: {in_check_terms(str(e))}") from e
            except InputError as e:        # e.g. too many collocation intervals
                raise InputError(f"mission {self.mission.name!r}: {in_check_terms(str(e))}") from e
        return self._plan

    def feasible(self) -> dict[str, tuple[bool, str | None]]:
        """Per robot: (every instant within the limits, judged on the dense check between
        the collocation points, :mod:`cvtplan.ocp.verification.verify`; None, or why not: the spans, their
        binding limits and what to change, as plan says)."""
        if self._feasible is None:
            md = MissionData.from_mission(self.mission, self.params).refined(self.options.refine,
                                                                             self.options.max_interval_s)
            out = {}
            for name, cfg in self.configs.items():
                if cfg.has_cvt:  # plan's pre-check, on the dense points: any ratio will do
                    pts = dense_points(cfg, md)[0]
                    ratio, ok = QS.optimal_ratio_for_force(cfg, pts.speed_m_s.ravel(), pts.traction_force_N.ravel(),
                                                           pts.accel_m_s2.ravel())
                    ratio, ok = ratio.reshape(pts.speed_m_s.shape), ok.reshape(pts.speed_m_s.shape)
                else:            # direct drive as plan judges it: its fixed ratio, densely
                    check = verify(cfg, md, None, np.zeros(md.time_s.size - 1))
                    pts, ratio, ok = check.points, 1.0, check.within
                why = None if np.all(ok) else infeasible_text(cfg, infeasible_report(cfg, md, pts, ok, ratio))
                out[name] = (why is None, why)
            self._feasible = out
        return self._feasible


class _RouteCase:
    """One route with the config's parameters: both robots planned (speed and ratio,
    :func:`cvtplan.ocp.routes.route.plan_route`) at most once, on first need."""

    def __init__(self, route, params: P.Parameters, options: PlanOptions, progress):
        self.route, self.params, self.options, self.progress = route, params, options, progress
        self._plan = None

    def result(self):
        """(RouteResult, None), or (None, reason) when no plan meets the route's budget or windows."""
        from cvtplan.ocp.routes.route import RouteOptions, plan_route

        if self._plan is None:
            self.progress(f"cvtplan check: planning route {self.route.name!r}")
            opts = RouteOptions(scheme=self.options.scheme, degree=self.options.degree, solver=self.options.solver)
            try:
                self._plan = (plan_route(self.route, self.params, opts), None)
            except (InfeasibleError, InputError) as e:   # terrains were checked on loading: a verdict
                self._plan = (None, in_check_terms(str(e)))
            except ConvergenceError as e:
                raise ConvergenceError(f"route {self.route.name!r}: {in_check_terms(str(e))}") from e
        return self._plan


def _route_value(req: Requirement, case: _RouteCase) -> tuple[object, str | None, str | None]:
    """A route requirement's value: each robot on its own optimal speed profile."""
    res, reason = case.result()
    if res is None:
        return None, reason, None
    q = req.quantity.name
    if q == "saving_percent":
        if res.saving_percent is None:
            return None, "undefined: a robot's plan over the route is not within its limits", None
        return res.saving_percent, None, None
    robot = getattr(res, req.robot)
    if not robot.feasible:
        return None, f"the {req.robot} robot's plan over the route is not within its limits", None
    if q == "trip_time_s":
        return robot.trip_time_s, None, None
    energy = robot.battery_energy_J
    if q == "battery_energy_Wh":
        return energy / 3600.0, None, None
    if q == "endurance_h":   # repetitions of the trip on a full pack (PlanResult.endurance's rule)
        if energy <= 0:
            return None, "undefined: the route draws no battery energy", None
        return robot.config.battery.nominal_energy_J / energy * robot.trip_time_s / 3600.0, None, None
    quantity = q.removeprefix("peak_")
    return float(np.max(robot.evaluation.quantities[quantity])), None, None


def plural(n: int, word: str) -> str:
    """``1 word``, ``2 words``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


def _direct_spans(res) -> str:
    """The spans direct drive cannot drive, in plan's words (:func:`cvtplan.ocp.plan.span_text`)."""
    spans = res.direct.infeasible_spans
    more = f"; and {plural(len(spans) - 3, 'more span')}" if len(spans) > 3 else ""
    return "direct drive cannot drive " + "; ".join(span_text(s) for s in spans[:3]) + more


def _mission_value(req: Requirement, case: _MissionCase) -> tuple[object, str | None, str | None]:
    q = req.quantity.name
    if q == "mission_feasible":
        feasible, why = case.feasible()[req.robot]
        return feasible, None, why
    res, reason = case.result()
    if res is None:
        return None, reason, None
    if q == "saving_percent":
        if res.saving_percent is None:
            return None, "undefined: " + _direct_spans(res), None
        return res.saving_percent, None, None
    if req.robot == "direct" and not res.direct.feasible:
        return None, _direct_spans(res), None
    ev = res.cvt if req.robot == "cvt" else res.direct.evaluation
    if q == "battery_energy_Wh":
        return ev.battery_energy_J / 3600.0, None, None
    if q == "endurance_h":
        e = res.endurance()[req.robot]
        return e["endurance_h"], (None if e["reason"] is None else "undefined: " + e["reason"]), None
    if q in ("peak_motor_voltage_V", "peak_motor_current_A"):
        quantity = q.removeprefix("peak_")
        value = res.peak(req.robot, quantity)
        raw = float(np.max(ev.quantities[quantity]))
        check = res.cvt_check if req.robot == "cvt" else res.direct_check
        if check is not None:   # the dense peak between the points (ocp.verification.verify)
            raw = max(raw, check.peak_voltage_V if quantity == "motor_voltage_V" else check.peak_current_A)
        note = (f"rides the motor's limit: {raw!r} {req.quantity.unit} computed, within the planner's "
                f"relative tolerance {LIMIT_REL_TOL:g}" if raw != value else None)
        return value, None, note
    raise AssertionError(q)  # pragma: no cover - QUANTITIES and this function agree


def judge(req: Requirement, value: object, reason: str | None = None, note: str | None = None) -> dict:
    """The requirement's verdict: value, limits, margin (absolute and relative), pass."""
    out = {"index": req.index, "name": req.name, "label": req.label, "quantity": req.quantity.name,
           "unit": req.quantity.unit}
    for k in ("robot", "mission"):
        if k in req.quantity.keys:
            out[k] = getattr(req, k)
    if req.terrain is not None:
        out["terrain"] = req.terrain.name
    for k in ("grade_percent", "speed_m_s"):
        if k in req.quantity.keys:
            out[k] = getattr(req, k)
    out.update({"value": value, "min": req.min, "max": req.max})
    if req.quantity.boolean:
        out["equals"] = req.equals
    margin = relative = binding = None
    passed = False
    if value is not None:
        x = float(value)
        if req.equals is not None:
            binding, passed = "equals", bool(value) == req.equals
        else:
            cands = []
            if req.min is not None:
                cands.append((x - req.min, req.min, "min"))
            if req.max is not None:
                cands.append((req.max - x, req.max, "max"))
            margin, limit, binding = min(cands, key=lambda c: c[0])
            relative = margin / abs(limit) if limit != 0 else None
            passed = margin >= 0
    out.update({"margin": margin, "relative_margin": relative, "binding": binding, "pass": passed,
                "reason": reason, "note": note})
    return out


def run_check(config: CheckConfig, progress: Callable[[str], None] = lambda msg: None) -> dict:
    """Evaluate every requirement; the JSON document of ``--json``."""
    configs = resolve(config.params)
    cases = {key: (_RouteCase(m, config.params, config.planner, progress) if key[0] == "route"
                   else _MissionCase(m, config.params, configs, config.planner, progress))
             for key, m in config.missions.items()}
    static: dict = {}   # identical quasi-static requirements are computed once
    results = []
    for req in config.requirements:
        if req.quantity.mission:
            case = cases[req.mission_key]
            value, reason, note = (_route_value if isinstance(case, _RouteCase) else _mission_value)(req, case)
        else:
            key = (req.quantity.name, req.robot, req.terrain.name if req.terrain else None,
                   req.grade_percent, req.speed_m_s)
            if key not in static:
                static[key] = static_value(req, configs)
            value, reason, note = static[key]
        results.append(judge(req, value, reason, note))
    return {"config": str(config.path), "parameters": config.params.to_dict(),
            "direct": configs["direct"].resolved(), "cvt": configs["cvt"].resolved(),
            "requirements": results, "all_pass": all(r["pass"] for r in results)}

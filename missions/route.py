"""Route files (docs/missions.md, "Routes"): what an autonomous robot must drive, not how fast.

A route is a sequence of legs and the stops between them; the planner chooses the speed
(:mod:`cvtplan.ocp.routes.route`).

```toml
name = "site-inspection-route"    # optional; default: the file name without extension; <= 200 chars
description = "what and why"      # optional
time_budget_s = 900.0             # optional: the whole trip (stops' dwell included) at most this
time_weight_W = 0.0               # optional: the objective is energy + time_weight_W x trip time
max_accel_m_s2 = 0.5              # optional, default 0.5: the planner's acceleration limit
max_decel_m_s2 = 0.5              # optional, default 0.5: the planner's deceleration limit

[[leg]]
length_m = 120.0                  # >= 0.01 m (MIN_LEG_LENGTH_M)
terrain = "asphalt"               # a terrain name, resolved against the parameters
grade_percent = 0.0               # optional, default 0; positive uphill
max_speed_m_s = 1.5               # > 0
min_speed_m_s = 0.2               # optional, default 0; inside the leg (not at its stops)

[[stop]]
after_leg = 0                     # index of the leg the stop ends (from 0)
dwell_s = 30.0                    # 0, or 1e-6 to 1e9 s: the robot stands still this long
arrive_after_s = 60.0             # optional: arrival (before the dwell) no earlier than this
arrive_before_s = 200.0           # optional: and no later than this
```

The route starts and ends at rest.  Errors name the file, the table and the key
(``route.toml: leg[2].length_m = -5: must be a finite number >= 0.01 m``), legs and stops
numbered from 0 as ``after_leg`` counts them; unknown keys are errors suggesting the
nearest known one.  Terrain names are checked when the route meets the parameters
(:func:`cvtplan.ocp.routes.route.plan_route`), against the same table as a mission's.

A TOML document is a route when it has ``[[leg]]`` tables (:func:`is_route_document`); a
mission TOML has ``[[segment]]`` tables instead.  Built-in routes live in
``missions/data/routes/`` and load by name (:func:`load_route`, :func:`builtin_route_names`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from cvtplan.messages.errors import InputError, reject_unknown_keys, suggest
from cvtplan.missions import values as _values
from cvtplan.missions._files import MAX_MISSION_TOML_BYTES, decode_utf8, read_bytes, toml_loads
from cvtplan.missions.mission import MAX_ABS_TIME_S, MIN_TIME_STEP_S
from cvtplan.missions.segments import MAX_ACCEL_M_S2

TOP_KEYS = ("name", "description", "time_budget_s", "time_weight_W", "max_accel_m_s2", "max_decel_m_s2",
            "leg", "stop")
LEG_KEYS = ("length_m", "terrain", "grade_percent", "max_speed_m_s", "min_speed_m_s")
STOP_KEYS = ("after_leg", "dwell_s", "arrive_after_s", "arrive_before_s")

#: Defaults of the route-level acceleration limits (m/s^2).  The parameter file has no
#: acceleration limit (the motor's voltage and current limits bound what the robot *can*
#: do); these say what the operator *allows*, for payload and traction: 0.5 m/s^2 is the
#: built-in missions' shaping (eod-paper, site-inspection).
DEFAULT_MAX_ACCEL_M_S2 = 0.5
DEFAULT_MAX_DECEL_M_S2 = 0.5
#: The most legs a route may have.
MAX_LEGS = 10_000
#: The shortest leg (m): its mesh intervals (an eighth of it next to a stop) stay above a
#: mission's shortest time step at any allowed speed (1.25 mm at 100 m/s is 12.5 us); a
#: 1e-6-m or 1e-300-m leg is no distance a robot drives.  The longest route the planner
#: meshes is capped by :func:`cvtplan.ocp.routes.route.check_route_size` (200 km at 10 m intervals).
MIN_LEG_LENGTH_M = 0.01
#: The largest ``time_weight_W`` (W): far above any robot's power (100-1000 W), where the
#: plan is the fastest trip already; 1e300 W swamped the energy and stalled the solver
#: (3000 iterations, then "raise --max-iter").
MAX_TIME_WEIGHT_W = 1e6
#: The longest dwell of the stops together (s), ~32 years: with the longest trip the planner
#: meshes it stays inside a mission's time range (:data:`MAX_ABS_TIME_S`, 1e10 s).
MAX_TOTAL_DWELL_S = 1e9


@dataclass(frozen=True)
class Leg:
    length_m: float
    terrain: str
    max_speed_m_s: float
    grade_percent: float = 0.0
    min_speed_m_s: float = 0.0


@dataclass(frozen=True)
class Stop:
    after_leg: int
    dwell_s: float = 0.0
    arrive_after_s: float | None = None
    arrive_before_s: float | None = None


@dataclass(frozen=True)
class Route:
    """A route: legs, the stops after some of them, and the time objective.

    ``source`` is the file name (or built-in label) errors name.
    """

    name: str
    legs: tuple[Leg, ...]
    stops: tuple[Stop, ...] = ()
    time_budget_s: float | None = None
    time_weight_W: float = 0.0
    max_accel_m_s2: float = DEFAULT_MAX_ACCEL_M_S2
    max_decel_m_s2: float = DEFAULT_MAX_DECEL_M_S2
    description: str = ""
    source: str = "<route>"
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def length_m(self) -> float:
        return float(sum(leg.length_m for leg in self.legs))

    @property
    def dwell_s(self) -> float:
        return float(sum(s.dwell_s for s in self.stops))

    def stop_after(self, leg: int) -> Stop | None:
        for s in self.stops:
            if s.after_leg == leg:
                return s
        return None

    def with_budget(self, time_budget_s: float | None, where: str = "--time-budget") -> Route:
        """The same route with another time budget (``--time-budget S``)."""
        if time_budget_s is None:
            return self
        return replace(self, time_budget_s=_time(where, time_budget_s, positive=True))

    def where(self, what: str) -> str:
        """``"FILE: what"``, how errors about this route begin."""
        return f"{self.source}: {what}"


def is_route_document(doc: dict) -> bool:
    return isinstance(doc, dict) and "leg" in doc


def route_from_dict(doc: dict, source: str) -> Route:
    """The route of a parsed TOML document (module docstring for the keys)."""
    where = f"{source}: "
    reject_unknown_keys(doc, TOP_KEYS, where)
    tables = doc.get("leg")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise InputError(f"{where}leg must be a non-empty array of tables ([[leg]])")
    if len(tables) > MAX_LEGS:
        raise InputError(f"{where}{len(tables)} legs: at most {MAX_LEGS}")
    legs = tuple(_leg(t, f"{source}: leg[{i}]") for i, t in enumerate(tables))
    stop_tables = doc.get("stop", [])
    if not isinstance(stop_tables, list) or not all(isinstance(t, dict) for t in stop_tables):
        raise InputError(f"{where}stop must be an array of tables ([[stop]])")
    stops = tuple(_stop(t, f"{source}: stop[{i}]", len(legs)) for i, t in enumerate(stop_tables))
    seen: dict[int, int] = {}
    for i, s in enumerate(stops):
        if s.after_leg in seen:
            raise InputError(f"{source}: stop[{i}].after_leg = {s.after_leg}: stop[{seen[s.after_leg]}] is "
                             "already after that leg (one stop per leg end; add the dwells)")
        seen[s.after_leg] = i
    total_dwell = sum(st.dwell_s for st in stops)
    if total_dwell > MAX_TOTAL_DWELL_S:
        i = max(range(len(stops)), key=lambda j: stops[j].dwell_s)
        raise InputError(f"{source}: stop[{i}].dwell_s = {stops[i].dwell_s:g}: the stops' dwells together "
                         f"({total_dwell:g} s) must be at most {MAX_TOTAL_DWELL_S:g} s")
    budget = doc.get("time_budget_s")
    if budget is not None:
        budget = _time(f"{where}time_budget_s", budget, positive=True)
    weight = _values.number(f"{where}time_weight_W", doc.get("time_weight_W", 0.0),
                            f"a finite number >= 0 and <= {MAX_TIME_WEIGHT_W:g} W", lambda f: 0 <= f <= MAX_TIME_WEIGHT_W)
    acc = _accel(f"{where}max_accel_m_s2", doc.get("max_accel_m_s2", DEFAULT_MAX_ACCEL_M_S2))
    dec = _accel(f"{where}max_decel_m_s2", doc.get("max_decel_m_s2", DEFAULT_MAX_DECEL_M_S2))
    name = _values.name(f"{where}name", doc["name"]) if "name" in doc else Path(source).stem
    description = _values.text(f"{where}description", doc.get("description", ""))
    route = Route(name, legs, tuple(sorted(stops, key=lambda s: s.after_leg)), budget, weight, acc, dec,
                  description, source)
    _check_windows(route)
    return route


def _leg(table: dict, where: str) -> Leg:
    reject_unknown_keys(table, LEG_KEYS, f"{where}: ", label="leg keys")
    for key in ("length_m", "terrain", "max_speed_m_s"):
        if key not in table:
            raise InputError(f"{where}: missing {key}")
    length = _values.number(f"{where}.length_m", table["length_m"], f"a finite number >= {MIN_LEG_LENGTH_M:g} m "
                            "(a leg's length)", lambda f: f >= MIN_LEG_LENGTH_M)
    terrain = _values.text(f"{where}.terrain", table["terrain"]).strip().lower()
    if not terrain:
        raise InputError(f"{where}.terrain = {table['terrain']!r}: must be a terrain name")
    grade = _values.number(f"{where}.grade_percent", table.get("grade_percent", 0.0), "within +-100 %",
                           lambda f: -100.0 <= f <= 100.0)
    vmax = _values.number(f"{where}.max_speed_m_s", table["max_speed_m_s"], "> 0 and <= 100 m/s",
                          lambda f: 0 < f <= 100.0)
    vmin = _values.number(f"{where}.min_speed_m_s", table.get("min_speed_m_s", 0.0),
                          f">= 0 and below max_speed_m_s = {vmax:g}", lambda f: 0 <= f < vmax)
    return Leg(length, terrain, vmax, grade, vmin)


def _stop(table: dict, where: str, n_legs: int) -> Stop:
    reject_unknown_keys(table, STOP_KEYS, f"{where}: ", label="stop keys")
    if "after_leg" not in table:
        raise InputError(f"{where}: missing after_leg")
    after = table["after_leg"]
    if isinstance(after, bool) or not isinstance(after, int) or not 0 <= after < n_legs:
        raise InputError(f"{where}.after_leg = {_values.show_value(after)}: must be a leg index from 0 to "
                         f"{n_legs - 1}")
    dwell = _values.number(f"{where}.dwell_s", table.get("dwell_s", 0.0),
                           f"0, or a finite number from {MIN_TIME_STEP_S:g} s (a mission's shortest time step) to "
                           f"{MAX_TOTAL_DWELL_S:g} s", lambda f: f == 0 or MIN_TIME_STEP_S <= f <= MAX_TOTAL_DWELL_S)
    lo = table.get("arrive_after_s")
    hi = table.get("arrive_before_s")
    lo = None if lo is None else _time(f"{where}.arrive_after_s", lo, positive=False)
    hi = None if hi is None else _time(f"{where}.arrive_before_s", hi, positive=True)
    if lo is not None and hi is not None and hi <= lo:
        raise InputError(f"{where}.arrive_before_s = {hi:g}: must be later than arrive_after_s = {lo:g}")
    return Stop(after, dwell, lo, hi)


def _accel(key: str, value: object) -> float:
    """An acceleration limit, m/s^2: > 0 and at most a mission's (:data:`MAX_ACCEL_M_S2`).
    Too low to reach the legs' speeds is said when the route is meshed
    (:func:`cvtplan.ocp.routes.route.check_reachable`)."""
    return _values.number(key, value, f"a finite number > 0 and <= {MAX_ACCEL_M_S2:g} m/s^2",
                          lambda f: 0 < f <= MAX_ACCEL_M_S2)


def _time(key: str, value: object, positive: bool) -> float:
    """A time of the route (budget, arrival window), s: finite, within a mission's time range."""
    return _values.number(key, value, f"a finite number {'>' if positive else '>='} 0 and <= {MAX_ABS_TIME_S:g} s",
                          lambda f: (f > 0 if positive else f >= 0) and f <= MAX_ABS_TIME_S)


def _check_windows(route: Route) -> None:
    """What the file alone shows cannot be met: a window opening after the budget ends."""
    if route.time_budget_s is None:
        return
    dwell_before = 0.0
    for i, s in enumerate(route.stops):
        if s.arrive_after_s is not None and s.arrive_after_s + route.dwell_s - dwell_before > route.time_budget_s:
            raise InputError(f"{route.source}: stop[{i}].arrive_after_s = {s.arrive_after_s:g}: with the dwells "
                             f"that follow, the trip cannot end within time_budget_s = {route.time_budget_s:g}")
        dwell_before += s.dwell_s


def parse_route(data: bytes | str, source: str = "<route>") -> Route:
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    doc = toml_loads(decode_utf8(raw, source), source)
    if not is_route_document(doc):
        raise InputError(f"{source}: not a route: a route has [[leg]] tables")
    return route_from_dict(doc, source)


def _data_dir():
    return resources.files(__package__).joinpath("data", "routes")


def builtin_route_names() -> tuple[str, ...]:
    return tuple(sorted(Path(e.name).stem for e in _data_dir().iterdir() if e.name.endswith(".toml")))


def load_route(name_or_path: str | os.PathLike) -> Route:
    """A built-in route by name, or a route TOML file."""
    path = Path(name_or_path)
    if isinstance(name_or_path, str) and name_or_path in builtin_route_names():
        entry = _data_dir().joinpath(name_or_path + ".toml")
        return parse_route(entry.read_bytes(), f"built-in route {name_or_path} (missions/data/routes/{entry.name})")
    if path.suffix.lower() == ".toml" and path.is_file():
        return parse_route(read_bytes(path, "route file", MAX_MISSION_TOML_BYTES), str(path))
    raise InputError(f"unknown route {str(name_or_path)!r}{suggest(str(name_or_path), builtin_route_names())}; "
                     f"built-in routes: {', '.join(builtin_route_names())}; or give a route .toml file")


def route_or_none(name_or_path: str | os.PathLike) -> Route | None:
    """The route ``name_or_path`` names (a built-in route or a TOML file with ``[[leg]]``
    tables), or None when it is something else (a mission)."""
    if isinstance(name_or_path, str) and name_or_path in builtin_route_names():
        return load_route(name_or_path)
    path = Path(name_or_path)
    if path.suffix.lower() != ".toml" or not path.is_file():
        return None
    source = str(path)
    raw = read_bytes(path, "mission file", MAX_MISSION_TOML_BYTES)
    doc = toml_loads(decode_utf8(raw, source), source)
    return route_from_dict(doc, source) if is_route_document(doc) else None

"""Built-in missions and :func:`load_mission` (a built-in name or a mission file path).

The built-ins are TOML segment files in ``missions/data/`` read through
``importlib.resources``, so they are found in an installed package as well as in the
source tree.  Routes are missions wherever a name is taken: the built-in routes of
``missions/data/routes/`` (:mod:`cvtplan.missions.route`) are listed with the speed missions
(:func:`builtin_summaries`, ``cvtplan missions``), unknown names are matched against both
(:func:`known_names`), and :func:`load_mission` returns a :class:`~cvtplan.missions.route.Route`
for a route's name or a route file.  A command that needs a speed profile loads through
:func:`load_speed_mission`, which names the route and says which commands plan routes.
``eod-paper.toml`` is generated from :data:`EOD_PAPER_HISTOGRAM` and
:data:`EOD_PAPER_SYNTHESIS` (fixed seed) by ``python -m cvtplan.missions.regenerate_builtins``,
and a test checks that the stored file is what that produces.
"""
from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from cvtplan.messages.errors import InputError, suggest
from cvtplan.missions.csv_format import load_csv, parse_csv
from cvtplan.missions.mission import Mission
from cvtplan.missions.route import Route, builtin_route_names, route_or_none
from cvtplan.missions.synth import SpeedHistogram, measured_percents, synthesize
from cvtplan.missions.toml_format import load_toml, parse_toml

MISSION_SUFFIXES = {".csv": load_csv, ".toml": load_toml}
_PARSERS = {".csv": parse_csv, ".toml": parse_toml}

#: The paper's Fig. 8 gives no numbers: the text says only that "the majority of a
#: mission is spent with the robot moving slowly" (tasks: climbing stairs, traversing hard
#: and soft terrain, climbing obstacles, inspecting an area).  This is the assumed
#: histogram the built-in ``eod-paper`` mission follows and eq. (27) is evaluated with.
EOD_PAPER_HISTOGRAM = SpeedHistogram(
    bin_edges_m_s=(0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.4),
    percents=(28.0, 20.0, 11.0, 6.0, 4.0, 3.0, 2.0, 1.0),
    standstill_percent=25.0,
    note=(
        "Assumed, not read from the paper: Fig. 8 is described only as 'the majority of a "
        "mission is spent with the robot moving slowly'.  Here 84 % of the time is at rest or "
        "below 0.5 m/s (25 % standstill while inspecting or manipulating, 28 % creeping below "
        "0.1 m/s on stairs and obstacles, 31 % at 0.1-0.5 m/s over hard and soft ground) and "
        "the rest thins out towards transit at up to 2.4 m/s (kept below the 2.5 m/s design "
        "speed).  The shares were also chosen so that eq. (27) with the paper preset's "
        "quasi-static efficiency curves on asphalt, averaged over each bin (zero at "
        "standstill), gives about 23 % direct drive and 29 % CVT, the values of Section V: "
        "a reconstruction consistent with the paper's text and numbers, not data from it."
    ),
)

#: How ``eod-paper`` is synthesised from :data:`EOD_PAPER_HISTOGRAM`.
EOD_PAPER_SYNTHESIS = dict(duration_s=1800.0, accel_limit_m_s2=0.5, sample_period_s=1.0, seed=8,
                           terrain="asphalt", mean_dwell_s=20.0, min_dwell_s=2.0)


def eod_paper_mission() -> Mission:
    """The ``eod-paper`` mission synthesised afresh (what ``data/eod-paper.toml`` stores)."""
    h, s = EOD_PAPER_HISTOGRAM, EOD_PAPER_SYNTHESIS
    mission = synthesize(h.bin_edges_m_s, h.percents, standstill_percent=h.standstill_percent,
                         name="eod-paper", description="", **s)
    stand, moving = measured_percents(mission, h.bin_edges_m_s)
    achieved = SpeedHistogram(h.bin_edges_m_s, tuple(round(float(p), 2) for p in moving),
                              round(stand, 2))
    paragraphs = [
        "EOD-style mission following the assumed speed histogram of the paper's Fig. 8.",
        h.note,
        "Assumed histogram (share of mission time):\n" + h.table(),
        f"Synthesised by missions.synthesize: {s['duration_s']:g} s, accel_limit_m_s2 = "
        f"{s['accel_limit_m_s2']:g}, seed {s['seed']}, dwells of mean {s['mean_dwell_s']:g} s "
        f"(at least {s['min_dwell_s']:g} s) at speeds drawn in the middle 80 % of each bin; "
        "regenerate with 'python -m cvtplan.missions.regenerate_builtins'.  Terrain: "
        f"{s['terrain']} throughout, level (the terrain of the paper's efficiency curves); "
        "stairs and obstacles appear only through their low speeds.",
        "Achieved histogram:\n" + achieved.table(),
    ]
    description = "\n\n".join(p if "\n" in p else textwrap.fill(p, 88) for p in paragraphs)
    return mission.segment_plan.to_mission("eod-paper", description)


def _data_dir():
    return resources.files(__package__).joinpath("data")


def builtin_names() -> tuple[str, ...]:
    """Names of the built-in missions (file names in missions/data without extension)."""
    return tuple(sorted(Path(e.name).stem for e in _data_dir().iterdir()
                        if Path(e.name).suffix in _PARSERS))


def known_names() -> tuple[str, ...]:
    """Every name a mission argument takes: the built-in missions, then the built-in routes."""
    return builtin_names() + builtin_route_names()


def _builtin_resource(name: str):
    for suffix in _PARSERS:
        entry = _data_dir().joinpath(name + suffix)
        if entry.is_file():
            return entry, suffix
    raise InputError(f"unknown mission {name!r}{suggest(name, known_names())}; built-in missions: "
                     f"{', '.join(builtin_names())}; built-in routes: {', '.join(builtin_route_names())}; "
                     "or give a .csv or .toml file")


def load_builtin(name: str) -> Mission:
    entry, suffix = _builtin_resource(name)
    return _PARSERS[suffix](entry.read_bytes(), f"built-in mission {name} (missions/data/{entry.name})")


#: The commands that plan a route (the others need a speed mission).
ROUTE_COMMANDS = ("plan", "mpc", "check", "sweep")


def load_mission(name_or_path: str | os.PathLike) -> Mission | Route:
    """A built-in mission or route by name, or a mission file by its extension (.csv or
    .toml).  A built-in route's name, or a TOML file with ``[[leg]]`` tables, gives its
    :class:`~cvtplan.missions.route.Route` (docs/missions.md, "Routes"); anything else a
    :class:`~cvtplan.missions.mission.Mission`."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise InputError(f"mission {name_or_path!r}: give a built-in name or a file path")
    route = route_or_none(name_or_path)
    if route is not None:
        return route
    return _load_speed(name_or_path)


def load_speed_mission(name_or_path: str | os.PathLike, what: str = "this command") -> Mission:
    """:func:`load_mission` for a use that needs a speed profile: a route (a built-in route's
    name or a route file) is refused with an InputError naming it, ``what`` and the commands
    that plan routes (:data:`ROUTE_COMMANDS`)."""
    mission = load_mission(name_or_path)
    if isinstance(mission, Route):
        raise InputError(f"{mission.source}: a route (legs and stops; the planner chooses the speed), not a "
                         f"speed mission: {what} takes a speed mission (a route is planned by "
                         f"{', '.join('cvtplan ' + c for c in ROUTE_COMMANDS)})")
    return mission


def _load_speed(name_or_path: str | os.PathLike) -> Mission:
    path = Path(name_or_path)
    suffix = path.suffix.lower()
    if suffix in MISSION_SUFFIXES:
        return MISSION_SUFFIXES[suffix](path)
    name = str(name_or_path)
    if isinstance(name_or_path, str) and name in builtin_names():
        return load_builtin(name)
    if path.exists():
        raise InputError(f"{path}: unknown mission file type {path.suffix or '(none)'!r}: "
                         "expected .csv or .toml")
    return load_builtin(name)


@dataclass(frozen=True)
class BuiltinSummary:
    """One line of ``cvtplan missions`` (the summary is the description's first line).

    ``kind`` is ``"mission"`` (a speed profile: ``duration_s`` is its length) or ``"route"``
    (legs and stops: ``duration_s`` is its time budget, None when the route has a time
    weight instead; ``distance_m`` is the sum of its legs)."""

    name: str
    duration_s: float | None
    distance_m: float
    terrains: tuple[str, ...]
    summary: str
    kind: str = "mission"


def builtin_summaries() -> list[BuiltinSummary]:
    """The built-in missions, then the built-in routes, each by name."""
    out = []
    for name in builtin_names():
        m = load_builtin(name)
        summary = m.description.strip().split("\n")[0]
        out.append(BuiltinSummary(name, m.duration_s, m.distance_m, m.terrains_used, summary))
    for name in builtin_route_names():
        r = load_mission(name)
        terrains = tuple(dict.fromkeys(leg.terrain for leg in r.legs))
        out.append(BuiltinSummary(name, r.time_budget_s, r.length_m, terrains,
                                  r.description.strip().split("\n")[0], "route"))
    return out


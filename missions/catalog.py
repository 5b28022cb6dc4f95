"""Built-in missions and :func:`load_mission` (a built-in name or a mission file path).

The built-ins are TOML segment files in ``missions/data/`` read through
``importlib.resources``, so they are found in an installed package as well as in the
source tree.  ``eod-paper.toml`` is generated from :data:`EOD_PAPER_HISTOGRAM` and
:data:`EOD_PAPER_SYNTHESIS` (fixed seed) by ``python -m cvtplan.missions.regenerate_builtins``,
and a test checks that the stored file is what that produces.
"""
from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from cvtplan.missions.csv_format import load_csv, parse_csv
from cvtplan.missions.mission import Mission
from cvtplan.missions.synth import SpeedHistogram, measured_percents, synthesize
from cvtplan.missions.toml_format import load_toml, parse_toml
from cvtplan.models.errors import InputError, suggest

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


def _builtin_resource(name: str):
    for suffix in _PARSERS:
        entry = _data_dir().joinpath(name + suffix)
        if entry.is_file():
            return entry, suffix
    raise InputError(f"unknown mission {name!r}{suggest(name, builtin_names())}; built-in missions: "
                     f"{', '.join(builtin_names())}; or give a .csv or .toml file")


def load_builtin(name: str) -> Mission:
    entry, suffix = _builtin_resource(name)
    return _PARSERS[suffix](entry.read_bytes(), f"built-in mission {name} (missions/data/{entry.name})")


def load_mission(name_or_path: str | os.PathLike) -> Mission:
    """A built-in mission by name, or a mission file by its extension (.csv or .toml)."""
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise InputError(f"mission {name_or_path!r}: give a built-in name or a file path")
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
    """One line of ``cvtplan missions`` (the summary is the description's first line)."""

    name: str
    duration_s: float
    distance_m: float
    terrains: tuple[str, ...]
    summary: str


def builtin_summaries() -> list[BuiltinSummary]:
    out = []
    for name in builtin_names():
        m = load_builtin(name)
        summary = m.description.strip().split("\n")[0]
        out.append(BuiltinSummary(name, m.duration_s, m.distance_m, m.terrains_used, summary))
    return out


"""Mission CSV files (docs/missions.md): a header, then one sample per line.

Columns, in any order: ``time_s`` and ``speed_m_s`` (required), ``terrain`` (a Table I
name, any case; default :data:`DEFAULT_TERRAIN` for every sample when the column is absent),
``grade_percent`` (default 0) and the optional measured channels of
:data:`cvtplan.missions.mission.CHANNELS` (``current_A`` or ``current_left_A`` with
``current_right_A``, ``voltage_V``, ``yaw_rate_rad_s``, ``speed_left_m_s`` with
``speed_right_m_s``; every cell a finite number).  Any other column is an error, so that a
misspelt ``grade_percnt`` cannot silently become level ground.  Times strictly increasing, at
least :data:`cvtplan.missions.mission.MIN_TIME_STEP_S` (1e-6 s) apart; the conventions of :mod:`cvtplan.missions.mission` apply (terrain and grade hold forward).
The mission's name is the file name without its extension; CSV carries no description.

Errors name ``file:line:column`` (column = field number from 1) and the value.
The writer uses ``repr`` for floats, so reading a written file gives bit-identical arrays.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.missions._files import MAX_MISSION_CSV_BYTES, read_bytes, write_text_atomic
from cvtplan.missions.mission import (
    CHANNEL_RULES,
    CHANNELS,
    INCREASING,
    NEED_TWO_SAMPLES,
    RULES,
    STEP_ALLOWED,
    Mission,
    channel_set_problem,
    check_terrains,
    first_bad,
    first_bad_channel,
    first_not_increasing,
    first_short_step,
)
from cvtplan.missions.table import Table, table_from_bytes

#: Terrain of every sample when a CSV has no ``terrain`` column: the paper's design terrain.
DEFAULT_TERRAIN = "asphalt"

REQUIRED_COLUMNS = ("time_s", "speed_m_s")
OPTIONAL_COLUMNS = ("terrain", "grade_percent")
#: The measured channels' columns (optional; docs/missions.md), in the order written.
CHANNEL_COLUMNS = tuple(CHANNELS)
COLUMNS = REQUIRED_COLUMNS + OPTIONAL_COLUMNS + CHANNEL_COLUMNS


def parse_csv(data: bytes | str, source: str = "<csv>", name: str | None = None) -> Mission:
    """A mission from CSV bytes or text; ``source`` is the file name used in errors."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    table = table_from_bytes(raw, source)
    _check_columns(table)
    if len(table.rows) < 2:
        raise InputError(f"{source}: {len(table.rows)} data row{'s' if len(table.rows) != 1 else ''}: "
                         f"{NEED_TWO_SAMPLES}")
    values = {}
    for field in ("time_s", "speed_m_s", "grade_percent"):
        if field not in table.header:
            continue
        col = table.column(field)
        a = table.numbers(col, RULES[field].allowed)
        bad = first_bad(field, a)
        if bad is not None:
            raise table.cell_error(bad, col, RULES[field].allowed)
        values[field] = a
    t_col = table.column("time_s")
    bad = first_not_increasing(values["time_s"])
    if bad is not None:
        raise table.cell_error(bad, t_col, f"{INCREASING} {table.rows[bad - 1][t_col].strip()} "
                                           f"(line {table.lines[bad - 1]})")
    bad = first_short_step(values["time_s"])
    if bad is not None:
        raise table.cell_error(bad, t_col, f"{STEP_ALLOWED} {table.rows[bad - 1][t_col].strip()} "
                                           f"(line {table.lines[bad - 1]})")
    if "terrain" in table.header:
        col = table.column("terrain")
        terrain, bad, problem = check_terrains(table.strings(col))
        if bad is not None:
            raise table.cell_error(bad, col, problem)
    else:
        terrain = [DEFAULT_TERRAIN] * len(table.rows)
    channels = {}
    for field in CHANNEL_COLUMNS:
        if field not in table.header:
            continue
        col = table.column(field)
        a = table.numbers(col, CHANNEL_RULES[field].allowed)
        bad = first_bad_channel(field, a)
        if bad is not None:
            raise table.cell_error(bad, col, CHANNEL_RULES[field].allowed)
        channels[field] = a
    return Mission(
        name=name or _stem(source),
        time_s=values["time_s"],
        speed_m_s=values["speed_m_s"],
        terrain=terrain,
        grade_percent=values.get("grade_percent"),
        channels=channels,
    )


def _check_columns(table: Table) -> None:
    for col, name in enumerate(table.header):
        if name not in COLUMNS:
            raise InputError(f"{table.source}:1:{col + 1}: unknown column {name!r}"
                             f"{suggest(name, COLUMNS)}; mission CSV columns: "
                             f"{', '.join(REQUIRED_COLUMNS)} (required), {', '.join(OPTIONAL_COLUMNS)}, "
                             f"and measured channels {', '.join(CHANNEL_COLUMNS)}")
    for name in REQUIRED_COLUMNS:
        if name not in table.header:
            raise InputError(f"{table.source}:1: the header lacks the required column {name!r}; "
                             f"expected a header such as 'time_s,speed_m_s,terrain,grade_percent'")
    problem = channel_set_problem(n for n in table.header if n in CHANNEL_COLUMNS)
    if problem is not None:
        raise InputError(f"{table.source}:1: {problem}")


def _stem(source: str) -> str:
    stem = Path(source).stem
    return stem if stem.strip() else "mission"


def load_csv(path: str | os.PathLike) -> Mission:
    """Read a mission CSV file (see the module docstring)."""
    return parse_csv(read_bytes(path, "mission file", MAX_MISSION_CSV_BYTES), str(path))


def to_csv_text(mission: Mission) -> str:
    """CSV text of a mission; floats as ``repr`` so that reading it back is exact.

    ``grade_percent`` is written only when some grade is not +0.0 (so level missions stay
    two-columns-plus-terrain and -0.0 still round-trips bit for bit).  The measured
    channels follow, each as a column of its name (:data:`CHANNEL_COLUMNS` order); a
    mission without channels is written exactly as before they existed.
    """
    columns = ["time_s", "speed_m_s", "terrain"]
    g = mission.grade_percent
    with_grade = bool(np.any(g != 0) or np.any(np.signbit(g)))
    if with_grade:
        columns.append("grade_percent")
    cols = [map(repr, mission.time_s.tolist()), map(repr, mission.speed_m_s.tolist()),
            mission.terrain.tolist()]
    if with_grade:
        cols.append(map(repr, g.tolist()))
    for name, a in mission.channels.items():
        columns.append(name)
        cols.append(map(repr, a.tolist()))
    lines = [",".join(columns)] + [",".join(row) for row in zip(*cols, strict=True)]
    return "\n".join(lines) + "\n"


def save_csv(mission: Mission, path: str | os.PathLike) -> None:
    """Write the mission as CSV, atomically (see :mod:`cvtplan.missions._files`)."""
    write_text_atomic(path, to_csv_text(mission))

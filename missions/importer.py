"""Robot drive logs (CSV with a header, e.g. BorealTC) turned into missions.

What the importer assumes and does, in order:

* **Columns** are chosen by name: one time column (s) and one or more wheel/side speed
  columns (m/s); other columns are ignored.  Cells of the chosen columns must be plain
  finite numbers, times within +-1e10 s and speeds within +-100 m/s (the mission limits of
  :mod:`missions.mission`); errors name ``file:line:column``.
* **Time stamps** that do not increase (duplicates, jumps back) are dropped, keeping the
  first sample at each time, and counted in the report.
* **Speed** is the mean of the speed columns, and the mission speed is its magnitude:
  reversing counts by its magnitude (the drive works as hard backwards), and is reported.
* **Turning on the spot**: samples whose sides move in opposite directions (some column
  >= +``TURN_MIN_SIDE_M_S`` and some <= -``TURN_MIN_SIDE_M_S``) while the mean is small
  (``|mean| <= TURN_MAX_MEAN_SHARE`` x the largest side magnitude) are reported (episodes
  and seconds).  Their mean speed is near zero, so the mission sees a near-standstill: the
  skid-steer turning energy is not in the paper's model.  With one speed column no turn
  can be detected.
* **Resampling**: onto the uniform grid ``k * dt`` from the first kept sample, ``dt`` the
  given one or the median sample period rounded to two significant digits (BorealTC:
  0.1538 s -> 0.15 s).  The signed mean speed is interpolated linearly and its magnitude
  taken afterwards (a reversal passes through 0 m/s); terrain holds forward.  The grid
  ends at the last point within the log, so a tail shorter than ``dt`` is dropped.
  Mission time starts at 0; the log's first time stamp is in the report.
* **Terrain**: ``terrain`` (a Table I name) for the whole log, or ``terrain_col``, a log
  column mapped with :data:`LOG_TERRAIN_MAP` (any case; Table I names map to themselves).
  With both, ``terrain`` fills unlabelled cells; with the column alone an unlabelled cell
  takes the previous label (the first label before any), counted in the report.

Time for a sample's counts (turning, reversing, unlabelled) is the interval to the next
kept sample.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from models.errors import InputError, suggest
from models.terrain import TERRAINS

from . import _values
from ._files import read_bytes
from ._table import Table, table_from_bytes
from .mission import (MAX_ABS_TIME_S, MAX_SAMPLES, MAX_SPEED_M_S, NEED_TWO_SAMPLES, TIME_ALLOWED, Mission,
                      checked_terrain)

#: Log terrain labels (lower case) to Table I terrains.  BorealTC's labels are not Table I
#: names; the choices: indoor flooring is a hard smooth floor -> tile; sandy loam is a
#: loose natural soil -> dirt; snow has no Table I entry and is the most resistive ground
#: of the logs -> brush, Table I's most resistive terrain (a conservative stand-in: it
#: over- rather than under-states the energy).
LOG_TERRAIN_MAP: dict[str, str] = {
    **{name: name for name in TERRAINS},
    "flooring": "tile",
    "sandy_loam": "dirt",
    "snow": "brush",
}

TURN_MIN_SIDE_M_S = 0.01
TURN_MAX_MEAN_SHARE = 0.25


@dataclass(frozen=True)
class ImportReport:
    """What the importer found and did (see the module docstring)."""

    source: str
    time_column: str
    speed_columns: tuple[str, ...]
    samples_read: int
    non_increasing_dropped: int
    log_start_time_s: float
    log_duration_s: float
    median_log_period_s: float
    max_log_gap_s: float
    sample_period_s: float
    samples_written: int
    tail_dropped_s: float
    reversing_episodes: int
    reversing_s: float
    reversing_distance_m: float
    turn_episodes: int
    turn_samples: int
    turn_s: float
    terrain_source: str
    terrain_seconds: tuple[tuple[str, float], ...]  # (Table I terrain, seconds), in order met
    unlabelled_samples: int
    unlabelled_s: float
    max_speed_m_s: float
    distance_m: float

    def lines(self) -> list[str]:
        terr = ", ".join(f"{k} {v:.1f} s" for k, v in self.terrain_seconds)
        out = [
            f"imported {self.source}",
            f"  samples: {self.samples_read} read, {self.non_increasing_dropped} with a non-increasing "
            f"time stamp dropped",
            f"  time ({self.time_column}): {self.log_duration_s:.2f} s from {self.log_start_time_s:g} s, "
            f"median period {self.median_log_period_s:.4g} s, largest gap {self.max_log_gap_s:.4g} s",
            f"  resampled: every {self.sample_period_s:g} s, {self.samples_written} samples "
            f"({self.tail_dropped_s:.3g} s tail dropped)",
            f"  speed: |mean of {', '.join(self.speed_columns)}|, max {self.max_speed_m_s:.3f} m/s, "
            f"distance {self.distance_m:.1f} m",
            f"  reversing (counted by magnitude): {self.reversing_episodes} episodes, "
            f"{self.reversing_s:.1f} s, {self.reversing_distance_m:.1f} m",
            f"  turning on the spot: {self.turn_episodes} episodes, {self.turn_samples} samples, "
            f"{self.turn_s:.1f} s (near-standstill in the mission; turning energy not modelled)",
            f"  terrain: {self.terrain_source}; {terr}",
        ]
        if self.unlabelled_samples:
            out.append(f"  unlabelled terrain: {self.unlabelled_samples} samples, {self.unlabelled_s:.1f} s, "
                       "filled as described above")
        return out

    def __str__(self):
        return "\n".join(self.lines())


def _runs(mask: np.ndarray) -> int:
    """Number of runs of consecutive True values."""
    return int(np.count_nonzero(mask[1:] & ~mask[:-1]) + (1 if mask.size and mask[0] else 0))


def nice_period_s(period_s: float) -> float:
    """A period rounded to two significant digits (0.153846 -> 0.15, 1.0003 -> 1.0)."""
    digits = 1 - math.floor(math.log10(period_s))
    return round(period_s, digits)


def import_log(
    path: str | os.PathLike,
    time_col: str,
    speed_cols: Sequence[str],
    terrain: str | None = None,
    terrain_col: str | None = None,
    sample_period_s: float | None = None,
    name: str | None = None,
) -> tuple[Mission, ImportReport]:
    """Read a drive log and return the mission and the import report (module docstring)."""
    source = str(path)
    table = table_from_bytes(read_bytes(path, "log file"), source)
    return log_to_mission(table, time_col, speed_cols, terrain, terrain_col, sample_period_s,
                          name or Path(source).stem)


def log_to_mission(table: Table, time_col: str, speed_cols: Sequence[str], terrain: str | None,
                   terrain_col: str | None, sample_period_s: float | None, name: str
                   ) -> tuple[Mission, ImportReport]:
    """:func:`import_log` on a parsed table."""
    source = table.source
    speed_cols = (speed_cols,) if isinstance(speed_cols, str) else tuple(speed_cols)
    if not speed_cols:
        raise InputError("speed columns: give at least one")
    if terrain is None and terrain_col is None:
        raise InputError(f"{source}: no terrain: give a Table I terrain ({', '.join(TERRAINS)}) "
                         "or a terrain column to map")
    if terrain is not None:
        terrain = checked_terrain("terrain", terrain)
    t_col = table.column(time_col)
    v_cols = [table.column(c) for c in speed_cols]
    if len(table.rows) < 2:
        raise InputError(f"{source}: {len(table.rows)} data rows: {NEED_TWO_SAMPLES}")
    t = _bounded_column(table, t_col, TIME_ALLOWED, MAX_ABS_TIME_S)
    sides = np.column_stack([_bounded_column(table, c, _SIDE_SPEED_ALLOWED, MAX_SPEED_M_S) for c in v_cols])

    # Keep a sample only when its time is after every time kept before it.
    running_max = np.maximum.accumulate(t)
    keep = np.concatenate([[True], t[1:] > running_max[:-1]])
    rows = np.flatnonzero(keep)
    t, sides = t[keep], sides[keep]
    if t.size < 2:
        raise InputError(f"{source}: fewer than 2 samples with increasing time stamps: {NEED_TWO_SAMPLES}")
    periods = np.diff(t)
    weight_s = np.append(periods, 0.0)
    median_period = float(np.median(periods))
    dt = (nice_period_s(median_period) if sample_period_s is None
          else _values.number("sample period (--dt)", sample_period_s,
                              f"a finite number > 0 and <= {MAX_ABS_TIME_S:g} s",
                              lambda f: 0 < f <= MAX_ABS_TIME_S))
    span = float(t[-1] - t[0])
    ratio = span / dt * (1 + 1e-12)
    if not ratio < MAX_SAMPLES:  # floor(ratio) + 1 samples; also catches ratio = inf
        raise InputError(f"sample period {dt:g} s: more than {MAX_SAMPLES} samples over the "
                         f"{span:g} s of the log")
    steps = math.floor(ratio)
    if steps < 1:
        raise InputError(f"{source}: the log lasts {span:g} s, less than one sample period {dt:g} s")

    mean = sides.mean(axis=1)
    reversing = mean < 0
    opposite = (sides.max(axis=1) >= TURN_MIN_SIDE_M_S) & (sides.min(axis=1) <= -TURN_MIN_SIDE_M_S)
    turning = opposite & (np.abs(mean) <= TURN_MAX_MEAN_SHARE * np.abs(sides).max(axis=1))

    labels, terrain_source, unlabelled = _terrain_labels(table, rows, terrain, terrain_col)

    grid = np.arange(steps + 1) * dt
    signed = np.interp(grid, t - t[0], mean)
    speed = np.abs(signed)
    hold = np.clip(np.searchsorted(t - t[0], grid, side="right") - 1, 0, t.size - 1)
    terrain_grid = labels[hold]
    description = (f"Imported from the robot log {Path(source).name}: speed |mean({', '.join(speed_cols)})|, "
                   f"resampled every {dt:g} s; terrain {terrain_source}.")
    mission = Mission(name=name, time_s=grid, speed_m_s=speed, terrain=terrain_grid,
                      description=description)
    seconds = {}
    for lab, w in zip(terrain_grid[:-1].tolist(), np.diff(grid).tolist()):
        seconds[lab] = seconds.get(lab, 0.0) + w
    rev_dist = float(np.sum(np.abs(0.5 * (signed[1:] + signed[:-1])) * dt * (signed[1:] + signed[:-1] < 0)))
    report = ImportReport(
        source=source,
        time_column=time_col,
        speed_columns=speed_cols,
        samples_read=len(table.rows),
        non_increasing_dropped=int(len(table.rows) - t.size),
        log_start_time_s=float(t[0]),
        log_duration_s=span,
        median_log_period_s=median_period,
        max_log_gap_s=float(periods.max()),
        sample_period_s=dt,
        samples_written=mission.sample_count,
        tail_dropped_s=span - float(grid[-1]),
        reversing_episodes=_runs(reversing),
        reversing_s=float(weight_s[reversing].sum()),
        reversing_distance_m=rev_dist,
        turn_episodes=_runs(turning),
        turn_samples=int(turning.sum()),
        turn_s=float(weight_s[turning].sum()),
        terrain_source=terrain_source,
        terrain_seconds=tuple(seconds.items()),
        unlabelled_samples=int(unlabelled.sum()),
        unlabelled_s=float(weight_s[unlabelled].sum()),
        max_speed_m_s=mission.max_speed_m_s,
        distance_m=mission.distance_m,
    )
    return mission, report


_SIDE_SPEED_ALLOWED = f"a finite number within +-{MAX_SPEED_M_S:g} m/s (no ground robot drives faster)"


def _bounded_column(table: Table, col: int, allowed: str, limit: float) -> np.ndarray:
    """Column ``col`` as floats, each finite and within +-``limit``, else a cell error."""
    allowed = f"must be {allowed}"
    a = table.numbers(col, allowed)
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~(np.isfinite(a) & (np.abs(a) <= limit)))
    if bad.size:
        raise table.cell_error(int(bad[0]), col, allowed)
    return a


def _terrain_labels(table: Table, rows: np.ndarray, terrain: str | None, terrain_col: str | None):
    """Table I terrain of each kept row, how it was chosen, and which rows were unlabelled."""
    n = rows.size
    if terrain_col is None:
        return np.array([terrain] * n, dtype=np.str_), f"{terrain} (given)", np.zeros(n, dtype=bool)
    col = table.column(terrain_col)
    cells = [table.rows[r][col].strip() for r in rows]
    mapped: list[str | None] = []
    used: dict[str, str] = {}
    for r, cell in zip(rows, cells):
        if not cell:
            mapped.append(None)
            continue
        key = cell.lower().replace(" ", "_").replace("-", "_")
        if key not in LOG_TERRAIN_MAP:
            raise table.cell_error(int(r), col,
                                   f"no Table I terrain for this label{suggest(key, LOG_TERRAIN_MAP)}; "
                                   f"mapped labels: {', '.join(LOG_TERRAIN_MAP)} (or give --terrain "
                                   "for the whole log)")
        mapped.append(LOG_TERRAIN_MAP[key])
        used[cell] = LOG_TERRAIN_MAP[key]
    unlabelled = np.array([m is None for m in mapped], dtype=bool)
    mapping = ", ".join(f"{k}->{v}" for k, v in used.items())
    if terrain is not None:
        filled = [terrain if m is None else m for m in mapped]
        how = f"column {terrain_col!r} ({mapping}), unlabelled cells {terrain}"
    else:
        first = next((m for m in mapped if m is not None), None)
        if first is None:
            raise InputError(f"{table.source}: column {terrain_col!r} has no label at all: give a "
                             "Table I terrain for the log")
        filled, last = [], first
        for m in mapped:
            last = m if m is not None else last
            filled.append(last)
        how = f"column {terrain_col!r} ({mapping}), unlabelled cells take the previous label"
    return np.array(filled, dtype=np.str_), how, unlabelled

"""Robot drive logs (CSV with a header, e.g. BorealTC) turned into missions.

What the importer assumes and does, in order:

* **Columns** are chosen by name: one time column (s) and one or more wheel/side speed
  columns (m/s); other columns are ignored.  Cells of the chosen columns must be plain
  finite numbers, times within +-1e10 s and speeds within +-100 m/s (the mission limits of
  :mod:`cvtplan.missions.mission`); errors name ``file:line:column``.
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
* **Gaps**: an interval between kept samples longer than ``max_gap_s`` (default
  :data:`DEFAULT_MAX_GAP_S` = 5 s) is a gap: the log was not recording, and any speed put
  there is invented.  ``gap`` says what to do (:data:`GAP_RULES`):

  - ``"error"`` (default): an InputError naming the line (message) after the gap;
  - ``"standstill"``: the robot is taken at rest in the gap: grid points strictly inside
    it get speed 0 (the mission ramps to and from 0 over one grid step at each end);
  - ``"split"``: one mission per piece between gaps, each resampled from its own first
    sample (same ``dt`` for all); a piece shorter than one ``dt`` cannot be a mission and
    is dropped and reported (:func:`import_log_pieces`);
  - ``"interpolate"``: the speed is interpolated linearly across the gap (the old
    behaviour), and reported.
* **Terrain**: ``terrain`` for the whole log, or ``terrain_col``, a log column of labels.
  Both go through one mapping, :data:`LOG_TERRAIN_MAP` (any case; spaces and hyphens read
  as underscores; Table I names and the log ground names of
  :data:`cvtplan.models.terrain.TERRAIN_ALIASES` are kept as they are; :data:`TERRAIN_MAP_TEXT`
  lists them).
  With both, ``terrain`` fills unlabelled cells; with the column alone an unlabelled cell
  takes the previous label (the first label before any), counted in the report.

* **Measured channels** (:data:`cvtplan.missions.mission.CHANNELS`), kept beside the
  speed when asked for: ``current_cols`` (one column -> ``current_A``; two -> the first
  ``current_left_A``, the second ``current_right_A``; A, any sign, as logged),
  ``voltage_col`` (-> ``voltage_V``), and with exactly two speed columns (the first left,
  the second right) always the signed ``speed_left_m_s`` and ``speed_right_m_s``, and with
  ``track_width_m`` also ``yaw_rate_rad_s = (right - left) / track_width_m`` (rad/s,
  positive counter-clockwise).  Cells must be plain finite numbers, errors naming
  ``file:line:column``.  They follow the mission's samples: a dropped time stamp drops its
  channel values; on the grid, currents and voltage are cell means
  (:func:`cvtplan.missions.mission.cell_means`: the charge of each grid cell is the log's
  own, so the mission's charge is the log's over the grid's span, the dropped tail
  excepted), side speeds and yaw rate are interpolated as the speed is (so the mission
  speed is |mean of the two side speeds| at every sample), and in a gap taken as
  standstill the side speeds and yaw rate are 0 like the speed while currents and voltage,
  not measured there, are interpolated linearly across it (reported).  With ``gap =
  "split"`` each piece keeps its own stretch of the channels.

Time for a sample's counts (turning, reversing, unlabelled) is the interval to the next
kept sample.
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.messages.shown import distinct
from cvtplan.missions import values as _values
from cvtplan.missions._files import MAX_LOG_BYTES, read_bytes
from cvtplan.missions.mission import (
    CELL_MEAN_CHANNELS,
    CHANNELS,
    MAX_ABS_TIME_S,
    MAX_SAMPLES,
    MAX_SPEED_M_S,
    NEED_TWO_SAMPLES,
    TIME_ALLOWED,
    Mission,
    resample_channel,
)
from cvtplan.missions.table import Table, table_from_bytes
from cvtplan.models.terrain import TERRAIN_ALIASES, TERRAINS

#: Log terrain labels (lower case) accepted by ``--terrain`` and ``--terrain-col``: Table I's
#: names and the log ground names of :data:`cvtplan.models.terrain.TERRAIN_ALIASES`, each
#: kept as its own name in the mission (a parameter file may define it as ``[terrain.NAME]``;
#: where it does not, a log name takes its Table I terrain's constants: snow as brush).
LOG_TERRAIN_MAP: dict[str, str] = {name: name for name in (*TERRAINS, *TERRAIN_ALIASES)}

#: The mapping in words, for help texts and error messages.
TERRAIN_MAP_TEXT = (f"Table I terrains ({', '.join(TERRAINS)}) and the log ground names "
                    + ", ".join(f"{k} (as {v} unless the parameters define it)" for k, v in TERRAIN_ALIASES.items())
                    + ", kept as they are (any case)")

#: What ``gap`` may be (module docstring).
GAP_RULES = ("error", "standstill", "split", "interpolate")
#: Default longest interval between two log samples that is not a gap, in seconds.
DEFAULT_MAX_GAP_S = 5.0

TURN_MIN_SIDE_M_S = 0.01
TURN_MAX_MEAN_SHARE = 0.25

#: Widest track accepted for ``track_width_m`` (``--track-width-m``), m.
MAX_TRACK_WIDTH_M = 100.0
#: Narrowest track accepted, m: 5 cm, narrower than any wheeled or tracked ground robot the
#: planner's models describe (a Husky's is 0.55 m); 1e-300 m turned a 1 m/s speed difference
#: into a yaw rate of 1e300 rad/s and numpy overflow warnings.
MIN_TRACK_WIDTH_M = 0.05
#: Mission channel names of one or two current columns, in the order given.
CURRENT_CHANNELS = {1: ("current_A",), 2: ("current_left_A", "current_right_A")}


def check_track_width(track_width_m: object) -> float:
    """``track_width_m`` as a float: a finite number from :data:`MIN_TRACK_WIDTH_M` to
    :data:`MAX_TRACK_WIDTH_M`."""
    return _values.number("track width (--track-width-m)", track_width_m,
                          f"a finite number from {MIN_TRACK_WIDTH_M:g} to {MAX_TRACK_WIDTH_M:g} m (the distance "
                          "between the left and right wheel or track centres)",
                          lambda f: MIN_TRACK_WIDTH_M <= f <= MAX_TRACK_WIDTH_M)


@dataclass(frozen=True)
class LogChannel:
    """One measured channel of a log before resampling.

    ``name`` a mission channel (:data:`cvtplan.missions.mission.CHANNELS`); ``source`` where it
    came from, for the report (``"curL"``, ``"(velR - velL) / 0.555 m"``); ``time_s`` its own
    sample times, from the origin of :attr:`LogSamples.time_s` (``None``: the log's own
    times, one value per kept log sample); ``where(k)`` locates its sample ``k`` when it has
    times of its own (a bag's battery topic).
    """

    name: str
    source: str
    values: np.ndarray
    time_s: np.ndarray | None = None
    where: Callable[[int], str] | None = None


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
    gap_rule: str = "error"
    max_gap_s: float = DEFAULT_MAX_GAP_S
    gaps: tuple[tuple[float, float], ...] = ()  # (start in log time from its first sample, length), s
    piece: int = 1  # with gap "split": this mission's piece (from 1) of ``pieces``
    pieces: int = 1
    pieces_dropped: tuple[str, ...] = ()  # where each piece shorter than one sample period began
    time_note: str = ""
    speed_rule: str = ""  # how the speed was made, when not "|mean of the speed columns|"
    channels: tuple[tuple[str, str], ...] = ()  # (mission channel, where it came from), as kept
    charge_C: float | None = None  # the mission's charge (trapezoid of its current), C
    channel_notes: tuple[str, ...] = ()  # how the channels were treated where that is not obvious

    def lines(self) -> list[str]:
        terr = ", ".join(f"{k} {v:.1f} s" for k, v in self.terrain_seconds)
        out = [
            f"imported {self.source}",
            f"  samples: {self.samples_read} read, {self.non_increasing_dropped} with a non-increasing "
            f"time stamp dropped",
            f"  time ({self.time_column}{self.time_note}): {self.log_duration_s:.2f} s from "
            f"{_seconds(self.log_start_time_s)} s, median period {self.median_log_period_s:.4g} s, "
            f"largest interval {self.max_log_gap_s:.4g} s",
            self._gap_line(),
            f"  resampled: every {self.sample_period_s:g} s, {self.samples_written} samples "
            + (f"({self.tail_dropped_s:.3g} s tail dropped)" if self.tail_dropped_s > 0 else "(no tail dropped)"),
            f"  speed: {self.speed_rule or '|mean of ' + ', '.join(self.speed_columns) + '|'}, max {self.max_speed_m_s:.3f} m/s, "
            f"distance {self.distance_m:.1f} m",
            f"  reversing (counted by magnitude): {self.reversing_episodes} episodes, "
            f"{self.reversing_s:.1f} s, {self.reversing_distance_m:.1f} m",
            f"  turning on the spot: {self.turn_episodes} episodes, {self.turn_samples} samples, "
            f"{self.turn_s:.1f} s (near-standstill in the mission; its energy is planned with the turning "
            f"rate kept, --track-width-m, and robot.turning = true)",
            f"  terrain: {self.terrain_source}; {terr}",
        ]
        if self.unlabelled_samples:
            out.append(f"  unlabelled terrain: {self.unlabelled_samples} samples, {self.unlabelled_s:.1f} s, "
                       "filled as described above")
        if self.channels:
            out.append("  measured channels kept: " + ", ".join(f"{k} ({v})" for k, v in self.channels))
            if self.charge_C is not None:
                out.append(f"  current: charge {self.charge_C:.1f} C ({self.charge_C / 3600:.4g} Ah) over the "
                           "mission; resampled as cell means, which keep the log's charge")
            out.extend(f"  {note}" for note in self.channel_notes)
        return out

    def _gap_line(self) -> str:
        head = f"  gaps longer than {self.max_gap_s:g} s (--max-gap-s): "
        if not self.gaps:
            return head + "none"
        shown = ", ".join(f"{length:.4g} s at {at:.4g} s" for at, length in self.gaps[:5])
        more = f" and {len(self.gaps) - 5} more" if len(self.gaps) > 5 else ""
        total = sum(length for _, length in self.gaps)
        what = {"standstill": "taken as standstill",
                "interpolate": "speed interpolated linearly across them",
                "split": f"split: this is piece {self.piece} of {self.pieces}"}[self.gap_rule]
        if self.pieces_dropped:
            what += (f" ({len(self.pieces_dropped)} piece(s) shorter than one sample period dropped, "
                     f"at {', '.join(self.pieces_dropped)})")
        return head + f"{len(self.gaps)} ({total:.4g} s: {shown}{more}), {what}"

    def __str__(self):
        return "\n".join(self.lines())


def _seconds(x: float) -> str:
    """A time in s to the microsecond, without trailing zeros (0, 12.5, 1700000000.25)."""
    return f"{x:.6f}".rstrip("0").rstrip(".")


def _runs(mask: np.ndarray) -> int:
    """Number of runs of consecutive True values."""
    return int(np.count_nonzero(mask[1:] & ~mask[:-1]) + (1 if mask.size and mask[0] else 0))


def nice_period_s(period_s: float) -> float:
    """A period rounded to two significant digits (0.153846 -> 0.15, 1.0003 -> 1.0)."""
    digits = 1 - math.floor(math.log10(period_s))
    return round(period_s, digits)


def _terrain_key(label) -> str:
    return str(label).strip().lower().replace(" ", "_").replace("-", "_")


def log_terrain(label: object) -> str | None:
    """The mission's terrain name of a log label through :data:`LOG_TERRAIN_MAP`, or None."""
    return LOG_TERRAIN_MAP.get(_terrain_key(label))


def checked_log_terrain(key: str, label: object) -> str:
    """:func:`log_terrain`, or an InputError ``key = 'label': must be ...`` with near names."""
    mapped = log_terrain(label)
    if mapped is None:
        raise InputError(f"{key} = {_values.show_value(label)}: not a known terrain label"
                         f"{suggest(_terrain_key(label), LOG_TERRAIN_MAP)}; known: {TERRAIN_MAP_TEXT}")
    return mapped


def given_terrain_text(given: object, terrain: str) -> str:
    """How a terrain given for the whole log reads in the report ("snow (given; Table I brush
    unless the parameters define [terrain.snow])")."""
    shown = str(given).strip()
    note = (f"; Table I {TERRAIN_ALIASES[terrain]} unless the parameters define [terrain.{terrain}]"
            if terrain in TERRAIN_ALIASES else "")
    return (f"{terrain} (given{note})" if shown == terrain else f"{shown}->{terrain} (given{note})")


@dataclass(frozen=True)
class LogSamples:
    """A drive log read from any source (CSV, ROS bag), before resampling.

    ``time_s`` strictly increasing; ``sides_m_s`` one column per side/wheel speed (m/s);
    ``terrain`` the Table I terrain per sample.  ``where(k)`` locates sample ``k`` for
    error messages (``file:line`` or ``bag: topic message n``).
    """

    source: str
    time_name: str
    speed_names: tuple[str, ...]
    time_s: np.ndarray
    start_time_s: float
    sides_m_s: np.ndarray
    terrain: np.ndarray
    terrain_source: str
    unlabelled: np.ndarray
    samples_read: int
    dropped: int
    where: Callable[[int], str]
    time_note: str = ""
    speed_rule: str = ""
    channels: tuple[LogChannel, ...] = ()


def import_log(
    path: str | os.PathLike,
    time_col: str,
    speed_cols: Sequence[str],
    terrain: str | None = None,
    terrain_col: str | None = None,
    sample_period_s: float | None = None,
    name: str | None = None,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    gap: str = "error",
    *,
    current_cols: str | Sequence[str] | None = None,
    voltage_col: str | None = None,
    track_width_m: float | None = None,
) -> tuple[Mission, ImportReport]:
    """Read a drive log and return the mission and the import report (module docstring).

    ``gap = "split"`` gives several missions: use :func:`import_log_pieces` for it.
    ``current_cols`` (one or two), ``voltage_col`` and ``track_width_m`` keep measured
    channels (module docstring).
    """
    return only_piece(import_log_pieces(path, time_col, speed_cols, terrain, terrain_col, sample_period_s,
                                     name, max_gap_s, refuse_split_gap(gap), current_cols=current_cols,
                                     voltage_col=voltage_col, track_width_m=track_width_m))


def import_log_pieces(
    path: str | os.PathLike,
    time_col: str,
    speed_cols: Sequence[str],
    terrain: str | None = None,
    terrain_col: str | None = None,
    sample_period_s: float | None = None,
    name: str | None = None,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    gap: str = "error",
    *,
    current_cols: str | Sequence[str] | None = None,
    voltage_col: str | None = None,
    track_width_m: float | None = None,
) -> list[tuple[Mission, ImportReport]]:
    """:func:`import_log` for any ``gap`` rule: one (mission, report) per piece of the log
    (one unless ``gap = "split"``; then the missions are named ``name-1``, ``name-2``, ...)."""
    source = str(path)
    table = table_from_bytes(read_bytes(path, "log file", MAX_LOG_BYTES), source)
    return log_to_missions(table, time_col, speed_cols, terrain, terrain_col, sample_period_s,
                           name or Path(source).stem, max_gap_s, gap, current_cols=current_cols,
                           voltage_col=voltage_col, track_width_m=track_width_m)


def log_to_mission(table: Table, time_col: str, speed_cols: Sequence[str], terrain: str | None,
                   terrain_col: str | None, sample_period_s: float | None, name: str,
                   max_gap_s: float = DEFAULT_MAX_GAP_S, gap: str = "error", *,
                   current_cols: str | Sequence[str] | None = None, voltage_col: str | None = None,
                   track_width_m: float | None = None) -> tuple[Mission, ImportReport]:
    """:func:`import_log` on a parsed table."""
    return only_piece(log_to_missions(table, time_col, speed_cols, terrain, terrain_col, sample_period_s,
                                   name, max_gap_s, refuse_split_gap(gap), current_cols=current_cols,
                                   voltage_col=voltage_col, track_width_m=track_width_m))


def refuse_split_gap(gap: str) -> str:
    """``gap`` itself, unless it is ``"split"`` (which gives several missions: the single-mission importers refuse it)."""
    if gap == "split":
        raise InputError("gap = 'split' gives several missions: use import_log_pieces (or "
                         "missions_from_samples), which returns one per piece")
    return gap


def only_piece(pieces: list[tuple[Mission, ImportReport]]) -> tuple[Mission, ImportReport]:
    """The one mission of a single-piece import (``gap`` other than ``"split"``)."""
    (only,) = pieces
    return only


def log_to_missions(table: Table, time_col: str, speed_cols: Sequence[str], terrain: str | None,
                    terrain_col: str | None, sample_period_s: float | None, name: str,
                    max_gap_s: float = DEFAULT_MAX_GAP_S, gap: str = "error", *,
                    current_cols: str | Sequence[str] | None = None, voltage_col: str | None = None,
                    track_width_m: float | None = None) -> list[tuple[Mission, ImportReport]]:
    """:func:`import_log_pieces` on a parsed table."""
    source = table.source
    speed_cols = (speed_cols,) if isinstance(speed_cols, str) else tuple(speed_cols)
    if not speed_cols:
        raise InputError("speed columns: give at least one")
    current_cols = check_current_cols(current_cols)
    # Columns first: a misspelt column is the first thing to fix, terrain or not.
    t_col = table.column(time_col)
    v_cols = [table.column(c) for c in speed_cols]
    i_cols = [table.column(c) for c in current_cols]
    u_col = None if voltage_col is None else table.column(voltage_col)
    if terrain_col is not None:
        table.column(terrain_col)
    if track_width_m is not None:
        track_width_m = check_track_width(track_width_m)
        if len(speed_cols) != 2:
            raise InputError(f"--track-width-m {track_width_m:g}: the turning rate needs exactly two speed "
                             f"columns, the left side's then the right side's (--speed-cols L,R); "
                             f"given {len(speed_cols)}: {', '.join(speed_cols)}")
    if terrain is None and terrain_col is None:
        raise InputError(f"{source}: no terrain: give --terrain T for the whole log ({TERRAIN_MAP_TEXT}) "
                         "or --terrain-col C, a column of such labels")
    given = terrain
    if terrain is not None:
        terrain = checked_log_terrain("terrain", terrain)
    gap = check_gap_rule(gap)
    max_gap_s = check_max_gap(max_gap_s)
    if len(table.rows) < 2:
        raise InputError(f"{source}: {len(table.rows)} data rows: {NEED_TWO_SAMPLES}")
    t = _bounded_column(table, t_col, TIME_ALLOWED, MAX_ABS_TIME_S)
    sides = np.column_stack([_bounded_column(table, c, _SIDE_SPEED_ALLOWED, MAX_SPEED_M_S) for c in v_cols])
    measured = [(name, table.header[c], _current_column(table, c))
                for name, c in zip(CURRENT_CHANNELS.get(len(i_cols), ()), i_cols, strict=True)]
    if u_col is not None:
        measured.append(("voltage_V", table.header[u_col], _finite_column(table, u_col, "V")))

    # Keep a sample only when its time is after every time kept before it.
    running_max = np.maximum.accumulate(t)
    keep = np.concatenate([[True], t[1:] > running_max[:-1]])
    rows = np.flatnonzero(keep)
    t, sides = t[keep], sides[keep]
    channels = [LogChannel(name, col, values[keep]) for name, col, values in measured]
    channels += side_channels(sides, speed_cols, track_width_m)
    if t.size < 2:
        raise InputError(f"{source}: fewer than 2 samples with increasing time stamps: {NEED_TWO_SAMPLES}")
    labels, terrain_source, unlabelled = _terrain_labels(table, rows, terrain, terrain_col)
    if terrain_col is None:
        terrain_source = given_terrain_text(given, terrain)
    samples = LogSamples(
        source=source, time_name=time_col, speed_names=speed_cols, time_s=t - t[0], start_time_s=float(t[0]),
        sides_m_s=sides, terrain=labels, terrain_source=terrain_source, unlabelled=unlabelled,
        samples_read=len(table.rows), dropped=int(len(table.rows) - t.size),
        where=lambda k: f"{source}:{table.lines[rows[k]]}",
        speed_rule=f"|mean of {', '.join(speed_cols)}|", channels=tuple(channels))
    return missions_from_samples(samples, sample_period_s, name, max_gap_s, gap)


def check_current_cols(current_cols: str | Sequence[str] | None) -> tuple[str, ...]:
    """The current column names (none, one or two), or an InputError for another count."""
    if current_cols is None:
        return ()
    cols = (current_cols,) if isinstance(current_cols, str) else tuple(current_cols)
    if len(cols) not in CURRENT_CHANNELS:
        raise InputError(f"--current-cols {','.join(map(str, cols))}: give one current column (kept as "
                         "current_A) or two, the left side's then the right side's (current_left_A, "
                         f"current_right_A); given {len(cols)}")
    if len(cols) == 2 and cols[0] == cols[1]:
        raise InputError(f"--current-cols {','.join(cols)}: column {cols[0]!r} given twice; give the left "
                         "side's current column then the right side's")
    return cols


def side_channels(sides: np.ndarray, names: Sequence[str], track_width_m: float | None) -> list[LogChannel]:
    """With exactly two side speeds (left, right): the signed side speeds, and with a track
    width the yaw rate (right - left) / width (rad/s, counter-clockwise positive)."""
    if sides.shape[1] != 2:
        return []
    left, right = names
    out = [LogChannel("speed_left_m_s", left, sides[:, 0]), LogChannel("speed_right_m_s", right, sides[:, 1])]
    if track_width_m is not None:
        out.append(LogChannel("yaw_rate_rad_s", f"({right} - {left}) / {track_width_m:g} m",
                              (sides[:, 1] - sides[:, 0]) / track_width_m))
    return out


def check_gap_rule(gap: object) -> str:
    if gap not in GAP_RULES:
        raise InputError(f"gap = {_values.show_value(gap)}: must be one of {', '.join(GAP_RULES)}"
                         f"{suggest(str(gap), GAP_RULES)}")
    return gap


def check_max_gap(max_gap_s: object) -> float:
    return _values.number("largest interval that is not a gap (--max-gap-s)", max_gap_s,
                          "a finite number > 0 s", lambda f: f > 0)


def missions_from_samples(s: LogSamples, sample_period_s: float | None, name: str,
                          max_gap_s: float = DEFAULT_MAX_GAP_S, gap: str = "error"
                          ) -> list[tuple[Mission, ImportReport]]:
    """Resample a log onto a uniform grid and apply the gap rule (module docstring).

    One (mission, report) per piece; more than one only with ``gap = "split"``.
    """
    gap = check_gap_rule(gap)
    max_gap_s = check_max_gap(max_gap_s)
    t = s.time_s
    periods = np.diff(t)
    median_period = float(np.median(periods))
    dt = (nice_period_s(median_period) if sample_period_s is None
          else _values.number("sample period (--dt)", sample_period_s,
                              f"a finite number > 0 and <= {MAX_ABS_TIME_S:g} s",
                              lambda f: 0 < f <= MAX_ABS_TIME_S))
    big = np.flatnonzero(periods > max_gap_s)
    if big.size and gap == "error":
        k = int(big[0])
        more = f" (and {big.size - 1} more)" if big.size > 1 else ""
        raise InputError(
            f"{s.where(k + 1)}: a gap of {periods[k]:.6g} s since the previous sample{more}, longer than "
            f"--max-gap-s {max_gap_s:g} s: the log was not recording there; choose --gap standstill, "
            "--gap split or --gap interpolate, or raise --max-gap-s")
    gaps = tuple((float(t[k] - t[0]), float(periods[k])) for k in big)
    if gap == "split":
        bounds = [0, *(int(k) + 1 for k in big), t.size]
        parts = [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        usable = [(a, b) for a, b in parts if float(t[b - 1] - t[a]) * (1 + 1e-12) >= dt]
        dropped = tuple(s.where(a) for a, b in parts if (a, b) not in usable)
        if not usable:
            raise InputError(f"{s.source}: --gap split: each of the {len(parts)} pieces between gaps is "
                             f"shorter than one sample period {dt:g} s")
    else:
        usable, dropped = [(0, t.size)], ()
    for ch in s.channels:
        if ch.time_s is not None:
            _check_channel_gaps(ch, max_gap_s, gap)
    out = []
    for n, (a, b) in enumerate(usable, start=1):
        piece_name = f"{name}-{n}" if gap == "split" else name
        stand = big if gap == "standstill" else np.array([], dtype=int)
        mission, fields = _resample(s, a, b, dt, piece_name, stand, max_gap_s)
        inside = big[(big >= a) & (big < b - 1)]
        fields["channel_notes"] = fields["channel_notes"] + _gap_channel_notes(s, gap, inside.size)
        report = ImportReport(
            **fields, median_log_period_s=median_period, gap_rule=gap, max_gap_s=max_gap_s, gaps=gaps,
            piece=n, pieces=len(usable), pieces_dropped=dropped, time_note=s.time_note, speed_rule=s.speed_rule,
            source=s.source if gap != "split" else f"{s.source} (piece {n} from {s.where(a)})",
            time_column=s.time_name, speed_columns=s.speed_names,
            samples_read=s.samples_read, non_increasing_dropped=s.dropped)
        out.append((mission, report))
    return out


def _check_channel_gaps(ch: LogChannel, max_gap_s: float, gap: str) -> None:
    """A channel with times of its own: a gap longer than ``max_gap_s`` is an error with
    ``gap = "error"`` (otherwise it is interpolated across, and reported)."""
    periods = np.diff(ch.time_s)
    big = np.flatnonzero(periods > max_gap_s)
    if big.size and gap == "error":
        k = int(big[0])
        more = f" (and {big.size - 1} more)" if big.size > 1 else ""
        raise InputError(
            f"{ch.where(k + 1)}: a gap of {periods[k]:.6g} s since the previous sample{more} of {ch.source}, "
            f"longer than --max-gap-s {max_gap_s:g} s: it was not recording there; choose --gap standstill, "
            "--gap split or --gap interpolate (it is then interpolated across), or raise --max-gap-s")


def _gap_channel_notes(s: LogSamples, gap: str, gaps_inside: int) -> tuple[str, ...]:
    """What the gaps inside one piece did to the channels on the log's own times."""
    own = [name for name in CHANNELS if any(ch.name == name and ch.time_s is None for ch in s.channels)]
    if not gaps_inside or not own or gap not in ("standstill", "interpolate"):
        return ()
    if gap == "interpolate":
        return (f"channels in the {gaps_inside} gap(s): {', '.join(own)} interpolated linearly across, "
                "like the speed",)
    zero = [c for c in own if c not in CELL_MEAN_CHANNELS]
    lin = [c for c in own if c in CELL_MEAN_CHANNELS]
    parts = ([f"{', '.join(zero)} 0 like the speed"] if zero else []) + (
        [f"{', '.join(lin)} not measured there, interpolated linearly across"] if lin else [])
    return (f"channels in the {gaps_inside} gap(s) taken as standstill: {'; '.join(parts)}",)


def _channel_cover(ch: LogChannel, start_s: float, end_s: float, max_gap_s: float) -> str | None:
    """A channel with times of its own, over the mission span [start_s, end_s] of the log's
    times: an error beyond ``max_gap_s`` uncovered at either end, else a note when its end
    values are held over an uncovered stretch (None when it covers the span)."""
    before = float(ch.time_s[0] - start_s)
    after = float(end_s - ch.time_s[-1])
    for what, uncovered in (("starts", before), ("ends", after)):
        if uncovered > max_gap_s:
            when = "after the mission starts" if what == "starts" else "before the mission ends"
            raise InputError(f"{ch.where(0 if what == 'starts' else ch.values.size - 1)}: {ch.source} {what} "
                             f"{uncovered:.6g} s {when}, more than --max-gap-s {max_gap_s:g} s: it does not cover "
                             f"the speed log (raise --max-gap-s to hold its end values over the stretch)")
    held = [f"{x:.3g} s at the {w}" for w, x in (("start", before), ("end", after)) if x > 0]
    return f"{ch.name}: end values held over {' and '.join(held)} ({ch.source} not yet/no longer recording)" \
        if held else None


def _resample(s: LogSamples, a: int, b: int, dt: float, name: str, standstill_gaps: np.ndarray,
              max_gap_s: float = DEFAULT_MAX_GAP_S):
    """Mission and report fields of samples ``a:b`` of ``s`` (module docstring)."""
    t = s.time_s[a:b]
    sides = s.sides_m_s[a:b]
    span = float(t[-1] - t[0])
    ratio = span / dt * (1 + 1e-12)
    if not ratio < MAX_SAMPLES:  # floor(ratio) + 1 samples; also catches ratio = inf
        raise InputError(f"sample period {dt:g} s: more than {MAX_SAMPLES} samples over the "
                         f"{span:g} s of the log")
    steps = math.floor(ratio)
    if steps < 1:
        lasts, period = distinct(span, dt, 6)
        raise InputError(f"{s.source}: the log lasts {lasts} s, less than one sample period {period} s")
    periods = np.diff(t)
    weight_s = np.append(periods, 0.0)
    local_gaps = standstill_gaps[(standstill_gaps >= a) & (standstill_gaps < b - 1)] - a
    weight_s[local_gaps] = 0.0  # time in a gap taken as standstill is neither reversing nor turning

    mean = sides.mean(axis=1)
    reversing = mean < 0
    opposite = (sides.max(axis=1) >= TURN_MIN_SIDE_M_S) & (sides.min(axis=1) <= -TURN_MIN_SIDE_M_S)
    turning = opposite & (np.abs(mean) <= TURN_MAX_MEAN_SHARE * np.abs(sides).max(axis=1))
    unlabelled = s.unlabelled[a:b]

    rel = t - t[0]
    grid = np.arange(steps + 1) * dt
    signed = np.interp(grid, rel, mean)
    for k in local_gaps:  # grid points strictly inside a gap: at rest
        signed[(grid > rel[k]) & (grid < rel[k + 1])] = 0.0
    speed = np.abs(signed)
    hold = np.clip(np.searchsorted(rel, grid, side="right") - 1, 0, t.size - 1)
    terrain_grid = s.terrain[a:b][hold]
    channels: dict[str, np.ndarray] = {}
    notes: list[str] = []
    for ch in s.channels:
        if ch.time_s is None:
            values = resample_channel(ch.name, rel, ch.values[a:b], grid)
            if ch.name not in CELL_MEAN_CHANNELS:  # kinematic: at rest in a gap, as the speed
                for k in local_gaps:
                    values[(grid > rel[k]) & (grid < rel[k + 1])] = 0.0
        else:
            note = _channel_cover(ch, float(t[0]), float(t[0] + grid[-1]), max_gap_s)
            if note:
                notes.append(note)
            values = resample_channel(ch.name, ch.time_s - t[0], ch.values, grid)
        channels[ch.name] = values
    channels = {k: channels[k] for k in CHANNELS if k in channels}
    description = (f"Imported from the robot log {Path(s.source).name}: speed {s.speed_rule}, "
                   f"resampled every {dt:g} s; terrain {s.terrain_source}."
                   + (f" Measured channels: {', '.join(channels)}." if channels else ""))
    mission = Mission(name=name, time_s=grid, speed_m_s=speed, terrain=terrain_grid,
                      description=description, channels=channels)
    sources = {ch.name: ch.source for ch in s.channels}
    seconds: dict[str, float] = {}
    for lab, w in zip(terrain_grid[:-1].tolist(), np.diff(grid).tolist(), strict=True):
        seconds[lab] = seconds.get(lab, 0.0) + w
    rev_dist = float(np.sum(np.abs(0.5 * (signed[1:] + signed[:-1])) * dt * (signed[1:] + signed[:-1] < 0)))
    fields = dict(
        log_start_time_s=float(s.start_time_s + t[0]),
        log_duration_s=span,
        max_log_gap_s=float(periods.max()),
        sample_period_s=dt,
        samples_written=mission.sample_count,
        # what the grid leaves of the log's end; a difference of rounding (the grid's last
        # point a hair past the end) is no tail
        tail_dropped_s=tail_s(span, float(grid[-1]), dt),
        reversing_episodes=_runs(reversing),
        reversing_s=float(weight_s[reversing].sum()),
        reversing_distance_m=rev_dist,
        turn_episodes=_runs(turning),
        turn_samples=int(turning.sum()),
        turn_s=float(weight_s[turning].sum()),
        terrain_source=s.terrain_source,
        terrain_seconds=tuple(seconds.items()),
        unlabelled_samples=int(unlabelled.sum()),
        unlabelled_s=float(weight_s[unlabelled].sum()),
        max_speed_m_s=mission.max_speed_m_s,
        distance_m=mission.distance_m,
        channels=tuple((k, sources[k]) for k in channels),
        charge_C=mission.charge_C,
        channel_notes=tuple(notes),
    )
    return mission, fields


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


def _finite_column(table: Table, col: int, unit: str) -> np.ndarray:
    """Column ``col`` as floats, each finite (any sign), else a cell error naming line and column."""
    allowed = f"must be a finite number ({unit})"
    a = table.numbers(col, allowed)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise table.cell_error(int(bad[0]), col, allowed)
    return a


def _current_column(table: Table, col: int) -> np.ndarray:
    """A current column as floats within the mission's current range, else a cell error."""
    from cvtplan.missions.mission import CURRENT_ALLOWED, MAX_CURRENT_A

    allowed = f"must be {CURRENT_ALLOWED}"
    a = table.numbers(col, allowed)
    bad = np.flatnonzero(~(np.isfinite(a) & (np.abs(a) <= MAX_CURRENT_A)))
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
    for r, cell in zip(rows, cells, strict=True):
        if not cell:
            mapped.append(None)
            continue
        label = log_terrain(cell)
        if label is None:
            raise table.cell_error(int(r), col,
                                   f"not a known terrain label{suggest(_terrain_key(cell), LOG_TERRAIN_MAP)}"
                                   f"; known: {TERRAIN_MAP_TEXT} (or give --terrain for the whole log)")
        mapped.append(label)
        used[cell] = label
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


def tail_s(span_s: float, last_grid_s: float, period_s: float) -> float:
    """The log time after the resampling grid's last point, 0 when that is rounding only
    (within 1e-9 of the period)."""
    tail = span_s - last_grid_s
    return 0.0 if tail <= 1e-9 * period_s else tail

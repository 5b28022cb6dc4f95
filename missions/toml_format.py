"""Mission TOML files (docs/missions.md): segments, shaped as :mod:`cvtplan.missions.segments` says.

```toml
name = "site-inspection"          # optional; default: the file name without extension
description = "what and why"      # optional: assumptions, sources
accel_limit_m_s2 = 0.5            # optional; without it a speed change takes one sample period
sample_period_s = 1.0             # optional; default 1 s (breakpoints are added exactly)

[[segment]]
duration_s = 30.0                 # exactly one of duration_s or distance_m
speed_m_s = 0.0
terrain = "asphalt"               # a Table I name
grade_percent = 0.0               # optional, default 0; positive uphill
```

Errors name the file and the key, ``plan.toml: segment[3].speed_m_s = -1: must be ...``
(segments numbered from 1 in file order); TOML syntax errors keep tomllib's line and
column.  Samples must lie at least 1e-6 s apart (:data:`cvtplan.missions.mission.MIN_TIME_STEP_S`):
a ``sample_period_s`` or a segment's length that would give a shorter step is an error
naming that key (speed changes quicker than that are shaped as a 2e-6 s near-step).  Unknown keys are errors that suggest the nearest known key.
The writer reproduces the segment description (floats as ``repr``), so a mission built
from segments reads back equal, samples bit for bit.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError, reject_unknown_keys
from cvtplan.missions import values as _values
from cvtplan.missions._files import MAX_MISSION_TOML_BYTES, decode_utf8, read_bytes, toml_loads, write_text_atomic
from cvtplan.missions.mission import MIN_TIME_STEP_S, Mission, first_short_step
from cvtplan.missions.segments import DEFAULT_SAMPLE_PERIOD_S, Segment, SegmentPlan

TOP_KEYS = ("name", "description", "accel_limit_m_s2", "sample_period_s", "segment")
SEGMENT_KEYS = ("duration_s", "distance_m", "speed_m_s", "terrain", "grade_percent")
_REQUIRED_SEGMENT_KEYS = ("speed_m_s", "terrain")


def parse_toml(data: bytes | str, source: str = "<toml>") -> Mission:
    """A mission from TOML bytes or text; ``source`` is the file name used in errors."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    text = decode_utf8(raw, source)
    return mission_from_dict(toml_loads(text, source), source)


def mission_from_dict(doc: dict, source: str) -> Mission:
    """The mission of a parsed TOML document (see the module docstring for the keys)."""
    where = f"{source}: "
    reject_unknown_keys(doc, TOP_KEYS, where)
    if "segment" not in doc:
        raise InputError(f"{where}no segments: give at least one [[segment]] table")
    tables = doc["segment"]
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise InputError(f"{where}segment must be an array of tables ([[segment]])")
    segments = tuple(_segment(t, f"{source}: segment[{i}]") for i, t in enumerate(tables, start=1))
    accel = doc.get("accel_limit_m_s2")  # optional by the format: None means "no limit given"
    period = doc.get("sample_period_s", DEFAULT_SAMPLE_PERIOD_S)
    if isinstance(period, (int, float)) and not isinstance(period, bool) and 0 < period < MIN_TIME_STEP_S:
        raise InputError(f"{where}sample_period_s = {period!r}: must be at least {MIN_TIME_STEP_S:g} s "
                         "(the shortest time step)")
    plan = SegmentPlan(segments, accel, period, where=where)
    _check_steps(plan, where)
    name = _values.name(f"{where}name", doc["name"]) if "name" in doc else Path(source).stem
    description = _values.text(f"{where}description", doc.get("description", ""))
    return plan.to_mission(name, description)


def _check_steps(plan: SegmentPlan, where: str) -> None:
    """Samples at least MIN_TIME_STEP_S apart, or an error naming the segment key at fault."""
    t = plan.samples.time_s
    i = first_short_step(t)
    if i is None:
        return
    step = float(t[i] - t[i - 1])
    starts = [tm.start_s for tm in plan.timings]
    k = max(0, int(np.searchsorted(starts, t[i - 1], side="right")) - 1)
    seg, tm = plan.segments[k], plan.timings[k]
    at = f"{where}segment[{k + 1}]"
    shortest = f"below the shortest time step, {MIN_TIME_STEP_S:g} s"
    if tm.duration_s < MIN_TIME_STEP_S:
        key = "duration_s" if seg.duration_s is not None else "distance_m"
        raise InputError(f"{at}.{key} = {getattr(seg, key)!r}: the segment lasts {tm.duration_s:.3g} s, {shortest}")
    raise InputError(f"{where}sample_period_s = {plan.sample_period_s!r}: puts a sample {step:.6g} s from a "
                     f"breakpoint of segment[{k + 1}] (t = {float(t[i - 1])!r} s), {shortest}; use "
                     f"sample_period_s >= {4 * MIN_TIME_STEP_S:g} s")


def _segment(table: dict, where: str) -> Segment:
    reject_unknown_keys(table, SEGMENT_KEYS, f"{where}: ", label="segment keys")
    for key in _REQUIRED_SEGMENT_KEYS:
        if key not in table:
            raise InputError(f"{where}: missing {key}")
    return Segment(where=where, **table)


def load_toml(path: str | os.PathLike) -> Mission:
    """Read a mission TOML file (see the module docstring)."""
    return parse_toml(read_bytes(path, "mission file", MAX_MISSION_TOML_BYTES), str(path))


def to_toml_text(mission: Mission) -> str:
    """The TOML segment file of a mission that was built from segments."""
    plan = mission.segment_plan
    if plan is None:
        raise InputError(f"mission {mission.name!r} has no segment description (it was read from "
                         "samples): save it as CSV instead")
    lines = [f"name = {_basic_string(mission.name)}"]
    if mission.description:
        lines.append(f"description = {_multiline_string(mission.description)}")
    if plan.accel_limit_m_s2 is not None:
        lines.append(f"accel_limit_m_s2 = {plan.accel_limit_m_s2!r}")
    lines.append(f"sample_period_s = {plan.sample_period_s!r}")
    for seg in plan.segments:
        lines += ["", "[[segment]]"]
        if seg.duration_s is not None:
            lines.append(f"duration_s = {seg.duration_s!r}")
        else:
            lines.append(f"distance_m = {seg.distance_m!r}")
        lines += [f"speed_m_s = {seg.speed_m_s!r}", f"terrain = {_basic_string(seg.terrain)}"]
        if seg.grade_percent != 0 or str(seg.grade_percent).startswith("-"):
            lines.append(f"grade_percent = {seg.grade_percent!r}")
    return "\n".join(lines) + "\n"


def save_toml(mission: Mission, path: str | os.PathLike) -> None:
    """Write the mission's segment description as TOML, atomically."""
    write_text_atomic(path, to_toml_text(mission))


def _escape(ch: str) -> str:
    return {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}.get(ch) or (f"\\u{ord(ch):04x}" if ord(ch) < 0x20 or ord(ch) == 0x7F else ch)


def _basic_string(s: str) -> str:
    """A one-line TOML basic string (every control character escaped)."""
    return '"' + "".join(map(_escape, s)) + '"'


def _multiline_string(s: str) -> str:
    """A TOML multi-line basic string keeping line breaks readable.

    The newline right after the opening quotes is trimmed by TOML, so the text starts on
    the next line; quotes and backslashes are escaped, so no ``\"\"\"`` can end it early.
    """
    body = "".join("\n" if ch == "\n" else _escape(ch) for ch in s)
    return '"""\n' + body + '"""'

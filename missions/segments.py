"""Missions described as segments: hold a speed for a duration or a distance.

Shaping (the contract of the TOML format and of :func:`missions.synthesize`):

* The profile starts at the first segment's speed (no ramp): begin with a ``speed_m_s = 0``
  segment to start from rest, and end with one to finish at rest.
* Each later segment begins with the change from the previous segment's speed to its own,
  at the constant acceleration ``accel_limit_m_s2``: the ramp lasts ``|dv| / a``.  Without
  an acceleration limit the change takes one ``sample_period_s`` (as fast as the sampling
  can show a step).  The ramp belongs to the new segment: it is driven on the new
  segment's terrain and grade, and it counts in the new segment's ``duration_s`` or
  ``distance_m``.  A distance segment therefore covers exactly ``distance_m``: the ramp
  distance ``(v_prev + v) / 2 * t_ramp`` and the rest at ``v``.  A segment shorter than
  its ramp is an error (it could not reach its speed).
* Sampling: every ``sample_period_s`` from the start (default 1 s), plus every breakpoint
  exactly (segment starts and ends, ramp ends), so the piecewise-linear samples are the
  profile itself, not an approximation of it.  Grid points closer than a quarter of a
  period to a breakpoint are dropped so no interval is needlessly tiny; intervals then
  never exceed 1.5 periods (two breakpoints just inside the quarters around two grid
  points).

A sample at a segment boundary carries the new segment's terrain and grade (forward hold).
"""
from __future__ import annotations

import functools
import math
from dataclasses import InitVar, dataclass, field
from typing import NamedTuple

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.missions import values as _values
from cvtplan.missions.mission import (
    MAX_ABS_GRADE_PERCENT,
    MAX_ABS_TIME_S,
    MAX_SAMPLES,
    MAX_SPEED_M_S,
    MIN_TIME_STEP_S,
    SPEED_ALLOWED,
    Mission,
    checked_terrain,
)

DEFAULT_SAMPLE_PERIOD_S = 1.0

#: Hardest acceleration limit accepted, m/s^2 (about 100 g; no ground robot accelerates
#: harder).  Leave ``accel_limit_m_s2`` out for changes as fast as the sampling shows.
MAX_ACCEL_M_S2 = 1000.0
#: Longest segment distance accepted, m: what MAX_SPEED_M_S covers in MAX_ABS_TIME_S.
MAX_DISTANCE_M = MAX_SPEED_M_S * MAX_ABS_TIME_S

TIME_SPAN_ALLOWED = f"a finite number > 0 and <= {MAX_ABS_TIME_S:g} s"

# Rounding slack when a segment is exactly as long as its ramp (4.0 s for 2 m/s at 0.5).
_REL_TOL = 1e-9


def accel_limit(key: str, value: object) -> float:
    """An acceleration limit: a finite number > 0 and <= :data:`MAX_ACCEL_M_S2`."""
    return _values.number(key, value, f"a finite number > 0 and <= {MAX_ACCEL_M_S2:g} m/s^2 (100 g)",
                          lambda f: 0 < f <= MAX_ACCEL_M_S2)


@dataclass(frozen=True)
class Segment:
    """Hold ``speed_m_s`` on ``terrain`` for ``duration_s`` or ``distance_m`` (one of them).

    ``where`` only labels errors (e.g. ``"plan.toml: segment[3]"``); it is not stored.
    """

    speed_m_s: float
    terrain: str
    duration_s: float | None = None
    distance_m: float | None = None
    grade_percent: float = 0.0
    where: InitVar[str] = "segment"

    def __post_init__(self, where):
        set_ = functools.partial(object.__setattr__, self)
        set_("speed_m_s", _values.number(f"{where}.speed_m_s", self.speed_m_s, SPEED_ALLOWED,
                                         lambda v: 0 <= v <= MAX_SPEED_M_S))
        if (self.duration_s is None) == (self.distance_m is None):
            given = "both" if self.duration_s is not None else "neither"
            raise InputError(f"{where}: give exactly one of duration_s or distance_m ({given} given)")
        if self.duration_s is not None:
            set_("duration_s", _values.number(f"{where}.duration_s", self.duration_s, TIME_SPAN_ALLOWED,
                                              lambda f: 0 < f <= MAX_ABS_TIME_S))
        else:
            set_("distance_m", _values.number(
                f"{where}.distance_m", self.distance_m,
                f"a finite number > 0 and <= {MAX_DISTANCE_M:g} m", lambda f: 0 < f <= MAX_DISTANCE_M))
            if self.speed_m_s == 0:
                raise InputError(f"{where}.distance_m = {self.distance_m!r}: a distance segment needs "
                                 "speed_m_s > 0 (use duration_s for a stop)")
        set_("grade_percent", _values.number(
            f"{where}.grade_percent", self.grade_percent,
            f"a finite number within +-{MAX_ABS_GRADE_PERCENT:g}",
            lambda g: abs(g) <= MAX_ABS_GRADE_PERCENT))
        _values.text(f"{where}.terrain", self.terrain)
        set_("terrain", checked_terrain(f"{where}.terrain", self.terrain))


class SegmentTiming(NamedTuple):
    """When a segment runs and what it covers (ramp included)."""

    start_s: float
    ramp_s: float
    duration_s: float
    distance_m: float


class Samples(NamedTuple):
    time_s: np.ndarray
    speed_m_s: np.ndarray
    terrain: np.ndarray
    grade_percent: np.ndarray


@dataclass(frozen=True)
class SegmentPlan:
    """Segments plus the shaping settings; validated and timed on construction.

    ``accel_limit_m_s2=None``: speed changes take one ``sample_period_s`` (module docstring).
    ``where`` prefixes errors (e.g. ``"plan.toml: "``); segments are numbered from 1.
    """

    segments: tuple[Segment, ...]
    accel_limit_m_s2: float | None = None
    sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S
    where: InitVar[str] = ""
    timings: tuple[SegmentTiming, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self, where):
        segs = tuple(self.segments)
        if not segs:
            raise InputError(f"{where}no segments: give at least one [[segment]]")
        if not all(isinstance(s, Segment) for s in segs):
            raise InputError(f"{where}segments must be Segment objects")
        object.__setattr__(self, "segments", segs)
        if self.accel_limit_m_s2 is not None:
            object.__setattr__(self, "accel_limit_m_s2", accel_limit(f"{where}accel_limit_m_s2",
                                                                     self.accel_limit_m_s2))
        dt = _values.number(f"{where}sample_period_s", self.sample_period_s, TIME_SPAN_ALLOWED,
                            lambda f: 0 < f <= MAX_ABS_TIME_S)
        object.__setattr__(self, "sample_period_s", dt)
        object.__setattr__(self, "timings", self._time_segments(where))
        end_s = self.timings[-1].start_s + self.timings[-1].duration_s
        if not math.isfinite(end_s) or end_s / dt + 3 * len(segs) > MAX_SAMPLES:
            raise InputError(f"{where}the mission lasts {end_s:.6g} s: at sample_period_s = {dt!r} "
                             f"that is more than {MAX_SAMPLES} samples")

    def ramp_s(self, speed_from_m_s: float, speed_to_m_s: float) -> float:
        """How long the change between two speeds takes (module docstring)."""
        dv = abs(speed_to_m_s - speed_from_m_s)
        if dv == 0:
            return 0.0
        return dv / self.accel_limit_m_s2 if self.accel_limit_m_s2 is not None else self.sample_period_s

    def _time_segments(self, where: str) -> tuple[SegmentTiming, ...]:
        out = []
        start = 0.0
        v_prev = self.segments[0].speed_m_s
        for i, seg in enumerate(self.segments, start=1):
            v = seg.speed_m_s
            ramp = self.ramp_s(v_prev, v)
            ramp_m = 0.5 * (v_prev + v) * ramp
            if seg.duration_s is not None:
                duration, need, have, key = seg.duration_s, ramp, seg.duration_s, "duration_s"
            else:
                duration = ramp + max(seg.distance_m - ramp_m, 0.0) / v
                need, have, key = ramp_m, seg.distance_m, "distance_m"
            if have < need * (1 - _REL_TOL):
                how = (f"at accel_limit_m_s2 = {self.accel_limit_m_s2!r}" if self.accel_limit_m_s2
                       else f"over one sample_period_s = {self.sample_period_s!r} (no accel_limit_m_s2)")
                unit = "s" if key == "duration_s" else "m"
                raise InputError(
                    f"{where}segment[{i}].{key} = {have!r}: shorter than the {need:.6g} {unit} "
                    f"needed to change from {v_prev:g} to {v:g} m/s {how}")
            distance = ramp_m + v * (duration - ramp) if seg.duration_s is not None else seg.distance_m
            if not start + duration <= MAX_ABS_TIME_S:
                raise InputError(f"{where}segment[{i}]: the mission would last {start + duration:.6g} s "
                                 f"by its end: at most {MAX_ABS_TIME_S:g} s are accepted")
            if start + duration <= start:
                raise InputError(f"{where}segment[{i}]: its {duration!r} s do not register after "
                                 f"{start!r} s (too short)")
            out.append(SegmentTiming(start, ramp, duration, distance))
            start += duration
            v_prev = v
        return tuple(out)

    @property
    def duration_s(self) -> float:
        return self.timings[-1].start_s + self.timings[-1].duration_s

    @property
    def distance_m(self) -> float:
        return math.fsum(t.distance_m for t in self.timings)

    @functools.cached_property
    def samples(self) -> Samples:
        """The expansion: breakpoints exactly, plus the uniform grid (module docstring)."""
        starts = np.array([t.start_s for t in self.timings])
        bp_t, bp_v = [0.0], [self.segments[0].speed_m_s]
        for seg, tm in zip(self.segments, self.timings, strict=True):
            end = tm.start_s + tm.duration_s
            ramp_end = tm.start_s + tm.ramp_s
            # A hold too short for the float grid merges into its ramp (the speed reaches the
            # segment's at its end).  A ramp too short for it ends two tolerances after the
            # start instead: a near-step, still within the acceleration limit (the ramp at the
            # limit was shorter still), so distances stay those of the timing.
            tol = max(_REL_TOL * max(1.0, end), MIN_TIME_STEP_S)   # no step below the minimum
            if ramp_end - tm.start_s > tol and end - ramp_end > tol:
                bp_t.append(self._within_limit(bp_t[-1], bp_v[-1], ramp_end, seg.speed_m_s))
                bp_v.append(seg.speed_m_s)
            elif tm.ramp_s > 0 and ramp_end - tm.start_s <= tol and end - tm.start_s > 4 * tol:
                bp_t.append(self._within_limit(bp_t[-1], bp_v[-1], tm.start_s + 2 * tol, seg.speed_m_s))
                bp_v.append(seg.speed_m_s)
            bp_t.append(end)
            bp_v.append(seg.speed_m_s)
        bp_t, bp_v = np.array(bp_t), np.array(bp_v)
        dt = self.sample_period_s
        grid = np.arange(math.floor(bp_t[-1] / dt) + 1) * dt
        pos = np.clip(np.searchsorted(bp_t, grid), 1, bp_t.size - 1)
        gap = np.minimum(np.abs(grid - bp_t[pos - 1]), np.abs(bp_t[pos] - grid))
        grid = grid[gap >= 0.25 * dt]
        t = np.concatenate([bp_t, grid])
        v = np.concatenate([bp_v, np.interp(grid, bp_t, bp_v)])
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        seg_index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)
        terrain = np.array([s.terrain for s in self.segments], dtype=np.str_)[seg_index]
        grade = np.array([s.grade_percent for s in self.segments])[seg_index]
        for a in (t, v, terrain, grade):
            a.setflags(write=False)
        return Samples(t, v, terrain, grade)

    def _within_limit(self, t0: float, v0: float, t1: float, v1: float) -> float:
        """``t1``, moved up by ulps if rounding made |v1 - v0| / (t1 - t0) exceed the limit."""
        if not self.accel_limit_m_s2:
            return t1
        for _ in range(64):
            if abs(v1 - v0) / (t1 - t0) <= self.accel_limit_m_s2:
                return t1
            t1 = float(np.nextafter(t1, math.inf))
        raise RuntimeError(f"ramp from {v0!r} m/s at {t0!r} s to {v1!r} m/s cannot end near {t1!r} s "
                           f"within accel_limit_m_s2 = {self.accel_limit_m_s2!r}")

    def to_mission(self, name: str, description: str = "") -> Mission:
        """The expansion as a Mission.  A segment plan is a made-up profile: the mission has
        no measured channels (:data:`cvtplan.missions.mission.CHANNELS`), and a Mission
        refuses a segment plan together with channels."""
        s = self.samples
        return Mission(name=name, time_s=s.time_s, speed_m_s=s.speed_m_s, terrain=s.terrain,
                       grade_percent=s.grade_percent, description=description, segment_plan=self)

    def repeated(self, n: int) -> SegmentPlan:
        """The segments ``n`` times over, shaped as one plan."""
        n = _values.integer("repeat count", n, minimum=1)
        return SegmentPlan(self.segments * n, self.accel_limit_m_s2, self.sample_period_s)

"""The mission: what the robot must drive, sampled in time.

A mission is a speed profile ``speed_m_s`` at times ``time_s`` with a Table I terrain and a
road grade per sample.  Conventions every reader, writer and the planner share:

* Speed is piecewise linear between samples (distance is the trapezoid rule, exact for it).
* ``terrain[i]`` and ``grade_percent[i]`` hold from ``time_s[i]`` until ``time_s[i+1]``
  (forward hold); the value at the last sample only closes the profile.
* Times are finite and strictly increasing, consecutive ones at least
  :data:`MIN_TIME_STEP_S` (1 microsecond) apart, otherwise with any spacing; they need not
  start at zero (``duration_s`` is last minus first), and lie within +-:data:`MAX_ABS_TIME_S`.
  At least two samples: a plan needs a duration.
* Speeds are finite, >= 0 and <= :data:`MAX_SPEED_M_S`: the robot's speed magnitude
  (reversing counts by magnitude).
* Grades are finite, within +-100 % (45 degrees), positive uphill.

The arrays are numpy arrays, copied on construction and made read-only.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.models.errors import InputError, suggest
from cvtplan.models.terrain import TERRAINS

from . import _values

if TYPE_CHECKING:  # pragma: no cover
    from .segments import SegmentPlan

#: Largest mission accepted (samples).  It guards against a typo such as
#: ``duration_s = 1e12`` turning into an out-of-memory crash: 2 million samples is
#: 23 days at 1 s.
MAX_SAMPLES = 2_000_000

#: Why a mission needs two samples; used by every reader so the wording is the same.
NEED_TWO_SAMPLES = "a mission needs at least 2 samples (a plan needs a duration)"

#: Steepest road grade accepted, percent either way (45 degrees): the one cap for mission
#: files, built missions and ``cvtplan check``'s ``grade_percent`` keys.
MAX_ABS_GRADE_PERCENT = 100.0

#: Fastest mission speed accepted, m/s: no ground robot drives faster (360 km/h).  The cap
#: also keeps every product of speeds, masses and times finite.
MAX_SPEED_M_S = 100.0

#: Largest time stamp magnitude accepted, s (about 317 years): room for Unix time stamps in
#: seconds, and durations and distances stay finite (at most 2e10 s, 2e12 m).
MAX_ABS_TIME_S = 1e10

#: Shortest time step accepted between consecutive samples, s.  No ground robot's speed
#: log or plan needs finer (a 100 kHz log has 10 us), and the planner divides by the step
#: (accelerations, quadrature weights): a step of 1e-300 s would turn into inf and NaN.
MIN_TIME_STEP_S = 1e-6

SPEED_ALLOWED = f"a finite number >= 0 and <= {MAX_SPEED_M_S:g} m/s (no ground robot drives faster)"
TIME_ALLOWED = f"a finite number within +-{MAX_ABS_TIME_S:g} s"
GRADE_ALLOWED = f"a finite number within +-{MAX_ABS_GRADE_PERCENT:g} % (45 degrees; negative is downhill)"


@dataclass(frozen=True)
class Rule:
    """What a per-sample value must satisfy, as a vectorised test and as words."""

    allowed: str
    ok: Callable[[np.ndarray], np.ndarray]


#: Per-sample rules, one definition for the Mission, the CSV reader and the importer.
RULES: dict[str, Rule] = {
    "time_s": Rule(f"must be {TIME_ALLOWED}", lambda t: np.isfinite(t) & (np.abs(t) <= MAX_ABS_TIME_S)),
    "speed_m_s": Rule(f"must be {SPEED_ALLOWED}",
                      lambda v: np.isfinite(v) & (v >= 0) & (v <= MAX_SPEED_M_S)),
    "grade_percent": Rule(
        f"must be {GRADE_ALLOWED}",
        lambda g: np.isfinite(g) & (np.abs(g) <= MAX_ABS_GRADE_PERCENT),
    ),
}

INCREASING = "must be greater than the previous time"
STEP_ALLOWED = f"must be at least {MIN_TIME_STEP_S:g} s (the shortest time step) after the previous time"


def first_bad(field: str, values: np.ndarray) -> int | None:
    """Index of the first value of ``field`` that breaks its rule, or None."""
    with np.errstate(all="ignore"):
        bad = ~RULES[field].ok(values)
    return int(np.argmax(bad)) if bad.any() else None


def first_not_increasing(time_s: np.ndarray) -> int | None:
    """Index i of the first time with ``time_s[i] <= time_s[i-1]``, or None."""
    bad = np.diff(time_s) <= 0
    return int(np.argmax(bad)) + 1 if bad.any() else None


def first_short_step(time_s: np.ndarray) -> int | None:
    """Index i of the first time less than :data:`MIN_TIME_STEP_S` after ``time_s[i-1]``, or None."""
    bad = np.diff(time_s) < MIN_TIME_STEP_S
    return int(np.argmax(bad)) + 1 if bad.any() else None


def terrain_problem(name: object) -> str | None:
    """None for a Table I name (any case, surrounding blanks ignored), else what is wrong."""
    key = str(name).strip().lower()
    if key in TERRAINS:
        return None
    return (f"must be a Table I terrain{suggest(key, TERRAINS)}; "
            f"known terrains: {', '.join(TERRAINS)}")


def canonical_terrain(name: object) -> str:
    """The Table I spelling of a valid terrain name (see :func:`terrain_problem`)."""
    return str(name).strip().lower()


def checked_terrain(key: str, name: object) -> str:
    """The Table I spelling of ``name``, or an InputError ``key = 'name': must be ...``."""
    problem = terrain_problem(name)
    if problem is not None:
        raise InputError(f"{key} = {_values.show_value(name)}: {problem}")
    return canonical_terrain(name)


def check_terrains(names: Iterable[object]) -> tuple[np.ndarray, int | None, str | None]:
    """(Table I spellings, index of the first unknown name or None, what is wrong with it).

    Each distinct name is looked up once, so long missions validate quickly.
    """
    raw = np.array([str(x) for x in names], dtype=np.str_)
    uniq, inverse = np.unique(raw, return_inverse=True)
    problems = [terrain_problem(u) for u in uniq]
    bad = [k for k, p in enumerate(problems) if p is not None]
    if bad:
        first = int(np.flatnonzero(np.isin(inverse, bad))[0])
        return raw, first, problems[inverse[first]]
    canonical = np.array([canonical_terrain(u) for u in uniq], dtype=np.str_)
    return canonical[inverse], None, None


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _float_array(values, field: str, where: str) -> np.ndarray:
    try:
        a = np.array(values, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise InputError(f"{where}: {field} must be a sequence of numbers ({e})") from None
    if a.ndim != 1:
        raise InputError(f"{where}: {field} must be one-dimensional, got shape {a.shape}")
    return a


@dataclass(frozen=True, eq=False, repr=False)
class Mission:
    """A validated mission (see the module docstring for the conventions).

    ``grade_percent=None`` means level ground.  ``segment_plan`` is the segment description
    the samples were expanded from, when there is one (TOML missions, synthesised ones); it
    must expand to exactly these samples, and it is what :func:`missions.save_toml` writes.
    """

    name: str
    time_s: np.ndarray
    speed_m_s: np.ndarray
    terrain: np.ndarray
    grade_percent: np.ndarray | None = None
    description: str = ""
    segment_plan: SegmentPlan | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"mission name {self.name!r}: must be a non-empty string")
        if not isinstance(self.description, str):
            raise InputError(f"mission {self.name!r}: description must be a string")
        where = f"mission {self.name!r}"
        t = _float_array(self.time_s, "time_s", where)
        n = t.size
        if n < 2:
            raise InputError(f"{where} has {n} sample{'s' if n != 1 else ''}: {NEED_TWO_SAMPLES}")
        if n > MAX_SAMPLES:
            raise InputError(f"{where} has {n} samples: at most {MAX_SAMPLES} are accepted")
        v = _float_array(self.speed_m_s, "speed_m_s", where)
        g = (np.zeros(n) if self.grade_percent is None
             else _float_array(self.grade_percent, "grade_percent", where))
        ter = self.terrain
        if isinstance(ter, str):
            raise InputError(f"{where}: terrain must be one name per sample, not one string")
        ter = list(ter)
        for field, a in (("speed_m_s", v), ("terrain", ter), ("grade_percent", g)):
            if len(a) != n:
                raise InputError(f"{where}: {field} has {len(a)} values for {n} times")
        for field, a in (("time_s", t), ("speed_m_s", v), ("grade_percent", g)):
            i = first_bad(field, a)
            if i is not None:
                raise InputError(f"{where}: {field}[{i}] = {float(a[i])!r}: {RULES[field].allowed}")
        i = first_not_increasing(t)
        if i is not None:
            raise InputError(f"{where}: time_s[{i}] = {float(t[i])!r}: {INCREASING} {float(t[i - 1])!r}")
        i = first_short_step(t)
        if i is not None:
            raise InputError(f"{where}: time_s[{i}] = {float(t[i])!r}: {STEP_ALLOWED} {float(t[i - 1])!r} "
                             f"(a step of {float(t[i] - t[i - 1]):.3g} s)")
        terrain, i, problem = check_terrains(ter)
        if i is not None:
            raise InputError(f"{where}: terrain[{i}] = {str(ter[i])!r}: {problem}")
        for field, a in (("time_s", t), ("speed_m_s", v), ("grade_percent", g), ("terrain", terrain)):
            object.__setattr__(self, field, _readonly(a))
        if self.segment_plan is not None:
            from .segments import SegmentPlan  # segments builds Missions: import on use
            if not isinstance(self.segment_plan, SegmentPlan):
                raise InputError(f"{where}: segment_plan must be a SegmentPlan or None")
            if not self._matches_plan():
                raise InputError(f"{where}: the samples are not the expansion of its segment_plan")

    def _matches_plan(self) -> bool:
        s = self.segment_plan.samples
        return all(np.array_equal(a, b) for a, b in (
            (self.time_s, s.time_s), (self.speed_m_s, s.speed_m_s),
            (self.terrain, s.terrain), (self.grade_percent, s.grade_percent)))

    # -- derived quantities -------------------------------------------------------------
    @property
    def sample_count(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Distance driven: the trapezoid rule, exact for the piecewise-linear speed."""
        v = self.speed_m_s
        return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(self.time_s)))

    @property
    def terrains_used(self) -> tuple[str, ...]:
        """Distinct terrains in order of first appearance (the last sample's included)."""
        return tuple(dict.fromkeys(self.terrain.tolist()))

    @property
    def max_speed_m_s(self) -> float:
        return float(self.speed_m_s.max())

    @property
    def standstill_share(self) -> float:
        """Share of the duration spent at exactly zero speed (intervals with both ends 0)."""
        v, dt = self.speed_m_s, np.diff(self.time_s)
        return float(np.sum(dt[(v[1:] == 0) & (v[:-1] == 0)]) / self.duration_s)

    def speed_histogram(self, bin_edges_m_s: Sequence[float] | np.ndarray) -> np.ndarray:
        """Share of the duration (0..1) with the speed in each bin, time-weighted.

        Bins are ``[e_k, e_k+1)``, the last one closed, like ``numpy.histogram``.  The speed
        is linear between samples, so an interval whose ends differ spreads its time evenly
        over the speeds it passes through; a flat interval puts all of its time in one bin
        (standstill falls in the bin that starts at 0).  Time at speeds outside the edges is
        in no bin, so the shares then sum to less than 1.
        """
        edges = _float_array(bin_edges_m_s, "bin_edges_m_s", f"mission {self.name!r}")
        if edges.size < 2 or not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
            raise InputError(f"bin_edges_m_s = {edges.tolist()}: must be at least 2 finite, "
                             "strictly increasing speeds")
        v0, v1 = self.speed_m_s[:-1], self.speed_m_s[1:]
        dt = np.diff(self.time_s)
        lo, hi = np.minimum(v0, v1), np.maximum(v0, v1)
        ramp = hi > lo
        span = np.where(ramp, hi - lo, 1.0)

        def time_below(x: float, closed: bool) -> float:
            # Time with speed < x (<= x for the closing edge): flat pieces count whole,
            # ramps by the fraction of their speed range below x.
            flat_below = (lo <= x) if closed else (lo < x)
            with np.errstate(over="ignore"):  # a ramp over a subnormal speed range: the fraction is 0 or 1
                frac = np.where(ramp, np.clip((x - lo) / span, 0.0, 1.0), flat_below)
            return float(np.sum(dt * frac))

        below = np.array([time_below(x, closed=(k == edges.size - 1)) for k, x in enumerate(edges)])
        return np.diff(below) / self.duration_s

    # -- new missions from this one ----------------------------------------------------
    def repeat(self, n: int) -> Mission:
        """The mission driven ``n`` times in a row.

        A mission with a segment plan repeats its segments (the change from the last speed
        back to the first is then shaped like any segment transition).  Otherwise the copies
        are joined end to start: when the end speed equals the start speed the two samples
        merge; when they differ the speed changes linearly over one median sample period,
        which adds that much time per join.
        """
        n = _values.integer("repeat count", n, minimum=1)
        name = self.name if n == 1 else f"{self.name} x{n}"
        description = self.description if n == 1 else (
            f"{self.name} driven {n} times in a row.\n{self.description}".rstrip())
        if self.segment_plan is not None:
            return self.segment_plan.repeated(n).to_mission(name, description)
        if (self.sample_count - 1) * n + 1 > MAX_SAMPLES:
            raise InputError(f"mission {self.name!r} repeated {n} times would have more than "
                             f"{MAX_SAMPLES} samples")
        t = self.time_s - self.time_s[0]
        merge = self.speed_m_s[-1] == self.speed_m_s[0]
        period = self.duration_s if merge else self.duration_s + float(np.median(np.diff(t)))
        keep = slice(1, None) if merge else slice(None)
        times = [t] + [t[keep] + k * period for k in range(1, n)]
        return Mission(
            name=name,
            time_s=np.concatenate(times) + self.time_s[0],
            speed_m_s=np.concatenate([self.speed_m_s] + [self.speed_m_s[keep]] * (n - 1)),
            terrain=np.concatenate([self.terrain] + [self.terrain[keep]] * (n - 1)),
            grade_percent=np.concatenate([self.grade_percent] + [self.grade_percent[keep]] * (n - 1)),
            description=description,
        )

    def resampled(self, dt_s: float, option: str | None = None) -> Mission:
        """The mission on the uniform grid ``time_s[0] + k dt_s``.

        Speed is interpolated linearly; terrain and grade keep their forward hold.  The grid
        stops at the last point within the mission, so a tail shorter than ``dt_s`` is
        dropped (the duration becomes a multiple of ``dt_s``).  The segment plan is not
        kept: the samples are no longer its expansion.  ``option`` (e.g. ``"--dt"``) names
        the value in the messages as the command's option, instead of ``dt_s = ...``.
        """
        try:
            dt = _values.number("dt_s", dt_s, f"a finite number >= {MIN_TIME_STEP_S:g} s (the shortest time step)",
                                lambda f: f >= MIN_TIME_STEP_S)
        except InputError as e:
            if option is None:
                raise
            raise InputError(f"{option} {str(e).removeprefix('dt_s = ')}") from None
        what = f"dt_s = {dt!r}" if option is None else f"{option} {dt:g}"
        ratio = self.duration_s / dt * (1 + 1e-12)
        if not ratio < MAX_SAMPLES:  # floor(ratio) + 1 samples; also catches ratio = inf
            raise InputError(f"{what}: would give more than {MAX_SAMPLES} samples of the "
                             f"{self.duration_s:g}-s mission" + ("" if option is None else f"; raise {option}"))
        steps = math.floor(ratio)
        if steps < 1:
            raise InputError(f"{what}: longer than the mission ({self.duration_s!r} s)")
        t_new = np.arange(steps + 1) * dt
        return Mission(
            name=self.name,
            time_s=t_new + self.time_s[0],
            speed_m_s=np.interp(t_new, self.time_s - self.time_s[0], self.speed_m_s),
            terrain=self.terrain[self.hold_index(t_new + self.time_s[0])],
            grade_percent=self.grade_percent[self.hold_index(t_new + self.time_s[0])],
            description=self.description,
        )

    def hold_index(self, time_s: float | np.ndarray) -> np.ndarray:
        """Index of the sample whose forward-held terrain and grade apply at each time."""
        i = np.searchsorted(self.time_s, np.asarray(time_s, dtype=float), side="right") - 1
        return np.clip(i, 0, self.sample_count - 1)

    # -- equality and display ----------------------------------------------------------
    def __eq__(self, other):
        if not isinstance(other, Mission):
            return NotImplemented
        return (self.name == other.name and self.description == other.description
                and self.segment_plan == other.segment_plan
                and all(np.array_equal(getattr(self, f), getattr(other, f))
                        for f in ("time_s", "speed_m_s", "terrain", "grade_percent")))

    __hash__ = None

    def __repr__(self):
        return (f"Mission(name={self.name!r}, samples={self.sample_count}, "
                f"duration_s={self.duration_s:.6g}, distance_m={self.distance_m:.6g}, "
                f"terrains={list(self.terrains_used)})")


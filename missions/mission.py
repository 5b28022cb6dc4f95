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
* **Measured channels** (optional, :data:`CHANNELS`): what a robot log measured besides the
  speed, one value per sample, linear in time between samples like the speed (so a
  channel's integral is the trapezoid rule).  ``current_A`` (one current), or
  ``current_left_A`` and ``current_right_A`` (both sides, together): motor or battery
  current in A, positive while drawing from the battery, any sign accepted;
  ``voltage_V``: battery voltage in V; ``yaw_rate_rad_s``: turning rate in rad/s, positive
  counter-clockwise seen from above (right side faster); ``speed_left_m_s`` and
  ``speed_right_m_s`` (together): signed side ground speeds in m/s, negative reversing,
  within +-:data:`MAX_SPEED_M_S`.  Every value finite.  The planner does not use them; they
  are kept for calibration and comparison.

The arrays are numpy arrays, copied on construction and made read-only; ``channels`` is a
read-only mapping of read-only arrays, in :data:`CHANNELS` order.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.missions import values as _values
from cvtplan.models.terrain import NAME_RULE, TERRAIN_ALIASES, TERRAINS, known_terrain_names, valid_terrain_name

if TYPE_CHECKING:  # pragma: no cover
    from cvtplan.missions.segments import SegmentPlan

@runtime_checkable
class _Expanded(Protocol):
    """What a Mission asks of its ``segment_plan`` (a :class:`cvtplan.missions.segments.SegmentPlan`):
    the samples it expands to."""

    @property
    def samples(self) -> Mission: ...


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

#: Measured channels a mission may carry (module docstring): name -> unit.
CHANNELS: dict[str, str] = {
    "current_A": "A",
    "current_left_A": "A",
    "current_right_A": "A",
    "voltage_V": "V",
    "yaw_rate_rad_s": "rad/s",
    "speed_left_m_s": "m/s",
    "speed_right_m_s": "m/s",
}
#: Channels read as rates of a conserved quantity (charge; voltage alike): a resampled
#: value is the mean over the new sample's cell (half way to each neighbour), so the
#: trapezoid integral over the samples is kept (:func:`cell_means`).  The others (the
#: kinematic channels) are interpolated linearly, as the speed is.
CELL_MEAN_CHANNELS = ("current_A", "current_left_A", "current_right_A", "voltage_V")
#: Channels that only come together.
CHANNEL_PAIRS = (("current_left_A", "current_right_A"), ("speed_left_m_s", "speed_right_m_s"))
SIDE_SPEED_ALLOWED = f"a finite number within +-{MAX_SPEED_M_S:g} m/s (no ground robot drives faster)"
#: Largest current magnitude a current channel may carry, A: far above any ground robot's motors
#: (hundreds of A), and a bound that keeps a fit's squared residuals inside the float range.
MAX_CURRENT_A = 1e4
CURRENT_ALLOWED = f"a finite number (A), at most {MAX_CURRENT_A:g} A in magnitude (no ground robot's motors draw more)"

#: Per-channel rules (the CSV reader and the Mission share them).
CHANNEL_RULES: dict[str, Rule] = {
    **{name: Rule(f"must be a finite number ({unit})", lambda a: np.isfinite(a))
       for name, unit in CHANNELS.items()},
    **{name: Rule(f"must be {CURRENT_ALLOWED}", lambda a: np.isfinite(a) & (np.abs(a) <= MAX_CURRENT_A))
       for name in ("current_A", "current_left_A", "current_right_A")},
    "speed_left_m_s": Rule(f"must be {SIDE_SPEED_ALLOWED}",
                           lambda a: np.isfinite(a) & (np.abs(a) <= MAX_SPEED_M_S)),
    "speed_right_m_s": Rule(f"must be {SIDE_SPEED_ALLOWED}",
                            lambda a: np.isfinite(a) & (np.abs(a) <= MAX_SPEED_M_S)),
}


def channel_set_problem(names: Iterable[str]) -> str | None:
    """None when ``names`` is an allowed set of channels, else what is wrong with it."""
    names = set(names)
    for name in sorted(names - set(CHANNELS)):
        return (f"unknown channel {name!r}{suggest(name, CHANNELS)}; channels: {', '.join(CHANNELS)}")
    for pair in CHANNEL_PAIRS:
        have = [p for p in pair if p in names]
        if len(have) == 1:
            other = pair[1 - pair.index(have[0])]
            return f"channel {have[0]} without {other}: the two sides come together"
    if "current_A" in names and "current_left_A" in names:
        return "current_A with current_left_A and current_right_A: give one current or the two sides"
    return None


def first_bad_channel(name: str, values: np.ndarray) -> int | None:
    """Index of the first value of channel ``name`` that breaks its rule, or None."""
    with np.errstate(all="ignore"):
        bad = ~CHANNEL_RULES[name].ok(values)
    return int(np.argmax(bad)) if bad.any() else None


def integral(time_s: np.ndarray, values: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """The integral from ``time_s[0]`` to each of ``at_s`` of the piecewise-linear signal
    (``time_s``, ``values``), held at its end values outside ``time_s``."""
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(values, dtype=float)
    x = np.asarray(at_s, dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    xc = np.clip(x, t[0], t[-1])
    i = np.clip(np.searchsorted(t, xc, side="right") - 1, 0, t.size - 2)
    inside = cum[i] + 0.5 * (y[i] + np.interp(xc, t, y)) * (xc - t[i])
    return inside + y[0] * np.minimum(x - t[0], 0.0) + y[-1] * np.maximum(x - t[-1], 0.0)


def cell_means(time_s: np.ndarray, values: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """Values on ``grid_s`` (increasing, two points at least) that keep the integral.

    Each grid point's value is the mean of the piecewise-linear signal (``time_s``,
    ``values``; held at its end values outside ``time_s``) over the point's cell: from half
    way to the previous grid point to half way to the next, the first and last cells
    stopping at the grid's ends.  The cells' widths are the trapezoid weights of the grid,
    so the trapezoid integral of the result over ``grid_s`` equals the signal's integral
    from ``grid_s[0]`` to ``grid_s[-1]`` (to rounding), and so does every cell's.  For a
    current that is the charge: resampling a noisy current this way keeps the charge
    where point interpolation would alias it.
    """
    g = np.asarray(grid_s, dtype=float)
    edges = np.concatenate([g[:1], 0.5 * (g[1:] + g[:-1]), g[-1:]])
    return np.diff(integral(time_s, values, edges)) / np.diff(edges)


def resample_channel(name: str, time_s: np.ndarray, values: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """Channel ``name`` on ``grid_s``: cell means for :data:`CELL_MEAN_CHANNELS`, linear
    interpolation (held at the ends) for the others."""
    if name in CELL_MEAN_CHANNELS:
        return cell_means(time_s, values, grid_s)
    return np.interp(grid_s, time_s, values)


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
    """None for a well-formed terrain name (any case, surrounding blanks ignored), else what
    is wrong.  Any well-formed name is a terrain here: a Table I terrain, a log's ground name
    (:data:`cvtplan.models.terrain.TERRAIN_ALIASES`) or a ``[terrain.NAME]`` of a parameter
    file; which one, and its constants, is decided where the mission meets the parameters
    (:meth:`cvtplan.parameters.params.Parameters.terrain`), which refuses an unknown name."""
    key = str(name).strip().lower()
    if valid_terrain_name(key):
        return None
    known = known_terrain_names()
    return (f"must be a terrain name of {NAME_RULE}{suggest(key, known)}: a Table I terrain "
            f"({', '.join(TERRAINS)}), a log ground name ({', '.join(TERRAIN_ALIASES)}) or a "
            f"[terrain.NAME] of the parameter file")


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


class Channels(Mapping):
    """A mission's measured channels: a read-only mapping of name -> read-only array, in the
    order of :data:`CHANNELS`.  Unlike ``types.MappingProxyType`` it pickles, so a mission
    with channels goes to a sweep's worker processes."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, np.ndarray] | None = None):
        object.__setattr__(self, "_data", dict(data or {}))

    def __getitem__(self, key: str) -> np.ndarray:
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __setattr__(self, name, value):
        raise AttributeError("a mission's channels are read-only")

    def __reduce__(self):
        return (Channels, (self._data,))

    def __repr__(self) -> str:
        return f"Channels({list(self._data)})"


@dataclass(frozen=True, eq=False, repr=False)
class Mission:
    """A validated mission (see the module docstring for the conventions).

    ``grade_percent=None`` means level ground.  ``segment_plan`` is the segment description
    the samples were expanded from, when there is one (TOML missions, synthesised ones); it
    must expand to exactly these samples, and it is what :func:`missions.save_toml` writes.
    ``channels`` maps measured channel names (:data:`CHANNELS`) to one value per sample
    (module docstring); ``None`` or empty for none.  A segment plan describes a made-up
    profile, so a mission has channels or a segment plan, not both.
    """

    name: str
    time_s: np.ndarray
    speed_m_s: np.ndarray
    terrain: np.ndarray
    grade_percent: np.ndarray | None = None
    description: str = ""
    segment_plan: SegmentPlan | None = None
    channels: Mapping[str, np.ndarray] | None = None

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
        object.__setattr__(self, "channels", self._checked_channels(where, n))
        if self.channels and self.segment_plan is not None:
            raise InputError(f"{where}: measured channels ({', '.join(self.channels)}) and a segment_plan: "
                             "a segment plan is a made-up profile, so it carries no measurements")
        if self.segment_plan is not None:
            # a SegmentPlan (cvtplan.missions.segments, which builds Missions and so is not
            # imported here): what a Mission reads of it is its samples
            if not isinstance(self.segment_plan, _Expanded):
                raise InputError(f"{where}: segment_plan must be a SegmentPlan or None")
            if not self._matches_plan():
                raise InputError(f"{where}: the samples are not the expansion of its segment_plan")

    def _checked_channels(self, where: str, n: int) -> Mapping[str, np.ndarray]:
        given = self.channels
        if given is None:
            given = {}
        if not isinstance(given, Mapping):
            raise InputError(f"{where}: channels must be a mapping of channel names to arrays, "
                             f"not {type(given).__name__}")
        for key in given:
            if not isinstance(key, str):
                raise InputError(f"{where}: channel name {_values.show_value(key)}: must be a string")
        problem = channel_set_problem(given)
        if problem is not None:
            raise InputError(f"{where}: {problem}")
        out = {}
        for name in CHANNELS:  # a fixed order, whatever the order given
            if name not in given:
                continue
            a = _float_array(given[name], f"channel {name}", where)
            if a.size != n:
                raise InputError(f"{where}: channel {name} has {a.size} values for {n} times")
            i = first_bad_channel(name, a)
            if i is not None:
                raise InputError(f"{where}: {name}[{i}] = {float(a[i])!r}: {CHANNEL_RULES[name].allowed}")
            out[name] = _readonly(a)
        return Channels(out)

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
    def current_A(self) -> np.ndarray | None:
        """The measured current per sample (A): ``current_A``, or ``current_left_A +
        current_right_A``; None without a current channel."""
        c = self.channels
        if "current_A" in c:
            return c["current_A"]
        if "current_left_A" in c:
            return _readonly(c["current_left_A"] + c["current_right_A"])
        return None

    @property
    def charge_C(self) -> float | None:
        """The charge drawn over the mission (C = A s): the trapezoid integral of
        :attr:`current_A`, exact for the piecewise-linear channel; None without a current."""
        i = self.current_A
        if i is None:
            return None
        return float(np.sum(0.5 * (i[1:] + i[:-1]) * np.diff(self.time_s)))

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
        which adds that much time per join.  Measured channels are repeated with the
        samples; the samples merge only when every channel also ends at its start value
        (otherwise the join takes the median period, the channels changing linearly over
        it like the speed, so each copy keeps its own values and charge).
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
        merge = self.speed_m_s[-1] == self.speed_m_s[0] and all(
            a[-1] == a[0] for a in self.channels.values())
        period = self.duration_s if merge else self.duration_s + float(np.median(np.diff(t)))
        keep = slice(1, None) if merge else slice(None)
        times = [t] + [t[keep] + k * period for k in range(1, n)]

        def repeated(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a] + [a[keep]] * (n - 1))
        return Mission(
            name=name,
            time_s=np.concatenate(times) + self.time_s[0],
            speed_m_s=repeated(self.speed_m_s),
            terrain=repeated(self.terrain),
            grade_percent=repeated(self.grade_percent),
            description=description,
            channels={k: repeated(a) for k, a in self.channels.items()},
        )

    def sliced(self, start: int = 0, stop: int | None = None) -> Mission:
        """Samples ``start:stop`` (Python slice indices, negative from the end) as a mission.

        Times, speeds, terrains, grades and measured channels are those samples, unchanged
        (so a channel's integral over the slice is the original's over the same stretch).
        At least two samples must remain.  The segment plan is not kept: the samples are no
        longer its expansion.
        """
        start = _values.integer("start", start, minimum=-self.sample_count)
        if stop is not None:
            stop = _values.integer("stop", stop, minimum=-self.sample_count)
        keep = slice(start, stop)
        k = len(range(self.sample_count)[keep])
        if k < 2:
            raise InputError(f"mission {self.name!r}: samples [{start}:{stop}] of {self.sample_count} "
                             f"leave {k}: {NEED_TWO_SAMPLES}")
        return Mission(
            name=self.name,
            time_s=self.time_s[keep],
            speed_m_s=self.speed_m_s[keep],
            terrain=self.terrain[keep],
            grade_percent=self.grade_percent[keep],
            description=self.description,
            channels={name: a[keep] for name, a in self.channels.items()},
        )

    def without_channels(self) -> Mission:
        """The same mission without its measured channels."""
        if not self.channels:
            return self
        return Mission(self.name, self.time_s, self.speed_m_s, self.terrain, self.grade_percent,
                       self.description)

    def resampled(self, dt_s: float, option: str | None = None) -> Mission:
        """The mission on the uniform grid ``time_s[0] + k dt_s``.

        Speed is interpolated linearly; terrain and grade keep their forward hold.  The grid
        stops at the last point within the mission, so a tail shorter than ``dt_s`` is
        dropped (the duration becomes a multiple of ``dt_s``).  Measured channels follow the
        same grid: currents and voltage as cell means (:func:`cell_means`: the trapezoid
        integral, for a current the charge, over the new samples equals the original's over
        the same span), yaw rate and side speeds interpolated linearly like the speed.  The
        segment plan is not kept: the samples are no longer its expansion.  ``option`` (e.g. ``"--dt"``) names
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
        rel = self.time_s - self.time_s[0]
        return Mission(
            name=self.name,
            time_s=t_new + self.time_s[0],
            speed_m_s=np.interp(t_new, rel, self.speed_m_s),
            terrain=self.terrain[self.hold_index(t_new + self.time_s[0])],
            grade_percent=self.grade_percent[self.hold_index(t_new + self.time_s[0])],
            description=self.description,
            channels={name: resample_channel(name, rel, a, t_new) for name, a in self.channels.items()},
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
                        for f in ("time_s", "speed_m_s", "terrain", "grade_percent"))
                and self.channels.keys() == other.channels.keys()
                and all(np.array_equal(a, other.channels[k]) for k, a in self.channels.items()))

    __hash__ = None

    def __repr__(self):
        return (f"Mission(name={self.name!r}, samples={self.sample_count}, "
                f"duration_s={self.duration_s:.6g}, distance_m={self.distance_m:.6g}, "
                f"terrains={list(self.terrains_used)}"
                + (f", channels={list(self.channels)}" if self.channels else "") + ")")


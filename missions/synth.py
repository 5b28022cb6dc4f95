"""Speed profiles synthesised to follow a speed histogram, with bounded acceleration.

The profile is a sequence of dwells, each holding one speed, joined by ramps at exactly
``accel_limit_m_s2`` (the segment shaping of :mod:`cvtplan.missions.segments`, so the result is a
segment mission that saves to TOML).  How it is built, reproducibly from ``seed``:

1. Each histogram class (the standstill share, then every bin with a share) gets
   ``round(share * duration / mean_dwell_s)`` dwells, at least one.
2. The dwells are shuffled; with a standstill share the mission starts and ends at rest.
3. A dwell's speed is drawn uniformly from the middle 80 % of its bin (rounded to 1 mm/s
   when that stays inside the bin); standstill is exactly 0.
4. A ramp spends ``overlap / a`` seconds in every bin it crosses, whatever the dwell
   lengths, so the ramps' time per bin is known once the speeds are; each class's dwells
   share the rest of its target time (at least ``min_dwell_s`` each, the remainder split
   by gamma(2) weights).  The time-weighted histogram then matches the target up to the
   rounding of segment durations to 10 ms (a few hundredths of a percentage point).
5. A speed profile cannot skip a bin, so ramps may overfill bins by up to
   ``OVERFILL_TOLERANCE_PERCENT`` of the duration in all (taken back from the other
   classes); beyond that the draw is repeated with fewer dwells, and if no draw fits,
   the error says which bin and what to change.

Terrain: one Table I name for the whole profile, or several, drawn per moving dwell (a
stop keeps the terrain it stopped on).  Grade is level.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.missions import values as _values
from cvtplan.missions.mission import MAX_ABS_TIME_S, MAX_SAMPLES, MAX_SPEED_M_S, SPEED_ALLOWED, Mission, checked_terrain
from cvtplan.missions.segments import DEFAULT_SAMPLE_PERIOD_S, TIME_SPAN_ALLOWED, Segment, SegmentPlan, accel_limit

#: Percentages must add up to 100 within this (so rounded tables are accepted as given).
PERCENT_SUM_TOLERANCE = 0.1
#: Ramps may overfill bins by this much of the duration in all (percentage points): a
#: continuous speed cannot skip a bin, so a 0 % bin between two used ones gets the time
#: of the ramps through it.
OVERFILL_TOLERANCE_PERCENT = 0.5

_ATTEMPTS_PER_COUNT = 25
_PER_DURATION_QUANTUM = 100  # segment durations in whole 10 ms
_PER_SPEED_QUANTUM = 1000  # dwell speeds in whole mm/s


def speed_edge(key: str, value: object) -> float:
    """A bin edge: a speed from 0 to :data:`cvtplan.missions.mission.MAX_SPEED_M_S`."""
    return _values.number(key, value, SPEED_ALLOWED, lambda f: 0 <= f <= MAX_SPEED_M_S)


def time_span(key: str, value: object) -> float:
    """A duration: > 0 and at most :data:`cvtplan.missions.mission.MAX_ABS_TIME_S`."""
    return _values.number(key, value, TIME_SPAN_ALLOWED, lambda f: 0 < f <= MAX_ABS_TIME_S)


@dataclass(frozen=True)
class SpeedHistogram:
    """Share of mission time per speed bin, with standstill (exactly 0 m/s) on its own.

    Bins are ``[e_k, e_k+1)``, the last closed; the first edge is 0, so moving time below
    the second edge is in the first bin.  ``percents`` (one per bin) and
    ``standstill_percent`` add up to 100.  ``note`` says where the numbers come from.
    """

    bin_edges_m_s: tuple[float, ...]
    percents: tuple[float, ...]
    standstill_percent: float = 0.0
    note: str = ""

    def __post_init__(self):
        edges = tuple(speed_edge(f"bin_edges_m_s[{i}]", e) for i, e in enumerate(self.bin_edges_m_s))
        if len(edges) < 2 or edges[0] != 0 or any(b <= a for a, b in zip(edges, edges[1:], strict=False)):
            raise InputError(f"bin_edges_m_s = {list(edges)}: must start at 0 and increase strictly "
                             "(at least 2 edges)")
        pct = tuple(_values.nonnegative(f"percents[{i}]", p) for i, p in enumerate(self.percents))
        if len(pct) != len(edges) - 1:
            raise InputError(f"percents: {len(pct)} values for {len(edges) - 1} bins "
                             f"(one per bin between the {len(edges)} edges)")
        stand = _values.nonnegative("standstill_percent", self.standstill_percent)
        total = math.fsum(pct) + stand
        if abs(total - 100.0) > PERCENT_SUM_TOLERANCE:
            raise InputError(f"percents {list(pct)} and standstill_percent {stand:g} add up to "
                             f"{total:g}: they must add up to 100")
        object.__setattr__(self, "bin_edges_m_s", edges)
        object.__setattr__(self, "percents", pct)
        object.__setattr__(self, "standstill_percent", stand)

    @property
    def bin_centers_m_s(self) -> tuple[float, ...]:
        e = self.bin_edges_m_s
        return tuple(0.5 * (a + b) for a, b in zip(e, e[1:], strict=False))

    def table(self) -> str:
        """The histogram as text lines, for descriptions and reports."""
        e = self.bin_edges_m_s
        rows = [f"  standstill (0 m/s): {self.standstill_percent:g} %"]
        rows += [f"  {a:g}-{b:g} m/s: {p:g} %" for a, b, p in zip(e, e[1:], self.percents, strict=False)]
        return "\n".join(rows)


def _overlap_s(v_a: np.ndarray, v_b: np.ndarray, lo: np.ndarray, hi: np.ndarray, accel: float):
    """Seconds a ramp v_a -> v_b at ``accel`` spends in [lo, hi), per ramp and bin."""
    low, high = np.minimum(v_a, v_b)[:, None], np.maximum(v_a, v_b)[:, None]
    return np.clip(np.minimum(high, hi[None, :]) - np.maximum(low, lo[None, :]), 0.0, None) / accel


def synthesize(
    bin_edges_m_s: Sequence[float],
    percents: Sequence[float],
    duration_s: float,
    accel_limit_m_s2: float,
    sample_period_s: float = DEFAULT_SAMPLE_PERIOD_S,
    seed: int = 0,
    terrain: str | Sequence[str] = "asphalt",
    standstill_percent: float = 0.0,
    mean_dwell_s: float = 20.0,
    min_dwell_s: float = 2.0,
    name: str = "synthesized",
    description: str | None = None,
) -> Mission:
    """A mission whose time-weighted speed histogram follows the target (module docstring).

    ``percents`` are per bin of ``bin_edges_m_s`` (first edge 0); ``standstill_percent``
    is time at exactly 0 m/s; together they add up to 100.  Acceleration magnitude never
    exceeds ``accel_limit_m_s2``.  The same arguments give the same mission.
    """
    hist = SpeedHistogram(tuple(bin_edges_m_s), tuple(percents), standstill_percent)
    T = time_span("duration_s", duration_s)
    a = accel_limit("accel_limit_m_s2", accel_limit_m_s2)
    dt = time_span("sample_period_s", sample_period_s)
    mean_dwell = _values.number("mean_dwell_s", mean_dwell_s, f"a finite number >= 0.1 and <= {MAX_ABS_TIME_S:g} s",
                                lambda f: 0.1 <= f <= MAX_ABS_TIME_S)
    min_dwell = _values.number("min_dwell_s", min_dwell_s, f"a finite number >= 0.1 and <= {MAX_ABS_TIME_S:g}",
                               lambda f: 0.1 <= f <= MAX_ABS_TIME_S)
    seed = _values.integer("seed", seed, minimum=0)
    if T / dt > MAX_SAMPLES:
        raise InputError(f"duration_s = {T:g}: at sample_period_s = {dt:g} that is more than "
                         f"{MAX_SAMPLES} samples")
    terrains = _terrains(terrain)
    rng = np.random.default_rng(seed)

    edges = np.array(hist.bin_edges_m_s)
    # Class 0 is standstill (no bin); classes 1..K are the bins.
    lo = np.concatenate([[0.0], edges[:-1]])
    hi = np.concatenate([[0.0], edges[1:]])
    target_s = np.array([hist.standstill_percent, *hist.percents]) / 100.0 * T
    present = np.flatnonzero(target_s > 0)
    counts = {int(c): max(1, round(float(target_s[c]) / mean_dwell)) for c in present}
    if sum(counts.values()) > MAX_SAMPLES:  # each dwell is at least one sample
        raise InputError(f"mean_dwell_s = {mean_dwell:g}: {sum(counts.values())} dwells in "
                         f"duration_s = {T:g}, more than {MAX_SAMPLES}; raise mean_dwell_s")
    if sum(counts.values()) * min_dwell > T:
        raise InputError(f"duration_s = {T:g}: too short for {len(present)} speed classes of at "
                         f"least min_dwell_s = {min_dwell:g} s each")

    worst = None
    while True:
        for _ in range(_ATTEMPTS_PER_COUNT):
            classes = _order(counts, rng)
            speeds = _draw_speeds(classes, lo, hi, rng)
            ramp_bin_s = np.zeros_like(target_s)
            ramp_bin_s[1:] = _overlap_s(speeds[:-1], speeds[1:], lo[1:], hi[1:], a).sum(axis=0)
            n_per_class = np.bincount(classes, minlength=target_s.size)
            spare = target_s - ramp_bin_s - n_per_class * min_dwell
            overfill_s = np.clip(-spare, 0.0, None).sum()
            free = np.clip(spare, 0.0, None)
            if overfill_s <= OVERFILL_TOLERANCE_PERCENT / 100.0 * T and free.sum() > overfill_s:
                # Bins the ramps overfill (an empty bin between two used ones, say) keep the
                # excess; the other classes give it back in proportion to their spare time.
                holds = _split_holds(classes, free * (1.0 - overfill_s / free.sum()), min_dwell, rng)
                return _build(hist, classes, speeds, holds, a, dt, T, terrains, rng, name,
                              description, seed, mean_dwell)
            k = int(np.argmin(spare))
            if worst is None or spare[k] > worst[1]:
                worst = (k, spare[k], ramp_bin_s[k])
        if all(n == 1 for n in counts.values()):
            break
        counts = {c: max(1, math.floor(n * 0.7)) for c, n in counts.items()}
    k, _, ramp_s = worst
    raise InputError(
        f"cannot follow the histogram: at accel_limit_m_s2 = {a:g} the speed changes alone "
        f"spend {ramp_s:.3g} s in the bin {lo[k]:g}-{hi[k]:g} m/s, whose target is "
        f"{target_s[k]:.3g} s ({100 * target_s[k] / T:g} %); raise accel_limit_m_s2 or "
        "duration_s, or give that bin a larger share")


def _terrains(terrain) -> tuple[str, ...]:
    names = (terrain,) if isinstance(terrain, str) else tuple(terrain)
    if not names:
        raise InputError("terrain: give at least one Table I terrain")
    return tuple(dict.fromkeys(checked_terrain("terrain", n) for n in names))


def _order(counts: dict[int, int], rng) -> np.ndarray:
    """Dwell classes in random order; with standstill (class 0), start and end at rest."""
    pool = np.concatenate([np.full(n, c) for c, n in sorted(counts.items())])
    rng.shuffle(pool)
    if 0 in counts:
        rest = list(np.flatnonzero(pool == 0))
        first = rest[0]
        pool[[0, first]] = pool[[first, 0]]
        if counts[0] >= 2:
            last = next(i for i in np.flatnonzero(pool == 0) if i != 0)
            pool[[-1, last]] = pool[[last, -1]]
    return pool


def _draw_speeds(classes: np.ndarray, lo: np.ndarray, hi: np.ndarray, rng) -> np.ndarray:
    """Speed of each dwell: uniform in the middle 80 % of its bin; 0 for standstill."""
    u = rng.uniform(0.1, 0.9, size=classes.size)
    raw = lo[classes] + u * (hi[classes] - lo[classes])
    # Dividing by the integer inverse gives the double nearest the decimal (0.141, not
    # 0.14100000000000001), so files read cleanly.
    rounded = np.rint(raw * _PER_SPEED_QUANTUM) / _PER_SPEED_QUANTUM
    inside = (rounded > lo[classes]) & (rounded < hi[classes])
    return np.where(classes == 0, 0.0, np.where(inside, rounded, raw))


def _split_holds(classes, spare_s, min_dwell_s, rng) -> np.ndarray:
    """Hold time of each dwell: ``min_dwell_s`` plus a gamma-weighted part of the spare."""
    w = rng.gamma(2.0, size=classes.size)
    w_sum = np.bincount(classes, weights=w, minlength=spare_s.size)
    return min_dwell_s + spare_s[classes] * w / w_sum[classes]


def _build(hist, classes, speeds, holds, accel, dt, T, terrains, rng, name, description, seed,
           mean_dwell) -> Mission:
    ramps = np.concatenate([[0.0], np.abs(np.diff(speeds)) / accel])
    # Rounding the cumulative ends (not each duration) keeps the total at T to 10 ms.
    ends = np.rint(np.cumsum(ramps + holds) * _PER_DURATION_QUANTUM).astype(np.int64)
    durations = np.diff(np.concatenate([[0], ends])) / _PER_DURATION_QUANTUM
    terrain_of = []
    for c in classes:
        moving_choice = terrains[int(rng.integers(len(terrains)))]
        terrain_of.append(terrain_of[-1] if (c == 0 and terrain_of) else moving_choice)
    segments = tuple(Segment(speed_m_s=float(v), terrain=ter, duration_s=float(d))
                     for v, ter, d in zip(speeds, terrain_of, durations, strict=True))
    plan = SegmentPlan(segments, accel, dt)
    mission = plan.to_mission(name)
    if description is None:
        stand, moving = measured_percents(mission, hist.bin_edges_m_s)
        achieved = SpeedHistogram(hist.bin_edges_m_s, tuple(moving.round(2)), round(stand, 2))
        description = (
            f"Synthesised by missions.synthesize (seed {seed}) for a {T:g} s mission at "
            f"accel_limit_m_s2 = {accel:g}, {len(segments)} dwells of mean {mean_dwell:g} s, "
            f"terrain {', '.join(terrains)}.\nTarget histogram (share of time):\n{hist.table()}\n"
            f"Achieved:\n{achieved.table()}")
    return plan.to_mission(name, description)


def measured_percents(mission: Mission, bin_edges_m_s: Sequence[float] | np.ndarray) -> tuple[float, np.ndarray]:
    """(standstill percent, percent per bin) of a mission, in :class:`SpeedHistogram` terms.

    The moving percent of the first bin excludes the standstill time.
    """
    shares = 100.0 * mission.speed_histogram(bin_edges_m_s)
    stand = 100.0 * mission.standstill_share
    if bin_edges_m_s[0] == 0:
        shares[0] -= stand
    return stand, shares

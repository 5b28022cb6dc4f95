"""Effective powertrain efficiency over a mission's speed histogram, paper eq. (27).

    eta_o = sum_k eta_k T_k                                                  (27)

with T_k the share of mission time spent in the k-th speed bin and eta_k "the average
efficiency over the k-th velocity bin", taken from the powertrain efficiency of Fig. 2
(track power / battery power, steady driving with the best CVT ratio).  The paper prints
the sum with T_n; the index is k (one share per bin).

Choices, each stated where a result is reported:

- ``eta_k`` is the mean of the efficiency over the speeds of the bin, uniformly weighted:
  (1 / (v_hi - v_lo)) * integral of eta(v) dv, by the midpoint rule on
  ``points_per_bin`` equal sub-intervals (the curve has kinks, at the CVT plateau and the
  low-speed floor, so a higher-order rule would gain nothing).
- Standstill counts with efficiency zero, as the paper assumes ("no power is used for
  moving the robot"): the share at exactly 0 m/s enters the sum with eta = 0, and the
  model's own efficiency is zero below ``robot.standstill_speed_m_s``.
- Speeds above a robot's top speed (no ratio meets the voltage and current limits) count
  with efficiency zero: the robot cannot drive that part of the mission, so it moves
  nothing there.  The time share this concerns is reported as ``undrivable_share`` so
  that a caller can say so rather than quote a number that hides it.

Shares are fractions of the mission time (0..1), not percents; bins and standstill may
add up to less than 1 (time outside the edges is then simply not counted).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.messages.shown import distinct
from cvtplan.models.design import Configuration
from cvtplan.models.terrain import Terrain
from cvtplan.ocp.verification import quasi_static as Q

if TYPE_CHECKING:
    from cvtplan.missions.synth import SpeedHistogram

#: Midpoint-rule sub-intervals per bin for the bin average.
POINTS_PER_BIN = 400
_SHARE_SUM_TOLERANCE = 1e-9


@dataclass(frozen=True)
class BinEfficiency:
    """One speed bin [lo, hi) of eq. (27): its share of time and mean efficiency."""

    lo_m_s: float
    hi_m_s: float
    time_share: float
    mean_efficiency: float
    drivable_fraction: float  # of the bin's speed range within the limits

    @property
    def contribution(self) -> float:
        return self.mean_efficiency * self.time_share


@dataclass(frozen=True)
class EffectiveEfficiency:
    """The result of eq. (27) with its per-bin terms."""

    effective_efficiency: float
    bins: tuple[BinEfficiency, ...]
    standstill_share: float
    undrivable_share: float  # time share at speeds the robot cannot drive (counted at 0)

    def to_dict(self) -> dict:
        return {"effective_efficiency": self.effective_efficiency,
                "standstill_share": self.standstill_share,
                "undrivable_share": self.undrivable_share,
                "bins": [{"lo_m_s": b.lo_m_s, "hi_m_s": b.hi_m_s, "time_share": b.time_share,
                          "mean_efficiency": b.mean_efficiency,
                          "drivable_fraction": b.drivable_fraction} for b in self.bins]}


def _check(bin_edges_m_s, time_shares, standstill_share) -> tuple[np.ndarray, np.ndarray, float]:
    edges = np.asarray(bin_edges_m_s, dtype=float).ravel()
    shares = np.asarray(time_shares, dtype=float).ravel()
    if edges.size < 2 or not np.all(np.isfinite(edges)) or edges[0] < 0 or np.any(np.diff(edges) <= 0):
        raise InputError(f"bin_edges_m_s = {edges.tolist()}: must be at least 2 finite speeds "
                         ">= 0 m/s, strictly increasing")
    if shares.size != edges.size - 1:
        raise InputError(f"time_shares: {shares.size} values for {edges.size - 1} bins "
                         f"(one per bin between the {edges.size} edges)")
    if not np.all(np.isfinite(shares)) or np.any(shares < 0):
        raise InputError(f"time_shares = {shares.tolist()}: each must be a finite share >= 0 "
                         "(fractions of mission time, not percents)")
    s0 = float(standstill_share)
    if not math.isfinite(s0) or s0 < 0:
        raise InputError(f"standstill_share = {standstill_share!r}: must be a finite share >= 0")
    total = math.fsum(shares.tolist()) + s0
    if total > 1.0 + _SHARE_SUM_TOLERANCE:
        raise InputError(f"time_shares {shares.tolist()} and standstill_share {s0:g} add up to "
                         f"{distinct(total, 1.0, 6)[0]}: shares are fractions of mission time and add up "
                         "to at most 1")
    return edges, shares, s0


def bin_speeds_m_s(lo_m_s: float, hi_m_s: float, points: int = POINTS_PER_BIN) -> np.ndarray:
    """The midpoints of ``points`` equal sub-intervals of [lo, hi]."""
    return lo_m_s + (np.arange(points) + 0.5) * (hi_m_s - lo_m_s) / points


def bin_mean_efficiency(cfg: Configuration, terrain: Terrain, lo_m_s: float, hi_m_s: float,
                        points: int = POINTS_PER_BIN) -> tuple[float, float]:
    """(mean powertrain efficiency over [lo, hi], drivable fraction of the bin).

    Speeds outside the limits count with efficiency zero (module docstring).
    """
    v = bin_speeds_m_s(lo_m_s, hi_m_s, points)
    st = Q.steady_state(cfg, terrain, v)
    ok = np.asarray(st["feasible"], dtype=bool)
    eta = np.where(ok, st["powertrain_efficiency"], 0.0)
    return float(np.mean(eta)), float(np.mean(ok))


def effective_efficiency(cfg: Configuration, terrain: Terrain, bin_edges_m_s: Sequence[float] | np.ndarray, time_shares: Sequence[float] | np.ndarray,
                         standstill_share: float = 0.0,
                         points_per_bin: int = POINTS_PER_BIN) -> EffectiveEfficiency:
    """Eq. (27) for one robot on one terrain (steady, level driving in every bin)."""
    edges, shares, s0 = _check(bin_edges_m_s, time_shares, standstill_share)
    bins = []
    for lo, hi, share in zip(edges[:-1], edges[1:], shares, strict=True):
        mean, drivable = bin_mean_efficiency(cfg, terrain, float(lo), float(hi), points_per_bin)
        bins.append(BinEfficiency(float(lo), float(hi), float(share), mean, drivable))
    eta_o = math.fsum(b.contribution for b in bins)  # standstill adds s0 * 0
    undrivable = math.fsum(b.time_share * (1.0 - b.drivable_fraction) for b in bins)
    return EffectiveEfficiency(eta_o, tuple(bins), s0, undrivable)


def from_percent_histogram(cfg: Configuration, terrain: Terrain, histogram: SpeedHistogram,
                           points_per_bin: int = POINTS_PER_BIN) -> EffectiveEfficiency:
    """Eq. (27) for a :class:`missions.SpeedHistogram` (percents, standstill on its own)."""
    return effective_efficiency(cfg, terrain, histogram.bin_edges_m_s,
                                np.asarray(histogram.percents, dtype=float) / 100.0,
                                histogram.standstill_percent / 100.0, points_per_bin)


def time_weighted_efficiency(cfg: Configuration, terrain: Terrain, time_s: Sequence[float] | np.ndarray, speed_m_s: Sequence[float] | np.ndarray,
                             points_per_interval: int = 8) -> float:
    """The time average of the steady efficiency along a sampled speed profile.

    Eq. (27) in the limit of infinitely narrow bins.  The speed is linear between samples
    (as in :meth:`missions.Mission.speed_histogram`), so each interval is averaged by the
    midpoint rule on ``points_per_interval`` equal parts and weighted by its length;
    standstill and undrivable speeds count as zero, as in :func:`effective_efficiency`.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    u = (np.arange(points_per_interval) + 0.5) / points_per_interval
    vv = v[:-1, None] + (v[1:] - v[:-1])[:, None] * u[None, :]
    st = Q.steady_state(cfg, terrain, vv.ravel())
    eta = np.where(np.asarray(st["feasible"], dtype=bool), st["powertrain_efficiency"], 0.0)
    dt = np.diff(t)
    return float(np.sum(eta.reshape(vv.shape).mean(axis=1) * dt) / (t[-1] - t[0]))

"""A schedule verified between its collocation points, and the error of its energy.

The transcription enforces the voltage and current limits at the collocation points (and,
where plan finds them needed, at the interval ends that are not points: the right-hand
limit at each knot, where the current jumps, :func:`cvtplan.ocp.formulation.problem.end_taus`), and
integrates the state-of-charge rate with the collocation quadrature.  Between the
points the schedule is known exactly: in each interval the speed is linear in time (the
mission's piecewise-linear profile, constant acceleration), the ratio is linear (x' = u,
u constant per interval) and terrain and grade are the interval's.  So every quantity of
the chain can be evaluated anywhere with :func:`cvtplan.models.powertrain.operating_point`,
and this module does so on a dense grid in every interval:

* The interval is cut into panels at the instants where the integrand has a kink: where
  the speed crosses ``robot.low_speed_floor_m_s`` (below it eq. 1's force is held, the
  largest force of a start from rest) and ``robot.standstill_speed_m_s`` (the motors stop),
  and, for the CVT, where the ratio crosses 1 (the |ln GR| of eq. 5).
* Each panel gets :data:`PANEL_NODES` Gauss-Legendre nodes.  The limits are checked at
  every node and at every panel end (so at the kink instants themselves, and at both ends
  of the interval), ``DENSE`` points per interval, and at the voltage and current peaks
  of each interval, searched for by golden section between the neighbours of the largest
  sample (assumption: one peak there; a narrower second peak between two samples of the
  same interval could still be missed, and refinement then halves the interval anyway).
* The state-of-charge energy of each interval is integrated with those Gauss-Legendre
  panels (exact for polynomials of degree 2 x 8 - 1 = 15 on each smooth piece).  The
  difference between this integral and the collocation quadrature is the interval's
  **energy error estimate**; its sum is the plan's (``energy_error_J`` in plan.json).

The check is the one evaluation of a schedule: its limits, peaks and energies (the
Gauss-Legendre integral, not the quadrature) are what plan reports.  It runs
:data:`CHUNK_INTERVALS` intervals at a time and keeps per-interval results only.

Assumptions: the integrand is smooth between the kink instants listed (other kinks, such
as a traction force changing sign on a descent, are integrated without a panel cut, which
makes the estimate less sharp there, not wrong); the energy of an interval with an
undrivable point is left out for direct drive, as the planner leaves it out.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.ocp.formulation.problem import MissionData, PointData, motion_at
from cvtplan.ocp.verification.evaluate import within_limit

#: Gauss-Legendre nodes per panel.
PANEL_NODES = 8
#: Panel ends per interval: the interval's two ends and up to three kink instants.
_BREAKS = 5
#: Points checked per interval: the panels' nodes and their ends.
DENSE = (_BREAKS - 1) * PANEL_NODES + _BREAKS


#: Intervals the dense check evaluates together: its arrays are (DENSE, CHUNK_INTERVALS) per
#: quantity, so its memory does not grow with the mission (a 24-h mission at 1 s has 86,400
#: intervals; holding every panel point of both robots took about 0.9 GB there).
CHUNK_INTERVALS = 4096


@dataclass(frozen=True)
class Verification:
    """One robot's schedule checked on the dense grid: per-interval results (arrays (N,)),
    the peaks, and what rebuilds the grid on demand.

    The check runs over :data:`CHUNK_INTERVALS` intervals at a time and keeps only what is
    reported: per interval whether every dense point keeps the limits, its energies by the
    Gauss-Legendre panels, the voltage and current at tau = 0+ (the right-hand limit at its
    start knot) and the largest voltage and current.  The dense points themselves
    (:attr:`points`, :attr:`ratio`, :attr:`quantities`, :attr:`within`, arrays (P, N) in time
    order within each interval) are evaluated again when first asked for (for the spans of an
    infeasible schedule, and for tests), from the same grid and the same peak instants."""

    cfg: Configuration
    mission: MissionData
    knot_ratio: np.ndarray | None
    peak_taus: np.ndarray           # (2, N) where the voltage and the current peak in each interval
    interval_within: np.ndarray     # (N,) bool: every dense point within the voltage and current limits
    interval_energy_J: np.ndarray   # (N,) state-of-charge energy by the Gauss-Legendre panels
    interval_electrical_J: np.ndarray  # (N,) integral of battery power, by the same panels
    interval_track_J: np.ndarray    # (N,) integral of positive traction power, by the same panels
    interval_error_J: np.ndarray    # (N,) that minus the collocation quadrature's, minus
    #                                 BISECTION_FACTOR x the bisection gain of an optimum
    interval_gain_J: np.ndarray     # (N,) an optimum's bisection gain (zeros otherwise)
    interval_collocation_J: np.ndarray  # (N,) the collocation quadrature's energy (masked alike)
    interval_peak_voltage_V: np.ndarray  # (N,) the largest motor voltage in each interval
    interval_peak_current_A: np.ndarray  # (N,) the largest motor current in each interval
    start_voltage_V: np.ndarray     # (N,) the motor voltage at tau = 0+ of each interval
    start_current_A: np.ndarray     # (N,) the motor current at tau = 0+ of each interval
    end_voltage_V: np.ndarray       # (N,) the motor voltage at tau = 1- of each interval
    end_current_A: np.ndarray       # (N,) the motor current at tau = 1- of each interval
    peak_voltage_V: float
    peak_voltage_time_s: float
    peak_current_A: float
    peak_current_time_s: float

    @property
    def feasible(self) -> bool:
        return bool(self.interval_within.all())

    @property
    def violating_intervals(self) -> np.ndarray:
        """(N,) bool: intervals with a point beyond a limit."""
        return ~self.interval_within

    @property
    def energy_J(self) -> float:
        return float(np.sum(self.interval_energy_J))

    @property
    def electrical_energy_J(self) -> float:
        return float(np.sum(self.interval_electrical_J))

    @property
    def track_energy_J(self) -> float:
        return float(np.sum(self.interval_track_J))

    @property
    def collocation_energy_J(self) -> float:
        """The collocation quadrature's energy of the schedule (the NLP's objective's energy
        term, with the exact Peukert law): the reference of the error estimate."""
        return float(np.sum(self.interval_collocation_J))

    @property
    def energy_error_J(self) -> float:
        """The dense integral minus the collocation quadrature, over the whole mission."""
        return float(np.sum(self.interval_error_J))

    def ends_within(self, band: float = 0.0, ends=(0.0, 1.0)) -> np.ndarray:
        """(N,) bool: the voltage and current at the ends ``ends`` of each interval (tau = 0+
        and tau = 1-, each with the interval's own rate and acceleration) at most (1 - band)
        times their limits (``band`` 0: within them, to LIMIT_REL_TOL).  Those are the
        instants the transcription's end rows hold (:func:`cvtplan.ocp.formulation.problem.end_taus`:
        (0,) for Radau, whose tau = 1 is a collocation point, (0, 1) for Gauss-Legendre)."""
        motor = self.cfg.motor
        pick = [(self.start_voltage_V, self.start_current_A) if e == 0.0 else (self.end_voltage_V, self.end_current_A)
                for e in ends]
        volt = np.max([v for v, _ in pick], axis=0) if pick else np.full(self.start_voltage_V.shape, -np.inf)
        cur = np.max([c for _, c in pick], axis=0) if pick else np.full(self.start_current_A.shape, -np.inf)
        if band == 0.0:
            return within_limit(volt, motor.max_voltage_V) & within_limit(cur, motor.max_current_A)
        with np.errstate(invalid="ignore"):
            return (volt <= (1.0 - band) * motor.max_voltage_V) & (cur <= (1.0 - band) * motor.max_current_A)

    @functools.cached_property
    def _grid(self):
        tau, _ = dense_taus(self.mission, self.cfg, self.knot_ratio)
        tau = np.sort(np.concatenate([tau, self.peak_taus]), axis=0, kind="stable")
        pts, ratio, op = _at(self.cfg, self.mission, self.knot_ratio, tau)
        return pts, ratio, op, _within(self.cfg, op)

    @property
    def points(self) -> PointData:
        """The dense points (time, speed, acceleration, force), (P, N)."""
        return self._grid[0]

    @property
    def ratio(self) -> np.ndarray:
        return self._grid[1]

    @property
    def quantities(self) -> dict:
        """Every operating-point quantity at :attr:`points`."""
        return self._grid[2]

    @property
    def within(self) -> np.ndarray:
        """Per point of :attr:`points`: voltage and current within their limits."""
        return self._grid[3]


def _within(cfg: Configuration, op: dict) -> np.ndarray:
    ok = within_limit(op["motor_voltage_V"], cfg.motor.max_voltage_V)
    if np.isfinite(cfg.motor.max_current_A):
        ok &= within_limit(op["motor_current_A"], cfg.motor.max_current_A)
    return ok


def _kink_taus(md: MissionData, cfg: Configuration, knot_ratio: np.ndarray | None) -> np.ndarray:
    """(_BREAKS, N) panel ends in [0, 1] per interval, sorted; absent kinks are 0 (empty panels)."""
    v0, v1 = md.speed_m_s[:-1], md.speed_m_s[1:]
    n = v0.size
    cuts = []

    def crossing(a, b, level):
        d = b - a
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = (level - a) / d
        return np.where((d != 0) & (tau > 0) & (tau < 1), tau, 0.0)

    cuts.append(crossing(v0, v1, cfg.robot.low_speed_floor_m_s))
    cuts.append(crossing(v0, v1, cfg.robot.standstill_speed_m_s))
    if knot_ratio is not None:
        cuts.append(crossing(knot_ratio[:-1], knot_ratio[1:], 1.0))
    else:
        cuts.append(np.zeros(n))
    ends = np.vstack([np.zeros(n), *cuts, np.ones(n)])
    return np.sort(ends, axis=0)


def dense_taus(md: MissionData, cfg: Configuration, knot_ratio: np.ndarray | None = None):
    """The dense points of every interval as fractions tau (P, N), in order, and the
    quadrature weights (P, N) as fractions of the interval (zero at the panel ends)."""
    ends = _kink_taus(md, cfg, knot_ratio)
    x, w = np.polynomial.legendre.leggauss(PANEL_NODES)
    lo, hi = ends[:-1], ends[1:]                               # (_BREAKS - 1, N)
    nodes = lo[:, None, :] + (hi - lo)[:, None, :] * (0.5 * (x + 1.0))[None, :, None]
    weights = (hi - lo)[:, None, :] * (0.5 * w)[None, :, None]
    tau = np.concatenate([nodes.reshape(-1, md.speed_m_s.size - 1), ends])
    wt = np.concatenate([weights.reshape(-1, md.speed_m_s.size - 1), np.zeros_like(ends)])
    order = np.argsort(tau, axis=0, kind="stable")
    return np.take_along_axis(tau, order, 0), np.take_along_axis(wt, order, 0)


def _at(cfg: Configuration, md: MissionData, knot_ratio: np.ndarray | None, tau: np.ndarray,
        cols: np.ndarray | None = None, path: tuple[np.ndarray, np.ndarray] | None = None,
        pts: PointData | None = None):
    """The schedule at the fractions ``tau`` (P, N) of every interval (or (P, len(cols)) of
    the intervals ``cols``): the points (as :class:`~cvtplan.ocp.formulation.problem.PointData`), the
    ratio there and every operating-point quantity.  ``path`` (ratio, rate), each shaped
    like ``tau``, replaces the knot ratios' linear path; ``pts``: the points at ``tau``
    already computed (:func:`cvtplan.ocp.formulation.problem.motion_at`), for repeated evaluations."""
    k = np.arange(md.time_s.size - 1) if cols is None else np.asarray(cols)
    if pts is None:
        pts = motion_at(cfg, md, tau, k)
    h = pts.interval_s
    if path is not None:
        ratio, rate = path
    elif knot_ratio is None:
        ratio, rate = np.ones_like(pts.speed_m_s), np.zeros_like(pts.speed_m_s)
    else:
        r = np.asarray(knot_ratio, float)
        ratio = r[None, k] + tau * (r[k + 1] - r[k])[None, :]
        rate = np.broadcast_to(((r[k + 1] - r[k]) / h)[None, :], pts.speed_m_s.shape)
    op = PT.operating_point_from_force(cfg, pts.speed_m_s, pts.traction_force_N, ratio, pts.accel_m_s2, rate)
    op = {q: np.broadcast_to(np.asarray(val, float), pts.speed_m_s.shape) for q, val in op.items()}
    return pts, np.asarray(ratio, float), op


#: Golden-section steps of the peak search inside the bracket of the largest sample
#: (0.618^30 = 5e-7 of a bracket that is itself under a tenth of the interval).
_PEAK_STEPS = 30
#: Intervals whose sampled peak is within this fraction below a limit get the peak search.
PEAK_SEARCH_BAND = 0.02


def _peak_taus(cfg, md, knot_ratio, tau: np.ndarray, values: np.ndarray, quantity: str,
               cols: np.ndarray) -> np.ndarray:
    """(len(cols),) the fraction where ``quantity`` peaks in each interval of ``cols``
    (``tau``, ``values``: that interval's samples, (P, len(cols))): a golden-section search
    between the neighbours of its largest sample (a peak between two samples is found, not
    sampled past), one evaluation per step (Kiefer 1953: the inner point kept is the next
    step's other inner point)."""
    cols = np.asarray(cols)
    here = np.arange(cols.size)
    j = np.argmax(values, axis=0)
    lo = tau[np.maximum(j - 1, 0), here]
    hi = tau[np.minimum(j + 1, tau.shape[0] - 1), here]
    g = (np.sqrt(5.0) - 1.0) / 2.0

    def f(x):
        return _at(cfg, md, knot_ratio, x[None, :], cols)[2][quantity][0]

    a, b = lo.copy(), hi.copy()
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(_PEAK_STEPS):
        # one new point per step (golden section keeps the other inner point): where the
        # maximum lies in [a, d], d becomes c and a new c is placed; else c becomes d
        left = fc >= fd
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        keep, fkeep = np.where(left, c, d), np.where(left, fc, fd)
        new = np.where(left, b - g * (b - a), a + g * (b - a))
        fnew = f(new)
        c, fc = np.where(left, new, keep), np.where(left, fnew, fkeep)
        d, fd = np.where(left, keep, new), np.where(left, fkeep, fnew)
    best = np.where(fc >= fd, c, d)
    sampled = tau[j, here]
    return np.where(f(best) >= values[j, here], best, sampled)


def dense_points(cfg: Configuration, md: MissionData, knot_ratio: np.ndarray | None = None):
    """The dense points of :func:`dense_taus` as :class:`~cvtplan.ocp.formulation.problem.PointData`
    (time, speed, acceleration, traction force, shape (P, N)), with their tau and weights."""
    tau, wt = dense_taus(md, cfg, knot_ratio)
    return _at(cfg, md, knot_ratio, tau)[0], tau, wt


_PEAKED = (("motor_voltage_V", "max_voltage_V"), ("motor_current_A", "max_current_A"))


def _check_chunk(cfg: Configuration, md: MissionData, knot_ratio, tau: np.ndarray, wt: np.ndarray,
                 cols: np.ndarray) -> dict:
    """The dense check of the intervals ``cols`` (``tau``, ``wt``: their dense grid, (P, len(cols))):
    per interval the energies by the panels, whether every point keeps the limits, the values
    at tau = 0+ and the peaks, each peak searched for between the samples where it comes
    within PEAK_SEARCH_BAND of its limit (the rest cannot reach the limit)."""
    pts, _, op = _at(cfg, md, knot_ratio, tau, cols)
    h = pts.interval_s
    soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
    out = {"energy": np.sum(wt * soc, axis=0) * h,
           "electrical": np.sum(wt * op["battery_power_W"], axis=0) * h,
           "track": np.sum(wt * np.fmax(op["traction_power_W"], 0.0), axis=0) * h,
           "within": _within(cfg, op).all(axis=0),
           "start_V": op["motor_voltage_V"][0].copy(), "start_A": op["motor_current_A"][0].copy(),
           "end_V": op["motor_voltage_V"][-1].copy(), "end_A": op["motor_current_A"][-1].copy()}
    here = np.arange(cols.size)
    for q, lim in _PEAKED:
        limit = getattr(cfg.motor, lim)
        vals = op[q]
        j = np.argmax(vals, axis=0)
        top, at = vals[j, here], tau[j, here]
        near = top >= (1.0 - PEAK_SEARCH_BAND) * limit if np.isfinite(limit) else np.zeros(cols.size, bool)
        idx = np.flatnonzero(near)
        if idx.size:
            found = _peak_taus(cfg, md, knot_ratio, tau[:, idx], vals[:, idx], q, cols[idx])
            _, _, op_f = _at(cfg, md, knot_ratio, found[None, :], cols[idx])
            out["within"][idx] &= _within(cfg, op_f)[0]
            better = op_f[q][0] > top[idx]
            top[idx] = np.where(better, op_f[q][0], top[idx])
            at[idx] = np.where(better, found, at[idx])
        out[q], out[q + "_tau"], out[q + "_searched"] = top, at, near
    return out


def verify(cfg: Configuration, md: MissionData, knot_ratio: np.ndarray | None,
           collocation_interval_J: np.ndarray, mask_intervals: np.ndarray | None = None,
           optimum_rate_weight_J_s: float | None = None) -> Verification:
    """Check ``cfg`` following the knot ratios ``knot_ratio`` (None: direct drive, ratio 1)
    over ``md`` on the dense grid, with each interval's voltage and current peaks searched
    for between the samples and added as points; ``collocation_interval_J`` (N,) is the
    planner's per-interval energy, against which the error is taken.  ``mask_intervals``
    (N,) bool leaves intervals out of the energy (direct drive's undrivable ones).
    ``optimum_rate_weight_J_s``: the knot ratios are the planner's optimum on this mesh,
    whose objective adds this weight times the integral of the squared ratio rate (the
    rate regularisation, in J s); the error then includes what a finer mesh would still
    save (:func:`bisection_gain_J`).  The grid is evaluated :data:`CHUNK_INTERVALS`
    intervals at a time; only per-interval results are kept."""
    n = md.time_s.size - 1
    tau_all, wt_all = dense_taus(md, cfg, knot_ratio)
    parts = [_check_chunk(cfg, md, knot_ratio, tau_all[:, s:s + CHUNK_INTERVALS], wt_all[:, s:s + CHUNK_INTERVALS],
                          np.arange(s, min(s + CHUNK_INTERVALS, n)))
             for s in range(0, n, CHUNK_INTERVALS)]
    r = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    h = np.diff(md.time_s)
    peaks = {}
    for q, _lim in _PEAKED:
        # the mission's peak is reported: searched for in its interval even far from the limit
        k = int(np.argmax(r[q]))
        if not r[q + "_searched"][k]:
            cols = np.array([k])
            vals = _at(cfg, md, knot_ratio, tau_all[:, cols], cols)[2][q]
            found = _peak_taus(cfg, md, knot_ratio, tau_all[:, cols], vals, q, cols)
            v = float(_at(cfg, md, knot_ratio, found[None, :], cols)[2][q][0, 0])
            if v > r[q][k]:
                r[q][k], r[q + "_tau"][k] = v, found[0]
        k = int(np.argmax(r[q]))
        peaks[q] = (float(r[q][k]), float(md.time_s[k] + r[q + "_tau"][k] * h[k]))
    per, el, track = r["energy"], r["electrical"], r["track"]
    colloc = np.asarray(collocation_interval_J, float)
    if mask_intervals is not None:
        per, el, track = (np.where(mask_intervals, a, 0.0) for a in (per, el, track))
        colloc = np.where(mask_intervals, colloc, 0.0)
    gain = (bisection_gain_J(cfg, md, knot_ratio, optimum_rate_weight_J_s)
            if optimum_rate_weight_J_s is not None and knot_ratio is not None else np.zeros(per.size))
    return Verification(cfg=cfg, mission=md, knot_ratio=None if knot_ratio is None else np.asarray(knot_ratio, float),
                        peak_taus=np.vstack([r["motor_voltage_V_tau"], r["motor_current_A_tau"]]),
                        interval_within=r["within"], interval_energy_J=per, interval_electrical_J=el,
                        interval_track_J=track, interval_error_J=per - colloc - BISECTION_FACTOR * gain,
                        interval_gain_J=gain, interval_collocation_J=colloc,
                        interval_peak_voltage_V=r["motor_voltage_V"],
                        interval_peak_current_A=r["motor_current_A"],
                        start_voltage_V=r["start_V"], start_current_A=r["start_A"],
                        end_voltage_V=r["end_V"], end_current_A=r["end_A"],
                        peak_voltage_V=peaks["motor_voltage_V"][0], peak_voltage_time_s=peaks["motor_voltage_V"][1],
                        peak_current_A=peaks["motor_current_A"][0], peak_current_time_s=peaks["motor_current_A"][1])


#: Gauss-Legendre nodes per half interval in the bisection-gain estimate.
GAIN_NODES = 4
#: Golden-section steps of the bisection-gain search (0.618^14 = 1e-3 of the range).
GAIN_STEPS = 14
#: The mesh's remaining error, in bisection gains.  The optimum's energy converges with
#: the square of the interval or faster (the ratio's interpolation error is O(h^2) where the
#: optimal ratio is smooth, its energy effect second order in it; O(h) over a width h at a
#: kink, such as the ratio leaving a bound), so one halving removes at least 3/4 of what is
#: left and the whole remainder is at most 4/3 of one halving's gain.
BISECTION_FACTOR = 4.0 / 3.0


def bisection_gain_J(cfg: Configuration, md: MissionData, knot_ratio: np.ndarray,
                     rate_weight_J_s: float = 0.0) -> np.ndarray:
    """(N,) what each interval of an optimal schedule would save if it were halved: the
    control part of the energy error (the quadrature part is the panels' difference).

    The planner's ratio is linear on each interval, so a finer mesh lowers the optimum
    where the best ratio bends inside an interval (a start from rest, a ratio leaving a
    bound).  Per interval, with its two knot ratios held, the ratio at the midpoint is
    moved off the straight line to where the interval's state-of-charge energy is least
    (golden section over the midpoints the rate bound and the ratio bounds allow, keeping
    the voltage and current limits at every node); the saving against the straight line
    is the gain.  The energy is judged as the planner judges it, with its rate
    regularisation (``rate_weight_J_s`` times the integral of the squared rate): without
    it, the few joules by which the regularised optimum differs from the least energy on
    any mesh would read as a mesh error that no refinement removes.  Assumptions: the energy is unimodal in the midpoint (one bend per
    interval); holding the knots makes the gain a lower bound of what re-solving on the
    halved mesh finds, which :data:`BISECTION_FACTOR` makes up for.
    """
    n = md.time_s.size - 1
    return np.concatenate([_bisection_gain_chunk(cfg, md, knot_ratio, rate_weight_J_s,
                                                 np.arange(s, min(s + CHUNK_INTERVALS, n)))
                           for s in range(0, n, CHUNK_INTERVALS)])


def _bisection_gain_chunk(cfg: Configuration, md: MissionData, knot_ratio: np.ndarray, rate_weight_J_s: float,
                          cols: np.ndarray) -> np.ndarray:
    """:func:`bisection_gain_J` of the intervals ``cols``."""
    r = np.asarray(knot_ratio, float)
    r0, r1 = r[cols], r[cols + 1]
    h = np.diff(md.time_s)[cols]
    rmin, rmax = cfg.cvt.ratio_min, cfg.cvt.ratio_max
    reach = cfg.cvt.max_ratio_rate_per_s * h / 2.0             # inf: no rate limit
    lo = np.maximum(np.maximum(r0, r1) - reach, rmin)
    hi = np.minimum(np.minimum(r0, r1) + reach, rmax)
    mid = 0.5 * (r0 + r1)
    lo, hi = np.minimum(lo, mid), np.maximum(hi, mid)          # the straight line is allowed
    x, w = np.polynomial.legendre.leggauss(GAIN_NODES)
    half = 0.5 * (x + 1.0)
    tau = np.concatenate([0.5 * half, 0.5 + 0.5 * half])[:, None] * np.ones((1, h.size))
    wt = np.concatenate([0.25 * w, 0.25 * w])[:, None]
    first = tau < 0.5
    pts = motion_at(cfg, md, tau, cols)     # the same points for every midpoint tried

    def energy(rm: np.ndarray) -> np.ndarray:
        ratio = np.where(first, r0 + (rm - r0) * (tau / 0.5), rm + (r1 - rm) * ((tau - 0.5) / 0.5))
        rate = np.where(first, (rm - r0) / (h / 2.0), (r1 - rm) / (h / 2.0)) * np.ones_like(tau)
        _, _, op = _at(cfg, md, None, tau, cols, path=(ratio, rate), pts=pts)
        ok = within_limit(op["motor_voltage_V"], cfg.motor.max_voltage_V)
        if np.isfinite(cfg.motor.max_current_A):
            ok &= within_limit(op["motor_current_A"], cfg.motor.max_current_A)
        soc = BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
        e = np.sum(wt * soc, axis=0) * h
        e = e + rate_weight_J_s * 0.5 * h * (((rm - r0) / (h / 2.0)) ** 2 + ((r1 - rm) / (h / 2.0)) ** 2)
        return np.where(ok.all(axis=0), e, np.inf)

    base = energy(mid)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = energy(c), energy(d)
    for _ in range(GAIN_STEPS):
        left = fc <= fd            # the minimum lies in [a, d], else in [c, b]
        b, a = np.where(left, d, b), np.where(left, a, c)
        x_new = np.where(left, b - g * (b - a), a + g * (b - a))   # the one new point
        f_new = energy(x_new)
        c, d = np.where(left, x_new, d), np.where(left, c, x_new)
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
    best = np.minimum(fc, fd)
    with np.errstate(invalid="ignore"):
        gain = np.where(np.isfinite(base) & np.isfinite(best), base - best, 0.0)
    return np.maximum(gain, 0.0)


#: Parts a flagged interval is cut into when it has no kink instant inside: a limit broken
#: between the points (the bulge of a smooth quantity between two points shrinks with the
#: square of the interval, so quartering takes it down 16-fold a pass), or a large energy error.
VIOLATION_PARTS = 4
ERROR_PARTS = 2


def split_points(md: MissionData, cfg: Configuration, knot_ratio: np.ndarray | None,
                 flagged: np.ndarray, violating: np.ndarray | None = None) -> np.ndarray:
    """New knot times for the flagged intervals: at their kink instants (the speed crossing
    the low-speed floor or standstill, the ratio crossing 1), and where ``violating`` (a limit
    broken between the points) also into :data:`VIOLATION_PARTS` equal parts; an interval
    flagged for its energy error alone and without a kink is cut into :data:`ERROR_PARTS`."""
    ends = _kink_taus(md, cfg, knot_ratio)
    inner = ends[1:-1]
    out = []
    h = np.diff(md.time_s)
    for k in np.flatnonzero(flagged):
        # kink instants not within 2 % of an end (a ratio crossing 1 moves a little with
        # each re-solve: cutting at it again would only make slivers)
        cuts = inner[:, k][(inner[:, k] > 0.02) & (inner[:, k] < 0.98)]
        if violating is not None and violating[k]:
            cuts = np.concatenate([cuts, np.arange(1, VIOLATION_PARTS) / VIOLATION_PARTS])
        elif cuts.size == 0:
            cuts = np.arange(1, ERROR_PARTS) / ERROR_PARTS
        out.append(md.time_s[k] + np.unique(cuts) * h[k])
    return np.concatenate(out) if out else np.zeros(0)


def speed_kink_times(md: MissionData, cfg: Configuration) -> np.ndarray:
    """The instants inside intervals where the speed crosses ``robot.low_speed_floor_m_s`` or
    ``robot.standstill_speed_m_s`` (known from the mission alone: the first mesh gets knots
    there, so no interval holds those kinks)."""
    inner = _kink_taus(md, cfg, None)[1:-1]
    h = np.diff(md.time_s)
    keep = (inner > 1e-9) & (inner < 1 - 1e-9)
    k = np.nonzero(keep)[1]
    return np.unique(md.time_s[k] + inner[keep] * h[k])


def with_knots(md: MissionData, new_times: np.ndarray) -> MissionData:
    """``md`` with knots added at ``new_times`` (inside intervals): the same piecewise-linear
    speed, each new knot with the terrain and grade of the interval it splits."""
    if new_times.size == 0:
        return md
    t = np.concatenate([md.time_s, new_times])
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t = t[keep]
    src = np.clip(np.searchsorted(md.time_s, t, side="right") - 1, 0, md.time_s.size - 1)
    return md.at_knots(t, src)

"""The paper's quasi-static results (Table III, Figs. 1-4) recomputed, claim by claim.

A :class:`Study` ties one parameter set to its two resolved robots and computes, once and
on demand, everything the claims and the figures read: top speeds, the curves on a fine
speed grid, the Fig. 2 crossover, the Fig. 4 ratio bands.

Each claim is a small function registered with :func:`claim`; it receives the study and
returns ``(computed, assumption)`` (``computed = None`` marks it pending).  Adding a claim
later (the Fig. 5 and Section V ones belong to the missions issue) is adding one
function.  :func:`run_claims` evaluates them in registration order and judges each
against its stated tolerance.

Which terrain: the paper does not say which terrain Figs. 2-4 are drawn on; we evaluate
them on the design terrain (``robot.design_terrain``, asphalt in the ``paper`` preset),
the terrain the motor and gear were sized on.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np
from scipy.optimize import brentq

from models.design import Configuration, resolve
from models.errors import ConvergenceError, InfeasibleError, InputError
from models.params import EFFICIENCY_POINTS, POWER_BASES, Parameters
from models.terrain import TERRAINS, Terrain, terrain_by_name

from . import quasi_static as Q

#: Speed at which the paper's low-speed behaviour is read (its own reference speed, Fig. 5).
LOW_SPEED_REFERENCE_M_S = 0.16
#: Tolerance of "at peak motor efficiency" (Fig. 3 share claim), in efficiency points.
PEAK_BAND_EFFICIENCY = 0.01
#: Speeds on the uniform grid used for the Fig. 3 share.
SHARE_GRID_POINTS = 4001
#: Ratio equality used to recognise the bounds and the plateau exactly.
RATIO_EXACT_TOL = 1e-9


def _noop(_msg: str) -> None:
    return None


# ----------------------------------------------------------------------------- study
@dataclass(frozen=True)
class Band:
    """A speed interval [start, end] in m/s (edges refined by bisection)."""

    start_m_s: float
    end_m_s: float

    @property
    def width_m_s(self) -> float:
        return self.end_m_s - self.start_m_s


class Study:
    """One parameter set, its two robots, and the quasi-static results derived from them."""

    def __init__(self, params: Parameters, grid_points: int = 801,
                 log: Callable[[str], None] = _noop):
        self.params = params
        self.log = log
        self.grid_points = grid_points

    # -- the robots ------------------------------------------------------------
    @cached_property
    def configs(self) -> dict[str, Configuration]:
        self.log("sizing the motor and gear (eqs. 17-26)")
        return resolve(self.params)

    @property
    def direct(self) -> Configuration:
        return self.configs["direct"]

    @property
    def cvt(self) -> Configuration:
        return self.configs["cvt"]

    @cached_property
    def terrain(self) -> Terrain:
        return terrain_by_name(self.params.robot.design_terrain, "robot.design_terrain")

    # -- speeds ----------------------------------------------------------------
    @cached_property
    def top_speeds_m_s(self) -> tuple[float, float]:
        self.log("top speeds (voltage and current limits)")
        return (Q.top_speed_m_s(self.direct, self.terrain), Q.top_speed_m_s(self.cvt, self.terrain))

    @property
    def max_speed_gain_percent(self) -> float:
        vd, vc = self.top_speeds_m_s
        return 100.0 * (vc / vd - 1.0) if vd > 0 else math.nan

    @cached_property
    def speeds_m_s(self) -> np.ndarray:
        """A fine grid from standstill to 10 % beyond the faster top speed, top speeds included."""
        vd, vc = self.top_speeds_m_s
        upper = 1.1 * max(vd, vc, self.params.robot.design_speed_m_s)
        grid = np.linspace(0.0, upper, self.grid_points)
        return np.unique(np.concatenate([grid, [vd, vc, LOW_SPEED_REFERENCE_M_S]]))

    @cached_property
    def curves(self) -> Q.Curves:
        self.log(f"quasi-static curves on {self.terrain.name} ({self.speeds_m_s.size} speeds)")
        v = self.speeds_m_s
        vd, vc = self.top_speeds_m_s
        return Q.Curves(self.terrain.name, v, Q.steady_state(self.direct, self.terrain, v),
                        Q.steady_state(self.cvt, self.terrain, v), vd, vc)

    # -- single-speed helpers ----------------------------------------------------
    def _state(self, cfg: Configuration, speed_m_s: float) -> dict:
        op = Q.steady_state(cfg, self.terrain, np.array([float(speed_m_s)]))
        return {k: v[0] for k, v in op.items()}

    def cvt_ratio_at(self, speed_m_s: float) -> float:
        return float(self._state(self.cvt, speed_m_s)["cvt_ratio"])

    def efficiency_difference(self, speed_m_s: float) -> float:
        """CVT minus direct-drive powertrain efficiency at one speed (Fig. 2)."""
        return float(self._state(self.cvt, speed_m_s)["powertrain_efficiency"]
                     - self._state(self.direct, speed_m_s)["powertrain_efficiency"])

    def _states(self, cfg: Configuration, speeds_m_s) -> dict:
        return Q.steady_state(cfg, self.terrain, np.asarray(speeds_m_s, dtype=float))

    def _band(self, mask: np.ndarray, pred: Callable[[np.ndarray], np.ndarray]) -> Band | None:
        """The longest run of ``mask`` on the grid, its edges refined with ``pred``."""
        v = self.speeds_m_s
        best, start = None, None
        for i, m in enumerate(np.append(mask, False)):
            if m and start is None:
                start = i
            elif not m and start is not None:
                if best is None or (i - start) > (best[1] - best[0]):
                    best = (start, i)
                start = None
        if best is None:
            return None
        i0, i1 = best[0], best[1] - 1
        lo = v[i0] if i0 == 0 else Q.last_true(pred, v[i0], v[i0 - 1])
        hi = v[i1] if i1 == v.size - 1 else Q.last_true(pred, v[i1], v[i1 + 1])
        return Band(float(lo), float(hi))

    # -- Fig. 2 ----------------------------------------------------------------
    @cached_property
    def crossovers_m_s(self) -> list[float]:
        """Speeds below the direct top speed where the CVT stops (or starts) being better.

        Sign changes of the efficiency difference on the grid, each located by Brent's
        method on the difference itself (not read off the grid).
        """
        c = self.curves
        v = c.speeds_m_s
        ok = (c.direct["feasible"] & c.cvt["feasible"] & (v >= self.params.robot.standstill_speed_m_s)
              & (v <= c.top_speed_direct_m_s))
        diff = np.where(ok, c.cvt["powertrain_efficiency"] - c.direct["powertrain_efficiency"], np.nan)
        roots = []
        for i in range(v.size - 1):
            a, b = diff[i], diff[i + 1]
            if np.isfinite(a) and np.isfinite(b) and a * b < 0:
                roots.append(float(brentq(self.efficiency_difference, v[i], v[i + 1], xtol=1e-10)))
        return roots

    @cached_property
    def crossover_m_s(self) -> float | None:
        """The first speed where the CVT's advantage turns into a deficit (Fig. 2)."""
        for r in self.crossovers_m_s:
            if self.efficiency_difference(r * 0.999) > 0:
                return r
        return None

    # -- Fig. 4 ----------------------------------------------------------------
    def _moving_feasible(self, state: dict, speed) -> np.ndarray:
        return np.asarray(state["feasible"], dtype=bool) & (
            np.asarray(speed) >= self.params.robot.standstill_speed_m_s)

    @cached_property
    def plateau(self) -> Band | None:
        """The speeds where the optimal CVT ratio is exactly 1 (the kink of eq. 5)."""
        c = self.curves
        mask = self._moving_feasible(c.cvt, c.speeds_m_s) & (c.cvt["cvt_ratio"] == 1.0)

        def pred(v):
            return self._states(self.cvt, v)["cvt_ratio"] == 1.0
        return self._band(mask, pred)

    @cached_property
    def ratio_max_band(self) -> Band | None:
        """The low speeds where the optimal CVT ratio sits at its upper bound."""
        c = self.curves
        rmax = self.params.cvt.ratio_max
        mask = self._moving_feasible(c.cvt, c.speeds_m_s) & (
            np.abs(c.cvt["cvt_ratio"] - rmax) <= RATIO_EXACT_TOL)

        def pred(v):
            return np.abs(self._states(self.cvt, v)["cvt_ratio"] - rmax) <= RATIO_EXACT_TOL
        return self._band(mask, pred)

    @cached_property
    def voltage_band(self) -> Band | None:
        """The speeds where the CVT motor runs at V_max (the ratio falls to hold it there)."""
        c = self.curves
        vmax = self.cvt.motor.max_voltage_V
        mask = self._moving_feasible(c.cvt, c.speeds_m_s) & (
            c.cvt["motor_voltage_V"] >= vmax * (1 - 1e-9))

        def pred(v):
            s = self._states(self.cvt, v)
            return s["feasible"] & (s["motor_voltage_V"] >= vmax * (1 - 1e-9))
        return self._band(mask, pred)

    # -- Fig. 3 ----------------------------------------------------------------
    def peak_share(self, cfg_name: str) -> dict:
        """Share of [0, CVT top speed] where ``cfg_name``'s motor efficiency is within
        :data:`PEAK_BAND_EFFICIENCY` of the CVT robot's maximum over that range."""
        vc = self.top_speeds_m_s[1]
        v = np.linspace(0.0, vc, SHARE_GRID_POINTS)
        cvt = Q.steady_state(self.cvt, self.terrain, v)
        peak = float(np.max(np.where(cvt["feasible"], cvt["motor_efficiency"], 0.0)))
        st = cvt if cfg_name == "cvt" else Q.steady_state(self.direct, self.terrain, v)
        eta = np.where(st["feasible"], st["motor_efficiency"], 0.0)
        inside = eta >= peak - PEAK_BAND_EFFICIENCY
        return {"share_percent": 100.0 * float(np.mean(inside)), "peak_efficiency": peak,
                "range_m_s": (0.0, vc)}

    def binding_limit(self, cfg_name: str) -> str:
        """Which limit stops ``cfg_name`` at its top speed: "V = V_max", "I = I_max" or none."""
        cfg = self.configs[cfg_name]
        v = self.top_speeds_m_s[0 if cfg_name == "direct" else 1]
        if v <= 0:
            return "no feasible speed"
        s = self._state(cfg, v)
        m = cfg.motor
        names = []
        # the top speed is the last feasible point of a 1e-12 m/s search: a limit binds
        # there to well within 1e-3 of its value
        if s["motor_voltage_V"] >= m.max_voltage_V * (1 - 1e-3):
            names.append("V = V$_{max}$")
        if math.isfinite(m.max_current_A) and s["motor_current_A"] >= m.max_current_A * (1 - 1e-3):
            names.append("I = I$_{max}$")
        return ", ".join(names) if names else "search bound"

    # -- Table III -------------------------------------------------------------
    def table3(self) -> dict[str, float]:
        d = self.direct
        return {
            "no_load_speed_rad_s": d.motor.no_load_speed_rad_s,
            "no_load_current_A": d.motor.no_load_current_A,
            "armature_resistance_ohm": d.motor.armature_resistance_ohm,
            "motor_constant_Nm_per_A": d.motor.motor_constant_Nm_per_A,
            "fixed_gear_ratio": d.fixed_gear_ratio,
        }

    def settings_text(self) -> str:
        p = self.params
        return (f"design speed {p.robot.design_speed_m_s:g} m/s on {p.robot.design_terrain}, "
                f"sizing.power_basis = {p.sizing.power_basis}, "
                f"sizing.efficiency_point = {p.sizing.efficiency_point}, "
                f"V_max = {p.motor.max_voltage_V:g} V")


# ----------------------------------------------------------------------------- claims
@dataclass(frozen=True)
class ClaimSpec:
    id: str
    paper: float
    unit: str
    tolerance: float
    tolerance_kind: str  # "relative" or "absolute"
    compute: Callable[[Study], tuple]


@dataclass(frozen=True)
class Claim:
    """One paper claim and its recomputation; ``status`` is pass, fail or pending."""

    id: str
    paper: float
    computed: float | None
    unit: str
    assumption: str
    tolerance: float
    tolerance_kind: str
    status: str
    details: dict = field(default_factory=dict)

    @property
    def relative_difference(self) -> float | None:
        if self.computed is None or self.paper == 0:
            return None
        return (self.computed - self.paper) / abs(self.paper)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["relative_difference"] = self.relative_difference
        return d


#: The registered claims, in report order.
CLAIMS: list[ClaimSpec] = []


def claim(id: str, paper: float, unit: str, tolerance: float, tolerance_kind: str = "relative"):
    """Register ``fn(study) -> (computed, assumption[, details])`` as the claim ``id``."""
    if tolerance_kind not in ("relative", "absolute"):
        raise ValueError(tolerance_kind)

    def deco(fn):
        if any(c.id == id for c in CLAIMS):
            raise ValueError(f"claim {id!r} registered twice")
        CLAIMS.append(ClaimSpec(id, paper, unit, tolerance, tolerance_kind, fn))
        return fn
    return deco


def judge(spec: ClaimSpec, computed: float | None) -> str:
    if computed is None:
        return "pending"
    if not math.isfinite(computed):
        return "fail"
    err = abs(computed - spec.paper)
    if spec.tolerance_kind == "relative":
        err /= abs(spec.paper)
    return "pass" if err <= spec.tolerance else "fail"


def run_claims(study: Study, specs: list[ClaimSpec] | None = None) -> list[Claim]:
    out = []
    for spec in (CLAIMS if specs is None else specs):
        study.log(f"claim {spec.id}")
        res = spec.compute(study)
        computed, assumption = res[0], res[1]
        details = res[2] if len(res) > 2 else {}
        computed = None if computed is None else float(computed)
        out.append(Claim(spec.id, spec.paper, computed, spec.unit, assumption, spec.tolerance,
                         spec.tolerance_kind, judge(spec, computed), details))
    return out


def _table3_claim(key: str, symbol: str):
    def compute(study: Study):
        d = study.direct
        given = study.params.motor.is_given or (key == "fixed_gear_ratio"
                                                and study.params.fixed_gear.ratio is not None)
        how = ("given in the parameter file, not sized" if given else
               f"sizing loop fixed point after {d.sizing.iteration_count} iterations "
               f"(P_req = {d.sizing.required_power_W:.1f} W per motor)")
        return (study.table3()[key],
                f"{symbol} of the direct-drive robot, {how}; settings: {study.settings_text()}")
    return compute


for _key, _paper, _unit, _sym in (
    ("no_load_speed_rad_s", 714.0, "rad/s", "omega_0 from eq. (21)"),
    ("no_load_current_A", 1.04, "A", "I_0 from eq. (19)"),
    ("armature_resistance_ohm", 0.17, "ohm", "R_a from eq. (20)"),
    ("motor_constant_Nm_per_A", 0.039, "N m/A", "K from eq. (18)"),
    ("fixed_gear_ratio", 27.0, "1", "GR_F from eqs. (22)-(23)"),
):
    claim(f"table3.{_key}", _paper, _unit, 0.05)(_table3_claim(_key, _sym))


@claim("fig2.crossover_speed_m_s", 0.5, "m/s", 0.2, "absolute")
def _crossover(study: Study):
    x = study.crossover_m_s
    where = f"on {study.terrain.name}"
    if x is None:
        return (math.nan, f"no speed below the direct top speed where the CVT powertrain "
                          f"efficiency falls below the direct drive's ({where})")
    return (x, f"first speed where CVT and direct-drive powertrain efficiency (track power / "
               f"battery power) are equal, CVT better below, {where}; Brent's method on the "
               f"difference between grid brackets; all sign changes below the direct top speed: "
               + ", ".join(f"{r:.4f}" for r in study.crossovers_m_s) + " m/s",
            {"crossovers_m_s": study.crossovers_m_s})


@claim("fig3.max_speed_gain_percent", 20.0, "%", 5.0, "absolute")
def _speed_gain(study: Study):
    vd, vc = study.top_speeds_m_s
    m = study.cvt.motor
    if vd <= 0:
        return (math.nan, f"the direct-drive robot has no feasible steady speed on "
                          f"{study.terrain.name}: no gain can be formed (CVT top speed {vc:.4f} m/s)",
                {"top_speed_direct_m_s": vd, "top_speed_cvt_m_s": vc})
    limits = f"V <= V_max = {m.max_voltage_V:g} V"
    if math.isfinite(m.max_current_A):
        limits += f", I <= {m.max_current_A:g} A"
    return (study.max_speed_gain_percent,
            f"top speed = highest steady speed on {study.terrain.name} with {limits}; "
            f"direct {vd:.4f} m/s (fixed ratio), CVT {vc:.4f} m/s (ratio down to "
            f"{study.params.cvt.ratio_min:g}); gain = v_cvt / v_direct - 1",
            {"top_speed_direct_m_s": vd, "top_speed_cvt_m_s": vc})


@claim("fig3.motor_peak_efficiency_speed_share_percent", 85.0, "%", 5.0, "absolute")
def _peak_share(study: Study):
    s = study.peak_share("cvt")
    sd = study.peak_share("direct")
    lo, hi = s["range_m_s"]
    return (s["share_percent"],
            f"share of the speed range [{lo:g}, {hi:.4f}] m/s (standstill to the CVT top speed, "
            f"on {study.terrain.name}) where the CVT robot's motor efficiency is within "
            f"{100 * PEAK_BAND_EFFICIENCY:g} percentage point of its maximum over that range "
            f"({100 * s['peak_efficiency']:.2f} %), on a uniform grid of {SHARE_GRID_POINTS} "
            f"speeds; the direct-drive motor is in the same band over {sd['share_percent']:.1f} % "
            "of that range",
            {"peak_motor_efficiency": s["peak_efficiency"], "speed_range_m_s": [lo, hi],
             "direct_share_percent": sd["share_percent"]})


@claim("fig4.low_speed_ratio", 2.0, "1", 1e-6, "absolute")
def _low_ratio(study: Study):
    r = study.cvt_ratio_at(LOW_SPEED_REFERENCE_M_S)
    b = study.ratio_max_band
    band = (f"the ratio equals ratio_max = {study.params.cvt.ratio_max:g} (to {RATIO_EXACT_TOL:g}) "
            f"from {b.start_m_s:.4f} to {b.end_m_s:.4f} m/s" if b else
            "the ratio never reaches ratio_max")
    return (r, f"optimal CVT ratio at {LOW_SPEED_REFERENCE_M_S} m/s (the paper's low-speed "
               f"reference, Fig. 5) on {study.terrain.name}; {band}; below "
               f"{study.params.robot.standstill_speed_m_s:g} m/s the motors are off",
            {"band_m_s": [b.start_m_s, b.end_m_s] if b else None})


@claim("fig4.plateau_ratio", 1.0, "1", 1e-6, "absolute")
def _plateau(study: Study):
    b = study.plateau
    if b is None:
        return (math.nan, "the optimal ratio never equals 1 exactly while moving")
    mid = 0.5 * (b.start_m_s + b.end_m_s)
    c = study.curves
    inside = (c.speeds_m_s >= b.start_m_s) & (c.speeds_m_s <= b.end_m_s)
    dev = float(np.max(np.abs(c.cvt["cvt_ratio"][inside] - 1.0))) if inside.any() else 0.0
    return (study.cvt_ratio_at(mid),
            f"optimal CVT ratio at the middle of its plateau; the ratio is exactly 1 from "
            f"{b.start_m_s:.4f} to {b.end_m_s:.4f} m/s on {study.terrain.name} (largest "
            f"|ratio - 1| on the grid inside: {dev:.1e}); the paper has the ratio below 1 above "
            "1.6 m/s",
            {"plateau_m_s": [b.start_m_s, b.end_m_s], "max_deviation": dev})


def _pending(what: str):
    def compute(_study: Study):
        return (None, f"pending: {what} (missions issue)")
    return compute


claim("fig5.offset_recovered_percent", 36.0, "%", 5.0, "absolute")(_pending(
    "needs the constant-mass battery discharge at 0.16 m/s with the battery count removed for "
    "the CVT mass (Fig. 5)"))
claim("sec5.effective_efficiency_direct", 0.23, "1", 0.03, "absolute")(_pending(
    "needs the mission speed histogram of Fig. 8 and eq. (27)"))
claim("sec5.effective_efficiency_cvt", 0.29, "1", 0.03, "absolute")(_pending(
    "needs the mission speed histogram of Fig. 8 and eq. (27)"))


# ----------------------------------------------------------------------------- alternatives
def alternatives(params: Parameters) -> list[tuple[str, dict[str, object]]]:
    """The paper's open choices (ERRATA.md), each as ``(label, {"section.key": value})``."""
    base_v = params.motor.max_voltage_V
    out: list[tuple[str, dict[str, object]]] = []
    for v in (2.5, 2.6):
        out.append((f"robot.design_speed_m_s = {v}", {"robot.design_speed_m_s": v}))
    for b in POWER_BASES:
        out.append((f"sizing.power_basis = {b}", {"sizing.power_basis": b}))
    for e in EFFICIENCY_POINTS:
        out.append((f"sizing.efficiency_point = {e}", {"sizing.efficiency_point": e}))
    for t in TERRAINS:
        out.append((f"robot.design_terrain = {t}", {"robot.design_terrain": t}))
    for vm in sorted({28.8, 28.0, base_v}, reverse=True):
        out.append((f"motor.max_voltage_V = {vm:g}", {"motor.max_voltage_V": vm}))
    return out


def _is_current(params: Parameters, values: dict) -> bool:
    for dotted, v in values.items():
        section, _, key = dotted.partition(".")
        if getattr(getattr(params, section), key) != v:
            return False
    return True


def alternative_rows(params: Parameters, log: Callable[[str], None] = _noop) -> list[dict]:
    """Table III, crossover and speed gain for each alternative setting."""
    rows = []
    done: dict[Parameters, dict] = {}
    for label, values in alternatives(params):
        row: dict = {"setting": label, "values": values, "current": _is_current(params, values)}
        try:
            variant = params.with_values(values)
            if variant in done:  # the same parameter set under another label (the current one)
                rows.append({**done[variant], **row})
                continue
            log(f"alternative {label}")
            st = Study(variant, grid_points=241)
            row["table3"] = st.table3()
            row["required_power_W"] = st.direct.sizing.required_power_W
            row["crossover_speed_m_s"] = st.crossover_m_s
            row["top_speeds_m_s"] = list(st.top_speeds_m_s)
            row["max_speed_gain_percent"] = st.max_speed_gain_percent
            row["error"] = None
            done[variant] = row
        except (InputError, InfeasibleError, ConvergenceError) as e:
            row["error"] = str(e)
        rows.append(row)
    return rows


def ratio_min_for_gain(params: Parameters, gain_percent: float = 20.0,
                       log: Callable[[str], None] = _noop) -> dict:
    """The CVT ratio_min that gives a top-speed gain of ``gain_percent`` (Brent's method).

    The direct robot does not depend on ratio_min; the CVT robot's top speed rises as the
    ratio can fall further.  Searched on [ratio_min of ``params``, min(1, ratio_max)).
    """
    log(f"root-finding the ratio_min that gives a {gain_percent:g} % top-speed gain")
    base = Study(params)
    vd = base.top_speeds_m_s[0]
    terrain = base.terrain
    if vd <= 0:
        return {"gain_percent": gain_percent, "top_speed_direct_m_s": vd, "ratio_min": None,
                "top_speed_cvt_m_s": None, "gain_at_bounds_percent": None,
                "search_interval": None, "reason": "the direct-drive robot cannot drive at all"}
    cache: dict[float, float] = {}

    def top_cvt(rmin):
        if rmin not in cache:
            p = params.replace(cvt=dataclasses.replace(params.cvt, ratio_min=rmin))
            cache[rmin] = Q.top_speed_m_s(resolve(p)["cvt"], terrain)
        return cache[rmin]

    def f(rmin):
        return 100.0 * (top_cvt(rmin) / vd - 1.0) - gain_percent

    lo = params.cvt.ratio_min
    hi = min(1.0, params.cvt.ratio_max) * (1 - 1e-9)
    out = {"gain_percent": gain_percent, "top_speed_direct_m_s": vd,
           "gain_at_bounds_percent": [f(lo) + gain_percent, f(hi) + gain_percent],
           "search_interval": [lo, hi]}
    if f(lo) * f(hi) > 0:
        out.update(ratio_min=None, top_speed_cvt_m_s=None)
        return out
    r = float(brentq(f, lo, hi, xtol=1e-6))
    out.update(ratio_min=r, top_speed_cvt_m_s=top_cvt(r))
    return out


# ----------------------------------------------------------------------------- report
def _fmt(x, digits=4, fixed=False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}f}" if fixed else f"{x:.{digits}g}"
    return str(x)


def _unit(c: Claim) -> str:
    """The unit of an absolute difference (a difference of percentages is in points)."""
    return {"1": "", "%": " percentage points"}.get(c.unit, f" {c.unit}")


def _tol_text(c: Claim) -> str:
    if c.tolerance_kind == "relative":
        return f"±{c.tolerance * 100:g} % (relative)"
    return f"±{c.tolerance:g}{_unit(c)}"


def _diff_text(c: Claim) -> str:
    if c.computed is None or not math.isfinite(c.computed):
        return "—"
    return f"{c.computed - c.paper:+.4g}{_unit(c)}"


def markdown_report(study: Study, claims: list[Claim], rows: list[dict], gain_fix: dict,
                    figures: list[str], params_toml: str) -> str:
    vd, vc = study.top_speeds_m_s
    n_pass = sum(c.status == "pass" for c in claims)
    n_fail = sum(c.status == "fail" for c in claims)
    n_pend = sum(c.status == "pending" for c in claims)
    L = ["# Reproduction of Pentzer & Brennan: quasi-static results", "",
         f"Parameter preset `{study.params.preset}`; {study.settings_text()}. "
         f"Figures 2-4 on {study.terrain.name}. "
         f"Claims: {n_pass} pass, {n_fail} fail, {n_pend} pending.", "",
         "## Claims", "",
         "| id | paper | computed | unit | difference | relative difference | tolerance | status |",
         "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        rd = c.relative_difference
        L.append(f"| `{c.id}` | {_fmt(c.paper)} | {_fmt(c.computed, 5)} | {c.unit} | {_diff_text(c)} | "
                 f"{'—' if rd is None else f'{100 * rd:+.2f} %'} | {_tol_text(c)} | **{c.status}** |")
    L += ["", "### Assumptions", ""]
    L += [f"- `{c.id}`: {c.assumption}" for c in claims]

    def lim(name):
        return study.binding_limit(name).replace("$_{max}$", "_max")

    L += ["", "## The top-speed gain against the paper's 20 %", "",
          f"The direct-drive robot stops at {vd:.3f} m/s ({lim('direct')}), the CVT robot at "
          f"{vc:.3f} m/s ({lim('cvt')}): {_fmt(study.max_speed_gain_percent, 1, True)} %. "
          f"Shifting below 1, down to ratio_min = {study.params.cvt.ratio_min:g}, lowers the motor "
          "speed, and with it the back-EMF, by that factor at a given robot speed, so the CVT "
          f"motor stays under V_max = {study.cvt.motor.max_voltage_V:g} V past the speed "
          "where the direct-drive motor reaches it."]
    if gain_fix.get("ratio_min") is not None:
        L.append(f"A gain of {gain_fix['gain_percent']:g} % would follow from ratio_min = "
                 f"{gain_fix['ratio_min']:.4f} (CVT top speed {gain_fix['top_speed_cvt_m_s']:.3f} "
                 "m/s; Brent's method on the gain as a function of ratio_min, every other "
                 "setting unchanged). This is an explanation, not a setting we use.")
    elif gain_fix.get("reason"):
        L.append(f"No ratio_min is searched: {gain_fix['reason']}.")
    else:
        g0, g1 = gain_fix["gain_at_bounds_percent"]
        L.append(f"No ratio_min in [{gain_fix['search_interval'][0]:g}, 1) gives "
                 f"{gain_fix['gain_percent']:g} % (the gain runs from {g0:.1f} % to {g1:.1f} %).")

    L += ["", "## Alternative settings", "",
          "Each row changes one of the paper's open choices (ERRATA.md) from the settings above "
          "and re-runs the sizing loop. The row marked * is the setting used for the claims. "
          "Crossover and gain are on each row's design terrain.", "",
          "| setting | P_req (W) | ω0 (rad/s) | I0 (A) | Ra (ohm) | K (N m/A) | GR_F | "
          "crossover (m/s) | top-speed gain (%) |",
          "|---|---|---|---|---|---|---|---|---|",
          "| paper (Table III) | — | 714 | 1.04 | 0.17 | 0.039 | 27 | 0.5 | 20 |"]
    for r in rows:
        name = f"{r['setting']}{' *' if r['current'] else ''}"
        if r["error"]:
            L.append(f"| {name} | error: {r['error']} |  |  |  |  |  |  |  |")
            continue
        t = r["table3"]
        L.append(f"| {name} | {r['required_power_W']:.1f} | {t['no_load_speed_rad_s']:.1f} | "
                 f"{t['no_load_current_A']:.3f} | {t['armature_resistance_ohm']:.4f} | "
                 f"{t['motor_constant_Nm_per_A']:.4f} | {t['fixed_gear_ratio']:.2f} | "
                 f"{_fmt(r['crossover_speed_m_s'], 3, True)} | {_fmt(r['max_speed_gain_percent'], 1, True)} |")

    L += ["", "## Figures", ""]
    L += [f"- `{f}`" for f in figures]
    L += ["", "## Parameters used", "", "```toml", params_toml.rstrip(), "```", ""]
    return "\n".join(L)

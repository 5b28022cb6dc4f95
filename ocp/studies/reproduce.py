"""The paper's results recomputed, claim by claim: Table III and Figs. 1-4 (quasi-static),
Fig. 5 (constant mass), Figs. 6-7 (added mass), Fig. 8 and Section V (eq. 27).

A :class:`Study` ties one parameter set to its two resolved robots and computes, once and
on demand, everything the claims and the figures read: top speeds, the curves on a fine
speed grid, the Fig. 2 crossover, the Fig. 4 ratio bands, the effective efficiencies, the
constant-mass discharge and (as a second study, ``Study.added_mass``) the re-sized CVT robot.

Each claim is a small function registered with :func:`claim`; it receives the study and
returns ``(computed, assumption[, details])`` (``computed = None`` would mark it pending;
none is).  Adding a claim is adding one function.  :func:`run_claims` evaluates them in
registration order and judges each against its stated tolerance.

Which terrain: the paper does not say which terrain Figs. 2-7 are drawn on; we evaluate
them on the design terrain (``robot.design_terrain``, asphalt in the ``paper`` preset),
the terrain the motor and gear were sized on, and the terrain of the ``eod-paper`` mission.

Constant mass (Fig. 5): the CVT robot keeps the direct robot's motor and gear (its mass is
the same, so the sizing loop would give the same drive) and gives up batteries for its
CVTs; how many is a rule (:data:`REMOVAL_RULES`), the paper saying only "approximately two
batteries ... with each added CVT" (3.8 / 1.4 = 2.7).  The pack is part of
``robot.base_mass_kg``: changing ``battery.count`` changes the pack, not the mass.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np
from scipy.optimize import brentq

from models import battery as BAT
from models.design import Configuration, resolve
from models.errors import ConvergenceError, InfeasibleError, InputError
from models.params import EFFICIENCY_POINTS, POWER_BASES, Parameters
from models.terrain import TERRAINS, Terrain, terrain_by_name

from . import effective as EF
from .. import quasi_static as Q

#: Speed at which the paper's low-speed behaviour is read (its own reference speed, Fig. 5).
LOW_SPEED_REFERENCE_M_S = 0.16
#: Tolerance of "at peak motor efficiency" (Fig. 3 share claim), in efficiency points.
PEAK_BAND_EFFICIENCY = 0.01
#: The built-in mission whose histogram stands for Fig. 8.
EOD_MISSION = "eod-paper"
#: The paper's Fig. 5 share (the count table looks for the count that gives it).
FIG5_PAPER_PERCENT = 36.0
#: Speeds on the uniform grid used for the Fig. 3 share.
SHARE_GRID_POINTS = 4001
#: Ratio equality used to recognise the bounds and the plateau exactly.
RATIO_EXACT_TOL = 1e-9


def _noop(_msg: str) -> None:
    return None


# ----------------------------------------------------------------------------- constant mass
#: Ways of turning the CVT mass into a number of batteries removed (Fig. 5).
REMOVAL_RULES = ("fractional", "whole", "two_per_cvt")
REMOVAL_TEXT = {
    "fractional": "fractional: exactly the CVT mass of batteries (total mass equal)",
    "whole": "whole batteries: the nearest whole number to the CVT mass",
    "two_per_cvt": "two per CVT (the paper's wording 'approximately two ... with each CVT')",
}
#: The rule the Fig. 5 claim uses.
REMOVAL_RULE = "fractional"
#: Battery counts of the Fig. 5 count table.
COUNT_TABLE = tuple(range(4, 21))


def batteries_removed(params: Parameters, rule: str) -> float:
    """How many batteries the constant-mass CVT robot gives up for its CVTs."""
    cvt_mass = params.robot.motor_count * params.cvt.mass_kg
    exact = cvt_mass / params.battery.unit_mass_kg
    if rule == "fractional":
        return exact
    if rule == "whole":
        return float(math.floor(exact + 0.5))
    if rule == "two_per_cvt":
        return 2.0 * params.robot.motor_count
    raise InputError(f"battery removal rule {rule!r}: must be one of {', '.join(REMOVAL_RULES)}")


def constant_mass_cvt(direct: Configuration, params: Parameters, removed: float) -> Configuration:
    """The constant-mass CVT robot: the direct robot's motor and gear, its CVTs, and
    ``removed`` batteries fewer (their mass taken off; the pack itself is in
    ``robot.base_mass_kg``)."""
    cvt_mass = params.robot.motor_count * params.cvt.mass_kg
    return dataclasses.replace(direct, name="cvt (constant mass)", has_cvt=True,
                               mass_kg=direct.mass_kg + cvt_mass - removed * params.battery.unit_mass_kg)


@dataclass(frozen=True)
class Discharge:
    """A pack drained at constant battery power, Peukert rate form (models.battery):
    dE_soc/dt = P_R (P / P_R)^N with the pack's own rated power P_R = count V C / R."""

    battery_count: float
    battery_power_W: float
    rated_power_W: float
    nominal_energy_J: float
    soc_rate_W: float  # state-of-charge energy drawn per second

    @property
    def empty_time_s(self) -> float:
        return self.nominal_energy_J / self.soc_rate_W

    def remaining_J(self, time_s):
        return np.fmax(self.nominal_energy_J - self.soc_rate_W * np.asarray(time_s, dtype=float), 0.0)


def discharge(power_W: float, battery, count: float) -> Discharge:
    """:class:`Discharge` of ``count`` batteries (a fractional count is a pro-rata pack)."""
    p_r = BAT.rated_power_W(battery.voltage_V, battery.capacity_Ah, battery.rating_time_h, count)
    e = BAT.nominal_energy_J(battery.voltage_V, battery.capacity_Ah, count)
    return Discharge(float(count), float(power_W), float(p_r), float(e),
                     float(BAT.soc_rate_W(float(power_W), p_r, battery.peukert_exponent)))


@dataclass(frozen=True)
class OffsetRecovery:
    """Fig. 5: how much of the energy removed with the batteries the CVT robot wins back.

    offset_J    = removed x E_nom of one battery (the initial gap between the packs)
    recovered_J = (rate_direct - rate_cvt) t_cvt_empty: the state-of-charge energy the
                  direct robot draws in the time the CVT robot's pack lasts, minus what the
                  CVT robot draws in it (its whole pack); while the direct pack lasts longer
                  this is also offset_J minus the gap left between the packs at t_cvt_empty
    """

    rule: str
    removed_batteries: float
    mass_difference_kg: float  # CVT robot minus direct robot
    direct: Discharge
    cvt: Discharge

    @property
    def offset_J(self) -> float:
        return self.direct.nominal_energy_J - self.cvt.nominal_energy_J

    @property
    def time_s(self) -> float:
        return self.cvt.empty_time_s

    @property
    def recovered_J(self) -> float:
        return (self.direct.soc_rate_W - self.cvt.soc_rate_W) * self.time_s

    @property
    def recovered_percent(self) -> float:
        return 100.0 * self.recovered_J / self.offset_J

    @property
    def recovered_electrical_percent(self) -> float:
        """The same share with electrical energy (integral of P) instead of the Peukert-
        weighted state-of-charge energy: (P_direct - P_cvt) t_cvt_empty / offset."""
        return 100.0 * (self.direct.battery_power_W - self.cvt.battery_power_W) * self.time_s / self.offset_J

    def to_dict(self) -> dict:
        return {"rule": self.rule, "removed_batteries": self.removed_batteries,
                "mass_difference_kg": self.mass_difference_kg,
                "battery_power_W": {"direct": self.direct.battery_power_W, "cvt": self.cvt.battery_power_W},
                "battery_count": {"direct": self.direct.battery_count, "cvt": self.cvt.battery_count},
                "empty_time_s": {"direct": self.direct.empty_time_s, "cvt": self.cvt.empty_time_s},
                "offset_J": self.offset_J, "recovered_J": self.recovered_J,
                "recovered_percent": self.recovered_percent,
                "recovered_electrical_percent": self.recovered_electrical_percent}


def offset_recovery(p_direct_W: float, p_cvt_W: float, battery, count: float, removed: float,
                    rule: str = REMOVAL_RULE, mass_difference_kg: float = 0.0) -> OffsetRecovery | None:
    """:class:`OffsetRecovery` for a pack of ``count``; None if the CVT robot would have
    no battery left (``count <= removed``: the paper's "impossible on small robots")."""
    if count - removed <= 0:
        return None
    return OffsetRecovery(rule, removed, mass_difference_kg, discharge(p_direct_W, battery, count),
                          discharge(p_cvt_W, battery, count - removed))


def count_for_recovery(p_direct_W: float, p_cvt_W: float, battery, removed: float,
                       target_percent: float, upper_count: float = 1000.0) -> float | None:
    """The (real) battery count at which the recovered share equals ``target_percent``.

    The share grows with the count (a bigger pack runs longer and saves for longer), from
    below zero just above ``removed``; Brent's method on [removed + 1e-6, upper_count].
    None when the target is not reached there.
    """
    def f(n):
        return offset_recovery(p_direct_W, p_cvt_W, battery, n, removed).recovered_percent - target_percent

    lo = removed + 1e-6
    if f(lo) * f(upper_count) > 0:
        return None
    return float(brentq(f, lo, upper_count, xtol=1e-9))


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

    # -- Fig. 2 and Fig. 7 ------------------------------------------------------
    def _sign_changes(self, diff: np.ndarray, diff_at: Callable[[float], float]) -> list[float]:
        """Roots of ``diff_at`` (positive: the CVT is better) between grid brackets where
        ``diff`` (its values on the grid) changes sign, below the direct top speed while
        both robots move; each by Brent's method on ``diff_at`` itself, not read off the grid."""
        c = self.curves
        v = c.speeds_m_s
        ok = (c.direct["feasible"] & c.cvt["feasible"] & (v >= self.params.robot.standstill_speed_m_s)
              & (v <= c.top_speed_direct_m_s))
        d = np.where(ok, diff, np.nan)
        roots = []
        for i in range(v.size - 1):
            a, b = d[i], d[i + 1]
            if np.isfinite(a) and np.isfinite(b) and a * b < 0:
                roots.append(float(brentq(diff_at, v[i], v[i + 1], xtol=1e-10)))
        return roots

    @staticmethod
    def _first_loss(roots: list[float], diff_at: Callable[[float], float]) -> float | None:
        """The first root where the CVT's advantage turns into a deficit."""
        for r in roots:
            if diff_at(r * 0.999) > 0:
                return r
        return None

    @cached_property
    def crossovers_m_s(self) -> list[float]:
        """Speeds where the CVT powertrain efficiency crosses the direct drive's (Fig. 2)."""
        c = self.curves
        return self._sign_changes(c.cvt["powertrain_efficiency"] - c.direct["powertrain_efficiency"],
                                  self.efficiency_difference)

    @cached_property
    def crossover_m_s(self) -> float | None:
        """The first speed where the CVT's efficiency advantage turns into a deficit (Fig. 2)."""
        return self._first_loss(self.crossovers_m_s, self.efficiency_difference)

    def motor_power_W(self, cfg: Configuration, state: dict) -> np.ndarray:
        """Power into the motors, n V I (eq. 12; the battery power less accessories)."""
        return cfg.robot.motor_count * np.asarray(state["motor_input_power_W"], dtype=float)

    def motor_power_saving_W(self, speed_m_s: float) -> float:
        """Direct-drive minus CVT power into the motors at one speed (Fig. 7)."""
        return float(self.motor_power_W(self.direct, self._state(self.direct, speed_m_s))
                     - self.motor_power_W(self.cvt, self._state(self.cvt, speed_m_s)))

    @cached_property
    def power_crossovers_m_s(self) -> list[float]:
        """Speeds where the two robots need equal power into their motors (Fig. 7)."""
        c = self.curves
        return self._sign_changes(self.motor_power_W(self.direct, c.direct)
                                  - self.motor_power_W(self.cvt, c.cvt), self.motor_power_saving_W)

    @cached_property
    def power_crossover_m_s(self) -> float | None:
        """The first speed above which the CVT robot needs more power into its motors."""
        return self._first_loss(self.power_crossovers_m_s, self.motor_power_saving_W)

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

    # -- Section V: effective efficiency (eq. 27) -------------------------------
    @cached_property
    def eod_histogram(self):
        """The assumed Fig. 8 histogram (missions.EOD_PAPER_HISTOGRAM)."""
        import missions
        return missions.EOD_PAPER_HISTOGRAM

    @cached_property
    def eod_mission(self):
        import missions
        self.log("loading the built-in mission eod-paper")
        return missions.load_mission(EOD_MISSION)

    @cached_property
    def eod_measured(self) -> tuple[float, np.ndarray]:
        """(standstill percent, percent per bin) measured from the synthesised mission."""
        import missions
        return missions.measured_percents(self.eod_mission, self.eod_histogram.bin_edges_m_s)

    @cached_property
    def effective(self) -> dict[str, EF.EffectiveEfficiency]:
        """Eq. (27) for both robots of Fig. 2 with the assumed Fig. 8 histogram."""
        self.log("effective efficiency, eq. (27)")
        return {name: EF.from_percent_histogram(cfg, self.terrain, self.eod_histogram)
                for name, cfg in self.configs.items()}

    @cached_property
    def effective_cross_checks(self) -> dict[str, dict[str, float]]:
        """Eq. (27) with the histogram measured from the synthesised mission, and the time
        average of the efficiency along the mission itself (infinitely narrow bins)."""
        stand, moving = self.eod_measured
        edges = self.eod_histogram.bin_edges_m_s
        m = self.eod_mission
        return {name: {
            "measured_histogram": EF.effective_efficiency(cfg, self.terrain, edges, moving / 100.0,
                                                          stand / 100.0).effective_efficiency,
            "mission_time_average": EF.time_weighted_efficiency(cfg, self.terrain, m.time_s, m.speed_m_s),
        } for name, cfg in self.configs.items()}

    @property
    def effective_gain_percent(self) -> float:
        d, c = (self.effective[k].effective_efficiency for k in ("direct", "cvt"))
        return 100.0 * (c / d - 1.0) if d > 0 else math.nan

    # -- Fig. 5: constant mass ---------------------------------------------------
    def _power_at(self, cfg: Configuration, speed_m_s: float) -> float:
        s = self._state(cfg, speed_m_s)
        if not s["feasible"]:
            raise InfeasibleError(f"the {cfg.name} robot cannot drive {speed_m_s:g} m/s steadily on "
                                  f"{self.terrain.name} within its limits")
        return float(s["battery_power_W"])

    @cached_property
    def constant_mass_robots(self) -> dict[str, Configuration]:
        """The constant-mass CVT robot for each battery-removal rule."""
        return {rule: constant_mass_cvt(self.direct, self.params, batteries_removed(self.params, rule))
                for rule in REMOVAL_RULES}

    @cached_property
    def constant_mass_powers_W(self) -> dict[str, float]:
        """Battery power at the Fig. 5 speed: "direct" and each removal rule's CVT robot."""
        v = LOW_SPEED_REFERENCE_M_S
        out = {"direct": self._power_at(self.direct, v)}
        out.update({rule: self._power_at(cfg, v) for rule, cfg in self.constant_mass_robots.items()})
        return out

    def constant_mass(self, rule: str = REMOVAL_RULE, count: float | None = None) -> OffsetRecovery | None:
        """Fig. 5 for one removal rule and pack size (default: ``battery.count``)."""
        p = self.constant_mass_powers_W
        n = self.params.battery.count if count is None else count
        cfg = self.constant_mass_robots[rule]
        return offset_recovery(p["direct"], p[rule], self.params.battery, n,
                               batteries_removed(self.params, rule), rule,
                               cfg.mass_kg - self.direct.mass_kg)

    @cached_property
    def count_table(self) -> list[dict]:
        """The Fig. 5 share for each count of :data:`COUNT_TABLE` and each removal rule
        (robot masses held: the pack is part of ``robot.base_mass_kg``)."""
        rows = []
        for n in COUNT_TABLE:
            row = {"count": n}
            for rule in REMOVAL_RULES:
                r = self.constant_mass(rule, n)
                row[rule] = None if r is None else r.recovered_percent
            rows.append(row)
        return rows

    def count_for_paper_share(self, rule: str = REMOVAL_RULE) -> float | None:
        p = self.constant_mass_powers_W
        return count_for_recovery(p["direct"], p[rule], self.params.battery,
                                  batteries_removed(self.params, rule), FIG5_PAPER_PERCENT)

    # -- Figs. 6-7: added mass ---------------------------------------------------
    @cached_property
    def added_mass(self) -> "Study":
        """The same parameters with the CVT robot re-sized with its CVT mass (eqs. 17-26)."""
        self.log("added mass: re-sizing the CVT robot with its CVT mass (sizing.cvt_motor = resized)")
        return Study(self.params.with_values({"sizing.cvt_motor": "resized"}),
                     grid_points=self.grid_points, log=self.log)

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


def claims_outside_tolerance(doc: dict) -> list[dict]:
    """The claims of a ``reproduction.json`` document that ``reproduce --strict`` rejects:
    every claim whose status is not ``pass`` (outside its tolerance, or not computed)."""
    return [c for c in doc["claims"] if c["status"] != "pass"]


def strict_summary(claims: list[dict]) -> str:
    """One line naming each rejected claim with its paper value, computed value and tolerance."""
    def one(c):
        computed = "not computed" if c["computed"] is None else f"{c['computed']:.5g}"
        tol = (f"{100 * c['tolerance']:g} % relative" if c["tolerance_kind"] == "relative"
               else f"+-{c['tolerance']:g} {c['unit']}")
        return f"{c['id']} = {computed} (paper {c['paper']:g}, tolerance {tol})"
    n = len(claims)
    return (f"{n} claim{'s' if n != 1 else ''} outside {'their' if n != 1 else 'its'} tolerance: "
            + "; ".join(one(c) for c in claims))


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


def _histogram_text(h) -> str:
    e = h.bin_edges_m_s
    bins = ", ".join(f"{a:g}-{b:g} m/s {p:g} %" for a, b, p in zip(e, e[1:], h.percents))
    return f"standstill {h.standstill_percent:g} %, {bins}"


def _effective_assumption(study: Study, name: str) -> str:
    r = study.effective[name]
    other = study.effective["cvt" if name == "direct" else "direct"]
    checks = study.effective_cross_checks[name]
    undrivable = (f"; {100 * r.undrivable_share:.2f} % of the mission time is above this robot's "
                  "top speed and counts with efficiency 0" if r.undrivable_share > 0 else
                  "; every bin is below this robot's top speed")
    return (f"eq. (27) eta_o = sum_k eta_k T_k for the {'direct-drive' if name == 'direct' else 'CVT'} "
            f"robot of Fig. 2 on {study.terrain.name} (the other robot: "
            f"{other.effective_efficiency:.4f}); eta_k = mean of the Fig. 2 powertrain efficiency "
            f"over the speeds of bin k (midpoint rule, {EF.POINTS_PER_BIN} points per bin), 0 at "
            f"standstill as the paper assumes, 0 above the top speed{undrivable}. T_k from the "
            f"ASSUMED Fig. 8 histogram of the built-in mission {EOD_MISSION!r} "
            f"(missions.EOD_PAPER_HISTOGRAM; the paper gives no numbers): "
            f"{_histogram_text(study.eod_histogram)}. The missions package chose these shares "
            "(its note says so) for eq. (27) to give about 23 % and 29 % with these curves: the "
            "agreement with the paper is by construction, not a test of the model. Cross-checks: "
            "the histogram measured from the synthesised mission gives "
            f"{checks['measured_histogram']:.4f}, the time average of the efficiency along the "
            f"mission's own samples {checks['mission_time_average']:.4f}")


@claim("fig5.offset_recovered_percent", FIG5_PAPER_PERCENT, "%", 5.0, "absolute")
def _offset_recovered(study: Study):
    p = study.params
    try:
        r = study.constant_mass(REMOVAL_RULE)
    except InfeasibleError as e:
        return (math.nan, f"constant mass at {LOW_SPEED_REFERENCE_M_S} m/s: {e}")
    if r is None:
        return (math.nan, f"battery.count = {p.battery.count} is not more than the "
                          f"{batteries_removed(p, REMOVAL_RULE):.2f} batteries the CVT mass "
                          "replaces: the constant-mass CVT robot has no pack left")
    others = {rule: study.constant_mass(rule) for rule in REMOVAL_RULES if rule != REMOVAL_RULE}
    n36 = study.count_for_paper_share(REMOVAL_RULE)
    others_text = "; ".join(
        f"{REMOVAL_TEXT[rule]} ({o.removed_batteries:g} removed): "
        + ("no pack left" if o is None else f"{o.recovered_percent:.1f} %")
        for rule, o in others.items())
    h = 1 / 3600
    return (r.recovered_percent,
            f"constant mass at {LOW_SPEED_REFERENCE_M_S} m/s on {study.terrain.name}: the CVT robot "
            f"carries {p.robot.motor_count} x {p.cvt.mass_kg:g} kg of CVTs and, to keep the direct "
            f"robot's total mass ({study.direct.mass_kg:.2f} kg), {r.removed_batteries:.3f} of its "
            f"battery.count = {p.battery.count} batteries ({p.battery.unit_mass_kg:g} kg each) are "
            f"removed ({REMOVAL_TEXT[REMOVAL_RULE]}; the paper gives no count, {p.battery.count} is "
            "the preset's choice). Both packs discharge in the Peukert rate form dE/dt = P_R "
            "(P/P_R)^N with each pack's own rated power P_R = count V C / R "
            f"(direct {r.direct.rated_power_W:.1f} W, CVT {r.cvt.rated_power_W:.1f} W) at the steady "
            f"battery power (direct {r.direct.battery_power_W:.2f} W, CVT {r.cvt.battery_power_W:.2f} W, "
            "both sharing the direct robot's motor and gear); the CVT pack is empty after "
            f"{r.cvt.empty_time_s * h:.2f} h, the direct pack after {r.direct.empty_time_s * h:.2f} h. "
            "Recovered share = (state-of-charge energy the direct robot draws in the CVT pack's "
            "lifetime - the CVT pack's energy) / (nominal energy of the removed batteries) = "
            f"{r.recovered_J / 1e6:.3f} MJ / {r.offset_J / 1e6:.3f} MJ, i.e. the part of the initial "
            "gap between the packs closed when the CVT pack is empty. With electrical energy "
            f"(integral of P) instead: {r.recovered_electrical_percent:.1f} %. Other removal rules: "
            f"{others_text}. The share grows with the pack: "
            + (f"{FIG5_PAPER_PERCENT:g} % needs {n36:.2f} batteries" if n36 is not None else
               f"no count up to 1000 gives {FIG5_PAPER_PERCENT:g} %")
            + " (table in reproduction.md)",
            {"runs": {rule: (None if (o := study.constant_mass(rule)) is None else o.to_dict())
                      for rule in REMOVAL_RULES},
             "count_table": study.count_table,
             "count_for_paper_share": {rule: study.count_for_paper_share(rule) for rule in REMOVAL_RULES}})


@claim("sec5.effective_efficiency_direct", 0.23, "1", 0.03, "absolute")
def _effective_direct(study: Study):
    return (study.effective["direct"].effective_efficiency, _effective_assumption(study, "direct"),
            {**study.effective["direct"].to_dict(), "cross_checks": study.effective_cross_checks["direct"]})


@claim("sec5.effective_efficiency_cvt", 0.29, "1", 0.03, "absolute")
def _effective_cvt(study: Study):
    return (study.effective["cvt"].effective_efficiency, _effective_assumption(study, "cvt"),
            {**study.effective["cvt"].to_dict(), "cross_checks": study.effective_cross_checks["cvt"]})


@claim("sec5.effective_efficiency_gain_percent", 25.0, "%", 5.0, "absolute")
def _effective_gain(study: Study):
    d, c = (study.effective[k].effective_efficiency for k in ("direct", "cvt"))
    return (study.effective_gain_percent,
            f"relative improvement of the effective efficiency, eta_o,CVT / eta_o,direct - 1 = "
            f"{c:.4f} / {d:.4f} - 1 (the paper's 0.29 / 0.23 - 1 is 26 %, 'roughly 25 %'); same "
            f"assumed histogram as sec5.effective_efficiency_direct, so likewise by construction")


@claim("fig7.crossover_speed_m_s", 0.5, "m/s", 0.2, "absolute")
def _added_mass_crossover(study: Study):
    a = study.added_mass
    x = a.power_crossover_m_s
    d, c = a.direct, a.cvt
    setting = (f"added mass (sizing.cvt_motor = resized): the CVT robot is re-sized by eqs. (17)-(26) "
               f"with its {study.params.robot.motor_count} x {study.params.cvt.mass_kg:g} kg of CVTs: "
               f"{c.mass_kg:.2f} kg against {d.mass_kg:.2f} kg, P_req {c.sizing.required_power_W:.1f} W "
               f"against {d.sizing.required_power_W:.1f} W per motor, on {a.terrain.name}")
    if x is None:
        return (math.nan, f"{setting}; no speed below the direct top speed where the CVT robot "
                          "starts needing more power into its motors")
    return (x, f"{setting}; first speed where both need the same power into the motors (n V I, "
               "eq. 12; Fig. 7), CVT lower below; Brent's method between grid brackets; all "
               "crossings below the direct top speed: "
               + ", ".join(f"{r:.4f}" for r in a.power_crossovers_m_s)
               + " m/s; the powertrain efficiencies (Fig. 2 measure) of this pair cross at "
               + _fmt(a.crossover_m_s, 4, True) + " m/s",
            {"crossovers_m_s": a.power_crossovers_m_s, "efficiency_crossover_m_s": a.crossover_m_s,
             "mass_kg": {"direct": d.mass_kg, "cvt": c.mass_kg},
             "required_power_W": {"direct": d.sizing.required_power_W, "cvt": c.sizing.required_power_W},
             "top_speed_m_s": dict(zip(("direct", "cvt"), a.top_speeds_m_s))})


# ----------------------------------------------------------------------------- alternatives
def alternatives(params: Parameters) -> list[tuple[str, dict[str, object]]]:
    """The paper's open choices (docs/errata.md), each as ``(label, {"section.key": value})``."""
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


def histogram_summary(study: Study) -> dict:
    """The assumed Fig. 8 histogram and the one measured from the synthesised mission."""
    h = study.eod_histogram
    stand, moving = study.eod_measured
    return {"mission": EOD_MISSION, "bin_edges_m_s": list(h.bin_edges_m_s),
            "assumed": {"standstill_percent": h.standstill_percent, "percents": list(h.percents)},
            "measured": {"standstill_percent": float(stand), "percents": [float(x) for x in moving]},
            "note": h.note}


def _mission_sections(study: Study) -> list[str]:
    """Section V, Fig. 5 and Figs. 6-7 in reproduction.md."""
    h = study.eod_histogram
    stand, moving = study.eod_measured
    eff = study.effective
    L = ["", "## Effective efficiency, eq. (27), and the Fig. 8 histogram", "",
         f"T_k: the assumed histogram of the built-in mission `{EOD_MISSION}` "
         "(`missions.EOD_PAPER_HISTOGRAM`). The paper's Fig. 8 gives no numbers; the missions "
         "package chose these shares so that eq. (27) gives about 23 % and 29 %, so the two "
         "Section V claims agree by construction. eta_k: the mean of the Fig. 2 efficiency over "
         f"each bin ({EF.POINTS_PER_BIN}-point midpoint rule), 0 at standstill, 0 above a top speed.", "",
         "| speed bin (m/s) | assumed share (%) | measured in the mission (%) | eta_k direct | eta_k CVT |",
         "|---|---|---|---|---|",
         f"| standstill | {h.standstill_percent:g} | {stand:.2f} | 0 | 0 |"]
    for k, (bd, bc) in enumerate(zip(eff["direct"].bins, eff["cvt"].bins)):
        L.append(f"| {bd.lo_m_s:g}–{bd.hi_m_s:g} | {h.percents[k]:g} | {moving[k]:.2f} | "
                 f"{bd.mean_efficiency:.4f} | {bc.mean_efficiency:.4f} |")
    d, c = eff["direct"].effective_efficiency, eff["cvt"].effective_efficiency
    moving_share = 1.0 - h.standstill_percent / 100.0
    cx = study.effective_cross_checks
    L += [f"| **eta_o** |  |  | **{d:.4f}** | **{c:.4f}** |", "",
          f"Relative improvement {study.effective_gain_percent:.1f} % (paper: roughly 25 %). "
          f"Measured histogram of the synthesised mission: {cx['direct']['measured_histogram']:.4f} "
          f"and {cx['cvt']['measured_histogram']:.4f}; time average along the mission's samples: "
          f"{cx['direct']['mission_time_average']:.4f} and {cx['cvt']['mission_time_average']:.4f}. "
          "How much the standstill share matters: over moving time only (the same shares "
          f"renormalised) eq. (27) would give {d / moving_share:.4f} and {c / moving_share:.4f}."]

    L += _other_missions_section(study)
    L += ["", "## Constant mass (Fig. 5)", ""]
    try:
        L += _constant_mass_section(study)
    except InfeasibleError as e:
        L.append(f"Not computed: {e}.")
    L += _added_mass_section(study)
    return L


#: Built-in missions whose speed profiles were not chosen with the paper's numbers in mind.
INDEPENDENT_MISSIONS = ("site-inspection", "patrol", "constant-0.16")


def _other_missions_section(study: Study) -> list[str]:
    """Eq. (27) on missions not tuned to Section V: how much the answer depends on the mission."""
    from missions import load_mission
    L = ["", "Because the eod-paper histogram was chosen with Section V in mind, here is eq. (27) "
         "(its narrow-bin limit: the time average of the Fig. 2 efficiency along the mission's own "
         f"speeds, on {study.terrain.name}) for built-in missions whose profiles were not:", "",
         "| mission | standstill (%) | mean moving speed (m/s) | eta_o direct | eta_o CVT | CVT gain (%) |",
         "|---|---|---|---|---|---|"]
    for name in INDEPENDENT_MISSIONS:
        m = load_mission(name)
        d = EF.time_weighted_efficiency(study.direct, study.terrain, m.time_s, m.speed_m_s)
        c = EF.time_weighted_efficiency(study.cvt, study.terrain, m.time_s, m.speed_m_s)
        moving = m.speed_m_s > 0
        L.append(f"| {name} | {100 * m.standstill_share:.1f} | {float(np.mean(m.speed_m_s[moving])):.2f} | "
                 f"{d:.4f} | {c:.4f} | {100 * (c / d - 1):+.1f} |")
    return L


def _constant_mass_section(study: Study) -> list[str]:
    p = study.params
    L = [
        f"Both robots drive {LOW_SPEED_REFERENCE_M_S} m/s on {study.terrain.name} until each pack "
        "is empty (Peukert rate form, each pack's own rated power count V C / R). The CVT robot "
        f"carries {p.robot.motor_count} x {p.cvt.mass_kg:g} kg of CVTs and gives up that mass of "
        f"{p.battery.unit_mass_kg:g} kg batteries. Recovered share = (state-of-charge energy the "
        "direct robot draws while the CVT pack lasts - the CVT pack's energy) / (nominal energy "
        "of the removed batteries): the part of the initial gap between the packs that is closed "
        "when the CVT pack is empty (above 100 %: the CVT robot outlasts the direct one). The "
        f"claim uses the rule `{REMOVAL_RULE}` and the preset's battery.count = {p.battery.count} "
        "(the paper gives no count).", "",
        "| removal rule | batteries removed | CVT robot mass − direct (kg) | P direct (W) | "
        "P CVT (W) | CVT pack empty (h) | direct pack empty (h) | recovered (%) | "
        "electrical-energy reading (%) | count for 36 % |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for rule in REMOVAL_RULES:
        r = study.constant_mass(rule)
        n36 = study.count_for_paper_share(rule)
        mark = " *" if rule == REMOVAL_RULE else ""
        if r is None:
            L.append(f"| {REMOVAL_TEXT[rule]}{mark} | {batteries_removed(p, rule):.3f} | no pack left |"
                     "  |  |  |  |  |  |  |")
            continue
        L.append(f"| {REMOVAL_TEXT[rule]}{mark} | {r.removed_batteries:.3f} | {r.mass_difference_kg:+.2f} | "
                 f"{r.direct.battery_power_W:.2f} | {r.cvt.battery_power_W:.2f} | "
                 f"{r.cvt.empty_time_s / 3600:.2f} | {r.direct.empty_time_s / 3600:.2f} | "
                 f"{r.recovered_percent:.1f} | {r.recovered_electrical_percent:.1f} | {_fmt(n36, 2, True)} |")
    L += ["", "### The recovered share against the battery count", "",
          "The robot masses are held (the pack is part of `robot.base_mass_kg`), so only the "
          "pack sizes change: a bigger pack runs longer and saves for longer. "
          "'—': the CVT robot would have no battery left.", "",
          "| battery.count | " + " | ".join(f"{rule} (%)" for rule in REMOVAL_RULES) + " |",
          "|---" * (1 + len(REMOVAL_RULES)) + "|"]
    for row in study.count_table:
        mark = " *" if row["count"] == p.battery.count else ""
        L.append(f"| {row['count']}{mark} | " + " | ".join(_fmt(row[rule], 1, True) for rule in REMOVAL_RULES)
                 + " |")
    parts = []
    for rule in REMOVAL_RULES:
        n36 = study.count_for_paper_share(rule)
        parts.append(f"`{rule}`: " + (f"{n36:.2f} batteries (between {math.floor(n36)} and "
                                      f"{math.ceil(n36)})" if n36 is not None else "none up to 1000"))
    L += ["", f"The count that gives the paper's {FIG5_PAPER_PERCENT:g} %: " + "; ".join(parts)
          + ". The preset is not changed to match."]

    return L


def _added_mass_section(study: Study) -> list[str]:
    a = study.added_mass
    L = ["", "## Added mass (Figs. 6-7)", "",
          "The CVT robot re-sized by eqs. (17)-(26) with its CVT mass (`sizing.cvt_motor = "
          "\"resized\"`); the direct robot as above.", "",
          "| robot | mass (kg) | P_req (W per motor) | K (N m/A) | Ra (ohm) | GR_F | top speed (m/s) |",
          "|---|---|---|---|---|---|---|"]
    for name, cfg, vt in (("direct", a.direct, a.top_speeds_m_s[0]), ("CVT", a.cvt, a.top_speeds_m_s[1])):
        L.append(f"| {name} | {cfg.mass_kg:.2f} | {cfg.sizing.required_power_W:.1f} | "
                 f"{cfg.motor.motor_constant_Nm_per_A:.5f} | {cfg.motor.armature_resistance_ohm:.5f} | "
                 f"{cfg.fixed_gear_ratio:.3f} | {vt:.3f} |")
    L += ["", f"Power into the motors: equal at {_fmt(a.power_crossover_m_s, 3, True)} m/s, the CVT "
              f"robot needing less below and more above (paper: 0.5 m/s); the powertrain "
              f"efficiencies of this pair cross at {_fmt(a.crossover_m_s, 3, True)} m/s."]
    return L


def markdown_report(study: Study, claims: list[Claim], rows: list[dict], gain_fix: dict,
                    figures: list[str], params_toml: str) -> str:
    vd, vc = study.top_speeds_m_s
    n_pass = sum(c.status == "pass" for c in claims)
    n_fail = sum(c.status == "fail" for c in claims)
    n_pend = sum(c.status == "pending" for c in claims)
    L = ["# Reproduction of Pentzer & Brennan", "",
         f"Parameter preset `{study.params.preset}`; {study.settings_text()}. "
         f"Figures 2-7 on {study.terrain.name}. "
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
          "Each row changes one of the paper's open choices (cvtplan's docs/errata.md) from the settings above "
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

    L += _mission_sections(study)
    L += ["", "## Figures", ""]
    L += [f"- `{f}`" for f in figures]
    L += ["", "## Parameters used", "", "```toml", params_toml.rstrip(), "```", ""]
    return "\n".join(L)

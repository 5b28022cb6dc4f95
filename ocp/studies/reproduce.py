"""The paper's results recomputed, claim by claim: Table III and Figs. 1-4 (quasi-static),
Fig. 5 (constant mass), Figs. 6-7 (added mass), Fig. 8 and Section V (eq. 27).

A :class:`Study` ties one parameter set to its two resolved robots and computes, once and
on demand, everything the claims and the figures read: top speeds, the curves on a fine
speed grid, the Fig. 2 crossover, the Fig. 4 ratio bands, the effective efficiencies, the
constant-mass discharge and (as a second study, ``Study.added_mass``) the re-sized CVT robot.

The claims that read a study, with their tolerances, are :mod:`cvtplan.ocp.studies.claims`; the
figures, the JSON document and the markdown report are :mod:`cvtplan.ocp.studies.reproduction_report`.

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
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import brentq

from cvtplan.messages.errors import ConvergenceError, InfeasibleError, InputError
from cvtplan.models import battery as BAT
from cvtplan.models.design import Configuration, resolve
from cvtplan.models.terrain import TERRAINS, Terrain, terrain_by_name
from cvtplan.ocp.studies import effective as EF
from cvtplan.ocp.verification import quasi_static as Q
from cvtplan.parameters.params import EFFICIENCY_POINTS, POWER_BASES, BatteryParams, Parameters

if TYPE_CHECKING:
    from cvtplan.missions.mission import Mission
    from cvtplan.missions.synth import SpeedHistogram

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

    def remaining_J(self, time_s: float | np.ndarray) -> float | np.ndarray:
        return np.fmax(self.nominal_energy_J - self.soc_rate_W * np.asarray(time_s, dtype=float), 0.0)


def discharge(power_W: float, battery: BatteryParams, count: float) -> Discharge:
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


def offset_recovery(p_direct_W: float, p_cvt_W: float, battery: BatteryParams, count: float, removed: float,
                    rule: str = REMOVAL_RULE, mass_difference_kg: float = 0.0) -> OffsetRecovery | None:
    """:class:`OffsetRecovery` for a pack of ``count``; None if the CVT robot would have
    no battery left (``count <= removed``: the paper's "impossible on small robots")."""
    if count - removed <= 0:
        return None
    return OffsetRecovery(rule, removed, mass_difference_kg, discharge(p_direct_W, battery, count),
                          discharge(p_cvt_W, battery, count - removed))


def count_for_recovery(p_direct_W: float, p_cvt_W: float, battery: BatteryParams, removed: float,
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
    def eod_histogram(self) -> SpeedHistogram:
        """The assumed Fig. 8 histogram (missions.EOD_PAPER_HISTOGRAM)."""
        from cvtplan import missions
        return missions.EOD_PAPER_HISTOGRAM

    @cached_property
    def eod_mission(self) -> Mission:
        from cvtplan import missions
        self.log("loading the built-in mission eod-paper")
        return missions.load_mission(EOD_MISSION)

    @cached_property
    def eod_measured(self) -> tuple[float, np.ndarray]:
        """(standstill percent, percent per bin) measured from the synthesised mission."""
        from cvtplan import missions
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
    def added_mass(self) -> Study:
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

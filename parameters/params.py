"""Parameter sets: frozen, validated dataclasses and the TOML schema (docs/parameters.md).

Each section of the TOML file is one dataclass; every key may be left out and then takes
the preset's value.  A ``[motor]`` section that gives the four motor constants overrides
the sizing loop (eqs. 17-26); ``[fixed_gear] ratio`` overrides eqs. (22)-(23).

Every choice the paper leaves open is a named setting (docs/errata.md, "Open choices"):
  robot.design_speed_m_s       2.5 (text) or 2.6 (Table II);            preset 2.5
  robot.design_terrain         the terrain P_req is computed on;       preset asphalt
  sizing.power_basis           what P_req sizes: "motor_output" (one motor's output
                               power through the fixed gear), "track_per_motor",
                               "track_total";                          preset motor_output
  sizing.efficiency_point      how omega_eff,max is read: "max_voltage" (full-voltage
                               curve) or "required_power" (at P_req);  preset max_voltage
  motor.max_voltage_V          V_max of eq. (21);                       preset 28.8 (battery)
  battery.count                batteries in the pack;                  preset 8
  robot.low_speed_floor_m_s    below it the resisting force of eqs. (1)-(2) is held
                               constant (see models.terrain);           preset 0.05
  robot.standstill_speed_m_s   below it the robot stands still with its motors off and
                               draws only accessory power;              preset 0.001
  sizing.cvt_motor             the CVT robot keeps the direct-drive motor ("shared", the
                               paper's Figs. 2-4) or is re-sized with its CVT mass
                               ("resized", the added-mass scenario, Figs. 6-7); preset shared

Terrains of the user's own: ``[terrain.NAME]`` tables (NAME of lower-case letters, digits and
``_``) give ``k_m_s2``, ``b_m2_s3`` (eq. 1) and optionally ``turning_m2_s2`` (the skid-steer
turning coefficient, models.terrain); a table for a Table I name overrides that terrain, and
may leave out what it does not change.  They are :attr:`Parameters.terrains`, and
:meth:`Parameters.terrain` resolves a name (the file's table first, then Table I).
``robot.turning`` (default false, so that every paper number stays as it is) switches the
turning model on; ``robot.track_width_m`` is the distance between the left and right tracks.
Every terrain constant is a numeric key ``terrain.NAME.KEY`` of :meth:`Parameters.with_values`.
Checks across sections (``robot.design_terrain`` names a known terrain; with turning on, each
``[terrain.NAME]`` gives ``turning_m2_s2``) run in :func:`from_dict` and
:meth:`Parameters.with_values` (:meth:`Parameters.validated`), not in ``Parameters`` itself, so
that each section stays validated on its own (sweeps rely on it); the resolver checks again
where a terrain is used.

Accepted ranges (:data:`RANGES`, :data:`INT_RANGES`): generous physical bounds, so that a
typo is an error naming the key rather than an overflow deep in the sizing loop, and so that
every equation stays finite.  Gear ratios (``fixed_gear.ratio``, ``cvt.ratio_min/max``) are
held to 1e-4..1e4, inside the range exp(+-15.5) where eq. (5) keeps a positive efficiency.
Masses are at most 1e5 kg (base), 1e4 kg (a CVT, a battery); the wheel radius 1 mm..10 m;
speeds (design speed, low-speed floor) at most 100 m/s; voltages 0.01..1e4 V; the accessory
load at most 1 MW; motor counts 1..1000, battery counts 1..100000; the Peukert exponent
1..2.  Infinity is accepted only where it means "no limit" (``motor.max_current_A``,
``cvt.max_ratio_rate_per_s``).
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

from cvtplan.messages.errors import InputError, suggest
from cvtplan.models.terrain import TERRAIN_ALIASES, TERRAINS, TURNING_LAWS, Terrain

if TYPE_CHECKING:
    from cvtplan.models.transmission import EfficiencyTable


def _check(cond: bool, key: str, value, allowed: str) -> None:
    if not cond:
        raise InputError(f"{key} = {value!r}: must be {allowed}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _positive(obj, section, *names):
    for n in names:
        v = getattr(obj, n)
        _check(_is_number(v) and v > 0 and math.isfinite(v), f"{section}.{n}", v, "a finite number > 0")


@dataclass(frozen=True)
class Range:
    """An accepted range of one parameter: ``low`` (open or closed) to ``high`` (closed).

    ``unlimited``: ``inf`` is also accepted and means "no limit".
    """

    low: float
    high: float
    unit: str
    low_closed: bool = False
    why: str = ""
    unlimited: bool = False

    def allows(self, v: object) -> bool:
        if not _is_number(v) or math.isnan(v):
            return False
        if self.unlimited and v == math.inf:
            return True
        return math.isfinite(v) and (v >= self.low if self.low_closed else v > self.low) and v <= self.high

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        text = (f"a finite number {'>=' if self.low_closed else '>'} {self.low:g} and "
                f"<= {self.high:g}{unit}")
        if self.unlimited:
            text += " (inf for no limit)"
        return text + (f" ({self.why})" if self.why else "")


#: Gear ratios (fixed or CVT bounds): eq. (5) gives eta = 0.93 - 0.06 |ln GR|, which is
#: positive only for exp(-15.5) < GR < exp(15.5) (1.9e-7 to 5.4e6).  The range accepted is
#: tighter and physical: 1e-4 to 1e4 (no gear train reduces more than 10000:1), where
#: eq. (5) stays >= 0.377.  The sizing loop holds its computed GR_F to the same range.
GEAR_RATIO_RANGE = Range(1e-4, 1e4, "", low_closed=True,
                         why="eq. (5) efficiency 0.93 - 0.06 |ln GR| stays >= 0.377 there; it "
                             "reaches 0 at exp(+-15.5)")

#: The lowest CVT efficiency accepted (``cvt.efficiency`` and a table's values): a CVT that
#: passes on less than 1 % of its power leaves the robot unable to move (the motor would need
#: a hundred times its torque), and values like 1e-300 overflow the motor equations.  The
#: break-even search of the CVT efficiency starts here too (ocp.studies.break_even).
MIN_CVT_EFFICIENCY = 0.01

#: Accepted ranges, by "section.key".  Generous physical bounds, not design advice: they
#: turn a typo (1e300 kg, a 1e9:1 gear) into a clear error before any arithmetic, and they
#: keep every equation finite (no overflow, no complex powers of negative numbers).
RANGES: dict[str, Range] = {
    "robot.base_mass_kg": Range(0.0, 1e5, "kg", why="100 t; no ground robot is heavier"),
    "robot.wheel_radius_m": Range(1e-3, 10.0, "m", low_closed=True),
    "robot.design_speed_m_s": Range(0.0, 100.0, "m/s", why="no ground robot drives faster"),
    "robot.accessory_power_W": Range(0.0, 1e6, "W", low_closed=True),
    "robot.low_speed_floor_m_s": Range(1e-4, 100.0, "m/s", low_closed=True),
    "robot.standstill_speed_m_s": Range(0.0, 100.0, "m/s", low_closed=True),
    "robot.track_width_m": Range(0.01, 20.0, "m", low_closed=True),
    "robot.wheelbase_m": Range(0.01, 20.0, "m", low_closed=True),
    "robot.turning_slip_scale": Range(1e-4, 10.0, "", low_closed=True,
                                      why="tan of a slip angle, 0.006 to 84 degrees"),
    "robot.turning_kinetic_ratio": Range(0.01, 1.0, "", low_closed=True,
                                         why="the sliding friction as a fraction of the static one"),
    "robot.turning_decay_speed_m_s": Range(1e-3, 100.0, "m/s", low_closed=True),
    "motor.motor_constant_Nm_per_A": Range(1e-4, 100.0, "N m/A", low_closed=True),
    "motor.no_load_current_A": Range(1e-6, 1e4, "A", low_closed=True),
    "motor.armature_resistance_ohm": Range(1e-6, 1e4, "ohm", low_closed=True),
    "motor.no_load_speed_rad_s": Range(1.0, 1e6, "rad/s", low_closed=True),
    "motor.max_voltage_V": Range(0.01, 1e4, "V", low_closed=True),
    "motor.max_current_A": Range(1e-3, 1e6, "A", low_closed=True, unlimited=True),
    "motor.rotor_inertia_kg_m2": Range(0.0, 100.0, "kg m^2", low_closed=True),
    "fixed_gear.ratio": GEAR_RATIO_RANGE,
    "cvt.ratio_min": GEAR_RATIO_RANGE,
    "cvt.ratio_max": GEAR_RATIO_RANGE,
    "cvt.mass_kg": Range(0.0, 1e4, "kg", low_closed=True),
    "cvt.efficiency": Range(MIN_CVT_EFFICIENCY, 1.0, "", low_closed=True,
                            why="a fraction of the power passed on; below 1 % no motor moves the robot "
                                "and the arithmetic overflows"),
    "cvt.max_ratio_rate_per_s": Range(1e-6, 1e6, "1/s", low_closed=True, unlimited=True),
    "battery.voltage_V": Range(0.01, 1e4, "V", low_closed=True),
    "battery.capacity_Ah": Range(1e-3, 1e5, "Ah", low_closed=True),
    "battery.rating_time_h": Range(0.01, 1e5, "h", low_closed=True),
    "battery.peukert_exponent": Range(1.0, 2.0, "", low_closed=True,
                                      why="measured exponents are 1.0-1.6"),
    "battery.unit_mass_kg": Range(0.0, 1e4, "kg"),
}

#: Accepted ranges of the keys of a ``[terrain.NAME]`` table (``terrain.NAME.KEY``): finite and
#: generous (Table I's k are 0.8-1.5 m/s^2, its b 0.01-0.66 m^2/s^3).
TERRAIN_RANGES: dict[str, Range] = {
    "k_m_s2": Range(0.0, 100.0, "m/s^2", low_closed=True),
    "b_m2_s3": Range(0.0, 100.0, "m^2/s^3", low_closed=True),
    "turning_m2_s2": Range(0.0, 100.0, "m^2/s^2", low_closed=True),
    "slip_scale": Range(1e-4, 10.0, "", low_closed=True),
}

#: Terrain keys that may be left out (None: not given; ``slip_scale`` then the robot's).
OPTIONAL_TERRAIN_KEYS = ("turning_m2_s2", "slip_scale")

#: The keys of a ``[terrain.NAME]`` table, in file order; the first two are required for a
#: terrain that is not in Table I.
TERRAIN_KEYS = tuple(TERRAIN_RANGES)

#: What a terrain name may be made of (``[terrain.NAME]``, ``robot.design_terrain``).
TERRAIN_NAME = re.compile(r"[a-z0-9_]{1,64}")
TERRAIN_NAME_RULE = "a terrain name: 1 to 64 lower-case letters, digits and _"

#: Accepted integer ranges (inclusive), by "section.key".
INT_RANGES: dict[str, tuple[int, int]] = {
    "robot.motor_count": (1, 1000),
    "battery.count": (1, 100_000),
    "sizing.max_iterations": (1, 100_000),
}


def _ranged(obj, section, *names):
    for n in names:
        key = f"{section}.{n}"
        v = getattr(obj, n)
        _check(RANGES[key].allows(v), key, v, RANGES[key].describe())


def _integer(obj, section, name):
    key = f"{section}.{name}"
    lo, hi = INT_RANGES[key]
    v = getattr(obj, name)
    if isinstance(v, int) and not isinstance(v, bool) and not lo <= v <= hi and abs(v) >= 10 ** 15:
        raise InputError(f"{key} = {'-' if v < 0 else ''}{_digits(v)}: must be an integer >= {lo} and <= {hi}")
    _check(isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi, key, v,
           f"an integer >= {lo} and <= {hi}")


def _digits(v: int) -> str:
    """A huge integer for a message: its size, not its hundreds of digits."""
    return f"(an integer of {len(str(abs(v)))} digits)"


def range_problem(key: str, value: object) -> str | None:
    """None when ``value`` is in the accepted range of parameter ``key``, else what is allowed.

    Used by the sizing loop to hold what it computes to the ranges a given value must meet.
    """
    rng = RANGES[key]
    return None if rng.allows(value) else rng.describe()


@dataclass(frozen=True)
class RobotParams:
    """Table II robot: masses, wheel, design point, accessory load, low-speed treatment."""

    base_mass_kg: float = 100.0
    wheel_radius_m: float = 0.1
    motor_count: int = 2
    design_speed_m_s: float = 2.5
    design_terrain: str = "asphalt"
    accessory_power_W: float = 0.0
    low_speed_floor_m_s: float = 0.05
    standstill_speed_m_s: float = 0.001
    regenerative_braking: bool = False
    #: The skid-steer turning model (models.terrain) on or off; off by default, so that every
    #: number of the paper stays as it is.
    turning: bool = False
    #: Distance between the left and right tracks (wheels), W.  Assumed 0.5 m for the paper's
    #: robot: the paper gives none; 0.5 m is the width class of a 100 kg tracked robot.
    track_width_m: float = 0.5
    #: The turning law (models.terrain.TURNING_LAWS): "coulomb", the moment m c_t sign(omega), or
    #: "slip", each wheel's lateral force saturating in its slip angle (Wong & Chiang 2001;
    #: Kozlowski & Pazderski 2004).
    turning_law: str = "coulomb"
    #: The slip law's L: the distance between the front and rear wheels (for tracks, their contact
    #: length).  Assumed 0.5 m for the paper's robot, like its track width.
    wheelbase_m: float = 0.5
    #: The slip law's s_0: the slip tan(alpha) at which a wheel's lateral force reaches tanh(1) =
    #: 76 % of the lateral friction.  Assumed 0.1 (about 6 degrees).
    turning_slip_scale: float = 0.1
    #: The slip law's falling friction (models.terrain, "Falling friction"): the lateral friction
    #: at fast sideways sliding as a fraction r_k of the static one.  1 (the default): no fall.
    turning_kinetic_ratio: float = 1.0
    #: The sliding speed v_d (m/s) over which the lateral friction falls from static to r_k of it
    #: (exp(-(v_y / v_d)^2)).  Used only when turning_kinetic_ratio < 1.
    turning_decay_speed_m_s: float = 0.1
    #: Turning: each side's rolling resistance (eqs. 1-2, half the mass) at its own ground speed
    #: (models.powertrain.side_traction_forces_N) instead of the body's at V.  Off by default.
    side_rolling_resistance: bool = False

    def __post_init__(self):
        if isinstance(self.design_terrain, str):  # terrain names are case-insensitive
            object.__setattr__(self, "design_terrain", self.design_terrain.strip().lower())
        _ranged(self, "robot", "base_mass_kg", "wheel_radius_m", "design_speed_m_s",
                "low_speed_floor_m_s", "accessory_power_W", "standstill_speed_m_s", "track_width_m",
                "wheelbase_m", "turning_slip_scale", "turning_kinetic_ratio", "turning_decay_speed_m_s")
        _check(self.turning_law in TURNING_LAWS, "robot.turning_law", self.turning_law,
               "one of " + ", ".join(f'"{x}"' for x in TURNING_LAWS) + suggest(str(self.turning_law), TURNING_LAWS))
        _integer(self, "robot", "motor_count")
        # whether the name is known needs the file's [terrain.NAME] tables: Parameters.validated
        _check(isinstance(self.design_terrain, str) and TERRAIN_NAME.fullmatch(self.design_terrain) is not None,
               "robot.design_terrain", self.design_terrain,
               "one of " + ", ".join(TERRAINS) + " (Table I) or a [terrain.NAME] of the parameter file"
               + suggest(str(self.design_terrain), TERRAINS))
        _check(self.standstill_speed_m_s < self.low_speed_floor_m_s, "robot.standstill_speed_m_s",
               self.standstill_speed_m_s, "below robot.low_speed_floor_m_s")
        _check(isinstance(self.regenerative_braking, bool), "robot.regenerative_braking",
               self.regenerative_braking, "true or false")
        _check(isinstance(self.turning, bool), "robot.turning", self.turning, "true or false")
        _check(isinstance(self.side_rolling_resistance, bool), "robot.side_rolling_resistance",
               self.side_rolling_resistance, "true or false")
        _check(not self.turning or self.motor_count % 2 == 0, "robot.motor_count", self.motor_count,
               "even when robot.turning = true (skid steering drives each side with motor_count / 2 motors)")


@dataclass(frozen=True)
class MotorParams:
    """A DC motor (eqs. 9-13): the four constants of Table III plus its limits."""

    motor_constant_Nm_per_A: float
    no_load_current_A: float
    armature_resistance_ohm: float
    no_load_speed_rad_s: float
    max_voltage_V: float = 28.8
    max_current_A: float = math.inf
    rotor_inertia_kg_m2: float = 0.0

    def __post_init__(self):
        _ranged(self, "motor", "motor_constant_Nm_per_A", "no_load_current_A",
                "armature_resistance_ohm", "no_load_speed_rad_s", "max_voltage_V",
                "max_current_A", "rotor_inertia_kg_m2")

    @property
    def shunt_resistance_ohm(self) -> float:
        """Eq. (10): R_h = K omega_0 / I_0."""
        return self.motor_constant_Nm_per_A * self.no_load_speed_rad_s / self.no_load_current_A


MOTOR_CONSTANT_KEYS = ("motor_constant_Nm_per_A", "no_load_current_A", "armature_resistance_ohm",
                       "no_load_speed_rad_s")


@dataclass(frozen=True)
class MotorSection:
    """The ``[motor]`` section: the four constants (all given, or none: then sized) and limits."""

    motor_constant_Nm_per_A: float | None = None
    no_load_current_A: float | None = None
    armature_resistance_ohm: float | None = None
    no_load_speed_rad_s: float | None = None
    max_voltage_V: float = 28.8
    max_current_A: float = math.inf
    rotor_inertia_kg_m2: float = 0.0

    def __post_init__(self):
        given = [k for k in MOTOR_CONSTANT_KEYS if getattr(self, k) is not None]
        if given and len(given) != len(MOTOR_CONSTANT_KEYS):
            missing = [k for k in MOTOR_CONSTANT_KEYS if k not in given]
            raise InputError(
                f"motor: {', '.join(given)} given without {', '.join(missing)}: give all four "
                "motor constants, or none to have the sizing loop (eqs. 17-26) choose them")
        if given:
            self.as_motor()  # validates
        else:
            MotorParams(1.0, 1.0, 1.0, 1.0, self.max_voltage_V, self.max_current_A,
                        self.rotor_inertia_kg_m2)

    @property
    def is_given(self) -> bool:
        return self.motor_constant_Nm_per_A is not None

    def as_motor(self) -> MotorParams:
        return MotorParams(self.motor_constant_Nm_per_A, self.no_load_current_A,
                           self.armature_resistance_ohm, self.no_load_speed_rad_s,
                           self.max_voltage_V, self.max_current_A, self.rotor_inertia_kg_m2)


@dataclass(frozen=True)
class FixedGearParams:
    """The fixed reduction; ``ratio = None`` lets eqs. (22)-(23) choose it."""

    ratio: float | None = None

    def __post_init__(self):
        if self.ratio is not None:
            _ranged(self, "fixed_gear", "ratio")


#: Efficiency used by ``cvt.efficiency_model = "constant"`` unless given: a belt or
#: toroidal CVT passes on about 90 % of its input power.
DEFAULT_CVT_EFFICIENCY = 0.9


@dataclass(frozen=True)
class CvtParams:
    """The CVT (Table II): ratio range, mass per CVT (one per motor), ratio-rate limit, and
    its own efficiency (``efficiency_model``, see models.transmission.cvt_efficiency).

    ``efficiency_table`` is a CSV file path; :func:`from_dict` resolves a relative path
    against the folder of the parameter file naming it, so the stored path is absolute.
    """

    ratio_min: float = 0.57
    ratio_max: float = 2.0
    mass_kg: float = 3.8
    max_ratio_rate_per_s: float = math.inf
    efficiency_model: str = "paper"
    efficiency: float = DEFAULT_CVT_EFFICIENCY
    efficiency_table: str | None = None

    def __post_init__(self):
        from cvtplan.models.transmission import EFFICIENCY_MODELS

        _ranged(self, "cvt", "ratio_min", "ratio_max", "mass_kg", "max_ratio_rate_per_s", "efficiency")
        _check(self.ratio_min < self.ratio_max, "cvt.ratio_min", self.ratio_min,
               f"below cvt.ratio_max = {self.ratio_max}")
        _check(self.efficiency_model in EFFICIENCY_MODELS, "cvt.efficiency_model", self.efficiency_model,
               "one of " + ", ".join(repr(a) for a in EFFICIENCY_MODELS)
               + suggest(str(self.efficiency_model), EFFICIENCY_MODELS))
        _check(self.efficiency_table is None or isinstance(self.efficiency_table, str),
               "cvt.efficiency_table", self.efficiency_table, "a CSV file path")
        if self.efficiency_model == "table":
            _check(self.efficiency_table is not None, "cvt.efficiency_table", self.efficiency_table,
                   'a CSV file path (columns ratio,efficiency) when cvt.efficiency_model = "table"')
            # read and validated now (errors name file:line:column), kept with the parameters:
            # the physics evaluates it and never opens the file
            object.__setattr__(self, "_table", self._read_table())

    def _read_table(self) -> EfficiencyTable:
        from cvtplan.parameters.tables import efficiency_table

        return efficiency_table(self.efficiency_table, self.ratio_min, self.ratio_max, MIN_CVT_EFFICIENCY)

    @property
    def table(self) -> EfficiencyTable | None:
        """The efficiency table (models.transmission.EfficiencyTable): read when the parameters
        were made if ``efficiency_model = "table"``; otherwise read here, once per file."""
        if self.efficiency_table is None:
            return None
        table = self.__dict__.get("_table")
        return table if table is not None else self._read_table()


@dataclass(frozen=True)
class BatteryParams:
    """One battery type (Table II; BB-2590-like) and how many make the pack."""

    voltage_V: float = 28.8
    capacity_Ah: float = 7.2
    rating_time_h: float = 20.0
    peukert_exponent: float = 1.1
    count: int = 8
    unit_mass_kg: float = 1.4

    def __post_init__(self):
        _ranged(self, "battery", "voltage_V", "capacity_Ah", "rating_time_h", "peukert_exponent",
                "unit_mass_kg")
        _integer(self, "battery", "count")

    @property
    def rated_power_W(self) -> float:
        """Pack rated power P_R = count V C / R (see models.battery)."""
        return self.count * self.voltage_V * self.capacity_Ah / self.rating_time_h

    @property
    def nominal_energy_J(self) -> float:
        return self.count * self.voltage_V * self.capacity_Ah * 3600.0


POWER_BASES = ("motor_output", "track_per_motor", "track_total")
EFFICIENCY_POINTS = ("max_voltage", "required_power")
CVT_MOTORS = ("shared", "resized")


@dataclass(frozen=True)
class SizingParams:
    """How the sizing loop reads the paper's open choices (module docstring)."""

    power_basis: str = "motor_output"
    efficiency_point: str = "max_voltage"
    cvt_motor: str = "shared"
    max_iterations: int = 50
    tolerance_kg: float = 1e-9

    def __post_init__(self):
        for key, allowed in (("power_basis", POWER_BASES), ("efficiency_point", EFFICIENCY_POINTS),
                             ("cvt_motor", CVT_MOTORS)):
            v = getattr(self, key)
            _check(v in allowed, f"sizing.{key}", v,
                   "one of " + ", ".join(repr(a) for a in allowed) + suggest(str(v), allowed))
        _integer(self, "sizing", "max_iterations")
        _positive(self, "sizing", "tolerance_kg")


def _terrain_dict(t: Terrain) -> dict:
    """One terrain as a ``[terrain.NAME]`` table (a turning coefficient not given left out)."""
    out = {"k_m_s2": t.k_m_s2, "b_m2_s3": t.b_m2_s3}
    for key in OPTIONAL_TERRAIN_KEYS:
        if getattr(t, key) is not None:
            out[key] = getattr(t, key)
    return out


def _check_terrain_name(name: object, where: str, key: str | None = None) -> str:
    """``name`` if it is a valid terrain name, else an InputError naming the table (or key)."""
    if not isinstance(name, str) or TERRAIN_NAME.fullmatch(name) is None:
        shown = f"[terrain.{name}]" if key is None else f"terrain.{name}.{key}"
        raise InputError(f"{where}{shown}: {name!r} is not {TERRAIN_NAME_RULE}")
    return name


def _terrain_value(name: str, key: str, value: object, where: str) -> float | None:
    """A terrain constant as a float, checked against :data:`TERRAIN_RANGES`; None (or NaN) for
    ``turning_m2_s2`` means "not given" (Python callers only: a file leaves the key out)."""
    dotted = f"terrain.{name}.{key}"
    if key in OPTIONAL_TERRAIN_KEYS and (value is None or (_is_number(value) and math.isnan(value))):
        return None
    if not _is_number(value) or math.isnan(value):
        raise InputError(f"{where}{dotted} = {value!r}: must be a number")
    rng = TERRAIN_RANGES[key]
    if not rng.allows(value):
        raise InputError(f"{where}{dotted} = {value!r}: must be {rng.describe()}")
    return float(value)


def _build_terrain(name: str, values: dict, base: Terrain | None, where: str) -> Terrain:
    """A terrain from some of its keys, the rest from ``base`` (the terrain it overrides)."""
    if base is None:
        missing = [k for k in ("k_m_s2", "b_m2_s3") if k not in values]
        if missing:
            raise InputError(
                f"{where}terrain.{name}.{missing[0]} is missing: {name!r} is not a Table I terrain "
                f"({', '.join(TERRAINS)}){suggest(name, TERRAINS)}, so [terrain.{name}] must give "
                "k_m_s2 and b_m2_s3")
        base = Terrain(name, 0.0, 0.0, None)
    # k and b are never None here: _terrain_value refuses None and NaN for them
    checked = {k: _terrain_value(name, k, v, where) for k, v in values.items()}
    return dataclasses.replace(base, **checked)


@dataclass(frozen=True)
class Parameters:
    """A whole parameter set, one attribute per TOML section, and the file's own terrains.

    ``terrains``: the ``[terrain.NAME]`` tables, sorted by name (a name of Table I overrides
    that terrain).  Resolve any terrain name with :meth:`terrain`.
    """

    preset: str = "paper"
    robot: RobotParams = field(default_factory=RobotParams)
    motor: MotorSection = field(default_factory=MotorSection)
    fixed_gear: FixedGearParams = field(default_factory=FixedGearParams)
    cvt: CvtParams = field(default_factory=CvtParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    sizing: SizingParams = field(default_factory=SizingParams)
    terrains: tuple[Terrain, ...] = ()

    def replace(self, **sections: object) -> Parameters:
        return dataclasses.replace(self, **sections)

    # ------------------------------------------------------------------ terrains
    @property
    def terrain_table(self) -> dict[str, Terrain]:
        """Every terrain known to this parameter set by name: Table I with the file's tables
        on top (an override replaces its Table I terrain; new names follow Table I's)."""
        return {**TERRAINS, **{t.name: t for t in self.terrains}}

    @property
    def terrain_names(self) -> tuple[str, ...]:
        return tuple(self.terrain_table)

    def terrain(self, name: str, where: str = "terrain", need_turning: bool | None = None) -> Terrain:
        """The terrain named ``name`` (case-insensitive; a :class:`Terrain` by its name): the
        file's ``[terrain.NAME]`` first, then Table I, then a log's ground name of
        :data:`cvtplan.models.terrain.TERRAIN_ALIASES` with its Table I terrain's constants
        (snow as brush, unless the file defines ``[terrain.snow]``).  An unknown name is an
        InputError naming ``where`` and the near names.

        ``need_turning`` (default ``robot.turning``): a terrain without a turning coefficient
        is then an InputError naming ``terrain.NAME.turning_m2_s2``.  The sizing loop, which
        designs for straight driving, asks with ``need_turning=False``.
        """
        if isinstance(name, Terrain):
            name = name.name
        key = str(name).strip().lower()
        table = self.terrain_table
        if key in table:
            ter = table[key]
        elif key in TERRAIN_ALIASES:   # a log's ground name: its Table I terrain's constants
            base = table[TERRAIN_ALIASES[key]]
            ter = dataclasses.replace(base, name=key)
        else:
            known = (*table, *(a for a in TERRAIN_ALIASES if a not in table))
            raise InputError(f"{where}: unknown terrain {str(name)!r}{suggest(key, known)}; known terrains: "
                             f"{', '.join(known)} (Table I, the log names mapped onto it, and the "
                             f"parameter file's [terrain.NAME] tables)")
        if (self.robot.turning if need_turning is None else need_turning) and ter.turning_m2_s2 is None:
            raise InputError(
                f"{where}: terrain.{key}.turning_m2_s2 is not given, and robot.turning = true needs the "
                f"turning coefficient of every terrain driven on: give turning_m2_s2 (m^2/s^2) in "
                f"[terrain.{key}] of the parameter file, or set robot.turning = false")
        return ter

    def validated(self, where: str = "") -> Parameters:
        """Itself, after the checks across sections (``where`` prefixes the messages): the design
        terrain is known, the terrains are valid and, with ``robot.turning``, every
        ``[terrain.NAME]`` gives ``turning_m2_s2``.  :func:`from_dict` and :meth:`with_values`
        call it; a ``Parameters`` built directly should too."""
        seen = set()
        for t in self.terrains:
            if not isinstance(t, Terrain):
                raise InputError(f"{where}terrains: {t!r} is not a Terrain")
            _check_terrain_name(t.name, where)
            if t.name in seen:
                raise InputError(f"{where}[terrain.{t.name}] is given twice")
            seen.add(t.name)
            for key in TERRAIN_KEYS:
                _terrain_value(t.name, key, getattr(t, key), where)
        known = self.terrain_table
        d = self.robot.design_terrain
        if d not in known:
            raise InputError(f"{where}robot.design_terrain = {d!r}: must be one of {', '.join(TERRAINS)} (Table I) "
                             f"or a [terrain.NAME] of the parameter file{suggest(d, known)}")
        if self.robot.turning:
            for t in self.terrains:
                if t.turning_m2_s2 is None:
                    raise InputError(
                        f"{where}terrain.{t.name}.turning_m2_s2 is missing: robot.turning = true needs the "
                        f"turning coefficient (m^2/s^2) of every terrain of the file; give it in "
                        f"[terrain.{t.name}], or set robot.turning = false")
        return self

    def _with_terrains(self, changes: dict[str, dict], where: str = "") -> Parameters:
        table = {t.name: t for t in self.terrains}
        for name, values in changes.items():
            base = table.get(name, TERRAINS.get(name))
            table[name] = _build_terrain(name, values, base, where)
        return dataclasses.replace(self, terrains=tuple(table[k] for k in sorted(table)))

    # ------------------------------------------------------------------ keys
    def value(self, dotted: str) -> object:
        """The value of one key, ``"section.key"`` or ``"terrain.NAME.KEY"`` (Table I's for a
        Table I name the file does not override; None for a turning coefficient not given)."""
        section, _, key = dotted.partition(".")
        if section == "terrain":
            name, tkey = _terrain_key(dotted, key)
            return getattr(self.terrain(name, where=dotted, need_turning=False), tkey)
        if section not in SECTIONS:
            raise InputError(f"unknown parameter section {section!r}{suggest(section, [*SECTIONS, 'terrain'])}")
        names = [f.name for f in fields(SECTIONS[section])]
        if key not in names:
            raise InputError(f"unknown parameter {dotted!r}{suggest(key, names)}")
        return getattr(getattr(self, section), key)

    def terrain_keys(self) -> list[str]:
        """Every terrain constant as a settable key ``terrain.NAME.KEY``: Table I's and the
        file's terrains, in :attr:`terrain_table` order."""
        return [f"terrain.{n}.{k}" for n in self.terrain_table for k in TERRAIN_KEYS]

    def with_values(self, values: dict[str, float]) -> Parameters:
        """A copy with ``{"section.key": value}`` replaced (used by sweeps and sensitivities).

        Terrain keys are ``"terrain.NAME.KEY"`` (KEY: ``k_m_s2``, ``b_m2_s3``,
        ``turning_m2_s2``): a file's terrain is changed, a Table I terrain gets an override
        (its other constants from Table I), and a new NAME needs ``k_m_s2`` and ``b_m2_s3`` in
        the same call.  ``turning_m2_s2`` = None (or NaN) removes a coefficient.  The checks
        across sections (:meth:`validated`) run on the result.
        """
        out = self
        terrain_changes: dict[str, dict] = {}
        for dotted, value in values.items():
            section, _, key = dotted.partition(".")
            if section == "terrain":
                name, tkey = _terrain_key(dotted, key)
                _check_terrain_name(name, "", tkey)
                terrain_changes.setdefault(name, {})[tkey] = value
                continue
            if section not in SECTIONS:
                raise InputError(f"unknown parameter section {section!r}{suggest(section, [*SECTIONS, 'terrain'])}")
            cls = SECTIONS[section]
            names = [f.name for f in fields(cls)]
            if key not in names:
                raise InputError(f"unknown parameter {dotted!r}{suggest(key, names)}")
            out = dataclasses.replace(out, **{section: dataclasses.replace(getattr(out, section), **{key: value})})
        if terrain_changes:
            out = out._with_terrains(terrain_changes)
        return out.validated()

    def to_dict(self) -> dict:
        """The parameter set in the TOML schema (``None`` values, i.e. 'sized', left out); the
        file's terrains under ``"terrain"`` (``{NAME: {KEY: value}}``), left out when there are none."""
        out: dict = {"preset": self.preset}
        for name in SECTIONS:
            sec = {}
            for f in fields(getattr(self, name)):
                v = getattr(getattr(self, name), f.name)
                if v is not None:
                    sec[f.name] = v
            out[name] = sec
        if self.terrains:
            out["terrain"] = {t.name: _terrain_dict(t) for t in self.terrains}
        return out


def _terrain_key(dotted: str, key: str) -> tuple[str, str]:
    """(NAME, KEY) of a terrain key ``terrain.NAME.KEY`` (``key``: what follows ``terrain.``)."""
    name, _, tkey = key.partition(".")
    if tkey not in TERRAIN_KEYS:
        raise InputError(f"unknown parameter {dotted!r}{suggest(tkey, TERRAIN_KEYS)}; a terrain key is "
                         "terrain.NAME.KEY with KEY one of " + ", ".join(TERRAIN_KEYS))
    return name, tkey


SECTIONS: dict[str, type] = {
    "robot": RobotParams,
    "motor": MotorSection,
    "fixed_gear": FixedGearParams,
    "cvt": CvtParams,
    "battery": BatteryParams,
    "sizing": SizingParams,
}


def paper_preset() -> Parameters:
    """Tables II and III of the paper, with the documented choices of the module docstring."""
    return Parameters()


def table3_preset() -> Parameters:
    """The paper preset with Table III's motor and gear given instead of sized."""
    return Parameters(
        preset="paper-table3",
        motor=MotorSection(0.039, 1.04, 0.17, 714.0),
        fixed_gear=FixedGearParams(27.0),
    )


PRESETS = {"paper": paper_preset, "paper-table3": table3_preset}

_INT_KEYS = {("robot", "motor_count"), ("battery", "count"), ("sizing", "max_iterations")}

#: Strings a float key accepts for infinity, any case: the JSON outputs echo the parameter
#: set with infinity as "inf", and :func:`from_dict` reads that echo back.
_INFINITY_WORDS = ("inf", "+inf", "-inf", "infinity")


def _coerce(section: str, key: str, value, cls, where: str):
    ftype = {f.name: f.type for f in fields(cls)}[key]
    if (section, key) in _INT_KEYS:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                lo, hi = INT_RANGES[f"{section}.{key}"]
                if not lo <= value <= hi:   # echoed as given (1e+300), not as its 301 digits
                    raise InputError(f"{where}{section}.{key} = {value!r}: must be an integer >= {lo} "
                                     f"and <= {hi}")
                return int(value)
            raise InputError(f"{where}{section}.{key} = {value!r}: must be an integer")
        return value
    if "bool" in str(ftype):
        if not isinstance(value, bool):
            raise InputError(f"{where}{section}.{key} = {value!r}: must be true or false")
        return value
    if "str" in str(ftype):
        if not isinstance(value, str):
            raise InputError(f"{where}{section}.{key} = {value!r}: must be a string")
        return value
    if isinstance(value, str) and value.strip().lower() in _INFINITY_WORDS:
        # the JSON echo of a parameter set writes infinity as "inf" (JSON has no infinity)
        return -math.inf if value.strip().startswith("-") else math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}{section}.{key} = {value!r}: must be a number")
    if math.isnan(value):
        raise InputError(f"{where}{section}.{key} = nan: must be a number")
    return float(value)


def from_dict(data: dict, where: str = "", base_dir: str | Path | None = None) -> Parameters:
    """Build parameters from a TOML-schema dict; ``where`` (e.g. 'file.toml: ') prefixes errors.

    A relative ``cvt.efficiency_table`` path is resolved against ``base_dir`` (the folder
    of the file the dict was read from; default the working folder) and stored absolute.

    The ``"parameters"`` echo of every JSON output reads back to an equal object: float keys
    also take the strings "inf", "+inf", "-inf" and "infinity" (any case) that JSON uses
    for infinity.
    """
    if not isinstance(data, dict):
        raise InputError(f"{where}parameters must be a table")
    preset = data.get("preset", "paper")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise InputError(f"{where}preset = {preset!r}: unknown preset{suggest(str(preset), PRESETS)}; "
                         f"known: {', '.join(PRESETS)}")
    base = PRESETS[preset]()
    known = ["preset", *SECTIONS, "terrain"]
    changes = {}
    terrain_changes: dict[str, dict] = {}
    for section, table in data.items():
        if section == "preset":
            continue
        if section == "terrain":
            terrain_changes = _terrain_tables(table, where)
            continue
        if section not in SECTIONS:
            raise InputError(f"{where}unknown section or key {section!r}{suggest(section, known)}")
        if not isinstance(table, dict):
            raise InputError(f"{where}{section} must be a table ([{section}])")
        cls = SECTIONS[section]
        names = [f.name for f in fields(cls)]
        values = {}
        for key, value in table.items():
            if key not in names:
                raise InputError(f"{where}unknown key {section}.{key}{suggest(key, names)}")
            values[key] = _coerce(section, key, value, cls, where)
            if (section, key) == ("cvt", "efficiency_table"):
                values[key] = str((Path(base_dir or ".") / Path(values[key]).expanduser()).absolute())
        try:
            changes[section] = dataclasses.replace(getattr(base, section), **values)
        except InputError as e:
            raise InputError(f"{where}{e}") from None
    out = dataclasses.replace(base, **changes)
    if terrain_changes:
        out = out._with_terrains(terrain_changes, where)
    return out.validated(where)


def _terrain_tables(table: object, where: str) -> dict[str, dict]:
    """The ``[terrain.NAME]`` tables of a file, names and keys checked (values: _build_terrain)."""
    if not isinstance(table, dict):
        raise InputError(f"{where}terrain must be tables [terrain.NAME] with keys " + ", ".join(TERRAIN_KEYS))
    out = {}
    for name, keys in table.items():
        _check_terrain_name(name, where)
        if not isinstance(keys, dict):
            raise InputError(f"{where}terrain.{name} = {keys!r}: must be a table ([terrain.{name}]) with keys "
                             + ", ".join(TERRAIN_KEYS))
        for key in keys:
            if key not in TERRAIN_KEYS:
                raise InputError(f"{where}unknown key terrain.{name}.{key}{suggest(str(key), TERRAIN_KEYS)}; "
                                 "known keys: " + ", ".join(TERRAIN_KEYS))
        out[name] = dict(keys)
    return out


def read_toml(path: str | Path, what: str) -> dict:
    """A TOML file as a dict: :func:`cvtplan.runtime.files.read_toml` (a missing, unreadable, binary
    or malformed file is an InputError naming it; TOML syntax errors keep tomllib's line and
    column; a UTF-8 byte-order mark is accepted; a document nested too deeply is refused)."""
    from cvtplan.runtime.files import read_toml as _read

    return _read(path, what)


def load(path: str | Path | None) -> Parameters:
    """Read a parameter TOML file (None: the paper preset)."""
    if path is None:
        return paper_preset()
    return from_dict(read_toml(path, "parameter file"), where=f"{Path(path)}: ",
                     base_dir=Path(path).parent)


def toml_value(v: object) -> str:
    """A value written as TOML (booleans, numbers, strings, arrays, inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_toml(params: Parameters) -> str:
    """The parameter set as a TOML file that :func:`load` reads back to an equal object."""
    d = params.to_dict()
    lines = [f"preset = {toml_value(d.pop('preset'))}"]
    terrains = d.pop("terrain", {})
    for section, table in d.items():
        lines.append(f"\n[{section}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    for name, table in terrains.items():
        lines.append(f"\n[terrain.{name}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"

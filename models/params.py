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
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import InputError, suggest
from .terrain import TERRAINS

if TYPE_CHECKING:
    from .transmission import EfficiencyTable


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

    def __post_init__(self):
        if isinstance(self.design_terrain, str):  # Table I names are case-insensitive
            object.__setattr__(self, "design_terrain", self.design_terrain.strip().lower())
        _ranged(self, "robot", "base_mass_kg", "wheel_radius_m", "design_speed_m_s",
                "low_speed_floor_m_s", "accessory_power_W", "standstill_speed_m_s")
        _integer(self, "robot", "motor_count")
        _check(isinstance(self.design_terrain, str) and self.design_terrain in TERRAINS,
               "robot.design_terrain", self.design_terrain,
               "one of " + ", ".join(TERRAINS) + suggest(str(self.design_terrain), TERRAINS))
        _check(self.standstill_speed_m_s < self.low_speed_floor_m_s, "robot.standstill_speed_m_s",
               self.standstill_speed_m_s, "below robot.low_speed_floor_m_s")
        _check(isinstance(self.regenerative_braking, bool), "robot.regenerative_braking",
               self.regenerative_braking, "true or false")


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
        from .transmission import EFFICIENCY_MODELS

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
            _ = self.table  # read and validated now (errors name file:line:column)

    @property
    def table(self) -> EfficiencyTable | None:
        """The efficiency table (models.transmission.EfficiencyTable), read once per file."""
        from .transmission import efficiency_table

        return efficiency_table(self.efficiency_table, self.ratio_min, self.ratio_max)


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


@dataclass(frozen=True)
class Parameters:
    """A whole parameter set, one attribute per TOML section."""

    preset: str = "paper"
    robot: RobotParams = field(default_factory=RobotParams)
    motor: MotorSection = field(default_factory=MotorSection)
    fixed_gear: FixedGearParams = field(default_factory=FixedGearParams)
    cvt: CvtParams = field(default_factory=CvtParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    sizing: SizingParams = field(default_factory=SizingParams)

    def replace(self, **sections: object) -> Parameters:
        return dataclasses.replace(self, **sections)

    def with_values(self, values: dict[str, float]) -> Parameters:
        """A copy with ``{"section.key": value}`` replaced (used by sweeps and sensitivities)."""
        out = self
        for dotted, value in values.items():
            section, _, key = dotted.partition(".")
            if section not in SECTIONS:
                raise InputError(f"unknown parameter section {section!r}{suggest(section, SECTIONS)}")
            cls = SECTIONS[section]
            names = [f.name for f in fields(cls)]
            if key not in names:
                raise InputError(f"unknown parameter {dotted!r}{suggest(key, names)}")
            out = dataclasses.replace(out, **{section: dataclasses.replace(getattr(out, section), **{key: value})})
        return out

    def to_dict(self) -> dict:
        """The parameter set in the TOML schema (``None`` values, i.e. 'sized', left out)."""
        out: dict = {"preset": self.preset}
        for name in SECTIONS:
            sec = {}
            for f in fields(getattr(self, name)):
                v = getattr(getattr(self, name), f.name)
                if v is not None:
                    sec[f.name] = v
            out[name] = sec
        return out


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
    known = ["preset", *SECTIONS]
    changes = {}
    for section, table in data.items():
        if section == "preset":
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
    return dataclasses.replace(base, **changes)


def read_toml(path: str | Path, what: str) -> dict:
    """A TOML file as a dict: :func:`cvtplan.models.files.read_toml` (a missing, unreadable, binary
    or malformed file is an InputError naming it; TOML syntax errors keep tomllib's line and
    column; a UTF-8 byte-order mark is accepted; a document nested too deeply is refused)."""
    from .files import read_toml as _read

    return _read(path, what)


def load(path: str | Path | None) -> Parameters:
    """Read a parameter TOML file (None: the paper preset)."""
    if path is None:
        return paper_preset()
    return from_dict(read_toml(path, "parameter file"), where=f"{Path(path)}: ",
                     base_dir=Path(path).parent)


def _toml_value(v) -> str:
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
    lines = [f"preset = {_toml_value(d.pop('preset'))}"]
    for section, table in d.items():
        lines.append(f"\n[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"

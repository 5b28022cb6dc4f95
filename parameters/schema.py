"""The parameter TOML schema, described from the code that validates it.

:data:`DESCRIPTIONS` says what each key of :mod:`cvtplan.parameters.params` means (one line each);
units, accepted ranges and defaults are read from :data:`cvtplan.parameters.params.RANGES`,
:data:`cvtplan.parameters.params.INT_RANGES`, the allowed choices and the dataclasses themselves, so
that the two generated documents cannot drift from what the code accepts:

- :func:`parameters_markdown`: ``docs/parameters.md``, a table per section, and the
  ``[terrain.NAME]`` tables with the turning model (:data:`TERRAIN_TEXT`);
- :func:`template_toml`: ``examples/robot.toml``, every key commented with its unit, range
  and default; it loads back to the paper preset (``cvtplan params --template`` writes it).

Regenerate both after a schema change with
``python -m cvtplan.parameters.schema docs/parameters.md examples/robot.toml`` (a test fails until
they are regenerated).
"""
from __future__ import annotations

import math
import sys
from dataclasses import fields
from pathlib import Path

from cvtplan.models.terrain import TERRAINS, TURNING_LAWS
from cvtplan.models.transmission import EFFICIENCY_MODELS
from cvtplan.parameters import params as P

#: One line per key: what it means, with the paper's equation or table where it has one.
DESCRIPTIONS: dict[str, str] = {
    "preset": "the parameter set every left-out key takes its value from",
    "robot.base_mass_kg": "everything but motors, fixed gearboxes and CVTs (m_robot-base, eq. 26)",
    "robot.wheel_radius_m": "drive wheel (sprocket) radius r_w (eq. 8)",
    "robot.motor_count": "drive motors; each has its own fixed gear and, on the CVT robot, its own CVT",
    "robot.design_speed_m_s": "speed the motor is sized for (2.5 m/s in the text, 2.6 m/s in Table II)",
    "robot.design_terrain": "terrain the required power P_req is computed on: a Table I terrain or a "
                            "[terrain.NAME] of this file",
    "robot.accessory_power_W": "constant electrical load besides the drive",
    "robot.low_speed_floor_m_s": "below it the resisting force of eqs. (1)-(2) is held constant",
    "robot.standstill_speed_m_s": "below it the robot stands still, motors off, drawing only accessory power",
    "robot.regenerative_braking": "braking current may flow back (the models accept it; the planner rejects true)",
    "robot.turning": "skid steering: a turn costs the turning moment of the terrain's turning_m2_s2, "
                     "m c_t sign(omega) or by the slip law (turning_law; see Terrains and turning); false "
                     "keeps the paper's model",
    "robot.track_width_m": "distance W between the left and right tracks (wheels), for turning; 0.5 m "
                           "assumed for the paper's robot (the paper gives none)",
    "robot.turning_law": "how the turning moment builds up: \"coulomb\", m c_t sign(omega) (the whole moment "
                         "at any yaw rate), or \"slip\", each wheel's lateral force saturating in its slip "
                         "angle, m c_t tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))) (see Terrains and turning)",
    "robot.wheelbase_m": "distance L between the front and rear wheels (for tracks, their contact length), "
                         "for the slip law; 0.5 m assumed for the paper's robot",
    "robot.turning_slip_scale": "the slip law's s_0: the slip tan(alpha) at which a wheel's lateral force "
                                "reaches 76 % (tanh 1) of the lateral friction; 0.1 assumed",
    "robot.turning_kinetic_ratio": "the slip law's falling friction: the lateral friction at fast sideways "
                                   "sliding as a fraction r_k of the static one (see Terrains and turning); "
                                   "1, the default, keeps it constant",
    "robot.turning_decay_speed_m_s": "the sideways sliding speed v_d over which the lateral friction falls "
                                     "toward r_k of its static value, exp(-(v_y / v_d)^2); used when "
                                     "turning_kinetic_ratio < 1",
    "robot.side_rolling_resistance": "turning: each side meets half of eqs. (1)-(2) at its own ground speed "
                                     "V -+ omega W / 2 (so a turn on the spot rolls too) instead of the body's "
                                     "at V (see Terrains and turning)",
    "motor.motor_constant_Nm_per_A": "motor constant K (eq. 9); give all four constants or none (sized, eq. 18)",
    "motor.no_load_current_A": "no-load current I_0 (eq. 10); sized by eq. (19) when left out",
    "motor.armature_resistance_ohm": "armature resistance R_a (eq. 9); sized by eq. (20) when left out",
    "motor.no_load_speed_rad_s": "no-load speed omega_0 (eq. 10); sized by eq. (21) when left out",
    "motor.max_voltage_V": "motor voltage limit V_max (eq. 21), taken as the battery voltage",
    "motor.max_current_A": "motor current limit",
    "motor.rotor_inertia_kg_m2": "rotor inertia J; a ratio change then costs J d(omega_m)/dt of torque",
    "fixed_gear.ratio": "fixed reduction GR_F; chosen by eqs. (22)-(23) when left out",
    "cvt.ratio_min": "lowest CVT ratio (Table II)",
    "cvt.ratio_max": "highest CVT ratio (Table II)",
    "cvt.mass_kg": "mass of one CVT; one CVT per motor",
    "cvt.max_ratio_rate_per_s": "how fast the CVT ratio may change",
    "cvt.efficiency_model": "the CVT's own efficiency: eq. (5)'s law as the fixed gear's (\"paper\"), "
                            "`efficiency` (\"constant\"), or `efficiency_table` (\"table\"); "
                            "it multiplies the fixed gear's",
    "cvt.efficiency": "the CVT's efficiency at every ratio when `efficiency_model` is \"constant\" "
                      "(0.9: a typical belt CVT)",
    "cvt.efficiency_table": "CSV file (relative to this parameter file) with a header `ratio,efficiency` "
                            "and at least 4 rows, ratio strictly increasing and covering "
                            "[ratio_min, ratio_max], efficiency in [0.01, 1]; or `ratio,input_torque_Nm,"
                            "efficiency`, a full grid (each ratio's rows together, the same >= 4 "
                            "torques >= 0 for every ratio; the torque is a lossless CVT's input torque, "
                            "held at the table's ends); interpolated by a cubic B-spline; used when "
                            "`efficiency_model` is \"table\"",
    "battery.voltage_V": "voltage of one battery (Table II)",
    "battery.capacity_Ah": "rated capacity C of one battery (eqs. 14-16)",
    "battery.rating_time_h": "discharge time R at which the capacity is rated (eqs. 14-16)",
    "battery.peukert_exponent": "Peukert exponent N (eq. 16)",
    "battery.count": "batteries in the pack (the paper gives no count)",
    "battery.unit_mass_kg": "mass of one battery",
    "sizing.power_basis": "what P_req sizes: one motor's output through the fixed gear, or track power",
    "sizing.efficiency_point": "where omega_eff,max is read: the full-voltage curve, or at P_req (eq. 22)",
    "sizing.cvt_motor": "the CVT robot keeps the direct-drive motor (Figs. 2-4) or is re-sized (Figs. 6-7)",
    "sizing.max_iterations": "iteration cap of the sizing loop (eqs. 17-26)",
    "sizing.tolerance_kg": "the loop stops when the robot mass changes by less than this",
}

#: What each section holds (the dataclass docstrings speak to programmers).
SECTION_TEXT: dict[str, str] = {
    "robot": "The robot of Table II: mass, wheel, motors, design point, accessory load, low-speed treatment.",
    "motor": "The DC motor (eqs. 9-13). Without the four constants the sizing loop (eqs. 17-26) "
             "chooses them; the limits apply either way.",
    "fixed_gear": "The fixed reduction between motor and wheel.",
    "cvt": "The CVT of Table II, one per motor, on the CVT robot only.",
    "battery": "One battery type (Table II, BB-2590-like) and how many make the pack.",
    "sizing": "How the sizing loop reads the choices the paper leaves open (docs/errata.md).",
}

#: Keys whose value is one of a fixed list of strings.
CHOICES: dict[str, tuple[str, ...]] = {
    "preset": tuple(P.PRESETS),
    "sizing.power_basis": P.POWER_BASES,
    "sizing.efficiency_point": P.EFFICIENCY_POINTS,
    "sizing.cvt_motor": P.CVT_MOTORS,
    "cvt.efficiency_model": EFFICIENCY_MODELS,
    "robot.turning_law": TURNING_LAWS,
}

#: Keys checked in ``__post_init__`` rather than through RANGES (what they accept, and unit).
_OTHER_RULES: dict[str, tuple[str, str]] = {
    "robot.regenerative_braking": ("true or false", ""),
    "robot.turning": ("true or false", ""),
    "robot.side_rolling_resistance": ("true or false", ""),
    "robot.design_terrain": ("one of " + ", ".join(f'"{t}"' for t in TERRAINS)
                             + " (Table I), or the NAME of a [terrain.NAME] table", ""),
    "sizing.tolerance_kg": ("a finite number > 0", "kg"),
    "cvt.efficiency_table": ("a CSV file path", ""),
}

#: Default text of keys whose default None means "not given" rather than "sized".
_NONE_DEFAULTS = {"cvt.efficiency_table": "none"}

#: Rules between keys, stated once for both documents.
CROSS_RULES = (
    "`cvt.ratio_min` must be below `cvt.ratio_max`.",
    "`robot.standstill_speed_m_s` must be below `robot.low_speed_floor_m_s`.",
    "`cvt.efficiency_table` is required when `cvt.efficiency_model` is \"table\"; its\n"
    "errors name the CSV file's line and column.",
    "The four motor constants (`motor_constant_Nm_per_A`, `no_load_current_A`,\n"
    "`armature_resistance_ohm`, `no_load_speed_rad_s`) are given together or not at all.",
    "`robot.design_terrain` must be a Table I terrain or the NAME of a `[terrain.NAME]`\n"
    "table of the file.",
    "With `robot.turning = true`, `robot.motor_count` must be even (motor_count / 2 motors\n"
    "per side), every `[terrain.NAME]` of the file must give `turning_m2_s2`, and so must\n"
    "every terrain a mission drives on (Table I gives none).",
)

#: What each key of a ``[terrain.NAME]`` table means (units and ranges: params.TERRAIN_RANGES).
TERRAIN_DESCRIPTIONS: dict[str, str] = {
    "k_m_s2": "k of eq. (1), P_loss = m (k V + b)",
    "b_m2_s3": "b of eq. (1)",
    "turning_m2_s2": "turning coefficient c_t = mu_t g L / 4 of skid steering: a turn dissipates m c_t "
                     "watts per rad/s of yaw rate",
    "slip_scale": "the slip law's s_0 on this ground (robot.turning_law = \"slip\"): the slip tan(alpha) at "
                  "which a wheel's lateral force reaches 76 % of friction",
}

#: Defaults of the keys of a ``[terrain.NAME]`` table.
TERRAIN_DEFAULTS: dict[str, str] = {
    "k_m_s2": "Table I's for a Table I name; required for a new one",
    "b_m2_s3": "Table I's for a Table I name; required for a new one",
    "turning_m2_s2": "not given (Table I gives none)",
    "slip_scale": "robot.turning_slip_scale",
}

#: An example terrain table, shown in both documents (the Husky's snow of examples/husky.toml).
TERRAIN_EXAMPLE = {"name": "snow", "k_m_s2": 1.53, "b_m2_s3": 0.66, "turning_m2_s2": 2.0, "slip_scale": 0.4}

#: The terrain and turning section of docs/parameters.md (after the key tables).
TERRAIN_TEXT = """\
## Terrains and turning

Eq. (1)'s constants k and b come from Table I for the paper's six terrains. A parameter
file can add terrains of its own, or override Table I's, with one table per terrain:

```toml
[terrain.{name}]
k_m_s2 = {k_m_s2}
b_m2_s3 = {b_m2_s3}
turning_m2_s2 = {turning_m2_s2}
```

NAME is 1 to 64 lower-case letters, digits and `_`. A table for a Table I name overrides
that terrain and may leave out what it does not change (the rest stays Table I's); a new
name must give `k_m_s2` and `b_m2_s3`. `robot.design_terrain` may name it. Errors name the
key and the file (`terrain.snow.k_m_s2 = -1: must be ...`).

{keys}

Table I, the built-in terrains (none gives a turning coefficient):

{table1}

**Turning (skid steering).** `robot.turning = true` adds the cost of turning. A skid-steered
robot turns by driving its left and right sides at different speeds, and its tracks (wheels)
slide sideways. With uniform ground pressure on two tracks of contact length L, lateral
friction mu_t resists the turn with the yaw moment M_r = mu_t m g L / 4 (Wong & Chiang 2001,
"A general theory for skid steering of tracked vehicles on firm ground"; Morales et al., IEEE
T-RO 2009, "Power consumption modeling of skid-steer tracked mobile robots on rigid terrain";
Pentzer, Brennan & Reichard, ACC 2014). The terrain's and the footprint's constants are
lumped into one coefficient per terrain, `turning_m2_s2` = c_t = mu_t g L / 4 (m^2/s^2), in
the per-mass form of eq. (1):

    M_r = m c_t sign(omega)           P_turn = m c_t |omega|   (W)

with omega the yaw rate. With body speed V, track width W (`robot.track_width_m`) and F the
longitudinal force of the whole robot (resistance, m a and grade), the sides run at
v_L = V - omega W / 2 and v_R = V + omega W / 2 and push with F_L = F / 2 - M_r / W and
F_R = F / 2 + M_r / W, so that F_L v_L + F_R v_R = F V + m c_t |omega|. Each side's
motor_count / 2 motors then follow eqs. (6)-(12); a side driving backwards is computed as one
driving forwards with its force reversed; there is no regeneration.

Assumptions: firm ground, uniform pressure, the turn about the robot's centre, Coulomb
friction independent of the sliding speed; the longitudinal resistance is that of straight
driving at V, and what else a turn costs (the sides' longitudinal slip, bulldozing soft
ground) is absorbed by c_t when it is fitted to measured current. c_t is a fitted
coefficient, not a friction coefficient: four wheels at +-L/2 give mu_t g L / 2 by the same
derivation. Turning is off by default, so that every number of the paper stays as it is.

**The slip law** (`robot.turning_law = "slip"`). Coulomb's sign(omega) brings the whole
moment at the smallest yaw rate: one encoder step of side-speed difference while driving
straight costs what a turn on the spot costs. A rolling wheel's lateral force builds up with
its slip angle and saturates at the ground's lateral friction (the shear-displacement law of
Wong & Chiang 2001; the per-wheel lateral friction of Kozlowski & Pazderski, "Modeling and
control of a 4-wheel skid-steering mobile robot", Int. J. Appl. Math. Comput. Sci. 14(4),
2004). Four wheels at +-L/2 along the robot (L = `robot.wheelbase_m`), each carrying m g / 4,
slide sideways at omega L / 2 while the robot moves forwards at V; with the slip
tan(alpha) = (omega L / 2) / u, u = sqrt(V^2 + v_f^2), and each wheel's lateral force
mu_t (m g / 4) tanh(tan(alpha) / s_0),

    M_r = m c_t tanh(omega L / (2 s_0 u))       P_turn = M_r omega   (W)

with c_t = mu_t g L / 2, s_0 = `robot.turning_slip_scale` and v_f =
`robot.low_speed_floor_m_s` (it keeps u > 0: the law is smooth, with finite derivatives, at
V = omega = 0). Straight (omega = 0) there is no moment; on the spot (V = 0) the moment is
m c_t to 1e-6 once |omega| L / 2 exceeds 7.3 s_0 v_f; a gentle curve at speed costs
m c_t omega L / (2 s_0 V), little. The sides' forces, motors and the planner's equivalent are
those above with this M_r. Assumptions besides Coulomb's: the slip angle at the body's forward
speed (not each side's), equal wheel loads, no shift of the instantaneous centres of rotation.

**Per-terrain slip scale** (`terrain.NAME.slip_scale`, optional). Where the lateral force
saturates is set by the ground: in Wong & Chiang's shear law mu p (1 - exp(-j / K)) by the
shear deformation modulus K, a property of the soil or snow measured by shear tests (Janosi &
Hanamoto 1961; Wong, "Theory of Ground Vehicles", 3rd ed., 2001), small on firm ground and
larger on deformable ground. A `[terrain.NAME]` may give its own s_0 as `slip_scale`; a terrain
that does not takes `robot.turning_slip_scale`. `cvtplan calibrate --fit terrain` fits it per
terrain under the slip law (docs/calibrate.md).

**Falling friction** (`robot.turning_kinetic_ratio` < 1, slip law only). Friction that slides
fast is lower than friction that barely slides: the Stribeck curve (Armstrong-Helouvry, Dupont &
Canudas de Wit, "A survey of models, analysis tools and compensation methods for the control of
machines with friction", Automatica 30(7), 1994) and the friction of a tyre or track on soil that
decreases with slip velocity (Wong, "Theory of Ground Vehicles", 3rd ed., 2001; the falling
branch of Pacejka's magic formula). Each wheel's lateral friction falls with its sideways
sliding speed v_y = omega L / 2 from its static value toward r_k of it:

    M_r = m c_t tanh(omega L / (2 s_0 u)) [r_k + (1 - r_k) exp(-(omega L / (2 v_d))^2)]

with r_k = `robot.turning_kinetic_ratio` and v_d = `robot.turning_decay_speed_m_s`. The Gaussian
(Stribeck exponent 2) is smooth at omega = 0 (no |omega|); r_k = 1, the default, is the slip law
above. Then a fast turn on the spot costs less moment than a slow one, as measured on snow
(docs/calibrate.md). One r_k and v_d for every terrain: c_t stays the terrain's friction.

**Rolling at each side's speed** (`robot.side_rolling_resistance = true`). By default the
rolling resistance of eqs. (1)-(2) is the body's, at V, shared equally by the sides: a turn on
the spot (V = 0) rolls nothing. With this setting each side meets half of it at its own ground
speed v_s = V -+ omega W / 2, against its own motion, F_s = [sign(v_s) F_res(|v_s|) + m a +
m g sin(theta)] / 2 -+ M_r / W: each wheel's rolling resistance at its own longitudinal velocity,
as Kozlowski & Pazderski (2004) write it, with eq. (1)'s speed dependence. Straight driving is
unchanged. The planner's equivalent takes the sides' rolling power instead of the body's.

In Python, every terrain constant is a key of `Parameters.with_values`, such as
`"terrain.snow.k_m_s2"` or `"terrain.asphalt.b_m2_s3"` (the first key of a Table I terrain
creates its override), and `Parameters.terrain(name)` resolves a name: the file's table
first, then Table I. [`examples/husky.toml`](../examples/husky.toml) is a skid-steer robot
with six terrains of its own.
"""


def _number(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def keys() -> list[tuple[str, str, object]]:
    """Every key as ``(section, name, default)``, in file order; default None means sized."""
    out = []
    base = P.paper_preset()
    for section in P.SECTIONS:
        for f in fields(P.SECTIONS[section]):
            out.append((section, f.name, getattr(getattr(base, section), f.name)))
    return out


def unit(dotted: str) -> str:
    if dotted in P.RANGES:
        return P.RANGES[dotted].unit
    return _OTHER_RULES.get(dotted, ("", ""))[1]


def allowed(dotted: str) -> str:
    """What the key accepts, in the words of the validation (the error message's wording)."""
    if dotted in P.RANGES:
        return P.RANGES[dotted].describe()
    if dotted in P.INT_RANGES:
        lo, hi = P.INT_RANGES[dotted]
        return f"an integer >= {lo} and <= {hi}"
    if dotted in CHOICES:
        return "one of " + ", ".join(f'"{c}"' for c in CHOICES[dotted])
    if dotted in _OTHER_RULES:
        return _OTHER_RULES[dotted][0]
    raise KeyError(f"{dotted}: no rule known to parameters.schema; add it")


def default_text(dotted: str, default: object) -> str:
    if default is None and dotted in _NONE_DEFAULTS:
        return _NONE_DEFAULTS[dotted]
    if default is None:
        return "sized (eqs. 18-21)" if dotted.startswith("motor.") else "sized (eqs. 22-23)"
    if isinstance(default, str):
        return f'"{default}"'
    return _number(default)


def parameters_markdown() -> str:
    """docs/parameters.md: the parameter file reference."""
    L = ["# Parameter files", "",
         "<!-- Generated by `python -m cvtplan.parameters.schema docs/parameters.md examples/robot.toml` from",
         "     parameters/params.py and parameters/schema.py; tests/test_docs.py fails when it drifts. -->", "",
         "A parameter file is TOML. Every key may be left out: it then takes the value of the",
         "preset named by `preset` (default `\"paper\"`). An unknown section or key is an error",
         "that names it and suggests the nearest known one. Pass the file with `--params F`",
         "(`plan`, `curves`, `design`, `sensitivity`, `reproduce`), or name it in a sweep or",
         "check file. `cvtplan params --template` writes a commented file with every key",
         "(the same as `examples/robot.toml`).", "",
         "Float keys take integers too; `inf` (TOML) or the string `\"inf\"` (as the JSON outputs",
         "echo it) means no limit where the table says so. Every JSON output echoes the full",
         "parameter set under `\"parameters\"` in this schema, and that echo reads back to the",
         "same parameters.", "",
         "Presets: `paper` (Tables II and III with the sizing loop choosing motor and gear) and",
         "`paper-table3` (the same with Table III's motor and fixed gear given instead of sized).", ""]
    L += ["## Top level", "",
          "| key | accepted | default | meaning |", "|---|---|---|---|",
          f"| `preset` | {allowed('preset')} | \"paper\" | {DESCRIPTIONS['preset']} |", ""]
    for section in P.SECTIONS:
        L += [f"## `[{section}]`", "",
              SECTION_TEXT[section], "",
              "| key | unit | accepted | default (paper preset) | meaning |", "|---|---|---|---|---|"]
        for sec, name, default in keys():
            if sec != section:
                continue
            dotted = f"{sec}.{name}"
            u = unit(dotted) or "-"
            L.append(f"| `{name}` | {u} | {allowed(dotted)} | {default_text(dotted, default)} | "
                     f"{DESCRIPTIONS[dotted]} |")
        L.append("")
    L += _terrain_markdown().splitlines()
    L += ["", "## Rules between keys", ""] + [f"- {r.replace(chr(10), ' ')}" for r in CROSS_RULES]
    L += ["", "## Why these ranges", "",
          "The ranges are generous physical bounds, not design advice: they turn a typo (a",
          "1e300 kg robot, a 1e9:1 gear) into an error naming the key before any arithmetic,",
          "and they keep every equation finite. Gear ratios are held to 1e-4..1e4, inside",
          "exp(+-15.5), where eq. (5) still gives a positive efficiency. The modelling choices",
          "the paper leaves open (design speed, `sizing.*`, `battery.count`, the low-speed",
          "settings) are explained in [errata.md](errata.md).", ""]
    return "\n".join(L)


def _terrain_markdown() -> str:
    keys = ["| key | unit | accepted | default | meaning |", "|---|---|---|---|---|"]
    for key, rng in P.TERRAIN_RANGES.items():
        keys.append(f"| `terrain.NAME.{key}` | {rng.unit} | {rng.describe()} | {TERRAIN_DEFAULTS[key]} | "
                    f"{TERRAIN_DESCRIPTIONS[key]} |")
    table1 = ["| terrain | k (m/s^2) | b (m^2/s^3) |", "|---|---|---|"]
    table1 += [f"| {t.name} | {t.k_m_s2:g} | {t.b_m2_s3:g} |" for t in TERRAINS.values()]
    return TERRAIN_TEXT.format(keys="\n".join(keys), table1="\n".join(table1), **TERRAIN_EXAMPLE)


def _terrain_template() -> list[str]:
    """The commented ``[terrain.NAME]`` example at the end of examples/robot.toml."""
    ex = TERRAIN_EXAMPLE
    L = ["", "# Terrains of your own, or overrides of Table I's (docs/parameters.md, \"Terrains and",
         "# turning\"): one table per terrain, NAME of lower-case letters, digits and _. Uncomment",
         "# to use; robot.design_terrain may then name it.",
         f"# [terrain.{ex['name']}]"]
    for key, rng in P.TERRAIN_RANGES.items():
        L.append(f"# {TERRAIN_DESCRIPTIONS[key]}")
        L.append(f"#   unit: {rng.unit}; accepted: {rng.describe()}; default: {TERRAIN_DEFAULTS[key]}")
        L.append(f"# {key} = {P.toml_value(ex[key])}")
    return L


def template_toml() -> str:
    """examples/robot.toml: every key, commented; it loads back to the paper preset."""
    L = ["# A cvtplan parameter file with every key, set to the paper preset's value.",
         "# Generated by `cvtplan params --template` (parameters/schema.py); reference: docs/parameters.md.",
         "# Every key may be left out: it then takes the preset's value. Units are in the key names.",
         "# Rules between keys:"]
    L += ["#   " + line for r in CROSS_RULES for line in r.replace("`", "").splitlines()]
    L += ["", f"# {DESCRIPTIONS['preset']}", f"#   unit: -; accepted: {allowed('preset')}; default: \"paper\"",
          'preset = "paper"']
    for section in P.SECTIONS:
        L += ["", f"# {SECTION_TEXT[section]}", f"[{section}]"]
        if section == "motor":
            L.append("# Leave the four constants out to have the sizing loop (eqs. 17-26) choose them;")
            L.append("# uncomment all four (Table III's values shown) to give the motor instead.")
        for sec, name, default in keys():
            if sec != section:
                continue
            dotted = f"{sec}.{name}"
            u = unit(dotted)
            L.append(f"# {DESCRIPTIONS[dotted]}")
            L.append(f"#   unit: {u or '-'}; accepted: {allowed(dotted)}; default: {default_text(dotted, default)}")
            if default is None and dotted in _NONE_DEFAULTS:
                L.append(f'# {name} = "cvt-efficiency.csv"')
            elif default is None:
                table3 = getattr(getattr(P.table3_preset(), sec), name)
                L.append(f"# {name} = {P.toml_value(table3)}")
            else:
                L.append(f"{name} = {P.toml_value(default)}")
    L += _terrain_template()
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m cvtplan.parameters.schema PARAMETERS_MD TEMPLATE_TOML``: (re)write both documents."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m cvtplan.parameters.schema docs/parameters.md examples/robot.toml", file=sys.stderr)
        return 2
    Path(args[0]).write_text(parameters_markdown(), encoding="utf-8")
    Path(args[1]).write_text(template_toml(), encoding="utf-8")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

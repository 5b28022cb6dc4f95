"""Ground-track and track-internal losses, paper eqs. (1)-(2) and Table I.

Assumption (low speed): eq. (1) has m*b of power at zero speed, i.e. a resisting force
m*(k + b/v) that grows without bound as v -> 0.  That is a fit outside its range, and it
would ask for unbounded motor current at a crawl.  Below ``low_speed_floor_m_s`` the
resisting *force* is held at its value at the floor, so the power falls linearly to zero
at standstill and the current stays bounded.  At the floor and above, eq. (1) is used as
printed.

Turning (skid steering; :func:`turning_moment_Nm`, :func:`turning_power_W`): a skid-steered
robot turns by driving its two sides at different speeds, and its tracks (or wheels) slide
sideways over the ground.  With uniform ground pressure (Wong & Chiang 2001, "A general theory
for skid steering of tracked vehicles on firm ground"; Morales et al., IEEE T-RO 2009, "Power
consumption modeling of skid-steer tracked mobile robots on rigid terrain"; Pentzer, Brennan &
Reichard, ACC 2014) each of the two tracks of contact length L carries m g / 2 spread evenly
along it, and the lateral friction mu_t of every element resists the turn with a moment about
the centre

    M_r = 2 * integral_{-L/2}^{L/2} mu_t (m g / (2 L)) |x| dx = mu_t m g L / 4.

The constants of the terrain and of the robot's footprint are lumped into one coefficient per
terrain, c_t = mu_t g L / 4 (m^2/s^2, ``Terrain.turning_m2_s2``), so that

    M_r = m c_t sign(omega)        P_turn = M_r omega = m c_t |omega|   (W),

the per-mass form of eq. (1) (P = m (k V + b)).  Assumptions: firm ground; uniform pressure;
the turn is about the robot's centre (no shift of the instantaneous centres of rotation of the
tracks); Coulomb friction, independent of the sliding speed; the longitudinal resistance of
eqs. (1)-(2) is that of straight driving at the body speed V, and anything else a turn costs
(the tracks' longitudinal slip, bulldozing of soft ground) is absorbed by c_t when it is fitted
to measured current.  c_t is a fitted coefficient, not a friction coefficient: four wheels at
+-L/2 carrying m g / 4 each give mu_t g L / 2 by the same derivation
(:func:`turning_coefficient_m2_s2`).  At omega = 0 static friction can hold any moment in
[-M_r, M_r]; the functions return 0 there.  Table I gives no turning coefficient.

**The slip law** (``robot.turning_law = "slip"``; :func:`slip_turning_fraction`).  Coulomb's
sign(omega) brings the whole moment at the smallest yaw rate: one encoder step of side-speed
difference while driving straight costs as much as a turn on the spot.  A rolling wheel does
not slide sideways at once: its lateral force builds up with its slip angle and saturates at
the ground's lateral friction.  Wong & Chiang (2001) write the shear stress of a contact element
as mu p (1 - exp(-j / K)) of its lateral shear displacement j (Janosi & Hanamoto), and j grows
with tan(alpha) times the distance the element has rolled in contact, so the lateral force is a
saturating function of the slip angle; Kozlowski & Pazderski (2004, "Modeling and control of a
4-wheel skid-steering mobile robot", Int. J. Appl. Math. Comput. Sci. 14(4)) give each wheel of
a skid-steer robot the lateral force mu N_i sgn(v_y,i) and smooth the sign for control.  Here,
for four wheels at x_i = +-L/2 along the robot (L = ``robot.wheelbase_m``; for tracks, their
contact length, lumped at its ends), each carrying m g / 4, turning about the centre at yaw rate
omega while the body moves forwards at V:

    v_y,i = omega x_i,      tan(alpha_i) = v_y,i / u,      u = sqrt(V^2 + v_f^2)
    F_y,i = -mu_t N_i tanh(tan(alpha_i) / s_0)
    M_r   = sum_i x_i (-F_y,i) = m c_t tanh(omega L / (2 s_0 u))     (c_t = mu_t g L / 2)

with s_0 = ``robot.turning_slip_scale`` the slip (tan alpha) at which the force reaches
tanh(1) = 76 % of friction, and v_f = ``robot.low_speed_floor_m_s`` the regularising speed (the
same low-speed floor as the rolling resistance's), so that u > 0 and the law is smooth at
V = omega = 0: there dM_r/d(omega) = m c_t L / (2 s_0 v_f), finite.  tanh has the slope and the
saturation of 1 - exp(-|z|) without its kink at 0.  Limits: omega = 0 (straight) gives no
moment; V = 0 (on the spot) gives m c_t tanh(omega L / (2 s_0 v_f)), the Coulomb moment m c_t
sign(omega) once |omega| L / 2 is a few times s_0 v_f (to 1e-6 beyond 7.3 s_0 v_f); a gentle
curve at speed (|omega| L / 2 << s_0 V) costs m c_t omega L / (2 s_0 V), little.  The power is
P_turn = M_r omega = m c_t omega tanh(...) >= 0.  Assumptions beyond Coulomb's: the slip angle
is taken at the body's forward speed V (the wheels' longitudinal speeds V -+ omega W / 2 are
left out of it: on the spot the slip is 90 degrees), equal normal loads, no shift of the
instantaneous centres of rotation.  The Coulomb law stays the default (``"coulomb"``).

**Per-terrain slip scale** (``terrain.NAME.slip_scale``, optional).  s_0 is where a wheel's
lateral force saturates, and in Wong & Chiang's shear law the saturation is set by the ground's
shear deformation modulus K (j / K in mu p (1 - exp(-j / K))): K is a property of the ground,
measured per soil and snow by shear tests (Janosi & Hanamoto 1961; Wong, "Theory of Ground
Vehicles", 3rd ed., 2001, its tables of terrain values), small on firm ground (the force builds
up within a short slip) and larger on deformable ground.  A terrain may therefore give its own
s_0; one that does not takes ``robot.turning_slip_scale``.  Same law, same keys on every terrain;
``cvtplan calibrate --fit terrain`` fits it per terrain under the slip law.

**Falling friction** (slip law with ``robot.turning_kinetic_ratio`` r_k < 1;
:func:`falling_friction_factor`).  Friction that slides fast is lower than friction that barely
slides: the Stribeck curve (Armstrong-Helouvry, Dupont & Canudas de Wit, Automatica 30(7), 1994,
mu(v) = mu_k + (mu_s - mu_k) exp(-(v / v_s)^delta)), and the shear strength of a tyre or track on
soil that decreases with slip velocity (Wong, "Theory of Ground Vehicles", 3rd ed., 2001; the
falling branch of Pacejka's magic formula beyond its peak).  Each wheel's lateral friction falls
with its sideways sliding speed v_y = omega L / 2:

    M_r = m c_t tanh(omega L / (2 s_0 u)) [r_k + (1 - r_k) exp(-(omega L / (2 v_d))^2)]

(v_d = ``robot.turning_decay_speed_m_s``), Stribeck's exponent delta = 2, so smooth at omega = 0
(no |omega|).  A fast turn on the spot then needs less moment than a slow one (BorealTC's snow
runs: docs/calibrate.md).  Assumptions: the fall depends on the lateral sliding speed only (not
on the longitudinal slip of the sides), one r_k and v_d for every terrain; r_k = 1 (the
default) is the slip law above unchanged.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.models import _backend as B

if TYPE_CHECKING:
    from cvtplan.models._backend import Value
    from cvtplan.parameters.params import RobotParams

#: Standard gravity, m/s^2 (also :data:`cvtplan.models.powertrain.GRAVITY_M_S2`).
GRAVITY_M_S2 = 9.80665

#: Eq. (2) coefficient, W / (kg (m/s)^2.06).
TRACK_RESISTANCE_COEFF = 0.01268
#: Eq. (2) exponent.
TRACK_RESISTANCE_EXPONENT = 2.06


@dataclass(frozen=True)
class Terrain:
    """A terrain's constants: eq. (1)'s k in m/s^2 and b in m^2/s^3 (Table I), and the skid-steer
    turning coefficient c_t in m^2/s^2 (module docstring), None when not given (a NaN given here
    is stored as None).  Table I gives no turning coefficient.
    """

    name: str
    k_m_s2: float
    b_m2_s3: float
    turning_m2_s2: float | None = None
    #: the slip law's s_0 on this ground (``terrain.NAME.slip_scale``), None for the robot's
    #: ``robot.turning_slip_scale`` (module docstring, "Per-terrain slip scale")
    slip_scale: float | None = None

    def __post_init__(self):
        for key in ("turning_m2_s2", "slip_scale"):
            c = getattr(self, key)
            if isinstance(c, float) and math.isnan(c):
                object.__setattr__(self, key, None)

    @property
    def has_turning(self) -> bool:
        """True when the turning coefficient is given."""
        return self.turning_m2_s2 is not None


#: Table I of the paper.
TERRAINS: dict[str, Terrain] = {
    t.name: t
    for t in (
        Terrain("asphalt", 1.18, 0.15),
        Terrain("grass", 1.21, 0.11),
        Terrain("tile", 1.00, 0.20),
        Terrain("dirt", 1.12, 0.31),
        Terrain("gravel", 0.81, 0.01),
        Terrain("brush", 1.53, 0.66),
    )
}


#: Ground names that are not Table I terrains but that robot logs use (BorealTC's labels),
#: each with the Table I terrain whose constants it takes where the parameter file does not
#: define it (``[terrain.NAME]``); the choices, nearest Table I terrain by what the ground
#: does to a track:
#:
#: * flooring: indoor flooring is a hard smooth floor -> tile;
#: * sandy_loam: a loose natural soil -> dirt;
#: * snow: no Table I entry, the most resistive ground of the logs (the track sinks and
#:   compacts it) -> brush, Table I's most resistive terrain (a conservative stand-in: it
#:   over- rather than under-states the energy);
#: * ice: hard, smooth and non-deforming, so the loss is the track's own rolling loss with
#:   no sinkage, as on a hard smooth floor -> tile.  Gravel has a lower k, but its loss is
#:   that of a loose bed, not of a rigid surface; tile is the nearer kind of ground.  The
#:   model has no slip, so ice's low traction is not represented;
#: * mixed: BorealTC's mixed runs cross grass, gravel paths and soil -> grass.
#:
#: A mission keeps the name; calibrating (``cvtplan calibrate``) gives it constants of its own.
TERRAIN_ALIASES: dict[str, str] = {
    "flooring": "tile",
    "sandy_loam": "dirt",
    "snow": "brush",
    "ice": "tile",
    "mixed": "grass",
}

#: What a terrain name may be: lower-case letters, digits and ``_``, 1 to 64 characters.
NAME_RULE = "lower-case letters, digits and _ (1 to 64 characters)"


def valid_terrain_name(name: object) -> bool:
    """True for a well-formed terrain name (:data:`NAME_RULE`)."""
    return (isinstance(name, str) and 1 <= len(name) <= 64
            and all(c.isascii() and (c.islower() or c.isdigit() or c == "_") for c in name))


def known_terrain_names() -> tuple[str, ...]:
    """Table I's names and the log names of :data:`TERRAIN_ALIASES`."""
    return (*TERRAINS, *TERRAIN_ALIASES)


def terrain_by_name(name: str | Terrain, where: str = "terrain") -> Terrain:
    """Look up a built-in terrain by name (case-insensitive): a Table I terrain, or a log name
    of :data:`TERRAIN_ALIASES` (with its Table I terrain's constants, under its own name);
    unknown names suggest near ones.

    A :class:`Terrain` is returned as it is: a terrain resolved from a parameter file (its own
    ``[terrain.NAME]`` tables, :meth:`cvtplan.parameters.params.Parameters.terrain`) passes through.
    """
    if isinstance(name, Terrain):
        return name
    key = str(name).strip().lower()
    if key in TERRAINS:
        return TERRAINS[key]
    if key in TERRAIN_ALIASES:
        base = TERRAINS[TERRAIN_ALIASES[key]]
        return dataclasses.replace(base, name=key)
    known = known_terrain_names()
    raise InputError(
        f"{where}: unknown terrain {name!r}{suggest(key, known)}; "
        f"known terrains: {', '.join(known)} (give others as [terrain.NAME] in the parameter file)"
    )


def ground_loss_W(mass_kg: Value, speed_m_s: Value, k_m_s2: Value, b_m2_s3: Value) -> Value:
    """Eq. (1) as printed: P_loss,g-t = m (k V + b)."""
    return mass_kg * (k_m_s2 * speed_m_s + b_m2_s3)


def track_loss_W(mass_kg: Value, speed_m_s: Value) -> Value:
    """Eq. (2) as printed: P_loss,r-t = 0.01268 m V^2.06 (speed clipped at 0 against NaN)."""
    v = B.fmax(speed_m_s, 0.0)
    return TRACK_RESISTANCE_COEFF * mass_kg * B.power(v, TRACK_RESISTANCE_EXPONENT)


def move_power_W(mass_kg: Value, speed_m_s: Value, k_m_s2: Value, b_m2_s3: Value) -> Value:
    """Eq. (7), corrected (docs/errata.md): P_move = P_loss,g-t + P_loss,r-t, the power at the track.

    The paper prints the left side as P_m,out; it is the track power, and P_m,out follows
    from eq. (6).  No low-speed treatment here: see :func:`resistance_force_N`.
    """
    return ground_loss_W(mass_kg, speed_m_s, k_m_s2, b_m2_s3) + track_loss_W(mass_kg, speed_m_s)


def resistance_force_N(mass_kg: Value, speed_m_s: Value, k_m_s2: Value, b_m2_s3: Value, low_speed_floor_m_s: Value) -> Value:
    """Resisting force P_move / V from eqs. (1)-(2), held constant below the floor speed.

    ``low_speed_floor_m_s`` must be > 0; the result is finite for every speed >= 0.
    """
    v = B.fmax(speed_m_s, low_speed_floor_m_s)
    return move_power_W(mass_kg, v, k_m_s2, b_m2_s3) / v


def track_power_W(mass_kg: Value, speed_m_s: Value, k_m_s2: Value, b_m2_s3: Value, low_speed_floor_m_s: Value) -> Value:
    """Steady track power: eq. (7) at and above the floor speed, force x speed below it."""
    return resistance_force_N(mass_kg, speed_m_s, k_m_s2, b_m2_s3, low_speed_floor_m_s) * B.fmax(
        speed_m_s, 0.0
    )


def sign(x: Value) -> Value:
    """sign(x): +1, -1, or 0 at 0 (floats, arrays, CasADi)."""
    one = 1.0 + 0.0 * x
    return B.where(x > 0, one, B.where(x < 0, -one, 0.0 * x))


def turning_coefficient_m2_s2(lateral_resistance: Value, length_m: Value, contact: str = "track") -> Value:
    """c_t from a lateral resistance coefficient mu_t and the length L of the footprint.

    ``contact = "track"``: c_t = mu_t g L / 4, two tracks of contact length L with uniform
    pressure (Wong & Chiang 2001; Morales et al. 2009).  ``"wheels"``: c_t = mu_t g L / 2, four
    wheels at +-L/2 (L the wheelbase) carrying m g / 4 each, each sliding sideways at
    omega L / 2 in a turn about the centre.  For starting values; a fitted c_t replaces it.
    """
    if contact == "track":
        return lateral_resistance * GRAVITY_M_S2 * length_m / 4.0
    if contact == "wheels":
        return lateral_resistance * GRAVITY_M_S2 * length_m / 2.0
    raise InputError(f"contact = {contact!r}: must be \"track\" or \"wheels\"")


#: The turning laws of ``robot.turning_law``: Coulomb's sign(omega) (the default) and the slip law.
TURNING_LAWS = ("coulomb", "slip")


@dataclass(frozen=True)
class TurningLaw:
    """How the turning moment builds up with the turn: ``law`` one of :data:`TURNING_LAWS`; the
    slip law's wheelbase L (m), slip scale s_0 and regularising speed v_f (m/s) (module
    docstring).  :func:`turning_law` builds it from a robot's parameters."""

    law: str = "coulomb"
    wheelbase_m: float = 0.5
    slip_scale: float = 0.1
    speed_floor_m_s: float = 0.05
    kinetic_ratio: float = 1.0
    decay_speed_m_s: float = 0.1

    def fraction(self, yaw_rate_rad_s: Value, speed_m_s: Value = 0.0) -> Value:
        """M_r / (m c_t): sign(omega) (Coulomb) or :func:`slip_turning_fraction` (slip), times
        :func:`falling_friction_factor` with the slip law when ``kinetic_ratio`` < 1."""
        if self.law == "coulomb":
            return sign(yaw_rate_rad_s)
        f = slip_turning_fraction(yaw_rate_rad_s, speed_m_s, self.wheelbase_m, self.slip_scale,
                                  self.speed_floor_m_s)
        if self.kinetic_ratio >= 1.0:
            return f
        return f * falling_friction_factor(yaw_rate_rad_s * self.wheelbase_m / 2.0, self.kinetic_ratio,
                                           self.decay_speed_m_s)


#: Coulomb's law, what every function takes when given no law.
COULOMB = TurningLaw()


def turning_law(robot: RobotParams, terrain: Terrain | None = None) -> TurningLaw:
    """The :class:`TurningLaw` of a robot's parameters (``robot.turning_law``, ``wheelbase_m``,
    ``turning_slip_scale``, ``low_speed_floor_m_s``) on ``terrain``: the terrain's own slip scale
    (``terrain.NAME.slip_scale``) when it gives one, else the robot's."""
    s0 = robot.turning_slip_scale
    if terrain is not None and terrain.slip_scale is not None:
        s0 = terrain.slip_scale
    return TurningLaw(robot.turning_law, robot.wheelbase_m, s0, robot.low_speed_floor_m_s,
                      robot.turning_kinetic_ratio, robot.turning_decay_speed_m_s)


def slip_scales(robot: RobotParams, terrains: list[Terrain | str]) -> np.ndarray:
    """The slip scale s_0 of each of ``terrains``, as an array: the terrain's own
    (``terrain.NAME.slip_scale``), else the robot's, as :func:`turning_law` chooses (a name is
    looked up by :func:`terrain_by_name`)."""
    own = (terrain_by_name(t).slip_scale for t in terrains)
    return np.array([robot.turning_slip_scale if s is None else s for s in own], dtype=float)


def falling_friction_factor(sliding_speed_m_s: Value, kinetic_ratio: Value, decay_speed_m_s: Value) -> Value:
    """mu(v_y) / mu_static = r_k + (1 - r_k) exp(-(v_y / v_d)^2): the lateral friction falling
    with the sideways sliding speed v_y from its static value to r_k of it (module docstring,
    "Falling friction"; the Stribeck curve with exponent 2, Armstrong-Helouvry, Dupont & Canudas
    de Wit 1994; Wong 2001's friction decreasing with slip velocity).  Even in v_y, smooth
    (v_y^2, no |v_y|), 1 at v_y = 0, in (r_k, 1]."""
    q = sliding_speed_m_s / decay_speed_m_s
    return kinetic_ratio + (1.0 - kinetic_ratio) * B.exp(-q * q)


def slip_turning_fraction(yaw_rate_rad_s: Value, speed_m_s: Value, wheelbase_m: Value, slip_scale: Value,
                          speed_floor_m_s: Value) -> Value:
    """The slip law's M_r / (m c_t) = tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))) (module docstring:
    each wheel's lateral force saturating in its slip angle; Wong & Chiang 2001, Kozlowski &
    Pazderski 2004).  Odd in omega, even in V, smooth everywhere (v_f > 0), in (-1, 1)."""
    u = B.sqrt(speed_m_s * speed_m_s + speed_floor_m_s * speed_floor_m_s)
    return B.tanh(yaw_rate_rad_s * wheelbase_m / (2.0 * slip_scale * u))


def turning_moment_Nm(mass_kg: Value, yaw_rate_rad_s: Value, turning_m2_s2: Value, law: TurningLaw | None = None,
                      speed_m_s: Value = 0.0) -> Value:
    """The yaw moment resisting a skid-steer turn (N m): M_r = m c_t sign(omega) (Coulomb, the
    default), or m c_t tanh(omega L / (2 s_0 u)) at body speed V (the slip law, ``law``).

    M_r = mu_t m g L / 4 with uniform ground pressure (Wong & Chiang 2001; Morales et al. 2009),
    lumped into c_t = mu_t g L / 4 (module docstring).  It opposes the turn, so the sides must
    supply it; 0 at omega = 0.
    """
    return mass_kg * turning_m2_s2 * (law or COULOMB).fraction(yaw_rate_rad_s, speed_m_s)


def turning_power_W(mass_kg: Value, yaw_rate_rad_s: Value, turning_m2_s2: Value, law: TurningLaw | None = None,
                    speed_m_s: Value = 0.0) -> Value:
    """The power a skid-steer turn dissipates: P_turn = M_r omega (W): m c_t |omega| (Coulomb),
    m c_t omega tanh(...) (slip law); >= 0 either way.

    The turning counterpart of eq. (1)'s m (k V + b); lost in the ground, never recovered.
    """
    if law is None or law.law == "coulomb":
        return mass_kg * turning_m2_s2 * B.fabs(yaw_rate_rad_s)
    return turning_moment_Nm(mass_kg, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s) * yaw_rate_rad_s

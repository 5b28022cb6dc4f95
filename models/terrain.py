"""Ground-track and track-internal losses, paper eqs. (1)-(2) and Table I.

Assumption (low speed): eq. (1) has m*b of power at zero speed, i.e. a resisting force
m*(k + b/v) that grows without bound as v -> 0.  That is a fit outside its range, and it
would ask for unbounded motor current at a crawl.  Below ``low_speed_floor_m_s`` the
resisting *force* is held at its value at the floor, so the power falls linearly to zero
at standstill and the current stays bounded.  At the floor and above, eq. (1) is used as
printed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from . import _backend as B
from .errors import InputError, suggest

if TYPE_CHECKING:
    from ._backend import Value

#: Eq. (2) coefficient, W / (kg (m/s)^2.06).
TRACK_RESISTANCE_COEFF = 0.01268
#: Eq. (2) exponent.
TRACK_RESISTANCE_EXPONENT = 2.06


@dataclass(frozen=True)
class Terrain:
    """Table I constants: k in m/s^2, b in m^2/s^3."""

    name: str
    k_m_s2: float
    b_m2_s3: float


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


def terrain_by_name(name: str, where: str = "terrain") -> Terrain:
    """Look up a Table I terrain by name (case-insensitive); unknown names suggest near ones."""
    key = str(name).strip().lower()
    if key not in TERRAINS:
        raise InputError(
            f"{where}: unknown terrain {name!r}{suggest(key, TERRAINS)}; "
            f"known terrains: {', '.join(TERRAINS)}"
        )
    return TERRAINS[key]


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

"""Eqs. (1)-(2) and Table I (models/terrain.py), with the low-speed floor of the resisting force.

Every expected value is written out from the paper's formula with its numbers.
"""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.messages.errors import InputError
from cvtplan.models import terrain as T

# Table I, typed in from the paper: (k [m/s^2], b [m^2/s^3]).
TABLE_I = {
    "asphalt": (1.18, 0.15),
    "grass": (1.21, 0.11),
    "tile": (1.00, 0.20),
    "dirt": (1.12, 0.31),
    "gravel": (0.81, 0.01),
    "brush": (1.53, 0.66),
}


def test_table_i_has_exactly_the_six_terrains():
    assert set(T.TERRAINS) == set(TABLE_I), "Table I lists exactly six terrains"


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_table_i_constants(name):
    k, b = TABLE_I[name]
    ter = T.terrain_by_name(name)
    assert (ter.k_m_s2, ter.b_m2_s3) == (k, b), f"Table I constants of {name}"


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_terrain_lookup_is_case_insensitive(name):
    assert T.terrain_by_name(name.upper()) == T.terrain_by_name(name), "terrain names ignore case"


def test_unknown_terrain_suggests_the_nearest_name():
    with pytest.raises(InputError, match=r"'asfalt'.*did you mean 'asphalt'"):
        T.terrain_by_name("asfalt")


@pytest.mark.parametrize("name", sorted(TABLE_I))
@pytest.mark.parametrize("mass, speed", [(100.0, 2.0), (113.7, 0.16), (50.0, 1.0)])
def test_eq1_ground_loss(name, mass, speed):
    k, b = TABLE_I[name]
    expected = mass * (k * speed + b)  # eq. (1)
    assert T.ground_loss_W(mass, speed, k, b) == pytest.approx(expected, rel=1e-14), "eq. (1)"


def test_eq1_asphalt_hand_value():
    # 100 kg at 2 m/s on asphalt: 100 (1.18 * 2 + 0.15) = 251 W
    assert T.ground_loss_W(100.0, 2.0, 1.18, 0.15) == pytest.approx(251.0, rel=1e-14), "eq. (1) by hand"


@pytest.mark.parametrize("mass, speed, expected", [
    (100.0, 1.0, 1.268),                         # 0.01268 * 100 * 1^2.06
    (100.0, 2.0, 0.01268 * 100.0 * 2.0**2.06),   # = 1.268 * 4.1699... W
    (106.0, 2.5, 0.01268 * 106.0 * 2.5**2.06),
    (100.0, 0.0, 0.0),
])
def test_eq2_track_loss(mass, speed, expected):
    assert T.track_loss_W(mass, speed) == pytest.approx(expected, rel=1e-14, abs=1e-300), "eq. (2)"


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_eq7_move_power_is_the_sum_of_eqs_1_and_2(name):
    k, b = TABLE_I[name]
    m, v = 106.0, 1.7
    expected = m * (k * v + b) + 0.01268 * m * v**2.06  # eq. (7), left side read as P_move (ERRATA)
    assert T.move_power_W(m, v, k, b) == pytest.approx(expected, rel=1e-14), "eq. (7) = (1) + (2)"


FLOOR = 0.05


@pytest.mark.parametrize("name", sorted(TABLE_I))
@pytest.mark.parametrize("speed", [0.0, 1e-9, 0.001, 0.02, 0.049999])
def test_force_is_held_at_its_floor_value_below_the_floor(name, speed):
    k, b = TABLE_I[name]
    m = 100.0
    floor_force = (m * (k * FLOOR + b) + 0.01268 * m * FLOOR**2.06) / FLOOR
    got = T.resistance_force_N(m, speed, k, b, FLOOR)
    assert got == pytest.approx(floor_force, rel=1e-13), "force constant below the floor"
    assert T.track_power_W(m, speed, k, b, FLOOR) == pytest.approx(floor_force * speed, rel=1e-13, abs=1e-300), \
        "track power = floor force x speed below the floor"


@pytest.mark.parametrize("name", sorted(TABLE_I))
@pytest.mark.parametrize("speed", [FLOOR, 0.16, 1.0, 2.5, 5.0])
def test_track_power_is_eq7_at_and_above_the_floor(name, speed):
    k, b = TABLE_I[name]
    m = 100.0
    expected = m * (k * speed + b) + 0.01268 * m * speed**2.06
    assert T.track_power_W(m, speed, k, b, FLOOR) == pytest.approx(expected, rel=1e-13), "eq. (7) above floor"


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_track_power_is_zero_at_standstill(name):
    k, b = TABLE_I[name]
    assert T.track_power_W(100.0, 0.0, k, b, FLOOR) == 0.0, "no track power at v = 0"


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_track_power_is_continuous_at_the_floor(name):
    k, b = TABLE_I[name]
    below = T.track_power_W(100.0, FLOOR * (1 - 1e-12), k, b, FLOOR)
    at = T.track_power_W(100.0, FLOOR, k, b, FLOOR)
    assert below == pytest.approx(at, rel=1e-9), "track power continuous across the floor"


@settings(max_examples=200, deadline=None)
@given(speed=st.one_of(st.just(0.0), st.floats(0.0, 5.0), st.floats(0.0, 1e-6)),
       name=st.sampled_from(sorted(TABLE_I)))
def test_force_and_power_finite_and_nonnegative_everywhere(speed, name):
    k, b = TABLE_I[name]
    f = T.resistance_force_N(100.0, speed, k, b, FLOOR)
    p = T.track_power_W(100.0, speed, k, b, FLOOR)
    assert math.isfinite(f) and f > 0, "resisting force finite and positive"
    assert math.isfinite(p) and p >= 0, "track power finite and non-negative"


def test_numpy_arrays_are_evaluated_elementwise():
    v = np.array([0.0, 0.01, 0.05, 1.0])
    k, b = TABLE_I["asphalt"]
    got = T.track_power_W(100.0, v, k, b, FLOOR)
    floor_force = (100.0 * (k * FLOOR + b) + 0.01268 * 100.0 * FLOOR**2.06) / FLOOR
    expected = np.array([0.0, floor_force * 0.01, floor_force * FLOOR, 100.0 * (k + b) + 1.268])
    np.testing.assert_allclose(got, expected, rtol=1e-13, err_msg="array evaluation of the floored power")

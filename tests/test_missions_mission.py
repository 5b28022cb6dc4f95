"""The Mission type (missions/mission.py): validation, derived quantities, repeat, resampling.

Expected values are worked out by hand in the comments from the piecewise-linear speed.
"""
import numpy as np
import pytest

from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission


def mission(t, v, terrain=None, grade=None, name="m"):
    return Mission(name=name, time_s=t, speed_m_s=v, terrain=terrain or ["asphalt"] * len(t),
                   grade_percent=grade)


def test_distance_is_the_trapezoid_of_the_linear_speed():
    # 0 -> 2 m/s over 10 s covers 10 m, then 2 m/s for 10 s covers 20 m.
    m = mission([0, 10, 20], [0, 2, 2])
    assert m.distance_m == 30.0, "ramp (10 m) + cruise (20 m)"
    assert m.duration_s == 20.0, "last minus first time"


def test_duration_does_not_assume_a_start_at_zero():
    assert mission([5, 7.5], [1, 1]).duration_s == 2.5, "times may start anywhere"


@pytest.mark.parametrize("edges, expected", [
    # Ramp 0->2 in 10 s: 5 s below 1 m/s, 5 s above; then 10 s flat at 2 (the closed last edge).
    ([0, 1, 2], [5 / 20, 15 / 20]),
    # Bins 0-0.5, 0.5-1: the ramp spends 2.5 s in each; the flat 2 m/s is outside every bin.
    ([0, 0.5, 1], [2.5 / 20, 2.5 / 20]),
    # One bin 1.5-3: 2.5 s of the ramp and the 10 s flat.
    ([1.5, 3], [12.5 / 20]),
])
def test_speed_histogram_is_time_weighted(edges, expected):
    m = mission([0, 10, 20], [0, 2, 2])
    assert m.speed_histogram(edges) == pytest.approx(expected, abs=1e-12), f"bins {edges}"


def test_flat_interval_on_an_inner_edge_belongs_to_the_upper_bin():
    m = mission([0, 4], [1.0, 1.0])
    assert m.speed_histogram([0, 1, 2]).tolist() == [0.0, 1.0], "bins are [lo, hi)"


def test_standstill_share_counts_only_flat_zero_intervals():
    # 5 s at rest, then a 5 s ramp 0->1 (not standstill), then 5 s at 1 m/s.
    m = mission([0, 5, 10, 15], [0, 0, 1, 1])
    assert m.standstill_share == pytest.approx(5 / 15), "only the flat zero interval"


@pytest.mark.parametrize("kwargs, message", [
    (dict(t=[0], v=[1]), "has 1 sample: a mission needs at least 2 samples (a plan needs a duration)"),
    (dict(t=[], v=[]), "has 0 samples"),
    (dict(t=[0, 1, 1], v=[0, 1, 1]), "time_s[2] = 1.0: must be greater than the previous time 1.0"),
    (dict(t=[0, 2, 1], v=[0, 1, 1]), "time_s[2] = 1.0: must be greater"),
    (dict(t=[0, np.inf], v=[0, 1]), "time_s[1] = inf: must be a finite number"),
    (dict(t=[0, 1], v=[0, np.nan]), "speed_m_s[1] = nan: must be a finite number >= 0"),
    (dict(t=[0, 1], v=[-0.5, 1]), "speed_m_s[0] = -0.5: must be a finite number >= 0"),
    (dict(t=[0, 1], v=[0, 1], grade=[0, 150]), "grade_percent[1] = 150.0: must be a finite number within +-100"),
    (dict(t=[0, 1], v=[0, 1], terrain=["asphalt", "as falt"]),
     "terrain[1] = 'as falt': must be a terrain name of lower-case letters, digits and _"),
    (dict(t=[0, 1], v=[0, 1, 2]), "speed_m_s has 3 values for 2 times"),
    (dict(t=[[0, 1]], v=[0, 1]), "time_s must be one-dimensional"),
    (dict(t=[0, "x"], v=[0, 1]), "time_s must be a sequence of numbers"),
])
def test_invalid_missions_say_what_and_where(kwargs, message):
    with pytest.raises(InputError) as e:
        mission(kwargs["t"], kwargs["v"], kwargs.get("terrain"), kwargs.get("grade"))
    assert message in str(e.value), str(e.value)


def test_terrain_given_as_one_string_is_refused():
    with pytest.raises(InputError, match="one name per sample"):
        Mission(name="m", time_s=[0, 1], speed_m_s=[0, 1], terrain="asphalt")


def test_terrain_names_are_canonicalised():
    m = mission([0, 1], [0, 1], terrain=[" Grass", "TILE"])
    assert m.terrain.tolist() == ["grass", "tile"], "Table I spelling"
    assert m.terrains_used == ("grass", "tile"), "in order of appearance"


@pytest.mark.parametrize("field", ["time_s", "speed_m_s", "grade_percent", "terrain"])
def test_arrays_are_read_only_copies(field):
    t = np.array([0.0, 1.0])
    m = Mission(name="m", time_s=t, speed_m_s=[0, 1], terrain=["asphalt", "asphalt"])
    t[1] = 99.0
    assert m.time_s[1] == 1.0, "the mission copies its input"
    with pytest.raises(ValueError):
        getattr(m, field)[0] = getattr(m, field)[1]


def test_mission_is_frozen():
    m = mission([0, 1], [0, 1])
    with pytest.raises(AttributeError):
        m.name = "other"


def test_repeat_merges_equal_end_and_start_speeds():
    m = mission([0, 1, 2], [0, 1, 0]).repeat(3)
    assert m.time_s.tolist() == [0, 1, 2, 3, 4, 5, 6], "end at 0 joins start at 0"
    assert m.speed_m_s.tolist() == [0, 1, 0, 1, 0, 1, 0]
    assert m.distance_m == 3.0, "three times 1 m"


def test_repeat_joins_different_speeds_over_one_median_period():
    m = mission([0, 1, 2], [1, 2, 3]).repeat(2)
    # The second copy starts one median period (1 s) after the first ends.
    assert m.time_s.tolist() == [0, 1, 2, 3, 4, 5]
    assert m.speed_m_s.tolist() == [1, 2, 3, 1, 2, 3]


@pytest.mark.parametrize("n", [0, -1, 1.5, True, "2"])
def test_repeat_needs_a_positive_integer(n):
    with pytest.raises(InputError, match="repeat count"):
        mission([0, 1], [0, 1]).repeat(n)


def test_resampled_interpolates_speed_and_drops_the_short_tail():
    m = mission([0, 10], [0, 10]).resampled(3)
    assert m.time_s.tolist() == [0, 3, 6, 9], "uniform grid; the last 1 s is shorter than dt"
    assert m.speed_m_s.tolist() == [0, 3, 6, 9], "v = t on this ramp"


def test_resampled_holds_terrain_and_grade_forward():
    m = mission([0, 2, 4], [1, 1, 1], terrain=["asphalt", "grass", "dirt"], grade=[0, 5, -5]).resampled(1)
    assert m.terrain.tolist() == ["asphalt", "asphalt", "grass", "grass", "dirt"]
    assert m.grade_percent.tolist() == [0, 0, 5, 5, -5]


@pytest.mark.parametrize("dt", [0, -1, np.nan, np.inf, 11])
def test_resampled_rejects_bad_periods(dt):
    with pytest.raises(InputError, match="dt_s"):
        mission([0, 10], [0, 10]).resampled(dt)


def test_equality_compares_arrays():
    assert mission([0, 1], [0, 1]) == mission([0, 1], [0, 1])
    assert mission([0, 1], [0, 1]) != mission([0, 1], [0, 2])


@pytest.mark.parametrize("step", [5e-324, 1e-300, 1e-9, 9.99e-7])
def test_time_steps_below_the_minimum_are_rejected_by_index(step):
    with pytest.raises(InputError) as e:
        mission([-1.0, 0.0, step, 3.0], [0, 1, 1, 1])
    assert f"time_s[2] = {step!r}: must be at least 1e-06 s (the shortest time step) after the previous time 0.0" \
        in str(e.value)


def test_the_minimum_time_step_itself_is_accepted():
    from cvtplan.missions.mission import MIN_TIME_STEP_S
    assert MIN_TIME_STEP_S == 1e-6
    assert mission([0.0, 1e-6, 1.0], [0, 0, 1]).sample_count == 3


@pytest.mark.parametrize("dt", [1e-7, 5e-324])
def test_resampled_rejects_periods_below_the_minimum_step(dt):
    with pytest.raises(InputError, match=r"dt_s = .*must be a finite number >= 1e-06 s"):
        mission([0, 10], [0, 10]).resampled(dt)


def test_a_terrain_name_neither_table_i_nor_the_parameters_define_is_refused_where_they_meet(tmp_path, capsys):
    """Any well-formed name loads (a parameter file may define it as [terrain.NAME]); planning
    it without such a table is exit 2, naming the mission, the time and the near names, and
    with the table it plans on the file's constants."""
    from cvtplan.cli.main import main

    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s,terrain\n0,0,asphalt\n5,1,asfalt\n10,1,asfalt\n")
    assert main(["plan", str(m), "-q"]) == 2
    err = capsys.readouterr().err
    assert "mission 'm', terrain at t = 5 s: unknown terrain 'asfalt' (did you mean 'asphalt'" in err, err
    p = tmp_path / "p.toml"
    p.write_text("[terrain.asfalt]\nk_m_s2 = 1.18\nb_m2_s3 = 0.15\n")
    js, js2 = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["plan", str(m), "--params", str(p), "--json", str(js), "-q"]) == 0
    m.write_text("time_s,speed_m_s,terrain\n0,0,asphalt\n5,1,asphalt\n10,1,asphalt\n")
    assert main(["plan", str(m), "--json", str(js2), "-q"]) == 0
    import json
    a, b = json.loads(js.read_text()), json.loads(js2.read_text())
    assert a["direct"]["battery_energy_J"] == pytest.approx(b["direct"]["battery_energy_J"], rel=1e-12)

"""Histogram synthesis (missions/synth.py): the time-weighted histogram of the result,
measured by Mission.speed_histogram, matches the target; acceleration stays bounded."""
import numpy as np
import pytest

from cvtplan.messages.errors import InputError
from cvtplan.missions import SpeedHistogram, parse_toml, synthesize, to_toml_text

CASES = {
    "eod-like": ([0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.4], [28, 20, 11, 6, 4, 3, 2, 1], 25.0),
    "two bins": ([0, 1, 2], [70, 30], 0.0),
    "fast heavy": ([0, 0.5, 1.0, 1.5, 2.0], [10, 10, 20, 50], 10.0),
    "empty bin": ([0, 0.2, 0.4, 1.0, 2.4], [40, 0, 30, 10], 20.0),
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_one_hour_histogram_matches_within_one_point(case, seed):
    edges, percents, stand = CASES[case]
    m = synthesize(edges, percents, 3600.0, 0.5, seed=seed, standstill_percent=stand)
    shares = 100 * m.speed_histogram(edges)
    expected = np.array(percents, dtype=float)
    expected[0] += stand  # Mission.speed_histogram puts standstill in the bin starting at 0
    assert np.abs(shares - expected).max() < 1.0, f"{case}: {shares.round(2)} vs {expected}"
    assert shares.sum() == pytest.approx(100.0), "every moment is in some bin"
    assert abs(100 * m.standstill_share - stand) < 1.0, "standstill share"
    assert m.duration_s == pytest.approx(3600.0, abs=0.01), "duration to 10 ms"


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("accel", [0.2, 0.5, 2.0])
def test_acceleration_never_exceeds_the_limit(case, accel):
    edges, percents, stand = CASES[case]
    m = synthesize(edges, percents, 3600.0, accel, seed=3, standstill_percent=stand)
    a = np.abs(np.diff(m.speed_m_s) / np.diff(m.time_s))
    assert a.max() <= accel * (1 + 1e-9), f"max |a| {a.max()} m/s^2"
    assert a.max() >= accel * (1 - 1e-9), "the ramps are at the limit"


def test_speeds_stay_within_the_bins():
    edges, percents, stand = CASES["eod-like"]
    m = synthesize(edges, percents, 1800.0, 0.5, standstill_percent=stand)
    assert m.speed_m_s.min() == 0.0 and m.max_speed_m_s < 2.4, "within 0..2.4 m/s"


def test_with_standstill_it_starts_and_ends_at_rest():
    m = synthesize([0, 1, 2], [50, 40], 600.0, 0.5, standstill_percent=10, seed=5)
    assert m.speed_m_s[0] == 0.0 and m.speed_m_s[-1] == 0.0


def test_same_seed_same_mission_other_seed_other_mission():
    args = ([0, 1, 2], [60, 40], 900.0, 0.5)
    assert synthesize(*args, seed=4) == synthesize(*args, seed=4)
    assert not np.array_equal(synthesize(*args, seed=4).speed_m_s, synthesize(*args, seed=5).speed_m_s)


def test_several_terrains_are_drawn_per_dwell_and_stops_keep_theirs():
    m = synthesize([0, 1, 2], [50, 30], 3600.0, 0.5, standstill_percent=20, seed=2,
                   terrain=["asphalt", "grass", "Dirt"])
    assert set(m.terrains_used) == {"asphalt", "grass", "dirt"}
    segs = m.segment_plan.segments
    for before, seg in zip(segs, segs[1:], strict=False):
        if seg.speed_m_s == 0:
            assert seg.terrain == before.terrain, "a stop keeps the terrain it stopped on"


def test_synthesised_mission_saves_and_reloads_as_toml():
    m = synthesize([0, 1, 2], [60, 40], 600.0, 0.5, seed=1, name="s")
    back = parse_toml(to_toml_text(m), "s.toml")
    assert back == m
    assert "Target histogram" in m.description and "Achieved" in m.description


@pytest.mark.parametrize("kwargs, message", [
    (dict(percents=[50, 40]), "add up to 90: they must add up to 100"),
    (dict(percents=[50, 50], standstill_percent=5), "add up to 105"),
    (dict(bin_edges_m_s=[0.1, 1, 2]), "must start at 0"),
    (dict(bin_edges_m_s=[0, 2, 1]), "increase strictly"),
    (dict(bin_edges_m_s=[0, 1, float("nan")]), "bin_edges_m_s[2] = nan: must be"),
    (dict(percents=[100]), "percents: 1 values for 2 bins"),
    (dict(percents=[-10, 110]), "percents[0] = -10: must be a finite number >= 0"),
    (dict(duration_s=0), "duration_s = 0: must be a finite number > 0"),
    (dict(accel_limit_m_s2=float("inf")), "accel_limit_m_s2 = inf: must be"),
    (dict(seed=-1), "seed = -1: must be an integer >= 0"),
    (dict(terrain="lava!"), "terrain = 'lava!': must be a terrain name of lower-case letters"),
    (dict(terrain=[]), "give at least one Table I terrain"),
    (dict(duration_s=3.0), "too short"),
    (dict(duration_s=1e9), "more than 2000000 samples"),
    (dict(duration_s=1e12), "duration_s = 1000000000000.0: must be a finite number > 0 and <= 1e+10 s"),
    (dict(bin_edges_m_s=[0, 1e308]), "bin_edges_m_s[1] = 1e+308: must be a finite number >= 0 and <= 100 m/s"),
    (dict(bin_edges_m_s=[0, 1, 100.5]), "bin_edges_m_s[2] = 100.5: must be a finite number >= 0 and <= 100 m/s"),
    (dict(accel_limit_m_s2=1e4), "accel_limit_m_s2 = 10000.0: must be a finite number > 0 and <= 1000 m/s^2"),
    (dict(mean_dwell_s=1e300), "mean_dwell_s = 1e+300: must be a finite number >= 0.1 and <= 1e+10 s"),
    (dict(mean_dwell_s=5e-324), "mean_dwell_s = 5e-324: must be a finite number >= 0.1"),
    (dict(duration_s=1e9, sample_period_s=1e4, mean_dwell_s=0.1, min_dwell_s=0.1),
     "mean_dwell_s = 0.1: 10000000000 dwells in duration_s = 1e+09, more than 2000000; raise mean_dwell_s"),
    (dict(min_dwell_s=1e300), "min_dwell_s = 1e+300: must be a finite number >= 0.1 and <= 1e+10"),
    # 0.2 m/s (the narrowest gap between the two bins' dwell speeds) at 1e-5 m/s^2 takes 20000 s.
    (dict(accel_limit_m_s2=1e-5), "raise accel_limit_m_s2 or duration_s"),
])
def test_bad_arguments_are_input_errors(kwargs, message):
    args = dict(bin_edges_m_s=[0, 1, 2], percents=[60, 40], duration_s=600.0, accel_limit_m_s2=0.5)
    args.update(kwargs)
    with pytest.raises(InputError) as e:
        synthesize(**args)
    assert message in str(e.value), str(e.value)


def test_rounded_percent_tables_are_accepted():
    h = SpeedHistogram((0.0, 1.0, 2.0), (33.33, 33.33), 33.33)
    assert h.standstill_percent == 33.33, "99.99 is within the 0.1 tolerance"

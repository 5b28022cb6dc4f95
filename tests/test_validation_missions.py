"""Mission input at the edges: speeds and times are capped (missions.mission.MAX_SPEED_M_S,
MAX_ABS_TIME_S) so that no arithmetic on user data overflows; every reader names
file:line:column or the key; no numpy warning is ever raised (filterwarnings = error)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission, load_mission, parse_csv, parse_toml, synthesize
from cvtplan.missions.importer import log_to_mission
from cvtplan.missions.mission import MAX_ABS_TIME_S, MAX_SPEED_M_S
from cvtplan.missions.table import read_table

SEG = '[[segment]]\nduration_s = 10\nspeed_m_s = 1\nterrain = "asphalt"\n'


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_caps_are_physical():
    assert MAX_SPEED_M_S == 100.0, "360 km/h: no ground robot drives faster"
    assert MAX_ABS_TIME_S == 1e10, "about 317 years, room for Unix time stamps in seconds"


# ---------------------------------------------------------------------------- CSV
@pytest.mark.parametrize("text, message", [
    ("time_s,speed_m_s\n0,0\n1,1e308\n",
     "f.csv:3:2: value '1e308' in column speed_m_s: must be a finite number >= 0 and <= 100 m/s"),
    ("time_s,speed_m_s\n0,100.000001\n1,1\n", "f.csv:2:2: value '100.000001' in column speed_m_s: must be"),
    ("time_s,speed_m_s\n-1e308,0\n1e308,1\n",
     "f.csv:2:1: value '-1e308' in column time_s: must be a finite number within +-1e+10 s"),
    ("time_s,speed_m_s\n0,0\n1e300,1\n", "f.csv:3:1: value '1e300' in column time_s: must be"),
    ("time_s,speed_m_s\n0,0\n10000000001,1\n", "f.csv:3:1: value '10000000001' in column time_s"),
])
def test_csv_beyond_the_caps_names_line_and_column(text, message):
    with pytest.raises(InputError) as e:
        parse_csv(text, "f.csv")
    assert message in str(e.value), str(e.value)


def test_csv_at_the_caps_is_accepted_and_stays_finite():
    m = parse_csv("time_s,speed_m_s\n-1e10,100\n1e10,100\n", "f.csv")
    assert m.distance_m == 100.0 * 2e10 and math.isfinite(m.duration_s)
    assert m.speed_histogram([0, 50, 100]).tolist() == [0.0, 1.0]


def test_plan_of_a_csv_with_a_huge_speed_is_one_line_without_warnings(tmp_path, capsys):
    path = tmp_path / "big.csv"
    path.write_text("time_s,speed_m_s\n0,0\n1,1e308\n2,1e308\n")
    rc, _, err = run(["plan", str(path), "--json", str(tmp_path / "p.json")], capsys)
    assert rc == 2 and err.count("\n") == 1 and "Warning" not in err, err
    assert "big.csv:3:2: value '1e308' in column speed_m_s" in err
    assert not (tmp_path / "p.json").exists()


# ---------------------------------------------------------------------------- the Mission type
@pytest.mark.parametrize("t, v, message", [
    ([0, 1], [0, 1e308], "speed_m_s[1] = 1e+308: must be a finite number >= 0 and <= 100 m/s"),
    ([0, 1e300], [0, 1], "time_s[1] = 1e+300: must be a finite number within +-1e+10 s"),
    ([-1e308, 1e308], [0, 1], "time_s[0] = -1e+308: must be"),
])
def test_mission_beyond_the_caps(t, v, message):
    with pytest.raises(InputError) as e:
        Mission(name="m", time_s=t, speed_m_s=v, terrain=["asphalt"] * 2)
    assert message in str(e.value), str(e.value)


@pytest.mark.parametrize("dt", [5e-324, 1e-300, 1e-9])
def test_resampling_to_a_tiny_period_is_an_input_error(dt):
    m = Mission(name="m", time_s=[0, 10], speed_m_s=[0, 1], terrain=["asphalt"] * 2)
    with pytest.raises(InputError, match=r"dt_s = .*(more than 2000000 samples|must be a finite number >= 1e-06 s)"):
        m.resampled(dt)


# ---------------------------------------------------------------------------- TOML segments
@pytest.mark.parametrize("text, message", [
    (SEG.replace("speed_m_s = 1", "speed_m_s = 101"),
     "f.toml: segment[1].speed_m_s = 101: must be a finite number >= 0 and <= 100 m/s"),
    (SEG.replace("speed_m_s = 1", "speed_m_s = 1e308"), "segment[1].speed_m_s = 1e+308: must be"),
    (SEG.replace("duration_s = 10", "distance_m = 1e13"),
     "segment[1].distance_m = 10000000000000.0: must be a finite number > 0 and <= 1e+12 m"),
    (SEG.replace("duration_s = 10", "duration_s = 2e10"),
     "segment[1].duration_s = 20000000000.0: must be a finite number > 0 and <= 1e+10 s"),
    ("accel_limit_m_s2 = 1e300\n" + SEG, "f.toml: accel_limit_m_s2 = 1e+300: must be a finite number > 0 and <= 1000"),
    ("sample_period_s = 1e11\n" + SEG, "f.toml: sample_period_s = 100000000000.0: must be a finite number > 0"),
    # a slow distance segment: 1e9 m at 0.01 m/s would take 1e11 s
    (SEG.replace("duration_s = 10", "distance_m = 1e9").replace("speed_m_s = 1", "speed_m_s = 0.01"),
     "segment[1]: the mission would last 1e+11 s by its end: at most 1e+10 s"),
])
def test_toml_beyond_the_caps_names_the_key(text, message):
    with pytest.raises(InputError) as e:
        parse_toml(text, "f.toml")
    assert message in str(e.value), str(e.value)


# ---------------------------------------------------------------------------- robot logs
@pytest.mark.parametrize("text, kwargs, message", [
    ("t,v\n0,0\n1,1e308\n", {}, "log.csv:3:2: value '1e308' in column v: must be a finite number within +-100 m/s"),
    ("t,v\n0,0\n1,-101\n", {}, "log.csv:3:2: value '-101' in column v: must be"),
    ("t,v\n-1e308,0\n1e308,1\n", {}, "log.csv:2:1: value '-1e308' in column t: must be a finite number within +-1e+10 s"),
    ("t,v\n0,0\n1,1\n", dict(sample_period_s=5e-324), "sample period 4.94066e-324 s: more than 2000000 samples"),
    ("t,v\n0,0\n1,1\n", dict(sample_period_s=1e300), "sample period (--dt) = 1e+300: must be a finite number > 0"),
])
def test_log_beyond_the_caps(text, kwargs, message):
    table = read_table(text, "log.csv")
    args = dict(terrain="asphalt", terrain_col=None, sample_period_s=None, name="log")
    args.update(kwargs)
    with pytest.raises(InputError) as e:
        log_to_mission(table, "t", ["v"], **args)
    assert message in str(e.value), str(e.value)


def test_import_cli_of_a_huge_speed_writes_nothing(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("t,vl,vr\n0,0,0\n1,1e308,1e308\n2,1,1\n")
    out = tmp_path / "m.csv"
    rc, _, err = run(["mission", "import", str(log), "--time-col", "t", "--speed-cols", "vl,vr",
                      "--terrain", "asphalt", "--out", str(out)], capsys)
    assert rc == 2 and err.count("\n") == 1 and "value '1e308' in column vl" in err, err
    assert not out.exists()


# ---------------------------------------------------------------------------- synthesis
SYNTH = ["mission", "synth", "--percents", "100", "--duration-s", "100", "--accel-limit", "0.5"]


@pytest.mark.parametrize("bins, message", [
    ("0,1e308", "--bins 0,1e308: item 2 '1e308': must be a finite number >= 0 and <= 100 m/s"),
    ("0,inf", "--bins 0,inf: item 2 'inf': must be"),
    ("0,101", "--bins 0,101: item 2 '101': must be"),
])
def test_synth_bins_beyond_the_speed_cap(tmp_path, capsys, bins, message):
    out = tmp_path / "s.toml"
    rc, _, err = run(SYNTH + ["--bins", bins, "--out", str(out)], capsys)
    assert rc == 2 and message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == [], "no output file"


def test_synth_api_bins_beyond_the_speed_cap():
    with pytest.raises(InputError, match=r"bin_edges_m_s\[1\] = 1e\+308: must be a finite number >= 0 and <= 100"):
        synthesize([0, 1e308], [100], 100.0, 0.5)


def test_synth_up_to_the_cap_is_finite(tmp_path, capsys):
    out = tmp_path / "s.csv"
    rc, stdout, err = run(SYNTH[:2] + ["--bins", "0,100", "--percents", "100", "--duration-s", "600",
                                       "--accel-limit", "10", "--out", str(out)], capsys)
    assert rc == 0, err
    m = load_mission(out)
    assert m.max_speed_m_s <= 100 and math.isfinite(m.distance_m) and "inf m" not in stdout


# ---------------------------------------------------------------------------- any cell, no warning
cell_numbers = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [1e308, -1e308, 1.7976931348623157e308, 5e-324, 1e10, -1e10, 100.0, 100.0000001])


@given(st.lists(cell_numbers, min_size=2, max_size=6), st.lists(cell_numbers, min_size=2, max_size=6))
@settings(max_examples=300, deadline=None)
def test_any_csv_numbers_give_a_mission_or_an_input_error(times, speeds):
    n = min(len(times), len(speeds))
    text = "time_s,speed_m_s\n" + "".join(f"{t!r},{v!r}\n" for t, v in zip(times[:n], speeds[:n], strict=True))
    try:
        m = parse_csv(text, "f.csv")
    except InputError as e:
        assert "\n" not in str(e)
        return
    for value in (m.duration_s, m.distance_m, m.max_speed_m_s, m.standstill_share):
        assert math.isfinite(value)
    assert np.all(np.isfinite(m.speed_histogram([0, 1, 100])))

"""Mission CSV files (missions/csv_format.py): reading, errors with file:line:column,
exact round trips, and fuzzing (every input is a Mission or an InputError)."""
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cvtplan.messages.errors import InputError
from cvtplan.missions import DEFAULT_TERRAIN, Mission, load_csv, parse_csv, save_csv, to_csv_text
from cvtplan.missions.mission import MIN_TIME_STEP_S
from cvtplan.models.terrain import TERRAINS

HEADER = "time_s,speed_m_s\n"


def test_minimal_file_defaults_to_asphalt_and_level_ground():
    m = parse_csv(HEADER + "0,0\n10,2\n", "ramp.csv")
    assert m.name == "ramp", "name from the file name"
    assert m.terrain.tolist() == ["asphalt", "asphalt"] and DEFAULT_TERRAIN == "asphalt"
    assert m.grade_percent.tolist() == [0.0, 0.0]
    assert m.distance_m == 10.0, "0 -> 2 m/s over 10 s"


def test_columns_in_any_order_with_terrain_and_grade():
    m = parse_csv("grade_percent,terrain,speed_m_s,time_s\n5,Grass,1,0\n-5,dirt,1,2\n", "x.csv")
    assert m.time_s.tolist() == [0, 2] and m.speed_m_s.tolist() == [1, 1]
    assert m.terrain.tolist() == ["grass", "dirt"], "terrain names ignore case"
    assert m.grade_percent.tolist() == [5, -5]


def test_blank_lines_bom_crlf_and_quotes_are_accepted():
    text = '\ufeff"time_s","speed_m_s"\r\n\r\n"0", 1\r\n  \r\n1.5e0,2\r\n\r\n'
    m = parse_csv(text.encode("utf-8"), "x.csv")
    assert m.time_s.tolist() == [0, 1.5] and m.speed_m_s.tolist() == [1, 2]


@pytest.mark.parametrize("text, message", [
    (HEADER + "0,1\n1,-1\n", "f.csv:3:2: value '-1' in column speed_m_s: must be a finite number >= 0"),
    (HEADER + "0,1\n1,1e400\n", "f.csv:3:2: value '1e400' in column speed_m_s: must be a finite number >= 0"),
    (HEADER + "0,1\n1,nan\n", "f.csv:3:2: value 'nan' in column speed_m_s"),
    (HEADER + "0,1\n1,inf\n", "f.csv:3:2: value 'inf' in column speed_m_s"),
    (HEADER + "0,1\n1,1_0\n", "f.csv:3:2: value '1_0' in column speed_m_s"),
    (HEADER + "0,1\n1,\n", "f.csv:3:2: value '' in column speed_m_s"),
    (HEADER + "0,1\nx,1\n", "f.csv:3:1: value 'x' in column time_s: must be a finite number"),
    (HEADER + "0,1\n-1e400,1\n", "f.csv:3:1: value '-1e400' in column time_s: must be a finite number"),
    (HEADER + "0,1\n0,1\n", "f.csv:3:1: value '0' in column time_s: must be greater than the previous time 0 (line 2)"),
    (HEADER + "0,1\n5e-324,1\n", "f.csv:3:1: value '5e-324' in column time_s: must be at least 1e-06 s "
                                  "(the shortest time step) after the previous time 0 (line 2)"),
    (HEADER + "0,1\n1,1\n1.0000000001,1\n", "f.csv:4:1: value '1.0000000001' in column time_s: must be at least "
                                              "1e-06 s (the shortest time step) after the previous time 1 (line 3)"),
    (HEADER + "0,1\n1e-300,1\n", "f.csv:3:1: value '1e-300' in column time_s: must be at least 1e-06 s"),
    (HEADER + "\n0,1\n\n5,1\n\n4,1\n", "f.csv:7:1: value '4' in column time_s: must be greater than the previous time 5 (line 5)"),
    (HEADER + "0,1\n1,1,asphalt\n", "f.csv:3: 3 values, expected 2 (time_s,speed_m_s)"),
    (HEADER + "0,1\n1\n", "f.csv:3: 1 values, expected 2"),
    ("time_s,speed_m_s,terrain\n0,1,asphalt\n1,1,as-falt\n",
     "f.csv:3:3: value 'as-falt' in column terrain: must be a terrain name of lower-case letters, digits and _"),
    ("time_s,speed_m_s,terrain\n0,1,asphalt\n1,1,\n", "f.csv:3:3: value '' in column terrain"),
    ("time_s,speed_m_s,grade_percent\n0,1,0\n1,1,101\n",
     "f.csv:3:3: value '101' in column grade_percent: must be a finite number within +-100"),
    ("time_s,speed_m_s,grade_percnt\n0,1,0\n", "f.csv:1:3: unknown column 'grade_percnt' (did you mean 'grade_percent'?)"),
    ("time_s,speed\n0,1\n", "f.csv:1:2: unknown column 'speed' (did you mean 'speed_m_s'"),
    ("time_s,time_s\n0,1\n", "f.csv:1:2: column 'time_s' appears twice"),
    ("time_s,,speed_m_s\n0,1,1\n", "f.csv:1:2: empty column name"),
    ("time_s\n0\n1\n", "f.csv:1: the header lacks the required column 'speed_m_s'"),
    ("0,1\n1,2\n", "f.csv:1:1: unknown column '0'"),
    ("", "f.csv: empty file: expected a header line"),
    ("\n\n  \n", "f.csv: empty file"),
    (HEADER, "f.csv: 0 data rows: a mission needs at least 2 samples (a plan needs a duration)"),
    (HEADER + "0,1\n", "f.csv: 1 data row: a mission needs at least 2 samples (a plan needs a duration)"),
    (HEADER + '0,"1\n', "f.csv:2: not valid CSV"),
])
def test_bad_csv_names_file_line_and_column(text, message):
    with pytest.raises(InputError) as e:
        parse_csv(text, "f.csv")
    assert message in str(e.value), str(e.value)


@pytest.mark.parametrize("data, message", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "f.csv:1: not UTF-8 text (byte 0x89 at offset 0)"),
    (b"time_s,speed_m_s\n0,1\n1,\xff\n", "f.csv:3: not UTF-8 text (byte 0xff at offset 23)"),
    (b"time_s,speed_m_s\n0,1\n1,\x002\n", "f.csv:3: contains a NUL byte"),
])
def test_binary_input_is_a_clean_error(data, message):
    with pytest.raises(InputError) as e:
        parse_csv(data, "f.csv")
    assert message in str(e.value), str(e.value)


def test_missing_file_and_folder_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_csv(tmp_path / "absent.csv")
    folder = tmp_path / "dir.csv"
    folder.mkdir()
    with pytest.raises(InputError, match="is a folder"):
        load_csv(folder)


# -- exact round trip ---------------------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def missions(draw):
    # the whole accepted range: |time| <= 1e10 s, speeds 0..100 m/s (missions.mission)
    # consecutive times at least MIN_TIME_STEP_S apart (the greedy subsequence of a sorted draw)
    raw = sorted(draw(st.lists(st.floats(-1e10, 1e10, allow_nan=False), min_size=2, max_size=40, unique=True)))
    times = [raw[0]]
    for x in raw[1:]:
        if x - times[-1] >= MIN_TIME_STEP_S:
            times.append(x)
    assume(len(times) >= 2)
    n = len(times)
    speeds = draw(st.lists(st.floats(0, 100, allow_nan=False) | st.just(-0.0), min_size=n, max_size=n))
    grades = draw(st.none() | st.lists(st.floats(-100, 100, allow_nan=False), min_size=n, max_size=n))
    terrain = draw(st.lists(st.sampled_from(sorted(TERRAINS)), min_size=n, max_size=n))
    return Mission(name="rt", time_s=sorted(times), speed_m_s=speeds, terrain=terrain, grade_percent=grades)


def _bits(a):
    return np.asarray(a).tobytes()


@given(missions())
@settings(max_examples=200, deadline=None)
def test_csv_round_trip_is_bit_exact(m):
    back = parse_csv(to_csv_text(m), "rt.csv")
    for field in ("time_s", "speed_m_s", "grade_percent"):
        assert _bits(getattr(back, field)) == _bits(getattr(m, field)), f"{field} bit-identical"
    assert back.terrain.tolist() == m.terrain.tolist()


@given(missions())
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_save_csv_then_load_csv_is_bit_exact(tmp_path, m):
    path = tmp_path / "rt.csv"
    save_csv(m, path)
    back = load_csv(path)
    assert _bits(back.time_s) == _bits(m.time_s) and _bits(back.speed_m_s) == _bits(m.speed_m_s)
    assert _bits(back.grade_percent) == _bits(m.grade_percent)


def test_level_mission_is_written_without_a_grade_column():
    m = parse_csv(HEADER + "0,0\n1,0.1\n", "x.csv")
    assert to_csv_text(m) == "time_s,speed_m_s,terrain\n0.0,0.0,asphalt\n1.0,0.1,asphalt\n"


def test_save_is_atomic_when_the_rename_fails(tmp_path, monkeypatch):
    m = parse_csv(HEADER + "0,0\n1,0.1\n", "x.csv")
    target = tmp_path / "out.csv"

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(InputError, match="cannot write"):
        save_csv(m, target)
    assert list(tmp_path.iterdir()) == [], "neither the target nor a temporary file is left"


# -- fuzzing: a Mission or an InputError, never anything else -----------------------------
def _mission_or_input_error(data):
    try:
        result = parse_csv(data, "fuzz.csv")
    except InputError:
        return None
    assert isinstance(result, Mission)
    return result


@given(st.binary(max_size=400))
@settings(max_examples=300, deadline=None)
def test_fuzz_binary(data):
    _mission_or_input_error(data)


cells = st.sampled_from(["0", "1", "-1", "1e400", "-1e400", "nan", "inf", "NaN", "1e-320", "0.5",
                         "1e308", "asphalt", "Grass", "", " ", '"', '"1"', "x", "\x00", "\ud800",
                         "9" * 400, "1.7976931348623157e308", "+2", ".5", "5.", "1e", "--1"])
headers = st.lists(st.sampled_from(["time_s", "speed_m_s", "terrain", "grade_percent", "speed", "",
                                    "time_s "]), min_size=0, max_size=5)


@given(headers, st.lists(st.lists(cells, max_size=5), max_size=8),
       st.sampled_from([",", ";", "\t"]), st.sampled_from(["\n", "\r\n", "\r"]), st.integers(0, 200))
@settings(max_examples=500, deadline=None)
def test_fuzz_structured_and_truncated(header, rows, sep, eol, cut):
    text = eol.join([sep.join(header)] + [sep.join(r) for r in rows]) + eol
    _mission_or_input_error(text)
    _mission_or_input_error(text[:cut])


@given(missions(), st.integers(0, 2000), st.binary(min_size=1, max_size=3))
@settings(max_examples=200, deadline=None)
def test_fuzz_corrupted_valid_files(m, position, junk):
    data = to_csv_text(m).encode()
    position %= len(data)
    _mission_or_input_error(data[:position])
    _mission_or_input_error(data[:position] + junk + data[position + len(junk):])

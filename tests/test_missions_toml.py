"""Mission TOML segment files (missions/toml_format.py, missions/segments.py): shaping by
acceleration with hand-computed durations and distances, errors naming the key, round
trips, and fuzzing."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission, Segment, SegmentPlan, parse_csv, parse_toml, save_toml, to_toml_text
from cvtplan.models.terrain import TERRAINS

STOP_GO_STOP = """
name = "stop-go-stop"
accel_limit_m_s2 = 0.5

[[segment]]
duration_s = 10
speed_m_s = 0
terrain = "asphalt"

[[segment]]
distance_m = 100
speed_m_s = 2.0
terrain = "grass"
grade_percent = 3

[[segment]]
duration_s = 10
speed_m_s = 0
terrain = "dirt"
"""


def test_distance_segment_includes_its_ramp():
    m = parse_toml(STOP_GO_STOP, "sgs.toml")
    # Ramp 0 -> 2 m/s at 0.5 m/s^2: 4 s and 4 m; the other 96 m at 2 m/s take 48 s, so the
    # segment lasts 52 s.  The stop ramps 2 -> 0 in 4 s over 4 m inside its 10 s.
    assert m.duration_s == pytest.approx(10 + 52 + 10, abs=1e-12), "10 + (4 + 48) + 10 s"
    assert m.distance_m == pytest.approx(100 + 4, abs=1e-12), "the segment's 100 m + the stop's 4 m ramp"
    assert [t.duration_s for t in m.segment_plan.timings] == pytest.approx([10, 52, 10])


def test_breakpoints_are_samples_and_the_grid_is_one_second():
    m = parse_toml(STOP_GO_STOP, "sgs.toml")
    assert m.time_s.tolist() == [float(k) for k in range(73)], "breakpoints 10, 14, 62, 66, 72 are on the grid"
    # Ramp from t = 10 s at 0.5 m/s^2, the cruise from 14 s, the deceleration from 62 s.
    assert m.speed_m_s[10:15].tolist() == [0, 0.5, 1.0, 1.5, 2.0]
    assert m.speed_m_s[62:67].tolist() == [2.0, 1.5, 1.0, 0.5, 0.0]


def test_the_ramp_is_on_the_new_segments_terrain_and_grade():
    m = parse_toml(STOP_GO_STOP, "sgs.toml")
    assert m.terrain[9:12].tolist() == ["asphalt", "grass", "grass"], "boundary sample at 10 s takes the new segment"
    assert m.grade_percent[9:12].tolist() == [0, 3, 3]
    assert m.terrain[62:64].tolist() == ["dirt", "dirt"], "the deceleration is on the stop's terrain"


def test_off_grid_breakpoints_are_kept_exactly():
    text = """
accel_limit_m_s2 = 0.4
sample_period_s = 1.0
[[segment]]
duration_s = 2.5
speed_m_s = 0
terrain = "tile"
[[segment]]
duration_s = 5
speed_m_s = 1.0
terrain = "tile"
"""
    m = parse_toml(text, "off.toml")
    # Ramp 0 -> 1 m/s at 0.4 m/s^2 lasts 2.5 s: from 2.5 s to 5.0 s; the mission ends at 7.5 s.
    # Grid 0..7 s; 2.0 and 3.0 are 0.5 s from 2.5 (kept, >= 0.25 s), 5.0 is a breakpoint.
    assert m.time_s.tolist() == [0, 1, 2, 2.5, 3, 4, 5, 6, 7, 7.5]
    assert m.speed_m_s.tolist() == pytest.approx([0, 0, 0, 0, 0.2, 0.6, 1, 1, 1, 1], abs=1e-15)
    # Distance: the ramp 0.5 * 1 * 2.5 = 1.25 m plus 2.5 s at 1 m/s.
    assert m.distance_m == pytest.approx(1.25 + 2.5, abs=1e-12)


def test_grid_points_too_close_to_a_breakpoint_are_dropped():
    text = """
[[segment]]
duration_s = 3.1
speed_m_s = 1
terrain = "asphalt"
[[segment]]
duration_s = 2
speed_m_s = 1
terrain = "grass"
"""
    m = parse_toml(text, "close.toml")
    # The boundary at 3.1 s is 0.1 s after the grid point 3 s (< 0.25 s): 3 s is dropped;
    # likewise 5 s, 0.1 s before the end at 5.1 s.
    assert m.time_s.tolist() == [0, 1, 2, 3.1, 4, 5.1]


def test_without_accel_limit_a_change_takes_one_sample_period():
    text = """
sample_period_s = 0.5
[[segment]]
duration_s = 10
speed_m_s = 1
terrain = "asphalt"
[[segment]]
distance_m = 30
speed_m_s = 3
terrain = "asphalt"
"""
    m = parse_toml(text, "step.toml")
    # Ramp 1 -> 3 m/s over 0.5 s covers 0.5 * (1 + 3) * 0.5 = 1 m; 29 m at 3 m/s take 29/3 s.
    assert m.duration_s == pytest.approx(10 + 0.5 + 29 / 3, abs=1e-12)
    assert m.distance_m == pytest.approx(10 + 30, abs=1e-12)
    assert m.speed_m_s[(m.time_s > 10) & (m.time_s < 10.5)].size == 0, "the ramp has no inner sample"


def test_first_segment_starts_at_its_speed():
    m = parse_toml('accel_limit_m_s2 = 0.1\n[[segment]]\nduration_s = 3\nspeed_m_s = 0.16\nterrain = "asphalt"\n', "c.toml")
    assert m.speed_m_s.tolist() == [0.16] * 4 and m.distance_m == pytest.approx(0.48)
    assert m.name == "c", "name from the file name when not given"


SEG = '[[segment]]\nduration_s = 10\nspeed_m_s = 1\nterrain = "asphalt"\n'


@pytest.mark.parametrize("text, message", [
    (SEG.replace("speed_m_s = 1", "speed_m_s = -1"), "f.toml: segment[1].speed_m_s = -1: must be a finite number >= 0"),
    (SEG + SEG.replace("speed_m_s = 1", "speed_m_s = nan"), "f.toml: segment[2].speed_m_s = nan: must be a finite number >= 0"),
    (SEG.replace("speed_m_s = 1", "speed_m_s = 1e400"), "segment[1].speed_m_s = inf: must be a finite number >= 0"),
    (SEG.replace("speed_m_s = 1", "speed_m_s = 1" + "0" * 400), "segment[1].speed_m_s = 1000"),
    (SEG.replace("speed_m_s = 1", "speed_m_s = true"), "segment[1].speed_m_s = true: must be a number"),
    (SEG.replace("speed_m_s = 1", 'speed_m_s = "1"'), "segment[1].speed_m_s = '1': must be a number"),
    (SEG.replace("duration_s = 10", "duration_s = 0"), "segment[1].duration_s = 0: must be a finite number > 0"),
    (SEG.replace("duration_s = 10", "duration_s = -inf"), "segment[1].duration_s = -inf: must be a finite number > 0"),
    (SEG + "distance_m = 5\n", "f.toml: segment[1]: give exactly one of duration_s or distance_m (both given)"),
    (SEG.replace("duration_s = 10\n", ""), "segment[1]: give exactly one of duration_s or distance_m (neither given)"),
    (SEG.replace("duration_s = 10", "distance_m = 10").replace("speed_m_s = 1", "speed_m_s = 0"),
     "segment[1].distance_m = 10.0: a distance segment needs speed_m_s > 0"),
    (SEG.replace("speed_m_s", "sped_m_s"), "f.toml: segment[1]: unknown key 'sped_m_s' (did you mean 'speed_m_s'?)"),
    (SEG.replace('terrain = "asphalt"\n', ""), "f.toml: segment[1]: missing terrain"),
    (SEG.replace("speed_m_s = 1\n", ""), "f.toml: segment[1]: missing speed_m_s"),
    (SEG.replace("asphalt", "as-falt"), "segment[1].terrain = 'as-falt': must be a terrain name of lower-case letters"),
    (SEG.replace('"asphalt"', "3"), "segment[1].terrain = 3: must be a string"),
    (SEG + "grade_percent = 150\n", "segment[1].grade_percent = 150: must be a finite number within +-100"),
    ("accel_limit = 0.5\n" + SEG, "f.toml: unknown key 'accel_limit' (did you mean 'accel_limit_m_s2'?)"),
    ("accel_limit_m_s2 = 0\n" + SEG, "f.toml: accel_limit_m_s2 = 0: must be a finite number > 0"),
    ("accel_limit_m_s2 = inf\n" + SEG, "f.toml: accel_limit_m_s2 = inf: must be a finite number > 0"),
    ("accel_limit_m_s2 = 'fast'\n" + SEG, "f.toml: accel_limit_m_s2 = 'fast': must be a number"),
    ("sample_period_s = -1\n" + SEG, "f.toml: sample_period_s = -1: must be a finite number > 0"),
    ("name = 3\n" + SEG, "f.toml: name = 3: must be a string"),
    ("name = ' '\n" + SEG, "f.toml: name = ' ': must not be empty"),
    ("description = 1\n" + SEG, "f.toml: description = 1: must be a string"),
    ('name = "x"\n', "f.toml: no segments: give at least one [[segment]]"),
    ("segment = []\n", "f.toml: no segments"),
    ("segment = 3\n", "f.toml: segment must be an array of tables ([[segment]])"),
    ("[segment]\nspeed_m_s = 1\n", "f.toml: segment must be an array of tables"),
    (SEG.replace("duration_s = 10", "duration_s = 1e300"),
     "f.toml: segment[1].duration_s = 1e+300: must be a finite number > 0 and <= 1e+10 s"),
    ("sample_period_s = 5e9\n" + SEG.replace("duration_s = 10", "duration_s = 6e9") * 2,
     "f.toml: segment[2]: the mission would last 1.2e+10 s by its end: at most 1e+10 s"),
    ("sample_period_s = 1e-9\n" + SEG, "sample_period_s = 1e-09: must be at least 1e-06 s"),
    ("sample_period_s = 1e-5\n" + SEG.replace("10", "100"), "more than 2000000 samples"),
    ("sample_period_s = 1e-7\n" + SEG, "sample_period_s = 1e-07: must be at least 1e-06 s (the shortest time step)"),
    ("sample_period_s = 2e-6\n[[segment]]\nduration_s = 1.06e-5\nspeed_m_s = 1\nterrain = \"asphalt\"\n",
     "sample_period_s = 2e-06: puts a sample 6"),
    (SEG + "[[segment]]\nduration_s = 1e-7\nspeed_m_s = 1\nterrain = \"asphalt\"\n",
     "segment[2].duration_s = 1e-07: the segment lasts 1e-07 s, below the shortest time step, 1e-06 s"),
    (SEG.replace("speed_m_s = 1", "speed_m_s ="), "f.toml: not valid TOML: Invalid value (at line 3, column 12)"),
    ("[[segment]\n", "f.toml: not valid TOML"),
    ("a = [" * 5000, "f.toml: not valid TOML"),
])
def test_bad_toml_names_file_and_key(text, message):
    with pytest.raises(InputError) as e:
        parse_toml(text, "f.toml")
    assert message in str(e.value), str(e.value)


@pytest.mark.parametrize("second, message", [
    # 0 -> 2 m/s at 0.5 m/s^2 needs 4 s and 4 m.
    ("duration_s = 2", "f.toml: segment[2].duration_s = 2.0: shorter than the 4 s needed to change from 0 to 2 m/s at accel_limit_m_s2 = 0.5"),
    ("distance_m = 1", "f.toml: segment[2].distance_m = 1.0: shorter than the 4 m needed"),
])
def test_a_segment_shorter_than_its_ramp_is_an_error(second, message):
    text = ("accel_limit_m_s2 = 0.5\n[[segment]]\nduration_s = 10\nspeed_m_s = 0\nterrain = 'asphalt'\n"
            f"[[segment]]\n{second}\nspeed_m_s = 2\nterrain = 'asphalt'\n")
    with pytest.raises(InputError) as e:
        parse_toml(text, "f.toml")
    assert message in str(e.value), str(e.value)


def test_a_segment_exactly_as_long_as_its_ramp_is_accepted():
    text = ("accel_limit_m_s2 = 0.5\n[[segment]]\nduration_s = 10\nspeed_m_s = 0\nterrain = 'asphalt'\n"
            "[[segment]]\ndistance_m = 4\nspeed_m_s = 2\nterrain = 'asphalt'\n")
    m = parse_toml(text, "f.toml")
    assert m.duration_s == 14.0 and m.speed_m_s[-1] == 2.0, "4 m is the ramp itself"


def test_a_mission_from_samples_cannot_be_saved_as_toml():
    m = parse_csv("time_s,speed_m_s\n0,0\n1,1\n", "x.csv")
    with pytest.raises(InputError, match="save it as CSV"):
        to_toml_text(m)


def test_mismatched_segment_plan_is_refused():
    plan = SegmentPlan((Segment(1.0, "asphalt", duration_s=2.0),))
    with pytest.raises(InputError, match="not the expansion of its segment_plan"):
        Mission(name="x", time_s=[0, 1, 2], speed_m_s=[1, 1, 2], terrain=["asphalt"] * 3, segment_plan=plan)


def test_repeat_of_a_segment_mission_shapes_the_join():
    m = parse_toml(STOP_GO_STOP, "sgs.toml").repeat(2)
    # Ends at rest, starts at rest: the join needs no ramp, so twice 72 s and 104 m.
    assert m.duration_s == pytest.approx(144) and m.distance_m == pytest.approx(208)
    assert len(m.segment_plan.segments) == 6
    assert m.name == "stop-go-stop x2"
    assert parse_toml(to_toml_text(m), "r.toml") == m, "a repeated segment mission still saves as TOML"


def test_repeat_of_a_segment_mission_ramps_from_the_end_to_the_start_speed():
    text = ("accel_limit_m_s2 = 0.5\n[[segment]]\nduration_s = 10\nspeed_m_s = 1\nterrain = 'asphalt'\n"
            "[[segment]]\nduration_s = 10\nspeed_m_s = 2\nterrain = 'asphalt'\n")
    m = parse_toml(text, "f.toml").repeat(2)
    # The second copy's first segment ramps 2 -> 1 m/s in 2 s inside its 10 s: 40 s in all;
    # distance 10 + (1.5 * 2 + 2 * 8) + (1.5 * 2 + 1 * 8) + (1.5 * 2 + 2 * 8) = 59 m.
    assert m.duration_s == pytest.approx(40.0)
    assert m.distance_m == pytest.approx(59.0)


# -- round trip ---------------------------------------------------------------------------
text_no_surrogates = st.text(st.characters(blacklist_categories=("Cs",)), max_size=60)


@st.composite
def plans(draw):
    accel = draw(st.none() | st.floats(0.05, 5))
    dt = draw(st.sampled_from([0.1, 0.25, 1.0, 2.0]))
    n = draw(st.integers(1, 6))
    speeds = draw(st.lists(st.floats(0, 3, allow_nan=False), min_size=n, max_size=n))
    segments, prev = [], speeds[0]
    for v in speeds:
        ramp = 0.0 if v == prev else (abs(v - prev) / accel if accel else dt)
        terrain = draw(st.sampled_from(sorted(TERRAINS)))
        grade = draw(st.floats(-10, 10, allow_nan=False))
        extra = draw(st.floats(0.5, 30))
        if v > 1e-3 and draw(st.booleans()):
            segments.append(Segment(v, terrain, distance_m=0.5 * (prev + v) * ramp + v * extra, grade_percent=grade))
        else:
            segments.append(Segment(v, terrain, duration_s=ramp + extra, grade_percent=grade))
        prev = v
    return SegmentPlan(tuple(segments), accel, dt)


@given(plans(), text_no_surrogates, text_no_surrogates.filter(lambda s: s.strip()))
@settings(max_examples=150, deadline=None)
def test_toml_round_trip_reproduces_the_mission(plan, description, name):
    m = plan.to_mission(name, description)
    back = parse_toml(to_toml_text(m), "rt.toml")
    assert back == m, "same name, description, segments and samples"
    for field in ("time_s", "speed_m_s", "grade_percent"):
        assert getattr(back, field).tobytes() == getattr(m, field).tobytes(), f"{field} bit-identical"


def test_save_toml_writes_a_loadable_file(tmp_path):
    m = parse_toml(STOP_GO_STOP, "sgs.toml")
    save_toml(m, tmp_path / "sub" / "out.toml")
    assert parse_toml((tmp_path / "sub" / "out.toml").read_bytes(), "out.toml") == m


@given(plans())
@settings(max_examples=100, deadline=None)
def test_acceleration_never_exceeds_the_limit(plan):
    m = plan.to_mission("a")
    accel = np.abs(np.diff(m.speed_m_s) / np.diff(m.time_s))
    limit = plan.accel_limit_m_s2 if plan.accel_limit_m_s2 else 3.0 / plan.sample_period_s
    assert accel.max() <= limit * (1 + 1e-9), "ramps at the limit at most (float rounding aside)"


@given(plans())
@settings(max_examples=100, deadline=None)
def test_segment_distances_and_durations_add_up(plan):
    m = plan.to_mission("a")
    assert m.duration_s == pytest.approx(sum(t.duration_s for t in plan.timings), rel=1e-12)
    assert m.distance_m == pytest.approx(plan.distance_m, rel=1e-9, abs=1e-9)
    for seg, tm in zip(plan.segments, plan.timings, strict=True):
        if seg.distance_m is not None:
            assert tm.distance_m == seg.distance_m, "a distance segment covers exactly its distance"
    assert np.diff(m.time_s).max() <= 1.5 * plan.sample_period_s * (1 + 1e-12), "documented interval bound"


# -- fuzzing ------------------------------------------------------------------------------
values = st.sampled_from(["0", "1", "-1", "2.5", "1e400", "-1e400", "nan", "inf", "-inf", "1" + "0" * 30,
                          "1" + "0" * 400, "true", '"asphalt"', '"Grass"', '"x"', "[1, 2]", "{a = 1}",
                          "1e-320", "1e300", "0x10", "1979-05-27", '"""a"""', "", "'\\'"])
keys = st.sampled_from(["duration_s", "distance_m", "speed_m_s", "terrain", "grade_percent", "name",
                        "accel_limit_m_s2", "sample_period_s", "description", "speed", "x.y"])


@st.composite
def toml_texts(draw):
    lines = [f"{draw(keys)} = {draw(values)}" for _ in range(draw(st.integers(0, 3)))]
    for _ in range(draw(st.integers(0, 4))):
        lines.append(draw(st.sampled_from(["[[segment]]", "[segment]", "[[segment", "[other]"])))
        lines += [f"{draw(keys)} = {draw(values)}" for _ in range(draw(st.integers(0, 5)))]
    return "\n".join(lines) + draw(st.sampled_from(["", "\n"]))


def _mission_or_input_error(data):
    try:
        result = parse_toml(data, "fuzz.toml")
    except InputError:
        return
    assert isinstance(result, Mission)


@given(toml_texts(), st.integers(0, 400))
@settings(max_examples=600, deadline=None)
def test_fuzz_structured_and_truncated(text, cut):
    _mission_or_input_error(text)
    _mission_or_input_error(text[:cut])


@given(st.binary(max_size=300))
@settings(max_examples=300, deadline=None)
def test_fuzz_binary(data):
    _mission_or_input_error(data)


@given(st.integers(0, 10_000), st.binary(min_size=1, max_size=4))
@settings(max_examples=300, deadline=None)
def test_fuzz_corrupted_valid_file(position, junk):
    data = STOP_GO_STOP.encode()
    position %= len(data)
    _mission_or_input_error(data[:position])
    _mission_or_input_error(data[:position] + junk + data[position + len(junk):])

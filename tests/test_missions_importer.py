"""Robot-log import (missions/importer.py): every shared BorealTC log, and small logs whose
answers are worked out by hand."""
import csv

import numpy as np
import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC  # noqa: E402  (one location and skip wording for the data)
from hypothesis import given, settings
from hypothesis import strategies as st

from cvtplan.messages.errors import InputError
from cvtplan.missions import LOG_TERRAIN_MAP, import_log
from cvtplan.missions.importer import TURN_MAX_MEAN_SHARE, TURN_MIN_SIDE_M_S, log_to_mission, nice_period_s
from cvtplan.missions.table import table_from_bytes
from cvtplan.models.terrain import known_terrain_names

LOGS = sorted(BOREALTC.glob("*.csv")) if BOREALTC.is_dir() else []


def _log_params():
    if not LOGS:
        return [pytest.param(None, marks=pytest.mark.skip(reason=SKIP_NO_BOREALTC))]
    return [pytest.param(p, id=p.name) for p in LOGS]


def _terrain_options(path):
    label = path.name.split("-")[0]  # asphalt-pro_01.csv -> asphalt; the README's terrain
    return dict(terrain_col="terrain") if label == "mixed" else dict(terrain=LOG_TERRAIN_MAP[label])


def _raw(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["time"]) for r in rows])
    left = np.array([float(r["velL"]) for r in rows])
    right = np.array([float(r["velR"]) for r in rows])
    return rows, t, left, right


@pytest.fixture(params=_log_params())
def log(request):
    path = request.param
    mission, report = import_log(path, "time", ["velL", "velR"], **_terrain_options(path))
    return path, mission, report


def test_every_log_is_resampled_onto_a_uniform_grid(log):
    path, m, report = log
    rows, t, _, _ = _raw(path)
    # About 6.5 Hz: the median period 1/6.5 = 0.1538 s to two significant digits is 0.15 s.
    assert report.sample_period_s == 0.15
    assert np.diff(m.time_s) == pytest.approx(np.full(m.sample_count - 1, 0.15), abs=1e-9)
    assert m.time_s[0] == 0.0, "mission time starts at 0"
    assert 0 <= (t[-1] - t[0]) - m.duration_s < 0.15, "only a tail shorter than dt is dropped"
    assert report.samples_read == len(rows) and report.non_increasing_dropped == 0


def test_every_log_counts_reversing_by_magnitude(log):
    path, m, report = log
    _, t, left, right = _raw(path)
    mean = (left + right) / 2
    expected_speed = np.abs(np.interp(m.time_s, t - t[0], mean))
    assert m.speed_m_s == pytest.approx(expected_speed, abs=1e-12), "|interpolated mean of the sides|"
    intervals = np.append(np.diff(t), 0.0)
    assert report.reversing_s == pytest.approx(intervals[mean < 0].sum()), "time with a negative mean"
    if mean.min() < -0.05:
        assert m.distance_m > abs(np.sum(0.5 * (mean[1:] + mean[:-1]) * np.diff(t))), \
            "driven distance exceeds the net displacement when reversing"


def test_every_log_reports_turning_on_the_spot(log):
    path, m, report = log
    _, t, left, right = _raw(path)
    mean = (left + right) / 2
    opposite = ((np.maximum(left, right) >= TURN_MIN_SIDE_M_S)
                & (np.minimum(left, right) <= -TURN_MIN_SIDE_M_S))
    turning = opposite & (np.abs(mean) <= TURN_MAX_MEAN_SHARE * np.maximum(np.abs(left), np.abs(right)))
    assert report.turn_samples == int(turning.sum())
    assert f"turning on the spot: {report.turn_episodes} episodes" in str(report)
    # The data set's own README tabulates each log's share of time turning (in general, not
    # only on the spot): a log it says never turns has no turn on the spot, and the runs it
    # names as pure turning on the spot are found turning most of the time.
    share = _readme_turning_percent().get(path.name)
    if share == 0:
        assert report.turn_samples == 0, "the data set's README: 0 % of the time turning"
    if path.name in ("sandy_loam-pro_02.csv", "snow-pro_02.csv"):
        assert report.turn_samples >= 0.9 * len(t), "the data set's README: pure turning on the spot"


def _readme_turning_percent() -> dict[str, float]:
    """file -> "time turning" in percent, from the table of the data set's README."""
    readme = BOREALTC / "README.md"
    if not readme.exists():
        return {}
    out = {}
    for line in readme.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[0].endswith(".csv") and cells[4].endswith("%"):
            out[cells[0]] = float(cells[4].rstrip(" %"))
    return out


def test_every_log_has_a_known_terrain(log):
    path, m, report = log
    assert set(m.terrains_used) <= set(known_terrain_names())
    if path.name.startswith("mixed"):
        rows, _, _, _ = _raw(path)
        assert report.unlabelled_samples == sum(1 for r in rows if not r["terrain"].strip())
        assert set(m.terrains_used) == {"flooring", "asphalt", "snow"}, "FLOORING, ASPHALT, SNOW kept by name"


@pytest.mark.parametrize("median, expected", [
    (1 / 6.5, 0.15), (1.0003, 1.0), (0.0999, 0.1), (2.345, 2.3), (0.01, 0.01), (12.7, 13.0),
])
def test_default_period_is_the_median_to_two_significant_digits(median, expected):
    assert nice_period_s(median) == expected


def write_log(tmp_path, header, rows, name="log.csv"):
    p = tmp_path / name
    p.write_text("\n".join([",".join(header)] + [",".join(map(str, r)) for r in rows]) + "\n")
    return p


def test_non_increasing_time_stamps_are_dropped_and_counted(tmp_path):
    times = [0, 0.25, 0.5, 0.5, 0.375, 0.75, 1.0]
    p = write_log(tmp_path, ["time", "v"], [(t, 1.0) for t in times])
    m, r = import_log(p, "time", ["v"], terrain="asphalt")
    assert r.non_increasing_dropped == 2, "the repeated 0.5 and the 0.375 after it"
    assert m.time_s.tolist() == [0, 0.25, 0.5, 0.75, 1.0], "median period 0.25 s"
    assert r.samples_written == 5


def test_jittery_time_stamps_are_interpolated(tmp_path):
    # Speed = 2 t m/s, stamps jittered: periods 0.52, 0.48, 0.49, 0.51, median 0.5 s.
    times = [0, 0.52, 1.0, 1.49, 2.0]
    p = write_log(tmp_path, ["t", "v"], [(t, 2 * t) for t in times])
    m, r = import_log(p, "t", ["v"], terrain="asphalt")
    assert r.sample_period_s == 0.5 and r.median_log_period_s == pytest.approx(0.5)
    assert m.time_s.tolist() == [0, 0.5, 1.0, 1.5, 2.0]
    assert m.speed_m_s == pytest.approx([0, 1, 2, 3, 4], abs=1e-12), "linear between stamps"
    assert r.max_log_gap_s == pytest.approx(0.52)


def test_reversing_by_magnitude_passes_through_zero(tmp_path):
    sides = [0.5] * 3 + [-0.5] * 4 + [0.5] * 4
    p = write_log(tmp_path, ["time", "velL", "velR"], [(k * 0.25, v, v) for k, v in enumerate(sides)])
    m, r = import_log(p, "time", ["velL", "velR"], terrain="grass", sample_period_s=0.125)
    assert r.reversing_episodes == 1 and r.reversing_s == pytest.approx(4 * 0.25), "4 samples of 0.25 s"
    assert m.speed_m_s[6] == pytest.approx(0.5), "t = 0.75 s: reversing at 0.5 m/s counts as 0.5"
    assert m.speed_m_s[5] == pytest.approx(0.0, abs=1e-12), "t = 0.625 s, halfway 0.5 -> -0.5"
    # Distance: |v| is 0.5 except V-shaped dips at the two reversals (0.125 m lost each).
    assert m.distance_m == pytest.approx(0.5 * 2.5 - 2 * 0.0625, abs=1e-12)
    assert r.reversing_distance_m == pytest.approx(0.5 * 0.25 * 3 + 2 * 0.0625 / 2, abs=1e-12)


def test_turning_on_the_spot_is_detected_and_reported(tmp_path):
    left = [0.3, 0.3, 0.3, 0.3, 0.5, 0.3]
    right = [0.3, -0.3, -0.3, -0.3, -0.1, 0.3]  # the 5th: mean 0.2 > 0.25 * 0.5, a wide turn
    p = write_log(tmp_path, ["time", "velL", "velR"], [(k * 0.5, a, b) for k, (a, b) in enumerate(zip(left, right, strict=True))])
    m, r = import_log(p, "time", ["velL", "velR"], terrain="asphalt")
    assert (r.turn_episodes, r.turn_samples, r.turn_s) == (1, 3, 1.5)
    assert m.speed_m_s.tolist() == pytest.approx([0.3, 0, 0, 0, 0.2, 0.3]), "mean of the sides"
    assert "turning on the spot: 1 episodes, 3 samples, 1.5 s" in str(r)


def test_terrain_column_is_mapped_and_gaps_take_the_previous_label(tmp_path):
    labels = ["", "ASPHALT", "", "snow", "Flooring", "sandy loam", ""]
    p = write_log(tmp_path, ["time", "v", "terrain"], [(k * 0.5, 1, lab) for k, lab in enumerate(labels)])
    m, r = import_log(p, "time", ["v"], terrain_col="terrain")
    assert m.terrain.tolist() == ["asphalt", "asphalt", "asphalt", "snow", "flooring", "sandy_loam", "sandy_loam"]
    assert r.unlabelled_samples == 3 and r.unlabelled_s == pytest.approx(1.0), "the last has no interval"
    m2, _ = import_log(p, "time", ["v"], terrain_col="terrain", terrain="grass")
    assert m2.terrain.tolist() == ["grass", "asphalt", "grass", "snow", "flooring", "sandy_loam", "grass"]


@pytest.mark.parametrize("rows, kwargs, message", [
    ([(0, 1, "asphalt"), (1, 1, "lava")], dict(terrain_col="terrain"),
     "log.csv:3:3: value 'lava' in column terrain: not a known terrain label"),
    ([(0, 1, ""), (1, 1, "")], dict(terrain_col="terrain"), "column 'terrain' has no label at all"),
    ([(0, "abc", "x"), (1, 1, "x")], dict(terrain="asphalt"), "log.csv:2:2: value 'abc' in column v: must be a finite number"),
    ([(0, 1, "x"), ("nan", 1, "x")], dict(terrain="asphalt"), "log.csv:3:1: value 'nan' in column time"),
    ([(0, 1, "x"), (1, "1e999", "x")], dict(terrain="asphalt"), "log.csv:3:2: value '1e999' in column v"),
    ([(0, 1, "x"), (1, 1, "x")], dict(), "no terrain: give --terrain T for the whole log"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asfalt"),
     "terrain = 'asfalt': not a known terrain label (did you mean 'asphalt'?)"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", terrain_col="terain"), "log.csv:1: no column 'terain' (did you mean 'terrain'?)"),
    ([(0, 1, "x")], dict(terrain="asphalt"), "log.csv: 1 data rows: a mission needs at least 2 samples"),
    ([(0, 1, "x"), (0, 1, "x")], dict(terrain="asphalt"), "fewer than 2 samples with increasing time stamps"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", sample_period_s=5), "less than one sample period"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", sample_period_s=0), "sample period (--dt) = 0: must be"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", gap="stop"), "gap = 'stop': must be one of error, "),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", max_gap_s=0), "(--max-gap-s) = 0: must be a finite number > 0"),
    ([(0, 1, "x"), (1, 1, "x")], dict(terrain="asphalt", gap="split"), "gap = 'split' gives several missions"),
])
def test_bad_logs_name_file_line_and_column(tmp_path, rows, kwargs, message):
    p = write_log(tmp_path, ["time", "v", "terrain"], rows)
    with pytest.raises(InputError) as e:
        import_log(p, "time", ["v"], **kwargs)
    assert message in str(e.value), str(e.value)


def test_unknown_speed_column_suggests_one(tmp_path):
    p = write_log(tmp_path, ["time", "velL", "velR"], [(0, 1, 1), (1, 1, 1)])
    with pytest.raises(InputError, match=r"no column 'velX' \(did you mean 'velR' or 'velL'\?\)"):
        import_log(p, "time", ["velL", "velX"], terrain="asphalt")


def test_binary_log_is_a_clean_error(tmp_path):
    p = tmp_path / "log.csv"
    p.write_bytes(b"\x00\x01\x02\xff" * 10)
    with pytest.raises(InputError, match="not UTF-8"):
        import_log(p, "time", ["v"], terrain="asphalt")


@given(st.lists(st.lists(st.sampled_from(["0", "1", "-1", "0.5", "nan", "1e400", "", "x", "snow", "ASPHALT",
                                          "lava", "2", "0.25"]), min_size=3, max_size=3), max_size=8),
       st.sampled_from([None, 0.1, 1.0]), st.booleans())
@settings(max_examples=300, deadline=None)
def test_fuzz_logs_give_a_mission_or_an_input_error(rows, dt, with_column):
    text = "time,v,terrain\n" + "\n".join(",".join(r) for r in rows) + "\n"
    table = table_from_bytes(text.encode(), "fuzz.csv")
    terrain, terrain_col = (None, "terrain") if with_column else ("asphalt", None)
    try:
        m, r = log_to_mission(table, "time", ["v"], terrain, terrain_col, dt, "fuzz")
    except InputError:
        return
    assert m.sample_count == r.samples_written >= 2
    assert dict(r.terrain_seconds), "seconds per terrain"


def test_a_wrong_speed_column_is_reported_before_the_missing_terrain(tmp_path):
    p = write_log(tmp_path, ["time", "velL", "velR"], [(0, 1, 1), (1, 1, 1)])
    with pytest.raises(InputError, match=r"no column 'velX'"):
        import_log(p, "time", ["velL", "velX"])
    with pytest.raises(InputError, match=r"no column 'tme'"):
        import_log(p, "tme", ["velL"])


@pytest.mark.parametrize("label, expected", [
    ("snow", "snow"), ("SNOW", "snow"), ("sandy_loam", "sandy_loam"), ("Sandy Loam", "sandy_loam"),
    ("sandy-loam", "sandy_loam"), ("flooring", "flooring"), ("ICE", "ice"), ("ice", "ice"), ("Asphalt", "asphalt"),
    ("gravel", "gravel"), ("mixed", "mixed"),
])
def test_one_terrain_mapping_for_terrain_and_terrain_col(tmp_path, label, expected):
    p = write_log(tmp_path, ["time", "v", "terrain"], [(0, 1, label), (0.5, 1, label), (1, 1, label)])
    by_option, r1 = import_log(p, "time", ["v"], terrain=label)
    by_column, _ = import_log(p, "time", ["v"], terrain_col="terrain")
    assert by_option.terrain.tolist() == by_column.terrain.tolist() == [expected] * 3
    assert expected in r1.terrain_source


def test_the_mapping_text_lists_every_label():
    from cvtplan.missions.importer import TERRAIN_MAP_TEXT
    for label, terrain in LOG_TERRAIN_MAP.items():
        assert (label in TERRAIN_MAP_TEXT) and (terrain in TERRAIN_MAP_TEXT)
    assert "ice (as tile" in TERRAIN_MAP_TEXT and "snow (as brush" in TERRAIN_MAP_TEXT


# A log with one 100 s gap: 1 m/s at 0, 1, 2 s; then 2 m/s at 102, 103, 104 s (lines 2-7).
GAP_ROWS = [(0, 1), (1, 1), (2, 1), (102, 2), (103, 2), (104, 2)]


def test_a_gap_longer_than_max_gap_is_an_error_naming_the_line(tmp_path):
    p = write_log(tmp_path, ["time", "v"], GAP_ROWS)
    with pytest.raises(InputError) as e:
        import_log(p, "time", ["v"], terrain="asphalt")
    text = str(e.value)
    assert "log.csv:5: a gap of 100 s since the previous sample, longer than --max-gap-s 5 s" in text, text
    assert "--gap standstill, --gap split or --gap interpolate" in text
    m, r = import_log(p, "time", ["v"], terrain="asphalt", max_gap_s=100)  # 100 s is not longer than 100 s
    assert r.gaps == () and "gaps longer than 100 s (--max-gap-s): none" in str(r)


def test_a_gap_at_standstill(tmp_path):
    p = write_log(tmp_path, ["time", "v"], GAP_ROWS)
    m, r = import_log(p, "time", ["v"], terrain="asphalt", gap="standstill")
    assert r.sample_period_s == 1.0 and m.sample_count == 105
    expected = np.zeros(105)
    expected[[0, 1, 2]] = 1.0
    expected[[102, 103, 104]] = 2.0
    assert m.speed_m_s.tolist() == expected.tolist()
    # Distance by the trapezoid: 2 m, ramps 0.5 m down and 1 m up, then 4 m.
    assert m.distance_m == pytest.approx(2 + 0.5 + 1 + 4, abs=1e-12)
    assert r.gaps == ((2.0, 100.0),)
    assert "gaps longer than 5 s (--max-gap-s): 1 (100 s: 100 s at 2 s), taken as standstill" in str(r)


def test_a_gap_interpolated(tmp_path):
    p = write_log(tmp_path, ["time", "v"], GAP_ROWS)
    m, r = import_log(p, "time", ["v"], terrain="asphalt", gap="interpolate")
    assert m.speed_m_s[52] == pytest.approx(1.5), "halfway through the gap, halfway from 1 to 2 m/s"
    assert m.distance_m == pytest.approx(2 + 150 + 4, abs=1e-9)
    assert "speed interpolated linearly across them" in str(r)


def test_a_gap_split_into_missions(tmp_path):
    from cvtplan.missions.importer import import_log_pieces
    rows = GAP_ROWS + [(200, 3), (300, 1), (300.5, 1), (301, 1)]  # a lone sample at 200 s
    p = write_log(tmp_path, ["time", "v"], rows)
    pieces = import_log_pieces(p, "time", ["v"], terrain="asphalt", gap="split", name="run")
    assert [m.name for m, _ in pieces] == ["run-1", "run-2", "run-3"]
    times = [m.time_s.tolist() for m, _ in pieces]
    assert times == [[0, 1, 2], [0, 1, 2], [0, 1]], "each from its own first sample, dt = 1 s (median)"
    assert [m.speed_m_s.tolist() for m, _ in pieces] == [[1, 1, 1], [2, 2, 2], [1, 1]]
    r = pieces[1][1]
    assert (r.piece, r.pieces, r.log_start_time_s) == (2, 3, 102.0)
    assert r.pieces_dropped == (f"{p}:8",), "the lone sample at 200 s (line 8) is shorter than dt"
    assert "split: this is piece 2 of 3" in str(r) and "dropped" in str(r)
    with pytest.raises(InputError, match="pieces between gaps is shorter than one sample period"):
        import_log_pieces(write_log(tmp_path, ["time", "v"], [(0, 1), (10, 1)], "two.csv"), "time", ["v"],
                          terrain="asphalt", gap="split", sample_period_s=1)


def test_a_tail_of_rounding_is_no_tail(tmp_path):
    """(-1.46e-11 s tail dropped) was printed where the grid's last point passed the log's
    end by rounding: that is no tail."""
    from cvtplan.missions.importer import tail_s
    assert tail_s(10.0, 10.0 + 1.46e-11, 0.15) == 0.0
    assert tail_s(10.0, 10.0 - 1e-13, 0.15) == 0.0
    assert tail_s(10.0, 9.9, 0.15) == pytest.approx(0.1)
    log = tmp_path / "log.csv"
    log.write_text("time,velL,velR\n" + "".join(f"{0.1 * i!r},0.2,0.2\n" for i in range(31)))
    _, report = import_log(log, "time", ["velL", "velR"], terrain="asphalt")
    text = str(report)
    assert "tail dropped" in text
    assert "-" not in text.split("samples (")[1].split(")")[0]

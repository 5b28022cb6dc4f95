"""Measured channels of missions (issue 19 item 1): current, voltage, side speeds and turning
rate carried by Mission (missions/mission.py), the mission CSV (missions/csv_format.py), the
log importer (missions/importer.py, `cvtplan mission import --current-cols --voltage-col
--track-width-m`) and ROS bags (missions/rosbag.py, `--battery-topic`).

Expected values are worked out by hand in each test (the comments show the arithmetic)."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import BOREALTC, OUTSIDE_CWD, SKIP_NO_BOREALTC

from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission, SegmentPlan, import_log, parse_csv, to_csv_text
from cvtplan.missions.segments import Segment

#: The console script installed beside this interpreter (as tests/test_installed_commands.py).
SCRIPT = Path(sys.executable).with_name("cvtplan")
needs_logs = pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)
TRACK_M = 0.555  # the Husky A200's track width (BorealTC logs)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def trapezoid(t, y) -> float:
    t, y = np.asarray(t, float), np.asarray(y, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def raw_charge_until(t, i, end_s) -> float:
    """The trapezoid integral of the raw samples (t, i) from t[0] to end_s, the last
    interval cut at end_s by linear interpolation (the log read as piecewise linear)."""
    t, i = np.asarray(t, float), np.asarray(i, float)
    inside = t < end_s
    tt = np.append(t[inside], end_s)
    ii = np.append(i[inside], np.interp(end_s, t, i))
    return trapezoid(tt, ii)


# --------------------------------------------------------------------------- hand-made logs
# Five samples one second apart (the default period is then 1 s and the grid is the log's
# times).  curL is a triangle wave 0, 8, 0, 8, 0; curR constant 3 A; voltage 24 V.
HAND = ("time,velL,velR,curL,curR,volt\n"
        "0,0.1,0.3,0,3,24\n"
        "1,0.1,0.3,8,3,24\n"
        "2,-0.2,0.2,0,3,24\n"
        "3,0.3,0.3,8,3,24\n"
        "4,0.3,0.5,0,3,24\n")


def test_hand_made_log_keeps_every_channel_with_the_values_worked_out(tmp_path):
    log = write(tmp_path / "hand.csv", HAND)
    m, report = import_log(log, "time", ["velL", "velR"], terrain="asphalt", current_cols=["curL", "curR"],
                           voltage_col="volt", track_width_m=0.5)
    assert m.time_s.tolist() == [0, 1, 2, 3, 4]
    assert list(m.channels) == ["current_left_A", "current_right_A", "voltage_V", "yaw_rate_rad_s",
                                "speed_left_m_s", "speed_right_m_s"]
    # speed = |(L + R) / 2|: 0.2, 0.2, 0.0, 0.3, 0.4
    assert m.speed_m_s == pytest.approx([0.2, 0.2, 0.0, 0.3, 0.4], abs=1e-15)
    assert m.channels["speed_left_m_s"].tolist() == [0.1, 0.1, -0.2, 0.3, 0.3]
    assert m.channels["speed_right_m_s"].tolist() == [0.3, 0.3, 0.2, 0.3, 0.5]
    # yaw = (R - L) / 0.5 m: 0.2/0.5, 0.2/0.5, 0.4/0.5, 0, 0.2/0.5
    assert m.channels["yaw_rate_rad_s"] == pytest.approx([0.4, 0.4, 0.8, 0.0, 0.4], abs=1e-12)
    # Cell means: a middle sample's cell is [k - 1/2, k + 1/2], mean (I[k-1] + 6 I[k] + I[k+1]) / 8;
    # the first and last cells are half cells, mean (3 I[0] + I[1]) / 4.
    # curL 0, 8, 0, 8, 0 -> 8/4, 48/8, 16/8, 48/8, 8/4 = 2, 6, 2, 6, 2
    assert m.channels["current_left_A"] == pytest.approx([2, 6, 2, 6, 2], abs=1e-12)
    assert m.channels["current_right_A"] == pytest.approx([3] * 5, abs=1e-12)
    assert m.channels["voltage_V"] == pytest.approx([24] * 5, abs=1e-12)
    # charge: curL's four triangles of 4 C, curR's 3 A over 4 s: 16 + 12 = 28 C, as the log's
    assert m.charge_C == pytest.approx(28.0, abs=1e-12)
    assert report.charge_C == pytest.approx(28.0, abs=1e-12)
    text = str(report)
    assert "measured channels kept: current_left_A (curL), current_right_A (curR), voltage_V (volt), " \
           "yaw_rate_rad_s ((velR - velL) / 0.5 m), speed_left_m_s (velL), speed_right_m_s (velR)" in text
    assert "charge 28.0 C" in text


def test_a_coarser_grid_keeps_the_charge_of_each_cell(tmp_path):
    log = write(tmp_path / "hand.csv", HAND)
    m, _ = import_log(log, "time", ["velL", "velR"], terrain="asphalt", current_cols="curL", sample_period_s=2)
    # grid 0, 2, 4; cells [0, 1], [1, 3], [3, 4] hold 4, 8 and 4 C of the triangle wave: means 4, 4, 4
    assert list(m.channels) == ["current_A", "speed_left_m_s", "speed_right_m_s"]
    assert m.channels["current_A"] == pytest.approx([4, 4, 4], abs=1e-12)
    assert m.charge_C == pytest.approx(16.0, abs=1e-12)
    # sides interpolated at 0, 2, 4 as the speed is
    assert m.channels["speed_left_m_s"].tolist() == [0.1, -0.2, 0.3]
    assert m.speed_m_s == pytest.approx([0.2, 0.0, 0.4], abs=1e-15)


def test_one_speed_column_keeps_no_side_speeds_and_no_columns_means_no_channels(tmp_path):
    log = write(tmp_path / "hand.csv", HAND)
    m, report = import_log(log, "time", ["velR"], terrain="asphalt", current_cols=["curR"])
    assert list(m.channels) == ["current_A"] and m.charge_C == pytest.approx(12.0)
    m0, report0 = import_log(log, "time", ["velR"], terrain="asphalt")
    assert dict(m0.channels) == {} and m0.charge_C is None
    assert "measured channels" not in str(report0)
    assert to_csv_text(m0).splitlines()[0] == "time_s,speed_m_s,terrain", "as before channels existed"


def test_dropped_time_stamps_drop_their_channel_values(tmp_path):
    # the repeated stamp 1 (second row at 1 s, 100 A) is dropped, keeping the first
    log = write(tmp_path / "dup.csv", "t,v,i\n0,1,1\n1,1,2\n1,1,100\n2,1,3\n")
    m, report = import_log(log, "t", ["v"], terrain="asphalt", current_cols=["i"])
    assert report.non_increasing_dropped == 1
    # cells [0, .5], [.5, 1.5], [1.5, 2] of 1, 2, 3 A: (3*1 + 2)/4, (1 + 12 + 3)/8, (3*3 + 2)/4
    assert m.channels["current_A"] == pytest.approx([1.25, 2.0, 2.75], abs=1e-12)
    assert m.charge_C == pytest.approx(1.5 + 2.5, abs=1e-12)


def test_jittery_log_keeps_its_charge_through_the_resampling(tmp_path):
    rng = np.random.default_rng(19)
    t = np.cumsum(rng.uniform(0.12, 0.19, 400))  # BorealTC-like jitter around 0.154 s
    t -= t[0]
    cur = rng.uniform(0, 9, t.size)  # noisy current, as the Husky's
    rows = "".join(f"{a!r},0.3,0.3,{b!r}\n" for a, b in zip(t.tolist(), cur.tolist(), strict=True))
    log = write(tmp_path / "jitter.csv", "time,velL,velR,cur\n" + rows)
    m, report = import_log(log, "time", ["velL", "velR"], terrain="asphalt", current_cols=["cur"])
    assert m.time_s[1] == report.sample_period_s == 0.16  # the median period ~0.155 s to 2 digits
    expected = raw_charge_until(t, cur, m.time_s[-1])
    assert m.charge_C == pytest.approx(expected, rel=1e-12), "the log's charge over the grid's span"
    # and not by luck: point interpolation of the same noise misses it by far more
    point = trapezoid(m.time_s, np.interp(m.time_s, t, cur))
    assert abs(point - expected) > 1e3 * abs(m.charge_C - expected)


def test_gap_standstill_zeroes_the_side_speeds_and_interpolates_the_current(tmp_path):
    log = write(tmp_path / "gap.csv", "t,l,r,i\n0,1,1,2\n1,1,1,2\n11,1,1,4\n12,1,1,4\n")
    m, report = import_log(log, "t", ["l", "r"], terrain="asphalt", current_cols=["i"], gap="standstill",
                           track_width_m=1.0)
    inside = (m.time_s > 1) & (m.time_s < 11)
    assert m.speed_m_s[inside].tolist() == [0.0] * 9
    assert m.channels["speed_left_m_s"][inside].tolist() == [0.0] * 9
    assert m.channels["yaw_rate_rad_s"].tolist() == [0.0] * 13
    # the current, not measured in the gap, is linear from 2 A at 1 s to 4 A at 11 s: 0.2 A/s
    assert m.channels["current_A"][6] == pytest.approx(2 + 0.2 * 5, abs=1e-12)
    # charge: 2 A over 1 s, (2 + 4)/2 A over 10 s, 4 A over 1 s = 2 + 30 + 4
    assert m.charge_C == pytest.approx(36.0, abs=1e-12)
    assert "taken as standstill: yaw_rate_rad_s, speed_left_m_s, speed_right_m_s 0 like the speed; " \
           "current_A not measured there, interpolated linearly across" in str(report)


def test_gap_split_gives_each_piece_its_own_channels(tmp_path):
    from cvtplan.missions.importer import import_log_pieces
    log = write(tmp_path / "gap.csv", "t,v,i\n0,1,1\n1,1,1\n2,1,1\n102,2,5\n103,2,5\n104,2,5\n")
    (a, _), (b, _) = import_log_pieces(log, "t", ["v"], terrain="asphalt", current_cols=["i"], gap="split")
    assert a.channels["current_A"].tolist() == [1, 1, 1] and b.channels["current_A"].tolist() == [5, 5, 5]
    assert (a.charge_C, b.charge_C) == (2.0, 10.0)


# ------------------------------------------------------------------------------ the Mission
def mission(**channels):
    return Mission("m", [0, 1, 2, 3], [0, 1, 1, 0], ["asphalt"] * 4, channels=channels)


def test_channels_are_a_read_only_mapping_in_a_fixed_order():
    m = mission(voltage_V=[24, 24, 23, 23], current_A=[1, 2, 3, 4])
    assert list(m.channels) == ["current_A", "voltage_V"]
    with pytest.raises(TypeError):
        m.channels["current_A"] = np.zeros(4)
    with pytest.raises(ValueError):
        m.channels["current_A"][0] = 5.0
    # (1+2)/2 + (2+3)/2 + (3+4)/2 = 7.5 C
    assert m.charge_C == 7.5 and mission().charge_C is None
    left_right = mission(current_left_A=[1, 1, 1, 1], current_right_A=[-1, 0, 1, 2])
    assert left_right.current_A.tolist() == [0, 1, 2, 3] and left_right.charge_C == 4.5


@pytest.mark.parametrize("channels, message", [
    (dict(current_A=[1, 2, 3]), "channel current_A has 3 values for 4 times"),
    (dict(current_A=[1, 2, np.nan, 4]), "current_A[2] = nan: must be a finite number (A)"),
    (dict(voltage_V=[1, 2, 3, np.inf]), "voltage_V[3] = inf: must be a finite number (V)"),
    (dict(current_left_A=[1, 2, 3, 4]), "channel current_left_A without current_right_A"),
    (dict(speed_right_m_s=[0, 1, 1, 0]), "channel speed_right_m_s without speed_left_m_s"),
    (dict(current_A=[0] * 4, current_left_A=[0] * 4, current_right_A=[0] * 4), "give one current or the two sides"),
    (dict(current_a=[1, 2, 3, 4]), "unknown channel 'current_a' (did you mean 'current_A'"),
    (dict(speed_left_m_s=[0, 1, 101, 0], speed_right_m_s=[0] * 4), "speed_left_m_s[2] = 101.0: must be"),
])
def test_bad_channels_are_input_errors(channels, message):
    with pytest.raises(InputError) as e:
        mission(**channels)
    assert message in str(e.value)


def test_a_segment_plan_carries_no_measurements():
    plan = SegmentPlan((Segment(1.0, "asphalt", duration_s=3.0),))
    s = plan.samples
    with pytest.raises(InputError, match="a segment plan is a made-up profile"):
        Mission("m", s.time_s, s.speed_m_s, s.terrain, segment_plan=plan, channels={"current_A": np.ones(s.time_s.size)})


def test_resampled_keeps_the_charge_and_interpolates_the_kinematic_channels():
    m = Mission("m", [0, 1, 2, 3, 4], [0.2] * 5, ["asphalt"] * 5,
                channels=dict(current_A=[0, 8, 0, 8, 0], yaw_rate_rad_s=[0, 1, 2, 3, 4]))
    r = m.resampled(2.0)
    assert r.channels["current_A"] == pytest.approx([4, 4, 4])  # as the importer's coarse grid above
    assert r.charge_C == pytest.approx(m.charge_C) == pytest.approx(16.0)
    assert r.channels["yaw_rate_rad_s"].tolist() == [0, 2, 4]
    # a grid whose end falls short: 0, 1.5, 3 (the last second dropped): charge 0..3 s = 12 C
    r = m.resampled(1.5)
    assert r.time_s.tolist() == [0, 1.5, 3] and r.charge_C == pytest.approx(12.0, abs=1e-12)


def test_sliced_and_repeat_carry_the_channels():
    m = mission(current_A=[1, 2, 3, 4])
    s = m.sliced(1, 3)
    assert s.time_s.tolist() == [1, 2] and s.channels["current_A"].tolist() == [2, 3] and s.charge_C == 2.5
    with pytest.raises(InputError, match="leave 1"):
        m.sliced(-1)
    # speed ends as it starts (0), the current does not (4 A, 1 A): no merge, one 1-s join
    r = m.repeat(2)
    assert r.time_s.tolist() == [0, 1, 2, 3, 4, 5, 6, 7]
    assert r.channels["current_A"].tolist() == [1, 2, 3, 4, 1, 2, 3, 4]
    # 7.5 C each, the join (4 + 1)/2 A over 1 s: 17.5 C
    assert r.charge_C == 17.5
    same = mission(current_A=[1, 2, 3, 1]).repeat(3)
    assert same.sample_count == 10 and same.channels["current_A"].tolist() == [1, 2, 3, 1, 2, 3, 1, 2, 3, 1]
    assert mission().repeat(3).sample_count == 10, "without channels as before"
    assert m != mission(current_A=[1, 2, 3, 5]) and m == mission(current_A=[1, 2, 3, 4]) and m != mission()
    assert m.without_channels() == mission()


# ------------------------------------------------------------------------ the mission CSV
def test_csv_round_trip_of_channels_is_bit_for_bit():
    m = Mission("rt", [0.0, 0.15, 0.3], [0.1, 0.2, 0.0], ["asphalt", "grass", "grass"],
                channels=dict(current_left_A=[1.1, -0.0, -2.5], current_right_A=[1 / 3, 2e-300, 7.0],
                              voltage_V=[25.2, 25.1, 25.0], yaw_rate_rad_s=[0.0, -0.3, 0.1],
                              speed_left_m_s=[0.1, 0.5, -0.1], speed_right_m_s=[0.1, -0.1, 0.1]))
    text = to_csv_text(m)
    assert text.splitlines()[0] == ("time_s,speed_m_s,terrain,current_left_A,current_right_A,voltage_V,"
                                    "yaw_rate_rad_s,speed_left_m_s,speed_right_m_s")
    back = parse_csv(text, "rt.csv")
    assert list(back.channels) == list(m.channels)
    for k, a in m.channels.items():
        assert back.channels[k].tobytes() == a.tobytes(), k  # -0.0 included
    assert back == m


@pytest.mark.parametrize("text, message", [
    ("time_s,speed_m_s,current_A\n0,1,2\n1,1,nan\n", "f.csv:3:3: value 'nan' in column current_A: must be a finite number (A)"),
    ("time_s,speed_m_s,current_A\n0,1,2\n1,1,1e999\n", "f.csv:3:3: value '1e999' in column current_A: must be a finite"),
    ("time_s,voltage_V,speed_m_s\n0,inf,1\n1,2,1\n", "f.csv:2:2: value 'inf' in column voltage_V: must be a finite number (V)"),
    ("time_s,speed_m_s,current_left_A\n0,1,2\n1,1,2\n", "f.csv:1: channel current_left_A without current_right_A"),
    ("time_s,speed_m_s,current_a\n0,1,2\n1,1,2\n", "f.csv:1:3: unknown column 'current_a' (did you mean 'current_A'"),
])
def test_csv_channel_errors_name_file_line_and_column(text, message):
    with pytest.raises(InputError) as e:
        parse_csv(text, "f.csv")
    assert message in str(e.value)


def test_a_csv_with_channels_is_a_mission_every_command_reads():
    from cvtplan.ocp.formulation.problem import MissionData
    m = parse_csv("time_s,speed_m_s,current_A,yaw_rate_rad_s\n0,0,1,0\n1,1,2,0.5\n2,1,2,0\n", "c.csv")
    data = MissionData.from_mission(m)
    assert data.speed_m_s.tolist() == [0, 1, 1]


# --------------------------------------------------------------------- the command line
def run(args, cwd=OUTSIDE_CWD):
    r = subprocess.run([str(SCRIPT), *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout, r.stderr


def test_cli_import_writes_the_channel_columns(tmp_path):
    log = write(tmp_path / "hand.csv", HAND)
    out = tmp_path / "m.csv"
    code, stdout, stderr = run(["mission", "import", log, "--time-col", "time", "--speed-cols", "velL,velR",
                                "--current-cols", "curL,curR", "--voltage-col", "volt", "--track-width-m", "0.5",
                                "--terrain", "asphalt", "--out", out])
    assert code == 0, stderr
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["time_s", "speed_m_s", "terrain", "current_left_A", "current_right_A", "voltage_V",
                             "yaw_rate_rad_s", "speed_left_m_s", "speed_right_m_s"]
    assert [float(r["current_left_A"]) for r in rows] == pytest.approx([2, 6, 2, 6, 2])
    assert float(rows[2]["yaw_rate_rad_s"]) == pytest.approx(0.8)
    assert "measured channels kept:" in stdout and "channels current_left_A" in stdout
    # one current column: current_A
    code, _, stderr = run(["mission", "import", log, "--time-col", "time", "--speed-cols", "velR",
                           "--current-cols", "curR", "--terrain", "asphalt", "--out", out])
    assert code == 0, stderr
    assert out.read_text().splitlines()[0] == "time_s,speed_m_s,terrain,current_A"


BAD_LOG = ("time,velL,velR,curL,curR,volt\n"
           "0,0.1,0.3,0,3,24\n"
           "1,0.1,0.3,nan,3,24\n"
           "2,0.1,0.3,8,3,1e999\n")


@pytest.mark.parametrize("change, message", [
    (["--current-cols", "curL,curX"], "no column 'curX' (did you mean 'curR' or 'curL'?)"),
    (["--voltage-col", "volts"], "no column 'volts' (did you mean 'volt'?)"),
    (["--current-cols", "curL,curR,curL"], "--current-cols curL,curR,curL: give one current column"),
    (["--current-cols", "curL,curL"], "column 'curL' given twice"),
    (["--track-width-m", "0"], "track width (--track-width-m) = 0.0: must be a finite number from 0.05 to 100 m"),
    (["--track-width-m", "-0.5"], "track width (--track-width-m) = -0.5: must be a finite number from 0.05 to"),
    # issue 29 item 6: accepted, then yaw rates of 1.6e299 rad/s and numpy overflow warnings
    (["--track-width-m", "1e-300"], "track width (--track-width-m) = 1e-300: must be a finite number from 0.05"),
    (["--track-width-m", "0.049"], "track width (--track-width-m) = 0.049: must be a finite number from 0.05"),
    (["--track-width-m", "100.5"], "track width (--track-width-m) = 100.5: must be a finite number from 0.05"),
    (["--track-width-m", "nan"], "track width (--track-width-m) = nan: must be"),
    (["--track-width-m", "inf"], "track width (--track-width-m) = inf: must be"),
    (["--speed-cols", "velL", "--track-width-m", "0.5"], "the turning rate needs exactly two speed columns"),
    (["--current-cols", "curL"], "bad.csv:3:4: value 'nan' in column curL: must be a finite number (A)"),
    (["--voltage-col", "volt"], "bad.csv:4:6: value '1e999' in column volt: must be a finite number (V)"),
])
def test_cli_bad_channel_options_exit_2_with_one_line(tmp_path, change, message):
    log = write(tmp_path / "bad.csv", BAD_LOG)
    out = tmp_path / "out" / "m.csv"
    out.parent.mkdir()
    args = ["mission", "import", log, "--time-col", "time", "--speed-cols", "velL,velR", "--terrain", "asphalt",
            "--out", out]
    for option, value in zip(change[::2], change[1::2], strict=True):
        if option in args:
            args[args.index(option) + 1] = value
        else:
            args += [option, value]
    code, stdout, stderr = run(args)
    assert code == 2, (stdout, stderr)
    assert message in stderr and stderr.count("\n") == 1, stderr
    assert list(out.parent.iterdir()) == [], "no output and no temporary file"


# ------------------------------------------------------------------------------ BorealTC
def read_raw(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@needs_logs
def test_borealtc_asphalt_charge_is_the_logs(tmp_path):
    path = BOREALTC / "asphalt-pro_01.csv"
    m, report = import_log(path, "time", ["velL", "velR"], terrain="asphalt", current_cols=["curL", "curR"],
                           track_width_m=TRACK_M)
    raw = read_raw(path)
    t, total = raw["time"] - raw["time"][0], raw["curL"] + raw["curR"]
    assert np.all(np.diff(t) > 0), "no stamp of this log is dropped"
    # Over the grid's span (0 to 256.05 s) the charge is the log's, to rounding.
    assert m.charge_C == pytest.approx(raw_charge_until(t, total, m.time_s[-1]), rel=1e-10)
    # Over the whole log it misses only the dropped 0.10-s tail: at most its length times the
    # largest current, 0.104 s x ~20 A ~ 2 C of ~2080 C, so within 0.1 %.
    whole = trapezoid(t, total)
    assert abs(m.charge_C - whole) <= report.tail_dropped_s * np.max(total) + 1e-9
    assert m.charge_C == pytest.approx(whole, rel=1e-3)
    # The kinematic channels follow the speed: speed = |mean of the side speeds|.
    mean = 0.5 * (m.channels["speed_left_m_s"] + m.channels["speed_right_m_s"])
    assert np.max(np.abs(np.abs(mean) - m.speed_m_s)) < 1e-12
    yaw = (m.channels["speed_right_m_s"] - m.channels["speed_left_m_s"]) / TRACK_M
    assert np.max(np.abs(yaw - m.channels["yaw_rate_rad_s"])) < 1e-12


@needs_logs
def test_borealtc_turning_on_the_spot_has_a_yaw_rate_but_no_speed():
    m, _ = import_log(BOREALTC / "sandy_loam-pro_02.csv", "time", ["velL", "velR"], terrain="sandy_loam",
                      current_cols=["curL", "curR"], track_width_m=TRACK_M)
    assert m.max_speed_m_s < 0.01
    # the sides run at -+0.0551 m/s (7/127 m/s, the Husky's speed quantum): 2 x 0.0551 / 0.555 = 0.199 rad/s
    assert np.mean(np.abs(m.channels["yaw_rate_rad_s"])) > 0.15
    assert m.charge_C > 100, "turning on the spot draws current though the mission stands still"


# ------------------------------------------------------------------------------- ROS bags
BATTERY = "sensor_msgs/msg/BatteryState"


@pytest.fixture()
def rb(monkeypatch):
    """tests/test_missions_rosbag.py's bag writer, its make_message extended for the tests here:
    BatteryState messages from (current, voltage), and twist messages from (speed, angular.z)."""
    pytest.importorskip("rosbags", reason="the optional extra 'rosbag' (rosbags) is not installed")
    import test_missions_rosbag as tr
    real = tr.make_message

    def make_message(ts, msgtype, stamp_ns, value, seq=0):
        if msgtype == BATTERY:
            current, voltage = value
            nan, empty = float("nan"), np.zeros(0, dtype=np.float32)
            return ts.types[BATTERY](
                header=tr._header(ts, stamp_ns, seq), voltage=float(voltage), temperature=nan, current=float(current),
                charge=nan, capacity=nan, design_capacity=nan, percentage=nan, power_supply_status=2,
                power_supply_health=0, power_supply_technology=0, present=True, cell_voltage=empty,
                cell_temperature=empty, location="", serial_number="")
        if isinstance(value, tuple) and msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped",
                                                    "geometry_msgs/msg/Twist"):
            speed, yaw = value
            msg = real(ts, msgtype, stamp_ns, speed, seq)
            twist = {"nav_msgs/msg/Odometry": lambda: msg.twist.twist,
                     "geometry_msgs/msg/TwistStamped": lambda: msg.twist}.get(msgtype, lambda: msg)()
            twist.angular.z = float(yaw)
            return msg
        return real(ts, msgtype, stamp_ns, value, seq)

    monkeypatch.setattr(tr, "make_message", make_message)
    return tr


def battery_bag(tr, path, kind, currents=None, voltages=None, speed_type="nav_msgs/msg/Odometry"):
    """Speed 0.5 m/s and turning 0.1 k rad/s at k = 0..4 s; the battery every 0.5 s from 0 to
    4 s, ROS current -1, -3, -1, ... A (discharging 1 and 3 A in turn), 25 V."""
    e = tr.EPOCH_NS
    currents = currents or [-1.0 if k % 2 == 0 else -3.0 for k in range(9)]
    voltages = voltages or [25.0] * len(currents)
    return tr.write_bag(path, kind, {
        "/odom": (speed_type, [(e + k * 10**9 + 1000, e + k * 10**9, (0.5, 0.1 * k)) for k in range(5)]),
        "/battery": (BATTERY, [(e + k * 5 * 10**8 + 7, e + k * 5 * 10**8, (c, v))
                               for k, (c, v) in enumerate(zip(currents, voltages, strict=True))]),
    })


@pytest.mark.parametrize("kind", ("ros1", "sqlite3", "mcap"))
def test_bag_battery_current_is_kept_discharge_positive_and_turning_from_angular_z(rb, tmp_path, kind):
    from cvtplan.missions.rosbag import import_bag
    bag = battery_bag(rb, tmp_path / "run", kind)
    m, report = import_bag(bag, "/odom", "asphalt", battery_topic="/battery")
    assert list(m.channels) == ["current_A", "voltage_V", "yaw_rate_rad_s"]
    # each 1-s cell around a middle sample spans 1 -> 3 -> 1 A (or 3 -> 1 -> 3): mean 2 A;
    # the half cells at the ends: from 1 A to 3 A over 0.5 s, mean 2 A
    assert m.channels["current_A"] == pytest.approx([2.0] * 5, abs=1e-12)
    assert m.charge_C == pytest.approx(8.0, abs=1e-12)  # 2 A over 4 s
    assert m.channels["voltage_V"] == pytest.approx([25.0] * 5)
    assert m.channels["yaw_rate_rad_s"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4], abs=1e-15)
    assert "current_A (-current of /battery (ROS: negative while discharging))" in str(report)


def test_bag_fast_and_slow_readers_agree_on_the_turning_rate(rb, tmp_path, monkeypatch):
    import cvtplan.missions.rosbag as rosbag
    real = rosbag.slow_fields
    for kind in ("ros1", "mcap"):
        for speed_type in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist"):
            bag = battery_bag(rb, tmp_path / f"{kind}-{speed_type.split('/')[-1]}", kind, speed_type=speed_type)
            calls = []
            with monkeypatch.context() as mp:
                mp.setattr(rosbag, "slow_fields", lambda *a, calls=calls, **k: calls.append(1) or real(*a, **k))
                fast = rosbag.read_bag_samples(bag, "/odom", "asphalt")
            assert len(calls) == 1, "the byte reader read every message but the checked first"
            with monkeypatch.context() as mp:
                mp.setattr(rosbag, "fast_decoder", lambda *a: None)
                slow = rosbag.read_bag_samples(bag, "/odom", "asphalt")
            (yaw_fast,), (yaw_slow,) = fast.channels, slow.channels
            assert yaw_fast.values.tolist() == yaw_slow.values.tolist() == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]


def test_bag_joint_state_with_track_width_gives_the_turning_rate(rb, tmp_path):
    from cvtplan.missions.rosbag import import_bag
    e = rb.EPOCH_NS
    # wheel rates 1 and 3 rad/s at 0.1 m radius: sides 0.1 and 0.3 m/s; yaw (0.3 - 0.1) / 0.4 m = 0.5 rad/s
    bag = rb.write_bag(tmp_path / "js", "mcap", {"/js": ("sensor_msgs/msg/JointState", [
        (e + k * 10**9, e + k * 10**9, (("l", "r"), (1.0, 3.0))) for k in range(3)])})
    m, _ = import_bag(bag, "/js", "asphalt", joints=["l", "r"], wheel_radius_m=0.1, track_width_m=0.4)
    assert m.speed_m_s == pytest.approx([0.2] * 3)
    assert m.channels["speed_left_m_s"] == pytest.approx([0.1] * 3)
    assert m.channels["yaw_rate_rad_s"] == pytest.approx([0.5] * 3)


def test_bag_battery_must_cover_the_mission(rb, tmp_path):
    from cvtplan.missions.rosbag import bag_topics, import_bag
    # the battery from 1 s on (k = 2..8 of the 0.5-s messages): its first value held over 0..1 s
    e = rb.EPOCH_NS
    bag = rb.write_bag(tmp_path / "late", "mcap", {
        "/odom": ("nav_msgs/msg/Odometry", [(e + k * 25 * 10**7, e + k * 25 * 10**7, (0.5, 0.0)) for k in range(17)]),
        "/battery": (BATTERY, [(e + k * 5 * 10**8, e + k * 5 * 10**8, (-2.0, 25.0)) for k in range(2, 9)]),
    })
    m, report = import_bag(bag, "/odom", "asphalt", battery_topic="/battery")
    assert m.charge_C == pytest.approx(8.0)  # 2 A over 4 s, 1 s of it held
    assert "current_A: end values held over 1 s at the start" in str(report)
    with pytest.raises(InputError, match=r"message 0 \(from 0\): -current of /battery .* starts 1 s after the "
                                         r"mission starts, more than --max-gap-s 0.75 s"):
        import_bag(bag, "/odom", "asphalt", battery_topic="/battery", max_gap_s=0.75)
    rows = {t.topic: t for t in bag_topics(bag)}
    assert rows["/battery"].how.startswith("--battery-topic /battery: current") and not rows["/battery"].importable


def test_bag_battery_gap_follows_the_gap_rule(rb, tmp_path):
    from cvtplan.missions.rosbag import import_bag
    e = rb.EPOCH_NS
    stamps = [0, 1, 9, 10]  # 8 s without a battery message, longer than --max-gap-s 5 s
    bag = rb.write_bag(tmp_path / "gap", "sqlite3", {
        "/odom": ("nav_msgs/msg/Odometry", [(e + k * 10**9, e + k * 10**9, (0.5, 0.0)) for k in range(11)]),
        "/battery": (BATTERY, [(e + s * 10**9, e + s * 10**9, (-1.0, 25.0)) for s in stamps]),
    })
    with pytest.raises(InputError, match=r"topic /battery, message 2 \(from 0\): a gap of 8 s since the previous "
                                         r"sample of -current of /battery"):
        import_bag(bag, "/odom", "asphalt", battery_topic="/battery")
    m, _ = import_bag(bag, "/odom", "asphalt", battery_topic="/battery", gap="interpolate")
    assert m.charge_C == pytest.approx(10.0)


def test_bag_voltage_not_measured_is_left_out(rb, tmp_path):
    from cvtplan.missions.rosbag import import_bag
    bag = battery_bag(rb, tmp_path / "nv", "sqlite3", voltages=[float("nan")] * 9)
    m, _ = import_bag(bag, "/odom", "asphalt", battery_topic="/battery")
    assert list(m.channels) == ["current_A", "yaw_rate_rad_s"]


@pytest.mark.parametrize("extra, make, message", [
    (["--battery-topic", "/batery"], {}, "--battery-topic /batery: "),
    (["--battery-topic", "/odom"], {}, "--battery-topic /odom: the topic is nav_msgs/msg/Odometry, not "
                                       "sensor_msgs/msg/BatteryState"),
    (["--battery-topic", "/battery"], dict(currents=[-1.0, -1.0, float("nan")] + [-1.0] * 6),
     "topic /battery, message 2 (from 0): BatteryState current = nan: must be a finite number"),
    (["--track-width-m", "0.5"], {}, "--track-width-m 0.5: topic /odom is nav_msgs/msg/Odometry, whose turning "
                                     "rate is its twist.twist.angular.z"),
    (["--current-cols", "a,b"], {}, "--current-cols: "),
])
def test_bag_bad_channel_options_exit_2_with_one_line(rb, tmp_path, extra, make, message):
    bag = battery_bag(rb, tmp_path / "run", "ros1", **make)
    out = tmp_path / "out"
    out.mkdir()
    code, stdout, stderr = run(["mission", "import", bag, "--topic", "/odom", "--terrain", "asphalt",
                                *extra, "--out", out / "m.csv"])
    assert code == 2, (stdout, stderr)
    assert message in stderr and stderr.count("\n") == 1, stderr
    assert list(out.iterdir()) == []
    if extra[1] == "/batery":
        assert "(did you mean '/battery'?)" in stderr

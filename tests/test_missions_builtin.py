"""Built-in missions (missions/catalog.py, missions/data/) and load_mission."""
import math
import os
import subprocess
import sys
import zipfile
from fractions import Fraction
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from cvtplan.messages.errors import InputError
from cvtplan.missions import EOD_PAPER_HISTOGRAM, builtin_names, eod_paper_mission, load_mission, to_toml_text

REPO = Path(__file__).resolve().parents[1]
BUILTINS = ["constant-0.16", "eod-paper", "patrol", "site-inspection"]


def test_the_built_ins_are_listed():
    assert set(BUILTINS) <= set(builtin_names()), builtin_names()


def test_data_files_are_found_through_importlib_resources():
    data = resources.files("cvtplan.missions").joinpath("data")
    names = {entry.name for entry in data.iterdir()}
    assert {f"{n}.toml" for n in BUILTINS} <= names, names


@pytest.mark.parametrize("name", BUILTINS)
def test_built_ins_are_plannable(name):
    m = load_mission(name)
    assert m.name == name, "the file's name matches its file name"
    assert m.max_speed_m_s <= 2.4, "within what the 2.5 m/s design drives"
    assert np.abs(m.grade_percent).max() <= 10.0, "modest grades"
    assert 10 * 60 <= m.duration_s <= 60 * 60, "10 to 60 min"
    assert m.description.strip(), "assumptions are written in the file"
    assert np.diff(m.time_s).max() <= 1.5 + 1e-9, "1 s grid; grid points near breakpoints give way"
    if m.segment_plan.accel_limit_m_s2 is not None:
        a = np.abs(np.diff(m.speed_m_s) / np.diff(m.time_s)).max()
        assert a <= m.segment_plan.accel_limit_m_s2 * (1 + 1e-9), "bounded acceleration"


def test_constant_016_is_one_hour_at_016():
    m = load_mission("constant-0.16")
    assert m.duration_s == 3600.0 and set(m.speed_m_s.tolist()) == {0.16}
    assert m.distance_m == pytest.approx(0.16 * 3600), "576 m"
    assert m.terrains_used == ("asphalt",)


def test_site_inspection_duration_and_distance_by_hand():
    m = load_mission("site-inspection")
    # At 0.5 m/s^2, segment by segment (ramp time + rest at speed): stop 10; 1000 m at 2:
    # 4 + 996/2; 150 m at 1 from 2: 2 + 147/1; stop 30; 20 m at 0.2: 0.4 + 19.96/0.2;
    # stop 45; 15 m at 0.1: 0.2 + 14.99/0.1; stop 60; 25 m at 0.3: 0.6 + 24.91/0.3; stop 40;
    # 10 m at 0.15: 0.3 + 9.9775/0.15; stop 90; 20 m at 0.25: 0.5 + 19.9375/0.25; stop 30;
    # 150 m at 1: 2 + 149; 1000 m at 2 from 1: 2 + 997/2; stop 10.
    duration = (10 + 502 + 149 + 30 + 100.2 + 45 + 150.1 + 60 + (0.6 + 24.91 / 0.3) + 40
                + (0.3 + 9.9775 / 0.15) + 90 + 80.25 + 30 + 151 + 500.5 + 10)
    assert m.duration_s == pytest.approx(duration, abs=1e-9), "2098.5 s"
    # The distance segments' 2390 m plus the decelerations inside the stops:
    # 1 m (1 -> 0), 0.04, 0.01, 0.09, 0.0225, 0.0625 (slow passes) and 4 m (2 -> 0).
    assert m.distance_m == pytest.approx(2390 + 1 + 0.04 + 0.01 + 0.09 + 0.0225 + 0.0625 + 4, abs=1e-9)


# The patrol's duration by hand, segment by segment, at a = 0.4 m/s^2.  A distance segment
# from v0 to v takes the ramp |v - v0| / a (covering (v0 + v)/2 of it) and then the rest of
# its distance at v; a duration segment (the stops) takes its duration, ramp inside.
#   seg  kind       v0 -> v    ramp s  ramp m   time s
#    1   5 s        0   0      -       -          5
#    2   60 m       0   0.6    1.5     0.45       1.5 + 59.55/0.6   = 100.75
#    3   10 s       0.6 0      -       -         10
#    4   200 m      0   1.5    3.75    2.8125     3.75 + 197.1875/1.5 = 135.208333...
#    5   120 m      1.5 1.0    1.25    1.5625     1.25 + 118.4375/1.0 = 119.6875
#    6   15 s       1.0 0      -       -         15
#    7   150 m      0   0.8    2.0     0.8        2 + 149.2/0.8     = 188.5
#    8   100 m      0.8 0.5    0.75    0.4875     0.75 + 99.5125/0.5 = 199.775
#    9   20 s       0.5 0      -       -         20
#   10   100 m      0   0.7    1.75    0.6125     1.75 + 99.3875/0.7 = 143.732142857...
#   11   80 m       0.7 0.4    0.75    0.4125     0.75 + 79.5875/0.4 = 199.71875
#   12   200 m      0.4 1.2    2.0     1.6        2 + 198.4/1.2     = 167.333333...
#   13   15 s       1.2 0      -       -         15
#   14   250 m      0   1.8    4.5     4.05       4.5 + 245.95/1.8  = 141.138888...
#   15   60 m       1.8 0.6    3.0     3.6        3 + 56.4/0.6      = 97
#   16   5 s        0.6 0      -       -          5
# Sum: 1562.8439484126984 s (the exact fractions below).
PATROL_HAND_DURATION_S = float(
    Fraction(5) + Fraction(10075, 100) + 10 + Fraction(811250, 6000) + Fraction(1196875, 10000) + 15
    + Fraction(1885, 10) + Fraction(199775, 1000) + 20 + (Fraction(175, 100) + Fraction(993875, 7000))
    + Fraction(19971875, 100000) + (2 + Fraction(1984, 12)) + 15 + (Fraction(45, 10) + Fraction(24595, 180))
    + 97 + 5)


def _patrol_segments() -> list[dict]:
    """The patrol's segments read straight from its TOML file (not through missions)."""
    import tomllib
    path = Path(__file__).resolve().parents[1] / "missions" / "data" / "patrol.toml"
    return tomllib.loads(path.read_text(encoding="utf-8"))["segment"]


def _segment_durations_s(segments, accel_m_s2=0.4) -> float:
    """The rule of the comment above, applied to every segment."""
    total, v0 = [], segments[0]["speed_m_s"]
    for seg in segments:
        v = seg["speed_m_s"]
        if "duration_s" in seg:
            total.append(seg["duration_s"])
        else:
            ramp_s = abs(v - v0) / accel_m_s2
            total.append(ramp_s + (seg["distance_m"] - 0.5 * (v0 + v) * ramp_s) / v)
        v0 = v
    return math.fsum(total)


def test_patrol_hand_timing_is_the_segment_rule():
    assert pytest.approx(1562.8439484126984, rel=1e-15) == PATROL_HAND_DURATION_S
    assert _segment_durations_s(_patrol_segments()) == pytest.approx(PATROL_HAND_DURATION_S, rel=1e-14)


def test_patrol_duration_distance_and_closed_loop():
    m = load_mission("patrol")
    # At 0.4 m/s^2: distance segments 1320 m, plus the decelerations inside the five stops:
    # 0.6 -> 0 (0.45 m), 1.0 -> 0 (1.25), 0.5 -> 0 (0.3125), 1.2 -> 0 (1.8), 0.6 -> 0 (0.45).
    assert m.distance_m == pytest.approx(1320 + 0.45 + 1.25 + 0.3125 + 1.8 + 0.45, abs=1e-9)
    assert m.duration_s == pytest.approx(PATROL_HAND_DURATION_S, rel=1e-12), "sum of the hand-timed segments"
    assert m.duration_s == pytest.approx(_segment_durations_s(_patrol_segments()), rel=1e-12)
    assert set(m.terrains_used) == {"tile", "asphalt", "gravel", "grass", "dirt", "brush"}
    climb_m = np.sum(m.grade_percent[:-1] / 100 * 0.5 * (m.speed_m_s[1:] + m.speed_m_s[:-1]) * np.diff(m.time_s))
    # Grades are chosen to cancel over the loop; only the 1.25 m deceleration into the stop
    # on the 5 % gravel climbs 0.0625 m more.
    assert climb_m == pytest.approx(0.0625, abs=1e-9)


def test_eod_histogram_is_stated_and_mostly_slow():
    h = EOD_PAPER_HISTOGRAM
    assert math.fsum(h.percents) + h.standstill_percent == pytest.approx(100.0)
    slow = h.standstill_percent + sum(p for p, hi in zip(h.percents, h.bin_edges_m_s[1:], strict=False) if hi <= 0.5)
    assert slow > 50, "the majority of the mission at rest or moving slowly"
    assert h.bin_edges_m_s[0] == 0 and h.bin_edges_m_s[-1] <= 2.5
    assert "Assumed" in h.note


def test_eod_paper_follows_its_histogram():
    m = load_mission("eod-paper")
    h = EOD_PAPER_HISTOGRAM
    shares = 100 * m.speed_histogram(h.bin_edges_m_s)
    assert 100 * m.standstill_share == pytest.approx(h.standstill_percent, abs=0.1)
    assert shares[0] - 100 * m.standstill_share == pytest.approx(h.percents[0], abs=0.1)
    assert shares[1:] == pytest.approx(h.percents[1:], abs=0.1)
    assert m.duration_s == pytest.approx(1800.0, abs=0.01)
    assert h.table() in m.description and "reconstruction" in m.description


def test_eod_paper_file_is_what_the_fixed_seed_produces():
    stored = (REPO / "missions" / "data" / "eod-paper.toml").read_text(encoding="utf-8")
    assert to_toml_text(eod_paper_mission()) == stored, "regenerate with python -m cvtplan.missions.regenerate_builtins"


def test_load_mission_by_path(tmp_path):
    (tmp_path / "a.csv").write_text("time_s,speed_m_s\n0,0\n1,1\n")
    (tmp_path / "b.TOML").write_text('[[segment]]\nduration_s = 2\nspeed_m_s = 1\nterrain = "tile"\n')
    assert load_mission(tmp_path / "a.csv").distance_m == 0.5
    assert load_mission(str(tmp_path / "b.TOML")).terrains_used == ("tile",), "extension in any case"


@pytest.mark.parametrize("name, message", [
    ("patrl", "unknown mission 'patrl' (did you mean 'patrol'?); built-in missions: constant-0.16, eod-paper"),
    ("nothing-like-it", "or give a .csv or .toml file"),
    ("missing.csv", "missing.csv: mission file not found"),
])
def test_load_mission_errors(name, message):
    with pytest.raises(InputError) as e:
        load_mission(name)
    assert message in str(e.value), str(e.value)


def test_existing_file_of_unknown_type(tmp_path):
    p = tmp_path / "mission.txt"
    p.write_text("time_s,speed_m_s\n")
    with pytest.raises(InputError, match="unknown mission file type '.txt': expected .csv or .toml"):
        load_mission(p)


def _run(code, pythonpath, cwd):
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=300)


CHECK = ("from cvtplan import missions; import sys; assert missions.__file__.startswith(sys.argv[0] if False else {root!r}), "
         "missions.__file__; print(sorted(missions.builtin_names())); "
         "print(missions.load_mission('eod-paper').duration_s)")


def test_built_ins_load_from_a_zipped_package(tmp_path):
    # A zip has no file system paths: only importlib.resources finds data in it.
    archive = tmp_path / "pkg.zip"
    with zipfile.ZipFile(archive, "w") as z:   # laid out as installed: cvtplan/, cvtplan/missions/, ...
        for f in ("__init__.py", "_version.py"):
            z.write(REPO / "cvtplan" / f, f"cvtplan/{f}")
        for package in ("missions", "models", "messages", "parameters", "runtime"):   # what missions imports
            for f in (REPO / package).rglob("*"):
                if f.is_file() and "__pycache__" not in f.parts:
                    z.write(f, "cvtplan/" + f.relative_to(REPO).as_posix())
    r = _run(CHECK.format(root=str(archive)), archive, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0] == str(sorted(builtin_names()))



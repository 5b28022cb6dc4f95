"""Issue 21's acceptance: SIGINT (and SIGTERM) at ten points spread over each long command's
run exits with the signal's code and one line, and nothing half-written (the exit's latency,
within a second on an idle machine, is measured by benchmarks/bench_signals.py: under
parallel test workers a wall-clock bound would fail for the machine's load, not a defect).

optimize's ten points are in test_hardening_run.py; here are the other long commands: plan
of a 24-h mission (its pre-check, the NLP build, the interior-point iterations on 300,000
variables, the dense check, the writing of the outputs), sweep (between and inside its
cases; results.jsonl keeps whole lines only and the summary files are all there or none),
mpc (the full-mission optimum and the receding-horizon steps), preview (each horizon) and
calibrate (the fit and each cross-validation refit, on four short BorealTC runs).
Each point runs the installed ``cvtplan`` in its own process (:mod:`signal_points`).
"""
from __future__ import annotations

import json
import signal

import numpy as np
import pytest
from signal_points import assert_stopped, files_under, interrupt_at, point_id

INT, TERM = signal.SIGINT, signal.SIGTERM


def _write_mission(path, t, v) -> None:
    path.write_text("time_s,speed_m_s\n" + "".join(f"{a:g},{b:.4f}\n" for a, b in zip(t, v, strict=True)))


def day_mission(path, step_s: float) -> None:
    """24 h of driving with a stop every half hour, sampled every ``step_s``."""
    t = np.arange(0.0, 86400.0 + step_s / 2, step_s)
    v = np.clip(0.6 + 0.4 * np.sin(t / 300.0), 0.0, None)
    v[(t % 1800.0) < 60.0] = 0.0
    _write_mission(path, t, v)


def short_mission(path, duration_s: float) -> None:
    t = np.arange(0.0, duration_s + 0.5, 1.0)
    v = np.clip(0.8 + 0.5 * np.sin(t / 20.0), 0.0, None)
    v[0], v[-1] = 0.0, 0.0
    _write_mission(path, t, v)


def _outputs_whole_or_none(folder, names: set[str], rc: int) -> None:
    """An interrupted run wrote nothing; a run the signal reached once its outputs were in
    place reports success (exit 0) with every output there."""
    left = set(files_under(folder)) if folder.exists() else set()
    if rc == 0:
        assert names <= left, f"success claimed with outputs missing: {sorted(names - left)}"
    else:
        assert not left, f"nothing written, nothing half-written: {sorted(left)}"


# ---------------------------------------------------------------------------- plan, 24 h
#: (mesh, line, delay, signal): "day" is the planner's own mesh of a 24-h mission (43,000
#: intervals, 300,000 variables), "coarse" the same day on 30-s intervals, so that the last
#: phases (the dense check, the writing) come within seconds.
PLAN_POINTS = [
    ("day", "intervals", 0.2, INT),
    ("day", "intervals", 0.8, INT),
    ("day", "building the collocation NLP", 0.0, INT),
    ("day", "interior point:", 0.3, TERM),
    ("day", "iteration    0", 0.5, INT),
    ("day", "iteration    5", 1.0, INT),
    ("day", "iteration   10", 0.4, INT),
    ("day", "iteration   15", 1.5, TERM),
    ("coarse", "Solve_Succeeded", 0.05, INT),
    ("coarse", "writing", 0.0, INT),
]


@pytest.mark.slow
@pytest.mark.parametrize("mesh, after, delay, signum", PLAN_POINTS,
                         ids=[f"{m}-{point_id(a, d, s)}" for m, a, d, s in PLAN_POINTS])
def test_a_signal_anywhere_in_a_24_h_plan_stops_it_within_a_second(tmp_path, mesh, after, delay, signum):
    day_mission(tmp_path / "day.csv", 4.0 if mesh == "day" else 30.0)
    extra = [] if mesh == "day" else ["--max-interval", "30"]
    r = interrupt_at(["plan", "day.csv", "--out", "res", "--json", "copy.json", *extra], tmp_path,
                     after, delay, signum)
    if r.rc == 0:   # the signal came once the outputs were complete: said so, not "interrupted"
        assert after == "writing", r.before + r.after
        _outputs_whole_or_none(tmp_path / "res", {"plan.json", "schedule.csv", "plan.png"}, 0)
        return
    assert_stopped(r, signum)
    assert files_under(tmp_path) == ["day.csv"], "nothing written, nothing half-written"


# ---------------------------------------------------------------------------- sweep
SWEEP = """name = "signals"
missions = ["short.csv"]
[grid]
"cvt.mass_kg" = [2.0, 3.0, 4.0, 5.0]
"robot.base_mass_kg" = [90.0, 110.0]
"""
SUMMARY = {"summary.csv", "sweep.json", "saving.png"}
SWEEP_POINTS = [
    ("running on this process", 0.0, INT),
    ("running on this process", 0.3, INT),
    ("[1/8]", 0.0, INT),
    ("[1/8]", 0.2, TERM),
    ("[2/8]", 0.4, INT),
    ("[3/8]", 0.1, INT),
    ("[4/8]", 0.6, TERM),
    ("[5/8]", 0.3, INT),
    ("[7/8]", 0.2, INT),
    ("[8/8]", 0.0, INT),
]


@pytest.mark.slow
@pytest.mark.parametrize("after, delay, signum", SWEEP_POINTS, ids=[point_id(*p) for p in SWEEP_POINTS])
def test_a_signal_anywhere_in_a_sweep_stops_it_within_a_second(tmp_path, after, delay, signum):
    short_mission(tmp_path / "short.csv", 60.0)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    r = interrupt_at(["sweep", "sweep.toml", "--out", "out"], tmp_path, after, delay, signum)
    out = tmp_path / "out"
    left = set(files_under(out)) if out.exists() else set()
    if r.rc == 0:
        assert after == "[8/8]" and left >= SUMMARY, (r.after, left)
        return
    word = f"interrupted ({signal.Signals(signum).name})"
    assert_stopped(r, signum, starts=f"cvtplan sweep: {word}; ")
    assert not (left & SUMMARY), f"the summary files come together at the end, or not at all: {left}"
    results = out / "results.jsonl"
    if results.exists():   # the cases finished before the signal, each a whole line
        lines = results.read_text().splitlines()
        assert results.read_text().endswith("\n") or not lines
        assert all(json.loads(line)["status"] == "ok" for line in lines)
        # every case written printed its progress line, before the signal or (at most one) after
        # it; a case the signal cut between its record and its line is the one more allowed
        done = sum(1 for line in (r.before + r.after).splitlines() if line.startswith("["))
        assert done <= len(lines) <= done + 1, (r.before, r.after, len(lines))


# ---------------------------------------------------------------------------- mpc
MPC_POINTS = [
    ("planning the full-mission optimum", 0.05, INT),
    ("planning the full-mission optimum", 0.4, INT),
    ("planning the full-mission optimum", 0.8, TERM),
    ("step 12/", 0.0, INT),
    ("step 24/", 0.2, INT),
    ("step 48/", 0.1, INT),
    ("step 60/", 0.3, TERM),
    ("step 84/", 0.05, INT),
    ("step 108/", 0.2, INT),
    ("step 120/", 0.0, INT),
]


@pytest.mark.slow
@pytest.mark.parametrize("after, delay, signum", MPC_POINTS, ids=[point_id(*p) for p in MPC_POINTS])
def test_a_signal_anywhere_in_mpc_stops_it_within_a_second(tmp_path, after, delay, signum):
    short_mission(tmp_path / "short.csv", 60.0)
    r = interrupt_at(["mpc", "short.csv", "--horizon-s", "10", "--out", "res", "--json", "copy.json"], tmp_path,
                     after, delay, signum)
    if r.rc == 0:
        assert after == "step 120/", r.before + r.after
        assert (tmp_path / "copy.json").exists() and (tmp_path / "res").exists()
        return
    assert_stopped(r, signum)
    assert files_under(tmp_path) == ["short.csv"], "nothing written, nothing half-written"


# ---------------------------------------------------------------------------- preview
PREVIEW_POINTS = [
    ("the full-mission optimum", 0.05, INT),
    ("the full-mission optimum", 0.5, INT),
    ("2 s horizon", 0.0, INT),
    ("2 s horizon", 0.6, TERM),
    ("5 s horizon", 0.2, INT),
    ("5 s horizon", 1.0, INT),
    ("10 s horizon", 0.1, INT),
    ("10 s horizon", 0.8, TERM),
    ("writing the outputs", 0.0, INT),
    ("writing the outputs", 0.2, INT),
]


@pytest.mark.slow
@pytest.mark.parametrize("after, delay, signum", PREVIEW_POINTS, ids=[point_id(*p) for p in PREVIEW_POINTS])
def test_a_signal_anywhere_in_preview_stops_it_within_a_second(tmp_path, after, delay, signum):
    short_mission(tmp_path / "short.csv", 40.0)
    r = interrupt_at(["preview", "short.csv", "--horizons", "2,5,10", "--out", "res", "--json", "copy.json"],
                     tmp_path, after, delay, signum)
    if r.rc == 0:
        assert after == "writing the outputs", r.before + r.after
        assert (tmp_path / "copy.json").exists() and (tmp_path / "res").exists()
        return
    assert_stopped(r, signum)
    assert files_under(tmp_path) == ["short.csv"], "nothing written, nothing half-written"


# ---------------------------------------------------------------------------- calibrate
CALIBRATE_POINTS = [
    ("fitting 6 keys", 0.05, INT),
    ("fitting 6 keys", 0.3, INT),
    ("fitting 6 keys", 0.8, TERM),
    ("cross-validation 1/4", 0.0, INT),
    ("cross-validation 1/4", 0.3, INT),
    ("cross-validation 2/4", 0.1, TERM),
    ("cross-validation 3/4", 0.2, INT),
    ("cross-validation 4/4", 0.0, INT),
    ("cross-validation 4/4", 0.3, INT),
    ("cross-validation 4/4", 1.5, INT),
]
#: Four short BorealTC runs of two terrains (about 3 minutes of data): a calibration of a few
#: seconds, with a fit and four cross-validation refits to interrupt.
CAL_LOGS = ("asphalt-pro_00", "asphalt-pro_02", "ice-pro_03", "ice-pro_05")


@pytest.fixture(scope="module")
def calibration_logs(tmp_path_factory):
    """Six BorealTC runs (two terrains) imported with their measured current."""
    from conftest import BOREALTC, SKIP_NO_BOREALTC

    from cvtplan.cli.main import main
    if not all((BOREALTC / f"{n}.csv").exists() for n in CAL_LOGS):
        pytest.skip(SKIP_NO_BOREALTC)
    folder = tmp_path_factory.mktemp("logs")
    for n in CAL_LOGS:
        assert main(["mission", "import", str(BOREALTC / f"{n}.csv"), "--time-col", "time", "--speed-cols",
                     "velL,velR", "--current-cols", "curL,curR", "--track-width-m", "0.555", "--terrain",
                     n.split("-")[0], "--out", str(folder / f"{n}.csv"), "-q"]) == 0
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("after, delay, signum", CALIBRATE_POINTS, ids=[point_id(*p) for p in CALIBRATE_POINTS])
def test_a_signal_anywhere_in_calibrate_stops_it_within_a_second(tmp_path, calibration_logs, after, delay, signum):
    import shutil

    from conftest import CHECKOUT
    for n in CAL_LOGS:
        shutil.copy(calibration_logs / f"{n}.csv", tmp_path)
    shutil.copy(CHECKOUT / "examples" / "husky.toml", tmp_path)
    inputs = files_under(tmp_path)
    r = interrupt_at(["calibrate", *[f"{n}.csv" for n in CAL_LOGS], "--params", "husky.toml", "--fit", "terrain",
                      "--out", "cal", "--json", "copy.json"], tmp_path, after, delay, signum)
    if r.rc == 0:   # the outputs were complete before the signal arrived
        assert after == "cross-validation 4/4", r.before + r.after
        assert {"calibrated.toml", "calibration.json", "calibration.md"} <= set(files_under(tmp_path / "cal"))
        return
    assert_stopped(r, signum)
    assert files_under(tmp_path) == inputs, "nothing written, nothing half-written"

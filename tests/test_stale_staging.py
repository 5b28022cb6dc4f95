"""Staging left by a killed run is removed by the next run that writes there (issue 29 item 5).

A ``kill -9`` while a command writes its outputs leaves its staging folder
(``.OUT.PID@HOST.XXXXXXXX.partial``) or temporary file beside the output.  The next run that
writes that output removes those whose process is dead and that are older than its start --
and nothing else: not a live run's staging, not another output's, not a name of another pattern.
"""
from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import CHECKOUT

from cvtplan.cli.main import main
from cvtplan.runtime.files import STALE_UNOWNED_S, host_tag

MISSION_TEXT = "time_s,speed_m_s\n0,0\n1,0.4\n2,0.8\n3,0.8\n4,0.4\n5,0\n"
SCRIPT = Path(sys.executable).with_name("cvtplan")
HUSKY = CHECKOUT / "examples" / "husky.toml"


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([*argv, "-q"])
    return rc, err.getvalue()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture
def live_pid():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield p.pid
    p.kill()
    p.wait()


def _folder(where: Path, name: str, age_s: float, with_file: bool = True) -> Path:
    where.mkdir(parents=True, exist_ok=True)
    d = where / name
    d.mkdir()
    if with_file:
        (d / "calibrated.toml").write_text("half")
    t = time.time() - age_s
    os.utime(d, (t, t))
    return d


def test_a_run_removes_dead_runs_staging_beside_its_output_and_keeps_the_rest(tmp_path, live_pid):
    host, dead = host_tag(), _dead_pid()
    old = STALE_UNOWNED_S + 600
    stale = [_folder(tmp_path, f".out.{dead}@{host}.abcdefgh.partial", 5),            # a dead run's, beside OUT
             _folder(tmp_path, ".out.qrstuvwx.partial", old)]                          # cvtplan 0.1's, an old one
    kept = [_folder(tmp_path, f".out.{live_pid}@{host}.ijklmnop.partial", 5),         # a live run's
            _folder(tmp_path, f".out.{dead}@{host}.zzzzzzzz.partial", -60),           # newer than the run
            _folder(tmp_path, f".out.{dead}@elsewhere.abcdefgh.partial", 5),          # another host's, recent
            _folder(tmp_path, ".out.recent00.partial", 60),                            # 0.1's, recent
            _folder(tmp_path, f".other.{dead}@{host}.abcdefgh.partial", 5),           # another output's
            _folder(tmp_path, f".out.{dead}@{host}.abcdefgh.partial.keep", 5),        # not the pattern
            _folder(tmp_path, f"out.{dead}@{host}.abcdefgh.partial", 5)]              # not hidden: the user's
    (tmp_path / f".out.{dead}@{host}.filefile.partial").write_text("a file, not a staging folder")
    kept.append(tmp_path / f".out.{dead}@{host}.filefile.partial")
    m = tmp_path / "m.csv"
    m.write_text(MISSION_TEXT)
    rc, err = _run(["plan", str(m), "--out", str(tmp_path / "out"), "--max-interval", "0.5"])
    assert rc == 0, err
    assert (tmp_path / "out" / "plan.json").is_file()
    assert [d.name for d in stale if d.exists()] == []
    assert [d.name for d in kept if not d.exists()] == []
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".out.") and q.name.endswith(".partial")
                and q not in kept]


def test_a_run_into_an_existing_folder_removes_the_staging_inside_it(tmp_path, live_pid):
    host, dead = host_tag(), _dead_pid()
    out = tmp_path / "out"
    stale = _folder(out, f".out.{dead}@{host}.abcdefgh.partial", 5)
    live = _folder(out, f".out.{live_pid}@{host}.abcdefgh.partial", 5)
    m = tmp_path / "m.csv"
    m.write_text(MISSION_TEXT)
    rc, err = _run(["plan", str(m), "--json", str(out / "p.json"), "--max-interval", "0.5"])
    assert rc == 0, err
    assert not stale.exists() and live.exists()


def test_a_temporary_file_of_a_killed_single_file_write_is_removed(tmp_path, live_pid):
    host, dead = host_tag(), _dead_pid()
    stale = tmp_path / f".p.toml.{dead}@{host}.abcdefgh.tmp"
    live = tmp_path / f".p.toml.{live_pid}@{host}.abcdefgh.tmp"
    other = tmp_path / f".q.toml.{dead}@{host}.abcdefgh.tmp"
    for f in (stale, live, other):
        f.write_text("half")
        t = time.time() - 5
        os.utime(f, (t, t))
    rc, err = _run(["params", "--out", str(tmp_path / "p.toml")])
    assert rc == 0, err
    assert not stale.exists() and live.exists() and other.exists()


def _logs(folder: Path) -> list[Path]:
    """Three short logs with a measured current (a calibrate input)."""
    paths = []
    for j in range(3):
        rng = np.random.default_rng(j)
        t = np.arange(0.0, 60.0, 0.25)
        v = np.clip(0.6 + 0.4 * np.sin(t / 7 + j), 0.0, None)
        i = 2.0 + 6.0 * v + 0.3 * rng.standard_normal(t.size)
        p = folder / f"log{j}.csv"
        p.write_text("time_s,speed_m_s,terrain,current_A\n"
                     + "".join(f"{a:g},{b:.4f},asphalt,{c:.4f}\n" for a, b, c in zip(t, v, i, strict=True)))
        paths.append(p)
    return paths


@pytest.mark.slow
def test_kill_9_while_calibrate_writes_then_a_rerun_leaves_no_staging(tmp_path):
    logs = _logs(tmp_path)
    argv = [str(SCRIPT), "calibrate", *map(str, logs), "--params", str(HUSKY), "--fit", "terrain", "--out", "out", "-q"]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.Popen(argv, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    staged = None
    try:
        while p.poll() is None and staged is None:   # the staging folder appears when the writing starts
            staged = next((q for q in tmp_path.iterdir() if q.name.startswith(".out.") and q.name.endswith(".partial")),
                          None)
            if staged is None:
                time.sleep(0.0005)
        assert staged is not None, "calibrate finished before its staging folder was seen"
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    assert p.returncode == -signal.SIGKILL
    assert staged.is_dir() and not (tmp_path / "out").exists(), "the kill left its staging behind"
    r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert sorted(q.name for q in (tmp_path / "out").iterdir()) == sorted(
        ["calibrated.toml", "calibration.json", "calibration.md", "current.png", "parity.png", "charge.png",
         "heldout.png", "residuals.png"])
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == []


def test_a_sweep_removes_a_killed_sweeps_temporary_summary(tmp_path, live_pid):
    host, dead = host_tag(), _dead_pid()
    (tmp_path / "m.csv").write_text(MISSION_TEXT)
    (tmp_path / "s.toml").write_text('name = "s"\nmissions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = [3.8]\n'
                                     "[options]\nmax_interval_s = 0.5\n")
    out = tmp_path / "out"
    out.mkdir()
    stale = out / f".summary.csv.{dead}@{host}.abcdefgh.csv"
    live = out / f".summary.csv.{live_pid}@{host}.abcdefgh.csv"
    for f in (stale, live):
        f.write_text("half")
        t = time.time() - 5
        os.utime(f, (t, t))
    rc, err = _run(["sweep", str(tmp_path / "s.toml"), "--out", str(out)])
    assert rc == 0, err
    assert (out / "summary.csv").is_file() and not stale.exists() and live.exists()

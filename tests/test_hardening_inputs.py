"""Issue 21, items 2 and 3: hostile input files and values are exit 2 with one line.

Item 2: every input file is read through one checked open (cvtplan.runtime.files.open_input,
check_input_file for the files of a ROS bag): a folder, ``/dev/zero``, a named pipe (which
would block forever) or a file over its kind's size limit is refused before a byte is read.
Item 3: what used to leak as exit 1 (OverflowError, MemoryError, RecursionError, apsw's
CorruptError from corrupt bags; OverflowError from ``--max-interval 5e-324``; MemoryError
from ``--method dp`` on 2001 levels) and the two inconsistent ``--dp-levels`` checks.

The property test runs every command that reads a file (plan --params, plan MISSION,
plan --policy-file, mission import, mission topics, sweep CONFIG, check CONFIG, optimize
CONFIG, mpc, preview, sensitivity and policy MISSION, design and curves --params) on every
hostile input, each
in its own process (forked from one interpreter that has imported the CLI, so that the
whole set takes seconds), with a 1.5 GB address-space limit and a timeout: each must
exit 2 with one line on stderr, in under 2 s of CPU time (user + system: the wall time
depends on the machine's load, as under parallel test workers), with a peak resident size
under 500 MB and nothing written.
"""
from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from conftest import OUTSIDE_CWD

from cvtplan.cli import plan_command
from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.verification import dp as DP
from cvtplan.parameters.params import paper_preset
from cvtplan.runtime import files

posix_only = pytest.mark.skipif(not hasattr(os, "fork") or not hasattr(os, "mkfifo"),
                                reason="needs fork and named pipes (POSIX)")

GB = 1024 ** 3
MB = 1024 ** 2
AS_LIMIT = 3 * GB // 2          # the address-space limit of each run
MAX_RSS = 500 * MB              # the peak resident size each run must stay under
MAX_SECONDS = 2.0               # each run's CPU time (user + system), from fork to exit
KILL_AFTER_S = 30.0             # a run still going then, in wall time (a blocked read), is killed

NESTED = 100_000                # brackets inside one another
DIGITS = 10_000                 # digits of one number

# ------------------------------------------------------------------ the runner (one process)
# Reads a JSON list of cases; for each forks a child that limits its address space, sends
# stdout and stderr to files and runs the CLI's main(argv); the parent waits with a deadline
# and reports exit code, seconds, peak resident size (wait4) and whether it was killed.
RUNNER = r"""
import json, os, resource, signal, sys, time
cases, limit, kill_after = json.load(open(sys.argv[1])), int(sys.argv[2]), float(sys.argv[3])
from cvtplan.cli.main import main
import importlib
for name in PRELOAD:  # loaded once here, not in every run (a warm start: the runs time the work)
    try:
        importlib.import_module(name)
    except ImportError:
        pass
for case in cases:
    sys.stdout.flush(); sys.stderr.flush()
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        rc = 99
        try:
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            for fd, name in ((1, case["stdout"]), (2, case["stderr"])):
                os.dup2(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
            rc = main(case["argv"])
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
        except BaseException:
            rc = 98
        finally:
            try:
                sys.stdout.flush(); sys.stderr.flush()
            finally:
                os._exit(rc if isinstance(rc, int) else 97)
    killed = False
    while True:
        got, status, usage = os.wait4(pid, os.WNOHANG)
        if got:
            break
        if time.monotonic() - t0 > kill_after:
            os.kill(pid, signal.SIGKILL)
            got, status, usage = os.wait4(pid, 0)
            killed = True
            break
        time.sleep(0.002)
    seconds = time.monotonic() - t0
    rc = os.waitstatus_to_exitcode(status)
    print(json.dumps({"id": case["id"], "rc": rc, "seconds": seconds, "killed": killed,
                      "cpu_s": usage.ru_utime + usage.ru_stime, "max_rss": usage.ru_maxrss * 1024}), flush=True)
"""


#: What the commands import when they run, loaded by the runner before the runs.
PRELOAD = ("numpy", "cvtplan.missions", "cvtplan.missions.rosbag", "rosbags.highlevel", "rosbags.typesys",
           "cvtplan.parameters.params", "cvtplan.models.design", "cvtplan.cli.plan_command",
           "cvtplan.ocp.studies.sweep_config", "cvtplan.ocp.studies.check", "cvtplan.cli.sweep_command",
           "cvtplan.cli.check_command", "cvtplan.cli.optimize_command", "cvtplan.cli.mpc_command",
           "cvtplan.cli.policy_command", "cvtplan.cli.sensitivity_command", "cvtplan.cli.core_commands",
           "cvtplan.cli.calibrate_command", "cvtplan.ocp.studies.calibrate")


def run_cases(cases: list[dict], tmp: Path) -> dict[str, dict]:
    """Run ``cases`` ({"id", "argv"}) with the runner; {id: result with its stderr text}."""
    tmp.mkdir()
    for c in cases:
        c["stdout"] = str(tmp / f"{c['id']}.out")
        c["stderr"] = str(tmp / f"{c['id']}.err")
    spec = tmp / "cases.json"
    spec.write_text(json.dumps(cases))
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    code = RUNNER.replace("PRELOAD", repr(PRELOAD))
    r = subprocess.run([sys.executable, "-c", code, str(spec), str(AS_LIMIT), str(KILL_AFTER_S)],
                       cwd=OUTSIDE_CWD, capture_output=True, text=True, env=env,
                       timeout=60 + KILL_AFTER_S * len(cases))
    assert r.returncode == 0, r.stderr
    out = {}
    for line in r.stdout.splitlines():
        res = json.loads(line)
        res["stderr"] = Path(tmp / f"{res['id']}.err").read_text(errors="replace")
        out[res["id"]] = res
    return out


# ------------------------------------------------------------------ the hostile inputs
def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _bag_folder(path: Path, metadata: str) -> Path:
    path.mkdir()
    _write(path / "metadata.yaml", metadata)
    return path


# What each input format holds for "nested brackets" and "a 10,000-digit number"; each sits
# where a real value goes, so that only the reader can refuse it.
CONTENT = {
    "params": {"nested": "[robot]\nbase_mass_kg = " + "[" * NESTED + "\n",
               "digits": "[robot]\nbase_mass_kg = " + "7" * DIGITS + "\n"},
    "mission.csv": {"nested": "time_s,speed_m_s\n0,0.5\n1," + "[" * NESTED + "\n",
                    "digits": "time_s,speed_m_s\n0,0.5\n" + "7" * DIGITS + ",0.5\n"},
    "mission.toml": {"nested": "sample_period_s = " + "[" * NESTED + "\n",
                     "digits": "sample_period_s = " + "7" * DIGITS + "\n"
                               '[[segment]]\nduration_s = 10\nspeed_m_s = 1\nterrain = "asphalt"\n'},
    "log.csv": {"nested": "t,v\n0,0.5\n1," + "[" * NESTED + "\n",
                "digits": "t,v\n0,0.5\n" + "7" * DIGITS + ",0.5\n"},
    "sweep": {"nested": 'missions = ["eod-paper"]\n[grid]\n"cvt.mass_kg" = ' + "[" * NESTED + "\n",
              "digits": 'missions = ["eod-paper"]\n[grid]\n"cvt.mass_kg" = [' + "7" * DIGITS + "]\n"},
    "check": {"nested": '[[requirement]]\nquantity = "top_speed_m_s"\nmin = ' + "[" * NESTED + "\n",
              "digits": '[[requirement]]\nquantity = "top_speed_m_s"\nmin = ' + "7" * DIGITS + "\n"},
    "bag": {"nested": "a: " + "[" * NESTED + "\n",
            "digits": "rosbag2_bagfile_information:\n  version: " + "7" * DIGITS + "\n"},
    "optimize": {"nested": '[[mission]]\nmission = "patrol"\nweight = ' + "[" * NESTED + "\n",
                 "digits": '[[mission]]\nmission = "patrol"\nweight = ' + "7" * DIGITS + "\n"},
    "policy": {"nested": "[" * NESTED + "\n",
               "digits": '{"format_version": ' + "7" * DIGITS + "}\n"},
}
SUFFIX = {"params": ".toml", "mission.csv": ".csv", "mission.toml": ".toml", "log.csv": ".csv",
          "sweep": ".toml", "check": ".toml", "bag": ".mcap", "optimize": ".toml", "policy": ".json"}


def make_input(kind: str, fmt: str, where: Path) -> Path:
    """The hostile input ``kind`` in format ``fmt``, created in the folder ``where``."""
    where.mkdir(parents=True)
    suffix = SUFFIX[fmt]
    if kind == "dev-zero":
        return Path("/dev/zero")
    if kind == "zero-link":     # /dev/zero under a name the readers take
        p = where / f"zero{suffix}"
        p.symlink_to("/dev/zero")
        return p
    if kind == "fifo":          # nobody writes to it: a blocking open or read never returns
        p = where / f"fifo{suffix}"
        os.mkfifo(p)
        return p
    if kind == "sparse-2GB":    # no disk used
        p = where / f"sparse{suffix}"
        with open(p, "wb") as f:
            f.truncate(2 * GB)
        return p
    if kind == "folder":
        p = where / f"folder{suffix}"
        p.mkdir()
        return p
    if fmt == "bag":            # a ROS 2 bag folder whose metadata.yaml holds it
        return _bag_folder(where / "run", CONTENT[fmt][kind])
    return _write(where / f"input{suffix}", CONTENT[fmt][kind])


KINDS = ("dev-zero", "zero-link", "fifo", "sparse-2GB", "folder", "nested", "digits")


def commands(out: Path) -> dict[str, tuple[str, callable]]:
    """Command name -> (input format, argv for an input path)."""
    return {
        "plan --params": ("params", lambda p: ["plan", "eod-paper", "--params", str(p), "-q"]),
        "plan MISSION.csv": ("mission.csv", lambda p: ["plan", str(p), "-q"]),
        "plan MISSION.toml": ("mission.toml", lambda p: ["plan", str(p), "-q"]),
        "mission import LOG": ("log.csv", lambda p: ["mission", "import", str(p), "--time-col", "t", "--speed-cols",
                                                     "v", "--terrain", "asphalt", "--out", str(out / "m.csv")]),
        "mission import BAG": ("bag", lambda p: ["mission", "import", str(p), "--topic", "/odom", "--terrain",
                                                 "asphalt", "--out", str(out / "b.csv")]),
        "mission topics": ("bag", lambda p: ["mission", "topics", str(p)]),
        "sweep CONFIG": ("sweep", lambda p: ["sweep", str(p), "--out", str(out / "sweep"), "-q"]),
        "check CONFIG": ("check", lambda p: ["check", str(p), "--json", str(out / "check.json")]),
        "optimize CONFIG": ("optimize", lambda p: ["optimize", str(p), "--out", str(out / "design"), "-q"]),
        "plan --policy-file": ("policy", lambda p: ["plan", "eod-paper", "--policy-file", str(p), "-q"]),
        "mpc MISSION.csv": ("mission.csv", lambda p: ["mpc", str(p), "--horizon-s", "5", "--out", str(out / "mpc"),
                                                      "-q"]),
        "preview MISSION.csv": ("mission.csv", lambda p: ["preview", str(p), "--out", str(out / "preview"), "-q"]),
        "sensitivity MISSION.csv": ("mission.csv", lambda p: ["sensitivity", str(p), "-q"]),
        "policy MISSION.csv": ("mission.csv", lambda p: ["policy", str(p), "--out", str(out / "policy"), "-q"]),
        "design --params": ("params", lambda p: ["design", "--params", str(p), "-q"]),
        "calibrate MISSION.csv": ("mission.csv", lambda p: ["calibrate", str(p), "--fit", "terrain", "--out",
                                                            str(out / "cal"), "-q"]),
        "curves --params": ("params", lambda p: ["curves", "--params", str(p), "-q"]),
    }


def _assert_clean(res: dict, what: str) -> None:
    err = res["stderr"]
    assert not res["killed"], f"{what}: still running after {KILL_AFTER_S:g} s (blocked?)"
    assert res["rc"] == 2, f"{what}: exit {res['rc']}, stderr {err[:300]!r}"
    assert err.count("\n") == 1 and err.endswith("\n") and "Traceback" not in err, f"{what}: {err[:500]!r}"
    assert res["cpu_s"] < MAX_SECONDS, f"{what}: {res['cpu_s']:.2f} s of CPU time ({res['seconds']:.2f} s wall)"
    assert res["max_rss"] < MAX_RSS, f"{what}: peak resident size {res['max_rss'] / MB:.0f} MB"


@posix_only
def test_every_file_input_of_every_command_refuses_hostile_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    cases, named = [], {}
    for name, (fmt, argv) in commands(out).items():
        for kind in KINDS:
            cid = f"{name} {kind}".replace(" ", "_").replace("-", "_").replace(".", "_")
            path = make_input(kind, fmt, tmp_path / "in" / cid)
            cases.append({"id": cid, "argv": argv(path)})
            named[cid] = (name, kind, path)
    results = run_cases(cases, tmp_path / "run")
    assert set(results) == set(named)
    failures = []
    for cid, res in results.items():
        name, kind, path = named[cid]
        try:
            _assert_clean(res, f"{name} on {kind}")
            if kind in ("zero-link", "fifo", "sparse-2GB", "folder"):  # the message names the file
                assert path.name in res["stderr"], res["stderr"]
        except AssertionError as e:
            failures.append(str(e).split("\nassert")[0])
    assert not failures, "\n".join(failures)
    assert list(out.iterdir()) == [], "nothing written, not even a temporary file"


# ------------------------------------------------------------------ issue 29: hostile route values
ROUTE_LEG = '[[leg]]\nlength_m = {length}\nterrain = "asphalt"\nmax_speed_m_s = 1.5\n'
ROUTE_STOP = "[[stop]]\nafter_leg = 0\ndwell_s = {dwell}\n"


def _route(length="30.0", dwell="5.0", top="", legs=1) -> str:
    return top + ROUTE_LEG.format(length=length) + ROUTE_STOP.format(dwell=dwell) + ROUTE_LEG.format(length="30.0") * legs


#: Route values that used to leak as exit 1 (OverflowError, MemoryError) or as a message about
#: an internal artifact (``time_s[15]`` of the speed profile, "report this mission as a bug"),
#: and what the one line must say instead (the file's name is checked too).
HOSTILE_ROUTES = {
    "length_1e308": (_route(length="1e308"), "leg[0].length_m = 1e+308: the route would need"),
    "length_1e17": (_route(length="1e17"), "leg[0].length_m = 1e+17: the route would need"),
    "length_1e9": (_route(length="1e9"), "leg[0].length_m = 1e+09: the route would need"),
    "leg_300_km": (_route(length="3e5"), "leg[0].length_m = 300000: the route would need"),
    "length_1e_6": (_route(length="1e-6"), "leg[0].length_m = 1e-06: must be a finite number >= 0.01 m"),
    "length_1e_300": (_route(length="1e-300"), "leg[0].length_m = 1e-300: must be a finite number >= 0.01 m"),
    "dwell_1e10": (_route(dwell="1e10"), "stop[0].dwell_s = 10000000000.0: must be 0, or a finite number"),
    "dwell_1e_9": (_route(dwell="1e-9"), "stop[0].dwell_s = 1e-09: must be 0, or a finite number from 1e-06 s"),
    "budget_1e300": (_route(top="time_budget_s = 1e300\n"), "time_budget_s = 1e+300: must be a finite number > 0"),
    "name_100000": (_route(top='name = "' + "n" * 100_000 + '"\n'), "must be at most 200 characters"),
    "legs_250_of_1_km": (_route(legs=0) + ROUTE_LEG.format(length="1000.0") * 250, "the route would need"),
    "time_weight_1e300": (_route(top="time_weight_W = 1e300\n"), "time_weight_W = 1e+300: must be a finite number"),
    "accel_1e_300": (_route(top="max_accel_m_s2 = 1e-300\n"), "max_accel_m_s2 = 1e-300: too low to reach 0.02 m/s"),
}


def route_commands(out: Path) -> dict[str, callable]:
    """Every command that plans a route: argv for a route file (a config beside it names it)."""
    def config(p: Path, name: str, text: str) -> str:
        f = p.parent / name
        f.write_text(text)
        return str(f)
    return {
        "plan": lambda p: ["plan", str(p), "--out", str(out / "plan"), "-q"],
        "mpc": lambda p: ["mpc", str(p), "--horizon-m", "20", "--out", str(out / "mpc"), "-q"],
        "check": lambda p: ["check", config(p, "check.toml", f'[[requirement]]\nquantity = "trip_time_s"\n'
                                                            f'mission = "{p.name}"\nmax = 1e9\n'),
                            "--json", str(out / "check.json")],
        "optimize": lambda p: ["optimize", config(p, "opt.toml", f'[[mission]]\nmission = "{p.name}"\nweight = 1.0\n'
                                                                '[design.direct]\n"fixed_gear.ratio" = '
                                                                '{ min = 10.0, max = 60.0 }\n'),
                               "--out", str(out / "design"), "-q"],
        "sweep": lambda p: ["sweep", config(p, "sweep.toml", f'missions = ["{p.name}"]\n'),
                            "--out", str(out / "sweep"), "-q"],
    }


@posix_only
def test_every_route_command_refuses_hostile_route_values(tmp_path):
    """Issue 29, items 2 and 6: each hostile route value through plan, mpc, check, optimize
    and sweep: exit 2, one line naming the route file, the leg or stop and the key, in under
    2 s and 500 MB, nothing written (before: OverflowError, MemoryError, ``time_s[15]``)."""
    out = tmp_path / "out"
    out.mkdir()
    cases, named = [], {}
    for command, argv in route_commands(out).items():
        for kind, (text, message) in HOSTILE_ROUTES.items():
            cid = f"{command}_{kind}"
            folder = tmp_path / "in" / cid
            folder.mkdir(parents=True)
            route = _write(folder / "route.toml", text)
            cases.append({"id": cid, "argv": argv(route)})
            named[cid] = (command, kind, route, message)
    results = run_cases(cases, tmp_path / "run")
    failures = []
    for cid, res in results.items():
        command, kind, route, message = named[cid]
        try:
            _assert_clean(res, f"{command} on {kind}")
            assert route.name in res["stderr"] and message in res["stderr"], res["stderr"][:400]
            assert "time_s[" not in res["stderr"] and "report this mission as a bug" not in res["stderr"]
        except AssertionError as e:
            failures.append(str(e).split("\nassert")[0])
    assert not failures, "\n".join(failures)
    assert list(out.iterdir()) == [], "nothing written, not even a temporary file"


def cold_run(argv: list[str], tmp: Path) -> dict:
    """``python -m cvtplan ARGV`` from a fresh interpreter, under the same limits."""
    import resource
    import signal
    import time

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))
    err_path = tmp / "cold.err"
    with open(err_path, "w") as err:
        t0 = time.monotonic()
        p = subprocess.Popen([sys.executable, "-m", "cvtplan", *argv], cwd=OUTSIDE_CWD, stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=err, preexec_fn=limit)
        killed = False
        while True:
            got, status, usage = os.wait4(p.pid, os.WNOHANG)
            if got:
                break
            if time.monotonic() - t0 > KILL_AFTER_S + 20:
                os.kill(p.pid, signal.SIGKILL)
                got, status, usage = os.wait4(p.pid, 0)
                killed = True
                break
            time.sleep(0.01)
        p.returncode = os.waitstatus_to_exitcode(status)
    return {"rc": p.returncode, "killed": killed, "seconds": 0.0, "cpu_s": 0.0, "max_rss": usage.ru_maxrss * 1024,
            "stderr": err_path.read_text(errors="replace")}


@posix_only
def test_the_installed_command_refuses_a_named_pipe_and_dev_zero_from_a_cold_start(tmp_path):
    """The same from ``python -m cvtplan`` (the time is not held to 2 s here: it includes
    starting Python on a shared machine)."""
    fifo = tmp_path / "robot.toml"
    os.mkfifo(fifo)
    res = cold_run(["plan", "eod-paper", "--params", str(fifo), "-q"], tmp_path)
    _assert_clean(res, "plan --params FIFO")
    assert f"{fifo}: is a named pipe (FIFO)" in res["stderr"]
    res = cold_run(["mission", "import", "/dev/zero", "--time-col", "t", "--speed-cols", "v", "--terrain",
                    "asphalt", "--out", str(tmp_path / "m.csv")], tmp_path)
    _assert_clean(res, "mission import /dev/zero")
    assert not (tmp_path / "m.csv").exists()


@posix_only
def test_the_messages_say_what_the_file_is_and_what_is_allowed(tmp_path):
    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    sparse = tmp_path / "big.csv"
    with open(sparse, "wb") as f:
        f.truncate(2 * GB)
    log = tmp_path / "log.csv"
    with open(log, "wb") as f:
        f.truncate(files.MAX_LOG_BYTES + 1)
    bag = tmp_path / "run"
    bag.mkdir()
    _write(bag / "metadata.yaml", "x: 1\n")
    os.mkfifo(bag / "run_0.db3")
    cases = [
        {"id": "fifo", "argv": ["plan", "eod-paper", "--params", str(fifo), "-q"]},
        {"id": "zero", "argv": ["sweep", "/dev/zero", "-q"]},
        {"id": "sparse", "argv": ["plan", str(sparse), "-q"]},
        {"id": "log", "argv": ["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v",
                               "--terrain", "asphalt", "--out", str(tmp_path / "m.csv")]},
        {"id": "bagfifo", "argv": ["mission", "topics", str(bag)]},
    ]
    res = run_cases(cases, tmp_path / "runs")
    for r in res.values():
        _assert_clean(r, r["id"])
    assert f"{fifo}: is a named pipe (FIFO), not a regular file: give the parameter file as a regular file" \
        in res["fifo"]["stderr"]
    assert "/dev/zero: is a character device, not a regular file" in res["zero"]["stderr"]
    assert (f"{sparse}: the mission file is 2 GB (2147483648 bytes), over the 256 MB limit for a mission "
            "file: give a smaller file\n") in res["sparse"]["stderr"]
    assert "the log file is 1 GB (1073741825 bytes), over the 1 GB limit for a log file" in res["log"]["stderr"]
    assert f"{bag / 'run_0.db3'}: is a named pipe (FIFO), not a regular file" in res["bagfifo"]["stderr"]


def test_the_size_limits_are_what_the_documentation_states():
    assert files.MAX_CONFIG_BYTES == 4 * MB
    assert files.MAX_MISSION_TOML_BYTES == 16 * MB
    assert files.MAX_MISSION_CSV_BYTES == 256 * MB
    assert files.MAX_LOG_BYTES == 1024 * MB
    assert files.MAX_POLICY_BYTES == 16 * MB
    # a mission CSV of the most samples a mission may have, at ~100 bytes a row, fits
    from cvtplan.missions.mission import MAX_SAMPLES
    assert MAX_SAMPLES * 100 < files.MAX_MISSION_CSV_BYTES
    # a 24-h log at 100 Hz: "86399.99,0.4567,0.4571,asphalt\n" is about 32 bytes; 2x room
    assert files.MAX_LOG_BYTES > 24 * 3600 * 100 * 32 * 2


def test_a_file_at_the_limit_is_read_and_one_byte_more_is_not(tmp_path):
    p = tmp_path / "p.toml"
    p.write_bytes(b"#" * 1000)
    assert files.read_bytes(p, "parameter file", 1000) == b"#" * 1000
    p.write_bytes(b"#" * 1001)
    with pytest.raises(InputError, match=r"p\.toml: the parameter file is 1001 bytes, over the 1000 bytes limit "
                                         r"for a parameter file: give a smaller file$"):
        files.read_bytes(p, "parameter file", 1000)


@pytest.mark.skipif(not Path("/proc/self/maps").is_file(), reason="needs Linux /proc")
def test_a_file_that_says_size_0_is_still_read_no_further_than_the_limit():
    """/proc files report size 0 and hold more: the read takes at most limit + 1 bytes (as
    for a file that grows after the size check)."""
    maps = Path("/proc/self/maps")
    assert maps.stat().st_size == 0
    with pytest.raises(InputError, match=r"maps: the parameter file is over the 100 bytes limit for a parameter "
                                         r"file \(it grew while read, or does not report its size\)"):
        files.read_bytes(maps, "parameter file", 100)


# ------------------------------------------------------------------ item 3: corrupt bags
@pytest.fixture(scope="module")
def good_bags(tmp_path_factory):
    """An mcap and a sqlite3 ROS 2 bag of one Odometry topic, 2000 messages at 10 Hz."""
    pytest.importorskip("rosbags", reason="the optional extra 'rosbag' (rosbags) is not installed")
    from test_missions_rosbag import simple_topic, write_bag
    tmp = tmp_path_factory.mktemp("bags")
    times = [k * 0.1 for k in range(2000)]
    topic = simple_topic(times, [1.0] * len(times))
    (mcap,) = write_bag(tmp / "mc", "mcap", topic).glob("*.mcap")
    (db3,) = write_bag(tmp / "db", "sqlite3", topic).glob("*.db3")
    return {"mcap": mcap.read_bytes(), "db3": db3.read_bytes()}


def _import(path, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    rc = main(["mission", "import", str(path), "--topic", "/odom", "--terrain", "asphalt", "--out",
               str(out / "m.csv"), "-q"])
    err = capsys.readouterr().err
    return rc, err, list(out.iterdir())


def test_an_mcap_whose_first_record_claims_2_63_bytes(good_bags, tmp_path, capsys):
    data = bytearray(good_bags["mcap"])
    assert data[:8] == b"\x89MCAP0\r\n"  # the magic, then the first record's opcode and length
    data[9:17] = struct.pack("<Q", 2 ** 63)
    bad = tmp_path / "len.mcap"
    bad.write_bytes(bytes(data))
    rc, err, written = _import(bad, tmp_path, capsys)
    assert rc == 2 and err.count("\n") == 1, err
    assert f"{bad}: not a readable ROS 2 mcap file" in err and "a length or count field too large" in err
    assert written == []


@posix_only
def test_an_mcap_whose_first_record_claims_a_terabyte_under_a_memory_limit(good_bags, tmp_path):
    data = bytearray(good_bags["mcap"])
    data[9:17] = struct.pack("<Q", 2 ** 40)
    bad = tmp_path / "tb.mcap"
    bad.write_bytes(bytes(data))
    res = run_cases([{"id": "tb", "argv": ["mission", "topics", str(bad)]}], tmp_path / "runs")["tb"]
    _assert_clean(res, "an mcap claiming a 1 TB record")
    assert "a record claims more bytes than memory holds" in res["stderr"]


def test_a_db3_missing_its_last_tenth_of_a_percent(good_bags, tmp_path, capsys):
    data = good_bags["db3"]
    bad = tmp_path / "cut.db3"
    bad.write_bytes(data[: len(data) - len(data) // 1000])
    rc, err, written = _import(bad, tmp_path, capsys)
    assert rc == 2 and err.count("\n") == 1, err
    assert f"{bad}: not a readable ROS 2 sqlite3 file" in err and written == []


@pytest.fixture
def with_rosbags():
    pytest.importorskip("rosbags", reason="the optional extra 'rosbag' (rosbags) is not installed")


@pytest.mark.parametrize("text", ["a: " + "[" * NESTED, "- " * NESTED + "a"], ids=["flow", "block"])
@pytest.mark.parametrize("command", ["import", "topics"])
def test_a_metadata_yaml_nested_100000_deep(tmp_path, capsys, command, text, with_rosbags):
    """Flow lists are refused before the YAML parser runs (it takes seconds to fail on them);
    block lists fail in it at once, with a RecursionError that becomes the same one line."""
    bag = _bag_folder(tmp_path / "run", text)
    if command == "import":
        rc, err, written = _import(bag, tmp_path, capsys)
        assert written == []
    else:
        rc, err = main(["mission", "topics", str(bag)]), capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert f"{bag}" in err and ": not a readable ROS 2 bag " in err and "nested too deeply" in err


def test_a_bag_folder_whose_metadata_is_too_large(tmp_path, capsys, with_rosbags):
    bag = tmp_path / "run"
    bag.mkdir()
    with open(bag / "metadata.yaml", "wb") as f:
        f.truncate(files.MAX_CONFIG_BYTES + 1)
    assert main(["mission", "topics", str(bag)]) == 2
    err = capsys.readouterr().err
    assert "metadata.yaml: the ROS 2 bag metadata file is 4 MB (4194305 bytes), over the 4 MB limit" in err, err


# ------------------------------------------------------------------ item 3: TOML numbers
@pytest.mark.parametrize("text, where", [
    ("[robot]\nbase_mass_kg = 1" + "0" * 400 + "\n", "robot.base_mass_kg = 100000000000... (401 digits)"),
    ("[robot]\nbase_mass_kg = -" + "9" * 4000 + "\n", "robot.base_mass_kg = -999999999999... (4000 digits)"),
])
def test_an_integer_too_large_for_a_float_names_its_key(tmp_path, capsys, text, where):
    p = _write(tmp_path / "p.toml", text)
    assert main(["design", "--params", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{p}: {where}: too large for any key" in err, err


def test_an_integer_of_10000_digits_names_its_line(tmp_path, capsys):
    p = _write(tmp_path / "c.toml", '[[requirement]]\nquantity = "top_speed_m_s"\nmin = ' + "7" * DIGITS + "\n")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{p}:3: an integer of thousands of digits" in err, err


def test_a_list_item_too_large_is_named_from_1(tmp_path, capsys):
    p = _write(tmp_path / "s.toml", 'missions = ["eod-paper"]\n[grid]\n"cvt.mass_kg" = [2.0, 1' + "0" * 400 + "]\n")
    assert main(["sweep", str(p), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert f'{p}: grid."cvt.mass_kg"[2] = 100000000000... (401 digits)' in err, err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ item 3: planner options
def test_max_interval_5e_324_is_refused_before_planning(capsys, monkeypatch):
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: pytest.fail("must not plan"))
    assert main(["plan", "eod-paper", "--max-interval", "5e-324", "-q"]) == 2
    err = capsys.readouterr().err
    assert err == ("cvtplan plan: error: --max-interval 5e-324: must be a finite number of at least 1e-06 s (the shortest time "
                   "step of a mission)\n")


@pytest.mark.parametrize("levels", ["2", "2002", "0", "-5"])
def test_dp_levels_are_checked_once_before_planning(capsys, monkeypatch, levels):
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: pytest.fail("must not plan"))
    assert main(["plan", "eod-paper", "--method", "dp", "--dp-levels", levels, "-q"]) == 2
    err = capsys.readouterr().err
    assert err == (f"cvtplan plan: error: --dp-levels {levels}: must be an integer from 3 to 2001 (ratio "
                   "levels of --method dp)\n")


def test_the_python_option_gives_the_same_rule():
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan
    md = MissionData("m", np.array([0.0, 1.0, 2.0]), np.array([0.5, 0.6, 0.5]), ("asphalt",) * 3, np.zeros(3))
    for levels in (2, 2002, 81.0):
        with pytest.raises(InputError) as e:
            plan(md, paper_preset(), PlanOptions(method="dp", dp_levels=levels))
        assert str(e.value) == f"dp levels {levels!r}: must be an integer from 3 to 2001 (ratio levels of --method dp)"


# ------------------------------------------------------------------ item 3: DP memory
def _stop_and_go(n: int) -> MissionData:
    """``n`` intervals of 1 s alternating standstill and 1 m/s: every interval starts or
    ends at rest, so every one takes the DP's exact segment costs."""
    t = np.arange(n + 1, dtype=float)
    v = np.where(np.arange(n + 1) % 2 == 0, 0.0, 1.0)
    return MissionData("stop-and-go", t, v, ("asphalt",) * (n + 1), np.zeros(n + 1))


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        result = fn()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_dp_evaluates_its_exact_segments_a_bounded_chunk_at_a_time(monkeypatch):
    """80 standstill transitions at 61 levels: evaluated all at once they are 80 x 62 x 123 x
    4 = 2.4 million physics points, 20 MB per array and hundreds of MB with the physics'
    temporaries; a chunk of 50,000 points keeps the peak near 10 MB."""
    cfg = resolve(paper_preset())["cvt"]
    md = _stop_and_go(80)
    monkeypatch.setattr(DP, "CHUNK_POINTS", 50_000)
    res, peak = _peak_bytes(lambda: DP.solve_dp(cfg, md, n_ratios=61))
    assert peak < 60 * MB, f"peak {peak / MB:.0f} MB"
    monkeypatch.setattr(DP, "CHUNK_POINTS", 1_000)  # one interval in blocks of levels
    tiny = DP.solve_dp(cfg, md, n_ratios=61)
    monkeypatch.setattr(DP, "CHUNK_POINTS", 10 ** 9)  # everything at once
    whole = DP.solve_dp(cfg, md, n_ratios=61)
    for other in (tiny, whole):
        assert other.knot_ratio.tolist() == res.knot_ratio.tolist()
        assert other.battery_energy_J == res.battery_energy_J


def test_a_dp_too_large_for_its_memory_cap_is_refused_naming_the_option(tmp_path, capsys, monkeypatch):
    mission = _write(tmp_path / "m.csv", "time_s,speed_m_s\n0,0\n2,1\n4,1.5\n6,0.5\n8,1\n10,0\n")
    monkeypatch.setattr(DP, "MAX_DP_BYTES", DP.FIXED_BYTES + 10 * MB)
    assert main(["plan", str(mission), "--method", "dp", "--dp-levels", "2001", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "--method dp: 2001 ratio levels on " in err and "more than the DP's cap of 0.40 GB" in err, err
    assert "lower --dp-levels (PlanOptions.dp_levels) to at most " in err and "raise the number" not in err, err


def test_the_dp_cap_refuses_2001_levels_on_200000_intervals_and_says_what_fits():
    """The most intervals a plan has (ocp.plan.MAX_INTERVALS): 2001 levels and their choice
    table alone (200,000 x 2002 x 2 bytes = 0.8 GB) with the 2002 x 4003 window cells are
    over 2 GB."""
    cfg = resolve(paper_preset())["cvt"]
    n = 200_000
    t = np.arange(n + 1, dtype=float)
    md = MissionData("long", t, np.full(n + 1, 1.0), ("asphalt",) * (n + 1), np.zeros(n + 1))
    with pytest.raises(InputError) as e:
        DP.check_dp_size(cfg, md, 2001)
    msg = str(e.value)
    assert "--method dp: 2001 ratio levels on 200000 intervals need about " in msg
    assert "more than the DP's cap of 2.00 GB" in msg
    fits = int(msg.split("to at most ")[1].split(",")[0])
    assert 3 <= fits < 2001
    DP.check_dp_size(cfg, md, fits)  # the stated count fits
    with pytest.raises(InputError):
        DP.check_dp_size(cfg, md, fits + 1)
    # and a 5-interval mission at 2001 levels (3.7 GB before the chunking) is within the cap
    DP.check_dp_size(cfg, _stop_and_go(5), 2001)

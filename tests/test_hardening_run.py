"""Issue 21 (hardening 3), the holes found while the commands run: optimize's size cap and its
answer to signals in every phase, bounds that cannot both hold, a bad Dask address, stderr
that must stay one line, hints that name options the command does not have, numbers echoed
as hundreds of digits, signals that land once the outputs are in place (or while the
interpreter shuts down), and a read-only file system reported as one.

Each test injects the fault where it is one (a signal at a chosen phase, EROFS through the
os calls) and would fail on the code before the fix."""
from __future__ import annotations

import contextlib
import fcntl
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from signal_points import assert_stopped, files_under, interrupt_at, point_id

from cvtplan.cli.main import build_parser, main
from cvtplan.ocp import plan as plan_module
from cvtplan.parameters import params as P

TINY = '[[segment]]\nduration_s = 20\nspeed_m_s = 0.6\nterrain = "asphalt"\n'
#: A sparse mission of 10^6 s: 500,000 intervals at the planner's 2-s maximum interval.
SPARSE = "time_s,speed_m_s\n0,0.5\n1000000,0.5\n"
LONG_DIGITS = re.compile(r"\d{20}")


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and err.endswith("\n"), f"one line on stderr: {err!r}"
    assert "Traceback" not in err and "Warning" not in err, err
    return err.rstrip("\n")


def cli(*args, cwd, env=None, timeout=120, limit_bytes=None):
    """``python -m cvtplan ARGS`` in its own process; (rc, stdout, stderr, seconds)."""
    def limits():
        if limit_bytes is not None:
            import resource
            resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, "-m", "cvtplan", *args], cwd=cwd, capture_output=True, text=True,
                           timeout=timeout, env=env, preexec_fn=limits)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"cvtplan {' '.join(args)} still running after {timeout} s: {e.stderr!r}")
    return p.returncode, p.stdout, p.stderr, time.monotonic() - t0


@pytest.fixture
def place(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(TINY)
    return tmp_path


# ---------------------------------------------------------------------------- 1. optimize
def test_optimize_refuses_a_mission_over_the_planners_cap_at_once(tmp_path):
    """The issue's reproduction (it reached 4.9 GB and printed nothing): the planner's cap,
    as plan applies it, before anything is built; well under a 1.5 GB address limit."""
    (tmp_path / "sparse.csv").write_text(SPARSE)
    (tmp_path / "opt.toml").write_text('[[mission]]\nmission = "sparse.csv"\n'
                                       '[design.direct]\n"fixed_gear.ratio" = {min = 10, max = 60}\n')
    rc, out, err, took = cli("optimize", "opt.toml", cwd=tmp_path, timeout=60, limit_bytes=1536 * 1024 ** 2)
    line = one_line(err)
    assert rc == 2 and out == "", err
    assert took < 15, took
    assert line.startswith("cvtplan optimize: error: opt.toml: mission[1] (sparse.csv): the mission would need "
                           "500000 collocation intervals"), line
    assert f"at most {plan_module.MAX_INTERVALS} are planned" in line
    assert "[planner] max_interval_s" in line and "--max-interval" not in line, "the config's key, not plan's option"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["opt.toml", "sparse.csv"]


def test_optimize_caps_the_one_nlp_over_all_missions(tmp_path):
    """Two missions of 150,000 intervals each fit plan's cap alone, not the co-design NLP
    that spans both."""
    (tmp_path / "half.csv").write_text("time_s,speed_m_s\n0,0.5\n300000,0.5\n")
    (tmp_path / "opt.toml").write_text('[[mission]]\nmission = "half.csv"\n[[mission]]\nmission = "half.csv"\n'
                                       'weight = 2\n[design.direct]\n"fixed_gear.ratio" = {min = 10, max = 60}\n')
    rc, out, err, took = cli("optimize", "opt.toml", cwd=tmp_path, timeout=60, limit_bytes=1536 * 1024 ** 2)
    assert took < 15, took
    line = one_line(err)
    assert rc == 2 and out == ""
    assert "300000 collocation intervals" in line and f"at most {plan_module.MAX_INTERVALS}" in line, line


@pytest.mark.parametrize("design, names", [
    ('[design.cvt]\n"cvt.ratio_min" = {min = 1.5, max = 3}\n"cvt.ratio_max" = {min = 0.5, max = 1}\n',
     ("design.cvt.cvt.ratio_min.min = 1.5", "design.cvt.cvt.ratio_max.max = 1")),
    ('[design.cvt]\n"cvt.ratio_min" = {min = 2.5, max = 3}\n',            # the preset's ratio_max is 2
     ("design.cvt.cvt.ratio_min.min = 2.5", "cvt.ratio_max = 2 (the parameters)")),
    ('[design.cvt]\n"cvt.ratio_max" = {min = 0.3, max = 0.5}\n',          # the preset's ratio_min is 0.57
     ("cvt.ratio_min = 0.57 (the parameters)", "design.cvt.cvt.ratio_max.max = 0.5")),
], ids=["both-variables", "ratio_min-above-the-file's-max", "ratio_max-below-the-file's-min"])
def test_optimize_refuses_ratio_bounds_that_cannot_both_hold(place, capsys, design, names):
    """Was a CasADi assertion "LBX[4]=1.5 > UBX[4]=1", exit 1."""
    Path("opt.toml").write_text('[[mission]]\nmission = "tiny.toml"\n' + design)
    rc, out, err = run(["optimize", "opt.toml"], capsys)
    line = one_line(err)
    assert rc == 2 and out == "", err
    assert line == (f"cvtplan optimize: error: opt.toml: {names[0]} and {names[1]} cannot both hold: the CVT's "
                    "ratio_min must stay below its ratio_max; lower the first or raise the second"), line


def test_the_design_figure_without_design_variables_warns_nothing():
    """Empty [design.*] tables: no profile, no legend entry (matplotlib warned "No artists
    with labels found to put in legend"; the suite turns warnings into errors)."""
    from cvtplan.cli import optimize_command
    fig = optimize_command.design_figure({"objective": {"kind": "energy", "unit": "W"}}, {})
    assert fig.axes[0].get_legend() is None


# ---- SIGINT and SIGTERM over optimize's run
#: A short study (about 10 s on one core): one mission, the direct robot's gear a design
#: variable, so that it has every phase: both NLPs, the check, both break-evens, a profile.
SMALL_MISSION = "time_s,speed_m_s\n0,0\n10,0.5\n60,0.5\n70,0\n"
SMALL = '[[mission]]\nmission = "small.csv"\n[design.direct]\n"fixed_gear.ratio" = {min = 20, max = 40}\n'
#: A long mission (10,000 intervals): its NLP build takes about a second inside CasADi and
#: each IPOPT iteration a good fraction of one; SIGINT used to be ignored there for minutes.
LONG_MISSION = "time_s,speed_m_s\n0,0.5\n20000,0.5\n"
LONG = '[[mission]]\nmission = "long.csv"\n[design.direct]\n"fixed_gear.ratio" = {min = 10, max = 60}\n'

#: (config, the progress line the signal follows, then a delay in s, the signal)
POINTS = [
    ("small", "direct: building the co-design NLP", 0.0, signal.SIGINT),
    ("small", "direct: solving it", 0.0, signal.SIGINT),
    ("small", "cvt: building the co-design NLP", 0.02, signal.SIGINT),
    ("small", "checking the optimised designs", 0.3, signal.SIGINT),
    ("small", "break-even: CVT mass", 0.05, signal.SIGINT),
    ("small", "break-even: constant CVT efficiency", 0.05, signal.SIGTERM),
    ("small", "objective profile of direct", 0.5, signal.SIGINT),
    ("long", "direct: building the co-design NLP", 0.4, signal.SIGINT),
    ("long", "direct: solving it", 2.0, signal.SIGINT),
    ("long", "direct: solving it", 4.0, signal.SIGTERM),
]


@pytest.mark.parametrize("config, after, delay, signum", POINTS,
                         ids=[f"{c}-{point_id(a, d, s)}" for c, a, d, s in POINTS])
def test_a_signal_anywhere_in_optimize_stops_it_within_a_second(tmp_path, config, after, delay, signum):
    (tmp_path / "small.csv").write_text(SMALL_MISSION)
    (tmp_path / "long.csv").write_text(LONG_MISSION)
    (tmp_path / "opt.toml").write_text(SMALL if config == "small" else LONG)
    r = interrupt_at(["optimize", "opt.toml", "--out", "res/design", "--json", "design-copy.json"], tmp_path,
                     after, delay, signum, start_timeout_s=120)
    assert_stopped(r, signum)
    assert r.stdout == ""
    assert files_under(tmp_path) == ["long.csv", "opt.toml", "small.csv"], "nothing written, nothing half-written"


# ---------------------------------------------------------------------------- 5. Dask
@pytest.mark.parametrize("address, says", [
    ("nonsense", "not a Dask scheduler address (missing port number in address 'nonsense')"),
    ("tcp://127.0.0.1:1", "cannot connect to the Dask scheduler (Connection refused)"),
])
def test_a_bad_dask_address_is_one_line_at_once_and_writes_nothing(tmp_path, address, says):
    pytest.importorskip("distributed")
    from test_sweep import make_project
    make_project(tmp_path)
    rc, out, err, took = cli("sweep", "sweep.toml", "--scheduler", address, cwd=tmp_path, timeout=90)
    line = one_line(err)
    assert rc == 2 and out == ""
    assert line == f"cvtplan sweep: error: --scheduler {address}: {says}" + (
        "; give HOST:PORT or tcp://HOST:PORT, as `dask scheduler` prints it" if address == "nonsense" else ""), line
    assert took < 8, f"no 10-s connection timeout, no 20-s stall in Client.__del__: {took:.1f} s"
    assert not (tmp_path / "out").exists(), "no output folder left behind"


# ---------------------------------------------------------------------------- 6. one line on stderr
def test_a_sweep_interrupted_while_ipopt_runs_drops_casadi_s_warning(tmp_path, monkeypatch, capsys):
    """The sweep's own handler takes the signal; CasADi swallows the KeyboardInterrupt, writes
    its WARNING to sys.stderr in pieces and fails the solve (as casadi 3.8 does)."""
    from test_sweep import make_project

    from cvtplan.messages.errors import ConvergenceError
    cfg = make_project(tmp_path)

    def plan_as_casadi_does(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)   # the sweep's handler raises ...
        except KeyboardInterrupt:                 # ... CasADi catches it, says so, fails the solve
            for piece in ("CasADi - ", "2026-01-05 10:00:00", ' WARNING("', "KeyboardInterruptException",
                          '") [.../casadi/interfaces/ipopt/ipopt_nlp.cpp:132]', "\n"):
                sys.stderr.write(piece)
        raise ConvergenceError("IPOPT returned nonipopt exception thrown: see IPOPT's documentation")

    monkeypatch.setattr(plan_module, "plan", plan_as_casadi_does)
    rc, out, err = run(["sweep", str(cfg), "--quiet"], capsys)
    assert rc == 130, err
    line = one_line(err)
    assert line.startswith("cvtplan sweep: interrupted (SIGINT); the finished cases are in "), line


@pytest.mark.parametrize("how", ["scheduler refused", "folder in use"])
def test_a_sweep_that_fails_to_start_prints_only_its_error(tmp_path, capsys, how):
    """Without -q the sweep says it is running only once it runs (it printed that line, then
    the error)."""
    from test_sweep import make_project
    cfg = make_project(tmp_path)
    argv = ["sweep", str(cfg)]
    with contextlib.ExitStack() as stack:
        if how == "scheduler refused":
            pytest.importorskip("distributed")
            argv += ["--scheduler", "tcp://127.0.0.1:1"]
        else:   # another sweep holds the folder's lock
            (tmp_path / "out").mkdir()
            f = stack.enter_context(open(tmp_path / "out" / "sweep.lock", "w"))
            f.write("12345 otherhost 2026-01-01T00:00:00Z\n")
            f.flush()
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc, out, err = run(argv, capsys)
    line = one_line(err)
    assert rc == 2 and line.startswith("cvtplan sweep: error: "), line
    assert "running on" not in err


@pytest.mark.parametrize("command", [["plan", "tiny.toml"], ["policy"]])
def test_a_cvt_efficiency_that_leaves_the_robot_unable_to_move_is_refused_on_loading(place, capsys, command):
    """1e-300 was accepted: plan leaked overflow warnings and a 300-digit voltage, policy
    failed with "forces: value 6 (np.float64(0.0)) must be greater than value 5"."""
    Path("eff.toml").write_text('[cvt]\nefficiency_model = "constant"\nefficiency = 1e-300\n')
    rc, out, err = run([*command, "--params", "eff.toml", "-q"], capsys)
    line = one_line(err)
    assert rc == 2 and out == ""
    assert line == (f"cvtplan {command[0]}: error: eff.toml: cvt.efficiency = 1e-300: must be a finite number "
                    f">= 0.01 and <= 1 (a fraction of the power passed on; below 1 % no motor moves the robot "
                    "and the arithmetic overflows)"), line


def test_the_efficiency_floor_holds_for_the_api_and_for_tables(tmp_path):
    from cvtplan.messages.errors import InputError
    with pytest.raises(InputError, match=r"^cvt\.efficiency = 0\.001: must be a finite number >= 0\.01"):
        P.paper_preset().with_values({"cvt.efficiency_model": "constant", "cvt.efficiency": 1e-3})
    assert P.paper_preset().with_values({"cvt.efficiency": 0.01}).cvt.efficiency == 0.01
    table = tmp_path / "eff.csv"
    table.write_text("ratio,efficiency\n0.5,0.9\n1,0.9\n1.5,1e-300\n2.5,0.9\n")
    with pytest.raises(InputError, match=r"eff\.csv:4:5: efficiency 1e-300: must be >= 0\.01 and <= 1"):
        P.from_dict({"cvt": {"efficiency_model": "table", "efficiency_table": str(table)}})


# ---------------------------------------------------------------------------- 7. hints
def _options_of(command: str) -> set[str]:
    parser = build_parser([command])
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return set(sub.choices[command]._option_string_actions)


def _assert_hint_names_own_options(command: str, line: str) -> None:
    named = set(re.findall(r"(?<![\w-])--[a-z][a-z-]*", line))
    assert named <= _options_of(command), f"{command} has no {named - _options_of(command)}: {line}"


@pytest.mark.parametrize("argv, start", [
    (["preview", "tiny.toml", "--horizons", "0"], "cvtplan preview: error: --horizons 0: must be a finite number"),
    (["preview", "tiny.toml", "--step-s", "100"],
     "cvtplan preview: error: --horizons 2: must be at least the step (--step-s 100 s)"),
    (["sensitivity", "sparse.csv"], "cvtplan sensitivity: error: the mission would need 500000 collocation "
                                    "intervals"),
    (["mpc", "sparse.csv", "--horizon-s", "5"],
     "cvtplan mpc: error: --dt 0.5: would give more than 2000000 samples of the 1e+06-s mission; raise --dt"),
    (["preview", "sparse.csv", "--horizons", "5"], "cvtplan preview: error: --dt 0.5: would give more than"),
])
def test_hints_name_only_options_of_the_command(place, capsys, argv, start):
    Path("sparse.csv").write_text(SPARSE)
    rc, out, err = run([*argv, "-q"], capsys)
    line = one_line(err)
    assert rc == 2 and line.startswith(start), line
    _assert_hint_names_own_options(argv[0], line)


def test_sensitivity_takes_the_max_interval_its_hint_names(place, capsys, monkeypatch):
    from cvtplan.cli import sensitivity_command
    Path("sparse.csv").write_text(SPARSE)
    rc, _, err = run(["sensitivity", "sparse.csv", "-q"], capsys)
    assert rc == 2 and "raise --max-interval to at least 5 s" in err, err
    seen = []

    class Stop(Exception):
        pass

    def fake_plan(mission, params, options):
        seen.append(options.max_interval_s)
        raise Stop

    monkeypatch.setattr(sensitivity_command, "plan", fake_plan)
    with pytest.raises(Stop):
        main(["sensitivity", "sparse.csv", "--max-interval", "5", "-q", "-v"])  # -v: Stop is raised
    assert seen == [5.0]


def test_the_interior_point_advice_does_not_claim_ipopt_s_restoration_phase():
    from cvtplan.ocp.solvers.solve import describe_status
    text = describe_status("Search_Direction_Becomes_Too_Small", 3000, "interior")
    assert "interior-point method has a feasibility restoration phase" not in text, text
    assert "try --nlp-solver ipopt (IPOPT has a feasibility restoration phase)" in text, text
    # IPOPT's own advice is still reworded for the method where it is about the method
    assert describe_status("Maximum_Iterations_Exceeded", 7, "interior").endswith(
        "the interior-point method stopped at its iteration cap (7); raise --max-iter")


# ---------------------------------------------------------------------------- 8. numbers
@pytest.mark.parametrize("argv, files, echo", [
    (["plan", "tiny.toml", "--params", "it.toml"], {"it.toml": "[sizing]\nmax_iterations = 1e300\n"},
     "it.toml: sizing.max_iterations = 1e+300: must be an integer >= 1 and <= 100000"),
    (["plan", "tiny.toml", "--params", "it.toml"],
     {"it.toml": "[sizing]\nmax_iterations = " + "1" + "0" * 40 + "\n"},
     "sizing.max_iterations = (an integer of 41 digits): must be an integer >= 1 and <= 100000"),
    (["mpc", "tiny.toml", "--horizon-s", "1e300"], {},
     "--horizon-s 1e+300: 2e+300 intervals of 0.5 s; at most 20000 per horizon"),
    (["mpc", "tiny.toml", "--horizon-s", "5", "--dt", "1e-300"], {},
     "--dt 1e-300: must be at least 1e-06 s (the shortest time step of a mission)"),
    (["preview", "tiny.toml", "--dt", "1e-300"], {}, "--dt 1e-300: must be at least 1e-06 s"),
    (["preview", "tiny.toml", "--horizons", "2,1e300"], {}, "--horizons 1e+300: 2e+300 intervals of 0.5 s"),
])
def test_numbers_in_messages_are_echoed_short(place, capsys, argv, files, echo):
    for name, text in files.items():
        Path(name).write_text(text)
    rc, out, err = run([*argv, "-q"], capsys)
    line = one_line(err)
    assert rc == 2 and echo in line, line
    assert not LONG_DIGITS.search(line), f"no hundreds of digits: {line[:200]}"


# ---------------------------------------------------------------------------- 9. late signals
SYNTH = ["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "60", "--accel-limit", "0.5",
         "--out", "m.toml"]
LATE_NOTE = "cvtplan: {} came after the outputs were complete; they are in place and the command finished"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_just_after_synth_replaced_its_file_reports_success(place, capsys, monkeypatch, signum):
    """The new file has replaced the old one: exit 0 with the summary, and a line saying the
    signal came too late to stop anything (it exited 130 "interrupted")."""
    from cvtplan.missions import load_mission
    Path("m.toml").write_text("old\n")
    real = os.replace

    def replace_then_signal(src, dst, *a, **k):
        real(src, dst, *a, **k)
        if os.path.basename(os.fspath(dst)) == "m.toml":
            os.kill(os.getpid(), signum)

    monkeypatch.setattr(os, "replace", replace_then_signal)
    rc, out, err = run(SYNTH, capsys)
    assert rc == 0, err
    assert err.rstrip("\n").splitlines()[-1] == LATE_NOTE.format(signal.Signals(signum).name), err
    assert "wrote m.toml" in out and "histogram achieved" in out, out
    assert load_mission("m.toml").duration_s == pytest.approx(60.0, abs=1.0)
    assert sorted(p.name for p in place.iterdir()) == ["m.toml", "tiny.toml"], "no temporary file"


def test_a_signal_while_plan_prints_its_table_after_writing_reports_success(place, capsys, monkeypatch):
    """The --out folder is renamed into place; SIGINT arrives right after, while the table is
    still to be printed."""
    real = os.rename

    def rename_then_signal(src, dst, *a, **k):
        real(src, dst, *a, **k)
        if os.fspath(dst) == "res":
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(os, "rename", rename_then_signal)
    rc, out, err = run(["plan", "tiny.toml", "--out", "res", "-q"], capsys)
    assert rc == 0, err
    assert err == LATE_NOTE.format("SIGINT") + "\n"
    assert out.startswith("Mission 'tiny'") and "Verdict" in out
    assert sorted(p.name for p in (place / "res").iterdir()) == ["plan.json", "plan.png", "schedule.csv"]


#: Run the command, then send the signal from the interpreter's shutdown (an atexit hook runs
#: after main() returned: the last quarter of a second of every run).
AT_EXIT = ("import atexit, os, signal, sys; from cvtplan.cli.main import main; "
           "atexit.register(os.kill, os.getpid(), signal.{sig}); sys.exit(main())")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("argv, wrote", [(["plan", "tiny.toml", "--out", "res", "-q"], "res/plan.json"),
                                         (SYNTH, "m.toml")], ids=["plan", "mission-synth"])
def test_a_signal_while_the_interpreter_shuts_down_keeps_the_exit_code(place, signum, argv, wrote):
    """It killed the process with no message (SIGTERM: exit -15) or printed a traceback from
    the hook (SIGINT): the command had succeeded, and its exit code must say so."""
    code = AT_EXIT.format(sig=signal.Signals(signum).name)
    p = subprocess.run([sys.executable, "-c", code, *argv], cwd=place, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and "KeyboardInterrupt" not in p.stderr, p.stderr
    assert p.stdout.strip(), "the report was printed"
    assert (place / wrote).is_file()


# ---------------------------------------------------------------------------- 10. read-only
def test_a_read_only_file_system_is_reported_as_one(place, capsys, monkeypatch):
    """On a read-only mount access(2) fails (EROFS) as it does without permission: the
    message said "permission denied"."""
    from cvtplan.cli import plan_command
    called = []
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: called.append(1))
    real_access, real_statvfs = os.access, os.statvfs
    here = os.path.realpath(place)

    def access(path, mode, *a, **k):
        if os.path.realpath(path) == here and mode & os.W_OK:
            return False
        return real_access(path, mode, *a, **k)

    class ReadOnly:
        def __init__(self, st):
            self._st = st
            self.f_flag = st.f_flag | os.ST_RDONLY

        def __getattr__(self, name):
            return getattr(self._st, name)

    def statvfs(path):
        st = real_statvfs(path)
        return ReadOnly(st) if os.path.realpath(path) == here else st

    monkeypatch.setattr(os, "access", access)
    monkeypatch.setattr(os, "statvfs", statvfs)
    rc, out, err = run(["plan", "tiny.toml", "--out", "res/p"], capsys)
    line = one_line(err)
    assert rc == 2 and called == [], err
    assert line == f"cvtplan plan: error: --out res/p: cannot create files in {place} (read-only file system)", line


def test_a_signal_once_the_sweep_wrote_its_summary_reports_success(tmp_path, capsys, monkeypatch):
    """sweep.json is renamed last and marks the complete set: a SIGINT right after it (held
    during the renames) exited 130 "interrupted ... run again with --resume"."""
    from test_sweep import make_project
    cfg = make_project(tmp_path)
    real = os.replace

    def replace_then_signal(src, dst, *a, **k):
        real(src, dst, *a, **k)
        if os.path.basename(os.fspath(dst)) == "sweep.json":
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(os, "replace", replace_then_signal)
    rc, out, err = run(["sweep", str(cfg), "--quiet"], capsys)
    assert rc == 0, err
    assert err == LATE_NOTE.format("SIGINT") + "\n"
    assert out.startswith("Sweep 'test-sweep': 4 cases: 4 ok"), out
    assert {"results.jsonl", "summary.csv", "sweep.json", "saving.png"} <= {p.name for p in (tmp_path / "out").iterdir()}
    assert not (tmp_path / "out" / "sweep.lock").exists()

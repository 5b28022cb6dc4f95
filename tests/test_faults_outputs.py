"""Faults while a command writes its outputs: a full disk (ENOSPC), a read-only file system
(EROFS), SIGINT and SIGTERM, injected at every file-system operation a command makes in its
output folders.  Whatever the point, the command exits with its documented code (2 naming
the file whose write failed, 130, 143; 0 and a line saying so when the signal came once the
outputs were in place), and its outputs are then either all there, byte for
byte those of a clean run, or none of them (a previous set of the same names untouched, no
temporary file or folder left, no folder created on the way left behind).

The faults are injected below the code under test: ``open``/``io.open`` (a file opened for
writing whose ``write`` stores half the data and then fails, as on a full disk),
``os.open``, ``os.mkdir``, ``os.rename`` and ``os.replace``, counted only for paths inside the
test folder.  The expensive computations (the plan, the sensitivities, the reproduction)
are run once per session and reused: what is under test here is the writing.
"""
from __future__ import annotations

import builtins
import errno
import io
import os
import re
import signal
from pathlib import Path

import pytest

from cvtplan.cli import core_commands, plan_command, sensitivity_command
from cvtplan.cli.main import main
from cvtplan.ocp.studies import check as check_module
from cvtplan.ocp.studies import reproduction_report

# ---------------------------------------------------------------------------- the commands
TINY_MISSION = """name = "tiny"
[[segment]]
duration_s = 10
speed_m_s = 0.5
terrain = "asphalt"
[[segment]]
duration_s = 10
speed_m_s = 1.0
terrain = "dirt"
"""

CHECK = """[[requirement]]
name = "cvt top speed"
quantity = "top_speed_m_s"
min = 3.0
"""

LOG = "time,velL,velR\n" + "".join(f"{0.1 * k:.1f},{0.05 * k:.2f},{0.05 * k:.2f}\n" for k in range(40))

INPUTS = {"tiny.toml": TINY_MISSION, "check.toml": CHECK, "log.csv": LOG}

#: command -> (argv, output files it writes, relative to the test folder)
COMMANDS = {
    "plan": (["plan", "tiny.toml", "--out", "res/p", "--json", "res/plan-copy.json", "--quiet"],
             ["res/p/plan.json", "res/p/schedule.csv", "res/p/plan.png", "res/plan-copy.json"]),
    "reproduce": (["reproduce", "--out", "res/r"],
                  [f"res/r/{n}" for n in core_commands.REPRODUCE_FILES]),
    "curves": (["curves", "--speeds", "0.5,1,2", "--json", "res/c.json", "--plot", "figs/c.png"],
               ["res/c.json", "figs/c.png"]),
    "design": (["design", "--json", "res/d.json"], ["res/d.json"]),
    "sensitivity": (["sensitivity", "tiny.toml", "--json", "res/s.json", "--quiet"], ["res/s.json"]),
    "check": (["check", "check.toml", "--json", "res/check.json", "--quiet"], ["res/check.json"]),
    "mission synth": (["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "60",
                       "--accel-limit", "0.5", "--out", "res/m.toml"], ["res/m.toml"]),
    "mission import": (["mission", "import", "log.csv", "--time-col", "time", "--speed-cols", "velL,velR",
                        "--terrain", "asphalt", "--out", "res/log.csv"], ["res/log.csv"]),
}

#: Commands whose table or summary on stdout must wait until the outputs are in place
#: (``check`` prints its table first; its output is still all or nothing).
PRINTS_AFTER_WRITING = set(COMMANDS) - {"check"}

#: Commands whose outputs are an ocp.outputs.output.OutputSet (the others write one file atomically).
OUTPUT_SETS = {"plan", "reproduce", "curves", "design", "sensitivity"}

EXIT = {"ENOSPC": 2, "EROFS": 2, "SIGINT": 130, "SIGTERM": 143}
MESSAGE = {"ENOSPC": "No space left on device", "EROFS": "Read-only file system"}

_CACHE: dict = {}


def _memo(name, fn):
    def cached(*args, **kwargs):
        if name not in _CACHE:
            _CACHE[name] = fn(*args, **kwargs)
        return _CACHE[name]
    return cached


def _memo_by_arg(name, fn):
    def cached(*args):
        key = (name, repr(args))
        if key not in _CACHE:
            _CACHE[key] = fn(*args)
        return _CACHE[key]
    return cached


def _tiny_figure(*args, **kwargs):
    from matplotlib.figure import Figure
    fig = Figure(figsize=(0.5, 0.5))
    fig.text(0.5, 0.5, "x")
    return fig


_REPRODUCTION = reproduction_report.reproduction


def _reproduction_with_tiny_figures(params, log):
    if "reproduction" not in _CACHE:
        claims, figs, doc, report = _REPRODUCTION(params, log)
        _CACHE["reproduction"] = claims, {name: _tiny_figure() for name in figs}, doc, report
    return _CACHE["reproduction"]


@pytest.fixture
def cached_work(monkeypatch):
    """The commands' computations run once per session, and small figures: what is tested
    here is the writing (the real figures are written in the end-to-end tests below)."""
    from cvtplan.ocp.outputs import quasi_static_figures as figures
    from cvtplan.ocp.outputs import result
    monkeypatch.setattr(plan_command, "plan", _memo("plan", plan_command.plan))
    monkeypatch.setattr(sensitivity_command, "plan", _memo("sens-plan", sensitivity_command.plan))
    monkeypatch.setattr(sensitivity_command, "sensitivities",
                        _memo("sensitivities", sensitivity_command.sensitivities))
    monkeypatch.setattr(reproduction_report, "reproduction", _reproduction_with_tiny_figures)
    monkeypatch.setattr(check_module, "run_check", _memo("check", check_module.run_check))
    monkeypatch.setattr(core_commands, "resolve", _memo_by_arg("resolve", core_commands.resolve))
    monkeypatch.setattr(core_commands.Q, "steady_state", _memo_by_arg("steady", core_commands.Q.steady_state))
    monkeypatch.setattr(core_commands.Q, "top_speed_m_s", _memo_by_arg("top", core_commands.Q.top_speed_m_s))
    monkeypatch.setattr(result.PlanResult, "plot", lambda self, path=None: _tiny_figure())
    monkeypatch.setattr(figures, "curves_figure", _tiny_figure)


@pytest.fixture
def place(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, text in INPUTS.items():
        (tmp_path / name).write_text(text)
    return tmp_path


def tree(folder: Path) -> dict[str, bytes | None]:
    """Every file (bytes) and folder (None) under ``folder``, hidden ones included."""
    out = {}
    for p in sorted(folder.rglob("*")):
        out[p.relative_to(folder).as_posix()] = None if p.is_dir() else p.read_bytes()
    return out


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


# ---------------------------------------------------------------------------- injection
class _HalfWritten:
    """A file whose first write stores half of the data, then fails as a full disk does."""

    def __init__(self, f, path):
        self._f, self._path = f, path

    def write(self, data):
        self._f.write(data[: len(data) // 2])
        self._f.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self._path))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()

    def __getattr__(self, name):
        return getattr(self._f, name)


class Faults:
    """Counts the file-system operations on paths under ``root`` (``events``); the ``at``-th
    one, or the first for which ``when(op, path)`` is true, fails with ``kind`` (an errno
    name, or a signal sent to this process)."""

    WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC

    def __init__(self, root: Path, kind: str | None = None, at: int | None = None, when=None):
        self.root, self.kind, self.at, self.when = os.path.realpath(root), kind, at, when
        self.events, self.fired = [], None
        self._open, self._os_open = builtins.open, os.open
        self._mkdir, self._rename, self._replace = os.mkdir, os.rename, os.replace

    @property
    def count(self) -> int:
        return len(self.events)

    def _mine(self, path) -> bool:
        try:
            p = os.path.realpath(os.fspath(path))
        except TypeError:
            return False
        return p.startswith(self.root + os.sep)

    def _event(self, op: str, path) -> bool:
        """True if this operation is the one that fails (a signal is sent from here)."""
        if not self._mine(path):
            return False
        self.events.append((op, os.fspath(path)))
        hit = self.count == self.at if self.when is None else self.when(op, os.fspath(path))
        if not hit or self.kind is None or self.fired is not None:
            return False
        self.fired = (op, os.fspath(path))
        if self.kind in ("SIGINT", "SIGTERM"):
            os.kill(os.getpid(), getattr(signal, self.kind))  # the CLI's handler raises here
            return False
        return True

    def _error(self, path):
        code = getattr(errno, self.kind)
        return OSError(code, os.strerror(code), os.fspath(path))

    def open(self, file, mode="r", *args, **kwargs):
        writing = isinstance(file, (str, os.PathLike)) and any(c in mode for c in "wax+")
        if writing and self._event("open", file):
            if self.kind == "ENOSPC":
                return _HalfWritten(self._open(file, mode, *args, **kwargs), file)
            raise self._error(file)
        return self._open(file, mode, *args, **kwargs)

    def os_open(self, path, flags, *args, **kwargs):
        if flags & self.WRITE_FLAGS and self._event("os.open", path):
            raise self._error(path)
        return self._os_open(path, flags, *args, **kwargs)

    def mkdir(self, path, *args, **kwargs):
        if self._event("mkdir", path):
            raise self._error(path)
        return self._mkdir(path, *args, **kwargs)

    def rename(self, src, dst, *args, **kwargs):
        if self._event("rename", dst):
            raise self._error(dst)
        return self._rename(src, dst, *args, **kwargs)

    def replace(self, src, dst, *args, **kwargs):
        if self._event("replace", dst):
            raise self._error(dst)
        return self._replace(src, dst, *args, **kwargs)

    def install(self, monkeypatch):
        monkeypatch.setattr(builtins, "open", self.open)
        monkeypatch.setattr(io, "open", self.open)
        monkeypatch.setattr(os, "open", self.os_open)
        monkeypatch.setattr(os, "mkdir", self.mkdir)
        monkeypatch.setattr(os, "rename", self.rename)
        monkeypatch.setattr(os, "replace", self.replace)
        return self


def restore(place: Path, before: dict) -> None:
    """Put the test folder back as ``before`` (files rewritten, new files and folders removed)."""
    now = tree(place)
    for k in sorted(now, key=lambda k: k.count("/"), reverse=True):
        if k not in before:
            (os.remove if now[k] is not None else os.rmdir)(place / k)
        elif now[k] != before[k]:
            (place / k).write_bytes(before[k])
    assert tree(place) == before


def clean_run(command, place, capsys, monkeypatch):
    """The outputs of a run with nothing injected (the reference) and its file-system
    operations; the test folder is then put back as it was."""
    argv, outputs = COMMANDS[command]
    before = tree(place)
    with monkeypatch.context() as m:
        faults = Faults(place).install(m)
        rc, out, err = run(argv, capsys)
    assert rc == 0, err
    after = tree(place)
    assert set(outputs) <= set(after), f"{command} writes {outputs}"
    made = [k for k in after if k not in before]
    assert not [k for k in made if "/." in "/" + k], f"no temporary file is left: {made}"
    restore(place, before)
    return {k: after[k] for k in outputs}, faults.events


# ---------------------------------------------------------------------------- the property
def assert_complete_or_absent(command, place, before, reference, point=""):
    """After a failed run: the outputs are all new (equal to the reference) or none of them
    is; nothing else changed under the test folder."""
    _, outputs = COMMANDS[command]
    after = tree(place)
    old = {k: before.get(k) for k in outputs}
    new = {k: after.get(k) for k in outputs}
    others_after = {k: v for k, v in after.items() if k not in outputs and not any(
        o.startswith(k + "/") for o in outputs)}
    others_before = {k: v for k, v in before.items() if k not in outputs and not any(
        o.startswith(k + "/") for o in outputs)}
    assert others_after == others_before, (
        f"nothing but the outputs changes: {sorted(set(others_after) ^ set(others_before))}; {point}")
    if new == reference:
        return "complete"
    assert new == old, f"outputs neither all new nor all as before ({point}): " + ", ".join(
        f"{k}: {'new' if new[k] == reference[k] else 'old' if new[k] == old[k] else 'OTHER'}" for k in outputs)
    folders_after = {k for k, v in after.items() if v is None}
    folders_before = {k for k, v in before.items() if v is None}
    assert folders_after == folders_before, (
        f"folders made on the way are removed: {folders_after ^ folders_before}; {point}")
    return "absent"


def check_failed_run(command, kind, faults, rc, out, err, point=""):
    assert rc == EXIT[kind], (point, err)
    assert "Traceback" not in err and "CasADi" not in err, (point, err)
    last = err.rstrip("\n").splitlines()[-1]
    if kind in MESSAGE:
        _, outputs = COMMANDS[command]
        head = f"cvtplan {command.split()[0]}: error: "
        m = (re.fullmatch(rf"{head}(\S+): cannot write \({MESSAGE[kind]}\)", last)
             or re.fullmatch(rf"{head}--[a-z]+ (\S+): cannot create files in \S+ \({MESSAGE[kind]}\)", last))
        assert m, (point, last)
        named = m.group(1)
        assert named in outputs or any(o.startswith(named + "/") for o in outputs), (
            f"names an output, not {named}; {point}")
        op, path = faults.fired
        if op == "open":
            assert os.path.basename(m.group(1)) in os.path.basename(path), f"names the file whose write failed; {point}"
    else:
        assert last == {"SIGINT": "cvtplan: interrupted", "SIGTERM": "cvtplan: terminated"}[kind], (point, err)
    if command in PRINTS_AFTER_WRITING:
        assert out == "", f"the table waits until the outputs are in place: {out!r}; {point}"


def check_late_signal(command, kind, rc, out, err, point=""):
    """A signal that lands once the outputs are in place (it was held during the renames)
    does not make a finished command a failure: exit 0, its report, and one line saying so."""
    assert rc == 0, (point, err)
    assert "Traceback" not in err and "CasADi" not in err, (point, err)
    assert err.rstrip("\n").splitlines()[-1] == (f"cvtplan: {kind} came after the outputs were complete; "
                                                 "they are in place and the command finished"), (point, err)
    if command in PRINTS_AFTER_WRITING:
        assert out != "", f"the report is printed; {point}"


@pytest.mark.parametrize("kind, existing", [
    ("ENOSPC", False), ("ENOSPC", True), ("EROFS", False), ("SIGINT", False), ("SIGINT", True), ("SIGTERM", False),
], ids=["ENOSPC", "ENOSPC-over-a-previous-run", "EROFS", "SIGINT", "SIGINT-over-a-previous-run", "SIGTERM"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_any_failure_leaves_the_outputs_complete_or_absent(command, kind, existing, place, capsys, monkeypatch,
                                                           cached_work):
    """Every file-system operation of the command in turn is the one that fails."""
    if existing:  # a previous run's outputs (other bytes) must survive a failed run intact
        for k in COMMANDS[command][1]:
            Path(k).parent.mkdir(parents=True, exist_ok=True)
            Path(k).write_bytes(b"previous run\n")
    reference, events = clean_run(command, place, capsys, monkeypatch)
    assert events, "the command writes under the test folder"
    before = tree(place)
    outcomes = []
    for at in range(1, len(events) + 1):
        with monkeypatch.context() as m:
            faults = Faults(place, kind, at).install(m)
            rc, out, err = run(COMMANDS[command][0], capsys)
        point = f"failure at operation {at} of {len(events)}: {faults.fired}"
        assert faults.fired is not None, point
        outcomes.append(assert_complete_or_absent(command, place, before, reference, point))
        if outcomes[-1] == "complete":
            assert kind.startswith("SIG"), f"an OS error means no output; {point}"
            check_late_signal(command, kind, rc, out, err, point)
        else:
            check_failed_run(command, kind, faults, rc, out, err, point)
        restore(place, before)
    assert "absent" in outcomes
    if kind.startswith("SIG") and command in OUTPUT_SETS:
        # a signal during the final renames is held off until they are done
        assert outcomes[-1] == "complete", outcomes


# ---------------------------------------------------------------------------- end to end, no cache
def nth_open(n):
    """A ``when`` for :class:`Faults`: the ``n``-th file opened for writing."""
    seen = []

    def when(op, path):
        if op in ("open", "os.open"):
            seen.append(path)
        return op in ("open", "os.open") and len(seen) == n
    return when


@pytest.mark.parametrize("kind", ["ENOSPC", "EROFS"])
@pytest.mark.parametrize("command", ["plan", "curves", "design", "check", "mission synth", "mission import"])
def test_a_failed_last_write_exits_2_naming_the_file_and_leaves_nothing(command, kind, place, capsys,
                                                                        monkeypatch):
    """The real command (its computation and figures), the last file it writes failing."""
    argv, _ = COMMANDS[command]
    before = tree(place)
    _, events = clean_run(command, place, capsys, monkeypatch)
    opens = sum(op in ("open", "os.open") for op, _ in events)
    with monkeypatch.context() as m:
        faults = Faults(place, kind, when=nth_open(opens)).install(m)
        rc, out, err = run(argv, capsys)
    check_failed_run(command, kind, faults, rc, out, err)
    assert tree(place) == before, "no output, no temporary file, no folder made on the way"


@pytest.mark.slow
def test_reproduce_on_a_full_disk_exits_2_and_leaves_no_folder(place, capsys, monkeypatch):
    """The real reproduction (no cache): the disk fills up at the last figure."""
    target = "res/r/fig8_speed_histogram.png"
    with monkeypatch.context() as m:
        faults = Faults(place, "ENOSPC", when=lambda op, path: path.endswith("fig8_speed_histogram.png")).install(m)
        rc, out, err = run(COMMANDS["reproduce"][0], capsys)
    assert faults.fired and faults.fired[0] == "open"
    assert rc == 2, err
    assert err.rstrip().splitlines()[-1] == f"cvtplan reproduce: error: {target}: cannot write (No space left on device)"
    assert out == ""
    assert sorted(tree(place)) == sorted(INPUTS), "no res/ folder, no staging folder"


# ---------------------------------------------------------------------------- checked before any work
@pytest.mark.parametrize("argv", [
    ["plan", "tiny.toml", "--out", "/proc/cvtplan-test"],
    ["plan", "tiny.toml", "--json", "/proc/cvtplan-test.json"],
    ["reproduce", "--out", "/proc/cvtplan-test"],
    ["curves", "--plot", "/proc/c.png"],
    ["design", "--json", "/proc/d.json"],
    ["sensitivity", "tiny.toml", "--json", "/proc/s.json"],
    ["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "60", "--accel-limit", "0.5",
     "--out", "/proc/m.toml"],
])
def test_an_unwritable_place_fails_before_any_work(argv, place, capsys, monkeypatch):
    """``/proc`` passes every permission test (for root too) but no file can be made there."""
    if not os.path.isdir("/proc"):
        pytest.skip("no /proc on this system")
    called = []
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: called.append(1))
    monkeypatch.setattr(sensitivity_command, "plan", lambda *a, **k: called.append(1))
    monkeypatch.setattr(reproduction_report, "reproduction", lambda *a, **k: called.append(1))
    rc, out, err = run(argv, capsys)
    assert rc == 2 and called == [], err
    assert re.search(r": cannot create files in /proc \(.+\)$", err.strip()), err
    assert err.count("\n") == 1 and out == ""


def test_a_read_only_file_system_fails_before_any_work(place, capsys, monkeypatch):
    """EROFS when the check tries the folder: refused before the plan is computed."""
    called = []
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: called.append(1))
    with monkeypatch.context() as m:
        Faults(place, "EROFS", 1).install(m)
        rc, out, err = run(["plan", "tiny.toml", "--out", "res/p"], capsys)
    assert rc == 2 and called == [], err
    assert err.strip().endswith(f"--out res/p: cannot create files in {place} (Read-only file system)"), err
    assert sorted(tree(place)) == sorted(INPUTS)

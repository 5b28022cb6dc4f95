"""`cvtplan sweep` under faults, in this process: signals (also while IPOPT runs), the lock on
the output folder, file-system errors injected into the writes, the grid-size cap, hints."""
from __future__ import annotations

import dataclasses
import errno
import fcntl
import json
import os
import signal
import socket
from pathlib import Path

import numpy as np
import pytest
from test_sweep import CONFIG, energies, lines_of, make_project

from cvtplan import ocp
from cvtplan.cli import sweep_command
from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.ocp.solvers import planner_nlp
from cvtplan.ocp.studies import sweep as S
from cvtplan.ocp.studies import sweep_config

OUTPUT_SET = ("summary.csv", "sweep.json", "saving.png")


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The 2x2 sweep run once without a fault: {case id: record}."""
    cfg = make_project(tmp_path_factory.mktemp("clean"))
    return {r["id"]: r for r in S.run_sweep(cfg).records}


def assert_equal_to_clean(out: Path, clean: dict, rtol: float = 1e-9) -> None:
    """Every case once in results.jsonl (no duplicate, no failed line), numbers as the clean run
    (``rtol``: 1e-6 where a record came from the other NLP solver, their stated agreement)."""
    recs = lines_of(out / "results.jsonl")
    ids = [r["id"] for r in recs]
    assert sorted(ids) == sorted(clean) and len(set(ids)) == len(ids)
    for r in recs:
        assert r["status"] == "ok"
        np.testing.assert_allclose(energies(r), energies(clean[r["id"]]), rtol=rtol, atol=0)
    assert all((out / n).exists() for n in OUTPUT_SET)
    assert not (out / "sweep.lock").exists()


def signal_in_solver(monkeypatch, signum: int, after_records: int, nlp_solver: str = "ipopt"):
    """Send ``signum`` to this process from inside the NLP solver's iteration callback during
    the case after ``after_records`` were written.  With IPOPT the callback is C++ calling
    Python mid-solve (CasADi turns the exception into "nonipopt exception thrown"); with the
    interior-point method ("auto") it is its per-iteration callback.  Returns the progress
    callback to pass."""
    state = {"written": 0, "sent": 0}

    def maybe_send(count):
        if state["written"] == after_records and not state["sent"] and count == 1:
            state["sent"] += 1
            os.kill(os.getpid(), signum)

    real_eval = ocp.solvers.solve.ProgressCallback.eval

    def eval_(self, arg):
        maybe_send(self.count)
        return real_eval(self, arg)

    real_interior = planner_nlp.solve_interior

    def interior(tr, x0, callback=None, **kw):
        return real_interior(tr, x0, callback=lambda it, f: maybe_send(it), **kw)

    real_options = S.Sweep.plan_options

    def plan_options(self):  # IPOPT's iteration callback exists only with solver progress on
        opts = real_options(self)
        return dataclasses.replace(opts, progress=lambda _line: None,
                                   solver=dataclasses.replace(opts.solver, nlp_solver=nlp_solver))

    monkeypatch.setattr(ocp.solvers.solve.ProgressCallback, "eval", eval_)
    monkeypatch.setattr(planner_nlp, "solve_interior", interior)
    monkeypatch.setattr(S.Sweep, "plan_options", plan_options)

    def progress(rec, done, total):
        state["written"] += 1

    return state, progress


# ---- signals -------------------------------------------------------------------------------

@pytest.mark.parametrize("nlp_solver", ["auto", "ipopt"])
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_the_solver_runs_stops_the_sweep_and_resume_redoes_the_case(tmp_path, monkeypatch, capsys,
                                                                                    clean, signum, code,
                                                                                    nlp_solver):
    cfg = make_project(tmp_path)
    state, progress = signal_in_solver(monkeypatch, signum, after_records=1, nlp_solver=nlp_solver)
    monkeypatch.setattr(sweep_command, "format_progress", lambda rec, done, total: "")
    real_run = S.run_sweep
    monkeypatch.setattr(S, "run_sweep", lambda *a, **k: real_run(*a, **{**k, "progress": progress}))
    assert main(["sweep", str(cfg), "--quiet"]) == code
    err = capsys.readouterr().err
    assert state["sent"] == 1
    assert f"interrupted ({signal.Signals(signum).name})" in err and "--resume" in err
    out = tmp_path / "out"
    recs = lines_of(out / "results.jsonl")
    assert len(recs) == 1 and recs[0]["status"] == "ok"  # nothing for the interrupted case
    assert not any((out / n).exists() for n in OUTPUT_SET) and not (out / "sweep.lock").exists()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored
    monkeypatch.undo()
    again = S.run_sweep(cfg, resume=True)
    assert again.resumed == 1 and again.ran == 3
    # the kept case was solved with IPOPT in the ipopt variant, the clean run's with the default
    assert_equal_to_clean(out, clean, rtol=1e-9 if nlp_solver == "auto" else 1e-6)


@pytest.mark.parametrize("nlp_solver", ["auto", "ipopt"])
def test_run_sweep_raises_interrupted_a_keyboard_interrupt(tmp_path, monkeypatch, nlp_solver):
    cfg = make_project(tmp_path)
    _, progress = signal_in_solver(monkeypatch, signal.SIGINT, after_records=0, nlp_solver=nlp_solver)
    with pytest.raises(KeyboardInterrupt) as info:
        S.run_sweep(cfg, progress=progress)
    assert isinstance(info.value, S.Interrupted) and info.value.exit_code == 130
    assert (tmp_path / "out" / "results.jsonl").read_text() == ""


def test_a_signal_while_a_line_is_written_is_held_until_it_is_whole(tmp_path, monkeypatch):
    cfg = make_project(tmp_path)
    real_write = S.LineWriter.write

    def write(self, record):
        os.kill(os.getpid(), signal.SIGINT)  # lands in the middle of the write
        real_write(self, record)

    monkeypatch.setattr(S.LineWriter, "write", write)
    with pytest.raises(S.Interrupted):
        S.run_sweep(cfg)
    assert len(lines_of(tmp_path / "out" / "results.jsonl")) == 1  # the line was finished


# ---- the lock ------------------------------------------------------------------------------

def test_a_second_sweep_into_the_same_folder_exits_2_naming_the_first(tmp_path, capsys):
    cfg = make_project(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    fd = os.open(out / "sweep.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running sweep holds it
        os.write(fd, f"424242 {socket.gethostname()} 2026-01-01T00:00:00Z\n".encode())
        assert main(["sweep", str(cfg), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert "another sweep is writing there" in err and "pid 424242" in err and "\n" not in err
        assert sorted(p.name for p in out.iterdir()) == ["sweep.lock"]
        assert main(["sweep", str(cfg), "--quiet", "--resume"]) == 2  # --resume too
    finally:
        os.close(fd)


def test_a_stale_lock_of_a_dead_sweep_is_taken_over(tmp_path, clean):
    cfg = make_project(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    dead = f"999999999 {socket.gethostname()} 2026-01-01T00:00:00Z"
    (out / "sweep.lock").write_text(dead + "\n")  # left by a sweep killed with SIGKILL
    S.run_sweep(cfg)
    assert json.loads((out / "sweep.json").read_text())["resume"]["stale_lock"] == dead
    assert_equal_to_clean(out, clean)


def test_the_lock_is_released_after_a_failure(tmp_path, monkeypatch):
    cfg = make_project(tmp_path)
    monkeypatch.setattr(S.LineWriter, "write", lambda self, rec: (_ for _ in ()).throw(ZeroDivisionError()))
    with pytest.raises(ZeroDivisionError):
        S.run_sweep(cfg)
    assert not (tmp_path / "out" / "sweep.lock").exists()


# ---- file-system errors --------------------------------------------------------------------

def failing(monkeypatch, name: str, err: int, after: int = 0, func: str = "write"):
    """Make ``os.<func>`` raise OSError(err) on a file named ``name`` after ``after`` calls."""
    real = getattr(os, func)
    calls = {"n": 0}

    def fake(fd, *a):
        path = os.readlink(f"/proc/self/fd/{fd}") if isinstance(fd, int) else os.fspath(fd)
        if os.path.basename(path).lstrip(".").startswith(name):
            calls["n"] += 1
            if calls["n"] > after:
                raise OSError(err, os.strerror(err))
        return real(fd, *a)

    monkeypatch.setattr(os, func, fake)


def test_a_full_disk_names_results_jsonl_and_keeps_the_finished_cases(tmp_path, monkeypatch, capsys, clean):
    cfg = make_project(tmp_path)
    failing(monkeypatch, "results.jsonl", errno.ENOSPC, after=2)
    assert main(["sweep", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    out = tmp_path / "out"
    assert f"{out / 'results.jsonl'}: cannot write (No space left on device)" in err and "\n" not in err
    assert "summary.csv" not in err and "--resume" in err
    assert len(lines_of(out / "results.jsonl")) == 2  # whole lines only
    assert not any((out / n).exists() for n in OUTPUT_SET) and not (out / "sweep.lock").exists()
    monkeypatch.undo()
    S.run_sweep(cfg, resume=True)
    assert_equal_to_clean(out, clean)


@pytest.mark.parametrize("name", ["summary.csv", "sweep.json"])
def test_a_full_disk_at_the_summary_leaves_none_of_the_set(tmp_path, monkeypatch, capsys, clean, name):
    cfg = make_project(tmp_path)
    real = os.fsync

    def fsync(fd):
        if os.path.basename(os.readlink(f"/proc/self/fd/{fd}")).startswith(f".{name}."):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    assert main(["sweep", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    out = tmp_path / "out"
    assert f"{out / name}: cannot write (No space left on device)" in err
    assert not any((out / n).exists() for n in OUTPUT_SET)
    assert sorted(p.name for p in out.iterdir()) == ["results.jsonl"]  # no temporary file left
    monkeypatch.undo()
    S.run_sweep(cfg, resume=True)  # writes the summary; nothing is run again
    assert_equal_to_clean(out, clean)


def test_a_failed_rename_removes_the_renamed_part_of_the_set(tmp_path, monkeypatch):
    cfg = make_project(tmp_path)
    real = os.replace

    def replace(src, dst):
        if os.path.basename(dst) == "sweep.json":
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(InputError, match="sweep.json: cannot write"):
        S.run_sweep(cfg)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["results.jsonl"]


def test_a_read_only_file_system_for_a_new_folder(tmp_path, monkeypatch, capsys):
    cfg = make_project(tmp_path)
    real = os.mkdir

    def mkdir(path, *a, **k):
        if os.fspath(path).startswith(os.fspath(tmp_path / "out")):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), os.fspath(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "mkdir", mkdir)
    assert main(["sweep", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"output folder {tmp_path / 'out'}: cannot create it (Read-only file system)" in err
    assert not (tmp_path / "out").exists()


def test_resume_of_a_finished_sweep_on_a_read_only_file_system(tmp_path, monkeypatch, capsys):
    cfg = make_project(tmp_path)
    S.run_sweep(cfg)
    out = tmp_path / "out"
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = os.open

    def open_(path, flags, *a, **k):
        if os.fspath(path).startswith(os.fspath(out)) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), os.fspath(path))
        return real(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", open_)
    assert main(["sweep", str(cfg), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"{out / 'sweep.lock'}: cannot create the lock file" in err and "Read-only file system" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_an_output_folder_under_proc(tmp_path, capsys):
    cfg = make_project(tmp_path, CONFIG.replace('out = "out"', 'out = "/proc/nope"'))
    assert main(["sweep", str(cfg), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cvtplan sweep: error: output folder /proc/nope: cannot create it (") and "\n" not in err
    assert not os.path.exists("/proc/nope")


# ---- the grid-size cap ---------------------------------------------------------------------

def test_a_grid_over_the_cap_exits_2_naming_the_axes_before_building_anything(tmp_path, capsys, monkeypatch):
    values = ", ".join(str(2.0 + i / 1000) for i in range(1000))
    cfg = make_project(tmp_path, f'out = "out"\nmissions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = [{values}]\n'
                                 f'"robot.base_mass_kg" = [{values}]\n"battery.voltage_V" = [{values}]\n')
    built = []
    monkeypatch.setattr(sweep_config, "coerced_value", lambda *a: built.append(a))
    assert main(["sweep", str(cfg)]) == 2
    err = capsys.readouterr().err.strip()
    assert "1,000,000,000 cases" in err and "at most 100,000" in err and "\n" not in err
    for axis in ("cvt.mass_kg: 1,000 values", "robot.base_mass_kg: 1,000 values",
                 "battery.voltage_V: 1,000 values", "missions: 1"):
        assert axis in err
    assert built == [] and not (tmp_path / "out").exists()


def test_explicit_cases_count_towards_the_cap(monkeypatch, tmp_path):
    monkeypatch.setattr(sweep_config, "MAX_CASES", 5)
    cfg = {"out": "o", "missions": ["eod-paper", "patrol"], "grid": {"cvt.mass_kg": [1.0, 2.0]},
           "case": [{"cvt.mass_kg": 0.0}, {"cvt.mass_kg": 0.5, "mission": "patrol"}]}
    with pytest.raises(InputError, match=r"7 cases .*\[\[case\]\]: 2 tables \(3 cases\).*at most 5"):
        S.load_sweep(cfg, base_dir=tmp_path)
    cfg["case"].pop()
    cfg["missions"] = ["patrol"]
    assert len(S.load_sweep(cfg, base_dir=tmp_path).cases) == 3


def test_a_grid_at_the_cap_is_checked_without_expanding_it(tmp_path, monkeypatch):
    """10^5 cases: each value built once, each section's combinations once, no case built."""
    values = [2.0 + i / 1000 for i in range(1000)]
    cfg = {"out": "o", "missions": ["m.csv"],
           "grid": {"cvt.mass_kg": values, "robot.base_mass_kg": [50.0 + i for i in range(100)]}}
    write = make_project(tmp_path)
    built, cases = [], []
    real_value, real_case = sweep_config.coerced_value, S.Cases.grid_case
    monkeypatch.setattr(sweep_config, "coerced_value", lambda *a: built.append(a[1]) or real_value(*a))
    monkeypatch.setattr(S.Cases, "grid_case", lambda self, *a: cases.append(a) or real_case(self, *a))
    sw = S.load_sweep(cfg, base_dir=write.parent)
    assert len(sw.cases) == 100_000 and len(built) == 1100 and cases == []
    # lazily built cases are the grid's, in order (the first key slowest)
    c = sw.cases[12345]
    assert c.values == {"cvt.mass_kg": values[123], "robot.base_mass_kg": 95.0}
    assert (c.params.cvt.mass_kg, c.params.robot.base_mass_kg) == (values[123], 95.0)
    assert sw.cases[-1].values == {"cvt.mass_kg": values[-1], "robot.base_mass_kg": 149.0}


def test_fast_case_ids_equal_the_canonical_hash(tmp_path):
    """The ids of lazily built cases (assembled from cached section fragments) are the SHA-256 of
    the whole canonical JSON, as :func:`cvtplan.ocp.studies.sweep.case_id` computes it from the full set."""
    make_project(tmp_path)
    cfg = {"out": "o", "missions": ["m.csv", "constant-0.16"],
           "params": {"motor": {"max_current_A": "inf"}},
           "grid": {"cvt.mass_kg": [2, 3.8], "cvt.ratio_max": [2.0, 2.5], "battery.count": [6, 8],
                    "sizing.cvt_motor": ["shared", "resized"]},
           "case": [{"cvt.mass_kg": 2.0, "cvt.ratio_max": 2.5, "battery.count": 8},  # = a grid case
                    {"robot.base_mass_kg": 90.0}]}
    sw = S.load_sweep(cfg, base_dir=tmp_path)
    assert len(sw.cases) == 2 * 16 + 2
    for c in sw.cases:
        assert c.id == S.case_id(c.mission, sw.mission_digests[c.mission], c.params, sw.options)
    assert len({c.id for c in sw.cases}) == len(sw.cases)
    assert [c.origin for c in sw.cases[-2:]] == ["case 2", "case 2"]


def test_a_bad_combination_within_a_section_is_found(tmp_path):
    make_project(tmp_path)
    cfg = {"out": "o", "missions": ["m.csv"],
           "grid": {"cvt.ratio_min": [0.5, 1.5], "battery.count": [4, 8], "cvt.ratio_max": [1.0, 2.0]}}
    with pytest.raises(InputError, match=r"combination cvt.ratio_min = 1.5, cvt.ratio_max = 1.0: "):
        S.load_sweep(cfg, base_dir=tmp_path)


def test_parameter_sections_validate_alone():
    """The per-section combination check relies on this: no check across sections."""
    assert "__post_init__" not in vars(S.Parameters)


# ---- hints ---------------------------------------------------------------------------------

def test_hints_name_the_sweep_files_keys():
    assert S.sweep_hints("IPOPT stopped at its iteration cap (1); raise --max-iter") == \
        "IPOPT stopped at its iteration cap (1); raise [options] max_iter"
    assert S.sweep_hints("IPOPT stalled; try --degree 2 or a looser tolerance") == \
        "IPOPT stalled; try [options] degree = 2 or a looser tolerance"
    assert S.sweep_hints("raise --max-interval or plan a shorter mission") == \
        "raise [options] max_interval_s or plan a shorter mission"


def test_a_failure_hint_names_a_key_that_exists_and_helps(tmp_path):
    """Too many collocation intervals: the hint names [options] max_interval_s (no
    --max-interval in a sweep), and raising it makes the case plan."""
    (tmp_path / "long.csv").write_text("time_s,speed_m_s\n0.0,0.5\n500000.0,0.5\n")
    base = {"out": "o", "missions": ["long.csv"], "options": {"degree": 2}}
    res = S.run_sweep(S.load_sweep(base, base_dir=tmp_path), tmp_path / "a")
    rec = res.records[0]
    assert rec["status"] == "failed" and "[options] max_interval_s" in rec["error"]
    assert "--" not in rec["error"]
    base["options"]["max_interval_s"] = 5000.0
    res = S.run_sweep(S.load_sweep(base, base_dir=tmp_path), tmp_path / "b")
    assert res.records[0]["status"] == "ok"


def test_the_iteration_cap_hint_in_a_sweep(tmp_path):
    cfg = make_project(tmp_path, CONFIG.replace("degree = 2", "degree = 2\nmax_iter = 1"))
    rec = S.run_sweep(cfg).records[0]
    assert "raise [options] max_iter" in rec["error"] and "--max-iter" not in rec["error"]
    assert "--" not in json.loads((tmp_path / "out" / "sweep.json").read_text())["failed_cases"][0]["error"]


@pytest.mark.parametrize("bad", [0, -1.0, "2", float("inf"), True])
def test_max_interval_option_is_checked(tmp_path, bad):
    make_project(tmp_path)
    with pytest.raises(InputError, match="options.max_interval_s"):
        S.load_sweep({"out": "o", "missions": ["m.csv"], "options": {"max_interval_s": bad}}, base_dir=tmp_path)


def test_a_second_signal_does_not_cut_the_clean_up_short(tmp_path, monkeypatch):
    cfg = make_project(tmp_path)
    real_release = S.FolderLock.release

    def release(self):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C again while the sweep cleans up
        real_release(self)

    monkeypatch.setattr(S.FolderLock, "release", release)
    with pytest.raises(S.Interrupted):
        S.run_sweep(cfg, progress=lambda rec, done, total: os.kill(os.getpid(), signal.SIGINT))
    assert not (tmp_path / "out" / "sweep.lock").exists()
    assert len(lines_of(tmp_path / "out" / "results.jsonl")) == 1


# ---- any I/O failure: the output set is complete or absent ---------------------------------

TWO = CONFIG.replace('robot.base_mass_kg = [80.0, 100.0]', 'robot.base_mass_kg = [80.0]')


class FailAt:
    """os.write, os.fsync and os.replace on files under ``root``, counted; the ``k``-th raises
    OSError(ENOSPC) (k = None: none, only count)."""

    def __init__(self, monkeypatch, root: Path, k: int | None):
        self.root, self.k, self.n = os.fspath(root), k, 0
        for name in ("write", "fsync", "replace"):
            monkeypatch.setattr(os, name, self._wrap(getattr(os, name)))

    def _path(self, x) -> str:
        return os.readlink(f"/proc/self/fd/{x}") if isinstance(x, int) else os.fspath(x)

    def _wrap(self, real):
        def f(x, *a):
            if self._path(x).startswith(self.root):
                self.n += 1
                if self.n == self.k:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real(x, *a)
        return f


@pytest.mark.slow
def test_every_io_failure_leaves_the_set_complete_or_absent(tmp_path, monkeypatch, capsys):
    """Fail each file-system call of a 2-case sweep in turn: exit 2 naming a file, the summary
    set all there (and right) or none of it, whole lines in results.jsonl, no temporary file,
    no lock; then --resume finishes it."""
    cfg = make_project(tmp_path / "count", TWO)
    with monkeypatch.context() as m:
        counter = FailAt(m, tmp_path / "count" / "out", None)
        assert main(["sweep", str(cfg), "--quiet"]) == 0
    n = counter.n  # the lock (write, fsync), 2 lines (write, fsync each), 3 files (fsync, rename each)
    assert n == 2 + 2 * 2 + 3 * 2, n
    for k in range(1, n + 1):
        cfg = make_project(tmp_path / str(k), TWO)
        out = tmp_path / str(k) / "out"
        with monkeypatch.context() as m:
            FailAt(m, out, k)
            code = main(["sweep", str(cfg), "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and "No space left on device" in err and str(out) in err, (k, err)
        names = {p.name for p in out.iterdir()} if out.exists() else set()
        assert not {x for x in names if x.startswith(".")}, (k, names)  # no temporary file
        assert "sweep.lock" not in names, k
        present = [x for x in OUTPUT_SET if x in names]
        assert present in ([], list(OUTPUT_SET)), (k, present)
        if "results.jsonl" in names:
            data = (out / "results.jsonl").read_bytes()
            assert data == b"" or data.endswith(b"\n"), k
            assert all(json.loads(x)["status"] == "ok" for x in data.splitlines())
        if present:  # complete: sweep.json agrees with results.jsonl
            meta = json.loads((out / "sweep.json").read_text())
            assert meta["counts"]["ok"] == 2 == len(lines_of(out / "results.jsonl")), k
        res = S.run_sweep(cfg, resume=True)
        assert res.counts["ok"] == 2 and all((out / x).exists() for x in OUTPUT_SET), k
        assert len(lines_of(out / "results.jsonl")) == 2, k

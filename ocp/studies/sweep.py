"""Sweeps (``cvtplan sweep CONFIG``, the command in :mod:`cvtplan.cli.sweep_command`): plan many (mission, parameter set) cases and tabulate them.

The config file
---------------
A TOML file; relative paths in it are relative to the file itself::

    name = "mass-vs-mission"          # optional; default: the file's stem
    out = "sweep-out"                 # optional; default "<stem>-out"; --out overrides
    params = "robot.toml"             # optional base parameter file (or an inline table in
                                      # the parameter schema); default: the paper preset
    missions = ["eod-paper", "site-inspection"]   # built-in names or .csv/.toml paths

    [grid]                            # full factorial over these parameters
    "cvt.mass_kg" = [2.0, 3.8, 5.0]   # quoted "section.key" ...
    robot.base_mass_kg = [80.0, 100.0, 120.0]     # ... or TOML's dotted key, the same thing

    [[case]]                          # optional explicit cases, besides (or instead of) the grid
    "cvt.mass_kg" = 0.0               # the parameters this case sets on top of the base
    mission = "patrol"                # optional: one mission; default: every one in `missions`

    [options]                         # optional planner options (ocp.options; the
                                      # values shown are the defaults)
    scheme = "radau"                  # "radau" or "legendre"
    degree = 3                        # collocation degree, 1-9
    refine = 1                        # split each mission interval into this many
    max_iter = 3000                   # IPOPT iteration cap
    max_interval_s = 2.0              # split mission intervals longer than this (sparse missions)

Routes (docs/missions.md, "Routes"): a built-in route name or a route .toml file in
``missions`` is planned with both robots' speeds and ratios (:func:`cvtplan.ocp.routes.route.plan_route`,
with the [options] scheme, degree and max_iter).  The grid key ``"route.time_budget_s" =
[values]`` (:data:`cvtplan.ocp.studies.sweep_config.ROUTE_KEYS`) re-plans every route with
each time budget; every mission of such a sweep must be a route (a speed mission is exit 2
naming the file and the key).  A route case's record has ``route``: ``{"time_budget_s",
"cvt": {"trip_time_s", "battery_energy_J"}, "direct": {...}}``, and summary.csv the
columns ``cvt_trip_time_s``, ``direct_trip_time_s``; a budget below the fastest trip is a
failed case naming ``route.time_budget_s`` and each robot's fastest trip time.

The cases are every mission times every grid combination (missions outermost, then the
grid keys in file order, the first one varying slowest), followed by the explicit cases.
A ``[[case]]`` with no parameter keys is the base parameter set itself (a reference).
Everything is checked before anything runs: unknown keys (with the nearest known ones
suggested), every grid value, every combination, the missions (loaded), the options and
the output folder.  A problem raises :class:`~messages.errors.InputError` naming the file
and the key; the command line turns it into one line and exit code 2, and nothing is
written.

Size: the cases are counted from the list sizes before any value is read, and a sweep of
more than :data:`MAX_CASES` (100,000) cases is an error naming each axis and its size.
The grid is never expanded as a whole: the case list is built lazily, case by case.  A
parameter section validates its own keys only (no check in :mod:`cvtplan.parameters.params` spans two
sections), so the combinations are checked per section: a 1000 x 100 grid over two
sections is about 2,000 checks, not 100,000 (it loads in about 0.3 s here); the
combinations of keys within one section are each checked (10^5 of them take about 1.5 s).

Case ids
--------
A case's id is the first 16 hex digits of the SHA-256 of its canonical JSON: the mission
(label as written in the config, and a SHA-256 of its samples), the *whole* parameter set
(``Parameters.to_dict()``, values coerced as the TOML reader does, so ``2`` and ``2.0``
are the same case) and the planner options.  The id does not depend on the case's position
in the config, so cases can be added or reordered; editing the base parameter file, a
mission file or an option gives new ids, and ``--resume`` re-runs exactly what changed.

Outputs (in OUT)
----------------
- ``results.jsonl``: one JSON object per line per finished case, appended as each finishes
  (a complete line in one write, then fsync): ``id``, ``mission``, ``values`` (what the
  case sets), ``status`` (``"ok"``; ``"failed"`` for a physics or solver failure: an
  infeasible mission, IPOPT not converging, a sizing loop that does not converge;
  ``"error"`` for an internal failure), ``error`` and ``error_type`` (null when ok),
  ``parameters`` (the full set), ``plan`` (the ``plan.json`` content, null unless ok),
  ``endurance`` (as ``plan --endurance``), ``solver`` (status and iterations, also for a
  solver that failed), ``run_s``, ``finished_at`` (UTC, ISO 8601), ``pid`` and ``host``.
- ``summary.csv``: one row per case in config order: ``case_id``, ``mission``, the varied
  parameters (the value in effect), ``status``, ``cvt_battery_energy_J``,
  ``direct_battery_energy_J``, ``saving_percent``, ``direct_feasible``, ``cvt_mass_kg``,
  ``direct_mass_kg``, ``solver_status``, ``iterations``, ``solve_s``, ``run_s``, ``error``.
- ``summary.csv``, ``sweep.json`` and ``saving.png`` (below) are written together when the
  run ends, all or none: each to a temporary file beside it, then renamed into place with
  signals held, ``sweep.json`` last.  A run first removes the previous run's set, so after
  any failure the set is either complete and agrees with results.jsonl, or absent (then
  ``--resume`` writes it without running anything again).  After SIGINT/SIGTERM, a full
  disk or a read-only folder none is written; after a worker process died it is written
  with the unfinished cases as ``pending`` (``"complete": false``).
- ``sweep.json``: the config echo (as read, and as resolved: base parameters, missions with
  their digests, options), the case list, counts, timing and the failed cases.
- ``saving.png``: saving_percent against the first varied parameter, one line per mission
  (and per combination of the other varied parameters), when that parameter is numeric.
- ``sweep.lock`` while a sweep runs: an exclusive lock on OUT (``flock``, which the kernel
  releases when its owner dies, even by SIGKILL) holding the owner's pid, host and start
  time.  A second sweep into the same OUT exits 2 naming that pid; a lock file left by a
  killed sweep is taken over (``sweep.json`` ``resume.stale_lock`` says what it held).

Messages: a case's failure message names what to change in the sweep file: the planner's
command-line hints (``raise --max-iter``, ``try --degree 2``, ``raise --max-interval``)
become the ``[options]`` keys (``max_iter``, ``degree = 2``, ``max_interval_s``).

Exit codes: 0 when every case ran, even if some failed as physics (the counts and the
failed cases are printed); 1 when a case hit an internal error (recorded with its
traceback; the other cases still run) or a worker process died; 2 for a bad config, an
output folder that cannot be written (read-only, missing parent, ``/proc``, a full disk:
the message names the file whose write failed and the reason) or a folder in use by
another sweep; 130 on SIGINT (Ctrl-C) and 143 on SIGTERM.  A signal stops the sweep at
once, also while IPOPT runs (CasADi then reports "nonipopt exception thrown", which is not
recorded as a failure): nothing is recorded for the cases that were running, the worker
processes are killed, and ``--resume`` runs those cases.  A signal that arrives while a
results line is written is held until the line is whole.

``--resume`` reads ``results.jsonl`` and skips the cases already recorded as ``ok`` or
``failed`` (``error`` cases are run again); a truncated last line (a crash mid-write) is
cut off and its case re-run; lines of cases no longer in the config are kept in the file
but left out of the summary.  Without ``--resume`` an existing ``results.jsonl`` is an
error, so that hours of results are never overwritten by accident.  A write that fails
cuts off what it wrote of its line, so the journal holds whole lines only.

Parallel runs: ``--workers N`` runs the cases in N processes of a
:class:`concurrent.futures.ProcessPoolExecutor` started with the ``spawn`` method (a fresh
interpreter per worker; CasADi is not fork-safe in every build, and spawn behaves the same
on every platform; the workers are started without re-running the caller's ``__main__``,
so a plain script calling :func:`run_sweep` with workers needs no
``if __name__ == "__main__":`` guard), at most two cases per worker queued at a time.
Each worker's numerical libraries get cores // workers threads (THREAD_ENV), so that idle
BLAS threads do not steal the other workers' cores.  Workers die with the sweep: on Linux
the kernel kills them when their parent dies (``PR_SET_PDEATHSIG``), and everywhere a
watchdog thread exits when the parent is gone, so ``kill -9`` of the sweep leaves no
worker behind; they ignore SIGINT (the sweep process handles Ctrl-C and kills them).
``--scheduler ADDRESS`` maps the cases onto a Dask distributed cluster
(``pip install "dask[distributed]"``; cvtplan must be installed on its workers; start
them with one thread each, ``dask worker ADDRESS --nthreads 1 --nworkers N``, as cvtplan
does not rely on CasADi being thread-safe).  Results are written by this process only, as
they arrive, whatever runs the cases.

Python API: :func:`run_sweep` (returns a :class:`SweepResult`; raises :class:`Interrupted`, a
KeyboardInterrupt, on SIGINT/SIGTERM) and :func:`load_sweep`.
"""
from __future__ import annotations

import contextlib
import importlib
import os
import time
from collections.abc import Callable
from pathlib import Path

from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs.output import clean  # noqa: F401
from cvtplan.ocp.studies.sweep_config import (  # noqa: F401
    CONFIG_KEYS,
    MAX_CASES,
    OPTION_KEYS,
    PARAMETER_KEYS,
    Case,
    Cases,
    Sweep,
    case_id,
    case_label,
    load_sweep,
    mission_digest,
    show_value,
)
from cvtplan.ocp.studies.sweep_guard import LOCK, FolderLock, Interrupted, StopSignals, os_reason, utc_now  # noqa: F401
from cvtplan.ocp.studies.sweep_outputs import (  # noqa: F401
    FIGURE,
    FINAL_STATUSES,
    OUTPUT_SET,
    RESULTS,
    SUMMARY,
    SWEEP_JSON,
    LineWriter,
    SweepResult,
    cut_partial_line,
    read_results,
    remove_outputs,
    saving_figure,
    summary_csv,
    write_outputs,
)
from cvtplan.ocp.studies.sweep_workers import THREAD_ENV, iterate_tasks, run_case, run_task, sweep_hints  # noqa: F401

# The sweep is split by concern: sweep_config (the file, the cases), sweep_workers (running
# them), sweep_outputs (results.jsonl, the summary set), sweep_guard (signals, the lock).
# Their public names are this module's.
from cvtplan.parameters.params import Parameters  # noqa: F401
from cvtplan.runtime import files as _files

DASK_HINT = 'pip install "dask[distributed]"'


def _check_out_dir(out: Path, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    if (out / RESULTS).exists() and not resume:
        raise InputError(f"{out / RESULTS} exists: pass --resume to continue that sweep (finished cases "
                         "are skipped), or choose another --out")


def check_run(sweep: Sweep, out_dir: str | os.PathLike | None, workers: int, resume: bool, scheduler: str | None) -> Path:
    """Validate how a sweep is to run (nothing is written); returns the output folder."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers {workers!r}: must be an integer >= 1")
    if scheduler is not None and workers > 1:
        raise InputError("--workers and --scheduler: give one (the Dask cluster has its own workers)")
    if scheduler is not None:
        try:
            importlib.import_module("distributed")
        except ImportError:
            raise InputError(f"--scheduler {scheduler}: Dask distributed is not installed; {DASK_HINT}") from None
        _scheduler_host_port(scheduler)
    if out_dir is None:
        if sweep.out_dir is None:
            raise InputError(f"{sweep.source}: no output folder: give out = \"...\" or --out")
        out_dir = sweep.out_dir
    out = Path(out_dir)
    _check_out_dir(out, resume)
    _files.note_output(out, "--out", folder=True)   # no file the sweep writes may be an input
    for name in (RESULTS, SUMMARY, SWEEP_JSON, FIGURE, LOCK):
        _files.note_output(out / name, "--out")
    return out


#: How long connecting to a Dask scheduler may take (s).
DASK_CONNECT_TIMEOUT_S = 10


def _scheduler_host_port(address: str) -> tuple[str, int]:
    """The host and port of a Dask scheduler address; InputError when it is not one.

    Checked before a ``distributed.Client`` is made: a Client given a malformed address
    fails, and its destructor then waits 20 s and prints a traceback."""
    from distributed.comm import get_address_host_port

    try:
        host, port = get_address_host_port(address)
    except (ValueError, TypeError) as e:
        raise InputError(f"--scheduler {address}: not a Dask scheduler address ({e}); give HOST:PORT or "
                         "tcp://HOST:PORT, as `dask scheduler` prints it") from None
    if not 0 < int(port) < 65536:
        raise InputError(f"--scheduler {address}: port {port} is not a TCP port (1 to 65535)")
    return host, int(port)


def _dask_client(address: str):
    """A Client connected to the scheduler at ``address``; InputError naming why not."""
    import socket

    try:
        from distributed import Client
    except ImportError:
        raise InputError(f"--scheduler {address}: Dask distributed is not installed; {DASK_HINT}") from None
    host, port = _scheduler_host_port(address)
    try:   # a refused or unknown host fails here at once, not after the Client's timeout
        socket.create_connection((host or "localhost", port), timeout=DASK_CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise InputError(f"--scheduler {address}: cannot connect to the Dask scheduler "
                         f"({e.strerror or e})") from None
    try:
        return Client(address, timeout=f"{DASK_CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"--scheduler {address}: cannot connect to the Dask scheduler ({e})") from None


def _prepare_out(out: Path) -> bool:
    """Create OUT (and its parents); True if this call created it."""
    if out.is_dir():
        return False
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"output folder {out}: cannot create it ({os_reason(e)})") from None
    return True


def run_sweep(config: str | os.PathLike | dict | Sweep, out_dir: str | os.PathLike | None = None, workers: int = 1, resume: bool = False,
              progress: Callable[[dict, int, int], None] | None = None,
              scheduler: str | None = None, started: Callable[[], None] | None = None) -> SweepResult:
    """Run a sweep: ``config`` a TOML path, a dict (see the module docstring) or a :class:`Sweep`.

    ``out_dir`` defaults to the config's ``out``.  ``progress(record, done, total)`` is called
    in this process after each case run now has been written (``done`` counts resumed cases
    too).  ``scheduler`` is a Dask scheduler address (connected to before the output folder
    is made).  ``started()`` is called once the sweep really starts (the scheduler
    connected, the folder locked, results.jsonl open): a message saying it runs is then
    never followed by a start-up error.  Everything is validated before anything is
    written or run.  Raises :class:`Interrupted` (a KeyboardInterrupt) on SIGINT
    or SIGTERM, when called from the main thread; InputError when OUT cannot be written.
    """
    sweep = config if isinstance(config, Sweep) else load_sweep(config)
    out = check_run(sweep, out_dir, workers, resume, scheduler)
    with StopSignals() as stop:
        client = _dask_client(scheduler) if scheduler is not None else None
        try:
            created = _prepare_out(out)
            lock = FolderLock(out)
            try:
                lock.acquire()
            except BaseException:
                if created:
                    with contextlib.suppress(OSError):
                        out.rmdir()
                raise
            try:
                _check_out_dir(out, resume)  # again, under the lock
                return _run_locked(sweep, out, workers, resume, progress, scheduler, stop, lock.stale,
                                   client, started)
            finally:
                lock.release()
        finally:
            if client is not None:
                client.close()


def _run_locked(sweep, out, workers, resume, progress, scheduler, stop, stale_lock, client=None,
                started=None) -> SweepResult:
    t_start, started_at = time.perf_counter(), utc_now()
    results_path = out / RESULTS
    cut = cut_partial_line(results_path) if resume else False
    try:
        previous, unreadable = read_results(results_path) if resume else ({}, 0)
    except OSError as e:
        raise InputError(f"{results_path}: cannot read ({os_reason(e)})") from None
    remove_outputs(out)
    done_before = {cid: r for cid, r in previous.items() if r.get("status") in FINAL_STATUSES}
    ids = [c.id for c in sweep.cases]
    records = {cid: done_before[cid] for cid in ids if cid in done_before}
    resumed = len(records)
    options = sweep.plan_options()
    total, ran, complete = len(ids), 0, False
    writer = LineWriter(results_path)
    if started is not None:
        started()
    pending = (run_task(sweep, c, options) for c in sweep.cases if c.id not in records)
    resume_info = {"partial_line_cut": cut, "unreadable_lines": unreadable,
                   "other_cases_in_results": len(set(previous) - set(ids)), "stale_lock": stale_lock}
    try:
        try:
            for rec in iterate_tasks(pending, workers, client):
                with stop.deferred():
                    writer.write(rec)
                    records[rec["id"]] = rec
                    ran += 1
                if progress is not None:
                    progress(rec, resumed + ran, total)
            complete = True
        finally:
            writer.close()
        result = SweepResult(sweep, out, tuple(records.get(cid) for cid in ids), ran, resumed,
                             time.perf_counter() - t_start, complete)
    except RuntimeError:  # a worker died: the finished cases get their summary; exit 1
        result = SweepResult(sweep, out, tuple(records.get(cid) for cid in ids), ran, resumed,
                             time.perf_counter() - t_start, False)
        write_outputs(result, started_at, workers, scheduler, resume_info, stop)
        raise
    write_outputs(result, started_at, workers, scheduler, resume_info, stop)
    return result

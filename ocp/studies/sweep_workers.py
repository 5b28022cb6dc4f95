"""Running a sweep's cases (:mod:`cvtplan.ocp.studies.sweep`): one case (:func:`run_case`, with the
planner's hints turned into the sweep file's keys), and the cases in this process, in
worker processes that die with the sweep, or on a Dask cluster (:func:`iterate_tasks`)."""
from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

from cvtplan.messages.errors import ConvergenceError, InfeasibleError, InputError
from cvtplan.ocp.outputs.output import clean
from cvtplan.ocp.studies.sweep_config import Case, Sweep
from cvtplan.ocp.studies.sweep_guard import held_signals, raise_if_stopped, utc_now

if TYPE_CHECKING:
    from cvtplan.ocp.options import PlanOptions


def run_case(task: dict) -> dict:
    """Plan one case and return its results.jsonl record (never raises for a case's failure).

    ``task`` = ``{"id", "mission", "values", "params", "mission_data", "options"}`` with
    ``params`` a Parameters, ``mission_data`` a Mission and ``options`` a PlanOptions.
    """
    from cvtplan.ocp.plan import plan
    from cvtplan.ocp.solvers.solve import SolverFailure

    rec = {"id": task["id"], "mission": task["mission"], "values": task["values"], "status": "ok",
           "error": None, "error_type": None, "parameters": task["params"].to_dict(), "plan": None,
           "endurance": None, "solver": None}
    from cvtplan.missions.route import Route

    t0 = time.perf_counter()
    try:
        if isinstance(task["mission_data"], Route):
            _run_route(task, rec)
        else:
            res = plan(task["mission_data"], task["params"], task["options"])
            rec["plan"] = res.to_dict()
            rec["endurance"] = res.endurance()
            rec["solver"] = {"status": res.solver.status, "iterations": res.solver.iterations,
                             "solve_s": res.solver.solve_s}
    except (InfeasibleError, ConvergenceError, InputError) as e:
        rec.update(status="failed", error=str(e), error_type=type(e).__name__)
        if isinstance(e, SolverFailure):
            o = e.outcome
            rec["solver"] = {"status": o.status, "iterations": o.iterations, "solve_s": o.solve_s}
    except Exception as e:  # noqa: BLE001 - an internal failure: recorded, the sweep goes on, exit 1
        rec.update(status="error", error=str(e), error_type=type(e).__name__,
                   traceback=traceback.format_exc())
    # A signal that landed while IPOPT ran comes back as a failed solve ("nonipopt exception
    # thrown"): the case was interrupted, not failed, and nothing is recorded for it.
    raise_if_stopped()
    if rec["error"] is not None:
        rec["error"] = sweep_hints(rec["error"])
    rec["run_s"] = time.perf_counter() - t0
    rec["finished_at"] = utc_now()
    rec["pid"] = os.getpid()
    rec["host"] = socket.gethostname()
    return clean(rec)


def _run_route(task: dict, rec: dict) -> None:
    """A route case: both robots' speed and ratio planned (:func:`cvtplan.ocp.routes.route.plan_route`)
    with the case's ``route.time_budget_s`` (else the route's own); ``rec["route"]`` carries the
    budget, and per robot the trip time and battery energy."""
    from cvtplan.ocp.routes.route import RouteOptions, plan_route

    opts = task["options"]
    try:
        res = plan_route(task["mission_data"], task["params"],
                         RouteOptions(scheme=opts.scheme, degree=opts.degree, solver=opts.solver),
                         time_budget_s=task["values"].get("route.time_budget_s"))
    except InputError as e:   # the budget is the case's, not a command-line option
        raise InputError(str(e).replace("--time-budget", "route.time_budget_s")) from None
    rec["plan"] = res.to_dict()
    rec["route"] = {"time_budget_s": res.route.time_budget_s,
                    **{r: {"trip_time_s": getattr(res, r).trip_time_s,
                           "battery_energy_J": getattr(res, r).battery_energy_J} for r in ("cvt", "direct")}}
    sol = res.cvt.solution
    rec["solver"] = {"status": sol.status, "iterations": sol.iterations, "solve_s": sol.solve_s}


#: The ``plan`` options a library message may suggest, and the sweep's [options] key that does
#: the same (a sweep has no such command-line options).
_HINT_KEYS = {"max-iter": "max_iter", "degree": "degree", "scheme": "scheme", "refine": "refine",
              "max-interval": "max_interval_s"}


_HINT_RE = re.compile(r"--(" + "|".join(map(re.escape, _HINT_KEYS)) + r")\b(?:[ =]([0-9][0-9.]*))?")


def sweep_hints(message: str) -> str:
    """A planner message with its command-line hints (``raise --max-iter``, ``try --degree 2``)
    turned into the sweep file's keys (``raise [options] max_iter``, ``[options] degree = 2``)."""
    def repl(m):
        key = _HINT_KEYS[m.group(1)]
        return f"[options] {key}" + (f" = {m.group(2)}" if m.group(2) else "")
    return _HINT_RE.sub(repl, message)


def run_task(sweep: Sweep, case: Case, options: PlanOptions) -> dict:
    """The task of one case as a worker takes it (plain data: it may cross processes)."""
    return {"id": case.id, "mission": case.mission, "values": case.values, "params": case.params,
            "mission_data": sweep.missions[case.mission], "options": options}


#: Thread pools of the numerical libraries (OpenBLAS, OpenMP, MKL).  Left to themselves each
#: worker starts one spinning thread per core, and N workers on N cores then steal each
#: other's time; like joblib's loky, each worker gets cores // workers threads.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


PR_SET_PDEATHSIG = 1


PARENT_POLL_S = 0.5


@contextlib.contextmanager
def _thread_limits(threads: int):
    """Set the thread-count variables the spawned workers inherit (the user's own settings
    win), and restore this process's environment afterwards."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    try:
        for k in THREAD_ENV:
            os.environ.setdefault(k, str(threads))
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_init(parent_pid: int) -> None:
    """Run in each worker process as it starts: it dies with the sweep (SIGKILL included).

    On Linux the kernel kills it when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``);
    everywhere a watchdog thread exits when it is re-parented.  SIGINT is ignored: the sweep
    process handles Ctrl-C, stops and kills its workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="cvtplan-parent-watch").start()


@contextlib.contextmanager
def _main_module_hidden():
    """Start worker processes without re-running the caller's script in them.

    The ``spawn`` method re-imports the parent's ``__main__`` in every new worker (as
    ``__mp_main__``) so that functions defined there can be unpickled.  The workers run only
    :func:`run_case`, which lives here, so they need nothing of ``__main__``; but a plain
    script that calls :func:`cvtplan.run_sweep` at its top level, without an
    ``if __name__ == "__main__":`` guard, would run the whole sweep again inside each worker
    (which then finds ``results.jsonl`` and dies, and the pool breaks).  While processes are
    being started, ``__main__`` is therefore swapped for an empty module of that name, which
    the workers import as nothing.
    """
    import types
    real = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        if real is not None:
            sys.modules["__main__"] = real


def _kill_workers(pool) -> None:
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)


def iterate_tasks(tasks: Iterable[dict], workers: int, client: object | None) -> Iterator[dict]:
    """Yield records as the cases finish, in this process, a process pool or on Dask.

    ``tasks`` is consumed lazily; a pool holds at most 2 tasks per worker at a time.  When the
    consumer stops early (an interrupt, a write that failed) the workers are killed."""
    if client is not None:
        from distributed import as_completed
        futures = client.map(run_case, list(tasks), pure=False)
        try:
            for fut in as_completed(futures, loop=client.loop):
                yield fut.result()
        finally:
            client.cancel(futures)
        return
    tasks = iter(tasks)
    if workers <= 1:
        for t in tasks:
            yield run_case(t)
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    first = list(itertools.islice(tasks, 2 * workers))
    if len(first) <= 1:
        for t in first:
            yield run_case(t)
        return
    n = min(workers, len(first))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    finished = False
    try:
        # the first n submits spawn the workers: a signal then waits until they are started
        # (a worker whose parent stopped half-way through starting it prints a traceback)
        with _thread_limits(max(1, (os.cpu_count() or 1) // n)), held_signals(), _main_module_hidden():
            running = {pool.submit(run_case, t) for t in first}
        while running:
            done, running = wait(running, return_when=FIRST_COMPLETED)
            with held_signals(), _main_module_hidden():   # a submit may start a process
                for t in itertools.islice(tasks, len(done)):
                    running.add(pool.submit(run_case, t))
            for fut in done:
                try:
                    rec = fut.result()
                except BrokenProcessPool as e:
                    raise_if_stopped()
                    raise RuntimeError(f"a worker process died ({e}); finished cases are kept: "
                                       "run again with --resume") from None
                yield rec
        finished = True
    finally:
        if not finished:
            _kill_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)

"""Interrupts (SIGINT, SIGTERM) reported as such, and never cutting a commit of outputs.

The CLI (``cvtplan.cli.main.main``) runs every command inside :func:`handling`:

* SIGINT raises :class:`KeyboardInterrupt` and SIGTERM raises :class:`Terminated` (a
  KeyboardInterrupt, so every ``except KeyboardInterrupt`` and ``finally`` cleanup runs);
  the CLI exits 130 and 143 (128 + the signal number) with one line, and writes no file.
* The signal is remembered (:func:`received`).  CasADi swallows a KeyboardInterrupt raised
  while IPOPT iterates: the solve returns "nonipopt exception thrown" and CasADi prints a
  warning.  The remembered signal lets the CLI still call it an interrupt (and drop the
  warning), and lets :func:`raise_if_received` stop a commit of results that the interrupt
  made meaningless.
* Inside :func:`held` a signal is delivered only at the end, so that the renames that put a
  set of outputs in place (:class:`cvtplan.runtime.files.OutputSet`) are never cut in the middle.
* Once a command's outputs are in place (:func:`outputs_complete`, called by the writers of
  :mod:`cvtplan.runtime.files`), a signal no longer stops it: it is recorded (:func:`late`), the
  command finishes its report, and the CLI says that the interrupt came after the outputs
  were complete.  After the CLI has its exit code (:func:`handling` with ``final=True``), a
  signal exits at once with that code instead of killing the process with no message.
* :func:`responsive` runs a computation that spends long stretches inside C++ (CasADi's
  graph building, IPOPT) in a worker thread while the main thread waits, so that a signal
  is answered within a fraction of a second: Python runs signal handlers only in the main
  thread, between bytecodes.  A computation abandoned that way is stopped at its next
  Python bytecode; :func:`abandoned` says whether one is still inside a C++ call, and
  :func:`say` prints its progress lines only while no signal was received.

Before :func:`handling` is entered, the console entry (``cvtplan.cli.entry``, which imports only
``os``, ``sys`` and the built-in ``_signal``) has installed handlers with the same exit codes and lines from
its first instruction, so that a signal while the command line and CasADi are imported is
answered the same way; :func:`handling` replaces them and, with ``final=False``, restores them.

Handlers are only installed from the main thread (Python's rule); elsewhere these are no-ops.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import TextIO, TypeVar

T = TypeVar("T")

SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: The CLI's exit code for each signal: 128 + its number, as shells report it.
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
#: The one word the CLI prints for each.
WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (raised like Ctrl-C, so that every interrupt cleanup runs)."""


class _State:
    installed = False      # handling() is active
    received = None        # the first signal seen under handling()
    held = 0               # nesting depth of held()
    pending = None         # a signal that arrived inside held()
    complete = False       # the command's outputs are in place (outputs_complete())
    late = None            # a signal that arrived after that
    seen = None            # a signal seen by any handler of this process (note())
    exit_code = None       # the CLI's exit code, for a signal after handling(final=True)
    finishing = False      # the CLI is reporting its outcome: a signal is only noted
    abandoned: list = []   # worker threads of responsive() left running after an interrupt


_state = _State()


def _raise(signum: int):
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def _handler(signum, frame):
    note(signum)
    if _state.finishing:   # the outcome is being reported: nothing left to stop
        return
    if _state.complete:    # the outputs are in place: remembered, reported at the end
        if _state.late is None:
            _state.late = signum
        return
    if _state.received is None:
        _state.received = signum
    if _state.held:
        _state.pending = signum
        return
    _raise(signum)


def _hold_only(signum, frame):  # held() outside handling(): remember, deliver at the end
    _state.pending = signum


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _exit_now(signum, frame):  # after handling(final=True): the exit code is known
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    code = _state.exit_code
    os._exit(EXIT_CODES.get(signum, 128 + signum) if code is None else code)


@contextlib.contextmanager
def handling(final: bool = False) -> Iterator[None]:
    """Install the CLI's SIGINT/SIGTERM handlers for the duration (restored afterwards).

    A signal the parent process ignores (``nohup``, a background job) stays ignored.
    ``final``: the process ends after the block (the console command); instead of the old
    handlers, a signal then exits at once with the code given to :func:`set_exit_code`
    (the interpreter's shutdown takes a quarter of a second, and Python's default handlers
    would kill it with no message).
    """
    if not _main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    _state.received, _state.pending, _state.held = None, None, 0
    _state.complete, _state.late, _state.seen, _state.exit_code = False, None, None, None
    _state.finishing = False
    for s, h in old.items():
        if h is not signal.SIG_IGN:
            signal.signal(s, _handler)
    _state.installed = True
    try:
        yield
    finally:
        if final:   # no signal between the two handlers: it waits for the second
            signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
        for s, h in old.items():
            if final and h is not signal.SIG_IGN:
                signal.signal(s, _exit_now)
            else:
                signal.signal(s, h if h is not None else signal.SIG_DFL)
        _state.installed = False
        if final:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)


def finishing() -> None:
    """The CLI is reporting its outcome: from here a signal no longer raises."""
    _state.finishing = True


def set_exit_code(code: int) -> None:
    """The exit code a signal after :func:`handling` (``final=True``) exits with."""
    _state.exit_code = code


def note(signum: int) -> None:
    """Remember that a signal arrived, also when a handler other than this module's took it
    (the sweep's): CasADi's warning about the interrupt it swallowed is then dropped."""
    if _state.seen is None:
        _state.seen = signum


def seen() -> int | None:
    """The first signal any handler noted (:func:`note`) under :func:`handling`, or None."""
    return _state.seen if _state.installed else None


def outputs_complete() -> None:
    """The command's outputs are all in place: from here a signal is only recorded (:func:`late`)."""
    if _state.installed:
        _state.complete = True


def completed() -> bool:
    """:func:`outputs_complete` was called under :func:`handling`."""
    return _state.installed and _state.complete


def note_late(signum: int) -> None:
    """A signal another handler (the sweep's) took after :func:`outputs_complete`: reported
    by the CLI as late, as its own would be."""
    if _state.installed and _state.complete and _state.late is None:
        _state.late = signum


def late() -> int | None:
    """A signal that arrived after the outputs were complete, or None."""
    return _state.late if _state.installed else None


def received() -> int | None:
    """The signal number received under :func:`handling` (None if none): also one that a
    library (CasADi) swallowed."""
    return _state.received if _state.installed else None


def outcome() -> tuple[str, int]:
    """The CLI's word and exit code for the signal received (SIGINT if none was recorded,
    e.g. a KeyboardInterrupt raised by hand): ``("interrupted", 130)``, ``("terminated", 143)``."""
    s = received() or signal.SIGINT
    return WORDS[s], EXIT_CODES[s]


def raise_if_received() -> None:
    """Raise the interrupt again if one was received, e.g. before committing results."""
    s = received()
    if s is not None:
        _raise(s)


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM off inside the block; one that arrived is delivered at its end.

    Under :func:`handling` it is raised as usual; otherwise the previous handler gets it
    (``signal.raise_signal``), e.g. Python's default KeyboardInterrupt.
    """
    if not _main_thread():  # Python raises signals in the main thread only: nothing to hold
        yield
        return
    swapped = {}
    if not _state.installed:
        for s in SIGNALS:
            h = signal.getsignal(s)
            if h is not signal.SIG_IGN and h is not None:
                swapped[s] = signal.signal(s, _hold_only)
    _state.held += 1
    try:
        yield
    finally:
        _state.held -= 1
        for s, h in swapped.items():
            signal.signal(s, h)
        if not _state.held and _state.pending is not None and _state.complete and not swapped:
            s, _state.pending = _state.pending, None   # the outputs went in place: too late to stop
            if _state.received == s:
                _state.received = None
            if _state.late is None:
                _state.late = s
        if not _state.held and _state.pending is not None:
            s, _state.pending = _state.pending, None
            if swapped:
                signal.raise_signal(s)
            else:
                _raise(s)


# ------------------------------------------------------------------------------ long C++ calls
class _Abandoned(BaseException):
    """Raised in a worker thread of :func:`responsive` whose result is no longer wanted."""


_say_lock = threading.RLock()


def say(text: str, file: TextIO | None = None) -> None:
    """Print a progress line (to stderr by default), unless a signal was received: a worker
    thread still running after an interrupt prints nothing after the CLI's one line."""
    with _say_lock:
        if _state.installed and (_state.seen is not None or _state.received is not None):
            return
        if is_abandoned(threading.current_thread()):   # its command has already ended
            return
        _write_line(text, file)


def final_line(text: str, file: TextIO | None = None) -> None:
    """Print the CLI's last line (never interleaved with a worker's :func:`say`)."""
    with _say_lock:
        _write_line(text, file)


def _write_line(text: str, file: TextIO | None) -> None:
    """``text`` and its newline in one write (a line another thread cannot split)."""
    stream = sys.stderr if file is None else file
    stream.write(f"{text}\n")
    stream.flush()


#: How often the main thread wakes while it waits for a worker of :func:`responsive` (s).
WAIT_S = 0.05


def responsive(fn: Callable[..., T], *args: object, **kwargs: object) -> T:
    """``fn(*args, **kwargs)``, answering SIGINT/SIGTERM within :data:`WAIT_S` even while it
    is inside a long C++ call (CasADi releases the GIL there, but Python runs signal handlers
    only in the main thread, between bytecodes; a CasADi graph build of a long mission, or
    an IPOPT iteration of one, takes seconds).

    Under :func:`handling`, from the main thread, ``fn`` runs in a worker thread and the main
    thread waits; a signal raises here at once, and the worker is told to stop
    (:class:`_Abandoned` at its next Python bytecode).  ``fn`` must not write outputs or
    touch signals (it is the computation; the commit stays in the main thread); its
    exception, if any, is raised here.  Elsewhere ``fn`` is simply called.
    """
    if not (_state.installed and _main_thread()):
        return fn(*args, **kwargs)
    done = threading.Event()
    box: dict = {}

    def work():
        try:
            try:
                box["value"] = fn(*args, **kwargs)
            except BaseException as e:  # noqa: BLE001 - handed to the main thread
                if not isinstance(e, _Abandoned):
                    box["error"] = e
            finally:
                done.set()
        except _Abandoned:  # arrived during the hand-over: nothing left to stop, nothing to print
            pass

    worker = threading.Thread(target=work, name="cvtplan-work", daemon=True)
    worker.start()
    try:
        while not done.wait(WAIT_S):
            pass
    except BaseException:
        _abandon(worker)
        raise
    if "error" in box:
        e = box.pop("error")
        try:
            raise e
        finally:
            del e
    return box["value"]


def _abandon(worker: threading.Thread) -> None:
    _state.abandoned.append(worker)
    with contextlib.suppress(Exception):
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(worker.ident), ctypes.py_object(_Abandoned))


def is_abandoned(thread: threading.Thread) -> bool:
    """True for a worker of :func:`responsive` left behind by an interrupt."""
    return thread in _state.abandoned


def abandoned() -> bool:
    """A worker of :func:`responsive` left behind by an interrupt is still running (inside a
    C++ call): the process should end with ``os._exit`` rather than wait for it."""
    _state.abandoned[:] = [t for t in _state.abandoned if t.is_alive()]
    return bool(_state.abandoned)

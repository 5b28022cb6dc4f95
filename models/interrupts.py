"""Interrupts (SIGINT, SIGTERM) reported as such, and never cutting a commit of outputs.

The CLI (``cvtplan.ocp.cli.main``) runs every command inside :func:`handling`:

* SIGINT raises :class:`KeyboardInterrupt` and SIGTERM raises :class:`Terminated` (a
  KeyboardInterrupt, so every ``except KeyboardInterrupt`` and ``finally`` cleanup runs);
  the CLI exits 130 and 143 (128 + the signal number) with one line, and writes no file.
* The signal is remembered (:func:`received`).  CasADi swallows a KeyboardInterrupt raised
  while IPOPT iterates: the solve returns "nonipopt exception thrown" and CasADi prints a
  warning.  The remembered signal lets the CLI still call it an interrupt (and drop the
  warning), and lets :func:`raise_if_received` stop a commit of results that the interrupt
  made meaningless.
* Inside :func:`held` a signal is delivered only at the end, so that the renames that put a
  set of outputs in place (:class:`cvtplan.models.files.OutputSet`) are never cut in the middle.

Handlers are only installed from the main thread (Python's rule); elsewhere these are no-ops.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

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


_state = _State()


def _raise(signum: int):
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def _handler(signum, frame):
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


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Install the CLI's SIGINT/SIGTERM handlers for the duration (restored afterwards).

    A signal the parent process ignores (``nohup``, a background job) stays ignored.
    """
    if not _main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in SIGNALS}
    _state.received, _state.pending, _state.held = None, None, 0
    for s, h in old.items():
        if h is not signal.SIG_IGN:
            signal.signal(s, _handler)
    _state.installed = True
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        _state.installed = False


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
        if not _state.held and _state.pending is not None:
            s, _state.pending = _state.pending, None
            if swapped:
                signal.raise_signal(s)
            else:
                _raise(s)

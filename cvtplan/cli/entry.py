"""The ``cvtplan`` console script and ``python -m cvtplan``: signal handlers before any import.

pyproject's ``[project.scripts]`` names :func:`run`.  The console script imports this module
first, and this module imports only ``os``, ``sys`` and ``_signal`` (the built-in module behind
``signal``, which itself imports ``enum``: milliseconds more before the handlers): importing it installs
SIGINT and SIGTERM handlers at once, before the command line (``cvtplan.cli.main``) and the
numerical packages it pulls in (CasADi, numpy, scipy, matplotlib: a tenth of a second or
more) are imported.  A signal in that start-up phase, before any work is done or any file
is opened, exits with the documented code and one line (docs/cli.md, "Signals"): 130
``cvtplan: interrupted`` for SIGINT, 143 ``cvtplan: terminated`` for SIGTERM, no traceback.
From the moment :func:`cvtplan.cli.main.main` runs, its own handlers
(:mod:`cvtplan.runtime.interrupts`) take over with the same codes.

A signal the parent process ignores (``nohup``, a background job of a non-interactive
shell) stays ignored.  The package ``cvtplan`` (whose ``__init__`` imports only the version)
and ``cvtplan.cli`` (a docstring) are imported before this module; what runs before them is
the interpreter's own start-up, where Python's defaults apply.

Only the console entry imports this module (importing it changes the process's handlers).
"""
import _signal
import os
import sys

#: The exit code and the word of each signal in the start-up phase (as cvtplan.runtime.interrupts).
_START_UP = {_signal.SIGINT: (130, "interrupted"), _signal.SIGTERM: (143, "terminated")}


def _start_up_handler(signum, frame):  # nothing is written yet: one line, and exit
    code, word = _START_UP[signum]
    try:  # noqa: SIM105  (contextlib is one import more)
        os.write(2, f"cvtplan: {word}\n".encode())
    except OSError:
        pass
    os._exit(code)


def install() -> None:
    """SIGINT and SIGTERM exit 130/143 with one line (those the parent ignores stay ignored)."""
    for signum in _START_UP:
        try:
            if _signal.getsignal(signum) is not _signal.SIG_IGN:
                _signal.signal(signum, _start_up_handler)
        except ValueError:   # not the main thread: Python installs handlers only there
            return


install()


def run() -> int:
    """The ``cvtplan`` command: :func:`cvtplan.cli.main.run` (imported now, under the handlers above)."""
    from cvtplan.cli.main import run as main_run

    return main_run()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run())

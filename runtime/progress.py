"""Progress lines as an injected callback.

The planner, the solvers, the controllers and the studies never print: each takes a
``progress`` callable (an option field or a parameter) that receives one line of text, and
calls it only when given.  ``None`` or :func:`quiet` means no progress; the command line
injects its printer, :func:`cvtplan.runtime.interrupts.say` (stderr, silent after a signal),
and the Python interface does the same when called with ``progress=True``.
"""
from __future__ import annotations

from collections.abc import Callable

#: A progress callback: called with one line of text (no newline).
Progress = Callable[[str], None]


def quiet(_line: str) -> None:
    """The progress callback that prints nothing."""

"""A signal sent to a real ``cvtplan`` process at a chosen point of its run (issue 21: every
long command answers SIGINT and SIGTERM within a second, at any point, and leaves nothing
half-written).

:func:`interrupt_at` starts ``python -m cvtplan ARGV`` (the installed package), waits for a
progress line on stderr, waits a further delay, sends the signal and times the exit.

The tests assert what does not depend on the machine's load: the exit code, the one line,
nothing half-written, and at most one progress line between the signal and the exit (the
run stopped where it was).  How long the exit takes is measured, not asserted (the suite runs
on parallel workers of a shared machine): ``benchmarks/bench_signals.py`` reports the
latency against :data:`ANSWER_S`.
"""
from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

#: The exit code and the last stderr line of each signal.
CODE = {signal.SIGINT: 130, signal.SIGTERM: 143}
LAST_LINE = {signal.SIGINT: "cvtplan: interrupted\n", signal.SIGTERM: "cvtplan: terminated\n"}
#: How long a command may take to exit after the signal on an idle machine (the claim of
#: docs/cli.md, measured by benchmarks/bench_signals.py; a test waits 30 s before failing).
ANSWER_S = 1.0


@dataclass
class Stopped:
    rc: int
    took_s: float          # from the signal to the exit
    stdout: str
    before: str            # stderr up to the line the signal followed
    after: str             # stderr from then on


def interrupt_at(argv: list[str], cwd: Path, after: str, delay_s: float, signum: int,
                 start_timeout_s: float = 300.0) -> Stopped:
    """Run ``cvtplan ARGV`` in ``cwd``; ``delay_s`` after the first stderr line holding
    ``after``, send ``signum``; wait for the exit (30 s at most) and time it.

    stderr is read from the pipe's file descriptor with no buffer in between, so that every
    line read before the signal is in ``before`` and every later one in ``after`` (a buffered
    reader holds lines that ``select`` no longer reports, which ``communicate`` then skips)."""
    p = subprocess.Popen([sys.executable, "-m", "cvtplan", *argv], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, bufsize=0)
    fd = p.stderr.fileno()
    sel = selectors.DefaultSelector()
    sel.register(fd, selectors.EVENT_READ)
    state = {"buf": b"", "eof": False}

    def pull(timeout: float) -> bool:
        """Read what the pipe holds (waiting up to ``timeout``); True when something came."""
        if state["eof"] or not sel.select(timeout=timeout):
            return False
        chunk = os.read(fd, 65536)
        state["buf"] += chunk
        state["eof"] = not chunk
        return bool(chunk)

    def whole_lines() -> list[str]:
        *lines, state["buf"] = state["buf"].split(b"\n")
        return [line.decode(errors="replace") + "\n" for line in lines]

    seen, sent = [], None
    deadline = time.monotonic() + start_timeout_s
    try:
        while sent is None and not state["eof"] and time.monotonic() < deadline:
            pull(1.0)
            lines = whole_lines()
            seen += lines
            if any(after in line for line in lines):
                time.sleep(delay_s)
                while pull(0):             # what came during the delay came before the signal
                    pass
                seen += whole_lines()
                p.send_signal(signum)
                sent = time.monotonic()
        assert sent is not None, f"no line {after!r} from cvtplan {' '.join(argv)}: {''.join(seen)}"
        end = sent + 30.0
        while not state["eof"] and time.monotonic() < end:
            pull(min(1.0, max(0.0, end - time.monotonic())))
        try:
            p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            pytest.fail(f"{signal.Signals(signum).name} not answered in 30 s after {after!r} + {delay_s} s")
        took = time.monotonic() - sent
        while pull(0.1):                   # what the pipe still holds after the exit
            pass
        rest = state["buf"].decode(errors="replace")
        out = p.stdout.read().decode(errors="replace")
    finally:
        sel.close()
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stdout.close()
        p.stderr.close()
    return Stopped(p.returncode, took, out, "".join(seen), rest)


def assert_stopped(r: Stopped, signum: int, starts: str | None = None) -> None:
    """Exit (within the 30 s of :func:`interrupt_at`) with the signal's code and one line,
    nothing else: the common "cvtplan: interrupted" line, or one that ``starts`` so.  No
    wall-clock bound: under parallel test workers the exit may take longer than
    :data:`ANSWER_S` without any defect; that the run stopped where it was shows as at most
    one progress line after the signal."""
    err = r.before + r.after
    assert r.rc == CODE[signum], err
    if starts is None:
        assert err.endswith(LAST_LINE[signum]), err
    else:   # the line that starts so, after at most the one progress line allowed below
        assert any(line.startswith(starts) for line in r.after.splitlines()[:2]), err
    # a progress line may still come between the signal and its handler (a race, not a
    # defect); nothing else: no warning, no solver output, no second message
    *progress, _ = r.after.splitlines()
    assert all(line.startswith(("cvtplan", "  interior", "  IPOPT", "[")) for line in progress), r.after
    assert len(progress) <= 1, f"nothing printed after the signal but its line: {r.after!r}"
    assert "Traceback" not in err and "CasADi" not in err and "error" not in err, err


def point_id(after: str, delay_s: float, signum: int) -> str:
    words = after.replace(":", "").split()
    return f"{'-'.join(words[:3])}+{delay_s:g}s-{signal.Signals(signum).name}"


def files_under(folder: Path) -> list[str]:
    return sorted(x.relative_to(folder).as_posix() for x in folder.rglob("*"))

"""What keeps a sweep's output folder safe (:mod:`cvtplan.ocp.studies.sweep`): SIGINT/SIGTERM handling
(:class:`Interrupted`, exit 130/143; signals held while a line or the output set is
written) and the exclusive lock on the output folder (:class:`FolderLock`)."""
from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import os
import signal
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

from cvtplan.messages.errors import InputError
from cvtplan.runtime import interrupts

#: The lock file of the output folder while a sweep runs.
LOCK = "sweep.lock"


def utc_now() -> str:
    """The time now, UTC, ISO 8601 to the second (``...Z``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


def os_reason(e: OSError) -> str:
    """The reason of an OSError in words (its strerror)."""
    return e.strerror or str(e)


class Interrupted(KeyboardInterrupt):
    """The sweep was stopped by SIGINT (exit code 130) or SIGTERM (143); nothing was recorded
    for the cases that were running, and ``--resume`` runs them."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class StopSignals:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread, except inside
    :meth:`deferred` (a results line being written, the output set being renamed into place),
    where they are held until the block ends.  A signal that lands while IPOPT runs is caught
    by CasADi and turned into a failed solve; :func:`run_case` checks :data:`_STOP` afterwards."""

    SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s)

    def __init__(self):
        self.signum, self.depth, self.saved, self.raised = None, 0, {}, False

    def __enter__(self):
        global _STOP
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self.saved[s] = signal.signal(s, self._handler)
            _STOP = self
        return self

    def __exit__(self, *exc):
        global _STOP
        for s, h in self.saved.items():
            signal.signal(s, h)
        if _STOP is self:
            _STOP = None
        return False

    def _handler(self, signum, frame):
        interrupts.note(signum)   # CasADi's warning about it is then dropped (ocp.outputs.output)
        if self.signum is None:
            self.signum = signum
        if self.depth == 0:
            self.check()

    def check(self, again: bool = False) -> None:
        """Raise Interrupted if a signal came, once: a second signal then does not cut short
        the clean-up (killing the workers, releasing the lock), which is bounded.  ``again``
        raises it also when it was raised before and swallowed (by CasADi, inside IPOPT)."""
        if self.signum is not None and (again or not self.raised):
            if interrupts.completed():   # the output set is in place: the CLI reports it as late
                interrupts.note_late(self.signum)
                return
            self.raised = True
            raise Interrupted(self.signum)

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if self.depth == 0:
            self.check()


#: The active StopSignals of this process (None in worker processes and outside a sweep).
_STOP: StopSignals | None = None


def held_signals() -> contextlib.AbstractContextManager:
    """A context in which SIGINT and SIGTERM wait (a nullcontext when none is watched)."""
    return _STOP.deferred() if _STOP is not None else contextlib.nullcontext()


def raise_if_stopped() -> None:
    """Raise :class:`Interrupted` if a stop signal arrived while held."""
    if _STOP is not None:
        _STOP.check(again=True)


try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: the pid in the lock file decides
    fcntl = None


#: flock errors of file systems without locks (some network file systems).
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


class FolderLock:
    """An exclusive lock on OUT: the file OUT/sweep.lock, locked with ``flock`` (released by the
    kernel when its owner dies, even by SIGKILL) and holding the owner's pid, host and start
    time.  A second sweep into OUT is an InputError naming the running one; a lock file left
    by a dead sweep is taken over (``stale`` is what it held).  Removed when the sweep ends."""

    def __init__(self, out: Path):
        self.path, self.fd, self.stale, self.flock = out / LOCK, None, None, fcntl is not None

    def _fail(self, e: OSError):
        raise InputError(f"{self.path}: cannot create the lock file of the output folder "
                         f"({os_reason(e)}); --out must be a folder this user can write in") from None

    def _held_by(self) -> str:
        with contextlib.suppress(OSError):
            return self.path.read_text().strip()
        return ""

    def acquire(self) -> FolderLock:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as e:
                self._fail(e)
            if not self.flock:  # pragma: no cover
                self.fd = fd
                break
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                if not isinstance(e, BlockingIOError) and e.errno in _NO_FLOCK:  # pragma: no cover
                    self.flock = False  # a file system without locks: the pid in the file decides
                    self.fd = fd
                    break
                if not isinstance(e, BlockingIOError):
                    os.close(fd)
                    self._fail(e)
                os.close(fd)
                held = self._held_by().split()
                who = f"pid {held[0]} on {held[1]}" if len(held) >= 2 else "another process"
                raise InputError(f"{self.path.parent}: another sweep is writing there ({who}, since "
                                 f"{held[2] if len(held) >= 3 else '?'}; lock file {self.path}): wait for "
                                 "it to finish or choose another --out") from None
            try:  # the file may have been removed by its last owner meanwhile: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                break
            os.close(fd)
        old = os.read(self.fd, 4096).decode(errors="replace").strip()
        if old:
            self.stale = old
            if not self.flock:  # pragma: no cover
                pid = old.split()[0]
                if pid.isdigit() and int(pid) != os.getpid() and _pid_alive(int(pid)):
                    os.close(self.fd)
                    raise InputError(f"{self.path.parent}: another sweep is writing there (pid {pid})")
        try:
            os.ftruncate(self.fd, 0)
            os.lseek(self.fd, 0, os.SEEK_SET)
            os.write(self.fd, f"{os.getpid()} {socket.gethostname()} {utc_now()}\n".encode())
            os.fsync(self.fd)
        except OSError as e:
            self.release()
            self._fail(e)
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None

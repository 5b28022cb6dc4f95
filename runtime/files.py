"""Reading input files and writing output files, with errors the user can act on.

Used by every package (``missions`` reads mission files with it, ``ocp`` writes plans,
figures and reports with it).

Reading: :func:`read_bytes`, :func:`decode_utf8` (a UTF-8 byte-order mark is dropped) and
:func:`read_toml` (a deeply nested document, or an integer of thousands of digits, is an
InputError, not a RecursionError or ValueError).  Every input file is opened through
:func:`open_input` (or stat-checked by :func:`check_input_file` where a library opens it,
ROS bags): only a regular file, no larger than its kind's limit, is read, and the check
comes before the first byte is read, so ``/dev/zero``, a named pipe, a folder or a 2 GB
file fail at once, exit 2 (:data:`MAX_INPUT_BYTES`).

Output locations are checked before any work (:func:`check_output_file`,
:func:`check_output_dir`): a bad one is an InputError, exit 2, before anything is computed.
The check really creates (and removes) a folder there, so that a read-only file system or
a place such as ``/proc`` fails up front, even for root.

Writing is all or nothing:

* one file: :func:`atomic_output` / :func:`write_text_atomic` write a temporary file beside
  the target and ``os.replace`` it into place;
* the set of files of one command: :class:`OutputSet`.  Every file is written into a
  temporary folder beside its target; only when all are written are they renamed into place
  (a new ``--out`` folder is renamed as a whole), with SIGINT/SIGTERM held off during the
  renames and the renames undone if one fails.  After any error or interrupt the command's
  outputs are all there, complete, or none of them is (a previous file of the same name is
  then left as it was).  Only a ``kill -9`` or a power cut in the microseconds of the final
  renames can leave a mixture.

OS errors become InputError naming the file whose write failed
(``out/plan.png: cannot write (No space left on device)``).

No output may be an input (:func:`watching`, which the command line runs every command in):
every input checked or read here and every output path checked here is noted, and an output
that is the same file as an input (``st_dev``/``st_ino``: links and other spellings included)
is an InputError naming the option and both files, before anything is written.

Staging is named ``.NAME.PID@HOST.XXXXXXXX.partial`` (folders) and ``.NAME.PID@HOST.XXXXXXXX.EXT``
(single files); what a run killed with ``kill -9`` left of it beside an output is removed by
the next run that writes there (:func:`remove_stale_staging`: only that pattern, only entries
older than the run whose process is dead).
"""
from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import stat
import sys
import tempfile
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

from cvtplan.messages.errors import InputError
from cvtplan.runtime import interrupts

# ------------------------------------------------------------------------------ reading
_MIB = 1024 ** 2
#: The largest file of each kind that is read (bytes).  Each is far above what real use
#: needs and far below what would exhaust memory; a larger file is refused before reading.
#: TOML files (parameter files, sweep, check and optimize configs, a ROS 2 bag's
#: metadata.yaml, CVT efficiency tables): a real one is a few kB.
MAX_CONFIG_BYTES = 4 * _MIB
#: A mission TOML (segments, about 70 bytes each): room for 200,000 segments.
MAX_MISSION_TOML_BYTES = 16 * _MIB
#: A mission CSV: its at most 2,000,000 samples (missions.mission.MAX_SAMPLES) at up to about
#: 100 bytes a row, with room to spare.
MAX_MISSION_CSV_BYTES = 256 * _MIB
#: A robot log CSV (``mission import``): a 24-h log at 100 Hz (8.6 million rows) of time,
#: two wheel speeds and a terrain label is about 600 MB.
MAX_LOG_BYTES = 1024 * _MIB
#: A policy.json: its at most 65,536 table points (ocp.controllers.policy_limits.MAX_POINTS) and the
#: parameters are about 2 MB.
MAX_POLICY_BYTES = 16 * _MIB
#: The limits above by kind (for the documentation).
MAX_INPUT_BYTES = {"config": MAX_CONFIG_BYTES, "mission TOML": MAX_MISSION_TOML_BYTES,
                   "mission CSV": MAX_MISSION_CSV_BYTES, "log CSV": MAX_LOG_BYTES,
                   "policy": MAX_POLICY_BYTES}

_FILE_TYPES = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
               (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
               (stat.S_ISSOCK, "a socket"))


def size_text(n: int) -> str:
    """A byte count for messages: ``4 MB`` (binary megabytes), ``2.15 GB``, ``512 bytes``."""
    for unit, size in (("GB", 1024 ** 3), ("MB", _MIB), ("kB", 1024)):
        if n >= size:
            v = n / size
            return f"{v:.0f} {unit}" if v == int(v) else f"{v:.3g} {unit}"
    return f"{n} bytes"


def _file_type(mode: int) -> str:
    for test, name in _FILE_TYPES:
        if test(mode):
            return name
    return "not a regular file"


def _check_stat(p: Path, st: os.stat_result, what: str, max_bytes: int | None) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{p}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{p}: is {_file_type(st.st_mode)}, not a regular file: give the {what} as "
                         "a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        size = size_text(st.st_size)
        exact = "" if size.endswith(" bytes") else f" ({st.st_size} bytes)"
        raise InputError(f"{p}: the {what} is {size}{exact}, over the {size_text(max_bytes)} limit for a "
                         f"{what}: give a smaller file")


def _stat(p: Path, what: str) -> os.stat_result:
    try:
        return os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{p}: {what} not found") from None
    except OSError as e:
        raise InputError(f"{p}: cannot read the {what} ({e.strerror or e})") from None


def check_input_file(path: str | os.PathLike, what: str, max_bytes: int | None = MAX_CONFIG_BYTES) -> Path:
    """``path`` if it names a regular file (a symbolic link is followed) of at most
    ``max_bytes`` (None: any size), else an InputError naming it, what it is and the limit.
    Nothing is opened: for files a library opens itself (ROS bags).

    Under :func:`watching` (the command line) the file is noted as an input of the command
    (:func:`note_input`): an output of the same command that is this file is refused."""
    p = Path(path)
    st = _stat(p, what)
    _check_stat(p, st, what, max_bytes)
    note_input(p, what, st)
    return p


@contextlib.contextmanager
def open_input(path: str | os.PathLike, what: str, max_bytes: int | None = MAX_CONFIG_BYTES) -> Iterator[BinaryIO]:
    """The binary file object of ``path``, open for reading, after :func:`check_input_file`.

    Every reader of an input file opens it here: a folder, ``/dev/zero``, a named pipe (which
    would block) or a file over ``max_bytes`` is an InputError before a byte is read; the
    file is stat-checked before it is opened (opening a device can have effects) and again
    once open (it may have been swapped), and opened non-blocking.  Read at most
    ``max_bytes + 1`` bytes from it (a file may grow, or report size 0 as /proc files do):
    :func:`read_bytes` does.
    """
    p = check_input_file(path, what, max_bytes)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                     | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        raise InputError(f"{p}: {what} not found") from None
    except OSError as e:
        raise InputError(f"{p}: cannot read the {what} ({e.strerror or e})") from None
    try:
        _check_stat(p, os.fstat(fd), what, max_bytes)
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with f:
        yield f


def read_bytes(path: str | os.PathLike, what: str, max_bytes: int | None = MAX_CONFIG_BYTES) -> bytes:
    """The bytes of ``path`` (:func:`open_input`: a regular file of at most ``max_bytes``); a
    missing, unreadable, non-regular or too large file is an InputError naming it."""
    p = Path(path)
    with open_input(p, what, max_bytes) as f:
        try:
            data = f.read() if max_bytes is None else f.read(max_bytes + 1)
        except OSError as e:
            raise InputError(f"{p}: cannot read the {what} ({e.strerror or e})") from None
    if max_bytes is not None and len(data) > max_bytes:
        raise InputError(f"{p}: the {what} is over the {size_text(max_bytes)} limit for a {what} (it grew "
                         "while read, or does not report its size): give a smaller file")
    return data


def decode_utf8(data: bytes, source: str) -> str:
    """UTF-8 text (a leading byte-order mark is dropped); anything else is an InputError."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(f"{source}:{line}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset "
                         f"{e.start}); is this a binary file?") from None
    if "\x00" in text:
        line = text.count("\n", 0, text.index("\x00")) + 1
        raise InputError(f"{source}:{line}: contains a NUL byte; is this a binary file?")
    return text


_LONG_DIGITS = re.compile(r"[0-9_]{4000,}")
_FLOAT_MAX = sys.float_info.max
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_loads(text: str, source: str) -> dict:
    """``tomllib.loads(text)``, every failure an InputError naming ``source``: syntax errors
    keep tomllib's line and column; a document nested too deeply for the parser (a
    RecursionError) and an integer of thousands of digits (Python refuses to convert more
    than 4300: a ValueError) are refused the same way."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{source}: not valid TOML: {e}") from None
    except RecursionError:
        raise InputError(f"{source}: not valid TOML: nested too deeply (arrays or tables "
                         "inside one another, hundreds of levels)") from None
    except ValueError:  # int() of more than sys.get_int_max_str_digits() digits
        m = _LONG_DIGITS.search(text)
        at = f":{text.count(chr(10), 0, m.start()) + 1}" if m else ""
        raise InputError(f"{source}{at}: an integer of thousands of digits: not a value any key takes "
                         "(Python reads at most 4300)") from None
    return doc


def _key_text(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _check_toml_integers(doc: dict, source: str) -> dict:
    """``doc``, or an InputError naming the first integer too large for a float (a
    400-digit ``mass_kg`` would be an OverflowError wherever it is used as a number)."""
    stack: list[tuple[str, object]] = [("", doc)]
    while stack:
        key, value = stack.pop()
        if isinstance(value, dict):
            stack.extend((f"{key}.{_key_text(k)}" if key else _key_text(k), v) for k, v in reversed(value.items()))
        elif isinstance(value, list):  # numbered from 1, as [[requirement]] and [[mission]] are
            stack.extend((f"{key}[{n}]", v) for n, v in reversed(list(enumerate(value, start=1))))
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > _FLOAT_MAX:
            digits = str(abs(value))
            raise InputError(f"{source}: {key} = {'-' if value < 0 else ''}{digits[:12]}... ({len(digits)} "
                             "digits): too large for any key (a number is at most about 1.8e308)")
    return doc


def parse_toml(text: str, source: str) -> dict:
    """A TOML configuration (parameter file, sweep, check or optimize config) as a dict
    (:func:`toml_loads`); an integer too large for a float is refused, naming its key."""
    return _check_toml_integers(toml_loads(text, source), source)


def read_toml(path: str | os.PathLike, what: str, max_bytes: int | None = MAX_CONFIG_BYTES) -> dict:
    """A TOML file as a dict (a UTF-8 byte-order mark is accepted); a missing, unreadable,
    non-regular, too large (``max_bytes``), binary or malformed file is an InputError naming it."""
    p = Path(path)
    return parse_toml(decode_utf8(read_bytes(p, what, max_bytes), str(p)), str(p))


# ------------------------------------------------------------------------------ inputs against outputs
class _Watch:
    """The inputs and outputs of the command that runs (:func:`watching`)."""

    active = False
    started: float | None = None                       # time.time() at the command's start
    inputs: dict = {}      # (st_dev, st_ino) -> (path as given, what it is)
    outputs: dict = {}     # _key(path) -> (path, option): output files checked, not yet in place
    folders: dict = {}     # _key(path) -> (path, option): output folders


_watch = _Watch()
_watch_lock = threading.RLock()


@contextlib.contextmanager
def watching() -> Iterator[None]:
    """Watch one command's inputs and outputs (the command line runs every command inside).

    Every input file checked or read (:func:`check_input_file`, so :func:`open_input`,
    :func:`read_bytes`, :func:`read_toml`) and every output path checked
    (:func:`check_output_file`, :func:`check_output_dir`, :class:`OutputSet`) is noted, and
    an output that is one of the inputs (the same file: ``os.stat``'s ``st_dev``/``st_ino``,
    so also through a symbolic or hard link, or a file of an output folder) is an InputError
    naming both, whichever of the two is noted first; every writer checks again just before
    a file goes in place (:func:`check_not_input`).  Outside this block (the library) nothing
    is noted.  The time the block starts is the run's start for :func:`remove_stale_staging`.
    """
    with _watch_lock:
        saved = (_watch.active, _watch.started, _watch.inputs, _watch.outputs, _watch.folders)
        _watch.active, _watch.started = True, time.time()
        _watch.inputs, _watch.outputs, _watch.folders = {}, {}, {}
    try:
        yield
    finally:
        with _watch_lock:
            _watch.active, _watch.started, _watch.inputs, _watch.outputs, _watch.folders = saved


def run_started() -> float | None:
    """When the command watched by :func:`watching` started (``time.time()``), or None."""
    return _watch.started if _watch.active else None


def _same_input(target: Path) -> tuple[str, str] | None:
    """The (path, what) of the input that ``target`` is (the same file), or None."""
    try:
        st = os.stat(target)
    except (OSError, ValueError):
        return None
    return _watch.inputs.get((st.st_dev, st.st_ino))


def _clash(target: Path, option: str, source: str, what: str) -> InputError:
    link = "" if _key(target) == _key(Path(source)) else " (the same file, through a link or another name)"
    where = f"{option} {target}"
    for folder, folder_option in _watch.folders.values():   # a file of an output folder
        rel = _inside(target, folder)
        if folder_option == option and rel is not None:
            where = f"{option} {folder}: its {rel.as_posix()}"
            break
    return InputError(f"{where} would overwrite the input {what} {source}{link}; an output may not replace an "
                      "input of the same command: give another output path")


def note_input(path: str | os.PathLike, what: str, st: os.stat_result | None = None) -> None:
    """Note ``path`` (a regular file) as an input of the command under :func:`watching`; an
    output already checked that is this file is an InputError naming both."""
    if not _watch.active:
        return
    if st is None:
        try:
            st = os.stat(path)
        except (OSError, ValueError):
            return
    if not stat.S_ISREG(st.st_mode):
        return
    with _watch_lock:
        _watch.inputs.setdefault((st.st_dev, st.st_ino), (os.fspath(path), what))
        for target, option in list(_watch.outputs.values()):
            hit = _same_input(target)
            if hit is not None:
                raise _clash(target, option, *hit)


def note_output(path: str | os.PathLike, option: str, folder: bool = False) -> None:
    """Note ``path`` as an output file (or folder) of the command under :func:`watching`, given
    by ``option``; one that is an input already noted is an InputError naming both."""
    if not _watch.active:
        return
    p = Path(path)
    with _watch_lock:
        if folder:
            _watch.folders.setdefault(_key(p), (p, option))
            return
        _watch.outputs.setdefault(_key(p), (p, option))
    check_not_input(p, option)


def _option_of(target: Path) -> str:
    hit = _watch.outputs.get(_key(target))
    if hit is not None:
        return hit[1]
    for folder, option in _watch.folders.values():
        if _inside(target, folder) is not None:
            return option
    return "output"


def check_not_input(target: str | os.PathLike, option: str | None = None) -> None:
    """An InputError if the file ``target`` (about to be written) is an input of the command
    under :func:`watching`; ``option`` names it (default: the option it was checked under)."""
    if not _watch.active:
        return
    t = Path(target)
    with _watch_lock:
        hit = _same_input(t)
        if hit is not None:
            raise _clash(t, option or _option_of(t), *hit)


def output_in_place(target: str | os.PathLike) -> None:
    """``target`` is written: from now on it is the command's own file, not an output to guard."""
    if _watch.active:
        with _watch_lock:
            _watch.outputs.pop(_key(Path(target)), None)


# ------------------------------------------------------------------------------ stale staging
#: A staging folder or temporary file whose owner cannot be asked (another host, or a name of
#: cvtplan 0.1's pattern, without the pid) is removed when its modification time is more
#: than this before the run's start: a live run's staging lives for the seconds of its writing.
STALE_UNOWNED_S = 3600.0
_RANDOM = "[a-z0-9_]{8}"   # tempfile's random part


def host_tag() -> str:
    """This host's name as it appears in staging names (letters, digits and '-', at most 24)."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:24] or "host"


def staging_prefix(name: str) -> str:
    """The start of a staging name of this process for the output ``name``: ``.NAME.PID@HOST.``
    (``tempfile`` adds 8 random characters and the suffix; :func:`remove_stale_staging` reads it)."""
    return f".{name}.{os.getpid()}@{host_tag()}."


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True   # another user's process (or an odd pid): kept
    return True


def _stale(entry: os.DirEntry, name: str, is_dir: bool, before: float) -> bool:
    """``entry`` is a staging folder (``is_dir``) or temporary file of cvtplan for ``name``
    that no live run owns and that was last modified before ``before``."""
    n = re.escape(name)
    end = r"\.partial" if is_dir else r"\.(?!partial$)[A-Za-z0-9]{1,8}"   # a file: .tmp or a figure's suffix
    owned = re.fullmatch(rf"\.{n}\.(\d{{1,10}})@([A-Za-z0-9-]{{1,24}})\.{_RANDOM}{end}", entry.name)
    legacy = is_dir and re.fullmatch(rf"\.{n}\.{_RANDOM}\.partial", entry.name) is not None
    if owned is None and not legacy:
        return False
    try:
        st = entry.stat(follow_symlinks=False)
    except OSError:
        return False
    if st.st_mtime >= before:
        return False
    if owned is not None and owned.group(2) == host_tag():
        return not _pid_alive(int(owned.group(1)))
    return st.st_mtime < before - STALE_UNOWNED_S


def remove_stale_staging(folder: str | os.PathLike, name: str, before: float | None = None) -> list[Path]:
    """Remove, in ``folder``, what runs killed with ``kill -9`` (or a power cut) left of their
    staging for the output ``name``: the folders ``.NAME.PID@HOST.XXXXXXXX.partial``
    (:class:`OutputSet`) and the files ``.NAME.PID@HOST.XXXXXXXX.EXT`` (:func:`atomic_output`)
    whose process PID is no longer alive on this host, last modified before ``before``
    (default: the run's start, :func:`run_started`).  One of another host, or a folder of the
    older pattern ``.NAME.XXXXXXXX.partial`` (no pid), is removed only when its modification
    time is :data:`STALE_UNOWNED_S` before that.  Nothing else is touched (a symbolic link is
    never followed) and errors are ignored.  Returns what was removed."""
    if before is None:
        before = run_started() or time.time()
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(f".{name}."):
            continue
        try:
            if entry.is_symlink():
                continue
            is_dir = entry.is_dir(follow_symlinks=False)
        except OSError:
            continue
        if not _stale(entry, name, is_dir, before):
            continue
        if is_dir:
            shutil.rmtree(entry.path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
        if not os.path.lexists(entry.path):
            removed.append(Path(entry.path))
    return removed


# ------------------------------------------------------------------------------ checking
def _not_a_folder(path: Path) -> Path | None:
    """The first of ``path`` and its ancestors that exists and is not a folder, or None."""
    for a in (path, *path.parents):
        if os.path.lexists(a):
            return None if a.is_dir() else a
    return None


def _not_folder_text(path: Path) -> str:
    return f"{path} is a file, not a folder" if path.is_file() else f"{path} is not a folder"


def _read_only(folder: Path) -> bool:
    """``folder`` is on a file system mounted read-only (``statvfs``'s ST_RDONLY flag)."""
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):
        return False


def _check_creatable_in(folder: Path, option: str, text: str) -> None:
    """``folder`` can be made (or exists) and files can be created in it, else InputError.

    The nearest existing ancestor is tried for real (a folder made there and removed):
    permission bits say nothing of a read-only file system or of ``/proc``.
    """
    for a in (folder, *folder.parents):
        if os.path.lexists(a):
            if not a.is_dir():
                raise InputError(f"{option} {text}: {_not_folder_text(a)}")
            where = Path.cwd() if str(a) == os.curdir else a
            if not os.access(a, os.W_OK | os.X_OK):   # access(2) fails with EROFS there too
                why = "read-only file system" if _read_only(a) else "permission denied"
                raise InputError(f"{option} {text}: cannot create files in {where} ({why})")
            try:
                probe = tempfile.mkdtemp(prefix=".cvtplan-probe-", dir=a)
            except OSError as e:
                raise InputError(f"{option} {text}: cannot create files in {where} ({e.strerror or e})") from None
            os.rmdir(probe)
            return


def _given(path, option: str, kind: str) -> str:
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{option} {text!r}: empty; give a {kind} name")
    if "\x00" in text:
        raise InputError(f"{option} {text!r}: contains a NUL character")
    return text


def check_output_file(path: str | os.PathLike | None, option: str) -> Path | None:
    """Check an output file path before any work, so that a bad one fails first.

    The path must not be a folder (nor end in a separator) or anything but a regular file,
    and its folder must exist or be creatable, with permission to write.  ``option``
    (e.g. ``"--json"``) starts the message: ``--json out/: is a folder, not a file``.
    ``None`` (the option not given) gives None.
    """
    if path is None:
        return None
    text = _given(path, option, "file")
    p = Path(text)
    if p.is_dir() or text.endswith(("/", os.sep)):
        raise InputError(f"{option} {text}: is a folder, not a file")
    if os.path.lexists(p) and not p.is_file():
        raise InputError(f"{option} {text}: exists and is not a regular file")
    _check_creatable_in(p.parent, option, text)
    note_output(p, option)
    return p


def check_output_dir(path: str | os.PathLike | None, option: str) -> Path | None:
    """Check an output folder path before any work: an existing folder one may write in, or
    one that can be created (``--out afile: is a file, not a folder``).  None gives None."""
    if path is None:
        return None
    text = _given(path, option, "folder")
    p = Path(text)
    if os.path.lexists(p) and not p.is_dir():
        raise InputError(f"{option} {text}: is a file, not a folder" if p.is_file()
                         else f"{option} {text}: is not a folder")
    _check_creatable_in(p, option, text)
    note_output(p, option, folder=True)
    return p


# ------------------------------------------------------------------------------ one file
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _cannot_write(path, e: OSError) -> InputError:
    return InputError(f"{path}: cannot write ({e.strerror or e})")


def _make_dirs(folder: Path, created: list) -> None:
    """Make ``folder`` and its missing parents, appending each one made to ``created``."""
    missing = []
    for a in (folder, *folder.parents):
        if os.path.lexists(a):
            break
        missing.append(a)
    for a in reversed(missing):
        try:
            os.mkdir(a)
        except FileExistsError:
            continue
        created.append(a)


def _remove_dirs(created: list) -> None:
    """Remove the folders of :func:`_make_dirs` again (those still empty), deepest first."""
    for a in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(a)
    created.clear()


def _folder_error(target: Path, folder: Path, e: OSError) -> InputError:
    blocker = _not_a_folder(folder)
    if blocker is not None:  # mkdir says only "File exists" / "Not a directory"
        return InputError(f"{target}: {_not_folder_text(blocker)}")
    return _cannot_write(target, e)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On any error or interrupt the temporary file, and any folder made for it, is removed, so
    no half-written file exists under the target name; OS errors become InputError naming
    the file.  The file gets the permissions ``open()`` would give (mkstemp makes 0600).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a file")
    created, tmp = [], None
    try:
        _make_dirs(p.parent, created)
        remove_stale_staging(p.parent, p.name)
        fd, tmp = tempfile.mkstemp(prefix=staging_prefix(p.name), suffix=suffix, dir=p.parent)
        os.close(fd)
        yield tmp
        interrupts.raise_if_received()
        check_not_input(p)
        with interrupts.held():   # once replaced, the output is in place: a signal is late
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, p)
            output_in_place(p)
            interrupts.outputs_complete()
    except BaseException as e:
        with interrupts.held():
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
            _remove_dirs(created)
        if isinstance(e, OSError):
            raise (_folder_error(p, p.parent, e) if tmp is None else _cannot_write(p, e)) from None
        raise


def _encoded(path, text: str) -> bytes:
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError as e:
        raise InputError(f"{path}: cannot write {text[e.start:e.end]!r}: not encodable as UTF-8") from None


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically; parents are created."""
    p = Path(path)
    data = _encoded(p, text)
    with atomic_output(p) as tmp, open(tmp, "wb") as f:
        f.write(data)


# ------------------------------------------------------------------------------ a set of files
def _key(path: Path) -> str:
    return os.path.normcase(os.path.abspath(path))


def _inside(path: Path, folder: Path) -> Path | None:
    """``path`` relative to ``folder`` if it lies inside it, else None."""
    rel = os.path.relpath(os.path.abspath(path), os.path.abspath(folder))
    if rel == os.curdir or rel == os.pardir or rel.startswith(os.pardir + os.sep):
        return None
    return Path(rel)


class OutputSet:
    """The output files of one command, checked before any work and written all or nothing.

    ::

        outputs = OutputSet()
        out = outputs.folder(args.out, "--out", ("plan.json", "plan.png"))  # checked now
        json_path = outputs.file(args.json, "--json")                       # checked now
        ...                                   # the work; nothing is written yet
        with outputs.writing() as w:          # staged beside the targets ...
            w.text(out / "plan.json", text)
            with w.path(out / "plan.png") as tmp:
                fig.savefig(tmp)
        print(table)                          # ... and in place here, all of them

    ``folder``/``file`` return the checked Path (None when the option was not given, so
    ``None`` targets are simply not written).  A target is a registered file or any path
    inside a registered folder; two options naming the same file are refused.
    """

    def __init__(self):
        self._folders: list[tuple[Path, str]] = []
        self._files: list[tuple[Path, str]] = []
        self._seen: dict[str, str] = {}
        #: the run's start: staging older than this whose process is dead is removed
        self.started = run_started() or time.time()

    def _claim(self, path: Path, option: str) -> None:
        k = _key(path)
        if k in self._seen:
            raise InputError(f"{option} {path}: the same file as {self._seen[k]}; give another name")
        self._seen[k] = option

    def folder(self, path: str | os.PathLike | None, option: str, names: Iterable[str] = (), check: Callable[[str | os.PathLike | None, str], Path | None] = check_output_dir) -> Path | None:
        """Register an output folder (``--out DIR``); the files it will hold, ``names``,
        are checked too (none may be a folder)."""
        p = check(path, option)
        if p is None:
            return None
        for name in names:
            check_output_file(p / name, option)
        self._claim(p, option)
        for name in names:
            self._claim(p / name, option)
        self._folders.append((p, option))
        return p

    def file(self, path: str | os.PathLike | None, option: str, check: Callable[[str | os.PathLike | None, str], Path | None] = check_output_file) -> Path | None:
        """Register an output file (``--json F``); ``check`` (default :func:`check_output_file`)
        may be a stricter check, e.g. ``cvtplan.ocp.outputs.output.check_figure_path``."""
        p = check(path, option)
        if p is None:
            return None
        self._claim(p, option)
        self._files.append((p, option))
        return p

    @contextlib.contextmanager
    def writing(self) -> Iterator[_Staging]:
        """Stage the outputs written in the block; put them all in place at its end.

        On an error or an interrupt in the block nothing is put in place and every staged
        file is removed; a signal received earlier but swallowed by a library (see
        :mod:`cvtplan.runtime.interrupts`) also stops the commit.
        """
        stage = _Staging(self)
        try:
            yield stage
            interrupts.raise_if_received()
            stage.check_inputs()   # no output may replace an input (read since the check)
            with interrupts.held():
                stage.commit()
                if stage._groups:   # something was written: a signal from here on is late
                    interrupts.outputs_complete()
        except BaseException:
            with interrupts.held():
                stage.discard()
            raise


class _Group:
    """The staged files of one folder: a new ``--out`` folder (renamed as a whole) or files
    moved one by one into an existing folder."""

    def __init__(self, folder: Path, whole: bool, stage: Path):
        self.folder, self.whole, self.stage = folder, whole, stage
        self.files: list[tuple[Path, Path]] = []   # (target as given, path relative to folder)

    def staged(self, rel: Path) -> Path:
        return self.stage / rel if self.whole else self.stage / "new" / rel


class _Staging:
    """What :meth:`OutputSet.writing` yields: writers of staged files."""

    def __init__(self, outputs: OutputSet):
        self._outputs = outputs
        self._groups: dict[str, _Group] = {}
        self._created: list[Path] = []      # folders made on the way, removed on failure
        self._targets: set[str] = set()
        self.committed = False

    # -- where a target is staged
    def _make_dirs(self, folder: Path, target: Path) -> None:
        try:
            _make_dirs(folder, self._created)
        except OSError as e:
            raise _folder_error(target, folder, e) from None

    def _group(self, target: Path) -> tuple[_Group, Path]:
        for folder, _ in self._outputs._folders:
            rel = _inside(target, folder)
            if rel is not None:
                return self._open_group(folder, True, target), rel
        if any(_key(f) == _key(target) for f, _ in self._outputs._files):
            return self._open_group(target.parent, False, target), Path(target.name)
        raise ValueError(f"{target} is not one of the outputs registered in this OutputSet")

    def _open_group(self, folder: Path, may_be_whole: bool, target: Path) -> _Group:
        k = _key(folder)
        if k in self._groups:
            return self._groups[k]
        whole = may_be_whole and not os.path.lexists(folder)
        where = folder.parent if whole else folder
        name = folder.name or "out"
        # what killed runs left beside this output (both places a stage of it is made)
        for place in dict.fromkeys((folder.parent, folder)):
            remove_stale_staging(place, name, self._outputs.started)
        # a folder made here is registered (for discard) before a signal may land: a signal
        # between mkdir and the registration would leave it behind
        with interrupts.held():
            self._make_dirs(where, target)
            try:
                stage = Path(tempfile.mkdtemp(prefix=staging_prefix(name), suffix=".partial", dir=where))
            except OSError as e:
                raise _cannot_write(target, e) from None
            g = self._groups[k] = _Group(folder, whole, stage)
        if not whole:
            try:
                os.mkdir(stage / "new")
            except OSError as e:
                shutil.rmtree(stage, ignore_errors=True)
                raise _cannot_write(target, e) from None
        return g

    # -- writers
    @contextlib.contextmanager
    def path(self, target) -> Path:
        """A staged path for ``target`` (same file name, so same extension) to write to;
        an OSError inside becomes an InputError naming ``target``."""
        target = Path(target)
        k = _key(target)
        if k in self._targets:
            raise ValueError(f"{target} written twice")
        group, rel = self._group(target)
        staged = group.staged(rel)
        try:
            if rel.parent != Path("."):
                staged.parent.mkdir(parents=True, exist_ok=True)
            yield staged
        except OSError as e:
            raise _cannot_write(target, e) from None
        self._targets.add(k)
        group.files.append((target, rel))

    def bytes(self, target, data: bytes) -> None:
        with self.path(target) as tmp, open(tmp, "wb") as f:
            f.write(data)

    def text(self, target, text: str) -> None:
        """``text`` as UTF-8 (``\\n`` line ends)."""
        self.bytes(target, _encoded(target, text))

    # -- the end
    def check_inputs(self) -> None:
        """An InputError if a staged output would replace an input of the command (:func:`watching`)."""
        for g in self._groups.values():
            if g.whole:   # a new folder: it holds no file yet
                continue
            for target, _ in g.files:
                check_not_input(target)

    def commit(self) -> None:
        undo: list[tuple[Path, Path]] = []
        made: list[Path] = []
        target = None
        try:
            for g in self._groups.values():
                if g.whole:
                    target = g.folder
                    os.chmod(g.stage, 0o777 & ~_umask())
                    os.rename(g.stage, g.folder)
                    undo.append((g.folder, g.stage))
                    continue
                for target, rel in g.files:  # noqa: B007  (named in the error below)
                    dst = g.folder / rel
                    for a in reversed([p for p in dst.parents if _inside(p, g.folder) is not None]):
                        if not os.path.lexists(a):
                            os.mkdir(a)
                            made.append(a)
                    if os.path.lexists(dst):
                        old = g.stage / "old" / rel
                        if not old.parent.is_dir():
                            old.parent.mkdir(parents=True)
                        os.rename(dst, old)
                        undo.append((old, dst))
                    os.rename(g.staged(rel), dst)
                    undo.append((dst, g.staged(rel)))
        except OSError as e:
            for a, b in reversed(undo):
                with contextlib.suppress(OSError):
                    os.rename(a, b)
            for a in reversed(made):
                with contextlib.suppress(OSError):
                    os.rmdir(a)
            raise _cannot_write(target, e) from None
        self.committed = True
        for g in self._groups.values():
            for target, _ in g.files:
                output_in_place(target)
            if not g.whole:
                shutil.rmtree(g.stage, ignore_errors=True)

    def discard(self) -> None:
        if self.committed:
            return
        for g in self._groups.values():
            shutil.rmtree(g.stage, ignore_errors=True)
        _remove_dirs(self._created)

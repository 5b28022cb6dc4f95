"""Reading input files and writing output files, with errors the user can act on.

Output is written atomically: a temporary file in the target's folder, then ``os.replace``,
so after an error (or an interrupt) no half-written file exists under the target name.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from models.errors import InputError


def read_bytes(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of ``path``; a missing or unreadable file is an InputError naming it."""
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a folder, not a {what}") from None
    except OSError as e:
        raise InputError(f"{p}: cannot read the {what} ({e.strerror or e})") from None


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


def _not_a_folder(path: Path) -> Path | None:
    """The first of ``path`` and its ancestors that exists and is not a folder, or None."""
    for a in (path, *path.parents):
        if os.path.lexists(a):
            return None if a.is_dir() else a
    return None


def _not_folder_text(path: Path) -> str:
    return f"{path} is a file, not a folder" if path.is_file() else f"{path} is not a folder"


def _check_creatable_in(folder: Path, option: str, text: str) -> None:
    """``folder`` can be made (or exists) and files can be created in it, else InputError."""
    for a in (folder, *folder.parents):
        if os.path.lexists(a):
            if not a.is_dir():
                raise InputError(f"{option} {text}: {_not_folder_text(a)}")
            if not os.access(a, os.W_OK | os.X_OK):
                raise InputError(f"{option} {text}: cannot create files in {a} (permission denied)")
            return


def _given(path, option: str, kind: str) -> str:
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{option} {text!r}: empty; give a {kind} name")
    if "\x00" in text:
        raise InputError(f"{option} {text!r}: contains a NUL character")
    return text


def check_output_file(path, option: str) -> Path | None:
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
    return p


def check_output_dir(path, option: str) -> Path | None:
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
    return p


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = ".tmp"):
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On any error the temporary file is removed, so no half-written file exists under the
    target name; OS errors become InputError naming the file.  The file gets the
    permissions ``open()`` would give (mkstemp makes 0600).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a file")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
        os.close(fd)
    except OSError as e:
        blocker = _not_a_folder(p.parent)
        if blocker is not None:  # mkdir says only "File exists" / "Not a directory"
            raise InputError(f"{p}: {_not_folder_text(blocker)}") from None
        raise InputError(f"{p}: cannot write here ({e.strerror or e})") from None
    try:
        yield tmp
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, p)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise InputError(f"{p}: cannot write ({e.strerror or e})") from None
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically; parents are created."""
    p = Path(path)
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as e:
        raise InputError(f"{p}: cannot write {text[e.start:e.end]!r}: not encodable as UTF-8") from None
    with atomic_output(p) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)

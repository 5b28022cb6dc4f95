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
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
        os.close(fd)
    except OSError as e:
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

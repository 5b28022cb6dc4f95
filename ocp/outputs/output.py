"""Output helpers of the ``ocp`` commands: JSON encoding, figures, and the checks and
all-or-nothing writes of :mod:`cvtplan.runtime.files`.

Every command checks its output paths first, so that a bad one is an InputError before any
computation and before any other output is written:

* :func:`check_output_file` for a file (``--json F``),
* :func:`check_output_dir` for a folder (``--out DIR``),
* :func:`check_figure_path` for a figure file, whose extension matplotlib must know.

A command with several outputs registers them in an :class:`OutputSet` (the checks above
run then) and writes them in ``with outputs.writing() as w:`` with :func:`write_json` /
:func:`write_figure` / ``w.text``: all are in place at the end of the block, or none is.
"""
from __future__ import annotations

import contextlib
import json
import math
import shutil
import sys
import threading
from pathlib import Path

from cvtplan.messages.errors import InputError
from cvtplan.runtime.files import (  # noqa: F401  (re-exported for the commands)
    OutputSet,
    atomic_output,
    check_output_dir,
    check_output_file,
    write_text_atomic,
)


def figure_formats() -> tuple[str, ...]:
    """File extensions (no dot, lower case) matplotlib can save a figure as, here.

    ``pgf`` needs a TeX installation to measure text, so it is offered only when its TeX
    program is found.
    """
    import matplotlib
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = sorted(FigureCanvasBase.get_supported_filetypes())
    if "pgf" in kinds and shutil.which(str(matplotlib.rcParams["pgf.texsystem"])) is None:
        kinds.remove("pgf")
    return tuple(kinds)


def check_figure_path(path, option) -> Path | None:
    """:func:`check_output_file`, and the extension must be a figure format matplotlib saves
    (``--plot x.txt: .txt is not a figure format; give one of .eps, .jpg, ...``)."""
    p = check_output_file(path, option)
    if p is None:
        return None
    kinds = figure_formats()
    ext = p.suffix[1:].lower()
    if ext not in kinds:
        what = "no file extension" if not ext else f"{p.suffix} is not a figure format"
        raise InputError(f"{option} {path}: {what}; give one of {', '.join('.' + k for k in kinds)}")
    return p


def clean(obj):
    """JSON-safe copy: numpy to Python, NaN to null; +-inf kept as the strings TOML uses."""
    import numpy as np  # here, not at module level: the CLI imports this module before any work

    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [clean(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        if math.isnan(f):
            return None
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    return obj


def to_json_text(obj) -> str:
    return json.dumps(clean(obj), indent=2, allow_nan=False) + "\n"


def write_json_atomic(path, obj) -> None:
    write_text_atomic(path, to_json_text(obj))


def save_figure_atomic(fig, path) -> None:
    path = Path(path)
    with atomic_output(path, suffix=path.suffix) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")


def write_json(w, path, obj) -> None:
    """``obj`` as JSON (:func:`to_json_text`) to ``path``, staged in ``w`` (``OutputSet.writing()``)."""
    w.text(path, to_json_text(obj))


def write_figure(w, fig, path) -> None:
    """Save the matplotlib figure ``fig`` to ``path``, staged in ``w``; a pyplot figure is
    closed afterwards."""
    with w.path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    _close(fig)


def write_schedule_outputs(outputs, out_dir, stem: str, data: dict, res, json_path) -> None:
    """The output set of a schedule-producing command, all in place at the end or none:
    ``OUT/STEM.json``, ``OUT/schedule.csv`` and ``OUT/STEM.png`` when ``out_dir`` is given
    (``res.to_csv()``, ``res.plot()``), and ``data`` to ``json_path`` when given."""
    with outputs.writing() as w:
        if out_dir is not None:
            write_json(w, out_dir / f"{stem}.json", data)
            w.text(out_dir / "schedule.csv", res.to_csv())
            write_figure(w, res.plot(), out_dir / f"{stem}.png")
        if json_path is not None:
            write_json(w, json_path, data)


def _close(fig) -> None:
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)


class _DropInterruptWarnings:
    """A text stream that passes everything on, except, once an interrupt was received (by
    the CLI's handler or another one, the sweep's: ``interrupts.seen``), CasADi's lines about it (``CasADi - <date> WARNING("KeyboardInterruptException") ...``),
    which CasADi writes to Python's sys.stderr in pieces, and anything a worker thread of
    ``interrupts.responsive`` writes once it was abandoned (CasADi printing the traceback of
    the exception that stops it inside a solver callback)."""

    _PREFIX = "CasADi - "

    def __init__(self, stream):
        self._stream, self._pending = stream, ""
        # CasADi writes from a worker thread of interrupts.responsive while the main thread
        # prints the CLI's last line: one writer at a time, or a pending piece goes out twice
        self._lock = threading.Lock()

    def write(self, s):
        from cvtplan.runtime import interrupts
        if interrupts.is_abandoned(threading.current_thread()):
            return len(s)   # a worker left running after an interrupt: its command has ended
        with self._lock:
            if not self._pending and interrupts.received() is None and interrupts.seen() is None:
                return self._stream.write(s)
            self._pending += s
            *lines, self._pending = self._pending.split("\n")
            for line in lines:
                if not line.startswith(self._PREFIX):
                    self._stream.write(line + "\n")
            if self._pending and not (self._pending.startswith(self._PREFIX)
                                      or self._PREFIX.startswith(self._pending)):
                self._stream.write(self._pending)
                self._pending = ""
            return len(s)

    def flush(self):
        self._stream.flush()

    def close_filter(self):
        with self._lock:
            if self._pending and not self._pending.startswith(self._PREFIX):
                self._stream.write(self._pending)
            self._pending = ""

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def interrupt_warnings_dropped():
    """sys.stderr and sys.stdout without CasADi's warning about an interrupt it caught (the
    CLI prints its own one line)."""
    saved = sys.stdout, sys.stderr
    out, err = _DropInterruptWarnings(sys.stdout), _DropInterruptWarnings(sys.stderr)
    sys.stdout, sys.stderr = out, err
    try:
        yield
    finally:
        if sys.stdout is out:
            sys.stdout = saved[0]
        if sys.stderr is err:
            sys.stderr = saved[1]
        out.close_filter()
        err.close_filter()


class Document(dict):
    """A command's JSON document as a dict (``cvtplan.check(...)["all_pass"]``), with
    :meth:`to_json`: the text the command's ``--json`` writes (:func:`to_json_text`)."""

    def to_dict(self) -> dict:
        return dict(self)

    def to_json(self) -> str:
        return to_json_text(self)

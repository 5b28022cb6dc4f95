"""Output helpers: output paths checked before any work, JSON encoding, and the atomic
writes of :mod:`missions._files`.

Every command checks its output paths first, so that a bad one is an InputError before any
computation and before any other output is written:

* :func:`check_output_file` for a file (``--json F``),
* :func:`check_output_dir` for a folder (``--out DIR``),
* :func:`check_figure_path` for a figure file, whose extension matplotlib must know.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np

from missions import _files
from missions._files import atomic_output, write_text_atomic  # noqa: F401  (re-exported)
from models.errors import InputError


def check_output_file(path, option) -> Path | None:
    """``path`` as a Path if a file can be written there, else an InputError.

    Not a folder (``--json out/: is a folder, not a file``), not a special file, and its
    folder exists or can be created (``--json afile/x.json: afile is a file, not a
    folder``), with write permission.  ``None`` (option not given) returns None.
    """
    return _files.check_output_file(path, option)


def check_output_dir(path, option) -> Path | None:
    """``path`` as a Path if it is a folder one can write in, or one that can be created;
    else an InputError (``--out afile: is a file, not a folder``).  None returns None."""
    return _files.check_output_dir(path, option)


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


def _clean(obj):
    """JSON-safe copy: numpy to Python, NaN to null; +-inf kept as the strings TOML uses."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_clean(v) for v in obj.tolist()]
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
    return json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n"


def write_json_atomic(path, obj) -> None:
    write_text_atomic(path, to_json_text(obj))


def save_figure_atomic(fig, path) -> None:
    path = Path(path)
    with atomic_output(path, suffix=path.suffix) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")

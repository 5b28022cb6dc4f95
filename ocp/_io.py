"""Output helpers: JSON encoding, and the atomic writes of :mod:`missions._files`."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from missions._files import atomic_output, write_text_atomic  # noqa: F401  (re-exported)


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

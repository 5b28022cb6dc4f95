"""Reading ``calibration.json`` (the document ``cvtplan calibrate`` writes beside
``calibrated.toml``; docs/outputs.md): checked whole before any work that uses it (``validate``,
and ``plan``/``optimize`` with a calibrated parameter file), every refusal an InputError naming
the file and the place in it.

What is checked: valid JSON (line and column of a truncated or broken file; NaN, which JSON
does not have and calibrate never writes, refused, and so is an infinite number outside the
``parameters`` echo, where it means "no limit"); every number a float
(an integer beyond the float range refused, not overflowed); ``parameters`` a parameter table;
``prediction_interval`` (and ``prediction_model`` when present) one entry per terrain of the
documented shape; ``covariance`` (optional: older calibrations have none) with distinct known
numeric keys and a square, symmetric, positive semi-definite matrix of numbers or null (null:
the key's variance is unknown, its whole row and column), each standard error below half the
key's accepted range (a covariance no fit bounded by that range can have otherwise).
"""
from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.ocp.studies.calibration_stats import Interval
from cvtplan.parameters import params as P

#: The calibration document beside a calibrated.toml.
CALIBRATION_JSON = "calibration.json"
#: Relative tolerance of the symmetry and semi-definiteness checks of the covariance.
COV_TOL = 1e-9
WRITES = f"give the {CALIBRATION_JSON} that `cvtplan calibrate` writes"


class CalibrationMismatch(InputError):
    """The calibration.json is valid but of other parameters than the ``--params`` file."""


@dataclass(frozen=True, eq=False)
class CalibrationDoc:
    """A checked calibration.json: its path, the raw document, the calibrated parameters, the
    terrains' prediction intervals and the covariance (``cov_keys`` empty without one; NaN rows
    and columns where a key's variance is unknown)."""

    path: Path
    doc: dict
    params: P.Parameters
    intervals: dict[str, Interval | None]
    cov_keys: tuple[str, ...] = ()
    cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def has_covariance(self) -> bool:
        return "covariance" in self.doc


class _Constant(Exception):
    pass


def _reject_constant(name: str):
    if name == "NaN":
        raise _Constant(name)
    return math.inf if name == "Infinity" else -math.inf   # a parameter's "no limit" (json.dumps writes it)


def _position(text: str, token: str) -> tuple[int, int]:
    m = re.search(r"(?<![\w\"])" + re.escape(token) + r"(?![\w\"])", text)
    i = m.start() if m else 0
    return text.count("\n", 0, i) + 1, i - (text.rfind("\n", 0, i) + 1) + 1


def _check_numbers(x: object, where: str, path: Path) -> None:
    """Every number of the document a finite float (an int beyond 1.8e308 would overflow)."""
    if isinstance(x, dict):
        for k, v in x.items():
            _check_numbers(v, f"{where}.{k}" if where else str(k), path)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            _check_numbers(v, f"{where}[{i}]", path)
    elif isinstance(x, bool) or x is None or isinstance(x, str):
        return
    elif isinstance(x, int):
        if abs(x) > sys.float_info.max:
            raise InputError(f"{path}: {where} = an integer of {len(str(abs(x)))} digits: beyond the float range "
                             f"(at most {sys.float_info.max:.4g} in magnitude); {WRITES}")
    elif isinstance(x, float) and not math.isfinite(x) and not where.startswith("parameters."):
        raise InputError(f"{path}: {where} = {x!r}: must be a finite number (a number written beyond the float "
                         f"range is infinite); {WRITES}")


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def parse(text: str, path: Path) -> dict:
    """The JSON object of ``text`` (InputError naming ``path``, line and column)."""
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except _Constant as e:
        line, col = _position(text, str(e))
        raise InputError(f"{path}:{line}:{col}: {e} is not a JSON number (calibrate writes null for an unknown "
                         f"value); {WRITES}") from None
    except json.JSONDecodeError as e:
        end = e.pos >= len(text.rstrip())
        what = "truncated" if end else "not valid JSON"
        raise InputError(f"{path}:{e.lineno}:{e.colno}: {what} ({e.msg}); {WRITES}") from None
    except (RecursionError, ValueError) as e:
        raise InputError(f"{path}: not a readable {CALIBRATION_JSON} ({type(e).__name__}); {WRITES}") from None
    if not isinstance(doc, dict):
        raise InputError(f"{path}: the document is a {type(doc).__name__}, not an object; {WRITES}")
    _check_numbers(doc, "", path)
    return doc


def intervals_from_doc(doc: dict, path: Path | str) -> dict[str, Interval | None]:
    """The ``prediction_interval`` table (with ``prediction_model`` when present)."""
    table = doc.get("prediction_interval")
    if not isinstance(table, dict):
        raise InputError(f"{path}: no prediction_interval table: {WRITES}")
    models = doc.get("prediction_model", {})
    if not isinstance(models, dict):
        raise InputError(f"{path}: prediction_model = {type(models).__name__}: must be an object of terrains; {WRITES}")
    out: dict[str, Interval | None] = {}
    for terrain, v in table.items():
        if v is None:
            out[terrain] = None
            continue
        rel = v.get("relative") if isinstance(v, dict) else None
        n = v.get("logs") if isinstance(v, dict) else None
        ok = (isinstance(rel, list) and len(rel) == 2 and all(_number(a) for a in rel)
              and -1.0 <= rel[0] <= rel[1] and isinstance(n, int) and not isinstance(n, bool) and n >= 0)
        if not ok:
            raise InputError(f"{path}: prediction_interval.{terrain} = {v!r}: must be {{\"relative\": [lo, hi], "
                             "\"logs\": N}} with -1 <= lo <= hi and N >= 0, or null")
        extra = {}
        m = models.get(terrain)
        if m is not None:
            shape = (isinstance(m, dict) and all(_number(m.get(k)) for k in ("log_center", "log_half_width", "scale"))
                     and (m.get("df") is None or (_number(m.get("df")) and m["df"] > 0))
                     and m["log_half_width"] >= 0 and m["scale"] >= 0)
            if not shape:
                raise InputError(f"{path}: prediction_model.{terrain} = {m!r}: must be {{\"log_center\": c, "
                                 "\"log_half_width\": h >= 0, \"scale\": s >= 0, \"df\": d > 0 or null}}")
            extra = {"log_center": float(m["log_center"]), "log_half": float(m["log_half_width"]),
                     "scale": float(m["scale"]), "df": math.inf if m.get("df") is None else float(m["df"])}
        out[terrain] = Interval(terrain, (float(rel[0]), float(rel[1])), n, **extra)
    return out


def covariance_from_doc(doc: dict, path: Path, params: P.Parameters) -> tuple[tuple[str, ...], np.ndarray]:
    """(keys, matrix) of ``covariance`` (empty without one), checked (module docstring)."""
    if "covariance" not in doc:
        return (), np.zeros((0, 0))
    cov = doc["covariance"]
    if not isinstance(cov, dict) or set(cov) - {"keys", "matrix"} or "keys" not in cov or "matrix" not in cov:
        raise InputError(f"{path}: covariance = {_short(cov)}: must be {{\"keys\": [KEY, ...], \"matrix\": [[...], "
                         f"...]}}; {WRITES}")
    keys, rows = cov["keys"], cov["matrix"]
    if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys) or len(set(keys)) != len(keys):
        raise InputError(f"{path}: covariance.keys = {_short(keys)}: must be a list of distinct parameter keys")
    for k in keys:
        try:
            v = params.value(k)
        except InputError as e:
            raise InputError(f"{path}: covariance.keys: {e}") from None
        if not _number(v):
            raise InputError(f"{path}: covariance.keys: {k} = {v!r} in the parameters: a covariance key must be a "
                             "numeric key with a value")
    p = len(keys)
    if not isinstance(rows, list) or len(rows) != p or not all(isinstance(r, list) and len(r) == p for r in rows):
        raise InputError(f"{path}: covariance.matrix: must be {p} rows of {p} entries (one per key of "
                         f"covariance.keys), got {_short(rows)}")
    m = np.full((p, p), np.nan)
    for a, row in enumerate(rows):
        for b, v in enumerate(row):
            if v is None:
                continue
            if not _number(v):
                raise InputError(f"{path}: covariance.matrix[{a}][{b}] = {_short(v)}: must be a number or null")
            m[a, b] = float(v)
    known = np.isfinite(np.diag(m))
    for a in range(p):
        for b in range(p):
            if known[a] and known[b] and not np.isfinite(m[a, b]):
                raise InputError(f"{path}: covariance.matrix[{a}][{b}] is null between keys whose variances are "
                                 f"given ({keys[a]}, {keys[b]}): a key's unknown variance nulls its whole row and column")
    sub = m[np.ix_(known, known)]
    names = [k for k, ok in zip(keys, known, strict=True) if ok]
    if sub.size:
        scale = float(np.max(np.abs(sub)))
        asym = np.abs(sub - sub.T)
        if np.max(asym) > COV_TOL * scale:
            a, b = np.unravel_index(int(np.argmax(asym)), asym.shape)
            raise InputError(f"{path}: covariance.matrix is not symmetric ({names[a]}|{names[b]} = {sub[a, b]:.6g} "
                             f"but {names[b]}|{names[a]} = {sub[b, a]:.6g}): not a covariance")
        for j, k in enumerate(names):
            if sub[j, j] < 0:
                raise InputError(f"{path}: covariance.matrix: the variance of {k} is {sub[j, j]:.6g}: a variance is "
                                 "at least 0")
        eig = np.linalg.eigvalsh(0.5 * (sub + sub.T))
        if eig[0] < -COV_TOL * max(eig[-1], 0.0) or (eig[-1] <= 0 and eig[0] < 0):
            raise InputError(f"{path}: covariance.matrix is not positive semi-definite (eigenvalue {eig[0]:.6g}, the "
                             f"largest {eig[-1]:.6g}): not a covariance (an edited file?); {WRITES}")
        for j, k in enumerate(names):
            rng = _range(k)
            se = math.sqrt(sub[j, j])
            if rng is not None and math.isfinite(rng) and se >= 0.5 * rng:
                raise InputError(f"{path}: covariance: the standard error of {k} is {se:.6g}, at least half its "
                                 f"accepted range's width ({rng:g}): not the covariance of a fit bounded by that "
                                 f"range (calibrate writes null for a key it cannot bound); {WRITES}")
    return tuple(keys), m


def _range(key: str) -> float | None:
    section, _, rest = key.partition(".")
    rng = P.TERRAIN_RANGES.get(rest.partition(".")[2]) if section == "terrain" else P.RANGES.get(key)
    return None if rng is None else float(rng.high - rng.low)


def _short(v: object, n: int = 60) -> str:
    s = repr(v)
    return s if len(s) <= n else s[:n] + "..."


def read(path: Path) -> dict:
    """The checked JSON object of ``path`` (only its syntax and numbers)."""
    from cvtplan.runtime.files import MAX_CONFIG_BYTES, decode_utf8, read_bytes

    text = decode_utf8(read_bytes(path, "calibration file", 4 * MAX_CONFIG_BYTES), str(path))
    return parse(text, path)


def load(params_path: Path, params: P.Parameters, flag: str = "--params") -> CalibrationDoc:
    """The calibration.json beside a calibrated parameter file, checked whole (module docstring)
    and checked to be the calibration of exactly these parameters (CalibrationMismatch
    otherwise; any other InputError names what is wrong with the file)."""
    path = Path(params_path).parent / CALIBRATION_JSON
    if not path.exists():
        raise InputError(f"{flag} {params_path}: no {CALIBRATION_JSON} beside it: validate reads the prediction "
                         f"intervals that `cvtplan calibrate --out DIR` writes there; give DIR/calibrated.toml")
    doc = read(path)
    if not isinstance(doc.get("parameters"), dict):
        raise InputError(f"{path}: no parameters table: {WRITES}")
    calibrated = P.from_dict(doc["parameters"], where=f"{path}: parameters: ", base_dir=path.parent)
    # validate needs the intervals (calibrate.intervals_from_dict); plan and optimize go without them
    intervals = intervals_from_doc(doc, path) if "prediction_interval" in doc else {}
    keys, cov = covariance_from_doc(doc, path, calibrated)
    if calibrated != params:
        raise CalibrationMismatch(f"{flag} {params_path}: not the parameters calibrated in {path} (the file was "
                                  "edited, or comes from another calibration): its intervals hold for those "
                                  "parameters only")
    return CalibrationDoc(path=path, doc=doc, params=calibrated, intervals=intervals, cov_keys=keys, cov=cov)

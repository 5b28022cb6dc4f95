"""``cvtplan sweep CONFIG``: plan many (mission, parameter set) cases and tabulate them.

The config file
---------------
A TOML file; relative paths in it are relative to the file itself::

    name = "mass-vs-mission"          # optional; default: the file's stem
    out = "sweep-out"                 # optional; default "<stem>-out"; --out overrides
    params = "robot.toml"             # optional base parameter file (or an inline table in
                                      # the parameter schema); default: the paper preset
    missions = ["eod-paper", "site-inspection"]   # built-in names or .csv/.toml paths

    [grid]                            # full factorial over these parameters
    "cvt.mass_kg" = [2.0, 3.8, 5.0]   # quoted "section.key" ...
    robot.base_mass_kg = [80.0, 100.0, 120.0]     # ... or TOML's dotted key, the same thing

    [[case]]                          # optional explicit cases, besides (or instead of) the grid
    "cvt.mass_kg" = 0.0               # the parameters this case sets on top of the base
    mission = "patrol"                # optional: one mission; default: every one in `missions`

    [options]                         # optional planner options
    scheme = "radau"                  # "radau" or "legendre"
    degree = 3                        # collocation degree, 1-9
    refine = 1                        # split each mission interval into this many
    max_iter = 3000                   # IPOPT iteration cap
    max_interval_s = 2.0              # split mission intervals longer than this (sparse missions)

The cases are every mission times every grid combination (missions outermost, then the
grid keys in file order, the first one varying slowest), followed by the explicit cases.
A ``[[case]]`` with no parameter keys is the base parameter set itself (a reference).
Everything is checked before anything runs: unknown keys (with the nearest known ones
suggested), every grid value, every combination, the missions (loaded), the options and
the output folder.  A problem raises :class:`~models.errors.InputError` naming the file
and the key; the command line turns it into one line and exit code 2, and nothing is
written.

Size: the cases are counted from the list sizes before any value is read, and a sweep of
more than :data:`MAX_CASES` (100,000) cases is an error naming each axis and its size.
The grid is never expanded as a whole: the case list is built lazily, case by case.  A
parameter section validates its own keys only (no check in :mod:`models.params` spans two
sections), so the combinations are checked per section: a 1000 x 100 grid over two
sections is 1,100 checks, not 100,000 (loading such a sweep takes about 0.25 s here).

Case ids
--------
A case's id is the first 16 hex digits of the SHA-256 of its canonical JSON: the mission
(label as written in the config, and a SHA-256 of its samples), the *whole* parameter set
(``Parameters.to_dict()``, values coerced as the TOML reader does, so ``2`` and ``2.0``
are the same case) and the planner options.  The id does not depend on the case's position
in the config, so cases can be added or reordered; editing the base parameter file, a
mission file or an option gives new ids, and ``--resume`` re-runs exactly what changed.

Outputs (in OUT)
----------------
- ``results.jsonl``: one JSON object per line per finished case, appended as each finishes
  (a complete line in one write, then fsync): ``id``, ``mission``, ``values`` (what the
  case sets), ``status`` (``"ok"``; ``"failed"`` for a physics or solver failure: an
  infeasible mission, IPOPT not converging, a sizing loop that does not converge;
  ``"error"`` for an internal failure), ``error`` and ``error_type`` (null when ok),
  ``parameters`` (the full set), ``plan`` (the ``plan.json`` content, null unless ok),
  ``endurance`` (as ``plan --endurance``), ``solver`` (status and iterations, also for a
  solver that failed), ``run_s``, ``finished_at`` (UTC, ISO 8601), ``pid`` and ``host``.
- ``summary.csv``: one row per case in config order: ``case_id``, ``mission``, the varied
  parameters (the value in effect), ``status``, ``cvt_battery_energy_J``,
  ``direct_battery_energy_J``, ``saving_percent``, ``direct_feasible``, ``cvt_mass_kg``,
  ``direct_mass_kg``, ``solver_status``, ``iterations``, ``solve_s``, ``run_s``, ``error``.
- ``summary.csv``, ``sweep.json`` and ``saving.png`` (below) are written together when the
  run ends, all or none: each to a temporary file beside it, then renamed into place with
  signals held, ``sweep.json`` last.  A run first removes the previous run's set, so after
  any failure the set is either complete and agrees with results.jsonl, or absent (then
  ``--resume`` writes it without running anything again).  After SIGINT/SIGTERM, a full
  disk or a read-only folder none is written; after a worker process died it is written
  with the unfinished cases as ``pending`` (``"complete": false``).
- ``sweep.json``: the config echo (as read, and as resolved: base parameters, missions with
  their digests, options), the case list, counts, timing and the failed cases.
- ``saving.png``: saving_percent against the first varied parameter, one line per mission
  (and per combination of the other varied parameters), when that parameter is numeric.
- ``sweep.lock`` while a sweep runs: an exclusive lock on OUT (``flock``, which the kernel
  releases when its owner dies, even by SIGKILL) holding the owner's pid, host and start
  time.  A second sweep into the same OUT exits 2 naming that pid; a lock file left by a
  killed sweep is taken over (``sweep.json`` ``resume.stale_lock`` says what it held).

Messages: a case's failure message names what to change in the sweep file: the planner's
command-line hints (``raise --max-iter``, ``try --degree 2``, ``raise --max-interval``)
become the ``[options]`` keys (``max_iter``, ``degree = 2``, ``max_interval_s``).

Exit codes: 0 when every case ran, even if some failed as physics (the counts and the
failed cases are printed); 1 when a case hit an internal error (recorded with its
traceback; the other cases still run) or a worker process died; 2 for a bad config, an
output folder that cannot be written (read-only, missing parent, ``/proc``, a full disk:
the message names the file whose write failed and the reason) or a folder in use by
another sweep; 130 on SIGINT (Ctrl-C) and 143 on SIGTERM.  A signal stops the sweep at
once, also while IPOPT runs (CasADi then reports "nonipopt exception thrown", which is not
recorded as a failure): nothing is recorded for the cases that were running, the worker
processes are killed, and ``--resume`` runs those cases.  A signal that arrives while a
results line is written is held until the line is whole.

``--resume`` reads ``results.jsonl`` and skips the cases already recorded as ``ok`` or
``failed`` (``error`` cases are run again); a truncated last line (a crash mid-write) is
cut off and its case re-run; lines of cases no longer in the config are kept in the file
but left out of the summary.  Without ``--resume`` an existing ``results.jsonl`` is an
error, so that hours of results are never overwritten by accident.  A write that fails
cuts off what it wrote of its line, so the journal holds whole lines only.

Parallel runs: ``--workers N`` runs the cases in N processes of a
:class:`concurrent.futures.ProcessPoolExecutor` started with the ``spawn`` method (a fresh
interpreter per worker; CasADi is not fork-safe in every build, and spawn behaves the same
on every platform; a script calling :func:`run_sweep` with workers needs the usual
``if __name__ == "__main__":`` guard), at most two cases per worker queued at a time.
Each worker's numerical libraries get cores // workers threads (THREAD_ENV), so that idle
BLAS threads do not steal the other workers' cores.  Workers die with the sweep: on Linux
the kernel kills them when their parent dies (``PR_SET_PDEATHSIG``), and everywhere a
watchdog thread exits when the parent is gone, so ``kill -9`` of the sweep leaves no
worker behind; they ignore SIGINT (the sweep process handles Ctrl-C and kills them).
``--scheduler ADDRESS`` maps the cases onto a Dask distributed cluster
(``pip install "dask[distributed]"``; cvtplan must be installed on its workers; start
them with one thread each, ``dask worker ADDRESS --nthreads 1 --nworkers N``, as cvtplan
does not rely on CasADi being thread-safe).  Results are written by this process only, as
they arrive, whatever runs the cases.

Python API: :func:`run_sweep` (returns a :class:`SweepResult`; raises :class:`Interrupted`, a
KeyboardInterrupt, on SIGINT/SIGTERM) and :func:`load_sweep`.
"""
from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import datetime as _dt
import errno
import hashlib
import importlib
import io
import itertools
import json
import math
import os
import re
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from models.errors import ConvergenceError, InfeasibleError, InputError, reject_unknown_keys, suggest
from models.params import SECTIONS, Parameters, from_dict, paper_preset, read_toml
from models.params import load as load_params

from ._io import _clean, to_json_text

CONFIG_KEYS = ("name", "out", "params", "missions", "grid", "case", "options")
OPTION_KEYS = ("scheme", "degree", "refine", "max_iter", "max_interval_s")
DEFAULT_OPTIONS = {"scheme": "radau", "degree": 3, "refine": 1, "max_iter": 3000, "max_interval_s": 2.0}
RESULTS, SUMMARY, SWEEP_JSON, FIGURE = "results.jsonl", "summary.csv", "sweep.json", "saving.png"
#: The files written together at the end of a run (all or none), and the lock file.
OUTPUT_SET, LOCK = (SUMMARY, FIGURE, SWEEP_JSON), "sweep.lock"
#: Statuses that --resume keeps; an "error" (internal failure) is run again.
FINAL_STATUSES = ("ok", "failed")
PARAMETER_KEYS = tuple(f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls))
MISSION_FILE_SUFFIXES = (".csv", ".toml")
DASK_HINT = 'pip install "dask[distributed]"'
#: The most cases one sweep runs; a bigger grid is an error, counted before anything is built.
MAX_CASES = 100_000


# ---- the config ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One plan to run: a mission and the parameter values set on top of the base."""

    id: str
    mission: str                  # the mission's label, as written in the config
    values: dict                  # {"section.key": value} this case sets (coerced)
    params: Parameters            # the whole parameter set
    origin: str                   # "grid" or "case N" (1-based [[case]] table)

    def label(self) -> str:
        return _label(self.mission, self.values)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep config (see the module docstring)."""

    name: str
    source: str                   # the config file, or "sweep config" for a dict
    out_dir: Path | None          # from the config (None: none given)
    base_params: Parameters
    missions: dict                # label -> missions.Mission, in config order
    mission_digests: dict         # label -> SHA-256 of the samples
    grid: dict                    # {"section.key": [values...]} (coerced), file order
    options: dict                 # scheme, degree, refine, max_iter, max_interval_s
    cases: Sequence               # of Case, in run order (built lazily: _Cases)
    varied: tuple                 # every key set by the grid or a case, in first-seen order
    raw: dict = field(repr=False, default_factory=dict)  # the config as read (for the echo)

    def plan_options(self):
        from .plan import PlanOptions
        from .solve import SolverOptions
        o = self.options
        return PlanOptions(scheme=o["scheme"], degree=o["degree"], refine=o["refine"],
                           max_interval_s=o["max_interval_s"],
                           solver=SolverOptions(max_iter=o["max_iter"]), progress=False)


def _show(v) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def _label(mission: str, values: dict) -> str:
    """``eod-paper cvt.mass_kg=2.0 robot.base_mass_kg=80.0``."""
    return " ".join([mission, *(f"{k}={_show(v)}" for k, v in values.items())])


def _canonical(obj) -> str:
    return json.dumps(_clean(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def mission_digest(mission) -> str:
    """SHA-256 of a mission's samples (times, speeds, grades as little-endian float64; terrains)."""
    h = hashlib.sha256()
    for a in (mission.time_s, mission.speed_m_s, mission.grade_percent):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    h.update("\n".join(str(x) for x in mission.terrain).encode())
    return h.hexdigest()


def case_id(mission_label: str, digest: str, params: Parameters, options: dict) -> str:
    """The stable id of a case: a hash of its canonical JSON (module docstring)."""
    canon = _canonical({"mission": {"label": mission_label, "sha256": digest},
                        "parameters": params.to_dict(), "options": options})
    return hashlib.sha256(canon.encode()).hexdigest()[:16]


def _check_param_key(key, where: str) -> tuple[str, str]:
    if not isinstance(key, str) or key.count(".") != 1:
        raise InputError(f"{where}{key!r}: a parameter is named \"section.key\", e.g. \"cvt.mass_kg\""
                         f"{suggest(str(key), PARAMETER_KEYS)}")
    if key not in PARAMETER_KEYS:
        raise InputError(f"{where}unknown parameter {key!r}{suggest(key, PARAMETER_KEYS)}")
    section, _, name = key.partition(".")
    return section, name


def _flatten(table: dict, where: str, extra: tuple = ()) -> dict:
    """``{"cvt.mass_kg": v}`` and TOML's dotted ``cvt.mass_kg = v`` (``{"cvt": {"mass_kg": v}}``)
    alike, as one flat dict; keys in ``extra`` (e.g. ``mission``) are kept as they are."""
    out: dict = {}

    def put(key, value):
        if key in out:
            raise InputError(f"{where}{key} is given twice (as \"{key}\" and as a dotted key)")
        out[key] = value

    for k, v in table.items():
        if k in extra:
            out[k] = v
        elif isinstance(v, dict):
            if k not in SECTIONS:
                raise InputError(f"{where}unknown parameter section {k!r}{suggest(str(k), SECTIONS)}; "
                                 f"sections: {', '.join(SECTIONS)}")
            for kk, vv in v.items():
                if isinstance(vv, dict):
                    raise InputError(f"{where}{k}.{kk}.{next(iter(vv), '')}: too many dots; a parameter is "
                                     "\"section.key\"")
                put(f"{k}.{kk}", vv)
        elif "." not in str(k):
            known = (*extra, *PARAMETER_KEYS)
            raise InputError(f"{where}unknown key {k!r}{suggest(str(k), known)}; parameters are "
                             "named \"section.key\"" + (f", and {', '.join(extra)} is allowed" if extra else ""))
        else:
            put(k, v)
    return out


def _build(base: dict, values: dict, where: str) -> Parameters:
    """The base parameter dict with ``values`` set, read as a parameter file would be."""
    d = copy.deepcopy(base)
    for key, value in values.items():
        section, name = key.split(".")
        d.setdefault(section, {})[name] = value
    return from_dict(d, where=where)


def _coerced(params: Parameters, key: str):
    section, name = key.split(".")
    return getattr(getattr(params, section), name)


def _load_missions(labels: list, base_dir: Path, where: str) -> tuple[dict, dict]:
    from missions import builtin_names, load_mission

    missions, digests = {}, {}
    for i, label in enumerate(labels):
        if label in missions:
            continue
        path = Path(label)
        try:
            if path.suffix.lower() in MISSION_FILE_SUFFIXES:
                m = load_mission(path if path.is_absolute() else base_dir / path)
            elif label in builtin_names():
                m = load_mission(label)
            elif (base_dir / path).exists():
                m = load_mission(base_dir / path)  # says which suffixes are known
            else:
                m = load_mission(label)           # unknown built-in: suggests the nearest
        except InputError as e:
            raise InputError(f"{where}{label!r}: {e}") from None
        missions[label] = m
        digests[label] = mission_digest(m)
    return missions, digests


def _mission_labels(value, where: str) -> list:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise InputError(f"{where}must be a non-empty list of mission names or files, e.g. "
                         "[\"eod-paper\", \"runs/log.csv\"]")
    for i, m in enumerate(value):
        if not isinstance(m, str) or not m.strip():
            raise InputError(f"{where}[{i}] = {m!r}: must be a built-in mission name or a file path")
    if len(set(value)) != len(value):
        dup = next(m for m in value if value.count(m) > 1)
        raise InputError(f"{where}{dup!r} is listed twice")
    return list(value)


def _options(table, where: str) -> dict:
    from .collocation import collocation_scheme

    if not isinstance(table, dict):
        raise InputError(f"{where}options must be a table ([options])")
    out = dict(DEFAULT_OPTIONS)
    reject_unknown_keys(table, OPTION_KEYS, where, prefix="options.", label="known")
    for k, v in table.items():
        if k == "scheme":
            if not isinstance(v, str):
                raise InputError(f"{where}options.scheme = {v!r}: must be \"radau\" or \"legendre\"")
        elif k == "max_interval_s":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError(f"{where}options.max_interval_s = {v!r}: must be a number of seconds > 0")
            v = float(v)
        elif isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InputError(f"{where}options.{k} = {v!r}: must be an integer >= 1")
        out[k] = v
    try:
        collocation_scheme(out["scheme"], out["degree"])
    except InputError as e:
        raise InputError(f"{where}options: {e}") from None
    return out


def load_sweep(config, base_dir: str | os.PathLike | None = None) -> Sweep:
    """Read and validate a sweep config: a TOML file path, or the same content as a dict.

    Relative paths are relative to the file's folder (for a dict: ``base_dir``, default the
    current folder).  Raises InputError naming the file and key.  The cases are counted
    before any is built (at most :data:`MAX_CASES`), and they are built lazily.
    """
    if isinstance(config, (str, os.PathLike)):
        path = Path(config)
        src = str(path)
        raw = read_toml(path, "sweep config")
        base = path.parent if base_dir is None else Path(base_dir)
        stem = path.stem
    elif isinstance(config, dict):
        raw, src, stem = copy.deepcopy(config), "sweep config", "sweep"
        base = Path.cwd() if base_dir is None else Path(base_dir)
    else:
        raise InputError(f"sweep config {config!r}: give a TOML file path or a dict")
    w = f"{src}: "

    reject_unknown_keys(raw, CONFIG_KEYS, w, label="known")
    name = raw.get("name", stem)
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{w}name = {name!r}: must be a non-empty string")
    out_dir = None
    if "out" in raw:
        if not isinstance(raw["out"], str) or not raw["out"].strip():
            raise InputError(f"{w}out = {raw['out']!r}: must be a folder path")
        out_dir = base / raw["out"]
    elif isinstance(config, (str, os.PathLike)):
        out_dir = base / f"{stem}-out"

    # base parameters
    pv = raw.get("params")
    if pv is None:
        base_params = paper_preset()
    elif isinstance(pv, str):
        p = Path(pv)
        try:
            base_params = load_params(p if p.is_absolute() else base / p)
        except InputError as e:
            raise InputError(f"{w}params: {e}") from None
    elif isinstance(pv, dict):
        base_params = from_dict(pv, where=f"{w}[params] ")
    else:
        raise InputError(f"{w}params = {pv!r}: must be a parameter file path or a table in the parameter schema")
    base_dict = base_params.to_dict()

    # the grid's axes (values checked below, after the cases are counted)
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise InputError(f"{w}grid must be a table ([grid]) of \"section.key\" = [values]")
    axes: dict = {}
    for key, values in _flatten(grid_raw, f"{w}[grid] ").items():
        _check_param_key(key, f"{w}[grid] ")
        if not isinstance(values, list) or not values:
            raise InputError(f"{w}[grid] {key}: must be a non-empty list of values, e.g. [2.0, 3.8]; a value "
                             "every case shares belongs in params")
        axes[key] = values

    case_raw = raw.get("case", [])
    if not isinstance(case_raw, list) or not all(isinstance(c, dict) for c in case_raw):
        raise InputError(f"{w}case must be an array of tables ([[case]])")
    case_missions = []
    for n, table in enumerate(case_raw, start=1):
        m = table.get("mission")
        if m is not None and (not isinstance(m, str) or not m.strip()):
            raise InputError(f"{w}[[case]] {n}: mission = {m!r}: must be a built-in mission name or a file path")
        case_missions.append(m)

    labels = None
    if "missions" in raw:
        labels = _mission_labels(raw["missions"], f"{w}missions: ")
    needs_all = bool(axes) or not case_raw or any(m is None for m in case_missions)
    if labels is None and needs_all:
        raise InputError(f"{w}missions: missing; give missions = [\"eod-paper\", ...] (built-in names "
                         "or .csv/.toml files), or a mission in every [[case]]")
    _check_case_count(w, axes, labels or [], case_missions)

    # every grid value (each builds its section of the parameter set)
    grid: dict = {}
    for key, values in axes.items():
        coerced = []
        for i, v in enumerate(values):
            c = _coerced_value(base_params, key, v, f"{w}[grid] value {i + 1} of {len(values)}: ")
            if c in coerced:
                raise InputError(f"{w}[grid] {key}: value {v!r} is listed twice")
            coerced.append(c)
        grid[key] = coerced
    sections = _section_combinations(base_params, grid, w)

    # explicit cases
    explicit = []
    for n, table in enumerate(case_raw, start=1):
        cw = f"{w}[[case]] {n}: "
        flat = _flatten(table, cw, extra=("mission",))
        mission = flat.pop("mission", None)
        for key in flat:
            _check_param_key(key, cw)
        p = _build(base_dict, flat, cw)
        explicit.append((n, mission, {k: _coerced(p, k) for k in flat}, p))

    # missions
    all_labels = list(labels or [])
    for _, m, _, _ in explicit:
        if m is not None and m not in all_labels:
            all_labels.append(m)
    missions, digests = _load_missions(all_labels, base, f"{w}missions: ")

    options = _options(raw.get("options", {}), w)

    cases = _Cases(base_params, labels or [], digests, grid, sections, options, explicit)
    varied = tuple(dict.fromkeys([*grid, *(k for _, _, v, _ in explicit for k in v)]))
    return Sweep(name=name, source=src, out_dir=out_dir, base_params=base_params, missions=missions,
                 mission_digests=digests, grid=grid, options=options, cases=cases,
                 varied=varied, raw=raw)


def _check_case_count(w: str, axes: dict, labels: list, case_missions: list) -> int:
    """The number of cases, from the sizes alone (nothing is built); over MAX_CASES: InputError."""
    n_grid = math.prod(len(v) for v in axes.values()) if axes else (0 if case_missions else 1)
    n_explicit = sum(1 if m is not None else len(labels) for m in case_missions)
    total = n_grid * len(labels) + n_explicit
    if total > MAX_CASES:
        parts = [f"{k}: {len(v):,} values" for k, v in axes.items()]
        parts.append(f"missions: {len(labels):,}")
        if case_missions:
            parts.append(f"[[case]]: {len(case_missions):,} tables ({n_explicit:,} cases)")
        raise InputError(f"{w}{total:,} cases ({'; '.join(parts)}); a sweep runs at most {MAX_CASES:,}: "
                         "use fewer values, or split it into several sweep files")
    return total


def _coerced_value(base: Parameters, key: str, value, where: str):
    """``value`` for ``key`` as the TOML reader coerces it, checked against its section with the
    base's other values (sections are validated one at a time: models.params)."""
    section, name = key.split(".")
    d = {"preset": base.preset, section: {**base.to_dict()[section], name: value}}
    return _coerced(from_dict(d, where=where), key)


def _section_combinations(base: Parameters, grid: dict, w: str) -> dict:
    """Every combination of the grid values within each parameter section, validated:
    ``{section: (keys, {values tuple: section object})}``.

    A parameter section validates its own keys only (models.params: each section's
    ``__post_init__``; Parameters itself has no check across sections), so a grid of
    1000 x 1000 values in two sections is checked with 2000 builds, not 10^6.
    """
    if "__post_init__" in vars(Parameters):  # pragma: no cover - a cross-section check: every combination
        for combo in itertools.product(*grid.values()):
            values = dict(zip(grid, combo))
            _build(base.to_dict(), values, f"{w}[grid] combination "
                   + ", ".join(f"{k} = {_show(v)}" for k, v in values.items()) + ": ")
    by_section: dict = {}
    for key in grid:
        by_section.setdefault(key.split(".")[0], []).append(key)
    out = {}
    for section, keys in by_section.items():
        names = [k.split(".")[1] for k in keys]
        obj0 = getattr(base, section)
        table = {}
        for combo in itertools.product(*(grid[k] for k in keys)):
            try:
                table[combo] = dataclasses.replace(obj0, **dict(zip(names, combo)))
            except InputError as e:
                values = ", ".join(f"{k} = {_show(v)}" for k, v in zip(keys, combo))
                raise InputError(f"{w}[grid] combination {values}: {e}") from None
        out[section] = (tuple(keys), table)
    return out


class _Cases(Sequence):
    """The cases of a sweep in run order, built when asked for (a grid is never expanded as a
    whole): every mission times every grid combination (the first grid key varying slowest),
    then the explicit cases, each once (a case equal to an earlier one is left out)."""

    def __init__(self, base: Parameters, labels: list, digests: dict, grid: dict, sections: dict,
                 options: dict, explicit: list):
        self._base, self._labels, self._digests, self._grid = base, list(labels), digests, grid
        self._sections, self._options = sections, options
        self._keys = list(grid)
        self._sizes = [len(v) for v in grid.values()]
        self._n_grid = math.prod(self._sizes) if grid else (0 if explicit else 1)
        self._origin = "grid" if grid else "base"
        base_d = _clean(base.to_dict())
        self._opt_json = _canonical(options)
        self._fixed = {s: _canonical(v) for s, v in base_d.items() if s not in sections}
        self._frag: dict = {s: {} for s in sections}
        self._mission_json = {m: _canonical({"label": m, "sha256": digests[m]}) for m in digests}
        # the explicit cases that are not a grid case (nor an earlier explicit one)
        self._explicit, seen = [], set()
        for n, mission, values, p in explicit:
            for label in ([mission] if mission is not None else labels):
                if label in self._labels and self._in_grid(p):
                    continue
                cid = case_id(label, digests[label], p, options)
                if cid not in seen:
                    seen.add(cid)
                    self._explicit.append(Case(cid, label, dict(values), p, f"case {n}"))

    def _in_grid(self, params: Parameters) -> bool:
        """True if ``params`` is the base with some grid combination set (then the grid has it)."""
        if self._n_grid == 0:
            return False
        d, b = params.to_dict(), self._base.to_dict()
        for section in set(d) | set(b):
            if section == "preset":
                if d[section] != b[section]:
                    return False
                continue
            for name in set(d[section]) | set(b[section]):
                key, v = f"{section}.{name}", d[section].get(name)
                if key in self._grid:
                    if v not in self._grid[key]:
                        return False
                elif v != b[section].get(name):
                    return False
        return True

    def __len__(self) -> int:
        return self._n_grid * len(self._labels) + len(self._explicit)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        n_grid_cases = self._n_grid * len(self._labels)
        if i >= n_grid_cases:
            return self._explicit[i - n_grid_cases]
        label = self._labels[i // self._n_grid]
        j, idx = i % self._n_grid, []
        for size in reversed(self._sizes):
            j, r = divmod(j, size)
            idx.append(r)
        values = {k: self._grid[k][r] for k, r in zip(self._keys, reversed(idx))}
        return self._grid_case(label, values)

    def __iter__(self):
        for label in self._labels:
            if self._n_grid == 0:
                break
            for combo in itertools.product(*self._grid.values()):
                yield self._grid_case(label, dict(zip(self._keys, combo)))
        yield from self._explicit

    def _grid_case(self, label: str, values: dict) -> Case:
        changes, parts = {}, dict(self._fixed)
        for section, (keys, table) in self._sections.items():
            combo = tuple(values[k] for k in keys)
            changes[section] = table[combo]
            frag = self._frag[section].get(combo)
            if frag is None:
                frag = self._frag[section][combo] = _canonical(_section_dict(changes[section]))
            parts[section] = frag
        params = dataclasses.replace(self._base, **changes) if changes else self._base
        canon = ('{"mission":' + self._mission_json[label] + ',"options":' + self._opt_json
                 + ',"parameters":{' + ",".join(f'"{s}":{parts[s]}' for s in sorted(parts)) + "}}")
        cid = hashlib.sha256(canon.encode()).hexdigest()[:16]
        return Case(cid, label, values, params, self._origin)


def _section_dict(obj) -> dict:
    """One section as Parameters.to_dict() writes it (None, i.e. 'sized', left out)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}


# ---- running one case (in this process, a worker process or a Dask worker) --------------

def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


def run_case(task: dict) -> dict:
    """Plan one case and return its results.jsonl record (never raises for a case's failure).

    ``task`` = ``{"id", "mission", "values", "params", "mission_data", "options"}`` with
    ``params`` a Parameters, ``mission_data`` a Mission and ``options`` a PlanOptions.
    """
    from .plan import plan
    from .plan_command import endurance
    from .solve import SolverFailure

    rec = {"id": task["id"], "mission": task["mission"], "values": task["values"], "status": "ok",
           "error": None, "error_type": None, "parameters": task["params"].to_dict(), "plan": None,
           "endurance": None, "solver": None}
    t0 = time.perf_counter()
    try:
        res = plan(task["mission_data"], task["params"], task["options"])
        rec["plan"] = res.to_dict()
        rec["endurance"] = endurance(res)
        rec["solver"] = {"status": res.solver.status, "iterations": res.solver.iterations,
                         "solve_s": res.solver.solve_s}
    except (InfeasibleError, ConvergenceError, InputError) as e:
        rec.update(status="failed", error=str(e), error_type=type(e).__name__)
        if isinstance(e, SolverFailure):
            o = e.outcome
            rec["solver"] = {"status": o.status, "iterations": o.iterations, "solve_s": o.solve_s}
    except Exception as e:  # noqa: BLE001 - an internal failure: recorded, the sweep goes on, exit 1
        rec.update(status="error", error=str(e), error_type=type(e).__name__,
                   traceback=traceback.format_exc())
    # A signal that landed while IPOPT ran comes back as a failed solve ("nonipopt exception
    # thrown"): the case was interrupted, not failed, and nothing is recorded for it.
    _raise_if_stopped()
    if rec["error"] is not None:
        rec["error"] = sweep_hints(rec["error"])
    rec["run_s"] = time.perf_counter() - t0
    rec["finished_at"] = _utc_now()
    rec["pid"] = os.getpid()
    rec["host"] = socket.gethostname()
    return _clean(rec)


#: The ``plan`` options a library message may suggest, and the sweep's [options] key that does
#: the same (a sweep has no such command-line options).
_HINT_KEYS = {"max-iter": "max_iter", "degree": "degree", "scheme": "scheme", "refine": "refine",
              "max-interval": "max_interval_s"}
_HINT_RE = re.compile(r"--(" + "|".join(map(re.escape, _HINT_KEYS)) + r")\b(?:[ =]([0-9][0-9.]*))?")


def sweep_hints(message: str) -> str:
    """A planner message with its command-line hints (``raise --max-iter``, ``try --degree 2``)
    turned into the sweep file's keys (``raise [options] max_iter``, ``[options] degree = 2``)."""
    def repl(m):
        key = _HINT_KEYS[m.group(1)]
        return f"[options] {key}" + (f" = {m.group(2)}" if m.group(2) else "")
    return _HINT_RE.sub(repl, message)


def _task(sweep: Sweep, case: Case, options) -> dict:
    return {"id": case.id, "mission": case.mission, "values": case.values, "params": case.params,
            "mission_data": sweep.missions[case.mission], "options": options}


# ---- results.jsonl ------------------------------------------------------------------------

def read_results(path: Path) -> tuple[dict, int]:
    """``({id: last record}, lines skipped)`` of a results.jsonl (unreadable lines skipped)."""
    records, bad = {}, 0
    if not path.exists():
        return records, bad
    for line in path.read_bytes().split(b"\n"):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            bad += 1
            continue
        if isinstance(rec, dict) and isinstance(rec.get("id"), str) and "status" in rec:
            records[rec["id"]] = rec
        else:
            bad += 1
    return records, bad


def _os_reason(e: OSError) -> str:
    return e.strerror or str(e)


def _cut_partial_line(path: Path) -> bool:
    """Truncate a last line without its newline (a write cut short); True if one was cut."""
    try:
        if not path.exists():
            return False
        data = path.read_bytes()
        if not data or data.endswith(b"\n"):
            return False
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise InputError(f"{path}: cannot cut its unfinished last line ({_os_reason(e)})") from None
    return True


class _LineWriter:
    """Appends complete lines to results.jsonl: one write of the whole line, then fsync.  A write
    that fails (a full disk, a read-only file system) is an InputError naming the file; what it
    wrote of the line is cut off again, so the journal stays whole lines."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as e:
            raise InputError(f"{path}: cannot write ({_os_reason(e)})") from None
        self.written = 0

    def write(self, record: dict) -> None:
        data = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        start = None
        try:
            start = os.lseek(self.fd, 0, os.SEEK_END)
            view = memoryview(data)
            while view:
                view = view[os.write(self.fd, view):]
            os.fsync(self.fd)
        except OSError as e:
            with contextlib.suppress(OSError):
                if start is not None:
                    os.ftruncate(self.fd, start)
            raise InputError(f"{self.path}: cannot write ({_os_reason(e)}); the {self.written} cases "
                             "finished before are kept in it: free space or choose another --out, then "
                             "run again with --resume") from None
        self.written += 1

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


# ---- the result ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepResult:
    """What a sweep produced: one record per case of the config (None if it never finished)."""

    sweep: Sweep
    out_dir: Path
    records: tuple                # in case order, each a results.jsonl record or None
    ran: int                      # cases run by this call
    resumed: int                  # cases taken from an earlier results.jsonl
    wall_s: float
    complete: bool

    def record(self, cid: str) -> dict | None:
        return dict(zip((c.id for c in self.sweep.cases), self.records)).get(cid)

    @property
    def counts(self) -> dict:
        st = [r["status"] if r else "pending" for r in self.records]
        return {"total": len(st), "ok": st.count("ok"), "failed": st.count("failed"),
                "error": st.count("error"), "pending": st.count("pending"),
                "ran": self.ran, "resumed": self.resumed}

    @property
    def failed(self) -> list:
        return [r for r in self.records if r and r["status"] != "ok"]

    def rows(self) -> list[dict]:
        """The summary.csv rows."""
        out = []
        for case, rec in zip(self.sweep.cases, self.records):
            row = {"case_id": case.id, "mission": case.mission}
            for k in self.sweep.varied:
                row[k] = _coerced(case.params, k)
            pl = (rec or {}).get("plan") or {}
            sv = (rec or {}).get("solver") or {}
            row.update({
                "status": rec["status"] if rec else "pending",
                "cvt_battery_energy_J": pl.get("cvt", {}).get("battery_energy_J"),
                "direct_battery_energy_J": pl.get("direct", {}).get("battery_energy_J"),
                "saving_percent": pl.get("saving_percent"),
                "direct_feasible": pl.get("direct", {}).get("feasible"),
                "cvt_mass_kg": pl.get("cvt", {}).get("mass_kg"),
                "direct_mass_kg": pl.get("direct", {}).get("mass_kg"),
                "solver_status": sv.get("status"),
                "iterations": sv.get("iterations"),
                "solve_s": sv.get("solve_s"),
                "run_s": (rec or {}).get("run_s"),
                "error": (rec or {}).get("error"),
            })
            out.append(row)
        return out


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def summary_csv(result: SweepResult) -> str:
    rows = result.rows()
    cols = ["case_id", "mission", *result.sweep.varied, "status", "cvt_battery_energy_J",
            "direct_battery_energy_J", "saving_percent", "direct_feasible", "cvt_mass_kg", "direct_mass_kg",
            "solver_status", "iterations", "solve_s", "run_s", "error"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_cell(r[c]) for c in cols])
    return buf.getvalue()


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def saving_figure(result: SweepResult):
    """saving_percent against the first varied parameter, one line per mission and combination
    of the other varied parameters; None when there is nothing numeric to plot."""
    from matplotlib.figure import Figure

    sw = result.sweep
    if not sw.varied:
        return None
    xkey, others = sw.varied[0], sw.varied[1:]
    rows = result.rows()
    if not all(_numeric(r[xkey]) for r in rows):
        return None
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["mission"], tuple(r[k] for k in others)), []).append(r)
    if not any(r["saving_percent"] is not None for r in rows):
        return None
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.add_subplot()
    colors = {m: f"C{i % 10}" for i, m in enumerate(sw.missions)}
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D", "v", "P", "X"]
    other_combos = list(dict.fromkeys(k[1] for k in groups))
    for (mission, combo), rs in groups.items():
        rs = sorted(rs, key=lambda r: r[xkey])
        x = np.array([r[xkey] for r in rs], dtype=float)
        y = np.array([np.nan if r["saving_percent"] is None else r["saving_percent"] for r in rs], dtype=float)
        j = other_combos.index(combo)
        label = mission + ("" if not others else ", " + ", ".join(f"{k}={_show(v)}" for k, v in zip(others, combo)))
        n_missing = int(np.isnan(y).sum())
        if n_missing:
            label += f" ({n_missing} without a saving)"
        ax.plot(x, y, color=colors[mission], ls=styles[j % len(styles)], marker=markers[j % len(markers)],
                ms=5, lw=1.5, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.text(1.0, 0.0, "break-even ", color="0.4", fontsize=8, ha="right", va="bottom",
            transform=ax.get_yaxis_transform())
    ax.set_xlabel(xkey)
    ax.set_ylabel("battery energy saved by the CVT [%]")
    ax.set_title(f"Sweep {sw.name!r}: CVT against direct drive", fontsize=11)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best" if len(groups) <= 6 else "upper left",
              bbox_to_anchor=None if len(groups) <= 6 else (1.01, 1.0))
    return fig


# ---- running the sweep --------------------------------------------------------------------

def format_progress(record: dict, done: int, total: int) -> str:
    """``[3/18] eod-paper cvt.mass_kg=2.0: saving 21.3 % (2.1 s)``."""
    label = _label(record["mission"], record["values"])
    st = record["status"]
    if st == "ok":
        sv = record["plan"]["saving_percent"]
        what = "saving n/a: direct drive cannot drive all of it" if sv is None else f"saving {sv:.1f} %"
    else:
        msg = record["error"] or ""
        what = ("FAILED" if st == "failed" else "INTERNAL ERROR") + f" {record['error_type']}: " + \
            (msg if len(msg) <= 100 else msg[:97] + "...")
    return f"[{done}/{total}] {label}: {what} ({record['run_s']:.1f} s)"


def _check_out_dir(out: Path, resume: bool) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    if (out / RESULTS).exists() and not resume:
        raise InputError(f"{out / RESULTS} exists: pass --resume to continue that sweep (finished cases "
                         "are skipped), or choose another --out")


def check_run(sweep: Sweep, out_dir, workers: int, resume: bool, scheduler: str | None) -> Path:
    """Validate how a sweep is to run (nothing is written); returns the output folder."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers {workers!r}: must be an integer >= 1")
    if scheduler is not None and workers > 1:
        raise InputError("--workers and --scheduler: give one (the Dask cluster has its own workers)")
    if scheduler is not None:
        try:
            importlib.import_module("distributed")
        except ImportError:
            raise InputError(f"--scheduler {scheduler}: Dask distributed is not installed; {DASK_HINT}") from None
    if out_dir is None:
        if sweep.out_dir is None:
            raise InputError(f"{sweep.source}: no output folder: give out = \"...\" or --out")
        out_dir = sweep.out_dir
    out = Path(out_dir)
    _check_out_dir(out, resume)
    return out


def _dask_client(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise InputError(f"--scheduler {address}: Dask distributed is not installed; {DASK_HINT}") from None
    try:
        return Client(address, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"--scheduler {address}: cannot connect to the Dask scheduler ({e})") from None


# ---- signals ------------------------------------------------------------------------------

class Interrupted(KeyboardInterrupt):
    """The sweep was stopped by SIGINT (exit code 130) or SIGTERM (143); nothing was recorded
    for the cases that were running, and ``--resume`` runs them."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class _StopSignals:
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
        if self.signum is None:
            self.signum = signum
        if self.depth == 0:
            self.check()

    def check(self, again: bool = False) -> None:
        """Raise Interrupted if a signal came, once: a second signal then does not cut short
        the clean-up (killing the workers, releasing the lock), which is bounded.  ``again``
        raises it also when it was raised before and swallowed (by CasADi, inside IPOPT)."""
        if self.signum is not None and (again or not self.raised):
            self.raised = True
            raise Interrupted(self.signum)

    @contextlib.contextmanager
    def deferred(self):
        self.depth += 1
        try:
            yield
        finally:
            self.depth -= 1
        if self.depth == 0:
            self.check()


#: The active _StopSignals of this process (None in worker processes and outside a sweep).
_STOP: _StopSignals | None = None


def _held_signals():
    return _STOP.deferred() if _STOP is not None else contextlib.nullcontext()


def _raise_if_stopped() -> None:
    if _STOP is not None:
        _STOP.check(again=True)


# ---- the lock on the output folder ----------------------------------------------------------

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


class _FolderLock:
    """An exclusive lock on OUT: the file OUT/sweep.lock, locked with ``flock`` (released by the
    kernel when its owner dies, even by SIGKILL) and holding the owner's pid, host and start
    time.  A second sweep into OUT is an InputError naming the running one; a lock file left
    by a dead sweep is taken over (``stale`` is what it held).  Removed when the sweep ends."""

    def __init__(self, out: Path):
        self.path, self.fd, self.stale, self.flock = out / LOCK, None, None, fcntl is not None

    def _fail(self, e: OSError):
        raise InputError(f"{self.path}: cannot create the lock file of the output folder "
                         f"({_os_reason(e)}); --out must be a folder this user can write in") from None

    def _held_by(self) -> str:
        with contextlib.suppress(OSError):
            return self.path.read_text().strip()
        return ""

    def acquire(self) -> _FolderLock:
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
            os.write(self.fd, f"{os.getpid()} {socket.gethostname()} {_utc_now()}\n".encode())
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


# ---- worker processes -----------------------------------------------------------------------

#: Thread pools of the numerical libraries (OpenBLAS, OpenMP, MKL).  Left to themselves each
#: worker starts one spinning thread per core, and N workers on N cores then steal each
#: other's time; like joblib's loky, each worker gets cores // workers threads.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
PR_SET_PDEATHSIG = 1
PARENT_POLL_S = 0.5


@contextlib.contextmanager
def _thread_limits(threads: int):
    """Set the thread-count variables the spawned workers inherit (the user's own settings
    win), and restore this process's environment afterwards."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    try:
        for k in THREAD_ENV:
            os.environ.setdefault(k, str(threads))
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)


def _worker_init(parent_pid: int) -> None:
    """Run in each worker process as it starts: it dies with the sweep (SIGKILL included).

    On Linux the kernel kills it when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``);
    everywhere a watchdog thread exits when it is re-parented.  SIGINT is ignored: the sweep
    process handles Ctrl-C, stops and kills its workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="cvtplan-parent-watch").start()


def _kill_workers(pool) -> None:
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)


def _iterate(tasks, workers: int, client):
    """Yield records as the cases finish, in this process, a process pool or on Dask.

    ``tasks`` is consumed lazily; a pool holds at most 2 tasks per worker at a time.  When the
    consumer stops early (an interrupt, a write that failed) the workers are killed."""
    if client is not None:
        from distributed import as_completed
        futures = client.map(run_case, list(tasks), pure=False)
        try:
            for fut in as_completed(futures, loop=client.loop):
                yield fut.result()
        finally:
            client.cancel(futures)
        return
    tasks = iter(tasks)
    if workers <= 1:
        for t in tasks:
            yield run_case(t)
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    first = list(itertools.islice(tasks, 2 * workers))
    if len(first) <= 1:
        for t in first:
            yield run_case(t)
        return
    n = min(workers, len(first))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    finished = False
    try:
        # the first n submits spawn the workers: a signal then waits until they are started
        # (a worker whose parent stopped half-way through starting it prints a traceback)
        with _thread_limits(max(1, (os.cpu_count() or 1) // n)), _held_signals():
            running = {pool.submit(run_case, t) for t in first}
        while running:
            done, running = wait(running, return_when=FIRST_COMPLETED)
            with _held_signals():
                for t in itertools.islice(tasks, len(done)):
                    running.add(pool.submit(run_case, t))
            for fut in done:
                try:
                    rec = fut.result()
                except BrokenProcessPool as e:
                    _raise_if_stopped()
                    raise RuntimeError(f"a worker process died ({e}); finished cases are kept: "
                                       "run again with --resume") from None
                yield rec
        finished = True
    finally:
        if not finished:
            _kill_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)


# ---- the output set -------------------------------------------------------------------------

def _remove_outputs(out: Path) -> None:
    """Remove an earlier run's summary.csv, sweep.json and saving.png (results.jsonl stays), so
    that a run that fails leaves none rather than a set that disagrees with the journal."""
    for name in OUTPUT_SET:
        try:
            (out / name).unlink()
        except FileNotFoundError:
            pass
        except OSError as e:
            raise InputError(f"{out / name}: cannot remove the previous run's file ({_os_reason(e)})") from None


def _write_set(out: Path, files: dict, stop: _StopSignals | None) -> None:
    """Write ``{name: bytes or writer(path)}`` into OUT as a set: every file to a temporary
    file beside its target first, then all renamed into place with signals held (sweep.json,
    the last, marks a complete set).  A failure removes the temporary files: no file of the
    set is written."""
    tmps: dict = {}
    current = None
    try:
        for name, content in files.items():
            current = name
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=Path(name).suffix, dir=out)
            tmps[name] = tmp
            with os.fdopen(fd, "wb") as f:
                if isinstance(content, bytes):
                    f.write(content)
                else:
                    content(tmp)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, _umask_mode())
        with stop.deferred() if stop is not None else contextlib.nullcontext():
            for name in sorted(tmps, key=lambda n: n == SWEEP_JSON):
                current = name
                os.replace(tmps[name], out / name)
                del tmps[name]
    except OSError as e:
        for name in OUTPUT_SET:  # a rename that failed half-way: none of the set stays
            if name not in tmps:
                with contextlib.suppress(OSError):
                    (out / name).unlink()
        raise InputError(f"{out / current}: cannot write ({_os_reason(e)}); results.jsonl is complete: "
                         "run again with --resume to write the summary") from None
    finally:
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _prepare_out(out: Path) -> bool:
    """Create OUT (and its parents); True if this call created it."""
    if out.is_dir():
        return False
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"output folder {out}: cannot create it ({_os_reason(e)})") from None
    return True


def run_sweep(config, out_dir=None, workers: int = 1, resume: bool = False,
              progress: Callable[[dict, int, int], None] | None = None,
              scheduler: str | None = None) -> SweepResult:
    """Run a sweep: ``config`` a TOML path, a dict (see the module docstring) or a :class:`Sweep`.

    ``out_dir`` defaults to the config's ``out``.  ``progress(record, done, total)`` is called
    in this process after each case run now has been written (``done`` counts resumed cases
    too).  ``scheduler`` is a Dask scheduler address.  Everything is validated before
    anything is written or run.  Raises :class:`Interrupted` (a KeyboardInterrupt) on SIGINT
    or SIGTERM, when called from the main thread; InputError when OUT cannot be written.
    """
    sweep = config if isinstance(config, Sweep) else load_sweep(config)
    out = check_run(sweep, out_dir, workers, resume, scheduler)
    with _StopSignals() as stop:
        created = _prepare_out(out)
        lock = _FolderLock(out)
        try:
            lock.acquire()
        except BaseException:
            if created:
                with contextlib.suppress(OSError):
                    out.rmdir()
            raise
        try:
            _check_out_dir(out, resume)  # again, under the lock
            return _run_locked(sweep, out, workers, resume, progress, scheduler, stop, lock.stale)
        finally:
            lock.release()


def _run_locked(sweep, out, workers, resume, progress, scheduler, stop, stale_lock) -> SweepResult:
    t_start, started_at = time.perf_counter(), _utc_now()
    results_path = out / RESULTS
    cut = _cut_partial_line(results_path) if resume else False
    try:
        previous, unreadable = read_results(results_path) if resume else ({}, 0)
    except OSError as e:
        raise InputError(f"{results_path}: cannot read ({_os_reason(e)})") from None
    _remove_outputs(out)
    done_before = {cid: r for cid, r in previous.items() if r.get("status") in FINAL_STATUSES}
    ids = [c.id for c in sweep.cases]
    records = {cid: done_before[cid] for cid in ids if cid in done_before}
    resumed = len(records)
    options = sweep.plan_options()
    total, ran, complete = len(ids), 0, False
    client = _dask_client(scheduler) if scheduler is not None else None
    writer = _LineWriter(results_path)
    pending = (_task(sweep, c, options) for c in sweep.cases if c.id not in records)
    resume_info = {"partial_line_cut": cut, "unreadable_lines": unreadable,
                   "other_cases_in_results": len(set(previous) - set(ids)), "stale_lock": stale_lock}
    try:
        try:
            for rec in _iterate(pending, workers, client):
                with stop.deferred():
                    writer.write(rec)
                    records[rec["id"]] = rec
                    ran += 1
                if progress is not None:
                    progress(rec, resumed + ran, total)
            complete = True
        finally:
            writer.close()
            if client is not None:
                client.close()
        result = SweepResult(sweep, out, tuple(records.get(cid) for cid in ids), ran, resumed,
                             time.perf_counter() - t_start, complete)
    except RuntimeError:  # a worker died: the finished cases get their summary; exit 1
        result = SweepResult(sweep, out, tuple(records.get(cid) for cid in ids), ran, resumed,
                             time.perf_counter() - t_start, False)
        _write_outputs(result, started_at, workers, scheduler, resume_info, stop)
        raise
    _write_outputs(result, started_at, workers, scheduler, resume_info, stop)
    return result


def _write_outputs(result: SweepResult, started_at: str, workers: int, scheduler, resume_info: dict,
                   stop: _StopSignals | None = None) -> None:
    sw, out = result.sweep, result.out_dir
    files: dict = {SUMMARY: summary_csv(result).encode()}
    fig = saving_figure(result)
    if fig is not None:
        files[FIGURE] = lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight")
    run_s = [r["run_s"] for r in result.records if r and r.get("run_s") is not None]
    data = {
        "name": sw.name,
        "config_file": sw.source,
        "config": sw.raw,
        "base_parameters": sw.base_params.to_dict(),
        "missions": [{"label": k, "name": m.name, "duration_s": m.duration_s, "distance_m": m.distance_m,
                      "samples_sha256": sw.mission_digests[k]} for k, m in sw.missions.items()],
        "grid": sw.grid,
        "varied": list(sw.varied),
        "options": sw.options,
        "cases": [{"id": c.id, "mission": c.mission, "values": c.values, "origin": c.origin} for c in sw.cases],
        "counts": result.counts,
        "complete": result.complete,
        "resume": resume_info,
        "timing": {"started_at": started_at, "finished_at": _utc_now(), "wall_s": result.wall_s,
                   "sum_case_run_s": float(sum(run_s)), "workers": workers, "scheduler": scheduler},
        "failed_cases": [{"id": r["id"], "mission": r["mission"], "values": r["values"], "status": r["status"],
                          "error_type": r["error_type"], "error": r["error"]} for r in result.failed],
        "outputs": {"results": RESULTS, "summary": SUMMARY, "figure": FIGURE if fig is not None else None},
    }
    files[SWEEP_JSON] = to_json_text(data).encode()
    _write_set(out, files, stop)


# ---- the command --------------------------------------------------------------------------

def _report(result: SweepResult) -> str:
    c, sw = result.counts, result.sweep
    lines = [f"Sweep {sw.name!r}: {c['total']} cases: {c['ok']} ok, {c['failed']} failed"
             + (f", {c['error']} internal errors" if c["error"] else "")
             + (f", {c['pending']} not run" if c["pending"] else "")
             + f"; {c['ran']} run now, {c['resumed']} from an earlier run; {result.wall_s:.1f} s"]
    rows = result.rows()
    if len(rows) <= 40:
        head = ["mission", *sw.varied, "saving %", "status"]
        table = [[r["mission"], *(_show(r[k]) if r[k] is not None else "sized" for k in sw.varied),
                  "-" if r["saving_percent"] is None else f"{r['saving_percent']:.2f}", r["status"]]
                 for r in rows]
        widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(head)]
        lines.append("  ".join(h.ljust(wd) for h, wd in zip(head, widths)).rstrip())
        lines += ["  ".join(v.ljust(wd) for v, wd in zip(t, widths)).rstrip() for t in table]
    if result.failed:
        lines.append("Failed cases:")
        for r in result.failed:
            lines.append(f"  {r['id']} {_label(r['mission'], r['values'])}: {r['status']}: "
                         f"{r['error_type']}: {r['error']}")
    out = result.out_dir
    lines.append(f"Wrote {out / RESULTS}, {out / SUMMARY}, {out / SWEEP_JSON}"
                 + (f", {out / FIGURE}" if (out / FIGURE).exists() else ""))
    return "\n".join(lines)


def sweep_command(args) -> int:
    sweep = load_sweep(args.config)
    out = check_run(sweep, args.out, args.workers, args.resume, args.scheduler)

    def progress(rec, done, total):
        print(format_progress(rec, done, total), file=sys.stderr, flush=True)

    if not args.quiet:
        where = f"Dask scheduler {args.scheduler}" if args.scheduler else \
            f"{args.workers} worker process{'es' if args.workers > 1 else ''}" if args.workers > 1 else "this process"
        print(f"cvtplan sweep {sweep.name!r}: {len(sweep.cases)} cases ({len(sweep.missions)} missions); "
              f"running on {where}; writing {out}", file=sys.stderr, flush=True)
    try:
        result = run_sweep(sweep, out, workers=args.workers, resume=args.resume,
                           progress=None if args.quiet else progress, scheduler=args.scheduler)
    except Interrupted as e:
        print(f"cvtplan sweep: interrupted ({signal.Signals(e.signum).name}); the finished cases are in "
              f"{out / RESULTS}: run again with --resume to finish", file=sys.stderr)
        return e.exit_code
    print(_report(result))
    return 1 if result.counts["error"] else 0

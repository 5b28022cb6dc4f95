"""The sweep config of :mod:`cvtplan.ocp.studies.sweep`: reading and checking it (every key, value and
combination, the case count against :data:`MAX_CASES`), the case ids, and the lazily built
case list (:class:`Cases`).  The format is documented in :mod:`cvtplan.ocp.studies.sweep`."""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError, reject_unknown_keys, suggest
from cvtplan.ocp.options import KEYS, option_values, to_plan_options
from cvtplan.ocp.outputs.output import clean
from cvtplan.parameters.params import SECTIONS, Parameters, from_dict, paper_preset, read_toml
from cvtplan.parameters.params import load as load_params

if TYPE_CHECKING:
    from cvtplan.missions.mission import Mission
    from cvtplan.ocp.options import PlanOptions


CONFIG_KEYS = ("name", "out", "params", "missions", "grid", "case", "options")


#: The [options] keys (ocp.options.KEYS; defaults from PlanOptions/SolverOptions).
OPTION_KEYS = KEYS


PARAMETER_KEYS = tuple(f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls))


MISSION_FILE_SUFFIXES = (".csv", ".toml")


#: Grid keys that set a route's own value, not a parameter: each value re-plans every route
#: of ``missions`` with that time budget (:func:`cvtplan.ocp.routes.route.plan_route`); every mission
#: of a sweep with such a key must be a route.
ROUTE_KEYS = ("route.time_budget_s",)


#: The most cases one sweep runs; a bigger grid is an error, counted before anything is built.
MAX_CASES = 100_000


@dataclass(frozen=True)
class Case:
    """One plan to run: a mission and the parameter values set on top of the base."""

    id: str
    mission: str                  # the mission's label, as written in the config
    values: dict                  # {"section.key": value} this case sets (coerced)
    params: Parameters            # the whole parameter set
    origin: str                   # "grid" or "case N" (1-based [[case]] table)

    def label(self) -> str:
        return case_label(self.mission, self.values)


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
    cases: Sequence               # of Case, in run order (built lazily: Cases)
    varied: tuple                 # every key set by the grid or a case, in first-seen order
    raw: dict = field(repr=False, default_factory=dict)  # the config as read (for the echo)

    def plan_options(self) -> PlanOptions:
        """The planner options of every case (:func:`cvtplan.ocp.options.to_plan_options`)."""
        return to_plan_options(self.options)


def show_value(v: object) -> str:
    """A swept value as the config writes it (floats by ``repr``, booleans as TOML)."""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def case_label(mission: str, values: dict) -> str:
    """``eod-paper cvt.mass_kg=2.0 robot.base_mass_kg=80.0``."""
    return " ".join([mission, *(f"{k}={show_value(v)}" for k, v in values.items())])


def _canonical(obj) -> str:
    return json.dumps(clean(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def mission_digest(mission: Mission) -> str:
    """SHA-256 of a mission's samples (times, speeds, grades as little-endian float64; terrains);
    of a route (:class:`cvtplan.missions.route.Route`): of its legs, stops and limits as canonical JSON."""
    from cvtplan.missions.route import Route

    if isinstance(mission, Route):
        d = dataclasses.asdict(mission)
        for k in ("source", "extra", "description"):
            d.pop(k)
        return hashlib.sha256(_canonical(d).encode()).hexdigest()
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


def _build(base: dict, values: dict, where: str, base_dir: Path | None = None) -> Parameters:
    """The base parameter dict with ``values`` set, read as a parameter file would be."""
    d = copy.deepcopy(base)
    for key, value in values.items():
        section, name = key.split(".")
        d.setdefault(section, {})[name] = value
    return from_dict(d, where=where, base_dir=base_dir)


def case_value(case: Case, key: str) -> object:
    """A varied key's value in ``case``: a route key's (:data:`ROUTE_KEYS`) from its values,
    a parameter's from its parameter set."""
    if key in ROUTE_KEYS:
        return case.values.get(key)
    return param_value(case.params, key)


def param_value(params: Parameters, key: str) -> object:
    """The value of ``section.name`` in ``params``."""
    section, name = key.split(".")
    return getattr(getattr(params, section), name)


def _load_missions(labels: list, base_dir: Path, where: str) -> tuple[dict, dict]:
    """Each label's mission, or its route (a built-in route name or a route .toml file)."""
    from cvtplan.missions import builtin_names, load_mission
    from cvtplan.missions.route import builtin_route_names, route_or_none

    missions, digests = {}, {}
    for label in labels:
        if label in missions:
            continue
        path = Path(label)
        try:
            route = route_or_none(label if label in builtin_route_names() else
                                  (path if path.is_absolute() else base_dir / path))
            if route is not None:   # the size cap where the route enters (ocp.routes.route.check_route_size)
                from cvtplan.ocp.routes.route import check_route_size
                check_route_size(route)
                m = route
            elif path.suffix.lower() in MISSION_FILE_SUFFIXES:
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
    """The validated [options] table, every key present (:func:`cvtplan.ocp.options.option_values`)."""
    return option_values(table, where, "options")


def load_sweep(config: str | os.PathLike | dict, base_dir: str | os.PathLike | None = None) -> Sweep:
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
        base_params = from_dict(pv, where=f"{w}[params] ", base_dir=base)
    else:
        raise InputError(f"{w}params = {pv!r}: must be a parameter file path or a table in the parameter schema")
    base_dict = base_params.to_dict()

    # the grid's axes (values checked below, after the cases are counted)
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise InputError(f"{w}grid must be a table ([grid]) of \"section.key\" = [values]")
    axes: dict = {}
    for key, values in _flatten(grid_raw, f"{w}[grid] ").items():
        if key not in ROUTE_KEYS:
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
            vw = f"{w}[grid] value {i + 1} of {len(values)}: "
            if key in ROUTE_KEYS:   # the rule of --time-budget (ocp.options.RULES)
                from cvtplan.ocp.options import check_value
                c = check_value("time_budget_s", v, f"{vw}{key} = {v!r}")
            else:
                c = coerced_value(base_params, key, v, vw, base)
            if c in coerced:
                raise InputError(f"{w}[grid] {key}: value {v!r} is listed twice")
            coerced.append(c)
        grid[key] = coerced
    sections = _section_combinations(base_params, {k: v for k, v in grid.items() if k not in ROUTE_KEYS}, w)

    # explicit cases
    explicit = []
    for n, table in enumerate(case_raw, start=1):
        cw = f"{w}[[case]] {n}: "
        flat = _flatten(table, cw, extra=("mission",))
        mission = flat.pop("mission", None)
        for key in flat:
            _check_param_key(key, cw)
        p = _build(base_dict, flat, cw, base)
        explicit.append((n, mission, {k: param_value(p, k) for k in flat}, p))

    # missions
    all_labels = list(labels or [])
    for _, m, _, _ in explicit:
        if m is not None and m not in all_labels:
            all_labels.append(m)
    missions, digests = _load_missions(all_labels, base, f"{w}missions: ")
    from cvtplan.missions.route import Route
    for key in (k for k in grid if k in ROUTE_KEYS):
        for label in labels or []:
            if not isinstance(missions[label], Route):
                raise InputError(f"{w}[grid] {key}: mission {label!r} is a speed mission (its samples give its "
                                 "time); a time budget applies to routes only (a built-in route name or a route "
                                 ".toml file, docs/missions.md)")

    options = _options(raw.get("options", {}), w)

    cases = Cases(base_params, labels or [], digests, grid, sections, options, explicit)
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


def coerced_value(base: Parameters, key: str, value: object, where: str, base_dir: Path | None = None) -> object:
    """``value`` for ``key`` as the TOML reader coerces it, checked against its section with the
    base's other values (sections are validated one at a time: parameters.params)."""
    section, name = key.split(".")
    d = {"preset": base.preset, section: {**base.to_dict()[section], name: value}}
    return param_value(from_dict(d, where=where, base_dir=base_dir), key)


def _section_combinations(base: Parameters, grid: dict, w: str) -> dict:
    """Every combination of the grid values within each parameter section, validated:
    ``{section: (keys, {values tuple: section object})}``.

    A parameter section validates its own keys only (parameters.params: each section's
    ``__post_init__``; Parameters itself has no check across sections), so a grid of
    1000 x 1000 values in two sections is checked with 2000 builds, not 10^6.
    """
    if "__post_init__" in vars(Parameters):  # pragma: no cover - a cross-section check: every combination
        for combo in itertools.product(*grid.values()):
            values = dict(zip(grid, combo, strict=True))
            _build(base.to_dict(), values, f"{w}[grid] combination "
                   + ", ".join(f"{k} = {show_value(v)}" for k, v in values.items()) + ": ")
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
                table[combo] = dataclasses.replace(obj0, **dict(zip(names, combo, strict=True)))
            except InputError as e:
                values = ", ".join(f"{k} = {show_value(v)}" for k, v in zip(keys, combo, strict=True))
                raise InputError(f"{w}[grid] combination {values}: {e}") from None
        out[section] = (tuple(keys), table)
    return out


class Cases(Sequence):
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
        base_d = clean(base.to_dict())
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
        values = {k: self._grid[k][r] for k, r in zip(self._keys, reversed(idx), strict=True)}
        return self.grid_case(label, values)

    def __iter__(self):
        for label in self._labels:
            if self._n_grid == 0:
                break
            for combo in itertools.product(*self._grid.values()):
                yield self.grid_case(label, dict(zip(self._keys, combo, strict=True)))
        yield from self._explicit

    def grid_case(self, label: str, values: dict) -> Case:
        changes, parts = {}, dict(self._fixed)
        for section, (keys, table) in self._sections.items():
            combo = tuple(values[k] for k in keys)
            changes[section] = table[combo]
            frag = self._frag[section].get(combo)
            if frag is None:
                frag = self._frag[section][combo] = _canonical(_section_dict(changes[section]))
            parts[section] = frag
        params = dataclasses.replace(self._base, **changes) if changes else self._base
        route = {k: v for k, v in values.items() if k in ROUTE_KEYS}
        canon = ('{"mission":' + self._mission_json[label] + ',"options":' + self._opt_json
                 + ',"parameters":{' + ",".join(f'"{s}":{parts[s]}' for s in sorted(parts)) + "}"
                 + (',"route":' + _canonical(route) if route else "") + "}")
        cid = hashlib.sha256(canon.encode()).hexdigest()[:16]
        return Case(cid, label, values, params, self._origin)


def _section_dict(obj) -> dict:
    """One section as Parameters.to_dict() writes it (None, i.e. 'sized', left out)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}

"""The commands other than ``plan`` as library calls, each returning the document its
``--json`` writes (``.to_json()``); ``plan`` is :mod:`cvtplan.ocp.studies.plan_study`.

The command line (``cvtplan/cli/*_command.py``) is these calls plus parsing, printing and
writing; :mod:`cvtplan` exposes them as ``cvtplan.optimize``, ``cvtplan.check``,
``cvtplan.sensitivity``, ``cvtplan.mpc``, ``cvtplan.preview``, ``cvtplan.calibrate`` and
``cvtplan.validate`` (docs/python.md).
"""
from __future__ import annotations

import os
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cvtplan.models import params as P
from cvtplan.models.errors import InputError
from cvtplan.ocp.output import Document, to_json_text


class Report:
    """A library result together with the JSON document its command writes.

    ``result``: what the library computed (an :class:`~cvtplan.ocp.controllers.mpc.MpcResult`,
    a :class:`~cvtplan.ocp.studies.optimize.DesignResult`, ...); its attributes are also the
    report's.  ``data``: the document; :meth:`to_json` its text, as ``--json`` writes it.
    """

    def __init__(self, result: Any, data: dict, mapping: Mapping | None = None, **extra: Any):
        self.result, self.data = result, data
        #: what ``report[key]`` reads (``cvtplan.design()["cvt"]``, ``cvtplan.sensitivity(...)[name]``)
        self.mapping = mapping if mapping is not None else (result if isinstance(result, Mapping) else {})
        for k, v in extra.items():
            setattr(self, k, v)

    def __getitem__(self, key):
        return self.mapping[key]

    def __iter__(self):
        return iter(self.mapping)

    def __len__(self) -> int:
        return len(self.mapping)

    def __contains__(self, key) -> bool:
        return key in self.mapping

    def keys(self):
        return self.mapping.keys()

    def items(self):
        return self.mapping.items()

    def values(self):
        return self.mapping.values()

    def to_dict(self) -> dict:
        return self.data

    def to_json(self) -> str:
        return to_json_text(self.data)

    def __getattr__(self, name: str):
        if name.startswith("__") or name in ("result", "data", "mapping"):
            raise AttributeError(name)
        return getattr(self.result, name)


def _quiet(msg: str) -> None:
    pass


# ------------------------------------------------------------------------------ optimize
def optimize_study(config, progress: Callable[[str], None] | None = None, profiled: bool = False) -> Report:
    """``cvtplan optimize CONFIG``: each powertrain designed at its best (:func:`cvtplan.ocp.studies.optimize.optimize`).

    ``config``: an optimize TOML path or a loaded :class:`DesignConfig`.  Returns a
    :class:`Report` of the :class:`DesignResult`: ``data`` is design.json, ``texts`` the
    optimized-direct.toml and optimized-cvt.toml texts (each checked as ``cvtplan check``
    would: every requirement holds on it, else :class:`NoFeasibleDesign`), ``profiles`` the
    objective through the optimum along each design variable (``profiled=True``: computed,
    and then also in design.json as ``profiles``, as ``--out`` does).
    """
    from cvtplan.ocp.studies import optimize as D

    if not isinstance(config, D.DesignConfig):
        config = D.load_config(config)
    progress = progress or _quiet
    result = D.optimize(config, progress)
    doc = result.to_dict()
    texts = {r: P.to_toml(result.robots_params[r]) for r in D.ROBOTS}
    for r, text in texts.items():   # what a user's `cvtplan check` on the written file computes
        params = P.from_dict(tomllib.loads(text), where=f"optimized-{r}.toml: ")
        chk = D.robot_check(config, r, params, progress)
        if not chk["all_pass"]:
            bad = ", ".join(q["label"] for q in chk["requirements"] if not q["pass"])
            raise D.NoFeasibleDesign(f"{config.path}: the optimised {r} design fails check on {bad}")
    prof = D.profiles(result, progress=progress) if profiled else {}
    if prof:
        doc["profiles"] = prof
    return Report(result, doc, texts=texts, profiles=prof, config=config)


# ------------------------------------------------------------------------------ check
def check_study(config, progress: Callable[[str], None] | None = None) -> Document:
    """``cvtplan check CONFIG``: every requirement's verdict (:func:`cvtplan.ocp.studies.check.run_check`).

    ``config``: a check TOML path or a loaded config.  Returns the document ``check --json``
    writes, a :class:`Document` (a dict): ``["all_pass"]``, ``["requirements"]``.
    """
    from cvtplan.ocp.studies import check as C

    if isinstance(config, (str, os.PathLike)):
        config = C.load_config(Path(config))
    return Document(C.run_check(config, progress or _quiet))


# ------------------------------------------------------------------------------ sensitivity
def sensitivity_document(res, params: P.Parameters, sens) -> dict:
    """The document ``cvtplan sensitivity --json`` writes, from a plan and its sensitivities."""
    from cvtplan.ocp.studies.sensitivity import SKIPPED

    e = res.battery_energy_J
    return {
        "parameters": params.to_dict(),
        "mission": {"name": res.mission.name, "duration_s": res.mission.duration_s,
                    "distance_m": res.mission.distance_m},
        "battery_energy_J": e,
        "sensitivities": {**{s.name: s.derivative_J_per_unit for s in sens},
                          **{name: None for name in SKIPPED}},
        "not_differentiated": dict(SKIPPED),
        "elasticities": {s.name: (s.elasticity / e if e > 0 and s.value != float("inf") else 0.0)
                         for s in sens},
        "values": {s.name: s.value for s in sens},
        "method": "envelope theorem: Lagrangian partial derivatives at the optimum, central differences "
                  "of the re-transcribed problem (sizing loop included)",
        "cvt": res.configs["cvt"].resolved(),
        "direct": res.configs["direct"].resolved(),
    }


def sensitivity_study(res, params: P.Parameters, names: Sequence[str] | None = None,
                      progress: Callable[[str], None] | None = None) -> Report:
    """d(optimal CVT battery energy)/d(parameter) at a plan's optimum (:func:`cvtplan.ocp.studies.sensitivity.sensitivities`).

    Returns a :class:`Report`: ``data`` the sensitivity document, ``sensitivities`` the list
    of :class:`~cvtplan.ocp.studies.sensitivity.Sensitivity`, ``plan`` the plan.
    """
    from cvtplan.ocp.studies.sensitivity import sensitivities

    sens = sensitivities(res, names=list(names) if names is not None else None, progress=progress)
    return Report(res, sensitivity_document(res, params, sens), {x.name: x.derivative_J_per_unit for x in sens},
                  sensitivities=sens, plan=res)


# ------------------------------------------------------------------------------ mpc, preview
def mpc_study(mission, params: P.Parameters, horizon_s: float, step_s: float, options) -> Report:
    """``cvtplan mpc MISSION --horizon-s H --step-s S`` on a speed mission
    (:class:`cvtplan.ocp.controllers.mpc.RecedingHorizon`); ``data`` is mpc.json."""
    from cvtplan.ocp.controllers.mpc import RecedingHorizon

    res = RecedingHorizon(params, horizon_s, step_s, options).run(mission)
    return Report(res, res.to_dict())


def route_mpc_study(route, params: P.Parameters, horizon_m: float, options) -> Report:
    """``cvtplan mpc ROUTE --horizon-m D`` (:func:`cvtplan.ocp.controllers.route_mpc.run_route_mpc`)."""
    from cvtplan.ocp.controllers.route_mpc import run_route_mpc

    res = run_route_mpc(route, params, horizon_m, options)
    return Report(res, res.to_dict())


def preview_study(missions, params: P.Parameters, horizons_s: Sequence[float], step_s: float, dt_s: float,
                  solver, progress: bool = False) -> Report:
    """``cvtplan preview MISSION...``: energy against the preview horizon
    (:func:`cvtplan.ocp.studies.preview.preview_study`); ``data`` is preview.json, ``rows`` its rows."""
    from cvtplan.ocp.controllers.mpc import MpcOptions
    from cvtplan.ocp.studies import preview as PV

    horizons = tuple(horizons_s)
    rows = PV.preview_study(missions, params, horizons, step_s, MpcOptions(dt_s=dt_s, solver=solver),
                            progress=progress)
    data = {"parameters": params.to_dict(), "step_s": step_s, "grid_dt_s": dt_s,
            "horizons_s": list(horizons), "rows": [r.to_dict() for r in rows]}
    return Report(rows, data, rows=rows)


# ------------------------------------------------------------------------------ calibrate, validate
def load_logs(paths) -> list:
    """Mission files with measured current as calibration logs (:func:`cvtplan.ocp.studies.calibrate.log_from_mission`)."""
    from cvtplan.missions import load_mission
    from cvtplan.ocp.studies import calibrate as C

    return [C.log_from_mission(load_mission(p), str(p)) for p in paths]


def calibrate_study(logs, fit: str, params: P.Parameters,
                    progress: Callable[[str], None] | None = None) -> Report:
    """``cvtplan calibrate M.csv... --fit KEYS``: the fit (:func:`cvtplan.ocp.studies.calibrate.calibrate`);
    ``data`` is calibration.json."""
    from cvtplan.ocp.studies import calibrate as C

    logs = load_logs(logs)
    C.check_logs(params, logs)
    keys = C.fit_keys(fit, params, logs)
    cal = C.calibrate(params, logs, keys, progress or _quiet)
    return Report(cal, cal.to_dict())


def validate_study(logs, params_path: str | os.PathLike) -> Report:
    """``cvtplan validate M.csv... --params DIR/calibrated.toml``: each log's charge against
    its terrain's interval (:func:`cvtplan.ocp.studies.calibrate.validate`); ``data`` the document."""
    from cvtplan.ocp.studies import calibrate as C

    if params_path is None:
        raise InputError("params: required: give the calibrated.toml that `cvtplan calibrate --out DIR` wrote "
                         "(its calibration.json beside it holds the prediction intervals)")
    params_path = Path(params_path)
    params = P.load(params_path)
    where = str(params_path.parent / C.CALIBRATION_JSON)
    intervals = C.intervals_from_dict(C.read_calibration_doc(params_path, params), where)
    v = C.validate(params, intervals, load_logs(logs), where)
    return Report(v, {"parameters": params.to_dict(), **v.to_dict()})

"""The commands other than ``plan`` as library calls, each returning the document its
``--json`` writes (``.to_json()``); ``plan`` is :mod:`cvtplan.ocp.studies.plan_study`.

The command line (``cvtplan/cli/*_command.py``) is these calls plus parsing, printing and
writing; :mod:`cvtplan` exposes them as ``cvtplan.optimize``, ``cvtplan.check``,
``cvtplan.sensitivity``, ``cvtplan.mpc``, ``cvtplan.preview``, ``cvtplan.calibrate`` and
``cvtplan.validate`` (docs/python.md).
"""
from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Callable, ItemsView, Iterable, KeysView, Mapping, Sequence, ValuesView
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs.output import Document, to_json_text
from cvtplan.parameters import params as P
from cvtplan.runtime.progress import Progress

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from cvtplan.missions import Mission
    from cvtplan.missions.route import Route
    from cvtplan.models.design import Configuration
    from cvtplan.ocp.controllers.mpc import MpcOptions
    from cvtplan.ocp.formulation.problem import MissionData
    from cvtplan.ocp.options import SolverOptions
    from cvtplan.ocp.outputs.result import PlanResult
    from cvtplan.ocp.routes.route import RouteOptions
    from cvtplan.ocp.studies.calibrate import Log, Validation
    from cvtplan.ocp.studies.check import CheckConfig
    from cvtplan.ocp.studies.optimize import DesignConfig
    from cvtplan.ocp.studies.sensitivity import Sensitivity
    from cvtplan.ocp.verification.quasi_static import Curves


class Report:
    """A library result together with the JSON document its command writes.

    ``result``: what the library computed (an :class:`~cvtplan.ocp.controllers.mpc.MpcResult`,
    a :class:`~cvtplan.ocp.studies.optimize.DesignResult`, ...); its attributes are also the
    report's.  ``data``: the document; :meth:`to_json` its text, as ``--json`` writes it.
    ``mapping``: what ``report[key]``, ``keys()``, ``items()`` read (the two robots of
    ``design``, the derivatives of ``sensitivity``; default the result when it is a mapping).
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

    def keys(self) -> KeysView:
        return self.mapping.keys()

    def items(self) -> ItemsView:
        return self.mapping.items()

    def values(self) -> ValuesView:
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
def optimize_study(config: str | os.PathLike | DesignConfig, progress: Callable[[str], None] | None = None, profiled: bool = False) -> Report:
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
def check_study(config: str | os.PathLike | CheckConfig, progress: Callable[[str], None] | None = None) -> Document:
    """``cvtplan check CONFIG``: every requirement's verdict (:func:`cvtplan.ocp.studies.check.run_check`).

    ``config``: a check TOML path or a loaded config.  Returns the document ``check --json``
    writes, a :class:`Document` (a dict): ``["all_pass"]``, ``["requirements"]``.
    """
    from cvtplan.ocp.studies import check as C

    if isinstance(config, (str, os.PathLike)):
        config = C.load_config(Path(config))
    return Document(C.run_check(config, progress or _quiet))


# ------------------------------------------------------------------------------ sensitivity
def sensitivity_document(res: PlanResult, params: P.Parameters, sens: Sequence[Sensitivity], unused: dict | None = None) -> dict:
    """The document ``cvtplan sensitivity --json`` writes, from a plan and its sensitivities;
    ``unused``: the parameters this robot does not use (listed as not differentiated)."""
    from cvtplan.ocp.studies.sensitivity import SKIPPED

    unused = unused or {}
    e = res.battery_energy_J
    return {
        "parameters": params.to_dict(),
        "mission": {"name": res.mission.name, "duration_s": res.mission.duration_s,
                    "distance_m": res.mission.distance_m},
        "battery_energy_J": e,
        "sensitivities": {**{s.name: s.derivative_J_per_unit for s in sens},
                          **{name: None for name in {**SKIPPED, **unused}}},
        "not_differentiated": {**SKIPPED, **unused},
        "elasticities": {s.name: (s.elasticity / e if e > 0 and s.value != float("inf") else 0.0)
                         for s in sens},
        "values": {s.name: s.value for s in sens},
        "method": "envelope theorem: Lagrangian partial derivatives at the optimum, central differences "
                  "of the re-transcribed problem (sizing loop included)",
        "cvt": res.configs["cvt"].resolved(),
        "direct": res.configs["direct"].resolved(),
    }


def sensitivity_names(params: P.Parameters) -> tuple[list[str], dict]:
    """The parameters ``sensitivity`` differentiates (every one the robot uses) and those it
    leaves out, each with why (listed as "not used", not as a measured zero)."""
    from cvtplan.ocp.studies.sensitivity import parameter_names, unused_parameters

    unused = unused_parameters(params)
    return [n for n in parameter_names(params) if n not in unused], unused


def sensitivity_study(res: PlanResult, params: P.Parameters, names: Sequence[str] | None = None,
                      progress: Callable[[str], None] | None = None) -> Report:
    """d(optimal CVT battery energy)/d(parameter) at a plan's optimum (:func:`cvtplan.ocp.studies.sensitivity.sensitivities`).

    ``names``: the parameters to differentiate (default: every parameter the robot uses;
    the unused ones are listed as not differentiated, not as a measured zero).  Returns a
    :class:`Report`: ``data`` the sensitivity document, ``sensitivities`` the list of
    :class:`~cvtplan.ocp.studies.sensitivity.Sensitivity`, ``unused`` the parameters left
    out and why, ``plan`` the plan.
    """
    from cvtplan.ocp.studies.sensitivity import sensitivities

    chosen, unused = sensitivity_names(params)
    sens = sensitivities(res, names=chosen if names is None else list(names), progress=progress)
    return Report(res, sensitivity_document(res, params, sens, unused),
                  {x.name: x.derivative_J_per_unit for x in sens}, sensitivities=sens, unused=unused, plan=res)


# ------------------------------------------------------------------------------ mpc, preview
def mpc_options(dt_s: float, max_iter: int, progress: Progress | None = None, where: str = "max_iter") -> MpcOptions:
    """The :class:`~cvtplan.ocp.controllers.mpc.MpcOptions` of ``mpc`` and ``preview``: the
    controller's grid ``dt_s`` and the iteration cap per solve (``where`` names it in an error)."""
    from cvtplan.ocp.controllers.mpc import STEP_TOL, MpcOptions
    from cvtplan.ocp.options import SolverOptions

    if max_iter < 1:
        raise InputError(f"{where} {max_iter}: must be >= 1")
    return MpcOptions(dt_s=dt_s, solver=SolverOptions(max_iter=max_iter, tol=STEP_TOL), progress=progress)


def mpc_study(mission: Mission | MissionData, params: P.Parameters, horizon_s: float, step_s: float,
              options: MpcOptions) -> Report:
    """``cvtplan mpc MISSION --horizon-s H --step-s S`` on a speed mission
    (:class:`cvtplan.ocp.controllers.mpc.RecedingHorizon`); ``data`` is mpc.json."""
    from cvtplan.ocp.controllers.mpc import RecedingHorizon

    res = RecedingHorizon(params, horizon_s, step_s, options).run(mission)
    return Report(res, res.to_dict())


def route_mpc_study(route: Route, params: P.Parameters, horizon_m: float, options: RouteOptions | None) -> Report:
    """``cvtplan mpc ROUTE --horizon-m D`` (:func:`cvtplan.ocp.controllers.route_mpc.run_route_mpc`)."""
    from cvtplan.ocp.controllers.route_mpc import run_route_mpc

    res = run_route_mpc(route, params, horizon_m, options)
    return Report(res, res.to_dict())


def preview_study(missions: Sequence[Mission | MissionData], params: P.Parameters, horizons_s: Sequence[float], step_s: float, dt_s: float,
                  solver: SolverOptions, progress: Progress | None = None) -> Report:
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
def load_logs(paths: Iterable[str | os.PathLike]) -> list[Log]:
    """Mission files with measured current as calibration logs (:func:`cvtplan.ocp.studies.calibrate.log_from_mission`)."""
    from cvtplan.missions import load_mission
    from cvtplan.ocp.studies import calibrate as C

    return [C.log_from_mission(load_mission(p), str(p)) for p in paths]


def calibrate_study(logs: Iterable[str | os.PathLike], fit: str, params: P.Parameters,
                    progress: Callable[[str], None] | None = None) -> Report:
    """``cvtplan calibrate M.csv... --fit KEYS``: the fit (:func:`cvtplan.ocp.studies.calibrate.calibrate`);
    ``data`` is calibration.json."""
    from cvtplan.ocp.studies import calibrate as C

    logs = load_logs(logs)
    C.check_logs(params, logs)
    keys = C.fit_keys(fit, params, logs)
    cal = C.calibrate(params, logs, keys, progress or _quiet)
    return Report(cal, cal.to_dict())


def validate_study(logs: Iterable[str | os.PathLike], params_path: str | os.PathLike) -> Report:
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
    return Report(v, validation_document(params, v))


def validation_document(params: P.Parameters, v: Validation) -> dict:
    """The document ``cvtplan validate --json`` writes: the parameters and each log's verdict."""
    return {"parameters": params.to_dict(), **v.to_dict()}


# ------------------------------------------------------------------------------ curves, design
#: Step sizes (m/s) tried for the default speed grid, finest first.
_NICE_STEPS_M_S = (0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)
_DEFAULT_GRID_MAX_INTERVALS = 60


def resolved_entry(cfg: Configuration) -> dict:
    """``mass_kg``, ``motor`` and ``fixed_gear_ratio``, reported for every config (docs/outputs.md)."""
    return cfg.resolved()


def default_speeds(top_speeds_m_s: Sequence[float], design_speed_m_s: float) -> np.ndarray:
    """From standstill to 10 % beyond the faster top speed, on a round step (<= 60 steps)."""
    upper = 1.1 * max(max(top_speeds_m_s), design_speed_m_s)
    for step in _NICE_STEPS_M_S:
        if upper / step <= _DEFAULT_GRID_MAX_INTERVALS:
            break
    n = int(math.ceil(upper / step - 1e-9))
    return np.round(np.arange(n + 1) * step, 10)


def _nulled(values, feasible) -> list:
    """Values as floats, infeasible ones as None (docs/outputs.md: infeasible values are null)."""
    return [float(x) if ok else None for x, ok in zip(np.asarray(values, dtype=float), feasible, strict=True)]


def curves_json(params: P.Parameters, configs: dict, curves: Curves) -> dict:
    """The document ``cvtplan curves --json`` writes (docs/outputs.md)."""
    out = {"parameters": params.to_dict(), "terrain": curves.terrain,
           "speeds_m_s": curves.speeds_m_s}
    keys = {"direct": ("powertrain_efficiency", "motor_efficiency", "battery_power_W", "motor_voltage_V"),
            "cvt": ("powertrain_efficiency", "motor_efficiency", "cvt_ratio", "battery_power_W",
                    "motor_voltage_V")}
    top = {"direct": curves.top_speed_direct_m_s, "cvt": curves.top_speed_cvt_m_s}
    for name, state in (("direct", curves.direct), ("cvt", curves.cvt)):
        feas = [bool(f) for f in state["feasible"]]
        entry = {k: _nulled(state[k], feas) for k in keys[name]}
        entry["feasible"] = feas
        entry.update(resolved_entry(configs[name]))
        entry["top_speed_m_s"] = top[name]
        out[name] = entry
    return out


def curves_study(params: P.Parameters, terrain: str | None = None, speeds_m_s: ArrayLike | None = None,
                 where: str = "terrain", configs: dict | None = None) -> Report:
    """``cvtplan curves``: quasi-static efficiency against speed for both robots (Figs. 2-4).

    ``terrain``: a Table I name (default ``robot.design_terrain``; ``where`` names it in an
    error); ``speeds_m_s``: default :func:`default_speeds`; ``configs``: the two robots when
    already resolved (:func:`cvtplan.models.design.resolve`).  Returns a :class:`Report` of the
    :class:`~cvtplan.ocp.verification.quasi_static.Curves` (``configs`` the two robots); ``data`` is
    ``curves --json``'s document (:func:`curves_json`).
    """
    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import terrain_by_name
    from cvtplan.ocp.verification import quasi_static as Q

    terrain = terrain_by_name(terrain if terrain is not None else params.robot.design_terrain, where)
    configs = resolve(params) if configs is None else configs
    top = (Q.top_speed_m_s(configs["direct"], terrain), Q.top_speed_m_s(configs["cvt"], terrain))
    speeds = default_speeds(top, params.robot.design_speed_m_s) if speeds_m_s is None else \
        np.asarray(speeds_m_s, dtype=float)
    curves = Q.Curves(terrain.name, speeds, Q.steady_state(configs["direct"], terrain, speeds),
                      Q.steady_state(configs["cvt"], terrain, speeds), top[0], top[1])
    return Report(curves, curves_json(params, configs, curves), configs=configs)


def _sizing_dict(cfg, params) -> dict:
    s = cfg.sizing
    return {
        "required_power_W": s.required_power_W,
        "motor_mass_kg": s.motor_mass_kg,
        "gearbox_mass_kg": s.gearbox_mass_kg,
        "motor_count": params.robot.motor_count,
        "robot_mass_kg": s.robot_mass_kg,
        "motor_constant_Nm_per_A": s.motor_constant_Nm_per_A,
        "no_load_current_A": s.no_load_current_A,
        "armature_resistance_ohm": s.armature_resistance_ohm,
        "no_load_speed_rad_s": s.no_load_speed_rad_s,
        "max_efficiency_speed_rad_s": s.max_efficiency_speed_rad_s,
        "fixed_gear_ratio": s.fixed_gear_ratio,
        "iteration_count": s.iteration_count,
        "converged": True,
        "tolerance_kg": params.sizing.tolerance_kg,
        "iterations": [
            {"iteration": k + 1, "required_power_W": it.required_power_W,
             "motor_mass_kg": it.motor_mass_kg, "gearbox_mass_kg": it.gearbox_mass_kg,
             "fixed_gear_ratio": it.fixed_gear_ratio, "robot_mass_kg": it.robot_mass_kg}
            for k, it in enumerate(s.iterations)],
    }


def _settings(params) -> dict:
    return {"design_speed_m_s": params.robot.design_speed_m_s,
            "design_terrain": params.robot.design_terrain,
            "power_basis": params.sizing.power_basis,
            "efficiency_point": params.sizing.efficiency_point,
            "max_voltage_V": params.motor.max_voltage_V,
            "cvt_motor": params.sizing.cvt_motor,
            "motor_given": params.motor.is_given,
            "fixed_gear_given": params.fixed_gear.ratio is not None}


def design_json(params: P.Parameters, configs: dict) -> dict:
    """The document ``cvtplan design --json`` writes (docs/outputs.md)."""
    out = {"parameters": params.to_dict(), "settings": _settings(params)}
    shared = params.sizing.cvt_motor == "shared"
    for name, cfg in configs.items():
        entry = dict(resolved_entry(cfg))
        if name == "cvt" and shared:
            entry["sizing"] = None
            entry["shares_direct_drive_motor"] = True
            entry["cvt_mass_kg"] = params.robot.motor_count * params.cvt.mass_kg
        else:
            entry["sizing"] = _sizing_dict(cfg, params)
            if name == "cvt":
                entry["shares_direct_drive_motor"] = False
        out[name] = entry
    return out


def design_study(params: P.Parameters) -> Report:
    """``cvtplan design``: the two robots by the sizing loop (eqs. 17-26); a :class:`Report`
    that reads as ``{"direct": cfg, "cvt": cfg}``, ``data`` ``design --json``'s document."""
    from cvtplan.models.design import resolve

    configs = resolve(params)
    return Report(configs, design_json(params, configs))

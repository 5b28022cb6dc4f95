"""``cvtplan plan`` as one library call: the plan and what the command adds to it.

:func:`plan_study` plans a speed mission (:func:`cvtplan.ocp.plan.plan`) or a route
(:func:`cvtplan.ocp.routes.route.plan_route`) and adds, on request, what ``cvtplan plan`` adds:

- ``endurance``: how long each robot runs the mission repeated on a full pack
  (:meth:`PlanResult.endurance`);
- ``policy``: the causal ratio table driven over the mission against the optimum
  (:func:`cvtplan.ocp.controllers.policy_eval.compare_with_plan`);
- ``break_even``: the CVT mass and the constant CVT efficiency at which the CVT robot's
  battery energy equals direct drive's (:mod:`cvtplan.ocp.studies.break_even`);
- the saving's interval from a calibration's covariance and prediction intervals, when the
  parameters come from a file with a ``calibration.json`` beside it
  (:mod:`cvtplan.ocp.studies.uncertainty`).

It returns a :class:`PlanReport`, whose :meth:`~PlanReport.to_json` is the plan.json
document that ``cvtplan plan --json`` writes (docs/outputs.md).  The command line is this
call plus parsing, printing and writing (``cvtplan/cli/plan_command.py``).

The work is split in two, :func:`prepare_plan` (every input loaded and checked: a bad input
fails before any planning) and :meth:`PlanJob.run` (the planning), so that the command can
check its inputs before it runs the planner in a worker thread.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cvtplan.messages.errors import InputError
from cvtplan.missions import Mission, load_mission
from cvtplan.missions.route import Route, route_or_none
from cvtplan.parameters.params import Parameters
from cvtplan.parameters.params import load as load_params
from cvtplan.runtime.progress import Progress

if TYPE_CHECKING:
    from cvtplan.ocp.controllers.policy import Policy
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.outputs.result import PlanResult
    from cvtplan.ocp.routes.route import RouteOptions
    from cvtplan.ocp.studies.break_even import BreakEven
    from cvtplan.ocp.studies.calibration_doc import CalibrationDoc

#: The options of a speed mission that a route does not take (a route is meshed in distance),
#: by their keyword in :func:`plan_study`.
SPEED_ONLY = ("endurance", "policy", "break_even")


def resolve_params(params: Parameters | str | os.PathLike | None) -> tuple[Parameters, Path | None]:
    """The parameter set and the file it came from: ``None`` is the paper preset, a path a
    parameter TOML file (docs/parameters.md), a :class:`Parameters` itself (no file)."""
    if isinstance(params, Parameters):
        return params, None
    if params is None:
        return load_params(None), None
    return load_params(params), Path(params)


def resolve_mission(mission: Mission | Route | str | os.PathLike) -> Mission | Route:
    """A mission or a route: given as one, or a built-in name or a file (a TOML file with
    ``[[leg]]`` tables is a route, docs/missions.md)."""
    if isinstance(mission, (Mission, Route)):
        return mission
    route = route_or_none(mission) if isinstance(mission, (str, os.PathLike)) else None
    return route if route is not None else load_mission(mission)


def resolve_policy(policy: Policy | bool | str | os.PathLike | None, params: Parameters) -> Policy | None:
    """The policy ``plan --policy [--policy-file F]`` drives: ``True`` the default table
    (:meth:`Policy.build`), a path a policy.json made from these parameters (checked against
    them before any planning, :meth:`Policy.load`), a :class:`Policy` itself; None or False: none."""
    from cvtplan.ocp.controllers.policy import Policy

    if policy is None or policy is False:
        return None
    if isinstance(policy, Policy):
        return policy
    if policy is True:
        return Policy.build(params)
    return Policy.load(policy, params)


@dataclass(frozen=True, eq=False)
class PlanReport:
    """A plan with what ``cvtplan plan`` adds to it.

    ``result``: the :class:`~cvtplan.ocp.outputs.result.PlanResult` (a speed mission) or the
    :class:`~cvtplan.ocp.routes.route.RouteResult` (a route); every attribute of it is also an
    attribute of the report (``report.battery_energy_J``, ``report.sample(t)``,
    ``report.plot(path)``, ``report.to_csv()``).  ``data``: the plan.json document.
    ``endurance``, ``policy_text`` (the policy's comparison, as printed), ``break_even``
    (the (mass, efficiency) :class:`BreakEven` pair) and ``uncertainty_text`` (the saving
    interval's line, or a note saying why there is none) are None when not asked for.
    """

    result: Any
    data: dict
    endurance: dict | None = None
    policy_text: str | None = None
    break_even: tuple[BreakEven, BreakEven] | None = None
    uncertainty_text: str | None = None

    @property
    def is_route(self) -> bool:
        from cvtplan.ocp.routes.route import RouteResult
        return isinstance(self.result, RouteResult)

    def to_dict(self) -> dict:
        """The plan.json document (docs/outputs.md), as plain Python values."""
        return self.data

    def to_json(self) -> str:
        """The plan.json document as the text ``cvtplan plan --json`` writes."""
        from cvtplan.ocp.outputs.output import to_json_text
        return to_json_text(self.data)

    def __getattr__(self, name: str):
        if name.startswith("__") or name in ("result", "data"):
            raise AttributeError(name)
        return getattr(self.result, name)


@dataclass(frozen=True)
class PlanJob:
    """A plan with every input loaded and checked (:func:`prepare_plan`); :meth:`run` plans."""

    mission: Mission | Route
    params: Parameters
    params_path: Path | None
    options: Any
    endurance: bool = False
    policy: Any = None
    break_even: bool = False
    time_budget_s: float | None = None
    pareto: int = 0
    #: :func:`load_calibration`'s answer: the checked calibration.json, a note, or None
    calibration: Any = None
    progress: Progress | None = None
    #: what plans a speed mission, ``planner(mission, params, options)``: None is
    #: :func:`cvtplan.ocp.plan.plan` (the command line passes the one it names)
    planner: Callable | None = None

    def run(self) -> PlanReport:
        if isinstance(self.mission, Route):
            from cvtplan.ocp.routes.route import plan_route
            res = plan_route(self.mission, self.params, self.options, time_budget_s=self.time_budget_s,
                             pareto_points=self.pareto or 0)
            return PlanReport(res, res.to_dict(), uncertainty_text=route_calibration_note(self.params_path))
        return _plan_mission(self)


def prepare_plan(mission: Mission | Route | str | os.PathLike, params: Parameters | str | os.PathLike | None = None,
                 options: PlanOptions | RouteOptions | None = None, *, endurance: bool = False,
                 policy: Policy | bool | str | os.PathLike | None = None, break_even: bool = False,
                 time_budget_s: float | None = None, pareto: int | None = None, calibration: bool = True,
                 progress: Progress | None = None) -> PlanJob:
    """Load and check every input of :func:`plan_study` (its arguments), plan nothing."""
    m = resolve_mission(mission)
    route = isinstance(m, Route)
    if route:
        given = {"endurance": endurance, "policy": policy, "break_even": break_even}
        for key in SPEED_ONLY:
            if given[key] not in (None, False):
                raise InputError(f"{key}: not for a route ({m.source}): a route is meshed in distance")
    else:
        for key, value in (("time_budget_s", time_budget_s), ("pareto", pareto)):
            if value is not None:
                raise InputError(f"{key}: only for a route ({getattr(m, 'name', m)} is a speed mission)")
    p, path = resolve_params(params)
    if route:
        from cvtplan.ocp.routes.route import RouteOptions
        opts = RouteOptions(progress=progress) if options is None else options
        if not isinstance(opts, RouteOptions):
            raise InputError(f"options: a route takes RouteOptions (cvtplan.ocp.routes.route), not {type(opts).__name__}")
        return PlanJob(m, p, path, opts, time_budget_s=time_budget_s, pareto=pareto or 0, progress=progress)
    from cvtplan.ocp.options import PlanOptions
    opts = PlanOptions(progress=progress) if options is None else options
    if not isinstance(opts, PlanOptions):
        raise InputError(f"options: a speed mission takes PlanOptions, not {type(opts).__name__}")
    pol = resolve_policy(policy, p)   # a policy file from other parameters fails before planning
    cal = load_calibration(path, p) if calibration else None   # a faulty calibration.json too
    return PlanJob(m, p, path, opts, endurance=endurance, policy=pol, break_even=break_even,
                   calibration=cal, progress=progress)


def plan_study(mission: Mission | Route | str | os.PathLike, params: Parameters | str | os.PathLike | None = None,
               options: PlanOptions | RouteOptions | None = None, **kwargs: Any) -> PlanReport:
    """``cvtplan plan`` as one call: :func:`prepare_plan` (same arguments) then :meth:`PlanJob.run`."""
    return prepare_plan(mission, params, options, **kwargs).run()


def _plan_mission(job: PlanJob) -> PlanReport:
    """A speed mission's plan and its additions, in plan.json's order: endurance, policy,
    break_even, saving_interval."""
    from cvtplan.ocp.plan import plan

    mission, params, opts = job.mission, job.params, job.options
    res = (job.planner or plan)(mission, params, opts)
    data = res.to_dict()
    endu = res.endurance() if job.endurance else None
    if endu:
        data["endurance"] = endu
    policy_report = add_plan_policy(res, job.policy, data, job.progress) if job.policy is not None else None
    breaks = plan_break_even(mission, params, opts, res, job.progress) if job.break_even else None
    if breaks:
        from cvtplan.ocp.studies.break_even import break_even_dict
        data["break_even"] = break_even_dict(*breaks)
    uncertainty = saving_interval_entry(job.calibration, res, params, opts, data)
    return PlanReport(res, data, endu, policy_report, breaks, uncertainty)


def add_plan_policy(res: PlanResult, policy: Policy, data: dict, progress: Progress | None = None) -> str:
    """Drive ``policy`` over the plan's mission; put plan.json's ``"policy"`` entry into
    ``data`` and return the comparison's text (printed after the plan's table)."""
    from cvtplan.ocp.controllers.policy_eval import compare_with_plan

    if progress:
        progress("cvtplan: driving the causal policy over the mission")
    cmp_ = compare_with_plan(policy, res)
    data["policy"] = cmp_.to_dict()
    return cmp_.format()


def load_calibration(params_path: str | os.PathLike | None, params: Parameters) -> CalibrationDoc | str | None:
    """The checked calibration.json beside ``--params`` (:func:`cvtplan.ocp.studies.calibration_doc.load`),
    a note (str) when it is of other parameters, None without one; any other fault of the file
    is an InputError naming it, before the plan starts."""
    if not params_path:
        return None
    path = Path(params_path)
    if not (path.parent / "calibration.json").is_file():
        return None
    from cvtplan.ocp.studies import calibration_doc
    try:
        return calibration_doc.load(path, params)
    except calibration_doc.CalibrationMismatch:
        return (f"note: {path.parent / 'calibration.json'} is for other parameters than --params {path} (this file "
                "was edited since, or comes from elsewhere): no saving interval from it")


def saving_interval_entry(calibration: CalibrationDoc | str | None, res: PlanResult, params: Parameters,
                          opts: PlanOptions, data: dict) -> str | None:
    """With a calibrated parameter file (calibration.json beside it), the saving's interval
    from the calibration's covariance and prediction intervals (:mod:`cvtplan.ocp.studies.uncertainty`):
    into plan.json's ``saving_interval`` and lines under the table.  None without a calibration."""
    if calibration is None or isinstance(calibration, str):
        return calibration
    from cvtplan.ocp.studies.uncertainty import saving_interval
    if res.saving_percent is None:
        return f"note: no saving interval from the calibration: {res.saving_note}"
    iv = saving_interval(res, params, calibration, opts)
    if iv is None:
        return (f"note: {calibration.path} has no covariance (an older calibration): no saving interval")
    data["saving_interval"] = iv.to_dict()
    return iv.text()


def route_calibration_note(params_path: str | os.PathLike | None) -> str | None:
    """With a calibrated parameter file (calibration.json beside ``--params``), why a route's
    plan gives no saving interval, where a speed mission's plan would: the interval is the
    saving linearised over the fit's covariance by re-planning with each key moved
    (docs/calibrate.md, "The verdict's uncertainty"), and that is built for speed missions
    only.  None without a calibration."""
    if not params_path or not (Path(params_path).parent / "calibration.json").is_file():
        return None
    return ("note: no saving interval from the calibration: the interval from calibration.json's covariance "
            "is computed for speed missions only, not yet for routes")


def plan_break_even(mission: Mission, params: Parameters, opts: PlanOptions, res: PlanResult,
                    progress: Progress | None = None) -> tuple[BreakEven, BreakEven]:
    """The break-even CVT mass and constant CVT efficiency (ocp.studies.break_even), with progress."""
    from cvtplan.ocp.studies.break_even import break_even_cvt_efficiency, break_even_cvt_mass_kg

    if progress:
        progress("cvtplan: break-even CVT mass (one plan per trial mass)")
    mass = break_even_cvt_mass_kg(mission, params, opts, base=res)
    if progress:
        progress("cvtplan: break-even constant CVT efficiency (one plan per trial efficiency)")
    eff = break_even_cvt_efficiency(mission, params, opts, base=res)
    return mass, eff


"""The functions behind :mod:`cvtplan`: one call per command, each a thin, documented hand-off
to the library (models, missions, ocp), returning a result whose ``.to_json()`` is the JSON
document that the command's ``--json`` writes (docs/python.md).  The command line
(``cvtplan/cli``) runs the same library calls."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from cvtplan.messages.errors import ConvergenceError, InfeasibleError, InputError
from cvtplan.missions import Mission, load_mission
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.outputs.result import PlanResult
from cvtplan.parameters.params import Parameters, paper_preset
from cvtplan.parameters.params import load as _load_params
from cvtplan.runtime import interrupts

__all__ = ["plan", "PlanOptions", "PlanResult", "SolverOptions", "load_mission", "Mission",
           "load_params", "paper_preset", "Parameters", "design", "curves", "sensitivity",
           "run_sweep", "sweep", "check", "optimize", "mpc", "preview", "calibrate", "validate", "policy", "reproduce",
           "InputError", "InfeasibleError", "ConvergenceError"]


def load_params(path: str | os.PathLike | None = None) -> Parameters:
    """A parameter TOML file (docs/parameters.md); ``None`` gives the paper preset."""
    return _load_params(path)


def _params(params: Parameters | str | os.PathLike | None) -> Parameters:
    return params if isinstance(params, Parameters) else _load_params(params)


def design(params: Parameters | str | os.PathLike | None = None):
    """``cvtplan design``: the two robots a parameter set resolves to, by the sizing loop (eqs. 17-26).

    Returns a report that reads as ``{"direct": ..., "cvt": ...}``: each
    :class:`~models.design.Configuration` carries its mass, motor, fixed gear and, when
    sized, the loop's iterations (``cfg.sizing``); ``.to_json()`` is ``design --json``'s document.
    """
    from cvtplan.ocp.studies.commands import design_study
    return design_study(_params(params))


def curves(params: Parameters | str | os.PathLike | None = None, terrain: str | None = None,
           speeds_m_s=None):
    """``cvtplan curves``: quasi-static efficiency against speed for both robots (Figs. 2-4).

    ``terrain``: a Table I name (default: ``robot.design_terrain``).  ``speeds_m_s``
    (default: 0 to 10 % past the faster top speed) gives the speeds; infeasible speeds are
    marked in each robot's ``"feasible"`` array.  The CVT ratio at each speed is the
    pointwise optimum (:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio`).  Returns a report of
    the :class:`~cvtplan.ocp.verification.quasi_static.Curves` (``c.cvt["cvt_ratio"]``, ...); ``.to_json()``
    is ``curves --json``'s document.
    """
    from cvtplan.ocp.studies.commands import curves_study
    return curves_study(_params(params), terrain, speeds_m_s)


def plan(mission, params: Parameters | str | os.PathLike | None = None, options=None, *,
         endurance: bool = False, policy=None, break_even: bool = False, time_budget_s: float | None = None,
         pareto: int | None = None, calibration: bool = True, progress: bool = False):
    """``cvtplan plan MISSION``: the optimal CVT schedule against direct drive.

    ``mission``: a built-in name, a mission or route file, a :class:`Mission` or a route.
    ``params``: a :class:`Parameters`, a parameter TOML path or None (the paper preset).
    ``options``: :class:`PlanOptions` (a speed mission) or ``RouteOptions`` (a route).
    ``endurance``, ``policy`` (True, a policy.json path or a ``Policy``) and ``break_even``
    add what ``--endurance``, ``--policy [--policy-file F]`` and ``--break-even`` add;
    ``time_budget_s`` and ``pareto`` are ``--time-budget`` and ``--pareto`` of a route.  When
    ``params`` is a file with a calibration.json beside it (``calibration=True``), the
    saving's interval is added as the command adds it.

    Returns a :class:`~cvtplan.ocp.studies.plan_study.PlanReport`: every attribute of the
    :class:`PlanResult` (or route result) is one of it (``res.battery_energy_J``,
    ``res.sample(t)``, ``res.plot(path)``, ``res.to_csv()``); ``res.to_json()`` is the
    plan.json document of ``cvtplan plan --json``.
    """
    from cvtplan.ocp.studies.plan_study import plan_study
    return plan_study(mission, params, options, endurance=endurance, policy=policy, break_even=break_even,
                      time_budget_s=time_budget_s, pareto=pareto, calibration=calibration, progress=_say(progress))


def sensitivity(mission, params: Parameters | str | os.PathLike | None = None, options=None, *,
                names: list[str] | None = None, progress: bool = False):
    """``cvtplan sensitivity MISSION``: d(optimal CVT battery energy)/d(parameter), J per unit.

    By the envelope theorem at the plan's optimum, sizing loop included
    (:func:`cvtplan.ocp.studies.sensitivity.sensitivities`).  ``mission``: what :func:`plan`
    takes (then planned with ``params`` and ``options``) or a plan already made (its own
    parameters are used).  ``names`` restricts it to some parameters (default: all).
    Returns a report that reads as ``{"section.key": derivative}``; ``.to_json()`` is
    ``sensitivity --json``'s document (with ``names``, only those keys are differentiated).
    """
    from cvtplan.ocp.studies.commands import sensitivity_study
    from cvtplan.ocp.studies.plan_study import PlanReport

    if isinstance(mission, PlanReport):
        mission = mission.result
    if isinstance(mission, PlanResult):
        res = mission
    else:
        res = plan(mission, params, options if options is not None else PlanOptions(progress=_say(progress))).result
    say = (lambda name: print(f"  {name}", file=sys.stderr, flush=True)) if progress else None
    return sensitivity_study(res, res.params, names, say)


def run_sweep(config, out_dir: str | os.PathLike | None = None, workers: int = 1, resume: bool = False,
              progress=None, scheduler: str | None = None):
    """Plan every case of a sweep file (docs/sweep.md); see :func:`cvtplan.ocp.studies.sweep.run_sweep`."""
    from cvtplan.ocp.studies.sweep import run_sweep as _run
    return _run(config, out_dir, workers=workers, resume=resume, progress=progress, scheduler=scheduler)


def sweep(config, out_dir: str | os.PathLike | None = None, *, workers: int = 1, resume: bool = False,
          progress=None, scheduler: str | None = None):
    """``cvtplan sweep CONFIG``: :func:`run_sweep`; the result's ``.to_json()`` is the sweep.json
    it wrote into the output folder (``.rows()`` the summary.csv rows)."""
    return run_sweep(config, out_dir, workers=workers, resume=resume, progress=progress, scheduler=scheduler)


def _say(progress: bool):
    """The progress callback of ``progress=True``: the command line's printer (stderr)."""
    return interrupts.say if progress else None


def check(config: str | os.PathLike, *, progress: bool = False) -> dict:
    """``cvtplan check CONFIG``: evaluate a design-check file (docs/check.md).

    Returns the document ``cvtplan check --json`` writes, a dict with ``.to_json()``:
    ``result["all_pass"]`` says whether every requirement holds; each entry of
    ``result["requirements"]`` has its value, margin and ``pass``.
    """
    import dataclasses

    from cvtplan.ocp.studies.check import load_config
    from cvtplan.ocp.studies.commands import check_study
    cfg = load_config(Path(config))
    if progress:
        cfg = dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner, progress=interrupts.say))
    return check_study(cfg, (lambda msg: print(msg, file=sys.stderr, flush=True)) if progress else None)


def optimize(config: str | os.PathLike, *, profiles: bool = False, progress: bool = False):
    """``cvtplan optimize CONFIG``: each powertrain designed at its best for a mission mix
    under design requirements (docs/optimize.md).

    Returns a report of the design result: ``.to_json()`` is design.json (``optimize --json``;
    with ``profiles=True`` it also holds the ``profiles`` that ``--out`` computes for
    design.png), ``.texts`` the optimized-direct.toml and optimized-cvt.toml texts.
    """
    from cvtplan.ocp.studies.commands import optimize_study
    return optimize_study(config, _say(progress), profiles)


def mpc(mission, params: Parameters | str | os.PathLike | None = None, *, horizon_s: float | None = None,
        horizon_m: float | None = None, step_s: float = 0.5, dt_s: float = 0.5, max_iter: int = 3000,
        progress: bool = False):
    """``cvtplan mpc MISSION``: the planner as a receding-horizon controller (docs/mpc.md).

    A speed mission takes ``horizon_s`` (the preview, s), ``step_s`` (the part of each plan
    applied) and ``dt_s`` (the controller's grid); a route takes ``horizon_m`` (the preview
    distance, m).  ``max_iter``: the iteration cap per solve.  Returns a report of the MPC
    result whose ``.to_json()`` is mpc.json (``mpc --json``).
    """
    from cvtplan.missions.route import Route
    from cvtplan.ocp.controllers.mpc import check_horizon
    from cvtplan.ocp.studies.commands import mpc_options, mpc_study, route_mpc_study
    from cvtplan.ocp.studies.plan_study import resolve_mission

    m = resolve_mission(mission)
    if max_iter < 1:
        raise InputError(f"max_iter {max_iter}: must be >= 1")
    if isinstance(m, Route):
        from cvtplan.ocp.controllers.route_mpc import check_horizon_m
        from cvtplan.ocp.routes.route import RouteOptions
        if horizon_s is not None:
            raise InputError(f"horizon_s: not for a route ({m.source}): give the preview in metres, horizon_m")
        if horizon_m is None:
            raise InputError(f"horizon_m: required for a route ({m.source}): the preview distance in metres")
        return route_mpc_study(m, _params(params), check_horizon_m(horizon_m),
                               RouteOptions(progress=_say(progress), solver=SolverOptions(max_iter=max_iter)))
    if horizon_m is not None:
        raise InputError(f"horizon_m: for a route; {m.name} is a speed mission: give horizon_s")
    if horizon_s is None:
        raise InputError("horizon_s: required for a speed mission: the preview horizon in seconds")
    opts = mpc_options(dt_s, max_iter, _say(progress))
    check_horizon(horizon_s, step_s, dt_s)
    return mpc_study(m, _params(params), horizon_s, step_s, opts)


def preview(missions, params: Parameters | str | os.PathLike | None = None, *, horizons_s=(2.0, 5.0, 10.0, 30.0),
            step_s: float = 0.5, dt_s: float = 0.5, max_iter: int = 3000, progress: bool = False):
    """``cvtplan preview MISSION...``: battery energy against the preview horizon (docs/mpc.md).

    ``missions``: a list of what :func:`plan` takes (speed missions).  Returns a report whose
    ``.rows`` are the table's rows and ``.to_json()`` is preview.json (``preview --json``).
    """
    from cvtplan.ocp.controllers.mpc import check_horizon
    from cvtplan.ocp.studies.commands import mpc_options, preview_study

    opts = mpc_options(dt_s, max_iter, _say(progress))
    horizons = tuple(float(h) for h in horizons_s)
    if not horizons:
        raise InputError("horizons_s: give at least one horizon in seconds")
    for h in horizons:
        check_horizon(h, step_s, dt_s, "horizons_s")
    p = _params(params)
    ms = [m if isinstance(m, Mission) else load_mission(m) for m in missions]
    return preview_study(ms, p, horizons, step_s, opts.dt_s, opts.solver, progress=_say(progress))


def calibrate(logs, fit: str, params: Parameters | str | os.PathLike | None = None, *, progress: bool = False):
    """``cvtplan calibrate M.csv... --fit KEYS``: parameter keys fitted to logs' measured motor
    current (docs/calibrate.md).  ``logs``: mission files with measured current; ``fit``: the
    keys, comma-separated, or ``"terrain"``.  Returns a report of the calibration whose
    ``.to_json()`` is calibration.json (``calibrate --json``)."""
    from cvtplan.ocp.studies.commands import calibrate_study
    return calibrate_study(list(logs), fit, _params(params), _say(progress))


def validate(logs, params: str | os.PathLike):
    """``cvtplan validate M.csv... --params DIR/calibrated.toml``: each log's measured charge
    against its terrain's prediction interval (from the calibration.json beside ``params``).
    Returns a report whose ``.to_json()`` is ``validate --json``'s document and
    ``.all_inside`` says whether every log is inside."""
    from cvtplan.ocp.studies.commands import validate_study
    return validate_study(list(logs), params)


def policy(params: Parameters | str | os.PathLike | None = None, *, speeds=None, forces=None):
    """``cvtplan policy``: the battery-optimal CVT ratio tabulated against wheel speed and
    traction force, for a controller (docs/policy.md).

    ``speeds`` / ``forces``: None (the default grid), a node count, or the nodes (strictly
    increasing; speeds from 0), as ``--speeds`` / ``--forces``.  Returns the
    :class:`~cvtplan.ocp.controllers.policy.Policy`: ``.to_json()`` is policy.json,
    ``.to_csv()`` policy.csv, ``.to_c_header()`` policy.h, ``.write(dir)`` all three.
    """
    from cvtplan.ocp.controllers.policy import (
        DEFAULT_FORCE_POINTS,
        DEFAULT_SPEED_POINTS,
        Policy,
        cvt_configuration,
        default_forces,
        default_speeds,
        parse_axis,
    )

    def text(axis):
        if axis is None or isinstance(axis, str):
            return axis
        if isinstance(axis, int):
            return str(axis)
        return ",".join(repr(float(x)) for x in axis)

    p = _params(params)
    cfg = cvt_configuration(p)
    s = parse_axis(text(speeds), "speeds", "m/s",
                   lambda n: default_speeds(cfg, DEFAULT_SPEED_POINTS if n is None else n), nonnegative=True)
    f = parse_axis(text(forces), "forces", "N",
                   lambda n: default_forces(cfg, DEFAULT_FORCE_POINTS if n is None else n))
    return Policy.build(p, s, f)


def reproduce(params: Parameters | str | os.PathLike | None = None, *, progress: bool = False):
    """``cvtplan reproduce``: every figure and claim of the paper, nothing written.

    Returns a report of the claims (each with paper value, computed value, unit, status):
    ``.to_json()`` is reproduction.json, ``.markdown`` reproduction.md, ``.figures`` the
    matplotlib figures by file name (``reproduce --out DIR`` saves them as PNG).
    """
    from cvtplan.ocp.studies import reproduction_report
    from cvtplan.ocp.studies.commands import Report

    claims, figs, doc, report = reproduction_report.reproduction(
        _params(params), (lambda msg: print(f"reproduce: {msg}", file=sys.stderr, flush=True)) if progress
        else (lambda msg: None))
    return Report(claims, doc, figures=figs, markdown=report, claims=claims)

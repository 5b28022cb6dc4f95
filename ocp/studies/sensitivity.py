"""Sensitivity of the optimal CVT battery energy to every parameter.

By the envelope theorem, at an optimum of  min f(x; p)  s.t.  g(x; p) in [lbg, ubg],
lbx(p) <= x <= ubx(p),  the derivative of the optimal value is the partial derivative of
the Lagrangian at the fixed primal-dual solution:

    dV/dp = df/dp + lam_g' dg/dp - sum_i lam_x,i d(bound_i)/dp,

where bound_i is the upper bound where lam_x,i > 0 and the lower bound where it is < 0.
The partials are central differences of the *re-transcribed* problem evaluated at the
optimal x (no re-solve): each perturbed parameter set is resolved again (the sizing loop
included, so a heavier base mass also means bigger motors), the mission data recomputed,
and f, g and the bounds re-evaluated.  This is exact to the difference step for smooth
dependence and costs two NLP builds per parameter instead of two solves.  Tests check it
against re-solved finite differences.

Motor constants and the fixed gear ratio that the sizing loop chose are perturbed as a
given motor (the other constants pinned at their sized values); a limit that is
infinite (no limit) has sensitivity 0; an integer count is differenced by one unit.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.models.design import resolve
from cvtplan.ocp.formulation.problem import RatioProblem, point_data
from cvtplan.ocp.formulation.transcription import transcribe
from cvtplan.ocp.plan import initial_ratio
from cvtplan.parameters.params import MOTOR_CONSTANT_KEYS, SECTIONS, FixedGearParams, MotorSection, Parameters

if TYPE_CHECKING:
    from cvtplan.ocp.outputs.result import PlanResult

#: Parameters not differentiated, and why (reported as null in the JSON).
SKIPPED = {
    "robot.standstill_speed_m_s": "a threshold: the energy jumps where a sample crosses it",
    "robot.regenerative_braking": "not a number (true/false)",
    "robot.turning": "not a number (true/false)",
    "robot.turning_law": "not a number (a choice)",
    "robot.side_rolling_resistance": "not a number (true/false)",
    "robot.design_terrain": "not a number (a terrain name)",
    "robot.motor_count": "an integer that changes the drive's structure (one motor per side)",
    "sizing.power_basis": "not a number (a choice)",
    "sizing.efficiency_point": "not a number (a choice)",
    "sizing.cvt_motor": "not a number (a choice)",
    "sizing.max_iterations": "a numerical setting of the sizing loop, not of the robot",
    "sizing.tolerance_kg": "a numerical setting of the sizing loop, not of the robot",
    "battery.unit_mass_kg": "does not enter the plan (both robots carry the same pack)",
    "cvt.efficiency_model": "not a number (a choice)",
    "cvt.efficiency_table": "not a number (a file)",
}


def unused_parameters(params: Parameters) -> dict[str, str]:
    """Parameters the model of ``params`` does not use, and why: their derivative is zero
    because nothing depends on them, which a table of sensitivities must not present as a
    measured zero.  ``cvt.efficiency`` enters only ``cvt.efficiency_model = "constant"``
    (models.transmission.cvt_efficiency: "paper" is eq. 5's law, "table" the CSV);
    ``robot.track_width_m`` only the skid-steer turning load of ``robot.turning = true``
    (models.powertrain.side_operating_points).  Tests check that perturbing each leaves the
    planner's NLP unchanged."""
    out = {}
    if params.cvt.efficiency_model != "constant":
        out["cvt.efficiency"] = (f"not used: cvt.efficiency_model = {params.cvt.efficiency_model!r} "
                                 "(only the 'constant' model reads it)")
    if not params.robot.turning:
        out["robot.track_width_m"] = "not used: robot.turning = false (only the turning load reads it)"
    return out


@dataclass(frozen=True)
class Sensitivity:
    name: str
    value: float
    derivative_J_per_unit: float

    @property
    def elasticity(self) -> float:
        """Percent change of the energy per percent change of the parameter."""
        return self.value * self.derivative_J_per_unit


def pinned_parameters(params: Parameters, res: PlanResult) -> Parameters:
    """The parameter set with the sized motor and gear written in as given values."""
    cfg = res.configs["cvt"]
    m = cfg.motor
    motor = dataclasses.replace(params.motor, **{k: getattr(m, k) for k in MOTOR_CONSTANT_KEYS})
    return params.replace(motor=motor, fixed_gear=FixedGearParams(cfg.fixed_gear_ratio))


def parameter_names(params: Parameters) -> list[str]:
    out = []
    for section in SECTIONS:
        for f in fields(SECTIONS[section]):
            name = f"{section}.{f.name}"
            if name in SKIPPED:
                continue
            out.append(name)
    return out


def _value(params: Parameters, name: str):
    section, key = name.split(".")
    return getattr(getattr(params, section), key)


def _lagrangian(params: Parameters, res, x, lam_x, lam_g, sign_bounds):
    """f + lam_g' g at x, and the active bounds, for the problem built from ``params``."""
    cfg = resolve(params)["cvt"]
    pts = point_data(cfg, res.mission, res.scheme.tau)
    sol = res.nlp_solution
    x0 = initial_ratio(cfg, res.mission, sol.given_initial_ratio)
    # the NLP plan solved: its end rows where it had them (NlpSolution.end_rows)
    tr = transcribe(RatioProblem(cfg, end_limits=sol.end_rows is not None), res.scheme, pts, sol.energy_scale_J,
                    sol.rate_regularisation, x0, end_intervals=sol.end_rows)
    fg = ca.Function("fg", [tr.nlp["x"]], [tr.nlp["f"], tr.nlp["g"]])
    f, g = fg(x)
    active = np.where(sign_bounds > 0, tr.ubx, tr.lbx)
    # constraint rows whose bounds are parameters (the ratio-rate row): lam_g' g - lam_g' bound
    g_bound = np.where(lam_g > 0, tr.ubg, tr.lbg)
    g_bound = np.where(np.isfinite(g_bound) & (lam_g != 0), g_bound, 0.0)
    return float(f) + float(np.dot(lam_g, np.asarray(g).ravel() - g_bound)), active


def sensitivities(res: PlanResult, names: Sequence[str] | None = None, rel_step: float = 1e-4, progress: Callable[[str], None] | None = None) -> list[Sensitivity]:
    """d(optimal CVT battery energy)/d(parameter) for a solved plan ``res``."""
    if res.nlp_solution is None:
        raise ValueError("the plan result carries no NLP solution")
    base = res.params
    sol = res.nlp_solution
    x, lam_x, lam_g = sol.x, sol.lam_x, sol.lam_g
    sign = np.sign(lam_x)
    pinned = pinned_parameters(base, res)
    out = []
    for name in names or parameter_names(base):
        value = _value(base, name)
        use = base
        section, key = name.split(".")
        if value is None:  # sized motor constant or fixed gear: perturb as a given value
            use = pinned
            value = _value(pinned, name)
        if section == "motor" and key in MOTOR_CONSTANT_KEYS:
            use = pinned
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            continue
        if not math.isfinite(value):
            out.append(Sensitivity(name, float(value), 0.0))
            continue
        # integers (battery.count): a difference of one unit on either side
        step = 1 if isinstance(value, int) else rel_step * max(abs(value), 1e-3)
        if progress:
            progress(name)
        try:  # at the upper edge of the allowed range (cvt.efficiency = 1): backward difference
            lp, bp = _lagrangian(use.with_values({name: value + step}), res, x, lam_x, lam_g, sign)
            upper = True
        except InputError:
            lp, bp = _lagrangian(use.with_values({name: value}), res, x, lam_x, lam_g, sign)
            upper = False
        try:  # central difference, or forward at the edge of the allowed range (e.g. 0 W)
            lm, bm = _lagrangian(use.with_values({name: value - step}), res, x, lam_x, lam_g, sign)
            width = (2 if upper else 1) * step
        except InputError:
            lm, bm = _lagrangian(use.with_values({name: value}), res, x, lam_x, lam_g, sign)
            width = step
        with np.errstate(invalid="ignore"):
            db = np.where(lam_x != 0, (bp - bm) / width, 0.0)
        db = np.where(np.isfinite(db), db, 0.0)
        dv = (lp - lm) / width - float(np.dot(lam_x, db))
        out.append(Sensitivity(name, float(value), dv * sol.energy_scale_J))
    return out


__all__ = ["Sensitivity", "sensitivities", "parameter_names", "unused_parameters", "MotorSection"]

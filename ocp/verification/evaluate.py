"""Exact evaluation of a ratio schedule on the collocation points (numpy, no CasADi).

Used for the direct-drive robot (ratio 1, no CVT), for the quasi-static bound, for the
initial guess, and for the schedules' values at the collocation points with the exact
Peukert law (the NLP's objective carries a tiny smoothing, see :mod:`cvtplan.ocp.formulation.problem`).
The energies a command reports are not this quadrature's but the dense check's integral
(:mod:`cvtplan.ocp.verification.verify`; :func:`cvtplan.ocp.plan.plan` puts them in the Evaluation it
returns): one evaluation of every schedule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.ocp.formulation.collocation import CollocationScheme
from cvtplan.ocp.formulation.problem import PointData

#: Relative tolerance of every "within a limit" test on a plan: a motor voltage or current
#: ``x`` is within its maximum ``L`` when ``x <= L (1 + LIMIT_REL_TOL)``.  The NLP states
#: the limits as rows scaled to order one, ``(V - V_max) / V_max <= 0`` and the current
#: epigraph in units of 10 A (:mod:`cvtplan.ocp.formulation.problem`), and IPOPT reports success for a point
#: whose scaled violation is at most its ``acceptable_constr_viol_tol`` (set to this same
#: 1e-6 in :mod:`cvtplan.ocp.solvers.solve`; a fully converged solve meets ``tol`` = 1e-8).  So an
#: optimal schedule that rides a limit may end up to 1e-6 of it above the limit (29 uV
#: on 28.8 V), which is numerical noise, not a violation.  The feasibility test here, the
#: plan's table and plan.json (:class:`cvtplan.ocp.outputs.result.PlanResult`) and ``cvtplan check`` all
#: use this one number; reported peaks within it above a limit are reported as the limit
#: (:func:`at_limit`).
LIMIT_REL_TOL = 1e-6


def within_limit(value, limit):
    """``value <= limit`` to :data:`LIMIT_REL_TOL` (elementwise; an infinite limit always holds)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(value, float) <= np.asarray(limit, float) * (1.0 + LIMIT_REL_TOL)


def at_limit(value: float, limit: float) -> float:
    """A peak as reported: ``limit`` when ``value`` is above it but within :data:`LIMIT_REL_TOL`
    (the schedule rides the limit), else ``value`` unchanged."""
    value = float(value)
    return float(limit) if value > limit and bool(within_limit(value, limit)) else value


@dataclass(frozen=True)
class Evaluation:
    """Physics at every collocation point (arrays of shape (d, N)) and the energies."""

    ratio: np.ndarray
    quantities: dict
    feasible: np.ndarray            # per point: within voltage and current limits (LIMIT_REL_TOL)
    battery_energy_J: float         # Peukert state-of-charge energy (eqs. 14-16, rate form)
    electrical_energy_J: float      # integral of battery power
    track_energy_J: float           # integral of positive traction power
    weights_s: np.ndarray           # quadrature weights B_j h_k, (d, N)
    initial_rotor_energy_J: float   # the rotors' kinetic energy at the start (reported only)
    interval_battery_J: np.ndarray  # (N,) per-interval state-of-charge energy (masked)
    interval_electrical_J: np.ndarray


def quadrature_weights(scheme: CollocationScheme, pts: PointData) -> np.ndarray:
    return scheme.B[:, None] * pts.interval_s[None, :]


def evaluate(cfg: Configuration, scheme: CollocationScheme, pts: PointData, ratio, rate=0.0,
             inertia=True, mask=None, initial_ratio=None) -> Evaluation:
    """Evaluate ``ratio`` (shape (d, N) or scalar) and ``rate`` (per interval or scalar).

    ``inertia=False`` drops the rotor-inertia term (the quasi-static bound).  ``mask``
    (bool, (d, N)) limits the energy sums to those points (the drivable part of a mission).
    ``initial_ratio`` (default: the first point's) gives the reported initial rotor energy.
    """
    shape = pts.speed_m_s.shape
    r = np.broadcast_to(np.asarray(ratio, float), shape)
    u = np.broadcast_to(np.asarray(rate, float), shape)
    accel = pts.accel_m_s2 if inertia else np.zeros(shape)
    op = PT.operating_point_from_force(cfg, pts.speed_m_s, pts.traction_force_N, r, accel, u)
    op = {k: np.broadcast_to(np.asarray(v, float), shape) for k, v in op.items()}
    ok = within_limit(op["motor_voltage_V"], cfg.motor.max_voltage_V)
    if np.isfinite(cfg.motor.max_current_A):
        ok &= within_limit(op["motor_current_A"], cfg.motor.max_current_A)
    w = quadrature_weights(scheme, pts)
    m = np.ones(shape, bool) if mask is None else mask
    p = op["battery_power_W"]
    soc = BAT.soc_rate_W(p, cfg.battery.rated_power_W, cfg.battery.peukert_exponent)
    r0 = float(r[0, 0]) if initial_ratio is None else float(initial_ratio)
    rotor0 = float(PT.rotor_kinetic_energy_J(cfg, pts.start_speed_m_s, r0)) if inertia else 0.0
    per_soc = np.sum(w * soc * m, axis=0)
    per_el = np.sum(w * p * m, axis=0)
    return Evaluation(
        ratio=np.array(r), quantities=op, feasible=ok,
        battery_energy_J=float(np.sum(per_soc)),
        electrical_energy_J=float(np.sum(per_el)),
        track_energy_J=float(np.sum(w * np.fmax(op["traction_power_W"], 0.0) * m)),
        weights_s=w, initial_rotor_energy_J=rotor0, interval_battery_J=per_soc,
        interval_electrical_J=per_el)


def spans(times: np.ndarray, bad: np.ndarray, join_s: float = 0.0) -> list[tuple[int, int]]:
    """Index ranges [i0, i1] of consecutive True entries of ``bad`` along a sorted time axis."""
    out = []
    idx = np.flatnonzero(bad)
    if idx.size == 0:
        return out
    start = prev = idx[0]
    for i in idx[1:]:
        if i != prev + 1 and times[i] - times[prev] > join_s:
            out.append((start, prev))
            start = i
        prev = i
    out.append((start, prev))
    return out

"""The ratio-planning problem, independent of how it is transcribed.

Given a mission (times, speeds, terrain and grade per sample) and a resolved CVT robot,
find the CVT ratio trajectory GR(t) minimising the battery's state-of-charge energy

    E = integral of P_R (P_bat / P_R)^N dt                     (Peukert rate form, eqs. 14-16)

subject to   dGR/dt = u,  |u| <= max_ratio_rate_per_s,  ratio_min <= GR <= ratio_max,
             V_motor <= max_voltage_V,  I_motor <= max_current_A,
with the physics of :mod:`cvtplan.models.powertrain` (track resistance, the m a v power to follow
the speed profile, climbing, the rotor inertia J d(omega_m)/dt reflected through the
ratio, no regeneration).

Two non-smooth relations are written exactly as epigraphs, so no smoothing moves the optimum:
  * eq. (5)'s |ln GR|: an algebraic variable s with s >= ln GR and s >= -ln GR; the
    energy increases with s wherever the motor drives, so s = |ln GR| at the optimum
    (the optimum sits on the kink GR = 1 for long stretches, Fig. 4);
  * the current clip max(I, 0) (no regeneration): an algebraic variable I+ with I+ >= I,
    I+ >= 0; the battery power n (K omega + R_a I+) I+ increases with I+.
The energy is a quadrature rather than a state: with x' = f(.) collocated on the same
points, an energy state would reproduce exactly this quadrature (sum_j B_j h f_j), so the
state would only add variables and equations.

Initial ratio.  For a mission that starts in motion the initial ratio is given, not free:
by default the quasi-static optimum there (what a CVT driven optimally before the mission
would show).
A free initial ratio would let the optimiser start a mission that begins in motion with
its rotors spun fast and spend that kinetic energy, never paid for, on the load.  From
rest the rotors hold no energy and the initial ratio is free.  The rotors' initial kinetic energy, n J omega_m(t0)^2 / 2,
is reported.

The one regularisation: the Peukert law P^N has unbounded curvature at P = 0 (N > 1),
reached wherever the motors are idle (braking, standstill).  The objective uses
P_R((P + eps)/P_R)^N - P_R(eps/P_R)^N with eps = 1e-6 P_R, which is 0 at P = 0, smooth,
and differs from the exact law by less than N eps / P relative (< 1e-5 % at the powers
seen); the reported energies are always re-evaluated with the exact law.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from cvtplan.models import battery as BAT
from cvtplan.models import motor as M
from cvtplan.models import powertrain as PT
from cvtplan.models.design import Configuration
from cvtplan.models.terrain import TERRAINS

PEUKERT_EPS_FRACTION = 1e-6


@dataclass(frozen=True)
class MissionData:
    """A mission as the planner needs it: sample times, speeds, terrain and grade per sample.

    Between samples the speed is linear in time (constant acceleration); terrain and grade
    hold the value of the interval's first sample.
    """

    name: str
    time_s: np.ndarray
    speed_m_s: np.ndarray
    terrain: tuple
    grade_percent: np.ndarray

    @classmethod
    def from_mission(cls, mission) -> MissionData:
        return cls(mission.name, np.asarray(mission.time_s, float), np.asarray(mission.speed_m_s, float),
                   tuple(mission.terrain), np.asarray(mission.grade_percent, float))

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        return float(np.trapezoid(self.speed_m_s, self.time_s))

    def refined(self, factor: int = 1, max_interval_s: float = np.inf) -> MissionData:
        """Each interval split into ``factor`` equal parts, and further so that none is longer
        than ``max_interval_s`` (same piecewise-linear speed; the mission's samples kept)."""
        t, v = self.time_s, self.speed_m_s
        h = np.diff(t)
        parts = np.maximum(factor, np.ceil(h / max_interval_s - 1e-9)).astype(int)
        if np.all(parts == 1):
            return self
        idx = np.concatenate([np.repeat(np.arange(t.size - 1), parts), [t.size - 1]])
        frac = np.concatenate([np.arange(p) / p for p in parts])
        tt = np.concatenate([t[idx[:-1]] + frac * h[idx[:-1]], t[-1:]])
        vv = np.interp(tt, t, v)
        return MissionData(self.name, tt, vv, tuple(self.terrain[i] for i in idx), self.grade_percent[idx])


@dataclass(frozen=True)
class PointData:
    """Mission data at every collocation point, shape (d, N): all plain numpy (no CasADi)."""

    time_s: np.ndarray
    speed_m_s: np.ndarray
    accel_m_s2: np.ndarray
    traction_force_N: np.ndarray
    moving: np.ndarray
    interval_s: np.ndarray  # (N,)
    start_speed_m_s: float  # the mission's first sample


def point_data(cfg: Configuration, mission: MissionData, tau: np.ndarray) -> PointData:
    """Speed, acceleration and traction force at the points t_k + tau_j h_k."""
    t, v = mission.time_s, mission.speed_m_s
    h = np.diff(t)
    a = np.diff(v) / h
    tp = t[None, :-1] + tau[:, None] * h[None, :]
    vp = v[None, :-1] + tau[:, None] * np.diff(v)[None, :]
    ap = np.broadcast_to(a[None, :], vp.shape)
    k = np.array([TERRAINS[n].k_m_s2 for n in mission.terrain[:-1]])
    b = np.array([TERRAINS[n].b_m2_s3 for n in mission.terrain[:-1]])
    ter = _TerrainArrays(k[None, :], b[None, :])
    grade = mission.grade_percent[None, :-1]
    force = PT.traction_force_N(cfg, ter, vp, ap, grade)
    moving = (vp >= cfg.robot.standstill_speed_m_s).astype(float)
    return PointData(tp, vp, np.array(ap), np.broadcast_to(force, vp.shape).copy(), moving, h, float(v[0]))


@dataclass(frozen=True)
class _TerrainArrays:
    k_m_s2: np.ndarray
    b_m2_s3: np.ndarray


def terrain_arrays(names) -> _TerrainArrays:
    """Table I constants for a sequence of terrain names, as arrays."""
    return _TerrainArrays(np.array([TERRAINS[n].k_m_s2 for n in names]),
                          np.array([TERRAINS[n].b_m2_s3 for n in names]))


def smooth_soc_rate_W(power_W, rated_power_W, peukert_exponent):
    """The objective's Peukert rate: exact law shifted by eps (module docstring)."""
    eps = PEUKERT_EPS_FRACTION * rated_power_W
    return (BAT.soc_rate_W(power_W + eps, rated_power_W, peukert_exponent)
            - BAT.soc_rate_W(eps, rated_power_W, peukert_exponent))


class RatioProblem:
    """Physics of the planning problem at one point, as CasADi SX functions.

    Decision quantities at a point: ratio GR, its rate u (the control), the epigraph
    variables s (>= |ln GR|) and I+ (>= I, >= 0).  Data: speed, acceleration, traction
    force, moving flag.  ``point_function`` returns the constraint values (<= 0, scaled
    to order one) and the Peukert rate; ``evaluate`` gives every physical quantity.
    """

    def __init__(self, cfg: Configuration, current_scale_A: float = 10.0):
        if not cfg.has_cvt:
            raise ValueError("RatioProblem needs the CVT configuration")
        self.cfg = cfg
        self.current_scale_A = current_scale_A
        self.rated_power_W = cfg.battery.rated_power_W
        self.peukert_exponent = cfg.battery.peukert_exponent
        self.ratio_bounds = cfg.ratio_bounds
        self.max_rate = cfg.cvt.max_ratio_rate_per_s
        self.log_bound = max(abs(np.log(cfg.cvt.ratio_min)), abs(np.log(cfg.cvt.ratio_max)))

    def physics(self, ratio, rate, log_mag, current_pos, speed, accel, force, moving):
        """The chain of models.powertrain with the epigraph variables (any backend).

        The epigraph ``log_mag`` (s >= |ln GR|) gives eta_CVT only for eq. (5)'s model
        (``cvt.efficiency_model = "paper"``); with another model eta_CVT follows from the
        ratio at the point and s is left without effect on the objective.
        """
        cfg = self.cfg
        eta = PT.drivetrain_efficiency(cfg, ratio, cvt_log_magnitude=log_mag, force_N=force * moving)
        w = PT.motor_speed_rad_s(cfg, speed, ratio)
        dw = PT.motor_accel_rad_s2(cfg, speed, accel, ratio, rate)
        torque = PT.motor_torque_Nm(cfg, force * moving, ratio, eta, dw * moving)
        i_raw = M.current_A(torque, w, cfg.motor) * moving  # motors off at standstill
        volt = M.voltage_V(current_pos, w, cfg.motor)
        p_bat = PT.battery_power_from_current_W(cfg, current_pos, w)
        return {"eta": eta, "motor_speed_rad_s": w, "torque_Nm": torque, "current_raw_A": i_raw,
                "voltage_V": volt, "battery_power_W": p_bat}

    def point_function(self) -> ca.Function:
        """SX function (x, u, s, i+ scaled, data[4]) -> (constraints <= 0, objective rate).

        The constraint rows are, in this order, those named by
        :data:`cvtplan.ocp.transcription.POINT_ROWS` (current, voltage, log_upper, log_lower); the
        data those of :data:`cvtplan.ocp.transcription.POINT_DATA`.
        """
        x, u, s, ip_s = (ca.SX.sym(n) for n in ("ratio", "rate", "log_mag", "current_scaled"))
        data = ca.SX.sym("data", 4)
        speed, accel, force, moving = (data[i] for i in range(4))
        ip = ip_s * self.current_scale_A
        ph = self.physics(x, u, s, ip, speed, accel, force, moving)
        cfg = self.cfg
        g = ca.vertcat(
            (ph["current_raw_A"] - ip) / self.current_scale_A,   # I+ >= I
            (ph["voltage_V"] - cfg.motor.max_voltage_V) / cfg.motor.max_voltage_V,
            ca.log(x) - s,                                       # s >= ln GR
            -ca.log(x) - s,                                      # s >= -ln GR
        )
        rate = smooth_soc_rate_W(ph["battery_power_W"], self.rated_power_W, self.peukert_exponent)
        return ca.Function("point", [x, u, s, ip_s, data], [g, rate],
                           ["ratio", "rate", "log_mag", "current_scaled", "data"], ["g", "soc_rate"])

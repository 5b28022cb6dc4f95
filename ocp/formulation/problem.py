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

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.models import battery as BAT
from cvtplan.models import motor as M
from cvtplan.models import powertrain as PT
from cvtplan.models import terrain as T
from cvtplan.models.design import Configuration
from cvtplan.models.terrain import Terrain, terrain_by_name
from cvtplan.parameters.params import Parameters

PEUKERT_EPS_FRACTION = 1e-6


@dataclass(frozen=True)
class MissionData:
    """A mission as the planner needs it: sample times, speeds, terrain and grade per sample,
    and the turning rate where the mission has one.

    Between samples the speed (and the turning rate) is linear in time (constant
    acceleration); terrain and grade hold the value of the interval's first sample.
    ``terrain`` holds names or :class:`~cvtplan.models.terrain.Terrain` objects (resolved
    against a parameter set, :meth:`resolved`); a name is looked up among the built-in
    terrains (:func:`~cvtplan.models.terrain.terrain_by_name`).
    """

    name: str
    time_s: np.ndarray
    speed_m_s: np.ndarray
    terrain: tuple
    grade_percent: np.ndarray
    yaw_rate_rad_s: np.ndarray | None = None

    @classmethod
    def from_mission(cls, mission, params: Parameters | None = None) -> MissionData:
        """The planner's view of ``mission``; with ``params``, its terrain names resolved there
        (the parameter file's ``[terrain.NAME]`` first, :meth:`Parameters.terrain`)."""
        yaw = getattr(mission, "channels", {}).get("yaw_rate_rad_s")
        md = cls(mission.name, np.asarray(mission.time_s, float), np.asarray(mission.speed_m_s, float),
                 tuple(mission.terrain), np.asarray(mission.grade_percent, float),
                 None if yaw is None else np.asarray(yaw, float))
        return md if params is None else md.resolved(params)

    def resolved(self, params: Parameters) -> MissionData:
        """The same mission with every terrain resolved against ``params`` by its name (an
        unknown name, or a terrain without a turning coefficient while ``robot.turning`` is
        on, is an InputError naming the mission)."""
        found: dict = {}
        for i, x in enumerate(self.terrain):
            key = x.name if isinstance(x, Terrain) else x
            if key not in found:
                found[key] = params.terrain(key, where=f"mission {self.name!r}, terrain at t = "
                                                       f"{float(self.time_s[i]):g} s")
        return dataclasses.replace(self, terrain=tuple(found[x.name if isinstance(x, Terrain) else x]
                                                       for x in self.terrain))

    def turning_active(self, cfg: Configuration) -> bool:
        """True when the robot models turning and the mission has a turning rate."""
        return bool(cfg.robot.turning) and self.yaw_rate_rad_s is not None

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        return float(np.trapezoid(self.speed_m_s, self.time_s))

    def refined(self, factor: int = 1, max_interval_s: float = np.inf) -> MissionData:
        """Each interval split into ``factor`` equal parts, and further so that none is longer
        than ``max_interval_s`` (same piecewise-linear speed; the mission's samples kept)."""
        t = self.time_s
        h = np.diff(t)
        parts = np.maximum(factor, np.ceil(h / max_interval_s - 1e-9)).astype(int)
        if np.all(parts == 1):
            return self
        idx = np.concatenate([np.repeat(np.arange(t.size - 1), parts), [t.size - 1]])
        frac = np.concatenate([np.arange(p) / p for p in parts])
        tt = np.concatenate([t[idx[:-1]] + frac * h[idx[:-1]], t[-1:]])
        return self.at_knots(tt, idx)

    def at_knots(self, tt: np.ndarray, src: np.ndarray) -> MissionData:
        """The same piecewise-linear mission on the knots ``tt`` (each new knot in the interval
        ``src`` of the old ones, whose terrain and grade it takes)."""
        t = self.time_s
        yaw = None if self.yaw_rate_rad_s is None else np.interp(tt, t, self.yaw_rate_rad_s)
        return MissionData(self.name, tt, np.interp(tt, t, self.speed_m_s), tuple(self.terrain[i] for i in src),
                           self.grade_percent[src], yaw)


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
    #: the same data at the interval ends that are not collocation points (:func:`end_taus`),
    #: shape (E, N); the transcription enforces the limits there (:meth:`RatioProblem.end_function`)
    ends: PointData | None = None


def end_taus(tau) -> np.ndarray:
    """The interval ends, 0 and 1, that are not among the collocation points ``tau``: (0,) for
    Radau IIA (tau_d = 1), (0, 1) for Gauss-Legendre (all points interior).

    The ratio rate steps at a knot (one constant rate per interval), and so do the mission's
    acceleration, terrain and grade: the traction force and the rotors' inertia torque, hence
    the current and voltage, jump there.  The limit at tau = 0 of an interval (the right-hand
    limit at its start knot, with its own rate and acceleration) is then not the previous
    interval's value at tau = 1, and no collocation point holds it.  Evaluated, like every
    end, as the limit from inside (:func:`inside_taus`)."""
    tau = np.asarray(tau, float)
    return np.array([e for e in (0.0, 1.0) if not np.any(np.abs(tau - e) < 1e-12)])


def point_data(cfg: Configuration, mission: MissionData, tau: np.ndarray) -> PointData:
    """Speed, acceleration and traction force at the points t_k + tau_j h_k, and at the
    interval ends that are not points (``ends``, :func:`end_taus`)."""
    def at(taus):
        return motion_at(cfg, mission, np.broadcast_to(np.asarray(taus, float)[:, None],
                                                       (np.size(taus), mission.time_s.size - 1)))
    return dataclasses.replace(at(tau), ends=at(end_taus(tau)))


def motion_at(cfg: Configuration, md: MissionData, tau: np.ndarray, cols: np.ndarray | None = None) -> PointData:
    """The mission at the fractions ``tau`` (P, N) of every interval (or (P, len(cols)) of the
    intervals ``cols``): time, speed, acceleration, traction force and moving flag, as the
    powertrain chain takes them.

    Turning (``robot.turning`` on and a mission with a turning rate): the speed and force are
    the one-motor equivalent of both sides (:func:`cvtplan.models.powertrain.turning_equivalent`:
    the mean side speed u = max(V, |omega| W / 2) and the force that gives the sides' power
    F V + M_r omega at u, M_r by the robot's turning law, ``robot.turning_law``: Coulomb's
    m c_t sign(omega) or the slip law of :mod:`cvtplan.models.terrain`), and the acceleration is
    that of u (for the rotors' inertia).
    Assumption: the turning rate is linear between samples, like the speed; the power is
    exact, the motor losses of a turn while driving are approximate (see there).
    """
    k = np.arange(md.time_s.size - 1) if cols is None else np.asarray(cols)
    t, v = md.time_s, md.speed_m_s
    h = t[k + 1] - t[k]
    tp = t[None, k] + tau * h[None, :]
    ti = inside_taus(tau)
    dv = (v[k + 1] - v[k])[None, :]
    vp = v[None, k] + ti * dv
    ap = np.broadcast_to(dv / h[None, :], vp.shape)
    ter = terrain_arrays([md.terrain[i] for i in k])
    ter_pn = _TerrainArrays(ter.k_m_s2[None, :], ter.b_m2_s3[None, :])
    grade = md.grade_percent[None, k]
    force = np.broadcast_to(PT.traction_force_N(cfg, ter_pn, vp, ap, grade), vp.shape)
    if md.turning_active(cfg):
        y = md.yaw_rate_rad_s
        dy = (y[k + 1] - y[k])[None, :]
        yp = y[None, k] + ti * dy
        c_t = np.array([_turning(md.terrain[i]) for i in k])[None, :]
        half_w = 0.5 * cfg.robot.track_width_m
        sides = ((ter_pn.k_m_s2, ter_pn.b_m2_s3, cfg.robot.low_speed_floor_m_s)
                 if cfg.robot.side_rolling_resistance else None)
        # the slip law's s_0 of each interval's terrain (terrain.NAME.slip_scale, else the robot's)
        law = dataclasses.replace(T.turning_law(cfg.robot),
                                  slip_scale=T.slip_scales(cfg.robot, [md.terrain[i] for i in k])[None, :])
        u, force = PT.turning_equivalent(vp, yp, force, cfg.mass_kg, c_t, cfg.robot.track_width_m, law, sides)
        turning_wins = half_w * np.abs(yp) > vp
        ap = np.where(turning_wins, half_w * np.sign(yp) * dy / h[None, :], ap)
        vp = np.broadcast_to(u, tp.shape)
    moving = (vp >= cfg.robot.standstill_speed_m_s).astype(float)
    return PointData(tp, np.array(vp, float), np.array(ap, float), np.array(force, float), moving, h, float(v[0]))


def _turning(x) -> float:
    ter = x if isinstance(x, Terrain) else terrain_by_name(x)
    if ter.turning_m2_s2 is None:
        raise InputError(f"terrain.{ter.name}.turning_m2_s2 is not given, and robot.turning = true needs the "
                         f"turning coefficient of every terrain driven on")
    return float(ter.turning_m2_s2)


#: A point at an interval's end is evaluated this fraction inside the interval.
END_INSIDE_FRACTION = 1e-9


def inside_taus(tau):
    """``tau`` with the interval ends moved :data:`END_INSIDE_FRACTION` inside (0 and 1
    themselves only as limits from inside the interval).

    The standstill threshold is a jump (the motors switch off below it), and the first mesh
    has knots exactly where the speed crosses it.  A Radau point at tau = 1 sits on such a
    knot; evaluated there, floating-point rounding decides whether the motors run, so the
    interval's quadrature could count a standstill interval as driving or the reverse (an
    energy error of up to a ninth of the interval's energy).  Evaluated as the limit from
    inside, the point belongs to its own interval.  The speed moves by 1e-9 of the
    interval's speed change: far below every tolerance.
    """
    return np.clip(tau, END_INSIDE_FRACTION, 1.0 - END_INSIDE_FRACTION)


@dataclass(frozen=True)
class _TerrainArrays:
    k_m_s2: np.ndarray
    b_m2_s3: np.ndarray


def terrain_arrays(terrains) -> _TerrainArrays:
    """The constants of a sequence of terrains (resolved :class:`Terrain` objects, or names of
    built-in terrains), as arrays."""
    found = [t if isinstance(t, Terrain) else terrain_by_name(t) for t in terrains]
    return _TerrainArrays(np.array([t.k_m_s2 for t in found], float), np.array([t.b_m2_s3 for t in found], float))


def smooth_soc_rate_W(power_W, rated_power_W, peukert_exponent):
    """The objective's Peukert rate: exact law shifted by eps (module docstring)."""
    eps = PEUKERT_EPS_FRACTION * rated_power_W
    return (BAT.soc_rate_W(power_W + eps, rated_power_W, peukert_exponent)
            - BAT.soc_rate_W(eps, rated_power_W, peukert_exponent))


#: Configuration fields a transcription can take as static design parameters.
STATIC_FIELDS = ("fixed_gear_ratio", "mass_kg")
#: The scale of the current epigraph variable I+ (A per unit), for constraints of order one.
CURRENT_SCALE_A = 10.0


@dataclass(frozen=True)
class StaticParameter:
    """A design quantity held constant over the mission and chosen by the optimiser: one
    decision variable shared by every interval (a static parameter, as dymos'
    ``add_parameter(opt=True)`` or rockit's ``register_variable``).

    ``name`` is the :class:`~cvtplan.models.design.Configuration` field it replaces, one of
    :data:`STATIC_FIELDS`: ``fixed_gear_ratio`` (GR_F of eqs. 3-4 and 9) or ``mass_kg`` (the
    robot mass m of eqs. 1-2; the traction force of the point data, computed at the
    configuration's mass, is scaled by m / mass_kg, exact since every force term of eqs. 1-2
    and of the turning model is linear in m).  ``lower``/``upper`` bound it, ``initial`` is
    the starting guess.
    """

    name: str
    lower: float
    upper: float
    initial: float

    def __post_init__(self):
        if self.name not in STATIC_FIELDS:
            raise ValueError(f"static parameter {self.name!r}: must be one of {', '.join(STATIC_FIELDS)}")


class RatioProblem:
    """Physics of the planning problem at one point, as CasADi SX functions.

    Decision quantities at a point: ratio GR, its rate u (the control), the epigraph
    variables s (>= |ln GR|) and I+ (>= I, >= 0).  Data: speed, acceleration, traction
    force, moving flag.  ``point_function`` returns the constraint values (<= 0, scaled
    to order one) and the Peukert rate; ``evaluate`` gives every physical quantity.

    ``static``: design quantities the NLP chooses (:class:`StaticParameter`), inputs of every
    point function; none (the planner) leaves the functions as they were.  A direct-drive
    configuration (no CVT) is a problem of the co-design only: its ratio is 1, it has no
    ratio variables and its rows are ``current`` and ``voltage`` (:attr:`point_rows`).
    """

    def __init__(self, cfg: Configuration, current_scale_A: float = CURRENT_SCALE_A,
                 static: tuple[StaticParameter, ...] = (), end_limits: bool = True):
        if not cfg.has_cvt and not static:
            raise ValueError("RatioProblem needs the CVT configuration (direct drive: only with static parameters)")
        if len({q.name for q in static}) != len(static):
            raise ValueError("a static parameter is declared twice")
        self.cfg = cfg
        self.has_cvt = cfg.has_cvt
        self.static = tuple(static)
        #: whether the transcription writes the limit rows at the interval ends that are not
        #: points (:meth:`end_function`); plan solves first without them and adds them where
        #: its dense check finds the limit at tau = 0+ of an interval near (ocp.plan)
        self.end_limits = bool(end_limits)
        self.current_scale_A = current_scale_A
        self.rated_power_W = cfg.battery.rated_power_W
        self.peukert_exponent = cfg.battery.peukert_exponent
        self.ratio_bounds = cfg.ratio_bounds
        self.max_rate = cfg.cvt.max_ratio_rate_per_s
        self.log_bound = max(abs(np.log(cfg.cvt.ratio_min)), abs(np.log(cfg.cvt.ratio_max)))

    @property
    def point_rows(self) -> tuple[str, ...]:
        """The names of the point function's rows (:data:`cvtplan.ocp.formulation.transcription.POINT_ROWS`
        for the CVT, its ``current`` and ``voltage`` for direct drive)."""
        return ("current", "voltage", "log_upper", "log_lower") if self.has_cvt else ("current", "voltage")

    def with_static(self, z) -> Configuration:
        """The configuration with the static parameters set to ``z`` (in declaration order; any backend)."""
        if not self.static:
            return self.cfg
        return dataclasses.replace(self.cfg, **{q.name: z[i] for i, q in enumerate(self.static)})

    def physics(self, ratio, rate, log_mag, current_pos, speed, accel, force, moving,
                cfg: Configuration | None = None) -> dict:
        """The chain of models.powertrain with the epigraph variables (any backend).

        The epigraph ``log_mag`` (s >= |ln GR|) gives eta_CVT only for eq. (5)'s model
        (``cvt.efficiency_model = "paper"``); with another model eta_CVT follows from the
        ratio at the point and s is left without effect on the objective.  ``cfg``: the
        configuration to use instead of the problem's (:meth:`with_static`).
        """
        cfg = self.cfg if cfg is None else cfg
        eta = PT.drivetrain_efficiency(cfg, ratio, cvt_log_magnitude=log_mag, force_N=force * moving)
        w = PT.motor_speed_rad_s(cfg, speed, ratio)
        dw = PT.motor_accel_rad_s2(cfg, speed, accel, ratio, rate)
        torque = PT.motor_torque_Nm(cfg, force * moving, ratio, eta, dw * moving)
        i_raw = M.current_A(torque, w, cfg.motor) * moving  # motors off at standstill
        volt = M.voltage_V(current_pos, w, cfg.motor)
        p_bat = PT.battery_power_from_current_W(cfg, current_pos, w)
        return {"eta": eta, "motor_speed_rad_s": w, "torque_Nm": torque, "current_raw_A": i_raw,
                "voltage_V": volt, "battery_power_W": p_bat}

    @property
    def end_rows(self) -> tuple[str, ...]:
        """The names of :meth:`end_function`'s row blocks (none for direct drive: ratio 1, no
        rate; the co-design's only; none without :attr:`end_limits`)."""
        return ("end_current", "end_voltage", "end_emf") if self.has_cvt and self.end_limits else ()

    def _inputs(self, data, z):
        """The point data's quantities and the configuration with the static parameters ``z``
        (the traction force scaled to a static mass: eqs. 1-2 are linear in m)."""
        speed, accel, force, moving = (data[i] for i in range(4))
        cfg = self.with_static(z)
        if "mass_kg" in [q.name for q in self.static]:
            force = force * (cfg.mass_kg / self.cfg.mass_kg)    # eqs. 1-2: linear in m
        return cfg, speed, accel, force, moving

    def point_function(self) -> ca.Function:
        """SX function (x, u, s, i+ scaled, data[4][, z]) -> (constraints <= 0, objective rate).

        The constraint rows are, in this order, those named by :attr:`point_rows`
        (:data:`cvtplan.ocp.formulation.transcription.POINT_ROWS`: current, voltage, log_upper,
        log_lower); the data those of :data:`cvtplan.ocp.formulation.transcription.POINT_DATA`; ``z``
        (only with static parameters) their values.  Direct drive ignores x, u and s (ratio 1).
        """
        x, u, s, ip_s = (ca.SX.sym(n) for n in ("ratio", "rate", "log_mag", "current_scaled"))
        data = ca.SX.sym("data", 4)
        z = ca.SX.sym("static", len(self.static))
        cfg, speed, accel, force, moving = self._inputs(data, z)
        ip = ip_s * self.current_scale_A
        ratio, rate, log_mag = (x, u, s) if self.has_cvt else (1.0, 0.0, 0.0)
        ph = self.physics(ratio, rate, log_mag, ip, speed, accel, force, moving, cfg)
        rows = [(ph["current_raw_A"] - ip) / self.current_scale_A,   # I+ >= I
                (ph["voltage_V"] - cfg.motor.max_voltage_V) / cfg.motor.max_voltage_V]
        if self.has_cvt:
            rows += [ca.log(x) - s,                                  # s >= ln GR
                     -ca.log(x) - s]                                 # s >= -ln GR
        g = ca.vertcat(*rows)
        rate = smooth_soc_rate_W(ph["battery_power_W"], self.rated_power_W, self.peukert_exponent)
        ins, names = [x, u, s, ip_s, data], ["ratio", "rate", "log_mag", "current_scaled", "data"]
        if self.static:
            ins, names = ins + [z], names + ["static"]
        return ca.Function("point", ins, [g, rate], names, ["g", "soc_rate"])

    @property
    def end_branches(self) -> int:
        """How many rows :meth:`end_function` writes per limit: 2 for eq. (5)'s efficiency
        (``cvt.efficiency_model = "paper"``, in |ln GR|), 1 otherwise."""
        return 2 if self.has_cvt and self.cfg.cvt.efficiency_model == "paper" else 1

    def end_function(self) -> ca.Function:
        """SX function (x, u, data[4][, z]) -> the limit rows at an interval end that is not a
        collocation point (:func:`end_taus`), with the ratio x there and the interval's own
        rate u (CVT only), from :meth:`physics` without epigraph variables (no new variables):

          * ``end_current`` (:attr:`end_branches` rows): I / current scale, I the physical
            current; the transcription bounds it by the current limit, as it bounds I+ at the
            points;
          * ``end_voltage`` (:attr:`end_branches` rows): (V(I) - V_max) / V_max <= 0, and
          * ``end_emf`` (1 row): (V(0) - V_max) / V_max <= 0: together V(max(I, 0)) <= V_max
            (eq. 9 is affine in the current), the voltage without regeneration, written smooth.

        Eq. (5)'s efficiency is in |ln GR|, which has a kink at GR = 1.  Without an epigraph
        variable the rows are written for s = ln GR and s = -ln GR: while the motor drives the
        current increases with s (a lower efficiency), so the larger of the two branches is
        the current at s = |ln GR| exactly; braking, the rows are conservative (the current
        is then far from the limits).  The rows, in order: ``end_current`` by branch,
        ``end_voltage`` by branch, ``end_emf``.
        """
        x, u = ca.SX.sym("ratio"), ca.SX.sym("rate")
        data = ca.SX.sym("data", 4)
        z = ca.SX.sym("static", len(self.static))
        cfg, speed, accel, force, moving = self._inputs(data, z)
        vmax = cfg.motor.max_voltage_V
        logs = (ca.log(x), -ca.log(x)) if self.end_branches == 2 else (ca.log(x),)
        cur, volt = [], []
        for lm in logs:
            i = self.physics(x, u, lm, 0.0, speed, accel, force, moving, cfg)["current_raw_A"]
            cur.append(i / self.current_scale_A)
            volt.append((self.physics(x, u, lm, i, speed, accel, force, moving, cfg)["voltage_V"] - vmax) / vmax)
        emf = self.physics(x, u, logs[0], 0.0, speed, accel, force, moving, cfg)["voltage_V"]
        g = ca.vertcat(*cur, *volt, (emf - vmax) / vmax)
        ins, names = [x, u, data], ["ratio", "rate", "data"]
        if self.static:
            ins, names = ins + [z], names + ["static"]
        return ca.Function("end", ins, [g], names, ["g"])

"""The powertrain chain from track to battery, paper eqs. (1)-(16) with the typo fixes.

Per motor (one motor, one fixed gear and, on the CVT robot, one CVT per driven side):

  F        = F_res(V) + m a + m g sin(theta)        eqs. (1)-(2) as a force; a and grade
                                                     are the planner's additions
  eta      = eta_F * eta_CVT                        eq. (6), typo fixed: efficiencies in
                                                     series multiply (printed as a sum)
  P_shaft  = F V / eta             if F >= 0        eq. (6)-(7), eq. (7)'s left side is
           = F V eta               if F < 0          P_move (typo fixed); braking: the
                                                     wheels back-drive the gears
  omega_m  = V GR_CVT GR_F / r_w                    eq. (8), typo fixed: GR = w_in/w_out
                                                     so the motor turns faster (eq. 3)
  T        = P_shaft / (n omega_m) + J d(omega_m)/dt rotor inertia reflected through the
                                                     ratio: a ratio change costs energy
  I        = T / K + K omega_m / R_h                eq. (9) solved for I, R_h from (10)
  V        = K omega_m + R_a I                      eqs. (9), (11)
  P_m,in   = V I                                    eq. (12)
  P_bat    = n P_m,in + P_accessory                 Section II-D: battery power = motor
                                                     input power (plus accessories)

Without regeneration the current is clipped at zero: when the load would drive the motor
as a generator (I < 0), the motor is unpowered and the brakes and the motor's own
friction absorb the surplus, so the battery supplies nothing to it.  A gentle
deceleration that the motor's no-load friction alone would overdo still needs a small
positive current (0 < I < K omega / R_h), which the battery supplies.  At standstill
(V < robot.standstill_speed_m_s) the motors are off and only the accessory load draws.

Skid steering (the last functions here; physics and sources in :mod:`cvtplan.models.terrain`):
the robot has two sides, left and right, a track width W apart, each driven by
motor_count / 2 motors.  A body speed V (forward positive) and yaw rate omega (counter-
clockwise positive, seen from above) give the side speeds and forces

  v_L = V - omega W / 2              v_R = V + omega W / 2
  F_L = F / 2 - M_r / W              F_R = F / 2 + M_r / W,      M_r = m c_t sign(omega)

(or, with ``robot.turning_law = "slip"``, M_r = m c_t tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))),
the lateral force of each wheel saturating in its slip angle: :mod:`cvtplan.models.terrain`)

where F is the longitudinal force of the whole robot (resistance, m a and grade:
:func:`body_traction_force_N`, which is :func:`traction_force_N` with the resistance turned
against the motion when reversing).  Then F_L v_L + F_R v_R = F V + M_r omega exactly: the
sides deliver the straight-driving power plus the turning power m c_t |omega|.
:func:`side_operating_points` runs each side through the chain above;
:func:`turning_equivalent` gives the planner one symmetric speed and force with the same power.

Every function here works on floats, numpy arrays and CasADi symbols.  ``cfg`` is a
:class:`cvtplan.models.design.Configuration` (or an object with the same attributes).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from cvtplan.messages.errors import InputError
from cvtplan.models import _backend as B
from cvtplan.models import motor as M
from cvtplan.models import terrain as T
from cvtplan.models import transmission as TR

if TYPE_CHECKING:
    from cvtplan.models._backend import Value
    from cvtplan.models.design import Configuration
    from cvtplan.models.terrain import Terrain

GRAVITY_M_S2 = T.GRAVITY_M_S2


def grade_force_N(mass_kg: Value, grade_percent: Value) -> Value:
    """m g sin(theta) for a grade given in percent (rise over run x 100)."""
    g = grade_percent / 100.0
    return mass_kg * GRAVITY_M_S2 * g / (1.0 + g * g) ** 0.5


def traction_force_N(cfg: Configuration, terrain: Terrain, speed_m_s: Value, accel_m_s2: Value = 0.0, grade_percent: Value = 0.0) -> Value:
    """Total force the tracks must deliver: resistance (eqs. 1-2) + inertia + climbing."""
    m = cfg.mass_kg
    f = T.resistance_force_N(m, speed_m_s, terrain.k_m_s2, terrain.b_m2_s3,
                             cfg.robot.low_speed_floor_m_s)
    return f + m * accel_m_s2 + grade_force_N(m, grade_percent)


def cvt_input_torque_Nm(cfg: Configuration, force_N: Value, cvt_ratio: Value = 1.0) -> Value:
    """Torque at one CVT's input for a 2-D efficiency table: that of a lossless CVT,
    |F| r_w / (n GR_CVT GR_F) through the fixed gear's eta_F (divided driving, multiplied
    braking).  Assumption: the table is read at this torque, not at the torque the CVT's
    own losses add (that would make eta_CVT depend on itself); rotor inertia excluded."""
    eta_f = TR.efficiency(cfg.fixed_gear_ratio)
    lever = cfg.robot.wheel_radius_m / (cfg.robot.motor_count * cvt_ratio * cfg.fixed_gear_ratio)
    return (B.fmax(force_N, 0.0) / eta_f - B.fmin(force_N, 0.0) * eta_f) * lever


def drivetrain_efficiency(cfg: Configuration, cvt_ratio: Value = 1.0, cvt_log_magnitude: Value | None = None,
                          force_N: Value | None = None) -> Value:
    """Eq. (6), corrected: eta_F * eta_CVT (eta_CVT = 1 on the direct-drive robot).

    eta_CVT follows ``cvt.efficiency_model`` (:func:`cvtplan.models.transmission.cvt_efficiency`):
    eq. (5) ("paper"), a constant, or a table against the ratio.  ``cvt_log_magnitude``
    replaces |ln GR_CVT| by an epigraph variable s >= |ln GR_CVT| (exact at the optimum;
    see models.transmission); it is meaningful for "paper" only and ignored otherwise.
    ``force_N`` (the traction force) is needed by a table against ratio and input torque
    (:func:`cvt_input_torque_Nm`).
    """
    eta_f = TR.efficiency(cfg.fixed_gear_ratio)
    if not cfg.has_cvt:
        return eta_f
    if cfg.cvt.efficiency_model != "paper":
        torque = None if force_N is None else cvt_input_torque_Nm(cfg, force_N, cvt_ratio)
        return eta_f * TR.cvt_efficiency(cfg.cvt, cvt_ratio, input_torque_Nm=torque)
    if cvt_log_magnitude is None:
        return eta_f * TR.efficiency(cvt_ratio)
    return eta_f * TR.efficiency_from_log_magnitude(cvt_log_magnitude)


def motor_speed_rad_s(cfg: Configuration, speed_m_s: Value, cvt_ratio: Value = 1.0) -> Value:
    """Eq. (8), corrected: omega_m = V GR_CVT GR_F / r_w."""
    return speed_m_s * cvt_ratio * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m


def motor_torque_Nm(cfg: Configuration, force_N: Value, cvt_ratio: Value = 1.0, eta: Value | None = None, motor_accel_rad_s2: Value = 0.0) -> Value:
    """Torque per motor: the load through the gears (eqs. 6-7) plus the rotor's J dw/dt.

    Driving (F >= 0) the motor supplies F r_w / (n GR_CVT GR_F eta); braking (F < 0) the
    wheels drive the gears backwards and the motor sees F r_w eta / (n GR_CVT GR_F) (the
    gear losses help braking).  Whether a negative current is allowed (regeneration) is
    decided on the current, see :func:`operating_point_from_force`.  Written with the
    force, not P/omega, so it is finite at zero speed.
    """
    if eta is None:
        eta = drivetrain_efficiency(cfg, cvt_ratio, force_N=force_N)
    n = cfg.robot.motor_count
    lever = cfg.robot.wheel_radius_m / (n * cvt_ratio * cfg.fixed_gear_ratio)
    driving = B.fmax(force_N, 0.0) * lever / eta
    braking = B.fmin(force_N, 0.0) * lever * eta
    return driving + braking + cfg.motor.rotor_inertia_kg_m2 * motor_accel_rad_s2


def motor_accel_rad_s2(cfg: Configuration, speed_m_s: Value, accel_m_s2: Value, cvt_ratio: Value = 1.0, cvt_ratio_rate_per_s: Value = 0.0) -> Value:
    """d(omega_m)/dt = (GR_F / r_w) (a GR_CVT + V dGR_CVT/dt), from eq. (8)."""
    return cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m * (
        accel_m_s2 * cvt_ratio + speed_m_s * cvt_ratio_rate_per_s)


def rotor_kinetic_energy_J(cfg: Configuration, speed_m_s: Value, cvt_ratio: Value = 1.0) -> Value:
    """n J omega_m^2 / 2: the kinetic energy of the motor rotors (omega_m from eq. 8)."""
    w = motor_speed_rad_s(cfg, speed_m_s, cvt_ratio)
    return 0.5 * cfg.robot.motor_count * cfg.motor.rotor_inertia_kg_m2 * w * w


def battery_power_from_current_W(cfg: Configuration, current_A: Value, speed_rad_s: Value, moving: Value = 1.0) -> Value:
    """P_bat = n V I + P_acc (eq. 12 per motor; Section II-D), ``moving`` 0 at standstill.

    The one definition of the battery power: :func:`operating_point_from_force` and the
    planner (:mod:`cvtplan.ocp.formulation.problem`) both call it.  Assumption (Section II-D): the battery
    supplies exactly the motors' input power plus the accessory load (no converter loss).
    """
    p_motor = M.input_power_W(current_A, speed_rad_s, cfg.motor)
    return cfg.robot.motor_count * p_motor * moving + cfg.robot.accessory_power_W


def operating_point_from_force(cfg: Configuration, speed_m_s: Value, force_N: Value, cvt_ratio: Value = 1.0, accel_m_s2: Value = 0.0,
                               cvt_ratio_rate_per_s: Value = 0.0) -> dict[str, Value]:
    """Every quantity of the chain for a given traction force (see :func:`operating_point`).

    ``accel_m_s2`` here enters only the rotor inertia term (the robot's own m a is part of
    ``force_N``).  ``moving`` marks speeds at or above the standstill threshold; below it
    current, voltage and motor input power are zero.  Efficiencies are 0 where their
    denominator is not positive.
    """
    v = speed_m_s
    if not cfg.has_cvt:  # the direct-drive robot has no CVT: its ratio is 1
        cvt_ratio, cvt_ratio_rate_per_s = 1.0, 0.0
    moving = B.where(v >= cfg.robot.standstill_speed_m_s, 1.0 + 0.0 * v, 0.0 * v)
    eta = drivetrain_efficiency(cfg, cvt_ratio, force_N=force_N * moving)
    w = motor_speed_rad_s(cfg, v, cvt_ratio)
    dw = motor_accel_rad_s2(cfg, v, accel_m_s2, cvt_ratio, cvt_ratio_rate_per_s)
    torque = motor_torque_Nm(cfg, force_N * moving, cvt_ratio, eta, dw * moving)
    i_raw = M.current_A(torque, w, cfg.motor)
    i = i_raw if cfg.robot.regenerative_braking else B.fmax(i_raw, 0.0)
    i = i * moving
    volt = M.voltage_V(i, w, cfg.motor) * moving              # eq. (9)
    p_in_motor = M.input_power_W(i, w, cfg.motor) * moving    # eq. (12)
    p_bat = battery_power_from_current_W(cfg, i, w, moving)   # Section II-D
    p_out = torque * w * moving
    return {
        "moving": moving,
        "traction_force_N": force_N,
        "traction_power_W": force_N * v * moving,
        "drivetrain_efficiency": eta,
        "motor_speed_rad_s": w,
        "motor_torque_Nm": torque,
        "motor_current_A": i,
        "motor_voltage_V": volt,
        "motor_output_power_W": p_out,
        "motor_input_power_W": p_in_motor,
        "battery_power_W": p_bat,
        "motor_efficiency": B.where(p_in_motor > 0, p_out / B.fmax(p_in_motor, 1e-300), 0.0 * v),
    }


def operating_point(cfg: Configuration, terrain: Terrain, speed_m_s: Value, cvt_ratio: Value = 1.0, accel_m_s2: Value = 0.0, grade_percent: Value = 0.0,
                    cvt_ratio_rate_per_s: Value = 0.0) -> dict[str, Value]:
    """Every quantity of the chain for given speed(s) and ratio(s); a dict keyed with units.

    Adds to :func:`operating_point_from_force` the track power of eqs. (1)-(2) (resistance
    only) and the powertrain efficiency track power / battery power (Fig. 2), which is 0
    at standstill as in the paper.
    """
    v = speed_m_s
    force = traction_force_N(cfg, terrain, v, accel_m_s2, grade_percent)
    op = operating_point_from_force(cfg, v, force, cvt_ratio, accel_m_s2, cvt_ratio_rate_per_s)
    p_track = T.track_power_W(cfg.mass_kg, v, terrain.k_m_s2, terrain.b_m2_s3,
                              cfg.robot.low_speed_floor_m_s) * op["moving"]
    p_bat = op["battery_power_W"]
    op["track_power_W"] = p_track
    op["powertrain_efficiency"] = B.where(p_bat > 0, p_track / B.fmax(p_bat, 1e-300), 0.0 * v)
    return op


# ----------------------------------------------------------------------------- skid steering
#: Below this mean side speed (m/s) :func:`turning_equivalent` returns F itself (u = 0 means
#: no motion, hence no power: any finite force is exact there).
EQUIVALENT_SPEED_MIN_M_S = 1e-12


def body_traction_force_N(cfg: Configuration, terrain: Terrain, speed_m_s: Value, accel_m_s2: Value = 0.0,
                          grade_percent: Value = 0.0) -> Value:
    """The longitudinal force F of the whole robot in its own frame (forward positive), for a
    signed body speed V: sign(V) F_res(|V|) + m a + m g sin(theta) (eqs. 1-2 as a force).

    For V >= 0 it is :func:`traction_force_N`.  Reversing (V < 0) the resistance pushes forward,
    so F is negative when the robot drives backwards at constant speed; at V = 0 (turning on
    the spot) the rolling resistance is 0: what a turn costs is the turning moment's.
    ``accel_m_s2`` is dV/dt and ``grade_percent`` the grade along the robot's forward axis.
    """
    m = cfg.mass_kg
    f = T.resistance_force_N(m, B.fabs(speed_m_s), terrain.k_m_s2, terrain.b_m2_s3,
                             cfg.robot.low_speed_floor_m_s)
    return T.sign(speed_m_s) * f + m * accel_m_s2 + grade_force_N(m, grade_percent)


def body_motion(left_speed_m_s: Value, right_speed_m_s: Value, track_width_m: Value) -> tuple[Value, Value]:
    """``(V, omega)`` from the side speeds: V = (v_L + v_R) / 2, omega = (v_R - v_L) / W
    (the inverse of :func:`side_speeds_m_s`; for logs that record each side's speed)."""
    return 0.5 * (left_speed_m_s + right_speed_m_s), (right_speed_m_s - left_speed_m_s) / track_width_m


def side_speeds_m_s(speed_m_s: Value, yaw_rate_rad_s: Value, track_width_m: Value) -> tuple[Value, Value]:
    """``(v_L, v_R)`` = (V - omega W / 2, V + omega W / 2), m/s: rigid-body kinematics of the two
    sides' ground speeds, W the track width (omega counter-clockwise positive).  The same
    relation maps (dV/dt, d(omega)/dt) to the sides' accelerations."""
    half = 0.5 * yaw_rate_rad_s * track_width_m
    return speed_m_s - half, speed_m_s + half


def side_forces_N(force_N: Value, mass_kg: Value, yaw_rate_rad_s: Value, turning_m2_s2: Value,
                  track_width_m: Value, law: T.TurningLaw | None = None, speed_m_s: Value = 0.0) -> tuple[Value, Value]:
    """``(F_L, F_R)`` = (F / 2 - M_r / W, F / 2 + M_r / W), N, with M_r = m c_t sign(omega), or the
    slip law's moment at body speed ``speed_m_s`` when ``law`` is given
    (:func:`cvtplan.models.terrain.turning_moment_Nm`).

    F is the longitudinal force of the whole robot (:func:`body_traction_force_N`); the sides
    share it equally and form the couple M_r (:func:`cvtplan.models.terrain.turning_moment_Nm`)
    that overcomes the turning resistance.  With :func:`side_speeds_m_s`,
    F_L v_L + F_R v_R = F V + M_r omega = F V + m c_t |omega| exactly.
    """
    couple = T.turning_moment_Nm(mass_kg, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s) / track_width_m
    return 0.5 * force_N - couple, 0.5 * force_N + couple


_split_forces = side_forces_N


def side_traction_forces_N(cfg: Configuration, terrain: Terrain, speed_m_s: Value, yaw_rate_rad_s: Value,
                           accel_m_s2: Value = 0.0, grade_percent: Value = 0.0, turning_m2_s2: Value = 0.0,
                           track_width_m: Value | None = None, law: T.TurningLaw | None = None) -> tuple[Value, Value]:
    """``(F_L, F_R)``, N: each side's longitudinal force, the turning couple included.

    Default: the body's force F (:func:`body_traction_force_N`, the resistance of eqs. 1-2 at the
    body speed V) shared equally, with the couple M_r / W (:func:`side_forces_N`).  With
    ``robot.side_rolling_resistance = true``, each side rolls at its own ground speed v_s
    (:func:`side_speeds_m_s`) and meets half of eqs. (1)-(2) at that speed, against its own
    motion: F_s = [sign(v_s) F_res(|v_s|) + m a + m g sin(theta)] / 2 -+ M_r / W.  That is each
    wheel's rolling resistance at its own longitudinal velocity, mu_s N_i sgn(v_x,i), of
    Kozlowski & Pazderski (2004, "Modeling and control of a 4-wheel skid-steering mobile robot")
    with eq. (1)'s speed dependence: turning on the spot (V = 0) the sides still roll, at
    |omega| W / 2, and eq. (1)'s m b (a power, a force m b / v) makes a slow turn cost more force
    than a fast one.  Straight (v_L = v_R = V) both are the body's.  ``law``: the turning law
    (default the robot's).
    """
    w = cfg.robot.track_width_m if track_width_m is None else track_width_m
    law = T.turning_law(cfg.robot) if law is None else law
    m = cfg.mass_kg
    if not cfg.robot.side_rolling_resistance:
        force = body_traction_force_N(cfg, terrain, speed_m_s, accel_m_s2, grade_percent)
        return side_forces_N(force, m, yaw_rate_rad_s, turning_m2_s2, w, law, speed_m_s)
    v_l, v_r = side_speeds_m_s(speed_m_s, yaw_rate_rad_s, w)
    common = m * accel_m_s2 + grade_force_N(m, grade_percent)
    couple = T.turning_moment_Nm(m, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s) / w
    floor = cfg.robot.low_speed_floor_m_s

    def rolling(v):
        return T.sign(v) * T.resistance_force_N(m, B.fabs(v), terrain.k_m_s2, terrain.b_m2_s3, floor)

    return 0.5 * (rolling(v_l) + common) - couple, 0.5 * (rolling(v_r) + common) + couple


def _side(cfg: Configuration, speed: Value, force: Value, accel: Value, cvt_ratio: Value,
          cvt_ratio_rate_per_s: Value) -> dict[str, Value]:
    """One side through :func:`operating_point_from_force`, mirrored when it moves backwards."""
    back = speed < 0
    forward_speed = B.fabs(speed)
    forward_force = B.where(back, -force, force)
    forward_accel = B.where(back, -accel, accel)
    # The chain spreads a force over all n motors; one side's n/2 motors carrying F_side see the
    # torque of 2 F_side spread over n (eqs. 6-8): the chain is reused, not rewritten.
    op = operating_point_from_force(cfg, forward_speed, 2.0 * forward_force, cvt_ratio, forward_accel,
                                    cvt_ratio_rate_per_s)
    acc = cfg.robot.accessory_power_W
    return {
        "speed_m_s": speed,
        "force_N": force,
        "traction_power_W": force * speed * op["moving"],
        "moving": op["moving"],
        "drivetrain_efficiency": op["drivetrain_efficiency"],
        "motor_speed_rad_s": op["motor_speed_rad_s"],
        "motor_torque_Nm": op["motor_torque_Nm"],
        "motor_current_A": op["motor_current_A"],
        "motor_voltage_V": op["motor_voltage_V"],
        "motor_output_power_W": op["motor_output_power_W"],
        "motor_input_power_W": op["motor_input_power_W"],
        # this side's n/2 motors: half of the chain's n-motor battery power, accessory load aside
        "battery_power_W": 0.5 * (op["battery_power_W"] - acc),
        "_chain_battery_power_W": op["battery_power_W"],
    }


def side_operating_points(cfg: Configuration, speed_m_s: Value, yaw_rate_rad_s: Value, force_N: Value, turning_m2_s2: Value,
                          track_width_m: Value | None = None, cvt_ratio: Value = 1.0, accel_m_s2: Value = 0.0,
                          yaw_accel_rad_s2: Value = 0.0, cvt_ratio_rate_per_s: Value = 0.0,
                          law: T.TurningLaw | None = None, side_forces_N: tuple[Value, Value] | None = None) -> dict:
    """Each side's motors of a skid-steer robot: speed, force, motor current, voltage and power.

    Returns ``{"left": {...}, "right": {...}, "battery_power_W", "turning_moment_Nm",
    "turning_power_W"}``.  Each side's dict has its signed ground speed ``speed_m_s`` and force
    ``force_N`` (:func:`side_speeds_m_s`, :func:`side_forces_N`), ``traction_power_W`` = F v,
    and, per motor, ``motor_speed_rad_s``, ``motor_torque_Nm``, ``motor_current_A``,
    ``motor_voltage_V``, ``motor_output_power_W``, ``motor_input_power_W``, plus
    ``battery_power_W``, the power of the side's motor_count / 2 motors.  The top level
    ``battery_power_W`` is both sides plus the accessory load.

    - ``force_N``: F, the longitudinal force of the whole robot, m a and grade included
      (:func:`body_traction_force_N`; :func:`traction_force_N` when V >= 0).  ``turning_m2_s2``:
      c_t of the terrain (``Terrain.turning_m2_s2``).  ``track_width_m``: W, default
      ``robot.track_width_m``.  ``accel_m_s2``, ``yaw_accel_rad_s2``: dV/dt and d(omega)/dt,
      for the rotor inertia only (the robot's own m a is in F).  ``cvt_ratio``: both sides'.
    - Each side has motor_count / 2 motors: an odd motor count is an InputError.  The side is
      run through :func:`operating_point_from_force` (eqs. 6-12, the motor equations of
      :mod:`cvtplan.models.motor`), so its losses, standstill rule and current clipping are the
      chain's own.
    - A side moving backwards (v < 0) mirrors one moving forwards: it is computed at speed |v|
      with force -F_side (and acceleration -a_side); its current and voltage are their
      magnitudes (as a log of unsigned motor current records them).  A side slower than
      ``robot.standstill_speed_m_s`` draws nothing, even under load (a stalled side holding
      torque is not modelled, as in the straight chain).
    - No regeneration (``robot.regenerative_braking = false``): a side whose load would drive
      its motors as generators (F_side v_side < 0 beyond the no-load friction) draws no
      current, as in the straight chain; its surplus is lost in the brakes and friction.
    - Floats, numpy arrays (a whole log at once) and CasADi symbols (the sign tests become
      ``if_else``).
    - ``law``: the turning law (default the robot's, :func:`cvtplan.models.terrain.turning_law`
      of ``cfg.robot``: Coulomb's sign(omega) unless ``robot.turning_law = "slip"``).
    - ``side_forces_N``: (F_L, F_R) given instead of F (:func:`side_traction_forces_N`, which
      also knows ``robot.side_rolling_resistance``); ``force_N`` is then not used.
    """
    n = cfg.robot.motor_count
    if n % 2:
        raise InputError(f"robot.motor_count = {n}: skid steering drives each side with motor_count / 2 "
                         "motors, so the count must be even")
    w = cfg.robot.track_width_m if track_width_m is None else track_width_m
    m = cfg.mass_kg
    v_l, v_r = side_speeds_m_s(speed_m_s, yaw_rate_rad_s, w)
    law = T.turning_law(cfg.robot) if law is None else law
    if side_forces_N is None:
        f_l, f_r = _split_forces(force_N, m, yaw_rate_rad_s, turning_m2_s2, w, law, speed_m_s)
    else:
        f_l, f_r = side_forces_N
    a_l, a_r = side_speeds_m_s(accel_m_s2, yaw_accel_rad_s2, w)
    left = _side(cfg, v_l, f_l, a_l, cvt_ratio, cvt_ratio_rate_per_s)
    right = _side(cfg, v_r, f_r, a_r, cvt_ratio, cvt_ratio_rate_per_s)
    # battery_power_from_current_W (the one definition) once per side: each is n V I + P_acc,
    # so their mean is (n/2) V_L I_L + (n/2) V_R I_R + P_acc
    total = 0.5 * (left.pop("_chain_battery_power_W") + right.pop("_chain_battery_power_W"))
    return {
        "left": left,
        "right": right,
        "battery_power_W": total,
        "turning_moment_Nm": T.turning_moment_Nm(m, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s),
        "turning_power_W": T.turning_power_W(m, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s),
    }


def turning_equivalent(speed_m_s: Value, yaw_rate_rad_s: Value, force_N: Value, mass_kg: Value, turning_m2_s2: Value,
                       track_width_m: Value, law: T.TurningLaw | None = None,
                       side_resistance: tuple[Value, Value, Value] | None = None) -> tuple[Value, Value]:
    """``(u, F_eq)``: one speed and force for a symmetric one-motor representation of a turn.

    u = (|v_L| + |v_R|) / 2 = max(|V|, |omega| W / 2), the mean side speed magnitude (as
    (|a + b| + |a - b|) / 2 = max(|a|, |b|)), and F_eq = (F V + m c_t |omega|) / u, so that
    F_eq u is exactly the power the two sides deliver (:func:`side_forces_N`).  Exact, side
    by side, for straight driving (u = |V|, F_eq = F sign(V): reversing mirrored) and for
    turning on the spot (V = 0 and F = 0: u = |omega| W / 2 and F_eq = 2 m c_t / W, each
    side's force magnitude times two, at each side's speed).  In between, the sides run at
    different speeds and forces, and the one motor of the representation has the right power
    but not the right losses (the motor losses are not linear in speed and force): an
    approximation; :func:`side_operating_points` is the two-sided model.  At u = 0 (no motion,
    no power) F_eq = F, finite.  Feed ``operating_point_from_force(cfg, u, F_eq, ...)``.
    ``law``: the turning law of the power (default Coulomb's m c_t |omega|; with the slip law,
    M_r omega at body speed V, :func:`cvtplan.models.terrain.turning_power_W`).  On the spot the
    slip law's moment is below m c_t by tanh's shortfall, so F_eq is then too.
    ``side_resistance`` = (k, b, v_f): ``robot.side_rolling_resistance`` on, the sides' rolling
    power sum_s F_res(|v_s|) |v_s| / 2 replaces the body's F_res(|V|) |V| in the power
    (:func:`side_traction_forces_N`; ``force_N`` is still the body's, resistance at V included).
    """
    u = B.fmax(B.fabs(speed_m_s), 0.5 * B.fabs(yaw_rate_rad_s) * track_width_m)
    power = force_N * speed_m_s + T.turning_power_W(mass_kg, yaw_rate_rad_s, turning_m2_s2, law, speed_m_s)
    if side_resistance is not None:   # each side's rolling at its own speed instead of the body's
        k, b, floor = side_resistance
        v_l, v_r = side_speeds_m_s(speed_m_s, yaw_rate_rad_s, track_width_m)
        power = power + 0.5 * (T.track_power_W(mass_kg, B.fabs(v_l), k, b, floor)
                               + T.track_power_W(mass_kg, B.fabs(v_r), k, b, floor)) \
            - T.track_power_W(mass_kg, B.fabs(speed_m_s), k, b, floor)
    f_eq = B.where(u > EQUIVALENT_SPEED_MIN_M_S, power / B.fmax(u, EQUIVALENT_SPEED_MIN_M_S), force_N + 0.0 * u)
    return u, f_eq

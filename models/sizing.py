"""Motor and gearbox sizing, paper eqs. (17)-(26), iterated to a fixed point.

One pass (Section III):
  1. P_req from eqs. (1)-(2) at the design speed and terrain with the current mass,
     on the basis chosen by ``SizingParams.power_basis`` (the paper leaves open whether it
     is the whole robot's track power, one motor's share, or one motor's output power
     through the fixed gear);
  2. motor mass and constants from the vendor fits (17)-(20), no-load speed from (21);
  3. the speed of maximum motor efficiency (``SizingParams.efficiency_point``) and the
     fixed gear ratio GR_F = omega_eff,max / (V_design / r_w), eqs. (22)-(23);
  4. gearbox mass (24)-(25) and robot mass (26), with one motor and one gearbox per
     driven side: m = m_base + motor_count (m_motor + m_GB) + extra (e.g. CVTs).
The pass repeats until the mass changes by less than the tolerance; the paper reports
convergence "within five iterations".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import ConvergenceError, InfeasibleError
from cvtplan.messages.shown import distinct
from cvtplan.models import motor as M
from cvtplan.models import terrain as T
from cvtplan.models import transmission as TR
from cvtplan.parameters import params as P

if TYPE_CHECKING:
    from cvtplan.models._backend import Value


def motor_mass_kg(required_power_W: Value) -> Value:
    """Eq. (17): m_motor = 0.0386 P_req^0.7098."""
    return 0.0386 * required_power_W**0.7098


def motor_constant_Nm_per_A(required_power_W: Value) -> Value:
    """Eq. (18): K = -1e-9 P^2 + 3e-5 P + 0.0323."""
    return -1e-9 * required_power_W**2 + 3e-5 * required_power_W + 0.0323


def no_load_current_A(required_power_W: Value) -> Value:
    """Eq. (19): I_0 = 5e-6 P^2 + 0.0028 P + 0.1589."""
    return 5e-6 * required_power_W**2 + 0.0028 * required_power_W + 0.1589


def armature_resistance_ohm(required_power_W: Value) -> Value:
    """Eq. (20): R_a = 41.245 P^-1.005."""
    return 41.245 * required_power_W**-1.005


def no_load_speed_rad_s(no_load_current: Value, armature_resistance: Value, motor_constant: Value, max_voltage_V: Value) -> Value:
    """Eq. (21): omega_0 = (I_0 R_a - V_max) / (-K)."""
    return (no_load_current * armature_resistance - max_voltage_V) / (-motor_constant)


def gearbox_mass_fraction(ratio: Value) -> Value:
    """Eq. (24): GB_mf = 0.004 GR + 0.560."""
    return 0.004 * ratio + 0.560


def gearbox_mass_kg(ratio: Value, motor_mass: Value) -> Value:
    """Eq. (25): m_GB = GB_mf m_motor."""
    return gearbox_mass_fraction(ratio) * motor_mass


@dataclass(frozen=True)
class SizedMotor:
    motor_constant_Nm_per_A: float
    no_load_current_A: float
    armature_resistance_ohm: float
    no_load_speed_rad_s: float


def max_efficiency_speed_rad_s(motor: M.MotorConstants, max_voltage_V: float, point: str, output_power_W: float | None = None) -> float:
    """The motor speed of maximum efficiency, searched over (0, omega_0] (Section III).

    ``point = "max_voltage"``: along the full-voltage curve V = V_max (the catalogue
    reading of "the speed at which the motor achieved maximum efficiency").
    ``point = "required_power"``: at the fixed output power ``output_power_W``, over the
    speeds whose voltage stays within V_max.
    The paper increments the speed on a grid; here the grid (2001 speeds, one vectorised
    evaluation) brackets the maximum and a golden-section search refines it: within 2e-9
    relative of the analytic maximiser of the full-voltage curve (the efficiency is flat
    there, so function values cannot place it closer).
    """
    w0 = motor.no_load_speed_rad_s
    if point == "max_voltage":
        def neg_eta(w):
            return -np.asarray(M.full_voltage_efficiency(w, motor, max_voltage_V), dtype=float)
    elif point == "required_power":
        def neg_eta(w):
            op = M.operating_point(output_power_W / w, w, motor)
            v = np.asarray(op["voltage_V"], dtype=float)
            return np.where(v > max_voltage_V, 1.0 + (v - max_voltage_V), -np.asarray(op["efficiency"], dtype=float))
    else:  # validated in SizingParams
        raise ValueError(point)
    grid = np.linspace(w0 * 1e-3, w0, 2001)
    # The efficiency is a where(): its unused branch (P_out / 1e-300 where P_in <= 0) may
    # overflow for a strong motor; that value is discarded, so numpy need not warn of it.
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        vals = neg_eta(grid)                       # the whole grid in one vectorised call
        k = int(np.argmin(vals))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
        res_x, res_fun = _golden_minimum(lambda w: float(neg_eta(np.float64(w))), lo, hi, 1e-10)
        if vals[k] < res_fun:                      # the refinement never does worse than the grid
            res_x, res_fun = float(grid[k]), float(vals[k])
    if -res_fun <= 0.0:
        raise InfeasibleError(
            "sizing: the motor reaches no positive efficiency at any speed up to its "
            f"no-load speed {w0:.1f} rad/s"
        )
    return float(res_x)


def _golden_minimum(fun, lo: float, hi: float, xatol: float) -> tuple[float, float]:
    """Golden-section search for the minimum of a unimodal ``fun`` on [lo, hi], to ``xatol``."""
    r = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - r * (hi - lo), lo + r * (hi - lo)
    fc, fd = fun(c), fun(d)
    while hi - lo > xatol:
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - r * (hi - lo)
            fc = fun(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + r * (hi - lo)
            fd = fun(d)
    x = 0.5 * (lo + hi)
    return x, fun(x)


#: Eq. (18) turns negative above this required power (its positive root), W.
EQ18_ROOT_W = (3e-5 + math.sqrt(3e-5**2 + 4 * 1e-9 * 0.0323)) / (2 * 1e-9)


def _is_real(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _show(x) -> str:
    return f"{x:.6g}" if _is_real(x) else repr(x)


def size_motor(p_req: float, max_voltage_V: float) -> SizedMotor:
    """Eqs. (18)-(21) at ``p_req`` (> 0), checked: every constant > 0 and in the range a
    ``[motor]`` value must meet (parameters.params.RANGES), else an InfeasibleError that says
    what to change."""
    k = motor_constant_Nm_per_A(p_req)
    i0 = no_load_current_A(p_req)
    ra = armature_resistance_ohm(p_req)
    w0 = no_load_speed_rad_s(i0, ra, k, max_voltage_V)
    values = {"motor_constant_Nm_per_A": k, "no_load_current_A": i0, "armature_resistance_ohm": ra,
              "no_load_speed_rad_s": w0}
    if not all(_is_real(v) and math.isfinite(v) and v > 0 for v in values.values()):
        if not (_is_real(k) and k > 0):
            hint = (f"P_req is above the {EQ18_ROOT_W:.4g} W where eq. (18) turns negative: lower "
                    "robot.design_speed_m_s or robot.base_mass_kg, raise robot.motor_count, or give "
                    "the [motor] constants")
        else:
            i0ra, vmax = distinct(i0 * ra, max_voltage_V, 6)
            hint = (f"eq. (21): I0 Ra = {i0ra} V is not below V_max = {vmax} V: "
                    "raise motor.max_voltage_V or give the [motor] constants")
        raise InfeasibleError(
            f"sizing: at P_req = {p_req:.6g} W the vendor fits (18)-(21) give a motor "
            f"with K={_show(k)}, I0={_show(i0)}, Ra={_show(ra)}, omega0={_show(w0)}; all must be "
            f"> 0 ({hint})")
    for name, v in values.items():
        problem = P.range_problem(f"motor.{name}", v)
        if problem is not None:
            raise InfeasibleError(
                f"sizing: at P_req = {p_req:.6g} W the vendor fits (18)-(21) give {name} = {v:.4g}, "
                f"outside the range a [motor] value must meet ({problem}): the fits do not cover "
                "this design; change robot.design_speed_m_s, robot.base_mass_kg or "
                "motor.max_voltage_V, or give the [motor] constants")
    return SizedMotor(k, i0, ra, w0)


def _check_sized_ratio(ratio, w_eff, wheel_speed, design: str, sized_motor: bool) -> None:
    """GR_F of eq. (23) must lie in parameters.params.GEAR_RATIO_RANGE (eq. (5) stays positive)."""
    problem = P.range_problem("fixed_gear.ratio", ratio)
    if problem is None:
        return
    if ratio > 1:
        hint = "raise robot.design_speed_m_s or lower robot.wheel_radius_m"
        if sized_motor:
            hint += ", lower motor.max_voltage_V"
    else:
        hint = "lower robot.design_speed_m_s or raise robot.wheel_radius_m"
    raise InfeasibleError(
        f"sizing: eqs. (22)-(23) give a fixed gear ratio GR_F = {_show(ratio)} (motor speed of "
        f"maximum efficiency {_show(w_eff)} rad/s over the wheel speed {_show(wheel_speed)} rad/s "
        f"at {design}); it must be {problem}: {hint}, or give [fixed_gear] ratio")



@dataclass(frozen=True)
class SizingIteration:
    required_power_W: float
    motor_mass_kg: float
    gearbox_mass_kg: float
    fixed_gear_ratio: float
    robot_mass_kg: float


@dataclass(frozen=True)
class SizingResult:
    """The fixed point of eqs. (17)-(26) and the path to it."""

    required_power_W: float
    motor_constant_Nm_per_A: float
    no_load_current_A: float
    armature_resistance_ohm: float
    no_load_speed_rad_s: float
    max_efficiency_speed_rad_s: float
    fixed_gear_ratio: float
    motor_mass_kg: float
    gearbox_mass_kg: float
    robot_mass_kg: float
    iterations: tuple[SizingIteration, ...] = field(default=())

    @property
    def iteration_count(self) -> int:
        return len(self.iterations)


def required_power_W(track_power_W: float, basis: str, motor_count: int, fixed_gear_efficiency: float) -> float:
    """P_req on the chosen basis (the paper's ambiguity; see :class:`SizingParams`)."""
    if basis == "track_total":
        return track_power_W
    if basis == "track_per_motor":
        return track_power_W / motor_count
    if basis == "motor_output":
        return track_power_W / (motor_count * fixed_gear_efficiency)
    raise ValueError(basis)


def size_drive(
    base_mass_kg: float,
    extra_mass_kg: float,
    wheel_radius_m: float,
    motor_count: int,
    design_speed_m_s: float,
    design_terrain: str,
    max_voltage_V: float,
    power_basis: str,
    efficiency_point: str,
    max_iterations: int = 50,
    tolerance_kg: float = 1e-9,
    motor: M.MotorConstants | None = None,
    fixed_gear_ratio: float | None = None,
) -> SizingResult:
    """Iterate eqs. (17)-(26) to a fixed point of the robot mass.

    ``extra_mass_kg`` is mass carried besides base, motors and gearboxes (CVTs in the
    added-mass scenario).  If ``motor`` (an object with the four motor constants) is
    given, eqs. (18)-(21) are skipped and only masses and the gear ratio iterate; if
    ``fixed_gear_ratio`` is given, eqs. (22)-(23) are skipped.
    Raises :class:`ConvergenceError` if the mass has not settled in ``max_iterations``.
    """
    ter = T.terrain_by_name(design_terrain, "robot.design_terrain")
    wheel_speed = design_speed_m_s / wheel_radius_m  # eq. (22)
    mass = base_mass_kg + extra_mass_kg
    ratio = fixed_gear_ratio if fixed_gear_ratio is not None else 1.0
    history = []
    change = math.nan
    design = (f"robot.design_speed_m_s = {design_speed_m_s:g} m/s on {ter.name}, "
              f"robot.wheel_radius_m = {wheel_radius_m:g} m")
    try:
        for _ in range(max_iterations):
            p_track = float(T.move_power_W(mass, design_speed_m_s, ter.k_m_s2, ter.b_m2_s3))
            p_req = required_power_W(p_track, power_basis, motor_count, float(TR.efficiency(ratio)))
            if not (_is_real(p_req) and math.isfinite(p_req) and p_req > 0):
                raise InfeasibleError(
                    f"sizing: the required power P_req = {_show(p_req)} W (sizing.power_basis = "
                    f"{power_basis!r}, robot mass {mass:.6g} kg, fixed gear ratio {ratio:.4g}, {design}) "
                    "must be finite and > 0 for the vendor fits (17)-(20): change the design speed, "
                    "the base mass or the fixed gear ratio")
            m_motor = motor_mass_kg(p_req)
            if motor is None:
                mot = size_motor(p_req, max_voltage_V)
            else:
                mot = motor
            w_eff = max_efficiency_speed_rad_s(
                mot, max_voltage_V, efficiency_point, p_req if efficiency_point == "required_power" else None
            )
            if fixed_gear_ratio is None:
                ratio = w_eff / wheel_speed  # eq. (23)
                _check_sized_ratio(ratio, w_eff, wheel_speed, design, motor is None)
            m_gb = gearbox_mass_kg(ratio, m_motor)
            new_mass = base_mass_kg + extra_mass_kg + motor_count * (m_motor + m_gb)  # eq. (26)
            if not (_is_real(new_mass) and math.isfinite(new_mass)):
                raise InfeasibleError(
                    f"sizing: eq. (26) gives a robot mass of {_show(new_mass)} kg at P_req = "
                    f"{_show(p_req)} W ({design}): lower robot.base_mass_kg or the design speed")
            history.append(SizingIteration(p_req, m_motor, m_gb, ratio, new_mass))
            if abs(new_mass - mass) < tolerance_kg:
                return SizingResult(
                    required_power_W=p_req,
                    motor_constant_Nm_per_A=mot.motor_constant_Nm_per_A,
                    no_load_current_A=mot.no_load_current_A,
                    armature_resistance_ohm=mot.armature_resistance_ohm,
                    no_load_speed_rad_s=mot.no_load_speed_rad_s,
                    max_efficiency_speed_rad_s=w_eff,
                    fixed_gear_ratio=ratio,
                    motor_mass_kg=m_motor,
                    gearbox_mass_kg=m_gb,
                    robot_mass_kg=new_mass,
                    iterations=tuple(history),
                )
            change = abs(new_mass - mass)
            mass = new_mass
    except (OverflowError, ZeroDivisionError) as e:
        # Python floats raise on ** overflow (1e300 ** 2); the ranges of parameters.params keep
        # a parameter file clear of this, so only direct calls with extreme values get here.
        raise InfeasibleError(
            f"sizing: eqs. (17)-(26) overflow ({e}) at robot mass {mass:.6g} kg, {design}: "
            "lower robot.base_mass_kg or the design speed, or raise the wheel radius") from None
    raise ConvergenceError(
        f"sizing: the robot mass did not settle within {max_iterations} iterations "
        f"(last change {change:.3g} kg, tolerance {tolerance_kg:g} kg); "
        "raise sizing.max_iterations or check the design speed and masses"
    )

"""Resolve a parameter set into the two robots compared: direct drive and CVT.

- ``direct``: fixed gear only; mass = base + motors + gearboxes (eq. 26); the motor and
  gear from ``[motor]``/``[fixed_gear]`` if given, otherwise from the sizing loop.
- ``cvt``: one CVT per motor added.  With ``sizing.cvt_motor = "shared"`` it keeps the
  direct-drive motor and gear and carries the CVT mass on top (the paper's Figs. 2-4);
  with ``"resized"`` the sizing loop runs again with the CVT mass (added mass, Figs. 6-7).

When the motor constants are given, the motor and gearbox masses still follow eqs. (17),
(24)-(25) at the design point, so that the mass is comparable with a sized design.
"""
from __future__ import annotations

from dataclasses import dataclass

from cvtplan.models.sizing import SizingResult, size_drive
from cvtplan.parameters.params import BatteryParams, CvtParams, MotorParams, Parameters, RobotParams


@dataclass(frozen=True)
class Configuration:
    """One resolved robot: everything the powertrain chain needs."""

    name: str
    has_cvt: bool
    mass_kg: float
    motor: MotorParams
    fixed_gear_ratio: float
    robot: RobotParams
    cvt: CvtParams
    battery: BatteryParams
    sizing: SizingResult

    @property
    def ratio_bounds(self) -> tuple[float, float]:
        return (self.cvt.ratio_min, self.cvt.ratio_max) if self.has_cvt else (1.0, 1.0)

    def resolved(self) -> dict:
        """What every JSON output reports for each configuration (docs/outputs.md)."""
        m = self.motor
        return {
            "mass_kg": self.mass_kg,
            "motor": {
                "motor_constant_Nm_per_A": m.motor_constant_Nm_per_A,
                "no_load_current_A": m.no_load_current_A,
                "armature_resistance_ohm": m.armature_resistance_ohm,
                "no_load_speed_rad_s": m.no_load_speed_rad_s,
                "max_voltage_V": m.max_voltage_V,
                "max_current_A": m.max_current_A,
                "rotor_inertia_kg_m2": m.rotor_inertia_kg_m2,
            },
            "fixed_gear_ratio": self.fixed_gear_ratio,
        }


def _size(params: Parameters, extra_mass_kg: float) -> SizingResult:
    r, s, ms = params.robot, params.sizing, params.motor
    return size_drive(
        base_mass_kg=r.base_mass_kg,
        extra_mass_kg=extra_mass_kg,
        wheel_radius_m=r.wheel_radius_m,
        motor_count=r.motor_count,
        design_speed_m_s=r.design_speed_m_s,
        # the file's own terrain or override of Table I, straight driving (no turning needed)
        design_terrain=params.terrain(r.design_terrain, "robot.design_terrain", need_turning=False),
        max_voltage_V=ms.max_voltage_V,
        power_basis=s.power_basis,
        efficiency_point=s.efficiency_point,
        max_iterations=s.max_iterations,
        tolerance_kg=s.tolerance_kg,
        motor=ms.as_motor() if ms.is_given else None,
        fixed_gear_ratio=params.fixed_gear.ratio,
    )


def _motor(params: Parameters, sized: SizingResult) -> MotorParams:
    ms = params.motor
    if ms.is_given:
        return ms.as_motor()
    return MotorParams(sized.motor_constant_Nm_per_A, sized.no_load_current_A,
                       sized.armature_resistance_ohm, sized.no_load_speed_rad_s,
                       ms.max_voltage_V, ms.max_current_A, ms.rotor_inertia_kg_m2)


def resolve(params: Parameters) -> dict[str, Configuration]:
    """``{"direct": ..., "cvt": ...}`` for a parameter set (runs the sizing loop as needed)."""
    cvt_mass = params.robot.motor_count * params.cvt.mass_kg
    d = _size(params, 0.0)
    direct = Configuration("direct", False, d.robot_mass_kg, _motor(params, d), d.fixed_gear_ratio,
                           params.robot, params.cvt, params.battery, d)
    if params.sizing.cvt_motor == "resized":
        c = _size(params, cvt_mass)
        cvt = Configuration("cvt", True, c.robot_mass_kg, _motor(params, c), c.fixed_gear_ratio,
                            params.robot, params.cvt, params.battery, c)
    else:
        cvt = Configuration("cvt", True, d.robot_mass_kg + cvt_mass, direct.motor,
                            direct.fixed_gear_ratio, params.robot, params.cvt, params.battery, d)
    return {"direct": direct, "cvt": cvt}

"""Steady-state DC motor, paper eqs. (9)-(13) with R_h from eq. (10).

With armature current I, eq. (9) reads V = V_emf + R_a I and gives
    I = (P_m,out + V_emf^2 / R_h) / V_emf = T / K + V_emf / R_h,
i.e. a torque current plus a no-load current that grows with speed: the no-load loss is a
shunt resistance R_h = K omega_0 / I_0 (eq. 10), so V_emf / R_h = I_0 omega / omega_0.
Eq. (12) is then P_m,in = V (V - V_emf) / R_a = V I, and eq. (13) eta = P_m,out / P_m,in.

The functions take the shaft torque rather than the power so that they stay finite at zero
speed (P / omega is never formed).  ``motor`` is any object with the attributes of
:class:`cvtplan.parameters.params.MotorParams` (floats or CasADi symbols).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from cvtplan.models import _backend as B

if TYPE_CHECKING:
    from cvtplan.models._backend import Value


class MotorConstants(Protocol):
    """What eqs. 9-13 read of a motor: its four constants (parameters.params.MotorParams, or the
    sizing loop's motor while it iterates)."""

    motor_constant_Nm_per_A: float
    no_load_current_A: float
    armature_resistance_ohm: float
    no_load_speed_rad_s: float


def shunt_resistance_ohm(motor: MotorConstants) -> float:
    """Eq. (10): R_h = K omega_0 / I_0."""
    return motor.motor_constant_Nm_per_A * motor.no_load_speed_rad_s / motor.no_load_current_A


def back_emf_V(speed_rad_s: Value, motor: MotorConstants) -> Value:
    """Eq. (11): V_emf = K omega."""
    return motor.motor_constant_Nm_per_A * speed_rad_s


def current_A(torque_Nm: Value, speed_rad_s: Value, motor: MotorConstants) -> Value:
    """Eq. (9) solved for the current: I = T/K + V_emf/R_h (T = P_m,out / omega)."""
    return torque_Nm / motor.motor_constant_Nm_per_A + back_emf_V(speed_rad_s, motor) / (
        shunt_resistance_ohm(motor)
    )


def voltage_V(current_A_: Value, speed_rad_s: Value, motor: MotorConstants) -> Value:
    """Eq. (9): V = V_emf + R_a I."""
    return back_emf_V(speed_rad_s, motor) + motor.armature_resistance_ohm * current_A_


def input_power_W(current_A_: Value, speed_rad_s: Value, motor: MotorConstants) -> Value:
    """Eq. (12): P_m,in = V (V - V_emf) / R_a = V I."""
    return voltage_V(current_A_, speed_rad_s, motor) * current_A_


def operating_point(torque_Nm: Value, speed_rad_s: Value, motor: MotorConstants) -> dict[str, Value]:
    """Current, voltage, input power and efficiency (eq. 13) for a torque and a speed.

    Efficiency is P_out / P_in where P_in > 0, else 0 (standstill or braking).
    Returns a dict of arrays/floats/symbols keyed with units.
    """
    i = current_A(torque_Nm, speed_rad_s, motor)
    v = voltage_V(i, speed_rad_s, motor)
    p_in = input_power_W(i, speed_rad_s, motor)
    p_out = torque_Nm * speed_rad_s
    safe = B.fmax(p_in, 1e-300)
    eta = B.where(p_in > 0, p_out / safe, 0.0 * p_in)
    return {
        "current_A": i,
        "voltage_V": v,
        "input_power_W": p_in,
        "output_power_W": p_out,
        "efficiency": eta,
    }


def full_voltage_efficiency(speed_rad_s: Value, motor: MotorConstants, voltage_V_: Value) -> Value:
    """Efficiency along the motor's curve at a fixed applied voltage (e.g. V_max).

    At voltage V the current is I = (V - K omega)/R_a; the output power is what eq. (9)
    leaves after the no-load loss: P_out = V_emf I - V_emf^2 / R_h.  Used by the sizing loop
    to read the "speed at which the motor achieved maximum efficiency" (Section III).
    """
    emf = back_emf_V(speed_rad_s, motor)
    i = (voltage_V_ - emf) / motor.armature_resistance_ohm
    p_out = emf * i - emf**2 / shunt_resistance_ohm(motor)
    p_in = voltage_V_ * i
    return B.where(p_in > 0, p_out / B.fmax(p_in, 1e-300), 0.0 * p_in)

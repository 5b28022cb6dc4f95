"""Symbolic (CasADi SX) and numeric evaluation of the same physics agree to 1e-12.

Each function is called once with SX symbols; a casadi.Function built from that expression
is evaluated at random points and compared with the float call of the same function.
"""
import math
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from cvtplan.models import battery as BAT
from cvtplan.models import motor as M
from cvtplan.models import powertrain as PT
from cvtplan.models import resolve
from cvtplan.models import terrain as T
from cvtplan.models import transmission as TR
from cvtplan.models.terrain import TERRAINS
from cvtplan.parameters import paper_preset

RNG_SEED = 20240611
POINTS = 40


def close(sym_value, num_value):
    return math.isclose(float(sym_value), float(num_value), rel_tol=1e-12, abs_tol=1e-12)


def compare(fn, bounds, points=POINTS, seed=RNG_SEED):
    """fn(*args) -> float; build it on SX, evaluate both ways at uniform random points in bounds."""
    xs = [ca.SX.sym(f"x{j}") for j in range(len(bounds))]
    f = ca.Function("f", xs, [fn(*xs)])
    rng = np.random.default_rng(seed)
    bad = []
    for _ in range(points):
        args = [float(rng.uniform(lo, hi)) for lo, hi in bounds]
        s, n = float(f(*args)), float(fn(*args))
        if not close(s, n):
            bad.append((args, s, n))
    return bad


TERRAIN_CASES = {
    "ground_loss_W": (lambda m, v, k, b: T.ground_loss_W(m, v, k, b), [(50, 150), (0, 5), (0.8, 1.6), (0, 0.7)]),
    "track_loss_W": (lambda m, v: T.track_loss_W(m, v), [(50, 150), (0, 5)]),
    "move_power_W": (lambda m, v, k, b: T.move_power_W(m, v, k, b), [(50, 150), (0, 5), (0.8, 1.6), (0, 0.7)]),
    "resistance_force_N": (lambda m, v, k, b: T.resistance_force_N(m, v, k, b, 0.05),
                           [(50, 150), (0, 0.2), (0.8, 1.6), (0, 0.7)]),
    "track_power_W low": (lambda m, v, k, b: T.track_power_W(m, v, k, b, 0.05),
                          [(50, 150), (0, 0.1), (0.8, 1.6), (0, 0.7)]),
    "track_power_W": (lambda m, v, k, b: T.track_power_W(m, v, k, b, 0.05),
                      [(50, 150), (0, 5), (0.8, 1.6), (0, 0.7)]),
}


@pytest.mark.parametrize("name", sorted(TERRAIN_CASES))
def test_terrain_sx_equals_numeric(name):
    fn, bounds = TERRAIN_CASES[name]
    assert compare(fn, bounds) == [], f"terrain.{name}: SX and float differ"


TRANSMISSION_CASES = {
    "efficiency below 1": (lambda r: TR.efficiency(r), [(0.3, 1.0)]),
    "efficiency above 1": (lambda r: TR.efficiency(r), [(1.0, 40.0)]),
    "efficiency_from_log_magnitude": (lambda s: TR.efficiency_from_log_magnitude(s), [(0, 3)]),
    "output_speed_rad_s": (lambda w, r: TR.output_speed_rad_s(w, r), [(0, 800), (0.5, 30)]),
}


@pytest.mark.parametrize("name", sorted(TRANSMISSION_CASES))
def test_transmission_sx_equals_numeric(name):
    fn, bounds = TRANSMISSION_CASES[name]
    assert compare(fn, bounds) == [], f"transmission.{name}: SX and float differ"


def _motor(k, i0, ra, w0):
    return SimpleNamespace(motor_constant_Nm_per_A=k, no_load_current_A=i0,
                           armature_resistance_ohm=ra, no_load_speed_rad_s=w0)


MOTOR_BOUNDS = [(0.02, 0.06), (0.5, 2.0), (0.05, 0.5), (500, 900)]
MOTOR_CASES = {
    # symbolic torque, speed and motor constants
    **{f"operating_point.{key}": (
        (lambda key: lambda t, w, k, i0, ra, w0: M.operating_point(t, w, _motor(k, i0, ra, w0))[key])(key),  # noqa: B023  (bound by the outer lambda)
        [(0.0, 3.0), (0.0, 800.0), *MOTOR_BOUNDS])
       for key in ("current_A", "voltage_V", "input_power_W", "output_power_W", "efficiency")},
    "shunt_resistance_ohm": (lambda k, i0, ra, w0: M.shunt_resistance_ohm(_motor(k, i0, ra, w0)), MOTOR_BOUNDS),
    "full_voltage_efficiency": (lambda w, k, i0, ra, w0: M.full_voltage_efficiency(w, _motor(k, i0, ra, w0), 28.8),
                                [(1.0, 700.0), *MOTOR_BOUNDS]),
}


@pytest.mark.parametrize("name", sorted(MOTOR_CASES))
def test_motor_sx_equals_numeric(name):
    fn, bounds = MOTOR_CASES[name]
    assert compare(fn, bounds) == [], f"motor.{name}: SX and float differ"


BATTERY_CASES = {
    "rated_power_W": (lambda v, c, r: BAT.rated_power_W(v, c, r, 8), [(12, 48), (1, 20), (1, 30)]),
    "nominal_energy_J": (lambda v, c: BAT.nominal_energy_J(v, c, 8), [(12, 48), (1, 20)]),
    "peukert_step_constant": (lambda dt, n: BAT.peukert_step_constant(28.8, 7.2, 20.0, n, dt), [(1e-3, 100), (1, 1.5)]),
    "peukert_step_energy_J": (lambda p, dt, n: BAT.peukert_step_energy_J(p, 28.8, 7.2, 20.0, n, dt),
                              [(0, 500), (1e-3, 100), (1, 1.5)]),
    "soc_rate_W": (lambda p, pr, n: BAT.soc_rate_W(p, pr, n), [(-10, 2000), (10, 200), (1, 1.5)]),
}


@pytest.mark.parametrize("name", sorted(BATTERY_CASES))
def test_battery_sx_equals_numeric(name):
    fn, bounds = BATTERY_CASES[name]
    assert compare(fn, bounds) == [], f"battery.{name}: SX and float differ"


@pytest.fixture(scope="module")
def paper_robots():
    return resolve(paper_preset())


OP_KEYS = ("moving", "traction_force_N", "track_power_W", "drivetrain_efficiency", "motor_speed_rad_s",
           "motor_torque_Nm", "motor_current_A", "motor_voltage_V", "motor_output_power_W",
           "motor_input_power_W", "battery_power_W", "motor_efficiency", "powertrain_efficiency")


@pytest.mark.parametrize("which", ["direct", "cvt"])
@pytest.mark.parametrize("terrain", sorted(TERRAINS))
@pytest.mark.parametrize("speed_range", [(0.0, 0.06), (0.0, 4.0)])
def test_powertrain_operating_point_sx_equals_numeric(paper_robots, which, terrain, speed_range):
    cfg = paper_robots[which]
    v, r, a, g, dr = (ca.SX.sym(n) for n in ("v", "r", "a", "g", "dr"))
    op = PT.operating_point(cfg, TERRAINS[terrain], v, r, a, g, dr)
    f = ca.Function("op", [v, r, a, g, dr], [op[k] for k in OP_KEYS])
    rng = np.random.default_rng(RNG_SEED)
    bad = []
    for _ in range(POINTS):
        args = (float(rng.uniform(*speed_range)), float(rng.uniform(0.57, 2.0)), float(rng.uniform(-1, 1)),
                float(rng.uniform(-15, 15)), float(rng.uniform(-0.5, 0.5)))
        sym = f(*args)
        num = PT.operating_point(cfg, TERRAINS[terrain], *args)
        bad += [(k, args) for k, s in zip(OP_KEYS, sym, strict=True) if not close(s, num[k])]
    assert bad == [], f"powertrain.operating_point: SX and float differ at {bad[:3]}"


@pytest.mark.parametrize("which", ["direct", "cvt"])
def test_powertrain_sx_at_standstill_and_the_thresholds(paper_robots, which):
    cfg = paper_robots[which]
    v = ca.SX.sym("v")
    op = PT.operating_point(cfg, TERRAINS["asphalt"], v, 1.0)
    f = ca.Function("op", [v], [op[k] for k in OP_KEYS])
    speeds = (0.0, 1e-300, 1e-9, cfg.robot.standstill_speed_m_s, cfg.robot.low_speed_floor_m_s)
    bad = []
    for s in speeds:
        num = PT.operating_point(cfg, TERRAINS["asphalt"], s, 1.0)
        bad += [(k, s) for k, val in zip(OP_KEYS, f(s), strict=True) if not close(val, num[k])]
    assert bad == [], f"SX and float differ at the special speeds: {bad}"

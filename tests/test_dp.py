"""cvtplan.ocp.verification.dp: the vectorised windowed DP equals a brute-force enumeration; plan --method dp."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.verification.dp import path_energy_J, ratio_grid, solve_dp
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset


def _params(rate=math.inf, inertia=0.0):
    return paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=rate),
                                  motor=MotorSection(rotor_inertia_kg_m2=inertia))


def _path_energy(cfg, md, path):
    """The energy of one knot schedule, by a plain loop over models.powertrain with the DP's
    documented rule (4-point Gauss-Legendre per interval; +inf past the rate or voltage
    limit): written here, not ocp.verification.dp's path_energy_J."""
    t, v = md.time_s, md.speed_m_s
    xg, wg = np.polynomial.legendre.leggauss(4)
    s, wts = 0.5 * (xg + 1.0), 0.5 * wg
    e = 0.0
    for k in range(t.size - 1):
        h = t[k + 1] - t[k]
        a = (v[k + 1] - v[k]) / h
        u = (path[k + 1] - path[k]) / h
        if abs(u) > cfg.cvt.max_ratio_rate_per_s * (1 + 1e-12):
            return math.inf
        vv = v[k] + s * (v[k + 1] - v[k])
        r = path[k] + s * (path[k + 1] - path[k])
        f = PT.traction_force_N(cfg, TERRAINS[md.terrain[k]], vv, a, md.grade_percent[k])
        op = PT.operating_point_from_force(cfg, vv, f, r, a, u)
        if np.any(op["motor_voltage_V"] > cfg.motor.max_voltage_V):
            return math.inf
        e += h * float(np.sum(wts * BAT.soc_rate_W(op["battery_power_W"], cfg.battery.rated_power_W,
                                                   cfg.battery.peukert_exponent)))
    return e


def _brute(cfg, md, grid, start):
    """The lowest energy of every knot schedule on the grid (the enumeration tests the
    recursion and the rate window, not the quadrature)."""
    return min(_path_energy(cfg, md, grid[[start, *rest]])
               for rest in itertools.product(range(grid.size), repeat=md.time_s.size - 1))


@pytest.mark.parametrize("rate", [math.inf, 0.1])
def test_dp_equals_brute_force_enumeration(rate):
    cfg = resolve(_params(rate, inertia=1e-3))["cvt"]
    t = np.array([0.0, 1.0, 2.0, 3.0])
    md = MissionData("short", t, np.array([0.5, 1.2, 2.2, 1.0]), ("asphalt",) * 4, np.zeros(4))
    grid = ratio_grid(cfg, 7)
    dp = solve_dp(cfg, md, n_ratios=7, initial_ratio=float(grid[3]), method="segments")
    ref = _brute(cfg, md, grid, 3)
    assert abs(dp.battery_energy_J / ref - 1) < 1e-12
    # the node recursion's schedule is one of the enumerated ones: never below the best
    nodes = solve_dp(cfg, md, n_ratios=7, initial_ratio=float(grid[3]))
    assert nodes.battery_energy_J >= ref * (1 - 1e-12)
    # and its energy is that schedule's, evaluated here
    assert nodes.battery_energy_J == pytest.approx(_path_energy(cfg, md, nodes.knot_ratio), rel=1e-13)
    # ocp.verification.dp's own path energy agrees with the loop on a schedule off the grid
    path = np.array([1.1, 1.05, 1.0, 0.93])
    e_path = _path_energy(cfg, md, path)
    assert math.isfinite(e_path) and path_energy_J(cfg, md, path) == pytest.approx(e_path, rel=1e-13)


def _wave(seconds=600.0):
    t = np.arange(0.0, seconds + 0.5)
    v = np.clip(0.9 + 0.6 * np.sin(2 * np.pi * t / 90.0) + 0.3 * np.sin(2 * np.pi * t / 17.0), 0.0, None)
    v[(t % 200) < 20] = 0.0
    return MissionData("wave", t, v, ("asphalt",) * t.size, np.zeros(t.size))


@pytest.mark.parametrize("rate, inertia", [(math.inf, 0.0), (0.05, 1e-4)])
def test_the_node_recursion_is_within_the_grid_error_of_the_exact_one(rate, inertia):
    """Same grid: the node recursion's schedule (exact energy) against the exact recursion's
    optimum on that grid, which is the lowest any grid schedule can reach."""
    cfg = resolve(_params(rate, inertia))["cvt"]
    md = _wave(300.0)
    exact = solve_dp(cfg, md, n_ratios=41, method="segments")
    nodes = solve_dp(cfg, md, n_ratios=41)
    assert exact.battery_energy_J <= nodes.battery_energy_J * (1 + 1e-12)
    assert nodes.battery_energy_J / exact.battery_energy_J - 1 < 2e-4
    assert np.all(np.abs(np.diff(nodes.knot_ratio)) <= rate * (1 + 1e-9))


def test_plan_method_dp_is_feasible_and_above_the_collocation_optimum():
    t = np.arange(0.0, 121.0)
    v = np.clip(0.8 + 0.7 * np.sin(2 * np.pi * t / 60.0), 0.0, None)
    md = MissionData("sine", t, v, ("asphalt",) * t.size, np.zeros(t.size))
    p = _params(rate=0.05, inertia=1e-4)
    ocp = plan(md, p)
    dp = plan(md, p, PlanOptions(method="dp", dp_levels=161))
    assert dp.cvt.feasible.all()
    assert np.max(np.abs(np.diff(dp.knot_ratio))) <= 0.05 * (1 + 1e-9)
    e_ocp, e_dp = ocp.cvt.battery_energy_J, dp.cvt.battery_energy_J
    assert e_ocp <= e_dp * (1 + 2e-5) and e_dp / e_ocp - 1 < 2e-3  # the stated grid error
    assert "ratio levels" in dp.solver.status


# ------------------------------------------------- one evaluation of every schedule (issue 28)
#: The collocation optimum's own precision besides its mesh error estimate: the rate
#: regularisation and the solver's tolerance move it by up to this much (docs/outputs.md,
#: the floor tests/test_mesh.py holds the refined plans to).
OPTIMUM_FLOOR_REL = 1e-5


def _both(mission):
    return plan(mission, paper_preset()), plan(mission, paper_preset(), PlanOptions(method="dp"))


def _assert_dp_above_optimum_and_direct_unchanged(ocp, dp):
    e_ocp, e_dp = ocp.cvt.battery_energy_J, dp.cvt.battery_energy_J
    stated = max(abs(ocp.energy_error_J("cvt")), OPTIMUM_FLOOR_REL * e_ocp)
    # the DP's schedule is one of the schedules the optimum is the least of: never below it
    # beyond the optimum's stated error (before: 8.3e-4 below on yard-creep, 1.9e-4 on eod-paper)
    assert e_dp >= e_ocp - stated, (e_dp, e_ocp, stated)
    # each energy is the dense check's integral of its own schedule (one evaluation)
    assert e_dp == pytest.approx(dp.cvt_check.energy_J, rel=1e-15)
    assert e_ocp == pytest.approx(ocp.cvt_check.energy_J, rel=1e-15)
    # direct drive has no decision: its energy does not depend on the method
    d_ocp, d_dp = ocp.direct.evaluation.battery_energy_J, dp.direct.evaluation.battery_energy_J
    assert d_dp == pytest.approx(d_ocp, rel=1e-9, abs=0.0), (d_dp, d_ocp)


def test_dp_and_collocation_evaluate_their_schedules_alike_on_a_creeping_mission():
    """A creep from rest with standstill and low-speed-floor crossings (the kinks the
    collocation mesh gets knots at): before, the DP planned without those knots and its
    quadrature put it 0.9 % below the optimum and moved direct drive by 0.35 %."""
    t = np.array([0.0, 1.0, 15.0, 30.0, 45.0, 60.0])
    v = np.array([0.0, 0.3, 0.3, 0.1, 0.4, 0.0])
    ocp, dp = _both(MissionData("creep", t, v, ("asphalt",) * t.size, np.zeros(t.size)))
    _assert_dp_above_optimum_and_direct_unchanged(ocp, dp)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["eod-paper", "constant-0.16", "site-inspection", "patrol"])
def test_dp_is_never_below_the_optimum_on_the_built_in_missions(name):
    from cvtplan.missions import load_mission
    _assert_dp_above_optimum_and_direct_unchanged(*_both(load_mission(name)))

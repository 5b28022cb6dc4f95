"""The planner's optimum checked independently: quasi-static bound, DP, re-simulation,
mesh refinement, rate limits, failure reporting."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions, SolverOptions
from cvtplan.ocp.plan import plan, rate_feasible
from cvtplan.ocp.solvers.solve import SolverFailure
from cvtplan.ocp.verification.dp import solve_dp
from cvtplan.ocp.verification.resimulate import resimulate_energy_J
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset


def sine_mission(duration_s=300.0, period_s=100.0, mean=0.8, amp=0.7, dt=1.0, terrain="asphalt"):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    v = np.clip(mean + amp * np.sin(2 * np.pi * t / period_s), 0.0, None)
    return MissionData("sine", t, v, (terrain,) * t.size, np.zeros(t.size))


def stop_and_go():
    """Starts and ends at rest, with a stop in the middle and a 5 % climb."""
    t = np.arange(0.0, 241.0)
    v = np.interp(t, [0, 20, 90, 110, 130, 150, 220, 240], [0, 1.5, 1.5, 0, 0, 0.3, 0.3, 0])
    g = np.where((t > 150) & (t < 220), 5.0, 0.0)
    ter = tuple("grass" if x > 130 else "asphalt" for x in t)
    return MissionData("stop-and-go", t, v, ter, g)


def params(rate=math.inf, inertia=0.0):
    return paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=rate),
                                  motor=MotorSection(rotor_inertia_kg_m2=inertia))


@pytest.fixture(scope="module")
def free_plan():
    return plan(sine_mission(), params())


@pytest.mark.parametrize("mission", [sine_mission(), stop_and_go()], ids=["sine", "stop-and-go"])
def test_unconstrained_optimum_equals_quasi_static_bound(mission):
    """No rate limit, no rotor inertia: the OCP is the pointwise optimum (within 0.05 %)."""
    res = plan(mission, params())
    e, bound = res.cvt.battery_energy_J, res.bound.battery_energy_J
    assert e >= bound * (1 - 5e-4), "the OCP may not beat the pointwise optimum"
    assert abs(e - bound) / bound < 5e-4


def test_tight_rate_limit_costs_energy_and_is_respected():
    rate = 0.01
    res = plan(sine_mission(), params(rate=rate))
    assert res.cvt.battery_energy_J > res.bound.battery_energy_J * (1 + 1e-4)
    assert np.max(np.abs(res.knot_rate_per_s)) <= rate * (1 + 1e-6)
    assert np.max(np.abs(np.diff(res.knot_ratio) / np.diff(res.mission.time_s))) <= rate * (1 + 1e-6)


@pytest.mark.parametrize("rate,inertia", [(math.inf, 0.0), (0.02, 1e-4)])
def test_resimulation_reproduces_energy(rate, inertia):
    mission = stop_and_go()
    res = plan(mission, params(rate, inertia))
    sim = resimulate_energy_J(res.configs["cvt"], mission, res.knot_ratio)
    assert abs(sim["battery_energy_J"] / res.cvt.battery_energy_J - 1) < 1e-3
    assert abs(sim["electrical_energy_J"] / res.cvt.electrical_energy_J - 1) < 1e-3


def test_direct_drive_resimulation_matches():
    mission = stop_and_go()
    res = plan(mission, params())
    sim = resimulate_energy_J(res.configs["direct"], mission, np.ones(mission.time_s.size))
    assert abs(sim["battery_energy_J"] / res.direct.evaluation.battery_energy_J - 1) < 1e-3


def test_halving_the_grid_changes_energy_little():
    mission = sine_mission(duration_s=200.0, period_s=200.0, amp=0.5)
    p = params(rate=0.05, inertia=1e-4)
    coarse = plan(mission, p)
    fine = plan(mission, p, PlanOptions(refine=2))
    assert abs(fine.cvt.battery_energy_J / coarse.cvt.battery_energy_J - 1) < 1e-4


@pytest.mark.parametrize("scheme,degree", [("radau", 2), ("radau", 4), ("legendre", 3)])
def test_schemes_agree(free_plan, scheme, degree):
    res = plan(sine_mission(), params(), PlanOptions(scheme=scheme, degree=degree))
    assert abs(res.cvt.battery_energy_J / free_plan.cvt.battery_energy_J - 1) < 1e-3


def test_dynamic_programming_agrees_without_rate_limit():
    mission = sine_mission(duration_s=120.0, period_s=60.0)
    res = plan(mission, params(inertia=1e-4))
    dp = solve_dp(res.configs["cvt"], mission, n_ratios=161, initial_ratio=float(res.knot_ratio[0]))
    # the DP grid optimum is feasible for the NLP, so the NLP is at least as good (to quadrature)
    assert res.cvt.battery_energy_J <= dp.battery_energy_J * (1 + 2e-5)
    assert abs(dp.battery_energy_J / res.cvt.battery_energy_J - 1) < 1e-4


def test_dynamic_programming_agrees_with_rate_limit():
    mission = sine_mission(duration_s=120.0, period_s=60.0)
    res = plan(mission, params(rate=0.05, inertia=1e-4))
    dp = solve_dp(res.configs["cvt"], mission, n_ratios=161, initial_ratio=float(res.knot_ratio[0]))
    assert res.cvt.battery_energy_J <= dp.battery_energy_J * (1 + 2e-5)
    assert dp.battery_energy_J / res.cvt.battery_energy_J - 1 < 2e-3


def test_ratio_stays_in_bounds_and_sits_on_the_kink(free_plan):
    cfg = free_plan.configs["cvt"]
    r = free_plan.knot_ratio
    assert r.min() >= cfg.cvt.ratio_min - 1e-8 and r.max() <= cfg.cvt.ratio_max + 1e-8
    # the sine reaches 1.5 m/s: Fig. 4's plateau at exactly 1 (quasi-static 1.6-2.5 m/s) is
    # not reached, but low speeds sit at the upper bound 2.0
    v = free_plan.mission.speed_m_s
    assert np.all(np.abs(r[(v > 0.15) & (v < 0.35)] - 2.0) < 1e-6)


def test_plateau_at_ratio_one_is_exact():
    t = np.arange(0.0, 121.0)
    v = np.full(t.size, 2.0)
    res = plan(MissionData("cruise", t, v, ("asphalt",) * t.size, np.zeros(t.size)), params())
    assert np.max(np.abs(res.knot_ratio - 1.0)) < 1e-6


def test_voltage_limit_respected():
    t = np.arange(0.0, 61.0)
    v = np.full(t.size, 3.0)  # beyond direct drive's top speed (about 2.56 m/s)
    res = plan(MissionData("fast", t, v, ("asphalt",) * t.size, np.zeros(t.size)), params())
    vmax = res.configs["cvt"].motor.max_voltage_V
    assert np.max(res.cvt.quantities["motor_voltage_V"]) <= vmax * (1 + 1e-6)
    assert not res.direct.feasible and res.saving_percent is None
    spans = res.direct.infeasible_spans
    assert spans[0]["start_s"] == 0.0 and spans[-1]["end_s"] == 60.0


def test_infeasible_mission_names_span_and_limit():
    t = np.arange(0.0, 101.0)
    v = np.where((t >= 40) & (t <= 60), 6.0, 1.0)
    with pytest.raises(InfeasibleError) as e:
        plan(MissionData("too-fast", t, v, ("asphalt",) * t.size, np.zeros(t.size)), params())
    msg = str(e.value)
    assert "t = 39-61 s" in msg and "6 m/s asked" in msg and "best reachable" in msg
    assert "max_voltage_V" in msg


def test_iteration_cap_is_reported():
    with pytest.raises(SolverFailure) as e:
        plan(sine_mission(), params(rate=0.01), PlanOptions(solver=SolverOptions(max_iter=2)))
    assert "iteration cap (2)" in str(e.value) and "--max-iter" in str(e.value)


def test_one_sample_mission_rejected():
    m = MissionData("one", np.array([0.0]), np.array([1.0]), ("asphalt",), np.zeros(1))
    with pytest.raises(InputError, match="one sample"):
        plan(m, params())


def test_regeneration_rejected_clearly():
    from cvtplan.parameters.params import RobotParams
    p = paper_preset().replace(robot=RobotParams(regenerative_braking=True))
    with pytest.raises(InputError, match="regenerative_braking"):
        plan(sine_mission(), p)


def test_rate_feasible_projection():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    x = rate_feasible(t, np.array([2.0, 0.6, 2.0, 2.0]), 0.5, 0.57, 2.0)
    assert np.allclose(x, [2.0, 1.5, 2.0, 2.0])


def test_sample_on_any_grid(free_plan):
    t = np.linspace(0.0, 300.0, 1234)
    s = free_plan.sample(t)
    assert s["cvt"]["cvt_ratio"].shape == t.shape
    # the running energy ends at the reported total and is exact at the mission's samples
    assert s["cvt"]["battery_energy_J"][-1] == pytest.approx(free_plan.cvt.battery_energy_J, rel=1e-12)
    on_knots = free_plan.sample()
    running = np.concatenate([[0.0], np.cumsum(free_plan.cvt.interval_battery_J)])
    assert np.allclose(on_knots["cvt"]["battery_energy_J"], running, rtol=1e-12, atol=1e-9)
    assert np.all(np.diff(on_knots["cvt"]["battery_energy_J"]) >= 0), "no regeneration: never charges"
    assert np.all(np.isfinite(s["cvt"]["motor_voltage_V"]))


@pytest.mark.parametrize("rate", [math.inf, 0.05])
def test_rate_regularisation_moves_energy_less_than_0_01_percent(rate):
    mission = stop_and_go()
    reg = plan(mission, params(rate=rate))
    raw = plan(mission, params(rate=rate), PlanOptions(rate_regularisation=0.0))
    assert abs(reg.cvt.battery_energy_J / raw.cvt.battery_energy_J - 1) < 1e-4


def test_plan_profile_api_takes_arrays_and_validates():
    from cvtplan.ocp.plan import plan_profile
    t = np.arange(0.0, 61.0)
    res = plan_profile(t, np.full(t.size, 0.5), terrain="grass")
    grid = res.on_collocation_grid()
    assert np.all(np.diff(grid["time_s"]) > 0) and grid["cvt_ratio"].size == 3 * 60
    assert res.battery_energy_J > 0
    with pytest.raises(InputError, match="speed_m_s"):
        plan_profile(t, np.full(t.size, -1.0))
    with pytest.raises(InputError, match="terrain"):
        plan_profile(t, np.full(t.size, 0.5), terrain="grsas")


def test_too_slow_for_a_current_limit_is_reported_as_such():
    """Eq. (1)'s low-speed force needs more current than a 12 A limit at a crawl."""
    t = np.arange(0.0, 61.0)
    v = np.where(t < 30, 0.06, 1.0)
    p = paper_preset().replace(motor=MotorSection(max_current_A=12.0))
    with pytest.raises(InfeasibleError) as e:
        plan(MissionData("crawl", t, v, ("asphalt",) * t.size, np.zeros(t.size)), p)
    msg = str(e.value)
    assert "max_current_A 12 A" in msg and "slowest drivable" in msg and "drive at least that fast" in msg
    slowest = float(msg.split("slowest drivable ")[1].split(" m/s")[0])
    # independently: at the reported speed some ratio keeps the current within 12 A, just below it none
    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import TERRAINS
    from cvtplan.ocp.verification.quasi_static import optimal_ratio
    cfg = resolve(p)["cvt"]
    _, ok = optimal_ratio(cfg, TERRAINS["asphalt"], np.array([slowest * 1.002, slowest * 0.99]))
    assert ok.tolist() == [True, False]


@pytest.mark.parametrize("inertia", [1e-4, 1e-3, 1e-2])
def test_from_rest_rotor_inertia_never_beats_the_bound(inertia):
    """From rest the rotors hold no energy: inertia can only cost (the review's exploit)."""
    res = plan(stop_and_go(), params(inertia=inertia))
    assert res.cvt.battery_energy_J >= res.bound.battery_energy_J * (1 - 1e-6)


def test_in_motion_start_fixes_the_initial_ratio_and_bounds_the_gain():
    """Starting in motion, the initial ratio is the quasi-static optimum there, so the only
    energy the planner can take from the rotors is what they held at the start (J = 1e-2 is
    a deliberately large rotor, to make the effect visible)."""
    from scipy.optimize import minimize_scalar

    from cvtplan.models import powertrain as PT
    from cvtplan.models.terrain import TERRAINS
    t = np.arange(0.0, 11.0)
    v = np.ones(t.size)
    res = plan(MissionData("cruise", t, v, ("asphalt",) * t.size, np.zeros(t.size)), params(inertia=1e-2))
    # independent reference: scipy's bounded scalar minimiser of the battery power at 1 m/s
    # (steady, no rate) on each smooth branch of eq. 5 (the |ln GR| kink at 1), and GR = 1
    cfg = res.configs["cvt"]

    def power(r):
        return float(np.asarray(PT.operating_point(cfg, TERRAINS["asphalt"], np.array([1.0]), r, 0.0, 0.0)
                                ["battery_power_W"]).ravel()[0])

    cands = [1.0] + [minimize_scalar(power, bounds=b, method="bounded", options={"xatol": 1e-12}).x
                     for b in ((cfg.cvt.ratio_min, 1.0), (1.0, cfg.cvt.ratio_max))]
    expected_r0 = [min(cands, key=power)]
    assert res.knot_ratio[0] == pytest.approx(expected_r0[0], abs=1e-6)
    # n J omega^2 / 2 with omega = v GR GR_F / r_w, by hand
    w0 = 1.0 * expected_r0[0] * cfg.fixed_gear_ratio / 0.1
    rotor0 = 0.5 * 2 * 1e-2 * w0**2
    assert res.cvt.initial_rotor_energy_J == pytest.approx(rotor0, rel=1e-5)
    # released to the track, that energy replaces at most what the battery would have paid for
    # it through the powertrain (battery energy per joule of track work at the bound)
    worth = rotor0 * res.bound.battery_energy_J / res.bound.track_energy_J
    assert res.cvt.battery_energy_J >= res.bound.battery_energy_J - worth
    assert res.cvt.battery_energy_J < res.bound.battery_energy_J  # and the gain is real here


def test_a_mission_too_long_to_plan_is_an_input_error():
    t = np.array([0.0, 1e10])
    m = MissionData("long", t, np.array([0.0, 1.0]), ("asphalt",) * 2, np.zeros(2))
    with pytest.raises(InputError, match="collocation intervals"):
        plan(m, params())



@pytest.mark.slow
@pytest.mark.parametrize("name", ["eod-paper", "patrol"])
def test_halving_the_grid_moves_the_energy_by_less_than_the_readme_says(name):
    """The README's accuracy figure without mesh refinement (--tol 0): every interval split
    in two (refine = 2) moves the
    battery energy of both robots by less than 0.05 % on these built-in missions (measured
    2026-12-18: eod-paper 0.011 % CVT and 0.033 % direct, patrol 0.006 % and 0.021 %)."""
    from cvtplan.missions import load_mission
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan
    from cvtplan.parameters.params import paper_preset
    m = load_mission(name)
    coarse = plan(m, paper_preset(), PlanOptions(tol=None))      # the mission's own mesh, unrefined
    fine = plan(m, paper_preset(), PlanOptions(refine=2, tol=None))
    for robot in ("cvt", "direct"):
        a, b = getattr(coarse, robot), getattr(fine, robot)
        ea = getattr(a, "battery_energy_J", None) or a.evaluation.battery_energy_J
        eb = getattr(b, "battery_energy_J", None) or b.evaluation.battery_energy_J
        assert abs(eb / ea - 1) < 5e-4, (robot, eb / ea - 1)

"""Every collocation scheme and degree integrates and differentiates as its order allows,
and planned energies agree across schemes (issue: Radau degree 1 halved every energy)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvtplan.models import battery as BAT
from cvtplan.models import powertrain as PT
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.parameters.params import CvtParams, MotorSection, paper_preset

ALL = [(s, d) for s in ("radau", "legendre") for d in range(1, 10)]


def exact_degree(scheme, d):
    """Radau IIA with d points is exact to degree 2d-2, Gauss-Legendre to 2d-1."""
    return 2 * d - 2 if scheme == "radau" else 2 * d - 1


@pytest.mark.parametrize("scheme,d", ALL)
def test_quadrature_exact_to_its_order_and_not_beyond(scheme, d):
    sch = collocation_scheme(scheme, d)
    top = exact_degree(scheme, d)
    for k in range(top + 1):  # integral of t^k over [0, 1] is 1 / (k + 1)
        assert abs(np.sum(sch.B * sch.tau**k) - 1.0 / (k + 1)) < 1e-12, k
    # one degree higher is not exact (the order is really that): the shifted Legendre
    # polynomial P_{m+1}(2t - 1) integrates to 0 over [0, 1]
    p_next = np.polynomial.legendre.Legendre.basis(top + 1)(2 * sch.tau - 1)
    assert abs(np.sum(sch.B * p_next)) > 1e-3
    # a smooth integrand, exp(t) on [0, 1] (e - 1): a positive rule exact to degree m errs
    # by at most 2 max|f^(m+1)| / (m+1)! (Taylor remainder on the rule and on the integral)
    assert np.all(sch.B > 0)
    err = abs(np.sum(sch.B * np.exp(sch.tau)) - (math.e - 1.0))
    assert err <= 2 * math.e / math.factorial(top + 1)


@pytest.mark.parametrize("scheme,d", ALL)
def test_derivative_and_end_value_exact_for_degree_d_polynomials(scheme, d):
    sch = collocation_scheme(scheme, d)
    nodes = np.concatenate([[0.0], sch.tau])
    for k in range(d + 1):
        x = nodes**k
        dx = k * sch.tau ** max(k - 1, 0) if k else np.zeros(d)
        assert np.max(np.abs(x @ sch.C - dx)) < 1e-9 * max(1, k * k)
        assert abs(x @ sch.D - 1.0) < 1e-10  # 1**k at the interval's end


def _params(rate=math.inf, inertia=0.0):
    return paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=rate),
                                  motor=MotorSection(rotor_inertia_kg_m2=inertia))


@pytest.mark.parametrize("scheme,d", ALL)
def test_constant_speed_energy_is_power_times_duration(scheme, d):
    """Direct drive at a constant 1.2 m/s: the integrand is constant, every rule is exact."""
    t = np.arange(0.0, 21.0)
    md = MissionData("cruise", t, np.full(t.size, 1.2), ("asphalt",) * t.size, np.zeros(t.size))
    res = plan(md, _params(), PlanOptions(scheme=scheme, degree=d))
    direct = res.configs["direct"]
    op = PT.operating_point(direct, TERRAINS["asphalt"], np.array([1.2]), 1.0, 0.0, 0.0)
    p = float(np.asarray(op["battery_power_W"]).ravel()[0])
    expected = 20.0 * float(BAT.soc_rate_W(p, direct.battery.rated_power_W, direct.battery.peukert_exponent))
    assert abs(res.direct.evaluation.battery_energy_J / expected - 1) < 1e-12
    assert abs(res.direct.evaluation.electrical_energy_J / (20.0 * p) - 1) < 1e-12


def _sine():
    t = np.arange(0.0, 201.0)
    v = np.clip(0.8 + 0.7 * np.sin(2 * np.pi * t / 100.0), 0.0, None)
    return MissionData("sine", t, v, ("asphalt",) * t.size, np.zeros(t.size))


def _stop_and_go():
    t = np.arange(0.0, 241.0)
    v = np.interp(t, [0, 20, 90, 110, 130, 150, 220, 240], [0, 1.5, 1.5, 0, 0, 0.3, 0.3, 0])
    g = np.where((t > 150) & (t < 220), 5.0, 0.0)
    ter = tuple("grass" if x > 130 else "asphalt" for x in t)
    return MissionData("stop-and-go", t, v, ter, g)


@pytest.mark.parametrize("mission,tol_low,tol_high", [(_sine(), 1e-3, 3e-5), (_stop_and_go(), 5e-3, 1e-3)],
                         ids=["sine", "stop-and-go"])
def test_planned_energies_agree_across_schemes(mission, tol_low, tol_high):
    """Degree 1 differs from Radau 3 by its quadrature error (1e-3 on 1-s steps), higher
    degrees by less; none is off by a factor (Radau 1 was 1/2).  Stop-and-go is looser: its
    integrand jumps inside the intervals where the robot stops (motors off)."""
    p = _params(rate=0.05, inertia=1e-4)
    ref = plan(mission, p).cvt.battery_energy_J
    for scheme, d in [("radau", 1), ("legendre", 1), ("radau", 2), ("legendre", 2), ("legendre", 3),
                      ("radau", 5)]:
        e = plan(mission, p, PlanOptions(scheme=scheme, degree=d)).cvt.battery_energy_J
        assert abs(e / ref - 1) < (tol_low if d == 1 else tol_high), (scheme, d, e, ref)


def test_eod_paper_radau_1_is_not_halved():
    from cvtplan.missions import load_mission
    m = load_mission("eod-paper")
    ref = plan(m, paper_preset())
    low = plan(m, paper_preset(), PlanOptions(scheme="radau", degree=1))
    for a, b in ((low.cvt.battery_energy_J, ref.cvt.battery_energy_J),
                 (low.direct.evaluation.battery_energy_J, ref.direct.evaluation.battery_energy_J)):
        assert abs(a / b - 1) < 1e-2  # Radau 1 is first order (right end point): 1e-2 on 1-s steps

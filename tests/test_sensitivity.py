"""Envelope-theorem sensitivities against finite differences of re-solved plans."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.ocp.plan import plan_profile
from cvtplan.ocp.studies.sensitivity import pinned_parameters, sensitivities
from cvtplan.parameters.params import CvtParams, paper_preset

T = np.arange(0.0, 121.0)
V = np.clip(0.8 + 0.7 * np.sin(2 * np.pi * T / 60), 0.0, None)
PARAMS = paper_preset().replace(cvt=CvtParams(max_ratio_rate_per_s=0.05))


@pytest.fixture(scope="module")
def solved():
    res = plan_profile(T, V, params=PARAMS)
    return res, {s.name: s for s in sensitivities(res)}


@pytest.mark.parametrize("name", ["robot.base_mass_kg", "robot.accessory_power_W", "cvt.ratio_max",
                                  "cvt.max_ratio_rate_per_s", "cvt.mass_kg", "battery.peukert_exponent",
                                  "motor.armature_resistance_ohm", "battery.capacity_Ah",
                                  "battery.rating_time_h", "motor.motor_constant_Nm_per_A",
                                  "robot.design_speed_m_s", "fixed_gear.ratio"])
def test_matches_resolved_finite_difference(solved, name):
    res, sens = solved
    s = sens[name]
    # a sized motor constant or gear is perturbed as a given one (ocp.studies.sensitivity)
    base = pinned_parameters(PARAMS, res) if name.startswith("motor.") or name == "fixed_gear.ratio" else PARAMS
    h = 1e-3 * max(abs(s.value), 1.0)
    lo = max(s.value - h, 0.0)
    e_hi = plan_profile(T, V, params=base.with_values({name: s.value + h})).battery_energy_J
    e_lo = plan_profile(T, V, params=base.with_values({name: lo})).battery_energy_J
    fd = (e_hi - e_lo) / (s.value + h - lo)
    # 3 % of the derivative (the optimal value is only piecewise smooth: active sets of the
    # rate limit change), or, for a parameter the energy barely depends on, 1e-6 of the
    # energy per percent of the parameter
    assert s.derivative_J_per_unit == pytest.approx(fd, rel=3e-2, abs=1e-8 * res.battery_energy_J / max(abs(s.value), 1e-3))


def test_signs_make_physical_sense(solved):
    _, sens = solved
    assert sens["robot.base_mass_kg"].derivative_J_per_unit > 0      # heavier costs energy
    assert sens["robot.accessory_power_W"].derivative_J_per_unit > 0
    assert sens["battery.count"].derivative_J_per_unit < 0           # a bigger pack has less Peukert loss
    assert sens["cvt.max_ratio_rate_per_s"].derivative_J_per_unit < 0  # a faster CVT helps
    assert sens["motor.max_current_A"].derivative_J_per_unit == 0.0  # no limit: no sensitivity


def test_accessory_sensitivity_by_hand(solved):
    """At zero accessory load, dE/dP_acc = integral of P_R N (P/P_R)^(N-1) dt (Peukert rate form)."""
    res, sens = solved
    cfg = res.configs["cvt"]
    p = res.cvt.quantities["battery_power_W"]
    pr, n = cfg.battery.rated_power_W, cfg.battery.peukert_exponent
    expected = float(np.sum(res.cvt.weights_s * n * (np.fmax(p, 0.0) / pr) ** (n - 1)))
    assert sens["robot.accessory_power_W"].derivative_J_per_unit == pytest.approx(expected, rel=2e-3)


def test_cli_sensitivity_json(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n" + "".join(f"{t!r},{v!r}\n" for t, v in zip(T.tolist(), V.tolist(), strict=True)))
    js = tmp_path / "s.json"
    assert main(["sensitivity", str(m), "--json", str(js), "--quiet"]) == 0
    data = json.loads(js.read_text())
    assert set(data) >= {"parameters", "battery_energy_J", "sensitivities", "cvt", "direct"}
    assert "robot.base_mass_kg" in data["sensitivities"]
    assert all("." in k for k in data["sensitivities"])
    # every parameter of the schema is listed; those that cannot be differentiated are null
    from dataclasses import fields

    from cvtplan.parameters.params import SECTIONS
    names = {f"{sec}.{f.name}" for sec, cls in SECTIONS.items() for f in fields(cls)}
    assert set(data["sensitivities"]) == names
    assert data["sensitivities"]["robot.design_terrain"] is None
    assert "not a number" in data["not_differentiated"]["robot.design_terrain"]

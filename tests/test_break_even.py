"""Break-even CVT mass and constant CVT efficiency (ocp.studies.break_even, plan --break-even).

References: closed-form roots for the generic search, and plain bisection on re-solved
plans (an independent, slower algorithm) for the two uses.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import InfeasibleError
from cvtplan.missions import Mission
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies.break_even import BreakEven, break_even_cvt_efficiency, break_even_cvt_mass_kg, find_break_even
from cvtplan.parameters.params import paper_preset

T = np.arange(0.0, 121.0)
V = np.clip(0.3 + 0.25 * np.sin(2 * np.pi * T / 60), 0.0, None)  # creeping: the CVT wins
MISSION = Mission("sine", T, V, ["asphalt"] * T.size, np.zeros(T.size))
OPTS = PlanOptions()


# ------------------------------------------------------------------ the generic search
def test_root_of_a_closed_form_increasing_gap():
    calls = []

    def gap(x):
        calls.append(x)
        return x ** 3 - 2.0

    r = find_break_even(gap, 0.0, 10.0, start=1.0, increasing=True, rtol=1e-10, what="x")
    assert r.value == pytest.approx(2 ** (1 / 3), rel=1e-9)
    assert r.evaluations == len(set(calls))
    a, b = r.bracket
    assert a <= r.value <= b
    assert r.gap_at_start == -1.0 and r.reason is None
    assert "wins below and loses above" in r.verdict and "at 1 it wins" in r.verdict


def test_root_of_a_decreasing_gap_from_above_the_root():
    r = find_break_even(lambda e: 0.7 - e, 0.01, 1.0, start=0.9, increasing=False, rtol=1e-9, what="e")
    assert r.value == pytest.approx(0.7, rel=1e-8)
    assert "loses below and wins above" in r.verdict and "at 0.9 it wins" in r.verdict


def test_direction_unknown_searches_both_ways():
    r = find_break_even(lambda x: 3.0 - x, 0.0, 10.0, start=5.0, rtol=1e-9, what="x")
    assert r.value == pytest.approx(3.0, rel=1e-8)


@pytest.mark.parametrize("sign, word", [(-1.0, "wins"), (1.0, "loses")])
def test_no_root_in_the_range_is_a_clear_result(sign, word):
    r = find_break_even(lambda x: sign * (1.0 + x), 0.0, 50.0, start=3.8, increasing=True, what="CVT mass",
                        unit="kg")
    assert r.value is None and r.bracket is None
    assert r.verdict == f"The CVT {word} at every CVT mass in [0, 50] kg."
    assert r.reason.startswith("no break-even")
    assert r.to_dict()["value"] is None


def test_an_infinite_gap_end_is_bisected_to_the_feasibility_edge():
    r = find_break_even(lambda x: math.inf if x > 3.3 else x - 5.0, 0.0, 10.0, start=1.0, increasing=True,
                        rtol=1e-8, what="x")
    assert r.edge and r.value == pytest.approx(3.3, rel=1e-7)
    assert "can no longer drive" in r.verdict
    r = find_break_even(lambda x: math.inf if x > 3.3 else x - 2.0, 0.0, 10.0, start=1.0, increasing=True,
                        rtol=1e-10, what="x")  # a finite root before the edge
    assert not r.edge and r.value == pytest.approx(2.0, rel=1e-9)


def test_bad_range_is_refused():
    with pytest.raises(ValueError):
        find_break_even(lambda x: x, 1.0, 1.0, what="x")


# ------------------------------------------------------------------ the two uses, on plans
def _gap(params):
    try:
        res = plan(MISSION, params, OPTS)
    except InfeasibleError:  # a CVT robot that cannot drive the mission loses
        return math.inf
    return res.cvt.battery_energy_J - res.direct_battery_energy_J


def _bisect(gap, lo, hi, rel=1e-5):
    g_lo, g_hi = gap(lo), gap(hi)
    assert (g_lo < 0) != (g_hi < 0), "the hand bracket must hold the root"
    while hi - lo > rel * abs(hi):
        mid = 0.5 * (lo + hi)
        if (gap(mid) < 0) == (g_lo < 0):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.fixture(scope="module")
def base():
    return plan(MISSION, paper_preset(), OPTS)


def test_break_even_mass_agrees_with_bisection_on_plans(base):
    params = paper_preset()
    assert base.saving_percent > 0  # the CVT wins at the paper's 3.8 kg
    r = break_even_cvt_mass_kg(MISSION, params, OPTS, base=base)
    ref = _bisect(lambda m: _gap(params.with_values({"cvt.mass_kg": m})), 3.8, 500.0)
    assert r.value == pytest.approx(ref, rel=1e-3)
    assert r.unit == "kg per CVT" and r.start == 3.8 and r.gap_at_start < 0
    assert r.gap_at_start == pytest.approx(base.cvt.battery_energy_J - base.direct_battery_energy_J, rel=1e-9)
    assert "wins below and loses above" in r.verdict


def test_break_even_efficiency_agrees_with_bisection_on_plans(base):
    params = paper_preset()
    r = break_even_cvt_efficiency(MISSION, params, OPTS, base=base)
    ref = _bisect(lambda e: _gap(params.with_values({"cvt.efficiency_model": "constant",
                                                      "cvt.efficiency": e})), 0.3, 1.0)
    assert r.value == pytest.approx(ref, rel=1e-3)
    assert "loses below and wins above" in r.verdict and "'paper'" in r.verdict


def test_no_break_even_when_direct_drive_cannot_drive_the_mission():
    fast = Mission("fast", np.array([0.0, 10.0, 20.0]), np.array([0.0, 3.2, 3.2]), ["asphalt"] * 3, np.zeros(3))
    params = paper_preset()
    res = plan(fast, params, OPTS)
    assert not res.direct.feasible and res.cvt_feasible
    for find in (break_even_cvt_mass_kg, break_even_cvt_efficiency):
        r = find(fast, params, OPTS, base=res)
        assert isinstance(r, BreakEven)
        assert r.value is None and r.evaluations == 0
        assert r.reason.startswith("no break-even") and "direct drive" in r.reason


# ------------------------------------------------------------------ plan --break-even
def test_plan_break_even_table_json_and_outputs_md(tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n" + "".join(f"{t:g},{v:.6f}\n" for t, v in zip(T, V, strict=True)))
    js = tmp_path / "plan.json"
    rc = main(["plan", str(m), "--json", str(js), "--break-even"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    doc = json.loads(js.read_text())
    be = doc["break_even"]
    assert be["cvt_mass_kg"] > 3.8 and 0 < be["cvt_efficiency"] < 1
    for key in ("cvt_mass_kg", "cvt_efficiency"):
        d = be["details"][key]
        assert d["value"] == be[key] and d["reason"] is None
        assert d["bracket"][0] <= d["value"] <= d["bracket"][1]
    assert re.search(r"break-even CVT mass \[kg per CVT\]: [0-9.]+\. The CVT breaks even", cap.out)
    assert "break-even constant CVT efficiency: 0." in cap.out
    assert "break-even CVT mass" in cap.err  # progress on stderr
    section = (Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text(encoding="utf-8")
    section = section.split("## `plan --json` and `plan.json`")[1].split("\n## ")[0]
    keys = set(be) | set(be["details"]["cvt_mass_kg"])
    missing = sorted(k for k in keys if f'"{k}"' not in section and f"`{k}`" not in section)
    assert missing == []
    assert "break_even" in section

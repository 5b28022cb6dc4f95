"""`cvtplan check CONFIG`: requirement values against independent routes, margins by
arithmetic, exit codes 0 / 3 / 2, the JSON document, and every config error."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cvtplan.cli.main import main
from cvtplan.missions import load_mission
from cvtplan.models import powertrain as PT
from cvtplan.models import resolve
from cvtplan.models import terrain as T
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.outputs.output import to_json_text
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies import check as C
from cvtplan.parameters import paper_preset
from cvtplan.parameters.params import from_dict

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "check.toml"


def write_csv(path: Path, t, v) -> Path:
    rows = ["time_s,speed_m_s"] + [f"{float(a)!r},{float(b)!r}" for a, b in zip(t, v, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def short_mission(path: Path, top_m_s: float) -> Path:
    """40 s: ramp to ``top_m_s``, hold, slow to 0.3 m/s."""
    t = np.arange(0.0, 41.0)
    return write_csv(path, t, np.interp(t, [0, 8, 25, 32, 40], [0, top_m_s, top_m_s, 0.3, 0.3]))


def run(config: Path, capsys, *extra):
    rc = main(["check", str(config), "--quiet", *extra])
    out, err = capsys.readouterr()
    return rc, out, err


def min_over_ratio(fun, lo=0.57, hi=2.0):
    """Least ``fun(ratio)`` on [lo, hi], each side of the kink of eq. (5) at 1 on its own."""
    best = min(fun(1.0), fun(lo), fun(hi))
    for a, b in ((lo, 1.0), (1.0, hi)):
        r = minimize_scalar(fun, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        best = min(best, float(r.fun))
    return best


# ----------------------------------------------------------------- all requirements hold
ALL_PASS = """
[[requirement]]
name = "cvt top speed"
quantity = "top_speed_m_s"
min = 3.0

[[requirement]]
quantity = "top_speed_m_s"
robot = "direct"
terrain = "grass"
grade_percent = 5.0
min = 2.0
max = 2.6

[[requirement]]
quantity = "mass_kg"
robot = "direct"
max = 110.0

[[requirement]]
quantity = "mass_kg"
min = 110.0

[[requirement]]
quantity = "powertrain_efficiency_at"
robot = "direct"
speed_m_s = 1.0
min = 0.2

[[requirement]]
quantity = "battery_power_W_at"
speed_m_s = 1.0
terrain = "dirt"
max = 1000.0

[[requirement]]
quantity = "max_grade_percent_at"
robot = "direct"
terrain = "dirt"
speed_m_s = 2.0
min = 5.0

[[requirement]]
quantity = "battery_energy_Wh"
mission = "m.csv"
max = 100.0

[[requirement]]
quantity = "battery_energy_Wh"
robot = "direct"
mission = "./m.csv"
max = 100.0

[[requirement]]
quantity = "saving_percent"
mission = "m.csv"
min = -50.0

[[requirement]]
quantity = "endurance_h"
mission = "m.csv"
min = 1.0

[[requirement]]
quantity = "mission_feasible"
robot = "direct"
mission = "m.csv"
equals = true

[[requirement]]
quantity = "mission_feasible"
mission = "m.csv"
min = 1

[[requirement]]
quantity = "peak_motor_voltage_V"
mission = "m.csv"
max = 28.8

[[requirement]]
quantity = "peak_motor_current_A"
robot = "direct"
mission = "m.csv"
max = 500.0
"""


CONSTANT_M_S = 1.0


@pytest.fixture(scope="module")
def all_pass(tmp_path_factory):
    """The ALL_PASS config run once through the CLI; plan() calls counted."""
    d = tmp_path_factory.mktemp("check")
    t = np.arange(0.0, 41.0)
    mission = write_csv(d / "m.csv", t, np.full(t.shape, CONSTANT_M_S))   # 40 s at 1 m/s on asphalt
    cfg = d / "check.toml"
    cfg.write_text(ALL_PASS)
    calls = []
    real_plan = C.plan
    mp = pytest.MonkeyPatch()
    mp.setattr(C, "plan", lambda *a, **k: calls.append(a) or real_plan(*a, **k))
    try:
        rc = main(["check", str(cfg), "--quiet", "--json", str(d / "out.json")])
    finally:
        mp.undo()
    doc = json.loads((d / "out.json").read_text())
    return {"rc": rc, "doc": doc, "req": {r["index"]: r for r in doc["requirements"]},
            "plan_calls": len(calls), "mission": mission}


@pytest.fixture(scope="module")
def robots():
    return resolve(paper_preset())


def test_all_pass_exits_0_and_json_structure(all_pass):
    assert all_pass["rc"] == 0
    doc = all_pass["doc"]
    assert set(doc) >= {"parameters", "direct", "cvt", "requirements", "all_pass"}
    assert doc["all_pass"] is True
    assert doc["parameters"] == json.loads(to_json_text(paper_preset().to_dict()))
    for conf in ("direct", "cvt"):
        assert set(doc[conf]) == {"mass_kg", "motor", "fixed_gear_ratio"}
    reqs = doc["requirements"]
    assert [r["index"] for r in reqs] == list(range(1, 16))
    for r in reqs:
        assert set(r) >= {"quantity", "unit", "value", "min", "max", "margin", "relative_margin", "pass", "reason"}
        assert r["pass"] is True and r["reason"] is None
    assert reqs[0]["name"] == "cvt top speed" and reqs[0]["unit"] == "m/s"
    assert reqs[0]["robot"] == "cvt" and reqs[0]["terrain"] == "asphalt", "defaults: CVT, design terrain"


def test_one_plan_per_mission(all_pass):
    # seven mission requirements on m.csv (two spelled ./m.csv), mission_feasible needs no solve
    assert all_pass["plan_calls"] == 1


def test_table_printed(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nname = "light"\nquantity = "mass_kg"\nmax = 200.0\n')
    rc, out, err = run(cfg, capsys)
    assert rc == 0 and err == ""
    assert "light" in out and "<= 200 kg" in out and "pass" in out
    assert out.rstrip().endswith("The requirement holds.")
    assert "c.toml: 1 requirement\n" in out


# ------------------------------------------------------- values by independent routes
def test_cvt_top_speed_puts_the_least_voltage_at_its_limit(all_pass, robots):
    cfg, ter = robots["cvt"], TERRAINS["asphalt"]
    v = all_pass["req"][1]["value"]

    def volts(ratio, speed):
        return float(PT.operating_point(cfg, ter, speed, ratio)["motor_voltage_V"])

    assert min_over_ratio(lambda r: volts(r, v)) == pytest.approx(28.8, abs=1e-6)
    assert min_over_ratio(lambda r: volts(r, v + 1e-5)) > 28.8, "just faster, no ratio is within the limit"


def test_direct_top_speed_on_a_grade(all_pass, robots):
    cfg = robots["direct"]
    v = all_pass["req"][2]["value"]
    op = PT.operating_point(cfg, TERRAINS["grass"], v, 1.0, 0.0, 5.0)
    assert float(op["motor_voltage_V"]) == pytest.approx(28.8, abs=1e-6)
    # both limits given: the margin is the smaller of value - min and max - value
    r = all_pass["req"][2]
    assert r["margin"] == pytest.approx(min(v - 2.0, 2.6 - v))
    assert r["binding"] == ("min" if v - 2.0 < 2.6 - v else "max")


#: The paper preset's fixed gear ratio: eq. (23)'s omega_eff,max / (V_design / r_w) (Table III:
#: 27; its root is found independently in test_reproduce.py), held here as a given number.
GR_F = 27.0453


def mass_by_hand(base_kg: float, gr_f: float) -> tuple[float, float, float, float, float]:
    """(P_track W, P_req W, m_motor kg, m_GB kg, m kg) at the fixed point of the paper's sizing
    equations for the paper preset's robot with base mass ``base_kg`` and fixed gear ``gr_f``
    (two motors, V_design = 2.5 m/s on asphalt: k = 1.18 m/s^2, b = 0.15 m^2/s^3), iterated
    here from m = base:

      eq. (7), corrected (docs/errata.md: its left side is the track power):
          P_track = m (k V + b) + 0.01268 m V^2.06 = m (3.1 + 0.0837290) W/kg
      P_req, one motor's output power through the fixed gear (sizing.power_basis):
          P_req = P_track / (2 eta_F),  eta_F = 0.93 - 0.06 ln GR_F   (eq. 5)
      eq. (17): m_motor = 0.0386 P_req^0.7098
      eqs. (24)-(25): m_GB = (0.004 GR_F + 0.560) m_motor
      eq. (26): m = base + 2 (m_motor + m_GB)
    """
    eta_f = 0.93 - 0.06 * math.log(gr_f)
    m = base_kg
    for _ in range(40):
        p_track = m * (1.18 * 2.5 + 0.15) + 0.01268 * m * 2.5**2.06
        p_req = p_track / (2 * eta_f)
        m_motor = 0.0386 * p_req**0.7098
        m_gb = (0.004 * gr_f + 0.560) * m_motor
        m = base_kg + 2 * (m_motor + m_gb)
    return p_track, p_req, m_motor, m_gb, m


def test_mass_from_the_sizing_equations(all_pass):
    """The robot masses by hand from the paper's equations (:func:`mass_by_hand`) for the
    paper preset: eta_F = 0.93 - 0.06 ln 27.0453 = 0.7321492, GB_mf = 0.004 x 27.0453 + 0.560
    = 0.6681812.  From m = 100 kg: 105.8733, 106.1161, 106.1260, 106.12645, ... (settled
    within five passes, as the paper says) to m = 106.12647 kg, where P_track = 3.1837290 x
    106.12647 = 337.878 W, P_req = 337.878 / (2 x 0.7321492) = 230.744 W, m_motor = 0.0386 x
    230.744^0.7098 = 1.83627 kg, m_GB = 0.6681812 x 1.83627 = 1.22696 kg, m = 100 + 2 x
    (1.83627 + 1.22696) = 106.12647 kg.  The CVT robot (sizing.cvt_motor = "shared") adds its
    two 3.8 kg CVTs: 113.72647 kg."""
    p_track, p_req, m_motor, m_gb, m = mass_by_hand(100.0, GR_F)
    assert 0.93 - 0.06 * math.log(GR_F) == pytest.approx(0.7321492, abs=1e-7)
    assert (p_track, p_req) == (pytest.approx(337.878, abs=1e-3), pytest.approx(230.744, abs=1e-3))
    assert (m_motor, m_gb) == (pytest.approx(1.83627, abs=1e-5), pytest.approx(1.22696, abs=1e-5))
    direct = 106.12647
    assert m == pytest.approx(direct, abs=1e-5)
    req = all_pass["req"]
    assert req[3]["value"] == pytest.approx(direct, abs=1e-5)
    assert req[4]["value"] == pytest.approx(113.72647, abs=1e-5)           # two CVTs of 3.8 kg
    assert req[3]["margin"] == pytest.approx(110.0 - req[3]["value"], abs=1e-12)
    assert req[3]["relative_margin"] == pytest.approx((110.0 - req[3]["value"]) / 110.0)
    assert req[4]["margin"] == pytest.approx(req[4]["value"] - 110.0, abs=1e-12)
    assert all_pass["doc"]["direct"]["mass_kg"] == pytest.approx(direct, abs=1e-5)
    assert all_pass["doc"]["cvt"]["mass_kg"] == pytest.approx(113.72647, abs=1e-5)


def test_powertrain_efficiency_and_battery_power(all_pass, robots):
    req = all_pass["req"]
    d = robots["direct"]
    op = PT.operating_point(d, TERRAINS["asphalt"], 1.0, 1.0)
    assert req[5]["value"] == pytest.approx(float(op["track_power_W"] / op["battery_power_W"]), rel=1e-12)
    cvt, dirt = robots["cvt"], TERRAINS["dirt"]
    least = min_over_ratio(lambda r: float(PT.operating_point(cvt, dirt, 1.0, r)["battery_power_W"]))
    assert req[6]["value"] == pytest.approx(least, rel=1e-7)
    assert req[6]["margin"] == pytest.approx(1000.0 - req[6]["value"], abs=1e-9)


def climbing_force_at_max_voltage_N(cfg, speed_m_s):
    """Direct drive: the traction force that puts the motor at V_max, eqs. (8)-(11) inverted."""
    m = cfg.motor
    w = speed_m_s * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m          # eq. (8), ratio 1
    current = (m.max_voltage_V - m.motor_constant_Nm_per_A * w) / m.armature_resistance_ohm
    r_h = m.motor_constant_Nm_per_A * m.no_load_speed_rad_s / m.no_load_current_A
    torque = m.motor_constant_Nm_per_A * (current - m.motor_constant_Nm_per_A * w / r_h)
    eta = PT.drivetrain_efficiency(cfg)
    return torque * cfg.robot.motor_count * cfg.fixed_gear_ratio * eta / cfg.robot.wheel_radius_m


def test_max_grade_by_inverting_the_motor(all_pass, robots):
    """At the steepest grade the direct drive motor sits at V_max."""
    cfg, ter, v = robots["direct"], TERRAINS["dirt"], 2.0
    f_res = T.resistance_force_N(cfg.mass_kg, v, ter.k_m_s2, ter.b_m2_s3, cfg.robot.low_speed_floor_m_s)
    sin_theta = (climbing_force_at_max_voltage_N(cfg, v) - f_res) / (cfg.mass_kg * PT.GRAVITY_M_S2)
    assert 0 < sin_theta < 1
    assert all_pass["req"][7]["value"] == pytest.approx(100 * math.tan(math.asin(sin_theta)), rel=1e-7)


def test_max_grade_at_the_search_cap(robots):
    """Without a current limit, at 1 m/s direct drive climbs a 45-degree slope: the cap (the
    mission grade cap, 100 %) is reported."""
    cfg, ter = robots["direct"], TERRAINS["dirt"]
    f_res = T.resistance_force_N(cfg.mass_kg, 1.0, ter.k_m_s2, ter.b_m2_s3, cfg.robot.low_speed_floor_m_s)
    assert climbing_force_at_max_voltage_N(cfg, 1.0) - f_res > cfg.mass_kg * PT.GRAVITY_M_S2 * math.sin(math.pi / 4)
    assert C.max_grade_percent(cfg, ter, 1.0) == 100.0


def test_value_at_a_search_cap_carries_a_note(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "max_grade_percent_at"\nrobot = "direct"\n'
                   'speed_m_s = 1.0\nmin = 30.0\n')
    rc, out, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 0
    r = json.loads((tmp_path / "o.json").read_text())["requirements"][0]
    assert r["pass"] is True and "search cap of 100 % (45 degrees)" in r["note"]
    assert "#1: at the search cap" in out


def argmin_over_ratio(fun, lo=0.57, hi=2.0):
    """The ratio of least ``fun`` on [lo, hi] (each side of the kink at 1 on its own)."""
    cands = [(fun(x), x) for x in (lo, 1.0, hi)]
    for a, b in ((lo, 1.0), (1.0, hi)):
        r = minimize_scalar(fun, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        cands.append((float(r.fun), float(r.x)))
    return min(cands)[1]


def test_mission_quantities(all_pass, robots):
    """40 s at a constant 1 m/s on level asphalt, starting in motion: no acceleration, so
    each robot draws its quasi-static battery power P throughout (the CVT at the ratio of
    least power, held: nothing is gained by moving it), and the Peukert-weighted energy is
    T P_R (P / P_R)^N by eqs. (14)-(16) (rate form), with the pack's P_R = n V C / R."""
    req = all_pass["req"]
    asphalt, duration_s = TERRAINS["asphalt"], 40.0

    def power_W(robot, ratio):
        return float(PT.operating_point(robots[robot], asphalt, CONSTANT_M_S, ratio)["battery_power_W"])

    r_best = argmin_over_ratio(lambda r: power_W("cvt", r))
    p_cvt, p_dir = power_W("cvt", r_best), power_W("direct", 1.0)
    p_rated = 8 * 28.8 * 7.2 / 20.0                                       # count x V x Ah / h = 82.944 W
    assert p_rated == pytest.approx(82.944, rel=1e-15)

    def peukert_J(p):
        return duration_s * p_rated * (p / p_rated) ** 1.1

    e_cvt, e_dir = peukert_J(p_cvt), peukert_J(p_dir)
    assert req[8]["value"] == pytest.approx(e_cvt / 3600, rel=1e-7)
    assert req[9]["value"] == pytest.approx(e_dir / 3600, rel=1e-9)
    assert req[9]["margin"] == pytest.approx(100.0 - req[9]["value"], abs=1e-12)
    assert req[10]["value"] == pytest.approx(100 * (e_dir - e_cvt) / e_dir, rel=1e-5)
    assert req[10]["value"] < 0, "at 1 m/s on asphalt the heavier CVT robot draws more (269 W against 235 W)"
    pack_J = 8 * 28.8 * 7.2 * 3600                                         # count x V x Ah x s/h
    assert req[11]["value"] == pytest.approx(pack_J / e_cvt * duration_s / 3600, rel=1e-7)
    assert req[12]["value"] is True and req[12]["margin"] is None
    assert req[13]["value"] is True and req[13]["margin"] == 0.0             # true counts as 1
    op_cvt = PT.operating_point(robots["cvt"], asphalt, CONSTANT_M_S, r_best)
    assert req[14]["value"] == pytest.approx(float(op_cvt["motor_voltage_V"]), rel=1e-4)
    op_dir = PT.operating_point(robots["direct"], asphalt, CONSTANT_M_S, 1.0)
    assert req[15]["value"] == pytest.approx(float(op_dir["motor_current_A"]), rel=1e-9)


# -------------------------------------------------------------------------- failures: 3
def test_one_fail_exits_3_with_the_margin(tmp_path, capsys, robots):
    cfg = tmp_path / "c.toml"
    js = tmp_path / "out.json"
    cfg.write_text('[[requirement]]\nquantity = "mass_kg"\nmax = 200.0\n'
                   '[[requirement]]\nname = "fast"\nquantity = "top_speed_m_s"\nrobot = "direct"\nmin = 10.0\n')
    rc, out, _ = run(cfg, capsys, "--json", str(js))
    assert rc == 3
    doc = json.loads(js.read_text())
    assert doc["all_pass"] is False
    ok, fail = doc["requirements"]
    assert ok["pass"] is True and fail["pass"] is False
    assert fail["margin"] == pytest.approx(fail["value"] - 10.0, abs=1e-12)
    assert fail["relative_margin"] == pytest.approx((fail["value"] - 10.0) / 10.0)
    assert "FAIL" in out and "1 of 2 requirements FAIL: #2" in out


def test_not_drivable_at_any_grade_fails_with_a_reason(tmp_path, capsys):
    # direct drive at 3 m/s: the back-EMF alone exceeds V_max (top speed 2.56 m/s)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "max_grade_percent_at"\nrobot = "direct"\n'
                   'speed_m_s = 3.0\nmin = 0.0\n'
                   '[[requirement]]\nquantity = "powertrain_efficiency_at"\nrobot = "direct"\n'
                   'speed_m_s = 3.0\nmin = 0.0\n')
    rc, _, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    a, b = json.loads((tmp_path / "o.json").read_text())["requirements"]
    assert a["value"] is None and "any grade" in a["reason"]
    assert b["value"] is None and "cannot drive 3 m/s" in b["reason"]


def test_cvt_infeasible_mission_fails_its_requirements(tmp_path, capsys, monkeypatch):
    short_mission(tmp_path / "fast.csv", 6.0)                              # CVT top speed 4.2 m/s
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "battery_energy_Wh"\nmission = "fast.csv"\nmax = 1e6\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nmission = "fast.csv"\nequals = false\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nrobot = "direct"\nmission = "fast.csv"\nmin = 1\n'
                   '[[requirement]]\nquantity = "mass_kg"\nmax = 200.0\n')
    rc, out, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    energy, cvt_ok, direct_ok, mass = json.loads((tmp_path / "o.json").read_text())["requirements"]
    assert energy["pass"] is False and energy["value"] is None
    assert "cannot drive the mission" in energy["reason"]
    assert cvt_ok["value"] is False and cvt_ok["pass"] is True
    assert direct_ok["value"] is False and direct_ok["pass"] is False and direct_ok["margin"] == -1.0
    assert mass["pass"] is True
    assert "#1: the CVT robot cannot drive the mission" in out


def test_direct_infeasible_mission(tmp_path, capsys):
    path = short_mission(tmp_path / "m.csv", 3.0)                          # between 2.56 and 4.2 m/s
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "saving_percent"\nmission = "m.csv"\nmin = 0.0\n'
                   '[[requirement]]\nquantity = "battery_energy_Wh"\nmission = "m.csv"\nmax = 1e6\n'
                   '[[requirement]]\nquantity = "endurance_h"\nrobot = "direct"\nmission = "m.csv"\nmin = 0.0\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nrobot = "direct"\nmission = "m.csv"\n'
                   'equals = false\n')
    rc, _, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    saving, energy, endurance, feasible = json.loads((tmp_path / "o.json").read_text())["requirements"]
    assert saving["pass"] is False and saving["reason"].startswith("undefined: direct drive cannot drive t = ")
    assert energy["pass"] is True
    assert endurance["pass"] is False and "direct drive cannot drive" in endurance["reason"]
    res = plan(load_mission(path), paper_preset(), PlanOptions())
    assert feasible["value"] is res.direct.feasible is False and feasible["pass"] is True


def test_an_undrivable_mission_feasible_says_why_as_plan_does(tmp_path, capsys):
    """A false mission_feasible carries a note: the spans, the limit each breaks and the
    drivable speed there, in plan's words (for the CVT robot, plan's very message)."""
    from cvtplan.messages.errors import InfeasibleError
    path = short_mission(tmp_path / "fast.csv", 6.0)          # beyond the CVT's 4.2 and direct's 2.56 m/s
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "mission_feasible"\nmission = "fast.csv"\nequals = true\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nrobot = "direct"\nmission = "fast.csv"\n'
                   'equals = true\n')
    rc, out, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    cvt, direct = json.loads((tmp_path / "o.json").read_text())["requirements"]
    assert cvt["pass"] is False and direct["pass"] is False
    with pytest.raises(InfeasibleError) as e:
        plan(load_mission(path), paper_preset(), PlanOptions())
    assert cvt["note"] == str(e.value)
    assert f"#1: {e.value}" in out.splitlines()
    note = direct["note"]
    assert note.startswith("direct drive cannot drive the mission within its limits: t = ")
    assert "6 m/s asked on asphalt (motor voltage " in note and " V > max_voltage_V 28.8 V); best reachable " in note
    best = float(note.split("best reachable ")[1].split(" m/s")[0])
    assert best == pytest.approx(2.56, abs=0.005), "direct drive's top speed on level asphalt"
    assert f"#2: {note}" in out.splitlines()


def test_direct_drive_too_slow_for_its_current_limit_reads_as_plan_says(tmp_path, capsys):
    """0.08 m/s under a 16 A limit: the CVT robot can creep that slowly,
    direct drive cannot.  Check says 'slowest drivable', as plan does, in the note of
    mission_feasible and in the reason the saving is undefined."""
    t = np.arange(0.0, 61.0)
    write_csv(tmp_path / "crawl.csv", t, np.full(t.size, 0.08))
    cfg = tmp_path / "c.toml"
    cfg.write_text('[parameters]\nmotor = { max_current_A = 16.0 }\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nrobot = "direct"\nmission = "crawl.csv"\n'
                   'equals = true\n'
                   '[[requirement]]\nquantity = "saving_percent"\nmission = "crawl.csv"\nmin = 0.0\n'
                   '[[requirement]]\nquantity = "mission_feasible"\nmission = "crawl.csv"\nequals = true\n')
    rc, out, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    feasible, saving, cvt = json.loads((tmp_path / "o.json").read_text())["requirements"]
    assert cvt["value"] is True and cvt["pass"] is True and cvt["note"] is None
    note = feasible["note"]
    head = "direct drive cannot drive the mission within its limits: "
    assert note.startswith(head + "t = 0-60 s: 0.08 m/s asked on asphalt (motor current "), note
    assert " A > max_current_A 16 A); slowest drivable " in note and "drive at least that fast there" in note
    # one wording for one fact: the saving's reason names the same span in the same words
    assert saving["reason"] == "undefined: direct drive cannot drive " + note[len(head):]
    assert "best " not in saving["reason"]
    # independently: direct drive holds the speed reported, and not a little below it
    slowest = float(note.split("slowest drivable ")[1].split(" m/s")[0])
    direct = resolve(from_dict({"motor": {"max_current_A": 16.0}}))["direct"]
    f = PT.traction_force_N(direct, TERRAINS["asphalt"], np.array([slowest * 1.002, slowest * 0.99]), 0.0, 0.0)
    op = PT.operating_point_from_force(direct, np.array([slowest * 1.002, slowest * 0.99]), f, 1.0, 0.0)
    assert op["motor_current_A"][0] <= 16.0 < op["motor_current_A"][1]
    assert f"#1: {note}" in out.splitlines()


def test_a_speed_a_hair_over_the_top_speed_reads_over_it(tmp_path, capsys, robots):
    """The reason a quasi-static value cannot be had shows the speed asked above the top speed."""
    from cvtplan.ocp.verification.quasi_static import top_speed_m_s
    top = top_speed_m_s(robots["direct"], TERRAINS["asphalt"], 0.0, 10.0)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "powertrain_efficiency_at"\nrobot = "direct"\n'
                   f'speed_m_s = {top * (1 + 1e-6)!r}\nmin = 0.0\n')
    rc, _, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 3
    (r,) = json.loads((tmp_path / "o.json").read_text())["requirements"]
    asked = float(r["reason"].split("cannot drive ")[1].split(" m/s")[0])
    shown_top = float(r["reason"].split("(top speed ")[1].split(" m/s")[0])
    assert asked > shown_top, r["reason"]


# ------------------------------------------------------------------------ parameters
def test_params_file_and_inline_overrides(tmp_path, capsys):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "robot.toml").write_text("[robot]\nbase_mass_kg = 120.0\n[cvt]\nmass_kg = 4.5\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text('params = "sub/robot.toml"\n[parameters]\ncvt = { mass_kg = 5.0 }\n'
                   '[[requirement]]\nquantity = "mass_kg"\nrobot = "direct"\nmax = 1000.0\n')
    rc, _, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 0
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["parameters"]["robot"]["base_mass_kg"] == 120.0, "the file's value is kept"
    assert doc["parameters"]["cvt"]["mass_kg"] == 5.0, "the inline value wins"
    assert doc["cvt"]["mass_kg"] - doc["direct"]["mass_kg"] == pytest.approx(2 * 5.0)
    # by hand (mass_by_hand) with the heavier robot's fixed gear, eq. (23): GR_F = 26.1429;
    # P_track = 404.103 W, P_req = 275.205 W, m_motor = 2.08092 kg, m_GB = 1.38292 kg,
    # m = 120 + 2 x (2.08092 + 1.38292) = 126.92768 kg
    p_track, p_req, m_motor, m_gb, m = mass_by_hand(120.0, 26.1429)
    assert (p_req, m_motor, m_gb) == (pytest.approx(275.205, abs=1e-3), pytest.approx(2.08092, abs=1e-5),
                                      pytest.approx(1.38292, abs=1e-5))
    assert m == pytest.approx(126.92768, abs=1e-5)
    assert doc["requirements"][0]["value"] == pytest.approx(126.92768, abs=1e-5)


def test_inline_preset_gives_table3_motor(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[parameters]\npreset = "paper-table3"\nrobot = { accessory_power_W = 5.0 }\n'
                   '[[requirement]]\nquantity = "battery_power_W_at"\nspeed_m_s = 0.0\nmin = 5.0\nmax = 5.0\n')
    rc, _, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 0
    doc = json.loads((tmp_path / "o.json").read_text())
    assert doc["direct"]["motor"]["motor_constant_Nm_per_A"] == 0.039
    assert doc["direct"]["fixed_gear_ratio"] == 27.0
    r = doc["requirements"][0]
    assert r["value"] == 5.0 and r["margin"] == 0.0, "at a standstill only the accessory load draws"


def test_example_config_parses():
    config = C.load_config(EXAMPLE)
    assert len(config.requirements) >= 5
    assert {r.quantity.mission for r in config.requirements} == {True, False}


# ---------------------------------------------------------------------- errors: exit 2
REQ = '[[requirement]]\nquantity = "mass_kg"\nmax = 200.0\n'

ERRORS = {
    "unknown top-level key": ('[[requirements]]\nquantity = "mass_kg"\nmax = 1.0\n',
                              "unknown key 'requirements' (did you mean 'requirement'?)"),
    "single table": ('[requirement]\nquantity = "mass_kg"\nmax = 1.0\n', "write [[requirement]]"),
    "no requirement": ('[parameters]\nrobot = { base_mass_kg = 90.0 }\n', "nothing to check"),
    "unknown quantity": ('[[requirement]]\nquantity = "top_sped"\nmin = 1.0\n',
                         ("c.toml: requirement[1].quantity = 'top_sped': unknown quantity "
                          "(did you mean 'top_speed_m_s'?)")),
    "no quantity": ('[[requirement]]\nmin = 1.0\n', "requirement[1]: no quantity"),
    "unknown key": (REQ + '[[requirement]]\nquantity = "top_speed_m_s"\nspeed = 1.0\nmin = 1.0\n',
                    "requirement[2]: unknown key 'speed' (did you mean 'speed_m_s'"),
    "key does not apply": ('[[requirement]]\nquantity = "saving_percent"\nmission = "m.csv"\nrobot = "cvt"\nmin = 1.0\n',
                           "requirement[1].robot: does not apply"),
    "no limit": ('[[requirement]]\nquantity = "top_speed_m_s"\n', "requirement[1] (top_speed_m_s): no limit"),
    "no limit, boolean": ('[[requirement]]\nquantity = "mission_feasible"\nmission = "m.csv"\n',
                          "give equals = true, or min = 1"),
    "min above max": ('[[requirement]]\nquantity = "mass_kg"\nmin = 3.0\nmax = 2.0\n', "no value can pass"),
    "min a hair above max": ('[[requirement]]\nquantity = "mass_kg"\nmin = 2.0000001\nmax = 2.0\n',
                             "requirement[1]: min = 2.0000001 > max = 2: no value can pass"),
    "limit not a number": ('[[requirement]]\nquantity = "mass_kg"\nmax = "100"\n',
                           "requirement[1].max = '100': must be a finite number (kg)"),
    "equals on a number": ('[[requirement]]\nquantity = "mass_kg"\nequals = true\n',
                           "requirement[1].equals: does not apply"),
    "no mission": ('[[requirement]]\nquantity = "battery_energy_Wh"\nmax = 1.0\n',
                   "requirement[1] (battery_energy_Wh): no mission"),
    "no speed": ('[[requirement]]\nquantity = "battery_power_W_at"\nmax = 1.0\n',
                 "requirement[1] (battery_power_W_at): no speed_m_s"),
    "negative speed": ('[[requirement]]\nquantity = "battery_power_W_at"\nspeed_m_s = -1.0\nmax = 1.0\n',
                       "requirement[1].speed_m_s = -1.0"),
    "bad robot": ('[[requirement]]\nquantity = "mass_kg"\nrobot = "cvtt"\nmax = 1.0\n',
                  "requirement[1].robot = 'cvtt': must be \"cvt\" or \"direct\" (did you mean 'cvt'"),
    "bad terrain": ('[[requirement]]\nquantity = "top_speed_m_s"\nterrain = "asfalt"\nmin = 1.0\n',
                    "requirement[1].terrain: unknown terrain 'asfalt' (did you mean 'asphalt'"),
    "missing mission file": ('[[requirement]]\nquantity = "saving_percent"\nmission = "gone.csv"\nmin = 1.0\n',
                             "requirement[1].mission = 'gone.csv': "),
    "unknown built-in mission": ('[[requirement]]\nquantity = "saving_percent"\nmission = "eod-papr"\nmin = 1.0\n',
                                 "unknown built-in mission (did you mean 'eod-paper'"),
    "missing params file": ('params = "robot.toml"\n' + REQ, "c.toml: params = 'robot.toml': "),
    "params as a table": ('[params]\nrobot = { base_mass_kg = 90.0 }\n' + REQ, "inline values go in a [parameters]"),
    "bad inline key": ('[parameters]\nrobot = { bse_mass_kg = 90.0 }\n' + REQ,
                       "c.toml: [parameters]: unknown key robot.bse_mass_kg (did you mean 'base_mass_kg'?)"),
    "bad inline value": ('[parameters]\ncvt = { ratio_min = 3.0 }\n' + REQ, "cvt.ratio_min = 3.0"),
    "bad planner key": ('[planner]\ndegre = 2\n' + REQ, "unknown key planner.degre (did you mean 'degree'?)"),
    "bad planner degree": ('[planner]\ndegree = 12\n' + REQ, "c.toml: planner.degree = 12: must be an integer from 1 to 9"),
    "not TOML": ('[[requirement]\n', "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_config_errors_exit_2_one_line_no_output(tmp_path, capsys, case):
    text, fragment = ERRORS[case]
    write_csv(tmp_path / "m.csv", [0.0, 1.0], [0.5, 0.5])
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    js = tmp_path / "out.json"
    rc = main(["check", str(cfg), "--quiet", "--json", str(js)])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("cvtplan check: error: ")
    assert fragment.replace("c.toml", str(cfg)) in err
    assert not js.exists()


def test_missing_config_file(tmp_path, capsys):
    rc = main(["check", str(tmp_path / "none.toml"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "none.toml: check config not found" in err


def test_mission_feasible_needs_no_solve(tmp_path, capsys, monkeypatch):
    short_mission(tmp_path / "m.csv", 1.0)
    monkeypatch.setattr(C, "plan", lambda *a, **k: pytest.fail("mission_feasible must not plan"))
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[requirement]]\nquantity = "mission_feasible"\nmission = "m.csv"\nequals = true\n')
    rc, out, _ = run(cfg, capsys)
    assert rc == 0 and "yes" in out


def test_json_path_is_a_directory(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(REQ)
    rc = main(["check", str(cfg), "--quiet", "--json", str(tmp_path)])
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and "is a folder, not a file" in err


# ------------------------------------------------------------- repeated requirements
def test_identical_requirements_are_computed_once(tmp_path, capsys, monkeypatch):
    """1,000 copies of a mission requirement plan the mission once; 1,000 copies of a
    quasi-static one search the top speed once; every copy gets the same verdict."""
    short_mission(tmp_path / "m.csv", 1.0)
    cfg = tmp_path / "c.toml"
    cfg.write_text(('[[requirement]]\nquantity = "battery_energy_Wh"\nmission = "m.csv"\nmax = 100.0\n'
                    '[[requirement]]\nquantity = "peak_motor_current_A"\nrobot = "direct"\nmission = "./m.csv"\n'
                    'max = 1e6\n'
                    '[[requirement]]\nquantity = "top_speed_m_s"\nterrain = "grass"\nmin = 1.0\n') * 1000)
    plans, searches = [], []
    real_plan, real_top = C.plan, C.QS.top_speed_m_s
    monkeypatch.setattr(C, "plan", lambda *a, **k: plans.append(a) or real_plan(*a, **k))
    monkeypatch.setattr(C.QS, "top_speed_m_s", lambda *a, **k: searches.append(a) or real_top(*a, **k))
    rc, out, _ = run(cfg, capsys, "--json", str(tmp_path / "o.json"))
    assert rc == 0 and out.rstrip().endswith("All 3000 requirements hold.")
    assert len(plans) == 1 and len(searches) == 1
    reqs = json.loads((tmp_path / "o.json").read_text())["requirements"]
    for k in range(3):
        assert len({json.dumps({**r, "index": 0}) for r in reqs[k::3]}) == 1


# ------------------------------------------------------------------- the grade cap
@pytest.mark.parametrize("grade, ok", [(1e6, False), (100.5, False), (-100.5, False), (100.0, True), (-100.0, True)])
def test_grade_cap_is_the_mission_cap(tmp_path, capsys, grade, ok):
    from cvtplan.missions.mission import MAX_ABS_GRADE_PERCENT, RULES
    assert MAX_ABS_GRADE_PERCENT == 100.0
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[[requirement]]\nquantity = "top_speed_m_s"\ngrade_percent = {grade!r}\nmin = 0.0\n')
    rc, out, err = run(cfg, capsys)
    if ok:
        assert rc in (0, 3) and err == ""
        return
    assert rc == 2 and out == "" and err.count("\n") == 1
    # the same words as a mission file's grade error
    assert f"requirement[1].grade_percent = {grade!r}: {RULES['grade_percent'].allowed}" in err


# ------------------------------------------------------------- hints in check's terms
@pytest.mark.parametrize("planner, hint", [
    ("max_iter = 1", "raise [planner] max_iter"),
    ("max_interval_s = 0.0001", "raise [planner] max_interval_s"),
])
def test_planner_hints_name_check_keys(tmp_path, capsys, planner, hint):
    """A planner failure's hint names the [planner] key of the check config, never a
    `cvtplan plan` option (check has no --max-iter)."""
    short_mission(tmp_path / "m.csv", 1.0)
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[planner]\n{planner}\n[[requirement]]\nquantity = "battery_energy_Wh"\nmission = "m.csv"\n'
                   'max = 1e6\n')
    rc, out, err = run(cfg, capsys)
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert hint in err and "--" not in err, err
    for key in ("max_iter", "max_interval_s"):
        assert key in C.PLANNER_KEYS


def test_planner_refine_and_max_interval_reach_the_plan(tmp_path, capsys, monkeypatch):
    short_mission(tmp_path / "m.csv", 1.0)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[planner]\nrefine = 2\nmax_interval_s = 0.5\n[[requirement]]\nquantity = "battery_energy_Wh"\n'
                   'mission = "m.csv"\nmax = 1e6\n')
    seen = []
    real_plan = C.plan
    monkeypatch.setattr(C, "plan", lambda m, p, o: seen.append(o) or real_plan(m, p, o))
    rc, _, _ = run(cfg, capsys)
    assert rc == 0 and (seen[0].refine, seen[0].max_interval_s) == (2, 0.5)


@pytest.mark.parametrize("planner, fragment", [
    ("refine = 0", "planner.refine = 0: must be an integer from 1 to 10000"),
    ("refine = 1.5", "planner.refine = 1.5: must be an integer from 1 to 10000"),
    ("max_interval_s = 0.0", "planner.max_interval_s = 0.0: must be a finite number of at least 1e-06 s"),
    ("max_interval_s = nan", "planner.max_interval_s = nan: must be a finite number of at least 1e-06 s"),
    ("max_iter = 2147483648", "planner.max_iter = 2147483648: must be an integer from 1 to 1000000"),
    ("max_iter = 4294967297", "planner.max_iter = 4294967297: must be an integer from 1 to 1000000"),
    ("max_iter = -1", "planner.max_iter = -1: must be an integer from 1 to 1000000"),
])
def test_bad_planner_values(tmp_path, capsys, planner, fragment):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[planner]\n{planner}\n" + REQ)
    rc, out, err = run(cfg, capsys)
    assert rc == 2 and out == "" and fragment in err, err


def test_table_columns_align_and_counts_read_right(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(REQ + '[[requirement]]\nname = "a much longer requirement name"\nquantity = "mass_kg"\n'
                   'robot = "direct"\nmin = 1.0\nmax = 1000.0\n'
                   '[[requirement]]\nquantity = "top_speed_m_s"\nmin = 100.0\n')
    rc, out, _ = run(cfg, capsys)
    assert rc == 3
    lines = out.splitlines()
    assert lines[0].endswith(": 3 requirements")
    header, rule, *rows = lines[1:5]
    # each column starts where its header does; numbers are right-aligned to the header's end
    for col in ("requirement", "limit", "result"):
        at = header.index(col)
        assert all(r[at - 2:at] == "  " and r[at] != " " for r in rows), (col, rows)
    end = header.index("value") + len("value")
    assert all(r[end - 1] != " " and r[end] == " " for r in rows)
    assert lines[-1] == "1 of 3 requirements FAIL: #3"

"""Reported numbers at the edges: a plan riding the voltage limit, and direct drive on a
mission it cannot drive (in full or at all).  One tolerance (ocp.verification.evaluate.LIMIT_REL_TOL)
decides "within a limit" for the feasibility test, the table, plan.json and check; values
that are undefined are null in JSON and "-" in the table, with the reason beside them."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.models import resolve
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.solvers import solve as SOLVE
from cvtplan.ocp.verification import evaluate as EV
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters import paper_preset

V_MAX = 28.8   # the paper's motor voltage limit (Table III), V


def write_csv(path: Path, t, v) -> Path:
    path.write_text("time_s,speed_m_s\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(t, v, strict=True)))
    return path


# ------------------------------------------------------------------- the tolerance itself
def test_within_limit_is_relative_to_the_limit():
    tol = EV.LIMIT_REL_TOL
    assert tol == 1e-6
    assert EV.within_limit(V_MAX * (1 + 0.9 * tol), V_MAX)
    assert not EV.within_limit(V_MAX * (1 + 1.1 * tol), V_MAX)
    assert EV.within_limit(1e6 * (1 + 0.9 * tol), 1e6), "relative, not absolute"
    assert not EV.within_limit(1e-3 * (1 + 1.1 * tol), 1e-3)
    assert EV.within_limit(1e300, math.inf)
    # a peak within the tolerance is reported as the limit; beyond it, as computed
    assert EV.at_limit(28.80000023, V_MAX) == V_MAX
    assert EV.at_limit(28.7, V_MAX) == 28.7
    assert EV.at_limit(28.81, V_MAX) == 28.81


def test_the_tolerance_is_ipopts_acceptable_constraint_violation(monkeypatch):
    """The NLP's limit rows are scaled to order one, so IPOPT's acceptable_constr_viol_tol
    is the relative excess a successful solve may leave: it must equal LIMIT_REL_TOL."""
    seen = {}

    class Stop(Exception):
        pass

    def fake_nlpsol(name, plugin, nlp, opts):
        seen.update(opts["ipopt"])
        raise Stop

    monkeypatch.setattr(SOLVE.ca, "nlpsol", fake_nlpsol)
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan_profile
    with pytest.raises(Stop):
        plan_profile([0.0, 10.0], [0.5, 0.5], options=PlanOptions(solver=SOLVE.SolverOptions(nlp_solver="ipopt")))
    assert seen["acceptable_constr_viol_tol"] == EV.LIMIT_REL_TOL
    assert seen["tol"] <= EV.LIMIT_REL_TOL


def test_the_interior_point_tolerance_is_within_the_limit_tolerance(monkeypatch):
    """The interior-point method stops with every scaled row within its tolerance (and
    IPOPT's 1e-8 bound relaxation): both below LIMIT_REL_TOL."""
    from cvtplan.ocp.solvers import interior as IP
    from cvtplan.ocp.solvers import planner_nlp
    seen = {}
    real = planner_nlp.solve_interior

    def spy(tr, x0, tol, **kw):
        seen["tol"] = tol
        return real(tr, x0, tol=tol, **kw)

    monkeypatch.setattr(planner_nlp, "solve_interior", spy)
    from cvtplan.ocp.plan import plan_profile
    res = plan_profile([0.0, 10.0], [0.5, 0.5])
    assert res.solver.nlp_solver == "interior"
    assert seen["tol"] + IP.BOUND_RELAX <= EV.LIMIT_REL_TOL


# ---------------------------------------------------- item 2: a plan that rides 28.8 V
@pytest.fixture(scope="module")
def ramp(tmp_path_factory):
    """0 -> 3 m/s in 10 s on asphalt, planned through the CLI, and checked."""
    d = tmp_path_factory.mktemp("ramp")
    write_csv(d / "ramp.csv", [0.0, 10.0], [0.0, 3.0])
    (d / "check.toml").write_text(
        '[[requirement]]\nquantity = "peak_motor_voltage_V"\nmission = "ramp.csv"\nmax = 28.8\n'
        '[[requirement]]\nquantity = "mission_feasible"\nmission = "ramp.csv"\nequals = true\n'
        '[[requirement]]\nquantity = "battery_energy_Wh"\nrobot = "direct"\nmission = "ramp.csv"\nmax = 1e6\n'
        '[[requirement]]\nquantity = "endurance_h"\nrobot = "direct"\nmission = "ramp.csv"\nmin = 0.0\n'
        '[[requirement]]\nquantity = "peak_motor_current_A"\nrobot = "direct"\nmission = "ramp.csv"\nmax = 1e6\n')
    from cvtplan.ocp.plan import plan_profile
    res = plan_profile([0.0, 10.0], [0.0, 3.0])
    return d, res


def test_riding_the_voltage_limit_is_feasible_everywhere(ramp, capsys):
    d, res = ramp
    raw = float(np.max(res.cvt.quantities["motor_voltage_V"]))
    # the optimum rides the limit (the reported case computed 28.80000023 V)
    assert abs(raw - V_MAX) <= V_MAX * EV.LIMIT_REL_TOL
    assert res.cvt_feasible
    assert main(["plan", str(d / "ramp.csv"), "--quiet", "--json", str(d / "plan.json")]) == 0
    table = capsys.readouterr().out
    row = next(ln for ln in table.splitlines() if ln.startswith("drives the whole mission"))
    assert row.split()[4] == "yes", row
    assert "the CVT can" in table
    cvt = json.loads((d / "plan.json").read_text())["cvt"]
    assert cvt["feasible"] is True
    assert cvt["peak_motor_voltage_V"] == min(raw, V_MAX)
    rc = main(["check", str(d / "check.toml"), "--quiet", "--json", str(d / "check.json")])
    capsys.readouterr()
    peak, feasible = json.loads((d / "check.json").read_text())["requirements"][:2]
    assert feasible["value"] is True and feasible["pass"] is True
    assert peak["pass"] is True and peak["value"] == min(raw, V_MAX) and peak["margin"] >= 0
    if raw > V_MAX:
        assert peak["margin"] == 0.0 and "rides the motor's limit" in peak["note"]
    assert rc == 3, "the direct-drive requirements fail (below)"


# ------------------------------------------- item 3: direct drive cannot drive all of it
def radau3_first_weight() -> float:
    """B_1 of 3-point Radau IIA, (16 - sqrt 6) / 36 (Hairer & Wanner, Table 5.6)."""
    return (16 - math.sqrt(6)) / 36


def test_direct_drive_partly_out_of_reach(ramp, capsys):
    """On the mission's own mesh (--tol 0: no refinement, so the collocation points below
    are the mission's), direct drive's drivable part ends inside the last interval."""
    d, _ = ramp
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan_profile
    res = plan_profile([0.0, 10.0], [0.0, 3.0], options=PlanOptions(tol=None))
    assert main(["plan", str(d / "ramp.csv"), "--quiet", "--tol", "0", "--json", str(d / "plan0.json")]) == 0
    data = json.loads((d / "plan0.json").read_text())
    direct = data["direct"]
    assert direct["feasible"] is False
    for key in ("battery_energy_J", "electrical_energy_J", "battery_energy_Wh", "mean_powertrain_efficiency",
                "peak_motor_voltage_V", "peak_motor_current_A"):
        assert direct[key] is None, key
    assert direct["undefined_reason"].startswith("direct drive cannot drive 1 span of the mission (t = 8-10 s)")
    assert data["saving_percent"] is None and data["saving_note"]
    # which collocation points direct drive reaches: the 10 s are 5 intervals of 2 s, the
    # Radau points of the last at 8 + 2 (4 -+ sqrt 6) / 10 s, speed 0.3 m/s^2 * t; direct
    # drive's top speed accelerating at 0.3 m/s^2 lies between the first two
    assert res.solver.intervals == 5 and res.solver.scheme == "radau" and res.solver.degree == 3
    top = QS.top_speed_m_s(resolve(paper_preset())["direct"], TERRAINS["asphalt"], 0.0, accel_m_s2=0.3)
    t1, t2 = (8 + 2 * (4 - math.sqrt(6)) / 10, 8 + 2 * (4 + math.sqrt(6)) / 10)
    assert 0.3 * t1 < top < 0.3 * t2
    part = direct["drivable_part"]
    assert part["duration_s"] == pytest.approx(8 + 2 * radau3_first_weight(), rel=1e-12)
    assert part["battery_energy_J"] > 0 and part["electrical_energy_J"] > 0
    capsys.readouterr()
    main(["plan", str(d / "ramp.csv"), "--quiet", "--endurance", "--tol", "0"])
    table = capsys.readouterr().out.splitlines()
    for label in ("battery energy [J]", "battery energy [Wh]", "electrical energy [Wh]",
                  "mean powertrain efficiency", "endurance on a full pack"):
        row = next(ln for ln in table if ln.startswith(label))
        assert row.endswith(" - [1]"), row
    assert next(ln for ln in table if ln.startswith("drives the whole mission")).endswith("NO [1]")
    note = next(ln for ln in table if ln.startswith("[1] "))
    assert "cannot drive 1 span of the mission" in note and f"{part['battery_energy_J']:,.0f} J" in note
    # check: the undefined values fail with the reason, never as 0
    reqs = json.loads((d / "check.json").read_text())["requirements"]
    for r in reqs[2:]:
        assert r["value"] is None and r["pass"] is False and "direct drive cannot drive" in r["reason"]


def test_direct_drive_out_of_reach_throughout(tmp_path, capsys):
    m = write_csv(tmp_path / "fast.csv", [0.0, 10.0], [3.0, 3.0])   # above direct drive's 2.56 m/s
    js = tmp_path / "p.json"
    assert main(["plan", str(m), "--quiet", "--json", str(js), "--endurance"]) == 0
    out = capsys.readouterr().out
    data = json.loads(js.read_text())
    direct = data["direct"]
    assert direct["battery_energy_J"] is None and direct["electrical_energy_J"] is None
    assert direct["drivable_part"] is None, "no part of it is drivable: no 0.0 J posing as an energy"
    assert direct["infeasible_intervals_s"] == [[0.0, 10.0]]
    assert data["endurance"]["direct"] == {"repetitions": None, "endurance_s": None, "endurance_h": None,
                                           "reason": direct["undefined_reason"]}
    assert data["endurance"]["cvt"]["reason"] is None
    assert "it can drive no part of it" in out
    assert main(["plan", str(m), "--quiet", "--out", str(tmp_path / "out")]) == 0
    rows = (tmp_path / "out" / "schedule.csv").read_text().splitlines()
    col = rows[0].split(",").index("direct_battery_energy_J")
    assert all(r.split(",")[col] == "" for r in rows[1:]), "an undefined running energy is empty, not 0"
    row = next(ln for ln in out.splitlines() if ln.startswith("battery energy [J]"))
    assert row.split()[-2:] == ["-", "[1]"]


def test_table_columns_align(tmp_path, capsys):
    m = write_csv(tmp_path / "m.csv", [0.0, 20.0, 40.0], [0.0, 1.0, 1.0])
    assert main(["plan", str(m), "--quiet", "--endurance"]) == 0
    lines = capsys.readouterr().out.splitlines()
    table = lines[1:lines.index(next(ln for ln in lines if ln.startswith("Verdict")))]
    # numbers are right-aligned: every row ends at the same column, and so do the CVT cells
    assert len({len(ln) for ln in table}) == 1, table
    cvt_end = table[0].index("CVT (optimal)") + len("CVT (optimal)")
    for ln in table[1:]:
        assert ln[cvt_end - 1] != " " and ln[cvt_end] == " ", ln


# ------------------------------- messages at a limit: the numbers read as far apart as they are
def _shown(msg: str, before: str, after: str) -> float:
    """The number printed between ``before`` and ``after`` in ``msg``."""
    return float(msg.split(before, 1)[1].split(after, 1)[0])


def _bisect_edge(ok, lo: float, hi: float) -> float:
    """The speed between ``lo`` (ok(lo) != ok(hi)) and ``hi`` where ``ok`` changes, by bisection."""
    first = ok(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if ok(mid) == first:
            lo = mid
        else:
            hi = mid
    return hi if not first else lo


@pytest.mark.parametrize("excess", [1e-5, 1e-7])
def test_a_speed_a_hair_beyond_reach_reads_beyond_it(excess):
    """The CVT top speed on level asphalt asked (1 + excess) times over: the message must not
    print the speed asked and the best reachable alike, nor a voltage over 28.8 V as 28.8 V."""
    from cvtplan.messages.errors import InfeasibleError
    from cvtplan.ocp.plan import plan_profile
    from cvtplan.ocp.verification.quasi_static import optimal_ratio
    cfg = resolve(paper_preset())["cvt"]
    top = _bisect_edge(lambda v: bool(optimal_ratio(cfg, TERRAINS["asphalt"], np.array([v]))[1][0]), 1.0, 10.0)
    asked = top * (1 + excess)
    t = np.arange(0.0, 11.0)
    with pytest.raises(InfeasibleError) as e:
        plan_profile(t, np.full(t.size, asked))
    msg = str(e.value)
    shown_asked = _shown(msg, "t = 0-10 s: ", " m/s asked")
    shown_best = _shown(msg, "best reachable ", " m/s")
    assert shown_asked > shown_best, msg
    # and each number shown is right to the scale of that difference
    assert abs(shown_asked - asked) < 10 * top * excess and abs(shown_best - top) < 10 * top * excess, msg
    assert _shown(msg, "motor voltage ", " V > max_voltage_V 28.8 V") > V_MAX, msg


@pytest.mark.parametrize("short", [1e-5, 1e-7])
def test_a_crawl_a_hair_too_slow_reads_too_slow(short):
    """Under a 12 A limit, the slowest speed the CVT robot can hold on asphalt asked
    (1 - short) times: slowest drivable above the speed asked, the current above 12 A."""
    from cvtplan.messages.errors import InfeasibleError
    from cvtplan.ocp.plan import plan_profile
    from cvtplan.ocp.verification.quasi_static import optimal_ratio
    from cvtplan.parameters.params import MotorSection
    p = paper_preset().replace(motor=MotorSection(max_current_A=12.0))
    cfg = resolve(p)["cvt"]
    slowest = _bisect_edge(lambda v: bool(optimal_ratio(cfg, TERRAINS["asphalt"], np.array([v]))[1][0]), 0.01, 1.0)
    asked = slowest * (1 - short)
    t = np.arange(0.0, 11.0)
    with pytest.raises(InfeasibleError) as e:
        plan_profile(t, np.full(t.size, asked), params=p)
    msg = str(e.value)
    shown_asked = _shown(msg, "t = 0-10 s: ", " m/s asked")
    shown_slowest = _shown(msg, "slowest drivable ", " m/s")
    assert shown_asked < shown_slowest, msg
    assert abs(shown_slowest - slowest) < 10 * slowest * short, msg
    assert _shown(msg, "motor current ", " A > max_current_A 12 A") > 12.0, msg

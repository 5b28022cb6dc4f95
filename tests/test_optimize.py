"""cvtplan optimize: the co-design NLP against independent references (grids of the
planner's own evaluations and plans, bisection on plans), and its bad-input errors."""
import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from shared_inputs import SHORT_MISSION_CSV

from cvtplan.cli.main import main
from cvtplan.models.design import resolve
from cvtplan.models.terrain import TERRAINS
from cvtplan.ocp.formulation.collocation import collocation_scheme
from cvtplan.ocp.formulation.problem import MissionData, point_data
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies import optimize as D
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.ocp.verification.evaluate import evaluate

#: The co-design NLP works on the missions' own mesh (no mesh refinement yet): the
#: reference plans it is compared with use that same mesh.
ON_ITS_MESH = PlanOptions(tol=None)

MISSION = SHORT_MISSION_CSV

BASE = """
[parameters]
motor = {{ max_current_A = 60.0 }}
[[mission]]
mission = "short.csv"
weight = 1.0
{extra}
"""


def _write(tmp_path, extra, name="opt.toml"):
    (tmp_path / "short.csv").write_text(MISSION)
    p = tmp_path / name
    p.write_text(BASE.format(extra=extra))
    return p


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _skip_efficiency_search(monkeypatch):
    """With the motor and the gear given (every parameter set of the grids below), the
    sizing loop's search for the motor's speed of best efficiency (eqs. 22-23) decides
    nothing (the gear is not computed from it) and is the slow part of a 200-point grid:
    skipped from here on in the test (masses and motor unchanged)."""
    from cvtplan.models import sizing

    monkeypatch.setattr(sizing, "max_efficiency_speed_rad_s", lambda *a, **k: 0.0)


def _direct_power(params, mission) -> float | None:
    """Plan's direct-drive path (ocp.plan step 3): the mission's mean SOC power, or None
    where direct drive cannot drive a span."""
    md = MissionData.from_mission(mission).refined(1, 2.0)
    direct = resolve(params)["direct"]
    sch = collocation_scheme("radau", 3)
    ev = evaluate(direct, sch, point_data(direct, md, sch.tau), 1.0, 0.0)
    return ev.battery_energy_J / md.duration_s if ev.feasible.all() else None


TOP = """
[[requirement]]
quantity = "top_speed_m_s"
robot = "direct"
terrain = "asphalt"
min = 2.0
[design.direct]
"fixed_gear.ratio" = { min = 20.0, max = 50.0 }
"""


def test_one_variable_agrees_with_a_grid_of_plans(tmp_path, monkeypatch):
    cfgd = D.load_config(_write(tmp_path, TOP))
    best = D.optimize_robot(cfgd, "direct")
    fp = D.frozen_params(cfgd.params, "direct", {})
    mission = cfgd.missions[0].mission
    asphalt = TERRAINS["asphalt"]
    _skip_efficiency_search(monkeypatch)

    def top(g):
        return QS.top_speed_m_s(resolve(fp.with_values({"fixed_gear.ratio": g}))["direct"], asphalt)

    # the top speed falls with the gear (more voltage per m/s): its edge splits the grid
    g_edge = brentq(lambda g: top(g) - 2.0, 25.0, 45.0, xtol=1e-12)
    assert np.all(np.diff([top(g) for g in np.linspace(20.0, 50.0, 7)]) < 0)
    grid = np.linspace(20.0, 50.0, 201)
    vals = []
    for g in grid[grid <= g_edge]:
        e = _direct_power(fp.with_values({"fixed_gear.ratio": float(g)}), mission)
        if e is not None:
            vals.append(e)
    assert len(vals) >= 50
    grid_best = min(vals)
    # the true constrained optimum is the top-speed edge (the energy falls with the gear here)
    true = _direct_power(fp.with_values({"fixed_gear.ratio": g_edge}), mission)
    got = best.inner.objective
    assert got <= grid_best * (1 + 1e-3)
    assert got >= true * (1 - 1e-5)          # the NLP's smoothed Peukert law: < 1e-5 relative
    assert best.inner.design["fixed_gear.ratio"] == pytest.approx(g_edge, rel=1e-5)
    # a full plan of the optimum gives the same energy as the planner's direct path: the NLP's
    # objective is the collocation quadrature on the mission's own mesh (plan reports the
    # dense check's integral; the quadrature is its check's reference)
    res = plan(mission, best.params, ON_ITS_MESH)
    quadrature = res.direct_check.collocation_energy_J
    assert quadrature / 80.0 == pytest.approx(got, rel=1e-5)
    # the top-speed requirement is binding; its multiplier matches a finite difference
    mult = best.inner.multipliers[1]
    h = 1e-3
    e2 = _direct_power(fp.with_values({"fixed_gear.ratio": brentq(lambda g: top(g) - (2.0 - h), 25, 45,
                                                                   xtol=1e-12)}), mission)
    assert mult == pytest.approx((true - e2) / h, rel=2e-2)


TWO = """
[design.direct]
"fixed_gear.ratio" = { min = 20.0, max = 60.0 }
"robot.design_speed_m_s" = { min = 1.0, max = 3.0 }
"""


def test_two_variables_grid_and_multistart(tmp_path, monkeypatch):
    cfgd = D.load_config(_write(tmp_path, TOP.split("[design.direct]")[0] + TWO))
    best = D.optimize_robot(cfgd, "direct")
    mission = cfgd.missions[0].mission
    asphalt = TERRAINS["asphalt"]
    vals = []
    fps = [D.frozen_params(cfgd.params, "direct", {"robot.design_speed_m_s": float(v)})
           for v in np.linspace(1.0, 3.0, 15)]
    fp_best = D.frozen_params(cfgd.params, "direct", best.outer)
    _skip_efficiency_search(monkeypatch)
    for fp in fps:
        for g in np.linspace(20.0, 60.0, 41):
            p = fp.with_values({"fixed_gear.ratio": float(g)})
            e = _direct_power(p, mission)
            if e is not None and QS.top_speed_m_s(resolve(p)["direct"], asphalt) >= 2.0:
                vals.append(e)
    got = best.inner.objective
    assert got <= min(vals) * (1 + 2e-3)
    assert got >= min(vals) * (1 - 2e-2)
    # multi-start: five starting gears reach the same inner optimum
    fp = fp_best
    ends = []
    for g0 in (20.0, 28.0, 35.0, 47.0, 60.0):
        cd = D.CoDesign(cfgd, "direct", fp.with_values({"fixed_gear.ratio": g0}), {"fixed_gear.ratio": g0})
        inner = cd.solve()
        assert inner.success
        ends.append(inner.objective)
    assert np.ptp(ends) <= 1e-6 * got
    assert min(ends) == pytest.approx(got, rel=1e-6)


def test_break_even_mass_agrees_with_bisection_on_plans(tmp_path):
    # the CVT robot keeps the file's design, direct drive is optimised: the gap in plans
    # direct drive must reach 3 m/s: geared low, it pays on the mission's slow parts
    cfgd = D.load_config(_write(tmp_path, TOP.replace("min = 2.0", "min = 3.0")))
    direct = D.optimize_robot(cfgd, "direct")
    # the gap of the report: both robots' designs re-planned with plan (as design.json)
    direct_power = plan(cfgd.missions[0].mission, direct.params, cfgd.check.planner).direct_battery_energy_J / 80.0
    m, why, _ = D.break_even_mass(cfgd, direct_power)
    assert why is None
    mission = cfgd.missions[0].mission

    def gap(mass):
        p = D.frozen_params(cfgd.params.with_values({"cvt.mass_kg": mass}), "cvt", {})
        return plan(mission, p, cfgd.check.planner).cvt.battery_energy_J / 80.0 - direct_power

    assert gap(0.0) < 0 < gap(2 * m)   # the CVT wins weightless and loses at twice the root
    ref = brentq(gap, 0.0, 2 * m, xtol=1e-9)
    assert m == pytest.approx(ref, rel=1e-3)


def test_break_even_efficiency_agrees_with_bisection_on_plans(tmp_path):
    """The constant CVT efficiency at which the CVT robot (the file's design) ties with the
    optimised direct drive, against brentq on plans of the mission."""
    cfgd = D.load_config(_write(tmp_path, TOP.replace("min = 2.0", "min = 3.0")))
    direct = D.optimize_robot(cfgd, "direct")
    direct_power = plan(cfgd.missions[0].mission, direct.params, cfgd.check.planner).direct_battery_energy_J / 80.0
    e, why, verdict = D.break_even_efficiency(cfgd, direct_power)
    assert why is None and e is not None and verdict
    mission = cfgd.missions[0].mission

    def gap(eta):
        p = D.frozen_params(cfgd.params.with_values({"cvt.efficiency_model": "constant", "cvt.efficiency": eta}),
                            "cvt", {})
        return plan(mission, p, cfgd.check.planner).cvt.battery_energy_J / 80.0 - direct_power

    lo, hi = max(0.01, e - 0.1), min(1.0, e + 0.1)
    assert gap(lo) > 0 > gap(hi)   # a less efficient CVT loses, a more efficient one wins
    ref = brentq(gap, lo, hi, xtol=1e-9)
    assert e == pytest.approx(ref, rel=1e-3)


CLI_EXTRA = TOP + """
[[requirement]]
quantity = "mass_kg"
robot = "cvt"
max = 120.0
[design.cvt]
"fixed_gear.ratio" = { min = 10.0, max = 40.0 }
"cvt.ratio_max" = { min = 1.5, max = 3.0 }
"""


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One ``cvtplan optimize CONFIG --out DIR -q`` (about 20 s), shared by the tests of its
    outputs: (folder of the config, its path, the output folder, exit code, stdout, stderr)."""
    tmp_path = tmp_path_factory.mktemp("optimize-cli")
    cfg = _write(tmp_path, CLI_EXTRA)
    out = tmp_path / "out"
    rc, stdout, err = _run(["optimize", str(cfg), "--out", str(out), "-q"])
    return tmp_path, cfg, out, rc, stdout, err


#: The mission's duration (MISSION: 0 to 80 s).
MISSION_S = 80.0


@pytest.fixture(scope="module")
def replans(cli_run):
    """Each written parameter file planned again by ``cvtplan plan`` (an independent run of
    the planner on the designed parameters): {robot: that robot's mean battery power, W},
    the direct robot's from optimized-direct.toml and the CVT robot's from optimized-cvt.toml;
    under "plan" with plan's mesh refinement (what design.json reports), under "own mesh"
    with ``--tol 0`` (the mission's own mesh, which the co-design NLP works on)."""
    tmp_path, cfg, out, rc, stdout, err = cli_run
    assert rc == 0, err
    power = {"plan": {}, "own mesh": {}}
    for r in ("direct", "cvt"):
        for kind, extra in (("plan", []), ("own mesh", ["--tol", "0"])):
            js = tmp_path / "replan.json"
            rc, _, err = _run(["plan", str(tmp_path / "short.csv"), "--params", str(out / f"optimized-{r}.toml"),
                               "-q", "--json", str(js), *extra])
            assert rc == 0, err
            power[kind][r] = json.loads(js.read_text())[r]["battery_energy_J"] / MISSION_S
    return power


def test_cli_outputs_load_in_plan_and_check(cli_run, replans):
    tmp_path, cfg, out, rc, stdout, err = cli_run
    assert rc == 0, err
    assert err == ""
    doc = json.loads((out / "design.json").read_text())
    for key in ("parameters", "objective", "missions", "direct", "cvt", "saving_percent", "break_even", "solver"):
        assert key in doc
    for r in ("direct", "cvt"):
        for key in ("design", "objective", "mass_kg", "fixed_gear_ratio", "motor", "missions", "requirements"):
            assert key in doc[r]
    be = doc["break_even"]
    assert (be["cvt_efficiency"] is None) == (be["cvt_efficiency_reason"] is not None)
    if be["cvt_efficiency"] is not None:
        assert 0.01 <= be["cvt_efficiency"] <= 1.0
    assert (out / "design.md").read_text().startswith("# Design study")
    assert (out / "design.png").stat().st_size > 1000
    # the written parameter files: plan takes them (the replans fixture), and each robot's
    # objective (mean battery power on the one mission) and the fair saving are those of
    # the re-plans of its file
    planned = replans["plan"]
    for r in ("direct", "cvt"):
        assert doc[r]["objective"] == pytest.approx(planned[r], rel=1e-6)
    saving = 100.0 * (planned["direct"] - planned["cvt"]) / planned["direct"]
    assert doc["saving_percent"] == pytest.approx(saving, rel=1e-4, abs=1e-4)
    # and check takes them (exit 0)
    chk = tmp_path / "chk.toml"
    chk.write_text('params = "out/optimized-direct.toml"\n' + TOP.split("[design.direct]")[0])
    rc, _, err = _run(["check", str(chk), "-q"])
    assert rc == 0, err
    chk.write_text('params = "out/optimized-cvt.toml"\n[[requirement]]\nquantity = "mass_kg"\nrobot = "cvt"\n'
                   'max = 120.0\n')
    rc, _, err = _run(["check", str(chk), "-q"])
    assert rc == 0, err


def _gap_in_verdict(verdict: str, unit: str, what: str) -> float:
    """The number of "it wins/loses by X UNIT of WHAT" in a break-even verdict."""
    m = re.search(rf"it (?:wins|loses) by ([0-9][0-9,]*(?:\.[0-9]+)?(?:e[-+]?[0-9]+)?) {unit} of {what}\.$",
                  verdict)
    assert m, verdict
    return float(m.group(1).replace(",", ""))


def test_break_even_verdicts_give_the_gap_in_the_objectives_unit(cli_run, replans):
    """The energy objective is a mean battery power: the verdict's gap at the file's CVT
    mass is the CVT robot's objective less direct drive's, in W, to three digits (not
    joules rounded to a whole number); design.md ends each sentence with one full stop."""
    tmp_path, cfg, out, rc, stdout, err = cli_run
    assert rc == 0, err
    doc = json.loads((out / "design.json").read_text())
    assert doc["objective"] == {"kind": "energy", "unit": "W"}
    be = doc["break_even"]
    assert be["cvt_mass_kg"] is not None, be
    file_mass = D.load_config(cfg).params.cvt.mass_kg      # the start of the search
    verdict = be["verdict"]
    assert f"at {file_mass:g} kg per CVT it" in verdict
    assert " J" not in verdict and " J" not in be["efficiency_verdict"]
    # at the file's CVT mass the re-optimised CVT robot is the optimised one: the verdict's
    # gap is the table's (design.json's objectives, from plans of the designs), to the three
    # digits printed, and so the re-plans of the written parameter files' (issue 28: it was
    # the co-design NLP's objectives, 7.7 W against a table gap of 7.42 W)
    gap = doc["cvt"]["objective"] - doc["direct"]["objective"]
    assert abs(gap) > 0.05
    assert _gap_in_verdict(verdict, "W", "mean battery power") == float(f"{abs(gap):.3g}")
    assert gap == pytest.approx(replans["plan"]["cvt"] - replans["plan"]["direct"], rel=1e-6, abs=1e-9)
    assert ("loses" in verdict.split("; at ")[1]) == (gap > 0)
    _gap_in_verdict(be["efficiency_verdict"], "W", "mean battery power")
    md = (out / "design.md").read_text()
    assert ".." not in md and " J" not in md
    mass_line = next(ln for ln in md.splitlines() if ln.startswith("Break-even CVT mass"))
    assert mass_line.endswith(" W of mean battery power.")
    assert f"{be['cvt_mass_kg']:.4g} kg per CVT." in mass_line
    eff_line = next(ln for ln in md.splitlines() if ln.startswith("Break-even CVT efficiency"))
    assert f"{be['cvt_efficiency']:.4g}." in eff_line and eff_line.endswith(" W of mean battery power.")


@pytest.mark.parametrize("kind, gap, text", [
    ("energy", 194.516 - 186.818, "it loses by 7.7 W of mean battery power."),
    ("energy", -0.01234, "it wins by 0.0123 W of mean battery power."),
    ("endurance", 0.3521, "it loses by 0.352 h of endurance on the mix."),
    ("endurance", 1234.4, "it loses by 1,234 h of endurance on the mix."),
])
def test_break_even_verdict_units_per_objective(kind, gap, text):
    from cvtplan.ocp.studies.break_even import BreakEven

    be = BreakEven("CVT mass", "kg per CVT", 1.84075, (1.8, 1.9), 9, 3.8, gap, (0.0, 1e4),
                   "The CVT breaks ... 8 J.")
    v = D.break_even_verdict(be, kind, wins_below=True)
    assert v == ("The CVT breaks even at CVT mass 1.84075 kg per CVT: it wins below and loses above; "
                 f"at 3.8 kg per CVT {text}")


def test_stdout_prints_both_break_even_values(cli_run):
    tmp_path, cfg, out, rc, stdout, err = cli_run
    assert rc == 0, err
    be = json.loads((out / "design.json").read_text())["break_even"]
    assert be["cvt_efficiency"] is not None and 0.01 < be["cvt_efficiency"] < 1.0, be
    lines = stdout.splitlines()
    assert f"  break-even CVT mass: {be['cvt_mass_kg']:.4g} kg per CVT" in lines
    assert f"  break-even CVT efficiency (constant model): {be['cvt_efficiency']:.4g}" in lines
    assert f"    {be['verdict']}" in lines and f"    {be['efficiency_verdict']}" in lines


def test_design_md_gives_the_files_battery_count_and_design_speed(cli_run):
    """The file's own designs have the parameter file's pack and design speed (no outer
    loop variable here: the optimised designs keep them too)."""
    tmp_path, cfg, out, rc, stdout, err = cli_run
    assert rc == 0, err
    params = D.load_config(cfg).params
    rows = {}
    for ln in (out / "design.md").read_text().splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        rows.setdefault(cells[0], cells[1:])
    assert rows["battery count"] == [str(params.battery.count)] * 4
    assert rows["design speed (m/s)"] == [f"{params.robot.design_speed_m_s:.4g}"] * 4


def test_design_figure_names_the_robot_of_each_infeasible_region():
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    from cvtplan.cli.optimize_command import design_figure

    doc = {"objective": {"kind": "energy", "unit": "W"}}
    xs = [10.0, 20.0, 30.0, 40.0, 50.0]
    prof = {
        "fixed_gear.ratio": {
            "direct": {"values": xs, "objective": [None, 190.0, 188.0, 189.0, None],
                       "optimum": 30.0, "optimum_objective": 188.0},
            "cvt": {"values": xs, "objective": [200.0, 195.0, 194.0, None, None],
                    "optimum": 30.0, "optimum_objective": 194.0}},
        "cvt.ratio_max": {
            "cvt": {"values": [1.5, 2.0, 2.5, 3.0], "objective": [None, 196.0, 195.0, 194.5],
                    "optimum": 3.0, "optimum_objective": 194.5}},
    }
    fig = design_figure(doc, prof)
    try:
        ax_gear, ax_range = fig.axes[:2]
        for ax, robots in ((ax_gear, {"direct drive", "CVT"}), (ax_range, {"CVT"})):
            legend = ax.get_legend()
            assert legend is not None
            texts = [t.get_text() for t in legend.get_texts()]
            shaded = [t for t in texts if "infeasible" in t]
            assert sorted(shaded) == sorted(f"{r}: infeasible" for r in robots), texts
            # each labelled region has its robot's colour (the colour of its curve)
            line_color = {ln.get_label(): ln.get_color() for ln in ax.get_lines()
                          if not ln.get_label().startswith("_")}
            labelled = [p for p in ax.patches if (p.get_label() or "").endswith(": infeasible")]
            assert len(labelled) == len(robots)
            for patch in labelled:
                assert isinstance(patch, (Polygon, Rectangle))
                robot = patch.get_label().split(":")[0]
                assert matplotlib.colors.same_color(patch.get_facecolor()[:3], line_color[robot])
    finally:
        plt.close(fig)


def test_unmeetable_requirement_exits_2_naming_it(tmp_path):
    cfg = _write(tmp_path, """
[[requirement]]
quantity = "top_speed_m_s"
robot = "direct"
terrain = "asphalt"
min = 9.0
[design.direct]
"fixed_gear.ratio" = { min = 20.0, max = 50.0 }
""")
    rc, _, err = _run(["optimize", str(cfg), "--out", str(tmp_path / "o"), "-q"])
    assert rc == 2
    assert "requirement[1]" in err and "best margin" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("extra, needle", [
    ('[design.direct]\n"fixed_gear.rato" = { min = 1.0, max = 2.0 }', "unknown design variable"),
    ('[design.direct]\n"fixed_gear.ratio" = { min = 3.0, max = 2.0 }', "min must be below max"),
    ('[design.direct]\n"fixed_gear.ratio" = { min = 1.0, max = 1e9 }', "outside fixed_gear.ratio's range"),
    ('[design.direct]\n"battery.count" = { min = 4.5, max = 9 }', "integer"),
    ('[design.direct]\n"cvt.ratio_max" = { min = 1.5, max = 3.0 }', "cvt robot only"),
])
def test_bad_design_keys_exit_2(tmp_path, extra, needle):
    rc, _, err = _run(["optimize", str(_write(tmp_path, extra)), "-q"])
    assert rc == 2
    assert needle in err and "design.direct" in err
    assert "Traceback" not in err


def test_bad_missions_exit_2(tmp_path):
    (tmp_path / "short.csv").write_text(MISSION)
    p = tmp_path / "a.toml"
    p.write_text('mission = []\n')
    rc, _, err = _run(["optimize", str(p), "-q"])
    assert rc == 2 and "mission" in err and "at least one" in err
    p.write_text('[[mission]]\nmission = "short.csv"\nweight = 0.0\n')
    rc, _, err = _run(["optimize", str(p), "-q"])
    assert rc == 2 and "mission[1].weight" in err and "> 0" in err


@pytest.mark.parametrize("kind", ["energy", "mass"])
def test_derivative_blocks_match_casadi_derivatives(tmp_path, monkeypatch, kind):
    cfg = _write(tmp_path, f"""
[objective]
kind = "{kind}"
[[requirement]]
quantity = "top_speed_m_s"
robot = "cvt"
terrain = "grass"
grade_percent = 5.0
min = 1.5
[[requirement]]
quantity = "endurance_h"
robot = "cvt"
mission = "short.csv"
min = 8.0
[design.cvt]
"fixed_gear.ratio" = {{ min = 10.0, max = 40.0 }}
"cvt.ratio_min" = {{ min = 0.3, max = 1.0 }}
"cvt.ratio_max" = {{ min = 1.2, max = 3.0 }}
""")
    cfgd = D.load_config(cfg)
    fp = D.frozen_params(cfgd.params, "cvt", {})
    blocks = D.CoDesign(cfgd, "cvt", fp, {}).solve()
    monkeypatch.setattr(D, "DERIVATIVE_BLOCKS", False)
    ref = D.CoDesign(cfgd, "cvt", fp, {}).solve()
    assert blocks.success and ref.success
    # the same optimum to IPOPT's tolerance (cvt.ratio_min may be flat: not compared)
    assert blocks.objective == pytest.approx(ref.objective, rel=1e-7)
    assert blocks.design["fixed_gear.ratio"] == pytest.approx(ref.design["fixed_gear.ratio"], rel=1e-4)
    for i in ref.multipliers:
        assert blocks.multipliers[i] == pytest.approx(ref.multipliers[i], rel=1e-3, abs=1e-6)


def test_bound_multiplier_is_what_relaxing_the_bound_buys(tmp_path, monkeypatch):
    cfgd = D.load_config(_write(tmp_path, TOP.replace("max = 50.0", "max = 33.0")))
    rd = D.optimize_robot(cfgd, "direct")
    entry = D.robot_report(cfgd, rd)["design"]["fixed_gear.ratio"]
    assert entry["binding"] == "max" and entry["value"] == 33.0
    fp = D.frozen_params(cfgd.params, "direct", {})
    _skip_efficiency_search(monkeypatch)
    mission = cfgd.missions[0].mission
    h = 1e-3
    p0 = _direct_power(fp.with_values({"fixed_gear.ratio": 33.0}), mission)
    p1 = _direct_power(fp.with_values({"fixed_gear.ratio": 33.0 + h}), mission)
    assert entry["multiplier"] == pytest.approx((p0 - p1) / h, rel=1e-2)
    assert entry["multiplier"] > 0


def test_endurance_objective_picks_the_pack_by_enumeration(tmp_path):
    cfg = _write(tmp_path, """
[objective]
kind = "endurance"
[[requirement]]
quantity = "mass_kg"
robot = "direct"
max = 110.0
[design.direct]
"battery.count" = { min = 6, max = 12 }
[design.cvt]
"battery.count" = { min = 6, max = 12 }
""")
    cfgd = D.load_config(cfg)
    rd = D.optimize_robot(cfgd, "direct")
    mission = cfgd.missions[0].mission
    best = None
    for n in range(6, 13):      # reference: each pack planned, the heavier packs added to the base
        p = cfgd.params.with_values({"battery.count": n, "robot.base_mass_kg": 100.0 + (n - 8) * 1.4})
        res = plan(mission, p, ON_ITS_MESH)
        if res.configs["direct"].mass_kg <= 110.0:
            # on the NLP's terms: the collocation quadrature on the mission's own mesh (plan
            # reports the dense check's integral)
            quadrature = res.direct_check.collocation_energy_J
            h = res.configs["direct"].battery.nominal_energy_J / quadrature * res.mission.duration_s / 3600.0
            if best is None or h > best[1]:
                best = (n, h)
    assert rd.params.battery.count == best[0]
    assert rd.inner.objective == pytest.approx(best[1], rel=1e-5)


def test_the_example_config_loads():
    cfgd = D.load_config(Path(__file__).resolve().parents[1] / "examples" / "optimize.toml")
    assert [round(e.weight, 6) for e in cfgd.missions] == [0.7, 0.3]
    assert {v.key for v in cfgd.design["cvt"]} == {"fixed_gear.ratio", "cvt.ratio_min", "cvt.ratio_max"}

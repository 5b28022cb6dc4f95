"""Numbers a user reads off a printed table say what they mean: a design variable the
optimum does not determine is reported as such, a parameter the model does not use is
"not used", no "-0.0000", no share above 100 % from solver noise, no "1 stops"."""
from __future__ import annotations

import contextlib
import io

import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import InfeasibleError
from cvtplan.ocp.options import PlanOptions
from cvtplan.ocp.plan import plan
from cvtplan.ocp.studies import optimize as D

#: 3 m/s on asphalt needs a CVT ratio below 1 at the given gear (direct drive's top speed at
#: gear 27 is 2.56 m/s): the lowest ratio the optimum uses is well inside cvt.ratio_min's range.
FAST_CSV = "time_s,speed_m_s\n0,0\n5,3.0\n25,3.0\n30,0.4\n50,0.4\n55,0\n60,0\n"
CONFIG = """
[parameters]
motor = { max_current_A = 60.0 }
fixed_gear = { ratio = 27.0 }
[[mission]]
mission = "fast.csv"
weight = 1.0
[design.cvt]
"cvt.ratio_min" = { min = 0.3, max = 1.0 }
"cvt.ratio_max" = { min = 1.0, max = 3.0 }
"""


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def fast_design(tmp_path_factory):
    d = tmp_path_factory.mktemp("undetermined")
    (d / "fast.csv").write_text(FAST_CSV)
    (d / "opt.toml").write_text(CONFIG)
    cfgd = D.load_config(d / "opt.toml")
    rd = D.optimize_robot(cfgd, "cvt")
    return cfgd, rd, D.robot_report(cfgd, rd)


def _mean_power(params, mission) -> float | None:
    """The planner's own answer (not the co-design NLP): mean battery power, or None when the
    CVT robot cannot drive the mission."""
    try:
        return plan(mission, params, PlanOptions(tol=None)).battery_energy_J / mission.duration_s
    except InfeasibleError:
        return None


def test_an_undetermined_ratio_bound_is_flat_over_the_reported_interval_and_not_beyond(fast_design):
    """Re-planned with `plan` at cvt.ratio_min across the reported interval, the CVT robot's
    mean power does not move; well above it the mission needs a lower ratio (infeasible or
    dearer).  A reported interval too wide (the whole design range), or none, fails."""
    cfgd, rd, rep = fast_design
    entry = rep["design"]["cvt.ratio_min"]
    assert entry["binding"] is None and entry["multiplier"] == 0.0
    lo, hi = entry["undetermined"]
    assert lo == 0.3 and 0.5 < hi < 0.95          # the lowest ratio the optimum uses
    mission = cfgd.missions[0].mission
    at_opt = _mean_power(rd.params, mission)
    span = hi - lo
    for value in (lo, lo + 0.5 * span, hi - 1e-3 * span):
        p = _mean_power(rd.params.with_values({"cvt.ratio_min": value}), mission)
        assert p == pytest.approx(at_opt, rel=1e-6), value
    above = _mean_power(rd.params.with_values({"cvt.ratio_min": min(hi + 0.1, 1.0)}), mission)
    assert above is None or above > at_opt * (1 + 1e-5)
    # ratio_max sits on its bound with a positive multiplier: determined
    assert rep["design"]["cvt.ratio_max"]["binding"] == "max" and rep["design"]["cvt.ratio_max"]["undetermined"] is None


def test_the_undetermined_rule():
    v = D.DesignVariable("cvt.ratio_min", 0.3, 1.0)
    assert D.undetermined_interval("cvt.ratio_min", v, 0.0, 190.0, (0.8, 2.9)) == [0.3, 0.8]
    assert D.undetermined_interval("cvt.ratio_min", v, 1e-3, 190.0, (0.8, 2.9)) is None   # it buys something
    assert D.undetermined_interval("cvt.ratio_min", v, 0.0, 190.0, (0.3, 2.9)) is None    # used down to its bound
    assert D.undetermined_interval("cvt.ratio_min", v, None, 190.0, (0.8, 2.9)) is None   # bilevel: no multiplier
    w = D.DesignVariable("cvt.ratio_max", 1.0, 3.0)
    assert D.undetermined_interval("cvt.ratio_max", w, 0.0, 190.0, (0.8, 2.2)) == [2.2, 3.0]
    assert D.undetermined_interval("fixed_gear.ratio", D.DesignVariable("fixed_gear.ratio", 10, 60), 0.0, 190.0,
                                   (0.8, 2.2)) is None   # the gear enters the physics


def test_optimize_prints_the_undetermined_bound(fast_design):
    from cvtplan.cli.optimize_command import design_markdown, summary
    _, _, rep = fast_design
    direct = {**rep, "ratio_range": None, "design": {}}
    doc = {"objective": {"kind": "energy", "unit": "W"}, "direct": direct, "cvt": rep, "saving_percent": None,
           "break_even": {"cvt_mass_kg": None, "cvt_efficiency": None}, "missions": [],
           "paper_design": {"direct": direct, "cvt": rep}}
    line = next(x for x in summary(doc, "opt.toml").splitlines() if x.strip().startswith("cvt"))
    lo, hi = rep["design"]["cvt.ratio_min"]["undetermined"]
    assert f"cvt.ratio_min undetermined: any value in {lo:.4g}-{hi:.4g} gives this objective" in line
    assert f"(undetermined: {lo:.4g}-{hi:.4g})" in design_markdown(doc)


# ------------------------------------------------------------------------------ sensitivity
SMALL_CSV = "time_s,speed_m_s,terrain\n0,0,asphalt\n5,0.8,asphalt\n15,0.8,grass\n20,0,grass\n"


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    from cvtplan.missions import load_mission
    from cvtplan.parameters.params import paper_preset
    p = tmp_path_factory.mktemp("sens") / "m.csv"
    p.write_text(SMALL_CSV)
    mission = load_mission(p)
    return mission, plan(mission, paper_preset())


def _unused_on_the_preset() -> list[str]:
    from cvtplan.ocp.studies.sensitivity import unused_parameters
    from cvtplan.parameters.params import paper_preset
    return sorted(unused_parameters(paper_preset()))


def test_the_paper_preset_does_not_use_cvt_efficiency_nor_the_track_width():
    assert _unused_on_the_preset() == ["cvt.efficiency", "robot.track_width_m"]


@pytest.mark.parametrize("name", _unused_on_the_preset())
def test_a_parameter_called_not_used_does_not_move_the_plan(small_plan, name):
    """Independently of the rule: planned again with the parameter moved, the CVT energy is
    bit for bit the same (the same NLP, solved the same way).  A parameter that is used
    (robot.base_mass_kg) moves it, so a rule that called it not used fails here."""
    from cvtplan.ocp.studies.sensitivity import unused_parameters
    mission, res = small_plan
    section, key = name.split(".")
    bump = 0.9 * getattr(getattr(res.params, section), key)
    assert plan(mission, res.params.with_values({name: bump})).battery_energy_J == res.battery_energy_J
    assert plan(mission, res.params.with_values({"robot.base_mass_kg": 120.0})).battery_energy_J \
        != res.battery_energy_J
    assert "cvt.efficiency" not in unused_parameters(res.params.with_values({"cvt.efficiency_model": "constant"}))
    assert "robot.track_width_m" not in unused_parameters(res.params.with_values({"robot.turning": True}))


def test_sensitivity_prints_not_used_instead_of_a_zero(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text(SMALL_CSV)
    rc, out, err = _run(["sensitivity", m, "--json", tmp_path / "s.json", "-q"])
    assert rc == 0, err
    row = next(x for x in out.splitlines() if x.startswith("cvt.efficiency "))
    assert row.split()[1:] == ["0.9", "not", "used", "-"]
    assert "cvt.efficiency not used: cvt.efficiency_model = 'paper'" in out
    import json
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["sensitivities"]["cvt.efficiency"] is None
    assert doc["not_differentiated"]["cvt.efficiency"].startswith("not used")
    assert doc["sensitivities"]["robot.base_mass_kg"] > 0


# ------------------------------------------------------------------------------ routes
ROUTE = """name = "short-route"
[[leg]]
length_m = 40.0
terrain = "asphalt"
max_speed_m_s = 1.5
[[leg]]
length_m = 20.0
terrain = "grass"
max_speed_m_s = 1.0
[[stop]]
after_leg = 0
dwell_s = 5.0
"""


def test_the_pareto_front_starts_at_the_fastest_trip_the_budget_error_names():
    """A budget too short is refused naming each robot's fastest feasible trip; the Pareto
    front's first point is that same trip (it started 0.2 % above it: 557.429 s against
    558.5 s)."""
    import re

    from cvtplan.messages.errors import InputError
    from cvtplan.missions.route import parse_route
    from cvtplan.ocp.routes import route as R
    from cvtplan.parameters.params import paper_preset
    route = parse_route(ROUTE, "r.toml")
    options = R.RouteOptions(max_interval_m=5.0, min_interval_m=1.0)
    with pytest.raises(InputError) as e:
        R.plan_route(route, paper_preset(), options, time_budget_s=10.0)
    m = re.search(r"fastest feasible trip, ([\d.]+) s for the CVT robot, ([\d.]+) s for direct drive", str(e.value))
    assert m, str(e.value)
    front = R.pareto_front(route, paper_preset(), options, 3)
    for robot, quoted in (("cvt", m.group(1)), ("direct", m.group(2))):
        first = front[robot][0]["trip_time_s"]
        assert f"{first:.6g}" == quoted
        assert front[robot][1]["trip_time_s"] > first and front[robot][1]["battery_energy_J"] <= \
            front[robot][0]["battery_energy_J"] * (1 + 1e-6)


def test_plan_of_a_route_with_a_calibrated_file_says_why_there_is_no_interval(tmp_path):
    (tmp_path / "r.toml").write_text(ROUTE)
    cal = tmp_path / "cal"
    cal.mkdir()
    rc, _, err = _run(["params", "--out", cal / "calibrated.toml"])
    assert rc == 0, err
    (cal / "calibration.json").write_text("{}")
    rc, out, err = _run(["plan", tmp_path / "r.toml", "--params", cal / "calibrated.toml", "-q"])
    assert rc == 0, err
    assert out.rstrip().splitlines()[-1].startswith("note: no saving interval from the calibration: ")
    assert "60.0 m, 2 legs, 1 stop (5 s dwell)" in out   # not "1 stops"
    rc, out, err = _run(["plan", tmp_path / "r.toml", "-q"])   # no calibration: no note
    assert rc == 0 and "saving interval" not in out


def test_numbers_never_read_as_a_negative_zero_and_counts_agree_with_their_noun():
    from cvtplan.messages.shown import count, fixed
    assert fixed(-1.8e-7, 4) == "0.0000" and fixed(-1.8e-7, 4, sign=True) == "+0.0000"
    assert fixed(-0.0019, 4) == "-0.0019" and fixed(0.00005001, 4) == "0.0001"
    assert count(1, "stop") == "1 stop" and count(0, "stop") == "0 stops" and count(3, "leg") == "3 legs"


def test_preview_table_prints_no_negative_zero_and_saving_kept_is_at_most_100_within_noise():
    from cvtplan.ocp.studies.preview import SAME_AS_OPTIMUM_REL, PreviewRow, format_table
    opt, direct = 10160.1994, 10500.0

    def row(e):
        return PreviewRow("p", "10 s", 10.0, e, opt, direct, True, 0.1)

    noise = row(opt * (1 - 1.8e-9))              # the solver's stopping point, below the optimum
    assert noise.saving_kept_percent == 100.0
    assert noise.excess_percent < 0               # the JSON keeps the measured difference
    assert " -0.0000 " not in format_table([noise]) and " 0.0000 " in format_table([noise])
    beyond = row(opt * (1 - 10 * SAME_AS_OPTIMUM_REL))   # a real beat is shown, not hidden
    assert beyond.saving_kept_percent > 100.0
    worse = row(opt * 1.001)
    assert worse.saving_kept_percent == pytest.approx(100.0 * (direct - opt * 1.001) / (direct - opt))

"""Parameter validation at the edges: the JSON echo reads back, physical ranges, and a
sizing loop that fails with an InfeasibleError naming what to change (never a TypeError
from complex powers, an OverflowError, or numpy warnings)."""
from __future__ import annotations

import dataclasses
import json
import math

import pytest

from cvtplan.cli.main import main
from cvtplan.messages import ConvergenceError, InfeasibleError, InputError
from cvtplan.models import resolve
from cvtplan.models import sizing as S
from cvtplan.ocp.outputs.output import to_json_text
from cvtplan.parameters import load, paper_preset
from cvtplan.parameters import params as P
from cvtplan.parameters.params import CvtParams, MotorSection, from_dict, table3_preset


def write(tmp_path, text, name="params.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


# ------------------------------------------------------------------ 1. the JSON echo
FINITE_LIMITS = paper_preset().replace(
    motor=MotorSection(max_current_A=40.0, rotor_inertia_kg_m2=1e-5),
    cvt=CvtParams(max_ratio_rate_per_s=0.5))


@pytest.mark.parametrize("params", [paper_preset(), table3_preset(), FINITE_LIMITS],
                         ids=["paper", "paper-table3", "finite-limits"])
def test_json_echo_reads_back_equal(params):
    doc = json.loads(to_json_text({"parameters": params.to_dict()}))
    assert from_dict(doc["parameters"]) == params, "to_json_text -> json.loads -> from_dict round trip"


def test_json_echo_of_the_paper_preset_writes_infinity_as_a_string():
    doc = json.loads(to_json_text({"parameters": paper_preset().to_dict()}))
    assert doc["parameters"]["motor"]["max_current_A"] == "inf", "JSON has no infinity: the echo says 'inf'"


def test_curves_json_parameters_read_back(tmp_path):
    out = tmp_path / "c.json"
    assert main(["curves", "--speeds", "1", "--json", str(out)]) == 0
    assert from_dict(json.loads(out.read_text())["parameters"]) == paper_preset()


def test_plan_json_parameters_read_back(tmp_path):
    mission = tmp_path / "tiny.csv"
    mission.write_text("time_s,speed_m_s\n0,0\n2,1\n4,1\n")
    out = tmp_path / "plan.json"
    assert main(["plan", str(mission), "--json", str(out), "--quiet"]) == 0
    with open(out) as f:
        assert from_dict(json.load(f)["parameters"]) == paper_preset(), "the reviewer's round trip"


@pytest.mark.parametrize("word", ["inf", "INF", "+inf", "Infinity", "infinity", " inf "])
def test_float_key_accepts_infinity_words(word):
    p = from_dict({"motor": {"max_current_A": word}, "cvt": {"max_ratio_rate_per_s": word}})
    assert p.motor.max_current_A == math.inf and p.cvt.max_ratio_rate_per_s == math.inf


def test_minus_inf_is_read_and_then_rejected_by_the_range():
    with pytest.raises(InputError, match=r"motor\.max_current_A = -inf: must be .*inf for no limit"):
        from_dict({"motor": {"max_current_A": "-inf"}})


@pytest.mark.parametrize("section, key, word, pattern", [
    ("battery", "count", "inf", r"battery\.count = 'inf': must be an integer"),
    ("robot", "motor_count", "Infinity", r"robot\.motor_count = 'Infinity': must be an integer"),
    ("motor", "max_current_A", "nan", r"motor\.max_current_A = 'nan': must be a number"),
    ("motor", "max_current_A", "infinite", r"motor\.max_current_A = 'infinite': must be a number"),
    ("motor", "max_current_A", "1e3", r"motor\.max_current_A = '1e3': must be a number"),
    ("robot", "regenerative_braking", "inf", r"robot\.regenerative_braking = 'inf': must be true or false"),
])
def test_infinity_words_only_for_float_keys(section, key, word, pattern):
    with pytest.raises(InputError, match=pattern):
        from_dict({section: {key: word}})


def test_infinity_word_for_a_finite_only_key_names_the_range():
    with pytest.raises(InputError, match=r"robot\.base_mass_kg = inf: must be a finite number > 0 and <= 100000 kg"):
        from_dict({"robot": {"base_mass_kg": "inf"}})


# ------------------------------------------------------------------ 2. physical ranges
@pytest.mark.parametrize("text, message", [
    ("[fixed_gear]\nratio = 1e9\n", "fixed_gear.ratio = 1000000000.0: must be a finite number >= 0.0001 and <= 10000"),
    ("[fixed_gear]\nratio = 1e-9\n", "fixed_gear.ratio = 1e-09: must be a finite number >= 0.0001 and <= 10000"),
    ("[cvt]\nratio_max = 1e9\n", "cvt.ratio_max = 1000000000.0: must be a finite number >= 0.0001"),
    ("[cvt]\nratio_min = 1e-9\n", "cvt.ratio_min = 1e-09: must be a finite number >= 0.0001"),
    ("[robot]\nwheel_radius_m = 1e-300\n", "robot.wheel_radius_m = 1e-300: must be a finite number >= 0.001 and <= 10 m"),
    ("[robot]\nwheel_radius_m = 11\n", "robot.wheel_radius_m = 11.0: must be"),
    ("[robot]\nbase_mass_kg = 1e300\n", "robot.base_mass_kg = 1e+300: must be a finite number > 0 and <= 100000 kg"),
    ("[robot]\ndesign_speed_m_s = 101\n", "robot.design_speed_m_s = 101.0: must be a finite number > 0 and <= 100 m/s"),
    ("[robot]\naccessory_power_W = 1e300\n", "robot.accessory_power_W = 1e+300: must be a finite number >= 0 and <= 1e+06 W"),
    ("[robot]\nmotor_count = 1001\n", "robot.motor_count = 1001: must be an integer >= 1 and <= 1000"),
    ("[motor]\nmax_voltage_V = 1e9\n", "motor.max_voltage_V = 1000000000.0: must be a finite number >= 0.01 and <= 10000 V"),
    ("[motor]\nmax_current_A = 1e300\n", "motor.max_current_A = 1e+300: must be"),
    ("[motor]\nrotor_inertia_kg_m2 = 1e300\n", "motor.rotor_inertia_kg_m2 = 1e+300: must be"),
    ("[motor]\nmotor_constant_Nm_per_A = 1e-300\nno_load_current_A = 1\narmature_resistance_ohm = 1\n"
     "no_load_speed_rad_s = 700\n", "motor.motor_constant_Nm_per_A = 1e-300: must be a finite number >= 0.0001"),
    ("[motor]\nmotor_constant_Nm_per_A = 0.04\nno_load_current_A = 1\narmature_resistance_ohm = 1\n"
     "no_load_speed_rad_s = 1e300\n", "motor.no_load_speed_rad_s = 1e+300: must be"),
    ("[cvt]\nmass_kg = 1e300\n", "cvt.mass_kg = 1e+300: must be"),
    ("[cvt]\nmax_ratio_rate_per_s = 1e300\n", "cvt.max_ratio_rate_per_s = 1e+300: must be"),
    ("[battery]\ncount = 100001\n", "battery.count = 100001: must be an integer >= 1 and <= 100000"),
    ("[battery]\ncapacity_Ah = 1e300\n", "battery.capacity_Ah = 1e+300: must be"),
    ("[battery]\nvoltage_V = 1e-300\n", "battery.voltage_V = 1e-300: must be"),
    ("[battery]\nrating_time_h = 1e-300\n", "battery.rating_time_h = 1e-300: must be"),
    ("[battery]\npeukert_exponent = 1e300\n", "battery.peukert_exponent = 1e+300: must be a finite number >= 1 and <= 2"),
    ("[battery]\nunit_mass_kg = 1e300\n", "battery.unit_mass_kg = 1e+300: must be"),
    ("[sizing]\nmax_iterations = 10000000\n", "sizing.max_iterations = 10000000: must be an integer"),
])
def test_value_outside_its_physical_range_is_named(tmp_path, text, message):
    with pytest.raises(InputError) as info:
        load(write(tmp_path, text))
    msg = str(info.value)
    assert message in msg and "params.toml: " in msg and "\n" not in msg, msg


@pytest.mark.parametrize("key", sorted(P.RANGES))
def test_range_ends_are_accepted(key):
    rng = P.RANGES[key]
    section, _, name = key.partition(".")
    low = rng.low if rng.low_closed else math.nextafter(rng.low, math.inf)
    for value in (low, rng.high):
        cls = P.SECTIONS[section]
        base = {"motor": P.MotorSection(0.039, 1.04, 0.17, 714.0)}.get(section, cls())
        changes = {name: value}
        if key == "robot.low_speed_floor_m_s":
            changes["standstill_speed_m_s"] = 0.0  # must stay below the floor
        if key == "robot.standstill_speed_m_s":
            changes["low_speed_floor_m_s"] = 100.0 if value == rng.high else 0.05
            if value == rng.high:
                continue  # standstill must be below the floor, whose own top is 100 m/s
        if key == "cvt.ratio_min":
            changes["ratio_max"] = 1e4 if value < 1e4 else None
        if key == "cvt.ratio_max":
            changes["ratio_min"] = 1e-4 if value > 1e-4 else None
        if None in changes.values():
            continue
        assert getattr(dataclasses.replace(base, **changes), name) == value, f"{key} = {value!r} accepted"


def test_eq5_is_positive_over_the_whole_gear_ratio_range():
    lo, hi = P.GEAR_RATIO_RANGE.low, P.GEAR_RATIO_RANGE.high
    for ratio in (lo, hi):
        assert 0.93 - 0.06 * abs(math.log(ratio)) > 0.37, "eq. (5) stays well above 0"
    assert math.exp(-0.93 / 0.06) < lo and hi < math.exp(0.93 / 0.06), "inside eq. (5)'s positive range"


# ------------------------------------------------------------------ 2. the sizing loop
@pytest.mark.parametrize("robot, motor, pattern", [
    (dict(design_speed_m_s=1e-6), {}, r"GR_F = 7\.2\d+e\+07 .*must be a finite number >= 0\.0001 and "
                                      r"<= 10000.*raise robot\.design_speed_m_s or lower robot\.wheel_radius_m"),
    (dict(design_speed_m_s=1e-3), {}, r"GR_F = .*raise robot\.design_speed_m_s"),
    (dict(wheel_radius_m=10.0, design_speed_m_s=1e-3), {}, r"GR_F = .*or give \[fixed_gear\] ratio"),
    ({}, dict(max_voltage_V=1e4), r"GR_F = 1064\d\.\d .*lower motor\.max_voltage_V"),
    (dict(base_mass_kg=1e5), {}, r"P_req = 171168 W .*K=-.*above the 3\.104e\+04 W where eq\. \(18\) "
                                 r"turns negative"),
    (dict(base_mass_kg=1e-5), {}, r"omega0=-.*I0 Ra = .* is not below V_max = 28\.8 V: raise motor\.max_voltage_V"),
])
def test_extreme_design_is_an_infeasible_error_naming_the_setting(robot, motor, pattern):
    base = paper_preset()
    params = base.replace(robot=dataclasses.replace(base.robot, **robot),
                          motor=dataclasses.replace(base.motor, **motor))
    with pytest.raises(InfeasibleError, match=pattern) as info:
        resolve(params)
    msg = str(info.value)
    assert "j," not in msg and "j)" not in msg and "\n" not in msg, "no complex numbers, one line"


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(base_mass_kg=1e300), r"sizing: .*(overflow|K=-)"),
    (dict(base_mass_kg=5e-324), r"sizing: "),
    (dict(fixed_gear_ratio=1e9), r"required power P_req = -.* must be finite and > 0"),
    (dict(fixed_gear_ratio=1e-9), r"required power P_req = -.* must be finite and > 0"),
    (dict(wheel_radius_m=1e-300), r"GR_F = .*lower robot\.design_speed_m_s or raise robot\.wheel_radius_m"),
    (dict(max_voltage_V=1e9), r"sizing: "),
    (dict(design_speed_m_s=1e-6), r"GR_F = "),
])
def test_size_drive_never_crashes_on_extreme_arguments(kwargs, pattern):
    args = dict(base_mass_kg=100.0, extra_mass_kg=0.0, wheel_radius_m=0.1, motor_count=2,
                design_speed_m_s=2.5, design_terrain="asphalt", max_voltage_V=28.8,
                power_basis="motor_output", efficiency_point="max_voltage")
    args.update(kwargs)
    with pytest.raises(InfeasibleError, match=pattern):
        S.size_drive(**args)


def test_sized_motor_outside_the_motor_ranges_is_infeasible():
    # P_req just below eq. (18)'s root: K > 0 but tiny, omega0 = V/K far beyond 1e6 rad/s
    p = S.EQ18_ROOT_W * (1 - 1e-9)
    with pytest.raises(InfeasibleError, match=r"give motor_constant_Nm_per_A = .*outside the range a \[motor\] value"):
        S.size_motor(p, 28.8)


@pytest.mark.parametrize("text", [
    "[fixed_gear]\nratio = 1e9\n", "[fixed_gear]\nratio = 1e-9\n", "[robot]\nwheel_radius_m = 1e-300\n",
    "[robot]\nbase_mass_kg = 1e300\n", "[robot]\ndesign_speed_m_s = 1e-6\n", "[motor]\nmax_voltage_V = 1e9\n",
    "[motor]\nmax_voltage_V = 1e4\n", "[robot]\nbase_mass_kg = 1e5\n",
])
@pytest.mark.parametrize("command", ["design", "curves"])
def test_cli_rejects_extreme_parameters_in_one_line(tmp_path, capsys, text, command):
    params = write(tmp_path, text)
    out = tmp_path / "o.json"
    rc, _, err = run([command, "--params", str(params), "--json", str(out)], capsys)
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith(f"cvtplan {command}: error: "), err
    assert "internal error" not in err and "Warning" not in err and "j," not in err, err
    assert not out.exists(), "no output file for rejected input"


@pytest.mark.parametrize("key", sorted(P.RANGES))
@pytest.mark.parametrize("end", ["low", "high"])
def test_every_range_end_gives_a_result_or_a_clear_error(tmp_path, capsys, key, end):
    # with the Table III motor and gear given, nothing but the chain itself can object
    rng = P.RANGES[key]
    value = rng.high if end == "high" else (rng.low if rng.low_closed else math.nextafter(rng.low, 1.0))
    section, _, name = key.partition(".")
    extra = ""
    if key == "robot.standstill_speed_m_s" and end == "high":
        value = 99.0
        extra = "low_speed_floor_m_s = 100.0\n"
    if key == "robot.low_speed_floor_m_s" and end == "low":
        extra = "standstill_speed_m_s = 0.0\n"
    params = write(tmp_path, f"preset = 'paper-table3'\n[{section}]\n{name} = {value!r}\n{extra}")
    rc, _, err = run(["curves", "--params", str(params), "--speeds", "0,0.5,5,50"], capsys)
    assert rc in (0, 2), err
    if rc == 2:
        assert err.count("\n") == 1 and "internal error" not in err, err
    else:
        assert err == "", "no warnings on stderr"


def test_convergence_error_still_has_its_message():
    params = paper_preset().replace(sizing=P.SizingParams(max_iterations=1))
    with pytest.raises(ConvergenceError, match=r"did not settle within 1 iterations \(last change"):
        resolve(params)

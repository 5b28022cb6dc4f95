"""Parameter files (parameters/params.py) against the TOML schema of INTERFACE.md."""
import math
import tomllib

import pytest

from cvtplan.messages import InputError
from cvtplan.parameters import Parameters, load, paper_preset, to_toml
from cvtplan.parameters.params import MotorSection, SizingParams, table3_preset


def write(tmp_path, text, name="params.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_no_file_is_the_paper_preset():
    assert load(None) == paper_preset(), "load(None) gives the paper preset"


def test_empty_file_is_the_paper_preset(tmp_path):
    assert load(write(tmp_path, "")) == paper_preset(), "every key may be left out"


@pytest.mark.parametrize("key, value", [
    ("robot.base_mass_kg", 100.0), ("robot.wheel_radius_m", 0.1), ("robot.motor_count", 2),
    ("robot.design_speed_m_s", 2.5), ("robot.design_terrain", "asphalt"), ("robot.accessory_power_W", 0.0),
    ("motor.max_voltage_V", 28.8), ("motor.max_current_A", math.inf), ("motor.rotor_inertia_kg_m2", 0.0),
    ("cvt.ratio_min", 0.57), ("cvt.ratio_max", 2.0), ("cvt.mass_kg", 3.8), ("cvt.max_ratio_rate_per_s", math.inf),
    ("battery.voltage_V", 28.8), ("battery.capacity_Ah", 7.2), ("battery.rating_time_h", 20.0),
    ("battery.peukert_exponent", 1.1), ("battery.count", 8), ("battery.unit_mass_kg", 1.4),
])
def test_paper_preset_values_of_interface_md(key, value):
    section, _, name = key.partition(".")
    assert getattr(getattr(paper_preset(), section), name) == value, f"preset {key} = {value}"


def test_paper_preset_sizes_the_motor():
    p = paper_preset()
    assert not p.motor.is_given and p.fixed_gear.ratio is None, "the paper preset runs the sizing loop"


def test_a_key_overrides_the_preset(tmp_path):
    p = load(write(tmp_path, "[robot]\nbase_mass_kg = 80\n[battery]\ncount = 4\n"))
    assert p.robot.base_mass_kg == 80.0 and p.battery.count == 4, "values read"
    assert p.robot.wheel_radius_m == 0.1 and p.cvt == paper_preset().cvt, "others from the preset"


def test_malformed_toml(tmp_path):
    path = write(tmp_path, "[robot\nbase_mass_kg = 100\n")
    with pytest.raises(InputError, match=r"params\.toml.*not valid TOML.*line 1"):
        load(path)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"not found"):
        load(tmp_path / "nope.toml")


@pytest.mark.parametrize("text, pattern", [
    ("[robot]\nbase_mas_kg = 90\n", r"robot\.base_mas_kg.*did you mean 'base_mass_kg'"),
    ("[robt]\nbase_mass_kg = 90\n", r"'robt'.*did you mean 'robot'"),
    ("prest = 'paper'\n", r"'prest'.*did you mean 'preset'"),
    ("[battery]\npeukert_exponant = 1.2\n", r"battery\.peukert_exponant.*did you mean 'peukert_exponent'"),
    ("[cvt]\nratio_mx = 2.0\n", r"cvt\.ratio_mx.*did you mean 'ratio_max'"),
])
def test_unknown_key_is_named_with_a_suggestion(tmp_path, text, pattern):
    with pytest.raises(InputError, match=pattern):
        load(write(tmp_path, text))


@pytest.mark.parametrize("text, key", [
    ("[robot]\nbase_mass_kg = -1\n", "robot.base_mass_kg"),
    ("[robot]\nbase_mass_kg = 0\n", "robot.base_mass_kg"),
    ("[robot]\nwheel_radius_m = -0.1\n", "robot.wheel_radius_m"),
    ("[robot]\nmotor_count = 0\n", "robot.motor_count"),
    ("[robot]\nmotor_count = 1.5\n", "robot.motor_count"),
    ("[robot]\naccessory_power_W = -3\n", "robot.accessory_power_W"),
    ("[robot]\ndesign_terrain = 'sand'\n", "robot.design_terrain"),
    ("[robot]\ndesign_speed_m_s = inf\n", "robot.design_speed_m_s"),
    ("[robot]\nbase_mass_kg = nan\n", "robot.base_mass_kg"),
    ("[robot]\nbase_mass_kg = 'heavy'\n", "robot.base_mass_kg"),
    ("[cvt]\nratio_min = 2.0\n", "cvt.ratio_min"),
    ("[cvt]\nratio_min = 2.5\n", "cvt.ratio_min"),
    ("[cvt]\nratio_min = 1.0\nratio_max = 0.9\n", "cvt.ratio_min"),
    ("[cvt]\nmass_kg = -3.8\n", "cvt.mass_kg"),
    ("[battery]\npeukert_exponent = 0.9\n", "battery.peukert_exponent"),
    ("[battery]\ncount = 0\n", "battery.count"),
    ("[battery]\ncapacity_Ah = 0\n", "battery.capacity_Ah"),
    ("[motor]\nmax_voltage_V = -28.8\n", "motor.max_voltage_V"),
    ("[motor]\nmax_current_A = 0\n", "motor.max_current_A"),
    ("[fixed_gear]\nratio = -27\n", "fixed_gear.ratio"),
    ("[sizing]\npower_basis = 'motor_outptu'\n", "sizing.power_basis"),
    ("[sizing]\nmax_iterations = 0\n", "sizing.max_iterations"),
])
def test_out_of_range_value_names_the_key(tmp_path, text, key):
    with pytest.raises(InputError, match=key.replace(".", r"\.")) as info:
        load(write(tmp_path, text))
    assert "\n" not in str(info.value), "one-line message"
    assert "params.toml" in str(info.value), "message names the file"


@pytest.mark.parametrize("given", [
    {"motor_constant_Nm_per_A": 0.039},
    {"motor_constant_Nm_per_A": 0.039, "no_load_current_A": 1.04, "armature_resistance_ohm": 0.17},
    {"no_load_speed_rad_s": 714.0},
])
def test_partial_motor_constants_are_rejected(tmp_path, given):
    text = "[motor]\n" + "".join(f"{k} = {v}\n" for k, v in given.items())
    with pytest.raises(InputError) as info:
        load(write(tmp_path, text))
    msg = str(info.value)
    missing = {"motor_constant_Nm_per_A", "no_load_current_A", "armature_resistance_ohm",
               "no_load_speed_rad_s"} - set(given)
    assert all(k in msg for k in given), "names the constants given"
    assert all(k in msg for k in missing), "names the constants missing"


def test_all_four_motor_constants_are_accepted(tmp_path):
    p = load(write(tmp_path, "[motor]\nmotor_constant_Nm_per_A = 0.039\nno_load_current_A = 1.04\n"
                             "armature_resistance_ohm = 0.17\nno_load_speed_rad_s = 714\n"))
    assert p.motor.is_given and p.motor.as_motor().no_load_speed_rad_s == 714.0, "[motor] overrides sizing"


@pytest.mark.parametrize("params", [
    paper_preset(),
    table3_preset(),
    paper_preset().with_values({"robot.base_mass_kg": 87.5, "battery.count": 3, "motor.max_current_A": 40.0,
                                "robot.design_terrain": "brush", "robot.regenerative_braking": True}),
    paper_preset().replace(sizing=SizingParams(power_basis="track_total", efficiency_point="required_power",
                                               cvt_motor="resized"),
                           motor=MotorSection(0.1 / 3, 1.0 / 7, 0.17, 714.0, 24.0, math.inf, 1e-5)),
], ids=["paper", "paper-table3", "modified", "motor-given"])
def test_round_trip_to_toml_and_back(tmp_path, params):
    text = to_toml(params)
    tomllib.loads(text)  # valid TOML on its own
    assert load(write(tmp_path, text)) == params, "to_toml -> load gives an equal Parameters object"


def test_with_values_rejects_unknown_names():
    with pytest.raises(InputError, match=r"robot\.base_mas_kg.*did you mean 'base_mass_kg'"):
        paper_preset().with_values({"robot.base_mas_kg": 1.0})


def test_parameters_are_frozen():
    p = paper_preset()
    with pytest.raises(AttributeError):
        p.robot.base_mass_kg = 1.0  # frozen dataclass
    assert isinstance(p, Parameters), "a Parameters object"

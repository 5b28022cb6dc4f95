"""Terrains of the user's own ([terrain.NAME] tables), the turning keys of [robot], and the
Husky parameter file (parameters/params.py, parameters/schema.py, examples/husky.toml)."""
import json
import math
import tomllib
from pathlib import Path

import pytest

from cvtplan.cli.main import main
from cvtplan.messages import InputError
from cvtplan.models import resolve
from cvtplan.models import terrain as T
from cvtplan.models.terrain import TERRAINS, Terrain
from cvtplan.ocp.outputs.output import to_json_text
from cvtplan.parameters import load, paper_preset, to_toml
from cvtplan.parameters.params import from_dict

ROOT = Path(__file__).resolve().parents[1]
HUSKY = ROOT / "examples" / "husky.toml"

SNOW = "[terrain.snow]\nk_m_s2 = 1.5\nb_m2_s3 = 0.6\nturning_m2_s2 = 2.0\n"


def write(tmp_path, text, name="params.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# ------------------------------------------------------------------ good files
def test_a_terrain_of_the_users_own(tmp_path):
    p = load(write(tmp_path, SNOW + "[robot]\ndesign_terrain = 'Snow'\n"))
    assert p.terrain("snow") == Terrain("snow", 1.5, 0.6, 2.0)
    assert p.terrain("SNOW ") == p.terrain("snow"), "names are case-insensitive where they are used"
    assert p.robot.design_terrain == "snow" and p.terrains == (Terrain("snow", 1.5, 0.6, 2.0),)
    assert p.terrain("asphalt") is TERRAINS["asphalt"], "Table I still there"
    assert set(p.terrain_names) == set(TERRAINS) | {"snow"}


def test_the_design_terrain_of_the_file_sizes_the_robot(tmp_path):
    p = load(write(tmp_path, SNOW + "[robot]\ndesign_terrain = 'snow'\n"
                             "[motor]\nmotor_constant_Nm_per_A = 0.039\nno_load_current_A = 1.04\n"
                             "armature_resistance_ohm = 0.17\nno_load_speed_rad_s = 714\n"
                             "[fixed_gear]\nratio = 27\n"))
    d = resolve(p)["direct"]
    m = d.sizing.robot_mass_kg
    # P_req = P_move / (n eta_F) at 2.5 m/s on snow: m (1.5 * 2.5 + 0.6) + 0.01268 m 2.5^2.06, over 2 eta_F
    eta_f = 0.93 - 0.06 * math.log(27.0)
    expected = (m * (1.5 * 2.5 + 0.6) + 0.01268 * m * 2.5**2.06) / (2 * eta_f)
    assert d.sizing.required_power_W == pytest.approx(expected, rel=1e-8)


def test_an_integer_value_reads_as_a_float(tmp_path):
    p = load(write(tmp_path, "[terrain.mud]\nk_m_s2 = 2\nb_m2_s3 = 1\n"))
    assert p.terrain("mud") == Terrain("mud", 2.0, 1.0, None)
    assert isinstance(p.terrain("mud").k_m_s2, float)


def test_overriding_a_table_i_terrain(tmp_path):
    p = load(write(tmp_path, "[terrain.asphalt]\nb_m2_s3 = 0.3\nturning_m2_s2 = 1.5\n"))
    assert p.terrain("asphalt") == Terrain("asphalt", 1.18, 0.3, 1.5), "k stays Table I's"
    assert TERRAINS["asphalt"] == Terrain("asphalt", 1.18, 0.15), "Table I itself unchanged"
    # the sizing loop (design terrain asphalt) uses the override: P_req per kg grows with b
    base, over = resolve(paper_preset())["direct"].sizing, resolve(p)["direct"].sizing
    assert over.required_power_W / over.robot_mass_kg > base.required_power_W / base.robot_mass_kg


def test_paper_preset_has_no_terrains_and_no_turning():
    p = paper_preset()
    assert p.terrains == () and p.robot.turning is False and p.robot.track_width_m == 0.5
    assert "terrain" not in p.to_dict(), "the echo of a file without terrains is as it was"
    assert p.terrain("asphalt") is TERRAINS["asphalt"]


# ------------------------------------------------------------------ bad files
@pytest.mark.parametrize("text, message", [
    ("[terrain.snow]\nk_m_s2 = -1\nb_m2_s3 = 0.1\n",
     "terrain.snow.k_m_s2 = -1: must be a finite number >= 0 and <= 100 m/s^2"),
    ("[terrain.snow]\nk_m_s2 = 101\nb_m2_s3 = 0.1\n", "terrain.snow.k_m_s2 = 101: must be"),
    ("[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = nan\n", "terrain.snow.b_m2_s3 = nan: must be a number"),
    ("[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = inf\n", "terrain.snow.b_m2_s3 = inf: must be a finite number"),
    ("[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = 'x'\n", "terrain.snow.b_m2_s3 = 'x': must be a number"),
    ("[terrain.snow]\nk_m_s2 = true\nb_m2_s3 = 0.1\n", "terrain.snow.k_m_s2 = True: must be a number"),
    ("[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = 0.1\nturning_m2_s2 = 200\n",
     "terrain.snow.turning_m2_s2 = 200: must be a finite number >= 0 and <= 100 m^2/s^2"),
    ("[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = 0.1\nturning_m2_s2 = -0.1\n", "terrain.snow.turning_m2_s2 = -0.1"),
    ("[terrain.snow]\nk_ms2 = 1\nb_m2_s3 = 0.1\n", "unknown key terrain.snow.k_ms2 (did you mean 'k_m_s2'"),
    ("[terrain.snow]\nk_m_s2 = 1\n", "terrain.snow.b_m2_s3 is missing: 'snow' is not a Table I terrain"),
    ("[terrain.Snow]\nk_m_s2 = 1\nb_m2_s3 = 0.1\n", "[terrain.Snow]: 'Snow' is not a terrain name"),
    ("[terrain.'wet-snow']\nk_m_s2 = 1\nb_m2_s3 = 0.1\n", "[terrain.wet-snow]: 'wet-snow' is not a terrain name"),
    ("terrain = 3\n", "terrain must be tables [terrain.NAME]"),
    ("[terrain]\nsnow = 1\n", "terrain.snow = 1: must be a table ([terrain.snow])"),
    (SNOW + "[robot]\ndesign_terrain = 'snw'\n",
     "robot.design_terrain = 'snw': must be one of asphalt, grass, tile, dirt, gravel, brush (Table I) or a "
     "[terrain.NAME] of the parameter file (did you mean 'snow'?)"),
    ("[robot]\ndesign_terrain = 'snow'\n", "robot.design_terrain = 'snow': must be one of"),
    ("[robot]\ndesign_terrain = 'sand pit'\n", "robot.design_terrain = 'sand pit': must be one of"),
    ("[robot]\nturning = 'yes'\n", "robot.turning = 'yes': must be true or false"),
    ("[robot]\ntrack_width_m = 0\n", "robot.track_width_m = 0.0: must be a finite number >= 0.01 and <= 20 m"),
    ("[robot]\nturning = true\nmotor_count = 3\n", "robot.motor_count = 3: must be even when robot.turning = true"),
    ("[robot]\nturning = true\n[terrain.snow]\nk_m_s2 = 1\nb_m2_s3 = 0.1\n",
     "terrain.snow.turning_m2_s2 is missing: robot.turning = true needs"),
])
def test_a_bad_terrain_or_turning_key_is_named(tmp_path, text, message):
    with pytest.raises(InputError) as info:
        load(write(tmp_path, text))
    msg = str(info.value)
    assert message in msg
    assert msg.startswith(str(tmp_path / "params.toml") + ": "), "message names the file"
    assert "\n" not in msg, "one line"


# ------------------------------------------------------------------ turning on
def test_turning_on_without_a_coefficient(tmp_path):
    p = load(write(tmp_path, "[robot]\nturning = true\n" + SNOW))
    assert p.terrain("snow").turning_m2_s2 == 2.0
    with pytest.raises(InputError, match=r"mission: terrain\.asphalt\.turning_m2_s2 is not given"):
        p.terrain("asphalt", where="mission")
    assert p.terrain("asphalt", need_turning=False) is TERRAINS["asphalt"], "straight driving needs none"
    assert resolve(p)["direct"].mass_kg > 0, "the sizing loop designs for straight driving"
    with pytest.raises(InputError, match=r"terrain\.grass\.turning_m2_s2"):
        paper_preset().with_values({"robot.turning": True}).terrain("grass")
    assert paper_preset().terrain("grass") is TERRAINS["grass"], "turning off: no coefficient needed"


def test_unknown_terrain_names_the_near_ones():
    with pytest.raises(InputError, match=r"segment 3: unknown terrain 'snw' \(did you mean 'snow'\?\)"):
        load(HUSKY).terrain("snw", where="segment 3")


# ------------------------------------------------------------------ round trips
def params_with_terrains():
    # turning off: a terrain without a coefficient (mud) is then allowed
    return load(HUSKY).with_values({"robot.turning": False, "terrain.grass.b_m2_s3": 0.2,
                                    "terrain.mud.k_m_s2": 2.0, "terrain.mud.b_m2_s3": 0.5})


def test_round_trip_to_toml_and_back(tmp_path):
    p = params_with_terrains()
    text = to_toml(p)
    doc = tomllib.loads(text)
    assert doc["terrain"]["mud"] == {"k_m_s2": 2.0, "b_m2_s3": 0.5}, "no turning coefficient: left out"
    assert load(write(tmp_path, text)) == p


def test_round_trip_through_the_json_echo():
    p = params_with_terrains()
    doc = json.loads(to_json_text({"parameters": p.to_dict()}))
    assert from_dict(doc["parameters"]) == p
    assert doc["parameters"]["terrain"]["snow"] == {"k_m_s2": 1.53, "b_m2_s3": 0.66, "turning_m2_s2": 2.0}


# ------------------------------------------------------------------ with_values
def test_with_values_on_terrain_keys():
    p = paper_preset()
    q = p.with_values({"terrain.asphalt.b_m2_s3": 0.25})
    assert q.terrain("asphalt") == Terrain("asphalt", 1.18, 0.25), "a built-in terrain gets an override"
    assert q.with_values({"terrain.asphalt.k_m_s2": 1.0}).terrain("asphalt") == Terrain("asphalt", 1.0, 0.25)
    r = p.with_values({"terrain.snow.k_m_s2": 1.5, "terrain.snow.b_m2_s3": 0.6, "terrain.snow.turning_m2_s2": 2})
    assert r.terrain("snow") == Terrain("snow", 1.5, 0.6, 2.0)
    assert r.with_values({"terrain.snow.turning_m2_s2": None}).terrain("snow").turning_m2_s2 is None
    assert r.with_values({"terrain.snow.turning_m2_s2": float("nan")}).terrain("snow").turning_m2_s2 is None
    assert [t.name for t in r.with_values({"terrain.brush.k_m_s2": 1.6}).terrains] == ["brush", "snow"]
    assert r.value("terrain.snow.b_m2_s3") == 0.6 and p.value("terrain.gravel.k_m_s2") == 0.81
    assert p.value("robot.track_width_m") == 0.5
    assert "terrain.tile.turning_m2_s2" in p.terrain_keys() and "terrain.snow.k_m_s2" in r.terrain_keys()
    s = r.with_values({"robot.turning": True, "robot.design_terrain": "snow"})
    assert s.robot.turning and s.robot.design_terrain == "snow"


@pytest.mark.parametrize("values, message", [
    ({"terrain.snow.k_m_s2": 1.5}, "terrain.snow.b_m2_s3 is missing"),
    ({"terrain.asphalt.k_ms2": 1.0}, "unknown parameter 'terrain.asphalt.k_ms2' (did you mean 'k_m_s2'"),
    ({"terrain.asphalt": 1.0}, "unknown parameter 'terrain.asphalt'"),
    ({"terrain.asphalt.b_m2_s3": -0.1}, "terrain.asphalt.b_m2_s3 = -0.1: must be a finite number >= 0"),
    ({"terrain.asphalt.b_m2_s3": None}, "terrain.asphalt.b_m2_s3 = None: must be a number"),
    ({"terrain.Asphalt.b_m2_s3": 0.1}, "terrain.Asphalt.b_m2_s3: 'Asphalt' is not a terrain name"),
    ({"robot.design_terrain": "snow"}, "robot.design_terrain = 'snow': must be one of"),
    ({"robot.turning": True, "terrain.mud.k_m_s2": 2.0, "terrain.mud.b_m2_s3": 0.5},
     "terrain.mud.turning_m2_s2 is missing"),
    ({"terran.snow.k_m_s2": 1.0}, "unknown parameter section 'terran' (did you mean 'terrain'?)"),
])
def test_with_values_rejects_bad_terrain_keys(values, message):
    with pytest.raises(InputError) as info:
        paper_preset().with_values(values)
    assert message in str(info.value)


def test_terrain_by_name_passes_a_resolved_terrain_through():
    mud = Terrain("mud", 2.0, 0.5)
    assert T.terrain_by_name(mud) is mud and T.terrain_by_name("Brush") is TERRAINS["brush"]


# ------------------------------------------------------------------ the Husky
def test_husky_toml_loads():
    p = load(HUSKY)
    r = p.robot
    assert (r.wheel_radius_m, r.motor_count, r.design_speed_m_s, r.track_width_m, r.turning) == \
        (0.1651, 2, 1.0, 0.555, True)
    assert p.motor.is_given and p.fixed_gear.ratio == 79.0 and p.motor.max_voltage_V == 24.0
    assert (p.battery.voltage_V, p.battery.capacity_Ah, p.battery.count) == (24.0, 20.0, 1)
    names = ("asphalt", "flooring", "ice", "sandy_loam", "snow", "mixed")
    assert {t.name for t in p.terrains} == set(names)
    assert all(p.terrain(n).turning_m2_s2 > 0 for n in names), "turning on: every terrain has its coefficient"
    # the 50 kg of the specification: base plus the motors' and gearboxes' masses of the model
    assert resolve(p)["direct"].mass_kg == pytest.approx(50.0, abs=0.1)
    # 1 m/s through 79:1 on 0.3302 m wheels is 478.5 rad/s, within the motor's 545 rad/s at 24 V
    assert p.motor.no_load_speed_rad_s > 1.0 * 79 / 0.1651


def test_cvtplan_params_reads_the_husky(tmp_path, capsys):
    assert main(["params", "--params", str(HUSKY), "-q"]) == 0
    out = capsys.readouterr().out
    assert "[terrain.sandy_loam]" in out and "turning = true" in out
    assert load(write(tmp_path, out)) == load(HUSKY)

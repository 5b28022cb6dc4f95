"""Messages that compare two numbers keep the point of the comparison: the two numbers are
shown with the digits that tell them apart (cvtplan.messages.shown), so "a > b" never reads
"28.8 V > 28.8 V".  Expected texts are written out by hand; elsewhere the numbers shown
are read back and compared as numbers."""
from __future__ import annotations

import numpy as np
import pytest

from cvtplan.messages.errors import InfeasibleError, InputError
from cvtplan.messages.shown import compared, distinct


# ------------------------------------------------------------------------ the helper
@pytest.mark.parametrize("a, b, expected", [
    (28.80004, 28.8, ("28.80004", "28.8")),        # a voltage a hair over its limit
    (3.392, 3.39195, ("3.392", "3.39195")),         # a speed asked and the best reachable
    (12.000001, 12.0, ("12.000001", "12")),
    (1.23456, 9.87654, ("1.235", "9.877")),         # already different at 4 digits: 4 digits
    (2.0, 2.0, ("2", "2")),                         # equal numbers read equal
    (0.08769855, 0.08769845, ("0.087699", "0.087698")),
    (1e6 + 0.5, 1e6, ("1000000.5", "1000000")),
])
def test_distinct_adds_digits_only_until_the_numbers_differ(a, b, expected):
    assert distinct(a, b) == expected


def test_distinct_starts_from_the_digits_asked():
    assert distinct(28.8, 30.0, 6) == ("28.8", "30")
    assert distinct(1.0000001, 1.0, 6) == ("1.0000001", "1")


def test_distinct_keeps_the_order_of_any_two_floats():
    rng = np.random.default_rng(7)
    base = 10.0 ** rng.uniform(-6, 6, 2000)
    rel = 10.0 ** rng.uniform(-15, 0, 2000)
    for a, b in zip(base * (1 + rel), base, strict=True):
        if a == b:
            continue
        sa, sb = distinct(a, b)
        assert float(sa) > float(sb), (a, b, sa, sb)


def test_compared_writes_names_units_and_operator():
    assert compared(28.80004, ">", 28.8, "V", left="motor voltage ", right="max_voltage_V ") == \
        "motor voltage 28.80004 V > max_voltage_V 28.8 V"
    assert compared(1.0000001, ">", 1.0, left="min = ", right="max = ") == "min = 1.0000001 > max = 1"


# ------------------------------------------------------------- messages that use it
def test_a_horizon_just_short_of_the_step_reads_shorter():
    from cvtplan.ocp.controllers.mpc import check_horizon
    with pytest.raises(InputError) as e:
        check_horizon(1.0000001, 1.0000002, 0.1)
    msg = str(e.value)
    h = float(msg.split("--horizon-s ")[1].split(":")[0])
    s = float(msg.split("--step-s ")[1].split(" s)")[0])
    assert h < s, msg


def test_a_step_just_longer_than_the_mission_reads_longer():
    from cvtplan.missions import Mission
    from cvtplan.ocp.controllers.mpc import controller_mission
    m = Mission("m", np.array([0.0, 10.0]), np.array([1.0, 1.0]), ["asphalt"] * 2)
    with pytest.raises(InputError) as e:
        controller_mission(m, 10.0000001)
    msg = str(e.value)
    dt = float(msg.split("--dt ")[1].split(":")[0])
    duration = float(msg.split("the mission (")[1].split(" s)")[0])
    assert dt > duration == 10.0, msg


def test_a_log_just_shorter_than_the_sample_period_reads_shorter(tmp_path):
    from cvtplan.missions import import_log
    p = tmp_path / "log.csv"
    p.write_text("time,v\n0,1\n0.9999999,1\n")
    with pytest.raises(InputError) as e:
        import_log(p, "time", ["v"], terrain="asphalt", sample_period_s=1.0)
    msg = str(e.value)
    lasts = float(msg.split("the log lasts ")[1].split(" s")[0])
    period = float(msg.split("sample period ")[1].split(" s")[0])
    assert lasts < period == 1.0, msg


def test_a_table_ratio_a_hair_below_the_previous_reads_below(tmp_path):
    from cvtplan.parameters.tables import read_efficiency_table
    p = tmp_path / "eta.csv"
    p.write_text("ratio,efficiency\n0.5,0.9\n1.0000002,0.9\n1.0000001,0.9\n2.5,0.9\n")
    with pytest.raises(InputError) as e:
        read_efficiency_table(p, 0.57, 2.0, 0.01)
    msg = str(e.value)
    assert "eta.csv:4:1: ratio 1.0000001: must be above the previous row's 1.0000002" in msg, msg


def test_a_table_torque_a_hair_below_the_previous_reads_below(tmp_path):
    from cvtplan.parameters.tables import read_efficiency_table
    p = tmp_path / "eta.csv"
    p.write_text("ratio,input_torque_Nm,efficiency\n0.5,1.0000002,0.9\n0.5,1.0000001,0.9\n")
    with pytest.raises(InputError) as e:
        read_efficiency_table(p, 0.57, 2.0, 0.01)
    assert "input_torque_Nm 1.0000001: must be above the previous row's 1.0000002" in str(e.value)


def test_shares_a_hair_over_one_read_over_one():
    from cvtplan.models import resolve
    from cvtplan.models.terrain import TERRAINS
    from cvtplan.ocp.studies.effective import effective_efficiency
    from cvtplan.parameters import paper_preset
    cfg = resolve(paper_preset())["cvt"]
    with pytest.raises(InputError) as e:
        effective_efficiency(cfg, TERRAINS["asphalt"], [0.0, 1.0, 2.0], [0.5, 0.5 + 3e-9], 0.0)
    total = float(str(e.value).split("add up to ")[1].split(":")[0])
    assert total > 1.0, str(e.value)


def test_i0_ra_a_hair_over_the_voltage_limit_reads_over_it():
    from cvtplan.models import sizing as S
    p_req = 100.0
    i0ra = S.no_load_current_A(p_req) * S.armature_resistance_ohm(p_req)
    with pytest.raises(InfeasibleError) as e:
        S.size_motor(p_req, i0ra * (1 - 1e-9))
    msg = str(e.value)
    shown = float(msg.split("I0 Ra = ")[1].split(" V")[0])
    vmax = float(msg.split("V_max = ")[1].split(" V")[0])
    assert shown > vmax, msg

"""A terrain's own slip scale (``terrain.NAME.slip_scale``, issue 26: where a wheel's lateral
force saturates is set by the ground, Wong & Chiang's shear modulus K): the parameter file, the
turning law, the planner's turning equivalent and the calibration.  Expected values by hand from
M_r / (m c_t) = tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))), never from the code's output."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CHECKOUT
from test_calibrate_model import SLIP, log, slip_params

from cvtplan.messages.errors import InputError
from cvtplan.models import design as D
from cvtplan.models import terrain as T
from cvtplan.ocp.formulation.problem import MissionData, motion_at
from cvtplan.ocp.studies import calibrate as C
from cvtplan.parameters import params as P

HUSKY = CHECKOUT / "examples" / "husky.toml"


def husky(**values) -> P.Parameters:
    return P.load(HUSKY).with_values(values) if values else P.load(HUSKY)


def test_a_terrain_slip_scale_is_read_written_and_checked(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[robot]\nturning = true\nturning_law = "slip"\n'
                 "[terrain.snow]\nk_m_s2 = 1.5\nb_m2_s3 = 0.3\nturning_m2_s2 = 1.2\nslip_scale = 0.8\n")
    p = P.load(f)
    assert p.terrain("snow").slip_scale == 0.8
    assert p.value("terrain.snow.slip_scale") == 0.8
    assert P.from_dict(p.to_dict()).terrain("snow").slip_scale == 0.8
    # not given: None, left out of the file's table, the robot's scale then applies
    q = p.with_values({"terrain.snow.slip_scale": None})
    assert q.terrain("snow").slip_scale is None
    assert "slip_scale" not in q.to_dict()["terrain"]["snow"]
    assert p.terrain("asphalt", need_turning=False).slip_scale is None


@pytest.mark.parametrize("value, allowed", [("0.0", ">= 0.0001"), ("11.0", "<= 10"), ('"soft"', "a number")])
def test_a_bad_terrain_slip_scale_names_the_file_and_the_key(tmp_path, value, allowed):
    f = tmp_path / "p.toml"
    f.write_text(f"[terrain.snow]\nk_m_s2 = 1.5\nb_m2_s3 = 0.3\nslip_scale = {value}\n")
    with pytest.raises(InputError) as e:
        P.load(f)
    msg = str(e.value)
    assert "p.toml" in msg and "terrain.snow.slip_scale" in msg
    assert allowed.split()[-1] in msg, msg


def test_an_unknown_terrain_key_suggests_slip_scale(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[terrain.snow]\nk_m_s2 = 1.5\nb_m2_s3 = 0.3\nslip_scal = 0.5\n")
    with pytest.raises(InputError, match="slip_scale"):
        P.load(f)


def test_the_turning_law_takes_the_terrain_scale_else_the_robots():
    robot = husky().robot                       # s_0 = 0.4, L = 0.512 m, v_f = 0.05 m/s
    own = T.Terrain("snow", 1.5, 0.3, 1.2, slip_scale=0.1)
    plain = T.Terrain("ice", 1.0, 0.2, 0.4)
    assert T.turning_law(robot, own).slip_scale == 0.1
    assert T.turning_law(robot, plain).slip_scale == 0.4
    assert T.turning_law(robot).slip_scale == 0.4
    # omega = 0.1 rad/s at V = 0.3 m/s: tanh(0.1 * 0.512 / (2 s_0 sqrt(0.09 + 0.0025)))
    u = math.sqrt(0.3 ** 2 + 0.05 ** 2)
    for ter, s0 in ((own, 0.1), (plain, 0.4)):
        assert T.turning_law(robot, ter).fraction(0.1, 0.3) == pytest.approx(math.tanh(0.0512 / (2 * s0 * u)), rel=1e-12)
    assert list(T.slip_scales(robot, [own, plain, "asphalt"])) == [0.1, 0.4, 0.4]


def test_the_planner_charges_each_interval_its_terrains_scale():
    """A gentle curve (0.05 rad/s at 0.5 m/s) over asphalt, then flooring: the equivalent force
    gains m c_t omega f / u with f = tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))), s_0 = 0.1 on the
    asphalt (its own) and 0.4 on the flooring (the robot's)."""
    params = husky(**{"terrain.asphalt.slip_scale": 0.1})
    cfg = D.resolve(params)["direct"]
    t = np.array([0.0, 10.0, 20.0])
    ters = ("asphalt", "asphalt", "flooring")
    md = MissionData("curve", t, np.full(3, 0.5), ters, np.zeros(3), np.full(3, 0.05)).resolved(params)
    flat = MissionData("line", t, np.full(3, 0.5), ters, np.zeros(3), None).resolved(params)
    tau = np.array([[0.5]])
    extra = (motion_at(cfg, md, tau).traction_force_N - motion_at(cfg, flat, tau).traction_force_N).ravel()
    m, L, uu = cfg.mass_kg, 0.512, math.hypot(0.5, 0.05)
    c_t = params.terrain("asphalt").turning_m2_s2
    f = math.tanh(0.05 * L / (2 * 0.1 * uu))
    assert extra == pytest.approx(m * c_t * 0.05 * f / 0.5, rel=1e-9)   # both intervals start on asphalt
    # the interval from asphalt to flooring takes its start's terrain (asphalt): check a
    # flooring-only mission for the robot's scale
    fl = MissionData("fl", t, np.full(3, 0.5), ("flooring",) * 3, np.zeros(3), np.full(3, 0.05)).resolved(params)
    fl0 = MissionData("fl0", t, np.full(3, 0.5), ("flooring",) * 3, np.zeros(3), None).resolved(params)
    e = float((motion_at(cfg, fl, tau).traction_force_N - motion_at(cfg, fl0, tau).traction_force_N).ravel()[0])
    c_t = params.terrain("flooring").turning_m2_s2
    assert e == pytest.approx(m * c_t * 0.05 * math.tanh(0.05 * L / (2 * 0.4 * uu)) / 0.5, rel=1e-9)


def test_a_terrain_scale_equal_to_the_robots_changes_nothing():
    t = np.array([0.0, 10.0, 20.0])
    tau = np.array([[0.25], [0.75]])
    out = []
    for params in (husky(**{"terrain.asphalt.slip_scale": None}), husky(**{"terrain.asphalt.slip_scale": 0.4})):
        cfg = D.resolve(params)["direct"]
        md = MissionData("c", t, np.array([0.3, 0.5, 0.2]), ("asphalt",) * 3, np.zeros(3),
                         np.array([0.0, 0.2, -0.1])).resolved(params)
        out.append(motion_at(cfg, md, tau).traction_force_N)
    assert np.array_equal(out[0], out[1])


def test_per_terrain_slip_scales_are_recovered_from_logs_generated_with_them():
    """Logs generated by the model with s_0 = 0.1 on gravel and 0.5 on dirt (the robot's 0.2
    on neither): fitting both terrains' scales with their turning coefficients finds them."""
    truth = slip_params(**{"terrain.gravel.slip_scale": 0.1, "terrain.dirt.slip_scale": 0.5})
    logs = [C.log_from_mission(log(f"{t}{j}", t, 3 + 10 * j + i, truth))
            for i, t in enumerate(("gravel", "dirt")) for j in range(2)]
    keys = ["terrain.gravel.slip_scale", "terrain.dirt.slip_scale", "terrain.gravel.turning_m2_s2",
            "terrain.dirt.turning_m2_s2"]
    start = slip_params(**{"terrain.gravel.turning_m2_s2": 2.0, "terrain.dirt.turning_m2_s2": 1.5})
    x0, _ = C.start_values(start, keys)
    assert list(x0[:2]) == [0.2, 0.2]          # not given: they start at the robot's
    f = C.fit(start, keys, logs)
    want = np.array([0.1, 0.5, SLIP["terrain.gravel.turning_m2_s2"], SLIP["terrain.dirt.turning_m2_s2"]])
    assert np.all(np.abs(f.values - want) <= 0.1 * want), dict(zip(keys, f.values.round(3), strict=True))
    # the slip scale sits inside tanh: its column is differenced, never the linear (analytic) one
    prob = C.FitProblem(start, keys, logs)
    assert [prob.analytic(j) is None for j in range(4)] == [True, True, False, False]


def test_fit_terrain_keeps_the_contract_keys():
    """`--fit terrain` is k, b and the turning coefficient (the outside contract); a terrain's
    slip scale is fitted only when named."""
    params = slip_params()
    logs = [C.log_from_mission(log("g", "gravel", 1, params))]
    assert C.fit_keys("terrain", params, logs) == [f"terrain.gravel.{k}" for k in ("k_m_s2", "b_m2_s3", "turning_m2_s2")]
    assert C.fit_keys("terrain,terrain.gravel.slip_scale", params, logs)[-1] == "terrain.gravel.slip_scale"
    with pytest.raises(InputError, match="slip_scale"):
        C.fit_keys("terrain.gravel.slip_scal", params, logs)

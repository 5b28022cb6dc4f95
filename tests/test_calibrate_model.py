"""The calibration's model and fit (issue 26): the slip law of turning through calibrate, the
analytic Jacobian of the terrain keys, a slip scale recovered from logs generated with it, and
the held-out figures of calibrate and validate."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import CHECKOUT, OUTSIDE_CWD

from cvtplan.missions import Mission, save_csv
from cvtplan.ocp.studies import calibrate as C
from cvtplan.parameters import params as P

SCRIPT = Path(sys.executable).with_name("cvtplan")
HUSKY = CHECKOUT / "examples" / "husky.toml"
W = 0.555
SLIP = {"robot.turning_slip_scale": 0.2, "terrain.gravel.k_m_s2": 0.9, "terrain.gravel.b_m2_s3": 0.25,
        "terrain.gravel.turning_m2_s2": 1.2, "terrain.dirt.k_m_s2": 1.4, "terrain.dirt.b_m2_s3": 0.1,
        "terrain.dirt.turning_m2_s2": 0.7}


def slip_params(**values) -> P.Parameters:
    base = P.load(HUSKY)
    base = P.from_dict({**base.to_dict(), "robot": {**base.to_dict()["robot"], "turning_law": "slip"}})
    return base.with_values({**SLIP, **values})


def drive(seed: int, n: int = 600, dt: float = 0.15):
    """Side speeds: speeds of 0.1-0.8 m/s, gentle curves and turns on the spot, each held 6 s,
    through a first-order lag; then quantised to 0.016 m/s as BorealTC's encoders are (so a
    straight stretch has the encoder's small yaw-rate noise, which the slip law must not
    charge a full turning moment for)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    k = n // 40 + 1
    V = np.repeat(rng.uniform(0.1, 0.8, k), 40)[:n]
    om = np.repeat(rng.choice([0.0, 0.0, 0.1, -0.2, 0.5], k), 40)[:n]
    spin = np.repeat(rng.random(k) < 0.2, 40)[:n]
    V, om = np.where(spin, 0.0, V), np.where(spin, 0.6, om)
    for x in (V, om):
        for i in range(1, n):
            x[i] = x[i - 1] + 0.2 * (x[i] - x[i - 1])
    q = 0.016
    return t, np.round((V - om * W / 2) / q) * q, np.round((V + om * W / 2) / q) * q


def log(name: str, terrain: str, seed: int, params: P.Parameters, noise_A: float = 0.5) -> Mission:
    t, vl, vr = drive(seed)
    n = t.size
    ch = {"speed_left_m_s": vl, "speed_right_m_s": vr}
    kin = Mission(name, t, np.abs(0.5 * (vl + vr)), [terrain] * n, channels=ch)
    il, ir = C.side_currents_A(params, C.log_from_mission(kin, measured=False))
    rng = np.random.default_rng(500 + seed)
    ch = {**ch, "current_left_A": np.abs(il + noise_A * rng.standard_normal(n)),
          "current_right_A": np.abs(ir + noise_A * rng.standard_normal(n))}
    return Mission(name, t, np.abs(0.5 * (vl + vr)), [terrain] * n, channels=ch)


def logs_of(params: P.Parameters, seed: int = 0) -> list[C.Log]:
    return [C.log_from_mission(log(f"{t}{j}", t, seed + 10 * j + i, params))
            for i, t in enumerate(("gravel", "dirt")) for j in range(2)]


def test_the_slip_law_goes_through_the_calibration():
    """Straight at 0.5 m/s with one encoder step of side difference (omega = 0.016 / 0.555): the
    Coulomb law charges the whole turning couple m c_t / W to the sides, the slip law
    tanh(omega L / (2 s_0 V)) of it; by hand from the couple and the two predicted currents."""
    slip = slip_params()
    d = P.load(HUSKY).to_dict()
    coulomb = P.from_dict({**d, "robot": {**d["robot"], "turning_law": "coulomb"}}).with_values(
        {k: v for k, v in SLIP.items() if k.startswith("terrain.")})
    n = 20
    t = np.arange(n) * 0.15
    vl, vr = np.full(n, 0.5 - 0.008), np.full(n, 0.5 + 0.008)
    g = C.log_from_mission(Mission("s", t, np.full(n, 0.5), ["gravel"] * n,
                                   channels={"speed_left_m_s": vl, "speed_right_m_s": vr}), measured=False)
    il_s, ir_s = C.side_currents_A(slip, g)
    il_c, ir_c = C.side_currents_A(coulomb, g)
    il_0, ir_0 = C.side_currents_A(coulomb.with_values({"terrain.gravel.turning_m2_s2": 0.0}), g)
    # the couple's effect on the outer (right) side, which drives forwards under each law (its
    # current linear in its force): the current without a couple taken off.  (The inner side
    # brakes under Coulomb's whole couple, 50 kg x 1.2 / 0.555 = 108 N against its 35 N, and
    # draws nothing: the clipping is not linear.)
    omega = 0.016 / W
    L = P.load(HUSKY).robot.wheelbase_m
    frac = np.tanh(omega * L / (2 * 0.2 * np.hypot(0.5, 0.05)))
    assert 0.05 < frac < 0.1
    assert np.all(il_c == 0) and np.all(il_s > 0)
    ratio = (ir_s - ir_0) / (ir_c - ir_0)
    assert np.allclose(ratio[3:-3], frac, rtol=0.02), (ratio, frac)


def test_the_analytic_jacobian_is_the_forward_difference_one():
    truth = slip_params()
    # an asphalt log too: the design terrain, whose k and b move the robot's mass through the sizing
    # loop (differenced), while its turning coefficient does not (analytic)
    logs = logs_of(truth) + [C.log_from_mission(log("asphalt0", "asphalt", 7, truth))]
    keys = ([k for k in SLIP if k.startswith("terrain.")] + ["robot.turning_slip_scale"]
            + [f"terrain.asphalt.{k}" for k in ("k_m_s2", "b_m2_s3", "turning_m2_s2")])
    x = np.array([truth.value(k) for k in keys]) * 1.1
    prob = C.FitProblem(truth, keys, logs)
    J = prob.jacobian(x)
    assert [prob.analytic(j) is not None for j in range(len(keys))] == [True] * 6 + [False] * 3 + [True]
    # every column by forward differences of the residuals, here
    r0 = prob.residuals(x)
    for j, key in enumerate(keys):
        h = 1e-6 * abs(x[j])
        xp = x.copy()
        xp[j] += h
        fd = (prob.residuals(xp) - r0) / h
        scale = np.linalg.norm(fd)
        assert scale > 0, key
        assert np.linalg.norm(J[:, j] - fd) <= 1e-4 * scale, key


def test_a_slip_scale_is_recovered_from_logs_generated_with_it():
    truth = slip_params()
    start = slip_params(**{"robot.turning_slip_scale": 0.08, "terrain.gravel.turning_m2_s2": 2.0,
                           "terrain.dirt.turning_m2_s2": 1.5, "terrain.gravel.k_m_s2": 1.2})
    keys = list(SLIP)
    f = C.fit(start, keys, logs_of(truth, seed=3))
    x = np.array([SLIP[k] for k in keys])
    assert np.all(np.abs(f.values - x) <= 0.1 * x + 0.02), dict(zip(keys, f.values.round(3), strict=True))
    assert f.unidentifiable == ()


def run(args, timeout=600):
    r = subprocess.run([str(SCRIPT), *map(str, args)], cwd=OUTSIDE_CWD, capture_output=True, text=True,
                       timeout=timeout, env={**os.environ, "MPLBACKEND": "Agg"})
    return r.returncode, r.stdout, r.stderr


def test_calibrate_and_validate_write_the_heldout_figures(tmp_path):
    truth = slip_params()
    paths = []
    for j, terrain in enumerate(("gravel", "gravel", "gravel")):
        p = tmp_path / f"{terrain}{j}.csv"
        m = log(f"{terrain}{j}", terrain, 40 + j, truth)
        save_csv(Mission(m.name, m.time_s[:200], m.speed_m_s[:200], m.terrain[:200],
                         channels={k: v[:200] for k, v in m.channels.items()}), p)
        paths.append(p)
    params = tmp_path / "slip.toml"
    params.write_text(HUSKY.read_text().replace("track_width_m = 0.555", "track_width_m = 0.555\nturning_law = \"slip\"", 1)
                      if "turning_law" not in HUSKY.read_text() else HUSKY.read_text())
    code, out, err = run(["calibrate", *paths, "--params", params, "--fit", "terrain", "--out", tmp_path / "cal", "-q"])
    assert code == 0, err
    for png in ("heldout.png", "residuals.png"):
        assert (tmp_path / "cal" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (tmp_path / "cal" / png).stat().st_size > 5000
    code, out, err = run(["validate", *paths[:2], "--params", tmp_path / "cal" / "calibrated.toml", "--out",
                          tmp_path / "val"])
    assert code in (0, 3), err
    assert sorted(p.name for p in (tmp_path / "val").iterdir()) == ["heldout.png", "residuals.png"]


def test_the_planner_takes_the_robots_turning_law():
    """plan, check, sweep and optimize see a turn through ocp.formulation.problem.motion_at: a gentle curve at
    0.5 m/s and 0.05 rad/s on flooring (which takes the robot's slip scale) adds m c_t omega f / u to the equivalent force, f =
    tanh(omega L / (2 s_0 sqrt(V^2 + v_f^2))) under the slip law (0.0636 for the Husky's L = 0.512 m,
    s_0 = 0.4, v_f = 0.05 m/s) and 1 under Coulomb's."""
    import math

    from cvtplan.models import design as D
    from cvtplan.ocp.formulation.problem import MissionData, motion_at

    slip = P.load(HUSKY)
    assert slip.robot.turning_law == "slip"
    d = slip.to_dict()
    coulomb = P.from_dict({**d, "robot": {**d["robot"], "turning_law": "coulomb"}})
    t = np.array([0.0, 10.0, 20.0])
    out = {}
    for name, params in (("slip", slip), ("coulomb", coulomb)):
        cfg = D.resolve(params)["direct"]
        md = MissionData("curve", t, np.full(3, 0.5), ("flooring",) * 3, np.zeros(3), np.full(3, 0.05)).resolved(params)
        flat = MissionData("line", t, np.full(3, 0.5), ("flooring",) * 3, np.zeros(3), None).resolved(params)
        tau = np.array([[0.5]])
        extra = motion_at(cfg, md, tau).traction_force_N - motion_at(cfg, flat, tau).traction_force_N
        out[name] = (float(extra.ravel()[0]), cfg.mass_kg, params.terrain("flooring").turning_m2_s2)
    f = math.tanh(0.05 * 0.512 / (2 * 0.4 * math.hypot(0.5, 0.05)))
    assert f == pytest.approx(0.0636, abs=1e-4)
    extra, m, c_t = out["slip"]
    assert extra == pytest.approx(m * c_t * 0.05 * f / 0.5, rel=1e-9)
    extra, m, c_t = out["coulomb"]
    assert extra == pytest.approx(m * c_t * 0.05 / 0.5, rel=1e-9)

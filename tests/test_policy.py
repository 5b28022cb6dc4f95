"""The ratio policy table: values against a brute-force optimum, interpolation, slew, files, CLI."""
import argparse
import dataclasses
import json
import math
import re

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from cvtplan.cli.main import build_parser, main
from cvtplan.messages.errors import InputError
from cvtplan.missions import load_mission
from cvtplan.models import powertrain as PT
from cvtplan.models.design import resolve
from cvtplan.models.terrain import terrain_by_name
from cvtplan.ocp.controllers.policy import MAX_POINTS, MAX_POINTS_PER_AXIS, MIN_POINTS_PER_AXIS, Policy, parameter_hash
from cvtplan.ocp.controllers.policy_eval import interpolation_check
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters import paper_preset

PARAMS = paper_preset()


def with_cvt(params, **kw):
    return params.replace(cvt=dataclasses.replace(params.cvt, **kw))


@pytest.fixture(scope="module")
def policy():
    return Policy.build(PARAMS)


@pytest.fixture(scope="module")
def cfg():
    return resolve(PARAMS)["cvt"]


# ---- the table at its nodes -----------------------------------------------------------------

def _power(cfg, v, f, ratio):
    """Battery power and feasibility straight from the chain of models.powertrain."""
    op = PT.operating_point_from_force(cfg, v, f, ratio, 0.0)
    ok = op["motor_voltage_V"] <= cfg.motor.max_voltage_V
    if math.isfinite(cfg.motor.max_current_A):
        ok = ok & (op["motor_current_A"] <= cfg.motor.max_current_A)
    return np.asarray(op["battery_power_W"], float), np.asarray(ok, bool)


def brute_force_min_power(cfg, v, f):
    """min over GR of P_bat, within the limits: a dense log grid (20,001 ratios and GR = 1),
    then scipy's bounded Brent on the bracket of the best grid ratio, on each side of GR = 1."""
    rmin, rmax = cfg.ratio_bounds
    x = np.linspace(math.log(rmin), math.log(rmax), 20001)
    p, ok = _power(cfg, v, f, np.exp(x))
    p = np.where(ok, p, np.inf)
    best = float(np.min(p))
    p1, ok1 = _power(cfg, v, f, 1.0)
    if ok1:
        best = min(best, float(p1))
    k = int(np.argmin(p))
    if np.isfinite(p[k]):
        for lo, hi in ((x[max(k - 1, 0)], min(x[min(k + 1, x.size - 1)], 0.0)),
                       (max(x[max(k - 1, 0)], 0.0), x[min(k + 1, x.size - 1)])):
            if hi <= lo:
                continue

            def obj(s):
                pp, oo = _power(cfg, v, f, math.exp(s))
                return float(pp) if oo else 1e30
            r = minimize_scalar(obj, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
            best = min(best, float(r.fun))
    return best, bool(np.isfinite(best) and best < 1e29)


def test_table_equals_the_quasi_static_optimum_at_every_moving_node(policy, cfg):
    vv, ff = np.meshgrid(policy.speeds_m_s, policy.forces_N, indexing="ij")
    r, ok = QS.optimal_ratio_for_force(cfg, vv.ravel(), ff.ravel(), 0.0)
    r, ok = r.reshape(vv.shape), ok.reshape(vv.shape)
    moving = policy.speeds_m_s >= cfg.robot.standstill_speed_m_s
    assert np.array_equal(policy.ratio[moving], r[moving])       # exactly
    assert np.array_equal(policy.drivable, ok)
    first = int(np.argmax(moving))
    assert np.array_equal(policy.ratio[~moving], np.broadcast_to(policy.ratio[first], policy.ratio[~moving].shape))


def test_standstill_nodes_are_optimal_too(policy, cfg):
    """At standstill every ratio draws only the accessory load: the held ratio is optimal."""
    v = policy.speeds_m_s[policy.speeds_m_s < cfg.robot.standstill_speed_m_s]
    assert v.size >= 1
    p, _ = _power(cfg, v[0], policy.forces_N, policy.ratio[0])
    assert np.all(p == cfg.robot.accessory_power_W)


CURRENT_LIMITED = PARAMS.replace(motor=dataclasses.replace(PARAMS.motor, max_current_A=20.0))


@pytest.mark.parametrize("seed, limited", [(0, False), (1, False), (2, False), (3, True)],
                         ids=["preset-0", "preset-1", "preset-2", "current-20A"])
def test_table_power_equals_a_brute_force_minimum(policy, cfg, seed, limited):
    """At 60 random drivable nodes (and every node on the GR = 1 plateau among them) the table's
    battery power equals a brute-force + scipy minimum over the ratio (also with a 20 A
    current limit, which binds at low speed and high force)."""
    if limited:
        policy = Policy.build(CURRENT_LIMITED)
        cfg = resolve(CURRENT_LIMITED)["cvt"]
        assert policy.forces_N[-1] < Policy.build(PARAMS).forces_N[-1]   # the limit shrinks the grid
    rng = np.random.default_rng(seed)
    idx = np.argwhere(policy.drivable)
    for i, j in idx[rng.choice(len(idx), 60, replace=False)]:
        v, f = policy.speeds_m_s[i], policy.forces_N[j]
        p_ref, ok_ref = brute_force_min_power(cfg, v, f)
        p_tab, ok_tab = _power(cfg, v, f, policy.ratio[i, j])
        assert ok_ref and bool(ok_tab), (v, f)
        assert float(p_tab) <= p_ref * (1 + 1e-9) + 1e-9, (v, f, float(p_tab), p_ref)
        # the other way only to the brute force's reach where a limit binds (Brent stops near it)
        assert p_ref <= float(p_tab) * (1 + 1e-7) + 1e-9, (v, f, float(p_tab), p_ref)
        if float(_power(cfg, v, f, 1.0)[0]) <= p_ref and _power(cfg, v, f, 1.0)[1]:
            assert policy.ratio[i, j] == 1.0 or float(p_tab) <= p_ref


def test_plateau_holds_exactly_one(policy):
    assert np.sum(policy.ratio == 1.0) > 50


def test_undrivable_nodes_hold_the_least_violating_ratio(policy, cfg):
    """Where no ratio is drivable the table holds the ratio of least relative limit violation."""
    bad = np.argwhere(~policy.drivable)
    assert len(bad) > 0
    rmin, rmax = cfg.ratio_bounds
    grid = np.exp(np.linspace(math.log(rmin), math.log(rmax), 4001))
    for i, j in bad[:: max(1, len(bad) // 25)]:
        v, f = policy.speeds_m_s[i], policy.forces_N[j]
        op = PT.operating_point_from_force(cfg, v, f, grid, 0.0)
        viol = np.fmax(op["motor_voltage_V"] - cfg.motor.max_voltage_V, 0) / cfg.motor.max_voltage_V
        op_t = PT.operating_point_from_force(cfg, v, f, policy.ratio[i, j], 0.0)
        viol_t = max(float(op_t["motor_voltage_V"]) - cfg.motor.max_voltage_V, 0) / cfg.motor.max_voltage_V
        assert viol.min() > 0 and viol_t <= viol.min() * (1 + 1e-3) + 1e-9


def test_grid_covers_every_drivable_speed_and_the_braking_floor_is_exact(policy, cfg):
    """Nothing is drivable beyond the top node; below the lowest force node every ratio draws nothing."""
    v_top = policy.speeds_m_s[-1]
    assert not QS.optimal_ratio_for_force(cfg, np.array([v_top * 1.001]), np.array([policy.forces_N[0]]), 0.0)[1][0]
    ratios = np.linspace(*cfg.ratio_bounds, 50)
    for v in policy.speeds_m_s[1:]:
        op = PT.operating_point_from_force(cfg, v, policy.forces_N[0], ratios, 0.0)
        assert np.all(op["motor_current_A"] == 0.0)
    # and the top force node is drivable at the lowest moving speed, a little more is not
    v0 = np.array([cfg.robot.standstill_speed_m_s])
    assert QS.optimal_ratio_for_force(cfg, v0, np.array([policy.forces_N[-1]]), 0.0)[1][0]
    assert not QS.optimal_ratio_for_force(cfg, v0, np.array([policy.forces_N[-1] * 1.001]), 0.0)[1][0]


# ---- interpolation --------------------------------------------------------------------------

def test_interpolation_hand_values():
    v = np.arange(16.0)
    f = np.arange(16.0) * 10.0
    r = 1.0 + 0.01 * v[:, None] + 0.001 * f[None, :] + 0.0001 * v[:, None] * f[None, :]
    pol = Policy(v, f, r, np.ones_like(r, bool), 0.5, 2.5, math.inf, "x", {})
    assert pol.ratio_at(3.0, 40.0) == r[3, 4]
    # bilinear reproduces a bilinear function exactly
    assert pol.ratio_at(3.25, 47.5) == pytest.approx(1 + 0.0325 + 0.0475 + 0.0001 * 3.25 * 47.5, rel=1e-14)
    assert pol.ratio_at(-5.0, -99.0) == r[0, 0]          # clamped to the grid
    assert pol.ratio_at(99.0, 1e9) == r[-1, -1]
    assert pol.ratio_at(float("nan"), 40.0) == r[0, 4]   # NaN to the lowest node, as in C


@pytest.mark.parametrize("name", ["eod-paper", "site-inspection", "patrol", "constant-0.16"])
def test_interpolated_policy_energy_within_0_05_percent_of_the_pointwise_bound(policy, name):
    c = interpolation_check(policy, load_mission(name), PARAMS)
    assert c["policy_feasible"] and c["bound_feasible"]
    assert 0.0 <= c["relative_change"] < 5e-4, c
    assert c["relative_change"] < 5e-5  # the default grid has a tenfold margin (docs/policy.md)


def test_a_coarse_grid_is_measurably_worse(policy):
    """The check can fail: a uniform 16 x 16 grid misses the low-speed shape of eod-paper."""
    cfg = resolve(PARAMS)["cvt"]
    coarse = Policy.build(PARAMS, np.linspace(0, policy.speeds_m_s[-1], 16), np.linspace(0, 4000, 16))
    assert interpolation_check(coarse, load_mission("eod-paper"), PARAMS)["relative_change"] > 5e-4
    del cfg


# ---- slew -----------------------------------------------------------------------------------

def test_slew_hand_values():
    pol = Policy.build(with_cvt(PARAMS, max_ratio_rate_per_s=0.5), np.linspace(0, 4, 16), np.linspace(0, 900, 16))
    assert pol.slew(1.0, 2.0, 0.1) == pytest.approx(1.05)          # rate-limited: 0.5/s x 0.1 s
    assert pol.slew(1.0, 1.02, 0.1) == pytest.approx(1.02)         # within reach: the target
    assert pol.slew(1.0, 0.5, 0.1) == pytest.approx(0.95)
    assert pol.slew(1.0, 2.0, 0.0) == 1.0 and pol.slew(1.0, 2.0, -1.0) == 1.0
    assert pol.slew(1.0, 1.2, 0.1, time_constant_s=0.9) == pytest.approx(1.02)   # 0.2 x 0.1 / 1.0
    free = Policy.build(PARAMS, np.linspace(0, 4, 16), np.linspace(0, 900, 16))
    assert free.slew(1.0, 2.0, 0.1) == 2.0
    assert free.slew(1.0, 2.0, 0.1, time_constant_s=0.9) == pytest.approx(1.1)
    assert free.slew(1.0, 5.0, 0.1) == 2.0   # held to ratio_max


def test_slew_never_exceeds_the_rate_nor_passes_the_target():
    pol = Policy.build(with_cvt(PARAMS, max_ratio_rate_per_s=0.3), np.linspace(0, 4, 16), np.linspace(0, 900, 16))
    rng = np.random.default_rng(0)
    r = rng.uniform(0.57, 2.0, 5000)
    tgt = rng.uniform(0.57, 2.0, 5000)
    dt = rng.uniform(1e-4, 1.0, 5000)
    tau = rng.choice([0.0, 0.2], 5000)
    out = np.array([pol.slew(a, b, c, t) for a, b, c, t in zip(r, tgt, dt, tau, strict=True)])
    assert np.all(np.abs(out - r) <= 0.3 * dt * (1 + 1e-12))
    assert np.all((out - r) * (tgt - out) >= -1e-15)  # moves toward the target, never past it


# ---- files and hash -------------------------------------------------------------------------

def test_parameter_hash_changes_with_any_key():
    h = parameter_hash(PARAMS)
    assert h == parameter_hash(paper_preset()) and len(h) == 64
    assert parameter_hash(with_cvt(PARAMS, mass_kg=3.9)) != h
    assert parameter_hash(PARAMS.replace(battery=dataclasses.replace(PARAMS.battery, count=9))) != h


def test_write_and_load_round_trip(tmp_path, policy):
    paths = policy.write(tmp_path / "p")
    assert [p.name for p in paths] == ["policy.csv", "policy.json", "policy.h"]
    back = Policy.load(tmp_path / "p" / "policy.json", PARAMS)
    assert np.array_equal(back.ratio, policy.ratio) and np.array_equal(back.drivable, policy.drivable)
    assert np.array_equal(back.speeds_m_s, policy.speeds_m_s) and np.array_equal(back.forces_N, policy.forces_N)
    assert back.max_ratio_rate_per_s == math.inf
    csv_text = (tmp_path / "p" / "policy.csv").read_text().splitlines()
    assert csv_text[0].endswith(f"parameters_sha256={policy.parameters_sha256}")
    assert len(csv_text) == 2 + policy.ratio.size
    assert policy.parameters_sha256 in (tmp_path / "p" / "policy.h").read_text()
    assert json.loads((tmp_path / "p" / "policy.json").read_text())["parameters_sha256"] == policy.parameters_sha256


def test_loading_with_other_parameters_is_rejected(tmp_path, policy):
    policy.write(tmp_path)
    with pytest.raises(InputError, match=r"different parameter set.*cvt\.mass_kg"):
        Policy.load(tmp_path / "policy.json", with_cvt(PARAMS, mass_kg=4.0))


def test_cli_policy_file_from_other_parameters_exit_2_before_planning(tmp_path, policy, capsys):
    policy.write(tmp_path)
    (tmp_path / "p.toml").write_text("[cvt]\nmass_kg = 4.0\n")
    rc = main(["plan", "constant-0.16", "--params", str(tmp_path / "p.toml"), "--policy-file",
               str(tmp_path / "policy.json"), "--quiet", "--json", str(tmp_path / "out.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "different parameter set" in err and "cvt.mass_kg" in err and "IPOPT" not in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out.json").exists()


@pytest.mark.parametrize("content, fragment", [
    ("{", "not valid JSON"),
    ('{"format": "other"}', "not a cvtplan policy file"),
    ('{"format": "cvtplan-policy", "version": 99}', "version 99"),
    ('{"format": "cvtplan-policy", "version": 1}', "'speeds_m_s' missing"),
])
def test_malformed_policy_files_rejected(tmp_path, content, fragment):
    (tmp_path / "policy.json").write_text(content)
    with pytest.raises(InputError, match=fragment):
        Policy.load(tmp_path / "policy.json", PARAMS)


def _rehash(doc: dict) -> dict:
    """What a careful forger does: recompute the content hash after an edit (written here
    from the hash's definition in docs/policy.md: sorted compact JSON without the key)."""
    import hashlib
    body = {k: v for k, v in doc.items() if k != "content_sha256"}
    doc["content_sha256"] = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"))
                                           .encode()).hexdigest()
    return doc


@pytest.mark.parametrize("edit, rehash, fragment", [
    (lambda d: d.update(cvt_ratio=[[-5.0] * len(r) for r in d["cvt_ratio"]]), False, "content_sha256"),
    (lambda d: d.update(cvt_ratio=[[50.0] * len(r) for r in d["cvt_ratio"]]), False, "content_sha256"),
    (lambda d: d.update(ratio_min=0.1), False, "content_sha256"),
    (lambda d: d.update(max_ratio_rate_per_s=0.5), False, "content_sha256"),
    (lambda d: d["parameters"]["cvt"].update(mass_kg=0.0), False, "content_sha256"),
    (lambda d: d.pop("content_sha256"), False, "has no content_sha256"),
    (lambda d: d.update(cvt_ratio=[[-5.0] * len(r) for r in d["cvt_ratio"]]), True,
     r"cvt_ratio\[0\]\[\d+\] = -5.0 .* outside the robot's ratio range"),
    (lambda d: d.update(cvt_ratio=[[50.0] * len(r) for r in d["cvt_ratio"]]), True, "outside the robot's ratio range"),
    (lambda d: d.update(ratio_min=0.1), True, "ratio_min = 0.1 but the parameters it embeds have cvt.ratio_min"),
    (lambda d: d.update(max_ratio_rate_per_s=0.5), True, "max_ratio_rate_per_s = 0.5 but the parameters"),
])
def test_an_edited_policy_file_is_refused(tmp_path, policy, capsys, edit, rehash, fragment):
    policy.write(tmp_path)
    f = tmp_path / "policy.json"
    doc = json.loads(f.read_text())
    edit(doc)
    if rehash:
        _rehash(doc)
    f.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=fragment):
        Policy.load(f)
    rc = main(["plan", "constant-0.16", "--policy-file", str(f), "-q", "--json", str(tmp_path / "o.json")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("content, fragment", [("[" * 100_000, "nested too deeply"),
                                               ('{"format": ' + "9" * 10_000 + "}", "not a readable policy.json")])
def test_hostile_policy_json_exits_2(tmp_path, capsys, content, fragment):
    f = tmp_path / "policy.json"
    f.write_text(content)
    rc = main(["plan", "constant-0.16", "--policy-file", str(f), "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and fragment in err and len(err.strip().splitlines()) == 1


# ---- the command ----------------------------------------------------------------------------

def test_cli_policy_writes_the_three_files(tmp_path, capsys):
    assert main(["policy", "--out", str(tmp_path / "o"), "--speeds", "20", "--forces", "24", "-q"]) == 0
    out = capsys.readouterr().out
    assert "20 speeds" in out and "24 forces" in out
    pol = Policy.load(tmp_path / "o" / "policy.json", PARAMS)
    assert pol.shape == (20, 24)


def test_cli_policy_explicit_nodes(tmp_path):
    speeds = ",".join(str(x) for x in np.linspace(0, 3, 16))
    forces = ",".join(str(x) for x in np.linspace(-100, 900, 17))
    assert main(["policy", "--out", str(tmp_path), "--speeds", speeds, f"--forces={forces}", "-q"]) == 0
    pol = Policy.load(tmp_path / "policy.json", PARAMS)
    assert np.allclose(pol.speeds_m_s, np.linspace(0, 3, 16)) and pol.shape == (16, 17)


@pytest.mark.parametrize("argv, fragment", [
    (["--speeds", str(MIN_POINTS_PER_AXIS - 1)], f"from {MIN_POINTS_PER_AXIS}"),
    (["--forces", str(MAX_POINTS_PER_AXIS + 1)], f"to {MAX_POINTS_PER_AXIS}"),
    (["--speeds", "300", "--forces", "300"], f"at most {MAX_POINTS:,}"),
    (["--speeds", "0,1,2"], "3 values"),
    (["--speeds", ",".join(["0", "2", "1"] + [str(3 + k) for k in range(14)])], "strictly increasing"),
    (["--speeds=" + ",".join(["-1"] + [str(k) for k in range(16)])], "must be >= 0"),
    (["--forces", "a,b"], "node count N"),
    (["--forces", ",".join(["nan"] + [str(k) for k in range(16)])], "finite number"),
])
def test_bad_grids_exit_2_with_what_is_allowed(tmp_path, capsys, argv, fragment):
    rc = main(["policy", "--out", str(tmp_path / "o"), "-q", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and fragment in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_full_disk_on_the_last_file_leaves_the_previous_set_intact(tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    assert main(["policy", "--out", str(out), "--speeds", "16", "--forces", "16", "-q"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import builtins

    import cvtplan.runtime.files as F  # every command's writer (OutputSet)
    calls = {"n": 0}
    real_open = builtins.open

    def failing_open(path, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        return real_open(path, *a, **k)

    monkeypatch.setattr(F, "open", failing_open, raising=False)
    rc = main(["policy", "--out", str(out), "--speeds", "20", "--forces", "16", "-q"])
    assert rc == 2 and "No space left" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before   # no temporary files either


def test_interrupt_while_writing_exits_130_and_writes_nothing(tmp_path, monkeypatch):
    import cvtplan.ocp.controllers.policy as P

    def interrupted(path, *a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(P.Policy, "to_c_header", interrupted)  # the third file, after two are staged
    assert main(["policy", "--out", str(tmp_path / "o"), "--speeds", "16", "--forces", "16", "-q"]) == 130
    assert list(tmp_path.iterdir()) == []  # no folder, no staged file left


def test_regeneration_rejected():
    p = PARAMS.replace(robot=dataclasses.replace(PARAMS.robot, regenerative_braking=True))
    with pytest.raises(InputError, match="regenerative_braking"):
        Policy.build(p)


def test_plan_with_a_matching_policy_file(tmp_path, policy, capsys):
    policy.write(tmp_path / "pol")
    out = tmp_path / "out"
    assert main(["plan", "constant-0.16", "--policy-file", str(tmp_path / "pol" / "policy.json"), "--quiet",
                 "--out", str(out)]) == 0
    assert "the policy keeps" in capsys.readouterr().out
    data = json.loads((out / "plan.json").read_text())
    assert data["policy"]["feasible"] is True
    assert data["policy"]["battery_energy_J"] >= data["cvt"]["battery_energy_J"] * (1 - 1e-5)


# ---- the command's help, its accuracy line and -q -------------------------------------------

def _policy_parser():
    sub = next(a for a in build_parser(["policy"])._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["policy"]


def test_policy_help_says_what_it_makes_and_for_whom(capsys):
    p = _policy_parser()
    assert p.description and all(w in p.description for w in ("policy.csv", "policy.json", "policy.h"))
    assert "controller" in p.description and "robot" in p.description
    helps = {a.dest: a.help for a in p._actions}
    # the = form is what a negative first *force* needs; speeds are never negative
    assert "--forces" not in helps["speeds"] and "0" in helps["speeds"]
    assert "--forces=-" in helps["forces"] and "negative" in helps["forces"]
    with pytest.raises(SystemExit) as e:
        main(["policy", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert p.description.split()[0] in out and "policy.h" in out.split("options:")[0]


def _constant_mission_csv(path, speed, terrain="grass", grade=4.0, duration=60.0):
    path.write_text(f"time_s,speed_m_s,terrain,grade_percent\n0.0,{speed!r},{terrain},{grade!r}\n"
                    f"{duration!r},{speed!r},{terrain},{grade!r}\n")
    return path


def _bilinear(pol_json, v, f):
    """The table of policy.json read at (v, f), bilinear, from its arrays (numpy only)."""
    S, F, R = (np.asarray(pol_json[k], float) for k in ("speeds_m_s", "forces_N", "cvt_ratio"))
    i = int(np.searchsorted(S, v, side="right") - 1)
    j = int(np.searchsorted(F, f, side="right") - 1)
    tv, tf = (v - S[i]) / (S[i + 1] - S[i]), (f - F[j]) / (F[j + 1] - F[j])
    return ((1 - tv) * ((1 - tf) * R[i, j] + tf * R[i, j + 1]) + tv * ((1 - tf) * R[i + 1, j] + tf * R[i + 1, j + 1]))


def test_accuracy_line_is_computed_on_the_missions_given(tmp_path, cfg, capsys):
    """`cvtplan policy M...` reports the interpolation's effect on M, says so, and names no
    built-in mission it was not given.  At constant speed and force the battery draws one power,
    so the Peukert energy changes by (P_table / P_optimal)^N - 1: that is the reference, with
    P from models.powertrain and P_optimal from the brute-force minimum."""
    speed = 0.37
    m = _constant_mission_csv(tmp_path / "slow-climb.csv", speed)
    out_dir = tmp_path / "o"
    assert main(["policy", "--out", str(out_dir), "--speeds", "16", "--forces", "16", "-q", str(m),
                 "constant-0.16"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("interpolation against the pointwise optimum"))
    assert "on the given missions" in line and "built-in" not in line
    for other in ("eod-paper", "patrol", "site-inspection"):
        assert other not in line
    f = float(PT.traction_force_N(cfg, terrain_by_name("grass"), speed, 0.0, 4.0))
    table = json.loads((out_dir / "policy.json").read_text())
    p_tab, ok = _power(cfg, speed, f, _bilinear(table, speed, f))
    p_opt, ok_opt = brute_force_min_power(cfg, speed, f)
    assert ok and ok_opt
    expected = 100 * ((float(p_tab) / p_opt) ** PARAMS.battery.peukert_exponent - 1)
    assert expected > 0.05   # a coarse grid at a speed between its nodes: far from 0
    shown = float(re.search(rf"{re.escape(str(m))} ([+-][0-9.]+) %", line).group(1))
    assert shown == pytest.approx(expected, abs=6e-5), (line, expected)
    assert re.search(r"constant-0\.16 [+-][0-9.]+ %", line) and "NOT within 0.05 %" in line


def test_quiet_hides_the_progress_not_the_accuracy_line(tmp_path, capsys):
    argv = ["policy", "--out", str(tmp_path / "o"), "--speeds", "16", "--forces", "16", "constant-0.16"]
    assert main([*argv, "-q"]) == 0
    cap = capsys.readouterr()
    assert "interpolation against the pointwise optimum (energy, on the given mission): constant-0.16 " in cap.out
    assert cap.err == ""
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "interpolation against the pointwise optimum" in cap.out and cap.err.startswith("cvtplan: ")


def test_accuracy_line_defaults_to_the_built_in_missions_and_says_so(tmp_path, capsys):
    assert main(["policy", "--out", str(tmp_path / "o"), "--speeds", "16", "--forces", "16", "-q"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("interpolation"))
    assert "on the built-in missions" in line
    assert all(n in line for n in ("eod-paper", "patrol", "site-inspection", "constant-0.16"))


def test_a_bad_mission_for_the_accuracy_line_exits_2_before_any_file(tmp_path, capsys):
    rc = main(["policy", "--out", str(tmp_path / "o"), "-q", str(tmp_path / "absent.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and "absent.csv" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()

"""`cvtplan reproduce` through cli.main.main: reproduction.json against docs/outputs.md, the
paper's numbers with stated tolerances, physical bounds computed by hand, the figures,
and bad input (exit 2, one line, nothing written)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.ocp.studies import claims as RC
from cvtplan.ocp.studies import reproduce as R
from cvtplan.ocp.verification import quasi_static as Q

REQUIRED_IDS = [
    "table3.no_load_speed_rad_s", "table3.no_load_current_A", "table3.armature_resistance_ohm",
    "table3.motor_constant_Nm_per_A", "table3.fixed_gear_ratio", "fig2.crossover_speed_m_s",
    "fig3.max_speed_gain_percent", "fig3.motor_peak_efficiency_speed_share_percent",
    "fig4.low_speed_ratio", "fig4.plateau_ratio", "fig5.offset_recovered_percent",
    "sec5.effective_efficiency_direct", "sec5.effective_efficiency_cvt",
]
#: Table III of the paper.
TABLE3 = {"no_load_speed_rad_s": 714.0, "no_load_current_A": 1.04, "armature_resistance_ohm": 0.17,
          "motor_constant_Nm_per_A": 0.039, "fixed_gear_ratio": 27.0}
FIGURES = ["fig1_cvt_efficiency.png", "fig2_powertrain_efficiency.png",
           "fig3_motor_efficiency.png", "fig4_cvt_ratio.png", "fig5_constant_mass_discharge.png",
           "fig6_added_mass_move_power.png", "fig7_added_mass_motor_power.png",
           "fig8_speed_histogram.png"]


# out, doc, claims: one reproduce run for the session (tests/conftest.py)


def test_claims_structure(doc, claims):
    assert [c["id"] for c in doc["claims"]][:len(REQUIRED_IDS)] == REQUIRED_IDS
    for c in doc["claims"]:
        assert {"id", "paper", "computed", "unit", "assumption", "status", "tolerance"} <= set(c)
        assert c["status"] in ("pass", "fail")
        assert isinstance(c["assumption"], str) and len(c["assumption"]) > 20
        assert isinstance(c["tolerance"], float) and c["tolerance"] > 0
    assert {"direct", "cvt", "parameters"} <= set(doc)
    for name in ("direct", "cvt"):
        assert {"mass_kg", "motor", "fixed_gear_ratio"} <= set(doc[name])


@pytest.mark.parametrize("cid", REQUIRED_IDS)
def test_no_claim_is_pending(claims, cid):
    c = claims[cid]
    assert c["computed"] is not None and math.isfinite(c["computed"])
    assert c["status"] in ("pass", "fail") and "pending" not in c["assumption"]


def _independent_judge(c: dict) -> str:
    """pass/fail from the claim's numbers alone, as the paper's tolerance states it."""
    err = abs(c["computed"] - c["paper"])
    if c["tolerance_kind"] == "relative":
        err /= abs(c["paper"])
    return "pass" if err <= c["tolerance"] else "fail"


def _eta_gear(ratio: float) -> float:
    """Eq. (5): eta = 0.93 - 0.06 |ln GR|."""
    return 0.93 - 0.06 * abs(math.log(ratio))


def _track_power_W(mass_kg: float, v: float, terrain) -> float:
    """Eqs. (1)-(2) with eq. (7) corrected: P_move = m (k V + b) + 0.01268 m V^2.06."""
    return mass_kg * (terrain.k_m_s2 * v + terrain.b_m2_s3) + 0.01268 * mass_kg * v**2.06


@pytest.fixture(scope="module")
def table3_root():
    """The sizing fixed point of the paper preset by nested root finding (Brent's method), not
    by iterating the loop: for a robot mass m, the fixed gear ratio r solves
    r = omega_eff(P_req(m, r)) / (V_design / r_w); the mass solves m = m_base + n (m_motor +
    m_GB).  The motor's maximum efficiency along V = V_max is found by a bounded search on
    eq. (9)'s full-voltage efficiency, written out here.  Fits (17)-(21), (24) from models.sizing
    (each checked against hand values in test_models_sizing.py)."""
    from scipy.optimize import brentq, minimize_scalar

    from cvtplan.models import sizing as S
    from cvtplan.models.terrain import terrain_by_name
    from cvtplan.parameters.params import paper_preset

    p = paper_preset()
    ter, n, vmax = terrain_by_name(p.robot.design_terrain), p.robot.motor_count, p.motor.max_voltage_V
    wheel_speed = p.robot.design_speed_m_s / p.robot.wheel_radius_m

    def motor(p_req):
        k, i0, ra = S.motor_constant_Nm_per_A(p_req), S.no_load_current_A(p_req), S.armature_resistance_ohm(p_req)
        return k, i0, ra, S.no_load_speed_rad_s(i0, ra, k, vmax)

    def w_eff(p_req):
        k, i0, ra, w0 = motor(p_req)
        rh = k * w0 / i0

        def neg_eta(w):
            emf = k * w
            i = (vmax - emf) / ra
            return -(emf * i - emf**2 / rh) / (vmax * i)
        return minimize_scalar(neg_eta, bounds=(1e-3 * w0, (1 - 1e-9) * w0), method="bounded",
                               options={"xatol": 1e-11}).x

    def p_req(m, r):  # sizing.power_basis = "motor_output"
        return _track_power_W(m, p.robot.design_speed_m_s, ter) / (n * _eta_gear(r))

    def ratio(m):
        return brentq(lambda r: r - w_eff(p_req(m, r)) / wheel_speed, 5.0, 100.0, xtol=1e-13)

    def new_mass(m):
        r = ratio(m)
        mm = S.motor_mass_kg(p_req(m, r))
        return p.robot.base_mass_kg + n * (mm + S.gearbox_mass_fraction(r) * mm)

    m = brentq(lambda m: m - new_mass(m), p.robot.base_mass_kg, 2 * p.robot.base_mass_kg, xtol=1e-12)
    r = ratio(m)
    k, i0, ra, w0 = motor(p_req(m, r))
    return {"no_load_speed_rad_s": w0, "no_load_current_A": i0, "armature_resistance_ohm": ra,
            "motor_constant_Nm_per_A": k, "fixed_gear_ratio": r}


@pytest.mark.parametrize("key", list(TABLE3))
def test_table3_within_5_percent(claims, table3_root, key):
    c = claims[f"table3.{key}"]
    assert c["paper"] == TABLE3[key]
    assert c["computed"] == pytest.approx(table3_root[key], rel=1e-6)  # the loop's fixed point is the root
    assert abs(table3_root[key] - TABLE3[key]) / TABLE3[key] <= 0.05   # and the root is Table III's
    assert c["status"] == _independent_judge(c) == "pass"


def _hand_efficiency(cfg, terrain, v, cvt_ratio=None):
    """Fig. 2's P_track / P_bat from eqs. (1)-(12) written out (level, no inertia or
    accessory load, v above the low-speed floor); ``cvt_ratio`` None for direct drive."""
    m, mot, n = cfg.mass_kg, cfg.motor, cfg.robot.motor_count
    p_track = _track_power_W(m, v, terrain)
    eta = _eta_gear(cfg.fixed_gear_ratio) * (1.0 if cvt_ratio is None else _eta_gear(cvt_ratio))
    emf = mot.motor_constant_Nm_per_A * v * (cvt_ratio or 1.0) * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m
    current = p_track / eta / n / emf + emf * mot.no_load_current_A / (mot.motor_constant_Nm_per_A
                                                                       * mot.no_load_speed_rad_s)
    volt = emf + mot.armature_resistance_ohm * current
    return p_track / (n * volt * current), volt


def _best_cvt_efficiency(cfg, terrain, v):
    """The CVT robot's best efficiency over its ratio range within V_max: a bounded search in
    ln GR on each side of eq. (5)'s kink at 1, and the ends."""
    from scipy.optimize import minimize_scalar

    def neg(log_r):
        eff, volt = _hand_efficiency(cfg, terrain, v, math.exp(log_r))
        return -eff if volt <= cfg.motor.max_voltage_V else 1.0
    lo, hi = (math.log(b) for b in cfg.ratio_bounds)
    cands = [neg(lo), neg(hi), neg(0.0)]
    for a, b in ((lo, 0.0), (0.0, hi)):
        cands.append(minimize_scalar(neg, bounds=(a, b), method="bounded", options={"xatol": 1e-12}).fun)
    return -min(cands)


def test_fig2_crossover_near_half_a_metre_per_second(claims):
    """The crossover by Brent's method on the hand-written efficiencies of both robots."""
    from scipy.optimize import brentq

    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import terrain_by_name
    from cvtplan.parameters.params import paper_preset

    robots, ter = resolve(paper_preset()), terrain_by_name("asphalt")

    def advantage(v):
        return _best_cvt_efficiency(robots["cvt"], ter, v) - _hand_efficiency(robots["direct"], ter, v)[0]

    assert advantage(0.2) > 0 > advantage(1.5)  # the paper: CVT better below, direct above
    root = brentq(advantage, 0.2, 1.5, xtol=1e-10)
    c = claims["fig2.crossover_speed_m_s"]
    assert c["computed"] == pytest.approx(root, abs=1e-6)
    assert abs(root - 0.5) <= c["tolerance"] == 0.2  # within the stated 0.2 m/s of the paper's 0.5
    assert c["status"] == _independent_judge(c) == "pass"


def test_fig4_ratios_exact(claims):
    low, plateau = claims["fig4.low_speed_ratio"], claims["fig4.plateau_ratio"]
    assert low["computed"] == pytest.approx(2.0, abs=1e-6)
    assert plateau["computed"] == pytest.approx(1.0, abs=1e-6)
    a, b = plateau["details"]["plateau_m_s"]
    assert 0 < a < b  # a real interval, not a single grid point
    assert plateau["details"]["max_deviation"] <= 1e-6
    assert str(round(a, 4)) in plateau["assumption"] or f"{a:.4f}" in plateau["assumption"]


def test_top_speeds_below_back_emf_bound(doc, claims):
    """By hand: the motor voltage exceeds its back-EMF K w, so V <= V_max needs
    v <= V_max r_w / (K GR_CVT GR_F); the CVT can use GR_CVT = 0.57, direct drive 1."""
    c = claims["fig3.max_speed_gain_percent"]
    vd, vc = c["details"]["top_speed_direct_m_s"], c["details"]["top_speed_cvt_m_s"]
    k = doc["direct"]["motor"]["motor_constant_Nm_per_A"]
    gr = doc["direct"]["fixed_gear_ratio"]
    assert 0 < vd < 28.8 * 0.1 / (k * gr)
    assert vd < vc < 28.8 * 0.1 / (k * 0.57 * gr)
    assert c["computed"] == pytest.approx(100 * (vc / vd - 1), rel=1e-12)
    assert "m/s" in c["assumption"]


def test_peak_share_defined_on_stated_range(claims):
    c = claims["fig3.motor_peak_efficiency_speed_share_percent"]
    lo, hi = c["details"]["speed_range_m_s"]
    assert lo == 0.0 and hi == pytest.approx(
        claims["fig3.max_speed_gain_percent"]["details"]["top_speed_cvt_m_s"], rel=1e-12)
    assert 0 < c["computed"] < 100
    # a motor with a fixed ratio cannot stay near its peak over as much of the range
    assert c["details"]["direct_share_percent"] < c["computed"]
    assert "percentage point" in c["assumption"] and f"{hi:.4f}" in c["assumption"]


def test_ratio_min_for_20_percent_gain_cross_checked(doc, tmp_path):
    """The explanatory ratio_min, fed back through `curves`, gives a 20 % gain."""
    fix = doc["ratio_min_for_20_percent_gain"]
    r = fix["ratio_min"]
    assert 0.57 < r < 1.0
    f = tmp_path / "p.toml"
    f.write_text(f"[cvt]\nratio_min = {r!r}\n")
    path = tmp_path / "c.json"
    assert main(["curves", "--params", str(f), "--speeds", "1", "--json", str(path)]) == 0
    d = json.loads(path.read_text())
    assert d["cvt"]["top_speed_m_s"] / d["direct"]["top_speed_m_s"] == pytest.approx(1.2, abs=1e-5)


def test_markdown_report(out, claims):
    md = (out / "reproduction.md").read_text()
    for cid in REQUIRED_IDS:
        assert f"`{cid}`" in md
    for label in ["robot.design_speed_m_s = 2.5", "robot.design_speed_m_s = 2.6",
                  "sizing.power_basis = motor_output", "sizing.power_basis = track_per_motor",
                  "sizing.power_basis = track_total", "sizing.efficiency_point = max_voltage",
                  "sizing.efficiency_point = required_power", "motor.max_voltage_V = 28.8",
                  "motor.max_voltage_V = 28",
                  *[f"robot.design_terrain = {t}" for t in
                    ("asphalt", "grass", "tile", "dirt", "gravel", "brush")]]:
        assert f"| {label}" in md, label
    assert "ratio_min" in md and "20 %" in md
    assert "**pass**" in md and "**pending**" not in md


def test_alternatives_change_table3(doc):
    rows = {r["setting"]: r for r in doc["alternatives"]}
    # more power to size for -> a smaller armature resistance (eq. 20 falls with P_req)
    a, b = rows["sizing.power_basis = track_per_motor"], rows["sizing.power_basis = track_total"]
    assert a["required_power_W"] < b["required_power_W"]
    assert a["table3"]["armature_resistance_ohm"] > b["table3"]["armature_resistance_ohm"]
    # eq. (21): a lower V_max gives a lower no-load speed
    v288, v28 = rows["motor.max_voltage_V = 28.8"], rows["motor.max_voltage_V = 28"]
    assert v28["table3"]["no_load_speed_rad_s"] < v288["table3"]["no_load_speed_rad_s"]


@pytest.mark.parametrize("name", FIGURES)
def test_figures_non_trivial(out, name):
    import matplotlib.image as mpimg

    path = out / name
    assert path.stat().st_size > 20_000
    img = mpimg.imread(str(path))
    assert img.shape[0] > 300 and img.shape[1] > 400
    assert float(np.std(img[..., :3])) > 0.05  # not a blank canvas


# ---------------------------------------------------------------------------- units
def test_claim_registry_is_extensible():
    specs = list(RC.CLAIMS)
    spec = RC.ClaimSpec("test.answer", 42.0, "1", 0.01, "relative", lambda st: (42.2, "a test claim"))
    from cvtplan.parameters.params import paper_preset

    (c,) = RC.run_claims(R.Study(paper_preset()), [spec])  # lazy: the study computes nothing here
    assert (c.id, c.computed, c.status, c.tolerance_kind) == ("test.answer", 42.2, "pass", "relative")
    assert RC.judge(spec, 42.2) == "pass" and RC.judge(spec, 43.0) == "fail"
    assert RC.judge(spec, None) == "pending" and RC.judge(spec, math.nan) == "fail"
    with pytest.raises(ValueError):
        RC.claim("table3.fixed_gear_ratio", 27.0, "1", 0.05)(lambda st: (27.0, ""))
    assert specs == RC.CLAIMS


def test_vectorised_edge_search_finds_a_known_edge():
    edge = math.pi / 3
    x = Q.last_true(lambda v: np.asarray(v) <= edge, 0.0, 5.0, tol=1e-12)
    assert x <= edge and edge - x < 1e-11


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("text,named", [("[robot]\nbase_mass_kg = 0\n", "robot.base_mass_kg"),
                                        ("[cvt]\nratio_mni = 0.5\n", "ratio_min")])
def test_bad_params_write_nothing(tmp_path, capsys, text, named):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    d = tmp_path / "out"
    rc = main(["reproduce", "--out", str(d), "--params", str(f)])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0]
    assert not d.exists()


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err


def _lowest_voltage_V(cfg, terrain, v):
    """The least motor voltage any allowed ratio gives at speed v (bounded scalar search in
    ln GR on each side of the kink at 1, and the ends), from models.powertrain directly."""
    from scipy.optimize import minimize_scalar

    from cvtplan.models import powertrain as PT

    def volt(log_r):
        return float(PT.operating_point(cfg, terrain, v, math.exp(log_r))["motor_voltage_V"])

    lo, hi = (math.log(b) for b in cfg.ratio_bounds)
    cands = [volt(lo), volt(hi), volt(0.0) if lo <= 0 <= hi else math.inf]
    for a, b in ((lo, min(hi, 0.0)), (max(lo, 0.0), hi)):
        if b > a:
            r = minimize_scalar(volt, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
            cands.append(r.fun)
    return min(cands)


@pytest.mark.parametrize("name", ["direct", "cvt"])
def test_top_speed_agrees_with_an_independent_root(name):
    """Without a current limit the top speed is where the least reachable motor voltage
    equals V_max: Brent's method on that, independent of ocp.verification.quasi_static."""
    from scipy.optimize import brentq

    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import terrain_by_name
    from cvtplan.ocp.verification import quasi_static as Q
    from cvtplan.parameters.params import paper_preset

    cfg = resolve(paper_preset())[name]
    t = terrain_by_name("asphalt")
    vmax = cfg.motor.max_voltage_V
    root = brentq(lambda v: _lowest_voltage_V(cfg, t, v) - vmax, 0.5, 20.0, xtol=1e-12)
    assert Q.top_speed_m_s(cfg, t) == pytest.approx(root, rel=1e-7)


def test_top_speed_with_a_current_limit_at_crawl_speeds():
    """A current limit below what eq. (1)'s large force at the low-speed floor needs, but
    above what a faster speed needs: the robot cannot crawl, yet has a top speed."""
    import dataclasses

    from cvtplan.models.design import resolve
    from cvtplan.models.terrain import terrain_by_name
    from cvtplan.ocp.verification import quasi_static as Q
    from cvtplan.parameters.params import paper_preset

    p = paper_preset()
    base = resolve(p)["direct"]
    t = terrain_by_name("asphalt")
    v = np.array([p.robot.low_speed_floor_m_s, 1.0])
    cur = Q.steady_state(base, t, v)["motor_current_A"]
    assert cur[0] > cur[1]  # by eq. (1): force m k at the floor speed, more current
    limit = 0.5 * (cur[0] + cur[1])
    cfg = dataclasses.replace(base, motor=dataclasses.replace(base.motor, max_current_A=float(limit)))
    ok = Q.steady_state(cfg, t, v)["feasible"]
    assert not ok[0] and ok[1]
    top = Q.top_speed_m_s(cfg, t)
    assert top >= 1.0
    assert top == pytest.approx(Q.top_speed_m_s(base, t), rel=1e-9)  # voltage still binds on top


def test_outputs_md_names_every_key_of_reproduction_json(doc):
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "docs" / "outputs.md").read_text(encoding="utf-8")
    start = text.index("## `reproduce`: `reproduction.json`")
    section = text[start:text.index("\n## ", start + 1)]
    keys = set(doc) | {k for c in doc["claims"] for k in c} | set(doc["added_mass"])
    assert sorted(k for k in keys if f'"{k}"' not in section) == []
    for cid in REQUIRED_IDS:
        assert f"`{cid}`" in section


def test_readme_names_the_claims_that_are_not_reproduced(doc):
    """The README's table of unreproduced claims is the set that misses its tolerance, and
    its count of reproduced claims is right."""
    import re
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("### What `cvtplan reproduce` matches, and what it does not", 1)[1].split("\n### ", 1)[0]
    section = re.sub(r"<!--.*?-->", "", section, flags=re.S)   # the figure markers of tests/test_docs_figures.py
    named = set(re.findall(r"^\| `([a-z0-9_.]+)` \|", section, flags=re.M))
    failing = {c["id"] for c in doc["claims"] if c["status"] == "fail"}
    assert named == failing
    passing = len(doc["claims"]) - len(failing)
    assert f"recomputes {len(doc['claims'])} claims" in section
    assert f"**{passing} are reproduced and {len(failing)} are not**" in section
    for cid in failing:   # the computed value the README quotes is the one computed
        computed = next(c["computed"] for c in doc["claims"] if c["id"] == cid)
        row = next(line for line in section.splitlines() if line.startswith(f"| `{cid}` |"))
        assert f"{computed:.1f} %" in row, (cid, computed, row)

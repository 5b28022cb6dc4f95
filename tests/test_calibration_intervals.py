"""Issue 26 item 3: the calibration's intervals (ocp/studies/calibration_stats.py), checked against
hand formulas, a simulation with known run-to-run scatter, the same drive logged at two sampling
rates, and (slow) the BorealTC runs; issue 29's single free key and 1e160 current."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC
from scipy import stats
from test_calibrate import HUSKY, TRACK_M, kinematics, run, truth_params, write_synthetic_logs

from cvtplan.missions import Mission
from cvtplan.ocp.studies import calibrate as C
from cvtplan.ocp.studies import calibration_stats as S

T975 = {df: stats.t.ppf(0.975, df) for df in (1, 2, 3, 4, 5, 10)}


# ------------------------------------------------------------------------------ hand formulas
def test_equal_terrains_pool_their_scale_and_mean_t4_not_t2():
    """Two terrains of three runs, y = m - a, m, m + a each: the same sample variance a^2 (so
    Smyth's prior df is infinite and the other terrain's 2 df are borrowed: df 4, not t(2)), the
    same mean (tau^2 = 0: the mean is the pooled one, its variance a^2 / 6).  Hand formula:
    m +- t(0.975, 4) a sqrt(1 + 1/6).  (z = 1.96 or t(2) = 4.30 instead of 2.776 fails.)"""
    m, a = 0.1, 0.2
    ivs = S.random_effects_intervals({"A": [m - a, m, m + a], "B": [m - a, m, m + a]})
    half = T975[4] * a * math.sqrt(1 + 1 / 6)
    for iv in ivs.values():
        assert iv.df == 4
        assert iv.log_bounds == pytest.approx((m - half, m + half), rel=1e-12)
        assert iv.relative == pytest.approx((math.expm1(m - half), math.expm1(m + half)), rel=1e-12)


def test_one_terrain_alone_is_the_textbook_interval():
    """One terrain of five runs: no other to pool with, tau^2 undefined: ybar +- t(4) s sqrt(1 + 1/5)."""
    y = [0.05, -0.1, 0.2, 0.0, 0.12]
    (iv,) = S.random_effects_intervals({"A": y}).values()
    half = T975[4] * np.std(y, ddof=1) * math.sqrt(1 + 1 / 5)
    assert iv.log_bounds == pytest.approx((np.mean(y) - half, np.mean(y) + half), rel=1e-12)


def test_separated_means_are_shrunk_by_the_method_of_moments_weight():
    """Terrains A = [-a, 0, a] and B = [c - a, c, c + a]: equal variances a^2 (df 4 each, pooled),
    v = a^2 / 3, Q = 3 c^2 / (2 a^2), tau^2 = (Q - 1) / (3 / a^2) = c^2 / 2 - a^2 / 3, B = v / (v + tau^2),
    mu = c / 2, var(mu) = (v + tau^2) / 2; A's centre (1 - B) 0 + B c / 2, its variance
    (1 - B) v + B^2 var(mu); half-width t(4) sqrt(a^2 + V)."""
    a, c = 0.1, 0.4
    ivs = S.random_effects_intervals({"A": [-a, 0.0, a], "B": [c - a, c, c + a]})
    v = a * a / 3
    tau2 = c * c / 2 - a * a / 3
    B = v / (v + tau2)
    var_mu = (v + tau2) / 2
    for name, ybar in (("A", 0.0), ("B", c)):
        centre = (1 - B) * ybar + B * c / 2
        V = (1 - B) * v + B * B * var_mu
        half = T975[4] * math.sqrt(a * a + V)
        assert ivs[name].log_bounds == pytest.approx((centre - half, centre + half), rel=1e-9), name


def test_a_terrain_of_one_run_borrows_the_others_scale_and_the_interval_never_reaches_zero():
    ivs = S.random_effects_intervals({"A": [0.0, 0.3, -0.3, 0.1], "B": [2.0]})
    assert ivs["B"].df == 3 and ivs["B"].scale == pytest.approx(np.std([0.0, 0.3, -0.3, 0.1], ddof=1))
    wild = S.random_effects_intervals({"A": [-3.0, 0.0, 3.0]})["A"]
    assert wild.relative[0] > -1.0 and wild.charge_interval_C(100.0)[0] > 0.0


def test_a_terrain_without_runs_gets_the_new_terrain_interval():
    """Terrain C has no held-out run: centre the mean of all terrains (0), variance the pooled scale
    a^2 plus tau^2 (0: equal means) plus var(mu) = a^2 / 6, t on the pooled 4 df."""
    a = 0.2
    iv = S.random_effects_intervals({"A": [-a, 0.0, a], "B": [-a, 0.0, a], "C": []})["C"]
    half = T975[4] * math.sqrt(a * a + a * a / 6)
    assert iv.logs == 0 and iv.log_bounds == pytest.approx((-half, half), rel=1e-12)


def test_no_interval_without_two_runs_of_one_terrain():
    assert S.random_effects_intervals({"A": [0.1], "B": [0.2]}) == {"A": None, "B": None}


def test_the_jackknife_of_a_mean_is_its_standard_error_squared():
    """theta = mean(x) (one key, every log informs it): the delete-one jackknife
    (G - 1) / G sum (theta_(g) - theta)^2 equals s^2 / G exactly (a missing (G - 1) / G fails)."""
    x = np.array([1.0, 1.4, 0.7, 1.1, 1.9])
    refits = [np.array([np.mean(np.delete(x, g))]) for g in range(x.size)]
    cov, G = S.jackknife_covariance(np.array([x.mean()]), refits, np.ones((x.size, 1), bool))
    assert G[0] == 5 and cov[0, 0] == pytest.approx(np.var(x, ddof=1) / x.size, rel=1e-12)
    ci, se = S.jackknife_intervals(np.array([x.mean()]), cov, G, np.array([0.0]), np.array([10.0]))
    assert ci[0] == pytest.approx((x.mean() - T975[4] * se[0], x.mean() + T975[4] * se[0]))


def test_a_key_informed_by_one_log_has_no_jackknife_interval():
    refits = [np.array([1.0, 2.0]), np.array([1.2, 2.0]), np.array([0.9, 2.5])]
    informing = np.array([[True, False], [True, False], [True, True]])
    cov, G = S.jackknife_covariance(np.array([1.0, 2.0]), refits, informing)
    assert list(G) == [3, 1] and np.isnan(cov[1, 1]) and np.isfinite(cov[0, 0])
    ci, _ = S.jackknife_intervals(np.array([1.0, 2.0]), cov, G, np.array([0.0, 0.0]), np.array([5.0, 100.0]))
    assert tuple(ci[1]) == (0.0, 100.0)


# ------------------------------------------------------------------------------ coverage by simulation
def test_prediction_intervals_cover_a_new_run_95_percent_of_the_time():
    """Simulated from the model the intervals assume, with known run-to-run scatter: six terrains of
    3, 3, 4, 4, 11 and 1 runs (BorealTC's counts), terrain means mu_i ~ N(mu, 0.1^2), scales sigma_i^2
    scaled-inverse-chi-square (6 df about 0.15^2), y ~ N(mu_i, sigma_i^2); one new run per terrain
    against its interval, 1,500 seeded draws (9,000 intervals).  Tolerance: +-0.015 on the overall
    coverage (the binomial sd of 9,000 is 0.0023; the six intervals of a draw share mu, and tau^2 and
    d0 are estimated, not known), at least 0.90 per terrain (1,500 each: sd 0.0056).  With z for t,
    or without the prior's borrowed degrees of freedom, coverage falls below."""
    rng = np.random.default_rng(20261225)
    counts = {"a": 3, "b": 3, "c": 4, "d": 4, "e": 11, "f": 1}
    hits = dict.fromkeys(counts, 0)
    draws = 1500
    for _ in range(draws):
        mu = rng.normal(0.0, 0.1)
        ratios, new = {}, {}
        for t, n in counts.items():
            sigma = 0.15 * math.sqrt(6 / rng.chisquare(6))
            m = mu + rng.normal(0.0, 0.1)
            ratios[t] = list(m + sigma * rng.standard_normal(n))
            new[t] = m + sigma * rng.standard_normal()
        ivs = S.random_effects_intervals(ratios)
        for t in counts:
            lo, hi = ivs[t].log_bounds
            hits[t] += lo <= new[t] <= hi
    overall = sum(hits.values()) / (draws * len(counts))
    assert abs(overall - 0.95) <= 0.015, (overall, hits)
    assert min(hits.values()) / draws >= 0.90, hits


def test_the_jackknife_covers_a_constant_that_varies_from_run_to_run():
    """Known run-to-run scatter of a key: five gravel runs, each generated with its own
    k ~ N(0.9, 0.15^2) (seeded), fitted for k; 40 draws.  The reported (jackknife over logs)
    interval must cover the mean 0.9 in at least 34 of 40 draws (95 % nominal: 38 expected, 34 is
    about 3 binomial sd below); the Jacobian's s^2 (J'WJ)^-1 interval, which sees only the
    within-run noise, covers it in fewer than 60 % (the correction is needed, and it is made)."""
    from test_calibrate import synthetic_mission

    truth = truth_params()
    hits = jacobian_hits = 0
    draws = 40
    for d in range(draws):
        rng = np.random.default_rng(100 + d)
        logs = [C.log_from_mission(synthetic_mission(
            f"l{j}", "gravel", 1000 * d + j, truth.with_values({"terrain.gravel.k_m_s2": 0.9 + 0.15 * rng.normal()}),
            n=300, noise_A=0.3)) for j in range(5)]
        cal = C.calibrate(truth, logs, ["terrain.gravel.k_m_s2"])
        lo, hi = cal.fit.ci95[0]
        hits += lo <= 0.9 <= hi
        v, se = cal.fit.values[0], cal.jacobian_std_error[0]
        jacobian_hits += v - 1.96 * se <= 0.9 <= v + 1.96 * se
    assert hits >= 34, (hits, jacobian_hits)
    assert jacobian_hits < 0.6 * draws, (hits, jacobian_hits)


# ------------------------------------------------------------------------------ weights: two sampling rates
def _drive(name: str, seed: int, dt: float, scale: float, params) -> C.Log:
    """A drive of :func:`test_calibrate.kinematics` at 0.15 s, re-sampled (linearly) at ``dt``;
    its currents the forward model's at that rate times ``scale`` (a run drawing more)."""
    t0, vl0, vr0 = kinematics(seed, 400)
    t = np.arange(0.0, t0[-1] + 1e-9, dt)
    vl, vr = np.interp(t, t0, vl0), np.interp(t, t0, vr0)
    ch = {"speed_left_m_s": vl, "speed_right_m_s": vr, "yaw_rate_rad_s": (vr - vl) / TRACK_M}
    kin = Mission(name, t, np.abs(0.5 * (vl + vr)), ["gravel"] * t.size, channels=ch)
    il, ir = C.side_currents_A(params, C.log_from_mission(kin, measured=False))
    m = Mission(name, t, np.abs(0.5 * (vl + vr)), ["gravel"] * t.size,
                channels={**ch, "current_left_A": scale * il, "current_right_A": scale * ir})
    return C.log_from_mission(m)


def test_the_same_drive_logged_at_two_sampling_rates_gives_the_same_fit_and_intervals():
    """Three gravel runs, one drawing 30 % more than the model (so the fit is a compromise that
    depends on how the runs are weighted).  The third run logged at 0.15 s or at 0.05 s (three times
    the samples) must weigh the same: each sample by its time cell.  Squaring the weights (or
    weighting samples equally) shifts the compromise toward the 0.05 s run's share: fails."""
    truth = truth_params()
    keys = ["terrain.gravel.k_m_s2", "terrain.gravel.b_m2_s3"]
    out = {}
    for dt in (0.15, 0.05):
        logs = [_drive("a", 1, 0.15, 1.0, truth), _drive("b", 2, 0.15, 1.0, truth), _drive("c", 3, dt, 1.3, truth)]
        out[dt] = C.calibrate(truth, logs, keys)
    slow, fast = out[0.15], out[0.05]
    # the two fits differ by the resampling of the model's own smoothing only: well under the
    # 0.05 s run's pull under squared weights (its weight per second would be a third)
    assert fast.fit.values == pytest.approx(slow.fit.values, rel=0.01), (slow.fit.values, fast.fit.values)
    assert fast.fit.ci95 == pytest.approx(slow.fit.ci95, rel=0.03, abs=1e-3)
    for name in ("gravel",):
        assert fast.intervals[name].log_bounds == pytest.approx(slow.intervals[name].log_bounds, abs=0.01)


# ------------------------------------------------------------------------------ issue 29
def test_calibrate_fits_one_free_key(tmp_path):
    """One --fit key (and so one free key in every cross-validation refit): scipy's bounded trf with
    LSMR raised IndexError on a one-column problem."""
    from cvtplan.parameters.params import to_toml

    logs = write_synthetic_logs(tmp_path, [("g1", "gravel"), ("g2", "gravel")], n=300)
    start = truth_params()
    (tmp_path / "truth.toml").write_text(to_toml(start.with_values({"terrain.gravel.k_m_s2": 1.3})))
    code, out, err = run(["calibrate", *logs, "--params", tmp_path / "truth.toml", "--fit", "terrain.gravel.k_m_s2",
                          "--out",
                          tmp_path / "out", "-q"])
    assert code == 0, err
    doc = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert list(doc["fit"]) == ["terrain.gravel.k_m_s2"]
    assert all(g["cv_predicted_charge_C"] is not None for g in doc["logs"])


def test_a_cross_validation_refit_with_one_free_key_fits():
    """Two keys, each of one terrain; the dirt run held out leaves dirt's key without information
    (held) and one free key in the refit: the same scipy IndexError before."""
    truth = truth_params()
    from test_calibrate import synthetic_mission
    logs = [C.log_from_mission(synthetic_mission(n, t, j, truth, n=300))
            for j, (n, t) in enumerate([("g1", "gravel"), ("g2", "gravel"), ("d1", "dirt")])]
    start = truth.with_values({"terrain.gravel.k_m_s2": 1.3, "terrain.dirt.k_m_s2": 0.8})
    cal = C.calibrate(start, logs, ["terrain.gravel.k_m_s2", "terrain.dirt.k_m_s2"])
    assert all(g.cv_predicted_charge_C is not None for g in cal.logs)


def test_a_current_beyond_the_physical_range_is_exit_2_with_line_column_and_range(tmp_path):
    """1e160 A is finite, and its square overflowed the fit (ValueError after numpy warnings)."""
    (log,) = write_synthetic_logs(tmp_path, [("g1", "gravel")], n=100)
    lines = log.read_text().splitlines()
    head = lines[0].split(",")
    col = head.index("current_left_A")
    cells = lines[5].split(",")
    cells[col] = "1e160"
    lines[5] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    code, out, err = run(["calibrate", log, "--params", HUSKY, "--fit", "terrain", "--out", tmp_path / "out"])
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{log}:6:{col + 1}" in err and "current_left_A" in err and "at most 10000 A in magnitude" in err, err
    assert "Traceback" not in err and "Warning" not in err and not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ BorealTC
@pytest.mark.slow
@pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)
def test_borealtc_intervals_cover_held_out_runs_and_are_stable_on_subsets(tmp_path):
    """The 26 BorealTC runs imported as the calibrate tests do, calibrated `--fit terrain` on
    husky.toml: the leave-one-out interval check is printed per terrain (coverage and median width),
    and on three seeded subsets of 20 runs every fitted key's 95 % interval overlaps the one fitted
    on all 26 (issue 26's stability test).  The acceptance figures (>= 80 % coverage, median width
    <= 60 %) depend on the model's accuracy, calib-model's part; they are printed, and coverage is
    asserted at 80 %."""
    paths = []
    for log in sorted(BOREALTC.glob("*.csv")):
        out = tmp_path / "missions" / f"{log.stem}.csv"
        code, _, err = run(["mission", "import", log, "--time-col", "time", "--speed-cols", "velL,velR",
                            "--current-cols", "curL,curR", "--track-width-m", TRACK_M, "--terrain",
                            log.stem.split("-pro")[0], "--out", out, "-q"])
        assert code == 0, err
        paths.append(out)

    def calibrated(subset, name):
        code, out, err = run(["calibrate", *subset, "--params", HUSKY, "--fit", "terrain", "--out", tmp_path / name,
                              "-q"])
        assert code == 0, err
        return json.loads((tmp_path / name / "calibration.json").read_text()), out

    full, out = calibrated(paths, "all")
    print("\n" + out.split("Interval check")[1] if "Interval check" in out else out)
    rows = {r["terrain"]: r for r in full["interval_check"]}
    assert rows["all"]["inside"] >= 0.8 * rows["all"]["runs"], rows
    rng = np.random.default_rng(26)
    for k in range(3):
        subset = sorted(rng.choice(len(paths), 20, replace=False).tolist())
        part, _ = calibrated([paths[i] for i in subset], f"sub{k}")
        for key, v in part["fit"].items():
            lo, hi = v["ci95"]
            flo, fhi = full["fit"][key]["ci95"]
            assert lo <= fhi and flo <= hi, (k, key, v, full["fit"][key])


def test_calibrate_reports_the_interval_check_and_writes_the_model(tmp_path):
    """Six synthetic logs, each drawing its own factor of the model's current (run-to-run scatter
    of 10 % in ln charge): calibration.json's prediction_model is the interval on ln charge that
    prediction_interval gives as measured / predicted - 1, interval_check counts every log, and
    stdout prints the check."""
    rng = np.random.default_rng(7)
    logs = []
    for j, (name, terrain) in enumerate([("g1", "gravel"), ("g2", "gravel"), ("g3", "gravel"),
                                         ("d1", "dirt"), ("d2", "dirt"), ("d3", "dirt")]):
        logs += write_synthetic_logs(tmp_path, [(name, terrain)], seed=j, n=300, scale=math.exp(0.1 * rng.normal()))
    code, out, err = run(["calibrate", *logs, "--params", HUSKY, "--fit", "terrain", "--out", tmp_path / "out", "-q"])
    assert code == 0, err
    doc = json.loads((tmp_path / "out" / "calibration.json").read_text())
    for terrain, iv in doc["prediction_interval"].items():
        m = doc["prediction_model"][terrain]
        assert iv["relative"] == pytest.approx([math.expm1(m["log_center"] - m["log_half_width"]),
                                                math.expm1(m["log_center"] + m["log_half_width"])], rel=1e-9)
        assert -1 < iv["relative"][0] < iv["relative"][1] and m["df"] >= 2
    rows = {r["terrain"]: r for r in doc["interval_check"]}
    assert rows["all"]["runs"] == 6 and rows["gravel"]["runs"] == rows["dirt"]["runs"] == 3
    assert "Interval check" in out and "delete-one-log jackknife" in out

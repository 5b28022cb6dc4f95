"""The statistics of a calibration (docs/calibrate.md, "Intervals: method and assumptions"):
prediction intervals of a new run's charge from a random-effects model of the held-out log
charge ratios, parameter covariances from the leave-one-log-out refits (a delete-one-log
jackknife), and their leave-one-out check.  Pure computation, no parameters or files.

**Prediction interval.**  For each log j of terrain i with a held-out prediction, the log
charge ratio y = ln(measured / predicted).  The model (a one-way random-effects model with
per-terrain scales):

    y_ij = mu_i + e_ij,   e_ij ~ N(0, sigma_i^2),   mu_i ~ N(mu, tau^2).

*Scales*, shrunk toward a pooled one (Smyth 2004, "Linear models and empirical Bayes methods
for assessing differential expression in microarray experiments", Stat. Appl. Genet. Mol.
Biol. 3(1), art. 3: the moderated variance): terrain i's sample variance s_i^2 on d_i = n_i - 1
degrees of freedom is combined with a prior s0_i^2 on d0_i degrees of freedom,

    s~_i^2 = (d0_i s0_i^2 + d_i s_i^2) / (d0_i + d_i),   df_i = d0_i + d_i,

where s0_i^2 is the pooled variance of the *other* terrains (so a terrain's own runs are not
counted twice) and d0_i = min(d0, their degrees of freedom), d0 from Smyth's moment estimate
on the spread of ln s_i^2 (infinite, i.e. full pooling, when the s_i^2 spread no more than
chi-square sampling explains, or when fewer than two terrains have two runs).

*Means*, shrunk toward the mean of all terrains (the normal-normal empirical Bayes estimate,
Morris 1983, JASA 78:47-55; tau^2 by the method of moments of DerSimonian & Laird 1986):
with v_i = s~_i^2 / n_i, B_i = v_i / (v_i + tau^2), m_i = (1 - B_i) ybar_i + B_i mu^ and the
variance of m_i, V_i = (1 - B_i) v_i + B_i^2 / sum_j 1 / (v_j + tau^2).

*Interval* of a new run's y:  m_i +- t(0.975, df_i) sqrt(s~_i^2 + V_i); its charge is
predicted x exp(that), never 0 or below.  With tau^2 infinite (one terrain) and no pooling
this is the textbook ybar +- t(n - 1) s sqrt(1 + 1/n).  Assumptions: the log ratios are normal
and independent between runs; tau^2 and d0 are taken as known (their own uncertainty is not
propagated); a terrain with one run borrows the scale of the others.

**Parameter covariance.**  The delete-one-log jackknife (Cameron & Miller 2015, "A
practitioner's guide to cluster-robust inference", J. Human Resources 50(2), the CV3
estimator): with theta the fit on every log and theta_(g) the refit without log g,

    C_ab = sqrt(c_a c_b) sum_g (theta_(g) - theta)_a (theta_(g) - theta)_b,  c = (G - 1) / G,

G_a the number of logs that inform key a.  A log is the resampling block, so the correlation of
the residuals within a log (seconds of model misfit) and the run-to-run scatter of the keys
are both in it, which the Jacobian's s^2 (J'WJ)^-1 leaves out.  Intervals: t(0.975, G_a - 1).
A key informed by fewer than two logs has no such interval (its run-to-run scatter is unseen).
calibrate adds the Jacobian's covariance to it (:func:`cvtplan.ocp.studies.calibrate.jackknifed`):
a floor for a key whose refits all stay at a bound, where the jackknife sees no spread.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Confidence level of every interval.
LEVEL = 0.95
#: What calibration.json's ``method.prediction_interval`` says.
INTERVAL_METHOD = ("random-effects model of the held-out log charge ratios y = ln(measured / predicted): per-terrain "
                   "scales moderated toward the other terrains' pooled scale (Smyth 2004), means shrunk toward the "
                   "mean of all terrains (empirical Bayes); a new run's charge is predicted x exp(m +- t(0.975, df) "
                   "sqrt(s^2 + V))")
#: What calibration.json's ``method.parameter_intervals`` says.
PARAMETER_METHOD = ("delete-one-log jackknife of the leave-one-log-out refits (the log is the block: within-log "
                    "autocorrelation and run-to-run scatter included), t(0.975, G - 1) with G the logs informing the "
                    "key, plus the Jacobian's s^2 (J'WJ)^-1 (a floor where every refit stays at a bound); a key "
                    "informed by fewer than 2 logs gets its accepted range")


def t_quantile(df: float) -> float:
    """The two-sided :data:`LEVEL` quantile of Student's t (the normal one for infinite df)."""
    from scipy import stats

    if not math.isfinite(df):
        return float(stats.norm.ppf(0.5 + LEVEL / 2))
    return float(stats.t.ppf(0.5 + LEVEL / 2, df))


def _trigamma_inverse(x: float) -> float:
    """y with trigamma(y) = x (Newton's method as in Smyth 2004's limma)."""
    from scipy.special import polygamma

    if x > 1e7:
        return 1.0 / math.sqrt(x)
    if x < 1e-6:
        return 1.0 / x
    y = 0.5 + 1.0 / x
    for _ in range(60):
        tri = float(polygamma(1, y))
        step = tri * (1.0 - tri / x) / float(polygamma(2, y))
        y += step
        if -step / y < 1e-8:
            break
    return y


def prior_df(variances: Sequence[float], dfs: Sequence[int]) -> float:
    """Smyth's (2004) moment estimate of the prior degrees of freedom d0 of the scales, from
    sample variances on ``dfs`` degrees of freedom (infinite: no spread beyond chi-square
    sampling, or fewer than two variances)."""
    from scipy.special import digamma, polygamma

    s2 = np.asarray(variances, float)
    d = np.asarray(dfs, float)
    ok = (d >= 1) & (s2 > 0) & np.isfinite(s2)
    s2, d = s2[ok], d[ok]
    if s2.size < 2:
        return math.inf
    e = np.log(s2) - digamma(d / 2) + np.log(d / 2)
    evar = float(np.sum((e - e.mean()) ** 2) / (e.size - 1) - np.mean(polygamma(1, d / 2)))
    if evar <= 0:
        return math.inf
    return 2.0 * _trigamma_inverse(evar)


@dataclass(frozen=True)
class Interval:
    """A terrain's prediction interval of a new run's charge: ``log_center`` +- ``log_half`` on
    y = ln(measured / predicted), i.e. measured in predicted x exp([lo, hi]).

    ``relative`` = exp([lo, hi]) - 1 (above -1: never a charge of 0); ``logs``: the terrain's
    runs; ``scale``: the moderated run-to-run sd s~ of y; ``df``: the degrees of freedom of the
    t quantile; ``mean``/``sd``: ybar and the raw sd of the terrain's own runs (NaN when unknown).
    """

    terrain: str
    relative: tuple[float, float]
    logs: int
    mean: float = math.nan
    sd: float = math.nan
    log_center: float = math.nan
    log_half: float = math.nan
    scale: float = math.nan
    df: float = math.nan

    @property
    def log_bounds(self) -> tuple[float, float]:
        if math.isfinite(self.log_center) and math.isfinite(self.log_half):
            return (self.log_center - self.log_half, self.log_center + self.log_half)
        lo = math.log1p(self.relative[0]) if self.relative[0] > -1.0 else -math.inf
        return (lo, math.log1p(self.relative[1]))

    def charge_interval_C(self, predicted_C: float) -> tuple[float, float]:
        """Where the measured charge of a new log is expected, given its prediction (C)."""
        a, b = predicted_C * (1.0 + self.relative[0]), predicted_C * (1.0 + self.relative[1])
        return (min(a, b), max(a, b))

    @property
    def width(self) -> float:
        """The interval's width as a share of the prediction (exp(hi) - exp(lo))."""
        return self.relative[1] - self.relative[0]

    def to_dict(self) -> dict:
        """calibration.json's ``prediction_interval.TERRAIN`` (the contract's two fields)."""
        return {"relative": [float(self.relative[0]), float(self.relative[1])], "logs": self.logs}

    def model_dict(self) -> dict:
        """calibration.json's ``prediction_model.TERRAIN``: the interval on y = ln(measured /
        predicted), its run-to-run scale and degrees of freedom (df null: infinite)."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {"log_center": num(self.log_center), "log_half_width": num(self.log_half), "scale": num(self.scale),
                "df": num(self.df)}


def log_ratios(pairs: Sequence[tuple[str, float, float]]) -> dict[str, list[float]]:
    """terrain -> the log charge ratios ln(measured / predicted) of its logs, from (terrain,
    measured C, predicted C) (a pair without a positive finite ratio is left out)."""
    out: dict[str, list[float]] = {}
    for terrain, measured, predicted in pairs:
        out.setdefault(terrain, [])
        if (measured is not None and predicted is not None and math.isfinite(measured) and math.isfinite(predicted)
                and measured > 0 and predicted > 0):
            out[terrain].append(math.log(measured / predicted))
    return out


def random_effects_intervals(ratios: dict[str, Sequence[float]]) -> dict[str, Interval | None]:
    """Each terrain's prediction interval (module docstring) from ``ratios``: terrain -> the
    log charge ratios of its runs.  None for every terrain when no terrain has two runs (no
    run-to-run scale can be estimated).  A terrain without runs (an empty list) gets the
    interval of a new terrain: centre mu^, variance s_pooled^2 + tau^2 + var(mu^), t on the pooled
    degrees of freedom (None when tau^2 cannot be estimated: fewer than 2 terrains with runs)."""
    names = list(ratios)
    y = {t: np.asarray(list(ratios[t]), float) for t in names}
    n = {t: y[t].size for t in names}
    d = {t: max(n[t] - 1, 0) for t in names}
    s2 = {t: float(np.var(y[t], ddof=1)) if n[t] >= 2 else math.nan for t in names}
    total_df = sum(d.values())
    if total_df < 1:
        return dict.fromkeys(names)
    d0 = prior_df([s2[t] for t in names if d[t] >= 1], [d[t] for t in names if d[t] >= 1])
    ss = {t: d[t] * s2[t] if d[t] else 0.0 for t in names}
    scale2, df = {}, {}
    for t in names:
        if n[t] == 0:
            continue
        other_df = total_df - d[t]
        if other_df < 1:
            scale2[t], df[t] = s2[t], float(d[t])
            continue
        s0 = (sum(ss.values()) - ss[t]) / other_df
        w0 = min(d0, float(other_df))
        scale2[t] = (w0 * s0 + ss[t]) / (w0 + d[t])
        df[t] = w0 + d[t]
    live = [t for t in names if n[t] > 0]
    ybar = {t: float(y[t].mean()) for t in live}
    v = {t: scale2[t] / n[t] for t in live}
    tau2 = math.inf
    if len(live) >= 2:
        w = np.array([1.0 / max(v[t], 1e-300) for t in live])
        yb = np.array([ybar[t] for t in live])
        mw = float(w @ yb / w.sum())
        q = float(w @ (yb - mw) ** 2)
        denom = float(w.sum() - (w @ w) / w.sum())
        tau2 = max(0.0, (q - (len(live) - 1)) / denom) if denom > 0 else math.inf
    out: dict[str, Interval | None] = dict.fromkeys(names)
    if math.isfinite(tau2):
        W = np.array([1.0 / (v[t] + tau2) for t in live])
        mu = float(W @ np.array([ybar[t] for t in live]) / W.sum())
        var_mu = 1.0 / float(W.sum())
    if math.isfinite(tau2):
        # a terrain without runs of its own (a new terrain): the mean of all terrains, the
        # between-terrain variance tau^2 on top of the pooled within-terrain scale (total_df df)
        pooled = sum(ss.values()) / total_df
        for t in names:
            if n[t] == 0:
                half = t_quantile(total_df) * math.sqrt(pooled + tau2 + var_mu)
                out[t] = Interval(t, (math.expm1(max(mu - half, -700.0)), math.expm1(min(mu + half, 700.0))), 0,
                                  log_center=mu, log_half=half, scale=math.sqrt(pooled), df=float(total_df))
    for t in live:
        if math.isfinite(tau2):
            B = v[t] / (v[t] + tau2) if v[t] + tau2 > 0 else 1.0
            m = (1.0 - B) * ybar[t] + B * mu
            V = (1.0 - B) * v[t] + B * B * var_mu
        else:
            m, V = ybar[t], v[t]
        half = t_quantile(df[t]) * math.sqrt(scale2[t] + V)
        # exp(700) is near the float range's end: an interval that wide says "unbounded"
        out[t] = Interval(t, (math.expm1(max(m - half, -700.0)), math.expm1(min(m + half, 700.0))), n[t], mean=ybar[t],
                          sd=math.sqrt(s2[t]) if n[t] >= 2 else math.nan, log_center=m, log_half=half,
                          scale=math.sqrt(scale2[t]), df=df[t])
    return out


@dataclass(frozen=True)
class CoverageRow:
    """The leave-one-out check of one terrain's intervals: each run's interval built from the
    other runs' ratios, and whether the run falls inside."""

    terrain: str
    runs: int
    inside: int
    median_width: float      # exp(hi) - exp(lo), a share of the prediction

    def to_dict(self) -> dict:
        return {"terrain": self.terrain, "runs": self.runs, "inside": self.inside,
                "median_width": None if not math.isfinite(self.median_width) else self.median_width}


def leave_one_out_coverage(ratios: dict[str, Sequence[float]]) -> list[CoverageRow]:
    """Per terrain (and "all"), how many runs fall inside the interval built without them
    (:func:`random_effects_intervals` on the other runs' ratios) and the median width."""
    rows: list[CoverageRow] = []
    hits_all, widths_all = 0, []
    for t in ratios:
        hits, widths = 0, []
        for j, yj in enumerate(ratios[t]):
            rest = {u: (list(ratios[u][:j]) + list(ratios[u][j + 1:]) if u == t else list(ratios[u])) for u in ratios}
            iv = random_effects_intervals(rest).get(t)
            if iv is None:
                continue
            lo, hi = iv.log_bounds
            hits += lo <= yj <= hi
            widths.append(iv.width)
        rows.append(CoverageRow(t, len(widths), hits, float(np.median(widths)) if widths else math.nan))
        hits_all += hits
        widths_all += widths
    rows.append(CoverageRow("all", len(widths_all), hits_all,
                            float(np.median(widths_all)) if widths_all else math.nan))
    return rows


def jackknife_covariance(full: np.ndarray, refits: Sequence[np.ndarray | None],
                         informing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(covariance, logs per key): the delete-one-log jackknife (module docstring) of the fit
    ``full`` (keys) from ``refits`` (one per log, the keys refitted without it; None where no
    refit was made) and ``informing`` (logs x keys, True where the log informs the key).
    Rows and columns of keys informed by fewer than 2 refitted logs are NaN."""
    full = np.asarray(full, float)
    p = full.size
    used = [g for g, r in enumerate(refits) if r is not None]
    G = np.array([int(np.sum(informing[used, a])) for a in range(p)])
    cov = np.full((p, p), np.nan)
    if not used:
        return cov, G
    dev = np.array([np.asarray(refits[g], float) - full for g in used])
    # a log that does not inform a key cannot move it but through the other keys: kept
    c = np.where(G >= 2, (G - 1) / np.maximum(G, 1), np.nan)
    raw = dev.T @ dev
    cov = np.sqrt(np.outer(c, c)) * raw
    return cov, G


def jackknife_intervals(values: np.ndarray, cov: np.ndarray, G: np.ndarray, lb: np.ndarray,
                        ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ci95 keys x 2, standard errors): values +- t(0.975, G - 1) se, clipped to [lb, ub]; the
    accepted range where a key has no jackknife variance."""
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    ci = np.column_stack([lb, ub]).astype(float)
    for a in range(values.size):
        if G[a] >= 2 and math.isfinite(se[a]):
            h = t_quantile(G[a] - 1) * se[a]
            ci[a] = (max(values[a] - h, lb[a]), min(values[a] + h, ub[a]))
    return ci, se

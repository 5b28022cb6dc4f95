"""The paper's claims, each with its paper value and its tolerance, recomputed from a
:class:`~ocp.studies.reproduce.Study` (the ``reproduce`` command, docs/outputs.md).

Each claim is a small function registered with :func:`claim`; it receives the study and
returns ``(computed, assumption[, details])`` (``computed = None`` would mark it pending;
none is).  Adding a claim is adding one function.  :func:`run_claims` evaluates them in
registration order and judges each against its stated tolerance; :func:`judge` is the
tolerance test, :func:`claims_outside_tolerance` what ``reproduce --strict`` rejects.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cvtplan.messages.errors import InfeasibleError
from cvtplan.ocp.studies import effective as EF
from cvtplan.ocp.studies.reproduce import (
    EOD_MISSION,
    FIG5_PAPER_PERCENT,
    LOW_SPEED_REFERENCE_M_S,
    PEAK_BAND_EFFICIENCY,
    RATIO_EXACT_TOL,
    REMOVAL_RULE,
    REMOVAL_RULES,
    REMOVAL_TEXT,
    SHARE_GRID_POINTS,
    Study,
    batteries_removed,
)


def format_number(x: float | None, digits: int = 4, fixed: bool = False) -> str:
    """A number for the report: ``digits`` significant (or, ``fixed``, decimal) digits; a
    dash for None or a non-finite value."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}f}" if fixed else f"{x:.{digits}g}"
    return str(x)


@dataclass(frozen=True)
class ClaimSpec:
    id: str
    paper: float
    unit: str
    tolerance: float
    tolerance_kind: str  # "relative" or "absolute"
    compute: Callable[[Study], tuple]


@dataclass(frozen=True)
class Claim:
    """One paper claim and its recomputation; ``status`` is pass, fail or pending."""

    id: str
    paper: float
    computed: float | None
    unit: str
    assumption: str
    tolerance: float
    tolerance_kind: str
    status: str
    details: dict = field(default_factory=dict)

    @property
    def relative_difference(self) -> float | None:
        if self.computed is None or self.paper == 0:
            return None
        return (self.computed - self.paper) / abs(self.paper)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["relative_difference"] = self.relative_difference
        return d


#: The registered claims, in report order.
CLAIMS: list[ClaimSpec] = []


def claim(id: str, paper: float, unit: str, tolerance: float, tolerance_kind: str = "relative") -> Callable[[Callable[[Study], tuple]], Callable[[Study], tuple]]:
    """Register ``fn(study) -> (computed, assumption[, details])`` as the claim ``id``."""
    if tolerance_kind not in ("relative", "absolute"):
        raise ValueError(tolerance_kind)

    def deco(fn):
        if any(c.id == id for c in CLAIMS):
            raise ValueError(f"claim {id!r} registered twice")
        CLAIMS.append(ClaimSpec(id, paper, unit, tolerance, tolerance_kind, fn))
        return fn
    return deco


def judge(spec: ClaimSpec, computed: float | None) -> str:
    if computed is None:
        return "pending"
    if not math.isfinite(computed):
        return "fail"
    err = abs(computed - spec.paper)
    if spec.tolerance_kind == "relative":
        err /= abs(spec.paper)
    return "pass" if err <= spec.tolerance else "fail"


def run_claims(study: Study, specs: list[ClaimSpec] | None = None) -> list[Claim]:
    out = []
    for spec in (CLAIMS if specs is None else specs):
        study.log(f"claim {spec.id}")
        res = spec.compute(study)
        computed, assumption = res[0], res[1]
        details = res[2] if len(res) > 2 else {}
        computed = None if computed is None else float(computed)
        out.append(Claim(spec.id, spec.paper, computed, spec.unit, assumption, spec.tolerance,
                         spec.tolerance_kind, judge(spec, computed), details))
    return out


def claims_outside_tolerance(doc: dict) -> list[dict]:
    """The claims of a ``reproduction.json`` document that ``reproduce --strict`` rejects:
    every claim whose status is not ``pass`` (outside its tolerance, or not computed)."""
    return [c for c in doc["claims"] if c["status"] != "pass"]


def strict_summary(claims: list[dict]) -> str:
    """One line naming each rejected claim with its paper value, computed value and tolerance."""
    def one(c):
        computed = "not computed" if c["computed"] is None else f"{c['computed']:.5g}"
        tol = (f"{100 * c['tolerance']:g} % relative" if c["tolerance_kind"] == "relative"
               else f"+-{c['tolerance']:g} {c['unit']}")
        return f"{c['id']} = {computed} (paper {c['paper']:g}, tolerance {tol})"
    n = len(claims)
    return (f"{n} claim{'s' if n != 1 else ''} outside {'their' if n != 1 else 'its'} tolerance: "
            + "; ".join(one(c) for c in claims))


def _table3_claim(key: str, symbol: str):
    def compute(study: Study):
        d = study.direct
        given = study.params.motor.is_given or (key == "fixed_gear_ratio"
                                                and study.params.fixed_gear.ratio is not None)
        how = ("given in the parameter file, not sized" if given else
               f"sizing loop fixed point after {d.sizing.iteration_count} iterations "
               f"(P_req = {d.sizing.required_power_W:.1f} W per motor)")
        return (study.table3()[key],
                f"{symbol} of the direct-drive robot, {how}; settings: {study.settings_text()}")
    return compute


for _key, _paper, _unit, _sym in (
    ("no_load_speed_rad_s", 714.0, "rad/s", "omega_0 from eq. (21)"),
    ("no_load_current_A", 1.04, "A", "I_0 from eq. (19)"),
    ("armature_resistance_ohm", 0.17, "ohm", "R_a from eq. (20)"),
    ("motor_constant_Nm_per_A", 0.039, "N m/A", "K from eq. (18)"),
    ("fixed_gear_ratio", 27.0, "1", "GR_F from eqs. (22)-(23)"),
):
    claim(f"table3.{_key}", _paper, _unit, 0.05)(_table3_claim(_key, _sym))


@claim("fig2.crossover_speed_m_s", 0.5, "m/s", 0.2, "absolute")
def _crossover(study: Study):
    x = study.crossover_m_s
    where = f"on {study.terrain.name}"
    if x is None:
        return (math.nan, f"no speed below the direct top speed where the CVT powertrain "
                          f"efficiency falls below the direct drive's ({where})")
    return (x, f"first speed where CVT and direct-drive powertrain efficiency (track power / "
               f"battery power) are equal, CVT better below, {where}; Brent's method on the "
               f"difference between grid brackets; all sign changes below the direct top speed: "
               + ", ".join(f"{r:.4f}" for r in study.crossovers_m_s) + " m/s",
            {"crossovers_m_s": study.crossovers_m_s})


@claim("fig3.max_speed_gain_percent", 20.0, "%", 5.0, "absolute")
def _speed_gain(study: Study):
    vd, vc = study.top_speeds_m_s
    m = study.cvt.motor
    if vd <= 0:
        return (math.nan, f"the direct-drive robot has no feasible steady speed on "
                          f"{study.terrain.name}: no gain can be formed (CVT top speed {vc:.4f} m/s)",
                {"top_speed_direct_m_s": vd, "top_speed_cvt_m_s": vc})
    limits = f"V <= V_max = {m.max_voltage_V:g} V"
    if math.isfinite(m.max_current_A):
        limits += f", I <= {m.max_current_A:g} A"
    return (study.max_speed_gain_percent,
            f"top speed = highest steady speed on {study.terrain.name} with {limits}; "
            f"direct {vd:.4f} m/s (fixed ratio), CVT {vc:.4f} m/s (ratio down to "
            f"{study.params.cvt.ratio_min:g}); gain = v_cvt / v_direct - 1",
            {"top_speed_direct_m_s": vd, "top_speed_cvt_m_s": vc})


@claim("fig3.motor_peak_efficiency_speed_share_percent", 85.0, "%", 5.0, "absolute")
def _peak_share(study: Study):
    s = study.peak_share("cvt")
    sd = study.peak_share("direct")
    lo, hi = s["range_m_s"]
    return (s["share_percent"],
            f"share of the speed range [{lo:g}, {hi:.4f}] m/s (standstill to the CVT top speed, "
            f"on {study.terrain.name}) where the CVT robot's motor efficiency is within "
            f"{100 * PEAK_BAND_EFFICIENCY:g} percentage point of its maximum over that range "
            f"({100 * s['peak_efficiency']:.2f} %), on a uniform grid of {SHARE_GRID_POINTS} "
            f"speeds; the direct-drive motor is in the same band over {sd['share_percent']:.1f} % "
            "of that range",
            {"peak_motor_efficiency": s["peak_efficiency"], "speed_range_m_s": [lo, hi],
             "direct_share_percent": sd["share_percent"]})


@claim("fig4.low_speed_ratio", 2.0, "1", 1e-6, "absolute")
def _low_ratio(study: Study):
    r = study.cvt_ratio_at(LOW_SPEED_REFERENCE_M_S)
    b = study.ratio_max_band
    band = (f"the ratio equals ratio_max = {study.params.cvt.ratio_max:g} (to {RATIO_EXACT_TOL:g}) "
            f"from {b.start_m_s:.4f} to {b.end_m_s:.4f} m/s" if b else
            "the ratio never reaches ratio_max")
    return (r, f"optimal CVT ratio at {LOW_SPEED_REFERENCE_M_S} m/s (the paper's low-speed "
               f"reference, Fig. 5) on {study.terrain.name}; {band}; below "
               f"{study.params.robot.standstill_speed_m_s:g} m/s the motors are off",
            {"band_m_s": [b.start_m_s, b.end_m_s] if b else None})


@claim("fig4.plateau_ratio", 1.0, "1", 1e-6, "absolute")
def _plateau(study: Study):
    b = study.plateau
    if b is None:
        return (math.nan, "the optimal ratio never equals 1 exactly while moving")
    mid = 0.5 * (b.start_m_s + b.end_m_s)
    c = study.curves
    inside = (c.speeds_m_s >= b.start_m_s) & (c.speeds_m_s <= b.end_m_s)
    dev = float(np.max(np.abs(c.cvt["cvt_ratio"][inside] - 1.0))) if inside.any() else 0.0
    return (study.cvt_ratio_at(mid),
            f"optimal CVT ratio at the middle of its plateau; the ratio is exactly 1 from "
            f"{b.start_m_s:.4f} to {b.end_m_s:.4f} m/s on {study.terrain.name} (largest "
            f"|ratio - 1| on the grid inside: {dev:.1e}); the paper has the ratio below 1 above "
            "1.6 m/s",
            {"plateau_m_s": [b.start_m_s, b.end_m_s], "max_deviation": dev})


def _histogram_text(h) -> str:
    e = h.bin_edges_m_s
    bins = ", ".join(f"{a:g}-{b:g} m/s {p:g} %" for a, b, p in zip(e, e[1:], h.percents, strict=False))
    return f"standstill {h.standstill_percent:g} %, {bins}"


def _effective_assumption(study: Study, name: str) -> str:
    r = study.effective[name]
    other = study.effective["cvt" if name == "direct" else "direct"]
    checks = study.effective_cross_checks[name]
    undrivable = (f"; {100 * r.undrivable_share:.2f} % of the mission time is above this robot's "
                  "top speed and counts with efficiency 0" if r.undrivable_share > 0 else
                  "; every bin is below this robot's top speed")
    return (f"eq. (27) eta_o = sum_k eta_k T_k for the {'direct-drive' if name == 'direct' else 'CVT'} "
            f"robot of Fig. 2 on {study.terrain.name} (the other robot: "
            f"{other.effective_efficiency:.4f}); eta_k = mean of the Fig. 2 powertrain efficiency "
            f"over the speeds of bin k (midpoint rule, {EF.POINTS_PER_BIN} points per bin), 0 at "
            f"standstill as the paper assumes, 0 above the top speed{undrivable}. T_k from the "
            f"ASSUMED Fig. 8 histogram of the built-in mission {EOD_MISSION!r} "
            f"(missions.EOD_PAPER_HISTOGRAM; the paper gives no numbers): "
            f"{_histogram_text(study.eod_histogram)}. The missions package chose these shares "
            "(its note says so) for eq. (27) to give about 23 % and 29 % with these curves: the "
            "agreement with the paper is by construction, not a test of the model. Cross-checks: "
            "the histogram measured from the synthesised mission gives "
            f"{checks['measured_histogram']:.4f}, the time average of the efficiency along the "
            f"mission's own samples {checks['mission_time_average']:.4f}")


@claim("fig5.offset_recovered_percent", FIG5_PAPER_PERCENT, "%", 5.0, "absolute")
def _offset_recovered(study: Study):
    p = study.params
    try:
        r = study.constant_mass(REMOVAL_RULE)
    except InfeasibleError as e:
        return (math.nan, f"constant mass at {LOW_SPEED_REFERENCE_M_S} m/s: {e}")
    if r is None:
        return (math.nan, f"battery.count = {p.battery.count} is not more than the "
                          f"{batteries_removed(p, REMOVAL_RULE):.2f} batteries the CVT mass "
                          "replaces: the constant-mass CVT robot has no pack left")
    others = {rule: study.constant_mass(rule) for rule in REMOVAL_RULES if rule != REMOVAL_RULE}
    n36 = study.count_for_paper_share(REMOVAL_RULE)
    others_text = "; ".join(
        f"{REMOVAL_TEXT[rule]} ({o.removed_batteries:g} removed): "
        + ("no pack left" if o is None else f"{o.recovered_percent:.1f} %")
        for rule, o in others.items())
    h = 1 / 3600
    return (r.recovered_percent,
            f"constant mass at {LOW_SPEED_REFERENCE_M_S} m/s on {study.terrain.name}: the CVT robot "
            f"carries {p.robot.motor_count} x {p.cvt.mass_kg:g} kg of CVTs and, to keep the direct "
            f"robot's total mass ({study.direct.mass_kg:.2f} kg), {r.removed_batteries:.3f} of its "
            f"battery.count = {p.battery.count} batteries ({p.battery.unit_mass_kg:g} kg each) are "
            f"removed ({REMOVAL_TEXT[REMOVAL_RULE]}; the paper gives no count, {p.battery.count} is "
            "the preset's choice). Both packs discharge in the Peukert rate form dE/dt = P_R "
            "(P/P_R)^N with each pack's own rated power P_R = count V C / R "
            f"(direct {r.direct.rated_power_W:.1f} W, CVT {r.cvt.rated_power_W:.1f} W) at the steady "
            f"battery power (direct {r.direct.battery_power_W:.2f} W, CVT {r.cvt.battery_power_W:.2f} W, "
            "both sharing the direct robot's motor and gear); the CVT pack is empty after "
            f"{r.cvt.empty_time_s * h:.2f} h, the direct pack after {r.direct.empty_time_s * h:.2f} h. "
            "Recovered share = (state-of-charge energy the direct robot draws in the CVT pack's "
            "lifetime - the CVT pack's energy) / (nominal energy of the removed batteries) = "
            f"{r.recovered_J / 1e6:.3f} MJ / {r.offset_J / 1e6:.3f} MJ, i.e. the part of the initial "
            "gap between the packs closed when the CVT pack is empty. With electrical energy "
            f"(integral of P) instead: {r.recovered_electrical_percent:.1f} %. Other removal rules: "
            f"{others_text}. The share grows with the pack: "
            + (f"{FIG5_PAPER_PERCENT:g} % needs {n36:.2f} batteries" if n36 is not None else
               f"no count up to 1000 gives {FIG5_PAPER_PERCENT:g} %")
            + " (table in reproduction.md)",
            {"runs": {rule: (None if (o := study.constant_mass(rule)) is None else o.to_dict())
                      for rule in REMOVAL_RULES},
             "count_table": study.count_table,
             "count_for_paper_share": {rule: study.count_for_paper_share(rule) for rule in REMOVAL_RULES}})


@claim("sec5.effective_efficiency_direct", 0.23, "1", 0.03, "absolute")
def _effective_direct(study: Study):
    return (study.effective["direct"].effective_efficiency, _effective_assumption(study, "direct"),
            {**study.effective["direct"].to_dict(), "cross_checks": study.effective_cross_checks["direct"]})


@claim("sec5.effective_efficiency_cvt", 0.29, "1", 0.03, "absolute")
def _effective_cvt(study: Study):
    return (study.effective["cvt"].effective_efficiency, _effective_assumption(study, "cvt"),
            {**study.effective["cvt"].to_dict(), "cross_checks": study.effective_cross_checks["cvt"]})


@claim("sec5.effective_efficiency_gain_percent", 25.0, "%", 5.0, "absolute")
def _effective_gain(study: Study):
    d, c = (study.effective[k].effective_efficiency for k in ("direct", "cvt"))
    return (study.effective_gain_percent,
            f"relative improvement of the effective efficiency, eta_o,CVT / eta_o,direct - 1 = "
            f"{c:.4f} / {d:.4f} - 1 (the paper's 0.29 / 0.23 - 1 is 26 %, 'roughly 25 %'); same "
            f"assumed histogram as sec5.effective_efficiency_direct, so likewise by construction")


@claim("fig7.crossover_speed_m_s", 0.5, "m/s", 0.2, "absolute")
def _added_mass_crossover(study: Study):
    a = study.added_mass
    x = a.power_crossover_m_s
    d, c = a.direct, a.cvt
    setting = (f"added mass (sizing.cvt_motor = resized): the CVT robot is re-sized by eqs. (17)-(26) "
               f"with its {study.params.robot.motor_count} x {study.params.cvt.mass_kg:g} kg of CVTs: "
               f"{c.mass_kg:.2f} kg against {d.mass_kg:.2f} kg, P_req {c.sizing.required_power_W:.1f} W "
               f"against {d.sizing.required_power_W:.1f} W per motor, on {a.terrain.name}")
    if x is None:
        return (math.nan, f"{setting}; no speed below the direct top speed where the CVT robot "
                          "starts needing more power into its motors")
    return (x, f"{setting}; first speed where both need the same power into the motors (n V I, "
               "eq. 12; Fig. 7), CVT lower below; Brent's method between grid brackets; all "
               "crossings below the direct top speed: "
               + ", ".join(f"{r:.4f}" for r in a.power_crossovers_m_s)
               + " m/s; the powertrain efficiencies (Fig. 2 measure) of this pair cross at "
               + format_number(a.crossover_m_s, 4, True) + " m/s",
            {"crossovers_m_s": a.power_crossovers_m_s, "efficiency_crossover_m_s": a.crossover_m_s,
             "mass_kg": {"direct": d.mass_kg, "cvt": c.mass_kg},
             "required_power_W": {"direct": d.sizing.required_power_W, "cvt": c.sizing.required_power_W},
             "top_speed_m_s": dict(zip(("direct", "cvt"), a.top_speeds_m_s, strict=True))})


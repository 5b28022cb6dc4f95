"""The ``reproduce`` outputs composed: the figures by file name, the ``reproduction.json``
document and the ``reproduction.md`` report (:func:`reproduction`); nothing is written here
(the command, :func:`cvtplan.cli.core_commands.reproduce_command`, writes them all or none).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cvtplan.messages.errors import InfeasibleError
from cvtplan.ocp.studies import effective as EF
from cvtplan.ocp.studies.claims import Claim, format_number, run_claims
from cvtplan.ocp.studies.reproduce import (
    EOD_MISSION,
    FIG5_PAPER_PERCENT,
    LOW_SPEED_REFERENCE_M_S,
    REMOVAL_RULE,
    REMOVAL_RULES,
    REMOVAL_TEXT,
    Study,
    batteries_removed,
)
from cvtplan.parameters import params as P
from cvtplan.parameters.params import Parameters


def _unit(c: Claim) -> str:
    """The unit of an absolute difference (a difference of percentages is in points)."""
    return {"1": "", "%": " percentage points"}.get(c.unit, f" {c.unit}")


def _tol_text(c: Claim) -> str:
    if c.tolerance_kind == "relative":
        return f"±{c.tolerance * 100:g} % (relative)"
    return f"±{c.tolerance:g}{_unit(c)}"


def _diff_text(c: Claim) -> str:
    if c.computed is None or not math.isfinite(c.computed):
        return "—"
    return f"{c.computed - c.paper:+.4g}{_unit(c)}"


def histogram_summary(study: Study) -> dict:
    """The assumed Fig. 8 histogram and the one measured from the synthesised mission."""
    h = study.eod_histogram
    stand, moving = study.eod_measured
    return {"mission": EOD_MISSION, "bin_edges_m_s": list(h.bin_edges_m_s),
            "assumed": {"standstill_percent": h.standstill_percent, "percents": list(h.percents)},
            "measured": {"standstill_percent": float(stand), "percents": [float(x) for x in moving]},
            "note": h.note}


def _mission_sections(study: Study) -> list[str]:
    """Section V, Fig. 5 and Figs. 6-7 in reproduction.md."""
    h = study.eod_histogram
    stand, moving = study.eod_measured
    eff = study.effective
    L = ["", "## Effective efficiency, eq. (27), and the Fig. 8 histogram", "",
         f"T_k: the assumed histogram of the built-in mission `{EOD_MISSION}` "
         "(`missions.EOD_PAPER_HISTOGRAM`). The paper's Fig. 8 gives no numbers; the missions "
         "package chose these shares so that eq. (27) gives about 23 % and 29 %, so the two "
         "Section V claims agree by construction. eta_k: the mean of the Fig. 2 efficiency over "
         f"each bin ({EF.POINTS_PER_BIN}-point midpoint rule), 0 at standstill, 0 above a top speed.", "",
         "| speed bin (m/s) | assumed share (%) | measured in the mission (%) | eta_k direct | eta_k CVT |",
         "|---|---|---|---|---|",
         f"| standstill | {h.standstill_percent:g} | {stand:.2f} | 0 | 0 |"]
    for k, (bd, bc) in enumerate(zip(eff["direct"].bins, eff["cvt"].bins, strict=True)):
        L.append(f"| {bd.lo_m_s:g}–{bd.hi_m_s:g} | {h.percents[k]:g} | {moving[k]:.2f} | "
                 f"{bd.mean_efficiency:.4f} | {bc.mean_efficiency:.4f} |")
    d, c = eff["direct"].effective_efficiency, eff["cvt"].effective_efficiency
    moving_share = 1.0 - h.standstill_percent / 100.0
    cx = study.effective_cross_checks
    L += [f"| **eta_o** |  |  | **{d:.4f}** | **{c:.4f}** |", "",
          f"Relative improvement {study.effective_gain_percent:.1f} % (paper: roughly 25 %). "
          f"Measured histogram of the synthesised mission: {cx['direct']['measured_histogram']:.4f} "
          f"and {cx['cvt']['measured_histogram']:.4f}; time average along the mission's samples: "
          f"{cx['direct']['mission_time_average']:.4f} and {cx['cvt']['mission_time_average']:.4f}. "
          "How much the standstill share matters: over moving time only (the same shares "
          f"renormalised) eq. (27) would give {d / moving_share:.4f} and {c / moving_share:.4f}."]

    L += _other_missions_section(study)
    L += ["", "## Constant mass (Fig. 5)", ""]
    try:
        L += _constant_mass_section(study)
    except InfeasibleError as e:
        L.append(f"Not computed: {e}.")
    L += _added_mass_section(study)
    return L


#: Built-in missions whose speed profiles were not chosen with the paper's numbers in mind.
INDEPENDENT_MISSIONS = ("site-inspection", "patrol", "constant-0.16")


def _other_missions_section(study: Study) -> list[str]:
    """Eq. (27) on missions not tuned to Section V: how much the answer depends on the mission."""
    from cvtplan.missions import load_mission
    L = ["", "Because the eod-paper histogram was chosen with Section V in mind, here is eq. (27) "
         "(its narrow-bin limit: the time average of the Fig. 2 efficiency along the mission's own "
         f"speeds, on {study.terrain.name}) for built-in missions whose profiles were not:", "",
         "| mission | standstill (%) | mean moving speed (m/s) | eta_o direct | eta_o CVT | CVT gain (%) |",
         "|---|---|---|---|---|---|"]
    for name in INDEPENDENT_MISSIONS:
        m = load_mission(name)
        d = EF.time_weighted_efficiency(study.direct, study.terrain, m.time_s, m.speed_m_s)
        c = EF.time_weighted_efficiency(study.cvt, study.terrain, m.time_s, m.speed_m_s)
        moving = m.speed_m_s > 0
        L.append(f"| {name} | {100 * m.standstill_share:.1f} | {float(np.mean(m.speed_m_s[moving])):.2f} | "
                 f"{d:.4f} | {c:.4f} | {100 * (c / d - 1):+.1f} |")
    return L


def _constant_mass_section(study: Study) -> list[str]:
    p = study.params
    L = [
        f"Both robots drive {LOW_SPEED_REFERENCE_M_S} m/s on {study.terrain.name} until each pack "
        "is empty (Peukert rate form, each pack's own rated power count V C / R). The CVT robot "
        f"carries {p.robot.motor_count} x {p.cvt.mass_kg:g} kg of CVTs and gives up that mass of "
        f"{p.battery.unit_mass_kg:g} kg batteries. Recovered share = (state-of-charge energy the "
        "direct robot draws while the CVT pack lasts - the CVT pack's energy) / (nominal energy "
        "of the removed batteries): the part of the initial gap between the packs that is closed "
        "when the CVT pack is empty (above 100 %: the CVT robot outlasts the direct one). The "
        f"claim uses the rule `{REMOVAL_RULE}` and the preset's battery.count = {p.battery.count} "
        "(the paper gives no count).", "",
        "| removal rule | batteries removed | CVT robot mass − direct (kg) | P direct (W) | "
        "P CVT (W) | CVT pack empty (h) | direct pack empty (h) | recovered (%) | "
        "electrical-energy reading (%) | count for 36 % |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for rule in REMOVAL_RULES:
        r = study.constant_mass(rule)
        n36 = study.count_for_paper_share(rule)
        mark = " *" if rule == REMOVAL_RULE else ""
        if r is None:
            L.append(f"| {REMOVAL_TEXT[rule]}{mark} | {batteries_removed(p, rule):.3f} | no pack left |"
                     "  |  |  |  |  |  |  |")
            continue
        L.append(f"| {REMOVAL_TEXT[rule]}{mark} | {r.removed_batteries:.3f} | {r.mass_difference_kg:+.2f} | "
                 f"{r.direct.battery_power_W:.2f} | {r.cvt.battery_power_W:.2f} | "
                 f"{r.cvt.empty_time_s / 3600:.2f} | {r.direct.empty_time_s / 3600:.2f} | "
                 f"{r.recovered_percent:.1f} | {r.recovered_electrical_percent:.1f} | {format_number(n36, 2, True)} |")
    L += ["", "### The recovered share against the battery count", "",
          "The robot masses are held (the pack is part of `robot.base_mass_kg`), so only the "
          "pack sizes change: a bigger pack runs longer and saves for longer. "
          "'—': the CVT robot would have no battery left.", "",
          "| battery.count | " + " | ".join(f"{rule} (%)" for rule in REMOVAL_RULES) + " |",
          "|---" * (1 + len(REMOVAL_RULES)) + "|"]
    for row in study.count_table:
        mark = " *" if row["count"] == p.battery.count else ""
        L.append(f"| {row['count']}{mark} | " + " | ".join(format_number(row[rule], 1, True) for rule in REMOVAL_RULES)
                 + " |")
    parts = []
    for rule in REMOVAL_RULES:
        n36 = study.count_for_paper_share(rule)
        parts.append(f"`{rule}`: " + (f"{n36:.2f} batteries (between {math.floor(n36)} and "
                                      f"{math.ceil(n36)})" if n36 is not None else "none up to 1000"))
    L += ["", f"The count that gives the paper's {FIG5_PAPER_PERCENT:g} %: " + "; ".join(parts)
          + ". The preset is not changed to match."]

    return L


def _added_mass_section(study: Study) -> list[str]:
    a = study.added_mass
    L = ["", "## Added mass (Figs. 6-7)", "",
          "The CVT robot re-sized by eqs. (17)-(26) with its CVT mass (`sizing.cvt_motor = "
          "\"resized\"`); the direct robot as above.", "",
          "| robot | mass (kg) | P_req (W per motor) | K (N m/A) | Ra (ohm) | GR_F | top speed (m/s) |",
          "|---|---|---|---|---|---|---|"]
    for name, cfg, vt in (("direct", a.direct, a.top_speeds_m_s[0]), ("CVT", a.cvt, a.top_speeds_m_s[1])):
        L.append(f"| {name} | {cfg.mass_kg:.2f} | {cfg.sizing.required_power_W:.1f} | "
                 f"{cfg.motor.motor_constant_Nm_per_A:.5f} | {cfg.motor.armature_resistance_ohm:.5f} | "
                 f"{cfg.fixed_gear_ratio:.3f} | {vt:.3f} |")
    L += ["", f"Power into the motors: equal at {format_number(a.power_crossover_m_s, 3, True)} m/s, the CVT "
              f"robot needing less below and more above (paper: 0.5 m/s); the powertrain "
              f"efficiencies of this pair cross at {format_number(a.crossover_m_s, 3, True)} m/s."]
    return L


def markdown_report(study: Study, claims: list[Claim], rows: list[dict], gain_fix: dict,
                    figures: list[str], params_toml: str) -> str:
    vd, vc = study.top_speeds_m_s
    n_pass = sum(c.status == "pass" for c in claims)
    n_fail = sum(c.status == "fail" for c in claims)
    n_pend = sum(c.status == "pending" for c in claims)
    L = ["# Reproduction of Pentzer & Brennan", "",
         f"Parameter preset `{study.params.preset}`; {study.settings_text()}. "
         f"Figures 2-7 on {study.terrain.name}. "
         f"Claims: {n_pass} pass, {n_fail} fail, {n_pend} pending.", "",
         "## Claims", "",
         "| id | paper | computed | unit | difference | relative difference | tolerance | status |",
         "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        rd = c.relative_difference
        L.append(f"| `{c.id}` | {format_number(c.paper)} | {format_number(c.computed, 5)} | {c.unit} | {_diff_text(c)} | "
                 f"{'—' if rd is None else f'{100 * rd:+.2f} %'} | {_tol_text(c)} | **{c.status}** |")
    L += ["", "### Assumptions", ""]
    L += [f"- `{c.id}`: {c.assumption}" for c in claims]

    def lim(name):
        return study.binding_limit(name).replace("$_{max}$", "_max")

    L += ["", "## The top-speed gain against the paper's 20 %", "",
          f"The direct-drive robot stops at {vd:.3f} m/s ({lim('direct')}), the CVT robot at "
          f"{vc:.3f} m/s ({lim('cvt')}): {format_number(study.max_speed_gain_percent, 1, True)} %. "
          f"Shifting below 1, down to ratio_min = {study.params.cvt.ratio_min:g}, lowers the motor "
          "speed, and with it the back-EMF, by that factor at a given robot speed, so the CVT "
          f"motor stays under V_max = {study.cvt.motor.max_voltage_V:g} V past the speed "
          "where the direct-drive motor reaches it."]
    if gain_fix.get("ratio_min") is not None:
        L.append(f"A gain of {gain_fix['gain_percent']:g} % would follow from ratio_min = "
                 f"{gain_fix['ratio_min']:.4f} (CVT top speed {gain_fix['top_speed_cvt_m_s']:.3f} "
                 "m/s; Brent's method on the gain as a function of ratio_min, every other "
                 "setting unchanged). This is an explanation, not a setting we use.")
    elif gain_fix.get("reason"):
        L.append(f"No ratio_min is searched: {gain_fix['reason']}.")
    else:
        g0, g1 = gain_fix["gain_at_bounds_percent"]
        L.append(f"No ratio_min in [{gain_fix['search_interval'][0]:g}, 1) gives "
                 f"{gain_fix['gain_percent']:g} % (the gain runs from {g0:.1f} % to {g1:.1f} %).")

    L += ["", "## Alternative settings", "",
          "Each row changes one of the paper's open choices (cvtplan's docs/errata.md) from the settings above "
          "and re-runs the sizing loop. The row marked * is the setting used for the claims. "
          "Crossover and gain are on each row's design terrain.", "",
          "| setting | P_req (W) | ω0 (rad/s) | I0 (A) | Ra (ohm) | K (N m/A) | GR_F | "
          "crossover (m/s) | top-speed gain (%) |",
          "|---|---|---|---|---|---|---|---|---|",
          "| paper (Table III) | — | 714 | 1.04 | 0.17 | 0.039 | 27 | 0.5 | 20 |"]
    for r in rows:
        name = f"{r['setting']}{' *' if r['current'] else ''}"
        if r["error"]:
            L.append(f"| {name} | error: {r['error']} |  |  |  |  |  |  |  |")
            continue
        t = r["table3"]
        L.append(f"| {name} | {r['required_power_W']:.1f} | {t['no_load_speed_rad_s']:.1f} | "
                 f"{t['no_load_current_A']:.3f} | {t['armature_resistance_ohm']:.4f} | "
                 f"{t['motor_constant_Nm_per_A']:.4f} | {t['fixed_gear_ratio']:.2f} | "
                 f"{format_number(r['crossover_speed_m_s'], 3, True)} | {format_number(r['max_speed_gain_percent'], 1, True)} |")

    L += _mission_sections(study)
    L += ["", "## Figures", ""]
    L += [f"- `{f}`" for f in figures]
    L += ["", "## Parameters used", "", "```toml", params_toml.rstrip(), "```", ""]
    return "\n".join(L)


def _resolved(cfg) -> dict:
    """``mass_kg``, ``motor`` and ``fixed_gear_ratio``, reported for every config (docs/outputs.md)."""
    return cfg.resolved()


def reproduction(params: Parameters, log: Callable[[str], None]) -> tuple[list[Claim], dict, dict, str]:
    """Everything ``reproduce`` writes, computed and nothing written: the claims, the
    figures by file name, the ``reproduction.json`` document and the markdown report."""
    from cvtplan.ocp.outputs import quasi_static_figures as F
    from cvtplan.ocp.studies import reproduce as R

    study = R.Study(params, log=log)
    claims = run_claims(study)
    curves = study.curves

    log("figures")
    share = study.peak_share("cvt")
    limits = {name: study.binding_limit(name) for name in ("direct", "cvt")}
    figs = {
        "fig1_cvt_efficiency.png": F.cvt_efficiency_figure(params.cvt.ratio_min, params.cvt.ratio_max),
        "fig2_powertrain_efficiency.png": F.powertrain_efficiency_figure(curves, study.crossover_m_s, limits),
        "fig3_motor_efficiency.png": F.motor_efficiency_figure(
            curves, share["peak_efficiency"], R.PEAK_BAND_EFFICIENCY, share["share_percent"], limits),
        "fig4_cvt_ratio.png": F.cvt_ratio_figure(curves, params.cvt.ratio_min, params.cvt.ratio_max,
                                                 study.plateau, study.voltage_band),
    }
    try:
        run = study.constant_mass(R.REMOVAL_RULE)
    except InfeasibleError:  # the claim says why; no discharge to draw
        run = None
    if run is not None:
        figs["fig5_constant_mass_discharge.png"] = F.constant_mass_figure(
            run, R.LOW_SPEED_REFERENCE_M_S, study.terrain.name, R.REMOVAL_TEXT[R.REMOVAL_RULE])
    added = study.added_mass
    figs["fig6_added_mass_move_power.png"] = F.added_mass_move_power_figure(added)
    figs["fig7_added_mass_motor_power.png"] = F.added_mass_motor_power_figure(added, added.power_crossover_m_s)
    stand, moving = study.eod_measured
    figs["fig8_speed_histogram.png"] = F.speed_histogram_figure(study.eod_histogram, stand, moving,
                                                                R.EOD_MISSION)
    rows = R.alternative_rows(params, log=log)
    gain_fix = R.ratio_min_for_gain(params, 20.0, log=log)

    doc = {
        "claims": [c.to_dict() for c in claims],
        "parameters": params.to_dict(),
        "terrain": study.terrain.name,
        "direct": _resolved(study.direct),
        "cvt": _resolved(study.cvt),
        "alternatives": rows,
        "ratio_min_for_20_percent_gain": gain_fix,
        "added_mass": {"direct": _resolved(added.direct), "cvt": _resolved(added.cvt),
                       "required_power_W": {"direct": added.direct.sizing.required_power_W,
                                            "cvt": added.cvt.sizing.required_power_W}},
        "speed_histogram": histogram_summary(study),
        "figures": list(figs),
    }
    report = markdown_report(study, claims, rows, gain_fix, list(figs), P.to_toml(params))
    return claims, figs, doc, report

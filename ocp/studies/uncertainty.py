"""The CVT's saving with the calibration's uncertainty (issue 19 item 6, issue 26 item 3).

A parameter file written by ``cvtplan calibrate`` has its ``calibration.json`` beside it,
read and checked whole before the plan starts (:mod:`cvtplan.ocp.studies.calibration_doc`).
Two sources of uncertainty enter the saving S = 100 (1 - E_cvt / E_direct):

1. **The parameters' covariance** (``covariance.keys``, ``covariance.matrix``: the fit's
   delete-one-log jackknife): S is linearised in the fitted parameters p, its gradient g by
   central finite differences, two plans of both robots per key with p_i moved by one standard
   error each way (on the plan's own refined mesh, so the mesh does not move with p), and the
   half-width h_p = 1.96 sqrt(g' C g).
2. **Run-to-run scatter** (``prediction_model``/``prediction_interval`` of the mission's main
   terrain, the one it spends most time on): a new run draws predicted x exp(y) with y in the
   terrain's 95 % prediction interval [y_lo, y_hi].  The scatter is taken to be the terrain's
   resistance: every crossed terrain's k, b and turning coefficient scaled by one factor lambda.
   The direct robot's energy elasticity eps = d ln E_direct / d ln lambda (central difference,
   lambda = exp(+-0.05)) turns the interval into lambda_lo,hi = exp(y_lo,hi / eps); the saving is
   re-planned at both, giving the run-to-run changes d_lo <= 0 <= d_hi of S.

The 95 % interval is [S - sqrt(h_p^2 + d_lo^2), S + sqrt(h_p^2 + d_hi^2)] (the two sources
independent).  Keys that cannot change this mission's energy are left out without a plan:
terrain keys of terrains the mission does not cross.  A perturbed plan that fails is not an
error of the mission: where the CVT robot cannot drive it, the saving's lower end is unknown
(the CVT loses without bound); where direct drive cannot, the upper end; any other failure,
both.  The interval then says which end is unknown and why.  Assumptions: S is close to linear
over one standard error; the run-to-run scatter acts on the terrain's resistance, not on the
motor or the battery; the two sources are independent.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.parameters.params import Parameters

if TYPE_CHECKING:
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.outputs.result import PlanResult
    from cvtplan.ocp.studies.calibration_doc import CalibrationDoc
    from cvtplan.ocp.studies.optimize import DesignConfig

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
METHOD = ("linearised: central finite differences of the saving, two plans per fitted key moved by "
          "one standard error each way on the plan's mesh, with the covariance from calibration.json; plus the "
          "main terrain's run-to-run prediction interval, as one scaling of the crossed terrains' resistance "
          "re-planned at its two ends; the two combined in quadrature")
#: The scaling of the terrain resistance that measures the energy's elasticity (ln lambda).
ELASTICITY_STEP = 0.05
#: The terrain keys the run-to-run factor scales.
RESISTANCE_KEYS = ("k_m_s2", "b_m2_s3", "turning_m2_s2")
#: The saving's ends that a failed perturbed plan leaves unknown.
LOWER, UPPER = "lower", "upper"


class _Failed(Exception):
    """A perturbed plan that did not give a saving: ``ends`` says which of the saving's ends
    it leaves unknown, ``why`` what happened."""

    def __init__(self, ends: tuple[str, ...], why: str):
        super().__init__(why)
        self.ends, self.why = ends, why


def _saving_or_fail(compute: Callable[[], float | None], what: str) -> float:
    """compute(), a saving; a failure named by which end of the saving it leaves unknown."""
    from cvtplan.messages.errors import ConvergenceError, InfeasibleError

    try:
        s = compute()
    except InfeasibleError as e:
        raise _Failed((LOWER,), f"{what}: the CVT robot cannot drive the mission ({_first(e)})") from None
    except (InputError, ConvergenceError) as e:
        raise _Failed((LOWER, UPPER), f"{what}: the plan failed ({_first(e)})") from None
    if s is None:
        raise _Failed((UPPER,), f"{what}: direct drive cannot drive the mission (no saving)")
    return s


def _first(e: Exception, n: int = 160) -> str:
    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    return text if len(text) <= n else text[:n] + "..."


@dataclass(frozen=True)
class SavingInterval:
    """The saving's 95 % interval: ``interval_percent`` (None at an unknown end, ``unknown``
    saying why), the keys differentiated with their gradients, the fitted keys left out, and
    the run-to-run part (``run_to_run``: its terrain, factor and saving change, or None with
    ``sources`` and ``notes`` saying why)."""

    saving_percent: float
    interval_percent: tuple[float | None, float | None]
    keys: tuple[str, ...]                 # the keys differentiated
    gradient_percent: tuple[float, ...]   # dS/dp per key, % per unit of the key
    left_out: tuple[str, ...]             # fitted keys that cannot change this mission (or have no variance)
    sources: tuple[str, ...] = ("parameter covariance",)
    run_to_run: dict | None = None
    unknown: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def verdict_can_flip(self) -> bool | None:
        """True when 0 is inside, False when outside, None when an unknown end could hold it."""
        lo, hi = self.interval_percent
        s = self.saving_percent
        if lo is not None and hi is not None:
            return lo < 0.0 < hi
        if lo is None and hi is None:
            return None
        if lo is None:   # [unknown, hi]: all below 0 holds; S < 0 < hi flips; else it depends on lo
            return False if hi < 0.0 else True if s < 0.0 < hi else None
        return False if lo > 0.0 else True if lo < 0.0 < s else None

    def to_dict(self) -> dict:
        return {"saving_percent": self.saving_percent, "interval_percent": list(self.interval_percent),
                "confidence": 0.95, "verdict_can_flip": self.verdict_can_flip, "method": METHOD,
                "sources": list(self.sources), "keys": list(self.keys),
                "gradient_percent_per_unit": list(self.gradient_percent), "left_out": list(self.left_out),
                "run_to_run": self.run_to_run, "unknown": list(self.unknown), "notes": list(self.notes)}

    def text(self) -> str:
        lo, hi = self.interval_percent
        flip = self.verdict_can_flip
        verdict = ("the verdict can flip inside it" if flip else "the verdict holds inside it" if flip is False else
                   "whether the verdict holds is unknown")
        ends = f"[{'unknown' if lo is None else f'{lo:.2f}'}, {'unknown' if hi is None else f'{hi:.2f}'}]"
        what = " and ".join(self.sources)
        parts = [f"CVT saving with the calibration's uncertainty: {self.saving_percent:.2f} % {ends} (95 %, from "
                 f"{what}; linearised over {len(self.keys)} fitted key{'s' if len(self.keys) != 1 else ''}); "
                 f"{verdict}"]
        parts += [f"  {u}" for u in self.unknown]
        parts += [f"  note: {n}" for n in self.notes]
        return "\n".join(parts)


def _covariance(doc: CalibrationDoc) -> tuple[list[str], np.ndarray] | None:
    """(keys, matrix) of a checked CalibrationDoc (None without a covariance)."""
    if not doc.has_covariance:
        return None
    return list(doc.cov_keys), doc.cov


def main_terrain(missions: Iterable[object]) -> str | None:
    """The terrain the missions spend most time on (None without a terrain per sample)."""
    share: dict[str, float] = {}
    for m in missions:
        terrain = getattr(m, "terrain", None)
        t = np.asarray(getattr(m, "time_s", []), float)
        if terrain is None or t.size < 2:
            continue
        names = [getattr(x, "name", x) for x in terrain]
        dt = np.diff(t)
        w = np.zeros(t.size)
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
        for name, wi in zip(names, w, strict=True):
            share[name] = share.get(name, 0.0) + float(wi)
    return max(share, key=share.get) if share else None


def scaled_terrains(params: Parameters, terrains: set[str], factor: float) -> Parameters:
    """``params`` with every terrain of ``terrains``' resistance (k, b, turning) times ``factor``."""
    changes = {}
    for name in sorted(terrains):
        for key in RESISTANCE_KEYS:
            v = params.value(f"terrain.{name}.{key}")
            if v is not None:
                changes[f"terrain.{name}.{key}"] = float(v) * factor
    return params.with_values(changes)


def run_to_run(doc: CalibrationDoc, terrain: str | None, base: float,
               saving_at: Callable[[float], tuple[float | None, float | None]]) -> tuple[dict | None, str | None]:
    """(the run-to-run part, or None with a note): ``saving_at(lambda)`` gives (saving, a
    measure of direct drive's charge, e.g. its battery energy) with the crossed terrains'
    resistance scaled by lambda (module docstring).  The part: ``{"terrain", "log_interval",
    "factor", "elasticity", "change_percent": [d_lo | None, d_hi | None], "unknown": [...]}``."""
    if terrain is None:
        return None, "no run-to-run part: the mission has no terrain per sample"
    iv = doc.intervals.get(terrain) if doc.intervals else None
    if iv is None:
        return None, (f"no run-to-run part: {doc.path} has no prediction interval for {terrain!r}, the mission's main "
                      "terrain (calibrate with at least 2 logs of it, or of two terrains)")
    y_lo, y_hi = iv.log_bounds
    d = ELASTICITY_STEP
    from cvtplan.messages.errors import ConvergenceError, InfeasibleError
    try:
        (_, up), (_, down) = saving_at(math.exp(d)), saving_at(math.exp(-d))
    except (InfeasibleError, InputError, ConvergenceError) as e:
        return None, f"no run-to-run part: the plan with the terrain resistance moved by 5 % failed ({_first(e)})"
    if not up or not down or up <= 0 or down <= 0:
        return None, "no run-to-run part: direct drive's energy is not defined next to the plan"
    eps = abs(math.log(up) - math.log(down)) / (2 * d)
    if eps < 1e-6:
        return None, "no run-to-run part: the mission's energy does not depend on the terrain's resistance"
    out = {"terrain": terrain, "log_interval": [y_lo, y_hi], "elasticity": eps,
           "factor": [math.exp(y_lo / eps), math.exp(y_hi / eps)], "saving_percent": [None, None], "unknown": []}
    changes: list[float] = []
    for j, y in enumerate((y_lo, y_hi)):
        lam = math.exp(y / eps)
        try:
            s = _saving_or_fail(lambda lam=lam: saving_at(lam)[0],
                                f"the run-to-run end x{math.exp(y):.3g} of {terrain}'s charge (resistance x{lam:.3g})")
        except _Failed as f:
            out["unknown"].append({"ends": list(f.ends), "why": f.why})
            continue
        out["saving_percent"][j] = s
        changes.append(s - base)
    dead = {e for u in out["unknown"] for e in u["ends"]}
    out["change_percent"] = [None if LOWER in dead else min([0.0, *changes]),
                             None if UPPER in dead else max([0.0, *changes])]
    return out, None


def combine(base: float, half_param: float, param_unknown: set[str], rr: dict | None) -> tuple[float | None,
                                                                                                float | None]:
    """The interval's two ends from the parameter half-width and the run-to-run changes."""
    d_lo, d_hi = (0.0, 0.0) if rr is None else rr["change_percent"]
    lo = None if LOWER in param_unknown or d_lo is None else base - math.sqrt(half_param ** 2 + d_lo ** 2)
    hi = None if UPPER in param_unknown or d_hi is None else base + math.sqrt(half_param ** 2 + d_hi ** 2)
    return lo, hi


def _terrains(mission) -> set[str]:
    """The terrain names a mission crosses; a route's are its legs' (a Route has no
    per-sample terrain, :mod:`cvtplan.missions.route`)."""
    legs = getattr(mission, "legs", None)
    if legs is not None:
        return {leg.terrain for leg in legs}
    return {getattr(t, "name", t) for t in mission.terrain}


def _relevant(key: str, terrains: set[str]) -> bool:
    parts = key.split(".")
    return not (parts[0] == "terrain" and len(parts) == 3 and parts[1] not in terrains)


def linearised(base: float, params: Parameters, keys: list[str], cov: np.ndarray, use: list[int],
               saving_at: Callable[[Parameters, str, float], float | None],
               progress: Callable[[str], None] | None = None) -> tuple[tuple[float, float], list[float]]:
    """The parameter part's 95 % interval of ``base`` = saving_at(params) by central differences
    (:func:`linearised_ends`), ends unknown raising nothing: see that function."""
    (lo, hi), grad, _ = linearised_ends(base, params, keys, cov, use, saving_at, progress)
    return (lo, hi), grad


def linearised_ends(base: float, params: Parameters, keys: list[str], cov: np.ndarray, use: list[int],
                    saving_at: Callable[[Parameters, str, float], float | None],
                    progress: Callable[[str], None] | None = None) -> tuple[tuple[float, float], list[float], list]:
    """(interval, gradient, failures): two calls of ``saving_at(moved_params, key, step)`` per key
    of ``use`` (indices into ``keys``), the key moved by one standard error each way (one way,
    against ``base``, where the other leaves the key's accepted range or its plan fails).  A
    failed plan is a :class:`_Failed` in ``failures`` (which end of the saving it leaves
    unknown, and why); a key with no plan at all contributes nothing to the width."""
    grad, failures = [], []
    for n, i in enumerate(use, start=1):
        key = keys[i]
        if progress is not None:
            progress(f"saving interval: {n}/{len(use)}: {key}")
        value = float(params.value(key))
        h = math.sqrt(cov[i, i])
        ends = []
        for step in (h, -h):
            try:
                moved = params.with_values({key: value + step})
            except InputError:   # beyond the key's accepted range
                continue
            try:
                ends.append((step, _saving_or_fail(lambda moved=moved, step=step, key=key: saving_at(moved, key, step),
                                                   f"{key} {'+' if step > 0 else '-'}1 standard error "
                                                   f"({value + step:.6g})")))
            except _Failed as f:
                failures.append(f)
        if len(ends) == 2:
            grad.append((ends[0][1] - ends[1][1]) / (2.0 * h))
        elif len(ends) == 1:
            step, s = ends[0]
            grad.append((s - base) / step)
        else:
            grad.append(0.0)
            failures.append(_Failed((LOWER, UPPER), f"{key}: no perturbed plan measured its effect (its standard "
                                    f"error {h:.6g} leaves the accepted range, or the plans failed)"))
    g = np.array(grad, float)
    c = np.nan_to_num(cov[np.ix_(use, use)], nan=0.0)
    half = Z95 * math.sqrt(max(float(g @ c @ g), 0.0)) if use else 0.0
    return (base - half, base + half), grad, failures


def _interval(base: float, keys: list[str], use: list[int], left_out: tuple[str, ...], ends: tuple, grad: list,
              failures: list, rr: dict | None, rr_note: str | None, extra_notes: tuple[str, ...] = ()) -> SavingInterval:
    half = 0.5 * (ends[1] - ends[0])
    dead = {e for f in failures for e in f.ends}
    lo, hi = combine(base, half, dead, rr)
    def label(ends) -> str:
        ends = tuple(ends)
        return "lower end" if ends == (LOWER,) else "upper end" if ends == (UPPER,) else "both ends"
    unknown = [f"{label(f.ends)} unknown: {f.why}" for f in failures]
    if rr is not None:
        unknown += [f"{label(u['ends'])} unknown: {u['why']}" for u in rr["unknown"]]
    sources = ("the parameter covariance",) + ((f"{rr['terrain']}'s run-to-run prediction interval",) if rr else ())
    notes = tuple(extra_notes) + ((rr_note,) if rr_note else ())
    if not use:
        notes = (*notes, "no fitted key with a known variance changes this mission's energy")
    return SavingInterval(base, (lo, hi), tuple(keys[i] for i in use), tuple(grad), left_out, sources, rr,
                          tuple(unknown), notes)


def _usable(keys: list[str], cov: np.ndarray, terrains: set[str], extra=lambda _k: True) -> tuple[list[int], tuple,
                                                                                                tuple[str, ...]]:
    use = [i for i, k in enumerate(keys) if _relevant(k, terrains) and np.isfinite(cov[i, i]) and cov[i, i] > 0.0
           and extra(k)]
    left_out = tuple(k for i, k in enumerate(keys) if i not in use)
    unknown_var = [k for i, k in enumerate(keys) if _relevant(k, terrains) and not np.isfinite(cov[i, i])]
    notes = (("left out, their variance unknown in calibration.json (unidentifiable, or informed by one log): "
              + ", ".join(unknown_var)),) if unknown_var else ()
    return use, left_out, notes


@dataclass(frozen=True)
class DesignModel:
    """What :func:`fair_saving_interval` asks of the co-design: its robots, each robot's
    missions planned on a design, their totals, the objective and the saving.
    :mod:`cvtplan.ocp.studies.optimize` gives its own (so that this module imports it not)."""

    robots: tuple[str, ...]
    robot_missions: Callable
    mix_totals: Callable
    objective_value: Callable
    resolve: Callable
    saving_percent: Callable


def fair_saving_interval(cfgd: DesignConfig, designs: dict, saving: float | None, doc: CalibrationDoc,
                         model: DesignModel, progress: Callable[[str], None] | None = None) -> SavingInterval | None:
    """``optimize``'s fair saving with the calibration's uncertainty: by the envelope theorem the
    first-order change of each robot's optimum is its change at its optimised design held
    (one plan per mission, robot and key, no re-optimisation).  ``cfgd``: the optimize config;
    ``designs``: its optimised RobotDesigns; ``doc``: the checked CalibrationDoc of the config's
    parameter file (:mod:`cvtplan.ocp.studies.calibration_doc`); ``model``: the co-design's
    functions (:class:`DesignModel`).  Keys whose value the config overrides are left out (the
    covariance is the calibration's, of its values)."""
    D = model
    got = _covariance(doc)
    if saving is None or got is None:
        return None
    keys, cov = got
    calibrated = doc.params
    terrains = set().union(*(_terrains(e.mission) for e in cfgd.missions))
    use, left_out, notes = _usable(keys, cov, terrains, lambda k: cfgd.params.value(k) == calibrated.value(k))

    def objective(robot: str, params: Parameters, planned: list | None = None) -> float | None:
        missions = D.robot_missions(cfgd, robot, params, meshes=meshes.get(robot), planned=planned)
        power, endu = D.mix_totals(missions, params.battery)
        return D.objective_value(cfgd.objective, power, endu, D.resolve(params)[robot].mass_kg)

    # each robot's missions planned once on its design; the differences are taken on those
    # refined meshes, held (the mesh would otherwise move with the parameters, and its
    # refinement's steps are as large as one standard error's effect)
    meshes: dict = {}
    base = {}
    for r in D.robots:
        planned: list = []
        base[r] = objective(r, designs[r].params, planned)
        meshes[r] = [res.mission for res in planned]
    if not base["direct"] or not base["cvt"]:
        return None
    held = D.saving_percent(cfgd.objective, base["direct"], base["cvt"])

    def saving_with(change: Callable[[Parameters], Parameters]) -> tuple[float | None, float | None]:
        obj = {r: objective(r, change(designs[r].params)) for r in D.robots}
        if not obj["direct"] or not obj["cvt"]:
            return None, obj["direct"]
        return D.saving_percent(cfgd.objective, obj["direct"], obj["cvt"]), obj["direct"]

    def saving_at(_moved, key, h):
        return saving_with(lambda p: p.with_values({key: float(p.value(key)) + h}))[0]

    ends, grad, failures = linearised_ends(held, cfgd.params, keys, cov, use, saving_at, progress)
    if progress is not None:
        progress("saving interval: run-to-run scatter of the main terrain")
    rr, rr_note = run_to_run(doc, main_terrain([e.mission for e in cfgd.missions]), held,
                             lambda lam: saving_with(lambda p: scaled_terrains(p, terrains, lam)))
    iv = _interval(held, keys, use, left_out, ends, grad, failures, rr, rr_note, notes)
    lo, hi = iv.interval_percent   # centred on the reported saving
    shift = saving - held
    return dataclasses.replace(iv, saving_percent=saving, interval_percent=(None if lo is None else lo + shift,
                                                                            None if hi is None else hi + shift))


def saving_interval(res: PlanResult, params: Parameters, doc: CalibrationDoc, options: PlanOptions) -> SavingInterval | None:
    """The saving's 95 % interval for the plan ``res`` (``params``: its calibrated parameters,
    ``doc``: their checked CalibrationDoc, ``options``: the plan's PlanOptions); None when the
    saving is undefined or the file has no covariance."""
    from cvtplan.ocp.plan import plan

    base = res.saving_percent
    got = _covariance(doc)
    if base is None or got is None:
        return None
    keys, cov = got
    terrains = _terrains(res.mission)
    use, left_out, notes = _usable(keys, cov, terrains)
    fixed = dataclasses.replace(options, tol=None, refine=1, max_interval_s=math.inf, progress=None)

    def saving_at(moved, _key, _h):
        return plan(res.mission, moved, fixed).saving_percent

    def scaled(lam: float) -> tuple[float | None, float | None]:
        r = plan(res.mission, scaled_terrains(params, terrains, lam), fixed)
        return r.saving_percent, (r.direct.evaluation.battery_energy_J if r.direct.feasible else None)

    say = (lambda m, to=options.progress: to(f"cvtplan: {m}")) if options.progress else None
    ends, grad, failures = linearised_ends(base, params, keys, cov, use, saving_at, say)
    if say is not None:
        say("saving interval: run-to-run scatter of the main terrain")
    rr, rr_note = run_to_run(doc, main_terrain([res.mission]), base, scaled)
    return _interval(base, keys, use, left_out, ends, grad, failures, rr, rr_note, notes)

"""The CVT's saving with the calibration's parameter uncertainty (issue 19, item 6).

A parameter file written by ``cvtplan calibrate`` has the fit's covariance beside it
(``calibration.json``: ``covariance.keys``, ``covariance.matrix``).  The saving
S = 100 (1 - E_cvt / E_direct) is linearised in the fitted parameters p: its gradient g by
central finite differences, two plans of both robots per key with p_i moved by one standard
error each way (on the plan's own refined mesh, so the mesh does not move with p: its
refinement steps are as large as one standard error's effect), and

    var(S) = g' C g,   95 % interval S +- 1.96 sqrt(var(S)).

Keys that cannot change this mission's energy are left out without a plan: terrain keys of
terrains the mission does not cross.  Assumptions: S is close to linear over one standard
error (the finite difference and the linearisation say nothing beyond it); the covariance is
the fit's, from the Jacobian, which for real, autocorrelated logs is narrower than the
run-to-run spread (the calibration's prediction intervals are the honest figure for a new
run's charge; this interval is what the parameters' own uncertainty does to the verdict).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.models import interrupts
from cvtplan.models.errors import InputError
from cvtplan.models.params import Parameters

if TYPE_CHECKING:
    from cvtplan.ocp.plan import PlanOptions
    from cvtplan.ocp.result import PlanResult
    from cvtplan.ocp.studies.optimize import DesignConfig

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
METHOD = ("linearised: central finite differences of the saving, two plans per fitted key moved by "
          "one standard error each way on the plan's mesh, with the fit's covariance from calibration.json")


@dataclass(frozen=True)
class SavingInterval:
    saving_percent: float
    interval_percent: tuple[float, float]
    keys: tuple[str, ...]                 # the keys differentiated
    gradient_percent: tuple[float, ...]   # dS/dp per key, % per unit of the key
    left_out: tuple[str, ...]             # fitted keys that cannot change this mission

    @property
    def verdict_can_flip(self) -> bool:
        lo, hi = self.interval_percent
        return lo < 0.0 < hi

    def to_dict(self) -> dict:
        return {"saving_percent": self.saving_percent, "interval_percent": list(self.interval_percent),
                "confidence": 0.95, "verdict_can_flip": self.verdict_can_flip, "method": METHOD,
                "keys": list(self.keys), "gradient_percent_per_unit": list(self.gradient_percent),
                "left_out": list(self.left_out)}

    def text(self) -> str:
        lo, hi = self.interval_percent
        verdict = ("the verdict can flip inside it" if self.verdict_can_flip else
                   "the verdict holds inside it")
        return (f"CVT saving with the calibration's parameter uncertainty: {self.saving_percent:.2f} % "
                f"[{lo:.2f}, {hi:.2f}] (95 %, linearised over {len(self.keys)} fitted "
                f"key{'s' if len(self.keys) != 1 else ''}); {verdict}")


def _covariance(doc: dict) -> tuple[list[str], np.ndarray] | None:
    cov = doc.get("covariance")
    if not isinstance(cov, dict) or not isinstance(cov.get("keys"), list) or not isinstance(cov.get("matrix"), list):
        return None
    keys = [str(k) for k in cov["keys"]]
    m = np.array([[np.nan if v is None else float(v) for v in row] for row in cov["matrix"]], float)
    if m.shape != (len(keys), len(keys)):
        return None
    return keys, m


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
    """The 95 % interval of ``base`` = saving_at(params) by central differences: two calls of
    ``saving_at(moved_params, key, step)`` per key of ``use`` (indices into ``keys``), the
    key moved by one standard error each way (one way, against ``base``, where the other
    leaves the key's accepted range)."""
    grad = []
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
            ends.append((step, saving_at(moved, key, step)))
        if any(s is None for _, s in ends) or not ends:
            grad.append(0.0)
        elif len(ends) == 2:
            grad.append((ends[0][1] - ends[1][1]) / (2.0 * h))
        else:
            step, s = ends[0]
            grad.append((s - base) / step)
    g = np.array(grad, float)
    c = np.nan_to_num(cov[np.ix_(use, use)], nan=0.0)
    half = Z95 * math.sqrt(max(float(g @ c @ g), 0.0)) if use else 0.0
    return (base - half, base + half), grad


def fair_saving_interval(cfgd: DesignConfig, designs: dict, saving: float | None, doc: dict,
                         progress: Callable[[str], None] | None = None) -> SavingInterval | None:
    """``optimize``'s fair saving with the calibration's uncertainty: by the envelope theorem the
    first-order change of each robot's optimum is its change at its optimised design held
    (one plan per mission, robot and key, no re-optimisation).  ``cfgd``: the optimize config;
    ``designs``: its optimised RobotDesigns; ``doc``: the calibration.json of the config's
    parameter file.  Keys whose value the config overrides are left out (the covariance is
    the calibration's, of its values)."""
    from cvtplan.ocp.studies import optimize as D

    got = _covariance(doc)
    if saving is None or got is None:
        return None
    keys, cov = got
    from cvtplan.models.params import from_dict
    calibrated = from_dict(doc["parameters"])
    terrains = set().union(*(_terrains(e.mission) for e in cfgd.missions))
    use = [i for i, k in enumerate(keys) if _relevant(k, terrains) and np.isfinite(cov[i, i]) and cov[i, i] > 0.0
           and cfgd.params.value(k) == calibrated.value(k)]
    left_out = tuple(k for i, k in enumerate(keys) if i not in use)

    def objective(robot: str, params: Parameters, planned: list | None = None) -> float | None:
        missions = D.robot_missions(cfgd, robot, params, meshes=meshes.get(robot), planned=planned)
        power, endu = D.mix_totals(missions, params.battery)
        return D.objective_value(cfgd.objective, power, endu, D.resolve(params)[robot].mass_kg)

    # each robot's missions planned once on its design; the differences are taken on those
    # refined meshes, held (the mesh would otherwise move with the parameters, and its
    # refinement's steps are as large as one standard error's effect)
    meshes: dict = {}
    base = {}
    for r in D.ROBOTS:
        planned: list = []
        base[r] = objective(r, designs[r].params, planned)
        meshes[r] = [res.mission for res in planned]
    if not base["direct"] or not base["cvt"]:
        return None
    held = D.saving_percent(cfgd.objective, base["direct"], base["cvt"])

    def saving_at(_moved, key, h):
        obj = {}
        for r in D.ROBOTS:
            p = designs[r].params
            obj[r] = objective(r, p.with_values({key: float(p.value(key)) + h}))
        if not obj["direct"] or not obj["cvt"]:
            return None
        return D.saving_percent(cfgd.objective, obj["direct"], obj["cvt"])

    (lo, hi), grad = linearised(held, cfgd.params, keys, cov, use, saving_at, progress)
    interval = (saving - (held - lo), saving + (hi - held))   # centred on the reported saving
    return SavingInterval(saving, interval, tuple(keys[i] for i in use), tuple(grad), left_out)


def saving_interval(res: PlanResult, params: Parameters, doc: dict, options: PlanOptions) -> SavingInterval | None:
    """The saving's 95 % interval for the plan ``res`` (``params``: its calibrated parameters,
    ``doc``: their calibration.json, ``options``: the plan's PlanOptions); None when the saving
    is undefined or the file has no covariance."""
    from cvtplan.ocp.plan import plan

    base = res.saving_percent
    got = _covariance(doc)
    if base is None or got is None:
        return None
    keys, cov = got
    terrains = _terrains(res.mission)
    use = [i for i, k in enumerate(keys) if _relevant(k, terrains)
           and np.isfinite(cov[i, i]) and cov[i, i] > 0.0]
    left_out = tuple(k for i, k in enumerate(keys) if i not in use)
    fixed = dataclasses.replace(options, tol=None, refine=1, max_interval_s=math.inf, progress=False)

    def saving_at(moved, _key, _h):
        return plan(res.mission, moved, fixed).saving_percent

    say = (lambda m: interrupts.say(f"cvtplan: {m}")) if options.progress else None
    interval, grad = linearised(base, params, keys, cov, use, saving_at, say)
    return SavingInterval(base, interval, tuple(keys[i] for i in use), tuple(grad), left_out)

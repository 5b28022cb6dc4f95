"""Break-even values: where the CVT robot's battery energy equals direct drive's.

:func:`find_break_even` is a generic bracketing root search for a scalar ``gap(x)`` (the CVT
robot's objective minus direct drive's: negative where the CVT wins), used by
``cvtplan plan --break-even`` (:func:`break_even_cvt_mass_kg`,
:func:`break_even_cvt_efficiency`) and by the co-design.  It

1. evaluates the gap at the start value (the user's value: the verdict there);
2. expands a bracket from it in steps that double, in the direction where the gap changes
   sign (``increasing`` says how the gap moves with x; None: both ways), clipped to the
   admissible range [lo, hi];
3. where a bracket end is infinite (the CVT robot cannot drive the mission there: it
   loses, gap +inf; or -inf where direct drive cannot), bisects until both ends are
   finite, so that scipy's Brent method (``brentq``) gets finite values; when the sign
   change is the feasibility edge itself, that edge is the break-even (reported so);
4. refines the root with ``scipy.optimize.brentq`` to ``rtol`` relative.

Assumption: the gap is monotone in x over [lo, hi] (one root at most).  When no sign change
is found in the range, the result has no value and says "the CVT wins (or loses) at every
x in [lo, hi]".
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cvtplan.messages.errors import InfeasibleError
from cvtplan.parameters.params import Parameters

if TYPE_CHECKING:
    from cvtplan.missions import Mission
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.outputs.result import PlanResult


@dataclass(frozen=True)
class BreakEven:
    """Result of :func:`find_break_even`.

    ``value`` is the break-even x (None when there is no sign change in ``search_range``,
    then ``reason`` says why); ``bracket`` the last bracket [a, b] holding it;
    ``evaluations`` how many times the gap was evaluated; ``gap_at_start`` the gap at the
    start value; ``verdict`` one sentence saying which way the verdict goes and where.
    """

    what: str
    unit: str
    value: float | None
    bracket: tuple[float, float] | None
    evaluations: int
    start: float
    gap_at_start: float
    search_range: tuple[float, float]
    verdict: str
    reason: str | None = None
    edge: bool = False  # the break-even is where the losing robot stops being able to drive

    def to_dict(self) -> dict:
        def num(x):
            return None if x is None or not math.isfinite(x) else x
        return {
            "value": self.value,
            "unit": self.unit,
            "bracket": None if self.bracket is None else [num(x) for x in self.bracket],
            "evaluations": self.evaluations,
            "start": self.start,
            "gap_at_start_J": num(self.gap_at_start),
            "search_range": list(self.search_range),
            "feasibility_edge": self.edge,
            "verdict": self.verdict,
            "reason": self.reason,
        }


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def find_break_even(gap: Callable[[float], float], lo: float, hi: float, *, start: float | None = None,
                    increasing: bool | None = None, rtol: float = 1e-4, what: str = "x", unit: str = "",
                    first_step: float | None = None, max_evaluations: int = 100) -> BreakEven:
    """The x in [lo, hi] where ``gap(x)`` (CVT minus direct drive) changes sign.

    ``gap`` may return +inf (the CVT loses without a number, e.g. it cannot drive the
    mission) or -inf (the CVT wins so).  ``start`` (default the middle) is the user's value;
    ``first_step`` the first expansion step (default half of |start|, or a tenth of the
    range); ``rtol`` the relative tolerance on the root (scipy brentq's ``rtol``, with
    ``xtol = rtol * max(|lo|, |hi|) * 1e-3`` so a root near 0 ends too).
    """
    from scipy.optimize import brentq

    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"search range [{lo}, {hi}]: need finite lo < hi")
    x0 = 0.5 * (lo + hi) if start is None else min(max(float(start), lo), hi)
    memo: dict[float, float] = {}

    def g(x: float) -> float:
        x = float(x)
        if x not in memo:
            if len(memo) >= max_evaluations:
                raise RuntimeError(f"break-even of {what}: more than {max_evaluations} evaluations")
            v = float(gap(x))
            if math.isnan(v):
                raise ValueError(f"break-even of {what}: the gap at {x:g} is not a number")
            memo[x] = v
        return memo[x]

    unit_s = f" {unit}" if unit else ""
    g0 = g(x0)
    side0 = "wins" if g0 < 0 else "loses"
    scale = max(abs(lo), abs(hi))
    step0 = first_step or (0.5 * abs(x0) if x0 != 0 else 0.1 * (hi - lo)) or 0.1 * (hi - lo)

    def expand(direction: int):
        """(a, b) with a sign change, walking from x0 towards lo (-1) or hi (+1)."""
        prev, step = x0, step0
        bound = hi if direction > 0 else lo
        while prev != bound:
            x = min(prev + step, hi) if direction > 0 else max(prev - step, lo)
            if (g(x) < 0) != (g0 < 0) or g(x) == 0:
                return (prev, x) if direction > 0 else (x, prev)
            prev, step = x, 2 * step
        return None

    if g0 == 0:
        bracket = (x0, x0)
    else:
        dirs = [+1, -1] if increasing is None else [(+1 if (g0 < 0) == increasing else -1)]
        bracket = None
        for d in dirs:
            bracket = expand(d)
            if bracket is not None:
                break
    if bracket is None:
        where = f"{what} in [{_fmt(lo)}, {_fmt(hi)}]{unit_s}"
        reason = f"no break-even: the CVT {side0} at every {where}"
        return BreakEven(what, unit, None, None, len(memo), x0, g0, (lo, hi), f"The CVT {side0} at every {where}.",
                         reason)
    a, b = bracket
    edge = False
    if a != b:
        # infinite ends (a robot that cannot drive): bisect until both ends are finite
        tol = rtol * max(abs(a), abs(b), 1e-12)
        while not (math.isfinite(g(a)) and math.isfinite(g(b))) and b - a > tol:
            m = 0.5 * (a + b)
            if (g(m) < 0) == (g(a) < 0):
                a = m
            else:
                b = m
        if math.isfinite(g(a)) and math.isfinite(g(b)):
            if g(a) == 0:
                root = a
            elif g(b) == 0:
                root = b
            else:
                root = brentq(g, a, b, xtol=max(rtol * scale * 1e-3, 1e-300), rtol=max(rtol, 4.5e-16))
        else:  # the sign change is the feasibility edge
            edge = True
            root = a if math.isfinite(g(a)) else b
    else:
        root = a
    # which side of the root the CVT wins on: the side of whichever bracket end is negative
    neg_end = a if g(a) < 0 else b
    wins_below = neg_end <= root if a != b else (increasing if increasing is not None else g0 >= 0)
    below, above = ("wins", "loses") if wins_below else ("loses", "wins")
    verdict = (f"The CVT breaks even at {what} {_fmt(root)}{unit_s}: it {below} below and {above} above"
               + (" (there the losing robot can no longer drive the mission)" if edge else "")
               + f"; at {_fmt(x0)}{unit_s} it {side0}"
               + (f" by {abs(g0):,.0f} J." if math.isfinite(g0) else "."))
    return BreakEven(what, unit, float(root), (float(a), float(b)), len(memo), x0, g0, (lo, hi), verdict,
                     None, edge)


# --------------------------------------------------------------------- the two uses in plan
#: Admissible range of the break-even CVT mass (kg per CVT): the parameter's own range.
MASS_RANGE_KG = (0.0, 1e4)
#: Admissible range of the break-even constant CVT efficiency: above 0.01 and at most 1.
EFFICIENCY_RANGE = (0.01, 1.0)


def _gap_of(mission, options, direct_J: float):
    from cvtplan.ocp.plan import plan

    opts = dataclasses.replace(options, progress=None)

    def run(params: Parameters) -> float:
        try:
            res = plan(mission, params, opts)
        except InfeasibleError:
            return math.inf  # the CVT robot cannot drive the mission: it loses
        if not res.cvt_feasible:
            return math.inf
        return res.cvt.battery_energy_J - direct_J
    return run


def _direct_energy(mission, params, options, base):
    from cvtplan.ocp.plan import plan

    res = base if base is not None else plan(mission, params, dataclasses.replace(options, progress=None))
    return res, res.direct_battery_energy_J


def _no_direct(what: str, unit: str, start: float, lo: float, hi: float, res) -> BreakEven:
    reason = f"no break-even: {res.direct.undefined_reason}" if res.direct.undefined_reason else \
        "no break-even: direct drive cannot drive the whole mission"
    return BreakEven(what, unit, None, None, 0, start, math.nan, (lo, hi), reason[0].upper() + reason[1:] + ".",
                     reason)


def break_even_cvt_mass_kg(mission: Mission, params: Parameters, options: PlanOptions | None = None, *,
                           base: PlanResult | None = None, rtol: float = 1e-4,
                           hi_kg: float = MASS_RANGE_KG[1]) -> BreakEven:
    """The mass of one CVT (``cvt.mass_kg``) at which the CVT robot's optimal battery energy
    equals direct drive's on ``mission``; the CVT robot re-planned at each trial mass.

    ``base``: the plan at ``params`` if already computed (its direct-drive energy is used:
    direct drive carries no CVT, so its energy does not depend on the CVT mass).  The gap
    increases with the mass; a mass the CVT robot cannot drive the mission with counts as
    the CVT losing.
    """
    from cvtplan.ocp.options import PlanOptions

    options = options or PlanOptions()
    res, direct_J = _direct_energy(mission, params, options, base)
    what, unit, x0 = "CVT mass", "kg per CVT", params.cvt.mass_kg
    if direct_J is None:
        return _no_direct(what, unit, x0, MASS_RANGE_KG[0], hi_kg, res)
    run = _gap_of(mission, options, direct_J)
    return find_break_even(lambda m: run(params.with_values({"cvt.mass_kg": m})), MASS_RANGE_KG[0], hi_kg,
                           start=x0, increasing=True, rtol=rtol, what=what, unit=unit,
                           first_step=max(0.5 * x0, 1.0))


def break_even_cvt_efficiency(mission: Mission, params: Parameters, options: PlanOptions | None = None, *,
                              base: PlanResult | None = None,
                              rtol: float = 1e-4) -> BreakEven:
    """The constant CVT efficiency (``cvt.efficiency_model = "constant"``, ``cvt.efficiency``)
    at which the CVT robot's optimal battery energy equals direct drive's on ``mission``.

    The search starts at ``cvt.efficiency`` (the "constant" model's value, or its default
    when the user's model is another); the gap decreases as the efficiency rises; an
    efficiency at which the CVT robot cannot drive the mission counts as the CVT losing.
    """
    from cvtplan.ocp.options import PlanOptions

    options = options or PlanOptions()
    res, direct_J = _direct_energy(mission, params, options, base)
    what, unit, x0 = "constant CVT efficiency", "", params.cvt.efficiency
    lo, hi = EFFICIENCY_RANGE
    if direct_J is None:
        return _no_direct(what, unit, x0, lo, hi, res)
    run = _gap_of(mission, options, direct_J)
    out = find_break_even(
        lambda e: run(params.with_values({"cvt.efficiency_model": "constant", "cvt.efficiency": e})),
        lo, hi, start=x0, increasing=False, rtol=rtol, what=what, unit=unit, first_step=0.05)
    model = params.cvt.efficiency_model
    if model != "constant":  # the start is cvt.efficiency, not what the user's CVT model gives
        verdict = out.verdict.replace(f"; at {_fmt(x0)} it", f"; at cvt.efficiency = {_fmt(x0)} it")
        verdict = verdict.rstrip(".") + f" (the given CVT efficiency model is {model!r}, not a constant)."
        out = dataclasses.replace(out, verdict=verdict)
    return out


def break_even_dict(mass: BreakEven, efficiency: BreakEven) -> dict:
    """plan.json's ``"break_even"`` (docs/outputs.md)."""
    return {"cvt_mass_kg": mass.value, "cvt_efficiency": efficiency.value,
            "details": {"cvt_mass_kg": mass.to_dict(), "cvt_efficiency": efficiency.to_dict()}}

"""The planner options as users give them: one loader and validator for the command line
(``cvtplan plan --degree 2``), a sweep's ``[options]`` and a check's ``[planner]``.

The options a user sets are :data:`KEYS`; their defaults are the field defaults of
:class:`cvtplan.ocp.options.PlanOptions` (``scheme``, ``degree``, ``refine``, ``max_interval_s``) and
:class:`cvtplan.ocp.options.SolverOptions` (``max_iter``), read from the dataclasses
(:func:`planner_defaults`), never repeated.  Allowed values:

=================  ===========================================  ==============
key                allowed                                      CLI option
=================  ===========================================  ==============
``scheme``         ``"radau"`` (Radau IIA) or ``"legendre"``    ``--scheme``
``degree``         collocation degree, an integer from 1 to 9   ``--degree``
``refine``         split each mission interval into N, 1-10000  ``--refine``
``max_iter``       iteration cap, an integer from 1 to 1000000  ``--max-iter``
``max_interval_s`` split intervals longer than this, >= 1e-6 s  ``--max-interval``
``tol``            mesh refinement's relative energy error,     ``--tol``
                   0 < tol < 1 (``0`` or ``"off"``: no refinement)
=================  ===========================================  ==============

These and the other options (``--dp-levels``, ``--pareto``, ``--workers``, ``--time-budget``,
``--horizon-m``) have one rule each in :data:`RULES`, used by the command line's argparse
types (:func:`cli_type`), the file readers (:func:`option_values`) and the Python options
(:func:`check_python_options`, :func:`check_solver`).

A bad value raises :class:`~messages.errors.InputError` naming where it came from and the
key (``sweep.toml: options.degree = 12: must be an integer from 1 to 9``, or on the command
line ``--degree 12: must be an integer from 1 to 9``).  This module imports no numerical
library at import time (the CLI reads :data:`SCHEMES` while building its parser).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from cvtplan.messages.errors import InputError, reject_unknown_keys

if TYPE_CHECKING:
    from cvtplan.runtime.progress import Progress

#: The options a user sets, in the order they are reported (sweep.json, the case ids).
KEYS = ("scheme", "degree", "refine", "max_iter", "max_interval_s", "tol")
#: Collocation schemes (ocp.formulation.collocation).
SCHEMES = ("radau", "legendre")
#: Collocation degrees, lowest and highest (ocp.formulation.collocation.collocation_scheme).
DEGREE_RANGE = (1, 9)
#: The shortest ``max_interval_s`` (s): the shortest time step of a mission
#: (:data:`cvtplan.missions.mission.MIN_TIME_STEP_S`); shorter pieces mean nothing, and
#: 5e-324 would overflow the interval count.
MIN_INTERVAL_S = 1e-6
#: Ratio levels of ``--method dp`` (``plan --dp-levels``, PlanOptions.dp_levels), lowest and
#: highest: 3 is the fewest that have a level between the bounds (and 1.0 among them).
DP_LEVELS_RANGE = (3, 2001)
#: The ``cvtplan plan`` option of each key (also what the planner's hints name).
CLI_FLAGS = {"scheme": "--scheme", "degree": "--degree", "refine": "--refine", "max_iter": "--max-iter",
             "max_interval_s": "--max-interval", "tol": "--tol"}
#: The argparse ``dest`` of each CLI option.
CLI_DESTS = {"scheme": "scheme", "degree": "degree", "refine": "refine", "max_iter": "max_iter",
             "max_interval_s": "max_interval", "tol": "tol"}


def planner_defaults() -> dict[str, object]:
    """``{key: default}`` for :data:`KEYS`, from the PlanOptions and SolverOptions fields."""
    plan_fields = {f.name: f.default for f in dataclasses.fields(PlanOptions)}
    solver_fields = {f.name: f.default for f in dataclasses.fields(SolverOptions)}
    return {k: solver_fields[k] if k == "max_iter" else plan_fields[k] for k in KEYS}


# --------------------------------------------------------------------- the options dataclasses
@dataclass(frozen=True)
class SolverOptions:
    """How the NLP is solved (:mod:`cvtplan.ocp.solvers.solve`)."""

    max_iter: int = 3000
    tol: float = 1e-8
    linear_solver: str = "mumps"
    mu_strategy: str = "adaptive"
    expand: bool = False
    #: Progress lines of the solve (its size, every few iterations' objective) go to this
    #: callback (:mod:`cvtplan.runtime.progress`); None: none.
    progress: Progress | None = None
    #: "blocks": IPOPT gets the per-interval derivative blocks built by
    #: :func:`cvtplan.ocp.formulation.transcription.build_nlp` (the default, fastest); "casadi": CasADi
    #: differentiates the mapped graph itself (the reference path, same optimum).
    derivatives: str = "blocks"
    #: IPOPT starts from the given primal-dual point (``solve``'s ``lam_x0``/``lam_g0``) with
    #: small bound pushes and a small initial barrier: a re-solve near a known solution
    #: (the receding horizon's IPOPT option, :mod:`cvtplan.ocp.controllers.mpc`).  IPOPT only.
    warm_start: bool = False
    #: "auto", "interior" or "ipopt" (the module docstring says which runs when).
    nlp_solver: str = "auto"


@dataclass(frozen=True)
class PlanOptions:
    """How the mission is transcribed and solved."""

    scheme: str = "radau"
    degree: int = 3
    refine: int = 1                 # split each mission interval into this many
    max_interval_s: float = 2.0     # and split intervals longer than this (sparse missions)
    rate_regularisation: float = 1e-2  # see ocp.formulation.transcription.RATE_REGULARISATION
    initial_ratio: float | None = None  # None: the quasi-static optimum at the start (ocp.formulation.problem)
    solver: SolverOptions = field(default_factory=SolverOptions)
    #: Progress lines of the plan (and of its solves) go to this callback; None: none.
    progress: Progress | None = None
    #: "collocation" (the NLP, default) or "dp": dynamic programming on a grid of
    #: ``dp_levels`` ratio levels (ocp.verification.dp), for quick studies; its schedule is feasible and
    #: its energy above the collocation optimum by the grid error (ocp.verification.dp.GRID_ERROR_NOTE).
    method: str = "collocation"
    dp_levels: int = 81
    #: Mesh refinement (``plan --tol``): after each solve the schedule is checked between the
    #: collocation points (:mod:`cvtplan.ocp.verification.verify`); intervals where a limit is broken there,
    #: or whose energy error estimate is large, are split and the plan re-solved, warm
    #: started, until the limits hold on the dense check and the estimated energy error of
    #: both robots is at most ``tol`` relative, or ``max_mesh_passes`` re-solves were made.
    #: None: no refinement (the dense check and the error estimate are still reported).
    tol: float | None = 1e-4
    max_mesh_passes: int = 8



def _integer(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _real(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


#: The most solver iterations one solve may be given (``max_iter``): far beyond any solve
#: the planner makes (tens to hundreds), and inside IPOPT's 32-bit integer option (2147483648
#: is refused by IPOPT, 4294967297 wrapped round to 1).
MAX_ITER_CAP = 1_000_000
#: The largest ``refine``: each mission interval split into at most this many (the interval
#: cap, :data:`cvtplan.ocp.plan.MAX_INTERVALS`, bounds the product with the mission).
MAX_REFINE = 10_000
#: The most sweep worker processes (``sweep --workers``).
MAX_WORKERS = 1024
#: Points of a route's energy against trip-time front (``plan --pareto``), lowest and highest.
PARETO_RANGE = (2, 200)
#: The longest time a budget or a horizon may be (s): the time range of a mission
#: (:data:`cvtplan.missions.mission.MAX_ABS_TIME_S`).
MAX_TIME_S = 1e10
#: The longest route preview (``mpc --horizon-m``), m.
MAX_HORIZON_M = 1e9


@dataclass(frozen=True)
class Rule:
    """What one option may be: ``ok(value)`` on a value of the right type (``kind`` "int":
    an int, not a bool; "real": a finite int or float; "choice": one of ``choices``), and
    ``allowed``, the text after "must be" in every message about it."""

    kind: str
    allowed: str
    ok: Callable[[object], bool] = lambda v: True
    choices: tuple = ()
    #: "tol": 0 or "off" mean None (no refinement)
    off: bool = False

    def check(self, value: object, label: str) -> object:
        """``value`` if allowed (a "real" as a float, an "off" value as None); otherwise an
        InputError ``"<label>: must be <allowed>"``."""
        if self.off and (value == 0 or value == "off") and not isinstance(value, bool):
            return None
        if self.kind == "choice":
            good = value in self.choices
        elif self.kind == "int":
            good = _integer(value) and self.ok(value)
        else:
            good = _real(value) and self.ok(value)
        if not good:
            raise InputError(f"{label}: must be {self.allowed}")
        return float(value) if self.kind == "real" else value

    def parse(self, text: str) -> object:
        """The value of a command-line word: an int ("int"), a float ("real"; ``0`` or
        ``off`` for an "off" rule), or the word ("choice"); ``text`` itself when it does not
        parse (then :meth:`check` refuses it, naming it)."""
        if self.kind == "choice" or (self.off and text.strip() == "off"):
            return text
        try:
            return int(text) if self.kind == "int" else float(text)
        except ValueError:
            return text


def _int_range(lo: int, hi: int, what: str = "") -> Rule:
    return Rule("int", f"an integer from {lo} to {hi}" + (f" ({what})" if what else ""),
                lambda v: lo <= v <= hi)


#: The one table of rules: every option of the planner, the solver, the controllers and the
#: studies, wherever it is given (a command-line option, a sweep's ``[options]``, a check's
#: or an optimize file's ``[planner]``, the Python options dataclasses).  Each key's ``allowed``
#: text is what every refusal says (docs/cli.md, "Options: allowed values").
RULES: dict[str, Rule] = {
    "scheme": Rule("choice", " or ".join(f'"{s}"' for s in SCHEMES), choices=SCHEMES),
    "degree": _int_range(*DEGREE_RANGE),
    "refine": _int_range(1, MAX_REFINE),
    "max_iter": _int_range(1, MAX_ITER_CAP, "the solver's iteration cap"),
    "max_interval_s": Rule("real", f"a finite number of at least {MIN_INTERVAL_S:g} s (the shortest time step "
                                   "of a mission)", lambda v: v >= MIN_INTERVAL_S),
    "tol": Rule("real", "a number between 0 and 1 (the relative energy error of the mesh refinement), or 0 "
                        "for none", lambda v: 0 < v < 1, off=True),
    "dp_levels": _int_range(*DP_LEVELS_RANGE, "ratio levels of --method dp"),
    "pareto": _int_range(*PARETO_RANGE, "points of the energy against trip-time front"),
    "workers": _int_range(1, MAX_WORKERS, "worker processes"),
    "time_budget_s": Rule("real", f"a finite number > 0 and <= {MAX_TIME_S:g} s", lambda v: 0 < v <= MAX_TIME_S),
    "horizon_m": Rule("real", f"a finite number > 0 and <= {MAX_HORIZON_M:g} m (metres of route previewed)",
                      lambda v: 0 < v <= MAX_HORIZON_M),
}


def check_value(key: str, value: object, label: str) -> object:
    """``value`` for option ``key`` if allowed by :data:`RULES` (a real number as a float;
    ``tol`` 0 or "off" as None); otherwise an InputError ``"<label>: must be ..."``."""
    return RULES[key].check(value, label)


class RefusedOption(Exception):
    """A command-line option refused by its rule while the command line is parsed: not a
    ValueError, so that argparse lets it through to the command line's one-line report
    (``cvtplan plan: error: --max-iter -1: must be ...``, exit 2)."""


def cli_type(key: str, flag: str) -> Callable[[str], object]:
    """The argparse ``type`` of option ``key`` given as ``flag``: the word parsed and checked
    by :data:`RULES` (:class:`RefusedOption` naming the flag and the word when refused)."""
    rule = RULES[key]

    def convert(text: str) -> object:
        value = rule.parse(text)
        try:
            checked = rule.check(value, f"{flag} {text}")
        except InputError as e:
            raise RefusedOption(str(e)) from None
        # "off" (``--tol 0``) stays the word given: None is "not given" on the command line
        return value if checked is None else checked
    convert.__name__ = key
    return convert


def check_dp_levels(value: object, label: str) -> int:
    """``value`` if it is an allowed number of DP ratio levels (:data:`DP_LEVELS_RANGE`), else
    an InputError ``"<label>: must be an integer from 3 to 2001"``: the one check of the
    command line (``--dp-levels 2``) and of PlanOptions.dp_levels."""
    return check_value("dp_levels", value, label)


def option_values(raw: Mapping | None, where: str, section: str) -> dict[str, object]:
    """The validated options of a file's table ``[section]`` (``raw``; None: absent), every
    key of :data:`KEYS` present (the defaults filled in), in that order.

    ``where`` prefixes every message (``"sweep.toml: "``); unknown keys are rejected with
    the nearest known ones suggested."""
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise InputError(f"{where}{section} = {raw!r}: must be a table ([{section}])")
    reject_unknown_keys(raw, KEYS, where, prefix=f"{section}.", label="known")
    out = planner_defaults()
    for key, value in raw.items():
        out[key] = check_value(key, value, f"{where}{section}.{key} = {value!r}")
    return out


def to_plan_options(values: Mapping[str, object], progress: Progress | None = None) -> PlanOptions:
    """A :class:`~ocp.options.PlanOptions` from validated ``values`` (keys of :data:`KEYS`; a key
    left out keeps its default)."""
    plan_kw = {k: v for k, v in values.items() if k != "max_iter"}
    solver = SolverOptions(max_iter=values["max_iter"]) if "max_iter" in values else SolverOptions()
    return PlanOptions(**plan_kw, solver=solver, progress=progress)


def plan_options(raw: Mapping | None, where: str, section: str = "options",
                 progress: Progress | None = None) -> PlanOptions:
    """Validate a file's planner table and return the PlanOptions (see :func:`option_values`)."""
    return to_plan_options(option_values(raw, where, section), progress)


def cli_plan_options(args: object, keys: Sequence[str] = KEYS, progress: Progress | None = None,
                     flag: Callable[[str], str] = CLI_FLAGS.__getitem__) -> PlanOptions:
    """The PlanOptions of the command-line options ``keys`` (argparse namespace ``args``; an
    option left out, ``None``, keeps its default); a bad value is an InputError naming the
    option (``--degree 12: must be an integer from 1 to 9``)."""
    values = {}
    for key in keys:
        value = getattr(args, CLI_DESTS[key], None)
        if value is not None:
            values[key] = check_value(key, value, f"{flag(key)} {value}")
    return to_plan_options(values, progress)


def check_solver(solver: object, where: str = "SolverOptions") -> None:
    """The :class:`~ocp.options.SolverOptions` ``solver`` given in Python, by the same
    rules as the command line and the files (:data:`RULES`): ``max_iter`` an integer from 1
    to :data:`MAX_ITER_CAP` (IPOPT takes a 32-bit integer: 2147483648 is an invalid option
    there and 4294967297 wraps round to 1), ``tol`` a finite number > 0."""
    value = getattr(solver, "max_iter", None)
    check_value("max_iter", value, f"{where}.max_iter = {value!r}")
    tol = getattr(solver, "tol", None)
    if not (_real(tol) and tol > 0):
        raise InputError(f"{where}.tol = {tol!r}: must be a finite number > 0 (the solver's tolerance)")


def check_python_options(opts: object, where: str) -> None:
    """The planner options of a Python options dataclass (:class:`~ocp.options.PlanOptions`,
    :class:`~ocp.routes.route.RouteOptions`, :class:`~ocp.controllers.mpc.MpcOptions`): every field
    that is a key of :data:`RULES` by its rule (``max_interval_s`` may also be ``inf``: no
    splitting, as the uncertainty's fixed mesh plans), and its ``solver``
    (:func:`check_solver`).  An InputError ``"<where>.<key> = <value>: must be ..."``."""
    for key in ("scheme", "degree", "refine", "tol"):
        if hasattr(opts, key):
            value = getattr(opts, key)
            if key == "tol" and value is None:
                continue
            check_value(key, value, f"{where}.{key} = {value!r}")
    if hasattr(opts, "max_interval_s") and opts.max_interval_s != math.inf:
        check_value("max_interval_s", opts.max_interval_s, f"{where}.max_interval_s = {opts.max_interval_s!r}")
    if hasattr(opts, "solver"):
        check_solver(opts.solver, f"{where}.solver")

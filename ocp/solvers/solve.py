"""Solving the transcribed NLP: the banded interior-point method of :mod:`cvtplan.ocp.solvers.interior`
(the default) or IPOPT through CasADi (the reference); options, status in words, and what
to try when a solve fails.

Which solver runs (``SolverOptions.nlp_solver``):

* ``"auto"`` (default): the banded interior-point method; if it does not converge, IPOPT
  from the same start, and the outcome says so (``SolveOutcome.solver``).  A primal
  start near a solution (the receding horizon's steps, :mod:`cvtplan.ocp.controllers.mpc`)
  is just ``x0``: the interior method pushes it inside the bounds.  ``warm_start=True``
  with the multipliers ``lam_x0``, ``lam_g0``: a primal-dual warm start
  (:class:`cvtplan.ocp.solvers.interior.WarmStart`; IPOPT's ``warm_start_init_point`` on
  the IPOPT path).  ``derivatives="casadi"`` always uses IPOPT.
* ``"interior"``: the banded interior-point method only.
* ``"ipopt"``: IPOPT only (MUMPS), the reference path.

What the interior method solves (:func:`interior_structure`): the planner's transcription
(``Nlp.banded``: :class:`cvtplan.ocp.solvers.planner_nlp.PlannerNlp`), and any NLP with a
global graph that declares a border (``Nlp.border``: the co-design of
:class:`cvtplan.ocp.formulation.transcription.JointNlp`, the design variables shared by every interval;
the route NLP, an empty border) as a bordered band
(:class:`cvtplan.ocp.solvers.bordered_nlp.BorderedNlp`), equality rows included.  An NLP
of neither kind, or whose band would be too wide (a row over a whole mission), goes to
IPOPT under ``"auto"``; ``"interior"`` refuses it.

Why the default: on the planner's NLP both are the same algorithm family (primal-dual
barrier, filter line search), the banded method solves each Newton system by a banded
Cholesky factorisation instead of a general sparse LDL^T, 2-3x faster in total at 1-6 h
(benchmarks/bench_plan.py) and with a fraction of the memory; tests require both to give
the same energy within 1e-6 on the built-in missions and the BorealTC logs.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from cvtplan.messages.errors import ConvergenceError
from cvtplan.ocp.formulation.transcription import Transcription
from cvtplan.ocp.options import SolverOptions

#: IPOPT return statuses that mean a usable optimum.
SUCCESS = {"Solve_Succeeded", "Solved_To_Acceptable_Level"}

_ADVICE = {
    # Hints use plan's option names; sweep and check rewrite them into their file keys
    # (ocp.studies.sweep_workers, ocp.studies.check), so every hint names an option of the command at hand.
    "Maximum_Iterations_Exceeded": "IPOPT stopped at its iteration cap ({max_iter}); raise --max-iter",
    "Maximum_CpuTime_Exceeded": "IPOPT ran out of time; shorten the mission",
    "Infeasible_Problem_Detected": "no schedule satisfies every limit: relax cvt.max_ratio_rate_per_s, "
                                   "motor.max_voltage_V or motor.max_current_A, or slow the mission down",
    "Restoration_Failed": "IPOPT could not recover feasibility; the mission is probably at the edge of what "
                          "the limits allow: relax a limit or slow the mission down",
    "Search_Direction_Becomes_Too_Small": "IPOPT stalled; try --degree 2",
    "Error_In_Step_Computation": "the linear algebra failed; try --degree 2",
    "Invalid_Number_Detected": "a NaN or inf appeared in the model; report this mission as a bug",
    "User_Requested_Stop": "the solve was interrupted",
}


@dataclass(frozen=True)
class SolveOutcome:
    x: np.ndarray
    g: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    solve_s: float
    setup_s: float
    variables: int
    constraints: int
    #: which solver produced this outcome: "interior", "ipopt", or "ipopt (interior: STATUS)"
    #: when IPOPT ran after the interior-point method had not converged
    solver: str = "ipopt"
    #: IPOPT's multipliers of the NLP parameters (-df/dp at the optimum); None from the
    #: interior-point method
    lam_p: np.ndarray | None = None


#: The interior-point method's tolerance relative to SolverOptions.tol.  At IPOPT's own
#: tolerance the two stop up to 2e-6 apart in energy where the optimum is flat (the ratio
#: during standstills is set only by the rate regularisation); a hundred times tighter,
#: their energies agree within 1e-10 there (tests/test_interior.py), for about 20 % more
#: iterations.
INTERIOR_TOL_FACTOR = 1e-2

NLP_SOLVERS = ("auto", "interior", "ipopt")


class ProgressCallback(ca.Callback):
    """Reports the objective every few IPOPT iterations to ``progress`` (long solves show progress)."""

    def __init__(self, nx, ng, scale_J, progress, every=5):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.scale_J, self.every, self.count = nx, ng, scale_J, every, 0
        self.progress = progress
        self.construct("progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.count % self.every == 0:
            f = float(arg[ca.nlpsol_out().index("f")]) * self.scale_J
            self.progress(f"  IPOPT iteration {self.count:4d}: objective {f:14.1f} J")
        self.count += 1
        return [0]


#: Statuses after which a second attempt with IPOPT's monotone barrier update is worth it.
RETRYABLE = {"Restoration_Failed", "Search_Direction_Becomes_Too_Small", "Error_In_Step_Computation",
             "Infeasible_Problem_Detected"}


def describe_status(status: str, max_iter: int, solver: str = "ipopt") -> str:
    """The status in words with what to try; ``solver`` as in SolveOutcome.solver."""
    if solver == "interior":
        # IPOPT's advice is about IPOPT: reworded for the interior-point method; the method's
        # own advice names IPOPT where it means IPOPT (its feasibility restoration phase)
        advice = _ADVICE_INTERIOR.get(status) or \
            _ADVICE.get(status, "try --nlp-solver ipopt").replace("IPOPT", "the interior-point method")
        return f"the interior-point method returned {status.replace('_', ' ').lower()}: " \
               f"{advice.format(max_iter=max_iter)}"
    advice = _ADVICE.get(status, "see IPOPT's documentation of this status")
    return f"IPOPT returned {status.replace('_', ' ').lower()}: {advice.format(max_iter=max_iter)}"


#: What to try when the interior-point method alone (--nlp-solver interior) fails.
_ADVICE_INTERIOR = {
    "Search_Direction_Becomes_Too_Small": "its line search found no acceptable step; try --nlp-solver ipopt "
                                          "(IPOPT has a feasibility restoration phase) or --degree 2",
    "Error_In_Step_Computation": "the Newton system could not be made positive definite; try --nlp-solver ipopt",
}


def ipopt_options(options: SolverOptions) -> dict:
    """IPOPT's options for this problem (the defaults are kept where they measured best)."""
    return {
        "max_iter": options.max_iter,
        "tol": options.tol,
        "linear_solver": options.linear_solver,
        "print_level": 0,
        "sb": "yes",
        "mu_strategy": options.mu_strategy,
        "fixed_variable_treatment": "make_parameter",
        # an "acceptable" stop must still meet the limits: constraints are scaled to order 1
        "acceptable_constr_viol_tol": 1e-6,
    } | (WARM_START_OPTIONS if options.warm_start else {})


#: IPOPT options of a warm start (SolverOptions.warm_start).
#: (mu_init 1e-3 and pushes 1e-6 gave the lowest 95th-percentile step time of
#: benchmarks/bench_mpc.py among 1e-6..1e-3.)
WARM_START_OPTIONS = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                      "warm_start_slack_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                      "mu_init": 1e-3}


def _solver(tr: Transcription, options: SolverOptions):
    """The IPOPT solver object for this NLP structure and these options, created once and
    kept with the structure (its numbers are parameters and bounds, passed per call)."""
    st = tr.structure
    key = (options.max_iter, options.tol, options.linear_solver, options.mu_strategy, options.expand,
           options.progress, options.derivatives, options.warm_start)
    if key in st.solvers:
        return st.solvers[key]
    if options.derivatives not in ("blocks", "casadi"):
        raise ValueError(f"derivatives {options.derivatives!r}: must be 'blocks' or 'casadi'")
    opts = {"ipopt": ipopt_options(options), "print_time": False, "expand": options.expand,
            "error_on_fail": False, **(st.functions if options.derivatives == "blocks" else {})}
    cb = None
    if options.progress:
        cb = ProgressCallback(tr.layout.size, int(tr.lbg.size), tr.objective_scale_J, options.progress)
        opts["iteration_callback"] = cb
    st.solvers[key] = (ca.nlpsol("ocp", "ipopt", st.nlp, opts), cb)
    return st.solvers[key]


def interior_structure(tr: Transcription):
    """The banded NLP the interior method solves ``tr`` as: the planner's blocks
    (:class:`cvtplan.ocp.solvers.planner_nlp.PlannerNlp`), a bordered band
    (:class:`cvtplan.ocp.solvers.bordered_nlp.BorderedNlp`, ``Nlp.border`` declared), or None
    when it takes neither (IPOPT then)."""
    from cvtplan.ocp.solvers.bordered_nlp import BorderedNlp, NotBanded
    from cvtplan.ocp.solvers.planner_nlp import PlannerNlp

    st = tr.structure
    if getattr(st, "banded", False):
        return PlannerNlp(tr)
    if getattr(st, "border", None) is not None:
        try:
            return BorderedNlp(tr, st.border)
        except NotBanded:
            return None
    return None


def solve(tr: Transcription, x0: np.ndarray, options: SolverOptions, lam_x0: np.ndarray | None = None,
          lam_g0: np.ndarray | None = None) -> SolveOutcome:
    """Solve ``tr`` from ``x0`` (and, for a warm start, the multipliers ``lam_x0``, ``lam_g0``)
    with the solver ``options.nlp_solver`` names (module docstring)."""
    if options.nlp_solver not in NLP_SOLVERS:
        raise ValueError(f"nlp_solver {options.nlp_solver!r}: must be one of {', '.join(NLP_SOLVERS)}")
    from cvtplan.ocp.options import check_solver
    check_solver(options)   # the option rules (ocp.options.RULES): IPOPT's 32-bit max_iter wraps round
    nlp, setup_s = None, 0.0
    if options.nlp_solver != "ipopt" and options.derivatives == "blocks":
        t0 = time.perf_counter()
        # the planner's blocks: made inside planner_nlp.solve_interior (solve_banded)
        nlp = "planner" if getattr(tr.structure, "banded", False) else interior_structure(tr)
        setup_s = time.perf_counter() - t0
    if nlp is None and options.nlp_solver == "interior":
        raise ValueError("nlp_solver 'interior' solves (bordered) banded NLPs with the interval blocks only")
    if nlp is None:
        return _solve_ipopt(tr, x0, options, lam_x0, lam_g0)
    warm = options.warm_start and lam_x0 is not None and lam_g0 is not None
    out = solve_banded(tr, x0, options, nlp=nlp, setup_s=setup_s,
                       lam_x0=lam_x0 if warm else None, lam_g0=lam_g0 if warm else None)
    if out.success or options.nlp_solver == "interior":
        return out
    first = out.status
    out = _solve_ipopt(tr, x0, options, lam_x0, lam_g0)
    return dataclasses.replace(out, solver=f"ipopt (interior: {first})")


def solve_banded(tr: Transcription, x0: np.ndarray, options: SolverOptions, nlp=None, setup_s: float = 0.0,
                 lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> SolveOutcome:
    """The banded interior-point method of :mod:`cvtplan.ocp.solvers.interior` on ``tr`` from ``x0``
    (``nlp``: its banded form, :func:`interior_structure` by default; ``lam_x0``, ``lam_g0``: a
    primal-dual warm start, :class:`cvtplan.ocp.solvers.interior.WarmStart`)."""
    from cvtplan.ocp.solvers import interior, planner_nlp
    from cvtplan.ocp.solvers.bordered_nlp import parameter_multipliers

    if nlp is None and getattr(tr.structure, "banded", False):
        nlp = "planner"
    if nlp is None:
        t0 = time.perf_counter()
        nlp = interior_structure(tr)
        setup_s = time.perf_counter() - t0
        if nlp is None:
            raise ValueError("the interior method takes no NLP of this structure")
    callback = None
    if options.progress:
        options.progress(f"  interior point: {tr.layout.size} variables, {tr.lbg.size} constraints")

        def callback(it: int, f: float) -> None:
            if it % 5 == 0:
                options.progress(f"  interior-point iteration {it:4d}: objective {f * tr.objective_scale_J:14.1f} J")
    warm = interior.WarmStart(lam_x0, lam_g0) if lam_x0 is not None and lam_g0 is not None else None
    tol = options.tol * INTERIOR_TOL_FACTOR
    if isinstance(nlp, str):          # "planner": the planner's blocks (PlannerNlp), made there
        r = planner_nlp.solve_interior(tr, x0, tol=tol, max_iter=options.max_iter, callback=callback,
                                       **({"warm": warm} if warm is not None else {}))
    else:
        r = interior.solve(nlp, x0, tol=tol, max_iter=options.max_iter, callback=callback, setup_s=setup_s,
                           warm=warm)
    lam_p = None
    if getattr(tr.structure, "border", None) is not None and r.status == interior.SUCCESS:
        lam_p = parameter_multipliers(tr, r.x, r.lam_g)
    return SolveOutcome(x=r.x, g=r.g, lam_x=r.lam_x, lam_g=r.lam_g, objective=r.objective * tr.objective_scale_J,
                        status=r.status, success=r.status == interior.SUCCESS, iterations=r.iterations,
                        solve_s=r.solve_s, setup_s=r.setup_s, variables=tr.layout.size, constraints=int(tr.lbg.size),
                        solver="interior", lam_p=lam_p)


def _solve_ipopt(tr: Transcription, x0: np.ndarray, options: SolverOptions, lam_x0: np.ndarray | None = None,
                 lam_g0: np.ndarray | None = None) -> SolveOutcome:
    """IPOPT on ``tr`` from ``x0``."""
    t0 = time.perf_counter()
    solver, cb = _solver(tr, options)
    if cb is not None:  # a reused solver: this mission's scale, counting from zero
        cb.scale_J, cb.count = tr.objective_scale_J, 0
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    if options.progress:
        options.progress(f"  IPOPT: {tr.layout.size} variables, {tr.lbg.size} constraints")
        sys.stderr.flush()
    # (a NaN multiplier, no previous value, is IPOPT's default 0)
    duals = {k: np.nan_to_num(v, nan=0.0) for k, v in (("lam_x0", lam_x0), ("lam_g0", lam_g0)) if v is not None}
    sol = solver(x0=x0, p=tr.p, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg, **duals)
    solve_s = time.perf_counter() - t1
    st = solver.stats()
    status = st.get("return_status", "unknown")
    return SolveOutcome(
        x=np.asarray(sol["x"]).ravel(), g=np.asarray(sol["g"]).ravel(),
        lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
        lam_p=np.asarray(sol["lam_p"]).ravel(),
        objective=float(sol["f"]) * tr.objective_scale_J,
        status=status,
        success=bool(st.get("success", False)) and status in SUCCESS,
        iterations=int(st.get("iter_count", -1)), solve_s=solve_s, setup_s=setup,
        variables=tr.layout.size, constraints=int(tr.lbg.size))


class SolverFailure(ConvergenceError):
    """IPOPT did not converge; the message says why in the user's terms."""

    def __init__(self, message: str, outcome: SolveOutcome):
        super().__init__(message)
        self.outcome = outcome

"""IPOPT through CasADi: options, status in words, and what to try when it fails."""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from models.errors import ConvergenceError

from .transcription import Transcription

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
class SolverOptions:
    max_iter: int = 3000
    tol: float = 1e-8
    linear_solver: str = "mumps"
    mu_strategy: str = "adaptive"
    expand: bool = False
    progress: bool = False
    #: "blocks": IPOPT gets the per-interval derivative blocks built by
    #: :func:`ocp.transcription.build_nlp` (the default, fastest); "casadi": CasADi
    #: differentiates the mapped graph itself (the reference path, same optimum).
    derivatives: str = "blocks"
    #: IPOPT starts from the given primal-dual point (``solve``'s ``lam_x0``/``lam_g0``) with
    #: small bound pushes and a small initial barrier: a re-solve near a known solution
    #: (the receding horizon of :mod:`ocp.mpc`).
    warm_start: bool = False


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


class _Progress(ca.Callback):
    """Prints the objective every few IPOPT iterations to stderr (long solves show progress)."""

    def __init__(self, nx, ng, scale_J, every=5):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.scale_J, self.every, self.count = nx, ng, scale_J, every, 0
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
            print(f"  IPOPT iteration {self.count:4d}: objective {f:14.1f} J", file=sys.stderr, flush=True)
        self.count += 1
        return [0]


#: Statuses after which a second attempt with IPOPT's monotone barrier update is worth it.
RETRYABLE = {"Restoration_Failed", "Search_Direction_Becomes_Too_Small", "Error_In_Step_Computation",
             "Infeasible_Problem_Detected"}


def describe_status(status: str, max_iter: int) -> str:
    advice = _ADVICE.get(status, "see IPOPT's documentation of this status")
    return f"IPOPT returned {status.replace('_', ' ').lower()}: {advice.format(max_iter=max_iter)}"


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
        cb = _Progress(tr.layout.size, int(tr.lbg.size), tr.objective_scale_J)
        opts["iteration_callback"] = cb
    st.solvers[key] = (ca.nlpsol("ocp", "ipopt", st.nlp, opts), cb)
    return st.solvers[key]


def solve(tr: Transcription, x0: np.ndarray, options: SolverOptions, lam_x0: np.ndarray | None = None,
          lam_g0: np.ndarray | None = None) -> SolveOutcome:
    """Solve ``tr`` from ``x0`` (and, for a warm start, the multipliers ``lam_x0``, ``lam_g0``)."""
    t0 = time.perf_counter()
    solver, cb = _solver(tr, options)
    if cb is not None:  # a reused solver: this mission's scale, counting from zero
        cb.scale_J, cb.count = tr.objective_scale_J, 0
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    if options.progress:
        print(f"  IPOPT: {tr.layout.size} variables, {tr.lbg.size} constraints", file=sys.stderr)
        sys.stderr.flush()
    duals = {k: v for k, v in (("lam_x0", lam_x0), ("lam_g0", lam_g0)) if v is not None}
    sol = solver(x0=x0, p=tr.p, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg, **duals)
    solve_s = time.perf_counter() - t1
    st = solver.stats()
    status = st.get("return_status", "unknown")
    return SolveOutcome(
        x=np.asarray(sol["x"]).ravel(), g=np.asarray(sol["g"]).ravel(),
        lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel(),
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

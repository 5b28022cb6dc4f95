"""A primal-dual interior-point method for NLPs whose Newton matrix is banded.

It solves any :class:`cvtplan.ocp.solvers.banded.BandedNlp` (min f(x) s.t. g_L <= g(x) <= g_U,
x_L <= x <= x_U, with H(y) + J^T diag(sigma) J banded in a known order): one Newton step is a
banded Cholesky factorisation (LAPACK ``pbtrf``, O(n bandwidth^2)), where a general sparse
LDL^T (MUMPS inside IPOPT) spends most of its time on a structure it has to discover and
pivot through.  The planner's transcription is one such NLP
(:mod:`cvtplan.ocp.solvers.planner_nlp`, half-bandwidth 7 for Radau 3); small CasADi NLPs
are another (:class:`cvtplan.ocp.solvers.banded.CasadiNlp`, the test problems).

The algorithm is IPOPT's (Wächter & Biegler, "On the implementation of an interior-point
filter line-search algorithm for large-scale nonlinear programming", Math. Program. 106(1),
25-57, 2006; "W&B" below, with its equation numbers), written for this case:

  * inequalities g_L <= g(x) <= g_U get slacks s (g(x) - s = 0, g_L <= s <= g_U) and,
    with the variable bounds, a logarithmic barrier of weight mu (W&B eq. (2));
  * the primal-dual Newton system (W&B Sec. 2.2) is reduced to the symmetric system of
    W&B eq. (13) and then further onto the primal step dx (the slacks' rows eliminated,
    possible because every row has a slack):  (H + Sigma_x + J^T Sigma_s J + delta_w I) dx
    = rhs, with Sigma the bound-dual to distance ratios; the bound duals' step follows
    from dx as in W&B Sec. 2.2.  This matrix is
    positive definite exactly when the KKT matrix has the inertia W&B Sec. 3.1 asks for,
    so the Cholesky factorisation is the inertia test and delta_w is raised by W&B's
    Algorithm IC (Sec. 3.1);
  * equality rows c(x) = 0 (g_L = g_U) have no slack: W&B eq. (13)'s block -delta_c I is
    kept with delta_c = DELTA_C = 1e-9, so their multiplier step is dy = (J dx + c) / delta_c
    and the rows condense onto dx exactly as an inequality row does, with weight 1 / delta_c
    in place of Sigma_s (the regularised system's Cholesky factor is again the inertia test:
    [W, J'; J, -delta_c I] has inertia (n, m, 0) exactly when W + J' J / delta_c is positive
    definite).  The step is then refined REFINE_STEPS times against delta_c = 0 (iterative
    refinement with the same factor; each pass leaves the rows' linearised residual
    delta_c times smaller).  delta_c also keeps a rank-deficient Jacobian solvable (IPOPT's
    jacobian_regularization_value is 1e-8);
  * a *bordered band*: an NLP may set its last ``border`` positions apart (variables every
    interval sees: the co-design's design variables).  The condensed matrix is then the
    arrowhead [A, C; C', D] with A banded: A is factorised by the banded Cholesky, the
    Schur complement S = D - C' A^-1 C (dense, border x border) by a dense Cholesky, and a
    step solves A t = r_A, S dz = r_D - C't, dx_A = t - A^-1 C dz (block elimination of a
    bordered system, as in the Schur complement decomposition of Zavala, Laird & Biegler,
    Chem. Eng. Sci. 63, 2008, for NLPs with parameters shared by all blocks, and the
    bordered block-angular structure of Gondzio & Grothey, Comput. Manag. Sci. 6, 2009).
    The whole matrix is positive definite exactly when A and S are, so the inertia test is
    unchanged;
  * a primal-dual warm start (:class:`WarmStart`, IPOPT's ``warm_start_init_point``): the
    bound duals from the previous multipliers, small pushes, and the barrier kept at most
    near the previous solution's complementarity (free and monotone mode alike);
  * distances that rounding takes to zero (the fraction-to-the-boundary rule with tau =
    1 - mu leaves (1 - tau) d, below a bound's precision) are reset and their bound moved
    outward (IPOPT's ``slack_move`` and its CalculateSafeSlack, W&B Sec. 3.5), where the
    trial point would otherwise be rejected and the step halved, iteration after iteration;
  * bounds are relaxed by 1e-8 (IPOPT's ``bound_relax_factor``, W&B eq. (35)), the start
    pushed inside them by kappa_1 = ``bound_push``, kappa_2 = ``bound_frac`` (W&B Sec. 3.6);
    bound duals start at 1 and y at 0 (IPOPT's defaults, not W&B eq. (36)'s least squares);
  * the barrier parameter: the adaptive strategy of Nocedal, Wächter & Waltz ("Adaptive
    barrier update strategies for nonlinear interior methods", SIAM J. Optim. 19(4),
    1674-1693, 2009; "NWW" below).  In its free mode, mu comes from Mehrotra's probing
    rule: an affine-scaling step (mu = 0) through the same factorisation, then
    mu = sigma mu_avg with sigma = (mu_aff / mu_avg)^3 capped at 1 (IPOPT's
    ``mu_oracle probing``; IPOPT caps sigma at ``sigma_max`` = 100), and mu <= 1e3 times
    the first average complementarity (``mu_max_fact``).  The free mode lasts while every
    iterate improves on all earlier free-mode iterates in objective or in constraint
    violation (a 2-d filter on (f, theta): IPOPT's ``adaptive_mu_globalization
    obj-constr-filter``, here with the line-search filter's margins gamma_phi theta and
    gamma_theta theta, where IPOPT's margin is filter_margin_fact min(filter_max_margin,
    NLP error)) and while the line search finds a step.  Then the monotone mode from
    mu = 0.8 times the average complementarity (IPOPT's ``fixed_mu_oracle
    average_compl``, ``adaptive_mu_monotone_init_factor``), with the Fiacco-McCormick
    rule of W&B eq. (7): mu <- max(mu_min, min(kappa_mu mu, mu^theta_mu)) once the barrier
    problem's error is below kappa_epsilon mu (W&B eq. (5));
    ``adaptive=False`` runs the monotone mode from mu = 0.1 throughout.
    NB: IPOPT's reference path here (:func:`cvtplan.ocp.solvers.solve.ipopt_options`:
    ``mu_strategy adaptive`` with the default ``mu_oracle``) chooses the free-mode mu by
    NWW's *quality function* instead (the sigma minimising a linear model of the KKT
    error along the step, found by golden-section search), not by probing;
  * the fraction-to-the-boundary rule keeps iterates interior (W&B eqs. (8), (15):
    tau = max(tau_min, 1 - mu), primal and dual step lengths apart, W&B eq. (14));
    the bound duals are kept within kappa_Sigma = 1e10 of mu / distance (W&B eq. (16));
  * globalisation is W&B's filter line search (Sec. 2.3, Algorithm A) on (theta,
    phi) = (constraint violation, barrier objective): the filter test and sufficient
    decrease (eqs. (18a), (18b)), the switching rule (eq. (19); theta_min as in the
    paragraph before it), the Armijo test of f-type steps (eq. (20)), theta_max (eq. (21)),
    the filter augmented after h-type steps (eq. (22)) and reset when mu changes, the
    minimum step length alpha_min (eq. (23)) and up to p_max = 4 second-order corrections
    (Sec. 2.4; Algorithm A to Step A-5.9, kappa_soc = 0.99).  A trial point is
    evaluated with its derivatives at once (an accepted trial, the usual case, needs no
    further evaluation); a trial point where f or g is not finite is rejected and the step
    cut back (IPOPT does the same);
  * convergence is W&B's test: the scaled optimality error E_0 (eqs. (5), (6), with s_max
    = 100) below ``tol``.

Assumptions: the objective and constraints are twice differentiable (the epigraph
variables of :mod:`cvtplan.ocp.formulation.problem` remove the kinks), the rows are scaled to order one,
and there is no feasibility restoration phase (W&B Sec. 3.3, IPOPT's answer to a line
search that finds no acceptable step: here that is a failure status).

It supports inequality and equality rows, bounds, and variables fixed by equal bounds
(IPOPT's ``fixed_variable_treatment make_parameter``).  Without a restoration phase a
problem whose line search stalls away from feasibility ends in a failure status (HS 27
from its standard start is one); the planner then solves the same NLP with IPOPT
(:mod:`cvtplan.ocp.solvers.solve`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy import linalg as sla
from scipy import sparse

from cvtplan.ocp.solvers.banded import BandedNlp, Evaluation

#: IPOPT's defaults for the same rules (W&B 2006 and NWW 2009 names in the comments).
MU_INIT = 0.1                                      # mu_0 (monotone mode)
KAPPA_EPS = 10.0          # kappa_epsilon: the barrier problem is solved when E_mu <= kappa_epsilon mu
KAPPA_MU, THETA_MU = 0.2, 1.5                      # W&B eq. (7)
TAU_MIN = 0.99                                     # W&B eq. (8)
BOUND_PUSH, BOUND_FRAC = 1e-2, 1e-2                # kappa_1, kappa_2 of W&B Sec. 3.6
SLACK_PUSH = 1e-2                                  # IPOPT's slack_bound_push (kappa_1 for s)
KAPPA_SIGMA = 1e10                                 # W&B eq. (16)
S_MAX = 100.0                                      # W&B, after eq. (6)
# W&B Sec. 3.1, Algorithm IC: delta_w^0, delta_w^min, delta_w^max (IPOPT's is 1e20),
# kappa_w^-, kappa_w^+, bar kappa_w^+
DELTA_W0, DELTA_MIN, DELTA_MAX = 1e-4, 1e-20, 1e40
KAPPA_W_MINUS, KAPPA_W_PLUS, KAPPA_W_PLUS_FIRST = 1.0 / 3.0, 8.0, 100.0
BOUND_RELAX = 1e-8                                 # W&B eq. (35)
EPS = np.finfo(float).eps
SLACK_MOVE = EPS ** 0.75                           # IPOPT's slack_move (W&B Sec. 3.5)
GAMMA_THETA, GAMMA_PHI, GAMMA_ALPHA = 1e-5, 1e-8, 0.05   # W&B eqs. (18b), (18a), (23)
DELTA_SW, S_THETA, S_PHI, ETA_PHI = 1.0, 1.1, 2.3, 1e-8  # W&B eqs. (19), (20)
THETA_MAX_FACT, THETA_MIN_FACT = 1e4, 1e-4        # W&B eq. (21), the paragraph before eq. (19)
MAX_SOC, KAPPA_SOC = 4, 0.99                       # p_max, kappa_soc of W&B Step
TINY_STEP = 10.0 * np.finfo(float).eps             # IPOPT's tiny_step_tol
MU_MIN = 1e-11                                     # IPOPT's mu_min (and tol / 10: W&B eq. (7))
MU_MAX_FACTOR = 1e3                                # NWW: mu_max_fact
MONOTONE_INIT_FACTOR = 0.8                         # NWW: adaptive_mu_monotone_init_factor

#: The equality rows' regularisation delta_c (W&B eq. (13)'s lower-right block -delta_c I): the
#: rows are condensed onto dx with weight 1 / delta_c, as an active inequality row is with
#: Sigma_s, and the step then refined (REFINE_STEPS) against delta_c = 0.
DELTA_C = 1e-9
REFINE_STEPS = 2
#: A warm start's pushes (IPOPT's warm_start_bound_push and warm_start_slack_bound_push,
#: warm_start_mult_bound_push) and largest barrier weight (:class:`WarmStart`; measured on
#: benchmarks/bench_mpc.py's windows among pushes 1e-6..1e-10 and mu_max 1e-6..1e-9).
WARM_BOUND_PUSH, WARM_MULT_PUSH, WARM_MU_MAX = 1e-8, 1e-9, 1e-9

SUCCESS = "Solve_Succeeded"
DEBUG = False    # True: one line per iteration on stdout (a development aid)


@dataclass(frozen=True)
class IterationRecord:
    """One accepted step (what the tests and a reader of a solve look at)."""
    iteration: int
    mu: float                # the barrier weight the step was computed for
    alpha: float             # the primal step length taken
    delta_w: float           # the Hessian regularisation of this step's factorisation (0: none)
    soc: bool                # a second-order correction was accepted
    f_type: bool             # an f-type step (Armijo) rather than an h-type step (filter augmented)
    free_mode: bool          # mu from the free mode (probing) rather than the monotone rule


@dataclass(frozen=True)
class InteriorOutcome:
    x: np.ndarray
    g: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    objective: float          # the NLP's objective value (scaled, as IPOPT reports it)
    status: str
    iterations: int
    solve_s: float           # the iterations
    factorisations: int
    setup_s: float = 0.0     # the NLP's evaluator and this solve's bounds
    regularised: int = 0     # iterations whose matrix needed delta_w > 0 (Algorithm IC)
    delta_w_max: float = 0.0 # the largest delta_w used
    soc_steps: int = 0       # accepted second-order corrections
    invalid_trials: int = 0  # trial points where f or g was not finite (the step was cut back)
    monotone_at: int = -1    # the iteration at which the free mode ended (-1: it did not)
    slacks_moved: int = 0    # bounds moved by the safe-slack rule (IPOPT's slack_move)
    trace: tuple = ()        # IterationRecord per accepted step


def push_inside(v, lo, hi, push=None):
    """W&B Sec. 3.6: v moved at least p_L = min(kappa_1 max(1, |lo|), kappa_2 (hi - lo)) above lo
    and p_U (the same with hi) below hi (kappa_1 = ``push``, BOUND_PUSH by default; kappa_2 =
    BOUND_FRAC); an infinite bound moves nothing."""
    push = BOUND_PUSH if push is None else push
    rng = hi - lo
    with np.errstate(invalid="ignore"):
        pl = np.where(np.isfinite(lo), np.minimum(push * np.maximum(1.0, np.abs(lo)),
                                                  np.where(np.isfinite(rng), BOUND_FRAC * rng, np.inf)), 0.0)
        pu = np.where(np.isfinite(hi), np.minimum(push * np.maximum(1.0, np.abs(hi)),
                                                  np.where(np.isfinite(rng), BOUND_FRAC * rng, np.inf)), 0.0)
    v = np.where(np.isfinite(lo), np.maximum(v, lo + pl), v)
    return np.where(np.isfinite(hi), np.minimum(v, hi - pu), v)


def max_step(v, dv, tau):
    """The fraction-to-the-boundary rule, W&B eq. (15): the largest alpha in (0, 1] with
    v + alpha dv >= (1 - tau) v, for v > 0."""
    neg = dv < 0
    if not neg.any():
        return 1.0
    with np.errstate(over="ignore", divide="ignore"):   # a tiny dv: no limit from that entry
        return float(min(1.0, np.min(-tau * v[neg] / dv[neg])))


@dataclass(frozen=True)
class WarmStart:
    """A primal-dual warm start near a solution: the previous solve's point with its multipliers
    (IPOPT's ``warm_start_init_point``), for a re-solve of a nearby problem (a receding
    horizon's shifted window, :mod:`cvtplan.ocp.controllers.mpc`).

    ``lam_x``, ``lam_g``: the multipliers in CasADi's signs (``lam_x`` > 0 at an upper bound,
    ``lam_g`` the rows' y of f + y'g); NaN where there is none (that entry starts cold, at 1).

    * **The point.**  x and the slacks s are pushed only ``bound_push`` inside their bounds
      (W&B Sec. 3.6's rule with kappa_1 = ``bound_push``: IPOPT's warm_start_bound_push,
      warm_start_slack_bound_push); y is ``lam_g``; the bound duals are the split of
      ``lam_x`` (and of ``lam_g`` for the slacks) into the side each acts on, at least
      ``mult_push`` (IPOPT's warm_start_mult_bound_push).  The pushes are small (1e-8,
      1e-9) because the interior method stops at tol 1e-10 here: a push of 1e-6 puts a
      complementarity error of 1e-6 on every inactive bound, which then takes iterations to
      remove again (IPOPT's 1e-6 is for its tolerance 1e-8).
    * **The barrier.**  It starts near the previous solution's complementarity, not at 0.1:
      mu is at most ``mu_max`` (None: the start's own average complementarity) throughout,
      in the free mode (NWW's mu_max) and at the switch to the monotone mode (whose start,
      0.8 times the average complementarity, would otherwise undo the warm start: the pushed
      multipliers of inactive bounds raise that average far above the solution's mu).  The
      first monotone mu is ``mu_init`` (None: the start's average complementarity), capped
      by ``mu_max``.  This is the warm-start rule of IPOPT's options (a small mu_init with
      warm_start_init_point) made to hold in the adaptive mode too; Gondzio & Grothey
      ("Reoptimization with the primal-dual interior point method", SIAM J. Optim. 13(3),
      842-864, 2003) and Yildirim & Wright ("Warm-start strategies in interior-point
      methods for linear programming", SIAM J. Optim. 12(3), 782-810, 2002) show why a
      start near the solution must keep a barrier as small as the complementarity it
      starts with: the Newton step is then nearly the one of the converged problem.
    * **Safeguards.**  The free mode's probing rule (NWW 2009) still chooses mu below the cap
      (a poor start, e.g. a window whose new tail changes the plan, is solved as a cold
      start would be, only from a better point); bounds that rounding brings to zero
      distance are moved (IPOPT's slack_move, in the line search); and a solve that fails
      falls back to IPOPT from the same start (:func:`cvtplan.ocp.solvers.solve.solve`).

    Measured (benchmarks/bench_mpc.py; docs/mpc.md): the MPC's shifted windows take a
    median of 2 iterations against 14-15 from the planner's guess.
    """
    lam_x: np.ndarray
    lam_g: np.ndarray
    mu_init: float | None = None
    bound_push: float = WARM_BOUND_PUSH
    mult_push: float = WARM_MULT_PUSH
    #: False: the monotone mode from mu_init throughout (no free mode)
    free_mode: bool = True
    #: the largest barrier weight of the solve (the free mode's mu_max and the monotone
    #: mode's start); None: the start's average complementarity
    mu_max: float | None = WARM_MU_MAX


def solve(nlp: BandedNlp, x0: np.ndarray, tol: float = 1e-8, max_iter: int = 3000,
          callback=None, adaptive: bool = True, setup_s: float = 0.0,
          warm: WarmStart | None = None) -> InteriorOutcome:
    """Solve ``nlp`` from ``x0`` (see the module docstring).

    ``adaptive``: the free mode (Mehrotra's probing rule) while the iterates make progress,
    the monotone rule from then on (NWW 2009); False: the monotone rule throughout.
    ``callback(iteration, objective)`` is called once per iteration (progress output; an
    exception raised there ends the solve).  ``setup_s`` (the caller's time to make
    ``nlp``) is added to the outcome's ``setup_s``.  ``warm``: a primal-dual warm start
    (:class:`WarmStart`); None: the cold start of W&B Sec. 3.6.
    """
    return InteriorPoint(nlp, tol, adaptive, setup_s).run(np.asarray(x0, float), max_iter, callback, warm)


class InteriorPoint:
    """One solve: the problem's bounds and the iterate (x, s, y, Z), advanced by :meth:`step`.

    Equality rows (g_L = g_U) have no slack: their s is the bound itself, their rows are
    condensed with weight 1 / DELTA_C (module docstring).  A :class:`BandedNlp` with a
    ``border`` (the last ``border`` positions of the banded order dense: variables shared by
    every interval) is factorised by the Schur complement of its banded block."""

    def __init__(self, nlp: BandedNlp, tol: float, adaptive: bool, setup_s: float = 0.0):
        self.t0 = time.perf_counter()
        self.nlp = nlp
        self.tol = tol
        xL, xU = np.asarray(nlp.lbx, float), np.asarray(nlp.ubx, float)
        gL, gU = np.asarray(nlp.lbg, float), np.asarray(nlp.ubg, float)
        self.eq = eq = (gL == gU) & np.isfinite(gL)
        self.fixed = fixed = xL == xU
        self.free = free = ~fixed
        # IPOPT's bound_relax_factor (W&B eq. (35)): every bound relaxed by 1e-8 (relative), so that a row
        # that holds with equality identically (the current at standstill) has an interior
        self.xL = np.where(free, xL - BOUND_RELAX * np.maximum(1.0, np.abs(xL)), xL)
        self.xU = np.where(free, xU + BOUND_RELAX * np.maximum(1.0, np.abs(xU)), xU)
        self.gL = np.where(eq, gL, gL - BOUND_RELAX * np.maximum(1.0, np.abs(gL)))
        self.gU = np.where(eq, gU, gU + BOUND_RELAX * np.maximum(1.0, np.abs(gU)))
        # the equality rows' slacks are their bound (no barrier term): no bound entries
        self.bounds = _Bounds(self.xL, self.xU, np.where(eq, -np.inf, self.gL), np.where(eq, np.inf, self.gU),
                              free)
        self.sig_e = np.where(eq, 1.0 / DELTA_C, 0.0)
        self.ieq = np.flatnonzero(eq)
        # the banded storage (LAPACK upper, flattened) of the first nb = nx - border positions:
        # the diagonal, and the entries in the rows and columns of the fixed variables (set to
        # the identity there); the border's (dense) block is handled in _factorise
        u, nx = nlp.bandwidth, nlp.nx
        self.border = border = int(getattr(nlp, "border", 0))
        self.nb = nb = nx - border
        pos = np.asarray(nlp.pos)
        self.in_band = pos < nb
        self.diag_flat = u * nb + pos[self.in_band]
        pf = pos[fixed & self.in_band]
        col = (np.arange(u + 1)[:, None] * nb + pf[None, :]).ravel()          # column p: all rows
        j = pf[None, :] + np.arange(u + 1)[:, None]                           # row p: (p, j), j >= p
        ok = j < nb
        row = ((u + pf[None, :] - j) * nb + j)[ok]
        self.fixed_flat = np.unique(np.concatenate([col, row]))
        self.pos_band = pos[self.in_band]
        self.pos_border = pos[~self.in_band] - nb
        self.fixed_border = np.zeros(border, bool)
        self.fixed_border[self.pos_border] = fixed[~self.in_band]
        self.fixed_bpos = np.zeros(nb, bool)
        self.fixed_bpos[pf] = True
        self.mu = MU_INIT
        self.mu_min = min(MU_MIN, tol / 10.0)
        self.mu_max = None
        self.mu_cap = np.inf                  # the monotone mode's largest start (a warm start's mu_max)
        self.free_mode = adaptive
        self.history: list[tuple[float, float]] = []               # free-mode (f, theta) pairs
        self.filter = np.empty((0, 2))
        self.delta_last = 0.0
        self.factorisations = 0
        self.regularised, self.delta_w_max, self.delta_w = 0, 0.0, 0.0
        self.soc_steps, self.invalid_trials, self.monotone_at = 0, 0, -1
        self.slacks_moved = 0
        self.trace: list[IterationRecord] = []
        self.it = 0
        self.setup_s = setup_s + time.perf_counter() - self.t0
        self.t0 = time.perf_counter()

    def sigma_g(self, sig: np.ndarray) -> np.ndarray:
        """The rows' weights in J^T diag(sigma_g) J: Z / d of each inequality row's slack bounds,
        1 / DELTA_C on the equality rows."""
        return self.bounds.to_s_abs(sig) + self.sig_e

    # -- the iteration -----------------------------------------------------------------
    def run(self, x0: np.ndarray, max_iter: int, callback, warm: WarmStart | None = None) -> InteriorOutcome:
        nlp, b = self.nlp, self.bounds
        push = BOUND_PUSH if warm is None else warm.bound_push
        spush = SLACK_PUSH if warm is None else warm.bound_push
        x = np.where(self.fixed, self.xL, push_inside(x0, np.where(self.free, self.xL, -np.inf),
                                                np.where(self.free, self.xU, np.inf), push))
        _, g = nlp.values(x)
        s = push_inside(g, self.gL, self.gU, spush)
        s[self.eq] = self.gL[self.eq]
        self.x, self.s = x, s
        if warm is None:
            self.y, self.Z = np.zeros(nlp.ng), np.ones(b.size)   # bound duals start at 1 (IPOPT's bound_mult_init_val)
        else:
            # the multipliers split into the bound duals of each side (CasADi's signs: lam > 0 at an
            # upper bound), pushed to at least mult_push (IPOPT's warm_start_mult_bound_push)
            lx, lg = np.asarray(warm.lam_x, float), np.asarray(warm.lam_g, float)
            self.y = np.where(np.isnan(lg), 0.0, lg)
            self.d = b.distances(self.x, self.s)
            # a NaN multiplier (no previous value: a receding horizon's new tail) starts cold, at 1
            split = np.concatenate([-lx[b.ixL], lx[b.ixU], -lg[b.isL], lg[b.isU]])
            self.Z = np.where(np.isnan(split), 1.0, np.maximum(split, warm.mult_push))
            self.free_mode = self.free_mode and warm.free_mode
            avg = float(np.mean(self.d * self.Z)) if b.size else 0.0     # the start's average complementarity
            self.mu_max = self.mu_cap = max(self.mu_min, avg if warm.mu_max is None else warm.mu_max)
            self.mu = min(self.mu_cap, max(self.mu_min, avg if warm.mu_init is None else warm.mu_init))
        self.d = b.distances(self.x, self.s)
        self.sum_log_d = float(np.sum(np.log(self.d)))
        self.ev = nlp.evaluate(self.x, self.y, self.sigma_g(self.Z / self.d))
        theta0 = float(np.sum(np.abs(g - self.s)))
        # W&B eq. (21) and the switching rule's threshold (the paragraph before eq. (19))
        self.theta_max, self.theta_min = THETA_MAX_FACT * max(1.0, theta0), THETA_MIN_FACT * max(1.0, theta0)
        it, status = 0, None
        while status is None:        # step() ends the solve at the latest at it == max_iter
            status = self.step(it, callback, last=it == max_iter)
            it += 1
        return self._outcome(self.x, self.y, self.Z, status, it - 1)

    def step(self, it: int, callback, last: bool) -> str | None:
        """One Newton step with line search; a status when the solve ends here, else None."""
        self.it = it
        s, y, Z, ev = self.s, self.y, self.Z, self.ev
        f, g, grad, J = ev.f, ev.g, ev.grad, ev.J
        if not (np.isfinite(f) and np.all(np.isfinite(g)) and np.all(np.isfinite(grad))):
            return "Invalid_Number_Detected"
        d = self.d
        jty = J.T @ y
        prim = g - s
        opt = _Optimality(self, grad + jty, y, Z, d, prim)
        err0 = opt.error(0.0)                  # W&B eqs. (5), (6)
        if callback is not None:
            callback(it, f)
        if err0 <= self.tol:
            return SUCCESS
        if last:
            return "Maximum_Iterations_Exceeded"

        sig = Z / d
        sig_s = self.sigma_g(sig)
        chol = self._factorise(ev, sig)
        if chol is None:
            return "Error_In_Step_Computation"
        newton = _Newton(self, chol, J, grad, jty, d, sig, sig_s)
        self.update_mu(newton, f, prim, d, Z, opt)
        mu = self.mu
        tau = max(TAU_MIN, 1.0 - mu)           # W&B eq. (8)
        step = newton.direction(prim, mu, tau)
        if not np.all(np.isfinite(step.dx)):
            return "Error_In_Step_Computation"
        search = _LineSearch(self, newton, f, prim, d, grad, step, tau, self.sum_log_d)
        accepted = search.run()
        if accepted is None:
            if self.free_mode:                 # IPOPT too leaves the free mode here (NWW)
                self._monotone_from(d, Z)
                return None
            return "Search_Direction_Becomes_Too_Small"
        trial, used, alpha, f_type = accepted
        if not f_type:                         # W&B eq. (22): an h-type step augments the filter
            theta, phi = search.theta, search.phi
            self.filter = np.vstack([self.filter, [(1.0 - GAMMA_THETA) * theta, phi - GAMMA_PHI * theta]])
        soc = used is not step
        self.soc_steps += soc
        self.trace.append(IterationRecord(it, mu, alpha, self.delta_w, soc, f_type, self.free_mode))
        if DEBUG:
            print(f"{it:3d} f {f:.10g} err {err0:.2e} mu {mu:.1e} a {alpha:.2e} apri {step.a_pri:.2e} "
                  f"adual {step.a_dual:.2e} delta {self.delta_last:.1e} theta {search.theta:.2e} "
                  f"{'f' if f_type else 'h'}{' soc' if soc else ''}{' free' if self.free_mode else ''}")
        self.x, self.s, self.y, self.Z, self.ev = trial.x, trial.s, trial.y, trial.Z, trial.ev
        self.d, self.sum_log_d = trial.d, trial.sum_log_d
        if trial.moved is not None:
            self.bounds.move(*trial.moved)
            self.slacks_moved += trial.moved[0].size
        return None

    # -- pieces ------------------------------------------------------------------------
    def _factorise(self, ev: Evaluation, sig):
        """The factorised condensed matrix H + Sigma_x + J^T Sigma_s J + delta_w I
        (:class:`_Factor`), delta_w from W&B's inertia correction (Sec. 3.1, Algorithm IC:
        delta_w^0 first, then kappa_w^- times the last delta_w; raised by bar kappa_w^+ while
        no delta_w has been needed yet, else by kappa_w^+); the rows and columns of fixed
        variables are the identity's.  With a border: the banded block's Cholesky factor and
        the Cholesky factor of its Schur complement (the bordered band: both positive
        definite exactly when the whole matrix is, so the inertia test is unchanged)."""
        nlp, nb = self.nlp, self.nb
        ab0 = np.ascontiguousarray(nlp.band(ev), dtype=float).reshape(-1)
        ab0[self.fixed_flat] = 0.0
        diag = np.where(self.free, self.bounds.to_x_abs(sig), 1.0)
        if self.border:
            cols = np.array(nlp.border_columns(ev), dtype=float)       # (nx, border), banded order
            fb = self.fixed_border
            cols[:nb][self.fixed_bpos] = 0.0
            cols[:, fb] = 0.0
            cols[nb:][fb] = 0.0
            C0, D0 = cols[:nb], cols[nb:]
            dborder = np.empty(self.border)
            dborder[self.pos_border] = diag[~self.in_band]
            free_border = ~fb
        delta = 0.0
        while True:
            ab = ab0.copy()
            ab[self.diag_flat] += diag[self.in_band] + np.where(self.free[self.in_band], delta, 0.0)
            self.factorisations += 1
            try:
                chol = _pbtrf(ab.reshape(nlp.bandwidth + 1, nb)) if nb else np.zeros((nlp.bandwidth + 1, 0))
                factor = _Factor(chol, nb)
                if self.border:
                    D = D0 + np.diag(dborder + np.where(free_border, delta, 0.0))
                    X = _pbtrs(chol, C0) if nb else C0
                    S = D - C0.T @ X
                    factor = _Factor(chol, nb, C0, X, sla.cho_factor(S, lower=False, check_finite=False))
            except sla.LinAlgError:
                if delta == 0.0:
                    delta = DELTA_W0 if self.delta_last == 0.0 else max(DELTA_MIN, KAPPA_W_MINUS * self.delta_last)
                else:
                    delta *= KAPPA_W_PLUS_FIRST if self.delta_last == 0.0 else KAPPA_W_PLUS
                if delta > DELTA_MAX:
                    return None
                continue
            if delta > 0.0:
                self.delta_last = delta
                self.regularised += 1
                self.delta_w_max = max(self.delta_w_max, delta)
            self.delta_w = delta
            return factor

    def _monotone_from(self, d, Z) -> None:
        """The switch to the monotone mode (NWW; IPOPT's fixed_mu_oracle average_compl)."""
        self.free_mode = False
        self.monotone_at = self.it
        self.mu = max(self.mu_min, min(MONOTONE_INIT_FACTOR * float(np.mean(d * Z)) if Z.size else 0.0, self.mu_cap))
        self.filter = np.empty((0, 2))

    def update_mu(self, newton, f, prim, d, Z, opt: _Optimality) -> None:
        """The barrier weight of this step: the free mode's probing rule (NWW; Mehrotra's
        sigma = (mu_aff / mu_avg)^3) while the (f, theta) filter of the free-mode iterates
        accepts this one, else W&B eq. (7) once E_mu <= kappa_epsilon mu; the line-search
        filter is reset when mu changes (W&B Algorithm A)."""
        mu_old = self.mu
        if self.free_mode:
            theta = float(np.sum(np.abs(prim)))
            if self.history and any(f > fj - GAMMA_PHI * tj and theta > (1.0 - GAMMA_THETA) * tj
                                    for fj, tj in self.history):
                # no progress against every earlier free-mode iterate in objective or in
                # constraint violation (IPOPT's obj-constr-filter): monotone mode from here
                self._monotone_from(d, Z)
            else:
                self.history.append((f, theta))
                mu_avg = float(np.mean(d * Z)) if Z.size else 0.0
                if self.mu_max is None:
                    self.mu_max = MU_MAX_FACTOR * mu_avg
                sigma = 0.0                                     # no bounds: no barrier
                if mu_avg > 0:
                    aff = newton.direction(prim, 0.0, 1.0)      # the affine-scaling probe
                    compl_aff = float(np.mean((d + aff.a_pri * aff.dd) * (Z + aff.a_dual * aff.dZ)))
                    sigma = min(1.0, (compl_aff / mu_avg) ** 3)
                self.mu = min(max(self.mu_min, sigma * mu_avg), self.mu_max)
        if not self.free_mode:
            while self.mu > self.mu_min and opt.error(self.mu) <= KAPPA_EPS * self.mu:
                self.mu = max(self.mu_min, min(KAPPA_MU * self.mu, self.mu ** THETA_MU))
        if self.mu != mu_old:
            self.filter = np.empty((0, 2))

    def _outcome(self, x, y, Z, status: str, it: int) -> InteriorOutcome:
        nlp = self.nlp
        f, g = nlp.values(x)
        lam_fixed = np.zeros(nlp.nx)
        if self.fixed.any() and getattr(self, "ev", None) is not None:
            lam_fixed = -(self.ev.grad + self.ev.J.T @ y)
        lam_x = np.where(self.fixed, lam_fixed, self.bounds.to_x(Z))  # CasADi's sign: > 0 at an upper bound
        return InteriorOutcome(x=x, g=g, lam_x=lam_x, lam_g=y, objective=f, status=status, iterations=it,
                               solve_s=time.perf_counter() - self.t0, factorisations=self.factorisations,
                               setup_s=self.setup_s, regularised=self.regularised, delta_w_max=self.delta_w_max,
                               soc_steps=self.soc_steps, invalid_trials=self.invalid_trials,
                               monotone_at=self.monotone_at, slacks_moved=self.slacks_moved,
                               trace=tuple(self.trace))


class _Optimality:
    """The scaled optimality error E_mu of W&B eq. (5) at one iterate, for any barrier
    weight mu (s_d, s_c as after W&B eq. (6))."""

    def __init__(self, ip: InteriorPoint, grad_jty, y, Z, d, prim):
        b = ip.bounds
        lag_x = np.where(ip.free, grad_jty + b.to_x(Z), 0.0)
        lag_s = -y + b.to_s(Z)
        lag_s[ip.ieq] = 0.0                    # an equality row has no slack
        z_sum = float(np.sum(Z))
        s_d = max(S_MAX, (np.abs(y).sum() + z_sum) / max(ip.nlp.ng + b.size, 1)) / S_MAX
        self.s_c = max(S_MAX, z_sum / max(b.size, 1)) / S_MAX
        dual = max(float(np.max(np.abs(lag_x))), float(np.max(np.abs(lag_s), initial=0.0)))
        self.base = max(dual / s_d, float(np.max(np.abs(prim), initial=0.0)))
        self.dz = d * Z

    def error(self, mu: float) -> float:
        return max(self.base, float(np.max(np.abs(self.dz - mu), initial=0.0)) / self.s_c)


@dataclass(frozen=True)
class _Step:
    dx: np.ndarray
    ds: np.ndarray
    dy: np.ndarray
    dZ: np.ndarray
    dd: np.ndarray           # how the bound distances change along (dx, ds)
    a_pri: float             # fraction-to-the-boundary step lengths (W&B eq. (15))
    a_dual: float


_DPBTRF, _DPBTRS = sla.get_lapack_funcs(("pbtrf", "pbtrs"), dtype=np.float64)


def _pbtrf(ab: np.ndarray) -> np.ndarray:
    """LAPACK's banded Cholesky factor (upper storage) of ``ab`` (scipy.linalg.cholesky_banded
    without its argument checks); LinAlgError where ``ab`` is not positive definite."""
    c, info = _DPBTRF(ab, lower=0, overwrite_ab=1)
    if info != 0:
        raise sla.LinAlgError(f"{info}-th leading minor not positive definite" if info > 0 else "dpbtrf")
    return c


def _pbtrs(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The solution of the banded system factorised by :func:`_pbtrf` (scipy.linalg.cho_solve_banded
    without its argument checks)."""
    x, info = _DPBTRS(c, b, lower=0)
    if info != 0:
        raise ValueError(f"dpbtrs: illegal value in argument {-info}")
    return x


class _Factor:
    """A factorised condensed matrix in the banded order: the banded block's Cholesky factor
    and, with a border, the border columns C, X = A^-1 C and the Cholesky factor of the
    Schur complement S = D - C^T A^-1 C (the block elimination of a bordered band, or
    arrowhead matrix: the Schur complement approach of Zavala, Laird & Biegler, "Interior-
    point decomposition approaches for parallel solution of large-scale nonlinear parameter
    estimation problems", Chem. Eng. Sci. 63(19), 2008; Gondzio & Grothey, "Exploiting
    structure in parallel implementation of interior point methods for optimization",
    Comput. Manag. Sci. 6(2), 2009)."""

    def __init__(self, chol, nb: int, C=None, X=None, schur=None):
        self.chol, self.nb, self.C, self.X, self.schur = chol, nb, C, X, schur

    def solve(self, r: np.ndarray) -> np.ndarray:
        """The solution of the factorised system for the right-hand side r (banded order)."""
        nb = self.nb
        t = _pbtrs(self.chol, r[:nb]) if nb else r[:0]
        if self.schur is None:
            return t
        dz = sla.cho_solve(self.schur, r[nb:] - self.C.T @ t, check_finite=False)
        return np.concatenate([t - self.X @ dz, dz])


class _Newton:
    """The factorised Newton system at one iterate: steps for any mu and residual."""

    def __init__(self, ip: InteriorPoint, chol, J, grad, jty, d, sig, sig_s):
        self.ip, self.chol, self.J = ip, chol, J
        self.d, self.sig, self.sig_s = d, sig, sig_s
        self.inv_d = 1.0 / d
        b = ip.bounds
        self.gj = np.where(ip.free, grad + jty, 0.0)
        self.bx, self.bs = np.where(ip.free, b.to_x(self.inv_d), 0.0), b.to_s(self.inv_d)

    def direction(self, r3: np.ndarray, mu: float, tau: float) -> _Step:
        """The Newton step of the barrier problem with weight mu and constraint residual r3
        (W&B eq. (13) condensed onto dx; the slack, multiplier and bound-dual steps from dx).
        The equality rows' multiplier steps come from the regularised system (delta_c =
        DELTA_C), refined REFINE_STEPS times against delta_c = 0 (each pass leaves the rows'
        linearised residual delta_c times smaller)."""
        ip, b = self.ip, self.ip.bounds
        mu_d = mu * self.inv_d
        r1 = self.gj + mu * self.bx
        r2 = mu * self.bs - ip.y
        ieq = ip.ieq
        r2[ieq] = 0.0
        rhs = -(r1 + self.J.T @ (self.sig_s * r3 + r2))
        dx = self._solve(rhs)
        ds = self.J @ dx + r3
        dy = self.sig_s * ds + r2
        if ieq.size:
            JE = self.J[ieq]
            dyE = last = dy[ieq]
            for _ in range(REFINE_STEPS):
                # the rows' linearised residual is delta_c last: K_reg e = (0, -delta_c last),
                # condensed: (H + Sigma + J' S J) ex = -J_E' last, ey = J_E ex / delta_c + last
                ex = self._solve(-(JE.T @ last))
                last = self.sig_s[ieq] * (JE @ ex) + last
                dx = dx + ex
                dyE = dyE + last
            ds = self.J @ dx + r3
            dy = self.sig_s * ds + r2
            dy[ieq] = dyE
            ds[ieq] = 0.0
        dd = b.steps(dx, ds)
        dZ = mu_d - ip.Z - self.sig * dd
        return _Step(dx, ds, dy, dZ, dd, max_step(self.d, dd, tau), max_step(ip.Z, dZ, tau))

    def _solve(self, rhs: np.ndarray) -> np.ndarray:
        """dx from the condensed matrix for the right-hand side rhs (fixed variables: 0)."""
        ip, nlp = self.ip, self.ip.nlp
        rhs = np.where(ip.fixed, 0.0, rhs)
        rhs_b = np.empty(nlp.nx)
        rhs_b[nlp.pos] = rhs
        dx = self.chol.solve(rhs_b)[nlp.pos]
        dx[ip.fixed] = 0.0
        return dx


class _LineSearch:
    """W&B's filter line search with second-order corrections (Sec. 2.3, 2.4, Algorithm A,
    with IPOPT's constants), for one step."""

    def __init__(self, ip: InteriorPoint, newton: _Newton, f, prim, d, grad, step: _Step, tau: float,
                 sum_log_d: float):
        self.ip, self.newton, self.prim, self.step, self.tau = ip, newton, prim, step, tau
        mu = ip.mu
        self.theta = float(np.sum(np.abs(prim)))
        self.phi = f - mu * sum_log_d
        self.d_phi = float(grad @ step.dx - mu * np.sum(step.dd / d))
        # alpha_min, W&B eq. (23)
        if self.d_phi < 0.0:
            sw = (DELTA_SW * self.theta ** S_THETA / (-self.d_phi) ** S_PHI) if self.theta <= ip.theta_min else np.inf
            self.a_min = GAMMA_ALPHA * min(GAMMA_THETA, GAMMA_PHI * self.theta / -self.d_phi, sw)
        else:
            self.a_min = GAMMA_ALPHA * GAMMA_THETA


    def acceptable(self, theta_t: float, phi_t: float, alpha: float) -> tuple[bool, bool]:
        """(accepted, f-type step) for a trial point at step length alpha: theta_max (W&B
        eq. (21)), the filter, then the Armijo test (eq. (20)) where the switching rule
        (eq. (19)) holds and theta <= theta_min, else sufficient decrease (eqs. (18a), (18b))."""
        ip = self.ip
        if not (np.isfinite(phi_t) and theta_t <= ip.theta_max):
            return False, False
        slack = 10.0 * np.finfo(float).eps * abs(self.phi)
        filt = ip.filter
        if filt.size and np.any((theta_t >= filt[:, 0]) & (phi_t >= filt[:, 1] - slack)):
            return False, False
        switching = self.d_phi < 0.0 and alpha * (-self.d_phi) ** S_PHI > DELTA_SW * self.theta ** S_THETA
        if self.theta <= ip.theta_min and switching:
            return phi_t <= self.phi + ETA_PHI * alpha * self.d_phi + slack, True
        return (theta_t <= (1.0 - GAMMA_THETA) * self.theta or phi_t <= self.phi - GAMMA_PHI * self.theta + slack,
                False)

    def trial(self, step: _Step, alpha: float) -> _Trial | None:
        """The trial point at step length alpha, with its duals and its evaluation (kept:
        an accepted trial's evaluation serves the next iteration), or None where it is
        not finite or not interior."""
        ip, b = self.ip, self.ip.bounds
        xt, st = ip.x + alpha * step.dx, ip.s + alpha * step.ds
        dt = b.distances(xt, st)
        moved = None
        s_min = EPS * min(1.0, ip.mu)
        if np.any(dt < s_min):
            # IPOPT's safe slack (CalculateSafeSlack, slack_move): a distance that rounding
            # has taken below eps min(1, mu) -- the fraction-to-the-boundary rule with tau =
            # 1 - mu leaves only (1 - tau) d, below the bound's own precision -- is set to
            # min(max(mu / z, s_min), max(dt, 0) + slack_move max(1, |bound|)) and the bound
            # moved by the difference when the trial is accepted (W&B Sec. 3.5)
            small = np.flatnonzero(dt < s_min)
            new = np.minimum(np.maximum(ip.mu / ip.Z[small], s_min),
                             np.maximum(dt[small], 0.0) + SLACK_MOVE * np.maximum(1.0, np.abs(b.values()[small])))
            moved = (small, new - dt[small])
            dt[small] = new
        yt = ip.y + alpha * step.dy
        # the bound duals' step (W&B eq. (14c)), kept within kappa_Sigma of mu / distance (W&B eq. (16))
        Zt = np.clip(ip.Z + step.a_dual * step.dZ, ip.mu / (KAPPA_SIGMA * dt), KAPPA_SIGMA * ip.mu / dt)
        ev = ip.nlp.evaluate(xt, yt, ip.sigma_g(Zt / dt))
        if not (np.isfinite(ev.f) and np.all(np.isfinite(ev.g))):
            ip.invalid_trials += 1             # rejected: the step is cut back
            return None
        sum_log = float(np.sum(np.log(dt)))
        return _Trial(xt, st, yt, Zt, ev, float(np.sum(np.abs(ev.g - st))), ev.f - ip.mu * sum_log, dt, sum_log,
                      moved)

    def run(self):
        """(the accepted trial, the step used, alpha, f-type), or None."""
        step = self.step
        alpha = step.a_pri
        if float(np.max(np.abs(step.dx) / (1.0 + np.abs(self.ip.x)))) < TINY_STEP:
            t = self.trial(step, alpha)                      # a tiny step: taken as it is
            return (t, step, alpha, True) if t is not None else None
        first = True
        while alpha >= self.a_min:
            t = self.trial(step, alpha)
            if t is not None:
                ok, f_type = self.acceptable(t.theta, t.phi, alpha)
                if ok:
                    return t, step, alpha, f_type
                if first and t.theta >= self.theta:
                    soc = self._second_order_corrections(alpha, t.ev.g - t.s)
                    if soc is not None:
                        return soc
            first = False
            alpha *= 0.5
        return None

    def _second_order_corrections(self, alpha: float, c_trial: np.ndarray):
        """Up to MAX_SOC corrected steps against the constraints' curvature (W&B Sec. 2.4,
        up to Step A-5.9: c_soc = alpha c_k + c(x_k + alpha d), the same matrix; stop when
        theta does not fall by kappa_soc)."""
        c_soc, theta_old = alpha * self.prim + c_trial, self.theta
        for _ in range(MAX_SOC):
            soc = self.newton.direction(c_soc, self.ip.mu, self.tau)
            t = self.trial(soc, soc.a_pri)
            if t is None:
                return None
            ok, f_type = self.acceptable(t.theta, t.phi, alpha)
            if ok:
                return t, soc, soc.a_pri, f_type
            if not t.theta <= KAPPA_SOC * theta_old:
                return None
            theta_old = t.theta
            c_soc = soc.a_pri * c_soc + (t.ev.g - t.s)
        return None


@dataclass(frozen=True)
class _Trial:
    x: np.ndarray
    s: np.ndarray
    y: np.ndarray
    Z: np.ndarray
    ev: Evaluation
    theta: float
    phi: float
    d: np.ndarray            # the bound distances there
    sum_log_d: float
    moved: tuple | None = None   # (entries, amounts): bounds moved by the safe-slack rule


class _Bounds:
    """The finite bounds of x and of the slacks s, as one compact vector of distances
    (x - xL, xU - x, s - gL, gU - s, in that order) with one dual each."""

    def __init__(self, xL, xU, gL, gU, free):
        self.xL, self.xU, self.gL, self.gU = xL, xU, gL, gU
        self.ixL = np.flatnonzero(np.isfinite(xL) & free)
        self.ixU = np.flatnonzero(np.isfinite(xU) & free)
        self.isL = np.flatnonzero(np.isfinite(gL))
        self.isU = np.flatnonzero(np.isfinite(gU))
        c = np.cumsum([0, self.ixL.size, self.ixU.size, self.isL.size, self.isU.size])
        self.parts = [slice(c[i], c[i + 1]) for i in range(4)]
        self.size = int(c[-1])
        self.nx, self.ng = xL.size, gL.size
        self._sums(c)

    def distances(self, x, s):
        return np.concatenate([x[self.ixL] - self.xL[self.ixL], self.xU[self.ixU] - x[self.ixU],
                               s[self.isL] - self.gL[self.isL], self.gU[self.isU] - s[self.isU]])

    def values(self):
        """The bounds themselves, in the order of :meth:`distances`."""
        return np.concatenate([self.xL[self.ixL], self.xU[self.ixU], self.gL[self.isL], self.gU[self.isU]])

    def move(self, entries: np.ndarray, amounts: np.ndarray) -> None:
        """Bounds (entries in the order of :meth:`distances`) moved outward by ``amounts`` (IPOPT's
        slack_move: the lower bounds down, the upper bounds up)."""
        for part, arr, idx, sign in ((self.parts[0], self.xL, self.ixL, -1.0), (self.parts[1], self.xU, self.ixU, 1.0),
                                     (self.parts[2], self.gL, self.isL, -1.0), (self.parts[3], self.gU, self.isU, 1.0)):
            sel = (entries >= part.start) & (entries < part.stop)
            if sel.any():
                arr[idx[entries[sel] - part.start]] += sign * amounts[sel]

    def steps(self, dx, ds):
        """How the distances change along (dx, ds)."""
        return np.concatenate([dx[self.ixL], -dx[self.ixU], ds[self.isL], -ds[self.isU]])

    def _sums(self, c) -> None:
        """The sums into x and s as sparse matrices (one matrix-vector product each)."""
        def gather(n, i_lo, i_up, lo, up, sign_lo):
            rows = np.concatenate([i_lo, i_up])
            cols = np.concatenate([np.arange(c[lo], c[lo + 1]), np.arange(c[up], c[up + 1])])
            vals = np.concatenate([np.full(i_lo.size, sign_lo), np.ones(i_up.size)])
            return sparse.csr_matrix((vals, (rows, cols)), shape=(n, self.size))

        self._x = gather(self.nx, self.ixL, self.ixU, 0, 1, -1.0)
        self._x_abs = gather(self.nx, self.ixL, self.ixU, 0, 1, 1.0)
        self._s = gather(self.ng, self.isL, self.isU, 2, 3, -1.0)
        self._s_abs = gather(self.ng, self.isL, self.isU, 2, 3, 1.0)

    def to_x(self, v):
        """Upper-bound entries minus lower-bound entries, in x (a dual's force on x)."""
        return self._x @ v

    def to_s(self, v):
        return self._s @ v

    def to_x_abs(self, v):
        return self._x_abs @ v

    def to_s_abs(self, v):
        return self._s_abs @ v

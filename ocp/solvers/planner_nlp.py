"""The planner's NLP as a banded NLP (:class:`cvtplan.ocp.solvers.banded.BandedNlp`), and its solve.

The condensed transcription (:mod:`cvtplan.ocp.formulation.transcription`) has, per interval k, the local
variables w_k = (x_k, x_{k+1}, S_k, I+_k) and local constraint rows; neighbouring
intervals share only the knot ratio.  Ordered interval by interval
(x_0, S_0, I+_0, x_1, S_1, ...), H + J^T diag(sigma) J is banded with half-bandwidth
2d + 1 (7 for Radau 3).  :class:`PlannerNlp` evaluates everything a Newton step needs
with one call of the interval functions mapped over the intervals (CasADi writing into
numpy buffers in place), and sums the per-interval block entries into the band.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np
from scipy import sparse

from cvtplan.ocp.solvers import interior
from cvtplan.ocp.solvers.banded import Evaluation, bound_call

#: Threads of the mapped interval evaluations, from THREAD_MIN_INTERVALS intervals on (fewer:
#: one serial map; a receding-horizon window of 20 intervals evaluated in 0.16 ms serially
#: against 2.6 ms with two threads, measured 2026-12-25 on the shared 2-core VM: the threads'
#: start-up costs more than the work).
MAP_THREADS = 2
THREAD_MIN_INTERVALS = 1000


class PlannerNlp:
    """The NLP of one :class:`cvtplan.ocp.formulation.transcription.Transcription`, evaluated block by block.

    Holds the mapped interval functions (made once per NLP structure and kept with it),
    this transcription's parameter values and bounds, and the index maps from local block
    entries to the global vectors and to the banded matrix.
    """

    def __init__(self, tr):
        st = tr.structure
        b = st.blocks
        if b is None:
            raise ValueError("this NLP was built without its interval blocks")
        n = st.n_intervals
        self.n_intervals = n
        self.iw, self.ig = b["iw"], b["ig"]
        self.nw, self.ngl = self.iw.shape[0], self.ig.shape[0]
        self.nx, self.ng = st.layout.size, st.rows.size
        self.lbx, self.ubx = np.asarray(tr.lbx, float), np.asarray(tr.ubx, float)
        self.lbg, self.ubg = np.asarray(tr.lbg, float), np.asarray(tr.ubg, float)
        nq = b["nq"]
        self.jr, self.jc = np.asarray(b["jac_rc"][0]), np.asarray(b["jac_rc"][1])
        # banded order: interval by interval, (x_k, S_k, I+_k), then the last knot
        d = (self.nw - 2) // 2
        m = 2 * d + 1
        offs = np.concatenate([[0, m], np.arange(1, 2 * d + 1)])     # local entry -> offset in interval
        self.bandwidth = m
        self.pos = np.empty(self.nx, dtype=np.int64)                 # global index -> banded index
        self.pos[self.iw] = offs[:, None] + m * np.arange(n)[None, :]
        a, bb = np.meshgrid(np.arange(self.nw), np.arange(self.nw), indexing="ij")
        keep = offs[a] <= offs[bb]
        self.pair_a, self.pair_b = a[keep], bb[keep]                 # the local pairs in the band
        # pair p of interval k lands in row m + offs[a] - offs[b], column k m + offs[b] of
        # the banded storage: for one pair, a strided slice over the intervals
        self.pair_row = m + offs[self.pair_a] - offs[self.pair_b]
        self.pair_col0 = offs[self.pair_b]
        mapped = b.get("mapped")
        if mapped is None:
            mapped = b["mapped"] = _mapped(b, n, self.pair_a, self.pair_b)
        # evaluation buffers: CasADi reads and writes these arrays in place (column-major
        # (rows, N) matrices are C-order (N, rows) arrays: interval-major, as used here)
        self.iwT, self.igT = np.ascontiguousarray(self.iw.T), np.ascontiguousarray(self.ig.T)
        self.W = np.zeros((n, self.nw))
        self.Q = np.ascontiguousarray(np.asarray(tr.p[:nq * n], float).reshape(n, nq))
        self.WT = np.ascontiguousarray(np.tile(np.asarray(tr.p[nq * n:], float), (n, 1)))
        self.LG = np.zeros((n, self.ngl))
        self.SG = np.zeros((n, self.ngl))
        self.G = np.zeros((n, self.ngl))
        self.F = np.zeros(n)
        self.JNZ, self.GR = np.zeros((n, self.jr.size)), np.zeros((n, self.nw))
        self.PAIRS = np.zeros((n, self.pair_a.size))
        self._values = bound_call(mapped[0], [self.W, self.Q, self.WT], [self.G, self.F])
        self._newton = bound_call(mapped[1], [self.W, self.Q, self.WT, self.LG, self.SG],
                               [self.G, self.F, self.JNZ, self.GR, self.PAIRS])
        # the global Jacobian as CSR: entry (k, e) is row ig[jr_e, k], column iw[jc_e, k]
        grow = self.igT[:, self.jr].ravel()
        gcol = self.iwT[:, self.jc].ravel()
        perm = np.lexsort((gcol, grow))
        self.csr_perm = perm
        self.csr_indices = gcol[perm].astype(np.int32)
        self.csr_indptr = np.searchsorted(grow[perm], np.arange(self.ng + 1)).astype(np.int32)

    # -- the BandedNlp interface ----------------------------------------------------------
    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """f and g at x."""
        np.take(x, self.iwT, out=self.W)
        self._values()
        g = np.empty(self.ng)
        g[self.igT] = self.G
        return float(np.sum(self.F)), g

    def evaluate(self, x: np.ndarray, y: np.ndarray, sigma_g: np.ndarray) -> Evaluation:
        """Everything a Newton step needs at x, in one call: f, g, grad f, the Jacobian (CSR)
        and, per interval, the band entries of H(y) + J^T diag(sigma_g) J ((pairs, N):
        :meth:`band` sums them)."""
        np.take(x, self.iwT, out=self.W)
        np.take(y, self.igT, out=self.LG)
        np.take(sigma_g, self.igT, out=self.SG)
        self._newton()
        g = np.empty(self.ng)
        g[self.igT] = self.G
        grad = np.bincount(self.iwT.ravel(), weights=self.GR.ravel(), minlength=self.nx)
        J = sparse.csr_matrix((self.JNZ.ravel()[self.csr_perm], self.csr_indices, self.csr_indptr),
                              shape=(self.ng, self.nx))
        return Evaluation(float(np.sum(self.F)), g, grad, J, self.PAIRS.T.copy())

    def band(self, ev: Evaluation) -> np.ndarray:
        """The per-interval band entries of ``ev`` summed into LAPACK upper banded storage."""
        vals = ev.hessian
        m, n = self.bandwidth, self.n_intervals
        ab = np.zeros((m + 1, self.nx))
        for p in range(self.pair_a.size):
            c0 = self.pair_col0[p]
            ab[self.pair_row[p], c0:c0 + m * n:m] += vals[p]
        return ab


def _mapped(b: dict, n: int, pair_a: np.ndarray, pair_b: np.ndarray):
    """The interval functions mapped over n intervals: (g, f), and everything one Newton
    step needs in one call: g, f, the Jacobian and gradient, and the entries (pair_a,
    pair_b) of the interval's block H(lam_g) + J^T diag(sigma) J."""
    loc, jac, grad, hess = b["interval"], b["interval_jac"], b["interval_grad"], b["interval_hess"]
    w, q, wt = loc.sx_in()
    ngl, nw = b["ig"].shape[0], w.numel()
    lam_g = ca.SX.sym("lam_g", ngl)
    sigma = ca.SX.sym("sigma", ngl)
    g, jnz = jac(w, q, wt)
    f, gr = grad(w, q, wt)
    hnz = hess(w, q, wt, 1.0, lam_g)
    jr, jc = (list(map(int, v)) for v in b["jac_rc"])
    hr, hc = (list(map(int, v)) for v in b["hess_rc"])
    J = ca.SX(ca.Sparsity.triplet(ngl, nw, jr, jc), jnz)
    Hu = ca.SX(ca.Sparsity.triplet(nw, nw, hr, hc), hnz)
    M = Hu + Hu.T - ca.diag(ca.diag(Hu)) + ca.mtimes([J.T, ca.diag(sigma), J])
    pairs = ca.vertcat(*[M[int(i), int(j)] for i, j in zip(pair_a, pair_b, strict=True)])
    # common subexpressions of the outputs computed once
    # (dense outputs: the evaluation buffers are full arrays; a pair may be structurally zero)
    newton = ca.Function("interval_newton", [w, q, wt, lam_g, sigma],
                         [ca.densify(e) for e in ca.cse([g, f, jnz, gr, pairs])])
    # two threads (the machines this runs on have two cores or more: 7.2 -> 4.3 ms per
    # 1-h evaluation) on long missions, serial on short ones (THREAD_MIN_INTERVALS); every
    # input is per interval (the weights repeated)
    if n < THREAD_MIN_INTERVALS:
        return loc.map(n, "serial"), newton.map(n, "serial")
    return loc.map(n, "thread", MAP_THREADS), newton.map(n, "thread", MAP_THREADS)


def solve_interior(tr, x0: np.ndarray, tol: float = 1e-8, max_iter: int = 3000,
                   callback=None, adaptive: bool = True, warm: interior.WarmStart | None = None
                   ) -> interior.InteriorOutcome:
    """Solve the transcription ``tr`` from ``x0`` with the banded interior-point method
    (:func:`cvtplan.ocp.solvers.interior.solve`; ``adaptive``, ``callback``, ``warm`` as there).
    The outcome's ``setup_s`` is the time to make the block evaluator (and, once per NLP
    structure, its mapped functions)."""
    t0 = time.perf_counter()
    nlp = PlannerNlp(tr)
    setup_s = time.perf_counter() - t0
    return interior.solve(nlp, x0, tol=tol, max_iter=max_iter, callback=callback, adaptive=adaptive,
                          setup_s=setup_s, warm=warm)

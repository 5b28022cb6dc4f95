"""Any transcription with a global derivative graph as a bordered banded NLP
(:class:`cvtplan.ocp.solvers.banded.BandedNlp` with a ``border``).

The co-design (:class:`cvtplan.ocp.formulation.transcription.JointNlp`: several missions' intervals, the
design variables shared by all of them, the sizing fixed point) and the route NLP
(:func:`cvtplan.ocp.routes.route.build_route_nlp`: distance as the independent variable, time a
state) are NLPs whose condensed Newton matrix H + J^T diag(sigma) J is banded once a few
*border* variables are set apart: the variables that every interval sees.  Ordered
[band variables; border variables], the matrix is an arrowhead (bordered band)

    [ A   C ]        A banded (half-bandwidth u), C dense but with few columns,
    [ C^T D ]        D small and dense,

which :mod:`cvtplan.ocp.solvers.interior` factorises by the Schur complement of A (block
elimination: A = L L^T banded, S = D - C^T A^-1 C dense, O(n u^2 + n u b + b^3) for b
border columns; Zavala, Laird & Biegler 2008; Gondzio & Grothey 2009).

:class:`BorderedNlp` takes the transcription's global functions (IPOPT's ``grad_f``,
``jac_g``, ``hess_lag`` built from the interval blocks, :func:`cvtplan.ocp.formulation.transcription.ipopt_functions`),
so the interior method evaluates exactly the derivatives IPOPT does.  The band order of
the non-border variables is found from the sparsity of H + J^T J alone (reverse
Cuthill-McKee, scipy.sparse.csgraph), with no knowledge of the layout; a structure whose
band would be wider than :data:`MAX_BANDWIDTH` (a row over a whole mission, such as an
energy requirement) is refused (:class:`NotBanded`) and the caller solves it with IPOPT.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from cvtplan.ocp.solvers.banded import Evaluation, bound_call

#: The widest band taken (the planner's intervals give 7 for Radau 3; the co-design's
#: missions and the route's time state a few more).
MAX_BANDWIDTH = 64


class NotBanded(ValueError):
    """The NLP's matrix is not a bordered band of at most MAX_BANDWIDTH."""


def _pairs(r: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the nonzeros (r, c) of a sparse matrix J: every pair of nonzeros (e1, e2) in one row
    (e1 <= e2 in position, each unordered pair once, e1 = e2 included) and that row: the
    terms sigma_r J[r, c_e1] J[r, c_e2] of J^T diag(sigma) J."""
    order = np.lexsort((c, r))
    rs = r[order]
    starts = np.flatnonzero(np.r_[True, rs[1:] != rs[:-1]])
    counts = np.diff(np.r_[starts, rs.size])
    e1s, e2s, rows = [], [], []
    for m in np.unique(counts):
        st = starts[counts == m]
        a, b = np.triu_indices(int(m))
        idx = st[:, None] + np.arange(m)[None, :]             # (rows, m): positions in the sorted order
        e1s.append(order[idx[:, a]].ravel())
        e2s.append(order[idx[:, b]].ravel())
        rows.append(np.repeat(rs[st], a.size))
    cat = (lambda v: np.concatenate(v) if v else np.zeros(0, dtype=np.int64))
    return cat(e1s), cat(e2s), cat(rows)


class BorderedNlp:
    """The transcription ``tr`` (an :class:`cvtplan.ocp.formulation.transcription.Nlp` with a global graph)
    with ``border`` (global variable indices) as the dense border of the banded order.

    One CasADi call per Newton step (f, grad f, g and the nonzeros of J and of the upper
    Hessian, from IPOPT's functions of the blocks, into numpy buffers); the entries of
    H + J^T diag(sigma) J are summed into the band and the border columns by index maps
    made once per structure (np.bincount)."""

    def __init__(self, tr, border: np.ndarray):
        st = tr.structure
        self.p = np.asarray(tr.p, float)
        self.nx, self.ng = int(tr.layout.size), int(tr.lbg.size)
        self.lbx, self.ubx = np.asarray(tr.lbx, float), np.asarray(tr.ubx, float)
        self.lbg, self.ubg = np.asarray(tr.lbg, float), np.asarray(tr.ubg, float)
        border = np.unique(np.asarray(border, dtype=np.int64))
        cache = st.solvers.setdefault("bordered", {})
        key = ("structure", tuple(border.tolist()))
        if key not in cache:
            cache[key] = _Structure(st, self.nx, self.ng, border)
        self.s = S = cache[key]
        self.pos, self.bandwidth, self.border = S.pos, S.bandwidth, S.border
        self.nb = self.nx - self.border
        # evaluation buffers (CasADi reads and writes them in place)
        self.X, self.P, self.Y = np.zeros(self.nx), self.p.copy(), np.zeros(self.ng)
        self.F, self.GR, self.G = np.zeros(1), np.zeros(self.nx), np.zeros(self.ng)
        self.JNZ, self.HNZ = np.zeros(S.jnz), np.zeros(S.hnz)
        self._values = bound_call(S.values, [self.X, self.P], [self.F, self.G])
        self._newton = bound_call(S.newton, [self.X, self.P, self.Y], [self.F, self.GR, self.G, self.JNZ, self.HNZ])

    # -- the BandedNlp interface ----------------------------------------------------------
    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.X[:] = x
        self._values()
        return float(self.F[0]), self.G.copy()

    def evaluate(self, x: np.ndarray, y: np.ndarray, sigma_g: np.ndarray) -> Evaluation:
        S = self.s
        self.X[:] = x
        self.Y[:] = y
        self._newton()
        J = sparse.csr_matrix((self.JNZ[S.csr_perm], S.csr_indices, S.csr_indptr), shape=(self.ng, self.nx))
        flat = np.bincount(S.h_target, weights=self.HNZ[S.h_source], minlength=S.size)
        w = np.asarray(sigma_g, float)[S.p_row] * self.JNZ[S.p_e1] * self.JNZ[S.p_e2]
        flat += np.bincount(S.p_target, weights=w[S.p_source], minlength=S.size)
        return Evaluation(float(self.F[0]), self.G.copy(), self.GR.copy(), J, flat)

    def band(self, ev: Evaluation) -> np.ndarray:
        nb, u = self.nb, self.bandwidth
        return ev.hessian[:(u + 1) * nb].reshape(u + 1, nb)

    def border_columns(self, ev: Evaluation) -> np.ndarray:
        nb, u = self.nb, self.bandwidth
        return ev.hessian[(u + 1) * nb:].reshape(self.nx, self.border)


class _Structure:
    """What a bordered NLP's evaluations share: the functions, the banded order, the maps."""

    def __init__(self, st, nx: int, ng: int, border: np.ndarray):
        nlp, fn = st.nlp, st.functions
        x, p = nlp["x"], nlp["p"]
        lg = ca.MX.sym("lam_g", ng)
        f, grad = fn["grad_f"](x, p)
        g, J = fn["jac_g"](x, p)
        H = fn["hess_lag"](x, p, 1.0, lg)
        jsp, hsp = J.sparsity(), H.sparsity()
        self.jnz, self.hnz = jsp.nnz(), hsp.nnz()
        self.values = ca.Function("bordered_values", [x, p], [nlp["f"], nlp["g"]])
        self.newton = ca.Function("bordered_newton", [x, p, lg],
                                  [f, ca.densify(grad), g, J.nz[:] if self.jnz else ca.MX(0, 1),
                                   H.nz[:] if self.hnz else ca.MX(0, 1)])
        jr, jc = (np.asarray(v, dtype=np.int64) for v in jsp.get_triplet())
        hr, hc = (np.asarray(v, dtype=np.int64) for v in hsp.get_triplet())
        self.pos, self.bandwidth = _order(nx, ng, jr, jc, hr, hc, border)
        self.border = b = int(border.size)
        nb, u = nx - b, self.bandwidth
        self.size = (u + 1) * nb + nx * b
        pos = self.pos

        def targets(pa, pb):
            """Flat targets of symmetric entries at positions (pa, pb): (entry, target) pairs."""
            lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
            ent = np.arange(lo.size)
            in_band = hi < nb
            t_band = (u + lo - hi) * nb + hi
            off = (u + 1) * nb
            t_col = off + lo * b + (hi - nb)                  # column hi of the border, row lo
            t_mir = off + hi * b + (lo - nb)                  # both in the border: the mirror entry
            mir = (lo >= nb) & (lo != hi)
            src = np.concatenate([ent[in_band], ent[~in_band], ent[mir]])
            tgt = np.concatenate([t_band[in_band], t_col[~in_band], t_mir[mir]])
            return src, tgt

        self.h_source, self.h_target = targets(pos[hr], pos[hc])
        e1, e2, row = _pairs(jr, jc)
        self.p_e1, self.p_e2, self.p_row = e1, e2, row
        self.p_source, self.p_target = targets(pos[jc[e1]], pos[jc[e2]])
        # the Jacobian as CSR: the nonzeros (CasADi's column-major order) sorted by row
        perm = np.lexsort((jc, jr))
        self.csr_perm = perm
        self.csr_indices = jc[perm].astype(np.int32)
        self.csr_indptr = np.searchsorted(jr[perm], np.arange(ng + 1)).astype(np.int32)


def _order(nx, ng, jr, jc, hr, hc, border) -> tuple[np.ndarray, int]:
    """The banded order (pos) and its half-bandwidth from the sparsity of H + J^T J, the
    border last: the narrower of reverse Cuthill-McKee on the rest and the order of each
    variable's mean row (rows numbered interval by interval, as the route's are, put each
    interval's variables together and a shared knot between its two intervals)."""
    band = np.ones(nx, bool)
    band[border] = False
    # a row over more band variables than a band of MAX_BANDWIDTH can hold (a mission's
    # energy in one row) is refused before J^T J is formed (it would be dense)
    per_row = np.bincount(jr[band[jc]], minlength=ng)
    if per_row.size and per_row.max() > 2 * MAX_BANDWIDTH + 1:
        raise NotBanded(f"a row over {per_row.max()} variables of the band")
    J = sparse.csr_matrix((np.ones(jr.size), (jr, jc)), shape=(ng, nx))
    H = sparse.csr_matrix((np.ones(hr.size), (hr, hc)), shape=(nx, nx))
    M = (H + H.T + J.T @ J).tocsr()
    inner = np.flatnonzero(band)
    Mi = M[inner][:, inner].tocoo()
    rows_of = np.bincount(jc, weights=jr, minlength=nx) / np.maximum(np.bincount(jc, minlength=nx), 1)
    candidates = [csgraph.reverse_cuthill_mckee(Mi.tocsr(), symmetric_mode=True),
                  np.lexsort((inner, rows_of[inner]))]
    best = None
    for perm in candidates:
        pi = np.empty(inner.size, dtype=np.int64)
        pi[perm] = np.arange(inner.size)
        u = int(np.max(np.abs(pi[Mi.row] - pi[Mi.col]), initial=0))
        if best is None or u < best[1]:
            best = (perm, u)
    perm, u = best
    if u > MAX_BANDWIDTH:
        raise NotBanded(f"half-bandwidth {u} beyond {MAX_BANDWIDTH} once the border is set apart")
    order = np.concatenate([inner[perm], border])
    pos = np.empty(nx, dtype=np.int64)
    pos[order] = np.arange(nx)
    return pos, u


def parameter_multipliers(tr, x: np.ndarray, lam_g: np.ndarray) -> np.ndarray:
    """The multipliers of the NLP parameters at (x, lam_g): -d(f + lam_g' g)/dp, IPOPT's
    ``lam_p`` through CasADi (the objective's sensitivity to each parameter)."""
    st = tr.structure
    cache = st.solvers.setdefault("bordered", {})
    if "lam_p" not in cache:
        nlp = st.nlp
        lg = ca.MX.sym("lam_g", int(tr.lbg.size))
        lag = nlp["f"] + ca.dot(lg, nlp["g"])
        cache["lam_p"] = ca.Function("lam_p", [nlp["x"], nlp["p"], lg], [-ca.gradient(lag, nlp["p"])])
    return np.asarray(cache["lam_p"](x, tr.p, lam_g), float).ravel()

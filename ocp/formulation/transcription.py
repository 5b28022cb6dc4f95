"""Direct-collocation transcription of :class:`cvtplan.ocp.formulation.problem.RatioProblem` into an NLP.

The mission's own time grid gives the N intervals.  The ratio is continuous and piecewise
linear: with one constant rate u_k per interval (so the rate bound holds everywhere, not
only at points), x' = u makes the ratio exactly linear on each interval, so the condensed
formulation keeps only what is not an explicit function of something else:

  * the knot ratios x_k (N+1); the rate u_k = (x_{k+1} - x_k) / h_k and the ratio at the
    collocation points x_k + tau_j (x_{k+1} - x_k) are expressions, not variables (the
    collocation equations of x' = u are then satisfied exactly, for every scheme);
  * the epigraph variables S_kj (>= |ln GR|) and I+_kj (>= I, >= 0) at the d points.

Interval k sees only its local variables w_k = (x_k, x_{k+1}, S_k, I+_k) and its data
(h_k and the speed, acceleration, traction force and moving flag at its points), which
are NLP *parameters*, not numbers baked into the graph: one NLP serves every mission of
the same length and scheme for one robot (:func:`cached_nlp`).  One interval is one SX
function; its constraint Jacobian, objective gradient and Lagrangian Hessian are built
once, symbolically, on that small block, mapped over the N intervals
(``casadi.Function.map``) and scattered into the global sparse matrices by constant
index maps.  IPOPT gets these as ``grad_f``/``jac_g``/``hess_lag``, so CasADi never
differentiates the mapped graph (SX speed per evaluation without ``expand``'s setup).

Constraint rows are named (:class:`RowLayout`: ``current``, ``voltage``, ``log_upper``,
``log_lower`` per point; ``end_current``, ``end_voltage``, ``end_emf`` at the interval ends
that are not points, :func:`cvtplan.ocp.formulation.problem.end_taus`; ``rate`` per interval) and read by
name.  The end rows hold the voltage and current limits at tau = 0 of every interval (and at
tau = 1 for Gauss-Legendre), with the interval's own rate and acceleration: there the ratio
rate and the mission's acceleration step, so the current and voltage jump at a knot, and no
collocation point holds the right-hand limit (:meth:`RatioProblem.end_function`).  They are
the interval's own rows (the NLP stays banded) and add no variables.

Static design parameters (:class:`cvtplan.ocp.formulation.problem.StaticParameter`, the problem's
``static``; dymos' ``add_parameter(opt=True)``, rockit's ``register_variable``) are the layout
block ``static``, appended to every interval's local variables: their index maps repeat the
same global indices in every interval, so their derivative entries sum as a shared knot's do.
With none declared the NLP is the planner's as before.  :class:`JointNlp` joins several
transcriptions that share them into one NLP with rows and terms of its caller's (the
co-design of :mod:`cvtplan.ocp.studies.optimize`).  Such NLPs are not banded
(:attr:`Nlp.banded`) but bordered banded (:attr:`Nlp.border`: the shared variables set
apart, :mod:`cvtplan.ocp.solvers.bordered_nlp`): :func:`cvtplan.ocp.solvers.solve.solve` gives
them to the interior method with the Schur complement of the band, IPOPT as fallback.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from cvtplan.ocp.formulation.collocation import CollocationScheme, Layout, RowLayout
from cvtplan.ocp.formulation.problem import PointData, RatioProblem, StaticParameter, end_taus

#: Weight of the ratio-rate regularisation, relative to the energy scale, per (1/s)^2 s
#: over the mission duration.  It only decides where the energy is indifferent to the
#: ratio (standstill, coasting); its effect on the energy is tested to stay < 0.01 %.
RATE_REGULARISATION = 1e-2

#: Path-constraint rows per collocation point, in the order of ``RatioProblem.point_function``.
POINT_ROWS = ("current", "voltage", "log_upper", "log_lower")
#: Data per collocation point, in the order of ``RatioProblem.point_function``'s ``data``.
POINT_DATA = ("speed_m_s", "accel_m_s2", "traction_force_N", "moving")

#: How many NLPs (graphs and IPOPT solver objects) have been built in this process: a
#: sweep of cases of one mission and robot builds one (tests count it).
BUILD_COUNT = 0


@dataclass
class Nlp:
    """The structure of one NLP: everything that does not depend on the numbers.

    ``blocks`` are the per-interval pieces, for solvers that work on the block structure
    (:mod:`cvtplan.ocp.solvers.interior`): the SX functions ``interval`` (g, f), ``interval_jac``,
    ``interval_grad``, ``interval_hess`` of (w, q, weights[, lam_f, lam_g]), the local ->
    global maps ``iw`` (variables, nw x N) and ``ig`` (rows, ngl x N), and the local
    Jacobian / upper-Hessian nonzero positions ``jac_rc``, ``hess_rc``.
    ``nlp`` and ``functions`` are the global MX graph IPOPT needs ({x, p, f, g}; grad_f,
    jac_g, hess_lag, all functions of (x, p)), built from the blocks on first use (the
    interior-point path never needs them); ``solvers`` caches IPOPT solver objects per
    option set.
    """

    layout: Layout
    rows: RowLayout
    n_intervals: int
    scheme: CollocationScheme
    n_params: int
    build_s: float
    solvers: dict
    blocks: dict | None
    _graph: tuple | None = None
    #: the static parameters (layout block ``static``, shared by every interval)
    static: tuple[StaticParameter, ...] = ()
    has_cvt: bool = True
    #: the global indices of the variables that every interval sees (the co-design's design
    #: variables): the dense border of a bordered band (:mod:`cvtplan.ocp.solvers.bordered_nlp`);
    #: None: no bordered structure declared
    border: np.ndarray | None = None

    @property
    def banded(self) -> bool:
        """True when the planner's block evaluator (:class:`cvtplan.ocp.solvers.planner_nlp.PlannerNlp`)
        can take this NLP: interval blocks coupled only through shared knots.  Static
        parameters couple every interval (a dense border of the KKT matrix: a joint NLP's
        :attr:`border`, :mod:`cvtplan.ocp.solvers.bordered_nlp`) and direct drive has no
        ratio blocks."""
        return self.blocks is not None and self.has_cvt and not self.static

    @property
    def nlp(self) -> dict:
        return self._mx()[0]

    @property
    def functions(self) -> dict:
        return self._mx()[1]

    def _mx(self) -> tuple:
        if self._graph is None:
            self._graph = _global_graph(self)
        return self._graph


@dataclass
class Transcription:
    """An NLP ready for ``nlpsol`` plus its numbers: parameter values and bounds."""

    structure: Nlp
    p: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    objective_scale_J: float
    build_s: float

    @property
    def layout(self) -> Layout:
        return self.structure.layout

    @property
    def rows(self) -> RowLayout:
        return self.structure.rows

    @property
    def n_intervals(self) -> int:
        return self.structure.n_intervals

    @property
    def scheme(self) -> CollocationScheme:
        return self.structure.scheme

    @property
    def nlp(self) -> dict:
        """{x, f, g} with this transcription's parameter values substituted (MX)."""
        s = self.structure.nlp
        f, g = ca.substitute([s["f"], s["g"]], [s["p"]], [ca.DM(self.p)])
        return {"x": s["x"], "f": f, "g": g}


def _local_function(problem: RatioProblem, scheme: CollocationScheme) -> ca.Function:
    """One interval: local variables w = (x_a, x_b, S, I+[, z]), data q = (h, point data), and
    the two weights (1/energy scale, regularisation / duration) -> (rows, objective).

    ``z`` are the problem's static parameters (the same global variables in every interval);
    direct drive has w = (I+[, z]), the rows ``current`` and ``voltage`` and no rate row."""
    d = scheme.degree
    xa, xb = ca.SX.sym("xa"), ca.SX.sym("xb")
    s = ca.SX.sym("s", d)
    ip = ca.SX.sym("ip", d)
    h = ca.SX.sym("h")
    data = ca.SX.sym("data", len(POINT_DATA), d)
    weights = ca.SX.sym("weights", 2)
    z = ca.SX.sym("z", len(problem.static))
    point = problem.point_function()
    names = problem.point_rows
    ends = _ends(problem, scheme)
    data_end = ca.SX.sym("data_end", len(POINT_DATA), ends.size)
    u = (xb - xa) / h
    rows = {name: [] for name in names}
    energy = 0
    for j in range(d):
        xj = xa + float(scheme.tau[j]) * (xb - xa)
        gj, rate = point(xj, u, s[j], ip[j], data[:, j], *([z] if problem.static else []))
        for i, name in enumerate(names):
            rows[name].append(gj[i])
        energy += float(scheme.B[j]) * h * rate
    nb = problem.end_branches
    end_rows = {name: [] for name in problem.end_rows}
    if ends.size:
        endf = problem.end_function()
        for e, te in enumerate(ends):
            ge = endf(xa + float(te) * (xb - xa), u, data_end[:, e], *([z] if problem.static else []))
            end_rows["end_current"] += [ge[b] for b in range(nb)]
            end_rows["end_voltage"] += [ge[nb + b] for b in range(nb)]
            end_rows["end_emf"].append(ge[2 * nb])
    if problem.has_cvt:
        g = ca.vertcat(*[r for name in names for r in rows[name]],
                       *[r for name in problem.end_rows for r in end_rows[name]], u)
        f = weights[0] * energy + weights[1] * h * u**2
        w = ca.vertcat(xa, xb, s, ip, z)
    else:
        g = ca.vertcat(*[r for name in names for r in rows[name]])
        f = weights[0] * energy
        w = ca.vertcat(ip, z)
    q = ca.vertcat(h, ca.vec(data), ca.vec(data_end))
    return ca.Function("interval", [w, q, weights], [g, f], ["w", "q", "weights"], ["g", "f"])


def _ends(problem: RatioProblem, scheme: CollocationScheme) -> np.ndarray:
    """The interval ends whose limits get rows of their own (:func:`cvtplan.ocp.formulation.problem.end_taus`;
    none for direct drive, nor for a problem without ``end_limits``)."""
    return end_taus(scheme.tau) if problem.end_rows else np.zeros(0)


def _end_row_counts(problem: RatioProblem, scheme: CollocationScheme) -> dict[str, int]:
    """Rows per interval of each end-row block (:meth:`RatioProblem.end_function`)."""
    ne, nb = _ends(problem, scheme).size, problem.end_branches
    return {} if ne == 0 else {"end_current": nb * ne, "end_voltage": nb * ne, "end_emf": ne}


def scatter(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """Sparsity of the entries (rows, cols) (duplicates summed) and the constant matrix
    that sums the entries' values into that sparsity's nonzeros."""
    key = cols.astype(np.int64) * nrow + rows
    uniq, inv = np.unique(key, return_inverse=True)
    r, c = (uniq % nrow).astype(int), (uniq // nrow).astype(int)
    colind = np.searchsorted(c, np.arange(ncol + 1)).astype(int)
    sp = ca.Sparsity(nrow, ncol, colind.tolist(), r.tolist())
    summing = ca.DM(ca.Sparsity.triplet(uniq.size, key.size, inv.astype(int).tolist(),
                                        list(range(key.size))), 1.0)
    return sp, summing


def interval_blocks(loc: ca.Function) -> dict:
    """The block functions of one interval function ``loc`` (SX, inputs (w, q, weights),
    outputs (g, f)): ``interval`` (loc itself), ``interval_jac`` (g and the nonzeros of dg/dw),
    ``interval_grad`` (f and df/dw), ``interval_hess`` (the nonzeros of the upper triangle
    of the Hessian of lam_f f + lam_g' g in w, of (w, q, weights, lam_f, lam_g)) and their
    local nonzero positions ``jac_rc``, ``hess_rc``: built once, symbolically, on the small
    block, for :func:`assemble_blocks` to map and scatter.  The planner's intervals
    (:func:`build_nlp`) and the route's (:mod:`cvtplan.ocp.routes.route`) are built this way."""
    w, q, wt = loc.sx_in()
    g_loc, f_loc = loc(w, q, wt)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g_loc.numel())
    jac = ca.jacobian(g_loc, w)
    grad = ca.gradient(f_loc, w)
    hess = ca.triu(ca.hessian(lam_f * f_loc + ca.dot(lam_g, g_loc), w)[0])
    jsp, hsp = jac.sparsity(), hess.sparsity()
    # one block function per derivative, each mapped on its own (a g evaluation does not
    # compute Hessians)
    loc_jac = ca.Function("interval_jac", [w, q, wt], [g_loc, ca.vertcat(*jac.nonzeros())])
    loc_grad = ca.Function("interval_grad", [w, q, wt], [f_loc, grad])
    loc_hess = ca.Function("interval_hess", [w, q, wt, lam_f, lam_g], [ca.vertcat(*hess.nonzeros())])
    jr, jc = (np.array(a) for a in jsp.get_triplet())
    hr, hc = (np.array(a) for a in hsp.get_triplet())
    return {"interval": loc, "interval_jac": loc_jac, "interval_grad": loc_grad, "interval_hess": loc_hess,
            "jac_rc": (jr, jc), "hess_rc": (hr, hc)}


def build_nlp(problem: RatioProblem, scheme: CollocationScheme, n: int) -> Nlp:
    """The NLP structure for ``n`` intervals (no mission numbers in it).

    The problem's static parameters are the layout block ``static`` (one column); every
    interval's local variables end with them, so their index map repeats the same global
    indices in every column and their derivative entries sum over the intervals (as a knot's
    over its two intervals)."""
    global BUILD_COUNT
    t0 = time.perf_counter()
    d = scheme.degree
    cvt = problem.has_cvt
    lay = Layout()
    if cvt:
        lay.add("ratio", 1, n + 1)
        lay.add("log_ratio_magnitude", d, n)
    lay.add("current_scaled", d, n)
    if problem.static:
        lay.add("static", len(problem.static), 1)
    rows = RowLayout()
    for name in problem.point_rows:
        rows.add(name, d, n)
    end_counts = _end_row_counts(problem, scheme)
    for name, m in end_counts.items():
        rows.add(name, m, n)
    if cvt:
        rows.add("rate", 1, n)

    # local -> global index maps (named blocks; no offsets computed by hand)
    iw = [lay.indices("current_scaled")]
    if cvt:
        knot = lay.indices("ratio")[0]
        iw = [knot[None, :-1], knot[None, 1:], lay.indices("log_ratio_magnitude")] + iw
    if problem.static:
        iw.append(np.repeat(lay.indices("static"), n, axis=1))
    iw = np.vstack(iw)                                                    # (nw, n)
    ig = np.vstack([rows.indices(name) for name in (*problem.point_rows, *end_counts)]
                   + ([rows.indices("rate")] if cvt else []))             # (ngl, n)
    nq = 1 + len(POINT_DATA) * (d + _ends(problem, scheme).size)

    blocks = interval_blocks(_local_function(problem, scheme)) | {"iw": iw, "ig": ig, "nq": nq}
    BUILD_COUNT += 1
    return Nlp(lay, rows, n, scheme, nq * n + 2, time.perf_counter() - t0, {}, blocks,
               static=problem.static, has_cvt=cvt)


def _global_graph(st: Nlp) -> tuple[dict, dict]:
    """The global MX NLP {x, p, f, g} and IPOPT's derivative functions, from the blocks:
    each mapped over the intervals and scattered into the global sparse matrices by
    constant index maps."""
    b, n = st.blocks, st.n_intervals
    nq = b["nq"]
    x = ca.MX.sym("x", st.layout.size)
    p = ca.MX.sym("p", nq * n + 2)
    lf = ca.MX.sym("lam_f")
    lg = ca.MX.sym("lam_g", st.rows.size)
    piece = BlockPiece(b, n, b["iw"], b["ig"], ca.reshape(p[:nq * n], nq, n), p[nq * n:])
    f, g, f2, g2, grad_f, jac_g, hess_l = assemble_blocks([piece], x, lf, lg, st.rows.size)
    return {"x": x, "p": p, "f": f, "g": g}, ipopt_functions(x, p, lf, lg, f2, grad_f, g2, jac_g, hess_l)


def ipopt_functions(x, p, lf, lg, f, grad_f, g, jac_g, hess_l) -> dict:
    """IPOPT's ``grad_f``, ``jac_g`` and ``hess_lag`` functions of (x, p[, lam_f, lam_g])
    from :func:`assemble_blocks`' values and derivatives (with ``derivatives = "blocks"``,
    :func:`cvtplan.ocp.solvers.solve.solve` hands them to ``nlpsol``)."""
    return {
        "grad_f": ca.Function("cvt_grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("cvt_jac_g", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("cvt_hess_lag", [x, p, lf, lg], [hess_l],
                                ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]),
    }


@dataclass(frozen=True)
class BlockPiece:
    """One transcription's interval blocks placed in a larger NLP: its ``blocks``
    (:class:`Nlp`), ``n`` intervals, the global variable and row indices of each interval's
    local variables ``iw`` (nw x n) and rows ``ig`` (ngl x n), its data ``Q`` (nq x n, MX) and
    objective weights ``WT`` (2, MX)."""

    blocks: dict
    n: int
    iw: np.ndarray
    ig: np.ndarray
    Q: ca.MX
    WT: ca.MX


def assemble_blocks(pieces: list[BlockPiece], x: ca.MX, lf: ca.MX, lg: ca.MX, n_rows: int) -> tuple:
    """The objective, rows and derivatives of interval blocks (several transcriptions may
    share variables, e.g. static parameters): each block function mapped over its intervals
    and scattered into the global sparse matrices by constant index maps (entries of shared
    variables sum).  The pieces' rows must be exactly rows 0..n_rows-1.

    Returns (f, g, f', g', grad_f, jac_g, upper Hessian of lf f + lg' g), f' and g' the
    values computed alongside the derivatives (separate mapped functions: a g evaluation
    does not compute Hessians)."""
    nx = int(x.numel())
    G, F, G2, F2, GR, JNZ, HNZ, gi, ji, jj, ha, hb, ig_all = ([] for _ in range(13))
    for pc in pieces:
        b, n, iw, ig = pc.blocks, pc.n, pc.iw, pc.ig
        nw, ngl = iw.shape[0], ig.shape[0]
        jr, jc = b["jac_rc"]
        hr, hc = b["hess_rc"]
        W = ca.reshape(x[iw.ravel(order="F").tolist()], nw, n)
        LG = ca.reshape(lg[ig.ravel(order="F").tolist()], ngl, n)
        Gk, Fk = b["interval"].map(n, "serial")(W, pc.Q, pc.WT)
        G2k, JNZk = b["interval_jac"].map(n, "serial")(W, pc.Q, pc.WT)
        F2k, GRk = b["interval_grad"].map(n, "serial")(W, pc.Q, pc.WT)
        HNZ.append(ca.vec(b["interval_hess"].map(n, "serial")(W, pc.Q, pc.WT, lf, LG)))
        G.append(ca.vec(Gk))
        G2.append(ca.vec(G2k))
        F.append(ca.sum2(Fk))
        F2.append(ca.sum2(F2k))
        GR.append(ca.vec(GRk))
        JNZ.append(ca.vec(JNZk))
        cols = np.arange(n)[None, :]
        gi.append(iw.ravel(order="F"))
        # each local nonzero (r, c) of interval k is global (ig[r, k], iw[c, k])
        ji.append(ig[jr[:, None], cols].ravel(order="F"))
        jj.append(iw[jc[:, None], cols].ravel(order="F"))
        # Hessian (upper triangle): local (a, b) -> global (min, max)
        a_, b_ = iw[hr[:, None], cols].ravel(order="F"), iw[hc[:, None], cols].ravel(order="F")
        ha.append(np.minimum(a_, b_))
        hb.append(np.maximum(a_, b_))
        ig_all.append(ig.ravel(order="F"))

    def cat(parts):
        return parts[0] if len(parts) == 1 else ca.vertcat(*parts)

    def add(parts):
        return parts[0] if len(parts) == 1 else sum(parts[1:], parts[0])

    # global row r of g is local row ig^-1(r)
    order = np.empty(n_rows, dtype=int)
    order[np.concatenate(ig_all)] = np.arange(n_rows)
    g, g2 = cat(G)[order.tolist()], cat(G2)[order.tolist()]
    f, f2 = add(F), add(F2)
    gsp, gsum = scatter(nx, 1, np.concatenate(gi), np.zeros(sum(a.size for a in gi), dtype=int))
    grad_f = ca.MX(gsp, ca.mtimes(gsum, cat(GR)))
    jsp, jsum = scatter(n_rows, nx, np.concatenate(ji), np.concatenate(jj))
    jac_g = ca.MX(jsp, ca.mtimes(jsum, cat(JNZ)))
    hsp, hsum = scatter(nx, nx, np.concatenate(ha), np.concatenate(hb))
    hess_l = ca.MX(hsp, ca.mtimes(hsum, cat(HNZ)))
    return f, g, f2, g2, grad_f, jac_g, hess_l


_CACHE: dict = {}
#: NLP structures kept for reuse (each holds its IPOPT solvers), and the most intervals
#: they may hold together besides the newest one (memory stays bounded in long sweeps).
CACHE_SIZE = 4
CACHE_INTERVALS = 100_000


def cached_nlp(problem: RatioProblem, scheme: CollocationScheme, n: int) -> tuple[Nlp, bool]:
    """The NLP for this interval count and this interval function, built once (least
    recently used of :data:`CACHE_SIZE` kept).  Returns (nlp, built now).

    The key is the serialised SX interval function itself (a few ms to build), so two
    robots that differ only in numbers the NLP takes as parameters or bounds (mass, rate
    and current limits, the mission's speeds) share one NLP and one IPOPT solver.
    """
    key = (_local_function(problem, scheme).serialize(), n)
    hit = _CACHE.pop(key, None)
    built = hit is None
    if built:
        hit = build_nlp(problem, scheme, n)
    _CACHE[key] = hit
    while len(_CACHE) > 1 and (len(_CACHE) > CACHE_SIZE
                               or sum(v.n_intervals for v in _CACHE.values()) > CACHE_INTERVALS):
        _CACHE.pop(next(iter(_CACHE)))
    return hit, built


def clear_cache() -> None:
    _CACHE.clear()


def static_guess(problem: RatioProblem) -> dict:
    """The layout entry of the static parameters' initial values ({} without any), for a guess."""
    return {"static": np.array([[q.initial] for q in problem.static])} if problem.static else {}


def transcribe(problem: RatioProblem, scheme: CollocationScheme, pts: PointData,
               energy_scale_J: float, rate_regularisation: float = RATE_REGULARISATION,
               initial_ratio: float | None = None, reuse: bool = True,
               structure: Nlp | None = None, end_intervals: np.ndarray | None = None) -> Transcription:
    """The NLP for the collocation points ``pts`` (from :func:`cvtplan.ocp.formulation.problem.point_data`).

    Objective: energy / energy_scale_J + w * sum_k h_k u_k^2 / T, with T the duration.
    The problem's static parameters (``problem.static``) are bounded by their ``lower`` and
    ``upper``; their ``initial`` values are :func:`static_guess`'s.
    ``structure``: an NLP already built for this problem and interval count (a receding
    horizon re-solves one NLP with new numbers, :mod:`cvtplan.ocp.controllers.mpc`); not looked up again.
    ``end_intervals`` (N,) bool: the intervals whose end rows (the limits at the interval ends
    that are not points) are bounded; the others' are left free (no barrier term, no
    multiplier: the interior method and IPOPT skip rows without a finite bound).  None: all.
    """
    t0 = time.perf_counter()
    d = scheme.degree
    n = pts.interval_s.size
    if structure is not None:
        st = structure
    elif reuse:
        st, _ = cached_nlp(problem, scheme, n)
    else:
        st = build_nlp(problem, scheme, n)
    data = np.stack([getattr(pts, name) for name in POINT_DATA], axis=0)   # (4, d, n)
    ends = _ends(problem, scheme)
    if ends.size and (pts.ends is None or pts.ends.speed_m_s.shape != (ends.size, n)):
        raise ValueError("the point data has no data at the interval ends (point_data() gives it)")
    data_end = (np.stack([getattr(pts.ends, name) for name in POINT_DATA], axis=0) if ends.size
                else np.zeros((len(POINT_DATA), 0, n)))
    q = np.vstack([pts.interval_s[None, :], data.reshape(len(POINT_DATA) * d, n, order="F"),
                   data_end.reshape(len(POINT_DATA) * ends.size, n, order="F")])
    duration = float(np.sum(pts.interval_s))
    p = np.concatenate([q.ravel(order="F"), [1.0 / energy_scale_J, rate_regularisation / duration]])

    rmin, rmax = problem.ratio_bounds
    rate = problem.max_rate if np.isfinite(problem.max_rate) else np.inf
    imax = problem.cfg.motor.max_current_A / problem.current_scale_A
    # the initial ratio is given (see ocp.formulation.problem); None leaves it free
    knot_lb, knot_ub = np.full((1, n + 1), rmin), np.full((1, n + 1), rmax)
    if initial_ratio is not None:
        knot_lb[0, 0] = knot_ub[0, 0] = initial_ratio
    # Standstill points: motors off, current fixed at zero.
    lb = {"ratio": knot_lb, "log_ratio_magnitude": 0.0, "current_scaled": 0.0}
    ub = {"ratio": knot_ub, "log_ratio_magnitude": problem.log_bound,
          "current_scaled": np.where(pts.moving > 0, imax, 0.0)}
    lg = {name: -np.inf for name in POINT_ROWS} | {"rate": -rate}
    ug = {name: 0.0 for name in POINT_ROWS} | {"rate": rate}
    # the limits at the interval ends that are not points (RatioProblem.end_function); the
    # back-EMF row of a Radau interval's start is its previous interval's end point's (the
    # speed and ratio are continuous), so it is left free there (no duplicate active row)
    counts = _end_row_counts(problem, scheme)
    if counts:
        lg |= {name: -np.inf for name in counts}
        ug |= {"end_current": imax, "end_voltage": 0.0, "end_emf": _emf_bounds(ends, n)}
        if end_intervals is not None:
            off = ~np.broadcast_to(np.asarray(end_intervals, bool), (n,))
            for name, m in counts.items():
                ug[name] = np.where(off[None, :], np.inf, np.broadcast_to(ug[name], (m, n)))
    if problem.static:
        lb["static"] = np.array([[q.lower] for q in problem.static])
        ub["static"] = np.array([[q.upper] for q in problem.static])
    lay, rows = st.layout, st.rows
    build_s = time.perf_counter() - t0   # includes building the structure when built now
    return Transcription(st, p, lay.stack(lb), lay.stack(ub), rows.stack(lg), rows.stack(ug),
                         energy_scale_J, build_s)


def _emf_bounds(ends: np.ndarray, n: int) -> np.ndarray:
    """(E, n) upper bounds of the ``end_emf`` rows: 0 (the limit), or inf at the start of an
    interval whose previous interval ends in a collocation point (Radau), where it holds."""
    ub = np.zeros((ends.size, n))
    if not np.any(ends == 1.0):      # tau = 1 is a point: the start knot's back-EMF is held there
        ub[ends == 0.0, 1:] = np.inf
    return ub


class JointNlp:
    """Several transcriptions in one NLP that share their static parameters (the layout
    block ``static``), with variables, parameters, rows and objective terms of the caller's:
    the co-design of :mod:`cvtplan.ocp.studies.optimize` (each mission a transcription of the
    planner's, the design shared).

    Use: ``JointNlp(parts, weights)``, then :meth:`add_variable` (all before :attr:`x` is
    first read), :meth:`var`, :meth:`energy_J`, :meth:`add_parameter`, :meth:`add_rows`,
    :meth:`add_objective`, and :meth:`transcription` for an NLP that
    :func:`cvtplan.ocp.solvers.solve.solve` takes (no interval blocks of its own: a bordered band,
:attr:`Nlp.border` the static parameters and the caller's variables).
    The objective is sum_k weights[k] f_k + the added terms, f_k the planner's objective of
    part k; the parts' rows come first, in their own order (names ``KEY.ROW``), then the
    added rows.  The interval derivatives are the parts' blocks (:func:`assemble_blocks`);
    CasADi differentiates the added rows and terms (few, of few variables).
    """

    def __init__(self, parts: dict[str, Transcription], weights: dict[str, float]):
        t0 = time.perf_counter()
        statics = {tuple(q.name for q in tr.structure.static) for tr in parts.values()}
        if len(statics) != 1:
            raise ValueError("the parts of a joint NLP must declare the same static parameters")
        self.parts, self.weights = parts, weights
        first = next(iter(parts.values()))
        self.static = first.structure.static
        self.layout, self.rows = Layout(), RowLayout()
        if self.static:
            self.layout.add("static", len(self.static), 1)
        for key, tr in parts.items():
            for name in tr.layout.names:
                if name != "static":
                    self.layout.add(f"{key}.{name}", *tr.layout.shape(name))
            for name in tr.rows.names:
                self.rows.add(f"{key}.{name}", *tr.rows.shape(name))
        self._n_block_rows = self.rows.size
        self._bounds: dict = {}
        self._x = None
        self._params: list = []     # (name, MX, value)
        self._rows: list = []       # (expr, lo, hi)
        self._f = ca.MX(0)
        self._p_parts = ca.MX.sym("p_parts", sum(tr.p.size for tr in parts.values()))
        self._t0 = t0

    def add_variable(self, name: str, rows: int, cols: int, lower, upper) -> None:
        """A block of variables of the caller's (bounds broadcast to its shape)."""
        if self._x is not None:
            raise ValueError("variables are added before the NLP's x is formed")
        self.layout.add(name, rows, cols)
        self._bounds[name] = (lower, upper)

    @property
    def x(self) -> ca.MX:
        if self._x is None:
            self._x = ca.MX.sym("x", self.layout.size)
        return self._x

    def var(self, name: str) -> ca.MX:
        """A block of x (column-major), ``name`` a joint layout name (``static``, ``KEY.ratio``, ...)."""
        return self.x[self.layout.indices(name).ravel(order="F").tolist()]

    def static_var(self, field: str) -> ca.MX:
        """The static parameter of the Configuration field ``field``."""
        return self.var("static")[[q.name for q in self.static].index(field)]

    def xmap(self, key: str) -> np.ndarray:
        """Joint index of each of part ``key``'s variables."""
        tr = self.parts[key]
        out = np.empty(tr.layout.size, dtype=int)
        for name in tr.layout.names:
            out[tr.layout.indices(name).ravel()] = self.layout.indices(
                name if name == "static" else f"{key}.{name}").ravel()
        return out

    def _part_p(self, key: str) -> ca.MX:
        o = 0
        for k, tr in self.parts.items():
            if k == key:
                return self._p_parts[o:o + tr.p.size]
            o += tr.p.size
        raise KeyError(key)

    def _piece(self, key: str, weights: ca.MX | None = None) -> BlockPiece:
        tr = self.parts[key]
        b, n = tr.structure.blocks, tr.n_intervals
        nq = b["nq"]
        p = self._part_p(key)
        wt = p[nq * n:] * self.weights[key] if weights is None else weights
        off = self.rows.indices(f"{key}.{tr.rows.names[0]}").ravel()[0]
        return BlockPiece(b, n, self.xmap(key)[b["iw"]], b["ig"] + off, ca.reshape(p[:nq * n], nq, n), wt)

    def energy_J(self, key: str) -> ca.MX:
        """Part ``key``'s energy (the quadrature of its intervals, unweighted), MX of x."""
        pc = self._piece(key, ca.DM([1.0, 0.0]))
        W = ca.reshape(self.x[pc.iw.ravel(order="F").tolist()], pc.iw.shape[0], pc.n)
        return ca.sum2(pc.blocks["interval"].map(pc.n, "serial")(W, pc.Q, pc.WT)[1])

    def add_parameter(self, name: str, value) -> ca.MX:
        """An NLP parameter of the caller's (its multiplier ``lam_p`` is the objective's sensitivity)."""
        value = np.atleast_1d(np.asarray(value, float)).ravel()
        sym = ca.MX.sym(name, value.size)
        self._params.append((name, sym, value))
        return sym

    def parameter_index(self, name: str) -> int:
        """Position of the caller's parameter ``name`` in the NLP's p."""
        o = int(self._p_parts.numel())
        for nm, sym, _v in self._params:
            if nm == name:
                return o
            o += int(sym.numel())
        raise KeyError(name)

    def add_rows(self, name: str, expr: ca.MX, lower, upper) -> None:
        """Rows lower <= expr <= upper of the caller's."""
        m = int(expr.numel())
        self.rows.add(name, m, 1)
        self._rows.append((expr, np.broadcast_to(lower, (m,)), np.broadcast_to(upper, (m,))))

    def add_objective(self, expr: ca.MX) -> None:
        self._f = self._f + expr

    def transcription(self) -> Transcription:
        """The joint NLP with its numbers (objective scale 1: the caller's objective is its own)."""
        x = self.x
        p_extra = [sym for _n, sym, _v in self._params]
        p = ca.vertcat(self._p_parts, *p_extra)
        lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.rows.size)
        pieces = [self._piece(key) for key in self.parts]
        f_b, g_b, f2, g2, grad_b, jac_b, hess_b = assemble_blocks(pieces, x, lf, lg[:self._n_block_rows],
                                                                   self._n_block_rows)
        g_rest = ca.vertcat(*[e for e, _lo, _hi in self._rows]) if self._rows else ca.MX(0, 1)
        lg_rest = lg[self._n_block_rows:]
        f, g = f_b + self._f, ca.vertcat(g_b, g_rest)
        grad = grad_b + ca.gradient(self._f, x)
        jac = ca.vertcat(jac_b, ca.jacobian(g_rest, x))
        hess = hess_b + ca.triu(ca.hessian(lf * self._f + ca.dot(lg_rest, g_rest), x)[0])
        functions = ipopt_functions(x, p, lf, lg, f2 + self._f, grad, ca.vertcat(g2, g_rest), jac, hess)
        lbx, ubx = np.empty(self.layout.size), np.empty(self.layout.size)
        lbg, ubg = [], []
        for key, tr in self.parts.items():
            m = self.xmap(key)
            lbx[m], ubx[m] = tr.lbx, tr.ubx
            lbg.append(tr.lbg)
            ubg.append(tr.ubg)
        for name, (lo, hi) in self._bounds.items():
            idx = self.layout.indices(name)
            lbx[idx], ubx[idx] = np.broadcast_to(lo, idx.shape), np.broadcast_to(hi, idx.shape)
        lbg += [lo for _e, lo, _hi in self._rows]
        ubg += [hi for _e, _lo, hi in self._rows]
        pv = np.concatenate([tr.p for tr in self.parts.values()] + [v for _n, _s, v in self._params])
        first = next(iter(self.parts.values()))
        # the border: the static parameters and the caller's variables (shared by the parts)
        shared = (["static"] if self.static else []) + list(self._bounds)
        border = (np.concatenate([self.layout.indices(name).ravel() for name in shared]) if shared
                  else np.zeros(0, dtype=np.int64))
        st = Nlp(self.layout, self.rows, sum(tr.n_intervals for tr in self.parts.values()), first.scheme,
                 int(p.numel()), time.perf_counter() - self._t0, {}, None,
                 ({"x": x, "p": p, "f": f, "g": g}, functions), static=self.static,
                 has_cvt=first.structure.has_cvt, border=border)
        return Transcription(st, pv, lbx, ubx, np.concatenate(lbg), np.concatenate(ubg), 1.0, st.build_s)

"""The banded NLP: what the interior-point method of :mod:`cvtplan.ocp.solvers.interior` asks of a problem.

    min f(x)   subject to   lbg <= g(x) <= ubg,   lbx <= x <= ubx,

with n = ``nx`` variables and m = ``ng`` rows, twice differentiable, whose condensed Newton
matrix H(y) + J^T diag(sigma_g) J (H the Hessian of the Lagrangian f + y^T g, J the
Jacobian of g) is banded once the variables are reordered: entry (i, j) is zero unless
|pos[i] - pos[j]| <= ``bandwidth``.  The method adds the bound terms to its diagonal and
factorises it with LAPACK's banded Cholesky (``pbtrf``), so one Newton step costs
O(n bandwidth^2).

Two implementations: :class:`cvtplan.ocp.solvers.planner_nlp.PlannerNlp` (the planner's
transcription, evaluated interval by interval) and :class:`CasadiNlp` below (any small
CasADi NLP, dense or with a stated bandwidth: test problems, studies of the method).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np
from scipy import sparse


@dataclass(frozen=True)
class Evaluation:
    """Everything one Newton step needs at a point, from one call of :meth:`BandedNlp.evaluate`."""
    f: float
    g: np.ndarray
    grad: np.ndarray            # grad f
    J: sparse.csr_matrix        # dg/dx, (ng, nx)
    hessian: Any                # the implementation's data for :meth:`BandedNlp.band`


@runtime_checkable
class BandedNlp(Protocol):
    """A problem the banded interior-point method can solve (module docstring)."""

    nx: int                     # variables
    ng: int                     # rows of g
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    bandwidth: int              # half-bandwidth of H + J^T diag(sigma_g) J in the banded order
    pos: np.ndarray             # (nx,) int: variable i is row/column pos[i] of the banded matrix
    # An NLP may also have ``border`` (int, default 0): the last ``border`` positions of the
    # banded order are a dense border (variables coupled to everything: design parameters
    # shared by every interval); the band then covers the first nx - border positions and
    # ``border_columns(ev)`` gives the matrix's columns at the border positions.

    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """f(x) and g(x)."""
        ...

    def evaluate(self, x: np.ndarray, y: np.ndarray, sigma_g: np.ndarray) -> Evaluation:
        """f, g, grad f and J at x, and what :meth:`band` needs of H(y) + J^T diag(sigma_g) J."""
        ...

    def band(self, ev: Evaluation) -> np.ndarray:
        """H(y) + J^T diag(sigma_g) J of ``ev`` in LAPACK upper banded storage, in the banded
        order: a new (bandwidth + 1, nx) array ``ab`` with ``ab[bandwidth + i - j, j]`` the
        entry (i, j), i <= j (the caller adds its diagonal terms and factorises it in place)."""
        ...


def bound_call(fn: ca.Function, args: list, results: list):
    """``fn`` bound to these arrays (CasADi's ``Function.buffer``: inputs and outputs
    evaluated in place, no copies per call); returns the call."""
    buf, call = fn.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, r in enumerate(results):
        buf.set_res(i, memoryview(r))
    return lambda: (call(), buf)[0]


def border_of(nlp) -> int:
    """The NLP's border size (0: a plain band)."""
    return int(getattr(nlp, "border", 0))


def dense_to_band(M: np.ndarray, bandwidth: int) -> np.ndarray:
    """The upper triangle of the symmetric M within ``bandwidth`` of the diagonal, in LAPACK
    upper banded storage ((bandwidth + 1, n): ``ab[u + i - j, j] = M[i, j]``)."""
    n, u = M.shape[0], bandwidth
    ab = np.zeros((u + 1, n))
    for k in range(u + 1):                  # the k-th superdiagonal, M[j - k, j]
        ab[u - k, k:] = np.diagonal(M, k)
    return ab


class CasadiNlp:
    """A small NLP given as CasADi expressions, as a :class:`BandedNlp`.

    ``x``, ``f``, ``g``: SX or MX expressions (``g`` may be empty); the bounds default to
    unbounded.  ``bandwidth``: the half-bandwidth of H + J^T diag(sigma) J in the order
    ``order`` (``order[k]`` the variable at banded position k; default the given order);
    None: dense (bandwidth nx - 1).  ``border``: the last ``border`` variables of ``order``
    form a dense border (the band covers the others; :class:`BandedNlp`).  A stated bandwidth
    is checked against the sparsity of the expressions (ValueError if an entry between two
    variables of the band lies outside it).  The derivatives are
    CasADi's (``ca.jacobian``, ``ca.hessian``); the matrix is formed dense, so this is for
    problems of up to a few hundred variables.
    """

    def __init__(self, x, f, g=None, lbx=None, ubx=None, lbg=None, ubg=None,
                 bandwidth: int | None = None, order=None, border: int = 0):
        sym = type(x)
        g = sym(0, 1) if g is None else g
        self.nx, self.ng = int(x.numel()), int(g.numel())
        full = (lambda v, n, fill: np.full(n, fill, float) if v is None
                else np.broadcast_to(np.asarray(v, float).ravel(), (n,)).copy())
        self.lbx, self.ubx = full(lbx, self.nx, -np.inf), full(ubx, self.nx, np.inf)
        self.lbg, self.ubg = full(lbg, self.ng, -np.inf), full(ubg, self.ng, np.inf)
        order = np.arange(self.nx) if order is None else np.asarray(order, dtype=np.int64)
        if sorted(order.tolist()) != list(range(self.nx)):
            raise ValueError("order must be a permutation of the variables")
        self.order = order
        self.pos = np.empty(self.nx, dtype=np.int64)
        self.pos[order] = np.arange(self.nx)
        y, sigma = sym.sym("y", self.ng), sym.sym("sigma", self.ng)
        J = ca.jacobian(g, x)
        H, grad = ca.hessian(f + ca.dot(y, g), x)
        grad_f = ca.gradient(f, x)
        M = H + ca.mtimes([J.T, ca.diag(sigma), J])
        rows, cols = M.sparsity().get_triplet()
        self.border = int(border)
        nb = self.nx - self.border
        reach = max((abs(int(self.pos[i]) - int(self.pos[j])) for i, j in zip(rows, cols, strict=True)
                     if self.pos[i] < nb and self.pos[j] < nb), default=0)
        self.bandwidth = max(nb - 1, 0) if bandwidth is None else int(bandwidth)
        if reach > self.bandwidth:
            raise ValueError(f"H + J^T S J reaches {reach} off the diagonal: beyond the bandwidth {self.bandwidth}")
        self._values = ca.Function("values", [x], [f, g])
        self._newton = ca.Function("newton", [x, y, sigma], [f, g, grad_f, J, M])

    def values(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = self._values(x)
        return float(f), np.asarray(g, float).ravel()

    def evaluate(self, x: np.ndarray, y: np.ndarray, sigma_g: np.ndarray) -> Evaluation:
        f, g, grad, J, M = self._newton(x, y, sigma_g)
        Jd = sparse.csr_matrix(J.sparse()) if self.ng else sparse.csr_matrix((0, self.nx))
        return Evaluation(float(f), np.asarray(g, float).ravel(), np.asarray(grad, float).ravel(), Jd,
                          np.asarray(ca.densify(M), float))

    def band(self, ev: Evaluation) -> np.ndarray:
        nb = self.nx - self.border
        M = ev.hessian[np.ix_(self.order[:nb], self.order[:nb])]
        return dense_to_band(M, self.bandwidth)

    def border_columns(self, ev: Evaluation) -> np.ndarray:
        """The columns of H + J^T diag(sigma_g) J at the border positions, rows in the banded order."""
        return ev.hessian[np.ix_(self.order, self.order[self.nx - self.border:])]

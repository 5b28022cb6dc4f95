"""Collocation coefficients and a named layout of decision variables.

Direct collocation on each interval [t_k, t_k + h_k] with the state a polynomial through
its start value and ``degree`` collocation points tau_1..tau_d in (0, 1]:
Radau IIA (tau_d = 1, stiffly accurate; the default) or Gauss-Legendre (all interior).
For x' = f the collocation equations are sum_m C[m, j] x_m = h f(x_j), continuity is
x_{k+1} = sum_m D[m] x_m, and an integral of L is sum_j B[j] h L(x_j) (the quadrature
of the same polynomial basis: for Radau IIA these are its Butcher weights).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

SCHEMES = ("radau", "legendre")


@dataclass(frozen=True)
class CollocationScheme:
    scheme: str
    degree: int
    tau: np.ndarray       # (d,) collocation points in (0, 1]
    C: np.ndarray         # (d+1, d) derivative matrix: xdot(tau_j) h = sum_m C[m, j] x_m
    D: np.ndarray         # (d+1,) end-point extrapolation
    B: np.ndarray         # (d,) quadrature weights


def collocation_scheme(scheme: str = "radau", degree: int = 3) -> CollocationScheme:
    """Lagrange-basis coefficients for the chosen scheme and degree (1 to 9)."""
    from cvtplan.messages.errors import InputError
    if scheme not in SCHEMES:
        raise InputError(f"collocation scheme {scheme!r}: must be one of {', '.join(SCHEMES)}")
    if not (isinstance(degree, int) and 1 <= degree <= 9):
        raise InputError(f"collocation degree {degree!r}: must be an integer from 1 to 9")
    tau = np.asarray(ca.collocation_points(degree, scheme), dtype=float)
    nodes = np.concatenate([[0.0], tau])
    d = degree
    # Lagrange basis l_m through the d+1 nodes {0, tau}, by products (no power-basis
    # coefficients, which lose digits at degree 9): l_m'(z_i) = (w_m / w_i) / (z_i - z_m)
    # for i != m and l_m'(z_m) = sum_{r != m} 1 / (z_m - z_r), w the barycentric weights.
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    w = 1.0 / np.prod(diff, axis=1)
    deriv = np.empty((d + 1, d + 1))  # deriv[m, i] = l_m'(z_i)
    for m in range(d + 1):
        for i in range(d + 1):
            deriv[m, i] = (np.sum(1.0 / diff[m, np.arange(d + 1) != m]) if i == m
                           else (w[m] / w[i]) / (nodes[i] - nodes[m]))
    C = deriv[:, 1:]
    D = np.array([np.prod([(1.0 - nodes[r]) / (nodes[m] - nodes[r]) for r in range(d + 1) if r != m])
                  for m in range(d + 1)])
    # The quadrature is interpolatory on the d collocation points alone (the start value is
    # not a point of the integrand): B_j = integral over [0, 1] of the Lagrange polynomial
    # through tau_1..tau_d that is 1 at tau_j, integrated exactly by d-point Gauss-Legendre.
    # Exact for polynomials of degree 2d-2 (Radau IIA) or 2d-1 (Gauss-Legendre).  (The basis
    # through {0, tau} gives the same weights for d >= 2, its weight at 0 vanishing, but 1/2
    # instead of 1 for Radau degree 1: that halved every energy.)
    xg, wg = np.polynomial.legendre.leggauss(d)
    xq, wq = 0.5 * (xg + 1.0), 0.5 * wg
    B = np.array([np.sum(wq * np.prod([(xq - tau[r]) / (tau[j] - tau[r]) for r in range(d) if r != j]
                                      + [np.ones_like(xq)], axis=0))
                  for j in range(d)])
    D[np.abs(D) < 1e-12] = 0.0  # Radau: exactly the last point
    return CollocationScheme(scheme, d, tau, C, D, B)


class _Blocks:
    """Named blocks of a vector (column-major each, concatenated in order of addition)."""

    def __init__(self):
        self._shapes: dict[str, tuple[int, int]] = {}

    def _add_shape(self, name: str, rows: int, cols: int) -> None:
        if name in self._shapes:
            raise ValueError(f"block {name!r} added twice")
        self._shapes[name] = (rows, cols)

    @property
    def names(self):
        return list(self._shapes)

    def shape(self, name):
        return self._shapes[name]

    @property
    def size(self) -> int:
        return sum(r * c for r, c in self._shapes.values())

    def indices(self, name: str) -> np.ndarray:
        """Positions of the block's entries in the vector, in the block's shape."""
        start = 0
        for nm, (r, c) in self._shapes.items():
            if nm == name:
                return start + np.arange(r * c).reshape((r, c), order="F")
            start += r * c
        raise KeyError(name)

    def stack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """Concatenate per-block numeric arrays (broadcast to each block's shape)."""
        parts = []
        for name, shape in self._shapes.items():
            arr = np.broadcast_to(np.asarray(values[name], dtype=float), shape)
            parts.append(np.asarray(arr).reshape(-1, order="F"))
        return np.concatenate(parts)

    def split(self, vector) -> dict[str, np.ndarray]:
        out, start = {}, 0
        v = np.asarray(vector, dtype=float).ravel()
        for name, (r, c) in self._shapes.items():
            out[name] = v[start:start + r * c].reshape((r, c), order="F")
            start += r * c
        return out


class Layout(_Blocks):
    """Named blocks of a decision vector; the vector is their concatenation.

    ``split`` turns a numeric vector back into named arrays, ``indices`` gives a block's
    positions (for building index maps).  No caller ever indexes the vector by position.
    """

    def add(self, name: str, rows: int, cols: int) -> None:
        self._add_shape(name, rows, cols)


class RowLayout(_Blocks):
    """Named blocks of constraint rows (e.g. ``voltage`` at every point), read by name."""

    def add(self, name: str, rows: int, cols: int) -> None:
        self._add_shape(name, rows, cols)

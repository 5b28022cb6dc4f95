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
    from models.errors import InputError
    if scheme not in SCHEMES:
        raise InputError(f"collocation scheme {scheme!r}: must be one of {', '.join(SCHEMES)}")
    if not (isinstance(degree, int) and 1 <= degree <= 9):
        raise InputError(f"collocation degree {degree!r}: must be an integer from 1 to 9")
    tau = np.asarray(ca.collocation_points(degree, scheme), dtype=float)
    nodes = np.concatenate([[0.0], tau])
    d = degree
    C = np.zeros((d + 1, d))
    D = np.zeros(d + 1)
    B = np.zeros(d)
    for m in range(d + 1):
        coeffs = np.poly1d([1.0])
        for r in range(d + 1):
            if r != m:
                coeffs *= np.poly1d([1.0, -nodes[r]]) / (nodes[m] - nodes[r])
        D[m] = coeffs(1.0)
        deriv = np.polyder(coeffs)
        for j in range(d):
            C[m, j] = deriv(tau[j])
        if m > 0:
            integral = np.polyint(coeffs)
            B[m - 1] = integral(1.0) - integral(0.0)
    D[np.abs(D) < 1e-12] = 0.0  # Radau: exactly the last point
    return CollocationScheme(scheme, d, tau, C, D, B)


class Layout:
    """Named blocks of a decision vector; the vector is their concatenation.

    Each block is an MX symbol of a fixed shape; ``vector`` stacks them (column-major),
    ``split`` turns a numeric vector back into named arrays.  No caller ever indexes the
    vector by position.
    """

    def __init__(self):
        self._blocks: dict[str, ca.MX] = {}

    def add(self, name: str, rows: int, cols: int) -> ca.MX:
        sym = ca.MX.sym(name, rows, cols)
        self._blocks[name] = sym
        return sym

    @property
    def names(self):
        return list(self._blocks)

    def shape(self, name):
        return self._blocks[name].shape

    @property
    def vector(self) -> ca.MX:
        return ca.vertcat(*[ca.vec(b) for b in self._blocks.values()])

    @property
    def size(self) -> int:
        return sum(b.numel() for b in self._blocks.values())

    def stack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """Concatenate per-block numeric arrays (broadcast to each block's shape)."""
        parts = []
        for name, b in self._blocks.items():
            arr = np.broadcast_to(np.asarray(values[name], dtype=float), b.shape)
            parts.append(np.asarray(arr).reshape(-1, order="F"))
        return np.concatenate(parts)

    def split(self, vector) -> dict[str, np.ndarray]:
        out, start = {}, 0
        v = np.asarray(vector, dtype=float).ravel()
        for name, b in self._blocks.items():
            n = b.numel()
            out[name] = v[start:start + n].reshape(b.shape, order="F")
            start += n
        return out

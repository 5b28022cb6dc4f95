"""Operations that work on floats, numpy arrays and CasADi SX/MX/DM alike.

Physics in :mod:`models` is written once with these helpers, so the same function
serves the quasi-static curves (numpy), the optimal control problem (CasADi symbols)
and the tests (floats).  Dispatch is on the argument types: if any argument is a
CasADi type, CasADi's operation is used, otherwise numpy's.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*args) -> bool:
    """True when any argument is a CasADi matrix (SX, MX or DM)."""
    return any(isinstance(a, _CASADI_TYPES) for a in args)


def _unwrap(x):
    """Return a plain float for 0-d numpy results so floats stay floats."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        return float(x)
    return x


def log(x):
    return ca.log(x) if is_symbolic(x) else _unwrap(np.log(x))


def fabs(x):
    return ca.fabs(x) if is_symbolic(x) else _unwrap(np.abs(x))


def fmax(a, b):
    return ca.fmax(a, b) if is_symbolic(a, b) else _unwrap(np.fmax(a, b))


def fmin(a, b):
    return ca.fmin(a, b) if is_symbolic(a, b) else _unwrap(np.fmin(a, b))


def where(cond, a, b):
    """Elementwise ``a if cond else b``.

    CasADi's ``if_else`` evaluates both branches, so a NaN in the unused branch still
    propagates (casadi issue 1878): callers guard both branches themselves.
    """
    if is_symbolic(cond, a, b):
        return ca.if_else(cond, a, b)
    return _unwrap(np.where(cond, a, b))


def power(x, p):
    """``x ** p`` for a non-negative base (callers guarantee it)."""
    return x**p

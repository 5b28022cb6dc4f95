"""Operations that work on floats, numpy arrays and CasADi SX/MX/DM alike.

Physics in :mod:`models` is written once with these helpers, so the same function
serves the quasi-static curves (numpy), the optimal control problem (CasADi symbols)
and the tests (floats).  Dispatch is on the argument types: if any argument is a
CasADi type, CasADi's operation is used, otherwise numpy's.

CasADi is not imported here: an argument can only be a CasADi matrix once CasADi has been
imported, so the dispatch looks it up in ``sys.modules``.  Numeric callers (mission files,
the quasi-static curves, the command line's parser) then never pay for importing it.
"""
from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from typing import TypeAlias

    import casadi

    #: A quantity the physics accepts and returns: a float, a numpy array, or a CasADi
    #: SX/MX/DM expression (the functions of :mod:`models` serve all three).
    Value: TypeAlias = float | np.ndarray | casadi.SX | casadi.MX | casadi.DM


def _casadi():
    """The casadi module if it has been imported, else None."""
    return sys.modules.get("casadi")


def is_symbolic(*args: object) -> bool:
    """True when any argument is a CasADi matrix (SX, MX or DM)."""
    ca = _casadi()
    if ca is None:
        return False
    types = (ca.SX, ca.MX, ca.DM)
    return any(isinstance(a, types) for a in args)


def unwrap(x: Value) -> Value:
    """Return a plain float for 0-d numpy results so floats stay floats."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        return float(x)
    return x


def log(x: Value) -> Value:
    return _casadi().log(x) if is_symbolic(x) else unwrap(np.log(x))


def fabs(x: Value) -> Value:
    return _casadi().fabs(x) if is_symbolic(x) else unwrap(np.abs(x))


def fmax(a: Value, b: Value) -> Value:
    return _casadi().fmax(a, b) if is_symbolic(a, b) else unwrap(np.fmax(a, b))


def fmin(a: Value, b: Value) -> Value:
    return _casadi().fmin(a, b) if is_symbolic(a, b) else unwrap(np.fmin(a, b))


def where(cond: Value, a: Value, b: Value) -> Value:
    """Elementwise ``a if cond else b``.

    CasADi's ``if_else`` evaluates both branches, so a NaN in the unused branch still
    propagates (casadi issue 1878): callers guard both branches themselves.
    """
    if is_symbolic(cond, a, b):
        return _casadi().if_else(cond, a, b)
    return unwrap(np.where(cond, a, b))


def exp(x: Value) -> Value:
    return _casadi().exp(x) if is_symbolic(x) else unwrap(np.exp(x))


def tanh(x: Value) -> Value:
    return _casadi().tanh(x) if is_symbolic(x) else unwrap(np.tanh(x))


def sqrt(x: Value) -> Value:
    """Square root of a non-negative argument (callers guarantee it)."""
    return _casadi().sqrt(x) if is_symbolic(x) else unwrap(np.sqrt(x))


def power(x: Value, p: Value) -> Value:
    """``x ** p`` for a non-negative base (callers guarantee it)."""
    return x**p

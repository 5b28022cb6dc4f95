"""cvtplan: optimal CVT shift schedules for battery-powered ground robots.

The public Python interface, in one name::

    import cvtplan
    res = cvtplan.plan("eod-paper")          # the paper preset; params= a file or Parameters
    text = res.to_json()                     # the plan.json of `cvtplan plan eod-paper --json`

Every command is one call returning a result whose ``.to_json()`` is the document its
``--json`` writes (docs/python.md): :func:`plan` (with :class:`PlanOptions`,
:class:`SolverOptions`; the result has every attribute of a :class:`PlanResult`),
:func:`mpc`, :func:`preview`, :func:`optimize`, :func:`check`, :func:`sweep` (also
:func:`run_sweep`), :func:`calibrate`, :func:`validate`, :func:`curves`, :func:`design`,
:func:`sensitivity`, :func:`policy`, :func:`reproduce`.  Inputs: :func:`load_mission` /
:class:`Mission` (docs/missions.md), :func:`load_params` / :func:`paper_preset` /
:class:`Parameters` (docs/parameters.md).  Errors the user can act on:
:class:`InputError`, :class:`InfeasibleError`, :class:`ConvergenceError`.

The implementation lives in the subpackages ``cvtplan.models`` (physics), ``cvtplan.ocp`` (the
planner and the studies) and ``cvtplan.missions``.  Names are
loaded on first use, so ``import cvtplan`` stays light.
"""
from __future__ import annotations

from cvtplan._version import __version__

#: Public name -> module that defines it.
_EXPORTS = {
    "plan": "cvtplan._api", "PlanOptions": "cvtplan._api", "PlanResult": "cvtplan._api",
    "SolverOptions": "cvtplan._api",
    "load_mission": "cvtplan._api", "Mission": "cvtplan._api",
    "load_params": "cvtplan._api", "paper_preset": "cvtplan._api", "Parameters": "cvtplan._api",
    "design": "cvtplan._api", "curves": "cvtplan._api", "sensitivity": "cvtplan._api",
    "run_sweep": "cvtplan._api", "check": "cvtplan._api", "sweep": "cvtplan._api",
    "optimize": "cvtplan._api", "mpc": "cvtplan._api", "preview": "cvtplan._api",
    "calibrate": "cvtplan._api", "validate": "cvtplan._api", "policy": "cvtplan._api",
    "reproduce": "cvtplan._api",
    "InputError": "cvtplan._api", "InfeasibleError": "cvtplan._api", "ConvergenceError": "cvtplan._api",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cvtplan' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)

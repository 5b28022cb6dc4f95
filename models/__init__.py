"""The paper's powertrain physics (Pentzer & Brennan), written once for floats, numpy
arrays and CasADi symbols: the equations and nothing else.  See each module's docstring for
the equations it implements.

``terrain.py`` (eqs. 1-2, 6-7, the skid-steer turning moment and Table I), ``transmission.py``
(eqs. 3-5 and the CVT's own efficiency), ``motor.py`` (eqs. 9-16), ``battery.py`` (Peukert),
``powertrain.py`` (the chain from track to battery), ``sizing.py`` (eqs. 17-26) and
``design.py`` (a parameter set resolved into the two robots compared).  The parameter sets
they take are :mod:`cvtplan.parameters`; messages and errors are :mod:`cvtplan.messages`; no
module here reads a file or prints.

The names below are loaded on first use, so that importing one light module does not
import CasADi and SciPy.
"""
from __future__ import annotations

_EXPORTS = {
    "Configuration": "design", "resolve": "design",
    "TERRAINS": "terrain", "Terrain": "terrain", "terrain_by_name": "terrain",
}

__all__ = ["Configuration", "resolve", "TERRAINS", "Terrain", "terrain_by_name"]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))

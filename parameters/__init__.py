"""Parameter sets: what the physics of :mod:`cvtplan.models` is given, as validated frozen
dataclasses, and the files they come from (docs/parameters.md).

``params.py`` the dataclasses, their accepted ranges, the TOML reader and writer;
``schema.py`` every key with its unit, range and default (the commented template,
docs/parameters.md); ``tables.py`` the CVT efficiency table read from its CSV file (when the
parameters are made, never by the physics).

The names below are loaded on first use (``import cvtplan.parameters`` stays light).
"""
from __future__ import annotations

_EXPORTS = {"Parameters": "params", "load": "params", "paper_preset": "params", "to_toml": "params"}

__all__ = ["Parameters", "load", "paper_preset", "to_toml"]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))

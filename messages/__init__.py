"""What the user reads when something is wrong: the errors they can act on and the words
and numbers of messages.  The ground of the package: it imports nothing of cvtplan.

``errors.py`` :class:`InputError` (exit 2), :class:`InfeasibleError`, :class:`ConvergenceError`
and the near-name suggestions; ``shown.py`` numbers shown in messages with the digits that
tell them apart.
"""
from __future__ import annotations

_EXPORTS = {"ConvergenceError": "errors", "InfeasibleError": "errors", "InputError": "errors"}

__all__ = ["ConvergenceError", "InfeasibleError", "InputError"]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))

"""Errors the user can act on.  The CLI turns them into one line and exit code 2."""
from __future__ import annotations

import difflib
from collections.abc import Collection, Iterable


class InputError(ValueError):
    """Bad user input: names the value, where it is, and what is allowed."""


class ConvergenceError(RuntimeError):
    """A numerical procedure (sizing loop, solver) did not converge."""


class InfeasibleError(ValueError):
    """A mission or design that cannot be driven within the limits."""


def suggest(name: str, known: Iterable[str]) -> str:
    """' (did you mean 'x' or 'y'?)' for near-misses of ``name`` in ``known``, else ''."""
    close = difflib.get_close_matches(str(name), list(known), n=3, cutoff=0.5)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"


def reject_unknown_keys(table: Iterable, known: Collection[str], where: str, prefix: str = "", label: str = "known keys") -> None:
    """InputError naming the first key of ``table`` not in ``known``, with near-misses.

    ``where`` prefixes the message (e.g. ``"file.toml: "``); a ``prefix`` such as
    ``"planner."`` is shown before the bare key, otherwise the key is quoted.
    """
    for k in table:
        if k not in known:
            name = f"{prefix}{k}" if prefix else repr(k)
            raise InputError(f"{where}unknown key {name}{suggest(str(k), known)}; {label}: {', '.join(known)}")

"""Checked conversion of user-given scalars (TOML values, function arguments).

Every check raises :class:`cvtplan.messages.errors.InputError` naming the key, the value and what is
allowed, in the form ``key = value: must be ...``.  Booleans are not numbers here (TOML
``true`` is not a speed), and integers too large for a float are "not finite".
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cvtplan.messages.errors import InputError

_NUMBER_TYPES = (int, float, np.integer, np.floating)


def number(key: str, value: object, allowed: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a float when it is a finite number passing ``ok``, else an InputError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, _NUMBER_TYPES):
        raise InputError(f"{key} = {show_value(value)}: must be a number, {allowed}")
    try:
        f = float(value)
    except OverflowError:
        f = math.inf
    if not (math.isfinite(f) and ok(f)):
        raise InputError(f"{key} = {show_value(value)}: must be {allowed}")
    return f


def positive(key: str, value: object) -> float:
    return number(key, value, "a finite number > 0", lambda f: f > 0)


def nonnegative(key: str, value: object) -> float:
    return number(key, value, "a finite number >= 0", lambda f: f >= 0)


def integer(key: str, value: object, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"{key} = {show_value(value)}: must be an integer >= {minimum}")
    return int(value)


def text(key: str, value: object) -> str:
    if not isinstance(value, str):
        raise InputError(f"{key} = {show_value(value)}: must be a string")
    return value


#: The longest mission or route name (characters): names go into figure titles, tables and
#: file contents; a 100,000-character name made ``plan --out`` draw a figure 1,000 screens wide
#: (94 s instead of 3 s, nearly all of it in the PNG encoder).
MAX_NAME_CHARS = 200


def name(key: str, value: object) -> str:
    """A mission's or route's ``name``: a string, not empty, at most
    :data:`MAX_NAME_CHARS` characters."""
    s = text(key, value)
    if not s.strip():
        raise InputError(f"{key} = {show_value(s)}: must not be empty")
    if len(s) > MAX_NAME_CHARS:
        raise InputError(f"{key} = {show_value(s)} ({len(s)} characters): must be at most {MAX_NAME_CHARS} "
                         "characters")
    return s


def show_value(value: object) -> str:
    """A short repr for messages (fuzzed input can be huge); booleans as TOML spells them."""
    s = ("true" if value else "false") if isinstance(value, (bool, np.bool_)) else repr(value)
    return s if len(s) <= 60 else s[:57] + "..."

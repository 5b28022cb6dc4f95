"""Numbers in messages, shown so that the point of the message survives the rounding.

A message that compares two numbers ("motor voltage 28.80004 V > max_voltage_V 28.8 V",
"3.392 m/s asked; best reachable 3.39195 m/s") must not round them until they look equal:
:func:`distinct` gives both at a few significant digits, and at as many more as it takes
for two different numbers to read differently; :func:`compared` writes "a OP b" with it.
"""
from __future__ import annotations

import math

#: Significant digits a message starts from (more only where two numbers would read the same).
DIGITS = 4

#: Enough significant digits to tell apart any two different floats (round-trip precision).
_MAX_DIGITS = 17


def _g(x: float, digits: int) -> str:
    return f"{x:.{digits}g}"


def distinct(a: float, b: float, digits: int = DIGITS) -> tuple[str, str]:
    """``a`` and ``b`` in ``g`` format at the same number of significant digits: at least
    ``digits``, and more until they differ when ``a != b`` (at most 17, enough for any two
    floats).  Rounding at a common number of digits keeps the order, so the texts never
    contradict the comparison they are in.  Equal numbers read equal."""
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)):
        return _g(a, digits), _g(b, digits)
    for d in range(digits, _MAX_DIGITS + 1):
        sa, sb = _g(a, d), _g(b, d)
        if sa != sb or a == b:
            return sa, sb
    return repr(a), repr(b)  # pragma: no cover - 17 digits tell any two floats apart


def compared(a: float, op: str, b: float, unit: str = "", digits: int = DIGITS,
             left: str = "", right: str = "") -> str:
    """``"{left}a unit op {right}b unit"`` with ``a`` and ``b`` as :func:`distinct` shows
    them, e.g. ``compared(28.80004, ">", 28.8, "V", left="motor voltage ", right="max_voltage_V ")``
    is ``"motor voltage 28.80004 V > max_voltage_V 28.8 V"``."""
    sa, sb = distinct(a, b, digits)
    u = f" {unit}" if unit else ""
    return f"{left}{sa}{u} {op} {right}{sb}{u}"


def short(x: float) -> str:
    """A number as a message echoes it: as given, in its shortest form (``0``, ``2.5``,
    ``1e+300``, ``0.1``), never hundreds of digits."""
    x = float(x)
    g = f"{x:g}"
    return g if not math.isfinite(x) or float(g) == x else repr(x)


def count(n: int, noun: str, plural: str | None = None) -> str:
    """``1 stop``, ``2 stops``, ``0 stops``: a count with its noun in the right number."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


def fixed(x: float, decimals: int, sign: bool = False) -> str:
    """``x`` with ``decimals`` decimals, never as a negative zero: a value that rounds to
    zero reads ``0.0000`` (``+0.0000`` with ``sign``), not ``-0.0000``, which would claim a
    sign that the digits shown cannot carry."""
    x = float(x)
    if math.isfinite(x) and round(x, decimals) == 0.0:
        x = 0.0
    return f"{x:+.{decimals}f}" if sign else f"{x:.{decimals}f}"

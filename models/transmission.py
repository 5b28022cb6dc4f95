"""CVT and fixed-gear transmissions, paper eqs. (3)-(5).

Gear ratio GR = omega_in / omega_out (eq. 3): the input (motor side) turns GR times faster
than the output.  Efficiency (eq. 5): eta = -0.06 ln(GR) + 0.93, with the inverse ratio
used below 1 (the paper's symmetry assumption), i.e. eta = 0.93 - 0.06 |ln GR|.  The
fixed gear follows the same law with GR_F (paper, Section II-B).

The |ln GR| kink at GR = 1 is where the quasi-static optimum plateaus (Fig. 4); the
optimal control problem handles it exactly with an epigraph variable
s >= |ln GR| and :func:`efficiency_from_log_magnitude`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from . import _backend as B

if TYPE_CHECKING:
    from ._backend import Value

#: Eq. (5) intercept: efficiency at GR = 1.
EFFICIENCY_AT_UNITY = 0.93
#: Eq. (5) slope: efficiency lost per unit of |ln GR|.
EFFICIENCY_LOG_SLOPE = 0.06


def efficiency_from_log_magnitude(log_magnitude: Value) -> Value:
    """Eq. (5) written in s = |ln GR|: eta = 0.93 - 0.06 s (affine, for the epigraph form)."""
    return EFFICIENCY_AT_UNITY - EFFICIENCY_LOG_SLOPE * log_magnitude


def efficiency(ratio: Value) -> Value:
    """Eq. (5) with the inverse rule below ratio 1: eta = 0.93 - 0.06 |ln GR|.

    Positive ratios only (a ratio is a speed quotient).  Efficiency is positive for
    |ln GR| < 15.5, far beyond any physical gear.
    """
    return efficiency_from_log_magnitude(B.fabs(B.log(ratio)))


def output_speed_rad_s(input_speed_rad_s: Value, ratio: Value) -> Value:
    """Eq. (3) solved for the output: omega_out = omega_in / GR."""
    return input_speed_rad_s / ratio

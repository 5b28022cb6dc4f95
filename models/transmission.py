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

from cvtplan.models import _backend as B

if TYPE_CHECKING:
    from collections.abc import Sequence

    import casadi as ca
    import numpy as np

    from cvtplan.models._backend import Value
    from cvtplan.parameters.params import CvtParams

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


# ------------------------------------------------------------------ the CVT's own efficiency
#: ``cvt.efficiency_model`` choices: "paper" (eq. 5's law for the CVT too, the paper's best
#: case), "constant" (``cvt.efficiency``, e.g. 0.90 for a belt CVT) and "table" (efficiency
#: against ratio from a CSV file, interpolated by a cubic B-spline).
EFFICIENCY_MODELS = ("paper", "constant", "table")

#: Rows a table needs: the cubic B-spline interpolant needs at least four points (per axis).
TABLE_MIN_ROWS = 4


class EfficiencyTable:
    """The CVT efficiency against ratio (and optionally input torque), from a CSV file
    (``cvt.efficiency_table``).

    Columns ``ratio,efficiency`` (one row per ratio, ratio strictly increasing), or
    ``ratio,input_torque_Nm,efficiency`` for a 2-D table: a full grid, the rows of one
    ratio together (ratios strictly increasing from block to block), each block listing
    the same torques, strictly increasing.  Interpolated by CasADi's cubic B-spline
    interpolant through the rows (twice continuously differentiable, so the planner's NLP
    stays smooth); the same CasADi function is evaluated for CasADi symbols and, element
    by element, for floats and numpy arrays, so every caller sees one definition.  A
    torque outside the table's torques is held at the nearest one (no extrapolation).
    """

    def __init__(self, path: str, ratios: np.ndarray, efficiencies: np.ndarray, lines: Sequence[int],
                 torques: np.ndarray | None = None):
        import numpy as np

        self.path = path
        self.ratios = np.asarray(ratios, dtype=float)
        self.torques = None if torques is None else np.asarray(torques, dtype=float)
        self.efficiencies = np.asarray(efficiencies, dtype=float)  # (ratios,) or (ratios, torques)
        self.lines = tuple(lines)  # the file line of each row (for error messages)
        self._function = None
        self._maps: dict[int, object] = {}

    def __getstate__(self) -> dict:
        """Pickled without its CasADi function (rebuilt on first use): a parameter set carries
        its table to a sweep's worker processes."""
        return {**self.__dict__, "_function": None, "_maps": {}}

    @property
    def has_torque(self) -> bool:
        return self.torques is not None

    @property
    def function(self) -> ca.Function:
        """The CasADi B-spline interpolant (built on first use)."""
        if self._function is None:
            import casadi as ca

            if self.has_torque:  # CasADi's grid values: first axis fastest
                self._function = ca.interpolant("cvt_efficiency", "bspline",
                                                [list(self.ratios), list(self.torques)],
                                                list(self.efficiencies.ravel(order="F")))
            else:
                self._function = ca.interpolant("cvt_efficiency", "bspline", [list(self.ratios)],
                                                list(self.efficiencies))
        return self._function

    def __call__(self, ratio: Value, input_torque_Nm: Value | None = None) -> Value:
        import numpy as np

        if self.has_torque:
            if input_torque_Nm is None:
                raise ValueError(f"{self.path}: a torque-dependent CVT efficiency table needs the input torque")
            lo, hi = float(self.torques[0]), float(self.torques[-1])
            torque = B.fmin(B.fmax(input_torque_Nm, lo), hi)
        if B.is_symbolic(ratio) or (self.has_torque and B.is_symbolic(torque)):
            import casadi as ca

            if self.has_torque:  # broadcast the two, evaluate column by column
                rr, tt = ratio + 0 * torque, torque + 0 * ratio
                k = rr.shape[0] * rr.shape[1]
                both = ca.vertcat(ca.reshape(rr, 1, k), ca.reshape(tt, 1, k))
                return ca.reshape(self.function(both), rr.shape[0], rr.shape[1])
            r, c = ratio.shape
            if r * c == 1:
                return self.function(ratio)
            return ca.reshape(self.function(ca.reshape(ratio, 1, r * c)), r, c)
        if self.has_torque:
            arr, tq = np.broadcast_arrays(np.asarray(ratio, dtype=float), np.asarray(torque, dtype=float))
            args = np.vstack([arr.ravel(), tq.ravel()])
        else:
            arr = np.asarray(ratio, dtype=float)
            args = arr.ravel()[None, :]
        n = arr.size
        if n == 0:
            return arr.copy()
        fm = self._maps.get(n)
        if fm is None:
            if len(self._maps) > 8:
                self._maps.clear()
            fm = self._maps[n] = self.function.map(n)
        vals = np.asarray(fm(args)).ravel().reshape(arr.shape)
        return B.unwrap(vals)


def cvt_efficiency(cvt: CvtParams, ratio: Value, log_magnitude: Value | None = None,
                   input_torque_Nm: Value | None = None) -> Value:
    """eta_CVT at ``ratio`` for the model ``cvt.efficiency_model`` (``cvt``: CvtParams).

    "paper": eq. (5), 0.93 - 0.06 |ln GR| (with ``log_magnitude`` the epigraph variable
    s >= |ln GR| in place of |ln GR|); "constant": ``cvt.efficiency`` at every ratio;
    "table": the B-spline through ``cvt.efficiency_table``'s rows at the ratio (and, for
    a 2-D table, at ``input_torque_Nm``).
    """
    model = cvt.efficiency_model
    if model == "paper":
        if log_magnitude is None:
            return efficiency(ratio)
        return efficiency_from_log_magnitude(log_magnitude)
    if model == "constant":
        return cvt.efficiency + 0.0 * ratio
    return cvt.table(ratio, input_torque_Nm)

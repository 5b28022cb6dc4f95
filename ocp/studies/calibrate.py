"""Calibration of parameters to measured motor current, and validation of the charge it
predicts (``cvtplan calibrate`` and ``cvtplan validate``; docs/calibrate.md).

Pure computation: nothing here prints or writes a file (the command, ocp/calibrate_command.py,
does both).

**Forward model.**  For every sample of a log, the direct-drive robot
(``cvtplan.models.design.resolve(params)["direct"]``; the logs are of the robot as built, which
has no CVT) is run through :func:`cvtplan.models.powertrain.side_operating_points`: body speed V
and yaw rate omega from the logged side speeds (:func:`cvtplan.models.powertrain.body_motion`,
with ``robot.track_width_m``), or from the mission's speed and ``yaw_rate_rad_s`` when the log
has no side speeds; the longitudinal force from
:func:`cvtplan.models.powertrain.body_traction_force_N` with the acceleration and grade; the
terrain's k, b and turning coefficient from ``params.terrain(name)``.  A side's predicted current
is its motor_count / 2 motors' current (a side channel is the side's total).  The acceleration
is the central difference (``numpy.gradient``) of the speed smoothed by a centred moving average
of :data:`ACCEL_SMOOTH_S` (5 samples at BorealTC's 0.15 s): finite differences of the raw,
quantised wheel speeds swing by +-0.1 m/s^2 from sample to sample.  The motor equations are
those of :mod:`cvtplan.models`, written once there.

**Fit.**  Weighted nonlinear least squares, :func:`scipy.optimize.least_squares` (trust-region
reflective, bounded by each key's accepted range, :data:`cvtplan.parameters.params.RANGES` and
``TERRAIN_RANGES``).  Why scipy and not CasADi: a handful of parameters (a few per terrain),
and the model passes through the parameter resolution (``Parameters.with_values``, validation,
the sizing loop of ``design.resolve``), which is Python, not symbolic; a finite-difference
Jacobian costs a few model evaluations (columns that touch disjoint samples, e.g. the keys of
different terrains, are perturbed together).  Residuals are measured minus predicted current,
one per sample and side (the sum when the log has one current channel), weighted by the
sample's trapezoid cell (s), so that each log counts by its duration, not by its sample count.
Confidence intervals from the Jacobian at the optimum, covariance s^2 (J^T W J)^-1 with
s^2 = weighted residual sum of squares / (rows - keys), t quantile; correlations from it.  A key
whose information is near singular (relative singular value below :data:`SINGULAR_REL`, or a
zero Jacobian column) is *unidentifiable*: a key without information is held at its start, and
the interval of a singular key is its accepted range; keys correlated beyond
:data:`MAX_CORRELATION` are listed as unidentifiable too (their intervals, wide, are kept).  The
trust-region subproblems are solved by LSMR (:data:`TR_SOLVER`).

**Cross-validation and prediction intervals.**  Leave-one-log-out: each log is held out, the
keys are refitted on the others (from the full fit, except the keys of the held-out log's
terrains, which start again from their start values), and the held-out log's charge predicted.
The statistics are :mod:`cvtplan.ocp.studies.calibration_stats`: the held-out log charge ratios
ln(measured / predicted) of every log (a log's terrain is the one it spends most time on) give
each terrain's 95 % prediction interval by a random-effects model (per-terrain scales shrunk
toward the pooled one, means toward the mean of all terrains), multiplicative: a new log of the
terrain is expected to draw a measured charge in predicted x exp([lo, hi]).  The refits also give
the keys' reported covariance and intervals, a delete-one-log jackknife (the Jacobian's, above,
assumes independent samples, which a log's autocorrelated misfit is not).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.models import design as D
from cvtplan.models import powertrain as PT
from cvtplan.models import terrain as T
from cvtplan.ocp.studies import calibration_stats as S
from cvtplan.ocp.studies.calibration_stats import Interval
from cvtplan.parameters import params as P

if TYPE_CHECKING:
    from cvtplan.missions import Mission

#: The acceleration is the derivative of the speed smoothed over this span (s), a centred
#: moving average of 2 k + 1 samples, k = round(ACCEL_SMOOTH_S / 2 / median period).
ACCEL_SMOOTH_S = 0.6
#: The fewest samples a log must have to be fitted (the smoothing alone spans 5 at 6.5 Hz).
MIN_LOG_SAMPLES = 10
#: A current channel whose negative part carries at least this share of its positive part's charge
#: is refused: the model predicts the current drawn, a magnitude, with no regeneration.  A sensor's
#: noise about zero (at standstill, on a side the model leaves unpowered) stays well below it; a
#: channel logged with the opposite sign is far above (its share is over 1).
MAX_NEGATIVE_SHARE = 0.5
#: Information below this relative singular value is near singular (unidentifiable keys).
SINGULAR_REL = 1e-6
#: Keys correlated beyond this |correlation| are unidentifiable apart.
MAX_CORRELATION = 0.999
#: A component of a near-null singular vector at least this large names its key.
NULL_COMPONENT = 0.1
#: Starting value of a turning coefficient the parameters do not give (m^2/s^2): c_t = mu_t g L / 2
#: for mu_t = 0.4 and L = 0.5 m (models.terrain.turning_coefficient_m2_s2, four wheels).
DEFAULT_TURNING_START_M2_S2 = 1.0
#: The solver's tolerances (ftol, xtol, gtol of least_squares): the fit's, and the cross-validation
#: refits' (their held-out charge moves by far less than 0.1 % between the two).
FIT_TOLERANCE = 1e-9
REFIT_TOLERANCE = 1e-6
#: Cap of model evaluations per fit (each is one pass over every sample).
MAX_NFEV = 400
#: The trust-region subproblems are solved by LSMR (iterative, one pass over the Jacobian per
#: step) rather than by an SVD of the Jacobian each iteration: the Jacobian is tall (a row per
#: sample and side, 20,000 for 12 BorealTC logs, a few to a few tens of columns), and its SVD cost
#: more than the model evaluations.
TR_SOLVER = "lsmr"
#: Confidence level of the intervals.
LEVEL = S.LEVEL
#: What ``--fit`` accepts besides keys: every terrain of the logs.
TERRAIN_WORD = "terrain"
#: What calibration.json says of the prediction intervals (calibration_stats).
INTERVAL_METHOD = S.INTERVAL_METHOD

CURRENT_SIDES = ("current_left_A", "current_right_A")


# ------------------------------------------------------------------------------ logs
@dataclass(frozen=True, eq=False)
class Log:
    """One log prepared for the fit: its samples' kinematics, terrain and measured current.

    ``sides``: the log has left and right currents (``measured`` has two columns) or one
    current (one column).  ``v_left``/``v_right`` and ``a_left``/``a_right``: logged side speeds
    and their accelerations (NaN when the log has no side speeds); ``speed``, ``yaw``, ``accel``,
    ``yaw_accel``: the body speed, yaw rate and their derivatives for a log without side speeds.
    ``weight_s``: each sample's trapezoid cell (s; they sum to the duration).
    """

    name: str
    source: str
    mission: Mission
    terrain: str
    time_s: np.ndarray
    weight_s: np.ndarray
    has_side_speeds: bool
    v_left: np.ndarray
    v_right: np.ndarray
    a_left: np.ndarray
    a_right: np.ndarray
    speed: np.ndarray
    yaw: np.ndarray
    accel: np.ndarray
    yaw_accel: np.ndarray
    grade: np.ndarray
    terrains: np.ndarray
    sides: bool
    measured: np.ndarray

    @property
    def sample_count(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def measured_charge_C(self) -> float:
        """The charge of the summed measured currents (trapezoid rule, as ``Mission.charge_C``)."""
        return charge_C(self.time_s, self.measured.sum(axis=1))


def charge_C(time_s: np.ndarray, current_A: np.ndarray) -> float:
    """The trapezoid integral of a current over time (C)."""
    return float(np.sum(0.5 * (current_A[1:] + current_A[:-1]) * np.diff(time_s)))


def _cells(t: np.ndarray) -> np.ndarray:
    dt = np.diff(t)
    w = np.zeros_like(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w


def smoothed_derivative(time_s: np.ndarray, values: np.ndarray, span_s: float = ACCEL_SMOOTH_S) -> np.ndarray:
    """d(values)/dt: central differences (numpy.gradient) of ``values`` smoothed by a centred moving
    average of 2 k + 1 samples, k = round(span_s / 2 / median period) (fewer at the ends)."""
    dt = float(np.median(np.diff(time_s)))
    k = int(round(0.5 * span_s / dt)) if dt > 0 else 0
    x = np.asarray(values, dtype=float)
    if k >= 1 and x.size > 2:
        kernel = np.ones(2 * k + 1)
        counts = np.convolve(np.ones_like(x), kernel, mode="same")
        x = np.convolve(x, kernel, mode="same") / counts
    return np.gradient(x, time_s)


def _channel_problem(name: str, a: np.ndarray, t: np.ndarray) -> str | None:
    if not np.all(np.isfinite(a)):
        i = int(np.argmax(~np.isfinite(a)))
        return f"{name}[{i}] = {float(a[i])!r}: must be a finite number (A)"
    if not np.any(a > 0):
        return (f"{name} is zero or negative at every sample: calibrate fits the current drawn, a positive "
                "magnitude (A); check the column and its sign")
    pos = charge_C(t, np.maximum(a, 0.0))
    neg = -charge_C(t, np.minimum(a, 0.0))
    if neg > MAX_NEGATIVE_SHARE * pos:
        count = int(np.sum(a < 0))
        return (f"{name} is negative at {count} of {a.size} samples ({-neg:.4g} C against {pos:.4g} C drawn): "
                f"the model predicts the current drawn as a positive magnitude, with no regeneration (the "
                f"negative part may carry at most {100 * MAX_NEGATIVE_SHARE:g} % of the positive part's charge, as "
                "noise); negate a channel logged with the opposite sign")
    return None


def log_from_mission(mission: Mission, source: str | None = None, measured: bool = True) -> Log:
    """A mission with measured channels, prepared for :func:`fit` (InputError naming ``source``).

    ``measured=False`` prepares the kinematics only (no current needed; ``measured`` is then
    empty): what a synthetic log is generated from.
    """
    source = source or mission.name
    ch = mission.channels
    t = np.asarray(mission.time_s, dtype=float)
    n = t.size
    if measured:
        if "current_left_A" in ch:
            names, sides = CURRENT_SIDES, True
        elif "current_A" in ch:
            names, sides = ("current_A",), False
        else:
            raise InputError(f"{source}: no current column: calibrate needs the measured motor current, "
                             "current_A or current_left_A and current_right_A (import the log with "
                             "`cvtplan mission import LOG --current-cols L,R ...`)")
        for name in names:
            problem = _channel_problem(name, np.asarray(ch[name], dtype=float), t)
            if problem is not None:
                raise InputError(f"{source}: {problem}")
        meas = np.column_stack([np.asarray(ch[c], dtype=float) for c in names])
    else:
        sides, meas = "current_A" not in ch, np.zeros((n, 0))
    if n < MIN_LOG_SAMPLES:
        raise InputError(f"{source}: {n} samples: a log needs at least {MIN_LOG_SAMPLES} samples to be fitted "
                         f"(its acceleration is smoothed over {ACCEL_SMOOTH_S:g} s)")
    nan = np.full(n, np.nan)
    side_speeds = "speed_left_m_s" in ch
    if side_speeds:
        vl, vr = np.asarray(ch["speed_left_m_s"], dtype=float), np.asarray(ch["speed_right_m_s"], dtype=float)
        al, ar = smoothed_derivative(t, vl), smoothed_derivative(t, vr)
        speed, yaw, acc, yacc = nan, nan, nan, nan
    else:
        vl = vr = al = ar = nan
        speed = np.asarray(mission.speed_m_s, dtype=float)
        yaw = np.asarray(ch["yaw_rate_rad_s"], dtype=float) if "yaw_rate_rad_s" in ch else np.zeros(n)
        acc, yacc = smoothed_derivative(t, speed), smoothed_derivative(t, yaw)
    w = _cells(t)
    terrains = np.asarray(mission.terrain).astype(str)
    uniq, inv = np.unique(terrains, return_inverse=True)
    share = np.bincount(inv, weights=w, minlength=uniq.size)
    return Log(name=mission.name, source=source, mission=mission, terrain=str(uniq[int(np.argmax(share))]),
               time_s=t, weight_s=w, has_side_speeds=side_speeds, v_left=vl, v_right=vr, a_left=al, a_right=ar,
               speed=speed, yaw=yaw, accel=acc, yaw_accel=yacc,
               grade=np.asarray(mission.grade_percent, dtype=float), terrains=terrains, sides=sides,
               measured=meas)


# ------------------------------------------------------------------------------ the forward model
class _Samples:
    """The samples of some logs, stacked: what one model evaluation runs on."""

    def __init__(self, logs: Sequence[Log]):
        cat = (lambda attr: np.concatenate([getattr(g, attr) for g in logs]))  # noqa: E731
        self.logs = tuple(logs)
        self.sided = np.concatenate([np.full(g.sample_count, g.has_side_speeds) for g in logs])
        for attr in ("v_left", "v_right", "a_left", "a_right", "speed", "yaw", "accel", "yaw_accel", "grade"):
            setattr(self, attr, cat(attr))
        self.names, self.index = np.unique(cat("terrains"), return_inverse=True)
        self.masks = [self.index == k for k in range(self.names.size)]
        self.offsets = np.cumsum([0] + [g.sample_count for g in logs])

    def body(self, W: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(V, omega, dV/dt, d(omega)/dt) per sample, for a track width W."""
        V, om, a, ya = self.speed.copy(), self.yaw.copy(), self.accel.copy(), self.yaw_accel.copy()
        s = self.sided
        if s.any():
            V[s], om[s] = PT.body_motion(self.v_left[s], self.v_right[s], W)
            a[s] = 0.5 * (self.a_left[s] + self.a_right[s])
            ya[s] = (self.a_right[s] - self.a_left[s]) / W
        return V, om, a, ya


class _Configs:
    """design.resolve(params)["direct"], cached: the configuration depends on the terrains only
    through the design terrain (the sizing loop), so the key leaves the others out."""

    def __init__(self, size: int = 64):
        self._cache: dict = {}
        self._size = size

    def __call__(self, params: P.Parameters) -> D.Configuration:
        d = params.robot.design_terrain
        # the sizing loop drives straight on the design terrain: its turning coefficient is not in it
        key = dataclasses.replace(params, terrains=tuple(dataclasses.replace(t, turning_m2_s2=None, slip_scale=None)
                                                         for t in params.terrains if t.name == d))
        cfg = self._cache.get(key)
        if cfg is None:
            if len(self._cache) >= self._size:
                self._cache.pop(next(iter(self._cache)))
            cfg = self._cache[key] = D.resolve(params)["direct"]
        return cfg


_CONFIGS = _Configs()


#: The force step (N) of the derivative of a side's current with respect to its force
#: (:func:`_side_currents` with ``derivatives``): the chain is piecewise linear in the force.
FORCE_STEP_N = 1e-4


@dataclass(frozen=True)
class _Sensitivities:
    """Per sample: each side's dI/dF_side (A/N), and each side force's derivatives with respect to
    a terrain's k, b and turning coefficient."""

    left: np.ndarray
    right: np.ndarray
    k: tuple[np.ndarray, np.ndarray]
    b: tuple[np.ndarray, np.ndarray]
    turning: tuple[np.ndarray, np.ndarray]


def _side_currents(params: P.Parameters, samples: _Samples, where: str = "terrain",
                   derivatives: bool = False) -> tuple:
    """(I_left, I_right) per sample, and with ``derivatives`` a :class:`_Sensitivities`: the side
    forces (:func:`cvtplan.models.powertrain.side_traction_forces_N`) are linear in a terrain's
    k, b and c_t, so their derivatives are the same function at unit constants; dI/dF_side is
    one more pass of the chain with both side forces moved by :data:`FORCE_STEP_N`."""
    cfg = _CONFIGS(params)
    W = params.robot.track_width_m
    V, om, a, ya = samples.body(W)
    per_side = 0.5 * cfg.robot.motor_count
    il, ir = np.empty_like(V), np.empty_like(V)
    if derivatives:
        cols = [np.zeros_like(V) for _ in range(8)]
    for name, m in zip(samples.names, samples.masks, strict=True):
        ter = params.terrain(str(name), where=where)
        law = T.turning_law(cfg.robot, ter)   # the terrain's slip scale, when it gives one
        ct = (ter.turning_m2_s2 or 0.0) if params.robot.turning else 0.0
        Vm, om_m = V[m], om[m]
        f_l, f_r = PT.side_traction_forces_N(cfg, ter, Vm, om_m, a[m], samples.grade[m], ct, W, law)

        def chain(fl, fr, Vm=Vm, om_m=om_m, m=m, law=law):
            op = PT.side_operating_points(cfg, Vm, om_m, 0.0, 0.0, W, accel_m_s2=a[m], yaw_accel_rad_s2=ya[m],
                                          law=law, side_forces_N=(fl, fr))
            return per_side * op["left"]["motor_current_A"], per_side * op["right"]["motor_current_A"]

        il[m], ir[m] = chain(f_l, f_r)
        if derivatives:
            h = FORCE_STEP_N
            ul, ur = chain(f_l + h, f_r + h)
            cols[0][m], cols[1][m] = (ul - il[m]) / h, (ur - ir[m]) / h
            z = np.zeros(int(m.sum()))

            def forces(k, b, c, Vm=Vm, om_m=om_m, z=z, law=law):
                return PT.side_traction_forces_N(cfg, T.Terrain("unit", k, b), Vm, om_m, z, z, c, W, law)

            l0, r0 = forces(0.0, 0.0, 0.0)
            for j, unit in ((2, (1.0, 0.0, 0.0)), (4, (0.0, 1.0, 0.0)), (6, (0.0, 0.0, 1.0))):
                if j == 6 and not params.robot.turning:
                    continue
                lu, ru = forces(*unit)
                cols[j][m], cols[j + 1][m] = lu - l0, ru - r0
    if not derivatives:
        return il, ir
    return il, ir, _Sensitivities(cols[0], cols[1], (cols[2], cols[3]), (cols[4], cols[5]), (cols[6], cols[7]))


def side_currents_A(params: P.Parameters, log: Log) -> tuple[np.ndarray, np.ndarray]:
    """The predicted current of the left and the right side at each sample of ``log`` (A)."""
    return _side_currents(params, _Samples([log]), where=f"{log.source}: terrain")


def predicted_current_A(params: P.Parameters, log: Log) -> np.ndarray:
    """The prediction laid out like ``log.measured``: two columns (left, right) or their sum."""
    il, ir = side_currents_A(params, log)
    return np.column_stack([il, ir]) if log.sides else (il + ir)[:, None]


def predicted_charge_C(params: P.Parameters, log: Log) -> float:
    """The charge of the predicted summed current over the log (C)."""
    il, ir = side_currents_A(params, log)
    return charge_C(log.time_s, il + ir)


class _Rows:
    """The residual rows of some logs: one per sample and side (or per sample, one current)."""

    def __init__(self, logs: Sequence[Log]):
        self.samples = _Samples(logs)
        idx, kind, meas, w, owner = [], [], [], [], []
        for j, g in enumerate(logs):
            base = np.arange(g.sample_count) + self.samples.offsets[j]
            cols = ((0, 1) if g.sides else (2,))
            for c, k in enumerate(cols):
                idx.append(base)
                kind.append(np.full(g.sample_count, k))
                meas.append(g.measured[:, c])
                w.append(g.weight_s)
                owner.append(np.full(g.sample_count, j))
        self.index, self.kind = np.concatenate(idx), np.concatenate(kind)
        self.measured, self.owner = np.concatenate(meas), np.concatenate(owner)
        w = np.concatenate(w)
        self.weight = w / w.mean()
        self.sqrt_w = np.sqrt(self.weight)
        self._gather = self.kind * self.samples.offsets[-1] + self.index
        #: each row's terrain name
        self.row_terrain = self.samples.names[self.samples.index][self.index]

    @property
    def count(self) -> int:
        return int(self.index.size)

    def _layout(self, il: np.ndarray, ir: np.ndarray) -> np.ndarray:
        # one gather from [left, right, left + right] (kind 0, 1, 2)
        return np.concatenate([il, ir, il + ir])[self._gather]

    def predicted(self, params: P.Parameters) -> np.ndarray:
        return self._layout(*_side_currents(params, self.samples))

    def terrain_columns(self, params: P.Parameters, keys: Sequence[tuple[str, str]]) -> tuple[np.ndarray, np.ndarray]:
        """(residuals, their derivatives with respect to the terrain keys ``keys``, (terrain,
        key) pairs, :meth:`FitProblem.analytic`): analytic in the force, whose dependence on k, b
        and c_t is linear (:func:`_side_currents`)."""
        il, ir, sens = _side_currents(params, self.samples, derivatives=True)
        r = self.sqrt_w * (self._layout(il, ir) - self.measured)
        J = np.zeros((self.count, len(keys)))
        idx, kind = self.index, self.kind
        # per row: the weighted dI/dF of the sides it holds (left, right, or both for one channel)
        gl = self.sqrt_w * np.where(kind != 1, sens.left[idx], 0.0)
        gr = self.sqrt_w * np.where(kind != 0, sens.right[idx], 0.0)
        by_key = {"k_m_s2": sens.k, "b_m2_s3": sens.b, "turning_m2_s2": sens.turning}
        cols = {key: gl * fl[idx] + gr * fr[idx] for key, (fl, fr) in by_key.items()
                if any(k == key for _, k in keys)}
        row_terrain = self.row_terrain
        for j, (name, key) in enumerate(keys):
            on = row_terrain == name
            J[on, j] = cols[key][on]
        return r, J

    def residuals(self, params: P.Parameters) -> np.ndarray:
        return self.sqrt_w * (self.predicted(params) - self.measured)

    def sparsity(self, keys: Sequence[str], design_terrain: str) -> np.ndarray:
        """rows x keys: True where a key can change a row (:func:`key_terrain`)."""
        out = np.ones((self.count, len(keys)), dtype=bool)
        sample_terrain = self.samples.names[self.samples.index][self.index]
        for j, key in enumerate(keys):
            name = key_terrain(key, design_terrain)
            if name is not None:
                out[:, j] = sample_terrain == name
        return out


def key_terrain(key: str, design_terrain: str) -> str | None:
    """The one terrain whose samples a key can change, or None when it can change every sample: a
    terrain key reaches its terrain's samples only, unless it is the design terrain's (through the
    sizing loop it changes the robot); any other key reaches every sample."""
    section, _, rest = key.partition(".")
    if section == "terrain":
        name = rest.partition(".")[0]
        if name != design_terrain:
            return name
    return None


# ------------------------------------------------------------------------------ the keys
def _numeric_keys() -> dict[str, P.Range | None]:
    """Every float key of the schema with its accepted range (None: a float > 0 without range)."""
    out = {}
    for section, cls in P.SECTIONS.items():
        for f in fields(cls):
            key = f"{section}.{f.name}"
            if "float" in str(f.type):
                out[key] = P.RANGES.get(key)
    return out


def _all_keys() -> list[str]:
    return [f"{s}.{f.name}" for s, cls in P.SECTIONS.items() for f in fields(cls)]


def terrain_word_keys(params: P.Parameters) -> tuple[str, ...]:
    """The keys of each terrain that ``--fit terrain`` fits: k and b; the turning coefficient
    with ``robot.turning`` (a terrain's ``slip_scale`` is fitted only when named:
    ``--fit terrain,terrain.NAME.slip_scale``)."""
    if not params.robot.turning:
        return ("k_m_s2", "b_m2_s3")
    return ("k_m_s2", "b_m2_s3", "turning_m2_s2")


def fit_keys(spec: str, params: P.Parameters, logs: Sequence[Log]) -> list[str]:
    """The keys of ``--fit``: comma-separated parameter keys (``section.key`` of a float key, or
    ``terrain.NAME.KEY``), and the word ``terrain`` for k and b (and the turning coefficient when
    ``robot.turning`` is on) of every terrain of the logs.  InputError naming a bad key."""
    items = [s.strip() for s in str(spec).split(",")]
    if not any(items):
        raise InputError(f"--fit {spec!r}: give parameter keys, comma-separated, or the word terrain")
    numeric = _numeric_keys()
    out: list[str] = []
    for item in items:
        if not item:
            raise InputError(f"--fit {spec!r}: an empty item; give keys separated by single commas")
        if item == TERRAIN_WORD:
            names = list(dict.fromkeys(n for g in logs for n in g.terrains.tolist()))
            tkeys = terrain_word_keys(params)
            out += [f"terrain.{n}.{k}" for n in names for k in tkeys]
            continue
        section, _, rest = item.partition(".")
        if section == "terrain":
            name, _, tkey = rest.partition(".")
            if tkey not in P.TERRAIN_KEYS:
                raise InputError(f"--fit {item}: unknown terrain key {tkey!r}{suggest(tkey, P.TERRAIN_KEYS)}; a "
                                 f"terrain key is terrain.NAME.KEY with KEY one of {', '.join(P.TERRAIN_KEYS)}")
            if name.lower() not in params.terrain_table:
                raise InputError(f"--fit {item}: unknown terrain {name!r}{suggest(name, params.terrain_table)}; "
                                 f"known terrains: {', '.join(params.terrain_table)}")
            out.append(f"terrain.{name.lower()}.{tkey}")
            continue
        if item not in numeric:
            if item in _all_keys():
                raise InputError(f"--fit {item}: not a numeric key (it is an integer, a string or a flag): only "
                                 "continuous numbers can be fitted")
            known = [*numeric, TERRAIN_WORD, *params.terrain_keys()]
            raise InputError(f"--fit {item}: unknown parameter key{suggest(item, known)}; give a numeric key of "
                             "docs/parameters.md (section.key), terrain.NAME.k_m_s2|b_m2_s3|turning_m2_s2|slip_scale, or the "
                             "word terrain")
        value = params.value(item)
        if value is None:
            raise InputError(f"--fit {item}: not given in the parameter file (it is sized by eqs. 17-26): give "
                             "the four motor constants (or fixed_gear.ratio) to fit them")
        if not math.isfinite(float(value)):
            raise InputError(f"--fit {item}: {item} = {value!r} (no limit) in the parameter file: give a finite "
                             "starting value to fit it")
        out.append(item)
    return list(dict.fromkeys(out))


def key_bounds(key: str) -> tuple[float, float]:
    """The accepted range of a key as (lower, upper) bounds of the fit (an open end nudged in)."""
    section, _, rest = key.partition(".")
    if section == "terrain":
        rng = P.TERRAIN_RANGES[rest.partition(".")[2]]
    else:
        rng = _numeric_keys()[key]
        if rng is None:
            return (np.nextafter(0.0, 1.0), math.inf)
    lo = rng.low if rng.low_closed else rng.low + max(abs(rng.low) * 1e-9, 1e-12)
    return (float(lo), float(rng.high))


def start_values(params: P.Parameters, keys: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """(the keys' starting values, notes): a turning coefficient the parameters do not give
    starts at :data:`DEFAULT_TURNING_START_M2_S2`, a slip scale not given at the robot's
    ``turning_slip_scale`` (what the terrain takes without one); a start outside its bounds is
    moved in."""
    x, notes = [], []
    for key in keys:
        v = params.value(key)
        if v is None and key.endswith(".slip_scale"):   # the robot's, which the terrain then takes
            v = params.robot.turning_slip_scale
        elif v is None:
            v = DEFAULT_TURNING_START_M2_S2
            notes.append(f"{key} is not given in the parameters: fitted from {v:g} m^2/s^2")
        lo, hi = key_bounds(key)
        x.append(min(max(float(v), lo), hi))
    return np.array(x, dtype=float), notes


def with_keys(params: P.Parameters, keys: Sequence[str], x: Sequence[float]) -> P.Parameters:
    """``params`` with ``keys`` set to ``x``."""
    return params.with_values({k: float(v) for k, v in zip(keys, x, strict=True)})


# ------------------------------------------------------------------------------ the fit
@dataclass(frozen=True, eq=False)
class Fit:
    """A weighted least-squares fit of ``keys`` to some logs.

    ``ci95``: each key's 95 % confidence interval (its accepted range when unidentifiable);
    ``correlations``: keys x keys (NaN where undefined); ``unidentifiable``: the keys of near-
    singular information (``singular``: the exactly or nearly singular ones, whose values stayed
    at their start) and those correlated beyond :data:`MAX_CORRELATION`.
    """

    keys: tuple[str, ...]
    start: np.ndarray
    values: np.ndarray
    params: P.Parameters
    ci95: np.ndarray
    std_error: np.ndarray
    correlations: np.ndarray
    singular: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    s2: float
    dof: int
    rows: int
    evaluations: int
    status: str


def _column_groups(sparsity: np.ndarray) -> list[list[int]]:
    """Columns whose rows do not overlap, greedily grouped (perturbed together)."""
    groups: list[tuple[list[int], np.ndarray]] = []
    for j in range(sparsity.shape[1]):
        col = sparsity[:, j]
        for members, used in groups:
            if not np.any(used & col):
                members.append(j)
                used |= col
                break
        else:
            groups.append(([j], col.copy()))
    return [m for m, _ in groups]


class FitProblem:
    def __init__(self, base: P.Parameters, keys: Sequence[str], logs: Sequence[Log]):
        self.base, self.keys = base, tuple(keys)
        self.rows = _Rows(logs)
        self.lb, self.ub = (np.array(b, dtype=float) for b in zip(*(key_bounds(k) for k in keys), strict=True))
        self.sparsity = self.rows.sparsity(keys, base.robot.design_terrain)
        self.evaluations = 0
        self._groups: dict[tuple, list[list[int]]] = {}
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def residuals(self, x: np.ndarray) -> np.ndarray:
        if self._last is not None and np.array_equal(self._last[0], x):
            return self._last[1]
        self.evaluations += 1
        r = self.rows.residuals(with_keys(self.base, self.keys, x))
        self._last = (x.copy(), r)
        return r

    def analytic(self, j: int) -> tuple[str, str] | None:
        """(terrain, key) when column ``j``'s derivative is analytic (:meth:`_Rows.terrain_columns`):
        a terrain key, except the design terrain's k and b; else None."""
        key = self.keys[j]
        if not key.startswith("terrain."):
            return None
        name, tkey = key.split(".")[1], key.rpartition(".")[2]
        # the design terrain's k and b move the robot through the sizing loop (differenced); its
        # turning coefficient does not (the sizing drives straight)
        if name == self.base.robot.design_terrain and tkey != "turning_m2_s2":
            return None
        if tkey == "slip_scale":   # inside tanh: not linear in the force, differenced
            return None
        return name, tkey

    def jacobian(self, x: np.ndarray, r0: np.ndarray | None = None, columns: np.ndarray | None = None) -> np.ndarray:
        """The Jacobian of the columns ``columns`` (default all): analytic for the terrain keys of
        the terrains other than the design terrain (one extra pass of the chain for all of them,
        :meth:`_Rows.terrain_columns`), forward differences for the others, one evaluation per
        group of columns whose rows do not overlap (:func:`_column_groups`)."""
        cols = np.arange(x.size) if columns is None else np.asarray(columns)
        exact = [g for g, j in enumerate(cols) if self.analytic(int(j)) is not None]
        numeric = np.array([g for g in range(cols.size) if g not in set(exact)], dtype=int)
        params = with_keys(self.base, self.keys, x)
        J = None
        if exact:
            self.evaluations += 1
            r, Je = self.rows.terrain_columns(params, [self.analytic(int(cols[g])) for g in exact])
            self._last = (x.copy(), r)
            r0 = r
            J = np.zeros((r0.size, cols.size))
            J[:, exact] = Je
        if r0 is None:
            r0 = self.residuals(x)
        if J is None:
            J = np.zeros((r0.size, cols.size))
        if numeric.size == 0:
            return J
        key = tuple(cols[numeric].tolist())
        if key not in self._groups:
            self._groups[key] = _column_groups(self.sparsity[:, cols[numeric]])
        for group in self._groups[key]:
            xp = x.copy()
            steps = {}
            for g in group:
                j = cols[numeric[g]]
                h = 1.4901161193847656e-08 * max(1.0, abs(x[j]))
                if x[j] + h > self.ub[j]:
                    h = -h
                xp[j] = x[j] + h
                steps[g] = xp[j] - x[j]
            self.evaluations += 1
            dr = self.rows.residuals(with_keys(self.base, self.keys, xp)) - r0
            for g, h in steps.items():
                rows = self.sparsity[:, cols[numeric[g]]]
                J[rows, numeric[g]] = dr[rows] / h
        return J


def _zero_columns(J: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(J, axis=0)
    return ~(norms > 1e-12 * max(norms.max(initial=0.0), 1e-300))


def _uncertainty(keys: Sequence[str], x: np.ndarray, J: np.ndarray, r: np.ndarray, lb: np.ndarray,
                 ub: np.ndarray) -> tuple:
    from scipy import stats

    m, p = J.shape
    dof = max(m - p, 1)
    s2 = float(r @ r) / dof
    norms = np.linalg.norm(J, axis=0)
    singular = set(np.flatnonzero(_zero_columns(J)).tolist())
    live = [j for j in range(p) if j not in singular]
    if live:
        Js = J[:, live] / norms[live]
        _, sv, vt = np.linalg.svd(Js, full_matrices=False)
        small = sv < SINGULAR_REL * sv[0]
        for v in vt[small]:
            big = np.flatnonzero(np.abs(v) >= NULL_COMPONENT)
            singular.update(live[i] for i in (big if big.size else [int(np.argmax(np.abs(v)))]))
    live = [j for j in range(p) if j not in singular]
    cov = np.full((p, p), np.nan)
    if live:
        Js = J[:, live] / norms[live]
        try:
            inv = np.linalg.inv(Js.T @ Js)
        except np.linalg.LinAlgError:
            inv = np.linalg.pinv(Js.T @ Js)
        inv = inv / np.outer(norms[live], norms[live])
        cov[np.ix_(live, live)] = s2 * inv
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    np.fill_diagonal(corr, [1.0 if j in live else np.nan for j in range(p)])
    tq = float(stats.t.ppf(0.5 + LEVEL / 2, dof))
    ci = np.column_stack([x - tq * std, x + tq * std])
    for j in range(p):
        if j in singular:
            ci[j] = (lb[j], ub[j])
        else:
            ci[j] = (max(ci[j, 0], lb[j]), min(ci[j, 1], ub[j]))
    correlated = {j for a in live for j in live if j != a and abs(corr[a, j]) > MAX_CORRELATION}
    sing = tuple(keys[j] for j in sorted(singular))
    unid = tuple(keys[j] for j in sorted(singular | correlated))
    return ci, std, corr, sing, unid, s2, dof


def fit(base: P.Parameters, keys: Sequence[str], logs: Sequence[Log], start: np.ndarray | None = None,
        uncertainty: bool = True, initial: np.ndarray | None = None) -> Fit:
    """Fit ``keys`` of ``base`` to the measured currents of ``logs`` (module docstring).

    ``start``: the starting values (default :func:`start_values`); ``initial``: where the solver
    starts instead (a warm start), keys without information in these logs excepted: those (a zero
    Jacobian column there, e.g. the keys of a terrain no log drives on, or a turning coefficient of
    logs that never turn) are held at ``start``.  ``uncertainty=False`` skips the intervals and
    correlations and stops at :data:`REFIT_TOLERANCE` (the cross-validation refits).
    """
    keys = tuple(keys)
    x0 = start_values(base, keys)[0] if start is None else np.asarray(start, dtype=float)
    prob = FitProblem(base, keys, logs)
    if prob.rows.count <= len(keys):
        raise InputError(f"{prob.rows.count} current samples for {len(keys)} keys: the fit needs more samples than "
                         "keys; give longer logs or fewer --fit keys")
    from scipy.optimize import least_squares

    tol = FIT_TOLERANCE if uncertainty else REFIT_TOLERANCE
    xi = (x0 if initial is None else np.asarray(initial, dtype=float)).copy()
    held = _zero_columns(prob.jacobian(xi))
    xi[held] = x0[held]
    free = np.flatnonzero(~held)
    x = xi.copy()
    status = "no key has information in these logs"
    if free.size:
        def full(z: np.ndarray) -> np.ndarray:
            out = xi.copy()
            out[free] = z
            return out

        def jac(z: np.ndarray) -> np.ndarray:
            return prob.jacobian(full(z), columns=free)

        res = least_squares(lambda z: prob.residuals(full(z)), xi[free], jac=jac,
                            bounds=(prob.lb[free], prob.ub[free]), method="trf", x_scale="jac",
                            ftol=tol, xtol=tol, gtol=tol, max_nfev=MAX_NFEV,
                            # scipy's bounded trf with LSMR indexes a 2-d subspace that one free
                            # key does not have (IndexError); one column's SVD costs nothing
                            tr_solver=TR_SOLVER if free.size >= 2 else "exact")
        x, status = full(res.x), str(res.message)
    params = with_keys(base, keys, x)
    p = len(keys)
    r = prob.residuals(x)
    if uncertainty:
        J = prob.jacobian(x, r)
        ci, std, corr, sing, unid, s2, dof = _uncertainty(keys, x, J, r, prob.lb, prob.ub)
    else:
        ci, std, corr = np.full((p, 2), np.nan), np.full(p, np.nan), np.full((p, p), np.nan)
        dof = max(prob.rows.count - p, 1)
        sing, unid, s2 = tuple(k for k, h in zip(keys, held, strict=True) if h), (), float(r @ r) / dof
    return Fit(keys=keys, start=x0, values=x, params=params, ci95=ci, std_error=std, correlations=corr,
               singular=sing, unidentifiable=unid, s2=s2, dof=dof, rows=prob.rows.count,
               evaluations=prob.evaluations, status=status)


# ------------------------------------------------------------------------------ calibration
@dataclass(frozen=True, eq=False)
class LogResult:
    """One log under the calibrated parameters (and, held out, under the refit without it)."""

    name: str
    source: str
    terrain: str
    duration_s: float
    r2: float
    rms_current_A: float
    measured_charge_C: float
    predicted_charge_C: float
    cv_predicted_charge_C: float | None
    time_s: np.ndarray
    measured_A: np.ndarray       # as log.measured: (n, 2) left and right, or (n, 1)
    predicted_A: np.ndarray      # the same layout
    #: the held-out prediction (the refit without this log), the same layout; None without
    #: cross-validation
    cv_predicted_A: np.ndarray | None = None

    @property
    def cv_relative_error(self) -> float | None:
        """measured / cross-validated prediction - 1 (None without cross-validation)."""
        c = self.cv_predicted_charge_C
        return None if c is None or c == 0 else self.measured_charge_C / c - 1.0

    def to_dict(self) -> dict:
        return {"name": self.name, "terrain": self.terrain, "r2": self.r2, "rms_current_A": self.rms_current_A,
                "measured_charge_C": self.measured_charge_C, "predicted_charge_C": self.predicted_charge_C,
                "cv_predicted_charge_C": self.cv_predicted_charge_C}


@dataclass(frozen=True, eq=False)
class Calibration:
    """What ``cvtplan calibrate`` computes: the fit, each log, the cross-validation, the intervals."""

    start_params: P.Parameters
    fit: Fit
    logs: tuple[LogResult, ...]
    intervals: dict[str, Interval | None]
    notes: tuple[str, ...]
    coverage: tuple[S.CoverageRow, ...] = ()
    jacobian_std_error: np.ndarray | None = None   # the fit's own s^2 (J'WJ)^-1 standard errors

    @property
    def params(self) -> P.Parameters:
        return self.fit.params

    def terrain_logs(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for g in self.logs:
            out[g.terrain] = out.get(g.terrain, 0) + 1
        return out

    def to_dict(self) -> dict:
        f = self.fit
        corr = {}
        for a in range(len(f.keys)):
            for b in range(a + 1, len(f.keys)):
                v = f.correlations[a, b]
                corr[f"{f.keys[a]}|{f.keys[b]}"] = None if not np.isfinite(v) else float(v)
        return {
            "parameters": self.params.to_dict(),
            "fit": {k: {"value": float(f.values[j]), "ci95": [float(f.ci95[j, 0]), float(f.ci95[j, 1])]}
                    for j, k in enumerate(f.keys)},
            "correlations": corr,
            "covariance": {"keys": list(f.keys), "matrix": covariance_matrix(f)},
            "unidentifiable": list(f.unidentifiable),
            "logs": [g.to_dict() for g in self.logs],
            "prediction_interval": {t: (None if iv is None else iv.to_dict()) for t, iv in self.intervals.items()},
            "prediction_model": {t: (None if iv is None else iv.model_dict()) for t, iv in self.intervals.items()},
            "interval_check": [row.to_dict() for row in self.coverage],
            "notes": list(self.notes),
            "method": {
                "weights": "each sample by its trapezoid cell (s): each log counts by its duration",
                "acceleration": f"central differences of the speed smoothed over {ACCEL_SMOOTH_S:g} s",
                "residual_sd_A": math.sqrt(f.s2), "rows": f.rows, "dof": f.dof, "evaluations": f.evaluations,
                "prediction_interval": INTERVAL_METHOD,
                "parameter_intervals": S.PARAMETER_METHOD,
                "interval_check": ("each log's interval built from the other logs' held-out ratios (the same "
                                   "model), and whether the log falls inside"),
                "relative_error": "measured / predicted - 1",
            },
        }


def _r2_rms(measured: np.ndarray, predicted: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    y, f = measured.ravel(order="F"), predicted.ravel(order="F")
    ww = np.tile(w, measured.shape[1])
    sse = float(np.sum(ww * (y - f) ** 2))
    mean = float(np.sum(ww * y) / np.sum(ww))
    sst = float(np.sum(ww * (y - mean) ** 2))
    return (1.0 - sse / sst if sst > 0 else float("nan")), math.sqrt(sse / float(np.sum(ww)))


def check_logs(params: P.Parameters, logs: Sequence[Log]) -> None:
    """Every terrain of every log is one the parameters define (InputError naming the log and
    terrain), and log names are distinct."""
    seen: dict[str, str] = {}
    for g in logs:
        if g.name in seen:
            raise InputError(f"{g.source}: the same log name {g.name!r} as {seen[g.name]}: give each log a "
                             "distinct file name")
        seen[g.name] = g.source
        for name in dict.fromkeys(g.terrains.tolist()):
            params.terrain(name, where=f"{g.source}: terrain", need_turning=False)


def calibrate(params: P.Parameters, logs: Sequence[Log], keys: Sequence[str],
              progress: Callable[[str], None] | None = None) -> Calibration:
    """Fit ``keys`` to every log, then leave each log out in turn (module docstring)."""
    say = progress or (lambda _msg: None)
    logs = tuple(logs)
    check_logs(params, logs)
    keys = tuple(keys)
    x0, notes = start_values(params, keys)
    start = with_keys(params, keys, x0)
    for g in logs:   # a terrain without a turning coefficient, not fitted, with robot.turning on
        for name in dict.fromkeys(g.terrains.tolist()):
            start.terrain(name, where=f"{g.source}: terrain")
    total = sum(g.duration_s for g in logs)
    say(f"cvtplan calibrate: fitting {len(keys)} keys to {len(logs)} logs ({total:.0f} s)")
    full = fit(start, keys, logs, x0)
    say(f"cvtplan calibrate: fitted in {full.evaluations} model evaluations ({full.status.rstrip('.')})")
    cv: list[float | None] = [None] * len(logs)
    cv_current: list[np.ndarray | None] = [None] * len(logs)
    refits: list[np.ndarray | None] = [None] * len(logs)
    if len(logs) >= 2:
        for i, g in enumerate(logs):
            say(f"cvtplan calibrate: cross-validation {i + 1}/{len(logs)}: {g.name} held out")
            rest = logs[:i] + logs[i + 1:]
            # warm start from the full fit, except the keys of this log's terrains: they start again
            # at their start values, so that the held-out log's own information is not carried in
            names = set(g.terrains.tolist())
            touched = np.array([key_terrain(k, "") in names for k in keys])
            initial = np.where(touched, x0, full.values)
            try:
                refit = fit(start, keys, rest, x0, uncertainty=False, initial=initial)
            except InputError:   # too few samples without this log
                notes.append(f"{g.name}: no cross-validated prediction (too few samples in the other logs)")
                continue
            cv_current[i] = predicted_current_A(refit.params, g)
            cv[i] = charge_C(g.time_s, cv_current[i].sum(axis=1))
            refits[i] = refit.values
    else:
        notes.append(f"cross-validation needs at least 2 logs ({len(logs)} given): no held-out prediction and no "
                     "prediction interval")
    results = []
    for g, c, cvc in zip(logs, cv, cv_current, strict=True):
        pred = predicted_current_A(full.params, g)
        r2, rms = _r2_rms(g.measured, pred, g.weight_s)
        results.append(LogResult(name=g.name, source=g.source, terrain=g.terrain, duration_s=g.duration_s, r2=r2,
                                 rms_current_A=rms, measured_charge_C=g.measured_charge_C,
                                 predicted_charge_C=charge_C(g.time_s, pred.sum(axis=1)), cv_predicted_charge_C=c,
                                 time_s=g.time_s, measured_A=g.measured, predicted_A=pred, cv_predicted_A=cvc))
    ratios = S.log_ratios([(r.terrain, r.measured_charge_C, r.cv_predicted_charge_C) for r in results])
    intervals = S.random_effects_intervals(ratios) if len(logs) >= 2 else dict.fromkeys(ratios)
    coverage = tuple(S.leave_one_out_coverage(ratios)) if len(logs) >= 2 else ()
    for terrain, iv in intervals.items():
        if iv is None and len(logs) >= 2:
            notes.append(f"prediction_interval.{terrain}: no interval: a run-to-run scale needs the held-out errors "
                         "of at least 2 logs of one terrain")
    naive = full.std_error
    if len(logs) >= 2:
        full = jackknifed(full, logs, refits, notes)
    if full.unidentifiable:
        notes.append("unidentifiable from these logs: " + ", ".join(full.unidentifiable))
    return Calibration(start_params=start, fit=full, logs=tuple(results), intervals=intervals, notes=tuple(notes),
                       coverage=coverage, jacobian_std_error=naive)


def informing_logs(logs: Sequence[Log], keys: Sequence[str], design_terrain: str) -> np.ndarray:
    """logs x keys: True where a log can inform a key (:func:`key_terrain`: a terrain key the
    logs that drive on its terrain, any other key every log)."""
    out = np.ones((len(logs), len(keys)), dtype=bool)
    for j, key in enumerate(keys):
        name = key_terrain(key, design_terrain)
        if name is not None:
            out[:, j] = [name in set(g.terrains.tolist()) for g in logs]
    return out


def jackknifed(full: Fit, logs: Sequence[Log], refits: Sequence[np.ndarray | None], notes: list[str]) -> Fit:
    """``full`` with its covariance, standard errors, intervals and correlations from the
    delete-one-log jackknife of the cross-validation refits (calibration_stats) plus the fit's
    own Jacobian covariance; keys the logs do not inform (singular) keep their accepted range,
    keys informed by fewer than 2 logs get it."""
    keys = full.keys
    informing = informing_logs(logs, keys, full.params.robot.design_terrain)
    cov, G = S.jackknife_covariance(full.values, refits, informing)
    # plus the Jacobian's within-log part: a floor where every refit stays at a bound of the key
    # (the jackknife then sees no spread), a few per cent of the variance elsewhere
    naive = full.correlations * np.outer(full.std_error, full.std_error)
    cov = cov + np.where(np.isfinite(naive), naive, 0.0)
    singular = [j for j, k in enumerate(keys) if k in full.singular]
    cov[singular, :] = np.nan
    cov[:, singular] = np.nan
    lb, ub = (np.array(b, dtype=float) for b in zip(*(key_bounds(k) for k in keys), strict=True))
    ci, se = S.jackknife_intervals(full.values, cov, np.where(np.isin(np.arange(len(keys)), singular), 0, G), lb, ub)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    np.fill_diagonal(corr, [1.0 if np.isfinite(cov[j, j]) and se[j] > 0 else np.nan for j in range(len(keys))])
    few = [k for j, k in enumerate(keys) if G[j] < 2 and k not in full.singular]
    if few:
        notes.append("informed by fewer than 2 logs (no run-to-run interval: the accepted range is given): "
                     + ", ".join(few))
    return dataclasses.replace(full, ci95=ci, std_error=se, correlations=corr)


def covariance_matrix(f: Fit) -> list[list[float | None]]:
    """calibration.json's ``covariance.matrix``: correlation x standard errors, null where a key has
    none or where its standard error reaches half its accepted range (no usable linearisation)."""
    p = len(f.keys)
    usable = []
    for j, k in enumerate(f.keys):
        lo, hi = key_bounds(k)
        se = f.std_error[j]
        usable.append(bool(np.isfinite(se)) and (not math.isfinite(hi - lo) or se < 0.5 * (hi - lo)))
    out = []
    for a in range(p):
        row = []
        for b in range(p):
            v = f.correlations[a, b] * f.std_error[a] * f.std_error[b]
            row.append(float(v) if usable[a] and usable[b] and np.isfinite(v) else None)
        out.append(row)
    return out


# ------------------------------------------------------------------------------ validation
@dataclass(frozen=True)
class Validated:
    name: str
    terrain: str
    measured_charge_C: float
    predicted_charge_C: float
    interval_C: tuple[float, float]

    @property
    def inside(self) -> bool:
        return self.interval_C[0] <= self.measured_charge_C <= self.interval_C[1]

    def to_dict(self) -> dict:
        return {"name": self.name, "terrain": self.terrain, "measured_charge_C": self.measured_charge_C,
                "predicted_charge_C": self.predicted_charge_C, "interval_C": list(self.interval_C),
                "inside": self.inside}


@dataclass(frozen=True)
class Validation:
    logs: tuple[Validated, ...]

    @property
    def all_inside(self) -> bool:
        return all(v.inside for v in self.logs)

    def to_dict(self) -> dict:
        return {"logs": [v.to_dict() for v in self.logs], "all_inside": self.all_inside}


def intervals_from_dict(doc: object, source: str) -> dict[str, Interval | None]:
    """The ``prediction_interval`` table of a calibration.json (InputError naming ``source``)."""
    from cvtplan.ocp.studies import calibration_doc

    if not isinstance(doc, dict):
        raise InputError(f"{source}: no prediction_interval table: {calibration_doc.WRITES}")
    return calibration_doc.intervals_from_doc(doc, source)


def validate(params: P.Parameters, intervals: dict[str, Interval | None], logs: Sequence[Log],
             source: str = "calibration.json") -> Validation:
    """Each log's charge predicted with ``params`` against its terrain's interval."""
    logs = tuple(logs)
    check_logs(params, logs)
    out = []
    for g in logs:
        if g.terrain not in intervals:
            known = ", ".join(intervals) or "none"
            raise InputError(f"{g.source}: terrain {g.terrain!r} was not calibrated ({source} has intervals for "
                             f"{known}): calibrate with logs of {g.terrain} first")
        iv = intervals[g.terrain]
        if iv is None:
            raise InputError(f"{g.source}: terrain {g.terrain!r} has no prediction interval in {source} (fewer than 2 "
                             f"logs of it were calibrated): calibrate with at least 2 logs of {g.terrain}")
        pred = predicted_charge_C(params, g)
        out.append(Validated(g.name, g.terrain, g.measured_charge_C, pred, iv.charge_interval_C(pred)))
    return Validation(tuple(out))


#: The calibration document beside a calibrated.toml.
CALIBRATION_JSON = "calibration.json"


def read_calibration_doc(params_path: Path, params: P.Parameters) -> dict:
    """The calibration.json beside a calibrated parameter file, checked whole and checked to be
    the calibration of exactly these parameters (:func:`cvtplan.ocp.studies.calibration_doc.load`)."""
    from cvtplan.ocp.studies import calibration_doc

    return calibration_doc.load(params_path, params).doc

"""A causal CVT ratio policy: the quasi-static optimum tabulated against what a controller measures.

A transmission controller on the robot knows the wheel (track) speed V and the traction
force the drive is asked for, F (from the speed controller's torque demand, or F = m a +
resistance estimated on board).  The policy is the battery-power-minimising ratio

    GR*(V, F) = argmin over GR in [ratio_min, ratio_max] of P_bat(V, F, GR)
                subject to motor voltage <= max_voltage_V and current <= max_current_A,

with the chain of :mod:`cvtplan.models.powertrain` (eqs. 1-13, the typo fixes; steady state: no
rotor inertia, no ratio rate), computed exactly by
:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio_for_force` at every grid point.  Eq. (5) makes the
optimum sit exactly on GR = 1 over a plateau; the table holds exactly 1.0 there.

Terrain-agnostic.  The optimum depends on the terrain, the grade and the acceleration only
through the force F = F_res(V; terrain) + m a + m g sin(theta) (eqs. 1-2 and the planner's
additions), so one table serves every terrain: a per-terrain table is this same table read
at that terrain's force.

Grid.  Bilinear interpolation in (V, F) on a tensor grid with any increasing nodes.  The
default grid (:func:`default_speeds`, :func:`default_forces`) is denser where the optimum
changes fast, at low speed and low force: speeds 0, the standstill speed, then nodes
spaced quadratically (s^2 on [0, 1]) up to the top speed; forces a few uniform nodes below
zero, then quadratic from 0 to the largest drivable force.  With the default 64 x 64 the
interpolation changes the mission energy by at most 0.002 % on the built-in missions
(:func:`cvtplan.ocp.controllers.policy_eval.interpolation_check`, docs/policy.md), well inside the 0.05 % aimed at.

Range.  Speeds from 0 to :func:`top_speed_any_force_m_s` (the back-EMF alone reaches
max_voltage_V at ratio_min beyond it: nothing is drivable faster); forces from
:func:`braking_force_floor_N` (below it every ratio draws no motor current at every table
speed, so the table's value there, 1.0, is exact for any lower force) to the largest force
drivable at the lowest moving speed.  Queries outside the grid are clamped to its edge.

Standstill.  Below ``robot.standstill_speed_m_s`` the motors are off and every ratio is
optimal; the table holds there the optimum of the lowest moving speed (the ratio to start
off in), which is still an optimum at those nodes.

Undrivable cells.  A grid point where no ratio keeps within the limits is marked
``drivable = False``; its table value is the ratio of least limit violation (what
:func:`cvtplan.ocp.verification.quasi_static.optimal_ratio_for_force` returns there), so the policy applies the
ratio nearest to drivable rather than failing.

Rate limit.  Applied causally by :meth:`Policy.slew`: a first-order lag toward the table
value, discretised with a backward-Euler step, then clamped to the ratio-rate limit,
    GR_{k+1} = GR_k + clamp((GR* - GR_k) dt / (tau + dt), -rate dt, +rate dt),
so |dGR/dt| never exceeds ``cvt.max_ratio_rate_per_s`` and the target is never overshot
(tau = 0, the default, is a pure rate limiter).

Limits.  The controller clamps the table's value into the ratios that keep the voltage and
current limits at its measurement, and without a rate limit also the ratio it holds between
its steps, at every instant (:func:`cvtplan.ocp.controllers.policy_eval.feasible_ratio`, docs/policy.md).

Every export (policy.csv, policy.json, policy.h) carries the SHA-256 of the parameter set
(:func:`parameter_hash`); :meth:`Policy.load` refuses a file made from another set.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.models import transmission as TR
from cvtplan.models.design import Configuration, resolve
from cvtplan.ocp.controllers.policy_limits import (  # noqa: F401  (the grid limits, re-exported)
    DEFAULT_FORCE_POINTS,
    DEFAULT_SPEED_POINTS,
    MAX_POINTS,
    MAX_POINTS_PER_AXIS,
    MIN_POINTS_PER_AXIS,
)
from cvtplan.ocp.verification import quasi_static as QS
from cvtplan.parameters.params import Parameters

FORMAT_NAME = "cvtplan-policy"
FORMAT_VERSION = 1
FILES = ("policy.csv", "policy.json", "policy.h")


# ---- parameter hash -----------------------------------------------------------------------

def _canonical(obj):
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, float) and math.isinf(obj):
        return "inf" if obj > 0 else "-inf"
    return obj


def parameter_hash(params: Parameters) -> str:
    """SHA-256 (hex) of the parameter set in the TOML schema, as sorted compact JSON.

    Two parameter sets that read back to equal objects have the same hash; any change of
    any key (even one the policy does not depend on) changes it.
    """
    text = json.dumps(_canonical(params.to_dict()), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def content_hash(document: dict) -> str:
    """SHA-256 (hex) of a policy.json document as JSON reads it back, without its own
    ``content_sha256`` key, as sorted compact JSON: any edit of any key (the table, the
    ratio limits, the rate limit, the embedded parameters) changes it."""
    body = {k: v for k, v in document.items() if k != "content_sha256"}
    text = json.dumps(_canonical(body), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---- the default grid ---------------------------------------------------------------------

def cvt_configuration(params: Parameters) -> Configuration:
    """The resolved CVT robot of ``params``; regenerative braking is refused (not modelled)."""
    if params.robot.regenerative_braking:
        raise InputError("robot.regenerative_braking = true: the policy, like the planner, does not model "
                         "charging the battery; set it to false")
    return resolve(params)["cvt"]


def top_speed_any_force_m_s(cfg: Configuration) -> float:
    """The speed at which the back-EMF alone, at ratio_min, reaches max_voltage_V (eqs. 8, 11).

    Without regeneration the current is never negative, so the voltage K omega + R_a I is at
    least K omega: no force is drivable faster than this.
    """
    omega = cfg.motor.max_voltage_V / cfg.motor.motor_constant_Nm_per_A
    return float(omega * cfg.robot.wheel_radius_m / (cfg.cvt.ratio_min * cfg.fixed_gear_ratio))


def braking_force_floor_N(cfg: Configuration, top_speed_m_s: float) -> float:
    """The force below which no ratio draws motor current at any speed up to ``top_speed_m_s``.

    Braking (F < 0), the motor sees F r_w eta / (n GR GR_F) (models.powertrain) and the
    current I = T / K + I_0 omega / omega_0 (eqs. 9-10); it is <= 0, and clipped to 0,
    when F <= -(I_0 omega / omega_0) K n GR GR_F / (r_w eta).  The most negative of these
    over the ratio range at the top speed (omega grows with speed), made 1e-9 more negative
    so that the current there is zero also after rounding (not 1e-15 A).
    """
    m, r = cfg.motor, cfg.robot
    gr = np.exp(np.linspace(np.log(cfg.cvt.ratio_min), np.log(cfg.cvt.ratio_max), 401))
    omega = top_speed_m_s * gr * cfg.fixed_gear_ratio / r.wheel_radius_m
    eta = TR.efficiency(cfg.fixed_gear_ratio) * TR.efficiency(gr)
    f = -(m.no_load_current_A * omega / m.no_load_speed_rad_s) * m.motor_constant_Nm_per_A \
        * r.motor_count * gr * cfg.fixed_gear_ratio / (r.wheel_radius_m * eta)
    return float(np.min(f)) * (1.0 + 1e-9)


def max_drivable_force_N(cfg: Configuration) -> float:
    """The largest traction force drivable at the lowest moving speed (the standstill speed),
    where the back-EMF is least: a bisection on the quasi-static feasibility to 1e-9."""
    v = np.array([cfg.robot.standstill_speed_m_s])

    def ok(f):
        return bool(QS.optimal_ratio_for_force(cfg, v, np.array([f]), 0.0)[1][0])

    lo, hi = 0.0, max(cfg.mass_kg * 9.80665, 1.0)
    while ok(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e12:
            return float(lo)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        if hi - lo <= 1e-9 * hi:
            break
    return float(lo)


def _quadratic(lo: float, hi: float, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    x = lo + (hi - lo) * s * s
    x[-1] = hi
    return x


def default_speeds(cfg: Configuration, n: int = DEFAULT_SPEED_POINTS) -> np.ndarray:
    """0, the standstill speed, then ``n - 2`` more nodes spaced quadratically up to the top speed."""
    _check_count(n, "--speeds")
    v0 = cfg.robot.standstill_speed_m_s
    return np.concatenate([[0.0], _quadratic(v0, top_speed_any_force_m_s(cfg), n - 1)]) if v0 > 0 \
        else _quadratic(0.0, top_speed_any_force_m_s(cfg), n)


def default_forces(cfg: Configuration, n: int = DEFAULT_FORCE_POINTS) -> np.ndarray:
    """``max(2, n // 16)`` uniform nodes from the braking floor up to (not including) 0, then
    quadratic from 0 to the largest drivable force."""
    _check_count(n, "--forces")
    k = max(2, n // 16)
    fmin = braking_force_floor_N(cfg, top_speed_any_force_m_s(cfg))
    neg = np.linspace(fmin, 0.0, k + 1)[:-1]
    return np.concatenate([neg, _quadratic(0.0, max_drivable_force_N(cfg), n - k)])


def _check_count(n, option: str) -> None:
    if not (isinstance(n, (int, np.integer)) and MIN_POINTS_PER_AXIS <= n <= MAX_POINTS_PER_AXIS):
        raise InputError(f"{option} {n!r}: a grid axis needs from {MIN_POINTS_PER_AXIS} (coarser misses the "
                         f"optimum's shape) to {MAX_POINTS_PER_AXIS} nodes")


def check_axis(values, option: str, unit: str, nonnegative: bool = False) -> np.ndarray:
    """A grid axis as given: finite, strictly increasing, within the node-count bounds."""
    x = np.asarray(values, dtype=float).ravel()
    if x.size < MIN_POINTS_PER_AXIS or x.size > MAX_POINTS_PER_AXIS:
        raise InputError(f"{option}: {x.size} values; a grid axis needs from {MIN_POINTS_PER_AXIS} (coarser "
                         f"misses the optimum's shape) to {MAX_POINTS_PER_AXIS} nodes")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise InputError(f"{option}: value {bad[0] + 1} ({x[bad[0]]!r}) must be a finite number in {unit}")
    if nonnegative and x[0] < 0:
        raise InputError(f"{option}: value 1 ({x[0]!r} {unit}) must be >= 0 (speeds are magnitudes)")
    step = np.flatnonzero(np.diff(x) <= 0)
    if step.size:
        i = int(step[0]) + 1
        raise InputError(f"{option}: value {i + 1} ({x[i]!r}) must be greater than value {i} ({x[i - 1]!r}): "
                         "nodes strictly increasing")
    return x


def parse_axis(text: str | None, option: str, unit: str, default, nonnegative: bool = False) -> np.ndarray:
    """``--speeds``/``--forces``: None (the default grid), a node count ``N`` (the default
    spacing with N nodes), or the nodes themselves ``x1,x2,...`` (strictly increasing)."""
    if text is None:
        return default(None)
    s = text.strip()
    if s and "," not in s:
        try:
            n = int(s)
        except ValueError:
            n = None
        if n is not None:
            _check_count(n, option)
            return default(n)
    try:
        values = [float(p) for p in s.split(",")]
    except ValueError:
        raise InputError(f"{option} {text!r}: give a node count N ({MIN_POINTS_PER_AXIS} to "
                         f"{MAX_POINTS_PER_AXIS}) or the nodes as numbers in {unit}, comma-separated") from None
    return check_axis(values, option, unit, nonnegative)


# ---- the policy ---------------------------------------------------------------------------

def _clamp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Clamp to [lo, hi], NaN to ``lo`` (as the C header's comparisons do)."""
    x = np.where(x >= lo, x, lo)
    return np.where(x <= hi, x, hi)


def _cell(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Index i with nodes[i] <= x < nodes[i+1], clamped to [0, n-2] (x already clamped)."""
    return np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)


@dataclass(frozen=True)
class Policy:
    """The tabulated optimal ratio GR*(speed, force) and its causal application (module docstring).

    ``ratio[i, j]`` and ``drivable[i, j]`` belong to ``speeds_m_s[i]`` and ``forces_N[j]``.
    """

    speeds_m_s: np.ndarray
    forces_N: np.ndarray
    ratio: np.ndarray
    drivable: np.ndarray
    ratio_min: float
    ratio_max: float
    max_ratio_rate_per_s: float
    parameters_sha256: str
    parameters: dict

    # -- construction --
    @classmethod
    def build(cls, params: Parameters, speeds_m_s=None, forces_N=None) -> Policy:
        """The table on the given nodes (default: :func:`default_speeds`, :func:`default_forces`).

        Each value is :func:`cvtplan.ocp.verification.quasi_static.optimal_ratio_for_force` at its node with no
        rotor inertia (accel 0): the steady optimum.  At standstill (speed nodes below
        ``robot.standstill_speed_m_s``) the motors are off and every ratio draws the same
        (the accessory load), so those nodes hold the optimum of the lowest moving speed:
        a robot starting off is already in its starting ratio.
        """
        cfg = cvt_configuration(params)
        v = default_speeds(cfg) if speeds_m_s is None else check_axis(speeds_m_s, "speeds", "m/s", True)
        f = default_forces(cfg) if forces_N is None else check_axis(forces_N, "forces", "N")
        if v.size * f.size > MAX_POINTS:
            raise InputError(f"the grid has {v.size} x {f.size} = {v.size * f.size:,} points; at most "
                             f"{MAX_POINTS:,} (256 kB of float ratios): use fewer nodes")
        vv, ff = np.meshgrid(v, f, indexing="ij")
        r, ok = QS.optimal_ratio_for_force(cfg, vv.ravel(), ff.ravel(), 0.0)
        r = r.reshape(vv.shape)
        moving = np.flatnonzero(v >= cfg.robot.standstill_speed_m_s)
        if moving.size:  # at standstill every ratio is optimal: hold the one to start off in
            r[: moving[0]] = r[moving[0]]
        return cls(v, f, r, ok.reshape(vv.shape), float(cfg.cvt.ratio_min),
                   float(cfg.cvt.ratio_max), float(cfg.cvt.max_ratio_rate_per_s), parameter_hash(params),
                   params.to_dict())

    @property
    def shape(self) -> tuple[int, int]:
        return self.ratio.shape

    # -- evaluation --
    def ratio_at(self, speed_m_s, force_N) -> np.ndarray:
        """Bilinear interpolation of the table at (speed, force), each clamped to the grid."""
        v, f = np.broadcast_arrays(np.asarray(speed_m_s, float), np.asarray(force_N, float))
        S, F, R = self.speeds_m_s, self.forces_N, self.ratio
        v = _clamp(v, S[0], S[-1])
        f = _clamp(f, F[0], F[-1])
        i, j = _cell(S, v), _cell(F, f)
        tv = (v - S[i]) / (S[i + 1] - S[i])
        tf = (f - F[j]) / (F[j + 1] - F[j])
        lo = (1.0 - tf) * R[i, j] + tf * R[i, j + 1]
        hi = (1.0 - tf) * R[i + 1, j] + tf * R[i + 1, j + 1]
        return (1.0 - tv) * lo + tv * hi

    def drivable_at(self, speed_m_s, force_N) -> np.ndarray:
        """True where all four nodes of the query's cell are drivable (queries clamped to the grid)."""
        v, f = np.broadcast_arrays(np.asarray(speed_m_s, float), np.asarray(force_N, float))
        S, F, D = self.speeds_m_s, self.forces_N, self.drivable
        i, j = _cell(S, _clamp(v, S[0], S[-1])), _cell(F, _clamp(f, F[0], F[-1]))
        return D[i, j] & D[i, j + 1] & D[i + 1, j] & D[i + 1, j + 1]

    def slew(self, ratio, target, dt_s, time_constant_s: float = 0.0):
        """One controller step from ``ratio`` toward ``target`` over ``dt_s`` (module docstring).

        |change| <= max_ratio_rate_per_s dt_s; never past the target; dt_s <= 0 holds the ratio.
        """
        r = np.asarray(ratio, float)
        dt = np.asarray(dt_s, float)
        step = (np.asarray(target, float) - r)
        dt_pos = np.where(dt > 0, dt, 0.0)
        if time_constant_s > 0:
            step = step * (dt_pos / (time_constant_s + dt_pos))
        step = np.where(dt > 0, step, 0.0)
        if math.isfinite(self.max_ratio_rate_per_s):
            limit = self.max_ratio_rate_per_s * dt_pos
            step = np.where(step > limit, limit, np.where(step < -limit, -limit, step))
        out = r + step
        return np.where(out < self.ratio_min, self.ratio_min, np.where(out > self.ratio_max, self.ratio_max, out))

    # -- files --
    def check_parameters(self, params: Parameters, source: str = "the policy") -> None:
        """InputError unless this table was made from ``params`` (by their hash)."""
        h = parameter_hash(params)
        if h != self.parameters_sha256:
            changed = _changed_keys(self.parameters, params.to_dict())
            raise InputError(f"{source}: made from a different parameter set (parameters_sha256 "
                             f"{self.parameters_sha256[:12]}..., these parameters {h[:12]}...; differing keys: "
                             f"{', '.join(changed[:6]) or 'none found'}{' ...' if len(changed) > 6 else ''}); "
                             "rebuild it with `cvtplan policy --params F` or give the parameters it was made from")

    def to_dict(self) -> dict:
        """policy.json's document, with ``content_sha256`` (:func:`content_hash`) over all of it."""
        from cvtplan.ocp.outputs.output import to_json_text
        doc = self._document()
        doc["content_sha256"] = content_hash(json.loads(to_json_text(doc)))
        return doc

    def _document(self) -> dict:
        return {
            "format": FORMAT_NAME, "version": FORMAT_VERSION,
            "parameters_sha256": self.parameters_sha256,
            "interpolation": "bilinear in (speed_m_s, force_N); queries clamped to the grid",
            "ratio_min": self.ratio_min, "ratio_max": self.ratio_max,
            "max_ratio_rate_per_s": self.max_ratio_rate_per_s,
            "speeds_m_s": self.speeds_m_s.tolist(), "forces_N": self.forces_N.tolist(),
            "cvt_ratio": self.ratio.tolist(), "drivable": self.drivable.tolist(),
            "undrivable_points": int(np.sum(~self.drivable)),
            "parameters": self.parameters,
        }

    def to_json(self) -> str:
        from cvtplan.ocp.outputs.output import to_json_text
        return to_json_text(self.to_dict())

    def to_csv(self) -> str:
        """One row per grid point: speed_m_s, force_N, cvt_ratio, drivable (1/0), after a
        ``# cvtplan-policy parameters_sha256=...`` comment line."""
        buf = io.StringIO()
        buf.write(f"# {FORMAT_NAME} version {FORMAT_VERSION} parameters_sha256={self.parameters_sha256}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["speed_m_s", "force_N", "cvt_ratio", "drivable"])
        for i, v in enumerate(self.speeds_m_s):
            for j, f in enumerate(self.forces_N):
                w.writerow([repr(float(v)), repr(float(f)), repr(float(self.ratio[i, j])), int(self.drivable[i, j])])
        return buf.getvalue()

    def to_c_header(self) -> str:
        from cvtplan.ocp.controllers.policy_c import c_header
        return c_header(self)

    def write(self, out_dir) -> list[Path]:
        """policy.csv, policy.json and policy.h into ``out_dir``, all or none
        (:class:`cvtplan.runtime.files.OutputSet`: staged beside the target, renamed into place
        once all are written; a new folder appears only then)."""
        from cvtplan.runtime.files import OutputSet

        outputs = OutputSet()
        d = outputs.folder(out_dir, "--out", FILES)
        paths = [d / name for name in FILES]
        with outputs.writing() as w:
            for path, make in zip(paths, (self.to_csv, self.to_json, self.to_c_header), strict=True):
                w.text(path, make())
        return paths

    @classmethod
    def from_dict(cls, data, source: str = "policy.json") -> Policy:
        """A table from :meth:`to_dict` (policy.json); malformed content is an InputError naming the key."""
        if not isinstance(data, dict) or data.get("format") != FORMAT_NAME:
            raise InputError(f"{source}: not a cvtplan policy file (no \"format\": \"{FORMAT_NAME}\")")
        if data.get("version") != FORMAT_VERSION:
            raise InputError(f"{source}: version {data.get('version')!r}: this cvtplan reads version {FORMAT_VERSION}")

        def need(key):
            if key not in data:
                raise InputError(f"{source}: key {key!r} missing")
            return data[key]

        def num(key):
            v = need(key)
            if isinstance(v, str) and v.strip().lower() in ("inf", "+inf", "infinity"):
                return math.inf
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"{source}: {key} = {v!r}: must be a number")
            return float(v)

        try:
            v = check_axis(need("speeds_m_s"), f"{source}: speeds_m_s", "m/s", True)
            f = check_axis(need("forces_N"), f"{source}: forces_N", "N")
            r = np.asarray(need("cvt_ratio"), dtype=float)
            ok = np.asarray(need("drivable"), dtype=bool)
        except (TypeError, ValueError) as e:
            if isinstance(e, InputError):
                raise
            raise InputError(f"{source}: the table is malformed ({e})") from None
        if r.shape != (v.size, f.size) or ok.shape != r.shape or not np.all(np.isfinite(r)):
            raise InputError(f"{source}: cvt_ratio and drivable must be finite {v.size} x {f.size} arrays "
                             "(speeds by forces)")
        sha = need("parameters_sha256")
        params = need("parameters")
        if not isinstance(sha, str) or not isinstance(params, dict):
            raise InputError(f"{source}: parameters_sha256 must be a string and parameters a table")
        content = data.get("content_sha256")
        if not isinstance(content, str) or content != content_hash(data):
            what = "has no content_sha256" if content is None else "does not match its content_sha256"
            raise InputError(f"{source}: {what}: the file was edited or damaged after `cvtplan policy` wrote it "
                             "(or an older cvtplan wrote it); write it again with `cvtplan policy`")
        lo, hi, rate = num("ratio_min"), num("ratio_max"), num("max_ratio_rate_per_s")
        cvt = params.get("cvt", {}) if isinstance(params.get("cvt"), dict) else {}
        for key, value in (("ratio_min", lo), ("ratio_max", hi), ("max_ratio_rate_per_s", rate)):
            given = cvt.get(key)
            given = math.inf if isinstance(given, str) and given.lower() == "inf" else given
            if given is not None and (not isinstance(given, (int, float)) or float(given) != value):
                raise InputError(f"{source}: {key} = {value!r} but the parameters it embeds have cvt.{key} = "
                                 f"{given!r}: write it again with `cvtplan policy`")
        if not (0 < lo <= hi):
            raise InputError(f"{source}: ratio_min = {lo!r}, ratio_max = {hi!r}: must be 0 < ratio_min <= ratio_max")
        bad = ok & ((r < lo * (1 - 1e-12)) | (r > hi * (1 + 1e-12)))
        if bad.any():
            i, j = (int(x) for x in np.argwhere(bad)[0])
            raise InputError(f"{source}: cvt_ratio[{i}][{j}] = {float(r[i, j])!r} (speed {float(v[i])!r} m/s, "
                             f"force {float(f[j])!r} N) "
                             f"is outside the robot's ratio range [{lo!r}, {hi!r}] ({int(bad.sum())} drivable "
                             "points are): write it again with `cvtplan policy`")
        return cls(v, f, r, ok, lo, hi, rate, sha, params)

    @classmethod
    def load(cls, path, params: Parameters | None = None) -> Policy:
        """Read policy.json; with ``params``, an InputError unless it was made from them."""
        from cvtplan.runtime.files import decode_utf8, read_bytes

        p = Path(path)
        from cvtplan.runtime.files import MAX_POLICY_BYTES
        text = decode_utf8(read_bytes(p, "policy file", MAX_POLICY_BYTES), str(p))
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"{p}:{e.lineno}:{e.colno}: not valid JSON ({e.msg}); give the policy.json "
                             "that `cvtplan policy` writes") from None
        except RecursionError:
            raise InputError(f"{p}: nested too deeply to be a policy.json; give the policy.json that "
                             "`cvtplan policy` writes") from None
        except ValueError as e:   # e.g. an integer of more digits than Python converts
            raise InputError(f"{p}: not a readable policy.json ({str(e).split(';')[0]}); give the policy.json "
                             "that `cvtplan policy` writes") from None
        pol = cls.from_dict(data, str(p))
        if params is not None:
            pol.check_parameters(params, str(p))
        return pol


def _changed_keys(a: dict, b: dict) -> list[str]:
    out = []
    for sec in sorted(set(a) | set(b)):
        x, y = a.get(sec), b.get(sec)
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                if _canonical(x.get(k)) != _canonical(y.get(k)):
                    out.append(f"{sec}.{k}")
        elif _canonical(x) != _canonical(y):
            out.append(sec)
    return out

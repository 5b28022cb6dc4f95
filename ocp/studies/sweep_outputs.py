"""A sweep's outputs (:mod:`cvtplan.ocp.studies.sweep`): the results.jsonl journal (whole lines, appended),
the :class:`SweepResult`, and summary.csv, sweep.json and saving.png written as one set,
all or none."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs.output import to_json_text
from cvtplan.ocp.studies.sweep_config import Sweep, case_value, show_value
from cvtplan.ocp.studies.sweep_guard import StopSignals, os_reason, utc_now
from cvtplan.runtime import interrupts
from cvtplan.runtime.files import check_not_input, remove_stale_staging, staging_prefix

if TYPE_CHECKING:
    from matplotlib.figure import Figure


RESULTS, SUMMARY, SWEEP_JSON, FIGURE = "results.jsonl", "summary.csv", "sweep.json", "saving.png"


#: The files written together at the end of a run (all or none).
OUTPUT_SET = (SUMMARY, FIGURE, SWEEP_JSON)


#: Statuses that --resume keeps; an "error" (internal failure) is run again.
FINAL_STATUSES = ("ok", "failed")


def read_results(path: Path) -> tuple[dict, int]:
    """``({id: last record}, lines skipped)`` of a results.jsonl (unreadable lines skipped)."""
    records, bad = {}, 0
    if not path.exists():
        return records, bad
    for line in path.read_bytes().split(b"\n"):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            bad += 1
            continue
        if isinstance(rec, dict) and isinstance(rec.get("id"), str) and "status" in rec:
            records[rec["id"]] = rec
        else:
            bad += 1
    return records, bad


def cut_partial_line(path: Path) -> bool:
    """Truncate a last line without its newline (a write cut short); True if one was cut."""
    try:
        if not path.exists():
            return False
        data = path.read_bytes()
        if not data or data.endswith(b"\n"):
            return False
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise InputError(f"{path}: cannot cut its unfinished last line ({os_reason(e)})") from None
    return True


class LineWriter:
    """Appends complete lines to results.jsonl: one write of the whole line, then fsync.  A write
    that fails (a full disk, a read-only file system) is an InputError naming the file; what it
    wrote of the line is cut off again, so the journal stays whole lines."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as e:
            raise InputError(f"{path}: cannot write ({os_reason(e)})") from None
        self.written = 0

    def write(self, record: dict) -> None:
        data = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        start = None
        try:
            start = os.lseek(self.fd, 0, os.SEEK_END)
            view = memoryview(data)
            while view:
                view = view[os.write(self.fd, view):]
            os.fsync(self.fd)
        except OSError as e:
            with contextlib.suppress(OSError):
                if start is not None:
                    os.ftruncate(self.fd, start)
            raise InputError(f"{self.path}: cannot write ({os_reason(e)}); the {self.written} cases "
                             "finished before are kept in it: free space or choose another --out, then "
                             "run again with --resume") from None
        self.written += 1

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


@dataclass(frozen=True)
class SweepResult:
    """What a sweep produced: one record per case of the config (None if it never finished)."""

    sweep: Sweep
    out_dir: Path
    records: tuple                # in case order, each a results.jsonl record or None
    ran: int                      # cases run by this call
    resumed: int                  # cases taken from an earlier results.jsonl
    wall_s: float
    complete: bool

    def record(self, cid: str) -> dict | None:
        return dict(zip((c.id for c in self.sweep.cases), self.records, strict=True)).get(cid)

    @property
    def counts(self) -> dict:
        st = [r["status"] if r else "pending" for r in self.records]
        return {"total": len(st), "ok": st.count("ok"), "failed": st.count("failed"),
                "error": st.count("error"), "pending": st.count("pending"),
                "ran": self.ran, "resumed": self.resumed}

    @property
    def failed(self) -> list:
        return [r for r in self.records if r and r["status"] != "ok"]

    def to_json(self) -> str:
        """The sweep.json document the sweep wrote into its output folder (docs/sweep.md)."""
        return (self.out_dir / SWEEP_JSON).read_text(encoding="utf-8")

    def rows(self) -> list[dict]:
        """The summary.csv rows."""
        out = []
        for case, rec in zip(self.sweep.cases, self.records, strict=True):
            row = {"case_id": case.id, "mission": case.mission}
            for k in self.sweep.varied:
                row[k] = case_value(case, k)
            pl = (rec or {}).get("plan") or {}
            sv = (rec or {}).get("solver") or {}
            row.update({
                "status": rec["status"] if rec else "pending",
                "cvt_battery_energy_J": pl.get("cvt", {}).get("battery_energy_J"),
                "direct_battery_energy_J": pl.get("direct", {}).get("battery_energy_J"),
                "saving_percent": pl.get("saving_percent"),
                "direct_feasible": pl.get("direct", {}).get("feasible"),
                "cvt_mass_kg": pl.get("cvt", {}).get("mass_kg"),
                "direct_mass_kg": pl.get("direct", {}).get("mass_kg"),
                "solver_status": sv.get("status"),
                "iterations": sv.get("iterations"),
                "solve_s": sv.get("solve_s"),
                "run_s": (rec or {}).get("run_s"),
                "error": (rec or {}).get("error"),
            })
            rt = (rec or {}).get("route") or {}
            for r in ("cvt", "direct"):
                row[f"{r}_trip_time_s"] = (rt.get(r) or {}).get("trip_time_s")
            out.append(row)
        return out


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _has_routes(sweep: Sweep) -> bool:
    from cvtplan.missions.route import Route
    return any(isinstance(m, Route) for m in sweep.missions.values())


def summary_csv(result: SweepResult) -> str:
    rows = result.rows()
    cols = ["case_id", "mission", *result.sweep.varied, "status", "cvt_battery_energy_J",
            "direct_battery_energy_J", "saving_percent", "direct_feasible", "cvt_mass_kg", "direct_mass_kg",
            "solver_status", "iterations", "solve_s", "run_s", "error"]
    if _has_routes(result.sweep):   # the planned trip times (a speed mission's is its duration)
        cols[cols.index("saving_percent"):cols.index("saving_percent")] = ["cvt_trip_time_s", "direct_trip_time_s"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_cell(r[c]) for c in cols])
    return buf.getvalue()


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def saving_figure(result: SweepResult) -> Figure | None:
    """saving_percent against the first varied parameter, one line per mission and combination
    of the other varied parameters; None when there is nothing numeric to plot."""
    from matplotlib.figure import Figure

    sw = result.sweep
    if not sw.varied:
        return None
    xkey, others = sw.varied[0], sw.varied[1:]
    rows = result.rows()
    if not all(_numeric(r[xkey]) for r in rows):
        return None
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["mission"], tuple(r[k] for k in others)), []).append(r)
    if not any(r["saving_percent"] is not None for r in rows):
        return None
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.add_subplot()
    colors = {m: f"C{i % 10}" for i, m in enumerate(sw.missions)}
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D", "v", "P", "X"]
    other_combos = list(dict.fromkeys(k[1] for k in groups))
    for (mission, combo), rs in groups.items():
        rs = sorted(rs, key=lambda r: r[xkey])
        x = np.array([r[xkey] for r in rs], dtype=float)
        y = np.array([np.nan if r["saving_percent"] is None else r["saving_percent"] for r in rs], dtype=float)
        j = other_combos.index(combo)
        label = mission + ("" if not others else ", " + ", ".join(f"{k}={show_value(v)}" for k, v in zip(others, combo, strict=True)))
        n_missing = int(np.isnan(y).sum())
        if n_missing:
            label += f" ({n_missing} without a saving)"
        ax.plot(x, y, color=colors[mission], ls=styles[j % len(styles)], marker=markers[j % len(markers)],
                ms=5, lw=1.5, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.text(1.0, 0.0, "break-even ", color="0.4", fontsize=8, ha="right", va="bottom",
            transform=ax.get_yaxis_transform())
    ax.set_xlabel(xkey)
    ax.set_ylabel("battery energy saved by the CVT [%]")
    ax.set_title(f"Sweep {sw.name!r}: CVT against direct drive", fontsize=11)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best" if len(groups) <= 6 else "upper left",
              bbox_to_anchor=None if len(groups) <= 6 else (1.01, 1.0))
    return fig


def remove_outputs(out: Path) -> None:
    """Remove an earlier run's summary.csv, sweep.json and saving.png (results.jsonl stays), so
    that a run that fails leaves none rather than a set that disagrees with the journal."""
    for name in OUTPUT_SET:
        try:
            (out / name).unlink()
        except FileNotFoundError:
            pass
        except OSError as e:
            raise InputError(f"{out / name}: cannot remove the previous run's file ({os_reason(e)})") from None


def _write_set(out: Path, files: dict, stop: StopSignals | None) -> None:
    """Write ``{name: bytes or writer(path)}`` into OUT as a set: every file to a temporary
    file beside its target first, then all renamed into place with signals held (sweep.json,
    the last, marks a complete set).  A failure removes the temporary files: no file of the
    set is written."""
    tmps: dict = {}
    current = None
    try:
        for name, content in files.items():
            current = name
            remove_stale_staging(out, name)   # what a sweep killed while writing this file left
            fd, tmp = tempfile.mkstemp(prefix=staging_prefix(name), suffix=Path(name).suffix, dir=out)
            tmps[name] = tmp
            with os.fdopen(fd, "wb") as f:
                if isinstance(content, bytes):
                    f.write(content)
                else:
                    content(tmp)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, _umask_mode())
        for name in tmps:   # no file of the set may replace an input of the sweep
            check_not_input(out / name)
        with stop.deferred() if stop is not None else contextlib.nullcontext():
            for name in sorted(tmps, key=lambda n: n == SWEEP_JSON):
                current = name
                os.replace(tmps[name], out / name)
                del tmps[name]
            interrupts.outputs_complete()   # a signal from here on does not undo the sweep
    except OSError as e:
        for name in OUTPUT_SET:  # a rename that failed half-way: none of the set stays
            if name not in tmps:
                with contextlib.suppress(OSError):
                    (out / name).unlink()
        raise InputError(f"{out / current}: cannot write ({os_reason(e)}); results.jsonl is complete: "
                         "run again with --resume to write the summary") from None
    finally:
        for tmp in tmps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_outputs(result: SweepResult, started_at: str, workers: int, scheduler: object, resume_info: dict,
                   stop: StopSignals | None = None) -> None:
    sw, out = result.sweep, result.out_dir
    files: dict = {SUMMARY: summary_csv(result).encode()}
    fig = saving_figure(result)
    if fig is not None:
        files[FIGURE] = lambda tmp: fig.savefig(tmp, dpi=120, bbox_inches="tight")
    run_s = [r["run_s"] for r in result.records if r and r.get("run_s") is not None]
    data = {
        "name": sw.name,
        "config_file": sw.source,
        "config": sw.raw,
        "base_parameters": sw.base_params.to_dict(),
        "missions": [{"label": k, "name": m.name, "duration_s": getattr(m, "duration_s", None),
                      "distance_m": getattr(m, "distance_m", getattr(m, "length_m", None)),
                      "samples_sha256": sw.mission_digests[k]} for k, m in sw.missions.items()],
        "grid": sw.grid,
        "varied": list(sw.varied),
        "options": sw.options,
        "cases": [{"id": c.id, "mission": c.mission, "values": c.values, "origin": c.origin} for c in sw.cases],
        "counts": result.counts,
        "complete": result.complete,
        "resume": resume_info,
        "timing": {"started_at": started_at, "finished_at": utc_now(), "wall_s": result.wall_s,
                   "sum_case_run_s": float(sum(run_s)), "workers": workers, "scheduler": scheduler},
        "failed_cases": [{"id": r["id"], "mission": r["mission"], "values": r["values"], "status": r["status"],
                          "error_type": r["error_type"], "error": r["error"]} for r in result.failed],
        "outputs": {"results": RESULTS, "summary": SUMMARY, "figure": FIGURE if fig is not None else None},
    }
    files[SWEEP_JSON] = to_json_text(data).encode()
    _write_set(out, files, stop)

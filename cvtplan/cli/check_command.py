"""``cvtplan check CONFIG``: the command and its report table (docs/check.md).

The requirements, their loading and their evaluation are the library module
:mod:`cvtplan.ocp.studies.check`; this module prints the verdicts and writes the JSON.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from cvtplan.ocp.outputs import output as _io
from cvtplan.ocp.studies import check as C
from cvtplan.ocp.studies.commands import check_study
from cvtplan.runtime import interrupts


def _fmt(x, unit: str = "") -> str:
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    return f"{x:.5g}" + (f" {unit}" if unit else "")


def _limit_text(r: dict) -> str:
    u = r["unit"]
    if r.get("equals") is not None:
        return "= " + _fmt(r["equals"])
    if r["min"] is not None and r["max"] is not None:
        return f"{r['min']:g} to {r['max']:g}" + (f" {u}" if u else "")
    if r["min"] is not None:
        return ">= " + _fmt(r["min"], u)
    return "<= " + _fmt(r["max"], u)


def _margin_text(r: dict) -> str:
    if r["margin"] is None:
        return "-"
    text = f"{r['margin']:+.4g}" + (f" {r['unit']}" if r["unit"] else "")
    if r["relative_margin"] is not None:
        text += f" ({100 * r['relative_margin']:+.3g} %)"
    return text


def format_table(doc: dict) -> str:
    rows = [("#", "requirement", "value", "limit", "margin", "result")]
    for r in doc["requirements"]:
        rows.append((str(r["index"]), r["label"], _fmt(r["value"], r["unit"]), _limit_text(r),
                     _margin_text(r), "pass" if r["pass"] else "FAIL"))
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) if c in (1, 3) else cell.rjust(w) if c in (0, 2, 4) else cell
                       for c, (cell, w) in enumerate(zip(row, widths, strict=True))).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    reqs = doc["requirements"]
    failed = [r for r in reqs if not r["pass"]]
    for r in reqs:
        for text in (r["reason"], r["note"]):
            if text:
                lines.append(f"#{r['index']}: {text}")
    if len(reqs) == 1:
        lines.append("The requirement FAILS." if failed else "The requirement holds.")
    elif failed:
        lines.append(f"{len(failed)} of {len(reqs)} requirements FAIL: " + ", ".join(f"#{r['index']}" for r in failed))
    else:
        lines.append(f"All {len(reqs)} requirements hold.")
    return "\n".join(lines)


def check_command(args: argparse.Namespace) -> int:
    """``cvtplan check CONFIG [--json F] [--quiet]``: 0 all hold, 3 any fails."""
    outputs = _io.OutputSet()                           # checked before any work
    json_path = outputs.file(args.json, "--json")
    config = C.load_config(args.config)

    def progress(msg):
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    if not args.quiet:
        config = dataclasses.replace(config, planner=dataclasses.replace(config.planner, progress=interrupts.say))
    doc = check_study(config, progress)   # cvtplan.check
    with outputs.writing() as w:                        # in place before the report, or not at all
        if json_path is not None:
            _io.write_json(w, json_path, doc)
    print(f"Design check {config.path}: {C.plural(len(config.requirements), 'requirement')}")
    print(format_table(doc))
    return 0 if doc["all_pass"] else 3

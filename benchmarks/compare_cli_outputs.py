"""Every command's JSON output from two cvtplan installations, compared (timing masked).

For a refactoring that must not change behaviour: run it with the command before the change
(``--base``, e.g. a copy of main) and after it (``--new``); it writes the same short inputs
into a temporary folder, runs each command with both, and prints, per output, ``same`` or the
first differences (values, key order, list lengths).  Build and solve times, wall clocks and
dates are masked.  Exit 1 when any output differs or a command's exit code does.

    python benchmarks/compare_cli_outputs.py --base "python -m cvtplan" --new "cvtplan"

(the base command as a shell word list; ``PYTHONPATH=DIR`` in front points it at another tree).
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

INPUTS = {
    "m.csv": "time_s,speed_m_s\n0,0\n5,0.8\n40,0.8\n45,0\n50,0\n55,1.2\n80,1.2\n85,0\n",
    "short.csv": "time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n",
    "route.toml": ('name = "yard-loop"\ntime_budget_s = 90\n[[leg]]\nlength_m = 30.0\nterrain = "asphalt"\n'
                   'max_speed_m_s = 1.5\n[[stop]]\nafter_leg = 0\ndwell_s = 5.0\n[[leg]]\nlength_m = 30.0\n'
                   'terrain = "grass"\ngrade_percent = 2.0\nmax_speed_m_s = 1.0\n'),
    "check.toml": ('[parameters]\nmotor = { max_current_A = 40.0 }\n[[requirement]]\nquantity = "top_speed_m_s"\n'
                   'robot = "cvt"\nterrain = "asphalt"\nmin = 3.0\n[[requirement]]\nquantity = "saving_percent"\n'
                   'mission = "short.csv"\nmin = 5.0\n'),
    "sweep.toml": 'name = "tiny"\nmissions = ["short.csv"]\n[grid]\n"cvt.mass_kg" = [2.0, 3.8]\n',
    "optimize.toml": ('[parameters]\nmotor = { max_current_A = 60.0 }\n[[mission]]\nmission = "short.csv"\n'
                      'weight = 1.0\n[objective]\nkind = "energy"\n'),
}

#: name -> argv after the command; {json} is the output file, {out} an output folder.
CASES = {
    "plan": ["plan", "m.csv", "--json", "{json}"],
    "plan_endurance": ["plan", "m.csv", "--endurance", "--json", "{json}"],
    "plan_policy": ["plan", "short.csv", "--policy", "--json", "{json}"],
    "plan_break_even": ["plan", "short.csv", "--break-even", "--json", "{json}"],
    "plan_route": ["plan", "route.toml", "--json", "{json}"],
    "plan_pareto": ["plan", "route.toml", "--pareto", "3", "--json", "{json}"],
    "check": ["check", "check.toml", "--json", "{json}"],
    "mpc": ["mpc", "short.csv", "--horizon-s", "2", "--step-s", "1", "--json", "{json}"],
    "route_mpc": ["mpc", "route.toml", "--horizon-m", "20", "--json", "{json}"],
    "preview": ["preview", "short.csv", "--horizons", "2", "--step-s", "1", "--json", "{json}"],
    "curves": ["curves", "--speeds", "0.5,1,2", "--json", "{json}"],
    "design": ["design", "--json", "{json}"],
    "sensitivity": ["sensitivity", "short.csv", "--json", "{json}"],
    "optimize": ["optimize", "optimize.toml", "--json", "{json}"],
    "sweep": ["sweep", "sweep.toml", "--out", "{out}"],
}

TIMING = {"build_s", "solve_s", "wall_s", "run_s", "started_at", "finished_at", "sum_case_run_s",
          "step_solve_s", "median_step_solve_s", "timing"}


def masked(x):
    if isinstance(x, dict):
        return {k: "<time>" if k in TIMING else masked(v) for k, v in x.items()}
    if isinstance(x, list):
        return [masked(v) for v in x]
    return x


def differences(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = [] if list(a) == list(b) else [f"{path or '/'}: keys {list(a)} != {list(b)}"]
        return out + [d for k in a if k in b for d in differences(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list):
        out = [] if len(a) == len(b) else [f"{path}: {len(a)} items != {len(b)}"]
        return out + [d for i, (x, y) in enumerate(zip(a, b, strict=False)) for d in differences(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def run(command: list[str], case: str, folder: Path, label: str) -> tuple[int, dict | None]:
    js, out = folder / f"{label}-{case}.json", folder / f"{label}-{case}-out"
    argv = [a.format(json=js, out=out) for a in CASES[case]]
    env = dict(os.environ, MPLBACKEND="Agg")
    words = list(command)
    while words and "=" in words[0] and not words[0].startswith("-"):   # VAR=value in front
        k, v = words.pop(0).split("=", 1)
        env[k] = v
    r = subprocess.run([*words, *argv, "-q"], cwd=folder, env=env, capture_output=True, text=True)
    doc = out / "sweep.json" if case == "sweep" else js
    return r.returncode, json.loads(doc.read_text()) if doc.exists() else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the command before the change (shell words)")
    ap.add_argument("--new", required=True, help="the command after the change (shell words)")
    ap.add_argument("cases", nargs="*", default=list(CASES), help="which cases (default: all)")
    args = ap.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, text in INPUTS.items():
            (folder / name).write_text(text)
        for case in args.cases:
            rb, a = run(shlex.split(args.base), case, folder, "base")
            rn, b = run(shlex.split(args.new), case, folder, "new")
            diff = [f"exit {rb} != {rn}"] if rb != rn else []
            diff += ["no output"] if a is None or b is None else differences(masked(a), masked(b))
            bad += bool(diff)
            print(f"{case:16s} " + ("same" if not diff else f"DIFFERENT ({len(diff)}): " + "; ".join(diff[:5])),
                  flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

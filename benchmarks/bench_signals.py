"""How long a long command takes to exit after SIGINT/SIGTERM (docs/cli.md: within a second).

    python benchmarks/bench_signals.py [--repeats 3]

Runs the installed ``cvtplan`` at a few points of its long phases (plan of a 24-h mission:
the NLP build and the interior-point iterations; sweep between cases; mpc inside its steps;
calibrate is left out, it needs the BorealTC logs), sends the signal with the test suite's
own helper (tests/signal_points.py) and prints the median latency from the signal to the exit
of each point against the 1-s target.  The tests check the exit code, the message and that
nothing is half-written, not the time (they run on parallel workers); run this on an idle
machine.
"""
from __future__ import annotations

import argparse
import signal
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from signal_points import ANSWER_S, CODE, interrupt_at  # noqa: E402
from test_hardening_signals import SWEEP, day_mission, short_mission  # noqa: E402

#: (label, files to make, argv, line to wait for, delay s, signal)
POINTS = [
    ("plan 24 h, NLP build", "day", ["plan", "day.csv", "--json", "p.json"], "building the collocation NLP",
     0.0, signal.SIGINT),
    ("plan 24 h, iteration 5", "day", ["plan", "day.csv", "--json", "p.json"], "iteration    5", 0.5,
     signal.SIGTERM),
    ("sweep, case 3/8", "sweep", ["sweep", "sweep.toml", "--out", "out"], "[3/8]", 0.1, signal.SIGINT),
    ("mpc, step 24", "short", ["mpc", "short.csv", "--horizon-s", "10", "--json", "m.json"], "step 24/", 0.2,
     signal.SIGINT),
]


def make(kind: str, folder: Path) -> None:
    if kind == "day":
        day_mission(folder / "day.csv", 4.0)
    else:
        short_mission(folder / "short.csv", 60.0)
        (folder / "sweep.toml").write_text(SWEEP)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"| point | signal | median s to exit | runs | within {ANSWER_S:g} s |")
    print("|---|---|---|---|---|")
    for label, kind, argv, after, delay, signum in POINTS:
        took = []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as d:
                make(kind, Path(d))
                r = interrupt_at(argv, Path(d), after, delay, signum)
                if r.rc != CODE[signum]:
                    raise SystemExit(f"{label}: exit {r.rc}, expected {CODE[signum]}: {r.after}")
                took.append(r.took_s)
        med = statistics.median(took)
        print(f"| {label} | {signal.Signals(signum).name} | {med:.3f} | {len(took)} | "
              f"{'yes' if med < ANSWER_S else 'NO'} |", flush=True)


if __name__ == "__main__":
    main()

"""Every command of the installed ``cvtplan`` console script, run as a new user runs it: from an
empty folder, on the project's example files (copied next to it), with the installed package.
Each case names the files the command must leave behind.  A command of the parser with no case
here fails the first test, so a new command cannot go unexercised."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import CHECKOUT

from cvtplan.cli.main import build_parser, leaf_parsers

#: The console script installed beside this interpreter (what `pip install .` put on PATH).
SCRIPT = Path(sys.executable).with_name("cvtplan")

# command path -> (arguments after it, expected exit code, files it must write, run it in the fast set)
LOG = "log.csv"
CASES: dict[str, tuple[list[str], int, list[str]]] = {
    "plan": (["eod-paper", "--out", "plan", "--json", "plan.json", "-q"], 0,
             ["plan/plan.json", "plan/schedule.csv", "plan/plan.png", "plan.json"]),
    "plan --break-even": (["examples/yard-creep.csv", "--break-even", "--json", "be.json", "-q"], 0, ["be.json"]),
    "mpc": (["examples/yard-transit.csv", "--horizon-s", "5", "--step-s", "2", "--json", "mpc.json", "-q"], 0,
            ["mpc.json"]),
    "preview": (["examples/yard-creep.csv", "--horizons", "2,5", "--step-s", "1", "--out", "preview", "-q"], 0,
                ["preview"]),
    "sensitivity": (["examples/yard-creep.csv", "--json", "sens.json", "-q"], 0, ["sens.json"]),
    "sweep": (["examples/sweep.toml", "--out", "sweep", "-q"], 0,
              ["sweep/results.jsonl", "sweep/summary.csv", "sweep/sweep.json", "sweep/saving.png"]),
    "check": (["examples/check.toml", "--json", "check.json", "-q"], 0, ["check.json"]),
    "optimize": (["examples/optimize.toml", "--out", "design", "-q"], 0,
                 ["design/design.json", "design/design.md", "design/design.png",
                  "design/optimized-direct.toml", "design/optimized-cvt.toml"]),
    "curves": (["--speeds", "0.1,0.5,1", "--json", "curves.json", "--plot", "curves.png", "-q"], 0,
               ["curves.json", "curves.png"]),
    "design": (["--params", "examples/robot.toml", "--json", "design.json", "-q"], 0, ["design.json"]),
    "params": (["--template", "--out", "template.toml"], 0, ["template.toml"]),
    "reproduce": (["--out", "repro", "-q"], 0, ["repro/reproduction.json", "repro/reproduction.md"]),
    "policy": (["--out", "policy", "-q"], 0, ["policy/policy.csv", "policy/policy.json", "policy/policy.h"]),
    "missions": ([], 0, []),
    "mission synth": (["--bins", "0,0.5,1", "--percents", "50,50", "--duration-s", "60", "--accel-limit", "0.5",
                       "--out", "synth.csv", "-q"], 0, ["synth.csv"]),
    "mission import": ([LOG, "--time-col", "time", "--speed-cols", "velL,velR", "--terrain", "asphalt",
                        "--out", "imported.csv", "-q"], 0, ["imported.csv"]),
    "mission topics": (["run.bag"], 0, []),
    "calibrate": (["cal-a.csv", "cal-b.csv", "cal-c.csv", "--fit", "terrain", "--out", "calibration", "-q"], 0,
                  [f"calibration/{name}" for name in ("calibrated.toml", "calibration.json", "calibration.md",
                                                      "current.png", "parity.png", "charge.png")]),
    "validate": (["cal-a.csv", "--params", "calib/calibrated.toml", "--json", "validate.json", "-q"], 0,
                 ["validate.json"]),
}
#: The user's own logs with measured current (``cal-*.csv``) and a calibration of them (``calib/``,
#: what ``cvtplan calibrate --out calib`` writes), for the calibrate and validate cases.
CAL_LOGS = ("cal-a", "cal-b", "cal-c")
#: Cases long enough to belong to the slow set (the whole set runs in CI).
SLOW = {"reproduce", "sweep", "optimize", "preview", "plan --break-even"}


def test_every_command_has_a_case():
    leaves = {" ".join(p.prog.split()[1:]) for p in leaf_parsers(build_parser())}
    assert len(leaves) >= 16, leaves
    assert leaves <= {c.split(" --")[0] for c in CASES}, sorted(leaves - set(CASES))


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> Path:
    """Three synthetic logs with current (asphalt, the paper preset) and their calibration, made once."""
    from test_calibrate import write_synthetic_logs  # the calibration tests' own log writer

    from cvtplan.parameters.params import paper_preset

    root = tmp_path_factory.mktemp("calibration")
    logs = write_synthetic_logs(root, [(n, "asphalt") for n in CAL_LOGS], paper_preset(), n=300, sides=False)
    r = subprocess.run([str(SCRIPT), "calibrate", *map(str, logs), "--fit", "terrain", "--out", str(root / "calib"),
                        "-q"], cwd=root, capture_output=True, text=True, timeout=900,
                       env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr
    return root


@pytest.fixture()
def workdir(tmp_path: Path, calibration: Path) -> Path:
    """An empty folder with the examples beside the user's own log, bag, logs with current and calibration."""
    work = tmp_path / "work"
    work.mkdir()
    for name in CAL_LOGS:
        shutil.copy(calibration / f"{name}.csv", work / f"{name}.csv")
    shutil.copytree(calibration / "calib", work / "calib")
    shutil.copytree(CHECKOUT / "examples", work / "examples",
                    ignore=shutil.ignore_patterns("*-out", "__pycache__"))
    (work / LOG).write_text("time,velL,velR\n" + "".join(
        f"{0.2 * i:.1f},{min(0.05 * i, 0.5):.3f},{min(0.05 * i, 0.5):.3f}\n" for i in range(60)))
    from test_missions_rosbag import EPOCH_NS, write_bag  # the suite's own bag writer (rosbags)
    stamps = [EPOCH_NS + i * 100_000_000 for i in range(30)]
    write_bag(work / "run", "ros1", {"/odom": ("nav_msgs/msg/Odometry", [(s, s, 0.3) for s in stamps])})
    return work


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in CASES])
def test_the_installed_command_runs_from_an_empty_folder(workdir, case):
    assert SCRIPT.exists(), f"no console script at {SCRIPT}: is cvtplan installed in this environment?"
    args, code, files = CASES[case]
    words = case.split()
    command = [w for w in words if not w.startswith("--")]
    flags = [w for w in words if w.startswith("--")]
    before = set(os.listdir(workdir))
    r = subprocess.run([str(SCRIPT), *command, *args, *flags], cwd=workdir, capture_output=True, text=True,
                       timeout=900, env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == code, f"exit {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    for f in files:
        assert (workdir / f).exists(), f"{case}: {f} was not written"
        if f.endswith(".json"):
            json.loads((workdir / f).read_text())
    made = set(os.listdir(workdir)) - before
    assert made <= {f.split("/")[0] for f in files}, f"{case} wrote unexpected files: {sorted(made)}"


@pytest.mark.slow
def test_the_python_interface_runs_the_studies_from_an_empty_folder(workdir):
    """`import cvtplan` in a fresh interpreter, in the user's folder: check, sensitivity and a
    parallel sweep (each failed with ModuleNotFoundError when ocp/studies was not shipped)."""
    (workdir / "sweep.toml").write_text('missions = ["examples/yard-creep.csv"]\n[grid]\n"cvt.mass_kg" = [2.0, 3.8]\n')
    code = "\n".join([
        "import cvtplan",
        "doc = cvtplan.check('examples/check.toml')",
        "print('CHECK', doc['all_pass'], len(doc['requirements']))",
        "res = cvtplan.plan(cvtplan.load_mission('examples/yard-creep.csv'), cvtplan.paper_preset())",
        "s = cvtplan.sensitivity(res, names=['robot.base_mass_kg'])",
        "print('SENS', s['robot.base_mass_kg'] > 0)",
        "sw = cvtplan.run_sweep('sweep.toml', 'sweep-out', workers=2)",
        "print('SWEEP', len(sw.rows()))",
    ])
    r = subprocess.run([sys.executable, "-c", code], cwd=workdir, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in r.stdout.splitlines() if line.split(" ", 1)[0] in
                 ("CHECK", "SENS", "SWEEP"))
    n_requirements = len(tomllib.loads((CHECKOUT / "examples" / "check.toml").read_text())["requirement"])
    assert lines == {"CHECK": f"True {n_requirements}", "SENS": "True", "SWEEP": "2"}, r.stdout

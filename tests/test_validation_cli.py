"""Rejected input, as a user sees it: one line on stderr, exit 2, no numpy RuntimeWarning or
CasADi warning text, no traceback.  The cases run in a fresh interpreter with Python's
default warning filters (as the console script does), not pytest's filterwarnings = error,
so that a warning would be printed rather than raised."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import OUTSIDE_CWD  # a working directory outside the checkout

from cvtplan.cli.main import main, one_line
from cvtplan.messages.errors import InputError

ROOT = Path(__file__).resolve().parents[1]

FILES = {
    "big.csv": "time_s,speed_m_s\n0,0\n1,1e308\n2,1e308\n",
    "t.csv": "time_s,speed_m_s\n-1e308,0\n1e308,1\n",
    "seg.toml": '[[segment]]\nduration_s = 1e300\nspeed_m_s = 1e308\nterrain = "asphalt"\n',
    "log.csv": "t,vl,vr\n0,0,0\n1,1e308,-1e308\n",
    "mass.toml": "[robot]\nbase_mass_kg = 1e300\n",
    "gear.toml": "[fixed_gear]\nratio = 1e9\n",
    "slow.toml": "[robot]\ndesign_speed_m_s = 1e-6\n",
    "volt.toml": "[motor]\nmax_voltage_V = 1e4\n",
    "wheel.toml": "[robot]\nwheel_radius_m = 1e-300\n",
    "afile": "x",
}

CASES = {
    "plan-csv-speed": ["plan", "big.csv", "--json", "o.json"],
    "plan-csv-time": ["plan", "t.csv", "--json", "o.json"],
    "plan-toml": ["plan", "seg.toml", "--json", "o.json"],
    "plan-mass": ["plan", "eod-paper", "--params", "mass.toml", "--json", "o.json"],
    "sensitivity-gear": ["sensitivity", "eod-paper", "--params", "gear.toml", "--json", "o.json"],
    "design-slow": ["design", "--params", "slow.toml", "--json", "o.json"],
    "design-volt": ["design", "--params", "volt.toml", "--json", "o.json"],
    "curves-wheel": ["curves", "--params", "wheel.toml", "--json", "o.json"],
    "curves-speed": ["curves", "--speeds", "0,1e308", "--json", "o.json"],
    "curves-plot": ["curves", "--json", "o.json", "--plot", "o.txt"],
    "reproduce-out": ["reproduce", "--out", "afile"],
    "synth-bins": ["mission", "synth", "--bins", "0,1e308", "--percents", "100", "--duration-s", "100",
                   "--accel-limit", "0.5", "--out", "o.toml"],
    "synth-dwell": ["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "100",
                    "--accel-limit", "0.5", "--mean-dwell-s", "5e-324", "--out", "o.toml"],
    "import-speed": ["mission", "import", "log.csv", "--time-col", "t", "--speed-cols", "vl,vr",
                     "--terrain", "asphalt", "--out", "o.csv"],
}

RUNNER = textwrap.dedent("""
    import contextlib, io, json, os, sys
    from cvtplan.cli.main import main
    root, files, cases = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
    results = {}
    for name, argv in cases.items():
        os.mkdir(os.path.join(root, name))  # each case in its own folder with the input files
        os.chdir(os.path.join(root, name))
        for file, text in files.items():
            with open(file, "w") as f:
                f.write(text)
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            rc = main(argv)
        results[name] = [rc, err.getvalue(), sorted(os.listdir("."))]
    print(json.dumps(results))
""")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rejected")
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(folder), json.dumps(FILES), json.dumps(CASES)],
                          capture_output=True, text=True, cwd=OUTSIDE_CWD, timeout=600,
                          env={"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", "nothing on stderr outside the commands: " + proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("case", sorted(CASES))
def test_rejected_input_is_one_clean_line(results, case):
    rc, err, listing = results[case]
    assert rc == 2, err
    error_lines = [line for line in err.splitlines() if ": error: " in line]
    assert len(error_lines) == 1, err
    assert "Warning" not in err and "CasADi" not in err and "Traceback" not in err, err
    assert "internal error" not in err, err
    assert not [n for n in listing if n.startswith(("o.", ".o."))], f"no output file: {listing}"


def test_one_line_joins_a_multi_line_message():
    assert one_line("first\n  second\n\nthird") == "first second third"


def test_a_multi_line_error_is_printed_on_one_line(monkeypatch, capsys):
    from cvtplan.cli import core_commands

    def boom(args):
        raise InputError("a library said:\nline two")

    monkeypatch.setattr(core_commands, "design_command", boom)
    assert main(["design"]) == 2
    assert capsys.readouterr().err == "cvtplan design: error: a library said: line two\n"

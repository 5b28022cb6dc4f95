"""Signals from the first instruction (issue 29 item 4): the console entry installs its SIGINT and
SIGTERM handlers before it imports the command line and the numerical packages, so that a signal
in the start-up phase exits 130 or 143 with one line -- no KeyboardInterrupt traceback from the
import, no silent death by SIGTERM.

The entry is read from the installed package's metadata (``console_scripts``), as the
``cvtplan`` script runs it; ``python -m cvtplan`` goes through ``cvtplan/__main__.py``.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import OUTSIDE_CWD

HEAVY = ("numpy", "scipy", "casadi", "matplotlib")


def _entry() -> tuple[str, str]:
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "cvtplan"]
    module, function = ep.value.split(":")
    return module, function


PROBE = """
import json, signal, sys
before = set(sys.modules)
import {module}
new = sorted(set(sys.modules) - before)
print(json.dumps({{"new": new,
                  "int": signal.getsignal(signal.SIGINT) not in (signal.default_int_handler, signal.SIG_DFL),
                  "term": signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None)}}))
"""


@pytest.mark.parametrize("module", [_entry()[0], "cvtplan.__main__"])
def test_importing_the_entry_installs_the_handlers_and_imports_nothing_heavy(module):
    r = subprocess.run([sys.executable, "-c", PROBE.format(module=module)], capture_output=True, text=True,
                       cwd=OUTSIDE_CWD, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["int"] and doc["term"], f"importing {module} leaves Python's default SIGINT/SIGTERM handlers"
    heavy = [m for m in doc["new"] if m.split(".")[0] in HEAVY]
    assert heavy == [], f"importing {module} imports {heavy}"
    ours = [m for m in doc["new"] if m.split(".")[0] == "cvtplan"]
    assert set(ours) <= {"cvtplan", "cvtplan._version", "cvtplan.cli", "cvtplan.cli.entry", module}, ours


#: What the console script does, with a line on stderr once its import is done (the moment the
#: test's delays count from): import the entry's module, then call its function.
HARNESS = """
import importlib, os, sys
mod = importlib.import_module({module!r})
os.write(2, b"ready\\n")
sys.argv = ["cvtplan", *{argv!r}]
sys.exit(getattr(mod, {function!r})())
"""

#: (delay after the entry's import in ms, signal): from the first instruction to the planning.
POINTS = [(0, signal.SIGINT), (0, signal.SIGTERM), (5, signal.SIGTERM), (20, signal.SIGINT),
          (60, signal.SIGTERM), (150, signal.SIGINT), (300, signal.SIGTERM)]
CODE = {signal.SIGINT: 130, signal.SIGTERM: 143}
LINE = {signal.SIGINT: "cvtplan: interrupted", signal.SIGTERM: "cvtplan: terminated"}


@pytest.mark.parametrize(("delay_ms", "signum"), POINTS, ids=[f"{d}ms-{s.name}" for d, s in POINTS])
def test_a_signal_at_any_point_of_the_start_up_exits_with_its_code_and_one_line(tmp_path, delay_ms, signum):
    module, function = _entry()
    mission = tmp_path / "m.csv"
    mission.write_text("time_s,speed_m_s\n0,0\n1,0.4\n2,0.8\n3,0.8\n4,0.4\n5,0\n")
    out = tmp_path / "out"
    argv = ["plan", str(mission), "--out", str(out), "-q"]
    code = HARNESS.format(module=module, function=function, argv=argv)
    with subprocess.Popen([sys.executable, "-c", code], cwd=OUTSIDE_CWD, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, env={**os.environ, "MPLBACKEND": "Agg"}) as p:
        try:
            first = p.stderr.readline()
            time.sleep(delay_ms / 1000)
            p.send_signal(signum)
            err = p.stderr.read().decode()
            p.wait(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert first == b"ready\n", first + err.encode()
    assert "Traceback" not in err, err
    if p.returncode == 0:   # it finished first: its outputs are all there
        assert {"plan.json", "schedule.csv", "plan.png"} <= {q.name for q in out.iterdir()}
        return
    assert p.returncode == CODE[signum], (p.returncode, err)
    assert err.splitlines() == [LINE[signum]], err
    assert not out.exists()

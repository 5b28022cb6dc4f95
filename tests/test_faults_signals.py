"""SIGINT and SIGTERM: exit 130 ("cvtplan: interrupted") and 143 ("cvtplan: terminated"),
one line, no CasADi warning text, no output file, whatever the command and wherever the
signal lands (while the NLP solver iterates, during the computation, or while writing: see
test_faults_outputs.py for every point of the writing)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import OUTSIDE_CWD  # a working directory outside the checkout

from cvtplan.cli import core_commands, plan_command, sensitivity_command
from cvtplan.cli.main import main
from cvtplan.ocp.solvers import solve
from cvtplan.ocp.studies import check as check_module
from cvtplan.ocp.studies import reproduction_report
from cvtplan.runtime import interrupts

ROOT = Path(__file__).resolve().parents[1]

LINE = {signal.SIGINT: "cvtplan: interrupted", signal.SIGTERM: "cvtplan: terminated"}
CODE = {signal.SIGINT: 130, signal.SIGTERM: 143}


def files(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


# ---------------------------------------------------------------------------- a real process
#: --nlp-solver -> the progress line it prints while iterating
ITERATING = {"auto": "interior-point iteration", "ipopt": "IPOPT iteration"}


@pytest.mark.parametrize("nlp_solver", list(ITERATING))
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_solver_iterates_stops_plan_cleanly(tmp_path, signum, nlp_solver):
    """``cvtplan plan`` in its own process; the signal is sent once the solver reports iterating."""
    out = tmp_path / "res" / "plan"
    p = subprocess.Popen([sys.executable, "-m", "cvtplan.cli.main", "plan", "eod-paper", "--out", str(out),
                          "--nlp-solver", nlp_solver],
                         cwd=OUTSIDE_CWD, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in p.stderr:
        seen.append(line)
        if ITERATING[nlp_solver] in line:
            p.send_signal(signum)
            break
    rest, err = p.communicate(timeout=120)
    err = "".join(seen) + err
    assert any(ITERATING[nlp_solver] in s for s in seen), err
    assert "Solve_Succeeded" not in err and "writing" not in err, f"the solve was cut short: {err}"
    assert p.returncode == CODE[signum], err
    assert err.rstrip("\n").splitlines()[-1] == LINE[signum]
    assert "CasADi" not in err and "WARNING" not in err and "Traceback" not in err, err
    assert "error" not in err, "an interrupt, not a solver failure"
    assert rest == "", "no table"
    assert files(tmp_path) == [], "no output folder, no staging folder"


# ---------------------------------------------------------------------------- from IPOPT's callback
@pytest.fixture
def tiny(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("tiny.toml").write_text('[[segment]]\nduration_s = 30\nspeed_m_s = 0.8\nterrain = "asphalt"\n')
    return tmp_path


@pytest.mark.parametrize("how", ["signal", "KeyboardInterrupt"])
def test_an_interrupt_from_the_iteration_callback_exits_130(tiny, capsys, monkeypatch, how):
    """Injected at IPOPT's third iteration: a SIGINT sent to this process (the handler raises
    inside CasADi's callback) or a KeyboardInterrupt raised there directly."""
    real = solve.ProgressCallback.eval
    calls = []

    def interrupting(self, arg):
        calls.append(self.count)
        if self.count == 2:
            if how == "signal":
                os.kill(os.getpid(), signal.SIGINT)
            raise KeyboardInterrupt
        return real(self, arg)

    monkeypatch.setattr(solve.ProgressCallback, "eval", interrupting)
    rc = main(["plan", "tiny.toml", "--out", "res", "--json", "plan.json", "--nlp-solver", "ipopt"])
    cap = capsys.readouterr()
    assert calls[-1] == 2, "IPOPT was iterating"
    assert rc == 130, cap.err
    assert cap.err.rstrip("\n").splitlines()[-1] == "cvtplan: interrupted"
    assert "CasADi" not in cap.err and "error" not in cap.err, cap.err
    assert cap.out == ""
    assert files(tiny) == ["tiny.toml"]


@pytest.mark.parametrize("how", ["signal", "KeyboardInterrupt"])
def test_an_interrupt_during_the_interior_point_iterations_exits_130(tiny, capsys, monkeypatch, how):
    """Injected at the interior-point method's third iteration (the default solver)."""
    from cvtplan.ocp.solvers import planner_nlp
    real = planner_nlp.solve_interior
    calls = []

    def interrupted(tr, x0, callback=None, **kw):
        def cb(it, f):
            calls.append(it)
            if it == 2:
                if how == "signal":
                    os.kill(os.getpid(), signal.SIGINT)
                raise KeyboardInterrupt
        return real(tr, x0, callback=cb, **kw)

    monkeypatch.setattr(planner_nlp, "solve_interior", interrupted)
    rc = main(["plan", "tiny.toml", "--out", "res", "--json", "plan.json"])
    cap = capsys.readouterr()
    assert calls[-1] == 2, "the interior-point method was iterating"
    assert rc == 130, cap.err
    assert cap.err.rstrip("\n").splitlines()[-1] == "cvtplan: interrupted"
    assert "error" not in cap.err and "Traceback" not in cap.err, cap.err
    assert cap.out == ""
    assert files(tiny) == ["tiny.toml"]


def test_casadi_s_warning_about_the_interrupt_is_dropped(tiny, capsys, monkeypatch):
    """A SIGINT that CasADi catches itself (outside the callback) makes the solve fail with
    "nonipopt exception thrown" after a WARNING written to sys.stderr in pieces (as observed
    with casadi 3.8): still reported as the interrupt it is, without the warning."""
    from cvtplan.messages.errors import ConvergenceError

    def plan_as_casadi_does(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # the handler raises ...
        except KeyboardInterrupt:                # ... CasADi swallows it, says so, fails the solve
            for piece in ("CasADi - ", "2026", "-", "12", "-", "15", " ", "15:32:55", ' WARNING("',
                          "KeyboardInterruptException", '") [', ".../casadi/interfaces/ipopt/ipopt_nlp.cpp:132",
                          "]\n"):
                sys.stderr.write(piece)
        raise ConvergenceError("IPOPT returned nonipopt exception thrown: see IPOPT's documentation")

    monkeypatch.setattr(plan_command, "plan", plan_as_casadi_does)
    rc = main(["plan", "tiny.toml", "--out", "res"])
    err = capsys.readouterr().err
    assert rc == 130, err
    assert err == "cvtplan: interrupted\n", "one line: no warning, no solver error"
    assert files(tiny) == ["tiny.toml"]


# ---------------------------------------------------------------------------- every command
LOG = "time,velL,velR\n" + "".join(f"{0.1 * k:.1f},{0.05 * k:.2f},{0.05 * k:.2f}\n" for k in range(40))

#: command -> (argv, the module and function of its computation the signal is sent from)
COMMANDS = {
    "plan": (["plan", "tiny.toml", "--out", "res", "--json", "p.json"], (plan_command, "plan")),
    "reproduce": (["reproduce", "--out", "res"], (reproduction_report, "reproduction")),
    "curves": (["curves", "--json", "c.json", "--plot", "c.png"], (core_commands, "resolve")),
    "design": (["design", "--json", "d.json"], (core_commands, "resolve")),
    "sensitivity": (["sensitivity", "tiny.toml", "--json", "s.json"], (sensitivity_command, "sensitivities")),
    "check": (["check", "check.toml", "--json", "c.json"], (check_module, "run_check")),
    "mission synth": (["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "60",
                       "--accel-limit", "0.5", "--out", "m.toml"], ("cvtplan.cli.mission_commands", "synthesize")),
    "mission import": (["mission", "import", "log.csv", "--time-col", "time", "--speed-cols", "velL,velR",
                        "--terrain", "asphalt", "--out", "m.csv"], ("cvtplan.cli.mission_commands", "import_log_pieces")),
}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_signal_during_the_work_exits_with_its_code_and_writes_nothing(command, signum, tiny, capsys,
                                                                         monkeypatch):
    Path("check.toml").write_text('[[requirement]]\nquantity = "top_speed_m_s"\nmin = 3.0\n')
    Path("log.csv").write_text(LOG)
    inputs = files(tiny)
    argv, (module, name) = COMMANDS[command]
    if isinstance(module, str):
        import importlib
        module = importlib.import_module(module)
    real = getattr(module, name)
    sent = []

    def signalled(*args, **kwargs):
        sent.append(signum)
        os.kill(os.getpid(), signum)
        return real(*args, **kwargs)  # not reached: the handler raised

    monkeypatch.setattr(module, name, signalled)
    rc = main(argv)
    cap = capsys.readouterr()
    assert sent == [signum]
    assert rc == CODE[signum], cap.err
    assert cap.err.rstrip("\n").splitlines()[-1] == LINE[signum]
    assert "Traceback" not in cap.err and "error" not in cap.err, cap.err
    assert files(tiny) == inputs, "no output file"


def test_handlers_are_restored_after_main(tiny, capsys):
    before = {s: signal.getsignal(s) for s in interrupts.SIGNALS}
    assert main(["design"]) == 0
    assert {s: signal.getsignal(s) for s in interrupts.SIGNALS} == before
    assert interrupts.received() is None


def test_held_delivers_a_signal_at_the_end_of_the_block():
    """Outside the CLI too: Python's own KeyboardInterrupt, after the block has finished."""
    done = []
    with pytest.raises(KeyboardInterrupt), interrupts.held():
        os.kill(os.getpid(), signal.SIGINT)
        done.append("the rest of the block ran")
    assert done == ["the rest of the block ran"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler

"""Conventions every command keeps: --version, -q, -v, --json -, help on every option,
one way of dispatching, lazy imports, and the params command."""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import OUTSIDE_CWD  # a working directory outside the checkout

import cvtplan
from cvtplan.cli import core_commands
from cvtplan.cli import main as cli
from cvtplan.cli.main import build_parser, leaf_parsers, main
from cvtplan.parameters import params as P
from cvtplan.parameters import schema

ROOT = Path(__file__).resolve().parents[1]


def _leaves():
    """(command words, parser) for every runnable command, found by walking the parser."""
    out = []

    def walk(parser, words):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.append((words, parser))
        for a in subs:
            for name, child in a.choices.items():
                walk(child, [*words, name])
    walk(build_parser(), [])
    return out


LEAVES = _leaves()
COMMANDS = [" ".join(w) for w, _ in LEAVES]


def test_the_walk_finds_every_command():
    assert set(COMMANDS) == {"plan", "sensitivity", "sweep", "check", "curves", "design", "params",
                             "reproduce", "policy", "missions", "mission synth", "mission import", "mission topics",
                             "optimize", "mpc", "preview", "calibrate", "validate"}
    assert len(list(leaf_parsers(build_parser()))) == len(COMMANDS)


@pytest.mark.parametrize("words,parser", LEAVES, ids=COMMANDS)
def test_every_option_has_help_and_every_command_has_the_common_ones(words, parser):
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help and action.help != argparse.SUPPRESS, (words, action.dest)
    options = parser._option_string_actions
    for flag in ("--version", "-q", "--quiet", "-v", "--verbose"):
        assert flag in options, (words, flag)


@pytest.mark.parametrize("words,parser", LEAVES, ids=COMMANDS)
def test_every_command_dispatches_through_its_handler(words, parser):
    handler = parser.get_default("handler")
    assert callable(handler), words


@pytest.mark.parametrize("words", [[]] + [w for w, _ in LEAVES], ids=["top"] + COMMANDS)
def test_version_everywhere(words, capsys):
    with pytest.raises(SystemExit) as e:
        main([*words, "--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"cvtplan {cvtplan.__version__}"


def test_the_top_level_listing_of_mission_commands_matches_missions_cli():
    full = {name: a.help for a in build_parser()._subparsers._group_actions
            for a in a._choices_actions for name in [a.dest]}
    light = {name: a.help for a in build_parser(["--help"])._subparsers._group_actions
             for a in a._choices_actions for name in [a.dest]}
    assert full == light
    assert {k: full[k] for k in cli.MISSION_COMMANDS} == cli.MISSION_COMMANDS


def test_help_stands_alone_and_imports_nothing_heavy():
    code = ("import sys\nfrom cvtplan.cli.main import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('HEAVY', sorted(m for m in ('casadi', 'matplotlib', 'scipy', 'numpy') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=OUTSIDE_CWD, capture_output=True, text=True, check=True)
    help_text, heavy = r.stdout.rsplit("HEAVY", 1)
    assert heavy.strip() == "[]"
    assert "usage: cvtplan" in help_text
    for word in ("INTERFACE", "ERRATA", "shared"):
        assert word not in help_text


def test_plan_without_out_imports_no_matplotlib(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n")
    code = (f"import sys\nfrom cvtplan.cli.main import main\nrc = main(['plan', {str(m)!r}, '-q'])\n"
            "print('RC', rc, 'matplotlib' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=OUTSIDE_CWD, capture_output=True, text=True, check=True)
    assert r.stdout.splitlines()[-1] == "RC 0 False"


def test_plan_figures_leave_the_backend_alone(tmp_path):
    code = ("import matplotlib\nmatplotlib.use('svg')\nimport cvtplan.ocp.outputs.plan_figures, cvtplan.ocp.outputs.quasi_static_figures\n"
            "print(matplotlib.get_backend())")
    r = subprocess.run([sys.executable, "-c", code], cwd=OUTSIDE_CWD, capture_output=True, text=True, check=True,
                       env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "MPLCONFIGDIR": str(tmp_path)})
    assert r.stdout.strip() == "svg"


# ------------------------------------------------------------------------------ --json -
@pytest.mark.parametrize("command", [["curves", "--speeds", "0.1,1"], ["design"]])
def test_json_dash_writes_the_document_alone_to_stdout(tmp_path, capsys, command):
    f = tmp_path / "out.json"
    assert main([*command, "--json", str(f)]) == 0
    report = capsys.readouterr().out
    assert main([*command, "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) == json.loads(f.read_text())   # stdout is the JSON document, all of it
    assert report.splitlines()[0] in err                  # the report went to stderr instead


def test_json_dash_keeps_the_exit_code_of_a_failing_check(tmp_path, capsys):
    cfg = tmp_path / "check.toml"
    cfg.write_text('[[requirement]]\nquantity = "mass_kg"\nrobot = "direct"\nmax = 1.0\n')
    assert main(["check", str(cfg), "--json", "-", "-q"]) == 3
    doc = json.loads(capsys.readouterr().out)
    assert doc["all_pass"] is False and doc["requirements"][0]["pass"] is False


def test_json_dash_with_bad_input_prints_nothing_on_stdout(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[cvt]\nratio_mni = 0.5\n")
    assert main(["design", "--params", str(p), "--json", "-"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "ratio_mni" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------------------ -q, -v
def test_verbose_shows_the_traceback_of_an_internal_failure(monkeypatch, capsys):
    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(core_commands, "design_command", broken)
    assert main(["design"]) == 1
    assert "internal error: ZeroDivisionError: a bug" in capsys.readouterr().err
    with pytest.raises(ZeroDivisionError):
        main(["design", "-v"])


def test_reproduce_quiet_prints_nothing(reproduce_run):
    _, _, stdout, stderr = reproduce_run
    # --strict reports the claims outside tolerance on stderr; -q silences everything else
    assert stdout == ""
    assert all(line.startswith("cvtplan reproduce: --strict: ") for line in stderr.splitlines())


def _outside(c: dict) -> bool:
    """The paper's tolerance, judged here from the numbers alone."""
    if c["computed"] is None or not np.isfinite(c["computed"]):
        return True
    err = abs(c["computed"] - c["paper"])
    if c["tolerance_kind"] == "relative":
        err /= abs(c["paper"])
    return err > c["tolerance"]


def test_reproduce_strict_exits_3_exactly_when_a_claim_is_outside_its_tolerance(reproduce_run, doc):
    _, rc, _, stderr = reproduce_run
    outside = [c["id"] for c in doc["claims"] if _outside(c)]
    assert rc == (3 if outside else 0)
    for cid in outside:
        assert cid in stderr
    assert len(stderr.strip().splitlines()) == (1 if outside else 0)


def test_reproduce_strict_summary_names_value_paper_and_tolerance():
    claims = [{"id": "a.b", "computed": 64.7, "paper": 20.0, "tolerance": 5.0, "tolerance_kind": "absolute",
               "unit": "%", "status": "fail"},
              {"id": "c.d", "computed": None, "paper": 1.0, "tolerance": 0.05, "tolerance_kind": "relative",
               "unit": "1", "status": "pending"},
              {"id": "e.f", "computed": 1.0, "paper": 1.0, "tolerance": 0.05, "tolerance_kind": "relative",
               "unit": "1", "status": "pass"}]
    from cvtplan.ocp.studies import claims as RC
    bad = RC.claims_outside_tolerance({"claims": claims})
    assert [c["id"] for c in bad] == ["a.b", "c.d"]
    assert RC.strict_summary(bad) == ("2 claims outside their tolerance: a.b = 64.7 (paper 20, tolerance +-5 %); "
                                     "c.d = not computed (paper 1, tolerance 5 % relative)")
    assert RC.strict_summary(bad[:1]).startswith("1 claim outside its tolerance: ")


def test_reproduce_without_strict_exits_0_even_with_a_failing_claim(tmp_path, monkeypatch):
    """The default stays 0: the handler reads --strict only."""
    def fake(args):
        Path(args.out).mkdir(parents=True)
        (Path(args.out) / "reproduction.json").write_text(json.dumps({"claims": [
            {"id": "x", "computed": 2.0, "paper": 1.0, "tolerance": 0.1, "tolerance_kind": "relative",
             "unit": "1", "status": "fail"}]}))
        return 0

    monkeypatch.setattr(core_commands, "reproduce_command", fake)
    assert main(["reproduce", "--out", str(tmp_path / "a")]) == 0
    assert main(["reproduce", "--out", str(tmp_path / "b"), "--strict", "-q"]) == 3


# ------------------------------------------------------------------------------ params
def test_params_template_writes_the_commented_example(tmp_path, capsys):
    f = tmp_path / "robot.toml"
    assert main(["params", "--template", "--out", str(f), "-q"]) == 0
    assert f.read_text() == (ROOT / "examples" / "robot.toml").read_text()
    assert P.load(f) == P.paper_preset()
    assert main(["params", "--template"]) == 0
    assert capsys.readouterr().out == schema.template_toml()


def test_params_prints_the_parameters_in_use(tmp_path, capsys):
    p = tmp_path / "p.toml"
    p.write_text("[cvt]\nmass_kg = 2.5\n")
    assert main(["params", "--params", str(p)]) == 0
    again = tmp_path / "again.toml"
    again.write_text(capsys.readouterr().out)
    assert P.load(again).cvt.mass_kg == 2.5 and P.load(again) == P.load(p)


@pytest.mark.parametrize("argv,named", [
    (["params", "--template", "--params", "x.toml"], "--template"),
    (["params", "--template", "--out", "."], "--out"),
])
def test_params_bad_usage_is_one_line_exit_2(tmp_path, capsys, monkeypatch, argv, named):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0]



def test_plan_figure_legends_sit_outside_the_data_and_units_are_in_parentheses(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import cvtplan
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n")
    fig = cvtplan.plan(cvtplan.load_mission(m), cvtplan.paper_preset()).plot()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = 0
    for ax in fig.axes:
        label = ax.get_ylabel()
        assert label.endswith(")") and "[" not in label, label
        leg = ax.get_legend()
        if leg is not None:
            legends += 1
            assert leg.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
    assert legends == 3 and fig.axes[-1].get_xlabel() == "time (s)"
    import matplotlib.pyplot as plt
    plt.close(fig)

"""No output of a command may be one of its inputs (issue 29 item 1): every command that writes,
found from the parser (so that a new one cannot be forgotten), each output option pointed at
each input -- the same path, another spelling, a symbolic link, a hard link, or the input's
folder as ``--out`` where the input bears a name the command writes there: exit 2, one line
naming the option and both files, the input's bytes unchanged and nothing written.
"""
from __future__ import annotations

import contextlib
import io
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cvtplan.cli.main import INPUT_DESTS, OUTPUT_DESTS, command_parsers, main
from cvtplan.parameters.params import paper_preset, to_toml

PARAMS_TEXT = to_toml(paper_preset())
MISSION_TEXT = "time_s,speed_m_s\n0,0\n1,0.4\n2,0.8\n3,0.8\n4,0.4\n5,0\n"


@dataclass
class Input:
    name: str                 # its file name (kept when fixed)
    text: str                 # its content (valid where the command reads it before any work)
    fixed: bool = False       # found by its name (calibration.json beside --params)
    folder: str = "in"        # its folder under the test's root


@dataclass
class Writer:
    """How to run one command: its inputs, and its argv from their paths and the outputs."""
    inputs: dict[str, Input]
    argv: callable
    folder_names: dict[str, tuple[str, ...]] = field(default_factory=dict)   # --out DIR: what it writes


def _p(paths, key):
    return str(paths[key])


def _outs(outputs):
    return [a for option, path in outputs.items() for a in (option, str(path))]


def _params_inputs(folder="in"):
    return {"params": Input("robot.toml", PARAMS_TEXT, folder=folder),
            "calibration": Input("calibration.json", "{}\n", fixed=True, folder=folder)}


CHECK_CONFIG = ('params = "robot.toml"\n[[requirement]]\nname = "light"\nquantity = "mass_kg"\nrobot = "cvt"\n'
                "max = 500.0\n")
SWEEP_CONFIG = ('name = "s"\nparams = "robot.toml"\nmissions = ["m.csv"]\n[grid]\n"cvt.mass_kg" = [3.8]\n')
OPTIMIZE_CONFIG = ('params = "robot.toml"\n[[mission]]\nmission = "m.csv"\nweight = 1.0\n[objective]\nkind = "energy"\n'
                   '[[requirement]]\nname = "light"\nquantity = "mass_kg"\nrobot = "cvt"\nmax = 500.0\n'
                   '[design.direct]\n"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n'
                   '[design.cvt]\n"fixed_gear.ratio" = { min = 10.0, max = 60.0 }\n')

#: Every command that writes a file: what it reads, how it is run, what its --out folder holds.
WRITERS = {
    "plan": Writer({"mission": Input("m.csv", MISSION_TEXT), **_params_inputs(),
                    "policy": Input("policy.json", "{}\n")},
                   lambda p, o: ["plan", _p(p, "mission"), "--params", _p(p, "params"), "--policy-file",
                                 _p(p, "policy"), *_outs(o)],
                   {"--out": ("plan.json", "schedule.csv", "plan.png")}),
    "mpc": Writer({"mission": Input("m.csv", MISSION_TEXT), **_params_inputs()},
                  lambda p, o: ["mpc", _p(p, "mission"), "--params", _p(p, "params"), "--horizon-s", "2", *_outs(o)],
                  {"--out": ("mpc.json", "schedule.csv", "mpc.png")}),
    "preview": Writer({"m1": Input("m1.csv", MISSION_TEXT), "m2": Input("m2.csv", MISSION_TEXT), **_params_inputs()},
                      lambda p, o: ["preview", _p(p, "m1"), _p(p, "m2"), "--params", _p(p, "params"), *_outs(o)],
                      {"--out": ("preview.json", "preview.csv", "preview.png")}),
    "sensitivity": Writer({"mission": Input("m.csv", MISSION_TEXT), **_params_inputs()},
                          lambda p, o: ["sensitivity", _p(p, "mission"), "--params", _p(p, "params"), *_outs(o)]),
    "sweep": Writer({"config": Input("sweep.toml", SWEEP_CONFIG), "params": Input("robot.toml", PARAMS_TEXT, fixed=True),
                     "mission": Input("m.csv", MISSION_TEXT, fixed=True)},
                    lambda p, o: ["sweep", _p(p, "config"), *_outs(o)],
                    {"--out": ("results.jsonl", "summary.csv", "sweep.json", "saving.png")}),
    "check": Writer({"config": Input("check.toml", CHECK_CONFIG), "params": Input("robot.toml", PARAMS_TEXT, fixed=True)},
                    lambda p, o: ["check", _p(p, "config"), *_outs(o)]),
    "optimize": Writer({"config": Input("optimize.toml", OPTIMIZE_CONFIG),
                        "params": Input("robot.toml", PARAMS_TEXT, fixed=True),
                        "mission": Input("m.csv", MISSION_TEXT, fixed=True)},
                       lambda p, o: ["optimize", _p(p, "config"), *_outs(o)],
                       {"--out": ("design.json", "optimized-direct.toml", "optimized-cvt.toml", "design.md",
                                  "design.png")}),
    "calibrate": Writer({"log1": Input("a.csv", MISSION_TEXT), "log2": Input("b.csv", MISSION_TEXT), **_params_inputs()},
                        lambda p, o: ["calibrate", _p(p, "log1"), _p(p, "log2"), "--params", _p(p, "params"),
                                      "--fit", "terrain", *_outs(o)],
                        {"--out": ("calibrated.toml", "calibration.json", "calibration.md", "current.png",
                                   "parity.png", "charge.png", "heldout.png", "residuals.png")}),
    "validate": Writer({"log1": Input("a.csv", MISSION_TEXT), "log2": Input("b.csv", MISSION_TEXT),
                        **_params_inputs()},
                       lambda p, o: ["validate", _p(p, "log1"), _p(p, "log2"), "--params", _p(p, "params"), *_outs(o)],
                       {"--out": ("heldout.png", "residuals.png")}),
    "curves": Writer(_params_inputs(), lambda p, o: ["curves", "--params", _p(p, "params"), *_outs(o)]),
    "design": Writer(_params_inputs(), lambda p, o: ["design", "--params", _p(p, "params"), *_outs(o)]),
    "params": Writer(_params_inputs(), lambda p, o: ["params", "--params", _p(p, "params"), *_outs(o)]),
    "reproduce": Writer(_params_inputs(), lambda p, o: ["reproduce", "--params", _p(p, "params"), *_outs(o)],
                        {"--out": ("reproduction.json", "reproduction.md")}),
    "policy": Writer({"mission": Input("m.csv", MISSION_TEXT), **_params_inputs()},
                     lambda p, o: ["policy", _p(p, "mission"), "--params", _p(p, "params"), *_outs(o)],
                     {"--out": ("policy.csv", "policy.json", "policy.h")}),
    "mission synth": Writer({}, lambda p, o: ["mission", "synth", "--bins", "0,1", "--percents", "100",
                                              "--duration-s", "10", "--accel-limit", "1", *_outs(o)]),
    "mission import": Writer({"log": Input("raw.csv", "t,v\n0,0\n1,1\n")},
                             lambda p, o: ["mission", "import", _p(p, "log"), "--time-col", "t", "--speed-cols", "v",
                                           "--terrain", "asphalt", *_outs(o)]),
}

#: The output options each command must be given (the others are added only when tested).
REQUIRED = {"calibrate": ("--out",), "mission synth": ("--out",), "mission import": ("--out",)}


def _output_options(parser) -> dict[str, bool]:
    """``{option: is a folder}`` of the parser's output options."""
    return {a.option_strings[-1]: a.metavar == "DIR" for a in parser._actions if a.dest in OUTPUT_DESTS}


PARSERS = command_parsers()
WRITING = {name: _output_options(p) for name, p in PARSERS.items() if _output_options(p)}


def test_every_command_that_writes_is_in_the_table():
    assert set(WRITING) == set(WRITERS), "a command that writes files needs a row in WRITERS"


def test_every_file_argument_is_an_input_or_an_output():
    """Each positional argument and each option taking a file (metavar F) is known as an input
    (cli.main.INPUT_DESTS, noted before the command runs) or an output."""
    for name, parser in PARSERS.items():
        for a in parser._actions:
            if not a.option_strings or a.metavar == "F":
                if a.dest in ("help", "version", "command", "mission_command", "field"):  # --field F: a message field
                    continue
                assert a.dest in INPUT_DESTS or a.dest in OUTPUT_DESTS, (name, a.dest)


def _cases():
    for name, options in WRITING.items():
        for option, is_folder in options.items():
            for label in WRITERS[name].inputs:
                yield name, option, label, is_folder


CASES = list(_cases())
MODES_FILE = ("same", "spelled", "symlink", "hardlink")


def _tree(root: Path) -> dict[str, bytes | None]:
    return {str(q.relative_to(root)): (None if q.is_dir() or q.is_symlink() else q.read_bytes())
            for q in sorted(root.rglob("*"))}


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([*argv, "-q"])
    return rc, out.getvalue(), err.getvalue()


def _attempt(root: Path, name: str, option: str, label: str, mode: str, folder_name: str | None = None):
    """Lay out the inputs, aim ``option`` at input ``label`` by ``mode``, run; the result."""
    w = WRITERS[name]
    paths = {}
    for key, inp in w.inputs.items():
        fname = folder_name if key == label and folder_name is not None else inp.name
        d = root / inp.folder
        d.mkdir(parents=True, exist_ok=True)
        paths[key] = d / fname
        paths[key].write_text(inp.text)
    target = paths[label]
    outputs = {o: root / "fresh" / o.strip("-") for o in REQUIRED.get(name, ())}
    if mode == "same":
        aim = target
    elif mode == "spelled":
        (root / "fresh").mkdir(exist_ok=True)
        aim = root / "fresh" / ".." / "." / target.parent.name / target.name
    elif mode == "symlink":
        aim = root / "link" / "to-input"
        aim.parent.mkdir()
        aim.symlink_to(target)
    elif mode == "hardlink":
        aim = root / "link" / "hard"
        aim.parent.mkdir()
        os.link(target, aim)
    else:   # "folder": --out DIR is the input's folder, and the input bears a name written there
        aim = target.parent
    outputs[option] = aim
    before = _tree(root)
    rc, out, err = _run(w.argv(paths, outputs))
    return rc, out, err, before, _tree(root), target


def _assert_refused(res, option, label):
    rc, out, err, before, after, target = res
    assert rc == 2, (rc, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert option in lines[0] and target.name in lines[0] and "would overwrite the input" in lines[0], lines[0]
    assert after == before, "an input changed, or something was written"


@pytest.mark.parametrize(("name", "option", "label"), [c[:3] for c in CASES if not c[3]],
                         ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CASES if not c[3]])
def test_each_file_output_at_each_input_is_refused(tmp_path, name, option, label):
    _assert_refused(_attempt(tmp_path, name, option, label, "same"), option, label)


def _folder_cases():
    for name, option, label, is_folder in CASES:
        if not is_folder:
            continue
        inp, names = WRITERS[name].inputs[label], WRITERS[name].folder_names[option]
        if inp.fixed:
            if inp.name in names:
                yield name, option, label, inp.name
            continue
        suffix = Path(inp.name).suffix
        for n in names:
            if Path(n).suffix == suffix:
                yield name, option, label, n


FOLDER_CASES = list(_folder_cases())


@pytest.mark.parametrize(("name", "option", "label", "as_name"), FOLDER_CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[2]}-{c[3]}" for c in FOLDER_CASES])
def test_an_output_folder_holding_an_input_it_would_overwrite_is_refused(tmp_path, name, option, label, as_name):
    _assert_refused(_attempt(tmp_path, name, option, label, "folder", as_name), option, label)


def test_the_folder_cases_cover_the_issues_examples():
    assert ("calibrate", "--out", "calibration", "calibration.json") in FOLDER_CASES
    assert ("plan", "--out", "mission", "schedule.csv") in FOLDER_CASES


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(CASES), mode=st.sampled_from(MODES_FILE))
def test_property_any_output_at_any_input_by_any_name(case, mode):
    """Any command, any output option, any input, through any name of the same file."""
    name, option, label, is_folder = case
    with tempfile.TemporaryDirectory() as tmp:
        res = _attempt(Path(tmp), name, option, label, mode)
        rc, out, err, before, after, target = res
        if is_folder:   # a file given as an output folder: refused before reading anything
            assert rc == 2 and len(err.strip().splitlines()) == 1, err
            assert after == before
        else:
            _assert_refused(res, option, label)


def test_the_issue_validate_keeps_the_calibration(tmp_path):
    """validate a.csv --params cal/calibrated.toml --json cal/calibration.json replaced the calibration."""
    cal = tmp_path / "cal"
    cal.mkdir()
    (cal / "calibrated.toml").write_text(PARAMS_TEXT)
    (cal / "calibration.json").write_text('{"x": 1}\n')
    (tmp_path / "a.csv").write_text(MISSION_TEXT)
    rc, _, err = _run(["validate", str(tmp_path / "a.csv"), "--params", str(cal / "calibrated.toml"),
                       "--json", str(cal / "calibration.json")])
    assert rc == 2 and "--json" in err and "calibration.json" in err
    assert (cal / "calibration.json").read_text() == '{"x": 1}\n'


def test_an_output_beside_the_inputs_is_still_written(tmp_path):
    """The check refuses only the same file: a plan.json beside its mission is written."""
    m = tmp_path / "m.csv"
    m.write_text(MISSION_TEXT)
    rc, _, err = _run(["plan", str(m), "--out", str(tmp_path), "--max-interval", "0.5"])
    assert rc == 0, err
    assert {"plan.json", "schedule.csv", "plan.png"} <= {q.name for q in tmp_path.iterdir()}
    assert m.read_text() == MISSION_TEXT

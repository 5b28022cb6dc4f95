"""Parameter and check files as editors save them: a UTF-8 byte-order mark is accepted (as
for missions), and a document nested too deeply for the TOML parser is one line, exit 2
(not "internal error: RecursionError", exit 1).  runtime.files.read_toml reads them all."""
from __future__ import annotations

import json

import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.parameters import load as load_params
from cvtplan.runtime.files import read_toml

BOM = "\ufeff"

PARAMS = "[robot]\nbase_mass_kg = 95.0\n\n[cvt]\nmass_kg = 3.0\n"
CHECK = '[[requirement]]\nname = "cvt top speed"\nquantity = "top_speed_m_s"\nmin = 3.0\n'


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture
def place(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_parameter_file_with_a_bom_reads_as_without(place):
    (place / "plain.toml").write_text(PARAMS, encoding="utf-8")
    (place / "bom.toml").write_bytes((BOM + PARAMS).encode("utf-8"))
    assert (place / "bom.toml").read_bytes()[:3] == b"\xef\xbb\xbf"
    with_bom, plain = load_params("bom.toml"), load_params("plain.toml")
    assert with_bom == plain
    assert with_bom.robot.base_mass_kg == 95.0 and with_bom.cvt.mass_kg == 3.0


def test_design_and_check_accept_files_with_a_bom(place, capsys):
    (place / "p.toml").write_bytes((BOM + PARAMS).encode("utf-8"))
    (place / "plain.toml").write_text(PARAMS)
    assert run(["design", "--params", "p.toml", "--json", "a.json"], capsys)[0] == 0
    assert run(["design", "--params", "plain.toml", "--json", "b.json"], capsys)[0] == 0
    a, b = (json.loads((place / n).read_text()) for n in ("a.json", "b.json"))
    assert a == b and a["parameters"]["robot"]["base_mass_kg"] == 95.0

    (place / "c.toml").write_bytes((BOM + CHECK).encode("utf-8"))
    rc, out, err = run(["check", "c.toml", "--quiet"], capsys)
    assert rc == 0, err
    assert "cvt top speed" in out


def test_a_syntax_error_after_a_bom_keeps_its_line_and_column(place):
    bad = "[robot]\nbase_mass_kg = \n"
    (place / "bad.toml").write_text(bad)
    (place / "badbom.toml").write_bytes((BOM + bad).encode("utf-8"))
    messages = []
    for name in ("bad.toml", "badbom.toml"):
        with pytest.raises(InputError) as e:
            read_toml(name, "parameter file")
        messages.append(str(e.value).split(": ", 1)[1])
    assert messages[0] == messages[1] == "not valid TOML: Invalid value (at line 2, column 16)"


NESTED = {
    "array": "x = " + "[" * 5000 + "]" * 5000 + "\n",
    "inline table": "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n",
    "array of tables": "x = [" + "{a = [" * 3000 + "1" + "]}" * 3000 + "]\n",
}


@pytest.mark.parametrize("kind", list(NESTED))
@pytest.mark.parametrize("command", ["params", "check"])
def test_a_deeply_nested_file_is_one_line_exit_2(place, capsys, kind, command):
    if command == "params":
        (place / "f.toml").write_text("[robot]\n" + NESTED[kind])
        argv = ["design", "--params", "f.toml"]
    else:
        (place / "f.toml").write_text(NESTED[kind] + CHECK)
        argv = ["check", "f.toml"]
    rc, out, err = run(argv, capsys)
    assert rc == 2, err
    assert err == f"cvtplan {argv[0]}: error: f.toml: not valid TOML: nested too deeply (arrays or tables " \
                  "inside one another, hundreds of levels)\n"
    assert out == ""


def test_nesting_the_parser_can_read_is_an_ordinary_value_error(place, capsys):
    """50 levels parse; the value is then refused as any wrong value is."""
    (place / "f.toml").write_text("[robot]\nbase_mass_kg = " + "[" * 50 + "1" + "]" * 50 + "\n")
    rc, out, err = run(["design", "--params", "f.toml"], capsys)
    assert rc == 2 and err.count("\n") == 1
    assert "f.toml: robot.base_mass_kg = [[[" in err and err.rstrip().endswith("must be a number"), err


@pytest.mark.parametrize("data, message", [
    (b"\x89PNG\r\n\x1a\n", "f.toml:1: not UTF-8 text (byte 0x89 at offset 0); is this a binary file?"),
    (b"[robot]\n\x00", "f.toml:2: contains a NUL byte; is this a binary file?"),
])
def test_a_binary_parameter_file_is_named_as_such(place, data, message):
    (place / "f.toml").write_bytes(data)
    with pytest.raises(InputError) as e:
        load_params("f.toml")
    assert str(e.value) == message


SWEEP = 'missions = ["constant-0.16"]\n\n[grid]\n"cvt.mass_kg" = [2.0, 3.8]\n'


def test_a_sweep_file_with_a_bom_loads_as_without(place):
    from cvtplan.ocp.studies.sweep_config import load_sweep

    (place / "plain.toml").write_text(SWEEP, encoding="utf-8")
    (place / "bom.toml").write_bytes((BOM + SWEEP).encode("utf-8"))
    a, b = load_sweep(place / "bom.toml"), load_sweep(place / "plain.toml")
    assert len(a.cases) == len(b.cases) == 2
    assert [c.id for c in a.cases] == [c.id for c in b.cases]
    assert [c.values for c in a.cases] == [{"cvt.mass_kg": 2.0}, {"cvt.mass_kg": 3.8}]


@pytest.mark.parametrize("kind", list(NESTED))
def test_a_deeply_nested_sweep_file_is_one_line_exit_2(place, capsys, kind):
    (place / "f.toml").write_text(NESTED[kind] + SWEEP)
    rc, out, err = run(["sweep", "f.toml", "--out", "o"], capsys)
    assert rc == 2, err
    assert err.count("\n") == 1 and "f.toml: not valid TOML: nested too deeply" in err, err
    assert out == "" and not (place / "o").exists()

"""One loader of the planner options (ocp.options) for the CLI, a sweep's [options] and a
check's [planner]: the defaults are PlanOptions'/SolverOptions', and a bad value is one
error line naming the key, the same in all three places."""
from __future__ import annotations

import re

import pytest

from cvtplan.cli import plan_command, sensitivity_command
from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.ocp import options
from cvtplan.ocp.formulation import collocation
from cvtplan.ocp.options import PlanOptions, SolverOptions

MISSION = "time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n"


def test_defaults_are_the_dataclasses_instances():
    plan_opts, solver_opts = PlanOptions(), SolverOptions()   # built, not read from the fields
    assert options.planner_defaults() == {
        "scheme": plan_opts.scheme, "degree": plan_opts.degree, "refine": plan_opts.refine,
        "max_iter": solver_opts.max_iter, "max_interval_s": plan_opts.max_interval_s, "tol": plan_opts.tol}
    assert options.to_plan_options({}) == PlanOptions()
    assert options.plan_options(None, "f: ", "planner") == PlanOptions()


def test_the_schemes_and_degrees_are_the_collocation_modules():
    assert options.SCHEMES == collocation.SCHEMES
    lo, hi = options.DEGREE_RANGE
    for scheme in options.SCHEMES:
        collocation.collocation_scheme(scheme, lo)
        collocation.collocation_scheme(scheme, hi)
        for bad in (lo - 1, hi + 1):
            with pytest.raises(InputError):
                collocation.collocation_scheme(scheme, bad)


def test_values_given_reach_plan_options_and_the_rest_keep_their_defaults():
    got = options.plan_options({"degree": 2, "max_iter": 50, "max_interval_s": 1}, "f: ", "options")
    assert (got.scheme, got.degree, got.refine, got.max_interval_s, got.solver.max_iter) == \
        ("radau", 2, 1, 1.0, 50)
    assert isinstance(got.max_interval_s, float)
    assert got.solver.tol == SolverOptions().tol


MAX_ITER = "must be an integer from 1 to 1000000 (the solver's iteration cap)"
MAX_INTERVAL = "must be a finite number of at least 1e-06 s (the shortest time step of a mission)"


@pytest.mark.parametrize("key, value, allowed", [
    ("scheme", "gauss", 'must be "radau" or "legendre"'),
    ("scheme", 3, 'must be "radau" or "legendre"'),
    ("degree", 0, "must be an integer from 1 to 9"),
    ("degree", 10, "must be an integer from 1 to 9"),
    ("degree", 2.0, "must be an integer from 1 to 9"),
    ("degree", True, "must be an integer from 1 to 9"),
    ("refine", 0, "must be an integer from 1 to 10000"),
    ("max_iter", -5, MAX_ITER),
    ("max_iter", "many", MAX_ITER),
    ("max_iter", 2147483648, MAX_ITER),     # IPOPT: an invalid option
    ("max_iter", 4294967297, MAX_ITER),     # IPOPT: wrapped round to 1
    ("max_iter", 1_000_001, MAX_ITER),
    ("max_interval_s", 0.0, MAX_INTERVAL),
    ("max_interval_s", float("inf"), MAX_INTERVAL),
    ("max_interval_s", "2", MAX_INTERVAL),
])
def test_a_bad_value_names_the_file_the_key_and_what_is_allowed(key, value, allowed):
    with pytest.raises(InputError) as e:
        options.option_values({key: value}, "robot.toml: ", "planner")
    assert str(e.value) == f"robot.toml: planner.{key} = {value!r}: {allowed}"


def test_unknown_keys_and_a_non_table_are_rejected():
    with pytest.raises(InputError, match=re.escape("sweep.toml: unknown key options.degre (did you mean 'degree'?)")):
        options.option_values({"degre": 2}, "sweep.toml: ", "options")
    with pytest.raises(InputError, match=re.escape("sweep.toml: options = 3: must be a table ([options])")):
        options.option_values(3, "sweep.toml: ", "options")


@pytest.fixture
def mission(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text(MISSION)
    return m


@pytest.mark.parametrize("argv, message", [
    (["--degree", "12"], "--degree 12: must be an integer from 1 to 9"),
    (["--degree", "0"], "--degree 0: must be an integer from 1 to 9"),
    (["--max-iter", "0"], f"--max-iter 0: {MAX_ITER}"),
    (["--max-iter", "-1"], f"--max-iter -1: {MAX_ITER}"),
    (["--max-iter", "2147483648"], f"--max-iter 2147483648: {MAX_ITER}"),
    (["--max-iter", "4294967297"], f"--max-iter 4294967297: {MAX_ITER}"),
    (["--max-iter", "1.5"], f"--max-iter 1.5: {MAX_ITER}"),
    (["--refine", "-1"], "--refine -1: must be an integer from 1 to 10000"),
    (["--max-interval", "0"], f"--max-interval 0: {MAX_INTERVAL}"),
    (["--max-interval", "nan"], f"--max-interval nan: {MAX_INTERVAL}"),
])
def test_plan_on_the_command_line_rejects_a_bad_option_before_planning(mission, capsys, monkeypatch,
                                                                       argv, message):
    monkeypatch.setattr(plan_command, "plan", lambda *a, **k: pytest.fail("must not plan"))
    assert main(["plan", str(mission), "-q", *argv]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"cvtplan: error: {message}" or (message in err and len(err.strip().splitlines()) == 1)


def test_plan_options_from_the_command_line_reach_the_planner(mission, monkeypatch):
    seen = []

    class Stop(Exception):
        pass

    def fake(m, p, opts):
        seen.append(opts)
        raise Stop

    monkeypatch.setattr(plan_command, "plan", fake)
    with pytest.raises(Stop):
        plan_command.plan_command(_namespace(main, ["plan", str(mission), "-q"]))
    with pytest.raises(Stop):
        plan_command.plan_command(_namespace(main, ["plan", str(mission), "-q", "--degree", "2", "--scheme",
                                                    "legendre", "--max-iter", "40", "--refine", "3",
                                                    "--max-interval", "0.5"]))
    assert seen[0] == PlanOptions()
    assert (seen[1].scheme, seen[1].degree, seen[1].refine, seen[1].max_interval_s, seen[1].solver.max_iter) == \
        ("legendre", 2, 3, 0.5, 40)
    monkeypatch.setattr(sensitivity_command, "plan", fake)
    with pytest.raises(Stop):
        sensitivity_command.sensitivity_command(_namespace(main, ["sensitivity", str(mission), "-q",
                                                                  "--max-iter", "7"]))
    assert seen[2] == PlanOptions(solver=SolverOptions(max_iter=7))


def _namespace(_main, argv):
    from cvtplan.cli.main import build_parser
    return build_parser(argv).parse_args(argv)


def test_help_shows_the_dataclass_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    d = PlanOptions()
    assert f"collocation degree, 1-9 (default {d.degree})" in out
    assert f"(default {d.scheme})" in out
    assert f"IPOPT iteration cap (default {SolverOptions().max_iter})" in out
    assert f"split each mission interval into N (default {d.refine})" in out
    assert f"longer than S seconds (default {d.max_interval_s}; sparse missions)" in out


def test_sweep_and_check_files_use_the_same_messages(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('missions = ["eod-paper"]\nout = "o"\n[options]\ndegree = 12\n')
    assert main(["sweep", str(tmp_path / "s.toml"), "-q"]) == 2
    assert f"{tmp_path / 's.toml'}: options.degree = 12: must be an integer from 1 to 9" in capsys.readouterr().err
    (tmp_path / "c.toml").write_text('[planner]\nmax_iter = 0\n[[requirement]]\nquantity = "mass_kg"\nmax = 1e3\n')
    assert main(["check", str(tmp_path / "c.toml"), "-q"]) == 2
    assert f"{tmp_path / 'c.toml'}: planner.max_iter = 0: {MAX_ITER}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("doc, table", [("docs/sweep.md", "options"), ("docs/check.md", "planner"),
                                        ("ocp/studies/sweep.py", "options"), ("ocp/studies/check.py", "planner")])
def test_the_documented_option_values_are_the_defaults(doc, table):
    """The examples in the docs and the module docstrings show the defaults; they must not drift."""
    import tomllib
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / doc).read_text(encoding="utf-8")
    block = text.split(f"[{table}]", 1)[1].split("\n", 1)[1]
    lines = []
    for line in block.splitlines():
        line = line.strip()
        if line.startswith("#"):        # a comment continued from the table's line
            continue
        if not line or line.startswith(("[", "```")) or "=" not in line:
            break
        lines.append(line)
    shown = tomllib.loads("\n".join(lines))
    assert len(shown) >= 3 and set(shown) <= set(options.KEYS)
    defaults = options.planner_defaults()
    assert shown == {k: defaults[k] for k in shown}

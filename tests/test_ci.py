"""CI runs exactly the README's test command, on every core (pytest-xdist), and the suite
is set up for parallel workers."""
import re
import tomllib

import pytest
from conftest import CHECKOUT, EXPENSIVE_SESSION_FIXTURES, module_scoped_fixtures, xdist_groups

README = CHECKOUT / "README.md"
CI = CHECKOUT / ".ci" / "run"
PYPROJECT = CHECKOUT / "pyproject.toml"


def readme_test_command() -> str:
    """The README's second command (the test command) after its venv set-up."""
    block = re.search(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), re.S).group(1)
    line = block.strip().splitlines()[1]
    return line.split(" && ", 2)[2]        # after `python3 -m venv .venv && . .venv/bin/activate`


def test_ci_runs_exactly_the_readme_test_command():
    command = readme_test_command()
    assert command.startswith("pip install '.[test]' && pytest -q"), command
    assert re.search(r"pytest -q .*-n (auto|\d+)\b", command), "parallel workers"
    assert "--dist loadgroup" in command, "the groups of tests/conftest.py kept on one worker each"
    lines = [ln.strip() for ln in CI.read_text(encoding="utf-8").splitlines()]
    assert command in lines, ".ci/run must run the README's command verbatim"
    assert "set -euo pipefail" in lines, "a failing test fails CI"
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    assert body.index("ruff check .") < body.index(command)
    install = next(ln for ln in body if ln.startswith("pip install"))
    assert " -e " not in f" {install} " and "'.[test]'" in install, "a regular, non-editable install"


def test_the_test_extra_brings_the_parallel_runner():
    doc = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))
    extra = doc["project"]["optional-dependencies"]["test"]
    assert any(re.match(r"pytest-xdist\b", d) for d in extra), extra
    # not in addopts: a plain `pytest tests/test_x.py` runs without xdist options


def test_expensive_session_fixtures_are_grouped_on_one_worker(request):
    """Each test using an expensive session fixture carries its xdist group (so -n computes
    the fixture once); the other tests carry none."""
    items = request.session.items
    for item in items:
        marks = [m.args[0] for m in item.iter_markers("xdist_group")]
        wanted = {g for f, g in EXPENSIVE_SESSION_FIXTURES.items() if f in item.fixturenames}
        assert len(marks) <= 1, (item.nodeid, marks)      # xdist would join several into a new group
        assert wanted <= set(marks), item.nodeid
    assert "reproduce_run" in EXPENSIVE_SESSION_FIXTURES


def test_module_scoped_fixtures_are_found(tmp_path):
    f = tmp_path / "test_m.py"
    f.write_text("import pytest\n@pytest.fixture(scope='module')\ndef plans():\n    pass\n"
                 "@pytest.fixture\ndef tiny():\n    pass\n@pytest.fixture(scope='function')\ndef other():\n    pass\n"
                 "@pytest.fixture(scope='session', params=[1])\ndef wide(request):\n    pass\n")
    assert module_scoped_fixtures(f) == {"plans", "wide"}


def test_this_module_groups_a_test_using_a_module_fixture(request, shared_here):
    assert request.node.get_closest_marker("xdist_group").args[0] == "test_ci"
    assert xdist_groups(request.node) == {"test_ci"}


@pytest.fixture(scope="module")
def shared_here():
    return 1

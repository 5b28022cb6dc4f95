import contextlib
import functools
import io
import json
import os
import signal
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

# A test runner started in the background (`cmd &` in a non-interactive shell) inherits
# SIGINT ignored, and so would every process it starts; the CLI then keeps it ignored, as
# it must for `nohup`. The interrupt tests need SIGINT delivered as to a user's shell.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: A working directory for subprocesses that holds no source tree, so that ``python -c`` and
#: ``python -m`` import the installed package, as a user's would.
OUTSIDE_CWD = Path(tempfile.gettempdir())

#: The checkout these tests belong to.  The suite tests the *installed* package: the imports
#: must resolve to site-packages, not to this tree (see pytest_configure below).
CHECKOUT = Path(__file__).resolve().parents[1]

#: Test data outside the project: the BorealTC robot logs (MIT licence, from the BorealTC
#: repository, norlab-ulaval/BorealTC, folder data/borealtc), by default in
#: ``../shared/data/borealtc`` beside the checkout, or wherever ``CVTPLAN_BOREALTC_DIR`` points.
#: Only tests read it; without it the tests that need it are skipped with SKIP_NO_BOREALTC.
BOREALTC_ENV = "CVTPLAN_BOREALTC_DIR"
BOREALTC = Path(os.environ.get(BOREALTC_ENV) or CHECKOUT.parent / "shared" / "data" / "borealtc")
SKIP_NO_BOREALTC = f"BorealTC logs absent (expected at {BOREALTC}; set {BOREALTC_ENV} to point elsewhere)"

#: Set to 1 to run the suite against the checkout (an editable install), not an installed wheel.
CHECKOUT_ENV = "CVTPLAN_TEST_CHECKOUT"


def imported_from_checkout() -> list[str]:
    """The cvtplan packages that were imported from this checkout instead of site-packages."""
    import cvtplan
    import cvtplan.missions
    import cvtplan.models
    import cvtplan.ocp
    sources = [CHECKOUT / name for name in ("cvtplan", "models", "ocp", "missions")]   # the source folders
    return [m.__name__ for m in (cvtplan, cvtplan.models, cvtplan.ocp, cvtplan.missions)
            if any(Path(m.__file__).resolve().is_relative_to(src.resolve()) for src in sources)]


def pytest_configure(config):
    """Refuse to run against the source tree: the installed package is the product."""
    if os.environ.get(CHECKOUT_ENV) == "1":
        return
    try:
        wrong = imported_from_checkout()
    except ImportError as exc:  # the checkout's cvtplan/ shadows the installed one, and has no models/
        wrong = [f"cvtplan ({exc})"]
    if wrong:
        raise pytest.UsageError(
            f"{', '.join(wrong)} imported from the checkout {CHECKOUT}, not from the installed package: "
            f"run `pip install '.[test]'` and then `pytest` (not `python -m pytest`, which puts the "
            f"current folder first on sys.path), or set {CHECKOUT_ENV}=1 to test an editable install")


#: Session fixtures too expensive to compute once per xdist worker -> the xdist group of every
#: test that uses one.  With ``-n`` and ``--dist loadgroup`` (the README test command) a group's tests
#: all run on one worker, so the fixture runs once in the session, while the other workers take
#: the rest of the suite.
EXPENSIVE_SESSION_FIXTURES = {"reproduce_run": "reproduce"}


@functools.cache
def module_scoped_fixtures(path: Path) -> frozenset[str]:
    """The fixtures a test module defines with ``scope="module"`` (or "class"/"package").
    Under xdist a module-scoped fixture runs once per worker that gets one of its tests, so
    the tests using one are grouped on one worker (the module's other tests spread freely)."""
    import ast
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                if isinstance(d, ast.Call) and ast.unparse(d.func) in ("pytest.fixture", "fixture") and any(
                        k.arg == "scope" and isinstance(k.value, ast.Constant) and k.value.value != "function"
                        for k in d.keywords):
                    names.add(node.name)
    return frozenset(names)


def xdist_groups(item) -> set[str]:
    """The xdist groups a test would take alone: one per expensive session fixture it uses,
    and its module's name when it uses a fixture of that module with a wider scope than the
    function.  (xdist joins several groups into one new name: :func:`xdist_group_of` picks one.)"""
    used = set(getattr(item, "fixturenames", ()))
    groups = {g for f, g in EXPENSIVE_SESSION_FIXTURES.items() if f in used}
    path = Path(str(item.fspath))
    if path.suffix == ".py" and used & module_scoped_fixtures(path):
        groups.add(path.stem)
    return groups


def xdist_group_of(item, session_group_of_module: dict[str, str]) -> str | None:
    """The one group of a test: its session fixture's group; else, for a test using a
    module-scoped fixture, the session group that module's other tests take (so the module
    fixture too is computed once), or the module's own group."""
    groups = xdist_groups(item)
    session = sorted(groups & set(EXPENSIVE_SESSION_FIXTURES.values()))
    if session:
        return session[0]
    if groups:
        stem = Path(str(item.fspath)).stem
        return session_group_of_module.get(stem, stem)
    return None


def pytest_collection_modifyitems(config, items):
    """Group the tests that share an expensive fixture (:func:`xdist_group_of`)."""
    by_module = {}
    for item in items:
        for g in sorted(xdist_groups(item) & set(EXPENSIVE_SESSION_FIXTURES.values())):
            by_module.setdefault(Path(str(item.fspath)).stem, g)
    for item in items:
        g = xdist_group_of(item, by_module)
        if g is not None:
            item.add_marker(pytest.mark.xdist_group(g))


def borealtc_logs() -> list[Path]:
    """The BorealTC log files, sorted; [] when the data folder is absent."""
    return sorted(BOREALTC.glob("*.csv")) if BOREALTC.is_dir() else []


#: Mark for tests that need the BorealTC logs.
needs_borealtc = pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)


@pytest.fixture(scope="session")
def reproduce_run(tmp_path_factory):
    """One `cvtplan reproduce --strict -q` run shared by the reproduction tests:
    ``(out_dir, exit_code, stdout, stderr)``."""
    from cvtplan.cli.main import main
    d = tmp_path_factory.mktemp("repro") / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = main(["reproduce", "--out", str(d), "--strict", "-q"])
    return d, rc, stdout.getvalue(), stderr.getvalue()


#: The paper's claims that `cvtplan reproduce` does not reproduce within their stated
#: tolerance, and why (README, "What `cvtplan reproduce` matches, and what it does not").
#: Every other claim must pass: the shared strict run below fails otherwise.
KNOWN_OUTSIDE = {
    "fig3.max_speed_gain_percent":
        "the paper's 20 % needs a limit it does not state (a lowest usable ratio of about 0.81 instead "
        "of 0.57, or a 13.5 A current limit); with V <= V_max alone the CVT's ratio 0.57 gives 64.7 %",
    "fig5.offset_recovered_percent":
        "depends on the battery count, which the paper does not give (the preset's 8 give 20.5 %; "
        "36 % needs about 9.5)",
}


@pytest.fixture(scope="session")
def out(reproduce_run):
    """The folder of the shared `cvtplan reproduce --strict` run, once its claims are those
    expected: exactly the claims of :data:`KNOWN_OUTSIDE` miss their tolerance, so --strict
    exits 3 (a new failing claim, or a known one now reproduced, fails every test that
    reads this run)."""
    d, rc, _, err = reproduce_run
    doc = json.loads((d / "reproduction.json").read_text())
    failing = {c["id"] for c in doc["claims"] if c["status"] != "pass"}
    assert failing == set(KNOWN_OUTSIDE), (f"claims outside their tolerance: {sorted(failing)}; "
                                           f"expected exactly {sorted(KNOWN_OUTSIDE)}")
    assert rc == (3 if failing else 0), (rc, err)
    return d


@pytest.fixture(scope="session")
def doc(out):
    return json.loads((out / "reproduction.json").read_text())


@pytest.fixture(scope="session")
def claims(doc):
    return {c["id"]: c for c in doc["claims"]}

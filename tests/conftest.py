import contextlib
import io
import json
import os
import signal
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

# A test runner started in the background (`cmd &` in a non-interactive shell) inherits
# SIGINT ignored, and so would every process it starts; the CLI then keeps it ignored, as
# it must for `nohup`. The interrupt tests need SIGINT delivered as to a user's shell.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: Test data outside the project: the BorealTC robot logs, next to the repository.  Only
#: tests read it; without it the tests that need it are skipped with SKIP_NO_BOREALTC.
SHARED = Path(__file__).resolve().parents[1].parent / "shared"
BOREALTC = SHARED / "data" / "borealtc"
SKIP_NO_BOREALTC = f"BorealTC logs absent (expected at {BOREALTC})"


def borealtc_logs() -> list[Path]:
    """The BorealTC log files, sorted; [] when the data folder is absent."""
    return sorted(BOREALTC.glob("*.csv")) if BOREALTC.is_dir() else []


#: Mark for tests that need the BorealTC logs.
needs_borealtc = pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)


@pytest.fixture(scope="session")
def reproduce_run(tmp_path_factory):
    """One `cvtplan reproduce --strict -q` run shared by the reproduction tests:
    ``(out_dir, exit_code, stdout, stderr)``."""
    from ocp.cli import main
    d = tmp_path_factory.mktemp("repro") / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = main(["reproduce", "--out", str(d), "--strict", "-q"])
    return d, rc, stdout.getvalue(), stderr.getvalue()


@pytest.fixture(scope="session")
def out(reproduce_run):
    """The folder of the shared `cvtplan reproduce` run."""
    d, rc, _, _ = reproduce_run
    assert rc in (0, 3), rc  # --strict: 3 when a claim is outside its tolerance
    return d


@pytest.fixture(scope="session")
def doc(out):
    return json.loads((out / "reproduction.json").read_text())


@pytest.fixture(scope="session")
def claims(doc):
    return {c["id"]: c for c in doc["claims"]}

import json
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def out(tmp_path_factory):
    """One `cvtplan reproduce` run shared by the reproduction tests."""
    from ocp.cli import main
    d = tmp_path_factory.mktemp("repro") / "out"
    assert main(["reproduce", "--out", str(d)]) == 0
    return d


@pytest.fixture(scope="session")
def doc(out):
    return json.loads((out / "reproduction.json").read_text())


@pytest.fixture(scope="session")
def claims(doc):
    return {c["id"]: c for c in doc["claims"]}

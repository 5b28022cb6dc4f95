"""The wheel is the product: every package folder and data file of the tree is inside it, under
the one ``cvtplan`` namespace, and the suite runs against that installed package."""
from __future__ import annotations

import fnmatch
import importlib.metadata as md
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import CHECKOUT, CHECKOUT_ENV, OUTSIDE_CWD, imported_from_checkout

PYPROJECT = tomllib.loads((CHECKOUT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: Folders the build never ships (not product code).
NOT_SHIPPED = {"tests", "benchmarks", "examples", "docs", "build", "__pycache__"}


def tree_packages(root: Path = CHECKOUT, package_dir: dict[str, str] | None = None) -> dict[str, Path]:
    """Every importable package of the tree, by its installed name: each folder with an
    ``__init__.py`` below a package-dir root, mapped through ``package-dir``."""
    package_dir = SETUPTOOLS["package-dir"] if package_dir is None else package_dir
    found = {}
    for name, rel in package_dir.items():
        base = root / rel
        for init in base.rglob("__init__.py"):
            folder = init.parent
            if any(p in NOT_SHIPPED or p.startswith(".") for p in folder.relative_to(root).parts):
                continue
            sub = folder.relative_to(base).parts
            found[".".join((name, *sub))] = folder
    # every top-level folder of the checkout that is a package must be mapped somewhere
    for init in root.glob("*/__init__.py"):
        if init.parent.name not in NOT_SHIPPED and not init.parent.name.startswith("."):
            assert any((root / rel).resolve() == init.parent.resolve() for rel in package_dir.values()), \
                f"{init.parent.name}/ is a package but no package-dir entry installs it"
    return found


def data_files(packages: dict[str, Path]) -> dict[str, Path]:
    """Every non-Python file inside a package folder (what the wheel must carry besides code),
    by its path in the wheel."""
    out = {}
    for name, folder in packages.items():
        for f in folder.iterdir():
            if f.is_dir():
                if f.name not in NOT_SHIPPED and not (f / "__init__.py").exists():
                    for g in f.rglob("*"):
                        if g.is_file() and "__pycache__" not in g.parts:
                            out["/".join((*name.split("."), *g.relative_to(folder).parts))] = g
            elif f.suffix not in (".py", ".pyc"):
                out["/".join((*name.split("."), f.name))] = f
    return out


def unlisted(listed: list[str]) -> list[str]:
    """The tree's packages that a package list leaves out."""
    return sorted(set(tree_packages()) - set(listed))


def test_every_package_of_the_tree_is_listed():
    """An explicit package list that cannot forget a folder (the ocp/studies defect)."""
    assert unlisted(SETUPTOOLS["packages"]) == []
    assert sorted(set(SETUPTOOLS["packages"]) - set(tree_packages())) == []
    assert "cvtplan.ocp.studies" in tree_packages()


@pytest.mark.parametrize("dropped", SETUPTOOLS["packages"])
def test_removing_any_package_entry_is_caught(dropped):
    assert unlisted([p for p in SETUPTOOLS["packages"] if p != dropped]) == [dropped]


def test_every_data_file_is_declared_as_package_data():
    patterns = SETUPTOOLS.get("package-data", {})
    for wheel_path in data_files(tree_packages()):
        parts = wheel_path.split("/")
        owners = [(".".join(parts[:i]), "/".join(parts[i:])) for i in range(1, len(parts))]
        assert any(fnmatch.fnmatch(rest, pat) for pkg, rest in owners for pat in patterns.get(pkg, [])), \
            f"{wheel_path} is in the tree but no package-data pattern ships it"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    """The wheel built from a copy of the tree, as `pip install .` builds it."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(CHECKOUT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv*", "build", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"), str(src)],
                       capture_output=True, text=True, timeout=600, cwd=tmp)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = (tmp / "dist").glob("cvtplan-*.whl")
    return zipfile.ZipFile(whl)


def test_the_wheel_holds_every_module_and_data_file(wheel):
    names = set(wheel.namelist())
    packages = tree_packages()
    expected = set(data_files(packages))
    for name, folder in packages.items():
        expected |= {"/".join((*name.split("."), f.name)) for f in folder.glob("*.py")}
    assert sorted(expected - names) == []


def test_the_wheel_installs_nothing_top_level_but_cvtplan(wheel):
    tops = {n.split("/")[0] for n in wheel.namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"cvtplan"}
    entry = next(n for n in wheel.namelist() if n.endswith("entry_points.txt"))
    assert "cvtplan = cvtplan.cli.entry:run" in wheel.read(entry).decode()


def test_the_suite_imports_the_installed_package():
    """What conftest enforces, stated as a test: no cvtplan package comes from the checkout."""
    if __import__("os").environ.get(CHECKOUT_ENV) == "1":
        pytest.skip(f"{CHECKOUT_ENV}=1: testing the checkout on purpose")
    assert imported_from_checkout() == []
    import cvtplan
    assert md.version("cvtplan") == cvtplan.__version__


def test_one_namespace_from_any_folder():
    """From a folder that holds no source: the three subpackages import, and ``models`` does not
    exist as a top-level name (it would collide with other projects and with a user's folders)."""
    ok = subprocess.run([sys.executable, "-c", "import cvtplan.models, cvtplan.ocp, cvtplan.missions, cvtplan.ocp.studies"],
                        cwd=OUTSIDE_CWD, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    for top in ("models", "ocp", "missions"):
        r = subprocess.run([sys.executable, "-c", f"import {top}"], cwd=OUTSIDE_CWD, capture_output=True, text=True)
        assert r.returncode == 1 and "ModuleNotFoundError" in r.stderr, (top, r.stderr)


def test_a_users_models_folder_does_not_shadow_the_physics(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "__init__.py").write_text("raise SystemExit('the user folder was imported')\n")
    r = subprocess.run([sys.executable, "-m", "cvtplan", "design", "-q", "--json", "-"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert '"fixed_gear_ratio"' in r.stdout


def test_the_build_folder_is_ignored():
    """`pip install .` leaves build/ (and *.egg-info) in the tree: git ignores both."""
    if not (CHECKOUT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout")
    for path in ("build/lib/cvtplan/__init__.py", "cvtplan.egg-info/PKG-INFO"):
        r = subprocess.run(["git", "check-ignore", "-q", path], cwd=CHECKOUT)
        assert r.returncode == 0, f"{path} is not ignored"


def test_the_robot_logs_can_live_anywhere(tmp_path):
    """CVTPLAN_BOREALTC_DIR points the tests at the BorealTC logs; the skip message says so."""
    code = "import conftest; print(conftest.BOREALTC); print(conftest.SKIP_NO_BOREALTC)"
    env = {**__import__("os").environ, "CVTPLAN_BOREALTC_DIR": str(tmp_path / "logs")}
    r = subprocess.run([sys.executable, "-c", code], cwd=CHECKOUT / "tests", env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    where, skip = r.stdout.splitlines()
    assert where == str(tmp_path / "logs")
    assert str(tmp_path / "logs") in skip and "CVTPLAN_BOREALTC_DIR" in skip

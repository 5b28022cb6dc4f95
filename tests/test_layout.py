"""The rooms of the package and the directions their imports may take.

``cvtplan.models`` (physics) <- ``cvtplan.missions`` <- the planner core (``cvtplan.ocp``'s own
modules, with ``cvtplan.ocp.solvers``) <- ``cvtplan.ocp.controllers`` <- ``cvtplan.ocp.studies``
<- ``cvtplan.cli``: a room imports only the rooms to its left (and itself).  The map in
``ocp/__init__.py`` names every module there is."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cvtplan import ocp

ROOT = Path(__file__).resolve().parents[1]
OCP = ROOT / "ocp"

#: room -> its source folder and the rooms it may import.
ROOMS = {
    "models": (ROOT / "models", {"models"}),
    "missions": (ROOT / "missions", {"models", "missions"}),
    "core": (OCP, {"models", "missions", "core", "solvers"}),
    "solvers": (OCP / "solvers", {"models", "core", "solvers"}),
    "controllers": (OCP / "controllers", {"models", "missions", "core", "solvers", "controllers"}),
    "studies": (OCP / "studies", {"models", "missions", "core", "solvers", "controllers", "studies"}),
    "cli": (ROOT / "cvtplan" / "cli", set()),   # the top: may import every room
}


def _room_of_module(dotted: str) -> str | None:
    parts = dotted.split(".")
    if parts[0] != "cvtplan" or len(parts) < 2:
        return None
    if parts[1] in ("models", "missions", "cli"):
        return parts[1]
    if parts[1] == "ocp":
        if len(parts) > 2 and parts[2] in ("solvers", "controllers", "studies"):
            return parts[2]
        return "core"
    return None


def _imported_rooms(path: Path) -> dict[str, set[str]]:
    """room -> the modules of that room a file imports (absolute imports: the package uses no
    relative ones, so that a module's imports say where they come from)."""
    out: dict[str, set[str]] = {}
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: relative import from {'.' * node.level}{node.module or ''}"
            names = [f"{node.module}.{a.name}" for a in node.names]
            names = [node.module if _room_of_module(node.module or "") not in (None, "core") or
                     not n.startswith("cvtplan.ocp.") or n.split(".")[2] in ("solvers", "controllers", "studies")
                     else n for n in names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for n in names:
            room = _room_of_module(n or "")
            if room:
                out.setdefault(room, set()).add(n)
    return out


def _files(room: str) -> list[Path]:
    folder, _ = ROOMS[room]
    return sorted(folder.glob("*.py"))


@pytest.mark.parametrize("room", [r for r in ROOMS if r != "cli"])
def test_each_room_imports_only_the_rooms_below_it(room):
    allowed = ROOMS[room][1]
    wrong = {f"{p.relative_to(ROOT)}": sorted(m for r, ms in _imported_rooms(p).items() if r not in allowed for m in ms)
             for p in _files(room)}
    assert {k: v for k, v in wrong.items() if v} == {}


def test_the_command_line_is_one_package():
    """Every command module lives in cvtplan/cli (the mission commands too); none elsewhere."""
    stray = [p.relative_to(ROOT) for p in [*OCP.rglob("*.py"), *(ROOT / "missions").rglob("*.py")]
             if p.stem.endswith("_command") or p.stem.endswith("_commands") or p.stem == "cli"]
    assert stray == []
    assert (ROOT / "cvtplan" / "cli" / "mission_commands.py").exists()


def test_the_layout_map_names_every_module():
    doc = ocp.__doc__
    modules = [p.relative_to(OCP).as_posix() for p in OCP.rglob("*.py") if p.name != "__init__.py"]
    missing = [m for m in modules if f"``{Path(m).name}``" not in doc]
    assert missing == []
    for room in ("ocp/solvers/", "ocp/controllers/", "ocp/studies/", "cvtplan/cli/"):
        assert room in doc


def test_the_check_sees_an_upward_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from cvtplan.cli.sweep_command import format_progress\nfrom cvtplan.ocp import output\n"
                 "import cvtplan.ocp.controllers.mpc\nfrom cvtplan.ocp.studies import check\n")
    rooms = _imported_rooms(f)
    assert set(rooms) == {"cli", "core", "controllers", "studies"}
    g = tmp_path / "y.py"
    g.write_text("from ..plan import plan\n")
    with pytest.raises(AssertionError, match="relative import"):
        _imported_rooms(g)


# --------------------------------------------------------------------- private names
#: The package folders and their dotted names.
PACKAGES = {"models": ROOT / "models", "missions": ROOT / "missions", "ocp": OCP,
            "cli": ROOT / "cvtplan" / "cli"}


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _dotted(path: Path) -> str:
    """The module's dotted name: models/x.py -> cvtplan.models.x, cvtplan/cli/x.py -> cvtplan.cli.x."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] != "cvtplan":
        parts.insert(0, "cvtplan")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _foreign_private_names(path: Path, module: str | None = None) -> list[str]:
    """Uses in ``path`` of another module's private name: ``from X import _y``, ``M._y`` with
    ``M`` bound by an import, and imports through a private module (``X._m``) from outside the
    package that holds it.  Dunder names and a package's own private modules are allowed; the
    standard library's and other projects' names are theirs to document (``os._exit``)."""
    module = module or _dotted(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]

    def outside(dotted: str) -> str | None:
        """The first private component of ``dotted`` whose package ``module`` is not in."""
        parts = dotted.split(".")
        for i, part in enumerate(parts):
            owner = ".".join(parts[:i])
            if _private(part) and not (package == owner or package.startswith(owner + ".")):
                return ".".join(parts[:i + 1])
        return None

    found, bound = [], set()   # bound: the names cvtplan's imports bind in the file
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cvtplan"):
            for a in node.names:
                bound.add(a.asname or a.name)
                where = outside(f"{node.module}.{a.name}")
                if where:
                    found.append(f"line {node.lineno}: from {node.module} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if not a.name.startswith("cvtplan"):
                    continue
                bound.add(a.asname or a.name.split(".")[0])
                if outside(a.name):
                    found.append(f"line {node.lineno}: import {a.name}")
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in bound:
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
    return found


def test_no_module_takes_another_modules_private_names():
    wrong = {}
    for folder in PACKAGES.values():
        for p in sorted(folder.rglob("*.py")):
            bad = _foreign_private_names(p)
            if bad:
                wrong[str(p.relative_to(ROOT))] = bad
    assert wrong == {}


def test_the_private_name_check_sees_each_form(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from cvtplan.ocp.formulation.transcription import _scatter, build_nlp\n"
                 "from cvtplan.ocp.studies import check as CK\n"
                 "import cvtplan.parameters.params\n"
                 "from cvtplan.models._backend import Value\n"
                 "from cvtplan.models import _backend\n"
                 "from cvtplan.ocp import output as _io\nimport os\n"
                 "CK._number(1)\nos._exit\nCK.__name__\ncvtplan.models.params._toml_value(1)\n_io.write\n"
                 "class A:\n    def f(self):\n        return self._x, A._y\n")
    found = _foreign_private_names(f, "cvtplan.ocp.studies.x")
    assert [s.split(":", 1)[1].strip() for s in found] == [
        "from cvtplan.ocp.formulation.transcription import _scatter",
        "from cvtplan.models._backend import Value",
        "from cvtplan.models import _backend",
        "CK._number", "cvtplan.parameters.params._toml_value"]
    # inside its own package, a private module is the package's own
    inside = tmp_path / "y.py"
    inside.write_text("from cvtplan.models import _backend as B\nfrom cvtplan.models._backend import Value\n")
    assert _foreign_private_names(inside, "cvtplan.models.motor") == []


# --------------------------------------------------------------------- tests: public names only
TESTS = ROOT / "tests"

#: Test files allowed to reach into private names for now: the interior-point and derivative
#: tests that are being rewritten on another branch.  To be emptied once that is merged.
PRIVATE_ALLOWED_TESTS = {"test_interior.py", "test_interior_problems.py", "test_derivatives.py"}


def _private_by_string(path: Path) -> list[str]:
    """Private names of cvtplan modules reached by a string: ``setattr(M, "_x", ...)``,
    ``monkeypatch.setattr(M, "_x", ...)``, ``getattr``/``hasattr``/``delattr`` likewise, with
    ``M`` bound by a cvtplan import; and dotted strings ``"cvtplan.m._x"`` (monkeypatch's
    string form)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bound = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cvtplan"):
            bound.update(a.asname or a.name for a in node.names)
        elif isinstance(node, ast.Import):
            bound.update(a.asname or a.name.split(".")[0] for a in node.names if a.name.startswith("cvtplan"))
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        fn = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
        target = node.args[0]
        if (fn in ("setattr", "delattr") and isinstance(target, ast.Constant) and isinstance(target.value, str)
                and target.value.startswith("cvtplan.") and any(map(_private, target.value.split(".")))):
            found.append(f"line {node.lineno}: {target.value!r}")
        if len(node.args) < 2:
            continue
        name = node.args[1]
        root = target
        while isinstance(root, ast.Attribute):
            root = root.value
        if (fn in ("setattr", "getattr", "hasattr", "delattr") and isinstance(root, ast.Name)
                and root.id in bound and isinstance(name, ast.Constant) and isinstance(name.value, str)
                and _private(name.value)):
            found.append(f"line {node.lineno}: {fn}({ast.unparse(target)}, {name.value!r})")
    return found


def _test_private_reaches(path: Path) -> list[str]:
    return _foreign_private_names(path, f"tests.{path.stem}") + _private_by_string(path)


def test_tests_use_public_names_only():
    """The tests use what a user can use: no ``module._name`` of cvtplan, no import of a
    private name or through a private module, no ``setattr(module, "_name")`` (a name a test
    needs is made public in the source, or the behaviour is tested through the public one)."""
    wrong = {p.name: _test_private_reaches(p) for p in sorted(TESTS.glob("*.py"))
             if p.name not in PRIVATE_ALLOWED_TESTS}
    assert {k: v for k, v in wrong.items() if v} == {}
    assert all((TESTS / name).is_file() for name in PRIVATE_ALLOWED_TESTS), "allow-list names a missing file"


def test_the_test_check_sees_each_form(tmp_path):
    f = tmp_path / "test_x.py"
    f.write_text("import cvtplan.ocp.verification.dp as DP\nfrom cvtplan.ocp.solvers import solve\n"
                 "from cvtplan.missions._table import read_table\nfrom cvtplan.cli.main import _one_line\n"
                 "import os, argparse\n"
                 "def test(monkeypatch):\n"
                 "    solve._Progress.eval\n    DP.FIXED_BYTES\n    os._exit\n    argparse._SubParsersAction\n"
                 "    monkeypatch.setattr(DP, '_CHUNK_POINTS', 1)\n    monkeypatch.setattr(DP, 'CHUNK_POINTS', 1)\n"
                 "    getattr(solve.SolverOptions, '_x')\n    monkeypatch.setattr('cvtplan.ocp.verification.dp._f', 1)\n"
                 "    monkeypatch.setattr(os, '_exit', 1)\n    self_made._private_of_a_local\n")
    found = [s.split(":", 1)[1].strip() for s in _test_private_reaches(f)]
    assert found == ["from cvtplan.missions._table import read_table", "from cvtplan.cli.main import _one_line",
                     "solve._Progress", "setattr(DP, '_CHUNK_POINTS')", "getattr(solve.SolverOptions, '_x')",
                     "'cvtplan.ocp.verification.dp._f'"], found

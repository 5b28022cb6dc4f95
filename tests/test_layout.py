"""The rooms of the package and the directions their imports may take.

From the ground up: ``cvtplan.messages`` (errors and the words of messages) <-
``cvtplan.runtime`` (signals, progress, files) <- ``cvtplan.models`` (the physics) with
``cvtplan.parameters`` (the parameter sets it is given) <- ``cvtplan.missions`` <- the planner
core: ``ocp/options.py``, ``ocp/formulation/``, ``ocp/solvers/``, ``ocp/verification/``,
``ocp/outputs/``, ``ocp/plan.py``, ``ocp/routes/`` <- ``ocp/controllers/`` <- ``ocp/studies/``
<- ``cvtplan/cli/``: a room imports only the rooms to its left (and itself).  The physics and
its parameters share a floor: the parameters are validated against the terrain table and the
efficiency models of ``models/terrain.py`` and ``models/transmission.py`` (and only those), and
the sizing and the resolution of a configuration take parameter sets.  No module imports
another that imports it back (:func:`cycles`, over every import but ``if TYPE_CHECKING:``).
The map in ``ocp/__init__.py`` names every module there is."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cvtplan import ocp

ROOT = Path(__file__).resolve().parents[1]
OCP = ROOT / "ocp"

#: The product's top-level folders (and cvtplan/ itself) and the package each installs as.
TOP = {"cvtplan": "cvtplan", "messages": "cvtplan.messages", "runtime": "cvtplan.runtime",
       "models": "cvtplan.models", "parameters": "cvtplan.parameters", "missions": "cvtplan.missions",
       "ocp": "cvtplan.ocp"}

#: The rooms, from the ground up: room -> the rooms it may import (itself included).
ORDER = ["messages", "runtime", "models", "parameters", "missions", "options", "formulation", "solvers",
         "verification", "outputs", "planner", "routes", "controllers", "studies", "cli"]
ALLOWED = {room: set(ORDER[:i + 1]) for i, room in enumerate(ORDER)}
ALLOWED["models"] = {"messages", "models", "parameters"}     # the physics: no files, no progress
ALLOWED["options"] = {"messages", "runtime", "options"}     # light: the command line's parser reads it
ALLOWED["formulation"] = {"messages", "models", "parameters", "missions", "options", "formulation"}
ALLOWED["solvers"] = {"messages", "options", "formulation", "solvers"}
ALLOWED["verification"] = {"messages", "models", "parameters", "missions", "options", "formulation",
                           "verification"}
#: The modules of the physics the parameters may read (the terrain table, the efficiency models).
PHYSICS_READ_BY_PARAMETERS = {"cvtplan.models.terrain", "cvtplan.models.transmission"}


def product_modules() -> dict[str, Path]:
    """Every module of the product by its dotted name (a package by its ``__init__.py``)."""
    out = {}
    for top, package in TOP.items():
        for p in sorted((ROOT / top).rglob("*.py")):
            parts = list(p.relative_to(ROOT / top).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = p
    return out


MODULES = product_modules()


def room_of(dotted: str) -> str | None:
    """The room of a dotted module name (None: not the product's, or cvtplan's own API)."""
    parts = dotted.split(".")
    if parts[0] != "cvtplan" or len(parts) < 2:
        return None
    if parts[1] in ("messages", "runtime", "models", "parameters", "missions", "cli"):
        return parts[1]
    if parts[1] == "ocp":
        if len(parts) > 2 and parts[2] in ("formulation", "solvers", "verification", "outputs", "routes",
                                           "controllers", "studies"):
            return parts[2]
        if len(parts) > 2 and parts[2] == "options":
            return "options"
        return "planner"
    return None


def _type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def imports(path: Path, modules: dict[str, Path] | None = None, type_checking: bool = True) -> set[str]:
    """The cvtplan modules a file imports (lazy imports inside functions included; those under
    ``if TYPE_CHECKING:`` only with ``type_checking``): ``from P import m`` names module
    ``P.m`` when that is a module, else ``P``.  The package uses no relative imports, so that a
    module's imports say where they come from."""
    modules = MODULES if modules is None else modules
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if not type_checking and _type_checking(node):
            return
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: relative import from {'.' * node.level}{node.module or ''}"
            for a in node.names:
                full = f"{node.module}.{a.name}"
                found.add(full if full in modules else node.module or "")
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    return {m for m in found if m.startswith("cvtplan")}


def _imported_rooms(path: Path) -> dict[str, set[str]]:
    """room -> the modules of that room a file imports."""
    out: dict[str, set[str]] = {}
    for m in imports(path):
        room = room_of(m)
        if room:
            out.setdefault(room, set()).add(m)
    return out


def _files(room: str) -> list[Path]:
    return [p for m, p in MODULES.items() if room_of(m) == room]


@pytest.mark.parametrize("room", [r for r in ORDER if r != "cli"])
def test_each_room_imports_only_the_rooms_below_it(room):
    allowed = ALLOWED[room]
    wrong = {f"{p.relative_to(ROOT)}": sorted(m for r, ms in _imported_rooms(p).items() if r not in allowed for m in ms)
             for p in _files(room)}
    assert {k: v for k, v in wrong.items() if v} == {}


def test_the_physics_reads_no_files_parameters_or_progress_but_through_their_rooms():
    """models/ holds the equations: no module of it imports the file readers or the progress
    and signal machinery (cvtplan.runtime) at all, and parameters only from cvtplan.parameters;
    the parameters read of the physics only the terrain table and the efficiency models, which
    import no parameters but for their type hints (so that the two share a floor, not a circle)."""
    physics = {m: p for m, p in MODULES.items() if room_of(m) == "models"}
    assert set(physics) >= {f"cvtplan.models.{m}" for m in ("terrain", "transmission", "motor", "battery",
                                                            "powertrain", "sizing", "design")}
    assert not any(n in physics for n in ("cvtplan.models.params", "cvtplan.models.files",
                                          "cvtplan.models.interrupts", "cvtplan.models.schema"))
    for m, p in physics.items():
        assert {room_of(d) for d in imports(p)} <= {"messages", "models", "parameters"}, m
        text = p.read_text(encoding="utf-8")
        for word in ("open(", "read_text(", "read_bytes(", "print(", "sys.stderr"):
            assert word not in text, f"{m}: {word}"
    reads = {d for m, p in MODULES.items() if room_of(m) == "parameters" for d in imports(p)
             if room_of(d) == "models"}
    assert reads <= PHYSICS_READ_BY_PARAMETERS, reads
    for m in PHYSICS_READ_BY_PARAMETERS:
        assert not {d for d in imports(MODULES[m], type_checking=False) if room_of(d) == "parameters"}, m


def test_progress_is_injected():
    """The planner, the solvers, the controllers and the studies never print progress: they
    call the ``progress`` callback they are given.  Only the command line and cvtplan's
    Python interface name the printer, ``cvtplan.runtime.interrupts.say`` (and a route's
    options, whose clipped-limit warnings go to stderr by default)."""
    allowed = {"cvtplan._api", "cvtplan.ocp.routes.route", "cvtplan.runtime.interrupts"}
    users = []
    for m, p in MODULES.items():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr in ("say", "final_line")
                    and isinstance(node.value, ast.Name) and node.value.id == "interrupts") or \
                    (isinstance(node, ast.ImportFrom) and node.module == "cvtplan.runtime.interrupts"
                     and any(a.name in ("say", "final_line") for a in node.names)):
                users.append(m)
                break
    assert sorted(u for u in users if u not in allowed and room_of(u) != "cli") == []
    assert {"cvtplan.ocp.solvers.solve", "cvtplan.ocp.plan", "cvtplan.ocp.controllers.mpc"} & set(users) == set()


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph`` (module -> the modules it imports): its strongly
    connected components of more than one module, and the modules that import themselves
    (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1 or v in graph.get(v, ()):
                    found.append(sorted(comp))
    return found


def import_graph(modules: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """module -> the product modules it imports at run time (``if TYPE_CHECKING:`` left out;
    importing a package's module is not importing the package's ``__init__``)."""
    modules = MODULES if modules is None else modules
    return {m: {d for d in imports(p, modules, type_checking=False) if d in modules and d != m}
            for m, p in modules.items()}


def test_no_import_circles():
    assert cycles(import_graph()) == []


def test_the_cycle_check_sees_a_circle(tmp_path):
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    # through a lazy import inside a function, but not through a TYPE_CHECKING one
    (tmp_path / "x.py").write_text("def f():\n    from cvtplan.pkg import y\n")
    (tmp_path / "y.py").write_text("from cvtplan.pkg.x import f\n")
    (tmp_path / "z.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                   "    from cvtplan.pkg import y\n")
    (tmp_path / "w.py").write_text("from cvtplan.pkg import z\n")
    mods = {f"cvtplan.pkg.{n}": tmp_path / f"{n}.py" for n in "xyzw"}
    assert cycles(import_graph(mods)) == [["cvtplan.pkg.x", "cvtplan.pkg.y"]]


def test_the_command_line_is_one_package():
    """Every command module lives in cvtplan/cli (the mission commands too); none elsewhere."""
    stray = [p.relative_to(ROOT) for m, p in MODULES.items() if not m.startswith("cvtplan.cli")
             and (p.stem.endswith("_command") or p.stem.endswith("_commands") or p.stem == "cli")]
    assert stray == []
    assert (ROOT / "cvtplan" / "cli" / "mission_commands.py").exists()


def test_the_layout_map_names_every_module():
    doc = ocp.__doc__
    modules = [p.relative_to(OCP).as_posix() for p in OCP.rglob("*.py") if p.name != "__init__.py"]
    missing = [m for m in modules if f"``{Path(m).name}``" not in doc]
    assert missing == []
    for room in ("ocp/formulation/", "ocp/solvers/", "ocp/verification/", "ocp/outputs/", "ocp/routes/",
                 "ocp/controllers/", "ocp/studies/", "cvtplan/cli/", "cvtplan.messages", "cvtplan.runtime",
                 "cvtplan.models", "cvtplan.parameters"):
        assert room in doc


def test_every_room_is_placed():
    """Every product module has a room (cvtplan's own API and entry modules aside), and the
    order names every room once."""
    assert len(ORDER) == len(set(ORDER)) and set(ALLOWED) == set(ORDER)
    placed = {room_of(m) for m in MODULES}
    assert placed - {None} == set(ORDER)
    assert sorted(m for m in MODULES if room_of(m) is None) == [
        "cvtplan", "cvtplan.__main__", "cvtplan._api", "cvtplan._version"]


def test_the_check_sees_an_upward_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from cvtplan.cli.sweep_command import format_progress\nfrom cvtplan.ocp.outputs import output\n"
                 "import cvtplan.ocp.controllers.mpc\nfrom cvtplan.ocp.studies import check\n"
                 "from cvtplan.ocp import plan\nfrom cvtplan.ocp.options import PlanOptions\n"
                 "def f():\n    from cvtplan.runtime import interrupts\n")
    rooms = _imported_rooms(f)
    assert set(rooms) == {"cli", "outputs", "controllers", "studies", "planner", "options", "runtime"}
    g = tmp_path / "y.py"
    g.write_text("from ..plan import plan\n")
    with pytest.raises(AssertionError, match="relative import"):
        _imported_rooms(g)


# --------------------------------------------------------------------- private names
#: The package folders and their dotted names.
PACKAGES = {"messages": ROOT / "messages", "runtime": ROOT / "runtime", "models": ROOT / "models",
            "parameters": ROOT / "parameters", "missions": ROOT / "missions", "ocp": OCP,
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
                 "CK._number(1)\nos._exit\nCK.__name__\ncvtplan.parameters.params._toml_value(1)\n_io.write\n"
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

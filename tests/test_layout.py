"""The layout of ocp/: the studies are library code (they import no command-line module), and
the map in ocp/__init__.py names every module there is."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cvtplan import ocp

ROOT = Path(__file__).resolve().parents[1]
OCP = ROOT / "ocp"
CLI_MODULES = {"cli", "core_commands", *(p.stem for p in OCP.glob("*_command.py"))}


def _imported(path: Path) -> set[str]:
    """The ocp modules a file imports (absolute ``cvtplan.ocp.x`` or relative ``..x`` / ``.x``)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            base = (node.module or "").split(".")
            if node.level == 0 and base[:2] != ["cvtplan", "ocp"]:
                continue
            parts = base[2:] if node.level == 0 else base
            names.update(p for p in parts if p)
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("cvtplan.ocp."):
                    names.update(a.name.split(".")[2:])
    return names


@pytest.mark.parametrize("path", sorted((OCP / "studies").glob("*.py")), ids=lambda p: p.name)
def test_the_studies_import_no_command_line_module(path):
    assert not (_imported(path) & CLI_MODULES), f"{path.name} imports {_imported(path) & CLI_MODULES}"


def test_the_layout_map_names_every_module():
    doc = ocp.__doc__
    modules = [p.name for p in [*OCP.glob("*.py"), *(OCP / "studies").glob("*.py")] if p.name != "__init__.py"]
    missing = [m for m in modules if f"``{m}``" not in doc]
    assert missing == []
    assert "ocp/studies/" in doc


def test_the_check_sees_a_cli_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("from ..sweep_command import format_progress\nfrom .. import _io\nimport cvtplan.ocp.cli\n")
    assert _imported(f) & CLI_MODULES == {"sweep_command", "cli"}

"""The documentation in docs/ and examples/ stays true to the code and stands alone."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from models import params as P
from models import schema

ROOT = Path(__file__).resolve().parents[1]
REGENERATE = "python -m models.schema docs/parameters.md examples/robot.toml"


def test_parameters_md_is_generated_from_the_code():
    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    assert text == schema.parameters_markdown(), f"docs/parameters.md drifted: run `{REGENERATE}`"


def test_robot_toml_is_generated_from_the_code():
    text = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8")
    assert text == schema.template_toml(), f"examples/robot.toml drifted: run `{REGENERATE}`"


def test_robot_toml_reads_back_to_the_paper_preset():
    assert P.load(ROOT / "examples" / "robot.toml") == P.paper_preset()


def _documented_keys() -> set[str]:
    """Every `section.key` given a row in docs/parameters.md (rows are `| \\`key\\` | ...`)."""
    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    found, section = set(), None
    for line in text.splitlines():
        m = re.match(r"## `\[(\w+)\]`", line)
        if m:
            section = m.group(1)
        m = re.match(r"\| `(\w+)` \|", line)
        if m and section is not None:
            found.add(f"{section}.{m.group(1)}")
    return found


def test_every_parameter_key_is_documented_with_its_range():
    # an independent walk over the dataclasses, not schema.keys()
    expected = {f"{s}.{f}" for s, cls in P.SECTIONS.items() for f in cls.__dataclass_fields__}
    assert _documented_keys() == expected
    text = (ROOT / "docs" / "parameters.md").read_text(encoding="utf-8")
    for dotted, rng in P.RANGES.items():
        assert f"| `{dotted.split('.')[1]}` | {rng.unit or '-'} | {rng.describe()} |" in text, dotted
    assert "an integer >= 1 and <= 100000" in text  # battery.count, from INT_RANGES


def test_every_key_in_the_template_is_explained():
    lines = (ROOT / "examples" / "robot.toml").read_text(encoding="utf-8").splitlines()
    for k, line in enumerate(lines):
        m = re.match(r"#? ?(\w+) = ", line)
        if m and not line.startswith("#   "):
            assert lines[k - 1].startswith("#   unit: ") and "accepted: " in lines[k - 1] \
                and "default: " in lines[k - 1], line


#: What the product may not point at: the outside contract and notes a user never has.
FORBIDDEN = re.compile(r"\.\./shared|INTERFACE|ERRATA|PERFORMANCE\.md|STYLE\.md")


def _product_files():
    yield ROOT / "README.md"
    for folder in ("docs", "models", "ocp", "missions", "examples", "cvtplan"):
        for p in sorted((ROOT / folder).rglob("*")):
            if p.is_file() and p.suffix in (".py", ".md", ".toml", ".csv", ".txt"):
                yield p


def test_the_product_stands_alone():
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()}"
            for p in _product_files()
            for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
            if FORBIDDEN.search(line)]
    assert hits == []


def test_relative_links_in_docs_resolve():
    for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", p.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            assert (p.parent / target).exists(), f"{p.relative_to(ROOT)}: broken link {target}"


def _section(doc: str, heading: str) -> str:
    text = (ROOT / "docs" / doc).read_text(encoding="utf-8")
    start = text.index(heading)
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


@pytest.mark.parametrize("command,heading", [("curves", "## `curves --json`"),
                                             ("design", "## `design --json`")])
def test_outputs_md_names_every_key_of_the_json(tmp_path, command, heading):
    js = tmp_path / "out.json"
    extra = ["--speeds", "0.1,1"] if command == "curves" else []
    subprocess.run([sys.executable, "-m", "ocp.cli", command, "--json", str(js), *extra],
                   cwd=ROOT, check=True, capture_output=True)
    doc = json.loads(js.read_text())
    section = _section("outputs.md", heading)
    keys = set(doc) | {k for name in ("direct", "cvt") for k in doc[name]}
    if command == "design":
        keys |= set(doc["settings"]) | set(doc["direct"]["sizing"])
    missing = sorted(k for k in keys if f'"{k}"' not in section)
    assert missing == []

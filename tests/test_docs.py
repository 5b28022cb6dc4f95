"""The documentation in docs/ and examples/ stays true to the code and stands alone."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import OUTSIDE_CWD  # a working directory outside the checkout

from cvtplan.models import params as P
from cvtplan.models import schema

ROOT = Path(__file__).resolve().parents[1]
REGENERATE = "python -m cvtplan.models.schema docs/parameters.md examples/robot.toml"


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
    subprocess.run([sys.executable, "-m", "cvtplan.cli.main", command, "--json", str(js), *extra],
                   cwd=OUTSIDE_CWD, check=True, capture_output=True)
    doc = json.loads(js.read_text())
    section = _section("outputs.md", heading)
    keys = set(doc) | {k for name in ("direct", "cvt") for k in doc[name]}
    if command == "design":
        keys |= set(doc["settings"]) | set(doc["direct"]["sizing"])
    missing = sorted(k for k in keys if f'"{k}"' not in section)
    assert missing == []


def _readme_python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_python_example_runs_verbatim(tmp_path, monkeypatch, capsys):
    blocks = _readme_python_blocks()
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    res = namespace["res"]
    assert (tmp_path / "plan.png").stat().st_size > 1000
    # the printed energy and saving are the plan's own, and both robots were sampled on t
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{res.battery_energy_J} {res.saving_percent}"
    assert len(namespace["s"]["cvt"]["cvt_ratio"]) == 11
    assert 0 < res.saving_percent < 100


def test_import_cvtplan_is_light_and_versioned():
    code = ("import sys, cvtplan; print(cvtplan.__version__); "
            "print(sorted(m for m in ('casadi', 'matplotlib', 'numpy', 'ocp') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=OUTSIDE_CWD, check=True, capture_output=True,
                         text=True).stdout.splitlines()
    import tomllib
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert pyproject["project"]["dynamic"] == ["version"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"]["attr"] == "cvtplan._version.__version__"
    assert re.fullmatch(r"\d+\.\d+\.\d+", out[0]) and out[1] == "[]"
    assert "cvtplan" in pyproject["tool"]["setuptools"]["packages"]


def test_python_m_cvtplan_runs_the_cli():
    r = subprocess.run([sys.executable, "-m", "cvtplan", "missions"], cwd=OUTSIDE_CWD, capture_output=True, text=True)
    assert r.returncode == 0 and "eod-paper" in r.stdout


def test_facade_names_are_the_implementation():
    import cvtplan
    import cvtplan.ocp.plan
    import cvtplan.ocp.result
    from cvtplan import missions, ocp
    # cvtplan.plan is the command's call (a name, a path or a Mission; docs/python.md), over ocp.plan.plan
    assert cvtplan.PlanOptions is ocp.plan.PlanOptions and cvtplan.PlanResult is ocp.result.PlanResult
    assert cvtplan.load_mission is missions.load_mission and cvtplan.Mission is missions.Mission
    assert cvtplan.paper_preset() == P.paper_preset()
    assert set(cvtplan.__all__) <= set(dir(cvtplan))
    with pytest.raises(AttributeError):
        cvtplan.not_a_name  # noqa: B018


def test_facade_studies_against_the_models(tmp_path):
    import cvtplan
    robots = cvtplan.design()
    assert abs(robots["direct"].fixed_gear_ratio - 27) / 27 < 0.05  # Table III, within 5 %
    c = cvtplan.curves(speeds_m_s=[0.3])
    cfg = robots["direct"]
    # direct drive at 0.3 m/s: the battery power is n V I + P_acc with V = K w + Ra I (eqs. 9, 12)
    i = c.direct["motor_current_A"][0]
    w = 0.3 * cfg.fixed_gear_ratio / cfg.robot.wheel_radius_m
    v = cfg.motor.motor_constant_Nm_per_A * w + cfg.motor.armature_resistance_ohm * i
    assert i > 0 and c.direct["motor_speed_rad_s"][0] == pytest.approx(w, rel=1e-14)
    assert c.direct["battery_power_W"][0] == pytest.approx(cfg.robot.motor_count * v * i, rel=1e-12)
    cfg_file = tmp_path / "check.toml"
    cfg_file.write_text('[[requirement]]\nquantity = "mass_kg"\nrobot = "direct"\nmax = 1e6\n'
                        '[[requirement]]\nquantity = "mass_kg"\nrobot = "direct"\nmax = 1.0\n')
    doc = cvtplan.check(cfg_file)
    assert [r["pass"] for r in doc["requirements"]] == [True, False] and doc["all_pass"] is False
    assert doc["requirements"][0]["value"] == pytest.approx(cfg.mass_kg, rel=1e-12)


def test_outputs_md_names_every_key_of_plan_json(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n")
    js = tmp_path / "plan.json"
    subprocess.run([sys.executable, "-m", "cvtplan.cli.main", "plan", str(m), "--json", str(js), "--endurance", "-q"],
                   cwd=OUTSIDE_CWD, check=True, capture_output=True)
    doc = json.loads(js.read_text())
    section = _section("outputs.md", "## `plan --json` and `plan.json`")
    keys = (set(doc) | set(doc["mission"]) | set(doc["solver"])
            | {k for name in ("direct", "cvt") for k in doc[name]}
            | {k for name in ("direct", "cvt") for k in doc["endurance"][name]})
    missing = sorted(k for k in keys if f'"{k}"' not in section and f"`{k}`" not in section)
    assert missing == []


def test_facade_sensitivity_against_re_solved_plans(tmp_path):
    """d E / d(accessory power) by the envelope theorem against a central difference of two
    re-solved plans (an independent route: no Lagrangian)."""
    import cvtplan
    m = tmp_path / "m.csv"
    m.write_text("time_s,speed_m_s\n0,0\n5,0.5\n10,0.5\n15,0\n")
    mission = cvtplan.load_mission(m)
    base = cvtplan.paper_preset().with_values({"robot.accessory_power_W": 5.0})
    res = cvtplan.plan(mission, base)
    d = cvtplan.sensitivity(res, names=["robot.accessory_power_W"])["robot.accessory_power_W"]
    h = 0.5
    e = [cvtplan.plan(mission, base.with_values({"robot.accessory_power_W": 5.0 + s})).battery_energy_J
         for s in (-h, h)]
    assert d == pytest.approx((e[1] - e[0]) / (2 * h), rel=1e-3)
    assert d > mission.duration_s * 0.5  # at least half a joule per watt-second: the load is paid for


def test_every_measured_figure_says_when_and_where_it_was_measured():
    """A speed or timing figure in the README or docs either comes from a script that a test
    or benchmark regenerates, or says the date and machine it was measured on: every paragraph
    that quotes a benchmark's result (a ratio "N.Nx" / "N times", or milliseconds) names the
    date (YYYY-MM-DD) and the machine."""
    texts = {"README.md": (ROOT / "README.md").read_text(encoding="utf-8")}
    texts |= {f"docs/{p.name}": p.read_text(encoding="utf-8") for p in sorted((ROOT / "docs").glob("*.md"))}
    figure = re.compile(r"\b\d+(\.\d+)?( ?x\b| times (faster|slower)| ms\b)")
    missing = []
    for name, text in texts.items():
        for para in re.split(r"\n\s*\n", text):
            if para.lstrip().startswith(("|", "```", "    ")) or not figure.search(para):
                continue
            if "bench" not in para and "faster" not in para and "slower" not in para:
                continue
            if not (re.search(r"20\d\d-\d\d-\d\d", para) and re.search(r"machine|VM", para)):
                missing.append(f"{name}: {para.strip()[:100]}")
    assert missing == []

"""The documentation in docs/ and examples/ stays true to the code and stands alone."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import OUTSIDE_CWD  # a working directory outside the checkout

from cvtplan.parameters import params as P
from cvtplan.parameters import schema

ROOT = Path(__file__).resolve().parents[1]
REGENERATE = "python -m cvtplan.parameters.schema docs/parameters.md examples/robot.toml"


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
    import cvtplan.ocp.outputs.result
    import cvtplan.ocp.plan
    from cvtplan import missions, ocp
    # cvtplan.plan is the command's call (a name, a path or a Mission; docs/python.md), over ocp.plan.plan
    assert cvtplan.PlanOptions is ocp.options.PlanOptions and cvtplan.PlanResult is ocp.outputs.result.PlanResult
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


# ------------------------------------------------------------------------ docs that run
# Every fenced block of README.md and docs/*.md carries a language.  `bash`, `console` (a
# transcript: the `$ ` lines are the commands) and `python` blocks are run by
# test_snippet_runs, as a reader would run them, in a fresh folder holding a copy of
# examples/ and an empty docs/ (the checkout's layout); the other languages are data (toml,
# csv, c, text).  An HTML comment on the line before a block steers the run (docs/README.md,
# "Docs that run"):  <!-- snippet: install | setup=NAME[,NAME] | continues | slow |
#                                  smaller='OLD=>NEW' | needs=MODULE -->
RUN_LANGUAGES = ("bash", "console", "python")
DATA_LANGUAGES = ("toml", "csv", "c", "text", "json")
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```$", flags=re.S | re.M)
_DIRECTIVE = re.compile(r"<!-- snippet: (.*?) -->\s*$")


def _doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


class Snippet:
    def __init__(self, doc: Path, line: int, language: str, text: str, directive: str, before: str):
        import shlex
        self.doc, self.line, self.language, self.text, self.before = doc, line, language, text, before
        self.options: dict[str, str] = {}
        for word in shlex.split(directive):
            key, _, value = word.partition("=")
            self.options[key] = value
        self.id = f"{doc.relative_to(ROOT)}:{line}"

    def commands(self) -> list[str]:
        """The shell commands: logical lines (a trailing backslash continues), comments kept;
        for a transcript only the `$ ` lines and their continuations."""
        out, current, prompt = [], "", self.language == "console"
        for raw in self.text.splitlines():
            if not current:
                if prompt:
                    if not raw.startswith("$ "):
                        continue
                    raw = raw[2:]
                if not raw.strip() or raw.lstrip().startswith("#"):
                    continue
            current += raw.rstrip("\\").rstrip() + " " if raw.rstrip().endswith("\\") else raw
            if not raw.rstrip().endswith("\\"):
                out.append(current)
                current = ""
        return out


def doc_snippets() -> list[Snippet]:
    found = []
    for doc in _doc_files():
        text = doc.read_text(encoding="utf-8")
        previous_end = 0
        for m in _FENCE.finditer(text):
            head = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
            d = _DIRECTIVE.match(head)
            found.append(Snippet(doc, text[:m.start()].count("\n") + 1, m.group(1), m.group(2),
                                 d.group(1) if d else "", text[previous_end:m.start()]))
            previous_end = m.end()
    return found


def _runnable() -> list:
    params = []
    for s in doc_snippets():
        if s.language in RUN_LANGUAGES and "install" not in s.options:
            marks = [pytest.mark.slow] if "slow" in s.options else []
            params.append(pytest.param(s, id=s.id, marks=marks))
    return params


def test_every_code_block_says_its_language_and_none_is_indented():
    untagged = [s.id for s in doc_snippets() if s.language not in RUN_LANGUAGES + DATA_LANGUAGES]
    assert untagged == [], "tag each fenced block: bash/console/python are run, toml/csv/c/text/json are data"
    indented = []
    for doc in _doc_files():
        lines = doc.read_text(encoding="utf-8").splitlines()
        fenced = False
        for k, line in enumerate(lines):
            fenced ^= line.startswith("```")
            if not fenced and k and not lines[k - 1].strip() and re.match(r" {4,}(\$ |cvtplan |python|pip |import |from )", line) \
                    and not re.match(r"\s*([-*+]|\d+\.) ", lines[max(k - 2, 0)]):
                indented.append(f"{doc.relative_to(ROOT)}:{k + 1}: {line.strip()}")
    assert indented == [], "an indented code block is not run: fence it as ```bash"


def test_every_toml_block_parses():
    import tomllib
    for s in doc_snippets():
        if s.language == "toml":
            try:
                tomllib.loads(s.text)
            except tomllib.TOMLDecodeError as e:
                pytest.fail(f"{s.id}: {e}")


def test_every_snippet_directive_is_known():
    known = {"install", "setup", "continues", "slow", "smaller", "needs"}
    for s in doc_snippets():
        assert set(s.options) <= known, f"{s.id}: {sorted(set(s.options) - known)}"
        for name in filter(None, s.options.get("setup", "").split(",")):
            assert name in SETUPS, f"{s.id}: unknown setup {name!r}"
        if "smaller" in s.options:   # a smaller input only where the doc says so to the reader
            assert "docs test" in " ".join(s.before.split()), f"{s.id}: say in the text before it what the docs test runs instead"


def test_install_snippets_name_what_exists():
    """Snippets that install (venv, pip) are checked, not run: shell syntax, every extra of
    `pip install '.[X]'` in pyproject.toml, every `cvtplan ...` a command line the parser
    takes."""
    import shlex
    import tomllib

    from cvtplan.cli.main import build_parser
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    checked = 0
    for s in doc_snippets():
        if "install" not in s.options:
            continue
        subprocess.run(["bash", "-n", "-c", s.text], check=True)
        for command in s.commands():
            for part in re.split(r"&&|;", command.split(" #")[0]):
                words = shlex.split(part)
                if words[:2] == ["pip", "install"]:
                    for target in words[2:]:
                        m = re.fullmatch(r"\.(?:\[([\w,]+)\])?", target)
                        assert m, f"{s.id}: pip install {target}"
                        assert set(filter(None, (m.group(1) or "").split(","))) <= set(extras), s.id
                elif words[:1] == ["cvtplan"]:
                    build_parser(words[1:]).parse_args(words[1:])
                checked += 1
    assert checked >= 4


def _copy_logs(folder: Path, text: str) -> None:
    """Every BorealTC log the snippet names, copied raw into its folder."""
    from conftest import BOREALTC, SKIP_NO_BOREALTC
    names = sorted(set(re.findall(r"[a-z_]+-pro_\d\d\.csv", text)))
    if names and not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    for name in names:
        if (BOREALTC / name).is_file() and not (folder / name).exists():
            (folder / name).write_bytes((BOREALTC / name).read_bytes())


def _import_log(folder: Path, log: str, out: str) -> None:
    """A BorealTC log imported as the README's calibration example imports it."""
    from conftest import BOREALTC, SKIP_NO_BOREALTC
    if not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    terrain = log.split("-")[0]
    r = subprocess.run([sys.executable, "-m", "cvtplan", "mission", "import", str(BOREALTC / log), "--time-col", "time",
                    "--speed-cols", "velL,velR", "--current-cols", "curL,curR", "--track-width-m", "0.555",
                    "--terrain", terrain, "--out", str(folder / out), "-q"], cwd=OUTSIDE_CWD, capture_output=True, text=True)
    assert r.returncode == 0, f"importing {log} exited {r.returncode}: {r.stderr[-2000:]}"


def _setup_logs(folder: Path) -> None:
    """The placeholder logs of the calibration examples: raw logs run.csv and LOG.csv, and
    imported missions snow-2.csv, ice-1.csv, ice-2.csv, new-snow.csv, new-snow-run.csv."""
    from conftest import BOREALTC, SKIP_NO_BOREALTC
    if not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    for raw in ("run.csv", "LOG.csv"):
        (folder / raw).write_bytes((BOREALTC / "snow-pro_11.csv").read_bytes())
    for log, out in (("snow-pro_14.csv", "snow-2.csv"), ("ice-pro_02.csv", "ice-1.csv"),
                     ("ice-pro_03.csv", "ice-2.csv"), ("snow-pro_21.csv", "new-snow.csv"),
                     ("snow-pro_24.csv", "new-snow-run.csv")):
        _import_log(folder, log, out)


def _setup_snow_missions(folder: Path) -> None:
    """snow-1.csv and snow-2.csv: two imported snow logs (the Python calibration example)."""
    _import_log(folder, "snow-pro_11.csv", "snow-1.csv")
    _import_log(folder, "snow-pro_14.csv", "snow-2.csv")


def _setup_eod_60(folder: Path) -> None:
    """eod-60.csv: the first 60 s of the built-in eod-paper mission (the smaller input of
    the MPC examples)."""
    import cvtplan
    m = cvtplan.load_mission("eod-paper")
    rows = [f"{t!r},{v!r}" for t, v in zip(m.time_s.tolist(), m.speed_m_s.tolist(), strict=True) if t <= 60.0]
    (folder / "eod-60.csv").write_text("time_s,speed_m_s\n" + "\n".join(rows) + "\n")


def _setup_my_route(folder: Path) -> None:
    """my-route.toml: a short route of one's own (two legs and a stop)."""
    (folder / "my-route.toml").write_text(
        'name = "my-route"\ntime_budget_s = 1500.0\n'
        '[[leg]]\nlength_m = 200.0\nterrain = "asphalt"\nmax_speed_m_s = 1.5\n'
        '[[leg]]\nlength_m = 100.0\nterrain = "grass"\nmax_speed_m_s = 1.0\n'
        '[[stop]]\nafter_leg = 0\ndwell_s = 10.0\n')


def _setup_husky_bag(folder: Path) -> None:
    """husky_run: a ROS 2 bag folder with /chatter, /cmd_vel, /joint_states and /odom from
    one BorealTC snow log (the bag writer of tests/test_missions_rosbag.py)."""
    from conftest import BOREALTC, SKIP_NO_BOREALTC
    if not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    rb = pytest.importorskip("test_missions_rosbag")
    topics = {k: v for k, v in rb.log_topics(BOREALTC / "snow-pro_11.csv").items() if k != "/vel"}
    rb.write_bag(folder / "husky_run", "sqlite3", topics)


SETUPS = {"logs": _setup_logs, "snow-missions": _setup_snow_missions, "eod-60": _setup_eod_60,
          "my-route": _setup_my_route, "husky-bag": _setup_husky_bag}


def _allowed_codes(command: str) -> set[int]:
    """0, and N where the command's comment says "exit N" (validate: exit 3, a run outside)."""
    comment = command.partition(" #")[2]
    return {0, *(int(n) for n in re.findall(r"\bexit (\d+)", comment))}


def _run_snippet(s: Snippet, folder: Path) -> None:
    import os
    import shutil
    if "needs" in s.options:
        pytest.importorskip(s.options["needs"])
    for name in filter(None, s.options.get("setup", "").split(",")):
        SETUPS[name](folder)
    text = s.text
    for pair in filter(None, s.options.get("smaller", "").split(";")):
        old, new = pair.split("=>")
        assert old in text, f"{s.id}: smaller: {old!r} is not in the snippet"
        text = text.replace(old, new)
    _copy_logs(folder, text)
    env = dict(os.environ, MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    if s.language == "python":
        r = subprocess.run([sys.executable, "-"], input=text, cwd=folder, env=env, capture_output=True, text=True,
                           timeout=900)
        assert r.returncode == 0, f"{s.id}: python exited {r.returncode}:\n{r.stderr[-3000:]}"
        return
    s2 = Snippet(s.doc, s.line, s.language, text, "", "")
    for command in s2.commands():
        assert shutil.which(command.split()[0], path=env["PATH"]), f"{s.id}: {command.split()[0]}: not found"
        r = subprocess.run(["bash", "-c", command], cwd=folder, env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode in _allowed_codes(command), \
            f"{s.id}: `{command}` exited {r.returncode}:\n{r.stderr[-3000:]}"


@pytest.mark.parametrize("snippet", _runnable())
def test_snippet_runs(snippet, tmp_path):
    """The snippet, as a reader would run it (with the snippets before it in the same doc
    when it says `continues`), in a folder laid out as the checkout: a renamed module or
    option fails here, not in the reader's hands."""
    folder = tmp_path / "work"
    folder.mkdir()
    (folder / "docs").mkdir()
    import shutil
    shutil.copytree(ROOT / "examples", folder / "examples")
    chain = [snippet]
    same = [s for s in doc_snippets() if s.doc == snippet.doc and s.language in RUN_LANGUAGES]
    k = next(i for i, s in enumerate(same) if s.line == snippet.line)
    while "continues" in same[k].options and k > 0:
        k -= 1
        chain.insert(0, same[k])
    for s in chain:
        _run_snippet(s, folder)


def test_every_python_m_entry_point_named_in_the_product_exists():
    """`python -m NAME` anywhere in README, docs/ or the package's docstrings and texts names a
    module of the installed package (a moved module breaks this, not a reader)."""
    import importlib.util
    names = set()
    for p in _product_files():
        names |= set(re.findall(r"python3? -m ([a-z_][a-z0-9_.]*)", p.read_text(encoding="utf-8")))
    names -= {"venv", "pytest", "pip", "pydoc", "cvtplan"}
    missing = sorted(n for n in names if importlib.util.find_spec(n.split(".")[0]) is None
                     or importlib.util.find_spec(n) is None)
    assert missing == [] and "cvtplan.missions.regenerate_builtins" in names


def test_regenerate_builtins_reproduces_the_stored_missions(tmp_path):
    """The documented maintainer entry point runs and writes exactly the stored built-ins."""
    r = subprocess.run([sys.executable, "-m", "cvtplan.missions.regenerate_builtins", str(tmp_path)],
                       cwd=OUTSIDE_CWD, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from cvtplan.missions import regenerate_builtins
    stored = Path(regenerate_builtins.__file__).parent / "data"
    written = sorted(tmp_path.iterdir())
    assert written and all(p.read_text() == (stored / p.name).read_text() for p in written)


def test_inline_commands_name_commands_and_options_that_exist():
    """Every inline `cvtplan ...` of README and docs/ without placeholders (FILE, [..], ...)
    names a command and options the parser knows: a renamed option fails here.  A mention
    that leaves out a required argument ("`cvtplan plan`") is fine."""
    import contextlib
    import io
    import shlex

    from cvtplan.cli.main import build_parser
    bad, checked = [], 0
    for doc in _doc_files():
        for m in re.finditer(r"`(cvtplan [^`]+)`", doc.read_text(encoding="utf-8")):
            command = m.group(1)
            if re.search(r"[A-Z]{2,}|\[|\.\.\.|\||<|\{|[A-Z]\.[A-Z]", command):
                continue
            words = shlex.split(command)[1:]
            err = io.StringIO()
            try:
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    build_parser(words).parse_args(words)
            except SystemExit:
                message = err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else ""
                if "unrecognized arguments" in message or "invalid choice" in message:
                    bad.append(f"{doc.relative_to(ROOT)}: `{command}`: {message}")
            checked += 1
    assert bad == [] and checked > 20

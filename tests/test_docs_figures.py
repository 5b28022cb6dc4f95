"""Figures that README.md and docs/ quote from a command's output are produced here, by
running the command and comparing, so that they cannot drift (docs/README.md, "Figures
quoted from a command").

A doc declares a command once and marks each number it quotes from it:

    <!-- source NAME: cvtplan optimize examples/optimize.toml --json - -->
    <!-- source NAME [setup=borealtc-runs, slow]: cvtplan calibrate runs/*.csv ... --json - -->
    ... direct drive 187.1 W<!-- from NAME: j["direct"]["objective"] --> ...

The command runs once per test session (bash, in a folder holding a copy of examples/ and
whatever its setup makes), its stdout is the JSON ``j``; the expression after ``from NAME:``
is Python over ``j`` and the helpers of HELPERS.  The quoted number is the last number
before the marker on its line; it must be the command's value rounded to the digits
quoted (1.84 matches 1.8407 and not 1.846).

``python tests/test_docs_figures.py --write [NAME...]`` (from the checkout, with cvtplan
installed) re-runs the sources and rewrites each quoted number in place, at its own
precision: what a maintainer runs after a change that moves the figures.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import BOREALTC, SKIP_NO_BOREALTC  # noqa: E402

SOURCE = re.compile(r"<!-- source (?P<name>[\w-]+)(?: \[(?P<flags>[^\]]*)\])?: (?P<command>.+?) -->")
FIGURE = re.compile(r"<!-- from (?P<name>[\w-]+): (?P<expr>.+?) -->")
#: A number as quoted: an optional sign (not a range dash after a digit or a marker), digits
#: with thousands commas, decimals.
NUMBER = re.compile(r"(?:(?<![\d>\x00])[-+−])?\d[\d,]*(?:\.\d+)?")


@dataclass(frozen=True)
class Source:
    name: str
    command: str
    setup: tuple[str, ...]
    slow: bool
    where: str
    after: str | None = None   # runs in the folder of that source, once it has run


@dataclass(frozen=True)
class Figure:
    source: str
    expr: str
    quoted: str          # the number as written
    doc: Path
    line: int
    start: int           # offset of the quoted number in the doc
    end: int


def _docs() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _prose(text: str) -> str:
    """``text`` with its code blocks (fenced, or indented by 4 spaces after a blank line)
    blanked out, offsets kept: a marker shown as an example is not a marker."""
    out, fenced, previous = [], False, ""
    for line in text.split("\n"):
        code = fenced or line.startswith("```") or (line.startswith("    ") and (not previous.strip()
                                                                              or previous.startswith("    ")))
        if line.startswith("```"):
            fenced = not fenced
        if not code:   # inline code spans too: `<!-- source NAME ... -->` shown in a sentence
            line = re.sub(r"`[^`]*`", lambda c: " " * len(c.group()), line)
        out.append(" " * len(line) if code else line)
        previous = line if not code or line.strip() else previous
    return "\n".join(out)


def parse(doc: Path, text: str) -> tuple[list[Source], list[Figure]]:
    """The sources and the figures of one doc's text (outside its code blocks)."""
    sources, figures = [], []
    text = _prose(text)
    for m in SOURCE.finditer(text):
        flags = [f.strip() for f in (m.group("flags") or "").split(",") if f.strip()]
        setup = tuple(f.split("=", 1)[1] for f in flags if f.startswith("setup="))
        after = next((f.split("=", 1)[1] for f in flags if f.startswith("after=")), None)
        line = text[:m.start()].count("\n") + 1
        where = doc.relative_to(ROOT) if doc.is_relative_to(ROOT) else doc.name
        sources.append(Source(m.group("name"), m.group("command"), setup, "slow" in flags, f"{where}:{line}",
                              after))
    for m in FIGURE.finditer(text):
        line_start = text.rfind("\n", 0, m.start()) + 1
        before = text[line_start:m.start()]
        before_clean = re.sub(r"<!--.*?-->", lambda c: "\x00" * len(c.group()), before)  # earlier markers
        numbers = list(NUMBER.finditer(before_clean))
        line = text[:m.start()].count("\n") + 1
        if not numbers or len(before_clean.rstrip("\x00")) - numbers[-1].end() > 24:
            raise AssertionError(f"{doc.name}:{line}: no number just before the marker {m.group()}")
        n = numbers[-1]
        figures.append(Figure(m.group("name"), m.group("expr"), n.group(), doc, line,
                              line_start + n.start(), line_start + n.end()))
    return sources, figures


def collect() -> tuple[dict[str, Source], list[Figure]]:
    sources, figures = {}, []
    for doc in _docs():
        s, f = parse(doc, doc.read_text(encoding="utf-8"))
        for src in s:
            assert src.name not in sources, f"source {src.name} declared twice ({src.where})"
            sources[src.name] = src
        figures += f
    return sources, figures


def _value(q: str) -> float:
    return float(q.replace(",", "").replace("−", "-"))


def decimals(q: str) -> int:
    return len(q.split(".")[1]) if "." in q else 0


def matches(quoted: str, value: float) -> bool:
    """The quoted number is ``value`` to within one unit of its last digit: rounded, it would be
    within half a unit, but a figure whose value lies near a rounding boundary (-8.4049 or
    -8.4051) moves its last digit with the BLAS threads' summation order, so one unit is
    allowed; a model change moves the figures by far more."""
    q = _value(quoted)
    return abs(value - q) <= 10.0 ** -decimals(quoted) * (1 + 1e-9) + 1e-12 * abs(q)


def formatted(quoted: str, value: float) -> str:
    """``value`` written as ``quoted`` is: the same decimals, sign style and thousands commas."""
    d = decimals(quoted)
    text = f"{value:,.{d}f}" if "," in quoted else f"{value:.{d}f}"
    if quoted.startswith("+") and value >= 0:
        text = "+" + text
    return text


# ------------------------------------------------------------------------------ helpers
def numbers_in(text: str) -> list[float]:
    """The numbers of a sentence (the verdicts of optimize are sentences)."""
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", text)]


def heldout_percent(j: dict, terrain: str) -> list[float]:
    """Each log's held-out charge error of ``terrain``, measured / predicted - 1, in %, sorted."""
    return sorted(100.0 * (g["measured_charge_C"] / g["cv_predicted_charge_C"] - 1.0)
                  for g in j["logs"] if g["terrain"] == terrain)


def claims_status(j: dict, status: str) -> int:
    return sum(c["status"] == status for c in j["claims"])


def claim(j: dict, claim_id: str) -> dict:
    return next(c for c in j["claims"] if c["id"] == claim_id)


HELPERS = {"abs": abs, "min": min, "max": max, "len": len, "sum": sum, "numbers_in": numbers_in,
           "heldout_percent": heldout_percent, "claims_status": claims_status, "claim": claim}


def evaluate(fig: Figure, doc: dict) -> float:
    return float(eval(fig.expr, {"__builtins__": {}}, {**HELPERS, "j": doc}))  # noqa: S307 - the project's docs


# ------------------------------------------------------------------------------ setups
def _import(log: Path, out: Path) -> None:
    from cvtplan.cli.main import main
    code = main(["mission", "import", str(log), "--time-col", "time", "--speed-cols", "velL,velR",
                 "--current-cols", "curL,curR", "--track-width-m", "0.555", "--terrain", log.stem.split("-pro")[0],
                 "--out", str(out), "-q"])
    assert code == 0, log


def setup_borealtc_runs(folder: Path) -> None:
    """runs/: every BorealTC log of a terrain with at least two runs, imported with its current
    and the Husky's track (0.555 m), its label as terrain (the README's calibration)."""
    logs = sorted(BOREALTC.glob("*.csv"))
    by_terrain: dict[str, list[Path]] = {}
    for log in logs:
        by_terrain.setdefault(log.stem.split("-pro")[0], []).append(log)
    (folder / "runs").mkdir()
    for terrain_logs in by_terrain.values():
        if len(terrain_logs) >= 2:
            for log in terrain_logs:
                _import(log, folder / "runs" / log.name)


def setup_borealtc_logs(folder: Path) -> None:
    """The raw BorealTC logs, copied (a command that imports one itself)."""
    for log in BOREALTC.glob("*.csv"):
        shutil.copyfile(log, folder / log.name)


SETUPS = {"borealtc-runs": setup_borealtc_runs, "borealtc-logs": setup_borealtc_logs}


def run_source(src: Source, folder: Path, fresh: bool = True) -> dict:
    """The source's command in ``folder`` (made like the checkout: examples/, unless it is
    the folder of the source it comes ``after``), its stdout as JSON."""
    if any(s.startswith("borealtc") for s in src.setup) and not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    if fresh:
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copytree(ROOT / "examples", folder / "examples")
    for name in src.setup:
        SETUPS[name](folder)
    # one BLAS thread: a least-squares fit's last printed digit may depend on the threads'
    # summation order (the calibration's 8.0 against 8.1 %), and the quoted figure is to the digit
    env = dict(os.environ, MPLBACKEND="Agg", PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
               OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    r = subprocess.run(["bash", "-c", src.command], cwd=folder, env=env, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, f"{src.where}: `{src.command}` exited {r.returncode}: {r.stderr[-2000:]}"
    return json.loads(r.stdout)


# ------------------------------------------------------------------------------ tests
SOURCES, FIGURES = collect()


#: Sources whose output a session fixture of the suite already has (the same command's
#: files): not run a second time.  Name -> (fixture, the JSON from its value).
SHARED = {"cvtplan reproduce --out rep -q > /dev/null && cat rep/reproduction.json":
          ("reproduce_run", lambda run: json.loads((run[0] / "reproduction.json").read_text()))}


@pytest.fixture(scope="session")
def source_output(tmp_path_factory, request):
    """One run per source and session: name -> the command's JSON."""
    cache: dict[str, dict] = {}
    folders: dict[str, Path] = {}

    def get(name: str) -> dict:
        if name not in cache:
            src = SOURCES[name]
            if src.command in SHARED:
                fixture, read = SHARED[src.command]
                cache[name] = read(request.getfixturevalue(fixture))
            elif src.after is not None:
                get(src.after)
                cache[name] = run_source(src, folders[src.after], fresh=False)
            else:
                folders[name] = tmp_path_factory.mktemp(name) / "work"
                cache[name] = run_source(src, folders[name])
        return cache[name]
    return get


def test_every_figure_names_a_declared_source_and_every_source_is_quoted():
    assert sorted({f.source for f in FIGURES} - set(SOURCES)) == []
    assert sorted(set(SOURCES) - {f.source for f in FIGURES}) == []
    assert all(set(s.setup) <= set(SETUPS) for s in SOURCES.values())
    assert all(s.after in SOURCES and SOURCES[s.after].after is None for s in SOURCES.values() if s.after)


@pytest.mark.parametrize("name", [pytest.param(n, marks=[pytest.mark.slow] if s.slow else [])
                                  for n, s in SOURCES.items()])
def test_quoted_figures_are_the_commands_output(name, source_output):
    doc = source_output(name)
    wrong = []
    for f in FIGURES:
        if f.source == name:
            value = evaluate(f, doc)
            if not matches(f.quoted, value):
                wrong.append(f"{f.doc.relative_to(ROOT)}:{f.line}: quotes {f.quoted}, `{f.expr}` is {value!r} "
                             f"({formatted(f.quoted, value)} at its precision)")
    assert wrong == [], ("run `python tests/test_docs_figures.py --write " + name + "`\n" + "\n".join(wrong))


@pytest.mark.parametrize("quoted,value,ok", [
    ("186.8", 187.109, False), ("187.1", 187.109, True), ("3.97", 3.9669, True), ("4.1", 3.9669, False),
    ("1.84", 1.8407, True), ("1.84", 1.846, True), ("1.84", 1.852, False), ("-8.40", -8.4059, True),
    ("26,182", 26182.0, True), ("26,182", 26184.0, False), ("+9", 9.4, True), ("+9", 10.2, False), ("0.0392", 0.03916907, True), ("730.5", 730.5167, True), ("-3", -3.4, True)])
def test_the_comparison_holds_to_one_unit_of_the_quoted_digits(quoted, value, ok):
    assert matches(quoted, value) is ok


def test_markers_read_the_number_before_them_and_ranges_are_not_signs(tmp_path):
    doc = tmp_path / "x.md"
    text = ("<!-- source s: echo {} -->\nrange 0.31<!-- from s: j['a'] -->-3<!-- from s: j['b'] --> and "
            "costs -4.1 %<!-- from s: j['c'] --> and 26,182 samples<!-- from s: j['d'] -->\n")
    sources, figs = parse(doc, text)
    assert [s.name for s in sources] == ["s"]
    assert [f.quoted for f in figs] == ["0.31", "3", "-4.1", "26,182"]
    assert [text[f.start:f.end] for f in figs] == ["0.31", "3", "-4.1", "26,182"]
    assert formatted("26,182", 26190.4) == "26,190" and formatted("+9", 9.6) == "+10" and formatted("4.1", 3.966) == "4.0"


def write(names: list[str]) -> None:
    """Re-run the named sources (all by default) and rewrite the numbers their figures quote."""
    with tempfile.TemporaryDirectory() as tmp:
        outputs = {}
        for n in sorted(names or SOURCES, key=lambda n: SOURCES[n].after is not None):
            src = SOURCES[n]
            if src.after is not None and src.after not in outputs:
                outputs[src.after] = run_source(SOURCES[src.after], Path(tmp) / src.after)
            outputs[n] = (run_source(src, Path(tmp) / src.after, fresh=False) if src.after
                          else run_source(src, Path(tmp) / n))
    for docpath in _docs():
        text = docpath.read_text(encoding="utf-8")
        _, figs = parse(docpath, text)
        for f in sorted((f for f in figs if f.source in outputs), key=lambda f: -f.start):
            new = formatted(f.quoted, evaluate(f, outputs[f.source]))
            if new != f.quoted:
                print(f"{docpath.relative_to(ROOT)}:{f.line}: {f.quoted} -> {new}")
                text = text[:f.start] + new + text[f.end:]
        docpath.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    if sys.argv[1:2] != ["--write"]:
        print("usage: python tests/test_docs_figures.py --write [SOURCE...]", file=sys.stderr)
        raise SystemExit(2)
    write(sys.argv[2:])

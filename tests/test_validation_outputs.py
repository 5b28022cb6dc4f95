"""Output paths are checked before any work (ocp.outputs.output.check_output_file, check_output_dir,
check_figure_path): a bad one is one line, exit 2, and no output file at all.  Outputs are
written all or nothing (runtime.files.OutputSet; every fault at every point:
test_faults_outputs.py)."""
from __future__ import annotations

import os

import pytest

from cvtplan.cli.core_commands import output_path
from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.ocp.outputs import output as _io
from cvtplan.runtime.files import OutputSet, write_text_atomic


def run(argv, capsys):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture
def place(tmp_path, monkeypatch):
    """A working folder with a folder ``out`` and a file ``afile``."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "afile").write_text("x")
    return tmp_path


def files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


# ---------------------------------------------------------------------------- the helpers
@pytest.mark.parametrize("path, message", [
    ("out/", "--json out/: is a folder, not a file"),
    ("out", "--json out: is a folder, not a file"),
    ("nowhere/", "--json nowhere/: is a folder, not a file"),
    ("afile/x.json", "--json afile/x.json: afile is a file, not a folder"),
    ("afile/deeper/x.json", "--json afile/deeper/x.json: afile is a file, not a folder"),
    ("", "--json '': empty; give a file name"),
    ("/dev/null", "--json /dev/null: exists and is not a regular file"),
])
def test_check_output_file_refuses(place, path, message):
    with pytest.raises(InputError) as e:
        _io.check_output_file(path, "--json")
    assert str(e.value) == message


@pytest.mark.parametrize("path", ["new.json", "afile", "out/new.json", "a/b/c/new.json"])
def test_check_output_file_accepts_and_creates_nothing(place, path):
    before = files(place)
    assert _io.check_output_file(path, "--json") == type(place)(path)
    assert files(place) == before, "checking writes nothing"


def test_check_output_file_none_is_none():
    assert _io.check_output_file(None, "--json") is None
    assert _io.check_output_dir(None, "--out") is None
    assert _io.check_figure_path(None, "--plot") is None


@pytest.mark.parametrize("path, message", [
    ("afile", "--out afile: is a file, not a folder"),
    ("afile/sub", "--out afile/sub: afile is a file, not a folder"),
    ("", "--out '': empty; give a folder name"),
    ("/dev/null", "--out /dev/null: is not a folder"),
])
def test_check_output_dir_refuses(place, path, message):
    with pytest.raises(InputError) as e:
        _io.check_output_dir(path, "--out")
    assert str(e.value) == message


@pytest.mark.parametrize("path", ["out", "out/", "new", "new/sub/deeper"])
def test_check_output_dir_accepts_and_creates_nothing(place, path):
    before = files(place)
    assert _io.check_output_dir(path, "--out") is not None
    assert files(place) == before


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root may write anywhere")
def test_check_output_dir_refuses_a_read_only_folder(place):
    ro = place / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match=r"--out ro/sub: cannot create files in ro \(permission denied\)"):
            _io.check_output_dir("ro/sub", "--out")
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize("path, message", [
    ("x.txt", "--plot x.txt: .txt is not a figure format; give one of "),
    ("x", "--plot x: no file extension; give one of "),
    ("x.json", "--plot x.json: .json is not a figure format"),
    ("out/", "--plot out/: is a folder, not a file"),
])
def test_check_figure_path_refuses(place, path, message):
    with pytest.raises(InputError) as e:
        _io.check_figure_path(path, "--plot")
    assert str(e.value).startswith(message), str(e.value)
    if "folder" not in message:
        assert ".png" in str(e.value) and ".pdf" in str(e.value), "lists what is allowed"


@pytest.mark.parametrize("path", ["x.png", "x.PNG", "x.pdf", "x.svg", "out/x.jpg"])
def test_check_figure_path_accepts_matplotlib_formats(place, path):
    assert _io.check_figure_path(path, "--plot") == type(place)(path)


def test_figure_formats_are_matplotlibs():
    from matplotlib.backend_bases import FigureCanvasBase
    supported = set(FigureCanvasBase.get_supported_filetypes())
    assert {"png", "pdf", "svg"} <= set(_io.figure_formats()) <= supported


def test_output_path_of_check_py_is_the_file_check(place):
    assert output_path(None, "--json") is None
    with pytest.raises(InputError, match=r"^--json 'out': is a directory; give a file name$"):
        output_path("out", "--json")  # the check command's wording, until it calls check_output_file
    with pytest.raises(InputError, match=r"^--json afile/x.json: afile is a file, not a folder$"):
        output_path("afile/x.json", "--json")


def test_atomic_write_under_a_file_says_so(place):
    with pytest.raises(InputError) as e:
        write_text_atomic("afile/plan.json", "{}")
    assert str(e.value) == "afile/plan.json: afile is a file, not a folder", "not 'cannot write here (File exists)'"


def test_atomic_write_onto_a_folder_says_so(place):
    with pytest.raises(InputError, match=r"^out: is a folder, not a file$"):
        write_text_atomic("out", "{}")
    assert files(place) == ["afile", "out"], "no temporary file left"


# ---------------------------------------------------------------------------- the commands
@pytest.mark.parametrize("argv, message", [
    (["curves", "--json", "a.json", "--plot", "x.txt"], "--plot x.txt: .txt is not a figure format"),
    (["curves", "--json", "out/"], "--json out/: is a folder, not a file"),
    (["curves", "--plot", "afile/c.png"], "--plot afile/c.png: afile is a file, not a folder"),
    (["curves", "--json", "same.png", "--plot", "same.png"], "--plot same.png: the same file as --json"),
    (["design", "--json", "out"], "--json out: is a folder, not a file"),
    (["design", "--json", "afile/d.json"], "--json afile/d.json: afile is a file, not a folder"),
    (["reproduce", "--out", "afile"], "--out afile: is a file, not a folder"),
    (["reproduce", "--out", "afile/sub"], "--out afile/sub: afile is a file, not a folder"),
    (["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "100", "--accel-limit", "0.5",
      "--out", "out/"], "--out out/: is a folder, not a file"),
    (["mission", "synth", "--bins", "0,1", "--percents", "100", "--duration-s", "100", "--accel-limit", "0.5",
      "--out", "afile/m.toml"], "--out afile/m.toml: afile is a file, not a folder"),
])
def test_bad_output_path_fails_first_and_writes_nothing(place, capsys, argv, message):
    rc, out, err = run(argv, capsys)
    assert rc == 2, err
    assert message in err and err.count("\n") == 1, err
    assert "Traceback" not in err and "Warning" not in err
    assert files(place) == ["afile", "out"], "no output file at all"
    assert out == "", "no work was done"


def test_curves_writes_both_outputs_when_both_are_good(place, capsys):
    rc, out, err = run(["curves", "--speeds", "0.5,1", "--json", "o/c.json", "--plot", "o/c.png"], capsys)
    assert rc == 0, err
    assert files(place) == ["afile", "o", "o/c.json", "o/c.png", "out"]


# ---------------------------------------------------------------------------- OutputSet
def test_output_set_refuses_two_options_naming_one_file(place):
    outputs = OutputSet()
    outputs.folder("res", "--out", ("plan.json",))
    with pytest.raises(InputError, match=r"^--json res/plan.json: the same file as --out; give another name$"):
        outputs.file("res/plan.json", "--json")
    with pytest.raises(InputError, match=r"^--json res: the same file as --out"):
        outputs.file("res", "--json")


def test_output_set_writes_only_what_was_registered(place):
    outputs = OutputSet()
    outputs.file("a.json", "--json")
    with pytest.raises(ValueError, match="not one of the outputs"), outputs.writing() as w:
        w.text("b.json", "{}")
    assert files(place) == ["afile", "out"]


def test_output_set_puts_everything_in_place_at_the_end(place):
    outputs = OutputSet()
    out = outputs.folder("a/b/res", "--out", ("x.txt",))
    single = outputs.file("c/y.txt", "--json")
    seen = []
    with outputs.writing() as w:
        w.text(out / "x.txt", "x\n")
        w.text(out / "sub" / "z.txt", "z\n")
        w.text(single, "y\n")
        seen.append(files(place))
    assert [f for f in seen[0] if not f.startswith(".") and "/." not in f and ".partial" not in f] == [
        "a", "a/b", "afile", "c", "out"], "nothing in place before the end of the block"
    assert files(place) == ["a", "a/b", "a/b/res", "a/b/res/sub", "a/b/res/sub/z.txt", "a/b/res/x.txt", "afile",
                            "c", "c/y.txt", "out"]
    mask = os.umask(0)
    os.umask(mask)
    assert (place / "a/b/res/x.txt").stat().st_mode & 0o777 == 0o666 & ~mask, "as open() makes it"
    assert (place / "a/b/res").stat().st_mode & 0o777 == 0o777 & ~mask, "as mkdir makes it"


def test_output_set_after_an_error_leaves_no_trace(place):
    outputs = OutputSet()
    out = outputs.folder("a/b/res", "--out", ("x.txt",))
    single = outputs.file("out/y.txt", "--json")
    with pytest.raises(RuntimeError, match="boom"), outputs.writing() as w:
        w.text(single, "y\n")
        w.text(out / "x.txt", "x\n")
        raise RuntimeError("boom")
    assert files(place) == ["afile", "out"], "no file, no staging folder, no folder made on the way"


def test_output_set_replaces_a_previous_set_and_keeps_other_files(place):
    (place / "out" / "x.txt").write_text("old\n")
    (place / "out" / "mine.txt").write_text("the user's\n")
    outputs = OutputSet()
    out = outputs.folder("out", "--out", ("x.txt",))
    with outputs.writing() as w:
        w.text(out / "x.txt", "new\n")
    assert (place / "out" / "x.txt").read_text() == "new\n"
    assert (place / "out" / "mine.txt").read_text() == "the user's\n"
    assert files(place) == ["afile", "out", "out/mine.txt", "out/x.txt"]


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="no /proc")
@pytest.mark.parametrize("check, path", [(_io.check_output_dir, "/proc/cvtplan/out"),
                                         (_io.check_output_file, "/proc/cvtplan.json")])
def test_a_place_where_nothing_can_be_created_is_refused(check, path):
    with pytest.raises(InputError, match=r"cannot create files in /proc \("):
        check(path, "--out")

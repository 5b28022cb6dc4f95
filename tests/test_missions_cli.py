"""The mission commands through ocp.cli.main: exit codes, output files, and no file left
behind after an error."""
from pathlib import Path

import pytest

from missions import load_mission
from ocp.cli import main

BOREALTC = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "borealtc"
from conftest import SKIP_NO_BOREALTC  # noqa: E402  (one skip wording for absent test data)


def with_options(args, change):
    """``args`` with each option of ``change`` (pairs) replaced, or appended when absent."""
    args = list(args)
    for option, value in zip(change[::2], change[1::2]):
        if option in args:
            args[args.index(option) + 1] = value
        else:
            args += [option, value]
    return args


def test_missions_lists_every_built_in(capsys):
    assert main(["missions"]) == 0
    out = capsys.readouterr().out
    for name in ("eod-paper", "constant-0.16", "site-inspection", "patrol"):
        assert name in out, out
    assert "60.0 min" in out and "576 m" in out, "constant-0.16: one hour, 576 m"


SYNTH = ["mission", "synth", "--bins", "0,0.5,1,2", "--percents", "50,30,10", "--standstill-percent", "10",
         "--duration-s", "1200", "--accel-limit", "0.5", "--seed", "3"]


@pytest.mark.parametrize("suffix", [".toml", ".csv"])
def test_synth_writes_a_mission_following_the_histogram(tmp_path, capsys, suffix):
    out = tmp_path / f"synth{suffix}"
    assert main(SYNTH + ["--out", str(out)]) == 0
    m = load_mission(out)
    shares = 100 * m.speed_histogram([0, 0.5, 1, 2])
    assert shares == pytest.approx([60, 30, 10], abs=1.0), "standstill falls in the first bin"
    assert m.duration_s == pytest.approx(1200, abs=0.01)
    assert "histogram achieved: standstill 10.00 %" in capsys.readouterr().out


@pytest.mark.parametrize("change, message", [
    (["--percents", "50,30"], "percents: 2 values for 3 bins"),
    (["--percents", "50,30,x"], "--percents 50,30,x: item 3 'x' is not a number"),
    (["--bins", "0.1,0.5,1,2"], "must start at 0"),
    (["--accel-limit", "nan"], "accel_limit_m_s2 = nan"),
    (["--terrain", "asphalt,lava"], "terrain = 'lava'"),
])
def test_synth_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, change, message):
    assert main(with_options(SYNTH + ["--out", str(tmp_path / "s.toml")], change)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == [], "no output and no temporary file"


def test_synth_to_an_unknown_extension_is_refused(tmp_path, capsys):
    assert main(SYNTH + ["--out", str(tmp_path / "s.json")]) == 2
    assert "must end in .csv or .toml" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_synth_leaves_an_existing_output_untouched(tmp_path):
    out = tmp_path / "s.toml"
    out.write_text("previous")
    assert main(with_options(SYNTH + ["--out", str(out)], ["--percents", "1,2,3"])) == 2
    assert out.read_text() == "previous"


def test_synth_missing_required_option_is_usage_error(tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["mission", "synth", "--bins", "0,1", "--out", str(tmp_path / "x.toml")])
    assert e.value.code == 2


needs_logs = pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)


@needs_logs
def test_import_writes_csv_and_prints_the_report(tmp_path, capsys):
    out = tmp_path / "mixed.csv"
    code = main(["mission", "import", str(BOREALTC / "mixed-pro_00.csv"), "--time-col", "time",
                 "--speed-cols", "velL,velR", "--terrain-col", "terrain", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "turning on the spot:" in text and "reversing (counted by magnitude):" in text
    assert "every 0.15 s" in text
    m = load_mission(out)
    assert m.name == "mixed" and set(m.terrains_used) == {"tile", "asphalt", "brush"}


@needs_logs
@pytest.mark.parametrize("change, message", [
    (["--speed-cols", "velL,velX"], "no column 'velX'"),
    (["--terrain", "lava"], "terrain = 'lava'"),
    (["--dt", "-1"], "sample period (--dt) = -1.0: must be"),
    (["--out", "x.toml"], "the file must end in .csv"),
])
def test_import_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, monkeypatch, change, message):
    monkeypatch.chdir(tmp_path)
    args = ["mission", "import", str(BOREALTC / "snow-pro_11.csv"), "--time-col", "time",
            "--speed-cols", "velL,velR", "--terrain", "brush", "--out", "snow.csv"]
    assert main(with_options(args, change)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == [], "no output and no temporary file"


def test_import_of_a_missing_log_exits_2(tmp_path, capsys):
    code = main(["mission", "import", str(tmp_path / "none.csv"), "--time-col", "t", "--speed-cols", "v",
                 "--terrain", "asphalt", "--out", str(tmp_path / "o.csv")])
    assert code == 2 and "log file not found" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []

"""The mission commands through cli.main.main: exit codes, output files, and no file left
behind after an error."""

from pathlib import Path

import pytest
from conftest import BOREALTC, SKIP_NO_BOREALTC  # noqa: E402  (one location and skip wording for the data)

from cvtplan.cli.main import main
from cvtplan.missions import load_mission


def with_options(args, change):
    """``args`` with each option of ``change`` (pairs) replaced, or appended when absent."""
    args = list(args)
    for option, value in zip(change[::2], change[1::2], strict=False):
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


def _route_files():
    """The built-in route files read directly (tomllib), independently of the route reader."""
    import tomllib
    from importlib import resources
    folder = resources.files("cvtplan.missions").joinpath("data", "routes")
    return {Path(e.name).stem: tomllib.loads(e.read_text(encoding="utf-8")) for e in folder.iterdir()
            if e.name.endswith(".toml")}


def test_missions_lists_the_built_in_routes_too(capsys):
    routes = _route_files()
    assert set(routes) == {"site-inspection-route", "patrol-hill-route"}
    assert main(["missions"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name, doc in routes.items():
        row = next(line for line in lines if line.split()[0] == name)
        length = sum(leg["length_m"] for leg in doc["leg"])          # 1060 m and 1200 m
        assert row.split()[1] == "route" and f"  {length:.0f} m  " in row, row
        budget = doc.get("time_budget_s")
        assert (f"{budget / 60:.1f} min max" if budget else "free") in row, row
        assert doc["description"].strip().split("\n")[0] in row
    assert next(line for line in lines if line.startswith("patrol ")).split()[1] == "mission"


def test_load_mission_loads_a_route_by_name_or_file():
    from cvtplan.missions import Route, load_route
    r = load_mission("site-inspection-route")
    assert isinstance(r, Route) and r == load_route("site-inspection-route")
    doc = _route_files()["patrol-hill-route"]
    from importlib import resources
    path = resources.files("cvtplan.missions").joinpath("data", "routes", "patrol-hill-route.toml")
    f = load_mission(Path(str(path)))
    assert isinstance(f, Route) and f.name == doc["name"] and len(f.legs) == len(doc["leg"])
    assert not isinstance(load_mission("patrol"), Route)


def test_an_unknown_name_is_matched_against_routes_too(capsys):
    assert main(["plan", "patrol-hill"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "did you mean 'patrol-hill-route' or 'patrol'?" in err, err
    assert "built-in routes: patrol-hill-route, site-inspection-route" in err


@pytest.mark.parametrize("command", [["sensitivity", "site-inspection-route"],
                                     ["preview", "site-inspection-route", "--horizons", "5"]])
def test_a_command_that_needs_a_speed_profile_names_the_route(capsys, command):
    assert main(command) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "site-inspection-route" in err, err
    assert f"cvtplan {command[0]} takes a speed mission" in err and "cvtplan plan" in err, err


def test_the_speed_planner_names_a_route_given_as_a_mission():
    """The speed-mission planner (cvtplan.ocp.plan.plan) refuses a route naming plan_route;
    cvtplan.plan itself takes routes (tests/test_python_api.py)."""
    import cvtplan
    from cvtplan.ocp.plan import plan
    with pytest.raises(cvtplan.InputError, match="a route, not a speed mission.*plan_route"):
        plan(cvtplan.load_mission("patrol-hill-route"), cvtplan.paper_preset())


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
    (["--terrain", "asphalt,lava!"], "terrain = 'lava!'"),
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
    assert m.name == "mixed" and set(m.terrains_used) == {"flooring", "asphalt", "snow"}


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


def _gap_log(tmp_path):
    log = tmp_path / "in" / "run.csv"
    log.parent.mkdir()
    # 1 m/s at 0, 1, 2 s; nothing for 100 s; 2 m/s at 102, 103, 104 s.
    log.write_text("t,v\n0,1\n1,1\n2,1\n102,2\n103,2\n104,2\n")
    return log


def test_import_gap_is_an_error_naming_the_line(tmp_path, capsys):
    log = _gap_log(tmp_path)
    out = tmp_path / "m.csv"
    args = ["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v", "--terrain", "asphalt",
            "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "run.csv:5: a gap of 100 s since the previous sample, longer than --max-gap-s 5 s" in err, err
    assert err.count("\n") == 1 and not out.exists()
    assert main(args + ["--max-gap-s", "200"]) == 0
    assert load_mission(out).distance_m == pytest.approx(2 + 150 + 4), "interpolated within --max-gap-s"


def test_import_gap_standstill_and_interpolate(tmp_path, capsys):
    log = _gap_log(tmp_path)
    base = ["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v", "--terrain", "asphalt"]
    assert main(base + ["--gap", "standstill", "--out", str(tmp_path / "s.csv")]) == 0
    assert "taken as standstill" in capsys.readouterr().out
    assert load_mission(tmp_path / "s.csv").distance_m == pytest.approx(2 + 0.5 + 1 + 4)
    assert main(base + ["--gap", "interpolate", "--out", str(tmp_path / "i.csv")]) == 0
    assert load_mission(tmp_path / "i.csv").distance_m == pytest.approx(2 + 150 + 4)


def test_import_gap_split_writes_numbered_missions(tmp_path, capsys):
    log = _gap_log(tmp_path)
    out = tmp_path / "out" / "run.csv"
    assert main(["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v", "--terrain", "ice",
                 "--gap", "split", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert sorted(p.name for p in out.parent.iterdir()) == ["run-1.csv", "run-2.csv"]
    first, second = load_mission(out.parent / "run-1.csv"), load_mission(out.parent / "run-2.csv")
    assert first.time_s.tolist() == [0, 1, 2] and first.speed_m_s.tolist() == [1, 1, 1]
    assert second.time_s.tolist() == [0, 1, 2] and second.speed_m_s.tolist() == [2, 2, 2]
    assert first.terrains_used == ("ice",), "ice kept by its name"
    assert "piece 1 of 2" in text and "piece 2 of 2" in text and f"wrote {out.parent / 'run-2.csv'}" in text


def test_import_gap_split_is_all_or_nothing(tmp_path, capsys, monkeypatch):
    import cvtplan.cli.mission_commands as mcli
    log = _gap_log(tmp_path)
    out = tmp_path / "out" / "run.csv"
    out.parent.mkdir()
    real = mcli.to_csv_text
    calls = []

    def full_disk_on_the_second(mission):
        calls.append(mission.name)
        return real(mission)

    monkeypatch.setattr(mcli, "to_csv_text", full_disk_on_the_second)
    real_open = open

    def failing_open(path, *a, **k):
        if "run-2.csv" in str(path):
            raise OSError(28, "No space left on device")
        return real_open(path, *a, **k)

    monkeypatch.setattr("builtins.open", failing_open)
    code = main(["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v", "--terrain", "asphalt",
                 "--gap", "split", "--out", str(out)])
    monkeypatch.undo()
    assert code == 2
    err = capsys.readouterr().err
    assert "run-2.csv: cannot write (No space left on device)" in err, err
    assert list(out.parent.iterdir()) == [], "neither run-1.csv nor a temporary file is left"
    assert calls == ["run-1", "run-2"]


@needs_logs
def test_import_accepts_a_log_label_as_terrain(tmp_path, capsys):
    out = tmp_path / "snow.csv"
    assert main(["mission", "import", str(BOREALTC / "snow-pro_11.csv"), "--time-col", "time",
                 "--speed-cols", "velL,velR", "--terrain", "snow", "--out", str(out)]) == 0
    assert "terrain: snow (given; Table I brush unless the parameters define [terrain.snow])" in capsys.readouterr().out
    assert load_mission(out).terrains_used == ("snow",)


@pytest.mark.parametrize("change, message", [
    (["--speed-cols", "v,w"], "no column 'w'"),  # before the missing terrain
    (["--time-col", "time"], "no column 'time'"),
    (["--topic", "/odom"], "--topic: "),
])
def test_import_csv_column_errors_come_first(tmp_path, capsys, change, message):
    log = _gap_log(tmp_path)
    args = ["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v", "--out", str(tmp_path / "m.csv")]
    assert main(with_options(args, change)) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_import_csv_without_columns_says_what_is_needed(tmp_path, capsys):
    log = _gap_log(tmp_path)
    assert main(["mission", "import", str(log), "--terrain", "asphalt", "--out", str(tmp_path / "m.csv")]) == 2
    assert "a CSV log needs --time-col and --speed-cols" in capsys.readouterr().err
    assert main(["mission", "import", str(log), "--time-col", "t", "--speed-cols", "v",
                 "--out", str(tmp_path / "m.csv")]) == 2
    assert "no terrain: give --terrain T for the whole log" in capsys.readouterr().err


def test_import_help_shows_terrain_required_and_the_mapping(capsys):
    with pytest.raises(SystemExit):
        main(["mission", "import", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(--terrain T | --terrain-col C [--terrain T])" in text
    assert "--topic TOPIC" in text and "--terrain T --out F.csv" in text
    for pair in ("flooring (as tile", "sandy_loam (as dirt", "snow (as brush", "ice (as tile", "mixed (as grass"):
        assert pair in text
    assert "--max-gap-s" in text and "default 5 s" in text and "OUT-1.csv" in text


def test_a_bag_without_the_rosbag_extra_names_it(tmp_path, capsys, monkeypatch):
    import sys
    bag = tmp_path / "run.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # as if rosbags were not installed
    assert main(["mission", "import", str(bag), "--topic", "/odom", "--terrain", "asphalt",
                 "--out", str(tmp_path / "m.csv")]) == 2
    err = capsys.readouterr().err
    assert "needs the rosbags library: pip install 'cvtplan[rosbag]'" in err and err.count("\n") == 1, err
    assert not (tmp_path / "m.csv").exists()

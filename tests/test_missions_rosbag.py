"""ROS bags as missions (missions/rosbag.py): bags of each kind (ROS 1, ROS 2 sqlite3, ROS 2
mcap) written with rosbags' own writers from BorealTC logs import as the CSV logs do; bad
bags are clean exit-2 errors."""
import csv
import sys
from pathlib import Path

import numpy as np
import pytest

from cvtplan.cli.main import main
from cvtplan.messages.errors import InputError
from cvtplan.missions import load_mission
from cvtplan.missions.importer import import_log

rosbags = pytest.importorskip("rosbags", reason="the optional extra 'rosbag' (rosbags) is not installed")
from conftest import BOREALTC, SKIP_NO_BOREALTC  # noqa: E402  (one skip wording for absent test data)
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from cvtplan.missions.rosbag import SUPPORTED_TYPES, bag_topics, import_bag, import_bag_pieces  # noqa: E402

needs_logs = pytest.mark.skipif(not BOREALTC.is_dir(), reason=SKIP_NO_BOREALTC)

TS2 = get_typestore(Stores.ROS2_HUMBLE)
TS1 = get_typestore(Stores.ROS1_NOETIC)
EPOCH_NS = 1_700_000_000_000_000_000  # stamps as a robot's clock gives them (2023-11-14)
LATENCY_NS = 3_000_000  # receive time = header stamp + 3 ms: the importer must use the stamp
WHEEL_RADIUS_M = 0.1651  # the Husky's
KINDS = ("ros1", "sqlite3", "mcap")


# ------------------------------------------------------------------------ bag writing
def _time(ts, ns):
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


FRAME = {"id": "odom"}  # tests that vary the frame names (and so the byte offsets) set these
CHILD = {"id": "base_link"}


def _header(ts, ns, seq=0):
    H = ts.types["std_msgs/msg/Header"]
    if ts is TS1:
        return H(seq=seq, stamp=_time(ts, ns), frame_id=FRAME["id"])
    return H(stamp=_time(ts, ns), frame_id=FRAME["id"])


def _vec(ts, x=0.0, y=0.0, z=0.0):
    return ts.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _twist(ts, vx):
    return ts.types["geometry_msgs/msg/Twist"](linear=_vec(ts, vx), angular=_vec(ts))


def make_message(ts, msgtype, stamp_ns, value, seq=0):
    """A message of ``msgtype`` at ``stamp_ns``; ``value`` the forward speed, or for
    JointState a (names, velocities) pair."""
    T = ts.types
    if msgtype == "nav_msgs/msg/Odometry":
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                           w=1.0)),
            covariance=np.zeros(36))
        twist = T["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(ts, value), covariance=np.zeros(36))
        return T[msgtype](header=_header(ts, stamp_ns, seq), child_frame_id=CHILD["id"], pose=pose, twist=twist)
    if msgtype == "geometry_msgs/msg/TwistStamped":
        return T[msgtype](header=_header(ts, stamp_ns, seq), twist=_twist(ts, value))
    if msgtype == "geometry_msgs/msg/Twist":
        return _twist(ts, value)
    if msgtype == "sensor_msgs/msg/JointState":
        names, rates = value[:2]
        positions = value[2] if len(value) > 2 else np.zeros(len(rates))
        return T[msgtype](header=_header(ts, stamp_ns, seq), name=list(names),
                          position=np.array(positions, dtype=float), velocity=np.array(rates, dtype=float),
                          effort=np.zeros(len(rates)))
    if msgtype == "std_msgs/msg/String":
        return T[msgtype](data=str(value))
    raise AssertionError(msgtype)


def write_bag(path: Path, kind: str, topics: dict) -> Path:
    """A bag at ``path`` (+ ".bag" for ROS 1); ``topics``: name -> (msgtype, [(receive_ns,
    stamp_ns, value), ...]).  Returns the path to give the importer."""
    if kind == "ros1":
        path = path.with_suffix(".bag")
        writer, ts = Writer1(path), TS1
    else:
        plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
        writer, ts = Writer2(path, version=9, storage_plugin=plugin), TS2
    with writer:
        records = []
        for topic, (msgtype, msgs) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=ts)
            for seq, (receive_ns, stamp_ns, value) in enumerate(msgs):
                msg = make_message(ts, msgtype, stamp_ns, value, seq)
                raw = ts.serialize_ros1(msg, msgtype) if kind == "ros1" else ts.serialize_cdr(msg, msgtype)
                records.append((receive_ns, conn, raw))
        for receive_ns, conn, raw in sorted(records, key=lambda r: r[0]):
            writer.write(conn, receive_ns, raw)
    return path


def read_log(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return ([float(r["time"]) for r in rows], [float(r["velL"]) for r in rows], [float(r["velR"]) for r in rows])


JOINTS = ("left_wheel", "right_wheel", "caster")


def log_topics(path):
    """The four supported topics from one BorealTC log: the speed (velL + velR) / 2 as
    Odometry, TwistStamped and Twist; the wheel rates velL/R, velR/R as JointState."""
    t, left, right = read_log(path)
    stamps = [EPOCH_NS + round(x * 1e9) for x in t]
    mean = [(a + b) / 2 for a, b in zip(left, right, strict=True)]
    late = [s + LATENCY_NS for s in stamps]
    return {
        "/odom": ("nav_msgs/msg/Odometry", list(zip(late, stamps, mean, strict=True))),
        "/vel": ("geometry_msgs/msg/TwistStamped", list(zip(late, stamps, mean, strict=True))),
        "/cmd_vel": ("geometry_msgs/msg/Twist", list(zip(stamps, stamps, mean, strict=True))),  # receive time only
        "/joint_states": ("sensor_msgs/msg/JointState",
                          [(r, s, (JOINTS, (a / WHEEL_RADIUS_M, b / WHEEL_RADIUS_M, 99.0)))
                           for r, s, a, b in zip(late, stamps, left, right, strict=True)]),
        "/chatter": ("std_msgs/msg/String", [(late[0], 0, "hello")]),
    }


LOGS = ("snow-pro_11.csv", "asphalt-pro_01.csv")
LOG_TERRAIN = {"snow-pro_11.csv": "snow", "asphalt-pro_01.csv": "asphalt"}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """{(log, kind): bag path} for both logs and every kind; skipped without the logs."""
    if not BOREALTC.is_dir():
        pytest.skip(SKIP_NO_BOREALTC)
    root = tmp_path_factory.mktemp("bags")
    return {(log, kind): write_bag(root / f"{Path(log).stem}-{kind}", kind, log_topics(BOREALTC / log))
            for log in LOGS for kind in KINDS}


TOPIC_ARGS = {
    "/odom": {}, "/vel": {}, "/cmd_vel": {},
    "/joint_states": dict(joints=["left_wheel", "right_wheel"], wheel_radius_m=WHEEL_RADIUS_M),
}


@needs_logs
@pytest.mark.parametrize("log", LOGS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("topic", list(TOPIC_ARGS))
def test_each_bag_gives_the_csv_mission(bags, log, kind, topic):
    reference, ref_report = import_log(BOREALTC / log, "time", ["velL", "velR"], terrain=LOG_TERRAIN[log])
    m, report = import_bag(bags[log, kind], topic, LOG_TERRAIN[log], **TOPIC_ARGS[topic])
    assert m.sample_count == reference.sample_count
    assert np.max(np.abs(m.time_s - reference.time_s)) < 1e-6
    assert np.max(np.abs(m.speed_m_s - reference.speed_m_s)) < 1e-9
    assert m.terrain.tolist() == reference.terrain.tolist()
    assert report.samples_read == ref_report.samples_read and report.non_increasing_dropped == 0
    assert report.reversing_s == pytest.approx(ref_report.reversing_s, abs=1e-6)
    expected_start = EPOCH_NS * 1e-9 + (0 if topic == "/cmd_vel" else 0)
    assert report.log_start_time_s == pytest.approx(expected_start, abs=1e-6), "the header stamp, not +3 ms"
    time_words = "receive time" if topic == "/cmd_vel" else "header stamp"
    assert f"time ({time_words}" in str(report)
    if topic == "/joint_states":  # two sides, so turning on the spot is seen as in the CSV
        assert report.turn_samples == ref_report.turn_samples


@needs_logs
def test_a_single_mcap_or_db3_file_reads_as_its_folder(bags):
    folder_m, _ = import_bag(bags[LOGS[0], "mcap"], "/odom", "snow")
    for kind, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        (single,) = bags[LOGS[0], kind].glob(f"*{suffix}")
        m, _ = import_bag(single, "/odom", "snow")
        assert m.speed_m_s.tolist() == folder_m.speed_m_s.tolist()


@needs_logs
@pytest.mark.parametrize("kind", KINDS)
def test_bag_import_cli_writes_a_mission_that_plans(bags, tmp_path, capsys, kind):
    from cvtplan.ocp.options import PlanOptions
    from cvtplan.ocp.plan import plan
    from cvtplan.parameters import paper_preset
    out = tmp_path / "snow.csv"
    code = main(["mission", "import", str(bags[LOGS[0], kind]), "--topic", "/joint_states", "--joints",
                 "left_wheel,right_wheel", "--wheel-radius-m", str(WHEEL_RADIUS_M), "--terrain", "snow",
                 "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "turning on the spot:" in text and "header stamp" in text and \
        "terrain: snow (given; Table I brush unless the parameters define [terrain.snow])" in text
    m = load_mission(out)
    assert m.terrains_used == ("snow",)
    # A short slice keeps the suite fast: the first 15 s (100 intervals).
    from cvtplan.missions import Mission
    k = 101
    part = Mission(name="slice", time_s=m.time_s[:k], speed_m_s=m.speed_m_s[:k], terrain=m.terrain[:k])
    res = plan(part, paper_preset(), PlanOptions())
    assert res.cvt_feasible and res.battery_energy_J > 0


@needs_logs
def test_topics_lists_types_counts_durations_and_importable(bags, capsys):
    rows = {s.topic: s for s in bag_topics(bags[LOGS[0], "ros1"])}
    t, _, _ = read_log(BOREALTC / LOGS[0])
    assert set(rows) == {"/odom", "/vel", "/cmd_vel", "/joint_states", "/chatter"}
    assert rows["/odom"].msgtype == "nav_msgs/msg/Odometry" and rows["/odom"].count == len(t)
    assert rows["/odom"].duration_s == pytest.approx(t[-1] - t[0], abs=1e-6)
    assert rows["/joint_states"].importable and "left_wheel, right_wheel, caster" in rows["/joint_states"].how
    assert not rows["/chatter"].importable
    assert main(["mission", "topics", str(bags[LOGS[0], "mcap"])]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:5] == ["topic", "type", "messages", "duration", "importable"]
    line = next(x for x in out if x.startswith("/chatter"))
    assert "std_msgs/msg/String" in line and " no " in line
    line = next(x for x in out if x.startswith("/odom "))
    assert f"{len(t)}" in line and f"{t[-1] - t[0]:.1f} s" in line and " yes " in line


# ------------------------------------------------------------------- small hand-made bags
def simple_topic(times_s, speeds, msgtype="nav_msgs/msg/Odometry"):
    stamps = [EPOCH_NS + round(x * 1e9) for x in times_s]
    return {"/odom": (msgtype, [(k, s, v) for k, (s, v) in enumerate(zip(stamps, speeds, strict=True))])}


@pytest.mark.parametrize("kind", KINDS)
def test_hand_made_bag_speeds_and_gap_rules(tmp_path, kind):
    # 1 m/s at 0, 1, 2 s, then a 100 s gap, then -2 m/s (reversing) at 102, 103, 104 s.
    times = [0, 1, 2, 102, 103, 104]
    speeds = [1, 1, 1, -2, -2, -2]
    bag = write_bag(tmp_path / "run", kind, {"/odom": ("nav_msgs/msg/Odometry", [
        (EPOCH_NS + k, EPOCH_NS + round(t * 1e9), v) for k, (t, v) in enumerate(zip(times, speeds, strict=True))])})
    with pytest.raises(InputError, match=r"topic /odom, message 3 \(from 0\): a gap of 100 s since the previous "
                                         r"sample, longer than --max-gap-s 5 s"):
        import_bag(bag, "/odom", "asphalt")
    m, r = import_bag(bag, "/odom", "asphalt", gap="standstill")
    expected = [1, 1, 1] + [0] * 99 + [2, 2, 2]
    assert m.speed_m_s.tolist() == expected and r.reversing_s == pytest.approx(2.0)
    pieces = import_bag_pieces(bag, "/odom", "ice", gap="split", name="run")
    assert [(p.name, p.speed_m_s.tolist(), p.terrains_used) for p, _ in pieces] == [
        ("run-1", [1, 1, 1], ("ice",)), ("run-2", [2, 2, 2], ("ice",))]


def test_repeated_stamps_are_dropped_and_counted(tmp_path):
    stamps = [EPOCH_NS, EPOCH_NS + 500_000_000, EPOCH_NS + 500_000_000, EPOCH_NS + 1_000_000_000]
    bag = write_bag(tmp_path / "run", "sqlite3", {"/odom": ("nav_msgs/msg/Odometry", [
        (k, s, 1.0) for k, s in enumerate(stamps)])})
    m, r = import_bag(bag, "/odom", "asphalt")
    assert (r.samples_read, r.non_increasing_dropped) == (4, 1)
    assert m.time_s.tolist() == [0, 0.5, 1.0]


def test_field_option_picks_another_speed(tmp_path):
    bag = write_bag(tmp_path / "run", "mcap", simple_topic([0, 1, 2], [0.5, 0.5, 0.5],
                                                           "geometry_msgs/msg/TwistStamped"))
    m, _ = import_bag(bag, "/odom", "grass")
    assert m.speed_m_s.tolist() == [0.5, 0.5, 0.5]
    m, _ = import_bag(bag, "/odom", "grass", field="twist.linear.y")
    assert m.speed_m_s.tolist() == [0, 0, 0]


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory):
    """name -> bag path, each wrong in one way."""
    tmp_path = tmp_path_factory.mktemp("bad")
    out = {}
    good = write_bag(tmp_path / "good", "ros1", simple_topic([0, 1, 2], [1, 1, 1]))
    out["good"] = good
    data = good.read_bytes()
    out["truncated_ros1"] = tmp_path / "truncated.bag"
    out["truncated_ros1"].write_bytes(data[: len(data) // 2])
    mcap_dir = write_bag(tmp_path / "mc", "mcap", simple_topic([0, 1, 2], [1, 1, 1]))
    (mcap_file,) = mcap_dir.glob("*.mcap")
    mdata = mcap_file.read_bytes()
    out["truncated_mcap"] = tmp_path / "truncated.mcap"
    out["truncated_mcap"].write_bytes(mdata[: len(mdata) // 2])
    db_dir = write_bag(tmp_path / "db", "sqlite3", simple_topic([0, 1, 2], [1, 1, 1]))
    (db_file,) = db_dir.glob("*.db3")
    ddata = db_file.read_bytes()
    out["truncated_db3"] = tmp_path / "truncated.db3"
    out["truncated_db3"].write_bytes(ddata[: len(ddata) // 3])
    out["text_bag"] = tmp_path / "notes.bag"
    out["text_bag"].write_text("time,v\n0,1\n")
    out["plain_folder"] = tmp_path / "folder"
    out["plain_folder"].mkdir()
    out["imu"] = write_bag(tmp_path / "str", "sqlite3", {"/odom": ("std_msgs/msg/String", [(0, 0, "x"), (1, 0, "y")])})
    out["empty"] = write_bag(tmp_path / "empty", "mcap", {"/odom": ("nav_msgs/msg/Odometry", [])})
    out["one"] = write_bag(tmp_path / "one", "ros1", simple_topic([0], [1]))
    out["back"] = write_bag(tmp_path / "back", "sqlite3", {"/odom": ("nav_msgs/msg/Odometry", [
        (k, EPOCH_NS + s, 1.0) for k, s in enumerate([0, 10**9, 2 * 10**9, 1_500_000_000, 3 * 10**9])])})
    out["joints"] = write_bag(tmp_path / "js", "mcap", {"/joint_states": ("sensor_msgs/msg/JointState", [
        (k, EPOCH_NS + k * 10**9, (("wheel_l", "wheel_r"), (1.0, 1.0))) for k in range(3)])})
    out["fast"] = write_bag(tmp_path / "fast", "ros1", simple_topic([0, 1, 2], [1, 1e3, 1]))
    return out


BAD = [
    ("truncated_ros1", "/odom", [], "truncated.bag: not a readable ROS 1 bag"),
    ("truncated_mcap", "/odom", [], "truncated.mcap: not a readable ROS 2 mcap file"),
    ("truncated_db3", "/odom", [], "truncated.db3: not a readable ROS 2 sqlite3 file"),
    ("text_bag", "/odom", [], "notes.bag: not a readable ROS 1 bag"),
    ("plain_folder", "/odom", [], "folder: not a ROS 2 bag folder (no metadata.yaml)"),
    ("good", "/odm", [], "no topic '/odm' (did you mean '/odom'?); its topics: /odom"),
    ("imu", "/odom", [], "topic /odom is std_msgs/msg/String: can import " + ", ".join(SUPPORTED_TYPES)),
    ("empty", "/odom", [], "topic /odom: no messages"),
    ("one", "/odom", [], "1 message(s), fewer than 2 distinct stamps"),
    ("back", "/odom", [], "topic /odom, message 3 (from 0): header stamp 1700000001.500000000 s is earlier"),
    ("joints", "/joint_states", ["--joints", "left,wheel_r", "--wheel-radius-m", "0.2"],
     "message 0 (from 0): no joint 'left'; its joints: wheel_l, wheel_r"),
    ("joints", "/joint_states", [], "give the wheel joints (--joints L,R) and --wheel-radius-m R"),
    ("joints", "/joint_states", ["--joints", "wheel_l,wheel_r", "--wheel-radius-m", "-1"],
     "wheel radius (--wheel-radius-m) = -1.0: must be a finite number > 0"),
    ("good", "/odom", ["--joints", "a,b"], "--joints/--wheel-radius-m: topic /odom is nav_msgs/msg/Odometry"),
    ("good", "/odom", ["--field", "twist.twist.linear.q"],
     "--field twist.twist.linear.q: nav_msgs/msg/Odometry has no field 'q' in twist.twist.linear; fields there: x, y, z"),
    ("good", "/odom", ["--field", "header.frame_id"], "a str in nav_msgs/msg/Odometry, not a number"),
    ("good", "/odom", ["--time-col", "t"], "--time-col: "),
    ("good", "/odom", ["--terrain", "lava"], "terrain = 'lava': not a known terrain label"),
    ("fast", "/odom", [], "message 1 (from 0): speed [1000.0] m/s: must be finite and within +-100 m/s"),
]


@pytest.mark.parametrize("name, topic, extra, message", BAD, ids=[f"{b[0]}-{k}" for k, b in enumerate(BAD)])
def test_bad_bags_exit_2_with_one_line_and_write_nothing(bad_bags, tmp_path, capsys, name, topic, extra, message):
    bag = bad_bags[name]
    outdir = tmp_path / "out"
    outdir.mkdir()
    args = ["mission", "import", str(bag), "--topic", topic, "--terrain", "asphalt", "--out", str(outdir / "m.csv")]
    for option, value in zip(extra[::2], extra[1::2], strict=False):
        if option in args:
            args[args.index(option) + 1] = value
        else:
            args += [option, value]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert list(outdir.iterdir()) == [], "no output and no temporary file"


@pytest.mark.parametrize("kind", KINDS)
def test_a_stamp_going_back_is_printed_exactly(tmp_path, kind):
    """Stamps are integer nanoseconds, printed as sec.nanosec exactly rather than through a
    float (1700000029.9 s as a float prints 1700000029.900000095): one nanosecond back reads
    one nanosecond back."""
    stamps = [0, 29_900_000_001, 29_900_000_000]
    bag = write_bag(tmp_path / "back", kind, {"/odom": ("nav_msgs/msg/Odometry", [
        (k, EPOCH_NS + s, 1.0) for k, s in enumerate(stamps)])})
    with pytest.raises(InputError) as e:
        import_bag(bag, "/odom", "asphalt")
    assert ("/odom, message 2 (from 0): header stamp 1700000029.900000000 s is earlier than the one "
            "before (1700000029.900000001 s)") in str(e.value)


def test_bag_without_terrain_or_topic(tmp_path, capsys):
    bag = write_bag(tmp_path / "run", "ros1", simple_topic([0, 1, 2], [1, 1, 1]))
    assert main(["mission", "import", str(bag), "--topic", "/odom", "--out", str(tmp_path / "m.csv")]) == 2
    assert "a bag has no terrain column: give --terrain T" in capsys.readouterr().err
    assert main(["mission", "import", str(bag), "--terrain", "asphalt", "--out", str(tmp_path / "m.csv")]) == 2
    assert "a ROS bag needs --topic TOPIC" in capsys.readouterr().err
    assert main(["mission", "topics", str(tmp_path / "none.bag")]) == 2
    assert "none.bag: bag not found" in capsys.readouterr().err


def test_without_the_extra_the_command_names_it(tmp_path, capsys, monkeypatch):
    bag = write_bag(tmp_path / "run", "ros1", simple_topic([0, 1, 2], [1, 1, 1]))
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails as if not installed
    for args in (["mission", "import", str(bag), "--topic", "/odom", "--terrain", "asphalt",
                  "--out", str(tmp_path / "m.csv")], ["mission", "topics", str(bag)]):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "pip install 'cvtplan[rosbag]'" in err and err.count("\n") == 1, err
    assert not (tmp_path / "m.csv").exists()


class _Frames:
    """Frame names of lengths 0-8 in turn, so every alignment of the fields after them occurs."""

    def __init__(self):
        self.k = 0

    def __call__(self):
        self.k += 1
        FRAME["id"] = "f" * (self.k % 9)
        CHILD["id"] = "c" * ((self.k * 5) % 9)


@pytest.mark.parametrize("kind", KINDS)
def test_the_fast_byte_reader_agrees_with_rosbags_on_every_message(tmp_path, kind, monkeypatch):
    import cvtplan.missions.rosbag as rb
    rng = np.random.default_rng(7)
    n = 60
    times = np.cumsum(rng.uniform(0.05, 0.3, n))
    speeds = rng.uniform(-2, 2, n)
    stamps = [EPOCH_NS + round(t * 1e9) for t in times]
    joint_sets = [("l", "r"), ("left_wheel_joint", "right_wheel_joint", "x"), ("r", "l", "abc")]
    bag_path = tmp_path / "run"
    frames = _Frames()
    # Messages are built one by one (frames change per message) and written in receive order.
    writer_topics = {}
    for topic, msgtype in (("/odom", "nav_msgs/msg/Odometry"), ("/vel", "geometry_msgs/msg/TwistStamped"),
                           ("/cmd", "geometry_msgs/msg/Twist"), ("/js", "sensor_msgs/msg/JointState")):
        msgs = []
        for k in range(n):
            if msgtype.endswith("JointState"):
                names = joint_sets[k % 3]
                rates = [speeds[k] * (j + 1) for j in range(len(names))]
                value = (names, rates, [] if k % 2 else [0.5] * len(names))  # empty position arrays too
            else:
                value = speeds[k]
            msgs.append((stamps[k] + k, stamps[k], value))
        writer_topics[topic] = (msgtype, msgs)

    real_make = make_message

    def varying_make(ts, msgtype, stamp_ns, value, seq=0):
        frames()
        return real_make(ts, msgtype, stamp_ns, value, seq)

    monkeypatch.setitem(globals(), "make_message", varying_make)
    bag = write_bag(bag_path, kind, writer_topics)
    monkeypatch.setitem(globals(), "make_message", real_make)
    cases = [("/odom", {}), ("/vel", {}), ("/cmd", {}), ("/js", dict(joints=["l", "r"], wheel_radius_m=0.2))]
    for topic, extra in cases:
        if topic == "/js":  # joint_sets[1] has no "l": read only the messages whose names include l and r
            continue
        fast = rb.read_bag_samples(bag, topic, "asphalt", **extra)
        with monkeypatch.context() as m:
            m.setattr(rb, "fast_decoder", lambda *a: None)
            slow = rb.read_bag_samples(bag, topic, "asphalt", **extra)
        assert fast.time_s.tolist() == slow.time_s.tolist()
        assert fast.sides_m_s.tolist() == slow.sides_m_s.tolist()
        assert fast.sides_m_s[:, 0] == pytest.approx(speeds, abs=0), "and both are the values written"
    # JointState: the missing joint is found by both paths at the same message.
    for decoder in (rb.fast_decoder, lambda *a: None):
        with monkeypatch.context() as m:
            m.setattr(rb, "fast_decoder", decoder)
            with pytest.raises(InputError, match=r"message 1 \(from 0\): no joint 'l'"):
                rb.read_bag_samples(bag, "/js", "asphalt", joints=["l", "r"], wheel_radius_m=0.2)
    js_fast = rb.fast_decoder("sensor_msgs/msg/JointState", kind != "ros1")
    calls = []
    with rb.Bag(bag) as b:
        for k, (_, raw, deserialize) in enumerate(b.raw_messages("/js")):
            msg = deserialize()
            got = js_fast(raw)
            assert got is not None, f"message {k} read by the fast path"
            assert got == (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                           (tuple(msg.name), tuple(msg.velocity.tolist())))
            calls.append(k)
    assert len(calls) == n


def test_the_fast_path_is_used(tmp_path, monkeypatch):
    import cvtplan.missions.rosbag as rb
    bag = write_bag(tmp_path / "run", "mcap", simple_topic([0, 1, 2, 3], [1, 1, 1, 1]))
    count = []
    real = rb.slow_fields
    monkeypatch.setattr(rb, "slow_fields", lambda *a, **k: count.append(1) or real(*a, **k))
    rb.read_bag_samples(bag, "/odom", "asphalt")
    assert len(count) == 1, "only the first message is deserialised, to check the fast path"


def test_bag_gap_split_through_the_cli(tmp_path, capsys):
    times = [0, 1, 2, 102, 103, 104]
    bag = write_bag(tmp_path / "run", "mcap", simple_topic(times, [1, 1, 1, 2, 2, 2], "geometry_msgs/msg/TwistStamped"))
    out = tmp_path / "out" / "m.csv"
    assert main(["mission", "import", str(bag), "--topic", "/odom", "--terrain", "gravel", "--gap", "split",
                 "--out", str(out)]) == 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["m-1.csv", "m-2.csv"]
    assert load_mission(out.parent / "m-2.csv").speed_m_s.tolist() == [2, 2, 2]
    assert "split: this is piece 2 of 2" in capsys.readouterr().out


def test_an_interrupt_while_reading_a_bag_exits_130_and_writes_nothing(tmp_path, capsys, monkeypatch):
    import cvtplan.missions.rosbag as rb
    bag = write_bag(tmp_path / "run", "ros1", simple_topic([0, 1, 2], [1, 1, 1]))

    def interrupted(*args):
        def read(raw):
            raise KeyboardInterrupt
        return read

    monkeypatch.setattr(rb, "fast_decoder", interrupted)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["mission", "import", str(bag), "--topic", "/odom", "--terrain", "asphalt",
                 "--out", str(out / "m.csv")]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert list(out.iterdir()) == []

"""Mission commands of ``cvtplan``: ``missions``, ``mission synth``, ``mission import``,
``mission topics``.

:func:`add_subcommands` registers them on cli.main's subparsers; each sets ``handler``,
which returns the exit code.  Bad input raises InputError (cli.main: one line, exit 2).
Output files are written atomically, their format chosen by extension (.csv or .toml;
TOML needs a segment description, so an imported log is written as CSV).
"""
from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from cvtplan.messages.errors import InputError
from cvtplan.missions.catalog import builtin_summaries
from cvtplan.missions.csv_format import save_csv, to_csv_text
from cvtplan.missions.importer import DEFAULT_MAX_GAP_S, GAP_RULES, TERRAIN_MAP_TEXT, import_log_pieces
from cvtplan.missions.mission import SPEED_ALLOWED, Mission
from cvtplan.missions.rosbag import SUPPORTED_TYPES, bag_topics, import_bag_pieces, is_bag
from cvtplan.missions.synth import measured_percents, speed_edge, synthesize
from cvtplan.missions.toml_format import save_toml
from cvtplan.models.terrain import TERRAINS
from cvtplan.runtime.files import atomic_output, check_output_file

_SAVERS = {".csv": save_csv, ".toml": save_toml}


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("missions", help="list the built-in missions and routes",
                              description="List the built-in missions and routes (usable wherever a mission "
                                          "path is).")
    p.set_defaults(handler=list_command)

    m = subparsers.add_parser("mission", help="make mission files: synthesise one or import a robot log "
                                                    "(CSV or ROS bag)",
                              description="Make mission files.")
    msub = m.add_subparsers(dest="mission_command", required=True, metavar="{synth,import,topics}")

    s = msub.add_parser("synth", help="a profile with bounded acceleration following a speed histogram",
                        description="Synthesise a speed profile whose time-weighted histogram follows "
                                    "the given one, with bounded acceleration (missions.synth).")
    s.add_argument("--bins", required=True, metavar="E0,E1,...",
                   help="speed bin edges in m/s, starting at 0 (e.g. 0,0.1,0.5,1,2.4)")
    s.add_argument("--percents", required=True, metavar="P1,P2,...",
                   help="share of time per bin in percent; with --standstill-percent they add up to 100")
    s.add_argument("--standstill-percent", type=float, default=0.0, metavar="P",
                   help="share of time at exactly 0 m/s (default 0)")
    s.add_argument("--duration-s", type=float, required=True, metavar="S", help="mission duration in s")
    s.add_argument("--accel-limit", type=float, required=True, metavar="A", help="m/s^2")
    s.add_argument("--sample-period-s", type=float, default=1.0, metavar="S", help="default 1 s")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0): same seed, same mission")
    s.add_argument("--terrain", default="asphalt", metavar="T[,T2,...]",
                   help=f"Table I terrain(s), drawn per dwell ({', '.join(TERRAINS)}; default asphalt)")
    s.add_argument("--mean-dwell-s", type=float, default=20.0, metavar="S",
                   help="mean time at one speed (default 20 s)")
    s.add_argument("--name", default=None, help="mission name (default: the output file name)")
    s.add_argument("--out", required=True, metavar="F", help="output mission file, .toml or .csv")
    s.set_defaults(handler=synth_command)

    i = msub.add_parser(
        "import", help="a robot drive log (CSV or ROS bag) as a mission",
        usage=("%(prog)s LOG.csv --time-col C --speed-cols C1,C2,... (--terrain T | --terrain-col C "
               "[--terrain T]) [--current-cols C[,C2]] [--voltage-col C] [--track-width-m W] --out F.csv "
               "[options]\n"
               "       %(prog)s RUN.bag|RUN_DIR|RUN.mcap --topic TOPIC [--field F | --joints L,R "
               "--wheel-radius-m R] [--battery-topic TOPIC] --terrain T --out F.csv [options]"),
        description="Import a robot drive log, a CSV file or one topic of a ROS bag: speed = |mean of the "
                    "speed columns| (reversing by magnitude), resampled to a uniform grid; prints the "
                    "import report (missions.importer, missions.rosbag). Measured current, voltage, side "
                    "speeds and turning rate can be kept as mission channels (docs/missions.md). "
                    "--terrain is required unless a "
                    f"CSV log has a --terrain-col. Terrain labels map to Table I: {TERRAIN_MAP_TEXT}.")
    i.add_argument("log", metavar="LOG", help="log CSV file with a header, or a ROS bag: RUN.bag (ROS 1), "
                                              "RUN_DIR (ROS 2, sqlite3 or mcap), RUN.mcap or RUN.db3")
    c = i.add_argument_group("CSV logs")
    c.add_argument("--time-col", default=None, metavar="C", help="time column (s); required for a CSV log")
    c.add_argument("--speed-cols", default=None, metavar="C1,C2,...",
                   help="speed columns (m/s), averaged; required for a CSV log")
    c.add_argument("--terrain-col", default=None, metavar="C",
                   help="log column of terrain labels, mapped to Table I as --terrain is")
    c.add_argument("--current-cols", default=None, metavar="C[,C2]",
                   help="measured current columns (A), kept in the mission: one as current_A, or two, "
                        "left then right, as current_left_A and current_right_A")
    c.add_argument("--voltage-col", default=None, metavar="C",
                   help="measured battery voltage column (V), kept as voltage_V")
    b = i.add_argument_group("ROS bags (needs the extra: pip install 'cvtplan[rosbag]')")
    b.add_argument("--topic", default=None, metavar="TOPIC",
                   help="topic to import (cvtplan mission topics RUN lists them): "
                        + ", ".join(SUPPORTED_TYPES))
    b.add_argument("--field", default=None, metavar="F",
                   help="dotted speed field (m/s) instead of the type's forward speed (Odometry "
                        "twist.twist.linear.x, TwistStamped twist.linear.x, Twist linear.x)")
    b.add_argument("--joints", default=None, metavar="L,R,...",
                   help="JointState: the wheel joints; speed = --wheel-radius-m x mean wheel rate")
    b.add_argument("--wheel-radius-m", type=float, default=None, metavar="R", help="JointState: wheel radius (m)")
    b.add_argument("--battery-topic", default=None, metavar="TOPIC",
                   help="a sensor_msgs/msg/BatteryState topic: its current, sign flipped to positive while "
                        "discharging (ROS reports discharge as negative), kept as current_A, and its voltage "
                        "as voltage_V")
    i.add_argument("--terrain", default=None, metavar="T",
                   help="terrain of the whole log (required without --terrain-col), or of unlabelled cells "
                        f"with --terrain-col: {TERRAIN_MAP_TEXT}")
    i.add_argument("--track-width-m", type=float, default=None, metavar="W",
                   help="distance between the left and right wheels or tracks (m): keeps the turning rate "
                        "yaw_rate_rad_s = (right - left) / W, counter-clockwise positive; needs two speed "
                        "columns, left then right (CSV), or two --joints (bag)")
    i.add_argument("--dt", type=float, default=None, metavar="S",
                   help="sample period (default: the median log period to 2 significant digits)")
    i.add_argument("--max-gap-s", type=float, default=DEFAULT_MAX_GAP_S, metavar="S",
                   help=f"longest interval between log samples that is not a gap (default {DEFAULT_MAX_GAP_S:g} s)")
    i.add_argument("--gap", choices=GAP_RULES, default="error",
                   help="a gap longer than --max-gap-s: error (default, names the line), standstill (the "
                        "robot at rest in it), split (one mission per piece, written as OUT-1.csv, "
                        "OUT-2.csv, ..., all or none), interpolate (speed linear across it)")
    i.add_argument("--name", default=None, help="mission name (default: the output file name)")
    i.add_argument("--out", required=True, metavar="F", help="output mission file (.csv)")
    i.set_defaults(handler=import_command)

    t = msub.add_parser("topics", help="the topics of a ROS bag, marking those mission import reads",
                        description="List a ROS bag's topics: message type, count, duration (receive "
                                    "times), and whether (and how) `mission import` can read it.")
    t.add_argument("bag", metavar="RUN", help="RUN.bag (ROS 1), RUN_DIR (ROS 2), RUN.mcap or RUN.db3")
    t.set_defaults(handler=topics_command)


def _saver(out: str, allowed=tuple(_SAVERS)):
    """The writer for ``--out``, chosen by its extension; the path is checked first."""
    check_output_file(out, "--out")
    suffix = Path(out).suffix.lower()
    if suffix not in allowed:
        raise InputError(f"--out {out}: the file must end in {' or '.join(allowed)}")
    return _SAVERS[suffix]


def _floats(option: str, text: str) -> list[float]:
    values = []
    for k, item in enumerate(text.split(","), start=1):
        try:
            values.append(float(item))
        except ValueError:
            raise InputError(f"{option} {text}: item {k} {item.strip()!r} is not a number") from None
    return values


def _speeds(option: str, text: str) -> list[float]:
    """Comma-separated speeds, each within the mission speed range (missions.mission)."""
    values = _floats(option, text)
    for k, (item, v) in enumerate(zip(text.split(","), values, strict=True), start=1):
        try:
            speed_edge(option, v)
        except InputError:
            raise InputError(f"{option} {text}: item {k} {item.strip()!r}: must be {SPEED_ALLOWED}") from None
    return values


def _names(option: str, text: str) -> list[str]:
    names = [t.strip() for t in text.split(",")]
    if not all(names):
        raise InputError(f"{option} {text!r}: an empty name in the list")
    return names


def _duration(s) -> str:
    if s.duration_s is None:
        return "free"   # a route with a time weight: the planner chooses the trip time
    return f"{s.duration_s / 60:.1f} min" + (" max" if s.kind == "route" else "")


def list_command(args: argparse.Namespace) -> int:
    """The built-in missions, then the built-in routes (kind ``route``: its duration is the
    time budget, its distance the legs' sum); every name works wherever a mission is taken."""
    rows = [(s.name, s.kind, _duration(s), f"{s.distance_m:.0f} m", ", ".join(s.terrains), s.summary)
            for s in builtin_summaries()]
    header = ("name", "kind", "duration", "distance", "terrains", "description")
    widths = [max(len(r[k]) for r in rows + [header]) for k in range(5)]
    for r in [header, *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(r[:5], widths, strict=True)) + "  " + r[5])
    return 0


def _summary(mission: Mission, out: str) -> str:
    return (f"wrote {out}: mission {mission.name!r}, {mission.duration_s:.1f} s, "
            f"{mission.distance_m:.1f} m, {mission.sample_count} samples, max "
            f"{mission.max_speed_m_s:.3f} m/s, terrains {', '.join(mission.terrains_used)}"
            + (f", channels {', '.join(mission.channels)}" if mission.channels else ""))


def synth_command(args: argparse.Namespace) -> int:
    save = _saver(args.out)
    edges = _speeds("--bins", args.bins)
    mission = synthesize(
        edges, _floats("--percents", args.percents), args.duration_s, args.accel_limit,
        sample_period_s=args.sample_period_s, seed=args.seed,
        terrain=_names("--terrain", args.terrain), standstill_percent=args.standstill_percent,
        mean_dwell_s=args.mean_dwell_s, name=args.name or Path(args.out).stem)
    save(mission, args.out)
    print(_summary(mission, args.out))
    stand, moving = measured_percents(mission, edges)
    print(f"  histogram achieved: standstill {stand:.2f} %; "
          + ", ".join(f"{a:g}-{b:g} m/s {p:.2f} %" for a, b, p in zip(edges, edges[1:], moving, strict=False)))
    return 0


_CSV_OPTIONS = (("time_col", "--time-col"), ("speed_cols", "--speed-cols"), ("terrain_col", "--terrain-col"),
                ("current_cols", "--current-cols"), ("voltage_col", "--voltage-col"))
_BAG_OPTIONS = (("topic", "--topic"), ("field", "--field"), ("joints", "--joints"),
                ("wheel_radius_m", "--wheel-radius-m"), ("battery_topic", "--battery-topic"))


def _refuse(args, options, what: str) -> None:
    for attr, option in options:
        if getattr(args, attr) is not None:
            raise InputError(f"{option}: {args.log} is {what}")


def import_command(args: argparse.Namespace) -> int:
    save = _saver(args.out, allowed=(".csv",))
    name = args.name or Path(args.out).stem
    if is_bag(args.log):
        _refuse(args, _CSV_OPTIONS, "a ROS bag, which takes --topic (and --field or --joints, and "
                                    "--battery-topic for current and voltage), not CSV columns")
        if args.topic is None:
            raise InputError(f"{args.log}: a ROS bag needs --topic TOPIC (cvtplan mission topics {args.log} "
                             "lists them)")
        joints = None if args.joints is None else _names("--joints", args.joints)
        pieces = import_bag_pieces(args.log, args.topic, args.terrain, field=args.field, joints=joints,
                                   wheel_radius_m=args.wheel_radius_m, sample_period_s=args.dt, name=name,
                                   max_gap_s=args.max_gap_s, gap=args.gap, battery_topic=args.battery_topic,
                                   track_width_m=args.track_width_m)
    else:
        _refuse(args, _BAG_OPTIONS, "a CSV log, which takes --time-col and --speed-cols (bag options are for "
                                    f"{', '.join(('.bag', '.mcap', '.db3'))} files and ROS 2 bag folders)")
        missing = [o for a, o in _CSV_OPTIONS[:2] if getattr(args, a) is None]
        if missing:
            raise InputError(f"{args.log}: a CSV log needs {' and '.join(missing)} (the time column and the "
                             "speed columns of its header)")
        pieces = import_log_pieces(
            args.log, args.time_col, _names("--speed-cols", args.speed_cols), terrain=args.terrain,
            terrain_col=args.terrain_col, sample_period_s=args.dt, name=name, max_gap_s=args.max_gap_s,
            gap=args.gap,
            current_cols=None if args.current_cols is None else _names("--current-cols", args.current_cols),
            voltage_col=args.voltage_col, track_width_m=args.track_width_m)
    if args.gap == "split":
        return _write_pieces(pieces, args.out)
    ((mission, report),) = pieces
    save(mission, args.out)
    print(report)
    print(_summary(mission, args.out))
    return 0


def piece_paths(out: str, count: int) -> list[Path]:
    """Where ``--gap split`` writes its missions: OUT-1.csv, OUT-2.csv, ... beside OUT."""
    p = Path(out)
    return [p.with_name(f"{p.stem}-{n}{p.suffix}") for n in range(1, count + 1)]


def _write_pieces(pieces, out: str) -> int:
    """All or nothing: every piece into a temporary file beside its target, renamed into
    place only when all are written (runtime.files.atomic_output, nested)."""
    paths = piece_paths(out, len(pieces))
    for p in paths:
        check_output_file(p, "--out")
    texts = [to_csv_text(m) for m, _ in pieces]
    with contextlib.ExitStack() as stack:
        for p, text in zip(paths, texts, strict=True):
            tmp = stack.enter_context(atomic_output(p))
            with open(tmp, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
    for (mission, report), p in zip(pieces, paths, strict=True):
        print(report)
        print(_summary(mission, str(p)))
    return 0


def topics_command(args: argparse.Namespace) -> int:
    rows = [(s.topic, s.msgtype, str(s.count), f"{s.duration_s:.1f} s", "yes" if s.importable else "no", s.how)
            for s in bag_topics(args.bag)]
    header = ("topic", "type", "messages", "duration", "importable", "how")
    widths = [max(len(r[k]) for r in rows + [header]) for k in range(5)]
    for r in [header, *rows]:
        print("  ".join(c.rjust(w) if k in (2, 3) else c.ljust(w) for k, (c, w) in enumerate(zip(r[:5], widths, strict=True)))
              + "  " + r[5])
    return 0

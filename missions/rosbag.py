"""ROS bags as drive logs: ROS 1 (``.bag``), ROS 2 folders (sqlite3 or mcap storage) and
single ROS 2 storage files (``.mcap``, ``.db3``), read with the pure-Python ``rosbags``
library (the optional extra ``rosbag``: ``pip install 'cvtplan[rosbag]'``; no ROS install).

One topic of the bag is the log.  Its messages, and what the importer takes as the
signed forward speed (its magnitude becomes the mission speed, reversing counted by
magnitude, as for a CSV log; :mod:`cvtplan.missions.importer`):

* ``nav_msgs/msg/Odometry``: ``twist.twist.linear.x`` (m/s, in the child frame);
* ``geometry_msgs/msg/TwistStamped``: ``twist.linear.x``;
* ``geometry_msgs/msg/Twist``: ``linear.x``;
* ``sensor_msgs/msg/JointState``: the wheel joints named by ``joints`` (``--joints
  left,right``): each wheel's ground speed is ``wheel_radius_m`` x its ``velocity`` (rad/s),
  one "side" per joint, and the speed is their mean (turning on the spot is then detected
  as for a CSV log's side columns).  Assumes no wheel slip.

``field`` (``--field``) replaces the default field of the first three by another dotted
field path of the message (e.g. ``twist.twist.linear.y`` for a robot whose forward axis is
y).  ROS 1 type names (``nav_msgs/Odometry``) are the same types.

**Time** is the header stamp (``header.stamp``) where the message type has a header, else
(``Twist``) the bag's receive time; the report says which.  Messages are read in receive
order: a stamp equal to the one before is dropped and counted (as a CSV log's repeated
stamps are), a stamp earlier than the one before is an error naming the message (index
from 0 within the topic), since out-of-order stamps on one topic mean mixed publishers or
clocks, which dropping would hide.  Mission time starts at 0; the first stamp is in the
report.  Then everything is as for a CSV log: the same resampling, gap rules
(``max_gap_s``, ``gap``), report and caps (speeds within +-100 m/s).

**Speed of reading**: deserialising every message costs most of an import, so the default
fields are read straight from the serialized bytes (fixed offsets after the header and
frame names, ROS 1 or little-endian CDR); the first message is checked against rosbags'
own deserialiser, and any message the byte reader cannot read for certain (or every one,
with ``--field``) is deserialised by rosbags.

**Terrain**: a bag has no terrain column, so ``terrain`` is required, mapped with
:data:`cvtplan.missions.importer.LOG_TERRAIN_MAP` as ``--terrain`` is for CSV logs.

**Measured channels** (:data:`cvtplan.missions.mission.CHANNELS`):

* turning: the three twist types' ``angular.z`` (``twist.twist.angular.z`` of Odometry,
  ``twist.angular.z`` of TwistStamped), always kept as ``yaw_rate_rad_s`` (rad/s, REP 103:
  z up, counter-clockwise positive); JointState with exactly two joints (left, right) keeps
  ``speed_left_m_s`` and ``speed_right_m_s``, and with ``track_width_m``
  (``--track-width-m``) also ``yaw_rate_rad_s = (right - left) / track_width_m``;
* battery: ``battery_topic`` (``--battery-topic``), a ``sensor_msgs/msg/BatteryState``
  topic: ``current`` and ``voltage``.  ROS reports ``current`` negative while
  discharging; the mission keeps the discharge current positive, ``current_A =
  -current``, and ``voltage_V = voltage``.  A field that is NaN in every message is not
  measured (ROS's convention) and is not kept; a NaN or infinity in some messages only is
  an error naming the message.  Its time is the header stamp when the speed topic's is, the
  receive time otherwise (one clock for both); stamps as for the speed topic (repeated
  dropped, going back an error).  It has times of its own: a gap longer than ``max_gap_s``
  in it follows ``gap`` (an error, or interpolated across), it must cover the mission to
  within ``max_gap_s`` at each end (its end values held there, reported), and it is
  resampled as cell means that keep its charge (:func:`cvtplan.missions.mission.cell_means`).
"""
from __future__ import annotations

import contextlib
import os
import sqlite3
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cvtplan.messages.errors import InputError, suggest
from cvtplan.missions import values as _values
from cvtplan.missions._files import MAX_CONFIG_BYTES, check_input_file, read_bytes
from cvtplan.missions.importer import (
    DEFAULT_MAX_GAP_S,
    TERRAIN_MAP_TEXT,
    ImportReport,
    LogChannel,
    LogSamples,
    check_gap_rule,
    check_max_gap,
    check_track_width,
    checked_log_terrain,
    given_terrain_text,
    missions_from_samples,
    only_piece,
    refuse_split_gap,
    side_channels,
)
from cvtplan.missions.mission import MAX_SPEED_M_S, NEED_TWO_SAMPLES, Mission

#: Message type -> (default speed field, has a header).
SPEED_FIELDS: dict[str, tuple[str, bool]] = {
    "nav_msgs/msg/Odometry": ("twist.twist.linear.x", True),
    "geometry_msgs/msg/TwistStamped": ("twist.linear.x", True),
    "geometry_msgs/msg/Twist": ("linear.x", False),
}
#: Message type -> its turning rate field (rad/s, z up), kept as ``yaw_rate_rad_s``.
YAW_FIELDS: dict[str, str] = {
    "nav_msgs/msg/Odometry": "twist.twist.angular.z",
    "geometry_msgs/msg/TwistStamped": "twist.angular.z",
    "geometry_msgs/msg/Twist": "angular.z",
}
JOINT_STATE = "sensor_msgs/msg/JointState"
#: The message type of ``--battery-topic``.
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
#: Every message type that can be imported.
SUPPORTED_TYPES = (*SPEED_FIELDS, JOINT_STATE)
#: Suffixes of bag files; a folder is read as a ROS 2 bag.
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
EXTRA_HINT = "pip install 'cvtplan[rosbag]' (the optional extra 'rosbag', the rosbags library)"
MAX_WHEEL_RADIUS_M = 10.0


def is_bag(path: str | os.PathLike) -> bool:
    """True when ``path`` names a bag (by suffix, or a folder), so is not a CSV log."""
    p = Path(path)
    return p.suffix.lower() in BAG_SUFFIXES or p.is_dir()


def _rosbags():
    """The rosbags reader pieces, or an InputError naming the extra to install."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag1 import ReaderError as ReaderError1
        from rosbags.rosbag2 import ReaderError as ReaderError2
        from rosbags.serde import SerdeError
        from rosbags.typesys import Stores, TypesysError, get_typestore
    except ImportError:
        raise InputError(f"reading ROS bags needs the rosbags library: {EXTRA_HINT}") from None
    # what a corrupt bag makes the reader raise: a length field of 2^63 (OverflowError) or
    # of terabytes (MemoryError), metadata nested 100,000 deep (RecursionError), a damaged
    # sqlite3 file read through apsw (apsw.CorruptError) ...
    errors = (AnyReaderError, ReaderError1, ReaderError2, SerdeError, TypesysError, sqlite3.Error,
              struct.error, EOFError, ValueError, IndexError, KeyError, UnicodeDecodeError, OSError,
              AssertionError, AttributeError, TypeError, OverflowError, MemoryError, RecursionError)
    try:
        import apsw  # rosbags reads sqlite3 storage through apsw when it is installed
    except ImportError:
        pass
    else:
        errors += (apsw.Error,)
    return AnyReader, errors, get_typestore(Stores.LATEST)


def _kind(p: Path) -> str:
    if p.is_dir():
        return "ROS 2 bag folder"
    return {".bag": "ROS 1 bag", ".mcap": "ROS 2 mcap file", ".db3": "ROS 2 sqlite3 file"}.get(
        p.suffix.lower(), "ROS bag")


class Bag:
    """An open bag; rosbags errors become one-line InputErrors naming the file."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.kind = _kind(self.path)
        any_reader, self.errors, default_types = _rosbags()
        if not os.path.lexists(self.path):
            raise InputError(f"{self.path}: bag not found")
        if self.path.is_dir() and not os.path.lexists(self.path / "metadata.yaml"):
            raise InputError(f"{self.path}: not a ROS 2 bag folder (no metadata.yaml); give a ROS 2 bag "
                             f"folder, or a {', '.join(BAG_SUFFIXES)} file")
        if not self.path.is_dir() and self.path.suffix.lower() not in BAG_SUFFIXES:
            raise InputError(f"{self.path}: not a bag: give a ROS 2 bag folder or a "
                             f"{', '.join(BAG_SUFFIXES)} file")
        check_bag_files(self.path)
        with self.guard():
            self.reader = any_reader([self.path], default_typestore=default_types)
            self.reader.open()

    def guard(self) -> _Guard:
        return _Guard(self)

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing a broken bag must not hide the first error
            self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if hasattr(self, "reader"):
            self.close()
        return False

    def topics(self) -> dict:
        with self.guard():
            return {name: info for name, info in self.reader.topics.items()}

    def connections(self, topic: str) -> list:
        return [c for c in self.reader.connections if c.topic == topic]

    def messages(self, topic: str) -> Iterator[tuple[int, object]]:
        """(receive time ns, message) of ``topic``, in receive order."""
        conns = self.connections(topic)
        with self.guard():
            for conn, stamp_ns, raw in self.reader.messages(connections=conns):
                yield stamp_ns, self.reader.deserialize(raw, conn.msgtype)

    def raw_messages(self, topic: str) -> Iterator[tuple[int, bytes, Callable[[], object]]]:
        """(receive time ns, serialized bytes, deserialize function) of ``topic``."""
        conns = self.connections(topic)
        with self.guard():
            for conn, stamp_ns, raw in self.reader.messages(connections=conns):
                yield stamp_ns, raw, lambda raw=raw, t=conn.msgtype: self.reader.deserialize(raw, t)

    def decode(self, fn: Callable[[], object]) -> object:
        """``fn()`` (a deserialisation) with the bag's errors as InputErrors."""
        with self.guard():
            return fn()

    def receive_times(self, topic: str) -> list[int]:
        with self.guard():
            return [ns for _, ns, _ in self.reader.messages(connections=self.connections(topic))]


def check_bag_files(path: Path) -> None:
    """The files rosbags will open, checked before it opens them (runtime.files.check_input_file):
    a bag file, or every file of a ROS 2 bag folder, must be a regular file (a named pipe would
    block, ``/dev/zero`` never ends), and a folder's metadata.yaml at most
    :data:`~cvtplan.runtime.files.MAX_CONFIG_BYTES` (it is read whole).  Storage files may be
    of any size: they are read by their index, message by message."""
    if not path.is_dir():
        check_input_file(path, _kind(path), None)
        return
    metadata = path / "metadata.yaml"
    _check_yaml_depth(read_bytes(metadata, "ROS 2 bag metadata file", MAX_CONFIG_BYTES), metadata)
    for entry in sorted(path.iterdir()):
        if entry.name != "metadata.yaml" and not entry.is_dir():
            check_input_file(entry, f"file of the {_kind(path)}", None)


#: The deepest nesting of YAML flow collections (``[`` and ``{``) read from a bag's
#: metadata.yaml; rosbag2 writes a few levels.  The YAML parser takes seconds to fail on
#: 10,000 (then a RecursionError), so deeper is refused before it runs.
MAX_YAML_FLOW_DEPTH = 100


def _check_yaml_depth(data: bytes, path: Path) -> None:
    """An InputError if ``data`` nests ``[``/``{`` deeper than :data:`MAX_YAML_FLOW_DEPTH`
    (counted over the whole text, quotes included: a real metadata.yaml has no such runs)."""
    b = np.frombuffer(data, dtype=np.uint8)
    step = (np.isin(b, (0x5B, 0x7B)).astype(np.int64) - np.isin(b, (0x5D, 0x7D)))
    depth = int(np.cumsum(step).max()) if b.size else 0
    if depth > MAX_YAML_FLOW_DEPTH:
        raise InputError(f"{path}: not a readable ROS 2 bag metadata file: lists or maps nested {depth} deep "
                         f"(nested too deeply; at most {MAX_YAML_FLOW_DEPTH} levels are read)")


class _Guard:
    def __init__(self, bag: Bag):
        self.bag = bag

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None or isinstance(exc, InputError) or not isinstance(exc, self.bag.errors):
            return False
        reason = " ".join(str(exc).split()) or type(exc).__name__
        if isinstance(exc, MemoryError):
            reason = "a record claims more bytes than memory holds (a corrupt length field)"
        elif isinstance(exc, OverflowError):
            reason = f"a length or count field too large ({reason})"
        elif isinstance(exc, RecursionError):
            reason = "nested too deeply (lists or maps inside one another, thousands of levels)"
        raise InputError(f"{self.bag.path}: not a readable {self.bag.kind} (truncated or not a bag?): "
                         f"{reason[:200]}") from None


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag, for ``cvtplan mission topics``."""

    topic: str
    msgtype: str
    count: int
    duration_s: float  # first to last receive time
    importable: bool
    how: str  # how to import it, or why not


def bag_topics(path: str | os.PathLike) -> list[TopicSummary]:
    """Every topic of the bag with its type, message count, receive-time span, and whether
    (and how) :func:`import_bag` can read it."""
    with Bag(path) as bag:
        out = []
        for name, info in sorted(bag.topics().items()):
            msgtype = info.msgtype or "(several types)"
            times = bag.receive_times(name) if info.msgcount else []
            duration = (max(times) - min(times)) * 1e-9 if times else 0.0
            if msgtype in SPEED_FIELDS:
                field, header = SPEED_FIELDS[msgtype]
                how = f"--topic {name}: speed {field}, time {'header stamp' if header else 'receive time'}"
            elif msgtype == JOINT_STATE:
                joints = _first_joint_names(bag, name) if info.msgcount else []
                how = (f"--topic {name} --joints L,R --wheel-radius-m R (joints: "
                       f"{', '.join(joints) or 'none'})")
            elif msgtype == BATTERY_STATE:
                how = (f"--battery-topic {name}: current (kept as discharge-positive current_A) and "
                       "voltage, beside a speed --topic")
            else:
                how = "not a speed message"
            if not info.msgcount:
                how += "; no messages"
            out.append(TopicSummary(name, msgtype, int(info.msgcount), duration,
                                    msgtype in SUPPORTED_TYPES and info.msgcount > 0, how))
        return out


def _first_joint_names(bag: Bag, topic: str) -> list[str]:
    for _, msg in bag.messages(topic):
        return list(msg.name)
    return []


def import_bag(path: str | os.PathLike, topic: str, terrain: str, field: str | None = None,
               joints: Sequence[str] | None = None, wheel_radius_m: float | None = None,
               sample_period_s: float | None = None, name: str | None = None,
               max_gap_s: float = DEFAULT_MAX_GAP_S, gap: str = "error", *,
               battery_topic: str | None = None, track_width_m: float | None = None
               ) -> tuple[Mission, ImportReport]:
    """One topic of a bag as a mission, and the import report (module docstring).

    ``gap = "split"`` gives several missions: use :func:`import_bag_pieces`.
    ``battery_topic`` and ``track_width_m`` keep measured channels (module docstring).
    """
    return only_piece(import_bag_pieces(path, topic, terrain, field, joints, wheel_radius_m, sample_period_s,
                                     name, max_gap_s, refuse_split_gap(gap), battery_topic=battery_topic,
                                     track_width_m=track_width_m))


def import_bag_pieces(path: str | os.PathLike, topic: str, terrain: str, field: str | None = None,
                      joints: Sequence[str] | None = None, wheel_radius_m: float | None = None,
                      sample_period_s: float | None = None, name: str | None = None,
                      max_gap_s: float = DEFAULT_MAX_GAP_S, gap: str = "error", *,
                      battery_topic: str | None = None, track_width_m: float | None = None
                      ) -> list[tuple[Mission, ImportReport]]:
    """:func:`import_bag` for any gap rule: one (mission, report) per piece."""
    gap = check_gap_rule(gap)
    max_gap_s = check_max_gap(max_gap_s)
    samples = read_bag_samples(path, topic, terrain, field, joints, wheel_radius_m,
                               battery_topic=battery_topic, track_width_m=track_width_m)
    return missions_from_samples(samples, sample_period_s, name or Path(path).stem, max_gap_s, gap)


def read_bag_samples(path: str | os.PathLike, topic: str, terrain: str, field: str | None = None,
                     joints: Sequence[str] | None = None, wheel_radius_m: float | None = None, *,
                     battery_topic: str | None = None, track_width_m: float | None = None) -> LogSamples:
    """The topic's time stamps, side speeds and measured channels, checked (module docstring)."""
    if terrain is None:
        raise InputError(f"{path}: a bag has no terrain column: give --terrain T ({TERRAIN_MAP_TEXT})")
    mapped_terrain = checked_log_terrain("terrain", terrain)
    if track_width_m is not None:
        track_width_m = check_track_width(track_width_m)
    with Bag(path) as bag:
        topics = bag.topics()
        if topic not in topics:
            raise InputError(f"{path}: no topic {topic!r}{suggest(topic, topics)}; its topics: "
                             f"{', '.join(sorted(topics)) or 'none'}")
        msgtype = topics[topic].msgtype or "(messages of several types)"
        if msgtype not in SUPPORTED_TYPES:
            raise InputError(f"{path}: topic {topic} is {msgtype}: can import {', '.join(SUPPORTED_TYPES)}")
        extract, speed_names, header = _extractor(path, topic, msgtype, field, joints, wheel_radius_m)
        if track_width_m is not None and (msgtype != JOINT_STATE or len(speed_names) != 2):
            why = (f"topic {topic} is {msgtype}, whose turning rate is its {YAW_FIELDS[msgtype]} (kept as "
                   "yaw_rate_rad_s)" if msgtype in YAW_FIELDS
                   else f"topic {topic} has {len(speed_names)} wheel joints, not two (left, right)")
            raise InputError(f"--track-width-m {track_width_m:g}: {why}; --track-width-m is for {JOINT_STATE} "
                             "with two wheel joints, --joints L,R")
        if battery_topic is not None:
            _check_battery_topic(path, topics, battery_topic)
        turn = _yaw_reader(msgtype)
        fast = fast_decoder(msgtype, bag.reader.is2) if field is None else None
        stamps: list[int] = []
        values: list = []
        yaws: list[float] = []
        for k, (receive_ns, raw, deserialize) in enumerate(bag.raw_messages(topic)):
            quick = fast(raw) if fast is not None else None
            # the fast path must read the first message as rosbags does
            if quick is not None and k == 0 and quick != slow_fields(bag.decode(deserialize), msgtype, header):
                fast, quick = None, None
            if quick is None:
                quick = slow_fields(bag.decode(deserialize), msgtype, header, whole=field is not None)
            stamp_ns, payload = quick
            stamps.append(int(receive_ns) if stamp_ns is None else stamp_ns)
            values.append(extract(payload, k))
            if turn is not None:
                yaws.append(turn(payload))
        battery = (None if battery_topic is None
                   else _read_battery(bag, path, battery_topic, header))
    where_msg = f"{path}: topic {topic}"
    if not stamps:
        raise InputError(f"{where_msg}: no messages: {NEED_TWO_SAMPLES}")
    ns = np.array(stamps, dtype=np.int64)
    sides = np.array(values, dtype=float).reshape(len(values), -1)
    bad = np.flatnonzero(~(np.isfinite(sides) & (np.abs(sides) <= MAX_SPEED_M_S)).all(axis=1))
    if bad.size:
        k = int(bad[0])
        raise InputError(f"{where_msg}, message {k} (from 0): speed {sides[k].tolist()} m/s: must be "
                         f"finite and within +-{MAX_SPEED_M_S:g} m/s (no ground robot drives faster)")
    step = np.diff(ns)
    back = np.flatnonzero(step < 0)
    time_name = "header stamp" if header else "receive time (Twist has no header)"
    if back.size:
        k = int(back[0]) + 1
        raise InputError(f"{where_msg}, message {k} (from 0): {time_name} {stamp_text(ns[k])} s is earlier "
                         f"than the one before ({stamp_text(ns[k - 1])} s): stamps must not go back "
                         "(a repeated stamp is dropped; out-of-order stamps mean mixed publishers or clocks)")
    keep = np.concatenate([[True], step > 0])
    index = np.flatnonzero(keep)
    if index.size < 2:
        raise InputError(f"{where_msg}: {len(stamps)} message(s), fewer than 2 distinct stamps: "
                         f"{NEED_TWO_SAMPLES}")
    kept = ns[keep]
    n = int(index.size)
    channels = []
    if turn is not None:
        yaw = np.array(yaws, dtype=float)
        bad = np.flatnonzero(~np.isfinite(yaw))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{where_msg}, message {k} (from 0): turning rate {YAW_FIELDS[msgtype]} = "
                             f"{float(yaw[k])!r} rad/s: must be a finite number")
        channels.append(LogChannel("yaw_rate_rad_s", f"{YAW_FIELDS[msgtype]} of {topic}", yaw[keep]))
    if msgtype == JOINT_STATE:
        channels += side_channels(sides[keep], speed_names, track_width_m)
    if battery is not None:
        channels += battery(int(kept[0]))
    return LogSamples(
        source=f"{path} topic {topic}", time_name=time_name, speed_names=speed_names,
        time_s=(kept - kept[0]) * 1e-9, start_time_s=float(kept[0]) * 1e-9, sides_m_s=sides[keep],
        terrain=np.array([mapped_terrain] * n, dtype=np.str_), terrain_source=given_terrain_text(terrain, mapped_terrain),
        unlabelled=np.zeros(n, dtype=bool), samples_read=len(stamps), dropped=len(stamps) - n,
        where=lambda j: f"{where_msg}, message {int(index[j])} (from 0)",
        speed_rule=(f"|{speed_names[0]}|" if len(speed_names) == 1 and joints is None
                    else f"|{wheel_radius_m:g} m wheel radius x mean rate of {', '.join(speed_names)}|"),
        channels=tuple(channels))


def _check_battery_topic(path, topics: dict, battery_topic: str) -> None:
    if battery_topic not in topics:
        raise InputError(f"--battery-topic {battery_topic}: {path} has no topic {battery_topic!r}"
                         f"{suggest(battery_topic, topics)}; its topics: {', '.join(sorted(topics)) or 'none'}")
    msgtype = topics[battery_topic].msgtype or "(messages of several types)"
    if msgtype != BATTERY_STATE:
        raise InputError(f"--battery-topic {battery_topic}: the topic is {msgtype}, not {BATTERY_STATE}")


def _read_battery(bag: Bag, path, topic: str, header: bool):
    """The battery topic's current and voltage (module docstring), as a function of the
    speed topic's first kept stamp (ns, the time origin) giving the LogChannels."""
    where_msg = f"{path}: topic {topic}"
    stamps: list[int] = []
    current: list[float] = []
    voltage: list[float] = []
    for receive_ns, msg in bag.messages(topic):
        if header:
            stamp = msg.header.stamp
            stamps.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
        else:
            stamps.append(int(receive_ns))
        current.append(float(msg.current))
        voltage.append(float(msg.voltage))
    if not stamps:
        raise InputError(f"--battery-topic {topic}: {where_msg}: no messages")
    ns = np.array(stamps, dtype=np.int64)
    step = np.diff(ns)
    back = np.flatnonzero(step < 0)
    time_name = "header stamp" if header else "receive time"
    if back.size:
        k = int(back[0]) + 1
        raise InputError(f"{where_msg}, message {k} (from 0): {time_name} {stamp_text(ns[k])} s is earlier "
                         f"than the one before ({stamp_text(ns[k - 1])} s): stamps must not go back")
    keep = np.concatenate([[True], step > 0])
    index = np.flatnonzero(keep)
    if index.size < 2:
        raise InputError(f"--battery-topic {topic}: {len(stamps)} message(s), fewer than 2 distinct stamps: "
                         "a current over time needs two at least")
    fields = {}
    for key, raw in (("current", np.array(current)), ("voltage", np.array(voltage))):
        if np.isnan(raw).all():
            continue  # not measured (ROS: NaN when unavailable)
        bad = np.flatnonzero(~np.isfinite(raw))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"{where_msg}, message {k} (from 0): BatteryState {key} = {float(raw[k])!r}: must be a "
                             "finite number (NaN in every message means not measured)")
        fields[key] = raw[keep]
    if not fields:
        raise InputError(f"--battery-topic {topic}: current and voltage are NaN in every message (not "
                         "measured): nothing to keep")

    def channels(origin_ns: int) -> list[LogChannel]:
        t = (ns[keep] - origin_ns) * 1e-9
        where = (lambda j: f"{where_msg}, message {int(index[j])} (from 0)")
        out = []
        if "current" in fields:
            out.append(LogChannel("current_A", f"-current of {topic} (ROS: negative while discharging)",
                                  0.0 - fields["current"], t, where))
        if "voltage" in fields:
            out.append(LogChannel("voltage_V", f"voltage of {topic}", fields["voltage"], t, where))
        return out
    return channels


def _yaw_reader(msgtype: str):
    """function(payload) -> the turning rate (rad/s), or None for a type without one."""
    if msgtype not in YAW_FIELDS:
        return None
    parts = YAW_FIELDS[msgtype].split(".")

    def turn(payload) -> float:
        if isinstance(payload, tuple):  # (forward speed, turning rate) of the default fields
            return payload[1]
        value = payload
        for part in parts:
            value = getattr(value, part)
        return float(value)
    return turn


def stamp_text(stamp_ns: int) -> str:
    """A ROS time stamp (integer nanoseconds, sec * 10^9 + nanosec) in seconds, exactly: the
    decimal of sec.nanosec at the stamp's own resolution, e.g. ``1700000029.900000000``
    (a float of that many seconds would print as ``1700000029.900000095``)."""
    ns = int(stamp_ns)
    sec, nsec = divmod(abs(ns), 1_000_000_000)
    return f"{'-' if ns < 0 else ''}{sec}.{nsec:09d}"


def _extractor(path, topic: str, msgtype: str, field: str | None, joints, wheel_radius_m):
    """(function(msg, index) -> side speeds, their names, whether the time is the header stamp)."""
    if msgtype == JOINT_STATE:
        if field is not None:
            raise InputError(f"--field {field}: topic {topic} is {JOINT_STATE}, whose speed comes from "
                             "--joints and --wheel-radius-m")
        if not joints:
            raise InputError(f"{path}: topic {topic} is {JOINT_STATE}: give the wheel joints "
                             "(--joints L,R) and --wheel-radius-m R")
        if wheel_radius_m is None:
            raise InputError(f"{path}: topic {topic} is {JOINT_STATE}: give --wheel-radius-m R, the wheel "
                             "radius that turns the joint rates (rad/s) into ground speed")
        radius = _values.number("wheel radius (--wheel-radius-m)", wheel_radius_m,
                                f"a finite number > 0 and <= {MAX_WHEEL_RADIUS_M:g} m",
                                lambda f: 0 < f <= MAX_WHEEL_RADIUS_M)
        joints = tuple(joints)
        cache: dict[tuple, list[int]] = {}

        def wheels(payload, k):
            names, vel = payload
            idx = cache.get(names)
            if idx is None:
                missing = [j for j in joints if j not in names]
                if missing:
                    raise InputError(f"{path}: topic {topic}, message {k} (from 0): no joint {missing[0]!r}"
                                     f"{suggest(missing[0], names)}; its joints: {', '.join(names) or 'none'}")
                idx = cache[names] = [names.index(j) for j in joints]
            if len(vel) != len(names):
                raise InputError(f"{path}: topic {topic}, message {k} (from 0): {len(vel)} velocities for "
                                 f"{len(names)} joints: the wheel rates must be in the message")
            return [radius * float(vel[i]) for i in idx]
        return wheels, joints, True
    if joints is not None or wheel_radius_m is not None:
        raise InputError(f"--joints/--wheel-radius-m: topic {topic} is {msgtype}, not {JOINT_STATE}")
    default, header = SPEED_FIELDS[msgtype]
    path_parts = (field or default).split(".")
    checked = [False]

    def speed(msg, k):
        if isinstance(msg, tuple):  # the default fields (speed, turning), read by the fast path or slow_fields
            return msg[0]
        value = msg
        if not checked[0]:
            for depth, part in enumerate(path_parts):
                if not part or part.startswith("_") or not hasattr(value, "__dataclass_fields__") \
                        or part not in value.__dataclass_fields__:
                    at = ".".join(path_parts[:depth]) or "the message"
                    known = [f for f in getattr(value, "__dataclass_fields__", {}) if not f.startswith("_")]
                    raise InputError(f"--field {field or default}: {msgtype} has no field {part!r} in {at}"
                                     f"{suggest(part, known)}; fields there: {', '.join(known) or 'none'}")
                value = getattr(value, part)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise InputError(f"--field {field or default}: a {type(value).__name__} in {msgtype}, not a "
                                 "number (give a speed field in m/s)")
            checked[0] = True
            return float(value)
        for part in path_parts:
            value = getattr(value, part)
        return float(value)
    return speed, (field or default,), header



def slow_fields(msg: object, msgtype: str, header: bool, whole: bool = False) -> tuple:
    """(header stamp ns or None, payload) of a deserialised message: the payload is the
    default speed field and the turning rate as a pair of floats, (joint names, velocities)
    for JointState, or the message itself when ``--field`` is given (then read by the
    extractor)."""
    stamp_ns = None
    if header:
        stamp = msg.header.stamp
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    if msgtype == JOINT_STATE:
        return stamp_ns, (tuple(msg.name), tuple(float(v) for v in msg.velocity))
    if whole:
        return stamp_ns, msg
    pair = []
    for path in (SPEED_FIELDS[msgtype][0], YAW_FIELDS[msgtype]):
        value = msg
        for part in path.split("."):
            value = getattr(value, part)
        pair.append(float(value))
    return stamp_ns, tuple(pair)


_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_F64 = struct.Struct("<d")
_POSE_WITH_COVARIANCE_BYTES = (7 + 36) * 8
_TWIST_WITH_COVARIANCE_BYTES = (6 + 36) * 8
_TWIST_BYTES = 6 * 8
_ANGULAR_Z_OFFSET = 5 * 8  # linear x, y, z, angular x, y, then z


class _Slow(Exception):
    """The fast path cannot read this message; deserialise it."""


def fast_decoder(msgtype: str, cdr: bool) -> Callable | None:
    """A function reading (stamp ns or None, payload) as :func:`slow_fields` does, straight
    from the serialized bytes (ROS 1, or little-endian CDR for ROS 2), for the default
    fields; it returns None for any message it cannot read for certain, which is then
    deserialised by rosbags.  Deserialising every message costs most of an import; these
    few offsets are all the importer needs.  The first message is checked against rosbags.
    """
    base = 4 if cdr else 0  # CDR: a 4-byte encapsulation header, alignment counted after it

    def align(off: int, n: int) -> int:
        return off + (-(off - base)) % n if cdr else off

    def string_end(raw, off: int) -> int:
        off = align(off, 4)
        return off + 4 + _U32.unpack_from(raw, off)[0]

    def header(raw):
        if cdr and raw[:2] != b"\x00\x01":
            raise _Slow
        off = base if cdr else 4  # ROS 1 headers start with a sequence number
        sec = (_I32 if cdr else _U32).unpack_from(raw, off)[0]
        nsec = _U32.unpack_from(raw, off + 4)[0]
        return sec * 1_000_000_000 + nsec, string_end(raw, off + 8)

    def tail_twist(raw, off: int, size: int) -> tuple[float, float]:
        """(linear.x, angular.z) of the Twist at ``off``, which ends the message ``size`` on."""
        if not 0 <= len(raw) - (off + size) < 8:  # the message must end right there (CDR pads < 8)
            raise _Slow
        return _F64.unpack_from(raw, off)[0], _F64.unpack_from(raw, off + _ANGULAR_Z_OFFSET)[0]

    def odometry(raw):
        stamp, off = header(raw)
        off = align(string_end(raw, off), 8) + _POSE_WITH_COVARIANCE_BYTES
        return stamp, tail_twist(raw, off, _TWIST_WITH_COVARIANCE_BYTES)

    def twist_stamped(raw):
        stamp, off = header(raw)
        return stamp, tail_twist(raw, align(off, 8), _TWIST_BYTES)

    def twist(raw):
        if cdr and raw[:2] != b"\x00\x01":
            raise _Slow
        return None, tail_twist(raw, base, _TWIST_BYTES)

    names_cache: dict[bytes, tuple[str, ...]] = {}

    def joint_state(raw):
        stamp, off = header(raw)
        off = align(off, 4)
        count = _U32.unpack_from(raw, off)[0]
        start = off = off + 4
        for _ in range(count):
            off = string_end(raw, off)
        key = bytes(raw[start:off])
        names = names_cache.get(key)
        if names is None:
            names, pos = [], start
            for _ in range(count):
                pos = align(pos, 4)
                n = _U32.unpack_from(raw, pos)[0]
                text = bytes(raw[pos + 4:pos + 4 + n])
                names.append((text[:-1] if cdr else text).decode("utf-8"))
                pos += 4 + n
            names = names_cache[key] = tuple(names)
        arrays = []
        for _ in range(2):  # position, then velocity
            off = align(off, 4)
            n = _U32.unpack_from(raw, off)[0]
            off += 4
            if n:
                off = align(off, 8)
                arrays.append(struct.unpack_from(f"<{n}d", raw, off))
                off += 8 * n
            else:
                arrays.append(())
        return stamp, (names, tuple(arrays[1]))

    read = {"nav_msgs/msg/Odometry": odometry, "geometry_msgs/msg/TwistStamped": twist_stamped,
            "geometry_msgs/msg/Twist": twist, JOINT_STATE: joint_state}[msgtype]

    def fast(raw):
        try:
            return read(raw)
        except (_Slow, struct.error, UnicodeDecodeError):
            return None
    return fast

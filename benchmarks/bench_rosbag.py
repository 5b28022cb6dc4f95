"""Benchmark the ROS bag importer: a 1-hour run at 50 Hz (180,000 messages) per bag kind.

    python benchmarks/bench_rosbag.py [--repeats 3] [--minutes 60]

Writes, with rosbags' own writers into a temporary folder, a ROS 1 bag, a ROS 2 sqlite3
bag and a ROS 2 mcap bag, each with an Odometry topic (speed a stop-and-go profile, with
reversing) and a JointState topic of two wheels, then times ``import_bag`` (read,
deserialise, check, resample to 0.02 s, report) against the budget of 10 s for the hour.
Also times the bare rosbags read (iterate and deserialise, nothing else) of the same
topic: the ratio import / read shows what the importer adds.  Prints medians (machines
are shared and noisy: compare ratios).  Needs the extra: pip install 'cvtplan[rosbag]'.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from cvtplan.missions.rosbag import import_bag  # noqa: E402

BUDGET_S = 10.0
RATE_HZ = 50
EPOCH_NS = 1_700_000_000_000_000_000
RADIUS_M = 0.1651


def profile(n: int) -> np.ndarray:
    t = np.arange(n) / RATE_HZ
    v = 0.9 + 0.6 * np.sin(2 * np.pi * t / 240) + 0.35 * np.sin(2 * np.pi * t / 53 + 1.0)
    v[(t % 900) < 60] = 0.0  # a one-minute stop every 15 min
    v[(t % 600) > 590] = -0.4  # ten seconds of reversing every 10 min
    return v


def write(path: Path, kind: str, n: int) -> Path:
    ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    T = ts.types
    ser = ts.serialize_ros1 if kind == "ros1" else ts.serialize_cdr
    if kind == "ros1":
        path = path.with_suffix(".bag")
        writer = Writer1(path)
    else:
        writer = Writer2(path, version=9, storage_plugin=StoragePlugin.SQLITE3 if kind == "sqlite3"
                         else StoragePlugin.MCAP)
    v = profile(n)
    zero3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36))
    with writer:
        odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        joints = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(n):
            ns = EPOCH_NS + k * (1_000_000_000 // RATE_HZ)
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            header = (T["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id="odom") if kind == "ros1"
                      else T["std_msgs/msg/Header"](stamp=stamp, frame_id="odom"))
            twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=float(v[k]), y=0.0, z=0.0),
                                                 angular=zero3)
            msg = T["nav_msgs/msg/Odometry"](header=header, child_frame_id="base_link", pose=pose,
                                             twist=T["geometry_msgs/msg/TwistWithCovariance"](
                                                 twist=twist, covariance=np.zeros(36)))
            writer.write(odom, ns + 1_000_000, ser(msg, "nav_msgs/msg/Odometry"))
            rate = v[k] / RADIUS_M
            js = T["sensor_msgs/msg/JointState"](header=header, name=["left_wheel", "right_wheel"],
                                                 position=np.zeros(2), velocity=np.array([rate, rate]),
                                                 effort=np.zeros(2))
            writer.write(joints, ns + 2_000_000, ser(js, "sensor_msgs/msg/JointState"))
    return path


def bare_read(path: Path, topic: str) -> int:
    with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as r:
        conns = [c for c in r.connections if c.topic == topic]
        return sum(1 for c, _, raw in r.messages(connections=conns) if r.deserialize(raw, c.msgtype) is not None)


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=60.0)
    a = ap.parse_args()
    n = int(round(a.minutes * 60 * RATE_HZ))
    budget = BUDGET_S * a.minutes / 60
    print(f"{a.minutes:g} min at {RATE_HZ} Hz: {n} messages per topic; budget {budget:g} s per import")
    print(f"{'bag':8} {'topic':14} {'import s':>9} {'msg/s':>9} {'read s':>7} {'import/read':>11} "
          f"{'budget/import':>13}")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("ros1", "sqlite3", "mcap"):
            bag = write(Path(tmp) / f"run-{kind}", kind, n)
            for topic, extra in (("/odom", {}), ("/joint_states", dict(joints=["left_wheel", "right_wheel"],
                                                                       wheel_radius_m=RADIUS_M))):
                mission, report = import_bag(bag, topic, "asphalt", **extra)
                assert report.samples_read == n and mission.sample_count == n
                t_import = timed(lambda bag=bag, topic=topic, extra=extra: import_bag(bag, topic, "asphalt", **extra),
                                 a.repeats)
                t_read = timed(lambda bag=bag, topic=topic: bare_read(bag, topic), a.repeats)
                worst = max(worst, t_import)
                print(f"{kind:8} {topic:14} {t_import:9.2f} {n / t_import:9.0f} {t_read:7.2f} "
                      f"{t_import / t_read:11.2f} {budget / t_import:13.1f}")
    print(f"slowest import {worst:.2f} s: {'within' if worst < budget else 'OVER'} the {budget:g} s budget")
    return 0 if worst < budget else 1


if __name__ == "__main__":
    sys.exit(main())

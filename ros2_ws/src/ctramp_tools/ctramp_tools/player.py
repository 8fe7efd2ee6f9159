"""ctramp-play: a stand-in for ``ros2 bag play`` (no rosbag2 wheel): replays a rosbag2 (MCAP or
sqlite3, read with rosbags) into the live ROS graph with its original timing.

    ctramp-play runs/rec                               # every topic, real time
    ctramp-play data/bags/env_000003 --topics /robot1/odom /robot1/points --rate 4 --clock

Messages are published raw (the bag's CDR bytes, nothing deserialised). QoS per topic follows
docs/interfaces.md: maps, trajectories and ground truth latched (reliable + transient_local),
odom/points/lidar_pose sensor-data, everything else reliable keep-last 10. With --clock the
player publishes /clock from the bag's time, so nodes with use_sim_time follow the bag. /tf and
/tf_static are sent as recorded, with tf2's QoS; a bag without /tf gets it from the odometry it
plays (ctramp_tools.odom_tf: map -> robotN/odom the identity, robotN/odom -> robotN/base_link the
recorded pose; only then is odometry deserialised). A split without metadata.yaml (a recorder
killed with SIGKILL leaves its last one so) is skipped with a note until ``ctramp-bag-reindex``
has recovered it.
Exits 0 at the end of the bag or on SIGINT/SIGTERM; 2 for a missing or unreadable bag.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions

from ctramp_common.qos import MAP_QOS, ODOM_QOS, TF_QOS, TF_STATIC_QOS
from ctramp_tools.odom_tf import OdomTfPlayer
from ctramp_tools.ros_graph import StopFlag

SENSOR_SUFFIXES = ("/points", "/lidar_pose")
LATCHED_SUFFIXES = ("/elevation_map", "/map", "/obstacles", "/trajectory", "/ground_truth",
                    "/predicted_map", "/predicted_heightmap", "/working_obstacles")


def qos_for(topic: str) -> QoSProfile:
    if topic in ("/tf", "/tf_static"):
        return TF_QOS if topic == "/tf" else TF_STATIC_QOS   # tf2's own, as the sim publishes them
    if topic.endswith("/odom"):
        return ODOM_QOS   # as the sim publishes it: reliable, which reliable subscribers need
    if topic.endswith(SENSOR_SUFFIXES):
        return qos_profile_sensor_data
    if topic.endswith(LATCHED_SUFFIXES):
        return MAP_QOS
    return QoSProfile(depth=10)


def msg_class(msgtype: str):
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="ctramp-play", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, help="rosbag2 directory (or .mcap file)")
    ap.add_argument("--topics", nargs="*", default=None, help="only these topics (default: all)")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed factor (> 0)")
    ap.add_argument("--clock", action="store_true", help="publish /clock from the bag's time")
    ap.add_argument("--start-delay", type=float, default=0.5,
                    help="[s] wait after creating publishers so subscribers can match")
    args = ap.parse_args(argv)
    if not args.rate > 0:
        ap.error(f"--rate must be > 0, got {args.rate}")
    return args


def readable_splits(bag: Path) -> list[Path]:
    """The bag and its splits (``<bag>_1``, ...) in order; a split without metadata.yaml (the one a
    killed recorder was writing, until ctramp-bag-reindex has recovered it) is skipped with a note."""
    from ctramp_tools.bag_sequence import bag_sequence_paths

    paths = bag_sequence_paths(bag) or [bag]
    closed = [p for p in paths if (p / "metadata.yaml").is_file()]
    for p in paths:
        if p not in closed:
            print(f"ctramp-play: skipping {p}: no metadata.yaml (the recorder was stopped before "
                  f"closing it); run `ctramp-bag-reindex {p}` to make it playable", file=sys.stderr)
    return closed or paths


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from rosbags.highlevel import AnyReader
    from rosgraph_msgs.msg import Clock

    if not args.bag.exists():
        print(f"ctramp-play: error: no such bag {args.bag}", file=sys.stderr)
        return 2
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = StopFlag().install()
    node = rclpy.create_node("ctramp_player")
    sent = 0
    try:
        with AnyReader(readable_splits(args.bag)) as reader:
            conns = [c for c in reader.connections if args.topics is None or c.topic in args.topics]
            pubs = {c.topic: node.create_publisher(msg_class(c.msgtype), c.topic, qos_for(c.topic))
                    for c in {c.topic: c for c in conns}.values()}  # splits re-declare every topic
            clock_pub = node.create_publisher(Clock, "/clock", 10) if args.clock else None
            odom_tf = OdomTfPlayer.for_bag(node, reader.connections, conns)   # a bag without /tf
            t_end = time.monotonic() + args.start_delay
            while time.monotonic() < t_end and not stop.stop:
                rclpy.spin_once(node, timeout_sec=0.05)
            wall0, bag0 = time.monotonic(), None
            for conn, t_ns, raw in reader.messages(connections=conns):
                if stop.stop:
                    break
                bag0 = t_ns if bag0 is None else bag0
                due = wall0 + (t_ns - bag0) * 1e-9 / args.rate
                while not stop.stop and time.monotonic() < due:
                    rclpy.spin_once(node, timeout_sec=min(0.05, max(0.0, due - time.monotonic())))
                if clock_pub is not None:
                    c = Clock()
                    c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
                    clock_pub.publish(c)
                pubs[conn.topic].publish(bytes(raw))
                sent += 1
                if odom_tf is not None:
                    odom_tf.played(conn, raw, reader.deserialize)
    except Exception as exc:  # noqa: BLE001 - a corrupt bag is reported by name
        print(f"ctramp-play: error reading {args.bag}: {exc}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    print(f"ctramp-play: published {sent} messages from {args.bag}", flush=True)
    # keep latched samples available briefly for late subscribers
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end and not stop.stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

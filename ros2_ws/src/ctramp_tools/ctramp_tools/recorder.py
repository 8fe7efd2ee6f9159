"""ctramp-record: a stand-in for ``ros2 bag record`` writing rosbag2 MCAP with rosbags.

    ctramp-record -a -o run1                       # every topic (except /rosout, /parameter_events)
    ctramp-record /robot1/odom /robot1/elevation_map -o run1
    ctramp-record -e '/robot[0-9]+/(odom|trajectory)' -o run1 --max-bag-duration 60

Raw (serialized CDR) subscriptions, so nothing is deserialised; the message definitions
come from the rosbags typestore (ROS 2 Jazzy + ctramp_msgs + any installed .msg), so the bag
is self-describing. New topics are discovered every --discovery-period seconds; the
subscription QoS matches the publishers (transient_local when they all offer it, reliable when
they all are). On SIGINT / SIGTERM the messages already received are written and every bag is
closed with its metadata.yaml. Splits go to ``<output>_1``, ``<output>_2``, ... (by default every
60 s): each split is closed (MCAP summary + metadata.yaml) when the next one opens, so a SIGKILL
leaves every split but the last readable, and ``ctramp-bag-reindex <output>`` recovers the last
up to its last complete chunk (docs/recording.md).
"""
from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ctramp_common.bag_types import ctramp_typestore, ensure_type
from ctramp_common.diagnostics import OK, WARN, NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_tools.bag_sequence import BagSequence, SplitConfig
from ctramp_tools.ros_graph import (HIDDEN_DEFAULT_EXCLUDES, StopFlag, matched_subscription_qos,
                                        message_class, publisher_qos, to_rosbags_qos)


class BagRecorder(Node):
    """Subscribes (raw) to the selected topics as they appear and writes them to a BagSequence."""

    def __init__(self, bags: BagSequence, topics: list[str], record_all: bool,
                 regex: str | None, exclude: str | None, discovery_period_s: float,
                 status_period_s: float, **kwargs) -> None:
        super().__init__("ctramp_recorder", **kwargs)
        self.bags = bags
        self.explicit = set(topics)
        self.record_all = record_all
        self.regex = re.compile(regex) if regex else None
        self.exclude = re.compile(exclude) if exclude else None
        self._subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        self.received = 0
        # health on /diagnostics; the message rate comes from the count (no per-message cost)
        self.diag = DiagnosticsPublisher(self, "recorder", "recorder", on_report=self._report_health)
        self._counted_at: tuple[float, int] | None = None   # (wall, received) at the last report
        self.discover()
        self.create_timer(discovery_period_s, self.discover)
        if status_period_s > 0:
            self.create_timer(status_period_s, self._status)

    def selected(self, topic: str) -> bool:
        if topic in self.explicit:
            return True
        if self.exclude and self.exclude.search(topic):
            return False
        if topic in HIDDEN_DEFAULT_EXCLUDES or "/_" in topic:
            return False
        return self.record_all or bool(self.regex and self.regex.search(topic))

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped or not self.selected(topic):
                continue
            offered = publisher_qos(self, topic)
            if not offered:
                continue  # wait for a publisher so the QoS can be matched
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError):
                cls = None
            if cls is None or not ensure_type(self.bags.typestore, msgtype):
                self._skipped.add(topic)
                self.get_logger().warning(f"not recording {topic}: type {msgtype} is not installed")
                continue
            self.bags.add_topic(topic, msgtype, [to_rosbags_qos(q) for q in offered])
            qos = matched_subscription_qos(offered, depth=100)
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True)
            self.get_logger().info(f"subscribed to {topic} [{msgtype}] "
                                   f"{qos.reliability.name.lower()} {qos.durability.name.lower()}")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.received += 1
        self.bags.write(topic, self.get_clock().now().nanoseconds, data)

    def _report_health(self, health: NodeHealth) -> None:
        now, last = time.monotonic(), self._counted_at
        self._counted_at = (now, self.received)
        health.set("messages.received", self.received)
        health.set("messages.written", self.bags.message_count)
        if last is not None and now > last[0]:
            health.set("messages.rate_hz", round((self.received - last[1]) / (now - last[0]), 1))
        health.set("topics", len(self._subs))
        health.set("topics_not_recorded", len(self._skipped), WARN if self._skipped else OK,
                   f"not recording {len(self._skipped)} topic(s): type not installed")
        health.set("bags", ", ".join(str(path) for path in self.bags.paths))

    def _status(self) -> None:
        self.get_logger().info(f"status: {self.received} messages")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-record", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("topics", nargs="*", help="topics to record")
    p.add_argument("-a", "--all", action="store_true", help="record every topic")
    p.add_argument("-e", "--regex", help="record topics matching this regular expression")
    p.add_argument("-x", "--exclude", help="do not record topics matching this regular expression")
    p.add_argument("-o", "--output", help="bag directory (default rosbag2_<date>-<time>)")
    p.add_argument("--max-bag-size", type=int, default=0, help="split after this many bytes (0 = never)")
    p.add_argument("--max-bag-duration", type=float, default=60.0,
                   help="split after this many seconds (default 60; 0 = never). After a SIGKILL every "
                        "closed split is complete; ctramp-bag-reindex recovers the open one up to its "
                        "last complete chunk")
    p.add_argument("--discovery-period", type=float, default=1.0, help="seconds between topic discovery passes")
    p.add_argument("--status-period", type=float, default=0.0, help="log the message count every N s (0 = off)")
    p.add_argument("--compress", action="store_true", help="zstd-compress MCAP chunks")
    return p


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else ["ctramp-record", *args])
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    if not (opts.topics or opts.all or opts.regex):
        build_parser().error("give topics, -a or -e REGEX")
    if opts.discovery_period <= 0:
        build_parser().error("--discovery-period must be > 0")
    for name in ("regex", "exclude"):
        if getattr(opts, name):
            try:
                re.compile(getattr(opts, name))
            except re.error as exc:
                build_parser().error(f"--{name}: {exc}")
    out = Path(opts.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
    try:
        split = SplitConfig(opts.max_bag_size, opts.max_bag_duration)
        bags = BagSequence(out, ctramp_typestore(), split, compress=opts.compress)
    except (ValueError, FileExistsError) as exc:
        print(f"ctramp-record: {exc}", file=sys.stderr)
        return 2

    stop = StopFlag().install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = BagRecorder(bags, opts.topics, opts.all, opts.regex, opts.exclude,
                       opts.discovery_period, opts.status_period)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        # Take what DDS has already delivered to the readers before closing.
        idle, last = 0, -1
        while idle < 5 and rclpy.ok():
            executor.spin_once(timeout_sec=0.02)
            idle = idle + 1 if node.received == last else 0
            last = node.received
    finally:
        bags.close()
        print(f"ctramp-record: wrote {bags.message_count} messages on {len(bags.topics)} topics "
              f"to {', '.join(str(p) for p in bags.paths)}",
              file=sys.stderr, flush=True)
        executor.shutdown()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        stop.restore()
    return 0


if __name__ == "__main__":
    sys.exit(main())

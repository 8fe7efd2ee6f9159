"""ctramp-topic: a stand-in for ``ros2 topic`` (list / echo / hz) on rclpy.

    ctramp-topic list [-t]
    ctramp-topic echo /robot1/elevation_map --once --qos-durability transient_local
    ctramp-topic hz /robot1/odom [--window 100] [--count 50]

echo prints YAML-like text; arrays longer than --max-array elements (default 16) are shown as
their first elements plus the length, since a 256 x 256 map would print 65,536 numbers.
The subscription QoS matches the publishers unless --qos-durability / --qos-reliability say.
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import deque

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from ctramp_tools.ros_graph import StopFlag, matched_subscription_qos, message_class, publisher_qos


def format_message(msg, max_array: int = 16, indent: int = 0) -> str:
    """YAML-like rendering of an rclpy message (nested messages indented, long arrays truncated)."""
    pad = "  " * indent
    lines = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            lines.append(f"{pad}{name}:")
            lines.append(format_message(value, max_array, indent + 1))
        elif isinstance(value, (list, tuple, np.ndarray)) or type(value).__name__ == "array":
            items = list(value[:max_array])
            if items and hasattr(items[0], "get_fields_and_field_types"):
                lines.append(f"{pad}{name}:")
                for item in items:
                    body = format_message(item, max_array, indent + 2).lstrip()
                    lines.append(f"{pad}  - {body}")
            else:
                shown = ", ".join(_scalar(v) for v in items)
                more = f", ... ({len(value)} items)" if len(value) > max_array else ""
                lines.append(f"{pad}{name}: [{shown}{more}]")
        else:
            lines.append(f"{pad}{name}: {_scalar(value)}")
    return "\n".join(lines)


def _scalar(v) -> str:
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


class TopicTool(Node):
    def __init__(self) -> None:
        super().__init__("ctramp_topic", start_parameter_services=False)


def _spin_until(executor, stop: StopFlag, pred, timeout_s: float | None) -> bool:
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while not stop.stop and rclpy.ok():
        if pred():
            return True
        if deadline is not None and time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return pred()


def _topic_type(node: Node, executor, stop: StopFlag, topic: str, timeout_s: float):
    """Wait for a publisher of ``topic``; return (message class, offered QoS list) or None."""
    found: dict = {}

    def ready() -> bool:
        types = dict(node.get_topic_names_and_types()).get(topic)
        offered = publisher_qos(node, topic)
        if types and offered:
            found["type"], found["qos"] = types[0], offered
            return True
        return False

    if not _spin_until(executor, stop, ready, timeout_s):
        return None
    return message_class(found["type"]), found["qos"]


def cmd_list(node, executor, stop, opts) -> int:
    # Discovery is asynchronous: give the graph a moment to fill (returns early once stable).
    last, stable = None, 0
    deadline = time.monotonic() + opts.wait
    while time.monotonic() < deadline and stable < 10 and not stop.stop:
        executor.spin_once(timeout_sec=0.05)
        now = node.get_topic_names_and_types()
        stable = stable + 1 if now == last else 0
        last = now
    for topic, types in sorted(node.get_topic_names_and_types()):
        print(f"{topic} [{', '.join(types)}]" if opts.show_types else topic)
    return 0


def _topic_type_or_report(node, executor, stop, opts):
    """(message class, offered QoS) of opts.topic, or None after saying on stderr that none came."""
    got = _topic_type(node, executor, stop, opts.topic, opts.timeout)
    if got is None:
        print(f"ctramp-topic: no publisher on {opts.topic} within {opts.timeout} s", file=sys.stderr)
    return got


def cmd_echo(node, executor, stop, opts) -> int:
    got = _topic_type_or_report(node, executor, stop, opts)
    if got is None:
        return 1
    cls, offered = got
    qos = matched_subscription_qos(offered, depth=10, durability_override=opts.qos_durability)
    if opts.qos_reliability:
        qos.reliability = (ReliabilityPolicy.RELIABLE if opts.qos_reliability == "reliable"
                           else ReliabilityPolicy.BEST_EFFORT)
    received = []

    def on_msg(msg) -> None:
        received.append(1)
        print(format_message(msg, opts.max_array), flush=True)
        print("---", flush=True)

    node.create_subscription(cls, opts.topic, on_msg, qos)
    if opts.once:
        ok = _spin_until(executor, stop, lambda: bool(received), opts.timeout)
        return 0 if ok else 1
    _spin_until(executor, stop, lambda: False, None)
    return 0


def cmd_hz(node, executor, stop, opts) -> int:
    got = _topic_type_or_report(node, executor, stop, opts)
    if got is None:
        return 1
    cls, offered = got
    stamps: deque[float] = deque(maxlen=opts.window)
    total = [0]

    def on_msg(_msg) -> None:
        stamps.append(time.monotonic())
        total[0] += 1

    node.create_subscription(cls, opts.topic, on_msg, matched_subscription_qos(offered, depth=100),
                             raw=True)
    next_print = time.monotonic() + 1.0
    while not stop.stop and rclpy.ok() and not (opts.count and total[0] >= opts.count):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() >= next_print:
            next_print += 1.0
            _print_rate(stamps)
    _print_rate(stamps)
    return 0


def _print_rate(stamps: deque) -> None:
    if len(stamps) < 2:
        print("no new messages", flush=True)
        return
    dt = np.diff(np.asarray(stamps))
    print(f"average rate: {1.0 / dt.mean():.3f}\n\tmin: {dt.min():.3f}s max: {dt.max():.3f}s "
          f"std dev: {dt.std():.5f}s window: {len(stamps)}", flush=True)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ctramp-topic", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    ls = sub.add_parser("list", help="list topics")
    ls.add_argument("-t", "--show-types", action="store_true")
    ls.add_argument("--wait", type=float, default=2.0, help="max seconds to wait for discovery")
    echo = sub.add_parser("echo", help="print messages of a topic")
    echo.add_argument("topic")
    echo.add_argument("--once", action="store_true", help="exit after the first message")
    echo.add_argument("--qos-durability", choices=["volatile", "transient_local"])
    echo.add_argument("--qos-reliability", choices=["reliable", "best_effort"])
    echo.add_argument("--max-array", type=int, default=16, help="array elements shown")
    echo.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for a publisher / message (--once)")
    hz = sub.add_parser("hz", help="print the receive rate of a topic")
    hz.add_argument("topic")
    hz.add_argument("--window", type=int, default=100)
    hz.add_argument("--count", type=int, default=0, help="exit after this many messages (0 = run until Ctrl-C)")
    hz.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for a publisher")
    return p


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else ["ctramp-topic", *args])
    opts = build_parser().parse_args(remove_ros_args(argv)[1:])
    stop = StopFlag().install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = TopicTool()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        return {"list": cmd_list, "echo": cmd_echo, "hz": cmd_hz}[opts.command](node, executor, stop, opts)
    finally:
        executor.shutdown()
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        stop.restore()


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Real-time factor as an outside process sees it: a /clock subscriber of its own, beside a stack.

    .venv/bin/python benchmarks/clock_rtf.py --seconds 60              # while run_stack.py runs
    .venv/bin/python benchmarks/clock_rtf.py --start --robots 6 --warmup 20 --seconds 60

Subscribes /clock (best effort, as rclpy's TimeSource does) in a process of its own, waits for the
first message, then records (wall, sim) for --seconds and prints the RTF over the window and per
10 s slice. With --start it first launches `run_stack.py --robots N` (DDS kept on this host) and
stops it after. This is the check bench_stack.py's figure (from run_stack's status line) must agree with.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--start", action="store_true", help="launch run_stack.py first")
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--warmup", type=float, default=20.0, help="with --start: seconds after the first /clock")
    opts = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "42")     # run_stack.py's default domain
    stack = None
    if opts.start:
        stack = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--robots", str(opts.robots)],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    rclpy.init()
    node = rclpy.create_node("clock_rtf")
    samples: list[tuple[float, float]] = []
    node.create_subscription(Clock, "/clock", lambda m: samples.append(
        (time.monotonic(), m.clock.sec + m.clock.nanosec * 1e-9)), qos_profile_sensor_data)
    try:
        deadline = time.monotonic() + 120.0
        while not samples and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not samples:
            print("no /clock within 120 s", file=sys.stderr)
            return 1
        wait_until = time.monotonic() + (opts.warmup if opts.start else 0.0)
        while time.monotonic() < wait_until:
            rclpy.spin_once(node, timeout_sec=0.1)
        samples.clear()
        end = time.monotonic() + opts.seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        if stack is not None:
            os.killpg(stack.pid, signal.SIGINT)
            stack.wait(timeout=60)
    (w0, s0), (w1, s1) = samples[0], samples[-1]
    slices = []
    i = 0
    for j, (w, s) in enumerate(samples):
        if w - samples[i][0] >= 10.0:
            slices.append((s - samples[i][1]) / (w - samples[i][0]))
            i = j
    print(f"/clock seen from outside: RTF {(s1 - s0) / (w1 - w0):.3f} over {w1 - w0:.1f} s wall "
          f"({len(samples)} messages); per 10 s: {' '.join(f'{r:.2f}' for r in slices)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

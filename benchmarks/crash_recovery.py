#!/usr/bin/env python3
"""Crash recovery in a running 2-robot stack: kill -9 mapping, inference, navigator and relay in turn.

    .venv/bin/python benchmarks/crash_recovery.py [--warmup-s 60] [--stack-arg=--model-dir=models]

run_stack.py --robots 2 --compose none --comm-range 60 (every node its own process, robots in
contact). After --warmup-s: (1) kill -9 mapping.robot1: known cells of /robot1/elevation_map
before, and the first count >= 95 % of it after the restart, with the time from the kill;
(2) kill -9 inference.robot2: predicted cells of /robot2/predicted_heightmap before and after,
and the relay's robot1->robot2 figures (resyncs, points resent, distinct points held vs the
source's length); (3) kill -9 navigator.robot1: its goal_status (route goal index, goals reached) before
and the first one after the restart, and the time to it and to the first cmd_vel that moves;
(4) kill -9 relay: the same figures after its restart, and whether the sequences robot2 receives
keep increasing across it. Prints every figure;
the figures are this run's on this machine (quote them with the CPU line it prints).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--warmup-s", type=float, default=60.0)
    p.add_argument("--stack-arg", action="append", default=[])
    args = p.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"crash_recovery: CPU {cpu} x {os.cpu_count()}", flush=True)
    work = Path(tempfile.mkdtemp(prefix="ctramp_crash_"))
    stack = subprocess.Popen([sys.executable, str(REPO / "run_stack.py"), "--robots", "2", "--compose", "none",
                              "--comm-range", "60", "--log-dir", str(work / "logs"), "--status-period", "10",
                              *args.stack_arg], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             errors="replace", cwd=REPO, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(l.rstrip("\n")) for l in stack.stdout], daemon=True).start()

    import rclpy
    from ctramp_common.qos import MAP_QOS
    import json

    from ctramp_common.qos import PEER_QOS, STATUS_QOS
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("crash_probe")
    got: dict[str, object] = {}
    node.create_subscription(HeightMap, "/robot1/elevation_map", lambda m: got.__setitem__("map1", (time.monotonic(), m)), MAP_QOS)
    node.create_subscription(HeightMap, "/robot2/predicted_heightmap", lambda m: got.__setitem__("pred2", (time.monotonic(), m)), MAP_QOS)

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.hardware_id == "robot1->robot2":
                got["diag"] = (time.monotonic(), {kv.key: kv.value for kv in s.values})

    node.create_subscription(DiagnosticArray, "/relay/diagnostics", on_diag, 10)
    node.create_subscription(String, "/robot1/goal_status",
                             lambda m: got.__setitem__("nav1", (time.monotonic(), json.loads(m.data))), STATUS_QOS)
    node.create_subscription(Twist, "/robot1/cmd_vel", lambda m: got.__setitem__("moving1", time.monotonic())
                             if abs(m.linear.x) > 0.05 else None, 10)
    sequences: list[tuple[float, int]] = []
    node.create_subscription(PeerTrajectoryUpdate, "/robot2/peer_trajectories",
                             lambda m: sequences.append((time.monotonic(), int(m.sequence))), PEER_QOS)

    def spin(seconds: float, until=lambda: False) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            if until():
                return True
        return until()

    def cells(key: str) -> int:
        return int(np.count_nonzero(np.isfinite(np.asarray(got[key][1].data)))) if key in got else 0

    def pid(name: str) -> int:
        return [int(m[1]) for l in lines if (m := re.search(rf"started {re.escape(name)} \(pid (\d+)\)", l))][-1]

    def diag() -> str:
        d = got.get("diag", (0, {}))[1]
        return (f"resyncs {d.get('resyncs')}, points_resent {d.get('points_resent')}, distinct held "
                f"{d.get('points_delivered_distinct')}/{d.get('source_points')}")

    def kill(name: str) -> float:
        os.kill(pid(name), signal.SIGKILL)
        t = time.monotonic()
        n = sum(f"restarting {name}" in l for l in lines)
        spin(30.0, lambda: sum(f"restarting {name}" in l for l in lines) > n)   # the supervisor noticed
        return t

    try:
        spin(args.warmup_s)
        before = cells("map1")
        t_kill = kill("mapping.robot1")
        got.pop("map1", None)
        ok = spin(60.0, lambda: "map1" in got and cells("map1") >= 0.95 * before)
        print(f"mapping.robot1: {before} known cells before kill -9; "
              + (f"{cells('map1')} ({100 * cells('map1') / max(before, 1):.1f} %) {got['map1'][0] - t_kill:.1f} s after the kill"
                 if ok else f"never >= 95 % within 60 s (last {cells('map1')})"), flush=True)
        spin(15.0)
        pred_before, diag_before = cells("pred2"), diag()
        t_kill = kill("inference.robot2")
        got.pop("pred2", None)
        spin(90.0, lambda: "pred2" in got and cells("pred2") >= 0.9 * pred_before)
        print(f"inference.robot2: {pred_before} predicted cells before ({diag_before}); after the restart "
              f"{cells('pred2')} cells, first at {got['pred2'][0] - t_kill:.1f} s" if "pred2" in got else
              "inference.robot2: no prediction within 90 s of the restart", flush=True)
        spin(5.0)
        print(f"  relay robot1->robot2 after the inference restart: {diag()}", flush=True)
        nav_before = got["nav1"][1] if "nav1" in got else {}
        t_kill = kill("navigator.robot1")
        got.pop("nav1", None)
        got.pop("moving1", None)
        spin(60.0, lambda: "nav1" in got and got["nav1"][1].get("state") not in ("waiting", None)
             and got["nav1"][0] > t_kill)
        spin(20.0, lambda: got.get("moving1", 0) > t_kill)
        nav_after = got["nav1"][1] if "nav1" in got else {}
        print(f"navigator.robot1: before kill -9 goal {nav_before.get('goal_index')} of "
              f"{nav_before.get('num_waypoints')}, {nav_before.get('reached')} reached, state {nav_before.get('state')}; "
              f"after the restart goal {nav_after.get('goal_index')}, {nav_after.get('reached')} reached, state "
              f"{nav_after.get('state')} at {got['nav1'][0] - t_kill:.1f} s" if "nav1" in got else
              "navigator.robot1: no goal_status within 60 s of the restart", flush=True)
        restored = [l.split("]: ", 1)[-1] for l in lines if "navigator.robot1" in l and "navigator.json" in l]
        print(f"  its log: {restored[-1] if restored else 'no checkpoint restored'}", flush=True)
        print(f"  first moving cmd_vel {got['moving1'] - t_kill:.1f} s after the kill" if "moving1" in got
              else "  no moving cmd_vel within 20 s", flush=True)
        seq_before = max((q for _, q in sequences), default=None)
        t_kill = kill("relay")
        got.pop("diag", None)
        spin(60.0, lambda: "diag" in got and got["diag"][1].get("points_delivered_distinct") ==
             got["diag"][1].get("source_points") and got["diag"][1].get("source_points") not in (None, "0"))
        print(f"relay: after kill -9 and restart ({time.monotonic() - t_kill:.1f} s): {diag()}", flush=True)
        spin(15.0, lambda: any(t > t_kill for t, _ in sequences))   # the restarted relay's first delivery
        after = [q for t, q in sequences if t > t_kill]
        print(f"  sequences to robot2: highest before the kill {seq_before}, lowest after {min(after, default=None)}: "
              + ("increasing" if after and seq_before is not None and min(after) > seq_before else "NOT increasing"),
              flush=True)
        print("crash_recovery: exits/restarts:\n  " + "\n  ".join(l for l in lines if "exited with code" in l
                                                                  or "restarting" in l), flush=True)
        print(f"crash_recovery: tracebacks {sum('Traceback' in l for l in lines)}", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if stack.poll() is None:
            os.killpg(stack.pid, signal.SIGINT)
        stack.wait(timeout=30)
        (work / "stack.log").write_text("\n".join(lines))
        print(f"crash_recovery: stack log {work / 'stack.log'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

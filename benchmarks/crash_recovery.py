#!/usr/bin/env python3
"""Crash recovery in a running 2-robot stack: kill -9 mapping, inference and relay in turn.

    .venv/bin/python benchmarks/crash_recovery.py [--warmup-s 60] [--stack-arg=--model-dir=models]

run_stack.py --robots 2 --compose none --comm-range 60 (every node its own process, robots in
contact). After --warmup-s: (1) kill -9 mapping.robot1: known cells of /robot1/elevation_map
before, and the first count >= 95 % of it after the restart, with the time from the kill;
(2) kill -9 inference.robot2: predicted cells of /robot2/predicted_heightmap before and after,
and the relay's robot1->robot2 figures (resyncs, points resent, distinct points held vs the
source's length); (3) kill -9 relay: the same figures after its restart. Prints every figure;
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
    from ctramp_msgs.msg import HeightMap
    from diagnostic_msgs.msg import DiagnosticArray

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
        t_kill = kill("relay")
        got.pop("diag", None)
        spin(60.0, lambda: "diag" in got and got["diag"][1].get("points_delivered_distinct") ==
             got["diag"][1].get("source_points") and got["diag"][1].get("source_points") not in (None, "0"))
        print(f"relay: after kill -9 and restart ({time.monotonic() - t_kill:.1f} s): {diag()}", flush=True)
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

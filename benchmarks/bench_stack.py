#!/usr/bin/env python3
"""Real-time factor and per-node CPU share of the default stack (issue 8).

Runs `python run_stack.py` (2 robots by default, sim locked to real time) for --seconds,
reads every child's CPU time from /proc at the start of the window and at its end, and the
real-time factor from run_stack's status lines. CPU share = CPU seconds / wall seconds
(1.0 = one core; this machine has 2).

    .venv/bin/python benchmarks/bench_stack.py --seconds 60
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / TICK


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--warmup", type=float, default=20.0)
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("extra", nargs="*", help="more run_stack.py arguments (after --)")
    args = ap.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "93"))
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--robots", str(args.robots),
                             "--status-period", "2", *args.extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    time.sleep(args.warmup)
    children = dict((name, int(pid)) for name, pid in re.findall(r"started (\S+) \(pid (\d+)\)", "".join(lines)))
    start = {n: cpu_seconds(p) for n, p in children.items()}
    t0, n0 = time.monotonic(), len(lines)
    time.sleep(args.seconds)
    wall = time.monotonic() - t0
    end = {n: cpu_seconds(p) for n, p in children.items()}
    window = "".join(lines[n0:])
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=30)
    rtfs = [float(x) for x in re.findall(r"RTF (\d+\.\d+)", window)]
    print(f"{args.robots} robots, {wall:.0f} s window after {args.warmup:.0f} s warm-up")
    if rtfs:
        rtfs.sort()
        print(f"real-time factor: median {rtfs[len(rtfs) // 2]:.2f} (min {rtfs[0]:.2f}, max {rtfs[-1]:.2f}, "
              f"{len(rtfs)} samples)")
    total = 0.0
    for name in children:
        share = (end[name] - start[name]) / wall
        total += share
        print(f"  {name:22s} CPU {100 * share:5.1f} %")
    print(f"  {'all nodes':22s} CPU {100 * total:5.1f} % (of 200 % on 2 cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Where the stack's CPU goes: py-spy samples of every run_stack child, summarised per process.

    pip install py-spy==0.4.1            # a dev tool, not a runtime dependency
    .venv/bin/python benchmarks/profile_stack.py --robots 2 --seconds 30 --out /tmp/prof2
    .venv/bin/python benchmarks/profile_stack.py --robots 6 --seconds 30 -- --no-inference

Starts `run_stack.py`, waits --warmup seconds, then records every child with
`py-spy record --format raw` (on-CPU samples only) for --seconds (raw = collapsed stacks, one file per
child in --out), reads each child's CPU time from /proc over the same window, and prints per
process: CPU share, and the functions with the most *active* (non-idle) samples, inclusive,
restricted to project code (ctramp_*), plus the top self-time frames of any code.
"""
from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_stack import cpu_seconds  # noqa: E402

IDLE_FRAMES = ("spin_once", "wait_for_ready_callbacks", "_wait_for_ready_callbacks", "select", "poll", "sleep")


def parse_collapsed(path: Path) -> list[tuple[list[str], int]]:
    """[(frames root->leaf, samples)] from a py-spy raw (collapsed stack) file."""
    out = []
    for line in path.read_text(errors="replace").splitlines():
        stack, _, count = line.rpartition(" ")
        if stack and count.isdigit():
            out.append((stack.split(";"), int(count)))
    return out


def short(frame: str) -> str:
    """'fn (pkg/module.py:12)' -> 'module.fn'."""
    m = re.match(r"(.*?) \((.*?)(?::\d+)?\)$", frame)
    if not m:
        return frame
    fn, path = m.groups()
    return f"{Path(path).stem}.{fn}"


def summarise(stacks: list[tuple[list[str], int]], top: int) -> tuple[int, int, list, list]:
    total = sum(c for _, c in stacks)
    inclusive: collections.Counter = collections.Counter()
    self_time: collections.Counter = collections.Counter()
    active = 0
    for frames, count in stacks:
        leaf = frames[-1] if frames else ""
        if any(k in leaf for k in IDLE_FRAMES) and "ctramp" not in leaf:
            continue  # waiting in the executor or sleeping
        active += count
        self_time[short(leaf)] += count
        for name in {short(f) for f in frames if "ctramp" in f and "node_runtime" not in f}:
            inclusive[name] += count
    return total, active, inclusive.most_common(top), self_time.most_common(top)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--warmup", type=float, default=20.0)
    ap.add_argument("--rate", type=int, default=50, help="py-spy samples per second")
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--out", type=Path, default=Path("/tmp/ctramp_profile"))
    ap.add_argument("--py-spy", default=shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy")))
    ap.add_argument("extra", nargs="*", help="more run_stack.py arguments (after --)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "94"))
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--robots", str(args.robots),
                             "--status-period", "2", *args.extra], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env, start_new_session=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()
    try:
        time.sleep(args.warmup)
        children = dict((n, int(p)) for n, p in re.findall(r"started (\S+) \(pid (\d+)\)", "".join(lines)))
        start = {n: cpu_seconds(p) for n, p in children.items()}
        spies = {n: subprocess.Popen([args.py_spy, "record", "--pid", str(p), "--rate", str(args.rate),
                                      "--duration", str(int(args.seconds)), "--format", "raw",
                                      "--nonblocking", "--output", str(args.out / f"{n}.txt")],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                 for n, p in children.items()}
        t0 = time.monotonic()
        for spy in spies.values():
            spy.wait(timeout=args.seconds + 60)
        wall = time.monotonic() - t0
        end = {n: cpu_seconds(p) for n, p in children.items()}
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=30)
    rtfs = sorted(float(x) for x in re.findall(r"RTF (\d+\.\d+)", "".join(lines[-10:])))
    cpu_model = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    print(f"{args.robots} robots, {wall:.0f} s window, CPU {cpu_model}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}; last RTF {rtfs[len(rtfs) // 2] if rtfs else float('nan'):.2f}")
    for name in children:
        share = 100 * (end[name] - start[name]) / wall
        f = args.out / f"{name}.txt"
        if not f.is_file():
            print(f"\n{name}: CPU {share:.1f} %  (no py-spy output)")
            continue
        total, active, inclusive, self_time = summarise(parse_collapsed(f), args.top)
        print(f"\n{name}: CPU {share:.1f} %, {active}/{total} samples active")
        for fn, c in inclusive:
            print(f"    incl {100 * c / max(active, 1):5.1f} %  {fn}")
        for fn, c in self_time:
            print(f"    self {100 * c / max(active, 1):5.1f} %  {fn}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

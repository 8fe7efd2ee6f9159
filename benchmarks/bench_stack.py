#!/usr/bin/env python3
"""Real-time factor, CPU per process and prediction latency of the full stack (docs/performance.md).

For every --robots count and --compose mode: runs `python run_stack.py` (sim locked to real
time) for --seconds after --warmup, and reports
- the real-time factor (median of run_stack's status lines in the window);
- each child's CPU share from /proc, and run_stack's own (its status monitor is an rclpy node);
- CPU seconds per simulated second (what the stack needs: below the core count, it can keep up);
- prediction latency: wall time from a /robotN/peer_trajectories message reaching this process
  to the next /robotN/predicted_map (median over robots and updates);
- the CPU model, core count and the load average (a shared machine skews every figure).

    .venv/bin/python benchmarks/bench_stack.py --seconds 40                      # 2 robots, every mode
    .venv/bin/python benchmarks/bench_stack.py --robots 2 6 --compose robot none --repeats 2
    .venv/bin/python benchmarks/bench_stack.py --robots 6 --against be68d72     # side by side

--against GIT_REF checks the ref out into a temporary `git worktree`, runs its run_stack.py on
the same machine in the same invocation (its own packages first on PYTHONPATH, so its children
import its code, not this checkout's; the run prints where ctramp_sim came from to prove it),
and prints this checkout / that ref ratios. A ref without --compose runs as it is.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))   # ctramp_stack lives beside run_stack.py
MODES = ("none", "robot", "all")

from ctramp_stack.stack_process import StackProcess, cpu_model, cpu_seconds, stack_env  # noqa: E402


def package_path(root: Path) -> str:
    """PYTHONPATH putting root's ros2_ws/src/* packages (and root) before everything else."""
    dirs = sorted(str(p) for p in (root / "ros2_ws" / "src").iterdir() if (p / p.name).is_dir())
    return os.pathsep.join([str(root), *dirs, os.environ.get("PYTHONPATH", "")])


@contextmanager
def worktree(ref: str) -> Iterator[Path]:
    """A temporary detached `git worktree` of ref, removed afterwards."""
    path = Path(tempfile.mkdtemp(prefix="ctramp-against-")) / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet", str(path), ref], check=True)
    try:
        yield path
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)], check=False)
        shutil.rmtree(path.parent, ignore_errors=True)


class LatencyProbe:
    """Times peer_trajectories -> predicted_map per robot, in this process."""

    def __init__(self, robots: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from ctramp_common.qos import MAP_QOS, PEER_QOS
        from ctramp_msgs.msg import PeerTrajectoryUpdate
        from nav_msgs.msg import OccupancyGrid

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("bench_stack_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pending: dict[str, float] = {}
        self.samples: list[float] = []
        self.recording = False
        for k in range(1, robots + 1):
            r = f"robot{k}"
            self.node.create_subscription(PeerTrajectoryUpdate, f"/{r}/peer_trajectories",
                                          lambda _m, r=r: self.pending.setdefault(r, time.monotonic()), PEER_QOS)
            self.node.create_subscription(OccupancyGrid, f"/{r}/predicted_map", lambda _m, r=r: self._pred(r), MAP_QOS)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _pred(self, robot: str) -> None:
        t = self.pending.pop(robot, None)
        if t is not None and self.recording:
            self.samples.append(time.monotonic() - t)

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.shutdown()


def run_once(root: Path, robots: int, compose: str | None, seconds: float, warmup: float,
             extra: list[str], domain: int) -> dict:
    env = stack_env(domain, pythonpath=package_path(root))
    os.environ["ROS_DOMAIN_ID"] = str(domain)   # the latency probe joins the same domain
    where = subprocess.run([sys.executable, "-c", "import ctramp_sim; print(ctramp_sim.__file__)"], env=env,
                           cwd=root, capture_output=True, text=True).stdout.strip()
    argv = [sys.executable, str(root / "run_stack.py"), "--robots", str(robots), "--status-period", "2",
            "--log-dir", tempfile.mkdtemp(prefix="bench-stack-logs-"), *extra]
    if compose is not None:
        argv += ["--compose", compose]
    probe = LatencyProbe(robots)
    stack = StackProcess(argv, env=env, cwd=root)
    try:
        time.sleep(warmup)
        children = stack.children()
        children["run_stack"] = stack.pid   # the supervisor and its status monitor (an rclpy node) count too
        start = {n: cpu_seconds(p) for n, p in children.items()}
        n0, t0, probe.recording = len(stack.lines), time.monotonic(), True
        time.sleep(seconds)
        wall = time.monotonic() - t0
        end = {n: cpu_seconds(p) for n, p in children.items()}
        window = "\n".join(stack.lines[n0:])
    finally:
        probe.recording = False
        stack.stop(grace_s=30.0)
        probe.close()
    pairs = [(float(w), float(t)) for w, t in re.findall(r"wall +(\d+\.\d+)s \| sim +(\d+\.\d+)s", window)]
    rtfs = sorted(float(x) for x in re.findall(r"RTF (\d+\.\d+)", window))
    cpu = {n: (end[n] - start[n]) / wall for n in children}
    total = sum(cpu.values())
    window_rtf = ((pairs[-1][1] - pairs[0][1]) / (pairs[-1][0] - pairs[0][0])
                  if len(pairs) >= 2 and pairs[-1][0] > pairs[0][0] else float("nan"))
    return {"rtf": statistics.median(rtfs) if rtfs else float("nan"), "cpu": cpu, "cpu_total": total,
            "cpu_per_sim_s": total / window_rtf if window_rtf > 0 else float("nan"),
            "latency_ms": 1000 * statistics.median(probe.samples) if probe.samples else float("nan"),
            "latency_n": len(probe.samples), "ctramp_sim_from": where,
            "load": os.getloadavg()[0], "window_s": wall}


def merge(runs: list[dict]) -> dict:
    """Median of each figure over repeats (CPU per process too)."""
    out = {k: statistics.median(r[k] for r in runs) for k in ("rtf", "cpu_total", "cpu_per_sim_s", "latency_ms", "load")}
    out["latency_n"] = sum(r["latency_n"] for r in runs)
    names = runs[0]["cpu"].keys()
    out["cpu"] = {n: statistics.median(r["cpu"].get(n, float("nan")) for r in runs) for n in names}
    out["ctramp_sim_from"] = runs[0]["ctramp_sim_from"]
    return out


def report(label: str, r: dict) -> None:
    cores = os.cpu_count() or 1
    print(f"{label}: RTF {r['rtf']:.2f} | CPU {100 * r['cpu_total']:.0f} % of {100 * cores} % | "
          f"{r['cpu_per_sim_s']:.2f} CPU-s per sim-s | prediction latency median {r['latency_ms']:.0f} ms "
          f"(n={r['latency_n']}) | load {r['load']:.1f}")
    print(f"    code: {r['ctramp_sim_from']}")
    for name, share in r["cpu"].items():
        print(f"    {name:22s} CPU {100 * share:5.1f} %")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--warmup", type=float, default=20.0)
    ap.add_argument("--robots", type=int, nargs="+", default=[2])
    ap.add_argument("--compose", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--repeats", type=int, default=1, help="runs per configuration (medians reported)")
    ap.add_argument("--against", metavar="GIT_REF", default=None,
                    help="also run this commit from a temporary worktree and print the ratios")
    ap.add_argument("extra", nargs="*", help="more run_stack.py arguments (after --)")
    args = ap.parse_args(argv)
    domain = 60 + os.getpid() % 40
    print(f"CPU: {cpu_model()}, {os.cpu_count()} cores; load average at start "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}; {args.seconds:g} s window after {args.warmup:g} s "
          f"warm-up, median of {args.repeats}")
    results: dict[tuple, dict] = {}
    with (worktree(args.against) if args.against else _nothing()) as old_root:
        for n in args.robots:
            configs = [("this", m) for m in args.compose] + ([("against", None)] if old_root else [])
            for who, mode in configs:
                root = ROOT if who == "this" else old_root
                runs = [run_once(root, n, mode, args.seconds, args.warmup, args.extra, domain)
                        for _ in range(args.repeats)]
                results[(n, who, mode)] = r = merge(runs)
                report(f"{n} robots, {'this checkout' if who == 'this' else args.against}"
                       + (f", --compose {mode}" if mode else ""), r)
    if args.against:
        print(f"\nratios, this checkout / {args.against} (same machine, same invocation):")
        for n in args.robots:
            old = results[(n, "against", None)]
            for mode in args.compose:
                new = results[(n, "this", mode)]
                print(f"  {n} robots, --compose {mode}: RTF x{new['rtf'] / old['rtf']:.2f}, "
                      f"CPU-s per sim-s x{new['cpu_per_sim_s'] / old['cpu_per_sim_s']:.2f}, "
                      f"prediction latency x{new['latency_ms'] / old['latency_ms']:.2f}")
    return 0


@contextmanager
def _nothing() -> Iterator[None]:
    yield None


if __name__ == "__main__":
    sys.exit(main())

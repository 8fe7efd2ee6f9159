#!/usr/bin/env python3
"""Soak run: run_stack.py for --minutes with --robots, sampling every process's RSS and CPU.

    .venv/bin/python benchmarks/soak.py                              # 6 robots, 10 min
    .venv/bin/python benchmarks/soak.py --robots 2 --minutes 4 --record /tmp/soak_bag

Every --sample-s (10 s) it reads /proc (psutil is not a pinned dependency) for run_stack.py and
every process below it: RSS and CPU share since the last sample. At the end it prints, per
process, RSS after the --warmup-min (2 min) warm-up and at the end (growth in %), mean CPU;
restarts and exits; warnings by reason (numbers masked) and tracebacks; predictions per robot
and their rate (from the last status line); the recorder's bag size with --record. It writes
<out>/soak.json and <out>/soak_rss.png (RSS over time). Figures are this run's, on this machine:
quote them with the CPU model line it prints.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))   # ctramp_stack lives beside run_stack.py
from ctramp_stack.stack_process import StackProcess, cpu_model, process_tree  # noqa: E402

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--robots", type=int, default=6)
    p.add_argument("--record", type=Path, default=None, help="also record every topic to this bag")
    p.add_argument("--sample-s", type=float, default=10.0)
    p.add_argument("--warmup-min", type=float, default=2.0)
    p.add_argument("--out", type=Path, default=REPO / "results" / "soak")
    p.add_argument("--stack-arg", action="append", default=[], help="extra run_stack.py argument (repeat)")
    return p.parse_args(argv)


def sample(pid: int) -> tuple[int, float] | None:
    """(RSS bytes, CPU seconds used so far) or None when gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[21]) * PAGE, (int(fields[11]) + int(fields[12])) / CLK_TCK
    except (OSError, IndexError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    cpu = cpu_model()
    print(f"soak: {args.robots} robots, {args.minutes:g} min, CPU {cpu} x {os.cpu_count()}", flush=True)
    argv_stack = [sys.executable, str(REPO / "run_stack.py"), "--robots", str(args.robots), "--duration",
                  str(args.minutes * 60.0), "--log-dir", str(args.out / "logs"), "--status-period", "10",
                  *(["--record", str(args.record)] if args.record else []), *args.stack_arg]
    stack = StackProcess(argv_stack, cwd=REPO, log_path=args.out / "stack.log")
    lines = stack.lines   # grows with the stack's output
    names: dict[int, str] = {stack.pid: "run_stack"}
    series: dict[str, list[tuple[float, float, float]]] = defaultdict(list)   # name -> (t, rss MB, cpu %)
    last_cpu: dict[int, tuple[float, float]] = {}
    t0 = time.monotonic()
    try:
        while stack.poll() is None:
            for l in list(lines):
                if m := re.search(r"started (\S+) \(pid (\d+)\)", l):
                    names[int(m[2])] = m[1]
            now = time.monotonic()
            for pid in process_tree(stack.pid):
                s = sample(pid)
                if s is None:
                    continue
                rss, cpu_s = s
                prev = last_cpu.get(pid)
                share = 100.0 * (cpu_s - prev[1]) / (now - prev[0]) if prev and now > prev[0] else float("nan")
                last_cpu[pid] = (now, cpu_s)
                name = names.get(pid, f"pid{pid}")
                if name.startswith("pid"):
                    continue  # helpers below a node (none expected); counted in their parent's name otherwise
                series[f"{name}:{pid}"].append((now - t0, rss / 2**20, share))
            while time.monotonic() < now + args.sample_s and stack.poll() is None:
                time.sleep(0.2)
    except KeyboardInterrupt:
        stack.stop()
    stack.wait()
    return report(args, lines, series, time.monotonic() - t0, cpu)


def report(args, lines: list[str], series: dict, wall_s: float, cpu: str) -> int:
    warm_s = args.warmup_min * 60.0
    per_proc = {}
    print(f"\nsoak: RSS [MB] after the {args.warmup_min:g} min warm-up and at the end; mean CPU [% of one core]")
    for key, pts in sorted(series.items()):
        after = [p for p in pts if p[0] >= warm_s]
        if not after:
            continue
        first, last = after[0][1], after[-1][1]
        shares = [p[2] for p in pts if p[2] == p[2]]
        growth = 100.0 * (last - first) / first if first else float("nan")
        per_proc[key] = {"rss_warm_mb": round(first, 1), "rss_end_mb": round(last, 1),
                         "growth_pct": round(growth, 2), "rss_max_mb": round(max(p[1] for p in pts), 1),
                         "cpu_mean_pct": round(sum(shares) / len(shares), 1) if shares else None}
        print(f"  {key:36s} {first:8.1f} -> {last:8.1f}  ({growth:+6.2f} %)  CPU {per_proc[key]['cpu_mean_pct']}")
    exits = [l for l in lines if "exited with code" in l or "restarting" in l]
    warnings: Counter[str] = Counter()
    for l in lines:
        if m := re.search(r"\[WARN\] \[[\d.]+\] \[([^\]]+)\]: (.*)", l):
            warnings[f"{m[1]}: {re.sub(r'-?[0-9][0-9.e+-]*', '#', m[2])[:90]}"] += 1
    tracebacks = sum("Traceback" in l for l in lines)
    status = next((l for l in reversed(lines) if "| robot1:" in l), "")
    preds = {r: int(n) for r, n in re.findall(r"(robot\d+): explored [^|]*? pred (\d+)", status)}
    total_pred = sum(preds.values())
    print(f"\nsoak: exits/restarts {len(exits)}" + "".join(f"\n  {l}" for l in exits))
    print(f"soak: tracebacks {tracebacks}; warning lines {sum(warnings.values())} by reason:")
    for reason, n in warnings.most_common(25):
        print(f"  {n:6d}  {reason}")
    print(f"soak: predictions {preds} = {total_pred} in {wall_s:.0f} s = {total_pred / max(wall_s, 1):.2f}/s")
    print(f"soak: last status: {status}")
    bag_mb = None
    if args.record:
        from_paths = [p for p in args.record.parent.glob(args.record.name + "*") if p.is_dir()]
        bag_mb = sum(f.stat().st_size for p in from_paths for f in p.rglob("*") if f.is_file()) / 2**20
        print(f"soak: bag {args.record}: {len(from_paths)} splits, {bag_mb:.1f} MB")
    result = {"cpu": cpu, "cores": os.cpu_count(), "robots": args.robots, "minutes": args.minutes, "wall_s": wall_s,
              "processes": per_proc, "exits": exits, "tracebacks": tracebacks, "warnings": dict(warnings),
              "predictions": preds, "prediction_rate_per_s": total_pred / max(wall_s, 1), "bag_mb": bag_mb,
              "series": {k: v for k, v in series.items()}}
    (args.out / "soak.json").write_text(json.dumps(result, indent=1))
    plot(series, warm_s, args.out / "soak_rss.png", f"{args.robots} robots, {args.minutes:g} min, {cpu}")
    print(f"soak: wrote {args.out / 'soak.json'} and {args.out / 'soak_rss.png'}")
    return 0


def plot(series: dict, warm_s: float, path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    for key, pts in sorted(series.items()):
        ax.plot([p[0] / 60 for p in pts], [p[1] for p in pts], label=key.split(":")[0])
    ax.axvline(warm_s / 60, color="grey", ls="--", lw=1, label="end of warm-up")
    ax.set_xlabel("wall time [min]")
    ax.set_ylabel("RSS [MB]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())

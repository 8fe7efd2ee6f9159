#!/usr/bin/env python3
"""Live A/B check: does the prediction make the running team explore faster?

    .venv/bin/python benchmarks/live_ab.py                          # 10 unseen seeds, 2 robots, coverage at 150 s
    .venv/bin/python benchmarks/live_ab.py --seeds 3 --at-s 60 --out runs/live_ab_quick

For each of --seeds seeds from --first-seed (default 1,000,000: the test range training never
saw) it runs the full stack, `run_stack.py --task explore`, twice: with the default prediction
and with --no-inference (the explorer then scores frontiers as nearest frontier), same seed,
world and robots; which goes first alternates from seed to seed. The stack gets
--coverage-goal 1.0, so it does not stop at its default 80 % before --at-s.

The team coverage is the one run_stack's status line shows (ctramp_stack.status: the union of
the robots' /robotN/map, gap-closed), computed here by the same monitor subscribed from this
process (rclpy, DDS on this host, its own ROS_DOMAIN_ID), sampled after every map and stamped with
that map's sim time. It is read at --at-s seconds of driving: with --align mapping (the default)
from the sim time at which every robot of that run was mapping (its last robot's first map), so
both runs of a pair are compared over the same driving time whatever their start-up took; with
--align clock at --at-s of sim time, start-up included. A run ends as soon as every robot's map
stamped at or after that time has arrived (or 5 s of sim time later): it is bounded in sim time,
not wall time. A run whose stack exits early, whose /clock stops for --stall-s or does not start
within --startup-s of wall time, or one of whose robots has no map by --at-s + 5 s of sim time,
gets an error row, never a number; one whose robots all ran out of reachable frontiers keeps its
last coverage.

Writes <out>/live_ab.json (per seed: coverage with and without, difference, RTF, wall time and
CPU of each run, its coverage series) and <out>/live_ab.md (per-seed table, median paired
difference with its 95 % bootstrap CI, Wilcoxon p, the verdict, and the time to 80 % coverage, the
offline experiment's own measure, from the same runs), run_stack logs in <out>/logs/;
--report-only rebuilds both from live_ab.json.
The analysis is ctramp_nav_eval.live_ab. Quote figures with the CPU line it prints.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))   # ctramp_stack lives beside run_stack.py

from ctramp_common.paths import shown_path  # noqa: E402
from ctramp_nav_eval.live_ab import (ALIGN_FROM, ALIGNS, EXPECT_SIGNS, WITH, WITHOUT, coverage_at, markdown,  # noqa: E402
                                     seed_row, summarize, time_summary)
from ctramp_stack.stack_process import StackProcess, cpu_model, stack_env, tree_cpu_seconds  # noqa: E402

TEST_SEEDS_FROM = 1_000_000      # seeds below are (or may be) training environments
AFTER_GRACE_S = 5.0              # sim seconds past --at-s to wait for every robot's next map
OWN_OPTIONS = ("--task", "--seed", "--robots", "--no-inference", "--coverage-goal", "--duration", "--log-dir",
               "--model-dir")   # set by this benchmark, refused in --stack-arg


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (default 10)")
    p.add_argument("--first-seed", type=int, default=TEST_SEEDS_FROM,
                   help=f"first seed, >= {TEST_SEEDS_FROM:,} (default {TEST_SEEDS_FROM})")
    p.add_argument("--robots", type=int, default=2, help="robots, 1..6 (default 2)")
    p.add_argument("--at-s", type=float, default=150.0,
                   help="read the coverage after this much sim time [s] (default 150; see --align)")
    p.add_argument("--align", choices=ALIGNS, default="mapping",
                   help="count --at-s from when every robot of the run was mapping (mapping, the default: "
                        "equal driving time) or from the sim clock's start (clock, start-up included)")
    p.add_argument("--expect-sign", choices=EXPECT_SIGNS, default="+",
                   help="sign of (with - without) the offline exploration result predicts (default +)")
    p.add_argument("--model-dir", type=Path, default=ROOT / "models", help="trained weights (default models/)")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "live_ab", help="output folder")
    p.add_argument("--stall-s", type=float, default=60.0,
                   help="error when the sim clock does not advance for this long [s of wall time] (default 60)")
    p.add_argument("--startup-s", type=float, default=180.0,
                   help="error when no /clock comes within this long of the start [s of wall time] (default 180)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the stacks and this process, 0..101 (default: one from this pid)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: rebuild <out>/live_ab.md (and the summaries in live_ab.json) from <out>/live_ab.json")
    p.add_argument("--stack-arg", action="append", default=[],
                   help="extra run_stack.py argument, e.g. --stack-arg=--comm-range=20 (repeat)")
    args = p.parse_args(argv)
    if not 1 <= args.seeds <= 1000:
        p.error(f"--seeds must be 1..1000, got {args.seeds}")
    if args.first_seed < TEST_SEEDS_FROM:
        p.error(f"--first-seed must be >= {TEST_SEEDS_FROM} (unseen test environments), got {args.first_seed}")
    if not 1 <= args.robots <= 6:
        p.error(f"--robots must be 1..6, got {args.robots}")
    for name in ("at_s", "stall_s", "startup_s"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            p.error(f"--{name.replace('_', '-')} must be > 0 s, got {value:g}")
    if args.domain_id is None:
        args.domain_id = 1 + os.getpid() % 100
    elif not 0 <= args.domain_id <= 101:
        p.error(f"--domain-id must be 0..101, got {args.domain_id}")
    for extra in args.stack_arg:
        if extra.split("=", 1)[0] in OWN_OPTIONS:
            p.error(f"--stack-arg {extra}: this benchmark sets {extra.split('=', 1)[0]} itself")
    return args


@dataclass
class RunWatch:
    """Decides, from what this process observes, when a run is over and whether it failed."""

    robots: list[str]
    at_s: float
    stall_s: float
    startup_s: float
    align: str = "mapping"                              # ALIGNS: what --at-s counts from
    mapping_from_s: float | None = None                 # sim time from which every robot was mapping
    first_clock: tuple[float, float] | None = None      # (wall, sim) of the first /clock seen
    last_clock: tuple[float, float] | None = None
    advanced_wall_s: float = 0.0                        # wall time the sim clock last moved
    outcome: str = ""                                   # "", "done", "ended" or "error"
    detail: str = ""

    def read_at_s(self) -> float | None:
        """Sim time the coverage is read at; None while, with align 'mapping', a robot has no map yet."""
        if self.align == "clock":
            return self.at_s
        return None if self.mapping_from_s is None else self.mapping_from_s + self.at_s

    def update(self, wall_s: float, sim_s: float | None, map_stamps_s: dict[str, float],
               exit_code: int | None, output: list[str], mapping_from_s: float | None = None) -> str:
        """The outcome now ('' while the run goes on); mapping_from_s: see CoverageProbe.mapping_from_s."""
        if mapping_from_s is not None and self.mapping_from_s is None:
            self.mapping_from_s = mapping_from_s
        if sim_s is not None:
            if self.first_clock is None:
                self.first_clock, self.advanced_wall_s = (wall_s, sim_s), wall_s
            elif sim_s > self.last_clock[1]:
                self.advanced_wall_s = wall_s
            self.last_clock = (wall_s, sim_s)
        when = f"at sim {sim_s:.1f} s" if sim_s is not None else "before the first /clock"
        if exit_code is not None:
            ended = next((ln.split("exploration ended: ", 1)[1] for ln in output if "exploration ended: " in ln), "")
            if exit_code == 0 and ended:
                return self._end("ended", f"exploration ended {when}: {ended}")
            why = next((ln for ln in reversed(output) if "error" in ln.lower()), "")
            until = f"{self.at_s:g} s" + (" of mapping" if self.align == "mapping" else "")
            return self._end("error", f"run_stack exited with code {exit_code} {when}, before {until}"
                             + (f": {why.strip()[:300]}" if why else ""))
        if sim_s is None:
            if wall_s > self.startup_s:
                return self._end("error", f"no /clock within {self.startup_s:g} s of wall time")
            return ""
        if wall_s - self.advanced_wall_s > self.stall_s:
            return self._end("error", f"sim time stalled at {sim_s:.1f} s for {self.stall_s:g} s of wall time")
        read_at = self.read_at_s()
        if read_at is None:     # a robot is not mapping yet; it must be by the clock alignment's deadline
            if sim_s < self.at_s + AFTER_GRACE_S:
                return ""
            read_at = self.at_s
        if sim_s < read_at:
            return ""
        if all(map_stamps_s.get(r, -1.0) >= read_at for r in self.robots) or sim_s >= read_at + AFTER_GRACE_S:
            silent = [r for r in self.robots if r not in map_stamps_s]
            if silent:
                return self._end("error", f"no /{'/map, /'.join(silent)}/map by sim {sim_s:.1f} s")
            return self._end("done", "")
        return ""

    def _end(self, outcome: str, detail: str) -> str:
        self.outcome, self.detail = outcome, detail
        return outcome

    def rtf(self) -> float | None:
        """Sim seconds per wall second from the first /clock to the last."""
        if self.first_clock is None or self.last_clock[0] <= self.first_clock[0]:
            return None
        return (self.last_clock[1] - self.first_clock[1]) / (self.last_clock[0] - self.first_clock[0])


def coverage_probe(robots: int):
    """run_stack's status monitor, in this process, that also keeps (map stamp, team coverage) after every map."""
    from ctramp_stack.status import StatusMonitor   # rclpy: only when a stack runs

    class CoverageProbe(StatusMonitor):
        def __init__(self) -> None:
            super().__init__(robots, use_sim_time=True, node_name="live_ab_coverage")
            self.series: list[tuple[float, float]] = []
            self.map_stamps_s: dict[str, float] = {}
            self.first_map_clock_s: dict[str, float] = {}   # sim clock when each robot's first map came

        def _on_map(self, robot, msg) -> None:
            super()._on_map(robot, msg)
            stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            self.map_stamps_s[robot] = stamp_s
            self.first_map_clock_s.setdefault(robot, stamp_s if self.sim_time_s is None else self.sim_time_s)
            cov = self.team_coverage()
            if cov is not None:
                self.series.append((stamp_s, cov))

        def mapping_from_s(self) -> float | None:
            """Sim time from which every robot was mapping (its last robot's first map came); None before."""
            if len(self.first_map_clock_s) < robots:
                return None
            return max(self.first_map_clock_s.values())

    return CoverageProbe()


def run_variant(args: argparse.Namespace, seed: int, prediction: bool, log_dir: Path) -> dict:
    """One run of the stack; its row (coverage None with an error when it failed)."""
    name = f"{seed}_{'with' if prediction else 'without'}"
    safety_s = 20.0 * args.at_s + 600.0   # a wall-time net should this process be killed; never the limit
    argv = [sys.executable, str(ROOT / "run_stack.py"), "--task", "explore", "--seed", str(seed),
            "--robots", str(args.robots), "--coverage-goal", "1.0", "--duration", f"{safety_s:g}",
            "--model-dir", str(args.model_dir), "--log-dir", str(log_dir / name),
            *([] if prediction else ["--no-inference"]), *args.stack_arg]
    robots = [f"robot{k}" for k in range(1, args.robots + 1)]
    watch = RunWatch(robots, args.at_s, args.stall_s, args.startup_s, align=args.align)
    log_dir.mkdir(parents=True, exist_ok=True)
    probe = coverage_probe(args.robots)
    t0 = time.monotonic()
    try:
        stack = StackProcess(argv, env=stack_env(args.domain_id), cwd=ROOT, log_path=log_dir / f"{name}.log")
    except BaseException:
        probe.close()
        raise
    cpu_s = math.nan
    try:
        while not watch.update(time.monotonic() - t0, probe.sim_time_s, probe.map_stamps_s, stack.poll(), stack.lines,
                               probe.mapping_from_s()):
            probe.spin_some(0.1)
        cov_now = probe.team_coverage()
        if watch.outcome == "done" and cov_now is not None:
            probe.series.append((probe.sim_time_s, cov_now))   # the maps as they stand at the last clock
        if stack.poll() is None:
            cpu_s = tree_cpu_seconds(stack.pid)
    finally:
        code = stack.stop()
        probe.close()
    wall_s = time.monotonic() - t0
    series = sorted(probe.series)
    read_at = watch.read_at_s()
    if watch.outcome == "done" and read_at is not None:
        cov = coverage_at(series, read_at)
    elif watch.outcome == "ended" and series:
        cov = series[-1][1]    # the robots stopped: the coverage holds
    else:
        cov = math.nan
    error = watch.detail if watch.outcome == "error" else ("" if math.isfinite(cov) else "no coverage sample")
    rtf = watch.rtf()
    sim_s = watch.last_clock[1] if watch.last_clock else None
    return {"prediction": prediction, "coverage": cov if math.isfinite(cov) else None, "error": error or None,
            "note": watch.detail if watch.outcome == "ended" else None, "exit_code": code,
            "config_error": code == 2 and watch.outcome == "error",
            "rtf": rtf, "wall_s": wall_s, "sim_end_s": sim_s, "team_mapping_from_s": probe.mapping_from_s(),
            "read_at_s": read_at if watch.outcome == "done" else None,
            "startup_s": watch.first_clock[0] if watch.first_clock else None,
            "cpu_s": cpu_s if math.isfinite(cpu_s) else None,
            "restarts": sum("[run_stack] restarting" in ln for ln in stack.lines),
            "log": str(log_dir / f"{name}.log"),
            "series": [[round(t, 3), round(c, 5)] for t, c in series]}


def _commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (out or "unknown") + (" with local changes" if dirty else "")


def write_report(out: Path, result: dict, expect_sign: str) -> str:
    """The summaries into result, result to <out>/live_ab.json, the markdown to <out>/live_ab.md."""
    result["summary"] = summarize(result["rows"], expect_sign)
    result["time_to_goal"] = time_summary(result["rows"], result.get("align", "clock"))
    (out / "live_ab.json").write_text(json.dumps(result, indent=1))
    text = markdown(result)
    (out / "live_ab.md").write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.report_only:
        path = args.out / "live_ab.json"
        try:
            result = json.loads(path.read_text())
            text = write_report(args.out, result, args.expect_sign)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"live_ab: cannot rebuild the report from {path}: {exc}", file=sys.stderr)
            return 2
        print(text)
        return 0
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(args.domain_id))
    os.environ.pop("ROS_STATIC_PEERS", None)
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    result = {"command": shlex.join(["benchmarks/live_ab.py", *(sys.argv[1:] if argv is None else argv)]),
              "cpu": cpu_model(), "cores": os.cpu_count(), "load_start": os.getloadavg()[0],
              "commit": _commit(), "robots": args.robots, "at_s": args.at_s, "align": args.align, "seeds": seeds,
              "model_dir": shown_path(args.model_dir, ROOT), "stack_args": args.stack_arg, "rows": []}
    print(f"CPU: {result['cpu']}, {result['cores']} cores; load average at start "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}; {len(seeds)} seeds x 2 runs of {args.robots} robots "
          f"to {args.at_s:g} s of sim time {ALIGN_FROM[args.align]}; ROS_DOMAIN_ID={args.domain_id}", flush=True)
    code = 0
    for i, seed in enumerate(seeds):
        runs = {}
        for prediction in ((True, False) if i % 2 == 0 else (False, True)):
            run = runs[prediction] = run_variant(args, seed, prediction, args.out / "logs")
            print(f"seed {seed} {'with' if prediction else 'without'} prediction: "
                  + (f"coverage {100 * run['coverage']:.1f}%" if run["coverage"] is not None else f"ERROR {run['error']}")
                  + f", RTF {run['rtf'] or math.nan:.2f}, wall {run['wall_s']:.0f} s", flush=True)
            if run["config_error"]:
                print(f"live_ab: configuration error, every run would fail alike; see {run['log']}", flush=True)
                code = 2
                break
        if code:
            break
        result["rows"].append(seed_row(seed, runs[True], runs[False]))
        text = write_report(args.out, result, args.expect_sign)
    if not result["rows"]:
        return code or 1
    print("\n" + text)
    print(f"live_ab: wrote {args.out / 'live_ab.json'} and {args.out / 'live_ab.md'}")
    return code


if __name__ == "__main__":
    sys.exit(main())

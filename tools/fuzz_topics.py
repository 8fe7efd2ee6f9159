#!/usr/bin/env python3
"""Spray every topic the stack's nodes subscribe to with malformed messages, then check that
every node is alive and still publishing.

    .venv/bin/python tools/fuzz_topics.py                          # 2 robots, 50 per case, <= 120 s
    .venv/bin/python tools/fuzz_topics.py --per-case 5 --max-s 20 \
        --stack-arg=--model-dir --stack-arg=models --stack-arg=--real-time --stack-arg=0

It starts ``run_stack.py --robots N --comm-range 60`` (so every inference node has peer data and
publishes), reads the subscribed topics of every node from the ROS graph (``/clock`` and
``/parameter_events`` excepted: time sources, not data), and publishes each case of
tools/fuzz_cases.py for that topic's type ``--per-case`` times, round robin, at ``--rate``
messages/s, for at most ``--max-s`` seconds. Afterwards every node's process
is the one started (no exit, no restart) and at least one topic it publishes carries a message
(waiting at most ``--check-s`` for that).
Prints counts per topic and case, warning lines per node (rate-limited warnings keep this low),
tracebacks, and PASS/FAIL; exit code 0 only on PASS.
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
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
SKIP_TOPICS = {"/clock", "/parameter_events", "/rosout"}
WARN_PERIOD_S = 5.0   # the nodes warn at most once per reason per this period (rate-limited warnings)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", type=int, default=2)
    p.add_argument("--per-case", type=int, default=50, help="messages per (topic, case)")
    p.add_argument("--max-s", type=float, default=120.0, help="fuzzing time limit [s]")
    p.add_argument("--rate", type=float, default=400.0, help="malformed messages per second, all topics")
    p.add_argument("--check-s", type=float, default=60.0,
                   help="after fuzzing, wait at most this long for every node to publish again [s]")
    p.add_argument("--startup-s", type=float, default=180.0, help="wait this long for every node [s]")
    p.add_argument("--stack-arg", action="append", default=[], help="extra run_stack.py argument (repeat)")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


class StackProcess:
    """run_stack.py as a child; its output lines are kept and scanned."""

    def __init__(self, argv: list[str], log_path: Path) -> None:
        self.lines: list[tuple[float, str]] = []
        self.log = open(log_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     errors="replace", cwd=REPO, start_new_session=True)
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))
            self.log.write(line)
            self.log.flush()

    def pids(self) -> dict[str, int]:
        """Node process name (mapping.robot1, relay, ...) -> pid of the process that holds it; a
        composed process ('started robot1 (pid N) holding mapping.robot1, ...') holds several."""
        out = {}
        for _, line in list(self.lines):
            m = re.search(r"started (\S+) \(pid (\d+)\)(?: holding (.*))?", line)
            if m:
                for name in (m[3].split(", ") if m[3] else [m[1]]):
                    out[name.strip()] = int(m[2])
        return out

    def stop(self) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        try:
            return self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            return self.proc.wait()


def graph(node, own: str) -> dict[str, dict[str, list[tuple[str, str]]]]:
    """node name -> {"subs": [(topic, type)], "pubs": [(topic, type)]} for every other node."""
    out = {}
    for name, ns in node.get_node_names_and_namespaces():
        if name in (own, "run_stack_status") or name.startswith("_"):
            continue
        key = f"{ns.rstrip('/')}/{name}"
        subs = node.get_subscriber_names_and_types_by_node(name, ns)
        pubs = node.get_publisher_names_and_types_by_node(name, ns)
        out[key] = {"subs": [(t, ty[0]) for t, ty in subs if t not in SKIP_TOPICS],
                    "pubs": [(t, ty[0]) for t, ty in pubs if t not in SKIP_TOPICS]}
    return out


def expected_nodes(robots: int) -> set[str]:
    per_robot = {f"/robot{k}/{n}" for k in range(1, robots + 1) for n in ("elevation_mapping", "navigator", "inference")}
    return per_robot | {"/ctramp_sim", "/relay"}


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))  # as conftest: apart from other runs
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from ctramp_tools.ros_graph import message_class as get_message

    from fuzz_cases import cases_for

    work = Path(tempfile.mkdtemp(prefix="ctramp_fuzz_"))
    stack = StackProcess([sys.executable, str(REPO / "run_stack.py"), "--robots", str(args.robots),
                          "--comm-range", "60", "--log-dir", str(work / "logs"), "--status-period", "5",
                          *args.stack_arg], work / "stack.log")
    print(f"fuzz: stack log {work / 'stack.log'} (ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']})", flush=True)
    rclpy.init()
    node = rclpy.create_node("ctramp_fuzzer")
    from rosgraph_msgs.msg import Clock
    sim_clock: dict[str, float] = {}
    node.create_subscription(Clock, "/clock", lambda m: sim_clock.__setitem__(
        "s", m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    want = expected_nodes(args.robots)
    try:
        deadline = time.monotonic() + args.startup_s
        g: dict = {}
        stable = 0
        subscribed: set[tuple[str, str]] = set()   # union over the start-up: the navigator drops
        while time.monotonic() < deadline and stack.proc.poll() is None:   # /world/ground_truth once used
            rclpy.spin_once(node, timeout_sec=0.5)
            g = graph(node, "ctramp_fuzzer")
            before = len(subscribed)
            subscribed |= {ts for n in want & set(g) for ts in g[n]["subs"]}
            stable = stable + 1 if len(subscribed) == before else 0
            if want <= set(g) and all(g[n]["subs"] and g[n]["pubs"] for n in want) and stable >= 6:
                break  # every node up and no new subscription discovered for 3 s
        missing = want - set(g)
        if missing:
            print(f"fuzz: FAIL: nodes never appeared: {sorted(missing)}", flush=True)
            return 1
        topics = sorted(subscribed)
        pids_before = stack.pids()
        # Liveness: count messages on every topic each node publishes (raw, nothing deserialised).
        seen: Counter[str] = Counter()
        pub_topics = sorted({t for n in want for t, _ in g[n]["pubs"]})
        listen = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
        for t, ty in sorted({ts for n in want for ts in g[n]["pubs"]}):
            node.create_subscription(get_message(ty), t, lambda _m, t=t: seen.__setitem__(t, seen[t] + 1), listen,
                                     raw=True)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        rng = np.random.default_rng(args.seed)
        plan, pubs, untested = [], {}, []
        # "Valid" stamps are the stack's time: sim time from /clock, else wall time.
        now_s = sim_clock.get("s", node.get_clock().now().nanoseconds * 1e-9)
        for topic, ty in topics:
            cases = cases_for(ty, topic, now_s, rng)
            if not cases:
                untested.append(f"{topic} [{ty}]")
                continue
            pubs[topic] = node.create_publisher(get_message(ty), topic, qos)
            plan += [(topic, name, msg) for name, msg in cases]
        for _ in range(20):  # let the new publishers match before the first message
            rclpy.spin_once(node, timeout_sec=0.05)
        counts: Counter[tuple[str, str]] = Counter()
        t_fuzz = time.monotonic()
        period = 1.0 / args.rate
        for _round in range(args.per_case):
            for topic, name, msg in plan:
                if time.monotonic() - t_fuzz > args.max_s:
                    break
                pubs[topic].publish(msg)
                counts[(topic, name)] += 1
                next_t = t_fuzz + sum(counts.values()) * period
                while time.monotonic() < next_t:
                    rclpy.spin_once(node, timeout_sec=max(0.0, next_t - time.monotonic()))
        fuzz_s = time.monotonic() - t_fuzz
        for p in pubs.values():
            node.destroy_publisher(p)
        t_settle = time.monotonic() + 3.0
        while time.monotonic() < t_settle:
            rclpy.spin_once(node, timeout_sec=0.1)
        seen.clear()
        t_check = time.monotonic() + args.check_s   # until every node has published again (or timeout)
        while time.monotonic() < t_check and not all(any(seen[t] for t, _ in g[n]["pubs"]) for n in want):
            rclpy.spin_once(node, timeout_sec=0.1)
        return report(args, stack, g, want, counts, fuzz_s, t_fuzz, seen, pids_before, untested, pub_topics)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        code = stack.stop()
        print(f"fuzz: run_stack exited with code {code}", flush=True)


def report(args, stack: StackProcess, g: dict, want: set[str], counts: Counter, fuzz_s: float, t_fuzz: float,
           seen: Counter, pids_before: dict[str, int], untested: list[str], pub_topics: list[str]) -> int:
    by_topic: dict[str, list[tuple[str, int]]] = defaultdict(list)
    for (topic, case), n in sorted(counts.items()):
        by_topic[topic].append((case, n))
    print(f"\nfuzz: {sum(counts.values())} malformed messages on {len(by_topic)} topics in {fuzz_s:.1f} s "
          f"({len(counts)} topic/case pairs)")
    for topic, cases in by_topic.items():
        print(f"  {topic}: {sum(n for _, n in cases)} | " + ", ".join(f"{c} {n}" for c, n in cases))
    for t in untested:
        print(f"  no cases for {t}")
    ok = True
    lines = [(t, l) for t, l in list(stack.lines) if t >= t_fuzz]
    tracebacks = sum("Traceback" in l for _, l in stack.lines)
    exits = [l for _, l in lines if "exited with code" in l or "restarting" in l]
    print(f"\nfuzz: tracebacks {tracebacks}, exits/restarts {len(exits)}" + "".join(f"\n  {l}" for l in exits))
    ok &= tracebacks == 0 and not exits
    warn_by_node: Counter[str] = Counter()   # by logger name: robot1.elevation_mapping, relay, ...
    reasons: dict[str, set[str]] = defaultdict(set)   # the text with every number masked
    for _, l in lines:
        m = re.search(r"\[(WARN|ERROR)\] \[[\d.]+\] \[([^\]]+)\]: (.*)", l)
        if m:
            warn_by_node[m.group(2)] += 1
            reasons[m.group(2)].add(re.sub(r"[-+]?\d[\d.e+-]*", "#", m.group(3))[:40])
    print("\nfuzz: per node: alive, messages on its published topics after the fuzz (waited until each "
          f"had one, <= {args.check_s:g} s), warning lines while fuzzing (per s, kinds)")
    pids_now = stack.pids()
    span = max(fuzz_s, 1.0)
    for name in sorted(want):
        proc_name = name_to_process(name)
        pid = pids_before.get(proc_name)
        alive = pid is not None and pids_now.get(proc_name) == pid and _alive(pid)
        published = sum(seen[t] for t, _ in g[name]["pubs"])
        logger = name.strip("/").replace("/", ".")
        warns = warn_by_node[logger]
        # Rate-limited: at most one line per reason per WARN_PERIOD_S (plus the first of each).
        limited = warns <= max(1, len(reasons[logger])) * (2 + fuzz_s / WARN_PERIOD_S)
        ok &= alive and published > 0 and limited
        print(f"  {name:28s} pid {pid} alive={alive} published={published} warnings={warns} "
              f"({warns / span:.2f}/s, {len(reasons[logger])} kinds{'' if limited else ', NOT rate-limited'})")
    total = sum(counts.values())
    print(f"\nfuzz: {'PASS' if ok else 'FAIL'}: {total} malformed messages, "
          f"{len(by_topic)} topics, tracebacks {tracebacks}, exits {len(exits)}")
    return 0 if ok else 1


def name_to_process(graph_name: str) -> str:
    """/robot1/elevation_mapping -> mapping.robot1 (run_stack's child names)."""
    parts = graph_name.strip("/").split("/")
    if len(parts) == 2:
        kind = {"elevation_mapping": "mapping"}.get(parts[1], parts[1])
        return f"{kind}.{parts[0]}"
    return {"ctramp_sim": "sim"}.get(parts[0], parts[0])


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


if __name__ == "__main__":
    venv = REPO / ".venv" / "bin" / "python"
    if venv.exists() and Path(sys.prefix).resolve() != (REPO / ".venv").resolve():
        os.execv(str(venv), [str(venv), *sys.argv])
    sys.exit(main())

#!/usr/bin/env python3
"""The viewer's three targets (latency, CPU, retrieval time), medians printed with the CPU model.

1. latency: ctramp_viewer.demo_publisher publishes 2 robots' maps at 2 Hz, each stamped with the
   wall clock at publication; a headless Chromium page on ctramp-viewer records when each map
   image has loaded (Date.now()); latency = that - the stamp (same host, same clock).
   Target: median <= 300 ms.
2. cpu: the 2-robot stack (run_stack.py, sim at real time, inference on) runs with
   ctramp-viewer as its own process and a Chromium page connected (2 updates/s); the viewer
   process's CPU seconds / wall seconds over --cpu-seconds. Target: <= 5 % (of the 200 % of
   this 2-core machine). The stack's own total and the browser's share are printed beside it.
3. retrieval: a pool of 1,000 maps (ctramp-viewer-pool, or --data), ctramp-viewer --retrieval,
   Chromium draws --strokes strokes; time from the mouse release to the 10 result images
   decoded on the page, and the model's share alone. Target: median <= 200 ms.

    .venv/bin/python benchmarks/bench_viewer.py                 # all three (~3 min)
    .venv/bin/python benchmarks/bench_viewer.py --only latency retrieval
"""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TICK = os.sysconf("SC_CLK_TCK")
PY = sys.executable
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def pids_with(marker: str) -> list[int]:
    """Processes whose command line contains marker (the browser's own profile dir)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


class Child:
    """A child process in its own session whose output is kept (for its URL and for errors)."""

    def __init__(self, argv: list[str], env: dict) -> None:
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env=env, cwd=ROOT, start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=lambda: self.lines.extend(self.proc.stdout), daemon=True).start()

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = re.search(pattern, "".join(self.lines))
            if m:
                return m
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise RuntimeError(f"no {pattern!r} from {self.proc.args[:3]}:\n{''.join(self.lines)[-3000:]}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)


def browser(p, profile: str):
    return p.chromium.launch_persistent_context(profile, executable_path="/usr/bin/chromium", headless=True,
                                                args=CHROMIUM_ARGS, viewport={"width": 1300, "height": 1000})


def viewer(env: dict, *extra: str) -> tuple[Child, str]:
    child = Child([PY, "-m", "ctramp_viewer.cli", "--port", "0", *extra], env)
    return child, child.wait_for(r"page on (http://\S+)", 300).group(1)


def bench_latency(p, env: dict, seconds: float) -> dict:
    demo = Child([PY, "-m", "ctramp_viewer.demo_publisher", "--robots", "2", "--rate", "2"], env)
    view, url = viewer(env)
    try:
        with tempfile.TemporaryDirectory() as profile:
            ctx = browser(p, profile)
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_function("window.ctrampViewer.mapEvents.length > 2", timeout=60_000)
            page.evaluate("window.ctrampViewer.mapEvents.length = 0")
            time.sleep(seconds)
            events = page.evaluate("window.ctrampViewer.mapEvents")
            ctx.close()
    finally:
        view.stop()
        demo.stop()
    lat = sorted(1e3 * (e["received_s"] - e["stamp_s"]) for e in events if e["stamp_s"])
    return {"n": len(lat), "median_ms": statistics.median(lat), "p90_ms": lat[int(0.9 * (len(lat) - 1))],
            "max_ms": lat[-1]}


def bench_cpu(p, env: dict, seconds: float, warmup: float) -> dict:
    stack = Child([PY, str(ROOT / "run_stack.py"), "--robots", "2", "--status-period", "5"], env)
    view, url = viewer(env, "--robots", "2", "--update-rate", "2")
    try:
        with tempfile.TemporaryDirectory(prefix="bench-viewer-chromium-") as profile:
            ctx = browser(p, profile)
            page = ctx.new_page()
            page.goto(url)
            page.wait_for_function("window.ctrampViewer.mapEvents.length > 0", timeout=int(warmup * 4e3))
            time.sleep(warmup)
            kids = {n: int(pid) for n, pid in re.findall(r"started (\S+) \(pid (\d+)\)", "".join(stack.lines))}
            chrome = pids_with(profile)
            t0 = time.monotonic()
            v0, s0 = cpu_seconds(view.proc.pid), {n: cpu_seconds(q) for n, q in kids.items()}
            c0 = {q: cpu_seconds(q) for q in chrome}
            n0 = page.evaluate("window.ctrampViewer.mapEvents.length")
            time.sleep(seconds)
            wall = time.monotonic() - t0
            v1, s1 = cpu_seconds(view.proc.pid), {n: cpu_seconds(q) for n, q in kids.items()}
            c1 = {q: cpu_seconds(q) for q in chrome}
            maps = page.evaluate("window.ctrampViewer.mapEvents.length") - n0
            ctx.close()
    finally:
        view.stop()
        stack.stop()
    rtf = [float(x) for x in re.findall(r"RTF\s+([\d.]+)", "".join(stack.lines))[-5:]]
    return {"viewer_pct": 100 * (v1 - v0) / wall, "stack_pct": 100 * sum(s1[n] - s0[n] for n in kids) / wall,
            "browser_pct": 100 * sum(c1[q] - c0[q] for q in c1) / wall, "maps_per_s": maps / wall,
            "rtf": statistics.median(rtf) if rtf else float("nan"), "wall_s": wall}


def bench_retrieval(p, env: dict, data: Path | None, strokes: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        if data is None:
            data = Path(tmp) / "pool"
            t0 = time.monotonic()
            subprocess.run([PY, "-m", "ctramp_viewer.pool_builder", "--out", str(data), "--maps", "1000"],
                           check=True, cwd=ROOT, env=env, stdout=subprocess.DEVNULL)
            build_s = time.monotonic() - t0
        else:
            build_s = float("nan")
        view, url = viewer(env, "--retrieval", "--model-dir", str(ROOT / "models"), "--data", str(data),
                           "--pool-size", "1000", "--k", "10")
        try:
            with tempfile.TemporaryDirectory() as profile:
                ctx = browser(p, profile)
                page = ctx.new_page()
                page.goto(url)
                page.wait_for_function("window.ctrampRetrieval.ready", timeout=60_000)
                box = page.locator("#draw").bounding_box()
                for s in range(strokes + 1):  # the first one warms up
                    page.locator("#clear").click()
                    x0, y0 = box["x"] + 40 + 4 * s, box["y"] + 420 - 3 * s  # every stroke inside
                    page.mouse.move(x0, y0)
                    page.mouse.down()
                    for k in range(25):
                        t = k / 24
                        page.mouse.move(x0 + 360 * t, y0 - 280 * t + 40 * math.sin(4 * t + s))
                    page.mouse.up()
                    page.wait_for_function(f"window.ctrampRetrieval.history.length === {s + 1}", timeout=30_000)
                    page.wait_for_timeout(400)  # let the what-if finish before the next stroke
                hist = page.evaluate("window.ctrampRetrieval.history")[1:]
                ctx.close()
        finally:
            view.stop()
    return {"n": len(hist), "median_ms": statistics.median(h["ms"] for h in hist),
            "model_median_ms": statistics.median(h["server_ms"] for h in hist), "pool": hist[0]["pool"],
            "pool_build_s": build_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=("latency", "cpu", "retrieval"),
                    default=["latency", "cpu", "retrieval"])
    ap.add_argument("--latency-seconds", type=float, default=20.0)
    ap.add_argument("--cpu-seconds", type=float, default=60.0)
    ap.add_argument("--warmup", type=float, default=25.0, help="stack start-up before the CPU window [s]")
    ap.add_argument("--strokes", type=int, default=15)
    ap.add_argument("--data", type=Path, default=None, help="a pool to use instead of building one")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "94"), PYTHONUNBUFFERED="1")
    cpu_model = next((l.split(":", 1)[1].strip() for l in Path("/proc/cpuinfo").read_text().splitlines()
                      if l.startswith("model name")), "unknown")
    print(f"CPU: {cpu_model}, {os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    with sync_playwright() as p:
        if "latency" in args.only:
            r = bench_latency(p, env, args.latency_seconds)
            print(f"latency publish -> page image loaded: median {r['median_ms']:.0f} ms, p90 {r['p90_ms']:.0f} ms, "
                  f"max {r['max_ms']:.0f} ms over {r['n']} map updates (target median <= 300 ms)")
        if "cpu" in args.only:
            r = bench_cpu(p, env, args.cpu_seconds, args.warmup)
            print(f"viewer CPU with the 2-robot stack: {r['viewer_pct']:.1f} % of one core (machine: 200 %), "
                  f"{r['maps_per_s']:.1f} map images/s to the page over {r['wall_s']:.0f} s "
                  f"(target <= 5 %); stack itself {r['stack_pct']:.0f} %, browser {r['browser_pct']:.1f} %, "
                  f"RTF {r['rtf']:.2f}")
        if "retrieval" in args.only:
            r = bench_retrieval(p, env, args.data, args.strokes)
            print(f"retrieval top-10 of {r['pool']} maps, mouse release -> results shown: median "
                  f"{r['median_ms']:.0f} ms (model {r['model_median_ms']:.1f} ms) over {r['n']} strokes "
                  f"(target <= 200 ms); pool built in {r['pool_build_s']:.1f} s")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

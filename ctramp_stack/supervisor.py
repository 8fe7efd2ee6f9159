"""Start, watch and stop the stack's processes.

Supervision policy (also in README.md):
- every child runs in its own process group; its stdout/stderr lines are printed prefixed with
  ``[name]`` (and copied to ``--log-dir/name.log`` when given);
- a child that exits is reported by name with its exit code;
- per-robot nodes (mapping, navigator, inference) and the relay are restarted, at most ``--max-restarts``
  times each, with a 1 s back-off; exit code 2 means a configuration error (missing or corrupt
  model, bad parameter) and is never retried;
- the death of a global node (sim, recorder), exhausted restarts or a configuration error
  shut the whole stack down in reverse start order, and run_stack exits non-zero;
- Ctrl-C / SIGTERM: SIGINT to every child (recorder last, so it records to the end), SIGTERM
  after 2.5 s, SIGKILL after 4 s: everything is gone within 5 s.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Optional

from ctramp_common.child_entry import guarded
from ctramp_stack.compose import DEFAULT_COMPOSE, DEFAULT_NICE, DEFAULT_SCHED, compose
from ctramp_stack.runs import checkpoint_dir, prepare_run_dir

CONFIG_ERROR_EXIT = 2


@dataclass
class ChildSpec:
    name: str
    argv: list[str]
    restartable: bool
    order: int = 0  # stop order: higher stops later
    nodes: tuple[str, ...] = ()  # the nodes a composed process holds (ctramp_stack.compose)
    nice: int = 0  # niceness the process starts with (run_stack.py --nice)
    batch: bool = False  # Linux SCHED_BATCH (run_stack.py --sched batch)

    @property
    def label(self) -> str:
        """The name, with the nodes it holds when composed: 'robot1 (nodes: mapping.robot1, ...)'."""
        return f"{self.name} (nodes: {', '.join(self.nodes)})" if self.nodes else self.name


@dataclass
class Child:
    spec: ChildSpec
    proc: Optional[subprocess.Popen] = None
    restarts: int = 0
    started_at: float = 0.0
    pump: Optional[threading.Thread] = None
    log_file: Optional[IO[str]] = None
    exit_codes: list[int] = field(default_factory=list)


class Printer:
    """Serialises prefixed child output and the status line on one terminal."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.tty = sys.stdout.isatty()
        self.status_shown = False

    def line(self, text: str) -> None:
        with self.lock:
            if self.tty and self.status_shown:
                sys.stdout.write("\r\033[K")
                self.status_shown = False
            sys.stdout.write(text + "\n")
            sys.stdout.flush()

    def status(self, text: str) -> None:
        with self.lock:
            if self.tty:
                sys.stdout.write("\r\033[K" + text)
                self.status_shown = True
            else:
                sys.stdout.write(text + "\n")
            sys.stdout.flush()


def ros_args(namespace: str | None, params: dict[str, object], params_file: Path | None) -> list[str]:
    out = ["--ros-args"]
    if namespace:
        out += ["-r", f"__ns:={namespace}"]
    for key, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            value = "[" + ",".join(str(v) for v in value) + "]"
        out += ["-p", f"{key}:={value}"]
    if params_file is not None:
        out += ["--params-file", str(params_file)]
    return out


def odom_noise(args) -> dict[str, float]:
    """The sim's odom_* parameters of --odom-noise; none passes nothing (a --params file rules)."""
    preset = getattr(args, "odom_noise", "none")
    if preset == "none":
        return {}
    from ctramp_sim.odom_noise_presets import odom_noise_parameters
    return odom_noise_parameters(preset)


def with_niceness(argv: list[str], nice: int, batch: bool = False) -> list[str]:
    """argv run through coreutils ``nice`` when nice > 0 and util-linux ``chrt --batch`` when batch
    (both exec it: same pid, signals reach it)."""
    out = ["nice", "-n", str(nice), *argv] if nice > 0 and shutil.which("nice") else argv
    return ["chrt", "--batch", "0", *out] if batch and shutil.which("chrt") else out


def build_specs(args) -> list[ChildSpec]:
    py = sys.executable
    robots = [f"robot{k}" for k in range(1, args.robots + 1)]
    pf = args.params
    sim_time = not args.no_sim
    specs: list[ChildSpec] = []
    if not args.no_sim:
        specs.append(ChildSpec("sim", [py, "-m", "ctramp_sim.sim_node", *ros_args(None, {
            "num_robots": args.robots, "seed": args.seed, "gui": bool(args.gui),
            "real_time_factor": float(args.real_time), **odom_noise(args)}, pf)], restartable=False))
    for k, rid in enumerate(robots, start=1):
        common = {"use_sim_time": sim_time, "robot_id": rid}
        run_dir = getattr(args, "run_dir", None)
        ckpt = {"checkpoint_dir": str(checkpoint_dir(run_dir))} if run_dir else {}   # mapping, navigator
        mapping = {**common, **ckpt}
        specs.append(ChildSpec(f"mapping.{rid}", [py, "-m", "ctramp_mapping.mapping_node",
                                                  *ros_args(f"/{rid}", mapping, pf)], restartable=True))
        if not args.no_sim or getattr(args, "navigate", False):
            specs.append(ChildSpec(f"navigator.{rid}", [py, "-m", "ctramp_navigation.navigator_node", *ros_args(
                f"/{rid}", {**common, **ckpt, "seed": args.seed * 10 + k, "task": getattr(args, "task", "patrol")}, pf)],
                restartable=True))
        if not args.no_inference:
            specs.append(ChildSpec(f"inference.{rid}", [py, "-m", "ctramp_inference.inference_node", *ros_args(
                f"/{rid}", {**common, "model_dir": str(args.model_dir)}, pf)], restartable=True))
    if len(robots) >= 2:   # one robot has nobody to exchange trajectories with
        specs.append(ChildSpec("relay", [py, "-m", "ctramp_relay.relay_node", *ros_args(None, {
            "use_sim_time": sim_time, "robot_ids": robots, "comm_range_m": float(args.comm_range)}, pf)],
            restartable=True))  # rebuilds from the latched trajectory topics
    if getattr(args, "viewer", None) is not None:  # its own process in every --compose mode
        specs.append(ChildSpec("viewer", [py, "-m", "ctramp_viewer.cli", "--port", str(args.viewer),
                                          "--host", getattr(args, "viewer_host", "127.0.0.1"),
                                          "--robots", str(args.robots)], restartable=True))
    if args.record is not None:
        specs.append(ChildSpec("recorder", [py, "-m", "ctramp_tools.recorder", "--all",
                                            "--output", str(args.record)], restartable=False, order=1))
    # Priorities (ctramp_stack.compose): every process but the /clock source and the recorder
    nice = int(getattr(args, "nice", DEFAULT_NICE))
    batch = getattr(args, "sched", DEFAULT_SCHED) == "batch"
    return [s if s.name in ("sim", "recorder") else dataclasses.replace(s, nice=nice, batch=batch) for s in specs]


class Supervisor:
    def __init__(self, specs: list[ChildSpec], printer: Printer, log_dir: Path | None,
                 max_restarts: int) -> None:
        self.children = [Child(s) for s in specs]
        self.printer = printer
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.stop_requested = threading.Event()
        self.failure: str | None = None

    # ---- process management -------------------------------------------------
    def start(self, child: Child) -> None:
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            child.log_file = open(self.log_dir / f"{child.spec.name}.log", "a", encoding="utf-8")
        argv = with_niceness(guarded(child.spec.argv), child.spec.nice, child.spec.batch)
        child.proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, text=True, errors="replace", bufsize=1, env=os.environ.copy())
        child.started_at = time.monotonic()
        child.pump = threading.Thread(target=self._pump, args=(child,), daemon=True)
        child.pump.start()

    def _pump(self, child: Child) -> None:
        assert child.proc is not None and child.proc.stdout is not None
        prefix = f"[{child.spec.name}] "
        for line in child.proc.stdout:
            line = line.rstrip("\n")
            self.printer.line(prefix + line)
            if child.log_file is not None:
                child.log_file.write(line + "\n")
                child.log_file.flush()

    def start_all(self) -> None:
        for child in self.children:
            self.start(child)
            self.printer.line(f"[run_stack] started {child.spec.name} (pid {child.proc.pid})"
                              + (f" holding {', '.join(child.spec.nodes)}" if child.spec.nodes else ""))

    def poll(self) -> None:
        """Check every child once; restart or escalate per the policy."""
        for child in self.children:
            if child.proc is None or child.proc.poll() is None:
                continue
            code = child.proc.returncode
            child.exit_codes.append(code)
            if child.pump is not None:
                child.pump.join(timeout=1.0)
            self.printer.line(f"[run_stack] {child.spec.label} exited with code {code}")
            child.proc = None
            if code == CONFIG_ERROR_EXIT:
                self.failure = f"{child.spec.name}: configuration error (exit code 2), see its log above"
            elif not child.spec.restartable:
                self.failure = f"{child.spec.name} exited with code {code}"
            elif child.restarts >= self.max_restarts:
                self.failure = f"{child.spec.name} exited {child.restarts + 1} times (last code {code})"
            else:
                child.restarts += 1
                time.sleep(1.0)
                self.printer.line(f"[run_stack] restarting {child.spec.label} "
                                  f"({child.restarts}/{self.max_restarts})")
                self.start(child)
            if self.failure:
                self.stop_requested.set()
                return

    def stop_all(self, grace_s: float = 4.5) -> None:
        """SIGINT in reverse start order (recorder last), then SIGTERM, then SIGKILL."""
        order = sorted(self.children, key=lambda c: (c.spec.order, -self.children.index(c)))
        live = [c for c in order if c.proc is not None and c.proc.poll() is None]
        first = [c for c in live if c.spec.order == 0]
        last = [c for c in live if c.spec.order > 0]
        t0 = time.monotonic()
        for group, budget in ((first, 0.55 * grace_s), (last, grace_s)):
            for c in group:
                _signal(c, signal.SIGINT)
            self._wait(group, t0 + budget * 0.6)
            for c in group:
                if c.proc.poll() is None:
                    _signal(c, signal.SIGTERM)
            self._wait(group, t0 + budget)
            for c in group:
                if c.proc.poll() is None:
                    self.printer.line(f"[run_stack] {c.spec.name} did not stop, killing it")
                    _signal(c, signal.SIGKILL)
            self._wait(group, time.monotonic() + 0.5)
        for c in self.children:
            if c.pump is not None:
                c.pump.join(timeout=0.5)
            if c.log_file is not None:
                c.log_file.close()
        self._remove_dds_leftovers()

    def _remove_dds_leftovers(self) -> None:
        """A child killed by a signal (a crash, SIGKILL) leaves its Fast DDS shared-memory segment
        in /dev/shm; remove the dead participants' ones (ctramp_common.dds_shm)."""
        codes = [code for c in self.children for code in c.exit_codes]
        codes += [c.proc.returncode for c in self.children if c.proc is not None and c.proc.returncode is not None]
        if not any(code < 0 for code in codes):
            return
        from ctramp_common.dds_shm import remove_zombie_segments
        if removed := remove_zombie_segments():
            self.printer.line(f"[run_stack] removed {removed} shared-memory segment(s) of stopped DDS participants")

    @staticmethod
    def _wait(group: list[Child], deadline: float) -> None:
        while time.monotonic() < deadline and any(c.proc.poll() is None for c in group):
            time.sleep(0.02)


def _signal(child: Child, sig: int) -> None:
    try:
        os.killpg(child.proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def missing_models(model_dir: Path, params_file: Path | None = None, num_robots: int = 1) -> list[str]:
    """Files the inference nodes will load (only the methods --params selects) missing in model_dir."""
    from ctramp_stack.model_files import inference_methods, missing_models as missing_for

    robots = [f"robot{k}" for k in range(1, num_robots + 1)]
    return missing_for(model_dir, inference_methods(params_file, robots))


def run(args) -> int:
    printer = Printer()
    printer.line(f"[run_stack] ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
                 f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    if args.robots == 1 and not args.no_inference:
        printer.line("[run_stack] one robot: no peer trajectories to hear, so no relay and no inference node "
                     "(as with --no-inference)")
        args.no_inference = True
    if not args.no_inference:
        missing = missing_models(args.model_dir, args.params, args.robots)
        if missing:
            printer.line(f"[run_stack] error: model files missing in {args.model_dir}: {', '.join(missing)}; "
                         "train them (README 'Training') or pass --no-inference")
            return CONFIG_ERROR_EXIT
    try:
        args.run_dir = prepare_run_dir(args.log_dir, getattr(args, "resume", False))
    except (FileNotFoundError, OSError) as exc:
        printer.line(f"[run_stack] error: {exc}")
        return CONFIG_ERROR_EXIT
    printer.line(f"[run_stack] {'resuming' if getattr(args, 'resume', False) else 'fresh'} run {args.run_dir} "
                 f"(checkpoints in {checkpoint_dir(args.run_dir)})")
    specs = compose(build_specs(args), getattr(args, "compose", DEFAULT_COMPOSE))
    sup = Supervisor(specs, printer, args.log_dir, args.max_restarts)

    def on_signal(signum, _frame):
        sup.stop_requested.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    from ctramp_stack.status import StatusMonitor
    monitor = StatusMonitor(args.robots, use_sim_time=not args.no_sim)
    sup.start_all()
    t0 = time.monotonic()
    next_status = t0 + args.status_period
    try:
        while not sup.stop_requested.is_set():
            sup.poll()
            monitor.spin_some(0.1)
            now = time.monotonic()
            if now >= next_status:
                printer.status(monitor.status_line(now - t0))
                next_status = now + args.status_period
            if args.duration and now - t0 >= args.duration:
                printer.line(f"[run_stack] --duration {args.duration:g} s reached")
                break
            if getattr(args, "task", "") == "explore":
                done = monitor.exploration_done(args.coverage_goal)
                if done:
                    printer.line(f"[run_stack] exploration ended: {done}")
                    break
    finally:
        printer.line("[run_stack] " + monitor.status_line(time.monotonic() - t0))
        printer.line("[run_stack] stopping")
        t_stop = time.monotonic()
        sup.stop_all()
        monitor.close()
        printer.line(f"[run_stack] all processes stopped in {time.monotonic() - t_stop:.1f} s")
    if sup.failure:
        printer.line(f"[run_stack] error: {sup.failure}")
        return 1
    return 0

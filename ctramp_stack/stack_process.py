"""run_stack.py as a child process, for the benchmarks that drive a whole stack, and the /proc
figures of its processes (plain Python, no rclpy).

StackProcess starts the stack in a process group of its own, keeps its output lines (copied to a
log file when asked) and stops it as Ctrl-C does: SIGINT to the group, then SIGTERM, then SIGKILL.
stack_env() keeps its DDS traffic on this host, in the caller's ROS_DOMAIN_ID, so a subscriber in
the calling process hears exactly that stack. The /proc readers need no psutil (not a pinned
dependency).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
from pathlib import Path
from typing import IO, Optional

from ctramp_common.sysinfo import cpu_model  # noqa: F401  (re-exported for the benchmarks)

TICK = os.sysconf("SC_CLK_TCK")
STARTED = re.compile(r"started (\S+) \(pid (\d+)\)")   # run_stack's line for each child it starts


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of pid and its reaped children; NaN when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return sum(int(f) for f in fields[11:15]) / TICK


def process_tree(root: int) -> list[int]:
    """root and every process below it."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += [c for c, p in parent.items() if p == pid]
    return out


def tree_cpu_seconds(root: int) -> float:
    """CPU seconds of root's whole tree so far: each live process once, with the children it reaped
    (a restarted node's earlier runs count through the supervisor that reaped them)."""
    return sum(s for s in (cpu_seconds(p) for p in process_tree(root)) if s == s)


def stack_env(domain_id: int, pythonpath: str | None = None) -> dict[str, str]:
    """This process's environment for a stack on this host only, in ROS domain domain_id."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id),
               PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    return env


class StackProcess:
    """run_stack.py (or any argv) in its own process group; ``lines`` grows with its output."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None, cwd: Path | None = None,
                 log_path: Path | None = None) -> None:
        self.lines: list[str] = []
        self._log: Optional[IO[str]] = open(log_path, "w", encoding="utf-8") if log_path else None
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     text=True, errors="replace", env=env, cwd=cwd, start_new_session=True)
        self._pump = threading.Thread(target=self._read, daemon=True)
        self._pump.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            if self._log is not None:
                self._log.write(line + "\n")
                self._log.flush()

    def poll(self) -> int | None:
        return self.proc.poll()

    def children(self) -> dict[str, int]:
        """Child name -> pid, from run_stack's 'started NAME (pid N)' lines so far."""
        return {name: int(pid) for name, pid in STARTED.findall("\n".join(self.lines))}

    def wait(self, timeout_s: float | None = None) -> int:
        """Wait for the process to end by itself; then its output is all in ``lines``."""
        code = self.proc.wait(timeout=timeout_s)
        self._finish()
        return code

    def stop(self, grace_s: float = 10.0) -> int:
        """SIGINT the group (run_stack stops its children within 5 s), SIGTERM after grace_s, SIGKILL
        3 s later; returns the exit code."""
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            # run_stack's children have process groups of their own: a SIGKILL reaches each of them
            for pid in (process_tree(self.proc.pid) if sig == signal.SIGKILL else [self.proc.pid]):
                _signal_group(pid, sig)
            try:
                self.proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        return self.wait()

    def _finish(self) -> None:
        self._pump.join(timeout=2.0)
        if self._log is not None and not self._log.closed:
            self._log.close()


def _signal_group(pid: int, sig: int) -> None:
    """sig to pid's process group when pid leads one, else to pid alone; gone processes are skipped."""
    try:
        os.killpg(pid, sig) if os.getpgid(pid) == pid else os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass

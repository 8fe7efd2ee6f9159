"""run_stack.py --viewer [PORT] / --viewer-host: the viewer joins the stack as its own process."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO_ROOT))  # run_stack.py and ctramp_stack live at the repository root

import run_stack  # noqa: E402
from ctramp_stack.compose import compose  # noqa: E402
from ctramp_stack.supervisor import build_specs  # noqa: E402


def specs_for(argv: list[str]):
    args = run_stack.parse_args(argv)
    args.run_dir = None
    return {s.name: s for s in compose(build_specs(args), "all")}


def test_viewer_flags() -> None:
    assert "viewer" not in specs_for([])
    v = specs_for(["--viewer"])["viewer"]
    assert v.argv[2:] == ["ctramp_viewer.cli", "--port", "8080", "--host", "127.0.0.1", "--robots", "2"]
    v = specs_for(["--viewer", "9001", "--viewer-host", "0.0.0.0", "--robots", "3"])["viewer"]
    assert v.argv[4:] == ["9001", "--host", "0.0.0.0", "--robots", "3"] and v.restartable
    with pytest.raises(SystemExit):
        run_stack.parse_args(["--viewer", "0"])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.ros
def test_run_stack_serves_the_viewer(tmp_path: Path) -> None:
    port = free_port()
    log = open(tmp_path / "run_stack.log", "wb")
    proc = subprocess.Popen([sys.executable, str(REPO_ROOT / "run_stack.py"), "--no-sim", "--no-inference",
                             "--robots", "2", "--viewer", str(port), "--log-dir", str(tmp_path / "logs"),
                             "--duration", "60"], stdout=log, stderr=subprocess.STDOUT, cwd=REPO_ROOT,
                            env=dict(os.environ), start_new_session=True)
    try:
        deadline, health = time.monotonic() + 45, None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                health = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2).read())
                break
            except OSError:
                time.sleep(0.2)
        assert health == {"ok": True, "live": True, "retrieval": False}, (tmp_path / "run_stack.log").read_text()
        deadline, robots = time.monotonic() + 20, {}
        while time.monotonic() < deadline and "robot2" not in robots:  # the node starts after the server
            robots = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5).read())["robots"]
            time.sleep(0.1)
        assert sorted(robots) == ["robot1", "robot2"]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=20)
    text = (tmp_path / "run_stack.log").read_text()
    assert code == 0, text[-3000:]
    assert "[viewer]" in text and "Traceback" not in text

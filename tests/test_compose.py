"""run_stack.py --compose none | robot | all: the same nodes come up and publish in every mode,
in 8, 4 or 1 processes for two robots; SIGINT stops them cleanly; an unknown mode
exits 2 naming the choices; a composed process that dies is restarted as a whole and the
supervisor names the nodes it held."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NODE_TEST_DIR = ROOT / "ros2_ws" / "src" / "ctramp_common" / "test"


def test_unknown_compose_mode_exits_2_naming_the_choices() -> None:
    proc = subprocess.run([sys.executable, str(ROOT / "run_stack.py"), "--compose", "threads"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "invalid choice: 'threads'" in proc.stderr and "'none', 'robot', 'all'" in proc.stderr, proc.stderr


def test_a_robot_process_builds_its_inference_node_in_the_background() -> None:
    import run_stack
    from ctramp_stack.compose import compose
    from ctramp_stack.supervisor import build_specs

    for mode, process in (("robot", "robot1"), ("all", "stack")):
        spec = next(s for s in compose(build_specs(run_stack.parse_args(["--robots", "2"])), mode) if s.name == process)
        items = json.loads(spec.argv[spec.argv.index("--spec") + 1])
        background = [item["name"] for item in items if item["background"]]
        assert background == [i["name"] for i in items if i["name"].startswith("inference.")], items
        assert background and items[0]["name"] not in background   # the others start at once


PROCESSES = {"none": ["sim", *(f"{n}.robot{k}" for k in (1, 2) for n in ("mapping", "navigator", "inference")),
                      "relay"],
             "robot": ["sim", "robot1", "robot2", "relay"],
             "all": ["stack"]}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("mode", sorted(PROCESSES))
def test_every_node_publishes_in_each_compose_mode(mode, tmp_path, ros_node, tiny_models) -> None:
    from ctramp_common.qos import MAP_QOS
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid

    log = open(tmp_path / "stack.log", "w+")
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--robots", "2", "--compose", mode,
                             "--duration", "120", "--model-dir", str(tiny_models), "--real-time", "0",
                             "--log-dir", str(tmp_path / "logs"), "--status-period", "5"],
                            stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
    got: dict[str, object] = {}
    node = ros_node.node
    node.create_subscription(OccupancyGrid, "/robot1/map", lambda m: got.__setitem__("map", m), MAP_QOS)
    node.create_subscription(Twist, "/robot1/cmd_vel", lambda m: got.__setitem__("cmd", m), 10)
    try:
        ok = ros_node.spin_until(lambda: {"map", "cmd"} <= got.keys()
                                 and node.count_publishers("/robot1/predicted_map") > 0
                                 and node.count_publishers("/robot1/peer_trajectories") > 0, timeout_s=90.0)
        log.flush()
        assert ok, f"{sorted(got)}\n" + (tmp_path / "stack.log").read_text()[-4000:]
        pids = dict(re.findall(r"started (\S+) \(pid (\d+)\)", (tmp_path / "stack.log").read_text()))
        nice = {name: os.getpriority(os.PRIO_PROCESS, int(pid)) for name, pid in pids.items()}
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=20)
        log.close()
    text = (tmp_path / "stack.log").read_text()
    started = re.findall(r"started (\S+) \(pid \d+\)", text)
    assert started == PROCESSES[mode], text[-3000:]
    base = os.getpriority(os.PRIO_PROCESS, 0)   # run_stack --nice 5 (default): all but the sim's process
    assert nice == {n: base if n in ("sim", "stack") else min(base + 5, 19) for n in started}, nice
    assert code == 0, text[-3000:]   # the 5 s stop budget is test_run_stack's to check
    assert "Traceback" not in text, text[-3000:]


@pytest.mark.ros
def test_composed_process_that_dies_is_restarted_naming_its_nodes(monkeypatch) -> None:
    from ctramp_stack.supervisor import ChildSpec, Printer, Supervisor

    spec = [{"name": "talker.robot1", "factory": "container_test_nodes:TalkerNode"},
            {"name": "faulty.robot1", "factory": "container_test_nodes:FaultyNode"}]
    child = ChildSpec("robot1", [sys.executable, "-m", "ctramp_common.container", "--name", "robot1",
                                 "--spec", json.dumps(spec)], restartable=True,
                      nodes=("talker.robot1", "faulty.robot1"))
    lines: list[str] = []
    printer = Printer()
    printer.line = lines.append  # type: ignore[method-assign]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(NODE_TEST_DIR), os.environ.get("PYTHONPATH", "")]))
    sup = Supervisor([child], printer, None, max_restarts=1)
    try:
        sup.start_all()
        deadline = time.monotonic() + 90
        while sup.failure is None and time.monotonic() < deadline:
            sup.poll()
            time.sleep(0.05)
    finally:
        sup.stop_all()
    text = "\n".join(lines)
    assert "started robot1 (pid" in text and "holding talker.robot1, faulty.robot1" in text, text
    assert "node faulty.robot1 in robot1" in text and "raised RuntimeError" in text, text
    assert "robot1 (nodes: talker.robot1, faulty.robot1) exited with code 1" in text, text
    assert "restarting robot1 (nodes: talker.robot1, faulty.robot1) (1/1)" in text, text
    assert sup.failure == "robot1 exited 2 times (last code 1)", sup.failure

"""ctramp_common.container: several nodes in one process, each with its own namespace and
parameters; a raising callback is reported by node name and stops the process (exit 1); a
configuration error exits 2 naming the node; SIGINT stops cleanly after every on_shutdown."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ctramp_common.container import entries_from_spec

HERE = Path(__file__).resolve().parent
TALKER = "container_test_nodes:TalkerNode"


def _container(spec: list[dict], name: str = "pair", executor: str | None = None) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    if executor is not None:
        env["CTRAMP_EXECUTOR"] = executor
    return subprocess.Popen([sys.executable, "-m", "ctramp_common.container", "--name", name,
                             "--spec", json.dumps(spec)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env, start_new_session=True)


def _read_until(proc: subprocess.Popen, needles: list[str], timeout_s: float = 60.0) -> str:
    """Output lines until every needle was seen (or the process ended)."""
    seen, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if all(any(n in s for s in seen) for n in needles):
            break
    return "".join(seen)


def test_spec_errors_name_the_item() -> None:
    with pytest.raises(ValueError, match="item 0 needs 'name' and 'factory'"):
        entries_from_spec([{"name": "x"}])
    with pytest.raises(ValueError, match="'mapping.robot1'.*no_such_module"):
        entries_from_spec([{"name": "mapping.robot1", "factory": "no_such_module:Node"}])
    with pytest.raises(ValueError, match="unknown keys"):
        entries_from_spec([{"name": "a", "factory": TALKER, "parameters": {}}])


@pytest.mark.ros
@pytest.mark.parametrize("executor", ["events", "single"])
def test_two_nodes_with_own_namespace_and_parameters_stop_cleanly(executor) -> None:
    proc = _container([
        {"name": "talker.robot1", "factory": TALKER, "args": ["--ros-args", "-r", "__ns:=/robot1", "-p", "greeting:=hi"]},
        {"name": "talker.robot2", "factory": TALKER, "args": ["--ros-args", "-r", "__ns:=/robot2"]}],
        executor=executor)
    try:
        out = _read_until(proc, ["up /robot1/talker greeting=hi", "up /robot2/talker greeting=hello"])
        assert "up /robot1/talker greeting=hi" in out and "up /robot2/talker greeting=hello" in out, out
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, rest
    assert "shutdown /robot1/talker" in rest and "shutdown /robot2/talker" in rest, rest


@pytest.mark.ros
def test_nodes_of_a_process_share_one_clock_subscription(ros_node) -> None:
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sim = ["-p", "use_sim_time:=true"]
    proc = _container([{"name": f"clock.robot{k}", "factory": "container_test_nodes:SimClockNode",
                        "args": ["--ros-args", "-r", f"__ns:=/robot{k}", *sim]} for k in (1, 2, 3)])
    pub = ros_node.node.create_publisher(Clock, "/clock", 10)
    try:
        assert ros_node.wait_for_subscriber("/clock", timeout_s=60.0)
        lines: list[str] = []

        def every_clock_moved() -> bool:
            pub.publish(Clock(clock=Time(sec=42)))
            return all(f"clock /robot{k}/sim_clock 42000000000" in "".join(lines) for k in (1, 2, 3))

        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        assert ros_node.spin_until(every_clock_moved, timeout_s=30.0), "".join(lines)
        # three nodes, one subscription (the other two are destroyed right after construction)
        assert ros_node.spin_until(lambda: ros_node.node.count_subscribers("/clock") == 1, timeout_s=10.0)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=20)
    assert proc.returncode == 0


@pytest.mark.ros
@pytest.mark.parametrize("executor", ["events", "single"])
def test_raising_callback_is_reported_by_node_name_and_stops_the_process(executor) -> None:
    proc = _container([{"name": "talker.robot1", "factory": TALKER},
                       {"name": "faulty.robot1", "factory": "container_test_nodes:FaultyNode"}], name="robot1",
                      executor=executor)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert ("error: node faulty.robot1 in robot1 (stopping its nodes: talker.robot1, faulty.robot1) "
            "raised RuntimeError: faulty node gives up") in out, out
    assert "shutdown /talker" in out, out   # the other node's on_shutdown still ran


@pytest.mark.ros
def test_configuration_error_exits_2_naming_the_node() -> None:
    proc = _container([{"name": "talker.robot1", "factory": TALKER},
                       {"name": "broken.robot1", "factory": "container_test_nodes:MisconfiguredNode"}])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "[broken.robot1] error: invalid parameter 'rate_hz'" in out, out


def test_unknown_executor_exits_2_naming_the_choices() -> None:
    proc = _container([{"name": "talker.robot1", "factory": TALKER}], executor="multi")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "CTRAMP_EXECUTOR='multi' is not an executor; choose one of events, single" in out, out


def test_bad_spec_exits_2() -> None:
    proc = _container([{"name": "x", "factory": "nowhere:Nothing"}])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "nowhere" in out, out

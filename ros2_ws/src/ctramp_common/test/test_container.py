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
@pytest.mark.parametrize("background", [(), (3,), (1, 3)], ids=["none", "last", "first_and_last"])
def test_nodes_of_a_process_share_one_clock_subscription(ros_node, background) -> None:
    """Also with nodes built in the background: they join the shared subscription when they come."""
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    sim = ["-p", "use_sim_time:=true"]
    proc = _container([{"name": f"clock.robot{k}", "factory": "container_test_nodes:SimClockNode",
                        "background": k in background,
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


TICKER = {"name": "ticker.robot1", "factory": "container_test_nodes:TickerNode"}


def _slow(*params: str) -> dict:
    return {"name": "slow.robot1", "factory": "container_slow_nodes:SlowNode", "background": True,
            "config_errors": ["container_slow_nodes:LoadError"],
            "args": ["--ros-args", *(a for p in params for a in ("-p", p))]}


def test_a_background_item_is_imported_only_when_it_loads(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.delitem(sys.modules, "container_slow_nodes", raising=False)
    (entry,) = entries_from_spec([_slow()])
    assert entry.background and "container_slow_nodes" not in sys.modules
    errors = entry.resolved_config_errors()      # what the loader thread calls first
    assert [e.__name__ for e in errors] == ["LoadError"] and "container_slow_nodes" in sys.modules


def test_background_item_errors_name_the_item(monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(HERE))
    with pytest.raises(ValueError, match="'slow.robot1'.*no_such_module"):   # a missing module: at once
        entries_from_spec([_slow() | {"factory": "no_such_module:SlowNode"}])
    with pytest.raises(ValueError, match="'slow.robot1': 'background' must be true or false"):
        entries_from_spec([_slow() | {"background": "yes"}])
    (entry,) = entries_from_spec([_slow() | {"factory": "container_slow_nodes:NoSuchNode"}])
    with pytest.raises(ValueError, match="'slow.robot1'.*NoSuchNode"):     # a missing name: when it loads
        entry.factory()


@pytest.mark.ros
@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_slow_node_does_not_hold_back_the_others(executor) -> None:
    """The slow node waits for the ticker's first timer callback: built before the executor spun
    the ticker, it would print 'before any tick' after its 30 s wait."""
    proc = _container([TICKER, _slow(), {"name": "talker.robot1", "factory": TALKER}], executor=executor)
    try:
        out = _read_until(proc, ["up /slow"])
        assert "up /slow after the tick" in out, out
        lines = out.splitlines()
        assert lines.index("tick /ticker") < lines.index("up /slow after the tick"), out
        assert "up /talker" in out, out   # a node listed after the slow one is not held back either
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, rest
    assert "shutdown /ticker" in rest and "shutdown /talker" in rest and "Traceback" not in rest, rest


@pytest.mark.ros
def test_a_configuration_error_while_loading_exits_2_after_stopping_the_running_nodes() -> None:
    proc = _container([TICKER, _slow("fail:=config")])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "[slow.robot1] error: weights in /nowhere are missing" in out, out
    assert "tick /ticker" in out and "shutdown /ticker" in out, out   # it ran, and its on_shutdown too
    assert "Traceback" not in out, out


@pytest.mark.ros
def test_any_other_exception_while_loading_exits_1_naming_the_node() -> None:
    proc = _container([TICKER, _slow("fail:=fault")], name="robot1")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert ("[robot1] error: building node slow.robot1 in robot1 (stopping its nodes: ticker.robot1) "
            "raised RuntimeError: the slow node gives up") in out, out
    assert "shutdown /ticker" in out, out


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_while_a_node_loads_is_clean_and_does_not_wait_for_the_load(sig) -> None:
    proc = _container([TICKER, _slow("hold_s:=600.0")])
    try:
        out = _read_until(proc, ["tick /ticker", "loading /slow"])
        assert "tick /ticker" in out and "loading /slow" in out, out
    finally:
        os.killpg(proc.pid, sig)
        rest, _ = proc.communicate(timeout=30)   # the load would take 600 s
    assert proc.returncode == 0, out + rest
    assert "shutdown /ticker" in rest and "up /slow" not in rest and "Traceback" not in rest, rest
    with pytest.raises(ProcessLookupError):   # nothing of its process group is left
        os.killpg(proc.pid, 0)


@pytest.mark.ros
def test_a_stop_while_the_first_nodes_are_built_builds_no_more() -> None:
    first = _slow("load_s:=3.0") | {"name": "slow.robot1", "background": False}
    first["args"] += ["-r", "__ns:=/robot1"]
    later = _slow() | {"name": "slow.robot2"}
    later["args"] += ["-r", "__ns:=/robot2"]
    proc = _container([first, later])
    try:
        out = _read_until(proc, ["loading /robot1/slow"])
        assert "loading /robot1/slow" in out, out
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out + rest
    assert "up /robot1/slow" in rest and "/robot2/slow" not in out + rest and "Traceback" not in rest, rest

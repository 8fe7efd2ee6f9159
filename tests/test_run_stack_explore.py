"""End to end: `run_stack.py --task explore` headless: every robot drives to frontiers of its
working map, the team's coverage grows and the status line shows it; SIGINT stops it cleanly."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parent.parent


def test_explore_task_reaches_frontiers_and_coverage_grows(tmp_path, ros_node, tiny_models):
    from ctramp_common.qos import MAP_QOS, STATUS_QOS
    from ctramp_msgs.msg import HeightMap
    from std_msgs.msg import String

    log = open(tmp_path / "stack.log", "w+")
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--task", "explore", "--duration", "240",
                             "--model-dir", str(tiny_models), "--comm-range", "60", "--real-time", "0",
                             "--status-period", "2", "--log-dir", str(tmp_path / "logs")],
                            stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
    known: dict[str, list[int]] = {"robot1": [], "robot2": []}
    status: dict[str, dict] = {}
    node = ros_node.node
    for r in known:
        node.create_subscription(HeightMap, f"/{r}/elevation_map",
                                 lambda m, r=r: known[r].append(int(np.count_nonzero(
                                     ~np.isnan(np.frombuffer(m.data, np.float32))))), MAP_QOS)
        node.create_subscription(String, f"/{r}/goal_status",
                                 lambda m, r=r: status.__setitem__(r, json.loads(m.data)), STATUS_QOS)

    def explored() -> bool:
        reached = all(status.get(r, {}).get("frontiers_reached", 0) >= 1 for r in known)
        grown = all(len(v) >= 2 and v[-1] > 1.5 * v[0] for v in known.values())
        return reached and grown

    try:
        ok = ros_node.spin_until(explored, timeout_s=200.0)
        log.flush()
        text = (tmp_path / "stack.log").read_text()
        assert ok, f"status {status}, known {[(r, v[:1], v[-1:]) for r, v in known.items()]}\n{text[-4000:]}"
        assert all(s.get("task") == "explore" for s in status.values())
        assert proc.poll() is None, "run_stack exited early"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=20)
        log.close()
    text = (tmp_path / "stack.log").read_text()
    assert code == 0, text[-3000:]
    assert "team coverage" in text and "frontier goal" in text
    assert "Traceback" not in text, text[-3000:]

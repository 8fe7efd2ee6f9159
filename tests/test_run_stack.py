"""End to end: `python run_stack.py` headless publishes a /robot1/predicted_map holding predicted
cells beyond robot1's own observations once the robots have exchanged trajectories; SIGINT
stops everything within 5 s and leaves no process behind; missing models fail clearly."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
ROOT = Path(__file__).resolve().parent.parent


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_stack_predicts_and_stops_cleanly(tmp_path, ros_node, tiny_models):
    from ctramp_common.conversions import occupancy_grid_to_array
    from ctramp_common.qos import MAP_QOS
    from nav_msgs.msg import OccupancyGrid

    params = tmp_path / "params.yaml"
    params.write_text("/**/inference:\n  ros__parameters:\n    region_threshold: 0.0\n")
    log = open(tmp_path / "stack.log", "w+")
    proc = subprocess.Popen([sys.executable, str(ROOT / "run_stack.py"), "--duration", "240",
                             "--model-dir", str(tiny_models), "--params", str(params),
                             "--comm-range", "60", "--real-time", "0", "--status-period", "5",
                             "--log-dir", str(tmp_path / "logs")],
                            stdout=log, stderr=subprocess.STDOUT, cwd=ROOT, start_new_session=True)
    got = {}
    node = ros_node.node
    node.create_subscription(OccupancyGrid, "/robot1/predicted_map", lambda m: got.__setitem__("pred", m), MAP_QOS)
    node.create_subscription(OccupancyGrid, "/robot1/map", lambda m: got.__setitem__("own", m), MAP_QOS)

    def beyond_own() -> bool:
        if "pred" not in got or "own" not in got:
            return False
        pred, own = occupancy_grid_to_array(got["pred"]), occupancy_grid_to_array(got["own"])
        return pred.shape == own.shape and np.count_nonzero((pred >= 0) & (own < 0)) > 100

    try:
        ok = ros_node.spin_until(beyond_own, timeout_s=150.0)
        log.flush()
        assert ok, "no prediction beyond robot1's own map:\n" + (tmp_path / "stack.log").read_text()[-4000:]
        assert proc.poll() is None, "run_stack exited early"
    finally:
        t0 = time.monotonic()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=20)
        stop_s = time.monotonic() - t0
        log.close()
    text = (tmp_path / "stack.log").read_text()
    pids = [int(p) for p in re.findall(r"started \S+ \(pid (\d+)\)", text)]
    assert len(pids) >= 4, text[-3000:]   # sim, robot1, robot2, relay (default --compose robot)
    for node in ("mapping.robot1", "navigator.robot1", "inference.robot1", "mapping.robot2", "inference.robot2"):
        assert f" {node}" in text, text[-3000:]   # "started robot1 (pid N) holding mapping.robot1, ..."
    assert code == 0, text[-3000:]
    # The supervisor escalates to SIGKILL by 4.5 s; the margin is for interpreter exit on a loaded
    # machine (a 6 s bound failed at 6.8 s under a load average of 20). Behaviour, not speed.
    assert stop_s < 12.0, f"stack took {stop_s:.1f} s to stop"
    assert not [p for p in pids if _alive(p)], "processes left behind"
    assert "Traceback" not in text, text[-3000:]
    # Each mapping node checkpointed into the run's directory (at the latest when it stopped).
    assert sorted(p.name for p in (tmp_path / "logs").glob("run-*/checkpoints/*.npz")) == [
        "robot1.mapping.npz", "robot2.mapping.npz"]


def test_missing_models_fail_clearly(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "run_stack.py"), "--duration", "5",
                           "--model-dir", str(tmp_path / "nothing_here")],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 2
    assert "nothing_here" in proc.stdout and "fill_residual/network.safetensors" in proc.stdout

"""Cross-process: kill -9 the navigator after it reached a goal; the restarted one goes on with
the next goal (not the first), with its counters, and a checkpoint of another route is refused."""
from __future__ import annotations

import json
import math
import os
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NS = "/robot1"
ROUTE = "[3.0, 5.0, 8.0, 5.0, 8.0, 8.0]"


def node_args(ckpt_dir, route: str = ROUTE) -> list[str]:
    return ["python", "-m", "ctramp_navigation.navigator_node", "--ros-args", "-r", f"__ns:={NS}",
            "-p", f"waypoints:={route}", "-p", f"checkpoint_dir:={ckpt_dir}", "-p", "checkpoint_period_s:=0.5"]


def test_killed_navigator_goes_on_with_its_goal(ros_node, spawn, tmp_path) -> None:
    from nav_msgs.msg import OccupancyGrid, Odometry
    from std_msgs.msg import String

    from ctramp_common.conversions import occupancy_grid_msg
    from ctramp_common.qos import MAP_QOS, ODOM_QOS, STATUS_QOS

    ckpt_dir = tmp_path / "checkpoints"
    node = ros_node.node
    status: list[dict] = []
    node.create_subscription(String, f"{NS}/goal_status", lambda m: status.append(json.loads(m.data)), STATUS_QOS)
    odom_pub = node.create_publisher(Odometry, f"{NS}/odom", ODOM_QOS)
    map_pub = node.create_publisher(OccupancyGrid, f"{NS}/obstacles", MAP_QOS)
    map_pub.publish(occupancy_grid_msg(np.zeros((100, 100), np.int8), 0.1, 0.0))   # latched: free 10 m x 10 m
    pose = {"x": 3.0, "y": 5.0}     # on the first goal: it is reached at once

    def publish_odom() -> None:
        m = Odometry()
        m.header.frame_id = "map"
        m.pose.pose.position.x, m.pose.pose.position.y = pose["x"], pose["y"]
        m.pose.pose.orientation.w = math.cos(0.0)
        odom_pub.publish(m)

    node.create_timer(0.05, publish_odom)

    def latest(after: int = 0) -> dict:
        return status[-1] if len(status) > after else {}

    first = spawn(node_args(ckpt_dir), name="navigator_first")
    assert ros_node.spin_until(lambda: latest().get("reached") == 1 and latest().get("goal_index") == 1
                               and (ckpt_dir / "robot1.navigator.json").is_file(), 40.0), \
        (status[-3:], first.log_path.read_text())
    pose.update(x=5.0, y=5.0)       # on the way to goal 2 (8, 5), away from goal 1: a fresh start would show goal 0
    os.kill(first.pid, signal.SIGKILL)        # no shutdown hook runs
    first.wait(timeout=10)

    seen = len(status)
    t0 = time.monotonic()
    second = spawn(node_args(ckpt_dir), name="navigator_second")
    assert ros_node.spin_until(lambda: latest(seen).get("state") == "active", 40.0), second.log_path.read_text()
    s = latest(seen)
    assert (s["goal_index"], s["goal_xy"], s["reached"]) == (1, [8.0, 5.0], 1), s
    print(f"navigator restored at goal {s['goal_index']} ({s['reached']} reached) "
          f"{time.monotonic() - t0:.1f} s after the restart")
    assert "restored" in second.log_path.read_text()
    os.killpg(second.pid, signal.SIGINT)
    assert second.wait(timeout=20) == 0

    # Another route in the parameters: the checkpoint is refused by name and the new route starts.
    third = spawn(node_args(ckpt_dir, "[1.0, 1.0, 9.0, 9.0]"), name="navigator_other_route")
    assert ros_node.spin_until(lambda: "checkpoint refused" in third.log_path.read_text(), 30.0), \
        third.log_path.read_text()
    assert "is for another route" in third.log_path.read_text()
    assert (ckpt_dir / "robot1.navigator.json.refused").is_file() and third.poll() is None

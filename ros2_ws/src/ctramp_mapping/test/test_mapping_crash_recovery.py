"""Cross-process: kill -9 the mapping node mid-stream; the restarted node restores its checkpoint.

A synthetic stream (odometry + clouds of a flat patch, robot driving along x) feeds /robot1;
the node checkpoints every 0.2 s. After SIGKILL a second node on the same checkpoint_dir must
publish a map holding >= 95 % of the known cells published before the kill, and the trajectory
again. A checkpoint of another map size is refused by name and the node starts empty.
"""
from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

LIDAR_Z_M = 0.3


def node_args(ckpt_dir, cells: int = 100) -> list[str]:
    return ["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", "__ns:=/robot1",
            "-p", "robot_id:=robot1", "-p", "size_m:=10.0", "-p", f"cells:={cells}",
            "-p", "lidar_offset_xyz:=[0.0, 0.0, 0.2]", "-p", "publish_rate_hz:=5.0",
            "-p", "trajectory_rate_hz:=5.0", "-p", "min_range_m:=0.0",
            "-p", f"checkpoint_dir:={ckpt_dir}", "-p", "checkpoint_period_s:=0.2"]


def wait_log(ros_node, proc, text: str, timeout_s: float) -> bool:
    return ros_node.spin_until(lambda: text in proc.log_path.read_text(), timeout_s)


def test_killed_mapping_node_restores_map_and_trajectory(ros_node, spawn, tmp_path) -> None:
    from ctramp_msgs.msg import HeightMap, Trajectory
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2

    from ctramp_common import conversions as rc
    from ctramp_common.qos import MAP_QOS

    ckpt_dir = tmp_path / "checkpoints"
    node = ros_node.node
    pub_odom = node.create_publisher(Odometry, "/robot1/odom", 10)
    pub_cloud = node.create_publisher(PointCloud2, "/robot1/points", 10)
    xs, ys = np.meshgrid(np.arange(0.5, 9.5, 0.05), np.arange(3.0, 7.0, 0.05))
    world = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.1)])
    state = {"k": 0, "wall": 0.0}

    def feed() -> None:
        """One 0.1 s step (at most one per 0.1 s of wall time, 0.5 m/s): odometry, then a cloud
        of what lies within 2 m of the robot."""
        if time.monotonic() - state["wall"] < 0.1:
            return
        state["wall"] = time.monotonic()
        k = state["k"]
        state["k"] += 1
        x = 1.0 + min(0.05 * k, 7.0)
        odom = Odometry()
        odom.header.frame_id, odom.header.stamp = "map", rc.s_to_stamp(10.0 + 0.1 * k)
        odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = x, 5.0, 0.1
        odom.pose.pose.orientation.w = 1.0
        pub_odom.publish(odom)
        near = world[np.abs(world[:, 0] - x) < 2.0]
        pub_cloud.publish(rc.xyz_to_pointcloud2(near - [x, 5.0, LIDAR_Z_M], frame_id="robot1/lidar",
                                                stamp_s=10.0 + 0.1 * k))

    got: dict[str, object] = {}

    def subscribe(tag: str) -> None:
        node.create_subscription(HeightMap, "/robot1/elevation_map",
                                 lambda m: got.__setitem__(f"map{tag}", m), MAP_QOS)
        node.create_subscription(Trajectory, "/robot1/trajectory",
                                 lambda m: got.__setitem__(f"traj{tag}", m), MAP_QOS)

    def known(tag: str) -> int:
        m = got.get(f"map{tag}")
        return 0 if m is None else int(np.count_nonzero(np.isfinite(np.asarray(m.data))))

    first = spawn(node_args(ckpt_dir), name="mapping_first")
    subscribe("1")
    assert ros_node.wait_for_subscriber("/robot1/points", 30.0), first.log_path.read_text()

    def explored() -> bool:
        feed()
        return known("1") > 2500 and (ckpt_dir / "robot1.mapping.npz").is_file()

    assert ros_node.spin_until(explored, 60.0), first.log_path.read_text()
    before_cells, before_points = known("1"), len(got["traj1"].x)
    os.kill(first.pid, signal.SIGKILL)            # mid-stream: no shutdown hook runs
    first.wait(timeout=10)

    t_restart = time.monotonic()
    second = spawn(node_args(ckpt_dir), name="mapping_second")
    assert wait_log(ros_node, second, "restored", 30.0), second.log_path.read_text()
    subscribe("2")
    assert ros_node.spin_until(lambda: known("2") >= 0.95 * before_cells and "traj2" in got, 30.0), \
        (before_cells, known("2"), second.log_path.read_text())
    print(f"restored {known('2')}/{before_cells} cells {time.monotonic() - t_restart:.1f} s after the restart")
    assert len(got["traj2"].x) >= 0.9 * before_points and got["traj2"].first_index == 0

    # The restored node keeps mapping: new cells on top of the restored ones.
    restored = known("2")
    assert ros_node.spin_until(lambda: (feed(), known("2") > restored)[1], 30.0)
    log = second.log_path.read_text()
    assert "Traceback" not in log
    os.killpg(second.pid, signal.SIGINT)         # clean stop writes a final checkpoint
    assert second.wait(timeout=20) == 0

    # Another map size: refused by name, moved aside, the node starts empty and keeps running.
    third = spawn(node_args(ckpt_dir, cells=80), name="mapping_other_size")
    assert wait_log(ros_node, third, "checkpoint refused", 30.0), third.log_path.read_text()
    log = third.log_path.read_text()
    assert "robot1.mapping.npz is for a map of size_m, cells, origin (10.0, 100" in log
    assert (ckpt_dir / "robot1.mapping.npz.refused").is_file() and third.poll() is None

"""The mapping node's LiDAR extrinsic: lidar_extrinsic (6-DoF), its deprecated alias lidar_offset_xyz,
and /tf_static, which wins (with a warning naming both when it disagrees with a set parameter);
a malformed /tf_static transform is dropped and counted."""
from __future__ import annotations

import ast
import math

import numpy as np
import pytest

from ctramp_common.frames import RigidTransform
from ctramp_mapping.mapping_config import DEFAULT_LIDAR_EXTRINSIC, configs_from_parameters

GROUND_Z_M = 0.1
BASE = (0.0, 5.0, GROUND_Z_M + 0.098)     # robot x varies; base_link 0.098 m above the ground
PITCHED = (0.0, 0.0, 0.192, 0.0, math.radians(15.0), 0.0)


def test_extrinsic_parameters_and_the_deprecated_alias() -> None:
    default = configs_from_parameters({})[0].lidar_extrinsic_choice()
    assert (default.source, default.explicit) == ("default", False)
    assert default.transform.xyz_rpy() == pytest.approx(DEFAULT_LIDAR_EXTRINSIC)
    full = configs_from_parameters({"lidar_extrinsic": list(PITCHED)})[0].lidar_extrinsic_choice()
    assert (full.source, full.explicit) == ("lidar_extrinsic", True)
    assert full.transform.xyz_rpy() == pytest.approx(PITCHED)
    alias = configs_from_parameters({"lidar_offset_xyz": [0.1, 0.0, 0.35]})[0].lidar_extrinsic_choice()
    assert alias.explicit and alias.transform.xyz_rpy() == pytest.approx((0.1, 0.0, 0.35, 0.0, 0.0, 0.0))
    for bad in ({"lidar_extrinsic": [0.0, 0.0, 0.2]}, {"lidar_extrinsic": [0, 0, 0, 0, math.nan, 0]},
                {"lidar_extrinsic": list(PITCHED), "lidar_offset_xyz": [0.0, 0.0, 0.2]}):
        with pytest.raises(ValueError, match="lidar_extrinsic|lidar_offset_xyz"):
            configs_from_parameters(bad)


def tilted_scan_of_ground(x_m: float, mount: RigidTransform) -> np.ndarray:
    """(N, 3) lidar-frame returns of the plane z = GROUND_Z_M for a robot at (x_m, 5.0), yaw 0."""
    el, az = np.meshgrid(np.radians(np.linspace(-15, 15, 16)), np.radians(np.arange(0, 360, 1.0)))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    lidar = RigidTransform(np.eye(3), np.array([x_m, BASE[1], BASE[2]])) @ mount
    dz = d @ lidar.rotation[2]
    with np.errstate(divide="ignore"):
        r = (GROUND_Z_M - lidar.translation[2]) / dz
    keep = (dz < -1e-6) & (r > 0.4) & (r < 4.0)
    return (d[keep] * r[keep, None]).astype(np.float32)


def odom_msg(stamp_s: float, x_m: float):
    from nav_msgs.msg import Odometry

    from ctramp_common.conversions import s_to_stamp
    msg = Odometry()
    msg.header.frame_id, msg.header.stamp, msg.child_frame_id = "map", s_to_stamp(stamp_s), "robot1/base_link"
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x_m, BASE[1], BASE[2]
    msg.pose.pose.orientation.w = 1.0
    return msg


def static_tf(mount: RigidTransform, quaternion=None):
    from builtin_interfaces.msg import Time
    from tf2_msgs.msg import TFMessage

    from ctramp_common import tf_conversions as tfc
    other = tfc.lidar_static_tf("robot2", RigidTransform(), Time())   # another robot's: not this node's
    own = tfc.lidar_static_tf("robot1", mount, Time())
    if quaternion is not None:
        q = own.transform.rotation
        q.x, q.y, q.z, q.w = quaternion
    return TFMessage(transforms=[other, own])


@pytest.mark.ros
def test_tf_static_extrinsic_wins_maps_a_tilted_lidar_flat_and_bad_ones_are_counted(ros_node, spawn) -> None:
    from ctramp_msgs.msg import HeightMap
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage

    from ctramp_common import conversions as rc
    from ctramp_common.qos import MAP_QOS, TF_STATIC_QOS

    # The parameter says level; /tf_static says pitched 15 deg (the truth the clouds are made with).
    proc = spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", "__ns:=/robot1",
                  "-p", "robot_id:=robot1", "-p", "size_m:=10.0", "-p", "cells:=100",
                  "-p", "lidar_extrinsic:=[0.0, 0.0, 0.192, 0.0, 0.0, 0.0]", "-p", "publish_rate_hz:=5.0"],
                  name="mapping")
    node = ros_node.node
    maps: list = []
    node.create_subscription(HeightMap, "/robot1/elevation_map", maps.append, MAP_QOS)
    pub_tf = node.create_publisher(TFMessage, "/tf_static", TF_STATIC_QOS)
    pub_odom = node.create_publisher(Odometry, "/robot1/odom", 10)
    pub_cloud = node.create_publisher(PointCloud2, "/robot1/points", 10)
    client = node.create_client(Trigger, "/robot1/publish_map")
    mount = RigidTransform.from_xyz_rpy(PITCHED)
    assert ros_node.wait_for_subscriber("/robot1/points", 30.0), proc.log_path.read_text()
    assert ros_node.wait_for_subscriber("/robot1/odom", 15.0) and ros_node.wait_for_subscriber("/tf_static", 15.0)
    pub_tf.publish(static_tf(mount))
    assert ros_node.spin_until(lambda: "disagrees" in proc.log_path.read_text(), 30.0), proc.log_path.read_text()
    warning = next(line for line in proc.log_path.read_text().splitlines() if "disagrees" in line)
    assert "/tf_static [0, 0, 0.192, 0, 0.2618, 0]" in warning and "lidar_extrinsic [0, 0, 0.192, 0, 0, 0]" in warning

    k = {"n": 0}

    def feed() -> None:   # odometry every 0.1 s, the robot 5 cm further each time; a cloud between poses
        n = k["n"] = k["n"] + 1
        x = lambda i: 3.0 + 0.05 * min(i, 40)  # noqa: E731
        pub_odom.publish(odom_msg(10.0 + 0.1 * n, x(n)))
        if n >= 2:
            cloud = tilted_scan_of_ground((x(n) + x(n - 1)) / 2, mount)
            pub_cloud.publish(rc.xyz_to_pointcloud2(cloud, frame_id="robot1/lidar", stamp_s=10.0 + 0.1 * n - 0.05))

    def flatness_after(n_feeds: int) -> float:
        """Feed until a published map holds a cloud n_feeds later than now; its worst height error."""
        target_s = 10.0 + 0.1 * (k["n"] + n_feeds) - 0.05
        assert ros_node.spin_until(lambda: feed() or (maps and rc.stamp_to_s(maps[-1].header.stamp) >= target_s),
                                   60.0), proc.log_path.read_text()[-2000:]
        hm = rc.heightmap_from_msg(maps[-1])
        known = ~np.isnan(hm.elevation)
        assert known.sum() > 500
        return float(np.abs(hm.elevation[known] - GROUND_Z_M).max())

    assert flatness_after(30) <= 0.03       # fused with the /tf_static pitch, not the parameter's level mount

    def drops() -> dict[str, int]:
        future = client.call_async(Trigger.Request())
        ros_node.spin_until(future.done, 5.0)
        return ast.literal_eval(future.result().message.split("drops ", 1)[1]) if future.done() else {}

    assert client.wait_for_service(timeout_sec=10.0)
    far = RigidTransform(mount.rotation, np.array([100.0, 0.0, 0.192]))   # finite, unit, but no mount
    for n, msg in enumerate([static_tf(mount, (0.0, math.nan, 0.0, 1.0)), static_tf(mount, (0.0, 0.0, 0.0, 2.0)),
                             static_tf(far)], start=1):
        pub_tf.publish(msg)
        assert ros_node.spin_until(lambda: drops().get("bad tf", 0) >= n, 10.0), drops()
    assert drops()["bad tf"] == 3
    assert flatness_after(15) <= 0.03       # the good extrinsic was kept
    log = proc.log_path.read_text()
    assert "dropped (bad tf, 1 so far): /tf_static non-finite transform robot1/base_link -> robot1/lidar" in log
    assert "Traceback" not in log and proc.poll() is None


@pytest.mark.ros
def test_deprecated_lidar_offset_xyz_warns_once(ros_node, spawn) -> None:
    proc = spawn(["python", "-m", "ctramp_mapping.mapping_node", "--ros-args", "-r", "__ns:=/robot1",
                  "-p", "lidar_offset_xyz:=[0.1, 0.0, 0.35]"], name="mapping_alias")
    assert ros_node.wait_for_subscriber("/robot1/points", 30.0), proc.log_path.read_text()
    assert ros_node.spin_until(lambda: "deprecated" in proc.log_path.read_text(), 10.0)
    assert proc.log_path.read_text().count("lidar_offset_xyz is deprecated") == 1

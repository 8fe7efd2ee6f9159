"""The sim's TF tree (REP-105): map -> robotN/odom -> robotN/base_link on /tf, stamped as the odometry,
and robotN/base_link -> robotN/lidar on /tf_static, the mount the LiDAR is cast from."""
import math

import numpy as np
import pytest

pytestmark = pytest.mark.ros

NODE = ["python", "-m", "ctramp_sim.sim_node", "--ros-args", "-p", "seed:=1", "-p", "real_time_factor:=2.0"]
NOISE = ["-p", "odom_position_sigma_m:=0.05", "-p", "odom_yaw_sigma_rad:=0.017",
         "-p", "odom_drift_m_per_sqrt_m:=0.1", "-p", "odom_yaw_drift_rad_per_sqrt_m:=0.03"]   # preset "bad"


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def transform_of(t):
    from ctramp_common.tf_conversions import transform_from_msg
    return transform_from_msg(t)


def run_sim(ros_node, spawn, args: list[str], name: str) -> dict:
    """Start the sim and collect /tf, /tf_static, robot1's odometry and LiDAR poses until every
    one has arrived a few times."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from tf2_msgs.msg import TFMessage

    from ctramp_common.qos import ODOM_QOS, SENSOR_QOS, TF_QOS, TF_STATIC_LISTENER_QOS

    proc = spawn(NODE + args, name=name)
    got: dict[str, list] = {"tf": [], "static": [], "odom": [], "lidar_pose": []}
    node = ros_node.node
    node.create_subscription(TFMessage, "/tf", got["tf"].append, TF_QOS)
    node.create_subscription(TFMessage, "/tf_static", got["static"].append, TF_STATIC_LISTENER_QOS)
    node.create_subscription(Odometry, "/robot1/odom", got["odom"].append, ODOM_QOS)
    node.create_subscription(PoseStamped, "/robot1/lidar_pose", got["lidar_pose"].append, SENSOR_QOS)
    ok = ros_node.spin_until(lambda: got["static"] and len(got["tf"]) >= 60 and len(got["odom"]) >= 60
                             and len(got["lidar_pose"]) >= 5, timeout_s=90.0)
    assert ok, f"{ {k: len(v) for k, v in got.items()} }; log: {proc.log_path.read_text()[-2000:]}"
    return got


def matched(got: dict) -> list[tuple[object, object]]:
    """(odometry, /tf message) pairs of equal stamp; every transform of a /tf message shares its stamp."""
    tf_by_stamp = {}
    for msg in got["tf"]:
        stamps = {stamp_ns(t.header) for t in msg.transforms}
        assert len(stamps) == 1
        tf_by_stamp[stamps.pop()] = msg
    pairs = [(odom, tf_by_stamp[stamp_ns(odom.header)]) for odom in got["odom"] if stamp_ns(odom.header) in tf_by_stamp]
    assert len(pairs) >= 30 and len(pairs) >= len(got["tf"]) // 2, (len(pairs), len(got["tf"]))
    return pairs


def edges(msg, robot: str = "robot1") -> dict:
    return {(t.header.frame_id, t.child_frame_id): t for t in msg.transforms if robot in t.child_frame_id}


def assert_odom_to_base_is_the_odometry(odom, tf) -> None:
    t = edges(tf)[("robot1/odom", "robot1/base_link")].transform
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    assert (t.translation.x, t.translation.y, t.translation.z) == (p.x, p.y, p.z)
    assert (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w) == (q.x, q.y, q.z, q.w)


def test_tree_and_stamps_without_noise_and_a_pitched_mount(ros_node, spawn):
    from ctramp_common.frames import RigidTransform, rotation_to_rpy

    got = run_sim(ros_node, spawn, ["-p", "num_robots:=2", "-p", "lidar_mount_pitch_deg:=15.0"], "sim")
    static = got["static"][-1]
    mounts = {(t.header.frame_id, t.child_frame_id): transform_of(t) for t in static.transforms}
    assert set(mounts) == {("robot1/base_link", "robot1/lidar"), ("robot2/base_link", "robot2/lidar")}
    for mount in mounts.values():
        np.testing.assert_allclose(mount.translation, [0.0, 0.0, 0.192], atol=1e-9)
        np.testing.assert_allclose(rotation_to_rpy(mount.rotation), [0.0, math.radians(15.0), 0.0], atol=1e-9)
    for msg in got["tf"]:
        assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [
            ("map", "robot1/odom"), ("robot1/odom", "robot1/base_link"),
            ("map", "robot2/odom"), ("robot2/odom", "robot2/base_link")]   # one message a tick, every robot
    for odom, tf in matched(got):
        assert not transform_of(edges(tf)[("map", "robot1/odom")]).differs_from(RigidTransform(), 0.0, 0.0)
        assert_odom_to_base_is_the_odometry(odom, tf)
    assert stamp_ns(static.transforms[0].header) <= stamp_ns(got["odom"][0].header)


def test_map_to_odom_carries_the_odometry_drift(ros_node, spawn):
    """With noisy odometry, map -> odom -> base_link -> lidar is the true LiDAR pose (/robot1/lidar_pose)."""
    from ctramp_common.conversions import pose_from_msg

    got = run_sim(ros_node, spawn, NOISE, "sim_noisy")
    mount = transform_of(got["static"][-1].transforms[0])
    pairs = matched(got)
    drifts = [transform_of(edges(tf)[("map", "robot1/odom")]) for _, tf in pairs]
    assert max(np.linalg.norm(d.translation) for d in drifts) > 0.01     # 5 cm white noise: never identity
    for odom, tf in pairs:
        assert_odom_to_base_is_the_odometry(odom, tf)
    tf_by_stamp = {stamp_ns(tf.transforms[0].header): tf for _, tf in pairs}
    checked = 0
    for pose in got["lidar_pose"]:
        tf = tf_by_stamp.get(stamp_ns(pose.header))
        if tf is None:
            continue
        e = edges(tf)
        lidar = transform_of(e[("map", "robot1/odom")]) @ transform_of(e[("robot1/odom", "robot1/base_link")]) @ mount
        position, quaternion = pose_from_msg(pose.pose)
        np.testing.assert_allclose(lidar.translation, position, atol=1e-6)
        assert abs(abs(float(np.dot(lidar.quaternion_xyzw, quaternion))) - 1.0) < 1e-9
        checked += 1
    assert checked >= 3

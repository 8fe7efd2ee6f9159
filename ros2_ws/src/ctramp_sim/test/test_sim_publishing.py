"""What the sim publishes each tick, taken at its publishers in-process (no DDS subscriber needed):
every message is sent as bytes, and those bytes are the message ctramp_common.conversions and
tf_conversions build from the same values (as the sim published before it sent bytes), field by
field: frame ids, stamps, poses, twists, clouds and /tf, with and without odometry noise."""
from __future__ import annotations

import copy

import pytest

pytestmark = pytest.mark.ros

NOISE = {"odom_position_sigma_m": 0.05, "odom_yaw_sigma_rad": 0.017, "odom_drift_m_per_sqrt_m": 0.1,
         "odom_yaw_drift_rad_per_sqrt_m": 0.03}


def recorded(calls: list, fn):
    """fn, also appending (args, result) of each call to calls."""
    def call(*args):
        result = fn(*args)
        calls.append((args, result))
        return result
    return call


@pytest.mark.parametrize("noise", [False, True], ids=["exact", "noisy"])
def test_each_tick_sends_the_bytes_of_the_conversions_messages(ros_node, noise: bool) -> None:
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2
    from tf2_msgs.msg import TFMessage

    from ctramp_common import conversions as conv
    from ctramp_common import tf_conversions as tfc
    from ctramp_common.frames import map_to_odom_xyzw
    from ctramp_common.transforms import rotation_to_quat
    from ctramp_sim.sim_node import SimNode

    params = {"num_robots": 3, "cells": 64, "size_m": 15.0, "real_time_factor": 0.0, **(NOISE if noise else {})}
    sim = SimNode(context=ros_node.context,
                  parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    try:
        sent: dict[str, list] = {}

        def capture(pub, topic: str) -> None:
            pub.publish = lambda data: sent.setdefault(topic, []).append(data)
        capture(sim.clock_pub, "clock")
        capture(sim.tf_pub, "tf")
        odometry, scans = [], []
        for k, io in enumerate(sim.robots):
            capture(io.odom_pub, f"odom{k}")
            capture(io.points_pub, f"points{k}")
            capture(io.pose_pub, f"pose{k}")
            io.noise.apply = recorded(odometry, io.noise.apply)
            sim.world.set_cmd_vel(k, 0.8, 0.5)
        sim.world.scan = recorded(scans, sim.world.scan)

        batch = tfc.TransformBatch([e for io in sim.robots for e in tfc.robot_edges(io.name)])
        expected: dict[str, list] = {}
        for tick in range(12):   # 0.24 s: every robot scans at least twice at 10 Hz
            odometry.clear()
            scans.clear()
            sim._step_one_tick()
            now = sim.world.sim_time_s
            stamp = conv.s_to_stamp(now)
            expected.setdefault("clock", []).append(Clock(clock=stamp))
            for k, ((true,), odom) in enumerate(odometry):
                assert (odom is true) == (not noise)
                expected.setdefault(f"odom{k}", []).append(conv.odometry_msg(
                    odom.pose.position, odom.pose.quaternion_xyzw, odom.twist.linear_body, odom.twist.angular_body,
                    frame_id="map", child_frame_id=f"robot{k + 1}/base_link", stamp_s=now))
                if odom is true:   # the sim's /tf before it sent bytes
                    batch.update(2 * k, stamp)
                else:
                    batch.update(2 * k, stamp, *map_to_odom_xyzw(true.pose.position, true.pose.quaternion_xyzw,
                                                                 odom.pose.position, odom.pose.quaternion_xyzw))
                batch.update(2 * k + 1, stamp, odom.pose.position, odom.pose.quaternion_xyzw)
            expected.setdefault("tf", []).append(copy.deepcopy(batch.message))   # the batch is reused
            for (k,), scan in scans:
                expected.setdefault(f"points{k}", []).append(conv.xyz_to_pointcloud2(
                    scan.points_sensor, frame_id=f"robot{k + 1}/lidar", stamp_s=now))
                expected.setdefault(f"pose{k}", []).append(conv.pose_stamped_msg(
                    scan.sensor_position, rotation_to_quat(scan.sensor_rotation), frame_id="map", stamp_s=now))

        types = {"clock": Clock, "tf": TFMessage, "odom": Odometry, "points": PointCloud2, "pose": PoseStamped}
        assert set(sent) == set(expected) == {"clock", "tf"} | {f"{t}{k}" for t in ("odom", "points", "pose")
                                                                  for k in range(3)}
        for topic, messages in expected.items():
            assert len(sent[topic]) == len(messages) >= (12 if topic in ("clock", "tf", "odom0") else 2), topic
            msg_type = types[topic.rstrip("0123456789")]
            for data, message in zip(sent[topic], messages):
                assert isinstance(data, bytes)
                assert deserialize_message(data, msg_type) == message, topic
        clouds = [deserialize_message(d, PointCloud2) for d in sent["points0"]]
        assert all(c.width > 1000 and c.is_dense for c in clouds)   # real scans, not empty ones
    finally:
        sim.destroy_node()

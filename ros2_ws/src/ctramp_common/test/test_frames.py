"""Frame tree maths (ctramp_common.frames) and the TF message conversions (tf_conversions)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ctramp_common.frames import RigidTransform, map_to_odom, map_to_odom_xyzw, rotation_to_rpy, rpy_to_rotation
from ctramp_common.transforms import is_rotation, quat_to_rotation, yaw_to_quat


def test_rpy_follows_urdf_and_round_trips() -> None:
    # pitch +90 deg about y takes x (forward) to -z (down): a positive pitch looks down
    np.testing.assert_allclose(rpy_to_rotation(0.0, math.pi / 2, 0.0) @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(rpy_to_rotation(0.0, 0.0, 0.3), quat_to_rotation(yaw_to_quat(0.3)), atol=1e-12)
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3)):
        r = rpy_to_rotation(roll, pitch, yaw)
        assert is_rotation(r)
        np.testing.assert_allclose(rotation_to_rpy(r), (roll, pitch, yaw), atol=1e-9)
        np.testing.assert_allclose(RigidTransform(r).quaternion_xyzw @ RigidTransform(r).quaternion_xyzw, 1.0)


def test_compose_invert_and_map_to_odom() -> None:
    a = RigidTransform.from_xyz_rpy((1.0, 2.0, 0.5, 0.1, -0.2, 0.7))
    b = RigidTransform.from_xyz_rpy((0.0, 0.0, 0.192, 0.0, math.radians(15), 0.0))
    p = np.array([[2.0, -1.0, 0.3], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose((a @ b).apply(p), a.apply(b.apply(p)))
    np.testing.assert_allclose((a @ a.inverse()).apply(p), p, atol=1e-12)
    assert (a @ b).xyz_rpy() == pytest.approx(RigidTransform.from_xyz_rpy((a @ b).xyz_rpy()).xyz_rpy())
    true = RigidTransform.from_xyz_rpy((5.0, 5.0, 0.1, 0.0, 0.0, 0.4))
    estimate = RigidTransform.from_xyz_rpy((5.3, 4.8, 0.1, 0.0, 0.0, 0.5))
    drift = map_to_odom(true, estimate)
    np.testing.assert_allclose((drift @ estimate).apply(p), true.apply(p), atol=1e-12)   # map -> base = true
    assert not map_to_odom(true, true).differs_from(RigidTransform(), 1e-12, 1e-9)
    rng = np.random.default_rng(1)
    for _ in range(50):   # the float fast path the sim uses is the same transform
        a, b = (RigidTransform.from_xyz_rpy(rng.normal(size=6)) for _ in range(2))
        fast = RigidTransform.from_quaternion(*map_to_odom_xyzw(a.translation, a.quaternion_xyzw,
                                                                 b.translation, b.quaternion_xyzw))
        assert not fast.differs_from(map_to_odom(a, b), 1e-12, 1e-7)
    assert a.differs_from(b) and not a.differs_from(a) and b.differs_from(
        RigidTransform.from_xyz_rpy((0.0, 0.0, 0.192, 0.0, math.radians(15.2), 0.0)))


def test_transform_messages_and_their_check() -> None:
    from builtin_interfaces.msg import Time

    from ctramp_common import tf_conversions as tfc

    mount = RigidTransform.from_xyz_rpy((0.1, 0.0, 0.3, 0.0, 0.26, 0.0))
    msg = tfc.lidar_static_tf("robot2", mount, Time(sec=3))
    assert (msg.header.frame_id, msg.child_frame_id, msg.header.stamp.sec) == ("robot2/base_link", "robot2/lidar", 3)
    assert tfc.transform_problem(msg) == ""
    assert not tfc.transform_from_msg(msg).differs_from(mount, 1e-12, 1e-9)
    msg.transform.rotation.w *= 1.2                     # |q|^2 off by > 0.01: refused as tf2 does
    assert "non-unit quaternion" in tfc.transform_problem(msg)
    msg.transform.rotation.w /= 1.2
    msg.transform.translation.z = math.nan
    assert "non-finite" in tfc.transform_problem(msg)
    msg.transform.translation.z, msg.transform.rotation.w = 0.3, math.inf
    assert "non-finite" in tfc.transform_problem(msg)


def test_transform_batch_updates_one_message_in_place() -> None:
    from builtin_interfaces.msg import Time

    from ctramp_common import tf_conversions as tfc

    batch = tfc.TransformBatch(tfc.robot_edges("robot1") + tfc.robot_edges("robot2"))
    edges = [(t.header.frame_id, t.child_frame_id) for t in batch.message.transforms]
    assert edges == [("map", "robot1/odom"), ("robot1/odom", "robot1/base_link"),
                     ("map", "robot2/odom"), ("robot2/odom", "robot2/base_link")]
    assert all(t.transform.rotation.w == 1.0 for t in batch.message.transforms)   # identity to start
    message = batch.message
    batch.update(3, Time(sec=7, nanosec=20), (1.0, 2.0, 3.0), (0.0, 0.0, 0.6, 0.8))
    batch.update(2, Time(sec=7, nanosec=20))
    assert batch.message is message
    t = message.transforms[3]
    assert (t.header.stamp.sec, t.header.stamp.nanosec, t.transform.translation.y, t.transform.rotation.z) == \
        (7, 20, 2.0, 0.6)
    assert message.transforms[2].header.stamp.sec == 7 and message.transforms[2].transform.rotation.w == 1.0

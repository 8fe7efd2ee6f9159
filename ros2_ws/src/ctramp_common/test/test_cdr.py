"""The CDR encoders (ctramp_common.cdr) against rclpy's own serialisation of the messages that
ctramp_common.conversions and tf_conversions build from the same values (no rclpy.init, no DDS).

Equal length, and rclpy's deserialisation of the encoder's bytes equal, field by field, to the
message the conversion builds, leaves only the alignment padding free to differ (a CDR reader
reads every other byte); the padding is checked to be zero on its own."""
from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2
from tf2_msgs.msg import TFMessage

from ctramp_common import cdr
from ctramp_common import conversions as conv
from ctramp_common import tf_conversions as tfc

# frame ids of every length mod 8, so each alignment case after a string is met
FRAMES = ["map", "robot1/base_link", "robot12/lidar", "a", "ab", "abcdefg", "robot1/odom", ""]
STAMPS_S = [0.0, 0.021, 12.3456789, 1e-9, 59.9999999996, 86400.5, 2.0 ** 31 - 1.5]


def same_message(data: bytes, expected, msg_type) -> None:
    """data is a serialisation of expected: same length, same fields, zero padding."""
    reference = serialize_message(expected)
    assert data[:4] == reference[:4] == cdr.CDR_LE
    assert len(data) == len(reference)
    assert deserialize_message(data, msg_type) == expected
    differ = [i for i, (a, b) in enumerate(zip(data, reference)) if a != b]
    assert all(data[i] == 0 for i in differ), differ   # only rclpy's padding (left as memory held) differs


def test_stamp_split_matches_s_to_stamp() -> None:
    for t_s in STAMPS_S + [0.9999999999, 3.0000000004, 17.5]:
        stamp = conv.s_to_stamp(t_s)
        assert conv.s_to_sec_nanosec(t_s) == (stamp.sec, stamp.nanosec)
        assert 0 <= stamp.nanosec < 1_000_000_000 and isinstance(stamp.sec, int)
    assert conv.s_to_sec_nanosec(0.9999999999) == (1, 0)


def test_clock() -> None:
    enc = cdr.ClockCdr()
    for t_s in STAMPS_S:
        same_message(enc.encode(*conv.s_to_sec_nanosec(t_s)), Clock(clock=conv.s_to_stamp(t_s)), Clock)


@pytest.mark.parametrize("child", FRAMES)
def test_odometry(child: str) -> None:
    rng = np.random.default_rng(len(child))
    for frame in ("map", "robot3/odom", "xy"):
        enc = cdr.OdometryCdr(frame, child)
        for t_s in STAMPS_S:   # the same encoder again and again: nothing of an earlier message is left
            q = rng.normal(size=4)
            position, quaternion = rng.normal(size=3) * 20, q / np.linalg.norm(q)
            linear, angular = rng.normal(size=3), rng.normal(size=3).astype(np.float32)
            expected = conv.odometry_msg(position, quaternion, linear, angular, frame_id=frame,
                                         child_frame_id=child, stamp_s=t_s)
            same_message(enc.encode(*conv.s_to_sec_nanosec(t_s), position, quaternion, linear, angular),
                         expected, Odometry)
    # plain sequences and a longer position (conversions take its first three values) alike
    expected = conv.odometry_msg(np.array([1.0, 2.0, 3.0, 9.0]), [0.0, 0.0, 0.6, 0.8], (0.5, 0.0, 0.0),
                                 [0.0, 0.0, -0.25], frame_id="map", child_frame_id=child, stamp_s=4.5)
    same_message(cdr.OdometryCdr("map", child).encode(4, 500_000_000, np.array([1.0, 2.0, 3.0, 9.0]),
                                                      [0.0, 0.0, 0.6, 0.8], (0.5, 0.0, 0.0), [0.0, 0.0, -0.25]),
                 expected, Odometry)


@pytest.mark.parametrize("frame", FRAMES)
def test_pose_stamped(frame: str) -> None:
    rng = np.random.default_rng(7)
    enc = cdr.PoseStampedCdr(frame)
    for t_s in STAMPS_S:
        position, quaternion = rng.normal(size=3).astype(np.float32), rng.normal(size=4)
        expected = conv.pose_stamped_msg(position, quaternion, frame_id=frame, stamp_s=t_s)
        same_message(enc.encode(*conv.s_to_sec_nanosec(t_s), position, quaternion), expected, PoseStamped)


@pytest.mark.parametrize("frame", FRAMES)
def test_pointcloud2(frame: str) -> None:
    rng = np.random.default_rng(3)
    enc = cdr.PointCloud2Cdr(frame)
    scan = (rng.normal(size=(5760, 3)) * 10).astype(np.float32)
    with_nan = scan[:101].copy()
    with_nan[17, 1] = np.nan
    clouds = [scan, scan[:1], np.empty((0, 3), np.float32), with_nan, with_nan[::2],   # not contiguous
              scan[:50].astype(np.float64), np.full((3, 3), np.inf, np.float32), scan[:4].ravel()]
    for t_s, points in zip(STAMPS_S * 2, clouds):
        expected = conv.xyz_to_pointcloud2(points, frame_id=frame, stamp_s=t_s)
        data = enc.encode(*conv.s_to_sec_nanosec(t_s), points)
        same_message(data, expected, PointCloud2)
        got = deserialize_message(data, PointCloud2)
        assert got.is_dense == bool(np.isfinite(points).all())
        np.testing.assert_array_equal(conv.pointcloud2_to_xyz(got), np.asarray(points, np.float32).reshape(-1, 3))


def test_tf_message_follows_transform_batch_update_for_update() -> None:
    edges = [e for robot in ("robot1", "robot2", "robot10") for e in tfc.robot_edges(robot)] + [("a", "")]
    batch, enc = tfc.TransformBatch(edges), cdr.TFMessageCdr(edges)
    same_message(enc.encode(), batch.message, TFMessage)   # identity at stamp 0 to start
    rng = np.random.default_rng(11)
    for tick, t_s in enumerate(STAMPS_S):
        sec, nanosec = conv.s_to_sec_nanosec(t_s)
        stamp = Time(sec=sec, nanosec=nanosec)
        for index in range(len(edges)):
            if (index + tick) % 3 == 0:   # the stamp only, as the sim's identity map -> odom without noise
                batch.update(index, stamp)
                enc.set(index, sec, nanosec)
            else:
                q = rng.normal(size=4)
                translation, quaternion = rng.normal(size=3), (q / np.linalg.norm(q)).tolist()
                batch.update(index, stamp, translation, quaternion)
                enc.set(index, sec, nanosec, translation, quaternion)
        same_message(enc.encode(), batch.message, TFMessage)
    first = enc.encode()
    enc.set(0, 1, 2, (math.pi, 0.0, 0.0))
    assert deserialize_message(first, TFMessage).transforms[0].header.stamp.sec != 1   # bytes given out stay


def test_empty_tf_message() -> None:
    same_message(cdr.TFMessageCdr([]).encode(), tfc.tf_message([]), TFMessage)

"""geometry_msgs/TransformStamped and tf2_msgs/TFMessage <-> ctramp_common.frames.RigidTransform.

The TF half of the message <-> numpy conversions (ctramp_common.conversions holds the rest), and
the check every TF input goes through: a transform with a non-finite value or a quaternion that
is not unit length is refused, with tf2's tolerance (BufferCore rejects |x²+y²+z²+w² - 1| > 0.01).
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from ctramp_common.frames import MAP_FRAME, RigidTransform, base_frame, lidar_frame, odom_frame

QUATERNION_NORM_TOLERANCE = 0.01   # on the squared norm, as tf2


def transform_stamped(parent: str, child: str, transform: RigidTransform, stamp: Time) -> TransformStamped:
    """``child`` in ``parent`` at ``stamp`` (a builtin_interfaces Time, shared, not copied)."""
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    t, q = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = (float(v) for v in transform.translation)
    q.x, q.y, q.z, q.w = (float(v) for v in transform.quaternion_xyzw)
    return msg


def tf_message(transforms: Iterable[TransformStamped]) -> TFMessage:
    return TFMessage(transforms=list(transforms))


def robot_edges(robot_id: str) -> list[tuple[str, str]]:
    """The /tf edges (parent, child) of one robot: map -> robotN/odom -> robotN/base_link."""
    return [(MAP_FRAME, odom_frame(robot_id)), (odom_frame(robot_id), base_frame(robot_id))]


def lidar_static_tf(robot_id: str, extrinsic: RigidTransform, stamp: Time) -> TransformStamped:
    """The /tf_static transform of one robot's LiDAR mount: robotN/base_link -> robotN/lidar."""
    return transform_stamped(base_frame(robot_id), lidar_frame(robot_id), extrinsic, stamp)


class TransformBatch:
    """One TFMessage of fixed edges, built once and updated in place before each publish.

    Building a TransformStamped costs ~20 us in rclpy, updating one in place ~1 us, so a node
    can send every robot's transforms every tick for little. publish() serialises at once, so
    reusing the message between publishes is safe. (The sim sends the same message as bytes,
    ctramp_common.cdr.TFMessageCdr, which also saves rclpy's conversion of it at each publish.)
    """

    def __init__(self, edges: Sequence[tuple[str, str]]) -> None:
        self._items = [transform_stamped(parent, child, RigidTransform(), Time()) for parent, child in edges]
        self.message = TFMessage(transforms=self._items)

    def update(self, index: int, stamp: Time, translation: Sequence[float] | None = None,
               quaternion_xyzw: Sequence[float] | None = None) -> None:
        """Set edge ``index``'s stamp and, where given, its translation and rotation."""
        msg = self._items[index]
        msg.header.stamp = stamp
        if translation is not None:
            t = msg.transform.translation
            t.x, t.y, t.z = np.asarray(translation, np.float64).tolist()
        if quaternion_xyzw is not None:
            q = msg.transform.rotation
            q.x, q.y, q.z, q.w = np.asarray(quaternion_xyzw, np.float64).tolist()


def transform_problem(msg: TransformStamped) -> str:
    """Why a transform is unusable ('' when it is fine): a non-finite value or a non-unit quaternion."""
    t, q = msg.transform.translation, msg.transform.rotation
    values = (t.x, t.y, t.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        return f"non-finite transform {msg.header.frame_id} -> {msg.child_frame_id}: {values}"
    norm2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w
    if abs(norm2 - 1.0) > QUATERNION_NORM_TOLERANCE:
        return (f"non-unit quaternion in {msg.header.frame_id} -> {msg.child_frame_id}: "
                f"({q.x:g}, {q.y:g}, {q.z:g}, {q.w:g}), norm {math.sqrt(norm2):.4g}")
    return ""


def transform_from_msg(msg: TransformStamped) -> RigidTransform:
    """The transform of a message that passed transform_problem (the quaternion is normalised)."""
    t, q = msg.transform.translation, msg.transform.rotation
    return RigidTransform.from_quaternion(np.array([t.x, t.y, t.z]), np.array([q.x, q.y, q.z, q.w]))

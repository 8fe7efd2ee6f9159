"""The LiDAR extrinsic of a mapping node: the configured mount until /tf_static gives the robot's own.

A helper the node owns (not a Node): it subscribes /tf_static with tf2's static listener QoS and
keeps ``transform`` (lidar frame -> base_link), what fusion applies to every cloud. Only the
node's own edge, ``<robot_id>/base_link -> <cloud frame>``, is read; other robots' and other
frames' transforms are not this node's business. That edge is refused when it holds a non-finite
value or a quaternion that is not unit length (ctramp_common.tf_conversions.transform_problem):
counted as the drop ``bad tf`` (with the node's rate-limited warning) and the extrinsic in use is
kept. So is a mount more than MAX_MOUNT_OFFSET_M from base_link: no LiDAR sits that far from its
robot, and fusing with it would throw every point off the map. A /tf_static mount wins over the parameters; one that disagrees with an explicitly set
lidar_extrinsic (or lidar_offset_xyz) is warned about, naming both, each time it changes.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from ctramp_common.frames import RigidTransform
from ctramp_common.qos import TF_STATIC_LISTENER_QOS
from ctramp_common.tf_conversions import transform_from_msg, transform_problem
from ctramp_mapping.mapping_config import ExtrinsicChoice

BAD_TF = "bad tf"   # the node's drop counter for refused transforms
MAX_MOUNT_OFFSET_M = 10.0


class LidarExtrinsicListener:
    def __init__(self, node: Node, choice: ExtrinsicChoice, base_frame: str, lidar_frame: str,
                 drop: Callable[[str, str], None]) -> None:
        self.choice = choice
        self.transform: RigidTransform = choice.transform
        self.source = choice.source        # "tf_static" once one has been taken
        self._edge = (base_frame, lidar_frame)
        self._drop = drop
        self._log = node.get_logger()
        self.subscription = node.create_subscription(TFMessage, "/tf_static", self._on_tf_static,
                                                     TF_STATIC_LISTENER_QOS)

    def _on_tf_static(self, msg: TFMessage) -> None:
        for t in msg.transforms:
            if (t.header.frame_id, t.child_frame_id) == self._edge:
                self.take(t)

    def take(self, msg) -> None:
        """Use a geometry_msgs/TransformStamped of the node's edge, unless it is malformed."""
        problem = transform_problem(msg)
        if problem:
            self._drop(BAD_TF, f"/tf_static {problem}")
            return
        tf = transform_from_msg(msg)
        offset_m = float(np.linalg.norm(tf.translation))
        if offset_m > MAX_MOUNT_OFFSET_M:
            self._drop(BAD_TF, f"/tf_static {' -> '.join(self._edge)} puts the LiDAR {offset_m:.3g} m from "
                               f"base_link (more than {MAX_MOUNT_OFFSET_M:g} m)")
            return
        if self.source == "tf_static" and not tf.differs_from(self.transform, 1e-6, 1e-6):
            return   # the same mount again (a re-sent or re-latched /tf_static)
        seen = ExtrinsicChoice(tf, "/tf_static", False).describe()
        if self.choice.explicit and tf.differs_from(self.choice.transform):
            self._log.warning(f"LiDAR extrinsic {' -> '.join(self._edge)}: {seen} disagrees with the "
                              f"parameter {self.choice.describe()}: using /tf_static")
        else:
            self._log.info(f"LiDAR extrinsic {' -> '.join(self._edge)}: {seen}")
        self.transform, self.source = tf, "tf_static"

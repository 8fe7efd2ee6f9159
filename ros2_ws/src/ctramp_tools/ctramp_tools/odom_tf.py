"""/tf for ctramp-play from a bag that has none: each robot's recorded odometry as its TF tree.

A bag recorded from the live stack holds /tf and /tf_static (the recorder takes every topic, and
the sim publishes both), and the player sends those as recorded. A bag without /tf (a dataset of
ctramp-generate-dataset, a recording of a driver that publishes only odometry) gets it from each
played ``/<robot>/odom``: ``map -> <robot>/odom`` is the identity (the recorded odometry is the
pose the stack fused as the map pose; the true pose behind any drift is not in the bag) and
``<robot>/odom -> <robot>/base_link`` is the recorded pose, stamped as the odometry message. No
/tf_static is made up: the LiDAR mount is not in such a bag, and a guessed one would override a
mapping node's lidar_extrinsic.
"""
from __future__ import annotations

from typing import Callable, Sequence

from builtin_interfaces.msg import Time
from tf2_msgs.msg import TFMessage

from ctramp_common import tf_conversions as tfc
from ctramp_common.qos import TF_QOS

IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
ODOMETRY = "nav_msgs/msg/Odometry"


def robot_of_odom_topic(topic: str, msgtype: str = ODOMETRY) -> str | None:
    """'robot1' for '/robot1/odom' (nav_msgs/Odometry); None for a topic that is not a robot's odometry."""
    parts = topic.strip("/").split("/")
    ok = msgtype == ODOMETRY and len(parts) == 2 and parts[1] == "odom" and parts[0]
    return parts[0] if ok else None


class OdomTf:
    """One reusable TFMessage per robot, updated from each of its odometry messages."""

    def __init__(self) -> None:
        self._batches: dict[str, tfc.TransformBatch] = {}

    def message(self, robot: str, odom) -> object:
        """The robot's /tf (a tf2_msgs TFMessage) for one deserialised nav_msgs/Odometry (rosbags' or rclpy's)."""
        batch = self._batches.get(robot)
        if batch is None:
            batch = self._batches[robot] = tfc.TransformBatch(tfc.robot_edges(robot))
        stamp = Time(sec=int(odom.header.stamp.sec), nanosec=int(odom.header.stamp.nanosec))
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        batch.update(0, stamp, *IDENTITY)
        batch.update(1, stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        return batch.message


class OdomTfPlayer:
    """Publishes /tf from the odometry ctramp-play sends, for a bag without /tf of its own."""

    def __init__(self, node) -> None:
        self.pub = node.create_publisher(TFMessage, "/tf", TF_QOS)
        self.tf = OdomTf()

    @classmethod
    def for_bag(cls, node, bag_connections: Sequence, played: Sequence) -> "OdomTfPlayer | None":
        """One when the bag holds no /tf and odometry is played; None otherwise."""
        if any(c.topic == "/tf" for c in bag_connections):
            return None
        if not any(robot_of_odom_topic(c.topic, c.msgtype) for c in played):
            return None
        return cls(node)

    def played(self, conn, raw: bytes, deserialize: Callable) -> None:
        """After a message was sent: the /tf of the robot whose odometry it was."""
        robot = robot_of_odom_topic(conn.topic, conn.msgtype)
        if robot is not None:
            self.pub.publish(self.tf.message(robot, deserialize(raw, conn.msgtype)))

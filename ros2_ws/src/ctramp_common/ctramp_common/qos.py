"""The project's QoS profiles, defined once (nav2 keeps its LatchedPublisherQoS the same way).

- Maps and other "latest state" topics: reliable + transient_local, depth 1, so a late
  subscriber still gets the last one.
- Sensor streams: rclpy's ``qos_profile_sensor_data`` (best effort, keep last 5). Every
  subscriber of sensor streams and odometry uses it: a best-effort subscription matches both
  best-effort and reliable publishers, so real drivers of either kind work.
- Odometry is *published* reliable (ODOM_QOS, keep last 10): Nav2 and most tools subscribe to
  odometry reliably and would receive nothing from a best-effort publisher.
- Peer trajectory updates: reliable, volatile, depth 50 (the relay resends what is lost).
- Status strings: reliable + transient_local, depth 10 (the last few transitions).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SENSOR_QOS = qos_profile_sensor_data
ODOM_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
TRAJECTORY_QOS = MAP_QOS  # a robot's own trajectory is latched like a map
PEER_QOS = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
STATUS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_QOS = QoSProfile(depth=10)

__all__ = ["CLOCK_QOS", "MAP_QOS", "ODOM_QOS", "PEER_QOS", "SENSOR_QOS", "STATUS_QOS", "TRAJECTORY_QOS"]

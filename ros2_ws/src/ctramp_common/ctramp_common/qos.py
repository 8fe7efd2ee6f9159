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
- /diagnostics: reliable, volatile, depth 10 (as diagnostic_updater; 1 Hz, the newest counts).
- /tf and /tf_static: tf2's own profiles (tf2_ros TransformBroadcaster: reliable, volatile,
  depth 100; StaticTransformBroadcaster: reliable, transient_local, depth 1; its static listener:
  transient_local, depth 100, so the latched message of every static broadcaster arrives), so
  tf2 listeners, RViz and Foxglove match them.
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
DIAGNOSTICS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_STATIC_LISTENER_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                                    reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL)

__all__ = ["CLOCK_QOS", "DIAGNOSTICS_QOS", "MAP_QOS", "ODOM_QOS", "PEER_QOS", "SENSOR_QOS", "STATUS_QOS",
           "TF_QOS", "TF_STATIC_QOS", "TF_STATIC_LISTENER_QOS", "TRAJECTORY_QOS"]

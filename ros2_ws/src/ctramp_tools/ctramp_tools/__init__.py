"""Stand-ins for ros2cli tools under their own names (the PyPI ROS install has no ros2cli):
``ctramp-record`` (rosbag2 MCAP recorder via rosbags) and ``ctramp-topic`` (list / echo / hz)."""

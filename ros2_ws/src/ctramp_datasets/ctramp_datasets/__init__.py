"""Headless dataset generation: seeded environments, robots driving waypoint routes, rosbag2 (MCAP) output.

Modules: bag_types (rosbags typestore with ctramp_msgs), bag_writer (numpy -> CDR -> MCAP),
episode (one environment in-process, no DDS), cli (``ctramp-generate-dataset``).
"""
GENERATOR_VERSION = "ctramp-datagen-1"

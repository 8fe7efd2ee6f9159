"""Shared ROS plumbing for every CTrAMP package: node runtime, QoS profiles, the one
message <-> numpy conversion module, rotation maths and the rosbags typestore.

Nothing here imports pybullet or torch, so the relay, navigator and mapping nodes run
on a real robot without the simulator or the models installed.
"""

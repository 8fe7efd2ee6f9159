"""The core's byte estimates equal rclpy's serialized sizes (no rclpy.init needed)."""
from __future__ import annotations

import array

import pytest
from rclpy.serialization import serialize_message

from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate
from ctramp_relay import heightmap_bytes, peer_update_bytes


@pytest.mark.parametrize("n, has_z, has_stamps, src, dst", [
    (0, False, True, "robot2", "robot1"), (1, False, True, "robot2", "robot1"),
    (3, True, True, "r1", "robot10"), (2000, True, False, "robot6", "robot5"), (7, False, False, "a", "bb"),
])
def test_peer_update_size_matches_serializer(n: int, has_z: bool, has_stamps: bool, src: str, dst: str) -> None:
    msg = PeerTrajectoryUpdate()
    msg.header.frame_id = msg.segment.header.frame_id = "map"
    msg.source_robot_id = msg.segment.robot_id = src
    msg.destination_robot_id = dst
    msg.segment.x = array.array("f", range(n))
    msg.segment.y = array.array("f", range(n))
    msg.segment.z = array.array("f", range(n) if has_z else [])
    msg.segment.stamps = array.array("d", range(n) if has_stamps else [])
    assert peer_update_bytes(n, has_z, src, dst, "map", has_stamps) == len(serialize_message(msg))


@pytest.mark.parametrize("w, h, layers", [(256, 256, 1), (128, 128, 3), (5, 3, 2)])
def test_heightmap_size_matches_serializer(w: int, h: int, layers: int) -> None:
    msg = HeightMap(width=w, height=h)
    msg.header.frame_id = "map"
    for name in ("data", "variance", "confidence")[:layers]:
        setattr(msg, name, array.array("f", bytes(4 * w * h)))
    assert heightmap_bytes(w, h, layers) == len(serialize_message(msg))

"""Fixtures of the inference node tests: what the relay and the mapping node would send it."""
from __future__ import annotations

import array
from typing import Callable

import numpy as np
import pytest


@pytest.fixture
def peer_update() -> Callable[[int], object]:
    """peer_update(n): robot2's full trajectory of n points (x 12-27 m, y 15 m) for robot1."""
    from ctramp_msgs.msg import PeerTrajectoryUpdate

    def make(n: int = 40) -> PeerTrajectoryUpdate:
        upd = PeerTrajectoryUpdate()
        upd.source_robot_id, upd.destination_robot_id = "robot2", "robot1"
        upd.sequence, upd.total_points, upd.full = 0, n, True
        upd.segment.robot_id = "robot2"
        upd.segment.x = array.array("f", np.linspace(12.0, 27.0, n, dtype=np.float32))
        upd.segment.y = array.array("f", np.full(n, 15.0, np.float32))
        upd.segment.stamps = array.array("d", np.linspace(0, 20, n))
        return upd
    return make


@pytest.fixture
def input_publishers() -> Callable[[object], tuple]:
    """input_publishers(node): (elevation_map, peer_trajectories) publishers of /robot1, with the
    QoS the mapping node and the relay publish them with."""
    from ctramp_common.qos import MAP_QOS, PEER_QOS
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate

    def make(node) -> tuple:
        return (node.create_publisher(HeightMap, "/robot1/elevation_map", MAP_QOS),
                node.create_publisher(PeerTrajectoryUpdate, "/robot1/peer_trajectories", PEER_QOS))
    return make

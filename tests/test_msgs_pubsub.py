"""Two-process publish/subscribe of every ctramp_msgs type and a 256x256 OccupancyGrid."""
import math
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent


def test_every_type_crosses_processes(spawn, ros_node):
    from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate, Trajectory
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    got = {}
    for topic, cls in {"hm": HeightMap, "traj": Trajectory, "update": PeerTrajectoryUpdate,
                       "grid": OccupancyGrid}.items():
        ros_node.node.create_subscription(cls, f"/test/{topic}",
                                          lambda m, t=topic: got.__setitem__(t, m), qos)
    proc = spawn(["python", str(HERE / "publish_samples.py")], name="publisher")
    assert ros_node.spin_until(lambda: len(got) == 4, timeout_s=30.0), (
        f"received only {sorted(got)}; publisher log: {proc.log_path.read_text()}")

    hm = got["hm"]
    assert (hm.width, hm.height, hm.header.frame_id) == (3, 2, "map")
    assert math.isnan(hm.data[2]) and hm.data[4] == pytest.approx(0.7)
    assert len(hm.variance) == 6 and len(hm.confidence) == 0
    assert list(got["traj"].x) == [1.0, 1.5, 2.0] and got["traj"].robot_id == "robot2"
    upd = got["update"]
    assert (upd.sequence, upd.total_points, upd.full) == (7, 3, True)
    assert list(upd.segment.y) == [3.0, 3.0, 3.5]
    grid = got["grid"]
    assert grid.info.width == 256 and len(grid.data) == 256 * 256
    assert grid.data[1000] == (1000 * 7) % 101
    assert proc.poll() is None, "publisher died"

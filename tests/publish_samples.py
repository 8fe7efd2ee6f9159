"""Child process for test_msgs_pubsub.py: publishes one sample of every ctramp_msgs
type and a 256 x 256 nav_msgs/OccupancyGrid, latched (reliable + transient_local),
then spins until SIGINT/SIGTERM."""
import array
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ctramp_msgs.msg import HeightMap, PeerTrajectoryUpdate, Trajectory
from nav_msgs.msg import OccupancyGrid

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def samples():
    hm = HeightMap()
    hm.header.frame_id = "map"
    hm.resolution = 0.5
    hm.width, hm.height = 3, 2
    hm.data = array.array("f", [0.0, 0.1, float("nan"), 0.3, 0.7, 0.2])
    hm.variance = array.array("f", [0.01] * 6)
    traj = Trajectory()
    traj.header.frame_id = "map"
    traj.robot_id = "robot2"
    traj.stamps = array.array("d", [0.0, 0.5, 1.0])
    traj.x = array.array("f", [1.0, 1.5, 2.0])
    traj.y = array.array("f", [3.0, 3.0, 3.5])
    upd = PeerTrajectoryUpdate()
    upd.source_robot_id, upd.destination_robot_id = "robot2", "robot1"
    upd.sequence, upd.total_points, upd.full = 7, 3, True
    upd.segment = traj
    grid = OccupancyGrid()
    grid.header.frame_id = "map"
    grid.info.resolution = 30.0 / 256
    grid.info.width = grid.info.height = 256
    grid.data = array.array("b", bytes((i * 7) % 101 for i in range(256 * 256)))
    return {"hm": (HeightMap, hm), "traj": (Trajectory, traj),
            "update": (PeerTrajectoryUpdate, upd), "grid": (OccupancyGrid, grid)}


def main() -> None:
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    rclpy.init()
    node = rclpy.create_node("ctramp_test_publisher")
    pubs = []
    for topic, (cls, msg) in samples().items():
        pub = node.create_publisher(cls, f"/test/{topic}", LATCHED)
        pub.publish(msg)
        pubs.append(pub)
    print("published", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(0)


if __name__ == "__main__":
    main()

"""Cross-process crash recovery of the relay and of its receivers.

- A new subscriber on /robot1/peer_trajectories (a restarted inference node) gets robot2's
  whole trajectory again, and the relay's diagnostics count the resync and the resent points.
- /relay/resync with a robot id does the same on request; a bad id is ignored with a warning.
- kill -9 of the relay: the restarted relay rebuilds from the latched /robotN/trajectory topics
  and the receiver ends up with every point, including those published while it was down.
"""
from __future__ import annotations

import array
import os
import signal

import numpy as np
import pytest

pytestmark = pytest.mark.ros

RELAY = ["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", "robot_ids:=[robot1, robot2]",
         "-p", "tick_rate_hz:=20.0", "-p", "diagnostics_rate_hz:=10.0", "-p", "max_points_per_msg:=100",
         "-p", "position_source:=odom"]


def trajectory_msg(n: int):
    from ctramp_msgs.msg import Trajectory

    k = np.arange(n, dtype=np.float64)
    msg = Trajectory(robot_id="robot2", first_index=0)
    msg.header.frame_id = "map"
    msg.stamps = array.array("d", (0.5 * k).tobytes())
    msg.x = array.array("f", (20.0 + 0.01 * k).astype(np.float32).tobytes())
    msg.y = array.array("f", (0.02 * k).astype(np.float32).tobytes())
    msg.z = array.array("f", np.zeros(n, np.float32).tobytes())
    return msg


def test_new_receivers_and_a_restarted_relay_get_every_point(ros_node, spawn) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from std_msgs.msg import String

    from ctramp_common.qos import PEER_QOS, TRAJECTORY_QOS
    from ctramp_msgs.msg import PeerTrajectoryUpdate, Trajectory
    from ctramp_relay.trajectory_receiver import PeerTrajectoryReceiver

    relay = spawn(RELAY, name="relay_first")
    node = ros_node.node
    odom_pubs = {r: node.create_publisher(Odometry, f"/{r}/odom", 10) for r in ("robot1", "robot2")}

    def publish_odom() -> None:
        for r, x in (("robot1", 18.0), ("robot2", 20.0)):
            msg = Odometry()
            msg.header.frame_id = "map"
            msg.pose.pose.position.x = x
            odom_pubs[r].publish(msg)

    node.create_timer(0.05, publish_odom)
    traj_pub = node.create_publisher(Trajectory, "/robot2/trajectory", TRAJECTORY_QOS)
    traj_pub.publish(trajectory_msg(300))
    resync_pub = node.create_publisher(String, "/relay/resync", 10)
    diag: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.hardware_id == "robot2->robot1":
                diag.clear()
                diag.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(DiagnosticArray, "/relay/diagnostics", on_diag, 10)

    def receiver() -> tuple[PeerTrajectoryReceiver, object]:
        rx = PeerTrajectoryReceiver(self_id="robot1")
        sub = node.create_subscription(PeerTrajectoryUpdate, "/robot1/peer_trajectories", rx.add_msg, PEER_QOS)
        return rx, sub

    def has(rx: PeerTrajectoryReceiver, n: int) -> bool:
        return rx.contiguous_length("robot2") == n and rx.is_complete("robot2")

    first, sub = receiver()
    assert ros_node.spin_until(lambda: has(first, 300), 30.0), relay.log_path.read_text()

    # The receiver restarts: a new, empty subscriber gets the whole trajectory again.
    node.destroy_subscription(sub)
    second, _ = receiver()
    assert ros_node.spin_until(lambda: has(second, 300), 20.0), relay.log_path.read_text()
    assert ros_node.spin_until(lambda: int(diag.get("points_resent", 0)) >= 300, 10.0), diag
    assert int(diag["resyncs"]) >= 1 and int(diag["points_delivered_distinct"]) == 300

    # On request: /relay/resync; a bad id is ignored with a warning.
    resyncs = int(diag["resyncs"])
    resync_pub.publish(String(data="robot9"))
    resync_pub.publish(String(data="robot1"))
    assert ros_node.spin_until(lambda: int(diag.get("resyncs", 0)) > resyncs, 10.0), diag
    assert ros_node.spin_until(lambda: "ignored resync request for 'robot9'" in relay.log_path.read_text(), 10.0)

    # kill -9 of the relay; robot2's trajectory grows while it is down.
    os.kill(relay.pid, signal.SIGKILL)
    relay.wait(timeout=10)
    traj_pub.publish(trajectory_msg(350))
    restarted = spawn(RELAY, name="relay_restarted")
    assert ros_node.spin_until(lambda: has(second, 350), 30.0), restarted.log_path.read_text()
    assert not second.gaps("robot2") and second.rejections == {}
    assert restarted.poll() is None and "Traceback" not in restarted.log_path.read_text()

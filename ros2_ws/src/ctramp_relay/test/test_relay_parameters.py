"""The relay's parameters through its SetParameters service, as ``ros2 param set`` does: read-only ones
are refused, bad values are refused by name and range, and a new comm_range_m gates the link at once."""
from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.ros
NODE = "/relay"


def test_comm_range_is_live_and_bad_values_are_refused(ros_node, spawn) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry

    from ctramp_common.conversions import trajectory_msg
    from ctramp_common.parameter_client import get_parameters, set_parameters
    from ctramp_common.qos import PEER_QOS, TRAJECTORY_QOS
    from ctramp_msgs.msg import PeerTrajectoryUpdate, Trajectory

    proc = spawn(["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", "use_sim_time:=false",
                  "-p", "robot_ids:=[robot1, robot2]", "-p", "comm_range_m:=10.0", "-p", "tick_rate_hz:=20.0",
                  "-p", "diagnostics_rate_hz:=10.0", "-p", "position_source:=odom"], name="relay_params")
    node = ros_node.node
    odom_pubs = {r: node.create_publisher(Odometry, f"/{r}/odom", 10) for r in ("robot1", "robot2")}
    received: list[PeerTrajectoryUpdate] = []
    node.create_subscription(PeerTrajectoryUpdate, "/robot1/peer_trajectories", received.append, PEER_QOS)
    diag: dict[str, dict[str, str]] = {}
    node.create_subscription(DiagnosticArray, "/relay/diagnostics", lambda m: diag.update(
        {s.hardware_id: {kv.key: kv.value for kv in s.values} for s in m.status}), 10)

    def publish_odom() -> None:   # the robots stay 25 m apart
        for r, x in (("robot1", 0.0), ("robot2", 25.0)):
            msg = Odometry()
            msg.header.frame_id = "map"
            msg.pose.pose.position.x = x
            odom_pubs[r].publish(msg)

    node.create_timer(0.05, publish_odom)
    link = lambda key: diag.get("robot2->robot1", {}).get(key, "")  # noqa: E731
    assert ros_node.wait_for_subscriber("/robot2/trajectory", 30.0), proc.log_path.read_text()
    traj_pub = node.create_publisher(Trajectory, "/robot2/trajectory", TRAJECTORY_QOS)
    k = np.arange(50, dtype=np.float64)
    traj_pub.publish(trajectory_msg("robot2", 0.2 * k, np.column_stack([0.1 * k, 0.5 * k, 0 * k]), frame_id="map"))
    assert ros_node.spin_until(lambda: link("source_points") == "50" and link("distance_m") == "25.0", 30.0), diag

    def set_one(name, value):
        (result,) = set_parameters(node, NODE, {name: value}, ros_node.spin_until)
        return result

    for name, value in (("robot_ids", ["robot1", "robot3"]), ("seed", 7), ("position_source", "trajectory")):
        result = set_one(name, value)
        assert not result.successful and "read-only" in result.reason and name in result.reason, result.reason
    for name, value, words in (("comm_range_m", -1.0, "> 0"), ("comm_range_m", "far", "a double"),
                               ("drop_probability", 1.5, "Max: 1.0"), ("tick_rate_hz", 0.0, "(0, 100]")):
        result = set_one(name, value)
        assert not result.successful and name in result.reason and words in result.reason, result.reason
    assert get_parameters(node, NODE, ["comm_range_m", "drop_probability", "tick_rate_hz"], ros_node.spin_until) \
        == {"comm_range_m": 10.0, "drop_probability": 0.0, "tick_rate_hz": 20.0}
    assert link("in_range") == "False" and received == []

    assert set_one("comm_range_m", 30.0).successful   # 25 m apart is now within range
    assert ros_node.spin_until(lambda: len(received) > 0, 20.0), (diag, proc.log_path.read_text())
    assert received[0].source_robot_id == "robot2" and received[0].total_points == 50
    assert get_parameters(node, NODE, ["comm_range_m"], ros_node.spin_until) == {"comm_range_m": 30.0}

    assert set_one("comm_range_m", 10.0).successful   # and out of range again
    assert ros_node.spin_until(lambda: link("in_range") == "False", 20.0), diag
    assert proc.poll() is None

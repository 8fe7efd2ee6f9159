"""Cross-process: the relay node delivers robot2's trajectory to robot1 only within range."""
from __future__ import annotations

import array

import numpy as np
import pytest

pytestmark = pytest.mark.ros

RANGE_M = 10.0


def _trajectory_msg(robot_id: str, n: int, nan_at: int | None = None):
    from ctramp_msgs.msg import Trajectory

    k = np.arange(n, dtype=np.float64)
    x = (1.0 + 0.1 * k).astype(np.float32)
    if nan_at is not None:
        x[nan_at] = np.nan
    msg = Trajectory(robot_id=robot_id, first_index=0)
    msg.header.frame_id = "map"
    msg.stamps = array.array("d", (0.2 * k).tobytes())
    msg.x = array.array("f", x.tobytes())
    msg.y = array.array("f", (0.5 * k).astype(np.float32).tobytes())
    return msg


def test_relay_gates_by_range_and_survives_bad_input(ros_node, spawn) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry

    from ctramp_msgs.msg import PeerTrajectoryUpdate, Trajectory
    from ctramp_common.qos import PEER_QOS, TRAJECTORY_QOS

    proc = spawn(["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", "use_sim_time:=false",
                  "-p", "robot_ids:=[robot1, robot2]", "-p", f"comm_range_m:={RANGE_M}",
                  "-p", "tick_rate_hz:=20.0", "-p", "diagnostics_rate_hz:=10.0", "-p", "position_source:=odom"],
                 name="relay")
    node = ros_node.node
    positions = {"robot1": (0.0, 0.0), "robot2": (25.0, 0.0)}
    odom_pubs = {r: node.create_publisher(Odometry, f"/{r}/odom", 10) for r in positions}
    traj_pubs = {r: node.create_publisher(Trajectory, f"/{r}/trajectory", TRAJECTORY_QOS) for r in positions}
    received: list[PeerTrajectoryUpdate] = []
    node.create_subscription(PeerTrajectoryUpdate, "/robot1/peer_trajectories", received.append, PEER_QOS)
    diag: dict[str, dict[str, str]] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            diag[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, "/relay/diagnostics", on_diag, 10)

    def publish_odom() -> None:
        for r, (x, y) in positions.items():
            msg = Odometry()
            msg.header.frame_id = "map"
            msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
            odom_pubs[r].publish(msg)

    node.create_timer(0.05, publish_odom)

    def link(key: str) -> str:
        return diag.get("robot2->robot1", {}).get(key, "")

    assert ros_node.wait_for_subscriber("/robot2/trajectory", 30.0), "relay never subscribed"
    traj_pubs["robot2"].publish(_trajectory_msg("robot2", 200))
    traj_pubs["robot1"].publish(_trajectory_msg("robot1", 30))
    # The relay holds robot2's 200 points and sees the robots 25 m apart: nothing may pass.
    assert ros_node.spin_until(lambda: link("source_points") == "200" and link("distance_m") == "25.0", 30.0), diag
    assert link("in_range") == "False" and received == []

    positions["robot2"] = (RANGE_M - 1.0, 0.0)
    assert ros_node.spin_until(lambda: len(received) > 0, 20.0), "no delivery within range"
    first = received[0]
    assert first.source_robot_id == "robot2" and first.destination_robot_id == "robot1"
    assert first.full and first.segment.first_index == 0 and first.total_points == 200
    np.testing.assert_allclose(np.frombuffer(first.segment.x, np.float32), 1.0 + 0.1 * np.arange(200), rtol=1e-6)
    assert ros_node.spin_until(lambda: link("bytes_delivered_serialized") not in ("", "0"), 10.0)
    assert link("bytes_delivered_serialized") == link("bytes_delivered_estimated")

    positions["robot2"] = (30.0, 0.0)
    assert ros_node.spin_until(lambda: link("in_range") == "False", 20.0)
    n_before = len(received)
    traj_pubs["robot2"].publish(_trajectory_msg("robot2", 260))
    assert ros_node.spin_until(lambda: link("source_points") == "260" and link("points_pending") == "60", 20.0)
    # Malformed input: NaN point, a foreign robot id, an empty path. Each is rejected, the relay runs on.
    traj_pubs["robot2"].publish(_trajectory_msg("robot2", 300, nan_at=150))
    assert ros_node.spin_until(lambda: link("source_rejected_messages") == "1", 20.0)
    traj_pubs["robot2"].publish(_trajectory_msg("robot9", 300))
    assert ros_node.spin_until(lambda: link("source_rejected_messages") == "2", 20.0)
    traj_pubs["robot2"].publish(_trajectory_msg("robot2", 0))
    assert ros_node.spin_until(lambda: link("source_rejected_messages") == "3", 20.0)
    assert proc.poll() is None and link("source_points") == "260"
    assert len(received) == n_before  # out of range: nothing passed

    positions["robot2"] = (3.0, 0.0)
    assert ros_node.spin_until(lambda: len(received) > n_before, 20.0), "no catch-up at the next contact"
    catch_up = received[n_before]
    assert (catch_up.segment.first_index, len(catch_up.segment.x), catch_up.full) == (200, 60, False)
    log = proc.log_path.read_text()
    assert "rejected trajectory on /robot2" in log and "non-finite point: x[150]" in log


def test_positions_from_trajectories_gate_the_link(ros_node, spawn) -> None:
    """position_source trajectory (the default): the newest point of each accepted trajectory
    message is the robot's position; no odometry is needed."""
    from diagnostic_msgs.msg import DiagnosticArray

    from ctramp_msgs.msg import PeerTrajectoryUpdate, Trajectory
    from ctramp_common.qos import PEER_QOS, TRAJECTORY_QOS

    proc = spawn(["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", "use_sim_time:=false",
                  "-p", "robot_ids:=[robot1, robot2]", "-p", f"comm_range_m:={RANGE_M}",
                  "-p", "tick_rate_hz:=20.0", "-p", "diagnostics_rate_hz:=10.0"], name="relay_traj_pos")
    node = ros_node.node
    pubs = {r: node.create_publisher(Trajectory, f"/{r}/trajectory", TRAJECTORY_QOS) for r in ("robot1", "robot2")}
    received: list[PeerTrajectoryUpdate] = []
    node.create_subscription(PeerTrajectoryUpdate, "/robot1/peer_trajectories", received.append, PEER_QOS)
    diag: dict[str, dict[str, str]] = {}
    node.create_subscription(DiagnosticArray, "/relay/diagnostics", lambda m: diag.update(
        {s.hardware_id: {kv.key: kv.value for kv in s.values} for s in m.status}), 10)
    link = lambda key: diag.get("robot2->robot1", {}).get(key, "")  # noqa: E731
    assert ros_node.wait_for_subscriber("/robot2/trajectory", 30.0), proc.log_path.read_text()
    far = _trajectory_msg("robot2", 100)   # x 1.0 .. 10.9, y 0 .. 49.5: ends ~50 m from robot1
    pubs["robot1"].publish(_trajectory_msg("robot1", 10))   # ends at (1.9, 4.5)
    pubs["robot2"].publish(far)
    assert ros_node.spin_until(lambda: link("source_points") == "100" and link("in_range") == "False", 30.0), diag
    assert received == []
    near = _trajectory_msg("robot2", 110)   # the same points plus 10 more; its last, moved next to robot1
    x, y = np.frombuffer(near.x, np.float32).copy(), np.frombuffer(near.y, np.float32).copy()
    x[100:], y[100:] = np.linspace(9.0, 3.0, 10), np.linspace(40.0, 6.0, 10)
    near.x, near.y = array.array("f", x.tobytes()), array.array("f", y.tobytes())
    pubs["robot2"].publish(near)
    assert ros_node.spin_until(lambda: link("in_range") == "True" and received, 30.0), (diag, proc.log_path.read_text())


@pytest.mark.parametrize("param, name", [("comm_range_m:=-1.0", "comm_range_m"),
                                         ("dropout_segments:=[0.5]", "dropout_segments"),
                                         ("tick_rate_hz:=0.0", "tick_rate_hz"),
                                         ("position_source:=gps", "position_source")])
def test_bad_parameter_exits_non_zero_naming_it(spawn, param: str, name: str) -> None:
    proc = spawn(["python", "-m", "ctramp_relay.relay_node", "--ros-args", "-p", param], name="relay_bad")
    assert proc.wait(timeout=60) == 2
    assert name in proc.log_path.read_text()

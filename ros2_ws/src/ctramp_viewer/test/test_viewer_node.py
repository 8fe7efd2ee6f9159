"""ViewerNode in-process: latched maps reach the state, robots are discovered, bad messages are dropped."""
from __future__ import annotations

import json

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import String

from ctramp_common.conversions import heightmap_to_msg, occupancy_grid_msg, path_msg, trajectory_msg
from ctramp_common.qos import MAP_QOS, STATUS_QOS, TRAJECTORY_QOS
from ctramp_msgs.msg import HeightMap, Trajectory
from ctramp_viewer.state import ViewerState
from ctramp_viewer.viewer_node import ViewerNode
from nav_msgs.msg import Path

pytestmark = pytest.mark.ros


def test_latched_topics_reach_the_state(ros_node) -> None:
    pub_node = ros_node.node
    e = np.full((32, 32), np.nan, np.float32)
    e[:16] = 0.25
    # published before the viewer exists: transient_local must still deliver them
    maps = pub_node.create_publisher(HeightMap, "/robot7/elevation_map", MAP_QOS)
    maps.publish(heightmap_to_msg(e, 0.5, 12.0))
    pred = pub_node.create_publisher(HeightMap, "/robot7/predicted_heightmap", MAP_QOS)
    pred.publish(heightmap_to_msg(np.full((32, 32), 0.2, np.float32), 0.5, 12.5,
                                  confidence=np.full((32, 32), 0.5, np.float32)))
    obs = pub_node.create_publisher(OccupancyGrid, "/robot7/working_obstacles", MAP_QOS)
    obs.publish(occupancy_grid_msg(np.zeros((32, 32), np.int8), 0.5, 12.0))
    traj = pub_node.create_publisher(Trajectory, "/robot7/trajectory", TRAJECTORY_QOS)
    traj.publish(trajectory_msg("robot7", np.array([0.0, 1.0]), np.array([[1.0, 2.0, 0.0], [3.0, 4.0, 0.0]])))
    plan = pub_node.create_publisher(Path, "/robot7/plan", MAP_QOS)
    plan.publish(path_msg(np.array([[3.0, 4.0], [8.0, 8.0]]), frame_id="map", stamp_s=1.0))
    goal = pub_node.create_publisher(String, "/robot7/goal_status", STATUS_QOS)
    goal.publish(String(data=json.dumps({"goal_xy": [8.0, 8.0], "state": "active"})))

    state = ViewerState()
    viewer = ViewerNode(state, context=ros_node.context)   # robot_ids unset: discovers robot7
    ros_node.executor.add_node(viewer)
    try:
        diag = pub_node.create_publisher(DiagnosticArray, "/relay/diagnostics", 10)
        ok = ros_node.spin_until(lambda: "robot7" in state.robots and state.robots["robot7"].elevation is not None
                                 and state.robots["robot7"].prediction is not None
                                 and state.robots["robot7"].obstacles is not None
                                 and len(state.robots["robot7"].plan) == 2
                                 and state.robots["robot7"].trajectory.shape == (2, 2)
                                 and state.robots["robot7"].goal_state == "active", 20.0)
        assert ok, f"state: {state.snapshot()['robots']}"
        r = state.robots["robot7"]
        assert r.coverage == 0.5 and r.obstacles_source == "working" and r.trajectory.shape == (2, 2)

        status = DiagnosticStatus(hardware_id="robot7->robot8",
                                  values=[KeyValue(key="in_range", value="True"),
                                          KeyValue(key="bytes_sent_estimated", value="77")])
        assert ros_node.spin_until(lambda: (diag.publish(DiagnosticArray(status=[status])) or
                                            bool(state.links)), 10.0)
        assert state.links[0].bytes_sent == 77

        # a map whose data does not fit its size is dropped; the node lives on
        bad = heightmap_to_msg(e, 0.5, 13.0)
        bad.width = 31
        maps.publish(bad)
        maps.publish(heightmap_to_msg(np.full((32, 32), 0.1, np.float32), 0.5, 14.0))
        assert ros_node.spin_until(lambda: r.map_stamp_s == 14.0 or state.robots["robot7"].map_stamp_s == 14.0, 10.0)
        assert state.robots["robot7"].coverage == 1.0
    finally:
        ros_node.executor.remove_node(viewer)
        viewer.destroy_node()


def test_given_robot_ids_and_bad_parameters(ros_node) -> None:
    from rclpy.parameter import Parameter

    state = ViewerState()
    viewer = ViewerNode(state, context=ros_node.context,
                        parameter_overrides=[Parameter("robot_ids", Parameter.Type.STRING_ARRAY, ["a1", "b2"])])
    try:
        assert sorted(state.robots) == ["a1", "b2"]
    finally:
        viewer.destroy_node()
    with pytest.raises(ValueError, match="discovery_period_s"):
        ViewerNode(ViewerState(), context=ros_node.context,
                   parameter_overrides=[Parameter("discovery_period_s", Parameter.Type.DOUBLE, 0.0)])


def test_node_levels_from_diagnostics_and_the_viewers_own(ros_node) -> None:
    from rclpy.parameter import Parameter

    from ctramp_common.qos import DIAGNOSTICS_QOS

    state = ViewerState()
    viewer = ViewerNode(state, context=ros_node.context,
                        parameter_overrides=[Parameter("robot_ids", Parameter.Type.STRING_ARRAY, ["robot7"])])
    ros_node.executor.add_node(viewer)
    try:
        pub = ros_node.node.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="/robot7/elevation_mapping: mapping",
                                  hardware_id="robot7", message="waiting for points")

        def shown() -> dict[str, tuple[str, str]]:
            return {n["name"]: (n["hardware_id"], n["level"]) for n in state.snapshot()["health"]}

        assert ros_node.spin_until(lambda: pub.publish(DiagnosticArray(status=[status])) or
                                   shown().get(status.name) == ("robot7", "WARN"), 10.0), shown()
        # the viewer publishes its own health at 1 Hz and hears it like any other node's
        assert ros_node.spin_until(lambda: shown().get("/viewer: viewer") == ("viewer", "OK"), 10.0), shown()
    finally:
        ros_node.executor.remove_node(viewer)
        viewer.destroy_node()

"""ctramp-viewer's ROS side: subscribes what the page shows and feeds a ViewerState (wiring only).

Per robot (given by ``robot_ids``, else found in the graph every ``discovery_period_s``):
elevation_map and predicted_heightmap (ctramp_msgs/HeightMap), obstacles and
working_obstacles (nav_msgs/OccupancyGrid), trajectory (ctramp_msgs/Trajectory) and plan
(nav_msgs/Path), all latched (reliable + transient_local, so a late viewer gets the last
ones), goal_status (std_msgs/String JSON, reliable + transient_local depth 10 as the
navigator publishes it); globally /clock, /relay/diagnostics and /diagnostics (each node's
level, shown as a badge; the viewer publishes its own there too). A message that does not
convert is dropped and logged (throttled); the node never dies of one.
"""
from __future__ import annotations

import re
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from ctramp_common.conversions import (heightmap_from_msg, occupancy_grid_to_array, stamp_to_s,
                                       trajectory_from_msg)
from ctramp_common.diagnostics import NodeHealth
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.parameters import specs_from_table
from ctramp_common.diagnostics_publisher import DIAGNOSTICS_TOPIC, DiagnosticsPublisher
from ctramp_common.qos import CLOCK_QOS, DIAGNOSTICS_QOS, MAP_QOS, STATUS_QOS, TRAJECTORY_QOS
from ctramp_msgs.msg import HeightMap, Trajectory
from ctramp_viewer.node_health import level_of
from ctramp_viewer.relay_links import links_from_statuses
from ctramp_viewer.state import ViewerState

ROBOT_TOPIC = re.compile(r"^/([A-Za-z][A-Za-z0-9_]*)/(elevation_map|predicted_heightmap|trajectory)$")

_PARAMS: dict[str, tuple[Any, str]] = {
    "robot_ids": (Parameter.Type.STRING_ARRAY, "robots to show, e.g. [robot1, robot2]; unset = every "
                                               "/<id>/elevation_map, predicted_heightmap or trajectory found"),
    "discovery_period_s": (1.0, "[s] graph search for new robots (when robot_ids is unset)"),
    "diagnostics_topic": ("/relay/diagnostics", "relay link figures (diagnostic_msgs/DiagnosticArray)"),
    "clock_topic": ("", "rosgraph_msgs/Clock for sim time and RTF; '' = from the stamps of maps and "
                        "trajectories (the sim's 50 Hz /clock would cost the viewer ~3x the CPU)"),
    "max_path_points": (1000, "trajectories and plans are thinned to this many points for the page"),
}


# what may change while the viewer runs (ros2 param set); the topics and robots are read-only
_RULES: dict[str, dict[str, Any]] = {
    "discovery_period_s": {"dynamic": True, "gt": 0.0},
    "max_path_points": {"dynamic": True, "ge": 2},
}


def _incompatible_qos(event: QoSRequestedIncompatibleQoSInfo) -> None:
    get_logger("viewer").warning(f"a publisher offers incompatible QoS ({event.last_policy_kind}); "
                                 "its messages are not received", throttle_duration_sec=10.0)


# One event handler per subscription (incompatible QoS) instead of rclpy's default two: every
# handler is an entity that each executor wake-up walks through, and the viewer must stay cheap.
_QUIET = {"event_callbacks": SubscriptionEventCallbacks(incompatible_qos=_incompatible_qos,
                                                        use_default_callbacks=False)}


def _grid_geometry(msg: OccupancyGrid) -> tuple[float, tuple[float, float]]:
    """(resolution, origin xy) of a grid: a rolling map's origin moves between messages."""
    return float(msg.info.resolution), (msg.info.origin.position.x, msg.info.origin.position.y)


def _path_xy(msg: Path) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], np.float32).reshape(-1, 2)


class ViewerNode(Node):
    def __init__(self, state: ViewerState | None = None, **kwargs: Any) -> None:
        super().__init__("viewer", **kwargs)
        self.params = declare_parameters(self, specs_from_table(_PARAMS, _RULES), apply=self._apply_parameters)
        p = self.params.values
        self._discovery_timer = None
        self.state = state if state is not None else ViewerState()
        self.state.max_path_points = int(p["max_path_points"])
        self.subscribed: set[str] = set()
        self.stamps_are_clock = not p["clock_topic"]
        if p["clock_topic"]:
            self.create_subscription(ClockMsg, p["clock_topic"],
                                     lambda m: self.state.set_clock(stamp_to_s(m.clock)), CLOCK_QOS, **_QUIET)
        self.create_subscription(DiagnosticArray, p["diagnostics_topic"], self._on_diagnostics, 10, **_QUIET)
        # every node's level for the page's badges, and the viewer's own health
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_health, DIAGNOSTICS_QOS, **_QUIET)
        self.diag = DiagnosticsPublisher(self, "viewer", "viewer", on_report=self._report_health)
        for rid in p["robot_ids"] or []:
            self.add_robot(rid)
        if not p["robot_ids"]:
            # wall-clock timer: it must run when no /clock is published (bags, real robots)
            self._discovery_timer = self.create_timer(p["discovery_period_s"], self.discover,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.discover()

    def _apply_parameters(self, p: dict[str, Any], changed: dict[str, Any]) -> None:
        """A live change (ros2 param set): thinning from the next message, discovery at its new period."""
        self.state.max_path_points = p["max_path_points"]
        if "discovery_period_s" in changed and self._discovery_timer is not None:
            self.destroy_timer(self._discovery_timer)
            self._discovery_timer = self.create_timer(p["discovery_period_s"], self.discover,
                                                      clock=Clock(clock_type=ClockType.STEADY_TIME))

    def discover(self) -> None:
        for name, _types in self.get_topic_names_and_types():
            m = ROBOT_TOPIC.match(name)
            if m and m.group(1) != "world":
                self.add_robot(m.group(1))

    def _guarded(self, what: str, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def callback(msg: Any) -> None:
            try:
                fn(msg)
            except (ValueError, TypeError, IndexError) as exc:
                self.diag.dropped(what)
                self.get_logger().warning(f"dropped {what}: {exc}", throttle_duration_sec=5.0)
        return callback

    def add_robot(self, rid: str) -> None:
        if rid in self.subscribed:
            return
        self.subscribed.add(rid)
        st = self.state
        st.add_robot(rid)

        def on_map(msg: HeightMap) -> None:
            hm = heightmap_from_msg(msg)
            st.set_elevation(rid, hm.elevation, hm.resolution_m, hm.origin_xy_m, hm.stamp_s)
            if self.stamps_are_clock:
                st.set_clock(hm.stamp_s, from_stamps=True)

        def on_trajectory(msg: Trajectory) -> None:
            st.set_trajectory(rid, trajectory_from_msg(msg)[1])
            if self.stamps_are_clock and len(msg.stamps):
                st.set_clock(stamp_to_s(msg.header.stamp), from_stamps=True)

        def on_prediction(msg: HeightMap) -> None:
            hm = heightmap_from_msg(msg)
            st.set_prediction(rid, hm.elevation, hm.confidence, hm.stamp_s, hm.resolution_m, hm.origin_xy_m)

        subs = [
            (HeightMap, "elevation_map", on_map, MAP_QOS),
            (HeightMap, "predicted_heightmap", on_prediction, MAP_QOS),
            (OccupancyGrid, "obstacles", lambda m: st.set_obstacles(rid, occupancy_grid_to_array(m), "mapping",
                                                                    *_grid_geometry(m)), MAP_QOS),
            (OccupancyGrid, "working_obstacles",
             lambda m: st.set_obstacles(rid, occupancy_grid_to_array(m), "working", *_grid_geometry(m)), MAP_QOS),
            (Trajectory, "trajectory", on_trajectory, TRAJECTORY_QOS),
            (Path, "plan", lambda m: st.set_plan(rid, _path_xy(m)), MAP_QOS),
            (String, "goal_status", lambda m: st.set_goal_status(rid, m.data), STATUS_QOS),
        ]
        for msg_type, topic, fn, qos in subs:
            self.create_subscription(msg_type, f"/{rid}/{topic}", self._guarded(f"/{rid}/{topic}", fn), qos, **_QUIET)
        self.get_logger().info(f"showing {rid}")

    def _on_health(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            self.state.set_health(s.name, s.hardware_id, level_of(s.level), s.message)

    def _report_health(self, health: NodeHealth) -> None:
        health.set("robots", len(self.subscribed))
        health.set("nodes_heard", len(self.state.health.to_json()))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        statuses = [(s.hardware_id, {kv.key: kv.value for kv in s.values}) for s in msg.status]
        links = links_from_statuses(statuses)
        if links:
            self.state.set_links(links)

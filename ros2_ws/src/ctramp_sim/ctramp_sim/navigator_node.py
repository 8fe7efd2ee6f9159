"""ctramp-navigator: one robot's waypoint navigator (our move_base), run in /robotN.

Subscribes `odom` (pose in the map frame), its working obstacle map (`obstacles`, and
`working_obstacles` from the inference node, preferred when newer; nav_msgs/OccupancyGrid
100 obstacle / 0 free / -1 unknown) and, when no `waypoints` are given, /world/ground_truth
(ctramp_msgs/HeightMap) to sample num_waypoints in the largest traversable region.
Publishes cmd_vel at control_rate_hz, `plan` (nav_msgs/Path) on every new plan and
`goal_status` (std_msgs/String, JSON: goal_index, goal_xy, state active|recovering|reached|
skipped|finished|waiting, reason, counts) on every event and once a second. JSON in a String,
because no standard message carries a waypoint goal's index, position and skip reason without
an action server, and the topic CLI and recorder read it as is. Zero cmd_vel on shutdown.

    ctramp-navigator --ros-args -r __ns:=/robot1 -p waypoints:="[5.0, 5.0, 20.0, 8.0]"
"""
from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ctramp_mapping.ros_conversions import (MAP_QOS, SENSOR_QOS, heightmap_from_msg,
                                            occupancy_grid_to_array, stamp_to_s)
from ctramp_msgs.msg import HeightMap
from ctramp_sim.costmap import CostmapConfig
from ctramp_sim.navigator import NavigatorConfig, Navigator, NavState
from ctramp_sim.pure_pursuit import PurePursuitConfig
from ctramp_mapping.node_runtime import run_node

STATUS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

# name -> (default, description)
_PARAMS: dict[str, tuple[Any, str]] = {
    "control_rate_hz": (10.0, "[Hz] cmd_vel rate"),
    "odom_topic": ("odom", "nav_msgs/Odometry, pose in the map frame"),
    "map_topic": ("obstacles", "nav_msgs/OccupancyGrid obstacle layer (100/0/-1)"),
    "working_map_topic": ("working_obstacles", "same type, preferred when newer; '' = off"),
    "ground_truth_topic": ("/world/ground_truth", "ctramp_msgs/HeightMap used to sample waypoints"),
    "frame_id": ("map", "frame of plan and waypoints"),
    "waypoints": ([], "flat [x1, y1, x2, y2, ...] in metres (floats or ints); [] = sample them"),
    "num_waypoints": (3, "waypoints sampled when none are given"),
    "waypoint_min_sep_m": (5.0, "[m] minimum spacing of sampled waypoints (halved until they fit)"),
    "seed": (0, "seed of the waypoint sampler"),
    "loop": (False, "restart at the first waypoint after the last"),
    "odom_timeout_s": (1.0, "[s] stop when the newest odometry is older than this"),
    "goal_tolerance_m": (0.5, "[m] a waypoint is reached within this distance"),
    "robot_radius_m": (0.3, "[m] obstacle inflation: lethal band"),
    "inflation_radius_m": (1.0, "[m] soft cost falls to zero at this obstacle distance"),
    "border_wall_m": (0.25, "[m] virtual obstacle along the map edge (no terrain beyond it; 0 = none)"),
    "unknown_is_obstacle": (False, "plan pessimistically through unknown cells"),
    "lookahead_m": (0.9, "[m] pure-pursuit lookahead"),
    "cruise_speed_mps": (1.0, "[m/s] forward speed on straight stretches"),
    "max_speed_mps": (2.0, "[m/s] hard speed limit (Jackal top speed)"),
    "max_yaw_rate_rps": (2.0, "[rad/s] yaw-rate limit"),
    "replan_period_s": (5.0, "[s] periodic replanning"),
    "stuck_timeout_s": (6.0, "[s] no progress for this long starts a recovery"),
    "max_recoveries_per_goal": (3, "recoveries before a goal is skipped"),
    "max_plan_failures": (2, "consecutive 'no path' answers before a goal is skipped"),
    "goal_timeout_s": (0.0, "[s] per-goal time limit, 0 = none"),
}


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class NavigatorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("navigator", **kwargs)
        p = {}
        for name, (default, desc) in _PARAMS.items():
            # an empty-list default has no type: let waypoints take any array (int or float)
            descriptor = ParameterDescriptor(description=desc, dynamic_typing=default == [])
            p[name] = self.declare_parameter(name, default, descriptor).value
        self.p = p
        self.nav = Navigator(self._config(p))  # raises ValueError naming the bad field
        if not p["control_rate_hz"] > 0.0 or not p["odom_timeout_s"] > 0.0:
            raise ValueError("control_rate_hz and odom_timeout_s must be > 0")
        raw = p["waypoints"] or []
        if isinstance(raw, (str, bytes)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
            raise ValueError(f"waypoints must be a flat list of numbers, got {raw!r}")
        wp = np.asarray(list(raw), np.float64)
        if len(wp) % 2 or not np.isfinite(wp).all():
            raise ValueError(f"waypoints must be a flat list of finite x, y pairs, got {len(wp)} values")
        if not len(wp) and (p["num_waypoints"] < 1 or not p["ground_truth_topic"]):
            raise ValueError("no waypoints: set 'waypoints' or num_waypoints >= 1 and ground_truth_topic")
        self.bad_input = 0
        self.pose: tuple[float, float, float] | None = None
        self.pose_t = -math.inf
        self.maps: dict[str, tuple[float, OccupancyGrid]] = {}
        self.map_in_use: tuple[str, float] | None = None
        self.published_plans = -1
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", 10)
        self.plan_pub = self.create_publisher(Path, "plan", MAP_QOS)
        self.status_pub = self.create_publisher(String, "goal_status", STATUS_QOS)
        self.create_subscription(Odometry, p["odom_topic"], self._on_odom, SENSOR_QOS)
        self.create_subscription(OccupancyGrid, p["map_topic"],
                                 lambda m: self._on_map("obstacles", m), MAP_QOS)
        if p["working_map_topic"]:
            self.create_subscription(OccupancyGrid, p["working_map_topic"],
                                     lambda m: self._on_map("working", m), MAP_QOS)
        self.gt_sub = None
        if len(wp):
            self.nav.set_waypoints(wp.reshape(-1, 2))
        else:
            self.gt_sub = self.create_subscription(HeightMap, p["ground_truth_topic"],
                                                   self._on_ground_truth, MAP_QOS)
        self.create_timer(1.0 / p["control_rate_hz"], self._on_control)
        self.create_timer(1.0, lambda: self._publish_status(None))
        self.get_logger().info(f"navigator up: {len(wp) // 2} waypoints given, map "
                               f"'{p['map_topic']}' / '{p['working_map_topic']}'")

    @staticmethod
    def _config(p: dict[str, Any]) -> NavigatorConfig:
        return NavigatorConfig(
            costmap=CostmapConfig(robot_radius_m=p["robot_radius_m"],
                                  inflation_radius_m=p["inflation_radius_m"],
                                  border_wall_m=p["border_wall_m"],
                                  unknown_is_obstacle=p["unknown_is_obstacle"]),
            follower=PurePursuitConfig(lookahead_m=p["lookahead_m"],
                                       cruise_speed_mps=p["cruise_speed_mps"],
                                       max_speed_mps=p["max_speed_mps"],
                                       max_yaw_rate_rps=p["max_yaw_rate_rps"]),
            goal_tolerance_m=p["goal_tolerance_m"], replan_period_s=p["replan_period_s"],
            stuck_timeout_s=p["stuck_timeout_s"],
            max_recoveries_per_goal=p["max_recoveries_per_goal"],
            max_plan_failures=p["max_plan_failures"], goal_timeout_s=p["goal_timeout_s"],
            loop=p["loop"], control_period_s=1.0 / max(p["control_rate_hz"], 1e-3))

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, text: str) -> None:
        self.bad_input += 1
        self.get_logger().warning(f"{text} (bad inputs so far: {self.bad_input})",
                                  throttle_duration_sec=5.0)

    # ------------------------------------------------------------ callbacks
    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        vals = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in vals) or (q.x, q.y, q.z, q.w) == (0, 0, 0, 0):
            self._warn("odometry with a non-finite pose or zero quaternion ignored")
            return
        self.pose = (p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self.pose_t = self._now_s()

    def _on_map(self, which: str, msg: OccupancyGrid) -> None:
        if msg.info.resolution <= 0.0 or msg.info.width * msg.info.height != len(msg.data):
            self._warn(f"{which} map ignored: resolution {msg.info.resolution}, "
                       f"{msg.info.width}x{msg.info.height} cells but {len(msg.data)} values")
            return
        self.maps[which] = (stamp_to_s(msg.header.stamp), msg)
        # the working map (robot map + predictions) wins when it is at least as new
        name = max(self.maps, key=lambda k: (self.maps[k][0], k == "working"))
        stamp, chosen = self.maps[name]
        if self.map_in_use == (name, stamp) and chosen is not msg:
            return
        self.map_in_use = (name, stamp)
        o = chosen.info.origin.position
        self.nav.update_map(occupancy_grid_to_array(chosen), chosen.info.resolution, (o.x, o.y))

    def _on_ground_truth(self, msg: HeightMap) -> None:
        from ctramp_sim.terrain import Terrain
        from ctramp_sim.traversability import largest_traversable_region, sample_points
        try:
            hm = heightmap_from_msg(msg)
        except ValueError as exc:
            self._warn(f"ground truth ignored: {exc}")
            return
        h = hm.elevation
        if not np.isfinite(h).any():
            self._warn("ground truth ignored: no finite height")
            return
        h = np.where(np.isfinite(h), h, np.nanmin(h)).astype(np.float32)
        region = largest_traversable_region(Terrain.from_heights(h, hm.resolution_m))
        rng = np.random.default_rng(self.p["seed"])
        sep = float(self.p["waypoint_min_sep_m"])
        while True:
            try:
                xy = sample_points(region, self.p["num_waypoints"], sep, rng, hm.resolution_m)
                break
            except ValueError:
                if sep < hm.resolution_m:
                    self._warn("ground truth has no traversable region to sample waypoints in")
                    return
                sep *= 0.5
        xy = xy + np.asarray(hm.origin_xy_m)
        self.nav.set_waypoints(xy)
        self.destroy_subscription(self.gt_sub)
        self.gt_sub = None
        self.get_logger().info(f"sampled waypoints (seed {self.p['seed']}): "
                               f"{np.round(xy, 2).tolist()}")
        self._publish_status(None)

    def _on_control(self) -> None:
        now = self._now_s()
        if self.pose is None or now - self.pose_t > self.p["odom_timeout_s"]:
            self.cmd_pub.publish(Twist())
            return
        v, w = self.nav.compute_cmd(*self.pose, now)
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = float(v), float(w)
        self.cmd_pub.publish(cmd)
        for ev in self.nav.pop_events():
            self._publish_status(ev)
        plans = self.nav.stats["plans"]
        if plans != self.published_plans and self.nav.path is not None:
            self.published_plans = plans
            self._publish_plan(self.nav.path)

    # --------------------------------------------------------------- output
    def _publish_plan(self, path_xy: np.ndarray) -> None:
        msg = Path()
        msg.header.frame_id = self.p["frame_id"]
        msg.header.stamp = self.get_clock().now().to_msg()
        heading = np.arctan2(np.diff(path_xy[:, 1], append=path_xy[-1, 1]),
                             np.diff(path_xy[:, 0], append=path_xy[-1, 0]))
        if len(path_xy) > 1:
            heading[-1] = heading[-2]
        for (x, y), a in zip(path_xy.tolist(), heading.tolist()):
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = x, y
            ps.pose.orientation.z, ps.pose.orientation.w = math.sin(a / 2), math.cos(a / 2)
            msg.poses.append(ps)
        self.plan_pub.publish(msg)

    def _publish_status(self, ev) -> None:
        nav = self.nav
        if ev is not None:
            state = {"goal_reached": "reached", "goal_skipped": "skipped"}.get(ev.kind, ev.kind)
            idx, goal, reason = ev.goal_index, list(ev.goal_xy), ev.reason
        else:
            state = nav.state.value
            if nav.state is NavState.IDLE and self.gt_sub is not None:
                state = "waiting"  # for the ground truth to sample waypoints
            elif nav.state is NavState.ACTIVE and (self.pose is None or not self.maps):
                state = "waiting"  # for odometry or a map
            g = nav.goal_xy
            idx, goal, reason = nav.goal_index, (list(g) if g else None), ""
        st = nav.stats
        body = {"goal_index": idx, "goal_xy": goal, "state": state, "reason": reason,
                "num_waypoints": len(nav.waypoints), "reached": st["reached"],
                "skipped": st["skipped"], "recoveries": st["recoveries"],
                "map": self.map_in_use[0] if self.map_in_use else None,
                "stamp_s": round(self._now_s(), 3)}
        self.status_pub.publish(String(data=json.dumps(body)))

    def on_shutdown(self) -> None:
        """Stop the robot: a final zero cmd_vel, waited for so the reliable sample gets out."""
        self.cmd_pub.publish(Twist())
        self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))
        self.get_logger().info(f"navigator stopping: {self.nav.stats}")


def main(args: list[str] | None = None) -> int:
    return run_node(NavigatorNode, "ctramp-navigator", args)

if __name__ == "__main__":
    sys.exit(main())

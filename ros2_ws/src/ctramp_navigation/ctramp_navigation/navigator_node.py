"""ctramp-navigator: one robot's waypoint navigator (our move_base), run in /robotN.

Subscribes `odom` (pose in the map frame), its own obstacle map (`obstacles`; and
`working_obstacles` from the inference node, preferred when newer, until a prediction arrives;
nav_msgs/OccupancyGrid 100 obstacle / 0 free / -1 unknown), `predicted_heightmap` (the
inference node's prediction with confidence, planned per docs/interfaces.md "Planning with
predictions": observed cells win; one made before the prediction in use is ignored) and, when
no `waypoints` are given, /world/ground_truth (ctramp_msgs/HeightMap) to sample num_waypoints
in the largest traversable region. task: waypoints (the route once), patrol (a new route after
each, so the robot keeps moving), explore (frontiers of the working map, ctramp_navigation.
exploration; ends with state finished, reason no_reachable_frontier, when none is left).
Crash recovery: with checkpoint_dir set, the progress (route, goal index, counters) is
checkpointed (ctramp_navigation.progress_checkpoint) and a restarted navigator goes on with the
goal it was driving to instead of starting its route again.
A goal outside the map or inside an observed obstacle is skipped with a warning.
Publishes cmd_vel at control_rate_hz, `plan` (nav_msgs/Path) on every new plan and
`goal_status` (std_msgs/String, JSON: goal_index, goal_xy, state active|recovering|reached|
skipped|finished|waiting, reason, counts) on every event and once a second. JSON in a String,
because no standard message carries a waypoint goal's index, position and skip reason without
an action server, and the topic CLI and recorder read it as is. Zero cmd_vel on shutdown.
Health on /diagnostics at 1 Hz (inputs, drops by reason, goal and checkpoint state).

    ctramp-navigator --ros-args -r __ns:=/robot1 -p waypoints:="[5.0, 5.0, 20.0, 8.0]"
"""
from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from ctramp_common.atomic_file import CheckpointError
from ctramp_common.conversions import heightmap_from_msg, occupancy_grid_to_array, path_msg, stamp_to_s
from ctramp_common.diagnostics import OK, WARN, NodeHealth
from ctramp_common.diagnostics_publisher import DiagnosticsPublisher
from ctramp_common.live_parameters import declare_parameters
from ctramp_common.node_runtime import run_node
from ctramp_common.parameters import specs_from_table
from ctramp_common.qos import MAP_QOS, SENSOR_QOS, STATUS_QOS
from ctramp_common.transforms import quat_to_yaw
from ctramp_msgs.msg import HeightMap
from ctramp_navigation.exploration import Explorer
from ctramp_navigation.map_inputs import ahead_of_clock, grid_problem, status_body
from ctramp_navigation.navigator import Navigator, NavState
from ctramp_navigation.navigator_params import (PARAMETERS, RULES, explorer_config, given_waypoints,
                                                navigator_config, sample_waypoints)
from ctramp_navigation.progress_checkpoint import NavProgress, ProgressCheckpointer, apply_progress, capture_progress


# /diagnostics levels: [s] of node clock since the newest message, WARN then ERROR
ODOM_LATE_S, ODOM_STOPPED_S = 1.0, 5.0
MAP_LATE_S, MAP_STOPPED_S = 5.0, 30.0


class NavigatorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("navigator", **kwargs)
        self.params = declare_parameters(self, specs_from_table(PARAMETERS, RULES), apply=self._apply_parameters)
        self.p = p = self.params.values   # kept current by every accepted ros2 param set
        self.robot_id = p["robot_id"] or self.get_namespace().strip("/").replace("/", "_") or "robot"
        self.checkpoints = ProgressCheckpointer(p["checkpoint_dir"], self.robot_id) if p["checkpoint_dir"] else None
        self.nav = Navigator(navigator_config(p))  # raises ValueError naming the bad field
        ex_cfg = explorer_config(p)
        self.explorer = Explorer(self.nav, ex_cfg) if ex_cfg is not None else None
        self.routes = 0
        self.gt = None
        wp = given_waypoints(p) if self.explorer is None else np.zeros((0, 2))
        self.bad_input = 0
        self.pose: tuple[float, float, float] | None = None
        self.pose_t = -math.inf
        self.maps: dict[str, tuple[float, OccupancyGrid]] = {}
        self.map_in_use: tuple[str, float] | None = None
        self.published_plans = -1
        self.diag = DiagnosticsPublisher(self, "navigation", self.robot_id, on_report=self._report_health)
        self.diag.add_input("odom", ODOM_LATE_S, ODOM_STOPPED_S)
        self.diag.add_input(p["map_topic"], MAP_LATE_S, MAP_STOPPED_S)
        self._checkpoint_state: tuple[str, int] = ("off", OK)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", 10)
        self.plan_pub = self.create_publisher(Path, "plan", MAP_QOS)
        self.status_pub = self.create_publisher(String, "goal_status", STATUS_QOS)
        self.create_subscription(Odometry, p["odom_topic"], self._on_odom, SENSOR_QOS)
        self.create_subscription(OccupancyGrid, p["map_topic"],
                                 lambda m: self._on_map("obstacles", m), MAP_QOS)
        if p["working_map_topic"]:
            self.create_subscription(OccupancyGrid, p["working_map_topic"],
                                     lambda m: self._on_map("working", m), MAP_QOS)
        self.prediction_stamp: float | None = None
        if p["prediction_topic"]:
            self.create_subscription(HeightMap, p["prediction_topic"], self._on_prediction, MAP_QOS)
        self.gt_sub = None
        if self.explorer is None and len(wp):
            self.nav.set_waypoints(wp)
        restored = self._restore_progress(wp)
        if self.explorer is None and not len(wp) and (not restored or p["task"] == "patrol"):
            # a restored sampled route goes on as it was; patrol still needs the ground truth for the next
            self.gt_sub = self.create_subscription(HeightMap, p["ground_truth_topic"],
                                                   self._on_ground_truth, MAP_QOS)
        self._route_restored = restored
        if self.checkpoints is not None:
            self.create_timer(p["checkpoint_period_s"], self.save_checkpoint)
        self._control_timer = self.create_timer(1.0 / p["control_rate_hz"], self._on_control)
        self.create_timer(1.0, lambda: self._publish_status(None))
        self.get_logger().info(f"navigator up: {len(wp)} waypoints given, map "
                               f"'{p['map_topic']}' / '{p['working_map_topic']}'")

    def _apply_parameters(self, p: dict[str, Any], changed: dict[str, Any]) -> None:
        """A live change: the navigator takes its new config at once (ValueError naming a bad field)."""
        self.nav.reconfigure(navigator_config(p))
        if "control_rate_hz" in changed:
            self.destroy_timer(self._control_timer)
            self._control_timer = self.create_timer(1.0 / p["control_rate_hz"], self._on_control)
        self.get_logger().info(f"parameters set: {changed}")

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, text: str, reason: str = "bad input") -> None:
        self.bad_input += 1
        self.diag.dropped(reason)
        self.get_logger().warning(f"{text} (bad inputs so far: {self.bad_input})",
                                  throttle_duration_sec=5.0)

    # ------------------------------------------------------------ callbacks
    def _on_odom(self, msg: Odometry) -> None:
        self.diag.received("odom")
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        vals = (p.x, p.y, q.x, q.y, q.z, q.w)
        if not all(math.isfinite(v) for v in vals) or (q.x, q.y, q.z, q.w) == (0, 0, 0, 0):
            self._warn("odometry with a non-finite pose or zero quaternion ignored", "odom")
            return
        self.pose = (p.x, p.y, quat_to_yaw((q.x, q.y, q.z, q.w)))
        self.pose_t = self._now_s()

    def _map_problem(self, msg: OccupancyGrid) -> str:
        info, o = msg.info, msg.info.origin.position
        now = self._now_s() or max((held[0] for held in self.maps.values()), default=0.0)  # 0: no /clock yet
        return grid_problem(info.resolution, (o.x, o.y), info.width, info.height, msg.data, msg.header.frame_id,
                            self.p["frame_id"], stamp_to_s(msg.header.stamp), now)

    def _forget_future_inputs(self) -> None:
        """Drop held maps and the prediction stamped far ahead of the clock (taken before it ran)."""
        now = self._now_s()
        for which in [k for k, (stamp, _) in self.maps.items() if ahead_of_clock(stamp, now)]:
            self._warn(f"held {which} map stamped {self.maps.pop(which)[0]:.3f} s, ahead of the clock "
                       f"({now:.3f} s): forgotten", "future input")
            if self.map_in_use and self.map_in_use[0] == which:
                self.map_in_use = None
        if ahead_of_clock(self.prediction_stamp, now):
            self._warn(f"prediction in use stamped {self.prediction_stamp:.3f} s, ahead of the clock: forgotten",
                       "future input")
            self.nav.clear_prediction()
            self.prediction_stamp = None

    def _on_map(self, which: str, msg: OccupancyGrid) -> None:
        self.diag.received(self.p["map_topic"] if which == "obstacles" else self.p["working_map_topic"])
        self._forget_future_inputs()
        problem = self._map_problem(msg)
        held = self.maps.get(which)
        if not problem and held is not None and stamp_to_s(msg.header.stamp) < held[0]:
            problem = f"stamp {stamp_to_s(msg.header.stamp):.3f} s is older than the held map's ({held[0]:.3f} s)"
        if problem:
            self._warn(f"{which} map ignored: {problem}", f"{which} map")
            return
        self.maps[which] = (stamp_to_s(msg.header.stamp), msg)
        if self.prediction_stamp is not None:
            name = "obstacles"  # the prediction carries the predicted cells; observed cells from here
            if name not in self.maps:
                return
        else:  # the working map (robot map + predictions) wins when it is at least as new
            name = max(self.maps, key=lambda k: (self.maps[k][0], k == "working"))
        stamp, chosen = self.maps[name]
        if self.map_in_use == (name, stamp) and chosen is not msg:
            return
        self.map_in_use = (name, stamp)
        o = chosen.info.origin.position
        self.nav.update_map(occupancy_grid_to_array(chosen), chosen.info.resolution, (o.x, o.y))

    def _on_prediction(self, msg: HeightMap) -> None:
        self.diag.received(self.p["prediction_topic"])
        try:
            hm = heightmap_from_msg(msg)
            if hm.confidence is None:
                raise ValueError("it has no confidence layer")
            self._forget_future_inputs()
            if ahead_of_clock(hm.stamp_s, self._now_s()):
                raise ValueError(f"stamp {hm.stamp_s:.3f} s is ahead of the clock ({self._now_s():.3f} s)")
            if "obstacles" not in self.maps:
                return  # nothing observed yet to put it under; the next prediction will do
            if self.map_in_use and self.map_in_use[0] != "obstacles":
                self._use_own_map()
            if not self.nav.update_prediction(hm.elevation, hm.confidence, hm.stamp_s, hm.origin_xy_m):
                self.get_logger().warning(
                    f"prediction stamped {hm.stamp_s:.2f} s ignored: made for a map version already "
                    f"superseded (prediction in use: {self.prediction_stamp:.2f} s)", throttle_duration_sec=5.0)
                return
        except ValueError as exc:
            self._warn(f"prediction ignored: {exc}", "prediction")
            return
        self.prediction_stamp = hm.stamp_s

    def _use_own_map(self) -> None:
        stamp, own = self.maps["obstacles"]
        self.map_in_use = ("obstacles", stamp)
        o = own.info.origin.position
        self.nav.update_map(occupancy_grid_to_array(own), own.info.resolution, (o.x, o.y))

    def _on_ground_truth(self, msg: HeightMap) -> None:
        try:
            hm = heightmap_from_msg(msg)
        except ValueError as exc:
            self._warn(f"ground truth ignored: {exc}", "ground truth")
            return
        if (msg.header.frame_id != self.p["frame_id"] or not np.isfinite([*hm.origin_xy_m, hm.resolution_m]).all()
                or hm.resolution_m <= 0):
            self._warn(f"ground truth ignored: frame '{msg.header.frame_id}' (expected '{self.p['frame_id']}'), "
                       f"origin {hm.origin_xy_m}, resolution {hm.resolution_m}", "ground truth")
            return
        self.gt = hm
        if self._route_restored:
            self._route_restored = False  # the restored route goes on; this ground truth samples the next
        elif not self._new_route():
            return
        self.destroy_subscription(self.gt_sub)
        self.gt_sub = None
        self._publish_status(None)

    def _new_route(self) -> bool:
        """Sample the next route from the ground truth (route k uses seed + 1000 k)."""
        hm, seed = self.gt, self.p["seed"] + 1000 * self.routes
        try:
            xy = sample_waypoints(hm.elevation, hm.resolution_m, hm.origin_xy_m, self.p["num_waypoints"],
                                  self.p["waypoint_min_sep_m"], seed)
            self.nav.set_waypoints(xy)
        except ValueError as exc:
            self._warn(f"ground truth ignored: {exc}", "ground truth")
            return False
        self.routes += 1
        self.get_logger().info(f"sampled waypoints, route {self.routes} (seed {seed}): {np.round(xy, 2).tolist()}")
        return True

    def _on_control(self) -> None:
        now = self._now_s()
        if self.pose is None or now - self.pose_t > self.p["odom_timeout_s"]:
            self.cmd_pub.publish(Twist())
            return
        if self.explorer is not None:
            goal = self.explorer.update(self.pose[0], self.pose[1], now)
            if goal is not None:
                self.get_logger().info(f"frontier goal {np.round(goal.goal_xy, 2).tolist()}: "
                                       f"information {goal.information:.0f}, path {goal.path_length_m:.1f} m")
        v, w = self.nav.compute_cmd(*self.pose, now)
        cmd = Twist()
        cmd.linear.x, cmd.angular.z = float(v), float(w)
        self.cmd_pub.publish(cmd)
        events = self.nav.pop_events() if self.explorer is None else self.explorer.pop_events()
        for ev in events:
            if ev.reason in ("outside_map", "in_obstacle"):
                self.get_logger().warning(f"goal {np.round(ev.goal_xy, 2).tolist()} skipped: {ev.reason}",
                                          throttle_duration_sec=5.0)   # a bad route skips goals in bursts
            self._publish_status(ev)
        if self.p["task"] == "patrol" and self.gt is not None and self.nav.state is NavState.FINISHED:
            self._new_route()
        if events:
            self.save_checkpoint()
        plans = self.nav.stats["plans"]
        if plans != self.published_plans and self.nav.path is not None:
            self.published_plans = plans
            self.plan_pub.publish(path_msg(self.nav.path, frame_id=self.p["frame_id"],
                                              stamp_s=self._now_s()))

    # --------------------------------------------------------------- output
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
            if self.explorer is not None and self.explorer.done:
                state, reason = "finished", self.explorer.reason
        body = status_body(state, idx, goal, reason, nav.stats, len(nav.waypoints),
                           self.map_in_use[0] if self.map_in_use else None, self.p["task"],
                           self.prediction_stamp is not None,
                           self.explorer.reached if self.explorer else None, self._now_s())
        self.status_pub.publish(String(data=json.dumps(body)))

    def _report_health(self, health: NodeHealth) -> None:
        nav = self.nav
        health.set("goal.state", nav.state.value)
        health.set("goal.index", nav.goal_index)
        health.set("map_in_use", self.map_in_use[0] if self.map_in_use else "none")
        health.set("prediction_in_use", self.prediction_stamp is not None)
        for key, value in nav.stats.items():
            health.set(f"nav.{key}", value)
        state, level = self._checkpoint_state
        if state == "off" and self.checkpoints is not None:
            state = "none to restore"
        health.set("checkpoint", state, level, f"checkpoint: {state}")
        if self.checkpoints is not None:
            health.set("checkpoint.path", str(self.checkpoints.path))
            health.set("checkpoint.saves", self.checkpoints.saves)

    # ------------------------------------------------------- crash recovery
    def _progress(self) -> NavProgress:
        return capture_progress(self.robot_id, self.p["task"], self.nav, self.explorer, self.routes)

    def _restore_progress(self, given: np.ndarray) -> bool:
        if self.checkpoints is None:
            return False
        try:
            progress = self.checkpoints.restore(self.p["task"], given)
            if progress is None:
                return False
            apply_progress(progress, self.nav, self.explorer)
        except (CheckpointError, ValueError) as exc:
            self.get_logger().warning(f"navigator checkpoint refused, starting the route afresh: {exc}")
            self._checkpoint_state = (f"refused ({exc}), route started afresh", WARN)
            return False
        self.routes = progress.routes
        self._checkpoint_state = ("restored", OK)
        self.get_logger().info(f"restored {self.checkpoints.path}: goal {progress.goal_index + 1} of "
                               f"{len(progress.waypoints)}, {progress.stats['reached']} reached, route {progress.routes}")
        return bool(len(progress.waypoints)) or self.explorer is not None

    def save_checkpoint(self) -> None:
        if self.checkpoints is None:
            return
        try:
            if self.checkpoints.save_if_changed(self._progress()):
                self._checkpoint_state = ("saved", OK)
        except OSError as exc:
            self._checkpoint_state = (f"cannot write: {exc}", WARN)
            self.get_logger().warning(f"could not write {self.checkpoints.path}: {exc}", throttle_duration_sec=30.0)

    def on_shutdown(self) -> None:
        """Stop the robot: a final zero cmd_vel, waited for so the reliable sample gets out."""
        self.save_checkpoint()
        self.cmd_pub.publish(Twist())
        self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))
        self.get_logger().info(f"navigator stopping: {self.nav.stats}")


def main(args: list[str] | None = None) -> int:
    return run_node(NavigatorNode, "ctramp-navigator", args)


if __name__ == "__main__":
    sys.exit(main())

"""The navigator node's parameters (name -> default, description), which may change live (RULES), and
what they build.

Plain Python (no rclpy): the node declares PARAMETERS and calls these; every check raises
ValueError naming the parameter (run_node turns it into exit code 2).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ctramp_navigation.costmap import CostmapConfig
from ctramp_navigation.exploration import ExplorerConfig
from ctramp_navigation.frontiers import SCORINGS, FrontierConfig
from ctramp_navigation.navigator import NavigatorConfig
from ctramp_navigation.pure_pursuit import PurePursuitConfig
from ctramp_navigation.traversability import HeightField, largest_traversable_region, sample_points

# name -> (default, description)
PARAMETERS: dict[str, tuple[Any, str]] = {
    # duplicate-code: a parameter table (name: (default, description)), data not logic
    "control_rate_hz": (10.0, "[Hz] cmd_vel rate"),
    "odom_topic": ("odom", "nav_msgs/Odometry, pose in the map frame"),
    "map_topic": ("obstacles", "nav_msgs/OccupancyGrid obstacle layer (100/0/-1)"),
    "working_map_topic": ("working_obstacles", "same type, preferred when newer (unused once a prediction "
                          "arrives on prediction_topic); '' = off"),
    "prediction_topic": ("predicted_heightmap", "ctramp_msgs/HeightMap with confidence: unobserved cells "
                         "planned by the prediction (docs/interfaces.md 'Planning with predictions'); '' = off"),
    "task": ("waypoints", "waypoints: drive the route once | patrol: sample a new route after each one "
             "(keeps moving) | explore: frontier exploration of the working map"),
    "frontier_scoring": ("information", "explore: information (prediction-discounted information per metre; "
                         "nearest frontier without a prediction) | nearest"),
    "sensor_range_m": (6.0, "[m] explore: a frontier's information is counted within this distance"),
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
    "unknown_cost": (-1.0, "extra soft cost of an unknown cell (x step length; 0 = optimistic); predicted free "
                     "cells pay it times (1 - confidence), so > 0 makes the planner prefer where a peer drove; "
                     "< 0 = the task's default (TASK_UNKNOWN_COST: 2.0 for waypoints and patrol, 0.0 for explore); "
                     "above 10 use unknown_is_obstacle"),
    "lookahead_m": (0.9, "[m] pure-pursuit lookahead"),
    "cruise_speed_mps": (1.0, "[m/s] forward speed on straight stretches"),
    "max_speed_mps": (2.0, "[m/s] hard speed limit (Jackal top speed)"),
    "max_yaw_rate_rps": (2.0, "[rad/s] yaw-rate limit"),
    "replan_period_s": (5.0, "[s] periodic replanning"),
    "stuck_timeout_s": (6.0, "[s] no progress for this long starts a recovery"),
    "max_recoveries_per_goal": (3, "recoveries before a goal is skipped"),
    "max_plan_failures": (2, "consecutive 'no path' answers before a goal is skipped"),
    "goal_timeout_s": (0.0, "[s] per-goal time limit, 0 = none"),
    "robot_id": ("", "robot id naming the checkpoint file; '' = the node's namespace (robot1 in /robot1)"),
    "checkpoint_dir": ("", "directory of the progress checkpoint (<robot_id>.navigator.json: route, goal "
                       "index, counters), restored at start and written on every goal event, every "
                       "checkpoint_period_s and at shutdown; '' = off (run_stack.py sets its run directory)"),
    "checkpoint_period_s": (5.0, "[s] period of checkpoint writes while the progress changes (> 0)"),
}


# The unknown-cell cost each task plans with when the parameter is left < 0. Measured on unseen
# environments (README "Do predictions help the robots?", results/navigation): with 2, predicted free
# cells pull goal-reaching routes onto the peer's path (+26-34 % in median time to goal); exploration
# wants to enter the unknown, and there 0 (optimistic) is faster, with or without a prediction.
TASK_UNKNOWN_COST: dict[str, float] = {"waypoints": 2.0, "patrol": 2.0, "explore": 0.0}


def task_unknown_cost(task: str, unknown_cost: float) -> float:
    """The unknown_cost to plan with: the parameter when >= 0, else the task's default."""
    if not np.isfinite(unknown_cost):
        raise ValueError(f"unknown_cost must be a finite number, got {unknown_cost}")
    if unknown_cost >= 0.0:
        return float(unknown_cost)
    if task not in TASK_UNKNOWN_COST:
        raise ValueError(f"task must be one of {tuple(TASK_UNKNOWN_COST)}, got {task!r}")
    return TASK_UNKNOWN_COST[task]


def navigator_config(p: dict[str, Any]) -> NavigatorConfig:
    if not p["control_rate_hz"] > 0.0 or not p["odom_timeout_s"] > 0.0:
        raise ValueError("control_rate_hz and odom_timeout_s must be > 0")
    return NavigatorConfig(
        costmap=CostmapConfig(robot_radius_m=p["robot_radius_m"],
                              inflation_radius_m=p["inflation_radius_m"],
                              border_wall_m=p["border_wall_m"],
                              unknown_is_obstacle=p["unknown_is_obstacle"],
                              unknown_cost=task_unknown_cost(p["task"], p["unknown_cost"])),
        follower=PurePursuitConfig(lookahead_m=p["lookahead_m"],
                                   cruise_speed_mps=p["cruise_speed_mps"],
                                   max_speed_mps=p["max_speed_mps"],
                                   max_yaw_rate_rps=p["max_yaw_rate_rps"]),
        goal_tolerance_m=p["goal_tolerance_m"], replan_period_s=p["replan_period_s"],
        stuck_timeout_s=p["stuck_timeout_s"],
        max_recoveries_per_goal=p["max_recoveries_per_goal"],
        max_plan_failures=p["max_plan_failures"], goal_timeout_s=p["goal_timeout_s"],
        loop=p["loop"], control_period_s=1.0 / max(p["control_rate_hz"], 1e-3))


TASKS = tuple(TASK_UNKNOWN_COST)

_LIVE = {"dynamic": True}
# what may change while the navigator runs (ros2 param set: costs, speeds, limits) and the values each
# parameter takes; the rest is read-only. Cross-field rules (inflation >= robot radius) are
# navigator_config's.
RULES: dict[str, dict[str, Any]] = {
    "control_rate_hz": {**_LIVE, "gt": 0.0, "le": 100.0},
    "task": {"choices": TASKS},
    "frontier_scoring": {"choices": SCORINGS},
    "sensor_range_m": {"gt": 0.0},
    "num_waypoints": {"ge": 0},
    "waypoint_min_sep_m": {"ge": 0.0},
    "loop": _LIVE,
    "odom_timeout_s": {**_LIVE, "gt": 0.0},
    "goal_tolerance_m": {**_LIVE, "gt": 0.0},
    "robot_radius_m": {**_LIVE, "ge": 0.0},
    "inflation_radius_m": {**_LIVE, "ge": 0.0},
    "border_wall_m": {**_LIVE, "ge": 0.0},
    "unknown_is_obstacle": _LIVE,
    "unknown_cost": {**_LIVE, "le": 10.0},
    "lookahead_m": {**_LIVE, "gt": 0.0},
    "cruise_speed_mps": {**_LIVE, "gt": 0.0},
    "max_speed_mps": {**_LIVE, "gt": 0.0},
    "max_yaw_rate_rps": {**_LIVE, "gt": 0.0},
    "replan_period_s": {**_LIVE, "gt": 0.0},
    "stuck_timeout_s": {**_LIVE, "gt": 0.0},
    "max_recoveries_per_goal": {**_LIVE, "ge": 0},
    "max_plan_failures": {**_LIVE, "ge": 1},
    "goal_timeout_s": {**_LIVE, "ge": 0.0},
    "checkpoint_period_s": {"gt": 0.0},
}


def explorer_config(p: dict[str, Any]) -> ExplorerConfig | None:
    """The explorer of task 'explore' (None for the other tasks); ValueError on a bad task."""
    if p["task"] not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {p['task']!r}")
    if p["task"] != "explore":
        return None
    cfg = ExplorerConfig(frontiers=FrontierConfig(scoring=p["frontier_scoring"], sensor_range_m=p["sensor_range_m"]))
    cfg.validate()
    return cfg


def given_waypoints(p: dict[str, Any]) -> np.ndarray:
    """(n, 2) waypoints from the flat 'waypoints' parameter; (0, 2) when they are to be sampled."""
    raw = p["waypoints"] or []
    if isinstance(raw, (str, bytes)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
        raise ValueError(f"waypoints must be a flat list of numbers, got {raw!r}")
    wp = np.asarray(list(raw), np.float64)
    if len(wp) % 2 or not np.isfinite(wp).all():
        raise ValueError(f"waypoints must be a flat list of finite x, y pairs, got {len(wp)} values")
    if not len(wp) and p["task"] != "explore" and (p["num_waypoints"] < 1 or not p["ground_truth_topic"]):
        raise ValueError("no waypoints: set 'waypoints' or num_waypoints >= 1 and ground_truth_topic")
    return wp.reshape(-1, 2)


def sample_waypoints(heights: np.ndarray, resolution_m: float, origin_xy_m: tuple[float, float], n: int,
                     min_sep_m: float, seed: int) -> np.ndarray:
    """(n, 2) map xy in the largest traversable region of a ground-truth height field.

    The spacing is halved until n points fit; ValueError when nothing fits or no height is finite.
    """
    h = np.asarray(heights, np.float32)
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution_m}")
    if not np.isfinite(h).any():
        raise ValueError("no finite height")
    h = np.where(np.isfinite(h), h, np.nanmin(h)).astype(np.float32)
    region = largest_traversable_region(HeightField.from_heights(h, resolution_m))
    rng = np.random.default_rng(seed)
    sep = float(min_sep_m)
    while True:
        try:
            return sample_points(region, n, sep, rng, resolution_m) + np.asarray(origin_xy_m)
        except ValueError:
            if sep < resolution_m:
                raise ValueError("no traversable region to sample waypoints in") from None
            sep *= 0.5

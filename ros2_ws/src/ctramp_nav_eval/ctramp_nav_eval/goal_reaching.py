"""Goal reaching: robot 2 drives first; then robot 1 is sent to places robot 2 has been and
robot 1 has not seen, once per variant, each time from the same start and the same map.

Phase A (both robots in one world): robot 2 drives a sampled route of waypoints at least
``route_min_dist_m`` from robot 1 for ``phase_a_s``; robot 1 stands at its start and scans.
Goals: robot 2's trajectory points that robot 1 has not observed, at least ``goal_min_dist_m``
from robot 1, with ground-truth clearance and a ground-truth path; ranked by how many cells
of obstacles robot 2 saw (and robot 1 did not) the straight line from robot 1 crosses, so
the prediction has something to change. Phase B (a fresh world per variant and goal): robot 1
only, its phase-A map, the variant's prediction refreshed every ``prediction_period_s``.

A goal that is not reached within ``goal_timeout_s``, or that the navigator skips (no path,
stuck), is a failure; its time counts as the time limit in the censored time.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ctramp_navigation.costmap import build_costmap, obstacle_layer_from_elevation
from ctramp_navigation.planner import plan
from ctramp_navigation.traversability import sample_points
from ctramp_relay.wire import heightmap_bytes, peer_update_bytes
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings, clearance_to_obstacles_m, make_environment
from ctramp_nav_eval.variants import GOAL_VARIANTS, PredictionSource


@dataclass(frozen=True)
class GoalConfig:
    settings: SimSettings = SimSettings()
    phase_a_s: float = 45.0
    route_waypoints: int = 4
    route_min_dist_m: float = 6.0
    goals_per_env: int = 1
    goal_min_dist_m: float = 6.0
    goal_min_separation_m: float = 4.0
    goal_min_clearance_m: float = 0.6
    goal_timeout_s: float = 90.0      # own-map robots need 52-65 s (median): 40 s censored own's median
    variants: tuple[str, ...] = GOAL_VARIANTS
    model_dir: str = "models"


def _line_cells(a: tuple[float, float], b: tuple[float, float], res: float) -> tuple[np.ndarray, np.ndarray]:
    n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / (0.5 * res)))
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    return (ys / res).astype(int), (xs / res).astype(int)


def choose_goals(r1_known: np.ndarray, r2_elevation: np.ndarray, r2_traj_xy: np.ndarray,
                 start_xy: tuple[float, float], gt_clearance_m: np.ndarray, gt_costmap, res: float,
                 cfg: GoalConfig) -> list[dict]:
    """Goals per the module docstring: [{xy, crossing_cells, straight_m}], best first."""
    r2_obs, _ = obstacle_layer_from_elevation(r2_elevation, res)
    hidden_obstacle = r2_obs & ~r1_known
    pts = r2_traj_xy[::5]
    cands = []
    for x, y in pts:
        i, j = int(x / res), int(y / res)
        d = math.hypot(x - start_xy[0], y - start_xy[1])
        if d < cfg.goal_min_dist_m or r1_known[j, i] or gt_clearance_m[j, i] < cfg.goal_min_clearance_m:
            continue
        jj, ii = _line_cells(start_xy, (x, y), res)
        cands.append((int(hidden_obstacle[jj, ii].sum()), d, (float(x), float(y))))
    cands.sort(key=lambda c: (-c[0], -c[1]))
    goals: list[dict] = []
    for crossing, d, xy in cands:
        if len(goals) >= cfg.goals_per_env:
            break
        if any(math.hypot(xy[0] - g["xy"][0], xy[1] - g["xy"][1]) < cfg.goal_min_separation_m for g in goals):
            continue
        if plan(gt_costmap, start_xy, xy) is None:  # unreachable even with the true map
            continue
        goals.append({"xy": xy, "crossing_cells": crossing, "straight_m": round(d, 3)})
    return goals


def _phase_a(seed: int, cfg: GoalConfig, terrain, region, clearance):
    s = cfg.settings
    rng = np.random.default_rng([seed, 0x60A1])
    res = terrain.resolution_m
    starts = sample_points(region, 2, 8.0, rng, res) if region.sum() > 100 else None
    start1 = starts[0]
    far = region & (np.hypot(*np.meshgrid((np.arange(region.shape[1]) + 0.5) * res - start1[0],
                                          (np.arange(region.shape[0]) + 0.5) * res - start1[1])) > cfg.route_min_dist_m)
    route = sample_points(far if far.sum() > 50 else region, cfg.route_waypoints, 3.0, rng, res)
    yaw = rng.uniform(-np.pi, np.pi, 2)
    lidar = s.lidar(seed)
    r1 = SimRobot(0, terrain, s, lidar, clearance)
    r2 = SimRobot(1, terrain, s, lidar, clearance)
    r2.nav.set_waypoints(route)
    poses = [[start1[0], start1[1], yaw[0]], [starts[1][0], starts[1][1], yaw[1]]]
    steps = int(round(cfg.phase_a_s / s.control_period_s))
    scan_every = max(1, int(round(1.0 / (s.lidar_rate_hz * s.control_period_s))))
    with SimWorld(terrain, poses, lidar, physics=PhysicsConfig()) as world:
        for step in range(steps):
            t = world.sim_time_s
            p = world.robot_pose(1)
            r2.observe_pose(t, p.position)
            if step % scan_every == 0:
                r2.fuse(world.scan(1))
            if step % (10 * scan_every) == 0:  # robot 1 stands still: a scan now and then
                r1.fuse(world.scan(0))
            if step % 10 == 0:
                r2.push_map()
            if r2.nav.state.value == "finished":
                break
            v, w = r2.nav.compute_cmd(*p.xy_yaw(), t)
            world.set_cmd_vel(1, v, w)
            world.step_for(s.control_period_s)
    return r1, r2, (float(start1[0]), float(start1[1]), float(yaw[0]))


def run_goal(seed: int, variant: str, goal: dict, start: tuple[float, float, float], r1_map, r2, terrain,
             clearance, cfg: GoalConfig) -> dict:
    """Robot 1 from its start to one goal with one variant; the per-goal row."""
    s = cfg.settings
    source = PredictionSource(variant, cfg.model_dir)
    lidar = s.lidar(seed + 7)
    robot = SimRobot(0, terrain, s, lidar, clearance, emap=copy.deepcopy(r1_map))
    robot.nav.set_waypoints(np.asarray([goal["xy"]]))
    peer_traj, peer_map = r2.trajectory_xy, r2.emap.elevation
    if variant == "map_share":
        sent = heightmap_bytes(*terrain.shape[::-1])
    elif source.uses_trajectory:
        sent = peer_update_bytes(len(peer_traj), True, r2.id, robot.id)
    else:
        sent = 0
    scan_every = max(1, int(round(1.0 / (s.lidar_rate_hz * s.control_period_s))))
    map_every = max(1, int(round(s.map_update_period_s / s.control_period_s)))
    pred_every = max(1, int(round(s.prediction_period_s / s.control_period_s)))
    steps = int(round(cfg.goal_timeout_s / s.control_period_s))
    outcome, t_end, predicted_rev = "timeout", cfg.goal_timeout_s, -1
    with SimWorld(terrain, [start], lidar, physics=PhysicsConfig()) as world:
        for step in range(steps):
            t = world.sim_time_s
            p = world.robot_pose(0)
            robot.observe_pose(t, p.position)
            if step % scan_every == 0:
                robot.fuse(world.scan(0))
            if step % map_every == 0:
                robot.push_map()
            if step % pred_every == 0 and robot.emap.revision != predicted_rev:
                predicted_rev = robot.emap.revision
                pred = source.predict(robot.emap.elevation, peer_traj, peer_map)
                if pred is not None:
                    robot.nav.update_prediction(*pred, stamp_s=t)
            v, w = robot.nav.compute_cmd(*p.xy_yaw(), t)
            events = robot.nav.pop_events()
            done = [e for e in events if e.kind in ("goal_reached", "goal_skipped")]
            if done:
                outcome = "reached" if done[0].kind == "goal_reached" else f"skipped_{done[0].reason}"
                t_end = t
                break
            world.set_cmd_vel(0, v, w)
            world.step_for(s.control_period_s)
    st = robot.nav.stats
    success = outcome == "reached"
    return {"experiment": "goals", "seed": seed, "density": s.obstacle_density, "variant": variant,
            "goal_xy": list(goal["xy"]), "crossing_cells": goal["crossing_cells"],
            "straight_m": goal["straight_m"], "success": success, "outcome": outcome, "unknown_cost": s.unknown_cost,
            "time_s": round(t_end, 2) if success else None,
            "time_censored_s": round(t_end if success else cfg.goal_timeout_s, 2),
            "path_m": round(robot.distance_m, 3), "replans": st["plans"], "recoveries": st["recoveries"],
            "collisions": robot.collisions, "bytes": sent, "peer_points": len(peer_traj)}


def run_goal_env(seed: int, cfg: GoalConfig) -> list[dict]:
    """Every variant on every goal of one environment (rows; [] when no goal qualifies)."""
    s = cfg.settings
    terrain, region = make_environment(seed, s)
    clearance = clearance_to_obstacles_m(terrain.obstacle_mask, terrain.resolution_m)
    r1, r2, start = _phase_a(seed, cfg, terrain, region, clearance)
    gt_cm = build_costmap(terrain.obstacle_mask, terrain.resolution_m)
    goals = choose_goals(r1.emap.known, r2.emap.elevation, r2.trajectory_xy, start[:2], clearance, gt_cm,
                         terrain.resolution_m, cfg)
    rows = []
    for g_idx, goal in enumerate(goals):
        for variant in cfg.variants:
            row = run_goal(seed, variant, goal, start, r1.emap, r2, terrain, clearance, cfg)
            row["goal_index"] = g_idx
            rows.append(row)
    return rows

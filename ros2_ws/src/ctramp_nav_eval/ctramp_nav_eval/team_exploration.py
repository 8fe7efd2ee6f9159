"""Team exploration: 2 robots explore one environment at once, each with its own Explorer.

Variants (same seed, starts and LiDAR noise):
- ``nearest_frontier``: own map only, nearest reachable frontier;
- ``predicted``: the peer's trajectory reaches the robot through the relay's radio model
  (ctramp_relay.RadioNetwork: range gate ``comm_range_m``, wire bytes counted) and the default
  model predicts from it; frontiers are scored by expected information per metre;
- ``map_share``: while the link is open the peer's whole elevation map is delivered every
  ``map_share_period_s`` (heightmap bytes counted), used as a confidence-1 prediction.

The team starts together (robot 2 within ``start_spread_m`` of robot 1, a common base), so the
link is open at first and closes as the robots spread out. LiDAR at 2 Hz (dataset generation's
rate) so the ground rings sweep the area the robots drive through.
Team coverage = cells of the largest traversable region observed by either robot (known cells
after the explorer's gap closing, ctramp_navigation.frontiers.explored_mask) / cells of that
region, sampled every ``sample_period_s``. A run ends at ``coverage_goal``, at
``time_limit_s``, or when both explorers report no reachable frontier.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ctramp_navigation.exploration import Explorer, ExplorerConfig
from ctramp_navigation.frontiers import FrontierConfig, explored_mask
from ctramp_navigation.traversability import sample_points
from ctramp_relay.config import RadioConfig
from ctramp_relay.network import RadioNetwork
from ctramp_relay.wire import heightmap_bytes
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_nav_eval.nav_sim import SimRobot, SimSettings, clearance_to_obstacles_m, make_environment
from ctramp_nav_eval.variants import EXPLORE_VARIANTS, PredictionSource


@dataclass(frozen=True)
class ExploreConfig:
    settings: SimSettings = SimSettings(lidar_rate_hz=2.0)
    time_limit_s: float = 150.0       # nearest frontier needs ~100 s to 80 %: 90-100 s censored it
    start_spread_m: tuple[float, float] = (2.0, 4.0)
    coverage_goal: float = 0.8
    comm_range_m: float = 10.0
    map_share_period_s: float = 1.0
    sample_period_s: float = 2.0
    variants: tuple[str, ...] = EXPLORE_VARIANTS
    model_dir: str = "models"


def _source(variant: str, model_dir: str) -> PredictionSource | None:
    if variant not in EXPLORE_VARIANTS:
        raise ValueError(f"variant must be one of {EXPLORE_VARIANTS}, got {variant!r}")
    kind = {"nearest_frontier": None, "predicted": "default", "map_share": "map_share"}[variant]
    return None if kind is None else PredictionSource(kind, model_dir)


def run_explore(seed: int, variant: str, cfg: ExploreConfig) -> dict:
    s = cfg.settings
    terrain, region = make_environment(seed, s)
    res = terrain.resolution_m
    clearance = clearance_to_obstacles_m(terrain.obstacle_mask, res)
    rng = np.random.default_rng([seed, 0xE8])
    starts = _team_starts(region, res, rng, cfg.start_spread_m)
    lidar = s.lidar(seed)
    source = _source(variant, cfg.model_dir)
    scoring = "nearest" if source is None else "information"
    robots = [SimRobot(k, terrain, s, lidar, clearance) for k in range(2)]
    explorers = [Explorer(r.nav, ExplorerConfig(frontiers=FrontierConfig(scoring=scoring))) for r in robots]
    radio = RadioNetwork([r.id for r in robots], RadioConfig(comm_range_m=cfg.comm_range_m))
    received = {r.id: np.zeros((0, 2)) for r in robots}     # peer points each robot holds
    shared_map: dict[str, np.ndarray | None] = {r.id: None for r in robots}
    sent_bytes = 0
    region_cells = max(int(region.sum()), 1)
    ctl = s.control_period_s
    every = lambda period: max(1, int(round(period / ctl)))  # noqa: E731
    scan_every, map_every, pred_every = every(1.0 / s.lidar_rate_hz), every(s.map_update_period_s), \
        every(s.prediction_period_s)
    sample_every, share_every, radio_every = every(cfg.sample_period_s), every(cfg.map_share_period_s), every(0.5)
    times, coverage = [], []
    t_goal = None
    end = "time_limit"
    pred_key = {r.id: None for r in robots}
    with SimWorld(terrain, starts, lidar, physics=PhysicsConfig()) as world:
        for step in range(int(round(cfg.time_limit_s / ctl)) + 1):
            t = world.sim_time_s
            poses = [world.robot_pose(k) for k in range(2)]
            for r, p in zip(robots, poses):
                r.observe_pose(t, p.position)
            if step % scan_every == 0:
                for r, scan in zip(robots, world.scan_all()):
                    r.fuse(scan)
            if step % sample_every == 0:
                seen = explored_mask(robots[0].emap.known | robots[1].emap.known, res)
                cov = float((seen & region).sum()) / region_cells
                times.append(round(t, 2))
                coverage.append(round(cov, 4))
                if t_goal is None and cov >= cfg.coverage_goal:
                    t_goal, end = t, "coverage_goal"
                    break
            if step % map_every == 0:
                for r in robots:
                    r.push_map()
            if source is not None and step % radio_every == 0:
                sent_bytes += _radio_tick(radio, robots, poses, received, shared_map, variant, t,
                                          step % share_every == 0, terrain.shape)
            if source is not None and step % pred_every == 0:
                for r, peer in zip(robots, robots[::-1]):
                    key = (r.emap.revision, len(received[r.id]), shared_map[r.id] is not None)
                    if key == pred_key[r.id]:
                        continue
                    pred_key[r.id] = key
                    pred = source.predict(r.emap.elevation, received[r.id], shared_map[r.id])
                    if pred is not None:
                        r.nav.update_prediction(*pred, stamp_s=t)
            for r, ex, p in zip(robots, explorers, poses):
                x, y, yaw = p.xy_yaw()
                ex.update(x, y, t)
                v, w = r.nav.compute_cmd(x, y, yaw, t)
                world.set_cmd_vel(r.k, v, w)
            if all(ex.done for ex in explorers):
                end = "no_reachable_frontier"
                break
            world.step_for(ctl)
    return {"experiment": "explore", "seed": seed, "density": s.obstacle_density, "variant": variant,
            "time_to_goal_s": None if t_goal is None else round(t_goal, 2), "end": end,
            "coverage_goal": cfg.coverage_goal, "time_limit_s": cfg.time_limit_s, "unknown_cost": s.unknown_cost,
            "final_coverage": coverage[-1] if coverage else 0.0, "times_s": times, "coverage": coverage,
            "frontiers_reached": [ex.reached for ex in explorers],
            "frontiers_given_up": [ex.given_up for ex in explorers],
            "path_m": [round(r.distance_m, 2) for r in robots],
            "collisions": sum(r.collisions for r in robots), "bytes": sent_bytes}


def _radio_tick(radio: RadioNetwork, robots, poses, received, shared_map, variant: str, t: float,
                share_now: bool, shape) -> int:
    """One radio tick: positions and trajectories in, deliveries out; returns bytes sent."""
    for r, p in zip(robots, poses):
        radio.update_position(r.id, float(p.position[0]), float(p.position[1]))
    sent = 0
    if variant == "map_share":
        radio.tick(t)  # range gates only (no trajectory is given to the radio)
        if share_now and radio.in_range(robots[0].id, robots[1].id):
            for r, peer in zip(robots, robots[::-1]):
                shared_map[r.id] = peer.emap.elevation.copy()
                sent += heightmap_bytes(shape[1], shape[0])
        return sent
    for r in robots:
        xyz = r.traj.xyz
        radio.update_trajectory(r.id, 0, r.traj.stamps, xyz[:, 0], xyz[:, 1])
    for tx in radio.tick(t):
        sent += tx.wire_bytes
        held = received[tx.destination_robot_id]
        pts = np.column_stack([tx.x, tx.y]).astype(np.float64)
        end = tx.first_index + len(pts)
        if end > len(held):
            grown = np.full((end, 2), np.nan)
            grown[:len(held)] = held
            held = grown
        held[tx.first_index:end] = pts
        received[tx.destination_robot_id] = held  # NaN rows (gaps) are ignored by the predictors
    return sent


def _team_starts(region: np.ndarray, res: float, rng: np.random.Generator,
                 spread_m: tuple[float, float]) -> np.ndarray:
    """(2, 3) x, y, yaw: robot 1 in the region, robot 2 in the region spread_m from it."""
    first = sample_points(region, 1, 0.0, rng, res)[0]
    jj, ii = np.nonzero(region)
    xy = np.column_stack([(ii + 0.5) * res, (jj + 0.5) * res])
    d = np.hypot(xy[:, 0] - first[0], xy[:, 1] - first[1])
    ok = np.nonzero((d >= spread_m[0]) & (d <= spread_m[1]))[0]
    second = xy[rng.choice(ok)] if len(ok) else sample_points(region, 2, 2.0, rng, res)[1]
    yaw = rng.uniform(-np.pi, np.pi, 2)
    return np.array([[first[0], first[1], yaw[0]], [second[0], second[1], yaw[1]]])


def time_to_coverage(times: list[float], coverage: list[float], level: float) -> float:
    """First sample time with coverage >= level; NaN when never reached."""
    for t, c in zip(times, coverage):
        if c >= level:
            return float(t)
    return math.nan

"""One dataset environment, headless and in-process (no DDS): thesis 4.1 steps 1-3.

generate terrain -> spawn n robots at separated starts in the largest traversable region ->
each robot drives a sampled waypoint route with its own Navigator, LiDAR scans fused into its
own ElevationMap -> everything written to one rosbag2 (docs/dataset_format.md).

Costmap source (``costmap_source``):
- "own_map" (default, like the live stack): each robot plans on the obstacles of its own
  elevation map, unknown = free, refreshed every ``map_update_period_s``;
- "ground_truth": plans on the terrain's true obstacle mask (robust fallback, no exploration
  effects on the route).
When a robot finishes its route before the end, a fresh route is sampled, so every robot keeps
moving for the whole episode.

Deterministic per (config, seed): terrain, starts, routes and LiDAR noise derive from the seed
and the simulation runs a fixed control/scan schedule.

Randomised worlds and sensors (``randomization``, a ctramp_sim.world_draw.RandomizationSpec; None =
today's world exactly): the episode's WorldDraw, drawn from the seed, sets the terrain family and
relief, the obstacles, the LiDAR (rings, field of view, mounting height and pitch, range, noise,
dropouts) and the navigator's cruise speed. It is recorded in the bag (/world/config, a
std_msgs/String of JSON at t = 0, and the metadata's custom data ``ctramp.world_draw``) and in the
result (EpisodeResult.world_draw, which the DONE file and the dataset manifest carry).

Pose noise (``odom_noise``, a preset of ctramp_sim.odom_noise_presets, default "none"): each robot
then knows only its noisy odometry estimate (the sim's OdometryNoise model, seeded per robot),
and uses it as the live stack does: scans are fused at the estimated sensor pose, the trajectory,
the odometry in the bag and the navigator all use the estimate. Ground truth stays true.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig
from ctramp_mapping.trajectory_recorder import TrajectoryRecorder
from ctramp_navigation.costmap import obstacle_layer_from_elevation
from ctramp_datasets.bag_writer import BagWriter
from ctramp_sim.jackal import JackalSpec
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.odom_noise_presets import ODOM_NOISE_PRESETS, odom_noise_parameters
from ctramp_sim.odometry import OdometryNoise, OdometryNoiseConfig, Pose3D
from ctramp_navigation.navigator import Navigator, NavigatorConfig
from ctramp_navigation.pure_pursuit import PurePursuitConfig
from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain
from ctramp_navigation.traversability import largest_traversable_region, sample_points
from ctramp_sim.world import PhysicsConfig, SimWorld
from ctramp_sim.world_draw import RandomizationSpec, WorldDraw, draw_world

COSTMAP_SOURCES = ("own_map", "ground_truth")
WORLD_CONFIG_TOPIC = "/world/config"


@dataclass(frozen=True)
class EpisodeConfig:
    n_robots: int = 2
    sim_seconds: float = 150.0
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    lidar_rate_hz: float = 2.0             # datagen scans (live stack: 10 Hz); lower = faster
    lidar_horizontal_steps: int = 360
    control_period_s: float = 0.1          # navigator / cmd_vel period
    map_update_period_s: float = 1.0       # own-map costmap refresh (live mapping publishes ~1 Hz)
    snapshot_period_s: float = 5.0         # /robotN/elevation_map + /robotN/trajectory period
    odom_rate_hz: float = 10.0
    trajectory_min_distance_m: float = 0.1  # as ctramp_mapping's TrajectoryRecorder in the live stack
    start_min_separation_m: float = 4.0
    waypoints_per_route: int = 6
    waypoint_min_separation_m: float = 3.0
    costmap_source: str = "own_map"
    physics_hz: float = 240.0
    with_points: bool = False
    with_variance: bool = False            # also store the map variance layer (2x bag size)
    compress: bool = True                  # zstd MCAP chunks
    border_wall_m: float = 0.25            # virtual obstacle along the world's edge (no terrain beyond)
    odom_noise: str = "none"               # odometry noise preset (ctramp_sim.odom_noise_presets)
    randomization: RandomizationSpec | None = None   # randomised worlds and sensors; None = today's world

    def validate(self) -> None:
        positive = ("sim_seconds", "lidar_rate_hz", "control_period_s", "map_update_period_s",
                    "snapshot_period_s", "odom_rate_hz", "physics_hz")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 1 <= self.n_robots <= 6:
            raise ValueError(f"n_robots must be in 1..6, got {self.n_robots}")
        if self.costmap_source not in COSTMAP_SOURCES:
            raise ValueError(f"costmap_source must be one of {COSTMAP_SOURCES}, got {self.costmap_source!r}")
        if self.odom_noise not in ODOM_NOISE_PRESETS:
            raise ValueError(f"odom_noise must be one of {', '.join(ODOM_NOISE_PRESETS)}, got {self.odom_noise!r}")
        if self.waypoints_per_route < 1 or self.lidar_horizontal_steps < 1:
            raise ValueError("waypoints_per_route and lidar_horizontal_steps must be >= 1")


@dataclass
class EpisodeResult:
    seed: int
    n_robots: int
    sim_seconds: float
    wall_seconds: float
    snapshots: int
    distance_m: list[float]
    goals_reached: list[int]
    goals_skipped: list[int]
    known_fraction: list[float]
    scans: int
    messages: int
    world_draw: dict | None = None         # WorldDraw.to_json() of a randomised episode

    def to_json(self) -> dict:
        out = dataclasses.asdict(self)
        if out["world_draw"] is None:   # today's world: the DONE file as before
            del out["world_draw"]
        return out


def robot_id(k: int) -> str:
    return f"robot{k + 1}"


class _Robot:
    """Per-robot state: navigator, elevation map, trajectory, route sampler."""

    def __init__(self, k: int, cfg: EpisodeConfig, terrain: Terrain, region: np.ndarray,
                 rng: np.random.Generator, lidar: LidarConfig, draw: WorldDraw | None = None) -> None:
        self.k, self.id, self.cfg = k, robot_id(k), cfg
        self.region, self.rng, self.res = region, rng, terrain.resolution_m
        nav_cfg = NavigatorConfig(control_period_s=cfg.control_period_s)
        if draw is not None:
            nav_cfg = dataclasses.replace(nav_cfg, follower=PurePursuitConfig(cruise_speed_mps=draw.speed_mps))
        self.nav = Navigator(nav_cfg)
        self.emap = ElevationMap(ElevationMapConfig(size_m=terrain.size_m, cells=terrain.shape[0],
                                                    max_range_m=lidar.max_range_m + 1.0))
        self.traj = TrajectoryRecorder(cfg.trajectory_min_distance_m)
        self.distance_m = 0.0
        self.last_xy: tuple[float, float] | None = None
        self.noise = OdometryNoise()   # set per episode seed in run_episode

    def new_route(self) -> None:
        n = self.cfg.waypoints_per_route
        try:
            wp = sample_points(self.region, n, self.cfg.waypoint_min_separation_m, self.rng, self.res)
        except ValueError:  # small region: relax the spacing rather than fail the environment
            wp = sample_points(self.region, n, 0.0, self.rng, self.res)
        self.nav.set_waypoints(wp)


def _sample_starts(region: np.ndarray, cfg: EpisodeConfig, rng: np.random.Generator,
                   res: float) -> np.ndarray:
    sep = cfg.start_min_separation_m
    while True:
        try:
            xy = sample_points(region, cfg.n_robots, sep, rng, res)
            break
        except ValueError:
            if sep <= 0.5:
                raise
            sep /= 2  # crowded region: halve the separation
    yaw = rng.uniform(-np.pi, np.pi, cfg.n_robots)
    return np.column_stack([xy, yaw])


def make_terrain(cfg: EpisodeConfig, seed: int) -> tuple[Terrain, np.ndarray]:
    """Terrain and its largest traversable region; retries derived seeds if the region is tiny."""
    for attempt in range(10):
        terrain = generate_terrain(cfg.terrain, seed if attempt == 0 else seed * 1000 + attempt)
        region = largest_traversable_region(terrain)
        if region.mean() > 0.1:
            return terrain, region
    return terrain, region


def run_episode(seed: int, bag_dir: Path | str, cfg: EpisodeConfig = EpisodeConfig()) -> EpisodeResult:
    """Simulate one environment and write its bag at ``bag_dir`` (must not exist)."""
    cfg.validate()
    t_wall = time.perf_counter()
    draw = draw_world(seed, cfg.randomization) if cfg.randomization is not None else None
    terrain, region = make_terrain(cfg if draw is None else
                                   dataclasses.replace(cfg, terrain=draw.terrain_config(cfg.terrain)), seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC7A3]))
    res = terrain.resolution_m
    starts = _sample_starts(region, cfg, rng, res)
    lidar_options = dict(rate_hz=cfg.lidar_rate_hz, horizontal_steps=cfg.lidar_horizontal_steps,
                         seed=int(seed) % (2**31))
    lidar = LidarConfig(**lidar_options) if draw is None else draw.lidar_config(**lidar_options)
    spec = JackalSpec() if draw is None else draw.jackal_spec()
    robots = [_Robot(k, cfg, terrain, region, np.random.default_rng([seed, 0xC7A3, k]), lidar, draw)
              for k in range(cfg.n_robots)]
    p = odom_noise_parameters(cfg.odom_noise)
    for r in robots:   # seeded like the sim node's (seed * 10 + robot index)
        r.noise = OdometryNoise(OdometryNoiseConfig(
            p["odom_position_sigma_m"], p["odom_yaw_sigma_rad"], 0.0, p["odom_drift_m_per_sqrt_m"],
            p["odom_yaw_drift_rad_per_sqrt_m"], seed=int(seed) * 10 + r.k))
    border = _border_mask(terrain.shape, res, cfg.border_wall_m)
    obstacle_gt = np.where(terrain.obstacle_mask | border, 1, 0).astype(np.int8)
    for r in robots:
        r.new_route()
        if cfg.costmap_source == "ground_truth":
            r.nav.update_map(obstacle_gt, res)

    control_steps = int(round(cfg.sim_seconds / cfg.control_period_s))
    every = lambda period: max(1, int(round(period / cfg.control_period_s)))  # noqa: E731
    scan_every, map_every = every(1.0 / cfg.lidar_rate_hz), every(cfg.map_update_period_s)
    snap_every, odom_every = every(cfg.snapshot_period_s), every(1.0 / cfg.odom_rate_hz)
    scans = snapshots = 0
    noisy = cfg.odom_noise != "none"

    with SimWorld(terrain, starts, lidar, gui=False, physics=PhysicsConfig(physics_hz=cfg.physics_hz),
                  spec=spec) as world, BagWriter(bag_dir, compress=cfg.compress) as bag:
        bag.set_custom_data("ctramp.seed", str(seed))
        if draw is not None:
            bag.set_custom_data("ctramp.world_draw", draw.to_json_text())
            bag.write_string(WORLD_CONFIG_TOPIC, draw.to_json_text(), 0.0)
        bag.write_heightmap("/world/ground_truth", terrain.heights, res, 0.0)
        bag.write_occupancy_grid("/world/obstacles", (terrain.obstacle_mask * 100).astype(np.int8), res, 0.0)
        for step in range(control_steps + 1):
            t = world.sim_time_s
            true_poses = [world.robot_pose(k) for k in range(cfg.n_robots)]
            odoms = [r.noise.apply(world.odometry(r.k)) if noisy else None for r in robots]
            poses = [od.pose for od in odoms] if noisy else true_poses   # what each robot knows
            for r, pose, true in zip(robots, poses, true_poses):
                x, y = float(pose.position[0]), float(pose.position[1])
                r.traj.add(t, x, y, float(pose.position[2]))
                tx, ty = float(true.position[0]), float(true.position[1])
                if r.last_xy is not None:
                    r.distance_m += float(np.hypot(tx - r.last_xy[0], ty - r.last_xy[1]))
                r.last_xy = (tx, ty)
            if step % scan_every == 0:
                for r, scan in zip(robots, world.scan_all()):
                    rot, pos = _sensor_pose_at(poses[r.k], true_poses[r.k], scan.sensor_rotation,
                                               scan.sensor_position)
                    r.emap.fuse(scan.points_sensor, rot, pos, scan.stamp_s)
                    if cfg.with_points:
                        # as the live sim publishes them: sensor frame, pose in odom (mapping adds lidar_offset)
                        bag.write_points(f"/{r.id}/points", scan.points_sensor, scan.stamp_s, f"{r.id}/lidar")
                scans += 1
            if cfg.costmap_source == "own_map" and step % map_every == 0:
                for r in robots:
                    r.nav.update_map(_own_obstacle_grid(r.emap.elevation, res, border), res)
            if step % odom_every == 0:
                for r in robots:
                    od = odoms[r.k] if noisy else world.odometry(r.k)
                    bag.write_odometry(f"/{r.id}/odom", r.id, t, od.pose.position, od.pose.quaternion_xyzw,
                                       od.twist.linear_body, od.twist.angular_body)
            if step > 0 and step % snap_every == 0:
                for r in robots:
                    bag.write_heightmap(f"/{r.id}/elevation_map", r.emap.elevation, res, t,
                                        variance=r.emap.variance if cfg.with_variance else None)
                    bag.write_trajectory(f"/{r.id}/trajectory", r.id, r.traj.stamps.copy(),
                                         r.traj.xyz[:, :2].copy(), t, z=r.traj.xyz[:, 2].copy())
                snapshots += 1
            if step == control_steps:
                break
            for r, pose in zip(robots, poses):
                if r.nav.state.value == "finished":
                    r.new_route()
                x, y, yaw = pose.xy_yaw()
                v, w = r.nav.compute_cmd(x, y, yaw, t)
                world.set_cmd_vel(r.k, v, w)
            world.step_for(cfg.control_period_s)
        messages = bag.message_count

    return EpisodeResult(
        seed=int(seed), n_robots=cfg.n_robots, sim_seconds=cfg.sim_seconds,
        wall_seconds=time.perf_counter() - t_wall, snapshots=snapshots,
        distance_m=[round(r.distance_m, 3) for r in robots],
        goals_reached=[r.nav.stats["reached"] for r in robots],
        goals_skipped=[r.nav.stats["skipped"] for r in robots],
        known_fraction=[round(float(r.emap.known.mean()), 4) for r in robots],
        scans=scans, messages=messages, world_draw=None if draw is None else draw.to_json())


def _sensor_pose_at(estimate: Pose3D, true: Pose3D, sensor_rotation: np.ndarray,
                    sensor_position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sensor pose as the robot believes it: the true base->sensor mounting applied to the
    estimated base pose (identity when estimate is true)."""
    if estimate is true:
        return sensor_rotation, sensor_position
    r_true, r_est = true.rotation(), estimate.rotation()
    mount_rot = r_true.T @ sensor_rotation                       # sensor in base_link
    mount_pos = r_true.T @ (np.asarray(sensor_position) - true.position)
    return r_est @ mount_rot, estimate.position + r_est @ mount_pos


def _border_mask(shape: tuple[int, int], res: float, width_m: float) -> np.ndarray:
    """bool [j, i]: the cells within width_m of the world's edge."""
    mask = np.zeros(shape, bool)
    w = int(np.ceil(width_m / res)) if width_m > 0 else 0
    if w:
        mask[:w, :] = mask[-w:, :] = True
        mask[:, :w] = mask[:, -w:] = True
    return mask


def _own_obstacle_grid(elevation: np.ndarray, res: float, border: np.ndarray) -> np.ndarray:
    """Navigator layer from a robot's own map (1 obstacle, 0 free, -1 unknown) plus the edge wall.

    Same obstacle rule as Navigator.update_elevation (> 0.6 m above the local ground); the
    wall keeps pure pursuit from cutting a corner off the terrain, where no plan can start.
    """
    obstacle, unknown = obstacle_layer_from_elevation(elevation, res)
    grid = np.where(unknown, -1, 0).astype(np.int8)
    grid[obstacle | border] = 1
    return grid

"""The sim node's parameters (name -> default, description) and their validation.

Plain Python (no rclpy): every check raises ParameterError naming the parameter, which
run_node turns into exit code 2, so a bad parameter is never retried by run_stack.py.
"""
from __future__ import annotations

import numpy as np

from ctramp_sim.lidar import LidarConfig
from ctramp_sim.odometry import OdometryNoiseConfig
from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain, load_terrain
from ctramp_navigation.traversability import contains, free_mask, largest_traversable_region, sample_points
from ctramp_sim.world import MAX_ROBOTS, RAY_CASTERS, PhysicsConfig
from ctramp_sim.horizon_raycast import MAX_MOUNT_PITCH_DEG
from ctramp_sim.jackal import JackalSpec, jackal_with_lidar_height
from ctramp_sim.world_options import (DEFAULT_LIDAR_HEIGHT_M, LIMITS, OBSTACLE_KINDS, TERRAIN_FAMILIES, OptionError,
                                      check_names, check_range)

# parameter -> its option in world_options.LIMITS (the ranges ctramp-generate-dataset checks too)
WORLD_LIMITS = {"terrain_relief_m": "relief_m", "obstacle_density": "obstacle_density",
                "obstacle_height_m": "obstacle_height_m", "lidar_channels": "lidar_rings",
                "lidar_vertical_fov_deg": "lidar_vertical_fov_deg", "lidar_mount_height_m": "lidar_mount_height_m",
                "lidar_range_m": "lidar_range_m", "lidar_noise_sigma_m": "lidar_noise_sigma_m",
                "lidar_dropout_prob": "lidar_dropout"}

# name -> (default, description)
PARAMETERS: dict[str, tuple[object, str]] = {
    "seed": (0, "terrain and start-pose seed (used when terrain_file is empty)"),
    "terrain_file": ("", "terrain .png or .npy (with .json sidecar); empty = generate from seed"),
    "size_m": (30.0, "edge length of the generated world [m]"),
    "cells": (256, "cells per edge of the generated terrain"),
    "obstacle_density": (0.12, "fraction of generated cells under an obstacle"),
    "terrain_family": ("diamond_square", "ground of the generated world: diamond_square (the thesis's fractal), "
                                         "hills, ridged, terraces or dem (a crop of dem_file); docs/training.md"),
    "terrain_relief_m": (0.3, "height range of the generated ground [m]"),
    "dem_file": ("", "terrain_family dem: a real elevation model (.npy/.png + .json sidecar, metres), cropped at "
                     "random (seed) to size_m at its own scale and rescaled to terrain_relief_m"),
    "obstacle_kinds": (["blobs"], "obstacle shapes of the generated world, any of: blobs (the thesis's), walls, "
                                  "crates, rocks, clusters"),
    "obstacle_height_m": (0.7, "obstacle top above its ground [m]; cells more than 0.6 m above it are obstacles"),
    "obstacle_height_max_m": (0.0, "above obstacle_height_m: each obstacle's top is drawn in [obstacle_height_m, "
                                   "this] [m]; 0 = every top at obstacle_height_m"),
    "num_robots": (1, f"number of Jackals, 1..{MAX_ROBOTS}"),
    "start_poses": (None, "flat x, y, yaw per robot [m, m, rad] (doubles); unset = sample free starts"),
    "start_separation_m": (2.0, "minimum distance between sampled start poses [m]"),
    "lidar_channels": (16, "LiDAR channels (rings) over the vertical field of view"),
    "lidar_vertical_fov_deg": (30.0, "LiDAR vertical field of view, symmetric [deg]"),
    "lidar_horizontal_steps": (360, "LiDAR azimuth steps per revolution"),
    "lidar_rate_hz": (10.0, "LiDAR scan rate [Hz]"),
    "lidar_range_m": (12.0, "LiDAR maximum range [m]"),
    "lidar_noise_sigma_m": (0.01, "LiDAR Gaussian range noise [m]"),
    "lidar_threads": (2, "rayTestBatch threads, pybullet ray caster only (0 = Bullet decides)"),
    "lidar_mount_pitch_deg": (0.0, "LiDAR mounting pitch about base_link's y axis, + = front down, in (-90, 90) "
                                   "[deg]; published on /tf_static with the mount offset"),
    "lidar_mount_height_m": (DEFAULT_LIDAR_HEIGHT_M, "LiDAR optical centre above level ground [m] (the Jackal's "
                                                     "chassis top is 0.25 m); published on /tf_static"),
    "lidar_dropout_prob": (0.0, "probability that a LiDAR return is lost"),
    "lidar_ray_caster": ("horizon", "LiDAR ray caster: horizon (compiled with numba, one ground track per "
                                    "azimuth; about 5x less CPU per scan than pybullet), heightfield (numpy, per ray) or pybullet (rayTestBatch on "
                                    "the mesh; the only one that sees other robots' wheels, the others see their "
                                    "chassis box); docs/performance.md"),
    "lidar_stagger": (True, "spread the robots' scans over the LiDAR period (robot k of N starts k/N of a period "
                            "later, rounded to an odometry tick) instead of casting every robot's scan in one tick; "
                            "each robot still scans at lidar_rate_hz; evens the sim's load (docs/performance.md)"),
    "physics_hz": (240.0, "physics step rate [Hz]"),
    "physics_substeps": (1, "Bullet sub-steps per physics step"),
    "real_time_factor": (1.0, "target sim/wall speed; 0 = as fast as possible"),
    "odom_rate_hz": (50.0, "odometry and /clock rate in sim time [Hz], >= 20"),
    "odom_position_sigma_m": (0.0, "odometry white position noise [m]"),
    "odom_yaw_sigma_rad": (0.0, "odometry white yaw noise [rad]"),
    "odom_drift_m_per_sqrt_m": (0.0, "odometry x/y random-walk drift [m per sqrt(m) travelled]"),
    "odom_yaw_drift_rad_per_sqrt_m": (0.0, "odometry yaw random-walk drift [rad per sqrt(m) travelled]"),
    "cmd_vel_timeout_s": (1.0, "stop a robot after this much sim time without cmd_vel; 0 = never"),
    "gui": (False, "open the pybullet GUI"),
}
# what may change while the sim runs (ros2 param set: its pace and the cmd_vel watchdog) and the values
# some parameters take; the world, robots, sensors and noise are read-only (checked below at start-up).
RULES: dict[str, dict[str, object]] = {
    "real_time_factor": {"dynamic": True, "ge": 0.0},
    "cmd_vel_timeout_s": {"dynamic": True, "ge": 0.0},
    "num_robots": {"ge": 1, "le": MAX_ROBOTS},
    "lidar_ray_caster": {"choices": RAY_CASTERS},
    "odom_rate_hz": {"ge": 20.0},
    "physics_hz": {"gt": 0.0},
    "physics_substeps": {"ge": 1},
    "start_poses": {"kind": "float[]"},
    **{name: {"ge": LIMITS[option][0], "le": LIMITS[option][1]} for name, option in WORLD_LIMITS.items()},
    "obstacle_height_max_m": {"ge": 0.0, "le": LIMITS["obstacle_height_m"][1]},
    "terrain_family": {"choices": TERRAIN_FAMILIES},
    "obstacle_kinds": {"check": lambda kinds: _kinds_problem(kinds)},
}


def _kinds_problem(kinds: list[str]) -> str:
    try:
        check_names("obstacle_kinds", list(kinds), OBSTACLE_KINDS)
    except OptionError as exc:
        return exc.message
    return ""


class ParameterError(ValueError):
    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"invalid parameter '{name}': {message}")
        self.name = name


def _require(ok: bool, name: str, message: str) -> None:
    if not ok:
        raise ParameterError(name, message)




def check_run_parameters(p: dict) -> PhysicsConfig:
    """Physics, rate and noise parameters; returns the physics config."""
    _require(p["physics_hz"] > 0, "physics_hz", "must be > 0")
    _require(p["physics_substeps"] >= 1, "physics_substeps", "must be >= 1")
    _require(p["real_time_factor"] >= 0, "real_time_factor", "must be >= 0")
    _require(p["odom_rate_hz"] >= 20, "odom_rate_hz", "must be >= 20")
    _require(p["lidar_ray_caster"] in RAY_CASTERS, "lidar_ray_caster",
             f"must be one of {', '.join(RAY_CASTERS)}, got {p['lidar_ray_caster']!r}")
    _require(p["cmd_vel_timeout_s"] >= 0, "cmd_vel_timeout_s", "must be >= 0")
    for name in ("odom_position_sigma_m", "odom_yaw_sigma_rad", "odom_drift_m_per_sqrt_m",
                 "odom_yaw_drift_rad_per_sqrt_m"):
        _require(p[name] >= 0, name, "must be >= 0")
    return PhysicsConfig(physics_hz=p["physics_hz"], substeps=p["physics_substeps"])


def odometry_noise_config(p: dict, robot_index: int) -> OdometryNoiseConfig:
    return OdometryNoiseConfig(p["odom_position_sigma_m"], p["odom_yaw_sigma_rad"], 0.0,
                               p["odom_drift_m_per_sqrt_m"], p["odom_yaw_drift_rad_per_sqrt_m"],
                               seed=int(p["seed"]) * 10 + robot_index)


def terrain_from_parameters(p: dict) -> Terrain:
    """The world terrain: loaded from terrain_file, or generated from seed."""
    if p["terrain_file"]:
        try:
            return load_terrain(p["terrain_file"])
        except (OSError, ValueError) as exc:
            raise ParameterError("terrain_file", str(exc)) from exc     # names the file and the problem
    _require(p["size_m"] > 0, "size_m", f"must be > 0, got {p['size_m']}")
    _require(8 <= p["cells"] <= 4096, "cells", f"must be in 8..4096, got {p['cells']}")
    cfg = terrain_config_from_parameters(p)
    try:
        return generate_terrain(cfg, int(p["seed"]))
    except (OSError, ValueError) as exc:     # family dem: the elevation model
        raise ParameterError("dem_file", str(exc)) from exc


def _check_world_ranges(p: dict, names: tuple[str, ...]) -> None:
    for name in names:
        try:
            check_range(name, p[name], WORLD_LIMITS[name])
        except OptionError as exc:
            raise ParameterError(name, exc.message) from None


def terrain_config_from_parameters(p: dict) -> TerrainConfig:
    """The generated world's TerrainConfig; ParameterError names a parameter out of its range."""
    _check_world_ranges(p, ("terrain_relief_m", "obstacle_density", "obstacle_height_m"))
    _require(p["terrain_family"] in TERRAIN_FAMILIES, "terrain_family",
             f"must be one of {', '.join(TERRAIN_FAMILIES)}, got {p['terrain_family']!r}")
    _require(p["terrain_family"] != "dem" or bool(p["dem_file"]), "dem_file",
             "terrain_family dem needs an elevation model file")
    why = _kinds_problem(p["obstacle_kinds"])
    _require(not why, "obstacle_kinds", why)
    low, high = p["obstacle_height_m"], p["obstacle_height_max_m"]
    _require(high == 0 or low <= high <= LIMITS["obstacle_height_m"][1], "obstacle_height_max_m",
             f"must be 0 or in [obstacle_height_m = {low:g}, {LIMITS['obstacle_height_m'][1]:g}] m, got {high!r}")
    return TerrainConfig(size_m=p["size_m"], cells=p["cells"], obstacle_density=p["obstacle_density"],
                         family=p["terrain_family"], terrain_max_m=p["terrain_relief_m"], dem_file=p["dem_file"],
                         obstacle_kinds=tuple(p["obstacle_kinds"]), obstacle_height_m=low,
                         obstacle_height_max_m=high if high > low else None)


def jackal_spec_from_parameters(p: dict) -> JackalSpec:
    """The Jackal with its LiDAR at lidar_mount_height_m (today's: exactly JackalSpec())."""
    _check_world_ranges(p, ("lidar_mount_height_m",))
    return jackal_with_lidar_height(p["lidar_mount_height_m"])

def start_poses_from_parameters(p: dict, terrain: Terrain) -> np.ndarray:
    """(N, 3) x, y, yaw: the given start_poses, checked, or sampled free starts."""
    n = p["num_robots"]
    _require(1 <= n <= MAX_ROBOTS, "num_robots", f"must be in 1..{MAX_ROBOTS}, got {n}")
    flat = [float(v) for v in (p["start_poses"] or [])]
    if not flat:
        rng = np.random.default_rng(int(p["seed"]))
        try:
            xy = sample_points(largest_traversable_region(terrain), n, p["start_separation_m"], rng,
                               terrain.resolution_m)
        except ValueError as exc:
            raise ParameterError("num_robots", f"{n} robots do not fit in the free region: {exc}") from exc
        return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])
    _require(len(flat) == 3 * n, "start_poses", f"needs 3 * num_robots = {3 * n} values, got {len(flat)}")
    starts = np.asarray(flat).reshape(n, 3)
    _require(bool(np.all(np.isfinite(starts))), "start_poses", "values must be finite")
    free = contains(free_mask(terrain), starts[:, :2], terrain.resolution_m)
    for k in np.flatnonzero(~free):
        raise ParameterError("start_poses", f"robot{k + 1} at ({starts[k, 0]:.2f}, {starts[k, 1]:.2f}) is "
                                            "inside or too close to an obstacle, or outside the world")
    return starts

def lidar_config_from_parameters(p: dict) -> LidarConfig:
    checks = {"lidar_channels": p["lidar_channels"] >= 1,
              "lidar_horizontal_steps": p["lidar_horizontal_steps"] >= 1,
              "lidar_vertical_fov_deg": 0 <= p["lidar_vertical_fov_deg"] < 180,
              "lidar_rate_hz": p["lidar_rate_hz"] > 0,
              "lidar_range_m": p["lidar_range_m"] > LidarConfig.min_range_m,
              "lidar_noise_sigma_m": p["lidar_noise_sigma_m"] >= 0,
              "lidar_threads": p["lidar_threads"] >= 0,
              "lidar_mount_pitch_deg": -90.0 < p["lidar_mount_pitch_deg"] < 90.0}
    _check_world_ranges(p, ("lidar_channels", "lidar_vertical_fov_deg", "lidar_range_m", "lidar_noise_sigma_m",
                            "lidar_dropout_prob"))
    for name, ok in checks.items():
        _require(ok, name, f"out of range: {p[name]}")
    _require(p["lidar_ray_caster"] != "horizon" or abs(p["lidar_mount_pitch_deg"]) <= MAX_MOUNT_PITCH_DEG,
             "lidar_mount_pitch_deg", f"must be in [-{MAX_MOUNT_PITCH_DEG:g}, {MAX_MOUNT_PITCH_DEG:g}] deg with "
             f"lidar_ray_caster horizon, got {p['lidar_mount_pitch_deg']!r}; steeper mounts need heightfield or pybullet")
    _require(p["lidar_channels"] * p["lidar_horizontal_steps"] <= 16383 * 4, "lidar_horizontal_steps",
             "too many rays per scan")
    return LidarConfig(channels=p["lidar_channels"], vertical_fov_deg=p["lidar_vertical_fov_deg"],
                       horizontal_steps=p["lidar_horizontal_steps"], rate_hz=p["lidar_rate_hz"],
                       max_range_m=p["lidar_range_m"], range_noise_sigma_m=p["lidar_noise_sigma_m"],
                       num_threads=p["lidar_threads"], seed=int(p["seed"]),
                       mount_pitch_deg=p["lidar_mount_pitch_deg"], dropout_prob=p["lidar_dropout_prob"])


def scan_phase_s(k: int, num_robots: int, period_s: float, tick_s: float, stagger: bool) -> float:
    """Sim time of robot k's first scan: 0, or with stagger k/num_robots of a LiDAR period rounded down
    to a whole tick (6 robots, 5 ticks per period: 0, 0, 1, 2, 3, 4 ticks), so no tick casts them all."""
    if not stagger or num_robots <= 1:
        return 0.0
    ticks_per_period = max(1, int(round(period_s / tick_s)))
    return (k * ticks_per_period // num_robots) * tick_s

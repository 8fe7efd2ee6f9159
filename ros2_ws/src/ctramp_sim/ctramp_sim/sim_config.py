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

# name -> (default, description)
PARAMETERS: dict[str, tuple[object, str]] = {
    "seed": (0, "terrain and start-pose seed (used when terrain_file is empty)"),
    "terrain_file": ("", "terrain .png or .npy (with .json sidecar); empty = generate from seed"),
    "size_m": (30.0, "edge length of the generated world [m]"),
    "cells": (256, "cells per edge of the generated terrain"),
    "obstacle_density": (0.12, "fraction of generated cells that are obstacles"),
    "num_robots": (1, f"number of Jackals, 1..{MAX_ROBOTS}"),
    "start_poses": (None, "flat x, y, yaw per robot [m, m, rad] (doubles); unset = sample free starts"),
    "start_separation_m": (2.0, "minimum distance between sampled start poses [m]"),
    "lidar_channels": (16, "LiDAR channels over the vertical field of view"),
    "lidar_vertical_fov_deg": (30.0, "LiDAR vertical field of view, symmetric [deg]"),
    "lidar_horizontal_steps": (360, "LiDAR azimuth steps per revolution"),
    "lidar_rate_hz": (10.0, "LiDAR scan rate [Hz]"),
    "lidar_range_m": (12.0, "LiDAR maximum range [m]"),
    "lidar_noise_sigma_m": (0.01, "LiDAR Gaussian range noise [m]"),
    "lidar_threads": (2, "rayTestBatch threads, pybullet ray caster only (0 = Bullet decides)"),
    "lidar_ray_caster": ("horizon", "LiDAR ray caster: horizon (numpy, one ground track per azimuth; 2.4-2.7x "
                                    "less CPU than pybullet), heightfield (numpy, per ray) or pybullet (rayTestBatch on "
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
            raise ParameterError("terrain_file", f"cannot load {p['terrain_file']!r}: {exc}") from exc
    _require(p["size_m"] > 0, "size_m", f"must be > 0, got {p['size_m']}")
    _require(8 <= p["cells"] <= 4096, "cells", f"must be in 8..4096, got {p['cells']}")
    _require(0 <= p["obstacle_density"] < 1, "obstacle_density", "must be in [0, 1)")
    return generate_terrain(TerrainConfig(size_m=p["size_m"], cells=p["cells"],
                                          obstacle_density=p["obstacle_density"]), int(p["seed"]))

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
              "lidar_threads": p["lidar_threads"] >= 0}
    for name, ok in checks.items():
        _require(ok, name, f"out of range: {p[name]}")
    _require(p["lidar_channels"] * p["lidar_horizontal_steps"] <= 16383 * 4, "lidar_horizontal_steps",
             "too many rays per scan")
    return LidarConfig(channels=p["lidar_channels"], vertical_fov_deg=p["lidar_vertical_fov_deg"],
                       horizontal_steps=p["lidar_horizontal_steps"], rate_hz=p["lidar_rate_hz"],
                       max_range_m=p["lidar_range_m"], range_noise_sigma_m=p["lidar_noise_sigma_m"],
                       num_threads=p["lidar_threads"], seed=int(p["seed"]))


def scan_phase_s(k: int, num_robots: int, period_s: float, tick_s: float, stagger: bool) -> float:
    """Sim time of robot k's first scan: 0, or with stagger k/num_robots of a LiDAR period rounded down
    to a whole tick (6 robots, 5 ticks per period: 0, 0, 1, 2, 3, 4 ticks), so no tick casts them all."""
    if not stagger or num_robots <= 1:
        return 0.0
    ticks_per_period = max(1, int(round(period_s / tick_s)))
    return (k * ticks_per_period // num_robots) * tick_s

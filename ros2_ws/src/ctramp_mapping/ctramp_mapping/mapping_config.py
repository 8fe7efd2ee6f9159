"""Parameters of the mapping node: one dataclass, descriptions, validation (no rclpy)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ctramp_common.frames import RigidTransform
from ctramp_mapping.elevation_map import ElevationMapConfig
from ctramp_mapping.layers import ObstacleConfig
from ctramp_mapping.odometry_buffer import OdometryBufferConfig


# The sim's Jackal mount (ctramp_sim.jackal.JackalSpec.lidar_offset_m: 0.25 - 0.098 + 0.04 m up, level).
DEFAULT_LIDAR_EXTRINSIC = (0.0, 0.0, 0.192, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ExtrinsicChoice:
    transform: RigidTransform   # lidar frame -> base_link
    source: str                 # "lidar_extrinsic", "lidar_offset_xyz" (deprecated) or "default"
    explicit: bool              # set by a parameter (a /tf_static that disagrees gets a warning)

    def describe(self) -> str:
        values = ", ".join(f"{v + 0.0:.4g}" for v in self.transform.xyz_rpy())   # + 0.0: no "-0"
        return f"{self.source} [{values}] (x y z [m] roll pitch yaw [rad])"


@dataclass(frozen=True)
class MappingNodeConfig:
    robot_id: str = "robot1"
    map_frame: str = "map"
    cloud_frame: str = ""                     # "" = "<robot_id>/lidar"
    # LiDAR mount in base_link, x y z roll pitch yaw [m, rad]; None = unset (see lidar_extrinsic_choice).
    lidar_extrinsic: tuple[float, ...] | None = None
    lidar_offset_xyz: tuple[float, ...] | None = None   # deprecated alias of lidar_extrinsic: x y z only
    publish_rate_hz: float = 2.0              # map layers; 0 = only on service / every N scans
    publish_every_n_scans: int = 0            # also publish after every N fused scans; 0 = off
    trajectory_rate_hz: float = 2.0
    trajectory_min_distance_m: float = 0.1
    odom_buffer_size: int = 2000
    odom_max_gap_s: float = 0.5
    odom_tolerance_s: float = 0.1
    cloud_wait_s: float = 0.5                 # a cloud newer than the newest odometry waits this long
    obstacle_height_m: float = 0.6
    ground_window_m: float = 1.2
    step_height_m: float = 0.45               # 0 = no step (wall) test
    step_window_m: float = 0.6
    height_max_m: float = 1.0
    max_stamp_ahead_s: float = 5.0           # odometry stamped further ahead of the node's clock is dropped
    checkpoint_dir: str = ""                  # "" = no checkpoints; run_stack.py: <log-dir>/<run>/checkpoints
    checkpoint_period_s: float = 5.0          # 0 = only at shutdown

    def validate(self) -> None:
        checks = [
            ("robot_id", bool(self.robot_id) and "/" not in self.robot_id),
            ("map_frame", bool(self.map_frame)),
            ("lidar_extrinsic", self.lidar_extrinsic is None
             or (len(self.lidar_extrinsic) == 6 and bool(np.isfinite(self.lidar_extrinsic).all()))),
            ("lidar_offset_xyz", self.lidar_offset_xyz is None
             or (len(self.lidar_offset_xyz) == 3 and bool(np.isfinite(self.lidar_offset_xyz).all()))),
            ("publish_rate_hz", 0.0 <= self.publish_rate_hz <= 100.0),
            ("publish_every_n_scans", self.publish_every_n_scans >= 0),
            ("trajectory_rate_hz", 0.0 < self.trajectory_rate_hz <= 100.0),
            ("trajectory_min_distance_m", self.trajectory_min_distance_m >= 0.0),
            ("odom_buffer_size", self.odom_buffer_size >= 2),
            ("odom_max_gap_s", self.odom_max_gap_s > 0.0),
            ("odom_tolerance_s", self.odom_tolerance_s >= 0.0),
            ("cloud_wait_s", self.cloud_wait_s >= 0.0),
            ("obstacle_height_m", self.obstacle_height_m > 0.0),
            ("ground_window_m", self.ground_window_m > 0.0),
            ("step_height_m", self.step_height_m >= 0.0),
            ("step_window_m", self.step_window_m > 0.0),
            ("height_max_m", self.height_max_m > 0.0),
            ("max_stamp_ahead_s", self.max_stamp_ahead_s >= 0.0),
            ("checkpoint_period_s", 0.0 <= self.checkpoint_period_s < float("inf")),
        ]
        for name, ok in checks:
            if not ok:
                raise ValueError(f"parameter {name} is invalid: {getattr(self, name)!r}")

        if self.lidar_extrinsic is not None and self.lidar_offset_xyz is not None:
            raise ValueError("parameter lidar_offset_xyz is invalid: it is the deprecated alias of "
                             "lidar_extrinsic; set only lidar_extrinsic")

    def lidar_extrinsic_choice(self) -> ExtrinsicChoice:
        """The configured LiDAR mount: lidar_extrinsic, else the deprecated lidar_offset_xyz (no
        rotation), else DEFAULT_LIDAR_EXTRINSIC. A /tf_static base_link -> lidar replaces it."""
        if self.lidar_extrinsic is not None:
            return ExtrinsicChoice(RigidTransform.from_xyz_rpy(self.lidar_extrinsic), "lidar_extrinsic", True)
        if self.lidar_offset_xyz is not None:
            return ExtrinsicChoice(RigidTransform.from_xyz_rpy((*self.lidar_offset_xyz, 0.0, 0.0, 0.0)),
                                   "lidar_offset_xyz", True)
        return ExtrinsicChoice(RigidTransform.from_xyz_rpy(DEFAULT_LIDAR_EXTRINSIC), "default", False)

    @property
    def expected_cloud_frame(self) -> str:
        return self.cloud_frame or f"{self.robot_id}/lidar"

    def obstacle_config(self) -> ObstacleConfig:
        return ObstacleConfig(self.obstacle_height_m, self.ground_window_m, self.step_height_m, self.step_window_m)

    def odometry_buffer_config(self) -> OdometryBufferConfig:
        return OdometryBufferConfig(self.odom_buffer_size, self.odom_max_gap_s, self.odom_tolerance_s)


DESCRIPTIONS: dict[str, str] = {
    "robot_id": "robot name, e.g. robot1 (trajectory robot_id, default cloud frame <robot_id>/lidar)",
    "map_frame": "frame of odometry poses and of the published maps",
    "cloud_frame": "frame_id clouds must carry; empty = <robot_id>/lidar; other frames are dropped",
    "lidar_extrinsic": "[m, rad] LiDAR frame in base_link: x y z roll pitch yaw, used until /tf_static gives "
                       "base_link -> the cloud frame (which wins); unset = lidar_offset_xyz, else 0 0 0.192 0 0 0",
    "lidar_offset_xyz": "deprecated alias of lidar_extrinsic: [m] x y z, no rotation",
    "publish_rate_hz": "[Hz] rate of map/elevation_map/obstacles when changed; 0 = service/every-N only",
    "publish_every_n_scans": "also publish after every N fused scans; 0 = off",
    "trajectory_rate_hz": "[Hz] rate of the trajectory topic when it has new points",
    "trajectory_min_distance_m": "[m] keep a trajectory point once the robot moved this far in xy",
    "odom_buffer_size": "odometry poses kept for interpolation",
    "odom_max_gap_s": "[s] no interpolation across a longer gap in odometry (cloud dropped)",
    "odom_tolerance_s": "[s] a cloud this close outside the odometry span uses the end pose",
    "cloud_wait_s": "[s] how long a cloud newer than the newest odometry waits for it",
    "obstacle_height_m": "[m] obstacle = higher than this above the local ground",
    "ground_window_m": "[m] square window of the local-ground min filter",
    "step_height_m": "[m] obstacle also = higher than this above the min over step_window_m (walls); 0 = off",
    "step_window_m": "[m] square window of the step (wall) test",
    "height_max_m": "[m] full scale of the OccupancyGrid heightmap encoding",
    "max_stamp_ahead_s": "[s] odometry stamped further ahead of this node's clock is dropped; 0 = no check",
    "checkpoint_dir": "directory of <robot_id>.mapping.npz (map + trajectory, restored at start); empty = off",
    "checkpoint_period_s": "[s] checkpoint period (also written at shutdown); 0 = only at shutdown",
    "size_m": "[m] edge length of the square map (fixed at origin_x_m/origin_y_m, or rolling around the robot)",
    "cells": "cells per map edge",
    "origin_x_m": "[m] map-frame x of the corner of cell (0, 0); a rolling map starts there, moves by whole cells",
    "origin_y_m": "[m] map-frame y of the corner of cell (0, 0); a rolling map starts there, moves by whole cells",
    "sensor_noise_k": "height variance per squared range: sigma^2 = k * range^2 + floor",
    "sensor_noise_floor_m2": "[m^2] height variance floor of one measurement",
    "min_variance_m2": "[m^2] lower bound of a fused cell's variance",
    "min_range_m": "[m] returns closer than this (the robot itself) are dropped",
    "max_range_m": "[m] returns farther than this are dropped",
    "min_point_z_m": "[m] ground tolerance: points below this map-frame z are dropped",
    "max_height_above_sensor_m": "[m] points higher than this above the sensor are dropped",
    "cell_height_quantile": "per-cell per-scan measurement quantile of point heights (1 = max)",
    "mahalanobis_gate": "[sigma] measurements within this are Kalman-fused",
    "reset_after_strikes": "consecutive contradicting lower measurements that reset a cell",
    "stamp_tolerance_s": "[s] a cloud older than the newest fused one by more is out of order",
    "rolling": "robot-centric map: the size_m square follows the robot, shifting by whole cells; "
               "false = fixed at origin_x_m/origin_y_m",
    "rolling_threshold_m": "[m, < size_m / 2] a rolling map re-centres on the LiDAR once it is this far "
                           "(x or y) from the centre",
}


_LIVE = {"dynamic": True}
# what may change while the node runs (ros2 param set: the obstacle layer, publishing, waiting) and
# the values each parameter takes; the rest (robot, frames, mount, map geometry, fusion) is read-only.
RULES: dict[str, dict[str, Any]] = {
    "publish_rate_hz": {**_LIVE, "ge": 0.0, "le": 100.0},
    "publish_every_n_scans": {**_LIVE, "ge": 0},
    "trajectory_rate_hz": {**_LIVE, "gt": 0.0, "le": 100.0},
    "trajectory_min_distance_m": {**_LIVE, "ge": 0.0},
    "odom_buffer_size": {"ge": 2},
    "odom_max_gap_s": {"gt": 0.0},
    "odom_tolerance_s": {"ge": 0.0},
    "cloud_wait_s": {**_LIVE, "ge": 0.0},
    "obstacle_height_m": {**_LIVE, "gt": 0.0},
    "ground_window_m": {**_LIVE, "gt": 0.0},
    "step_height_m": {**_LIVE, "ge": 0.0},
    "step_window_m": {**_LIVE, "gt": 0.0},
    "height_max_m": {**_LIVE, "gt": 0.0},
    "max_stamp_ahead_s": {**_LIVE, "ge": 0.0},
    "checkpoint_period_s": {"ge": 0.0},
}


def parameter_defaults() -> dict[str, Any]:
    """Every parameter name -> default (node and elevation-map fields, flat, no clashes)."""
    out: dict[str, Any] = {}
    for cls in (MappingNodeConfig, ElevationMapConfig):
        for f in dataclasses.fields(cls):
            value = f.default
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def _coerce(default: Any, value: Any, name: str) -> Any:
    if isinstance(default, bool):
        return bool(value)
    if isinstance(default, int):
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"parameter {name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, str) or value is None:
            raise ValueError(f"parameter {name} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, list) or default is None:   # None: an unset-able double array
        return None if value is None else tuple(float(v) for v in value)
    return str(value)


def configs_from_parameters(values: dict[str, Any]) -> tuple[MappingNodeConfig, ElevationMapConfig]:
    """Build and validate both configs; ValueError names the offending parameter."""
    defaults = parameter_defaults()
    unknown = set(values) - set(defaults)
    if unknown:
        raise ValueError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    typed = {k: _coerce(defaults[k], values.get(k, defaults[k]), k) for k in defaults}
    node_names = {f.name for f in dataclasses.fields(MappingNodeConfig)}
    node_cfg = MappingNodeConfig(**{k: v for k, v in typed.items() if k in node_names})
    map_cfg = ElevationMapConfig(**{k: v for k, v in typed.items() if k not in node_names})
    node_cfg.validate()
    try:
        map_cfg.validate()
    except ValueError as exc:
        raise ValueError(str(exc).replace("ElevationMapConfig.", "parameter ")) from None
    return node_cfg, map_cfg

"""VLP-16-like spinning LiDAR model: ray pattern, world rays, hits -> sensor-frame points.

The ray casting itself is done by the world (pybullet rayTestBatch); this module holds
the geometry and noise, so it needs no physics client. Unit ray directions are computed
once in the sensor frame; per scan only a rotation and a scale are applied.

Rays start at min_range_m from the sensor: the robot's own body lies within that radius,
so rays neither hit it nor lose the scene behind it (hits on excluded bodies are still
filtered by body id). Rays that hit nothing within max_range_m are dropped, and each return is
lost with probability dropout_prob (absorbed or specular returns of a real sensor).

The sensor frame (robotN/lidar) is the mount frame: x forward, z up along the spin axis. It sits
at JackalSpec.lidar_offset_m in base_link, rotated by the mount (LidarConfig.mount_pitch_deg about
base_link's y axis; positive pitches the front down, REP-103). The sim publishes exactly that
mount on /tf_static (SimWorld.lidar_extrinsic).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctramp_common.frames import rpy_to_rotation

MAX_RAYS_PER_BATCH = 16383  # pybullet returns at most this many results per rayTestBatch call


@dataclass(frozen=True)
class LidarConfig:
    channels: int = 16
    vertical_fov_deg: float = 30.0    # symmetric: -15 .. +15 deg
    horizontal_steps: int = 360       # azimuth steps per revolution
    rate_hz: float = 10.0
    max_range_m: float = 12.0
    min_range_m: float = 0.4          # beyond the robot's own footprint (half-diagonal 0.33 m)
    range_noise_sigma_m: float = 0.01
    num_threads: int = 2              # rayTestBatch threads (0 = let Bullet decide)
    seed: int = 0                     # noise generator seed
    mount_pitch_deg: float = 0.0      # sensor pitch in base_link, about y; + = front down [deg]
    dropout_prob: float = 0.0         # probability that a return is lost (before the range noise)

    def __post_init__(self) -> None:
        if self.channels < 1 or self.horizontal_steps < 1:
            raise ValueError("channels and horizontal_steps must be >= 1")
        if not 0 <= self.vertical_fov_deg < 180:
            raise ValueError(f"vertical_fov_deg must be in [0, 180), got {self.vertical_fov_deg}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz}")
        if self.range_noise_sigma_m < 0 or self.num_threads < 0:
            raise ValueError("range_noise_sigma_m and num_threads must be >= 0")
        if not -90.0 < self.mount_pitch_deg < 90.0:
            raise ValueError(f"mount_pitch_deg must be in (-90, 90), got {self.mount_pitch_deg}")
        if not 0.0 <= self.dropout_prob < 1.0:
            raise ValueError(f"dropout_prob must be in [0, 1), got {self.dropout_prob}")

    @property
    def num_rays(self) -> int:
        return self.channels * self.horizontal_steps

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def mount_rotation(self) -> np.ndarray:
        """(3, 3) sensor -> base_link rotation of the mount."""
        return rpy_to_rotation(0.0, np.radians(self.mount_pitch_deg), 0.0)


@dataclass(frozen=True, eq=False)
class LidarScan:
    points_sensor: np.ndarray    # (N, 3) float32, sensor frame
    sensor_position: np.ndarray  # (3,) float64, sensor origin in map
    sensor_rotation: np.ndarray  # (3, 3) float64, sensor -> map rotation
    stamp_s: float               # sim time of the scan

    def points_map(self) -> np.ndarray:
        """(N, 3) float32 points in the map frame."""
        return (self.points_sensor @ self.sensor_rotation.T.astype(np.float32)
                + self.sensor_position.astype(np.float32))


def ray_directions(cfg: LidarConfig) -> np.ndarray:
    """(channels * horizontal_steps, 3) unit vectors in the sensor frame, azimuth-major."""
    half = np.radians(cfg.vertical_fov_deg) / 2
    elevation = np.linspace(-half, half, cfg.channels) if cfg.channels > 1 else np.zeros(1)
    azimuth = np.arange(cfg.horizontal_steps) * (2 * np.pi / cfg.horizontal_steps)
    az, el = np.meshgrid(azimuth, elevation, indexing="ij")
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return dirs.reshape(-1, 3)


class LidarModel:
    """Ray pattern and noise of one sensor; turns ray-cast results into a LidarScan."""

    def __init__(self, cfg: LidarConfig = LidarConfig(), rng: np.random.Generator | None = None) -> None:
        self.cfg = cfg
        self.directions = ray_directions(cfg)                  # (N, 3)
        self._start = self.directions * cfg.min_range_m        # (N, 3)
        self._span = cfg.max_range_m - cfg.min_range_m
        self._rng = rng if rng is not None else np.random.default_rng(cfg.seed)
        self._parent_rays: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def world_rays(self, position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(from, to) world ray end points, each (N, 3), for a sensor at (position, rotation)."""
        starts = self._start @ rotation.T + position
        ends = starts + (self.directions @ rotation.T) * self._span
        return starts, ends

    def rays_in_parent(self, sensor_offset: np.ndarray,
                       mount_rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(from, to), each (N, 3) float64, for a sensor at sensor_offset in a parent frame, rotated
        by mount_rotation (sensor -> parent; None = axes parallel).

        Constant per sensor, so cached. rayTestBatch takes the arrays as they are, ~1 ms per scan
        faster than the same rays as Python lists (and converting them to lists costs ~4 ms).
        """
        rot = np.eye(3) if mount_rotation is None else np.asarray(mount_rotation, np.float64)
        key = tuple(np.round(np.concatenate([np.asarray(sensor_offset, np.float64), rot.ravel()]), 9))
        if key not in self._parent_rays:
            directions = self.directions @ rot.T
            starts = self._start @ rot.T + np.asarray(sensor_offset, np.float64)
            self._parent_rays[key] = (np.ascontiguousarray(starts),
                                      np.ascontiguousarray(starts + directions * self._span))
        return self._parent_rays[key]

    def scan_from_hits(self, hit_body: np.ndarray, hit_fraction: np.ndarray, exclude_bodies: set[int] | tuple,
                       position: np.ndarray, rotation: np.ndarray, stamp_s: float) -> LidarScan:
        """Builds the scan from per-ray hit body ids (-1 = none) and hit fractions along the ray."""
        keep = hit_body >= 0
        for body in exclude_bodies:
            keep &= hit_body != body
        if self.cfg.dropout_prob > 0:   # drawn for every ray, so the pattern does not depend on the hits
            keep &= self._rng.random(keep.shape) >= self.cfg.dropout_prob
        ranges = self.cfg.min_range_m + hit_fraction[keep] * self._span
        if self.cfg.range_noise_sigma_m > 0:
            ranges = ranges + self._rng.normal(0.0, self.cfg.range_noise_sigma_m, ranges.shape)
        points = (self.directions[keep] * np.maximum(ranges, 0.0)[:, None]).astype(np.float32)
        return LidarScan(points, np.asarray(position, np.float64).copy(),
                         np.asarray(rotation, np.float64).copy(), float(stamp_s))

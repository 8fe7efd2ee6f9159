"""Robot pose/twist types and an optional odometry noise + drift model (plain numpy).

Ground truth comes from the world (SimWorld.odometry(k)); OdometryNoise turns it into
what a wheel-odometry/IMU estimate would report: white noise on every sample plus a
random-walk drift of x, y and yaw that grows with the distance travelled.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ctramp_common.transforms import quat_to_rotation, quaternion_multiply, yaw_to_quat


@dataclass(frozen=True, eq=False)
class Pose3D:
    position: np.ndarray        # (3,) [m] in map
    quaternion_xyzw: np.ndarray  # (4,) body -> map

    @property
    def yaw(self) -> float:
        x, y, z, w = self.quaternion_xyzw
        return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    def rotation(self) -> np.ndarray:
        return quat_to_rotation(self.quaternion_xyzw)

    def xy_yaw(self) -> tuple[float, float, float]:
        return float(self.position[0]), float(self.position[1]), self.yaw


@dataclass(frozen=True, eq=False)
class Twist3D:
    linear_body: np.ndarray   # (3,) [m/s] in base_link (ROS Odometry twist convention)
    angular_body: np.ndarray  # (3,) [rad/s] in base_link


@dataclass(frozen=True, eq=False)
class OdomSample:
    stamp_s: float
    pose: Pose3D
    twist: Twist3D


@dataclass(frozen=True)
class OdometryNoiseConfig:
    position_sigma_m: float = 0.0         # white noise per sample, x and y
    yaw_sigma_rad: float = 0.0            # white noise per sample
    velocity_sigma_m_s: float = 0.0       # white noise on linear velocity
    drift_m_per_sqrt_m: float = 0.0       # random-walk x/y drift, sigma per sqrt(metre travelled)
    yaw_drift_rad_per_sqrt_m: float = 0.0  # random-walk yaw drift
    seed: int = 0

    @property
    def is_zero(self) -> bool:
        return not any((self.position_sigma_m, self.yaw_sigma_rad, self.velocity_sigma_m_s,
                        self.drift_m_per_sqrt_m, self.yaw_drift_rad_per_sqrt_m))


@dataclass
class OdometryNoise:
    cfg: OdometryNoiseConfig = OdometryNoiseConfig()
    _rng: np.random.Generator = field(init=False)
    _drift_xy: np.ndarray = field(init=False)
    _drift_yaw: float = field(init=False, default=0.0)
    _last_xy: np.ndarray | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.cfg.seed)
        self._drift_xy = np.zeros(2)

    def apply(self, sample: OdomSample) -> OdomSample:
        """The noisy estimate for one ground-truth sample (stateful: drift accumulates)."""
        if self.cfg.is_zero:
            return sample
        xy = sample.pose.position[:2]
        travelled = 0.0 if self._last_xy is None else float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy.copy()
        root = np.sqrt(travelled)
        self._drift_xy += self._rng.normal(0.0, self.cfg.drift_m_per_sqrt_m * root, 2)
        self._drift_yaw += float(self._rng.normal(0.0, self.cfg.yaw_drift_rad_per_sqrt_m * root))
        position = sample.pose.position.copy()
        position[:2] += self._drift_xy + self._rng.normal(0.0, self.cfg.position_sigma_m, 2)
        d_yaw = self._drift_yaw + float(self._rng.normal(0.0, self.cfg.yaw_sigma_rad))
        q = quaternion_multiply(yaw_to_quat(d_yaw), sample.pose.quaternion_xyzw)
        linear = sample.twist.linear_body + self._rng.normal(0.0, self.cfg.velocity_sigma_m_s, 3)
        return OdomSample(sample.stamp_s, Pose3D(position, q), Twist3D(linear, sample.twist.angular_body))

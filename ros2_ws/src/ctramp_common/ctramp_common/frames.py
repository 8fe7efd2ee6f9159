"""The stack's frame tree (REP-105) and rigid transforms on plain numpy (no rclpy).

    map -> robotN/odom -> robotN/base_link -> robotN/lidar

``map`` is the shared world frame; ``robotN/odom`` drifts with robot N's odometry (map -> odom
carries the drift and is the identity when odometry is exact); odom -> base_link is the odometry
estimate; base_link -> lidar is the fixed LiDAR mount (the extrinsic, on /tf_static).

A ``RigidTransform`` maps points of its child frame into its parent frame: p_parent = R p_child + t.
``a @ b`` chains them (a: parent <- middle, b: middle <- child).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ctramp_common.transforms import quat_to_rotation, rotation_to_quat

MAP_FRAME = "map"


def odom_frame(robot_id: str) -> str:
    return f"{robot_id}/odom"


def base_frame(robot_id: str) -> str:
    return f"{robot_id}/base_link"


def lidar_frame(robot_id: str) -> str:
    return f"{robot_id}/lidar"


def rpy_to_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation of fixed-axis roll about x, then pitch about y, then yaw about z (URDF, tf2)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rotation_to_rpy(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a rotation, the inverse of rpy_to_rotation (pitch in [-pi/2, pi/2])."""
    m = np.asarray(rotation, np.float64)
    pitch = math.asin(float(np.clip(-m[2, 0], -1.0, 1.0)))
    if abs(m[2, 0]) < 1.0 - 1e-12:
        return math.atan2(m[2, 1], m[2, 2]), pitch, math.atan2(m[1, 0], m[0, 0])
    return 0.0, pitch, math.atan2(-m[0, 1], m[1, 1])   # gimbal lock: all of it in yaw


@dataclass(frozen=True, eq=False)
class RigidTransform:
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))       # (3, 3) child -> parent
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) child origin in parent

    @classmethod
    def from_quaternion(cls, translation, quaternion_xyzw) -> "RigidTransform":
        return cls(quat_to_rotation(quaternion_xyzw), np.asarray(translation, np.float64).reshape(3))

    @classmethod
    def from_xyz_rpy(cls, xyz_rpy) -> "RigidTransform":
        """From (x, y, z, roll, pitch, yaw) [m, rad], as URDF's <origin xyz rpy> and lidar_extrinsic."""
        x, y, z, roll, pitch, yaw = (float(v) for v in xyz_rpy)
        return cls(rpy_to_rotation(roll, pitch, yaw), np.array([x, y, z]))

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        return rotation_to_quat(self.rotation)

    def xyz_rpy(self) -> tuple[float, ...]:
        return (*(float(v) for v in self.translation), *rotation_to_rpy(self.rotation))

    def __matmul__(self, other: "RigidTransform") -> "RigidTransform":
        return RigidTransform(self.rotation @ other.rotation, self.rotation @ other.translation + self.translation)

    def inverse(self) -> "RigidTransform":
        r_t = self.rotation.T
        return RigidTransform(r_t, -(r_t @ self.translation))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) points of the child frame in the parent frame."""
        return np.asarray(points) @ self.rotation.T + self.translation

    def differs_from(self, other: "RigidTransform", tol_m: float = 1e-3, tol_rad: float = 1e-3) -> bool:
        """True when the translations differ by more than tol_m or the rotations by more than tol_rad."""
        d_angle = math.acos(float(np.clip((np.trace(self.rotation.T @ other.rotation) - 1) / 2, -1.0, 1.0)))
        return bool(np.linalg.norm(self.translation - other.translation) > tol_m or d_angle > tol_rad)


def map_to_odom(true_base_in_map: RigidTransform, odom_base_estimate: RigidTransform) -> RigidTransform:
    """map -> odom such that map -> odom -> base_link is the true pose: true * inverse(estimate)."""
    return true_base_in_map @ odom_base_estimate.inverse()


def map_to_odom_xyzw(true_position, true_xyzw, estimate_position, estimate_xyzw) -> tuple[tuple, tuple]:
    """map_to_odom on (position, x y z w quaternion) pairs, in plain floats: (translation, quaternion).

    The same transform as map_to_odom, ~20x cheaper than through rotation matrices (the sim
    computes it for every robot every tick)."""
    tx, ty, tz, tw = (float(v) for v in true_xyzw)
    ex, ey, ez, ew = (float(v) for v in estimate_xyzw)
    ex, ey, ez = -ex, -ey, -ez     # the conjugate: the inverse rotation
    # q = true * conj(estimate), then normalised
    qx = tw * ex + tx * ew + ty * ez - tz * ey
    qy = tw * ey - tx * ez + ty * ew + tz * ex
    qz = tw * ez + tx * ey - ty * ex + tz * ew
    qw = tw * ew - tx * ex - ty * ey - tz * ez
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    # translation = true_position - q (estimate_position): v' = v + 2 w (u x v) + 2 u x (u x v)
    vx, vy, vz = (float(v) for v in estimate_position)
    cx, cy, cz = qy * vz - qz * vy, qz * vx - qx * vz, qx * vy - qy * vx
    rx = vx + 2 * (qw * cx + qy * cz - qz * cy)
    ry = vy + 2 * (qw * cy + qz * cx - qx * cz)
    rz = vz + 2 * (qw * cz + qx * cy - qy * cx)
    px, py, pz = (float(v) for v in true_position)
    return (px - rx, py - ry, pz - rz), (qx, qy, qz, qw)

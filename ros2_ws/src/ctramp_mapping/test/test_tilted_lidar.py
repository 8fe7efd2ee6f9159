"""A tilted LiDAR (15 degrees of pitch, with the extrinsic given) maps flat ground to within 3 cm, as an
untilted one does: fusion takes points lidar -> base_link by the extrinsic (rotation and offset), then
base_link -> map by the odometry pose (as MappingNode._fuse does).

Core level: a VLP-16-like pattern ray-traced analytically onto a plane. Sim level: the sim's own ray
casters on flat terrain with a pitched mount (SimWorld.lidar_extrinsic, what the sim puts on /tf_static).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ctramp_common.frames import RigidTransform
from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig

GROUND_Z_M = 0.05
BASE_HEIGHT_M = 0.098            # base_link above the ground (the Jackal's wheel radius)
TOLERANCE_M = 0.03
PITCH = math.radians(15.0)


def vlp16_directions(steps: int = 720) -> np.ndarray:
    """(16 * steps, 3) unit rays of a 16-channel, +-15 deg spinning LiDAR in its own frame."""
    el, az = np.meshgrid(np.radians(np.linspace(-15, 15, 16)), np.arange(steps) * 2 * np.pi / steps)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)


def scan_of_plane(lidar_in_map: RigidTransform, rng: np.random.Generator, noise_m: float = 0.01,
                  max_range_m: float = 12.0) -> np.ndarray:
    """(N, 3) lidar-frame returns of the plane z = GROUND_Z_M, with Gaussian range noise."""
    d = vlp16_directions()
    dz = d @ lidar_in_map.rotation[2]                       # z of each ray in the map
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (GROUND_Z_M - lidar_in_map.translation[2]) / dz
    keep = (dz < -1e-6) & (r > 0.4) & (r < max_range_m)
    r = r[keep] + rng.normal(0.0, noise_m, keep.sum())
    return (d[keep] * r[:, None]).astype(np.float32)


def map_a_drive(mount: RigidTransform, fuse_with: RigidTransform, scans: int = 30) -> ElevationMap:
    """A robot driving diagonally across the plane, turning a little, scanned every 0.2 m; each scan
    is fused with the extrinsic ``fuse_with`` (the true mount, or a wrong one)."""
    rng = np.random.default_rng(7)
    emap = ElevationMap(ElevationMapConfig(size_m=20.0, cells=160))
    for k in range(scans):
        yaw = 0.3 + 0.05 * k
        base = RigidTransform.from_xyz_rpy((6.0 + 0.2 * k * math.cos(yaw), 6.0 + 0.2 * k * math.sin(yaw),
                                            GROUND_Z_M + BASE_HEIGHT_M, 0.0, 0.0, yaw))
        points = scan_of_plane(base @ mount, rng)
        lidar = base @ fuse_with
        stats = emap.fuse(points, lidar.rotation, lidar.translation, 0.1 * k)
        assert stats.rejected == "" and stats.n_used > 1000
    return emap


def flatness_error_m(emap: ElevationMap, ground_z_m: float) -> float:
    observed = emap.known & (emap.point_count >= 2)
    assert observed.sum() > 2000
    return float(np.abs(emap.elevation[observed] - ground_z_m).max())


@pytest.mark.parametrize("pitch", [0.0, PITCH], ids=["level", "pitched_15deg"])
def test_flat_ground_maps_flat_with_the_extrinsic_given(pitch: float) -> None:
    mount = RigidTransform.from_xyz_rpy((0.1, 0.0, 0.192, 0.0, pitch, 0.0))
    assert flatness_error_m(map_a_drive(mount, mount), GROUND_Z_M) <= TOLERANCE_M


def test_the_rotation_matters_a_pitched_scan_fused_level_is_not_flat() -> None:
    mount = RigidTransform.from_xyz_rpy((0.1, 0.0, 0.192, 0.0, PITCH, 0.0))
    offset_only = RigidTransform(np.eye(3), mount.translation)
    assert flatness_error_m(map_a_drive(mount, offset_only), GROUND_Z_M) > 10 * TOLERANCE_M


@pytest.mark.parametrize("pitch_deg", [0.0, 15.0], ids=["level", "pitched_15deg"])
def test_the_sims_pitched_lidar_maps_flat_terrain_flat(pitch_deg: float) -> None:
    sim = pytest.importorskip("ctramp_sim.world")
    from ctramp_sim.lidar import LidarConfig
    from ctramp_sim.terrain import Terrain

    emap = ElevationMap(ElevationMapConfig(size_m=30.0, cells=256))
    with sim.SimWorld(Terrain.flat(height_m=GROUND_Z_M), [(8.0, 10.0, 0.4)],
                      LidarConfig(mount_pitch_deg=pitch_deg), ray_caster="horizon") as world:
        mount = world.lidar_extrinsic           # what the sim publishes on /tf_static
        world.set_cmd_vel(0, 1.0, 0.1)
        for _ in range(30):
            world.step_for(0.1)
            pose = world.robot_pose(0)
            lidar = RigidTransform(pose.rotation(), pose.position) @ mount
            scan = world.scan(0)
            assert emap.fuse(scan.points_sensor, lidar.rotation, lidar.translation, scan.stamp_s).rejected == ""
    assert flatness_error_m(emap, GROUND_Z_M) <= TOLERANCE_M

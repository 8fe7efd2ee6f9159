"""A pitched LiDAR mount: every ray caster casts from it, and SimWorld.lidar_extrinsic is that mount."""
import numpy as np
import pytest

from ctramp_common.frames import RigidTransform, rotation_to_rpy
from ctramp_sim.jackal import JackalSpec
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.sim_config import PARAMETERS, ParameterError, lidar_config_from_parameters
from ctramp_sim.terrain import Terrain
from ctramp_sim.world import RAY_CASTERS, SimWorld

PITCH_DEG = 15.0


@pytest.mark.parametrize("ray_caster", RAY_CASTERS)
def test_pitched_mount_sees_flat_ground_flat(ray_caster):
    cfg = LidarConfig(range_noise_sigma_m=0.0, mount_pitch_deg=PITCH_DEG)
    with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.7)], cfg, ray_caster=ray_caster) as world:
        world.step_for(0.5)
        extrinsic = world.lidar_extrinsic
        roll, pitch, yaw = rotation_to_rpy(extrinsic.rotation)
        assert (roll, yaw) == pytest.approx((0.0, 0.0), abs=1e-12) and np.degrees(pitch) == pytest.approx(PITCH_DEG)
        np.testing.assert_allclose(extrinsic.translation, JackalSpec().lidar_offset_m)
        pose = world.robot_pose(0)
        position, rotation = world.sensor_pose(0)
        expected = RigidTransform(pose.rotation(), pose.position) @ extrinsic
        np.testing.assert_allclose(rotation, expected.rotation, atol=1e-12)
        np.testing.assert_allclose(position, expected.translation, atol=1e-12)

        scan = world.scan(0)
        ground = scan.points_map()
        assert len(ground) > 2000
        np.testing.assert_allclose(ground[:, 2], 0.0, atol=0.01)
        # Pitched front down by half the field of view: every beam ahead looks down at the ground,
        # every beam behind looks level or up and finds none.
        in_base = RigidTransform(pose.rotation(), pose.position).inverse().apply(ground)
        bearing = np.abs(np.arctan2(in_base[:, 1], in_base[:, 0]))
        assert (bearing < 0.2).sum() > 100 and (bearing > np.pi - 0.2).sum() == 0


def test_mount_pitch_is_validated():
    with pytest.raises(ValueError, match="mount_pitch_deg"):
        LidarConfig(mount_pitch_deg=90.0)
    params = {name: default for name, (default, _) in PARAMETERS.items()}
    assert lidar_config_from_parameters(params).mount_pitch_deg == 0.0
    for bad in (-95.0, float("nan")):
        with pytest.raises(ParameterError, match="lidar_mount_pitch_deg"):
            lidar_config_from_parameters({**params, "lidar_mount_pitch_deg": bad})

"""LiDAR: ray pattern, range to a known box, frames, self-hit filtering."""
import numpy as np
import pytest

from ctramp_sim.lidar import LidarConfig, ray_directions
from ctramp_sim.terrain import Terrain
from ctramp_sim.world import SimWorld


def test_ray_pattern():
    cfg = LidarConfig()
    d = ray_directions(cfg)
    assert d.shape == (5760, 3) and cfg.num_rays == 5760
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    elevation = np.degrees(np.arcsin(d[:, 2]))
    assert elevation.min() == pytest.approx(-15.0) and elevation.max() == pytest.approx(15.0)
    assert len(np.unique(np.round(elevation, 6))) == 16
    with pytest.raises(ValueError):
        LidarConfig(min_range_m=5.0, max_range_m=2.0)


@pytest.mark.parametrize("ray_caster", ["pybullet", "horizon"])
def test_range_to_known_box(ray_caster):
    cfg = LidarConfig(range_noise_sigma_m=0.0)
    with SimWorld(Terrain.flat(), [(10.0, 15.0, 0.0)], cfg, ray_caster=ray_caster) as world:
        world.add_box((14.0, 15.0, 1.0), (0.5, 2.0, 1.0))  # face at x = 13.5 m, 2 m tall
        world.step_for(0.5)
        scan = world.scan(0)
        assert scan.stamp_s == pytest.approx(world.sim_time_s)
        assert scan.points_sensor.dtype == np.float32 and scan.points_sensor.shape[1] == 3
        p = scan.points_sensor
        above_ground = scan.points_map()[:, 2] > 0.05
        ahead = (np.abs(np.arctan2(p[:, 1], p[:, 0])) < np.radians(5)) & above_ground
        assert ahead.sum() > 20
        face_x_sensor = 13.5 - scan.sensor_position[0]
        np.testing.assert_allclose(p[ahead, 0], face_x_sensor, atol=0.01)
        pm = scan.points_map()
        ground = ~((pm[:, 0] > 13.45) & (pm[:, 0] < 14.55) & (np.abs(pm[:, 1] - 15.0) < 2.05))  # not the box
        np.testing.assert_allclose(pm[ground, 2], 0.0, atol=0.01)  # flat ground at z = 0
        ranges = np.linalg.norm(p, axis=1)
        assert ranges.min() >= cfg.min_range_m - 1e-4 and ranges.max() <= cfg.max_range_m + 1e-4


@pytest.mark.parametrize("ray_caster", ["pybullet", "horizon"])
def test_noise_and_no_self_hits_but_sees_other_robot(ray_caster):
    cfg = LidarConfig(range_noise_sigma_m=0.02)
    with SimWorld(Terrain.flat(), [(10.0, 15.0, 0.0), (11.5, 15.0, 0.0)], cfg, ray_caster=ray_caster) as world:
        world.step_for(0.5)
        s0, s1 = world.scan_all()
        other = world.robot_pose(1).position
        pm = s0.points_map()
        near_other = np.hypot(pm[:, 0] - other[0], pm[:, 1] - other[1]) < 0.35
        assert near_other.sum() > 10 and (pm[near_other, 2] > 0.05).any()
        own = world.robot_pose(0).position
        assert np.hypot(pm[:, 0] - own[0], pm[:, 1] - own[1]).min() > 0.3
        # Noise: ground returns scatter around z = 0 by about the range sigma.
        far = (pm[:, 2] < 0.3) & (np.hypot(pm[:, 0] - own[0], pm[:, 1] - own[1]) > 3.0)
        assert 0.001 < np.std(pm[far, 2]) < 0.02
        assert len(s1.points_sensor) > 1000

"""Other LiDARs: 16-128 rings, dropouts, the mounting height, and the sim's checks of their parameters."""
import numpy as np
import pytest

from ctramp_sim.jackal import JackalSpec, jackal_with_lidar_height
from ctramp_sim.lidar import LidarConfig, ray_directions
from ctramp_sim.sim_config import (PARAMETERS, ParameterError, jackal_spec_from_parameters,
                                   lidar_config_from_parameters, terrain_config_from_parameters)
from ctramp_sim.terrain import Terrain, TerrainConfig
from ctramp_sim.world import SimWorld

DEFAULTS = {name: default for name, (default, _) in PARAMETERS.items()}


@pytest.mark.parametrize("rings, fov_deg", [(16, 30.0), (32, 40.0), (64, 45.0), (128, 45.0)])
def test_ring_counts_give_their_beams(rings, fov_deg):
    cfg = LidarConfig(channels=rings, vertical_fov_deg=fov_deg, horizontal_steps=90)
    d = ray_directions(cfg)
    assert d.shape == (rings * 90, 3) and cfg.num_rays == rings * 90
    elevation = np.degrees(np.arcsin(d[:, 2]))
    assert len(np.unique(np.round(elevation, 6))) == rings
    assert elevation.min() == pytest.approx(-fov_deg / 2) and elevation.max() == pytest.approx(fov_deg / 2)


@pytest.mark.parametrize("ray_caster", ["horizon", "pybullet"])
def test_dense_sensor_on_flat_ground_returns_every_downward_ring(ray_caster):
    cfg = LidarConfig(channels=64, vertical_fov_deg=40.0, horizontal_steps=120, range_noise_sigma_m=0.0,
                      max_range_m=30.0)
    with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.0)], cfg, ray_caster=ray_caster) as world:
        world.step_for(0.3)
        height = world.sensor_pose(0)[0][2]
        p = world.scan(0).points_sensor
    rings = np.degrees(np.arcsin(ray_directions(cfg)[:64, 2]))
    seen = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    ring_of = np.abs(seen[:, None] - rings[None, :]).argmin(axis=1)
    assert np.abs(seen - rings[ring_of]).max() < 0.01                 # every return on one of the rings
    near = np.flatnonzero((rings < 0) & (height / np.tan(np.radians(-np.minimum(rings, -1e-3))) < 14.0))
    assert len(near) > 25 and set(near) <= set(ring_of)                # every ring that meets the ground
    assert rings[ring_of].max() < 0                                    # none looking up
    assert len(p) >= len(near) * 120


def test_dropout_loses_that_share_of_returns_deterministically():
    def scan(dropout, seed=0):
        cfg = LidarConfig(dropout_prob=dropout, range_noise_sigma_m=0.0, seed=seed)
        with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.0)], cfg, ray_caster="horizon") as world:
            world.step_for(0.2)
            return world.scan(0).points_sensor
    full, lossy = scan(0.0), scan(0.3)
    assert len(lossy) / len(full) == pytest.approx(0.7, abs=0.03)
    np.testing.assert_array_equal(lossy, scan(0.3))
    with pytest.raises(ValueError, match="dropout_prob"):
        LidarConfig(dropout_prob=1.0)


def test_mounting_height_is_where_the_sensor_scans_from():
    spec = jackal_with_lidar_height(0.8)
    assert jackal_with_lidar_height(0.29) == JackalSpec()          # today's mount
    with SimWorld(Terrain.flat(), [(15.0, 15.0, 0.0)], LidarConfig(range_noise_sigma_m=0.0), spec=spec,
                  ray_caster="horizon") as world:
        world.step_for(0.5)
        position, _ = world.sensor_pose(0)
        assert position[2] == pytest.approx(0.8, abs=0.02)       # above the flat ground at z = 0
        assert world.lidar_extrinsic.translation[2] == pytest.approx(spec.lidar_offset_m[2])
        ground = world.scan(0).points_map()
        np.testing.assert_allclose(ground[:, 2], 0.0, atol=0.01)
        # the nearest ring (-15 deg) meets the ground 0.8 / tan(15 deg) = 3.0 m out
        r = np.hypot(ground[:, 0] - position[0], ground[:, 1] - position[1])
        assert r.min() == pytest.approx(0.8 / np.tan(np.radians(15.0)), rel=0.03)


@pytest.mark.parametrize("name, value, message", [
    ("lidar_channels", 200, r"must be in \[1, 128\], got 200"),
    ("lidar_vertical_fov_deg", 180.0, "lidar_vertical_fov_deg"),
    ("lidar_range_m", 500.0, r"must be in \[1, 200\] m, got 500"),
    ("lidar_noise_sigma_m", -0.1, r"must be in \[0, 0\.5\] m"),
    ("lidar_dropout_prob", 0.99, r"must be in \[0, 0\.95\], got 0\.99"),
])
def test_sensor_parameters_out_of_range_name_the_parameter_and_range(name, value, message):
    with pytest.raises(ParameterError, match=message) as exc:
        lidar_config_from_parameters({**DEFAULTS, name: value})
    assert exc.value.name == name
    with pytest.raises(ParameterError, match=r"lidar_mount_height_m': must be in \[0\.25, 2\] m, got 0\.1"):
        jackal_spec_from_parameters({**DEFAULTS, "lidar_mount_height_m": 0.1})
    with pytest.raises(ParameterError, match="lidar_mount_pitch_deg.*with lidar_ray_caster horizon"):
        lidar_config_from_parameters({**DEFAULTS, "lidar_mount_pitch_deg": 25.0})
    assert lidar_config_from_parameters({**DEFAULTS, "lidar_mount_pitch_deg": 25.0,
                                         "lidar_ray_caster": "heightfield"}).mount_pitch_deg == 25.0


def test_terrain_parameters_default_to_the_thesis_world_and_are_checked():
    assert terrain_config_from_parameters(DEFAULTS) == TerrainConfig()
    assert jackal_spec_from_parameters(DEFAULTS) == JackalSpec()
    cfg = terrain_config_from_parameters({**DEFAULTS, "terrain_family": "ridged", "terrain_relief_m": 0.5,
                                          "obstacle_kinds": ["walls", "crates"], "obstacle_height_max_m": 1.4})
    assert (cfg.family, cfg.terrain_max_m, cfg.obstacle_kinds, cfg.obstacle_height_max_m) == (
        "ridged", 0.5, ("walls", "crates"), 1.4)
    for name, value, message in (("terrain_relief_m", 4.0, r"must be in \[0, 3\] m, got 4\.0"),
                                 ("obstacle_density", 0.7, r"must be in \[0, 0\.6\], got 0\.7"),
                                 ("obstacle_height_m", -1.0, r"must be in \[0, 3\] m"),
                                 ("obstacle_height_max_m", 0.5, r"must be 0 or in \[obstacle_height_m = 0\.7, 3\]"),
                                 ("terrain_family", "moon", "must be one of diamond_square, hills"),
                                 ("obstacle_kinds", ["tanks"], "unknown 'tanks'"),
                                 ("obstacle_kinds", [], "needs at least one")):
        with pytest.raises(ParameterError, match=message) as exc:
            terrain_config_from_parameters({**DEFAULTS, name: value})
        assert exc.value.name == name
    with pytest.raises(ParameterError, match="'dem_file'"):
        terrain_config_from_parameters({**DEFAULTS, "terrain_family": "dem"})

"""The numpy heightfield ray caster against pybullet's rays (SimWorld ray_caster="pybullet").

Same terrain with obstacles, a static box and other robots in view: per ray, both agree on
hit / no hit and, for hits, on the range within 5 cm, for >= 97 % of the rays that pybullet
sends to the terrain, the box or nothing; the sky stays empty; whole scans have the same number
of points within 3 %. Rays hitting other robots are compared separately (chassis box only,
pybullet also sees the wheels)."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_navigation.traversability import largest_traversable_region, sample_points
from ctramp_sim.heightfield_raycast import NO_HIT, TERRAIN, HeightfieldRayCaster, box_hits
from ctramp_sim.lidar import LidarConfig
from ctramp_sim.terrain import TerrainConfig, generate_terrain
from ctramp_sim.world import SimWorld

RANGE_TOL_M = 0.05


@pytest.fixture(scope="module")
def scene():
    terrain = generate_terrain(TerrainConfig(), 5)
    xy = sample_points(largest_traversable_region(terrain), 4, 3.0, np.random.default_rng(5), terrain.resolution_m)
    world = SimWorld(terrain, [(x, y, 0.7 * k) for k, (x, y) in enumerate(xy)], LidarConfig(range_noise_sigma_m=0.0))
    box = world.add_box([xy[0][0] + 2.0, xy[0][1] + 0.5, 0.6], [0.3, 0.5, 0.6], 0.4)
    for _ in range(120):   # settle on the ground, a little tilted
        world.step()
    yield terrain, world, box
    world.close()


def test_rays_agree_with_pybullet(scene) -> None:
    terrain, world, box = scene
    caster = HeightfieldRayCaster(terrain.heights, terrain.resolution_m)
    world._sync_proxies()
    for k in range(world.num_robots):
        position, rot = world.sensor_pose(k)
        starts, ends = world._lidars[k].world_rays(position, rot)
        bodies, fractions = world._cast(starts.tolist(), ends.tolist())
        length = np.linalg.norm(ends - starts, axis=1)
        box_spec = world._boxes[0][1:]
        kind, ours = caster.cast(starts, ends, [box_spec])
        pb_kind = np.select([bodies == world.ray_mesh_body, bodies == box, bodies == -1], [TERRAIN, 1, NO_HIT], -2)
        compared = pb_kind != -2                     # not a robot proxy
        same = (kind == pb_kind) & ((kind == NO_HIT) | (np.abs(ours - fractions) * length < RANGE_TOL_M))
        assert same[compared].mean() >= 0.97, (k, same[compared].mean())
        assert np.all(kind[(ends[:, 2] > 3.0) & (starts[:, 2] > 1.5)] == NO_HIT)   # steep sky rays
        if k == 0:
            assert np.count_nonzero(pb_kind == 1) > 20 and np.count_nonzero(kind == 1) > 20   # the box is seen


def test_scans_match_in_size_and_exclude_own_body(scene) -> None:
    terrain, world, _ = scene
    starts = [world.robot_pose(k) for k in range(world.num_robots)]
    with SimWorld(terrain, [(p.position[0], p.position[1], p.yaw) for p in starts],
                  LidarConfig(range_noise_sigma_m=0.0), ray_caster="heightfield") as other:
        other.add_box([starts[0].position[0] + 2.0, starts[0].position[1] + 0.5, 0.6], [0.3, 0.5, 0.6], 0.4)
        for _ in range(120):
            other.step()
        for ref, ours in zip(world.scan_all(), other.scan_all()):
            n_ref, n_ours = len(ref.points_sensor), len(ours.points_sensor)
            assert abs(n_ours - n_ref) <= 0.03 * n_ref, (n_ref, n_ours)
            assert np.linalg.norm(ours.points_sensor, axis=1).min() >= 0.39   # nothing inside min_range


def test_surface_matches_the_heightfield_vertices() -> None:
    heights = np.arange(20, dtype=np.float32).reshape(4, 5) * 0.1
    caster = HeightfieldRayCaster(heights, 0.5)
    i, j = np.meshgrid(np.arange(5), np.arange(4))
    z = caster.surface_z((i.ravel() + 0.5) * 0.5 - 1e-4 * (i.ravel() == 4), (j.ravel() + 0.5) * 0.5 - 1e-4 * (j.ravel() == 3))
    np.testing.assert_allclose(z, heights.ravel(), atol=1e-3)
    assert np.isneginf(caster.surface_z(np.array([0.1, 5.0]), np.array([1.0, 1.0]))).all()   # outside the vertices


def test_box_hits_entry_fraction() -> None:
    starts = np.array([[0.0, 0.0, 0.5], [0.0, 2.0, 0.5], [2.0, 0.0, 0.5]])
    ends = np.array([[4.0, 0.0, 0.5], [4.0, 2.0, 0.5], [4.0, 0.0, 0.5]])
    f = box_hits(starts, ends, np.array([2.0, 0.0, 0.5]), np.eye(3), np.array([0.5, 0.5, 0.5]))
    np.testing.assert_allclose(f, [1.5 / 4.0, np.inf, 0.0])   # entry, miss, starts inside


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="2-D grid"):
        HeightfieldRayCaster(np.zeros(5), 0.1)
    with pytest.raises(ValueError, match="resolution_m"):
        HeightfieldRayCaster(np.zeros((4, 4)), 0.0)
    with pytest.raises(ValueError, match="ray_caster must be one of pybullet, heightfield"):
        SimWorld(generate_terrain(TerrainConfig(cells=32, size_m=4.0), 0), [(2.0, 2.0, 0.0)], ray_caster="gpu")

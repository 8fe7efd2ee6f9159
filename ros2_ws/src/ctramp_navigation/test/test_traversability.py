"""Traversability: obstacles, slopes, clearance, largest region, sampling."""
import cv2
import numpy as np
import pytest

from ctramp_sim.terrain import Terrain, TerrainConfig, generate_terrain
from ctramp_navigation.traversability import (TraversabilityConfig, contains, free_mask, largest_traversable_region,
                                       obstacle_mask, sample_points, slope_deg, untraversable_mask)


@pytest.mark.parametrize("seed", [0, 4])
def test_largest_region_is_one_connected_free_component(seed):
    t = generate_terrain(TerrainConfig(), seed)
    region = largest_traversable_region(t)
    count, _ = cv2.connectedComponents(region.astype(np.uint8), connectivity=4)
    assert count == 2  # background + one region
    assert region.mean() > 0.4
    assert not (region & obstacle_mask(t)).any()
    # Clearance: every region cell is farther than the robot radius from any obstacle cell.
    obs = np.argwhere(t.obstacle_mask)
    free = np.argwhere(region)[::97]
    d = np.sqrt(((free[:, None, :] - obs[None, ::5, :]) ** 2).sum(-1)).min(1) * t.resolution_m
    assert d.min() > TraversabilityConfig().robot_radius_m - t.resolution_m


def test_slope_limit():
    n, res = 64, 0.1
    x = (np.arange(n) + 0.5) * res
    steep = np.tile(x * np.tan(np.radians(40.0)), (n, 1)).astype(np.float32)
    t = Terrain(steep, np.zeros((n, n), bool), steep, res)
    np.testing.assert_allclose(slope_deg(steep, res)[5:-5, 5:-5], 40.0, atol=0.1)
    assert untraversable_mask(t).all()
    gentle = (steep / 4).astype(np.float32)
    assert not untraversable_mask(Terrain(gentle, np.zeros((n, n), bool), gentle, res)).any()


def test_sampling_separation_and_membership():
    t = generate_terrain(TerrainConfig(), 2)
    region = largest_traversable_region(t)
    xy = sample_points(region, 20, 3.0, np.random.default_rng(0), t.resolution_m)
    assert xy.shape == (20, 2)
    assert contains(region, xy, t.resolution_m).all()
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(20, 1)].min() >= 3.0
    again = sample_points(region, 20, 3.0, np.random.default_rng(0), t.resolution_m)
    np.testing.assert_array_equal(xy, again)
    with pytest.raises(ValueError):
        sample_points(region, 10, 40.0, np.random.default_rng(0), t.resolution_m)


def test_border_margin_and_contains_outside():
    t = Terrain.flat(10.0, 50)
    free = free_mask(t)
    assert not free[0].any() and not free[:, -1].any() and free[25, 25]
    assert not contains(free, np.array([[-1.0, 5.0], [5.0, 11.0]]), t.resolution_m).any()

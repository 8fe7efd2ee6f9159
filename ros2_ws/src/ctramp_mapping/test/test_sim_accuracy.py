"""Mapping accuracy in simulation: a Jackal drives a planned route on a generated 15 m map.

The robot is driven by ctramp_sim (pybullet physics, VLP-16-like LiDAR ray-cast against the
terrain mesh, 1 cm range noise); every 0.1 s of sim time its scan is fused with the LiDAR
pose the world reports. Ground truth: terrain.heights and terrain.obstacle_mask.

Evaluation set (documented definition): observed cells (known, >= 2 points fused) except the
one-cell-wide ring of NON-obstacle cells 8-adjacent to an obstacle. The sim's surface mesh
interpolates between cell centres, so half the 0.7 m wall between a ground cell and an
obstacle cell lies inside the ground cell; its highest return is the wall, not the ground.
Obstacle cells themselves (seen only from the side) are evaluated.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

sim = pytest.importorskip("ctramp_sim.world")
from ctramp_navigation.costmap import CostmapConfig, build_costmap  # noqa: E402
from ctramp_sim.lidar import LidarConfig  # noqa: E402
from ctramp_navigation.planner import plan  # noqa: E402
from ctramp_navigation.pure_pursuit import PurePursuit  # noqa: E402
from ctramp_sim.terrain import TerrainConfig, generate_terrain  # noqa: E402
from ctramp_navigation.traversability import largest_traversable_region, sample_points  # noqa: E402

from ctramp_mapping.elevation_map import ElevationMap, ElevationMapConfig  # noqa: E402
from ctramp_mapping.layers import obstacle_mask  # noqa: E402

SIZE_M, CELLS = 15.0, 128


def drive_and_map(seed: int, max_time_s: float = 60.0, ray_caster: str = "pybullet") -> tuple[ElevationMap, object]:
    terrain = generate_terrain(TerrainConfig(size_m=SIZE_M, cells=CELLS), seed=seed)
    res = terrain.resolution_m
    rng = np.random.default_rng(seed)
    waypoints = sample_points(largest_traversable_region(terrain), 4, 4.0, rng, res)
    costmap = build_costmap(terrain.obstacle_mask, res, CostmapConfig(robot_radius_m=0.45, inflation_radius_m=1.0))
    legs = [plan(costmap, tuple(a), tuple(b)) for a, b in zip(waypoints[:-1], waypoints[1:])]
    assert all(leg is not None for leg in legs)
    path = np.vstack([waypoints[:1]] + [leg.path_xy[1:] for leg in legs])
    heading = np.arctan2(*(path[1] - path[0])[::-1])
    emap = ElevationMap(ElevationMapConfig(size_m=SIZE_M, cells=CELLS))
    follower = PurePursuit()
    follower.set_path(path)
    with sim.SimWorld(terrain, [(path[0][0], path[0][1], heading)], LidarConfig(seed=seed),
                      ray_caster=ray_caster) as world:
        while world.sim_time_s < max_time_s:
            pose = world.robot_pose(0)
            if np.hypot(*(pose.position[:2] - path[-1])) < 0.3:
                break
            world.set_cmd_vel(0, *follower.compute(pose.position[0], pose.position[1], pose.yaw, 0.1))
            world.step_for(0.1)
            scan = world.scan(0)
            stats = emap.fuse(scan.points_sensor, scan.sensor_rotation, scan.sensor_position, scan.stamp_s)
            assert stats.rejected == ""
    return emap, terrain


@pytest.mark.slow
@pytest.mark.parametrize("ray_caster", ["pybullet", "horizon"])   # SimWorld's default, the sim node's
def test_route_map_matches_ground_truth(ray_caster: str) -> None:
    emap, terrain = drive_and_map(seed=3, ray_caster=ray_caster)
    obstacles = terrain.obstacle_mask
    ring = cv2.dilate(obstacles.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~obstacles
    evaluated = emap.known & (emap.point_count >= 2) & ~ring
    assert evaluated.sum() > 0.5 * CELLS * CELLS            # the route saw most of the map
    assert (evaluated & obstacles).sum() > 100

    mae = np.abs(emap.elevation - terrain.heights)[evaluated].mean()
    assert mae <= 0.03

    predicted = obstacle_mask(emap.elevation, emap.resolution_m)
    tp = np.count_nonzero(predicted & obstacles & evaluated)
    fp = np.count_nonzero(predicted & ~obstacles & evaluated)
    fn = np.count_nonzero(~predicted & obstacles & evaluated)
    precision, recall = tp / (tp + fp), tp / (tp + fn)
    print(f"evaluated {evaluated.sum()} cells, MAE {mae * 100:.2f} cm, obstacle P {precision:.3f} R {recall:.3f}")
    assert precision >= 0.95 and recall >= 0.95

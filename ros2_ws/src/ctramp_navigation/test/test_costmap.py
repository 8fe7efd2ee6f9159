"""Costmap: obstacle layers from grids / elevation, inflation distances, footprint clearing."""
import numpy as np
import pytest

from ctramp_navigation.costmap import (CostmapConfig, build_costmap, costmap_from_elevation,
                                costmap_from_grid, disc_mask,
                                obstacle_layer_from_elevation, obstacle_layer_from_grid)

RES = 0.1


def test_grid_layer_parses_obstacle_free_unknown():
    g = np.array([[1, 0, -1], [0, 100, 0]], np.int8)
    obstacle, unknown = obstacle_layer_from_grid(g)
    # 100 switches to OccupancyGrid semantics (>= 50 obstacle); 1 then counts as free
    assert obstacle.tolist() == [[False, False, False], [False, True, False]]
    assert unknown.tolist() == [[False, False, True], [False, False, False]]
    obstacle, unknown = obstacle_layer_from_grid(np.array([[1.0, np.nan], [0.0, 0.0]]))
    assert obstacle.tolist() == [[True, False], [False, False]]
    assert unknown.tolist() == [[False, True], [False, False]]


def test_inflation_keeps_robot_radius_and_soft_cost_decays():
    obstacle = np.zeros((61, 61), bool)
    obstacle[30, 30] = True
    cfg = CostmapConfig(robot_radius_m=0.3, inflation_radius_m=1.0, soft_cost_max=3.0)
    cm = build_costmap(obstacle, RES, cfg)
    jj, ii = np.nonzero(cm.lethal)
    d = np.hypot(ii - 30, jj - 30) * RES
    # lethal exactly where the obstacle cell's edge is closer than the robot radius
    assert d.max() < 0.3 + 0.5 * RES + 1e-6
    free_near = ~cm.lethal & (np.hypot(*np.mgrid[-30:31, -30:31]) * RES < 0.3 + 0.5 * RES - 1e-6)
    assert not free_near.any()
    row = cm.cost[30, 31:]  # moving away from the obstacle along +x
    free_row = row[~cm.lethal[30, 31:]]
    assert np.all(np.diff(free_row) <= 1e-6)
    assert free_row[0] > 2.0 and free_row[-1] == 0.0
    assert cm.cost[30, 30 + 11] == 0.0  # 1.05 m clearance: outside the inflation radius


def test_unknown_optimistic_by_default_and_pessimistic_on_request():
    g = -np.ones((20, 20), np.int8)
    cm = costmap_from_grid(g, RES)
    assert not cm.lethal.any()
    cm = costmap_from_grid(g, RES, CostmapConfig(unknown_is_obstacle=True))
    assert cm.lethal.all()
    cm = costmap_from_grid(g, RES, CostmapConfig(unknown_cost=0.5))
    assert np.allclose(cm.cost, 0.5)


def test_elevation_obstacles_are_relative_to_local_ground():
    rng = np.random.default_rng(0)
    x = np.linspace(0.0, 1.0, 100)
    h = (0.3 * x[None, :] + 0.02 * rng.standard_normal((100, 100))).astype(np.float32)  # slope
    h[40:45, 70:75] += 0.7      # a 0.5 m rock on the high side
    h[10:12, 10:12] += 0.4      # a 0.4 m bump: not an obstacle
    h[80:, :20] = np.nan        # unknown
    obstacle, unknown = obstacle_layer_from_elevation(h, RES)
    assert obstacle[40:45, 70:75].all()
    assert obstacle.sum() == 25
    assert unknown[80:, :20].all() and not obstacle[80:, :20].any()
    cm = costmap_from_elevation(h, RES)
    assert cm.lethal[42, 72] and not cm.lethal[11, 11]


def test_cleared_disc_frees_robot_cell_only_nearby():
    obstacle = np.zeros((40, 40), bool)
    obstacle[20, 22] = True
    cm = build_costmap(obstacle, RES)
    robot = cm.cell_to_world(20, 20)
    assert cm.is_lethal_xy(*robot)
    cleared = cm.with_cleared_disc(float(robot[0]), float(robot[1]), 0.15)
    assert not cleared.is_lethal_xy(*robot)
    assert cleared.lethal[20, 22] and cleared.lethal[20, 24]
    assert (cm.lethal & ~cleared.lethal).sum() == disc_mask(cm.shape, RES, (0, 0), *robot, 0.15).sum()


def test_world_cell_round_trip_and_origin():
    cm = build_costmap(np.zeros((10, 20), bool), 0.5, origin_xy=(-5.0, 2.0))
    assert cm.world_to_cell(-4.9, 2.1) == (0, 0)
    assert cm.world_to_cell(4.9, 6.9) == (19, 9)
    x, y = cm.cell_to_world(19, 9)
    assert (x, y) == pytest.approx((4.75, 6.75))
    assert cm.is_lethal_xy(5.1, 3.0)  # off the grid counts as lethal


def test_config_validation():
    with pytest.raises(ValueError, match="inflation_radius_m"):
        build_costmap(np.zeros((3, 3), bool), RES, CostmapConfig(robot_radius_m=0.5,
                                                                 inflation_radius_m=0.2))

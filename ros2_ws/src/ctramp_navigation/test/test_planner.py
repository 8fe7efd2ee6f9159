"""A*: optimal-ish paths around obstacles, None when blocked, clearance, smoothing."""
import math

import numpy as np

from ctramp_navigation.costmap import CostmapConfig, build_costmap
from ctramp_navigation.planner import (PlannerConfig, astar_cells, path_blocked, plan,
                                resample_polyline)

RES = 0.1
NO_SOFT = CostmapConfig(robot_radius_m=0.3, inflation_radius_m=0.3, soft_cost_max=0.0)


def wall_map(gap: bool) -> np.ndarray:
    """100x100 (10 m) with a vertical wall at x = 5 m from y = 0 to 8 m (open above if gap)."""
    obstacle = np.zeros((100, 100), bool)
    obstacle[: 80 if gap else 100, 50] = True
    return obstacle


def path_length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def clearance_along(cm, xy: np.ndarray) -> float:
    """Minimum distance from the densely sampled path to any obstacle cell centre."""
    dense = resample_polyline(xy, 0.02)
    jj, ii = np.nonzero(cm.obstacle)
    ox, oy = cm.cell_to_world(ii, jj)
    d = np.hypot(dense[:, :1] - ox[None, :], dense[:, 1:] - oy[None, :])
    return float(d.min())


def test_free_space_path_is_straight():
    cm = build_costmap(np.zeros((100, 100), bool), RES, NO_SOFT)
    r = plan(cm, (1.0, 1.0), (9.0, 6.0))
    assert r is not None
    assert abs(path_length(r.path_xy) - math.hypot(8.0, 5.0)) < 1e-6
    assert np.allclose(r.path_xy[0], (1.0, 1.0)) and np.allclose(r.path_xy[-1], (9.0, 6.0))
    steps = np.linalg.norm(np.diff(r.path_xy, axis=0), axis=1)
    assert steps.max() <= 0.5 + 1e-9


def test_detour_around_wall_is_near_shortest_and_keeps_clearance():
    cm = build_costmap(wall_map(gap=True), RES, NO_SOFT)
    start, goal = (2.0, 2.0), (8.0, 2.0)
    r = plan(cm, start, goal)
    assert r is not None
    # shortest route passes the wall's top end (5.05, 8.0) with >= 0.35 m clearance
    corner = (5.05, 8.0 + 0.35)
    ideal = math.dist(start, corner) * 2
    length = path_length(r.path_xy)
    assert ideal - 0.05 < length < ideal * 1.05
    assert r.path_xy[:, 1].max() > 8.0
    # obstacle cell edges stay a robot radius away, up to one cell of discretisation
    assert clearance_along(cm, r.path_xy) - 0.5 * RES >= 0.3 - RES
    assert not path_blocked(cm, r.path_xy)


def test_soft_cost_pushes_path_away_from_obstacles():
    obstacle = np.zeros((100, 100), bool)
    obstacle[45:55, 45:55] = True  # 1 m box in the middle
    hard = build_costmap(obstacle, RES, NO_SOFT)
    soft = build_costmap(obstacle, RES, CostmapConfig(inflation_radius_m=1.5, soft_cost_max=5.0))
    a = plan(hard, (1.0, 4.8), (9.0, 4.8))
    b = plan(soft, (1.0, 4.8), (9.0, 4.8))
    assert a is not None and b is not None
    assert clearance_along(soft, b.path_xy) > clearance_along(hard, a.path_xy) + 0.2


def test_blocked_goal_returns_none():
    cm = build_costmap(wall_map(gap=False), RES, NO_SOFT)
    assert plan(cm, (2.0, 2.0), (8.0, 2.0)) is None
    assert astar_cells(cm.lethal, cm.cost, (20, 20), (80, 20)) is None
    # enclosed goal
    obstacle = np.zeros((100, 100), bool)
    obstacle[60:80, 60] = obstacle[60:80, 80] = True
    obstacle[60, 60:81] = obstacle[80, 60:81] = True
    cm = build_costmap(obstacle, RES, NO_SOFT)
    assert plan(cm, (1.0, 1.0), (7.0, 7.0)) is None


def test_lethal_goal_moves_to_nearest_free_cell():
    obstacle = np.zeros((100, 100), bool)
    obstacle[50, 50] = True
    cm = build_costmap(obstacle, RES, NO_SOFT)
    r = plan(cm, (1.0, 5.05), (5.05, 5.05), PlannerConfig(goal_search_radius_m=0.6))
    assert r is not None
    gi, gj = cm.world_to_cell(*r.goal_xy)
    assert not cm.lethal[gj, gi]
    assert math.dist(r.goal_xy, (5.05, 5.05)) < 0.45
    assert plan(cm, (1.0, 5.05), (5.05, 5.05), PlannerConfig(goal_search_radius_m=0.1)) is None


def test_start_inside_inflation_can_plan_out_when_cleared():
    obstacle = wall_map(gap=True)
    cm = build_costmap(obstacle, RES, NO_SOFT)
    start = (4.85, 2.0)  # 0.15 m from the wall cells, two cells deep in the lethal band
    assert cm.is_lethal_xy(*start)
    assert plan(cm, start, (2.0, 2.0)) is None
    cleared = cm.with_cleared_disc(*start, 0.35)
    r = plan(cleared, start, (2.0, 2.0))
    assert r is not None and r.path_xy[-1][0] == 2.0


def test_path_blocked_detects_new_obstacle():
    cm = build_costmap(np.zeros((100, 100), bool), RES, NO_SOFT)
    r = plan(cm, (1.0, 5.0), (9.0, 5.0))
    assert not path_blocked(cm, r.path_xy)
    obstacle = np.zeros((100, 100), bool)
    obstacle[45:55, 60] = True
    cm2 = build_costmap(obstacle, RES, NO_SOFT)
    assert path_blocked(cm2, r.path_xy)
    # the part already driven past the obstacle does not count
    past = int(np.argmax(r.path_xy[:, 0] > 7.0))
    assert not path_blocked(cm2, r.path_xy, from_index=past)


def test_random_maps_paths_are_collision_free_and_deterministic():
    rng = np.random.default_rng(3)
    obstacle = rng.random((128, 128)) < 0.03
    obstacle[:8, :8] = obstacle[-8:, -8:] = False
    cm = build_costmap(obstacle, 30.0 / 128, CostmapConfig())
    a = plan(cm, (0.5, 0.5), (29.5, 29.5))
    b = plan(cm, (0.5, 0.5), (29.5, 29.5))
    assert a is not None
    assert np.array_equal(a.path_xy, b.path_xy)
    assert not path_blocked(cm, a.path_xy)
    assert not cm.lethal[a.cells_ij[:, 1], a.cells_ij[:, 0]].any()

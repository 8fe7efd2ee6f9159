"""The planning rule with predictions: observed wins, predicted obstacles by probability,
predicted free cheap, unknown optimistic; the navigator ignores superseded predictions."""
import numpy as np
import pytest

from ctramp_navigation.costmap import CostmapConfig
from ctramp_navigation.navigator import Navigator, NavigatorConfig
from ctramp_navigation.planner import plan
from ctramp_navigation.prediction_costmap import (PredictionCostConfig, costmap_with_prediction,
                                                  planning_layers)

RES = 0.1
N = 60


def _own_map():
    """Left third observed flat ground, the rest unknown."""
    obstacle = np.zeros((N, N), bool)
    unknown = np.ones((N, N), bool)
    unknown[:, :20] = False
    return obstacle, unknown


def _prediction(block_conf: float):
    """Predicted flat ground everywhere with a 1 m high block at columns 35..40, rows 0..50."""
    h = np.zeros((N, N), np.float32)
    h[:50, 35:41] = 1.0
    c = np.full((N, N), 0.8, np.float32)
    c[:50, 35:41] = block_conf
    return h, c


def test_observed_cells_always_win():
    obstacle, unknown = _own_map()
    obstacle[10:14, 5:8] = True
    h, c = _prediction(0.9)
    h[:, :20] = 1.0  # the prediction claims a wall where the robot saw ground
    c[:, :20] = 1.0
    layers = planning_layers(obstacle, unknown, h, c, RES)
    assert not layers.predicted_obstacle_p[:, :20].any() and not layers.predicted_free_c[:, :20].any()
    assert layers.observed_obstacle[10:14, 5:8].all() and layers.observed_obstacle.sum() == 12


def test_predicted_obstacles_costed_by_probability():
    obstacle, unknown = _own_map()
    sure = costmap_with_prediction(planning_layers(obstacle, unknown, *_prediction(0.9), RES), RES)
    assert sure.lethal[10, 37]  # p 0.9 >= lethal_probability: a wall, inflated
    assert sure.lethal[10, 33]
    unsure = costmap_with_prediction(planning_layers(obstacle, unknown, *_prediction(0.3), RES), RES,
                                     pcfg=PredictionCostConfig(obstacle_cost=4.0))
    assert not unsure.lethal[10, 37]
    assert unsure.cost[10, 37] == pytest.approx(4.0 * 0.3)
    weaker = costmap_with_prediction(planning_layers(obstacle, unknown, *_prediction(0.1), RES), RES)
    assert weaker.cost[10, 37] < unsure.cost[10, 37]
    # below min_confidence the prediction is ignored: unknown, optimistic
    ignored = costmap_with_prediction(planning_layers(obstacle, unknown, *_prediction(0.01), RES), RES)
    assert ignored.cost[10, 37] == 0.0 and not ignored.lethal[10, 37]


def test_predicted_free_cheap_and_unknown_keeps_its_rule():
    obstacle, unknown = _own_map()
    h, c = _prediction(0.9)
    c[:, 45:] = 0.0  # columns 45.. not predicted: unknown
    cfg = CostmapConfig(unknown_cost=1.0)
    cm = costmap_with_prediction(planning_layers(obstacle, unknown, h, c, RES), RES, cfg)
    assert cm.cost[55, 25] == pytest.approx(1.0 * (1 - 0.8))   # predicted free: cheaper than unknown
    assert cm.cost[55, 50] == pytest.approx(1.0)                # unknown: unknown_cost
    assert cm.cost[55, 5] == 0.0                                # observed free
    # default optimistic rule: unknown is free, and so is predicted free
    cm0 = costmap_with_prediction(planning_layers(obstacle, unknown, h, c, RES), RES)
    assert cm0.cost[55, 50] == 0.0 and cm0.cost[55, 25] == 0.0 and not cm0.lethal[55, 50]
    # pessimistic: unknown is a wall, confidently predicted free cells stay open
    pess = costmap_with_prediction(planning_layers(obstacle, unknown, h, c, RES), RES,
                                   CostmapConfig(unknown_is_obstacle=True))
    assert pess.lethal[55, 55] and not pess.lethal[55, 25]


def test_planner_detours_around_a_confident_predicted_wall():
    obstacle, unknown = _own_map()
    cm = costmap_with_prediction(planning_layers(obstacle, unknown, *_prediction(0.9), RES), RES)
    result = plan(cm, (1.0, 1.0), (5.5, 1.0))
    assert result is not None
    assert result.path_xy[:, 1].max() > 5.0  # around the block's open end (rows >= 50)
    no_pred = costmap_with_prediction(planning_layers(obstacle, unknown, None, None, RES), RES)
    assert plan(no_pred, (1.0, 1.0), (5.5, 1.0)).path_xy[:, 1].max() < 2.0  # straight through


def test_shape_mismatch_raises():
    obstacle, unknown = _own_map()
    with pytest.raises(ValueError, match="shape"):
        planning_layers(obstacle, unknown, np.zeros((3, 3)), np.zeros((3, 3)), RES)


def test_navigator_ignores_superseded_prediction_and_uses_it_in_plans():
    nav = Navigator(NavigatorConfig())
    obstacle, unknown = _own_map()
    grid = np.where(unknown, -1, 0).astype(np.int8)
    with pytest.raises(ValueError, match="before any map"):
        nav.update_prediction(*_prediction(0.9), stamp_s=1.0)
    nav.update_map(grid, RES)
    nav.set_waypoints(np.array([[5.5, 1.0]]))
    assert nav.update_prediction(*_prediction(0.9), stamp_s=2.0)
    version = nav.map_version
    assert not nav.update_prediction(*_prediction(0.0), stamp_s=1.5)  # made for an older map
    assert nav.map_version == version
    nav.compute_cmd(1.0, 1.0, 0.0, 0.0)
    assert nav.path is not None and nav.path[:, 1].max() > 5.0
    layers = nav.planning_layers()
    assert layers.predicted_obstacle_p[10, 37] == pytest.approx(0.9)
    with pytest.raises(ValueError, match="!= map"):
        nav.update_prediction(np.zeros((3, 3)), np.zeros((3, 3)), stamp_s=3.0)


def test_goal_outside_map_or_inside_obstacle_is_skipped():
    grid = np.zeros((N, N), np.int8)
    grid[20:40, 20:40] = 100  # a 2 m block
    nav = Navigator(NavigatorConfig())
    nav.update_map(grid, RES)
    nav.set_waypoints(np.array([[-3.0, 1.0], [3.0, 3.0], [3.0, 1.9], [1.0, 5.0]]))
    nav.compute_cmd(1.0, 1.0, 0.0, 0.0)
    nav.compute_cmd(1.0, 1.0, 0.0, 0.1)
    events = [(e.kind, e.goal_index, e.reason) for e in nav.pop_events()]
    assert events[:2] == [("goal_skipped", 0, "outside_map"), ("goal_skipped", 1, "in_obstacle")]
    # a goal at the block's edge is not "inside": the planner moves it to the nearest free cell
    nav.compute_cmd(1.0, 1.0, 0.0, 0.2)
    assert nav.goal_index == 2 and nav.path is not None

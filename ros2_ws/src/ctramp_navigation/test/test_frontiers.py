"""Frontier detection, information weighting and choice; the explorer drives a Navigator."""
import numpy as np
import pytest

from ctramp_navigation.costmap import build_costmap
from ctramp_navigation.exploration import Explorer, ExplorerConfig
from ctramp_navigation.frontiers import (FrontierConfig, choose_frontier, expected_information,
                                         find_frontiers, frontier_mask, information_weight)
from ctramp_navigation.navigator import Navigator, NavigatorConfig
from ctramp_navigation.prediction_costmap import planning_layers

RES = 0.1
N = 100


def _layers(pred_conf: float | None = None):
    """Observed: a central square 40..60; everything else unknown. Optional prediction: the
    left half (columns < 40) predicted flat ground with pred_conf."""
    unknown = np.ones((N, N), bool)
    unknown[40:60, 40:60] = False
    obstacle = np.zeros((N, N), bool)
    if pred_conf is None:
        return planning_layers(obstacle, unknown, None, None, RES)
    h = np.full((N, N), np.nan, np.float32)
    h[:, :40] = 0.0
    h[40:60, 40:60] = 0.0
    c = np.where(np.isfinite(h), pred_conf, 0.0).astype(np.float32)
    return planning_layers(obstacle, unknown, h, c, RES)


def test_frontier_mask_is_observed_free_next_to_unobserved():
    layers = _layers()
    m = frontier_mask(layers)
    assert m[40, 50] and m[59, 45] and m[50, 40] and m[50, 59]
    assert not m[50, 50] and not m[10, 10]
    layers.observed_obstacle[40, 50] = True
    assert not frontier_mask(layers)[40, 50]


def test_information_is_discounted_by_prediction_confidence():
    w = information_weight(_layers(0.75))
    assert w[50, 50] == 0.0 and w[50, 10] == pytest.approx(0.25) and w[50, 90] == 1.0
    info = expected_information(np.ones((21, 21), np.float32), RES, 0.3)
    assert info[10, 10] == pytest.approx(29.0)  # cells within 3 cells of the centre


def test_nearest_and_information_scoring():
    layers = _layers()
    cm = build_costmap(layers.observed_obstacle, RES, unknown=layers.unknown)
    fronts = find_frontiers(layers, cm, FrontierConfig(min_cluster_cells=3))
    assert len(fronts) >= 1
    cfg = FrontierConfig(sensor_range_m=1.5, min_information=10, min_goal_distance_m=0.3, segment_m=1.0)
    # no prediction: information scoring falls back to nearest frontier
    near = choose_frontier(layers, cm, (4.6, 5.0), cfg)
    assert near is not None and near.goal_xy[0] < 4.6 and near.path_length_m < 1.0
    # the left side predicted with confidence 1: nothing to learn there, go right
    pl = _layers(1.0)
    cm_p = build_costmap(pl.observed_obstacle, RES, unknown=pl.unknown)
    far = choose_frontier(pl, cm_p, (4.6, 5.0), cfg)
    assert far is not None and far.goal_xy[0] > 5.0 and far.information > 10


def test_no_reachable_frontier_returns_none_and_explorer_finishes():
    unknown = np.zeros((N, N), bool)  # everything observed: no frontier
    layers = planning_layers(np.zeros((N, N), bool), unknown, None, None, RES)
    cm = build_costmap(layers.observed_obstacle, RES, unknown=layers.unknown)
    assert choose_frontier(layers, cm, (5.0, 5.0)) is None
    nav = Navigator(NavigatorConfig())
    nav.update_map(np.zeros((N, N), np.int8), RES)
    ex = Explorer(nav, ExplorerConfig(retry_period_s=0.1, max_empty_choices=2))
    t = 0.0
    while not ex.done and t < 5.0:
        ex.update(5.0, 5.0, t)
        assert nav.compute_cmd(5.0, 5.0, 0.0, t) == (0.0, 0.0)
        t += 0.1
    assert ex.done and ex.reason == "no_reachable_frontier"


def test_explorer_sets_a_frontier_goal_and_reaches_it():
    grid = np.full((N, N), -1, np.int8)
    grid[40:60, 40:60] = 0
    nav = Navigator(NavigatorConfig())
    nav.update_map(grid, RES)
    ex = Explorer(nav, ExplorerConfig(frontiers=FrontierConfig(sensor_range_m=1.5, min_information=10,
                                                                segment_m=1.0)))
    goal = ex.update(5.0, 5.0, 0.0)
    assert goal is not None and nav.goal_xy == pytest.approx(goal.goal_xy)
    # pretend the robot arrives: the goal counts as reached and is excluded afterwards
    nav.compute_cmd(*goal.goal_xy, 0.0, 0.1)
    ex.update(*goal.goal_xy, 0.2)
    assert ex.reached == 1 and ex.goal is not None and ex.goal.goal_xy != goal.goal_xy

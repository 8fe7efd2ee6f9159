"""A rolling map moves its origin by whole cells between messages: the navigator keeps a
prediction at its place in the map frame, and the explorer's goal cell follows the grid."""
import numpy as np
import pytest

from ctramp_navigation.navigator import Navigator

RES = 0.25
N = 40                      # 10 m square
BLOCK_X, BLOCK_Y = (5.0, 6.0), (4.0, 5.0)   # map-frame extent of a predicted 1 m block


def own_map(origin_x: float) -> np.ndarray:
    """The robot has seen ground east of x = 7 m, nothing else (OccupancyGrid values)."""
    x = origin_x + (np.arange(N) + 0.5) * RES
    return np.where(np.broadcast_to(x >= 7.0, (N, N)), 0, -1).astype(np.int8)


def prediction(origin_x: float) -> tuple[np.ndarray, np.ndarray]:
    """Predicted ground with the block, made on the grid at (origin_x, 0)."""
    x = origin_x + (np.arange(N) + 0.5) * RES
    y = (np.arange(N) + 0.5) * RES
    block = ((y[:, None] > BLOCK_Y[0]) & (y[:, None] < BLOCK_Y[1])
             & (x[None, :] > BLOCK_X[0]) & (x[None, :] < BLOCK_X[1]))
    return np.where(block, 1.0, 0.0).astype(np.float32), np.ones((N, N), np.float32)


def predicted_obstacle_xy(nav: Navigator) -> set[tuple[float, float]]:
    """Map-frame centres of the cells the navigator plans as predicted obstacles."""
    res, (ox, oy) = nav.map_geometry
    j, i = np.nonzero(nav.planning_layers().predicted_obstacle_p > 0)
    return {(round(ox + (a + 0.5) * res, 3), round(oy + (b + 0.5) * res, 3)) for a, b in zip(i, j)}


def test_prediction_stays_in_place_when_the_map_moves() -> None:
    nav = Navigator()
    nav.update_map(own_map(0.0), RES, (0.0, 0.0))
    assert nav.update_prediction(*prediction(0.0), 1.0, (0.0, 0.0))
    before = predicted_obstacle_xy(nav)
    assert len(before) == 16                          # the 1 m x 1 m block, 4 x 4 cells
    nav.update_map(own_map(1.0), RES, (1.0, 0.0))     # the map moved 4 cells east
    assert predicted_obstacle_xy(nav) == before


def test_prediction_made_before_the_map_moved_lands_in_place() -> None:
    nav = Navigator()
    nav.update_map(own_map(1.0), RES, (1.0, 0.0))
    assert nav.update_prediction(*prediction(0.0), 1.0, (0.0, 0.0))
    moved = predicted_obstacle_xy(nav)
    reference = Navigator()
    reference.update_map(own_map(1.0), RES, (1.0, 0.0))
    reference.update_prediction(*prediction(1.0), 1.0, (1.0, 0.0))
    assert moved == predicted_obstacle_xy(reference) and len(moved) == 16


def test_prediction_on_another_lattice_is_refused_by_name() -> None:
    nav = Navigator()
    nav.update_map(own_map(0.0), RES, (0.0, 0.0))
    with pytest.raises(ValueError, match="not whole cells"):
        nav.update_prediction(*prediction(0.1), 1.0, (0.1, 0.0))
    nav.update_prediction(*prediction(0.0), 2.0, (0.0, 0.0))
    nav.update_map(own_map(0.1), RES, (0.1, 0.0))     # the map itself jumped off the lattice
    assert not predicted_obstacle_xy(nav)             # the prediction is dropped, not misplaced

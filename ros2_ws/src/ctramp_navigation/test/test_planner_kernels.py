"""The compiled planner loops (numba) return exactly what the Python loops return."""
from __future__ import annotations

import numpy as np
import pytest

from ctramp_navigation import planner_kernels
from ctramp_navigation.costmap import CostmapConfig, build_costmap
from ctramp_navigation.planner import astar_cells, shortcut_cells


def _random_costmap(seed: int, cells: int = 96):
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((cells, cells), bool)
    for _ in range(25):
        w, h = rng.integers(2, cells // 6, size=2)
        i, j = rng.integers(0, cells - max(w, h), size=2)
        obstacle[j:j + h, i:i + w] = True
    return build_costmap(obstacle, 30.0 / cells, CostmapConfig()), rng


@pytest.mark.skipif(not planner_kernels.COMPILED, reason="numba is not installed")
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("weight", [1.0, 1.5])
def test_compiled_and_python_loops_agree_exactly(seed: int, weight: float) -> None:
    cm, rng = _random_costmap(seed)
    free_j, free_i = np.nonzero(~cm.lethal)
    checked = 0
    for _ in range(8):
        a, b = rng.integers(0, free_i.size, size=2)
        start, goal = (int(free_i[a]), int(free_j[a])), (int(free_i[b]), int(free_j[b]))
        py = astar_cells(cm.lethal, cm.cost, start, goal, weight, compiled=False)
        nb = astar_cells(cm.lethal, cm.cost, start, goal, weight, compiled=True)
        assert (py is None) == (nb is None)
        if py is not None:
            assert py[0] == nb[0] and py[1] == nb[1] and py[2] == nb[2]   # cells, cost, expansions
            cells = np.asarray(py[0], np.intp)
            np.testing.assert_array_equal(shortcut_cells(cm, cells, compiled=False),
                                          shortcut_cells(cm, cells, compiled=True))
            checked += 1
    assert checked > 0


def test_no_path_and_trivial_queries_agree() -> None:
    lethal = np.zeros((20, 20), bool)
    lethal[:, 10] = True   # a wall: no way across
    cost = np.zeros((20, 20))
    for compiled in (False, None):
        assert astar_cells(lethal, cost, (2, 2), (15, 2), compiled=compiled) is None
        assert astar_cells(lethal, cost, (2, 2), (2, 2), compiled=compiled) == ([(2, 2)], 0.0, 0)
        cells, c, _ = astar_cells(lethal, cost, (2, 2), (2, 9), compiled=compiled)
        assert cells[0] == (2, 2) and cells[-1] == (2, 9) and c == pytest.approx(7.0)

"""The planner's two loops, A* and line-of-sight shortcutting, compiled with numba when it is installed.

``search(blocked, step, width, start, goal, heuristic_weight)`` runs the loop of
ctramp_navigation.planner.astar_cells over flat indices of a grid padded with a lethal border:
the same neighbour order, step costs, octile heuristic and tie-break (the open list holds
``(f, -g, index)`` tuples, so ties go to the deeper node, then the lower index), in the same
floating-point operations, so the compiled and the Python loop return identical paths, costs and
expansion counts. ``shortcut(lethal, cost, cells, eps)`` runs planner.shortcut_cells' loop, its
line cells computed as np.linspace would (the same t values, the same floor), so it keeps the same
cells (ctramp_navigation/test/test_planner_kernels.py checks both on random maps).

Replanning is where a robot process spends most of its CPU with six robots
(docs/performance.md), and the Python loop is its hot spot. Without numba ``COMPILED`` is False
and the planner runs its own Python loops, which are faster interpreted than these array loops. The compiled function is cached on disk
(``cache=True``), so a process after the first loads it instead of compiling it.
"""
from __future__ import annotations

import heapq
import math

import numpy as np

SQRT2 = math.sqrt(2.0)


def _search(blocked, step, width, start, goal, heuristic_weight):
    """(parent int64[n], g float64[n], expansions): parent[goal] == -2 when no path."""
    n = blocked.shape[0]
    w = width
    off = np.array([1, -1, w, -w, w + 1, w - 1, -w + 1, -w - 1], np.int64)
    dxs = np.array([1, -1, 0, 0, 1, -1, 1, -1], np.int64)
    dys = np.array([0, 0, 1, -1, 1, 1, -1, -1], np.int64)
    ds = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2], np.float64)
    gy, gx = goal // w, goal % w
    hw = heuristic_weight
    d_diag = (SQRT2 - 2.0) * hw
    g = np.full(n, np.inf)
    g[start] = 0.0
    parent = np.full(n, -2, np.int64)
    parent[start] = -1
    closed = np.zeros(n, np.uint8)
    heap = [(0.0, 0.0, start)]
    expansions = 0
    while len(heap) > 0:
        _, neg_g, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = 1
        expansions += 1
        gu = -neg_g
        uy, ux = u // w, u % w
        for k in range(8):
            v = u + off[k]
            if blocked[v] or closed[v]:
                continue
            ng = gu + ds[k] * step[v]
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                ax = ux + dxs[k] - gx
                ay = uy + dys[k] - gy
                if ax < 0:
                    ax = -ax
                if ay < 0:
                    ay = -ay
                h = hw * (ax + ay) + d_diag * (ax if ax < ay else ay)
                heapq.heappush(heap, (ng + h, -ng, v))
    return parent, g, expansions


def _shortcut(lethal, cost, cells, eps):
    """Indices into cells of the kept cells (planner.shortcut_cells' greedy line-of-sight rule)."""
    n = cells.shape[0]
    path_cost = np.empty(n, cost.dtype)
    for k in range(n):
        path_cost[k] = cost[cells[k, 1], cells[k, 0]]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    n_keep = 1
    a = 0
    while a < n - 1:
        b = a + 1
        i0, j0 = cells[a, 0], cells[a, 1]
        stretch_max = path_cost[a + 1]
        while b + 1 < n:
            if path_cost[b + 1] > stretch_max:
                stretch_max = path_cost[b + 1]
            limit = stretch_max + eps
            i1, j1 = cells[b + 1, 0], cells[b + 1, 1]
            di, dj = i1 - i0, j1 - j0
            m = int(math.ceil(2.0 * max(abs(di), abs(dj)))) + 1
            step_t = 1.0 / (m - 1) if m > 1 else 0.0
            clear = True
            for k in range(1, m):   # the anchor (k = 0) may be the cleared robot cell
                t = 1.0 if k == m - 1 else k * step_t
                ii = int(math.floor(i0 + 0.5 + t * di))
                jj = int(math.floor(j0 + 0.5 + t * dj))
                if lethal[jj, ii] or cost[jj, ii] > limit:
                    clear = False
                    break
            if not clear:
                break
            b += 1
        keep[n_keep] = b
        n_keep += 1
        a = b
    return keep[:n_keep]


try:
    from numba import njit
except ImportError:   # numba is optional: the same loop in Python
    search, shortcut = _search, _shortcut
    COMPILED = False
else:
    search = njit(cache=True, nogil=True)(_search)
    shortcut = njit(cache=True, nogil=True)(_shortcut)
    COMPILED = True


def warm_up() -> None:
    """Compile (or load from the cache) now, not at a robot's first plan."""
    blocked = np.ones(16, np.uint8)
    blocked[5], blocked[6] = 0, 0
    search(blocked, np.ones(16, np.float64), 4, 5, 6, 1.0)
    cells = np.array([[0, 0], [1, 0], [2, 0]], np.intp)
    shortcut(np.zeros((2, 3), np.bool_), np.zeros((2, 3), np.float32), cells, np.float32(1e-6))

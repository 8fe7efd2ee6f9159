"""A* on a Costmap: 8-connected, octile heuristic, step cost = length * (1 + soft cost).

The search runs over flat indices of a grid padded with a lethal border, so the inner loop
needs no bounds checks: compiled with numba (ctramp_navigation.planner_kernels) when it is installed,
else this module's plain-Python loop, with identical results. A connected-components pre-check (OpenCV) answers
"no path" in about a millisecond instead of exhausting the start's region.
benchmarks/bench_planner.py measures it.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ctramp_navigation import planner_kernels
from ctramp_navigation.costmap import Costmap

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class PlannerConfig:
    goal_search_radius_m: float = 0.6   # a lethal goal moves to the nearest free cell within this
    waypoint_spacing_m: float = 0.5     # spacing of the smoothed, resampled path
    shortcut: bool = True               # line-of-sight shortcutting before resampling
    heuristic_weight: float = 1.0       # > 1 = weighted A* (faster, up to weight x longer)


@dataclass
class PlanResult:
    path_xy: np.ndarray       # (M, 2) float64 smoothed path, start first, goal last, metres
    cells_ij: np.ndarray      # (K, 2) int raw A* cells (i, j)
    cost: float               # accumulated A* cost, metres-equivalent
    expansions: int           # nodes popped from the open list
    goal_xy: tuple[float, float]  # goal actually planned to (moved if the given one was lethal)


def nearest_free_cell(costmap: Costmap, i: int, j: int, radius_cells: int) -> tuple[int, int] | None:
    """The non-lethal cell nearest to (i, j) within radius_cells (Euclidean), else None."""
    ny, nx = costmap.shape
    if costmap.in_bounds(i, j) and not costmap.lethal[j, i]:
        return i, j
    i0, i1 = max(0, i - radius_cells), min(nx, i + radius_cells + 1)
    j0, j1 = max(0, j - radius_cells), min(ny, j + radius_cells + 1)
    if i0 >= i1 or j0 >= j1:
        return None
    win = ~costmap.lethal[j0:j1, i0:i1]
    jj, ii = np.nonzero(win)
    if ii.size == 0:
        return None
    d2 = (ii + i0 - i) ** 2 + (jj + j0 - j) ** 2
    k = int(np.argmin(d2))
    if d2[k] > radius_cells ** 2:
        return None
    return int(ii[k] + i0), int(jj[k] + j0)


def astar_cells(lethal: np.ndarray, cost: np.ndarray, start_ij: tuple[int, int],
                goal_ij: tuple[int, int], heuristic_weight: float = 1.0, compiled: bool | None = None
                ) -> tuple[list[tuple[int, int]], float, int] | None:
    """A* from start to goal cell; (cells [(i, j)...], cost in cells, expansions) or None.

    The start cell may be lethal (the robot is where it is); every other cell on the path is not.
    ``compiled``: None = the numba kernel when available; False = the Python loop (same result).
    """
    ny, nx = lethal.shape
    si, sj = start_ij
    gi, gj = goal_ij
    if not (0 <= si < nx and 0 <= sj < ny and 0 <= gi < nx and 0 <= gj < ny):
        return None
    if lethal[gj, gi]:
        return None
    if (si, sj) == (gi, gj):
        return [(si, sj)], 0.0, 0
    w = nx + 2
    blocked_np = np.ones((ny + 2, nx + 2), np.uint8)
    blocked_np[1:-1, 1:-1] = lethal
    start = (sj + 1) * w + (si + 1)
    goal = (gj + 1) * w + (gi + 1)
    blocked_np.flat[start] = 0
    # reachability pre-check: 8-connected components of the free cells
    _, labels = cv2.connectedComponents((1 - blocked_np), connectivity=8)
    if labels.flat[start] != labels.flat[goal]:
        return None
    step = np.ones((ny + 2, nx + 2), np.float64)
    step[1:-1, 1:-1] += cost
    if planner_kernels.COMPILED if compiled is None else compiled:
        parent_np, g_np, expansions = planner_kernels.search(blocked_np.ravel(), step.ravel(), w, start, goal,
                                                          float(heuristic_weight))
        return _cells_from_parents(parent_np, w, goal, float(g_np[goal]), int(expansions))
    blocked = bytearray(blocked_np.tobytes())
    step_l = step.ravel().tolist()

    neighbours = ((1, 1, 0, 1.0), (-1, -1, 0, 1.0), (w, 0, 1, 1.0), (-w, 0, -1, 1.0),
                  (w + 1, 1, 1, SQRT2), (w - 1, -1, 1, SQRT2),
                  (-w + 1, 1, -1, SQRT2), (-w - 1, -1, -1, SQRT2))
    gx, gy = gi + 1, gj + 1
    hw = float(heuristic_weight)
    d_diag = (SQRT2 - 2.0) * hw
    inf = math.inf
    g = [inf] * len(blocked)
    g[start] = 0.0
    parent = [-2] * len(blocked)
    parent[start] = -1
    closed = bytearray(len(blocked))
    heap = [(0.0, 0.0, start)]
    pop, push = heapq.heappop, heapq.heappush
    expansions = 0
    while heap:
        _, neg_g, u = pop(heap)
        if closed[u]:
            continue
        if u == goal:
            break
        closed[u] = 1
        expansions += 1
        gu = -neg_g
        uy, ux = divmod(u, w)
        for off, dx, dy, d in neighbours:
            v = u + off
            if blocked[v] or closed[v]:
                continue
            ng = gu + d * step_l[v]
            if ng < g[v]:
                g[v] = ng
                parent[v] = u
                ax = ux + dx - gx
                ay = uy + dy - gy
                ax = -ax if ax < 0 else ax
                ay = -ay if ay < 0 else ay
                h = hw * (ax + ay) + d_diag * (ax if ax < ay else ay)
                push(heap, (ng + h, -ng, v))  # ties: deeper node first
    return _cells_from_parents(parent, w, goal, g[goal], expansions)


def _cells_from_parents(parent, w: int, goal: int, cost: float, expansions: int
                        ) -> tuple[list[tuple[int, int]], float, int] | None:
    """The (i, j) cells from the start to goal by following parent links (-2: goal not reached)."""
    if parent[goal] == -2:
        return None
    cells = []
    u = int(goal)
    while u != -1:
        uy, ux = divmod(u, w)
        cells.append((ux - 1, uy - 1))
        u = int(parent[u])
    cells.reverse()
    return cells, cost, expansions


def _line_cells(i0: float, j0: float, i1: float, j1: float) -> tuple[np.ndarray, np.ndarray]:
    n = int(math.ceil(2.0 * max(abs(i1 - i0), abs(j1 - j0)))) + 1
    t = np.linspace(0.0, 1.0, n)
    ii = np.floor(i0 + 0.5 + t * (i1 - i0)).astype(np.intp)
    jj = np.floor(j0 + 0.5 + t * (j1 - j0)).astype(np.intp)
    return ii, jj


def shortcut_cells(costmap: Costmap, cells: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """Greedy line-of-sight shortcutting of an A* cell path.

    A shortcut must cross no lethal cell and no cell costlier than the costliest cell of the
    stretch it replaces, so paths do not cut closer to obstacles than A* chose to.
    ``compiled``: None = the numba kernel when available; False = the Python loop (same result).
    """
    if len(cells) <= 2:
        return cells
    lethal, cost = costmap.lethal, costmap.cost
    if planner_kernels.COMPILED if compiled is None else compiled:
        eps = cost.dtype.type(1e-6)   # what `max() + 1e-6` gives in the cost's own dtype (NEP 50)
        return cells[planner_kernels.shortcut(lethal, cost, np.ascontiguousarray(cells, np.intp), eps)]
    path_cost = cost[cells[:, 1], cells[:, 0]]
    keep = [0]
    a = 0
    n = len(cells)
    while a < n - 1:
        b = a + 1
        while b + 1 < n:
            ii, jj = _line_cells(*cells[a], *cells[b + 1])
            ii, jj = ii[1:], jj[1:]  # the anchor may be the (cleared) robot cell
            limit = path_cost[a + 1:b + 2].max() + 1e-6
            if lethal[jj, ii].any() or cost[jj, ii].max() > limit:
                break
            b += 1
        keep.append(b)
        a = b
    return cells[keep]


def resample_polyline(xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every spacing_m along a polyline, keeping its first and last point."""
    if len(xy) < 2:
        return xy.copy()
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= spacing_m:
        return np.stack([xy[0], xy[-1]])
    n = int(math.ceil(total / spacing_m))
    st = np.linspace(0.0, total, n + 1)
    return np.stack([np.interp(st, s, xy[:, 0]), np.interp(st, s, xy[:, 1])], axis=1)


def plan(costmap: Costmap, start_xy: tuple[float, float], goal_xy: tuple[float, float],
         cfg: PlannerConfig = PlannerConfig()) -> PlanResult | None:
    """Smoothed A* path from start to goal in metres, or None when no path exists."""
    si, sj = costmap.world_to_cell(*start_xy)
    if not costmap.in_bounds(si, sj):
        return None
    gi, gj = costmap.world_to_cell(*goal_xy)
    radius_cells = max(0, int(round(cfg.goal_search_radius_m / costmap.resolution_m)))
    goal_cell = nearest_free_cell(costmap, gi, gj, radius_cells)
    if goal_cell is None:
        return None
    found = astar_cells(costmap.lethal, costmap.cost, (si, sj), goal_cell, cfg.heuristic_weight)
    if found is None:
        return None
    cells_list, cost_cells, expansions = found
    cells = np.asarray(cells_list, dtype=np.intp).reshape(-1, 2)
    moved = goal_cell != (gi, gj)
    goal_world = costmap.cell_to_world(*goal_cell) if moved else goal_xy
    key = shortcut_cells(costmap, cells) if cfg.shortcut else cells
    x, y = costmap.cell_to_world(key[:, 0], key[:, 1])
    xy = np.stack([x, y], axis=1).astype(np.float64)
    xy[0] = start_xy
    xy[-1] = goal_world
    if len(xy) == 1:
        xy = np.stack([np.asarray(start_xy, float), np.asarray(goal_world, float)])
    path = resample_polyline(xy, cfg.waypoint_spacing_m)
    return PlanResult(path_xy=path, cells_ij=cells, cost=cost_cells * costmap.resolution_m,
                      expansions=expansions,
                      goal_xy=(float(goal_world[0]), float(goal_world[1])))


def path_blocked(costmap: Costmap, path_xy: np.ndarray, from_index: int = 0,
                 ignore_radius_m: float = 0.0, robot_xy: tuple[float, float] | None = None,
                 tolerance_m: float | None = None) -> bool:
    """True when the path from from_index on runs into an obstacle (or leaves the grid).

    "Into" means closer than robot_radius_m - tolerance_m (default one cell) to an obstacle
    cell's edge: grazing the lethal band by discretisation (shortcuts between cell centres)
    does not trigger a replan. Points within ignore_radius_m of robot_xy are skipped (the
    robot's own cleared footprint).
    """
    if path_xy is None or len(path_xy) < 2:
        return False
    res = costmap.resolution_m
    pts = path_xy[max(0, from_index):]
    if len(pts) < 2:
        return False
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    st = np.arange(0.0, s[-1] + 1e-9, 0.5 * res)
    x = np.interp(st, s, pts[:, 0])
    y = np.interp(st, s, pts[:, 1])
    if robot_xy is not None and ignore_radius_m > 0.0:
        far = (x - robot_xy[0]) ** 2 + (y - robot_xy[1]) ** 2 > ignore_radius_m ** 2
        x, y = x[far], y[far]
    ii = np.floor((x - costmap.origin_xy[0]) / res).astype(np.intp)
    jj = np.floor((y - costmap.origin_xy[1]) / res).astype(np.intp)
    ny, nx = costmap.shape
    inside = (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
    if not inside.all():
        return True
    if costmap.clearance_m is None:
        return bool(costmap.lethal[jj, ii].any())
    tol = res if tolerance_m is None else tolerance_m
    limit = max(costmap.robot_radius_m - tol, 0.0)
    hit = costmap.obstacle[jj, ii] | (costmap.clearance_m[jj, ii] < limit)
    return bool(hit.any())

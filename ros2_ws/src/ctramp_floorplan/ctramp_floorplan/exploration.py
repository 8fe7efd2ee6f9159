"""Nearest-frontier exploration of a floor plan with the 2D LiDAR, recording where crops can go.

The robot starts at a random free cell (with clearance) of the plan's largest free region and
scans. At every step it records a snapshot of its map and every frontier cluster's centre (a
crop candidate), then drives to the nearest reachable frontier (BFS over traversable known-free
cells), scanning every ``scan_spacing_m`` on the way and at the goal. It stops when no frontier is
reachable, coverage of the reachable free space reaches ``stop_coverage``, or after
``max_steps``. Frontiers still present right after the robot stood next to them (e.g. cells that
cannot be seen from a traversable cell) are not chosen again.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from ctramp_floorplan.frontier import bfs_until, descend, frontier_clusters, traversable
from ctramp_floorplan.grid import FREE, KNOWN_FREE, UNKNOWN, FloorPlan
from ctramp_floorplan.lidar2d import Lidar2D, LidarConfig


class NoFreeSpaceError(ValueError):
    """The plan has no free cell, so there is nothing to explore."""


@dataclass
class ExplorationConfig:
    lidar: LidarConfig = field(default_factory=LidarConfig)
    scan_spacing_m: float = 1.0
    clearance_m: float = 0.2         # robot radius: planning keeps this far from known obstacles
    min_frontier_cells: int = 8
    max_steps: int = 100
    stop_coverage: float = 0.97

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class ExplorationRecord:
    snapshots: list[np.ndarray]                       # known map (uint8) at each step
    candidates: list[tuple[int, tuple[int, int]]]     # (snapshot index, frontier centre (r, c))
    coverage: list[float]                             # of the reachable free cells, per step
    start_rc: tuple[int, int]
    path_length_m: float
    final_known: np.ndarray


def reachable_region(plan: FloorPlan) -> np.ndarray:
    """The largest 4-connected free region; NoFreeSpaceError if the plan has no free cell."""
    free = (plan.grid == FREE).astype(np.uint8)
    if not free.any():
        raise NoFreeSpaceError(f"{plan.name or 'plan'}: the plan has no free space")
    _, labels, stats, _ = cv2.connectedComponentsWithStats(free, connectivity=4)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def explore(plan: FloorPlan, cfg: ExplorationConfig, rng: np.random.Generator) -> ExplorationRecord:
    """Run one exploration of ``plan``; deterministic given ``rng``'s state."""
    region = reachable_region(plan)
    res = plan.resolution_m
    clearance = cfg.clearance_m / res
    lidar = Lidar2D(cfg.lidar, res)
    room = cv2.distanceTransform((plan.grid == FREE).astype(np.uint8), cv2.DIST_L2, 5) > clearance + 1
    starts = np.argwhere(region & room)
    starts = starts if len(starts) else np.argwhere(region)
    pos = tuple(int(v) for v in starts[rng.integers(len(starts))])
    known = np.zeros(plan.shape, np.uint8)
    lidar.observe(plan.grid, known, pos)
    n_region = int(region.sum())
    spacing = max(1, int(round(cfg.scan_spacing_m / res)))
    near = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * int(clearance) + 5,) * 2)
    exhausted = np.zeros(plan.shape, bool)  # frontier cells the robot already stood next to
    record = ExplorationRecord([], [], [], pos, 0.0, known)
    for _ in range(cfg.max_steps):
        coverage = float(((known == KNOWN_FREE) & region).sum() / n_region)
        clusters = frontier_clusters(known, cfg.min_frontier_cells)
        record.coverage.append(coverage)
        if not clusters or coverage >= cfg.stop_coverage:
            break
        record.snapshots.append(known.copy())
        record.candidates += [(len(record.snapshots) - 1, c.center) for c in clusters]
        front = np.zeros(plan.shape, np.uint8)
        for c in clusters:
            front[c.cells[:, 0], c.cells[:, 1]] = 1
        front[exhausted] = 0
        trav = traversable(known, clearance)
        goals = (cv2.dilate(front, near) > 0) & trav
        here = np.zeros(plan.shape, np.uint8)
        here[pos] = 1  # a scan may have put the robot inside the clearance: let it step out
        trav |= (cv2.dilate(here, near) > 0) & (known == KNOWN_FREE)
        dist, goal = bfs_until(trav, pos, goals)
        if goal is None:
            break
        path = descend(dist, goal)
        for k in range(spacing, len(path), spacing):
            lidar.observe(plan.grid, known, path[k])
        lidar.observe(plan.grid, known, goal)
        record.path_length_m += _path_length(path) * res
        pos = goal
        still = np.zeros(plan.shape, np.uint8)
        still[goal] = 1
        exhausted |= (cv2.dilate(still, near) > 0) & (cv2.dilate((known == UNKNOWN).astype(np.uint8),
                                                                 np.ones((3, 3), np.uint8)) > 0)
    record.final_known = known
    return record


def _path_length(path: list[tuple[int, int]]) -> float:
    p = np.asarray(path, np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0

"""Frontiers on the robot's map and breadth-first distances over its known free space.

- A frontier cell is a known-free cell with an unknown 4-neighbour; clusters are the 8-connected
  components of frontier cells (``min_cells`` and larger).
- ``bfs_until`` grows an 8-connected wavefront (OpenCV dilation, restricted to the wave's bounding
  box) from the robot over traversable cells and stops at the first goal cell, so nearest-frontier
  selection costs only as much as the distance to the nearest frontier.
- ``descend`` walks the distance field back from a goal to the robot: a shortest 8-connected path.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ctramp_floorplan.grid import KNOWN_FREE, KNOWN_OBSTACLE, UNKNOWN

_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
_SQUARE = np.ones((3, 3), np.uint8)


@dataclass
class FrontierCluster:
    cells: np.ndarray            # (K, 2) int (row, col)
    center: tuple[int, int]      # the member cell nearest the cluster's centroid

    @property
    def size(self) -> int:
        return int(self.cells.shape[0])


def frontier_mask(known: np.ndarray) -> np.ndarray:
    """(H, W) bool: known-free cells with an unknown 4-neighbour."""
    unknown = (known == UNKNOWN).astype(np.uint8)
    return (cv2.dilate(unknown, _CROSS) > 0) & (known == KNOWN_FREE)


def frontier_clusters(known: np.ndarray, min_cells: int = 1) -> list[FrontierCluster]:
    """8-connected clusters of frontier cells with at least ``min_cells`` cells, largest first."""
    mask = frontier_mask(known).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    clusters = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_cells:
            continue
        x, y, bw, bh = stats[k, :4]
        rows, cols = np.nonzero(labels[y:y + bh, x:x + bw] == k)
        rows, cols = rows + y, cols + x
        cx, cy = centroids[k]
        i = int(np.argmin((rows - cy) ** 2 + (cols - cx) ** 2))
        clusters.append(FrontierCluster(np.stack([rows, cols], axis=1), (int(rows[i]), int(cols[i]))))
    clusters.sort(key=lambda c: -c.size)
    return clusters


def traversable(known: np.ndarray, clearance_cells: float) -> np.ndarray:
    """Known-free cells at least ``clearance_cells`` from every known obstacle."""
    not_obstacle = (known != KNOWN_OBSTACLE).astype(np.uint8)
    dist = cv2.distanceTransform(not_obstacle, cv2.DIST_L2, 5)
    return (known == KNOWN_FREE) & (dist > clearance_cells)


def bfs_until(passable: np.ndarray, start_rc: tuple[int, int], goals: np.ndarray,
              max_steps: int | None = None) -> tuple[np.ndarray, tuple[int, int] | None]:
    """8-connected BFS distances from ``start_rc`` over ``passable``; stops at the first goal.

    Returns (distance (H, W) int32, -1 where not reached; the goal cell reached or None).
    """
    h, w = passable.shape
    dist = np.full((h, w), -1, np.int32)
    pas = passable.astype(np.uint8)
    pas[start_rc] = 1
    wave = np.zeros((h, w), np.uint8)
    wave[start_rc] = 1
    dist[start_rc] = 0
    if goals[start_rc]:
        return dist, start_rc
    max_steps = max_steps or h * w
    for d in range(1, max_steps + 1):
        x, y, bw, bh = cv2.boundingRect(wave)
        r0, r1, c0, c1 = max(y - 1, 0), min(y + bh + 1, h), max(x - 1, 0), min(x + bw + 1, w)
        grown = cv2.dilate(wave[r0:r1, c0:c1], _SQUARE)
        new = (grown > 0) & (pas[r0:r1, c0:c1] > 0) & (dist[r0:r1, c0:c1] < 0)
        if not new.any():
            return dist, None
        dist[r0:r1, c0:c1][new] = d
        wave[r0:r1, c0:c1] = new
        hit = new & goals[r0:r1, c0:c1]
        if hit.any():
            rr, cc = np.nonzero(hit)
            return dist, (int(rr[0] + r0), int(cc[0] + c0))
    return dist, None


def descend(dist: np.ndarray, goal_rc: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells from the BFS start to ``goal_rc`` following strictly decreasing distance."""
    h, w = dist.shape
    path = [goal_rc]
    r, c = goal_rc
    while dist[r, c] > 0:
        d = dist[r, c]
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and dist[rr, cc] == d - 1:
                r, c = rr, cc
                break
        else:  # cannot happen on a BFS field; guard against an endless loop
            break
        path.append((r, c))
    return path[::-1]

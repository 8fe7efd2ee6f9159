"""Frontier exploration on a robot's working map (plain numpy/OpenCV, no rclpy).

A frontier cell is an observed free cell 8-adjacent to a cell the robot has not observed.
"Observed" is the known mask after a morphological closing of ``gap_closing_m``: a 16-channel
LiDAR leaves unknown gaps between its ground rings, and a gap between two known cells is not
a frontier worth driving to.
Frontier cells are grouped into 8-connected clusters, cut into segment_m tiles (one long
frontier ring is several goals, not one goal at its centre); a segment's goal is its member cell
nearest to the segment's centroid. Scores:

- ``nearest``: the shortest A* path (ctramp_navigation.planner) wins: nearest-frontier
  exploration (Yamauchi 1997);
- ``information``: expected information per metre of A* path, as a fraction of what the
  goal would reveal without a prediction. The information of a goal is the number of cells
  within sensor_range_m of it that the robot has not observed, each weighted by
  (1 - prediction confidence): a cell the prediction is sure of (where a peer already drove
  and saw, or a shared peer map) reveals little. Score = (information / raw information) /
  path length, so without a prediction (or where it says nothing) it is exactly ``nearest``
  and the prediction is the only thing this mode adds: it pushes frontiers whose surroundings
  a peer has covered away, in proportion to how much of them it covered.

Only the max_candidates goals nearest in straight line are planned to (A* is plain Python).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ctramp_navigation.costmap import Costmap
from ctramp_navigation.planner import PlannerConfig, plan
from ctramp_navigation.prediction_costmap import PlanningLayers

SCORINGS = ("nearest", "information")


@dataclass(frozen=True)
class FrontierConfig:
    scoring: str = "information"
    gap_closing_m: float = 0.5       # unknown gaps narrower than this between known cells count as seen
    sensor_range_m: float = 6.0      # information counted within this distance of a goal
    min_cluster_cells: int = 3       # smaller frontier segments are noise (single LiDAR gaps)
    segment_m: float = 3.0           # frontier clusters are cut into tiles of this edge
    min_information: float = 150.0   # goals expected to reveal fewer (weighted) cells (~2 m^2) are skipped
    min_goal_distance_m: float = 1.0  # goals closer than this to the robot are skipped
    max_candidates: int = 5          # A* runs per choice
    path_length_floor_m: float = 1.0  # score / max(path, floor); = min_goal_distance_m keeps it exactly nearest

    def validate(self) -> None:
        if self.scoring not in SCORINGS:
            raise ValueError(f"scoring must be one of {SCORINGS}, got {self.scoring!r}")
        if not self.sensor_range_m > 0.0 or not self.path_length_floor_m > 0.0 or not self.segment_m > 0.0:
            raise ValueError("sensor_range_m, segment_m and path_length_floor_m must be > 0")
        if self.min_cluster_cells < 1 or self.max_candidates < 1:
            raise ValueError("min_cluster_cells and max_candidates must be >= 1")
        if self.min_information < 0.0 or self.min_goal_distance_m < 0.0 or self.gap_closing_m < 0.0:
            raise ValueError("min_information, min_goal_distance_m and gap_closing_m must be >= 0")


@dataclass(frozen=True)
class Frontier:
    goal_ij: tuple[int, int]
    goal_xy: tuple[float, float]
    size_cells: int
    information: float        # weighted unknown cells within sensor range
    raw_information: float = math.nan  # the same count without the prediction discount
    path_length_m: float = math.nan
    score: float = math.nan


def explored_mask(known: np.ndarray, resolution_m: float, gap_closing_m: float = 0.5) -> np.ndarray:
    """bool[j, i]: known cells plus the unknown gaps narrower than gap_closing_m between them."""
    k = int(round(gap_closing_m / resolution_m))
    if k < 2:
        return np.asarray(known, bool)
    kernel = np.ones((k | 1, k | 1), np.uint8)
    return cv2.morphologyEx(np.asarray(known, np.uint8), cv2.MORPH_CLOSE, kernel) > 0


def closed_layers(layers: PlanningLayers, resolution_m: float, gap_closing_m: float) -> PlanningLayers:
    """The layers with `observed` replaced by explored_mask(observed)."""
    observed = explored_mask(layers.observed, resolution_m, gap_closing_m)
    return PlanningLayers(layers.observed_obstacle, observed, layers.predicted_obstacle_p, layers.predicted_free_c)


def frontier_mask(layers: PlanningLayers) -> np.ndarray:
    """bool[j, i]: observed free cells with an unobserved 8-neighbour."""
    unobserved = (~layers.observed).astype(np.uint8)
    near_unobserved = cv2.dilate(unobserved, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                                 borderValue=0) > 0
    return layers.observed & ~layers.observed_obstacle & near_unobserved


def information_weight(layers: PlanningLayers) -> np.ndarray:
    """float32[j, i]: what observing each cell is worth: 0 observed, 1 - confidence otherwise."""
    conf = np.maximum(layers.predicted_obstacle_p, layers.predicted_free_c)
    return np.where(layers.observed, 0.0, 1.0 - conf).astype(np.float32)


def expected_information(weight: np.ndarray, resolution_m: float, radius_m: float) -> np.ndarray:
    """float32[j, i]: sum of weight over the disc of radius_m around every cell (one filter pass)."""
    r = max(1, int(round(radius_m / resolution_m)))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    kernel = ((xx ** 2 + yy ** 2) <= r * r).astype(np.float32)
    return cv2.filter2D(weight.astype(np.float32), -1, kernel, borderType=cv2.BORDER_CONSTANT)


def find_frontiers(layers: PlanningLayers, costmap: Costmap, cfg: FrontierConfig = FrontierConfig()
                   ) -> list[Frontier]:
    """Frontier clusters whose goal cell is not lethal, with their information (unscored)."""
    cfg.validate()
    layers = closed_layers(layers, costmap.resolution_m, cfg.gap_closing_m)
    mask = frontier_mask(layers) & ~costmap.lethal
    if not mask.any():
        return []
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    jj, ii = np.nonzero(mask)
    tile = max(1, int(round(cfg.segment_m / costmap.resolution_m)))
    tiles_x = costmap.shape[1] // tile + 1
    segment = (labels[jj, ii].astype(np.int64) * (costmap.shape[0] // tile + 1) + jj // tile) * tiles_x + ii // tile
    keys, inverse, counts = np.unique(segment, return_inverse=True, return_counts=True)
    info = expected_information(information_weight(layers), costmap.resolution_m, cfg.sensor_range_m)
    raw = expected_information((~layers.observed).astype(np.float32), costmap.resolution_m, cfg.sensor_range_m)
    out = []
    for k in range(len(keys)):
        size = int(counts[k])
        if size < cfg.min_cluster_cells:
            continue
        sel = inverse == k
        si, sj = ii[sel], jj[sel]
        cx, cy = si.mean(), sj.mean()
        m = int(np.argmin((si - cx) ** 2 + (sj - cy) ** 2))
        i, j = int(si[m]), int(sj[m])
        x, y = costmap.cell_to_world(i, j)
        out.append(Frontier((i, j), (float(x), float(y)), size, float(info[j, i]),
                            float(raw[j, i])))
    return out


def path_length_m(path_xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path_xy, axis=0), axis=1).sum()) if len(path_xy) > 1 else 0.0


def choose_frontier(layers: PlanningLayers, costmap: Costmap, robot_xy: tuple[float, float],
                    cfg: FrontierConfig = FrontierConfig(), exclude_xy: list[tuple[float, float]] = (),
                    exclude_radius_m: float = 1.5, planner: PlannerConfig = PlannerConfig()
                    ) -> Frontier | None:
    """The best reachable frontier for the robot at robot_xy, or None when none is reachable.

    exclude_xy: goals given up on before (unreachable, stuck); frontiers near them are skipped.
    """
    rx, ry = robot_xy
    scoring = cfg.scoring
    cands = []
    for f in find_frontiers(layers, costmap, cfg):
        d = math.hypot(f.goal_xy[0] - rx, f.goal_xy[1] - ry)
        if d < cfg.min_goal_distance_m:
            continue
        if any(math.hypot(f.goal_xy[0] - ex, f.goal_xy[1] - ey) < exclude_radius_m for ex, ey in exclude_xy):
            continue
        if f.information < cfg.min_information:
            continue
        # straight-line preselection with the same score, path length replaced by distance
        novelty = f.information / max(f.raw_information, 1e-6)
        pre = d if scoring == "nearest" else d / max(novelty, 1e-3)
        cands.append((pre, f))
    cands.sort(key=lambda t: t[0])
    best: Frontier | None = None
    for _, f in cands[:cfg.max_candidates]:
        result = plan(costmap, robot_xy, f.goal_xy, planner)
        if result is None:
            continue
        length = path_length_m(result.path_xy)
        if scoring == "nearest":
            score = -length
        else:
            novelty = f.information / max(f.raw_information, 1e-6)
            score = novelty / max(length, cfg.path_length_floor_m)
        scored = Frontier(f.goal_ij, result.goal_xy, f.size_cells, f.information, f.raw_information,
                          length, score)
        if best is None or scored.score > best.score:
            best = scored
    return best

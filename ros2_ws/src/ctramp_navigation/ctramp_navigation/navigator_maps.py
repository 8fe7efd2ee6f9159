"""The navigator's map inputs, on one grid: its own obstacle layer and a predicted heightmap.

NavigatorMaps holds the obstacle / unknown layers (from an occupancy grid or an elevation map),
the grid's resolution and origin, and the prediction (height, confidence) with its stamp; version
counts every change, so the navigator knows when to check its plan again. A rolling map that
moves carries the prediction with it by whole cells (ctramp_common.grid_shift); a prediction on
another grid is dropped. build_costmap makes the costmap a plan uses: the prediction per
ctramp_navigation.prediction_costmap (observed cells always win), the robot's footprint cleared,
virtual obstacles marked. Plain numpy, no rclpy.
"""
from __future__ import annotations

import math

import numpy as np

from ctramp_common.grid_shift import cell_offset, shifted
from ctramp_navigation.costmap import (Costmap, build_costmap, disc_mask, obstacle_layer_from_elevation,
                                       obstacle_layer_from_grid)
from ctramp_navigation.navigator_config import NavigatorConfig
from ctramp_navigation.prediction_costmap import (PlanningLayers, PredictionCostConfig,
                                                  costmap_with_prediction, planning_layers)


class NavigatorMaps:
    """Obstacle map + prediction of one navigator; layers are arrays ``[j, i]``, None before any map."""

    def __init__(self) -> None:
        self.obstacle: np.ndarray | None = None
        self.unknown: np.ndarray | None = None
        self.resolution_m = 0.0
        self.origin_xy = (0.0, 0.0)
        self.version = 0
        self.prediction: tuple[np.ndarray, np.ndarray] | None = None  # (height, confidence)
        self.prediction_stamp_s = -math.inf

    def update_map(self, grid: np.ndarray, resolution_m: float,
                   origin_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        """New obstacle layer A[j, i]: 1 obstacle, 0 free, -1/NaN unknown (0..100 also accepted)."""
        if not resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        obstacle, unknown = obstacle_layer_from_grid(grid)
        self._set_layers(obstacle, unknown, resolution_m, origin_xy)

    def update_elevation(self, heights: np.ndarray, resolution_m: float,
                         origin_xy: tuple[float, float] = (0.0, 0.0)) -> None:
        """New elevation map heights[j, i] (NaN unknown); obstacles = > 0.6 m above local ground."""
        if not resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        obstacle, unknown = obstacle_layer_from_elevation(heights, resolution_m)
        self._set_layers(obstacle, unknown, resolution_m, origin_xy)

    def update_prediction(self, height: np.ndarray, confidence: np.ndarray, stamp_s: float,
                          origin_xy: tuple[float, float] | None = None) -> bool:
        """Predicted heightmap (NaN unknown) + confidence [0..1] made at stamp_s on a grid of the
        map's shape at origin_xy (None: the map's origin). A rolling map may have moved since the
        prediction was made: it is moved onto the map's grid by whole cells (what falls off is lost).

        Returns False (and keeps the prediction in use) when stamp_s is older than the stamp of the
        prediction in use: it was made for a map version already superseded. Raises ValueError
        when there is no map yet, the shapes differ from it, or its origin is not whole cells away.
        """
        if self.obstacle is None:
            raise ValueError("prediction before any map: its grid cannot be checked")
        h, c = np.asarray(height, np.float32), np.asarray(confidence, np.float32)
        if h.shape != self.obstacle.shape or c.shape != self.obstacle.shape:
            raise ValueError(f"prediction {h.shape} / confidence {c.shape} != map {self.obstacle.shape}")
        if stamp_s < self.prediction_stamp_s:
            return False
        moved = self._on_map_grid(h, c, self.origin_xy if origin_xy is None else origin_xy)
        if moved is None:
            raise ValueError(f"prediction origin {tuple(origin_xy)} is not whole cells from the map's "
                             f"{self.origin_xy} at {self.resolution_m:g} m")
        self.prediction, self.prediction_stamp_s = moved, float(stamp_s)
        self.version += 1
        return True

    def clear_prediction(self) -> None:
        self.prediction, self.prediction_stamp_s = None, -math.inf
        self.version += 1

    def _on_map_grid(self, h: np.ndarray, c: np.ndarray, origin_xy: tuple[float, float]
                     ) -> tuple[np.ndarray, np.ndarray] | None:
        """Prediction layers made at origin_xy, on the current map's grid (None: another lattice)."""
        d = cell_offset(origin_xy, self.origin_xy, self.resolution_m)
        if d is None:
            return None
        return (h, c) if d == (0, 0) else (shifted(h, *d, np.nan), shifted(c, *d, 0.0))

    def _set_layers(self, obstacle: np.ndarray, unknown: np.ndarray, resolution_m: float,
                    origin_xy: tuple[float, float]) -> None:
        before = (self.resolution_m, self.origin_xy)
        self.obstacle, self.unknown = obstacle, unknown
        self.resolution_m = float(resolution_m)
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        if self.prediction is not None:   # a rolling map moved: the prediction moves with it
            same = self.prediction[0].shape == obstacle.shape and before[0] == self.resolution_m
            moved = self._on_map_grid(*self.prediction, before[1]) if same else None
            if moved is None:
                self.prediction, self.prediction_stamp_s = None, -math.inf  # another grid
            else:
                self.prediction = moved
        self.version += 1

    # ---------------------------------------------------------------- queries
    def planning_layers(self, prediction_cfg: PredictionCostConfig) -> PlanningLayers | None:
        """Own map + prediction per the planning rule (no virtual marks); None before any map."""
        if self.obstacle is None:
            return None
        h, c = self.prediction if self.prediction is not None else (None, None)
        return planning_layers(self.obstacle, self.unknown, h, c, self.resolution_m, prediction_cfg)

    def build_costmap(self, x: float, y: float, cfg: NavigatorConfig,
                      prediction_cfg: PredictionCostConfig,
                      marks_xy: list[tuple[float, float]]) -> Costmap:
        """The costmap for a plan from (x, y): footprint cleared, virtual obstacles at marks_xy."""
        obstacle = self.obstacle
        shape = obstacle.shape
        clear = cfg.footprint_clear_radius_m
        footprint = (disc_mask(shape, self.resolution_m, self.origin_xy, x, y, clear)
                     if clear > 0.0 else np.zeros(shape, bool))
        obstacle = obstacle & ~footprint
        marks = np.zeros(shape, bool)
        for mx, my in marks_xy:
            marks |= disc_mask(shape, self.resolution_m, self.origin_xy, mx, my,
                               cfg.stuck_mark_radius_m)
        if self.prediction is None:
            cm = build_costmap(obstacle | marks, self.resolution_m, cfg.costmap, self.unknown,
                               self.origin_xy)
        else:
            layers = planning_layers(obstacle, self.unknown, *self.prediction, self.resolution_m,
                                     prediction_cfg)
            layers.predicted_obstacle_p[footprint] = 0.0  # the robot stands there: not a wall
            cm = costmap_with_prediction(layers, self.resolution_m, cfg.costmap,
                                         prediction_cfg, self.origin_xy, marks)
        # let the robot leave the inflation band it may be sitting in
        return cm.with_cleared_disc(x, y, max(clear, cfg.costmap.robot_radius_m))

    def goal_invalid(self, gx: float, gy: float, goal_search_radius_m: float) -> str:
        """'outside_map' / 'in_obstacle' (an observed obstacle with no free cell within
        goal_search_radius_m) for a goal at (gx, gy), else ''."""
        ny, nx = self.obstacle.shape
        i = int(math.floor((gx - self.origin_xy[0]) / self.resolution_m))
        j = int(math.floor((gy - self.origin_xy[1]) / self.resolution_m))
        if not (0 <= i < nx and 0 <= j < ny):
            return "outside_map"
        if not self.obstacle[j, i]:
            return ""
        r = max(0, int(round(goal_search_radius_m / self.resolution_m)))
        win = self.obstacle[max(0, j - r):j + r + 1, max(0, i - r):i + r + 1]
        return "in_obstacle" if win.all() else ""

    def blocked(self, x: float, y: float) -> bool:
        """True when (x, y) is off the map or in an observed obstacle."""
        i = int(math.floor((x - self.origin_xy[0]) / self.resolution_m))
        j = int(math.floor((y - self.origin_xy[1]) / self.resolution_m))
        ny, nx = self.obstacle.shape
        return not (0 <= i < nx and 0 <= j < ny) or bool(self.obstacle[j, i])

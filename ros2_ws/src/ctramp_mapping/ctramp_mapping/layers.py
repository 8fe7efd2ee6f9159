"""Derived layers of an elevation map (arrays [j, i], NaN = unknown), plain numpy + OpenCV."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

HEIGHT_MAX_M = 1.0       # OccupancyGrid heightmap encoding full scale (docs/architecture.md)
OBSTACLE = 100
FREE = 0
UNKNOWN = -1


def window_cells(window_m: float, resolution_m: float) -> int:
    """Odd kernel width in cells covering about window_m (at least 3)."""
    k = int(round(window_m / resolution_m))
    return max(3, k | 1)


def local_ground(elevation: np.ndarray, resolution_m: float, window_m: float = 1.2) -> np.ndarray:
    """Min of the known heights in a window_m square around each cell (NaN where none known).

    A min filter, because the LiDAR sees obstacles' sides, not their tops: the ground beside a
    wall is always in the window while the wall cells are few.
    """
    filled = np.where(np.isnan(elevation), np.float32(np.inf), elevation).astype(np.float32)
    k = window_cells(window_m, resolution_m)
    ground = cv2.erode(filled, np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
    ground[np.isinf(ground)] = np.nan
    return ground


@dataclass(frozen=True)
class ObstacleConfig:
    """A known cell is an obstacle when either test holds.

    - height: more than obstacle_height_m above the local ground (min over ground_window_m),
      the thesis's move_base obstacle height;
    - step: more than step_height_m above the min over step_window_m (a wall: 0.45 m within
      ~0.25 m is a step far over any slope or ground clearance of a Jackal). A LiDAR mounted
      ~0.3 m up sees walls from below and often not their top edge, so a 0.7 m wall can read
      0.55 m; the step test still flags it. step_height_m <= 0 disables it.
    """
    obstacle_height_m: float = 0.6
    ground_window_m: float = 1.2
    step_height_m: float = 0.45
    step_window_m: float = 0.6

    def validate(self) -> None:
        for name in ("obstacle_height_m", "ground_window_m", "step_window_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ObstacleConfig.{name} must be > 0, got {getattr(self, name)!r}")


def obstacle_mask(elevation: np.ndarray, resolution_m: float, cfg: ObstacleConfig = ObstacleConfig()) -> np.ndarray:
    """bool [j, i]: known cells that are obstacles by the height or step test (ObstacleConfig)."""
    with np.errstate(invalid="ignore"):
        mask = (elevation - local_ground(elevation, resolution_m, cfg.ground_window_m)) > cfg.obstacle_height_m
        if cfg.step_height_m > 0:
            mask |= (elevation - local_ground(elevation, resolution_m, cfg.step_window_m)) > cfg.step_height_m
    return mask


def obstacle_grid(elevation: np.ndarray, resolution_m: float, cfg: ObstacleConfig = ObstacleConfig()) -> np.ndarray:
    """int8 [j, i] for nav_msgs/OccupancyGrid: 100 obstacle, 0 free, -1 unknown."""
    out = np.where(np.isnan(elevation), np.int8(UNKNOWN), np.int8(FREE)).astype(np.int8)
    out[obstacle_mask(elevation, resolution_m, cfg)] = OBSTACLE
    return out


def height_occupancy(elevation: np.ndarray, height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """int8 [j, i] heightmap encoding: round(100 * clip(h, 0, max) / max), -1 unknown."""
    with np.errstate(invalid="ignore"):
        scaled = np.rint(np.clip(elevation, 0.0, height_max_m) * (100.0 / height_max_m))
    out = np.nan_to_num(scaled, nan=UNKNOWN).astype(np.int8)
    return out

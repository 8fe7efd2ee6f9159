"""Derived layers of an elevation map (arrays [j, i], NaN = unknown), plain numpy + OpenCV."""
from __future__ import annotations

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


def obstacle_mask(elevation: np.ndarray, resolution_m: float, obstacle_height_m: float = 0.6,
                  ground_window_m: float = 1.2) -> np.ndarray:
    """bool [j, i]: known cells higher than obstacle_height_m above their local ground."""
    ground = local_ground(elevation, resolution_m, ground_window_m)
    with np.errstate(invalid="ignore"):
        return (elevation - ground) > obstacle_height_m


def obstacle_grid(elevation: np.ndarray, resolution_m: float, obstacle_height_m: float = 0.6,
                  ground_window_m: float = 1.2) -> np.ndarray:
    """int8 [j, i] for nav_msgs/OccupancyGrid: 100 obstacle, 0 free, -1 unknown."""
    out = np.where(np.isnan(elevation), np.int8(UNKNOWN), np.int8(FREE)).astype(np.int8)
    out[obstacle_mask(elevation, resolution_m, obstacle_height_m, ground_window_m)] = OBSTACLE
    return out


def height_occupancy(elevation: np.ndarray, height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """int8 [j, i] heightmap encoding: round(100 * clip(h, 0, max) / max), -1 unknown."""
    with np.errstate(invalid="ignore"):
        scaled = np.rint(np.clip(elevation, 0.0, height_max_m) * (100.0 / height_max_m))
    out = np.nan_to_num(scaled, nan=UNKNOWN).astype(np.int8)
    return out

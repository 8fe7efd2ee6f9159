"""Where a Jackal can drive: obstacle and slope masks, the largest free region, sampling.

A cell is free when it is not an obstacle (height above local ground over 0.6 m), its
slope is climbable, and it is at least robot_radius_m from any untraversable cell (so
the robot's footprint fits). Spawn points and waypoints come from the largest
4-connected component of the free cells, so every sampled point is reachable from
every other one.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from typing import Protocol

from ctramp_common.constants import OBSTACLE_MIN_HEIGHT_M
from ctramp_navigation.distance import euclidean_distance_cells


class Terrain(Protocol):
    """What traversability needs of a height field (ctramp_sim.terrain.Terrain is one)."""
    heights: np.ndarray      # float32[j, i] [m]
    ground: np.ndarray       # float32[j, i] [m], heights without obstacles
    resolution_m: float


@dataclass(frozen=True, eq=False)
class HeightField:
    """A plain height field, e.g. from a ground-truth HeightMap message."""
    heights: np.ndarray
    ground: np.ndarray
    resolution_m: float

    @classmethod
    def from_heights(cls, heights: np.ndarray, resolution_m: float) -> "HeightField":
        h = np.ascontiguousarray(heights, np.float32)
        if h.ndim != 2 or not np.all(np.isfinite(h)):
            raise ValueError("heights must be a finite 2-D array")
        return cls(h, estimate_ground(h, resolution_m), float(resolution_m))


def estimate_ground(heights: np.ndarray, resolution_m: float, window_m: float = 8.0) -> np.ndarray:
    """Ground under obstacles by grey opening (erode then dilate) over window_m.

    Used for height maps loaded from files, which carry no obstacle mask. Obstacles
    narrower than window_m are removed; the smooth ground varies little over the window.
    """
    k = max(3, int(round(window_m / resolution_m)) | 1)
    kernel = np.ones((k, k), np.uint8)
    h = np.ascontiguousarray(heights, np.float32)
    opened = cv2.dilate(cv2.erode(h, kernel, borderType=cv2.BORDER_REPLICATE), kernel,
                        borderType=cv2.BORDER_REPLICATE)
    return np.minimum(opened, h).astype(np.float32)


@dataclass(frozen=True)
class TraversabilityConfig:
    obstacle_min_height_m: float = OBSTACLE_MIN_HEIGHT_M
    max_slope_deg: float = 25.0    # conservative for a 17 kg skid-steer robot on loose ground
    robot_radius_m: float = 0.35   # half-diagonal of the 0.508 x 0.430 m footprint, rounded up
    border_margin_m: float = 0.5   # keep away from the world's edge (no terrain beyond it)


def obstacle_mask(terrain: Terrain, min_height_m: float = OBSTACLE_MIN_HEIGHT_M) -> np.ndarray:
    """bool[j, i]: height above the local ground over min_height_m."""
    return (terrain.heights - terrain.ground) > min_height_m


def slope_deg(heights: np.ndarray, resolution_m: float) -> np.ndarray:
    """float32[j, i] slope of the height surface in degrees (central differences)."""
    gy, gx = np.gradient(heights.astype(np.float64), resolution_m)
    return np.degrees(np.arctan(np.hypot(gx, gy))).astype(np.float32)


def untraversable_mask(terrain: Terrain, cfg: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """bool[j, i]: obstacles plus ground too steep to climb."""
    return obstacle_mask(terrain, cfg.obstacle_min_height_m) | (slope_deg(terrain.ground, terrain.resolution_m)
                                                                > cfg.max_slope_deg)


def free_mask(terrain: Terrain, cfg: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """bool[j, i]: cells whose centre is at least robot_radius_m from untraversable cells and the border."""
    blocked = untraversable_mask(terrain, cfg)
    # distanceTransform measures to the nearest zero pixel: zeros = blocked cells.
    dist_m = euclidean_distance_cells((~blocked).astype(np.uint8))
    dist_m = dist_m * terrain.resolution_m
    free = dist_m > cfg.robot_radius_m
    border = int(np.ceil(cfg.border_margin_m / terrain.resolution_m))
    if border > 0:
        free[:border, :] = free[-border:, :] = False
        free[:, :border] = free[:, -border:] = False
    return free


def largest_component(mask: np.ndarray) -> np.ndarray:
    """bool[j, i]: the largest 4-connected component of mask (all False if mask is empty)."""
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    if count <= 1:
        return np.zeros(mask.shape, bool)
    sizes = np.bincount(labels.ravel(), minlength=count)
    sizes[0] = 0  # label 0 is the background
    return labels == int(np.argmax(sizes))


def largest_traversable_region(terrain: Terrain, cfg: TraversabilityConfig = TraversabilityConfig()) -> np.ndarray:
    """bool[j, i]: the largest connected region where the robot (with clearance) fits."""
    return largest_component(free_mask(terrain, cfg))


def cell_centres_xy(cells_ji: np.ndarray, resolution_m: float) -> np.ndarray:
    """(n, 2) map xy of cell centres from (n, 2) (j, i) indices."""
    return np.stack([(cells_ji[:, 1] + 0.5) * resolution_m, (cells_ji[:, 0] + 0.5) * resolution_m], axis=1)


def contains(region: np.ndarray, xy: np.ndarray, resolution_m: float) -> np.ndarray:
    """bool (n,): whether each map point lies in a region cell (False outside the grid)."""
    xy = np.atleast_2d(np.asarray(xy, np.float64))
    i = np.floor(xy[:, 0] / resolution_m).astype(int)
    j = np.floor(xy[:, 1] / resolution_m).astype(int)
    inside = (i >= 0) & (j >= 0) & (i < region.shape[1]) & (j < region.shape[0])
    out = np.zeros(len(xy), bool)
    out[inside] = region[j[inside], i[inside]]
    return out


def sample_points(region: np.ndarray, n: int, min_sep_m: float, rng: np.random.Generator,
                  resolution_m: float = 30.0 / 256, max_tries: int = 20000) -> np.ndarray:
    """(n, 2) map xy at region cell centres, pairwise at least min_sep_m apart.

    Random sequential placement; raises ValueError when n points do not fit.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    cells = np.argwhere(region)
    if n > 0 and len(cells) == 0:
        raise ValueError("region is empty")
    chosen: list[np.ndarray] = []
    candidates = cell_centres_xy(cells, resolution_m) if len(cells) else np.zeros((0, 2))
    tries = 0
    while len(chosen) < n:
        if tries >= max_tries:
            raise ValueError(f"could not place {n} points {min_sep_m} m apart in the region "
                             f"({len(chosen)} placed)")
        batch = candidates[rng.integers(0, len(candidates), size=256)]
        for p in batch:
            tries += 1
            if all(np.hypot(*(p - q)) >= min_sep_m for q in chosen):
                chosen.append(p)
                if len(chosen) == n:
                    break
    return np.array(chosen, np.float64).reshape(n, 2)

"""Planning costmap: lethal cells (obstacles inflated by the robot radius) plus a soft cost.

Grid layout follows docs/architecture.md: ``A[j, i]``, row j along +y, column i along +x,
cell (i, j) centred at ``origin + ((i + 0.5) * res, (j + 0.5) * res)``.

Obstacle layer input: 1 (or > 0.5) obstacle, 0 free, -1 / NaN unknown. Unknown cells are
optimistic (free) by default, the way move_base plans through unexplored space.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ctramp_common.constants import OBSTACLE_MIN_HEIGHT_M  # 0.6 m, the thesis's move_base value
from ctramp_navigation.distance import euclidean_distance_cells


@dataclass(frozen=True)
class CostmapConfig:
    robot_radius_m: float = 0.3          # centres closer than this to an obstacle are lethal
    inflation_radius_m: float = 1.0      # soft cost falls to zero at this distance from an obstacle
    soft_cost_max: float = 3.0           # soft cost just outside the lethal band (multiplies step length)
    soft_cost_exponent: float = 2.0      # shape of the fall-off: ((r_inf - d) / (r_inf - r_robot)) ** p
    unknown_cost: float = 0.0            # extra soft cost of unknown cells (0 = optimistic)
    unknown_is_obstacle: bool = False    # pessimistic planning through unknown space
    border_wall_m: float = 0.0           # virtual obstacle along the grid edge: there is no terrain beyond it

    def validate(self) -> None:
        if self.robot_radius_m < 0.0:
            raise ValueError(f"robot_radius_m must be >= 0, got {self.robot_radius_m}")
        if self.inflation_radius_m < self.robot_radius_m:
            raise ValueError(
                f"inflation_radius_m ({self.inflation_radius_m}) must be >= robot_radius_m "
                f"({self.robot_radius_m})")
        if self.soft_cost_max < 0.0 or self.unknown_cost < 0.0:
            raise ValueError("soft_cost_max and unknown_cost must be >= 0")
        if self.soft_cost_exponent <= 0.0:
            raise ValueError(f"soft_cost_exponent must be > 0, got {self.soft_cost_exponent}")
        if self.border_wall_m < 0.0:
            raise ValueError(f"border_wall_m must be >= 0, got {self.border_wall_m}")


@dataclass
class Costmap:
    """lethal[j, i] bool; cost[j, i] float32 soft cost >= 0 (meaningless where lethal)."""

    lethal: np.ndarray
    cost: np.ndarray
    obstacle: np.ndarray          # the (un-inflated) obstacle cells used to build it
    resolution_m: float
    origin_xy: tuple[float, float] = (0.0, 0.0)
    clearance_m: np.ndarray | None = None  # cell centre to the nearest obstacle cell's edge
    robot_radius_m: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.lethal.shape  # (rows = ny, cols = nx)

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """(i, j) of the cell containing (x, y); may lie outside the grid."""
        i = int(np.floor((x - self.origin_xy[0]) / self.resolution_m))
        j = int(np.floor((y - self.origin_xy[1]) / self.resolution_m))
        return i, j

    def cell_to_world(self, i: np.ndarray | int, j: np.ndarray | int) -> tuple:
        x = self.origin_xy[0] + (np.asarray(i) + 0.5) * self.resolution_m
        y = self.origin_xy[1] + (np.asarray(j) + 0.5) * self.resolution_m
        return x, y

    def in_bounds(self, i: int, j: int) -> bool:
        ny, nx = self.lethal.shape
        return 0 <= i < nx and 0 <= j < ny

    def is_lethal_xy(self, x: float, y: float) -> bool:
        """Lethal or outside the grid."""
        i, j = self.world_to_cell(x, y)
        return not self.in_bounds(i, j) or bool(self.lethal[j, i])

    def with_cleared_disc(self, x: float, y: float, radius_m: float) -> "Costmap":
        """A copy whose cells within radius_m of (x, y) (and the cell under it) are not lethal.

        Lets the planner leave the robot's cell when the robot sits inside the inflation band.
        """
        disc = disc_mask(self.lethal.shape, self.resolution_m, self.origin_xy, x, y, radius_m)
        return replace(self, lethal=self.lethal & ~disc)


def disc_mask(shape: tuple[int, int], resolution_m: float, origin_xy: tuple[float, float],
              x: float, y: float, radius_m: float) -> np.ndarray:
    """bool[j, i]: cells whose centre lies within radius_m of (x, y), plus the cell containing it."""
    ny, nx = shape
    jj, ii = np.ogrid[0:ny, 0:nx]
    cx = origin_xy[0] + (ii + 0.5) * resolution_m
    cy = origin_xy[1] + (jj + 0.5) * resolution_m
    disc = (cx - x) ** 2 + (cy - y) ** 2 <= radius_m ** 2
    ci = int(np.floor((x - origin_xy[0]) / resolution_m))
    cj = int(np.floor((y - origin_xy[1]) / resolution_m))
    if 0 <= ci < nx and 0 <= cj < ny:
        disc[cj, ci] = True
    return disc


def obstacle_layer_from_grid(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(obstacle bool, unknown bool) from an int8/float layer: 1 obstacle, 0 free, -1/NaN unknown.

    OccupancyGrid probabilities (0..100) are accepted too: >= 50 counts as obstacle.
    """
    a = np.asarray(grid)
    if a.ndim != 2:
        raise ValueError(f"obstacle grid must be 2-D, got shape {a.shape}")
    af = a.astype(np.float32, copy=False)
    unknown = ~np.isfinite(af) | (af < 0)
    threshold = 50.0 if np.nanmax(np.where(unknown, 0, af), initial=0) > 1.0 else 0.5
    obstacle = ~unknown & (af >= threshold)
    return obstacle, unknown


def obstacle_layer_from_elevation(heights: np.ndarray, resolution_m: float,
                                  min_height_m: float = OBSTACLE_MIN_HEIGHT_M,
                                  ground_window_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(obstacle bool, unknown bool) from heights[j, i] (NaN unknown).

    Local ground = minimum of the known heights in a ground_window_m square (grey erosion);
    a cell is an obstacle when it stands more than min_height_m above it. The interior of an
    obstacle wider than the window can read as ground, but its rim stays an obstacle, which is
    all a planner needs.
    """
    h = np.asarray(heights, dtype=np.float32)
    if h.ndim != 2:
        raise ValueError(f"elevation grid must be 2-D, got shape {h.shape}")
    unknown = ~np.isfinite(h)
    k = max(3, int(round(ground_window_m / resolution_m)) | 1)
    big = np.float32(1e6)
    ground = cv2.erode(np.where(unknown, big, h), np.ones((k, k), np.uint8),
                       borderType=cv2.BORDER_REPLICATE)
    obstacle = ~unknown & (ground < big) & (h - ground > min_height_m)
    return obstacle, unknown


def build_costmap(obstacle: np.ndarray, resolution_m: float, cfg: CostmapConfig = CostmapConfig(),
                  unknown: np.ndarray | None = None,
                  origin_xy: tuple[float, float] = (0.0, 0.0)) -> Costmap:
    """Inflate obstacle cells: lethal within robot_radius_m, soft cost out to inflation_radius_m."""
    cfg.validate()
    obstacle = np.asarray(obstacle, dtype=bool)
    if unknown is not None and cfg.unknown_is_obstacle:
        obstacle = obstacle | unknown
    if cfg.border_wall_m > 0.0:
        # a robot that leaves the map can never plan again (no terrain, no cells): wall it in
        width = max(1, int(round(cfg.border_wall_m / resolution_m)))
        obstacle = obstacle.copy()
        obstacle[:width, :] = obstacle[-width:, :] = True
        obstacle[:, :width] = obstacle[:, -width:] = True
    if obstacle.any():
        # distance (in cells, centre to centre) to the nearest obstacle cell
        src = np.where(obstacle, 0, 255).astype(np.uint8)
        dist_m = euclidean_distance_cells(src) * resolution_m
    else:
        dist_m = np.full(obstacle.shape, np.inf, np.float32)
    # an obstacle cell reaches half a cell beyond its centre
    clearance_m = dist_m - 0.5 * resolution_m
    lethal = obstacle | (clearance_m < cfg.robot_radius_m)
    band = cfg.inflation_radius_m - cfg.robot_radius_m
    if band > 0.0 and cfg.soft_cost_max > 0.0:
        frac = np.clip((cfg.inflation_radius_m - clearance_m) / band, 0.0, 1.0)
        cost = (cfg.soft_cost_max * frac ** cfg.soft_cost_exponent).astype(np.float32)
    else:
        cost = np.zeros(obstacle.shape, np.float32)
    if unknown is not None and cfg.unknown_cost > 0.0:
        cost = cost + np.float32(cfg.unknown_cost) * unknown.astype(np.float32)
    return Costmap(lethal=lethal, cost=cost, obstacle=obstacle, resolution_m=float(resolution_m),
                   origin_xy=(float(origin_xy[0]), float(origin_xy[1])),
                   clearance_m=clearance_m.astype(np.float32), robot_radius_m=cfg.robot_radius_m)


def costmap_from_grid(grid: np.ndarray, resolution_m: float, cfg: CostmapConfig = CostmapConfig(),
                      origin_xy: tuple[float, float] = (0.0, 0.0)) -> Costmap:
    obstacle, unknown = obstacle_layer_from_grid(grid)
    return build_costmap(obstacle, resolution_m, cfg, unknown, origin_xy)


def costmap_from_elevation(heights: np.ndarray, resolution_m: float,
                           cfg: CostmapConfig = CostmapConfig(),
                           origin_xy: tuple[float, float] = (0.0, 0.0),
                           min_height_m: float = OBSTACLE_MIN_HEIGHT_M) -> Costmap:
    obstacle, unknown = obstacle_layer_from_elevation(heights, resolution_m, min_height_m)
    return build_costmap(obstacle, resolution_m, cfg, unknown, origin_xy)

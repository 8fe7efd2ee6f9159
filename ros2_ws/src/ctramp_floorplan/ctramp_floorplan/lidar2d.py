"""A planar 2D LiDAR on the ground-truth grid: vectorized ray marching, no physics engine.

Each of ``beams`` rays is sampled every ``step_cells`` from the sensor (at the centre of its
cell) out to ``range_m``. A ray stops at the first cell that is not free: an obstacle cell there
is observed as an obstacle, a void cell (outside the building) is not observed at all. Every cell
the ray crossed before it is observed free. No noise: the paper's partial maps are exact.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ctramp_floorplan.grid import FREE, KNOWN_FREE, KNOWN_OBSTACLE, OBSTACLE


@dataclass
class LidarConfig:
    beams: int = 720          # 0.5 deg: beams stay < 1 cell apart out to ~11 m at 0.1 m cells
    range_m: float = 8.0
    step_cells: float = 0.5   # ray-marching step

    def to_dict(self) -> dict:
        return asdict(self)


class Lidar2D:
    """Casts a full revolution from a cell; directions and sample offsets are computed once."""

    def __init__(self, cfg: LidarConfig, resolution_m: float) -> None:
        self.cfg = cfg
        angles = np.linspace(0.0, 2.0 * np.pi, cfg.beams, endpoint=False)
        steps = np.arange(0.0, cfg.range_m / resolution_m, cfg.step_cells)
        self._dr = np.sin(angles)[:, None] * steps[None, :]  # (B, S) row offsets
        self._dc = np.cos(angles)[:, None] * steps[None, :]  # (B, S) column offsets

    def scan(self, grid: np.ndarray, rc: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Observed cells from cell ``rc``: (free flat indices, obstacle flat indices)."""
        h, w = grid.shape
        rows = np.floor(rc[0] + 0.5 + self._dr).astype(np.int64)  # (B, S)
        cols = np.floor(rc[1] + 0.5 + self._dc).astype(np.int64)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        flat = np.where(inside, rows * w + cols, 0)
        blocked = ~inside | (grid.ravel()[flat] != FREE)
        first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), blocked.shape[1])  # (B,)
        before = np.arange(blocked.shape[1])[None, :] < first[:, None]
        free_idx = np.unique(flat[before])
        hit_beams = np.nonzero(first < blocked.shape[1])[0]
        hit_flat = flat[hit_beams, first[hit_beams]]
        hit_ok = inside[hit_beams, first[hit_beams]] & (grid.ravel()[hit_flat] == OBSTACLE)
        return free_idx, np.unique(hit_flat[hit_ok])

    def observe(self, grid: np.ndarray, known: np.ndarray, rc: tuple[int, int]) -> None:
        """Scan from ``rc`` and write the observations into ``known`` (in place)."""
        free_idx, obstacle_idx = self.scan(grid, rc)
        flat = known.reshape(-1)
        flat[free_idx] = KNOWN_FREE
        flat[obstacle_idx] = KNOWN_OBSTACLE

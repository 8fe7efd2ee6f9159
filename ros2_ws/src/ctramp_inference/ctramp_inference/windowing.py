"""Predicting on maps of any origin, size and resolution with a model trained on one extent.

The networks were trained on square ``size_m`` x ``size_m`` maps (30 m) whose corner is the
map-frame origin, with the peer trajectory in that square's coordinates. A live map is whatever
the mapping node (or a real robot's mapper) publishes: any origin, resolution, width and height.
This module carries the map's geometry (``GridGeometry``, read from the HeightMap message),
cuts windows of the model's trained extent out of it, moves the peer points into each window's
coordinates, predicts per window and pastes the results back. No rclpy, no torch.

Window rule (``plan_windows``), with ``n = round(size_m / resolution)`` cells per window edge:
- a map that fits in one window (width and height <= n) gets exactly one window anchored at the
  map's cell (0, 0) — for today's 30 m maps that is the whole map, the input the model was
  trained on; cells beyond the map are padded unknown;
- a larger (or unbounded) map gets windows along the peer's path: the path, in order, is cut
  into chunks whose bounding box stays within ``n // 2`` cells in x and y, and each chunk gets a
  window centred on its bounding box (snapped to whole cells), so the path keeps at least a
  quarter window (7.5 m) of context on every side. Cost grows with the path, not the map.
Each window sees only its own chunk's points (points outside a window would be clipped to its
border by the tokenizer and mislead it); with no finite points a map that fits still gets its
one window (the baseline ``vae`` needs no trajectory), a larger map gets none.

Overlap rule (``predict_windowed``): per cell, observed cells keep their observed height
(confidence 1); among windows that predicted an unknown cell, the one with the highest
confidence wins (ties: the earlier window along the path) — the same rule as the multi-peer
fusion in ctramp_inference.fusion. Predicted cells outside the map are dropped.

Windows are placed in whole cells of the input grid, so shifting a map and its trajectory by
whole cells shifts the prediction alike (tested).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

__all__ = ["GridGeometry", "Window", "WindowedPrediction", "grid_problem", "plan_windows",
           "predict_windowed", "window_cells"]


@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies in the map frame: A[j, i] covers x in origin_x + [i, i+1) * res."""
    origin_xy_m: tuple[float, float]
    resolution_m: float
    rows: int   # cells along y (HeightMap.height)
    cols: int   # cells along x (HeightMap.width)

    def to_cells(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2) map-frame x, y [m] -> (N, 2) continuous (col, row) cell coordinates."""
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        return (xy - np.asarray(self.origin_xy_m, dtype=np.float64)) / self.resolution_m


def grid_problem(resolution_m: float, width: int, height: int, n_values: int,
                 origin_xy_m: Sequence[float] = (0.0, 0.0),
                 origin_quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> str | None:
    """Why a grid message cannot be used (None when it can): resolution, size, data length, pose."""
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        return f"resolution {resolution_m!r} m is not a positive finite number"
    if width <= 0 or height <= 0:
        return f"size {width}x{height} cells is empty"
    if n_values != width * height:
        return f"data has {n_values} values but width x height = {width}x{height} = {width * height}"
    if not all(math.isfinite(v) for v in origin_xy_m):
        return f"origin {tuple(origin_xy_m)} is not finite"
    qx, qy, qz, qw = (float(v) for v in origin_quat_xyzw)
    if abs(qx) > 1e-6 or abs(qy) > 1e-6 or abs(qz) > 1e-6 or abs(abs(qw) - 1.0) > 1e-6:
        return f"origin orientation {tuple(origin_quat_xyzw)} is not identity (rotated grids unsupported)"
    return None


def window_cells(model_size_m: float, resolution_m: float) -> int:
    """Cells per edge of a window of the model's trained extent at this resolution."""
    return max(2, int(round(model_size_m / resolution_m)))


@dataclass(frozen=True)
class Window:
    row0: int                 # grid row of the window's cell (0, 0); may be < 0 or beyond the map
    col0: int
    cells: int                # edge length n
    point_index: np.ndarray   # indices into the trajectory of the points this window uses


def _chunks(cells_xy: np.ndarray, max_extent: float) -> list[np.ndarray]:
    """Split the path, in order, into index runs whose bounding box is <= max_extent cells."""
    runs, start = [], 0
    lo = hi = cells_xy[0]
    for k in range(1, len(cells_xy)):
        nlo, nhi = np.minimum(lo, cells_xy[k]), np.maximum(hi, cells_xy[k])
        if np.any(nhi - nlo > max_extent):
            runs.append(np.arange(start, k))
            start, lo, hi = k, cells_xy[k], cells_xy[k]
        else:
            lo, hi = nlo, nhi
    runs.append(np.arange(start, len(cells_xy)))
    return runs


def plan_windows(geom: GridGeometry, xy_m: np.ndarray | None, n: int) -> list[Window]:
    """Windows (n x n cells) to predict on for this map and peer path (rule in the module doc)."""
    xy = np.zeros((0, 2)) if xy_m is None else np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    finite = np.flatnonzero(np.isfinite(xy).all(axis=1))
    cells = geom.to_cells(xy[finite])
    if geom.rows <= n and geom.cols <= n:
        inside = np.all((cells >= 0.0) & (cells < n), axis=1)
        return [Window(0, 0, n, finite[inside])]
    if finite.size == 0:
        return []
    windows = []
    for run in _chunks(cells, max_extent=n // 2):
        centre = 0.5 * (cells[run].min(axis=0) + cells[run].max(axis=0))   # (col, row)
        col0, row0 = (int(v) for v in np.floor(centre - n / 2.0 + 0.5))
        windows.append(Window(row0, col0, n, finite[run]))
    return windows


def _cut(grid: np.ndarray, w: Window, fill: float) -> np.ndarray:
    """The window's n x n block of grid, cells beyond the grid set to fill."""
    out = np.full((w.cells, w.cells), fill, dtype=grid.dtype)
    r0, c0 = max(w.row0, 0), max(w.col0, 0)
    r1, c1 = min(w.row0 + w.cells, grid.shape[0]), min(w.col0 + w.cells, grid.shape[1])
    if r1 > r0 and c1 > c0:
        out[r0 - w.row0:r1 - w.row0, c0 - w.col0:c1 - w.col0] = grid[r0:r1, c0:c1]
    return out


class _Predicts(Protocol):
    cfg: object   # has size_m: the model's trained extent [m]

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray | None = None,
                region_threshold: float | None = None): ...


@dataclass
class WindowedPrediction:
    """Same fields as predictor.Prediction, at the map's shape, plus the windows used."""
    height: np.ndarray          # (rows, cols) float32 [m]: observed kept, predicted filled, NaN else
    obstacle_prob: np.ndarray   # (rows, cols) float32
    confidence: np.ndarray      # (rows, cols) float32 in [0, 1]
    predicted_mask: np.ndarray  # (rows, cols) bool
    windows: list[Window]


def predict_windowed(predictor: _Predicts, height: np.ndarray, geom: GridGeometry,
                     peer_xy_m: np.ndarray | None, region_threshold: float | None = None
                     ) -> WindowedPrediction:
    """Predict on a map of any geometry; peer_xy_m (N, 2) in the map's frame [m]."""
    height = np.asarray(height, dtype=np.float32)
    if height.shape != (geom.rows, geom.cols):
        raise ValueError(f"height shape {height.shape} != geometry {geom.rows}x{geom.cols}")
    size_m = float(predictor.cfg.size_m)
    n = window_cells(size_m, geom.resolution_m)
    xy = np.zeros((0, 2)) if peer_xy_m is None else np.asarray(peer_xy_m, dtype=np.float64).reshape(-1, 2)
    windows = plan_windows(geom, xy, n)
    known = np.isfinite(height)
    best = np.zeros(height.shape, np.float32)
    out_h = np.full(height.shape, np.nan, np.float32)
    out_obs = np.zeros(height.shape, np.float32)
    cells_xy = geom.to_cells(xy)
    for w in windows:
        local = (cells_xy[w.point_index] - (w.col0, w.row0)) * (size_m / n)   # window metres
        pred = predictor.predict(_cut(height, w, np.nan), local, region_threshold=region_threshold)
        r0, c0 = max(w.row0, 0), max(w.col0, 0)
        r1, c1 = min(w.row0 + n, geom.rows), min(w.col0 + n, geom.cols)
        if r1 <= r0 or c1 <= c0:
            continue
        src = (slice(r0 - w.row0, r1 - w.row0), slice(c0 - w.col0, c1 - w.col0))
        dst = (slice(r0, r1), slice(c0, c1))
        conf = np.where(pred.predicted_mask[src] & ~known[dst], pred.confidence[src], 0.0)
        better = conf > best[dst]
        best[dst] = np.where(better, conf, best[dst])
        out_h[dst] = np.where(better, pred.height[src], out_h[dst])
        out_obs[dst] = np.where(better, pred.obstacle_prob[src], out_obs[dst])
    predicted = best > 0.0
    threshold_m = float(getattr(predictor.cfg, "observed_obstacle_threshold_m", 0.5))
    observed_obs = (np.nan_to_num(height, nan=0.0) > threshold_m).astype(np.float32)  # as the predictor
    return WindowedPrediction(
        height=np.where(known, height, out_h).astype(np.float32),
        obstacle_prob=np.where(known, observed_obs, np.where(predicted, out_obs, 0.0)).astype(np.float32),
        confidence=np.where(known, 1.0, best).astype(np.float32),
        predicted_mask=predicted, windows=windows)

"""Augmentations shared by the builder and training code.

Rotation: k quarter turns applied to a grid as ``np.rot90(A, k)`` on the ``A[j, i]`` array
(docs/dataset_format.md). Because row 0 is the y = 0 edge, that is a turn from +y towards +x
in the map plane (clockwise when x points right and y up; counter-clockwise as an image with row
0 drawn at the top). The matching point transform, about the map centre, per quarter turn, is
``(x, y) -> (y, size - x)``: the cell (i, j) moves to (j, n - 1 - i), exactly as np.rot90 moves
the array element. ``rotate_xy(rotate_xy(p, k), 4 - k) == p``.
"""
from __future__ import annotations

import numpy as np


def rotate_grid(a: np.ndarray, k: int) -> np.ndarray:
    """Rotate the last two axes ([..., j, i]) by k quarter turns, like np.rot90(A, k) for 2-D A."""
    return np.ascontiguousarray(np.rot90(a, k % 4, axes=(-2, -1)))


def rotate_xy(xy: np.ndarray, k: int, size_m: float) -> np.ndarray:
    """(..., 2) map points under the quarter turns rotate_grid applies (NaN stays NaN)."""
    out = np.array(xy, dtype=np.float32, copy=True)
    for _ in range(k % 4):
        x = out[..., 0].copy()
        out[..., 0] = out[..., 1]
        out[..., 1] = size_m - x
    return out


def random_rect_mask(shape: tuple[int, int], rng: np.random.Generator, n_min: int = 1, n_max: int = 4,
                     min_frac: float = 0.1, max_frac: float = 0.4) -> np.ndarray:
    """bool [j, i]: union of n_min..n_max random axis-aligned rectangles, edges min..max_frac of the map.

    The thesis's Robot 1 input (4.4.1): arbitrarily sized unknown regions cut out of a map.
    """
    rows, cols = shape
    mask = np.zeros(shape, bool)
    for _ in range(int(rng.integers(n_min, n_max + 1))):
        h = max(1, int(rng.uniform(min_frac, max_frac) * rows))
        w = max(1, int(rng.uniform(min_frac, max_frac) * cols))
        j0 = int(rng.integers(0, rows - h + 1))
        i0 = int(rng.integers(0, cols - w + 1))
        mask[j0:j0 + h, i0:i0 + w] = True
    return mask


def subtrajectory_windows(n_points: int, n_windows: int, rng: np.random.Generator,
                          min_points: int = 20, min_fraction: float = 0.5) -> list[tuple[int, int]]:
    """[start, stop) windows of a trajectory for sub-trajectory pairs (thesis 4.3.1).

    The first window is the second half (the part that saw most of the map at its end); the
    others are random contiguous windows of at least min_fraction of the points. Trajectories
    shorter than 2 * min_points give none.
    """
    if n_windows <= 0 or n_points < 2 * min_points:
        return []
    windows = [(n_points // 2, n_points)]
    lo_len = max(min_points, int(np.ceil(min_fraction * n_points)))
    while len(windows) < n_windows:
        length = int(rng.integers(lo_len, n_points))  # strictly shorter than the whole
        start = int(rng.integers(0, n_points - length + 1))
        windows.append((start, start + length))
    return windows


def resample_points(xy: np.ndarray, max_points: int) -> np.ndarray:
    """Keep at most max_points of an (n, 2) polyline, evenly by index, first and last kept."""
    n = xy.shape[0]
    if n <= max_points:
        return xy
    idx = np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(np.int64))
    return xy[idx]


def pad_points(xy: np.ndarray, length: int) -> np.ndarray:
    """(n, 2) -> (length, 2) float32, NaN padded (n <= length)."""
    out = np.full((length, 2), np.nan, np.float32)
    out[: xy.shape[0]] = xy
    return out

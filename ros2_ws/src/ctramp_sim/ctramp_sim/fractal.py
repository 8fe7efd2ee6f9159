"""The thesis's fractal: diamond-square fields (plain numpy), the terrain generator's source of relief.

Used by terrain (the thesis's ground and blobs), terrain_families and obstacles.
"""
from __future__ import annotations

import numpy as np


def diamond_square(levels: int, roughness: float, rng: np.random.Generator,
                   base_step: int | None = None) -> np.ndarray:
    """A (2**levels + 1)^2 diamond-square field, normalised to 0..1 (float64).

    base_step (a power of two, default 2**levels) seeds an independent random lattice
    of that spacing before refining, which removes features larger than the lattice.
    """
    n = 2 ** levels + 1
    step = n - 1 if base_step is None else int(np.clip(base_step, 2, n - 1))
    a = np.zeros((n, n))
    a[::step, ::step] = rng.uniform(-1.0, 1.0, a[::step, ::step].shape)
    scale = 1.0 if base_step is None else roughness
    while step > 1:
        half = step // 2
        # Diamond step: square centres from their four corners.
        corners = a[:-1:step, :-1:step] + a[:-1:step, step::step] + a[step::step, :-1:step] + a[step::step, step::step]
        a[half::step, half::step] = corners / 4.0 + rng.uniform(-scale, scale, corners.shape)
        # Square step: edge midpoints from their (up to four) in-bounds neighbours.
        padded = np.pad(a, half, constant_values=np.nan)
        for r0, c0 in ((half, 0), (0, half)):
            rows = np.arange(r0, n, step)[:, None] + half
            cols = np.arange(c0, n, step)[None, :] + half
            neigh = np.stack([padded[rows - half, cols], padded[rows + half, cols],
                              padded[rows, cols - half], padded[rows, cols + half]])
            mean = np.nanmean(neigh, axis=0)
            a[r0::step, c0::step] = mean + rng.uniform(-scale, scale, mean.shape)
        step, scale = half, scale * roughness
    a -= a.min()
    return a / max(float(a.max()), 1e-12)


def field(cells: int, roughness: float, rng: np.random.Generator, feature_cells: float | None) -> np.ndarray:
    levels = max(1, int(np.ceil(np.log2(cells - 1))))
    base = None if feature_cells is None else 2 ** max(1, int(np.floor(np.log2(max(feature_cells, 2.0)))))
    return diamond_square(levels, roughness, rng, base)[:cells, :cells]

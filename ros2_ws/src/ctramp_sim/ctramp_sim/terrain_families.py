"""Ground generators beyond the thesis's diamond-square, and the world they make with obstacles.

TerrainConfig.family picks the ground; each is a field normalised to 0..1 and scaled to
terrain_max_m (the relief), so families differ in shape, not in range:

- diamond_square: the thesis's fractal (terrain.diamond_square), rough at every scale;
- hills: a sum of Gaussian bumps and dips 1.5-6 m wide, smooth, long correlation;
- ridged: ridged multifractal (1 - |noise| per octave): sharp crests between broad valleys;
- terraces: a gentle field cut into 3-5 flat treads joined by ramps at most 14 deg steep (drivable,
  never a vertical step);
- dem: a crop of a real elevation model (dem_file, read by terrain_files.read_heights) at its own
  horizontal scale, turned by a random quarter turn, resampled to the grid and rescaled to the relief.

Obstacles are then raised on the ground by obstacles.obstacle_raise; terrain.generate_terrain marks
as obstacles the cells more than OBSTACLE_MIN_HEIGHT_M above the ground (the project's definition),
so an object lower than that, or a rounded rock's rim, is rough ground and not an obstacle.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ctramp_sim.fractal import field
from ctramp_sim.obstacles import obstacle_raise
from ctramp_sim.terrain_files import TerrainFileError, read_heights

# cfg below is a ctramp_sim.terrain.TerrainConfig (not imported: terrain imports this module)
TerrainConfig = Any


TERRACE_MAX_RAMP = 0.25   # steepest rise per run of a terrace ramp (14 deg)


def _normalise(a: np.ndarray) -> np.ndarray:
    a = a - a.min()
    return a / max(float(a.max()), 1e-12)


def value_noise(cells: int, lattice: int, rng: np.random.Generator) -> np.ndarray:
    """(cells, cells) smooth noise: a (lattice + 1)^2 random lattice, bicubic-interpolated, 0..1."""
    grid = rng.uniform(0.0, 1.0, (lattice + 1, lattice + 1)).astype(np.float32)
    return _normalise(cv2.resize(grid, (cells, cells), interpolation=cv2.INTER_CUBIC).astype(np.float64))


def hills(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Sum of Gaussians: about one bump or dip per 25 m^2, widths 1.5-6 m."""
    n, res = cfg.cells, cfg.resolution_m
    count = max(3, int(round(cfg.size_m ** 2 / 25.0 * rng.uniform(0.6, 1.4))))
    centres = rng.uniform(-0.1, 1.1, (count, 2)) * cfg.size_m
    sigma = rng.uniform(1.5, 6.0, count) / 2.0
    amp = rng.uniform(0.3, 1.0, count) * rng.choice([-1.0, 1.0], count, p=[0.3, 0.7])
    c = (np.arange(n) + 0.5) * res
    field = np.zeros((n, n))
    for (x, y), s, a in zip(centres, sigma, amp):
        gx, gy = np.exp(-((c - x) / s) ** 2 / 2), np.exp(-((c - y) / s) ** 2 / 2)
        field += a * np.outer(gy, gx)
    return _normalise(field)


def ridged(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Ridged multifractal: octaves of (1 - |2 noise - 1|)^2, each weighted by the one before."""
    n = cfg.cells
    base = max(2, int(round(cfg.size_m / rng.uniform(6.0, 10.0))))   # crest spacing ~6-10 m
    total, weight, amp = np.zeros((n, n)), np.ones((n, n)), 1.0
    for octave in range(4):
        lattice = min(base * 2 ** octave, n // 2)
        ridge = (1.0 - np.abs(2.0 * value_noise(n, lattice, rng) - 1.0)) ** 2
        total += amp * ridge * weight
        weight = np.clip(ridge * 1.5, 0.0, 1.0)
        amp *= 0.45
    return _normalise(total)


def terraces(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """A gentle field (10-20 m features) cut into 3-5 flat treads; each step blurred into a ramp
    that rises at most TERRACE_MAX_RAMP (the Gaussian's steepest slope), at least ~1 m long."""
    base = value_noise(cfg.cells, max(1, int(round(cfg.size_m / rng.uniform(10.0, 20.0)))), rng)
    levels = int(rng.integers(3, 6))
    step = np.minimum(np.floor(base * levels), levels - 1)
    rise_m = cfg.terrain_max_m / (levels - 1)
    sigma_m = max(0.3, rise_m / (np.sqrt(2 * np.pi) * TERRACE_MAX_RAMP))
    return _normalise(cv2.GaussianBlur(step, (0, 0), sigma_m / cfg.resolution_m, borderType=cv2.BORDER_REFLECT))


@functools.lru_cache(maxsize=4)
def _dem(path: str, mtime_ns: int) -> tuple[np.ndarray, float]:
    heights, res, _ = read_heights(path)
    return heights, res


def dem_crop_cells(dem_shape: tuple[int, int], dem_resolution_m: float, size_m: float, path: str) -> int:
    """Edge of a size_m crop in DEM cells; TerrainFileError when the model is too small or too coarse."""
    side = int(round(size_m / dem_resolution_m))
    ny, nx = dem_shape
    if side > min(ny, nx):
        raise TerrainFileError(path, f"covers {nx * dem_resolution_m:.4g} x {ny * dem_resolution_m:.4g} m, less "
                                     f"than the {size_m:g} m world (crop edge {side} of {nx} x {ny} cells)")
    if side < 4:
        raise TerrainFileError(path, f"{dem_resolution_m:g} m cells are too coarse for a {size_m:g} m world "
                                     f"({side} cells across; need >= 4)")
    return side


def dem(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """A random size_m x size_m crop of cfg.dem_file, a random quarter turn, resampled to cells."""
    path = Path(cfg.dem_file)
    try:
        heights, res = _dem(str(path), path.stat().st_mtime_ns)
    except FileNotFoundError:
        raise OSError(f"{path}: no such file") from None
    side = dem_crop_cells(heights.shape, res, cfg.size_m, str(path))
    j0 = int(rng.integers(0, heights.shape[0] - side + 1))
    i0 = int(rng.integers(0, heights.shape[1] - side + 1))
    crop = np.rot90(heights[j0:j0 + side, i0:i0 + side], int(rng.integers(4)))
    method = cv2.INTER_AREA if side > cfg.cells else cv2.INTER_CUBIC
    return _normalise(cv2.resize(np.ascontiguousarray(crop, np.float32), (cfg.cells, cfg.cells),
                                 interpolation=method).astype(np.float64))


def _diamond_square(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    return _normalise(field(cfg.cells, cfg.roughness, rng, None))


GROUND = {"diamond_square": _diamond_square, "hills": hills, "ridged": ridged, "terraces": terraces, "dem": dem}


def ground_field(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """(cells, cells) float32 ground [m] of cfg.family, spanning 0 .. terrain_max_m."""
    return (cfg.terrain_max_m * GROUND[cfg.family](cfg, rng)).astype(np.float32)


def generate_world(cfg: TerrainConfig, ground_rng: np.random.Generator,
                   obstacle_rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(ground, obstacle raise), each (cells, cells) float32 [m], of cfg (any family and obstacle kinds);
    terrain.generate_terrain makes the Terrain."""
    return ground_field(cfg, ground_rng), obstacle_raise(cfg, obstacle_rng)

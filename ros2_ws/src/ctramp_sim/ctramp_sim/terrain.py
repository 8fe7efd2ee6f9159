"""Procedural terrain: smooth ground plus irregular binary obstacles (plain numpy + cv2).

Two diamond-square fields are drawn from one seed. One, smooth, becomes the ground
(0 .. terrain_max_m); the other is thresholded into a binary obstacle mask whose cells
are raised obstacle_height_m above the ground, as in the thesis's LIRS-WCT worlds.

Arrays follow the project grid convention: ``heights[j, i]``, j along y (row 0 is the
y = 0 edge), i along x, cell (i, j) centred at ((i + 0.5) * res, (j + 0.5) * res).

Files: a 16-bit grayscale PNG (pixel = height / height_scale_m, LIRS-WCT style) or a
.npy of float32 heights, each with a JSON sidecar (same stem, .json) carrying the
resolution and height scale.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ctramp_common.constants import OBSTACLE_MIN_HEIGHT_M
from ctramp_navigation.traversability import estimate_ground

PNG_MAX_VALUE = 65535
METADATA_FORMAT = "ctramp-terrain-v1"


@dataclass(frozen=True)
class TerrainConfig:
    size_m: float = 30.0            # edge length of the square world
    cells: int = 256                # cells per edge
    terrain_max_m: float = 0.3      # ground spans 0 .. terrain_max_m
    obstacle_height_m: float = 0.7  # obstacle top above the local ground
    roughness: float = 0.45         # ground: amplitude kept per octave (0..1, higher = rougher)
    obstacle_roughness: float = 0.6  # obstacle field: amplitude kept per octave
    obstacle_feature_m: float = 4.0  # largest feature of the obstacle field (lattice spacing)
    obstacle_density: float = 0.12  # fraction of cells that are obstacles (used when threshold is None)
    obstacle_threshold: float | None = None  # threshold on the normalised (0..1) obstacle field

    def __post_init__(self) -> None:
        if not self.size_m > 0:
            raise ValueError(f"size_m must be > 0, got {self.size_m}")
        if self.cells < 2:
            raise ValueError(f"cells must be >= 2, got {self.cells}")
        if self.terrain_max_m < 0 or self.obstacle_height_m < 0:
            raise ValueError("terrain_max_m and obstacle_height_m must be >= 0")
        if not 0.0 < self.roughness <= 1.0 or not 0.0 < self.obstacle_roughness <= 1.0:
            raise ValueError("roughness values must be in (0, 1]")
        if not self.obstacle_feature_m > 0:
            raise ValueError(f"obstacle_feature_m must be > 0, got {self.obstacle_feature_m}")
        if not 0.0 <= self.obstacle_density < 1.0:
            raise ValueError(f"obstacle_density must be in [0, 1), got {self.obstacle_density}")

    @property
    def resolution_m(self) -> float:
        return self.size_m / self.cells


@dataclass(frozen=True, eq=False)
class Terrain:
    heights: np.ndarray        # (ny, nx) float32 [m], heights[j, i]
    obstacle_mask: np.ndarray  # (ny, nx) bool, True = obstacle cell
    ground: np.ndarray         # (ny, nx) float32 [m], terrain without obstacles
    resolution_m: float
    seed: int | None = None
    config: TerrainConfig | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape  # type: ignore[return-value]

    @property
    def size_xy_m(self) -> tuple[float, float]:
        ny, nx = self.heights.shape
        return nx * self.resolution_m, ny * self.resolution_m

    @property
    def size_m(self) -> float:
        return self.size_xy_m[0]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(i, j) of the cell containing map point (x, y), clipped to the grid."""
        ny, nx = self.heights.shape
        i = int(np.clip(np.floor(x / self.resolution_m), 0, nx - 1))
        j = int(np.clip(np.floor(y / self.resolution_m), 0, ny - 1))
        return i, j

    def height_at(self, x: float, y: float) -> float:
        i, j = self.cell_of(x, y)
        return float(self.heights[j, i])

    @classmethod
    def flat(cls, size_m: float = 30.0, cells: int = 256, height_m: float = 0.0) -> "Terrain":
        h = np.full((cells, cells), height_m, np.float32)
        return cls(h, np.zeros(h.shape, bool), h.copy(), size_m / cells)

    @classmethod
    def from_heights(cls, heights: np.ndarray, resolution_m: float, seed: int | None = None) -> "Terrain":
        """Wraps a height array; ground and obstacles are estimated (see estimate_ground)."""
        h = np.ascontiguousarray(heights, np.float32)
        if h.ndim != 2 or not np.all(np.isfinite(h)):
            raise ValueError("heights must be a finite 2-D array")
        ground = estimate_ground(h, resolution_m)
        return cls(h, (h - ground) > OBSTACLE_MIN_HEIGHT_M, ground, float(resolution_m), seed)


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


def _field(cells: int, roughness: float, rng: np.random.Generator, feature_cells: float | None) -> np.ndarray:
    levels = max(1, int(np.ceil(np.log2(cells - 1))))
    base = None if feature_cells is None else 2 ** max(1, int(np.floor(np.log2(max(feature_cells, 2.0)))))
    return diamond_square(levels, roughness, rng, base)[:cells, :cells]


def generate_terrain(cfg: TerrainConfig = TerrainConfig(), seed: int = 0) -> Terrain:
    """Deterministic per (cfg, seed)."""
    ground_rng, obstacle_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    ground_field = _field(cfg.cells, cfg.roughness, ground_rng, None)
    ground_field = (ground_field - ground_field.min()) / max(float(np.ptp(ground_field)), 1e-12)
    ground = (cfg.terrain_max_m * ground_field).astype(np.float32)
    obstacle_field = _field(cfg.cells, cfg.obstacle_roughness, obstacle_rng,
                            cfg.obstacle_feature_m / cfg.resolution_m)
    if cfg.obstacle_threshold is not None:
        mask = obstacle_field > cfg.obstacle_threshold
    elif cfg.obstacle_density > 0:
        mask = obstacle_field > np.quantile(obstacle_field, 1.0 - cfg.obstacle_density)
    else:
        mask = np.zeros_like(obstacle_field, bool)
    heights = (ground + np.float32(cfg.obstacle_height_m) * mask).astype(np.float32)
    return Terrain(heights, mask, ground, cfg.resolution_m, seed, cfg)


def _metadata(terrain: Terrain, height_scale_m: float, height_offset_m: float, image: str) -> dict:
    ny, nx = terrain.heights.shape
    return {
        "format": METADATA_FORMAT,
        "file": image,
        "resolution_m": terrain.resolution_m,
        "width_cells": nx,
        "height_cells": ny,
        "height_scale_m": height_scale_m,    # metres per PNG unit
        "height_offset_m": height_offset_m,  # height of PNG value 0
        "row0": "y=0 edge (PNG rows are written bottom-up: image top = y max)",
        "seed": terrain.seed,
        "config": dataclasses.asdict(terrain.config) if terrain.config else None,
    }


def save_png(terrain: Terrain, path: str | Path) -> Path:
    """16-bit PNG of the heights + JSON sidecar; returns the sidecar path.

    The image is written with the y = max edge at the top (as an image viewer shows
    a map), i.e. image row r = array row ny-1-r.
    """
    path = Path(path)
    h = terrain.heights
    offset = min(0.0, float(h.min()))
    scale = max(float(h.max()) - offset, 1e-6) / PNG_MAX_VALUE
    pixels = np.clip(np.round((h - offset) / scale), 0, PNG_MAX_VALUE).astype(np.uint16)
    if not cv2.imwrite(str(path), pixels[::-1]):
        raise OSError(f"could not write {path}")
    meta_path = path.with_suffix(".json")
    meta_path.write_text(json.dumps(_metadata(terrain, scale, offset, path.name), indent=1))
    return meta_path


def save_npy(terrain: Terrain, path: str | Path) -> Path:
    """float32 heights[j, i] as .npy + JSON sidecar; returns the sidecar path."""
    path = Path(path)
    np.save(path, terrain.heights)
    meta_path = path.with_suffix(".json")
    meta_path.write_text(json.dumps(_metadata(terrain, 1.0, 0.0, path.name), indent=1))
    return meta_path


def load_terrain(path: str | Path, resolution_m: float | None = None,
                 height_scale_m: float | None = None) -> Terrain:
    """Loads a .png or .npy written by save_png/save_npy (or any 16-bit PNG / 2-D .npy).

    Without a JSON sidecar, resolution_m (and for PNGs height_scale_m) must be given.
    Raises OSError / ValueError on unreadable or malformed files.
    """
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    res = float(meta.get("resolution_m", resolution_m or 0.0))
    if res <= 0:
        raise ValueError(f"{path}: resolution unknown (no {meta_path.name}; pass resolution_m)")
    if path.suffix.lower() == ".npy":
        heights = np.load(path, allow_pickle=False).astype(np.float32)
    else:
        pixels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if pixels is None:
            raise OSError(f"could not read image {path}")
        if pixels.ndim == 3:
            pixels = pixels[..., 0]
        scale = float(meta.get("height_scale_m", height_scale_m or 0.0))
        if scale <= 0:
            raise ValueError(f"{path}: height scale unknown (no {meta_path.name}; pass height_scale_m)")
        heights = (pixels[::-1].astype(np.float32) * scale + float(meta.get("height_offset_m", 0.0)))
    seed = meta.get("seed")
    terrain = Terrain.from_heights(heights, res, seed)
    cfg = meta.get("config")
    return dataclasses.replace(terrain, config=TerrainConfig(**cfg)) if cfg else terrain

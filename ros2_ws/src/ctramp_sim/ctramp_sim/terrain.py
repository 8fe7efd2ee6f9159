"""Procedural terrain: smooth ground plus irregular binary obstacles (plain numpy + cv2).

Two diamond-square fields are drawn from one seed. One, smooth, becomes the ground
(0 .. terrain_max_m); the other is thresholded into a binary obstacle mask whose cells
are raised obstacle_height_m above the ground, as in the thesis's LIRS-WCT worlds.

Arrays follow the project grid convention: ``heights[j, i]``, j along y (row 0 is the
y = 0 edge), i along x, cell (i, j) centred at ((i + 0.5) * res, (j + 0.5) * res).

Other worlds (TerrainConfig.family and obstacle_kinds): smooth hills, ridged relief, terraces or a
crop of a real elevation model as the ground (terrain_families), walls, crates, rocks and clusters
as obstacles (obstacles). The default family and kind give the worlds above, unchanged.

Files: a 16-bit grayscale PNG (pixel = height / height_scale_m, LIRS-WCT style) or a
.npy of float32 heights, each with a JSON sidecar (same stem, .json) carrying the
resolution and height scale. read_heights checks what it reads (shape, finite values, units)
and raises TerrainFileError naming the file and what is wrong.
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
from ctramp_sim.fractal import diamond_square, field as _field  # noqa: F401  (diamond_square re-exported)
from ctramp_sim.terrain_families import generate_world
from ctramp_sim.terrain_files import TerrainFileError, read_heights  # noqa: F401  (re-exported)
from ctramp_sim.world_options import OBSTACLE_KINDS, TERRAIN_FAMILIES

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
    family: str = "diamond_square"  # ground generator (world_options.TERRAIN_FAMILIES)
    obstacle_kinds: tuple[str, ...] = ("blobs",)  # obstacle shapes (world_options.OBSTACLE_KINDS)
    obstacle_height_max_m: float | None = None  # tops drawn per obstacle in [obstacle_height_m, this]
    dem_file: str = ""              # family "dem": the elevation model (.npy/.png + .json) to crop

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacle_kinds", tuple(self.obstacle_kinds))   # a list from JSON
        if self.family not in TERRAIN_FAMILIES:
            raise ValueError(f"family must be one of {', '.join(TERRAIN_FAMILIES)}, got {self.family!r}")
        if self.family == "dem" and not self.dem_file:
            raise ValueError("family 'dem' needs dem_file (an elevation model to crop)")
        unknown = [k for k in self.obstacle_kinds if k not in OBSTACLE_KINDS]
        if unknown or not self.obstacle_kinds:
            raise ValueError(f"obstacle_kinds must be some of {', '.join(OBSTACLE_KINDS)}, got {self.obstacle_kinds}")
        if self.obstacle_height_max_m is not None and not self.obstacle_height_max_m >= self.obstacle_height_m:
            raise ValueError(f"obstacle_height_max_m must be >= obstacle_height_m ({self.obstacle_height_m}), "
                             f"got {self.obstacle_height_max_m}")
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

    @property
    def is_thesis_world(self) -> bool:
        """diamond-square ground and blobs of one height: generated exactly as before the other kinds."""
        return (self.family == "diamond_square" and self.obstacle_kinds == ("blobs",)
                and self.obstacle_height_max_m in (None, self.obstacle_height_m))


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


def generate_terrain(cfg: TerrainConfig = TerrainConfig(), seed: int = 0) -> Terrain:
    """Deterministic per (cfg, seed). Other families and obstacle kinds than the thesis's are made
    by terrain_families.generate_world from the same two random streams."""
    ground_rng, obstacle_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    if not cfg.is_thesis_world:
        ground, raise_m = generate_world(cfg, ground_rng, obstacle_rng)
        heights = (ground + raise_m).astype(np.float32)
        return Terrain(heights, raise_m > OBSTACLE_MIN_HEIGHT_M, ground, cfg.resolution_m, seed, cfg)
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
    Raises OSError / TerrainFileError (a ValueError) naming the file on unreadable or malformed files.
    """
    heights, res, meta = read_heights(path, resolution_m, height_scale_m)
    seed = meta.get("seed")
    terrain = Terrain.from_heights(heights, res, seed)
    cfg = meta.get("config")
    try:
        return dataclasses.replace(terrain, config=TerrainConfig(**cfg)) if cfg else terrain
    except (TypeError, ValueError) as exc:
        raise TerrainFileError(Path(path).with_suffix(".json"), f"bad 'config' ({exc})") from None

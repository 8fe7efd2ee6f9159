"""Reading height files (.npy / 16-bit .png + JSON sidecar) with the checks a user's file needs.

Used for worlds (terrain.load_terrain, the sim's terrain_file) and for real elevation models that
the "dem" family crops (terrain_families). Every problem is a TerrainFileError (a ValueError) or an
OSError whose message starts with the file and says what is wrong and what to do:

- unreadable: no such file, not an image / not a .npy, sidecar that is not JSON;
- wrong shape: not a 2-D array of numbers, fewer than MIN_CELLS cells along an edge;
- no-data: NaN or infinite heights (a DEM's voids must be filled first);
- wrong units: a resolution that is not metres per cell (a geographic DEM in degrees, or
  millimetres), or heights spanning more than MAX_RELIEF_PER_EXTENT of the file's extent (heights
  in millimetres or centimetres, or a no-data value such as -9999 among them).

The array is returned as the file holds it (rows = y, row 0 the y = 0 edge; PNGs are flipped from
image order), float32, in metres.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

MIN_CELLS = 2
RESOLUTION_RANGE_M = (0.005, 1000.0)   # metres per cell: 5 mm .. 1 km
MAX_RELIEF_PER_EXTENT = 0.5            # heights spanning more than half the extent are not metres


class TerrainFileError(ValueError):
    """A height file that cannot be used; str() names the file and the problem."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = Path(path), problem


def _sidecar(path: Path) -> tuple[Path, dict]:
    meta_path = path.with_suffix(".json")
    if not meta_path.is_file():
        return meta_path, {}
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as exc:
        raise TerrainFileError(meta_path, f"unreadable sidecar ({exc})") from None
    if not isinstance(meta, dict):
        raise TerrainFileError(meta_path, "sidecar must be a JSON object")
    return meta_path, meta


def _number(meta: dict, key: str, fallback: float | None, meta_path: Path) -> float:
    value = meta.get(key, fallback)
    try:
        return float(value) if value is not None else 0.0
    except (TypeError, ValueError):
        raise TerrainFileError(meta_path, f"{key} must be a number, got {value!r}") from None


def _load_array(path: Path, meta: dict, meta_path: Path, height_scale_m: float | None) -> np.ndarray:
    if path.suffix.lower() == ".npy":
        try:
            raw = np.load(path, allow_pickle=False, mmap_mode="r")
        except (OSError, ValueError) as exc:
            raise TerrainFileError(path, f"not a readable .npy array ({exc})") from None
        if raw.dtype.kind not in "iuf":
            raise TerrainFileError(path, f"heights must be numbers, the array holds {raw.dtype}")
        return raw
    pixels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise OSError(f"{path}: could not read image (a .npy or a 16-bit grayscale .png is expected)")
    if pixels.ndim == 3:
        pixels = pixels[..., 0]
    scale = _number(meta, "height_scale_m", height_scale_m, meta_path)
    if scale <= 0:
        raise TerrainFileError(path, f"height scale unknown: give {meta_path.name} a height_scale_m "
                                     "(metres per PNG unit)")
    offset = _number(meta, "height_offset_m", 0.0, meta_path)
    return pixels[::-1].astype(np.float32) * np.float32(scale) + np.float32(offset)


def check_heights(path: str | Path, heights: np.ndarray, resolution_m: float) -> None:
    """TerrainFileError unless heights is a finite 2-D array in metres at a resolution in metres."""
    lo, hi = RESOLUTION_RANGE_M
    if not lo <= resolution_m <= hi:
        raise TerrainFileError(path, f"resolution_m {resolution_m:g} is not metres per cell (need "
                                     f"{lo:g}..{hi:g}; a geographic elevation model in degrees must be "
                                     "projected to metres first)")
    if heights.ndim != 2:
        raise TerrainFileError(path, f"wrong shape {tuple(heights.shape)}: need a 2-D height array "
                                     "(rows = y, columns = x)")
    if min(heights.shape) < MIN_CELLS:
        raise TerrainFileError(path, f"wrong shape {tuple(heights.shape)}: need at least {MIN_CELLS} cells "
                                     "along each edge")
    bad = int(np.count_nonzero(~np.isfinite(heights)))
    if bad:
        raise TerrainFileError(path, f"{bad} of {heights.size} heights are NaN or infinite (no-data cells); "
                                     "fill them first")
    relief = float(heights.max() - heights.min())
    extent = max(heights.shape) * resolution_m
    if relief > MAX_RELIEF_PER_EXTENT * extent:
        raise TerrainFileError(path, f"heights span {relief:.4g} m over a {extent:.4g} m extent: not metres? "
                                     "(heights in mm or cm, a wrong height_scale_m, or a no-data value "
                                     "such as -9999 among them)")


def read_heights(path: str | Path, resolution_m: float | None = None,
                 height_scale_m: float | None = None) -> tuple[np.ndarray, float, dict]:
    """(heights[j, i] float32 [m], resolution [m], sidecar dict) of a .npy or .png height file.

    Without a JSON sidecar, resolution_m (and for PNGs height_scale_m) must be given.
    """
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such file")
    meta_path, meta = _sidecar(path)
    res = _number(meta, "resolution_m", resolution_m, meta_path)
    if res <= 0:
        raise TerrainFileError(path, f"resolution unknown: write a sidecar {meta_path.name} with "
                                     '{"resolution_m": metres per cell}')
    raw = _load_array(path, meta, meta_path, height_scale_m)
    if raw.ndim != 2:
        raise TerrainFileError(path, f"wrong shape {tuple(raw.shape)}: need a 2-D height array "
                                     "(rows = y, columns = x)")
    heights = np.asarray(raw, np.float32)
    check_heights(path, heights, res)
    return heights, res, meta

"""Network input channels and grid resampling shared by the models, training and the predictor.

Map channels (every map network): ``[height / HEIGHT_SCALE_M with unknown cells set to 0,
known mask (1 known, 0 unknown)]``, HEIGHT_SCALE_M = 1.0 m (the project's HeightMap encoding
range), so terrain lies in 0..0.3 and obstacles near 0.7..1.0. NaN never reaches a network:
heights pass through ``nan_to_num`` and the mask carries what was unknown.

Trajectory raster (``vae_traj_raster`` only): a third channel, 1 on cells the polyline of the
trajectory crosses (cv2.polylines, 1 cell thick), 0 elsewhere.
"""
from __future__ import annotations

import cv2
import numpy as np
import torch

HEIGHT_SCALE_M = 1.0


def map_channels(height_m: torch.Tensor, height_scale_m: float = HEIGHT_SCALE_M) -> torch.Tensor:
    """(B, H, W) heights [m], NaN unknown -> (B, 2, H, W) float32 [height/scale, known]."""
    height_m = height_m.float()
    known = torch.isfinite(height_m)
    h = torch.where(known, height_m, torch.zeros_like(height_m)) / height_scale_m
    return torch.stack([h, known.float()], dim=1)  # (B, 2, H, W)


def rasterize_trajectory(xy_m: np.ndarray, cells: int, size_m: float) -> np.ndarray:
    """(N, 2) x,y [m] (NaN rows dropped) -> (cells, cells) float32 raster, A[j, i] layout."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    img = np.zeros((cells, cells), dtype=np.uint8)
    if xy.shape[0] == 0:
        return img.astype(np.float32)
    res = size_m / cells
    pts = np.clip(np.floor(xy / res), 0, cells - 1).astype(np.int32)  # (N, 2) (col, row)
    if pts.shape[0] == 1:
        img[pts[0, 1], pts[0, 0]] = 1
    else:
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], isClosed=False, color=1, thickness=1)
    return img.astype(np.float32)


def resample_height(height_m: np.ndarray, cells: int) -> np.ndarray:
    """(C, C) heights [m], NaN unknown -> (cells, cells) float32, NaN unknown.

    Downsampling averages known cells only (INTER_AREA on height*known and known); a target
    cell is known when at least half of its source area was. Upsampling uses nearest, so no
    height is invented between known and unknown cells.
    """
    height_m = np.asarray(height_m, dtype=np.float32)
    if height_m.shape == (cells, cells):
        return height_m.copy()
    known = np.isfinite(height_m).astype(np.float32)
    if height_m.shape[0] < cells:
        out = cv2.resize(height_m, (cells, cells), interpolation=cv2.INTER_NEAREST)
        return out.astype(np.float32)
    filled = np.where(known > 0, height_m, 0.0).astype(np.float32)
    num = cv2.resize(filled, (cells, cells), interpolation=cv2.INTER_AREA)
    den = cv2.resize(known, (cells, cells), interpolation=cv2.INTER_AREA)
    out = np.full((cells, cells), np.nan, dtype=np.float32)
    ok = den >= 0.5
    out[ok] = num[ok] / den[ok]
    return out


def resample_mask(mask: np.ndarray, cells: int) -> np.ndarray:
    """Boolean/uint8 mask -> (cells, cells) same dtype, nearest neighbour."""
    mask = np.asarray(mask)
    if mask.shape == (cells, cells):
        return mask.copy()
    out = cv2.resize(mask.astype(np.uint8), (cells, cells), interpolation=cv2.INTER_NEAREST)
    return out.astype(mask.dtype)


def resample_field(field: np.ndarray, cells: int) -> np.ndarray:
    """Continuous float field (probabilities, heights without NaN) -> (cells, cells), bilinear."""
    field = np.asarray(field, dtype=np.float32)
    if field.shape == (cells, cells):
        return field.copy()
    interp = cv2.INTER_AREA if field.shape[0] > cells else cv2.INTER_LINEAR
    return cv2.resize(field, (cells, cells), interpolation=interp).astype(np.float32)

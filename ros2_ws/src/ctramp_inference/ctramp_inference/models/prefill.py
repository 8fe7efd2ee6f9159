"""Classical pre-fills and trajectory geometry as network input channels (the ``fill_residual`` model).

Why: a nearest-known-height fill of the peer's region is already a strong height estimate
(gentle terrain changes little over a few metres), and where the peer drove is certainly free. A
network that gets both as inputs and predicts a *residual* over the fill starts at the classical
answer and can only be pushed away from it by the loss; a network that must invent heights from a
global code (the thesis's VAEs) sits centimetres off and speckled.

Channels of ``prefill_channels`` (all finite, (6, S, S) float32):
    0 height / HEIGHT_SCALE_M, unknown = 0         (as models/inputs.map_channels)
    1 known mask
    2 ground pre-fill / HEIGHT_SCALE_M: height of the nearest known *ground* cell (a known cell
      below ``obstacle_threshold_m``); observed ground cells keep their own height
    3 obstacle pre-fill: 1 where the nearest known cell is an obstacle (>= obstacle_threshold_m)
    4 distance to the nearest known cell [m] / DISTANCE_SCALE_M, clipped to 1
    5 distance to the peer trajectory [m] / DISTANCE_SCALE_M, clipped to 1 (1 = no trajectory)
Plus the rasterised trajectory as channel 6 (``FILL_RESIDUAL_CHANNELS`` = 7 in all).
"""
from __future__ import annotations

import cv2
import numpy as np

from ctramp_inference.models.inputs import HEIGHT_SCALE_M, rasterize_trajectory

DISTANCE_SCALE_M = 30.0   # the map edge: distances stay informative across the whole map
FILL_RESIDUAL_CHANNELS = 7
GROUND_FILL_CHANNEL = 2


def nearest_known_fill(height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height of the nearest known cell for every cell, and the distance to it [cells]."""
    known = np.isfinite(height)
    if not known.any():
        return np.full(height.shape, np.nan, np.float32), np.full(height.shape, np.inf, np.float32)
    dist, labels = cv2.distanceTransformWithLabels(
        (~known).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    lut = np.zeros(int(labels.max()) + 1, np.float32)
    lut[labels[known]] = height[known]
    return lut[labels], dist


def trajectory_distance_cells(traj_xy: np.ndarray, shape: tuple[int, int],
                              resolution_m: float) -> np.ndarray:
    """Distance in cells from each cell centre to the trajectory polyline (inf if none on the grid)."""
    xy = np.asarray(traj_xy, dtype=np.float64).reshape(-1, 2)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    line = np.zeros(shape, np.uint8)
    if len(xy):
        shift = 4  # sub-cell precision: cv2 takes fixed-point coordinates * 2**shift
        px = np.round((xy / resolution_m - 0.5) * (1 << shift)).astype(np.int32)  # (L, 2) = (i, j)
        cv2.polylines(line, [px.reshape(-1, 1, 2)], False, 1, 1, cv2.LINE_8, shift)
        if len(px) == 1:
            cv2.circle(line, tuple(int(v) for v in px[0]), 0, 1, -1, cv2.LINE_8, shift)
    if not line.any():
        return np.full(shape, np.inf, np.float32)
    return cv2.distanceTransform((1 - line).astype(np.uint8), cv2.DIST_L2, 5)


def prefill_channels(height_m: np.ndarray, traj_xy: np.ndarray, size_m: float,
                     obstacle_threshold_m: float = 0.5) -> np.ndarray:
    """(S, S) heights [m] NaN unknown, (N, 2) trajectory [m] -> (7, S, S) float32 network input."""
    h = np.asarray(height_m, dtype=np.float32)
    cells = h.shape[0]
    res = size_m / cells
    known = np.isfinite(h)
    out = np.zeros((FILL_RESIDUAL_CHANNELS, cells, cells), np.float32)
    out[0] = np.where(known, h, 0.0) / HEIGHT_SCALE_M
    out[1] = known
    if known.any():
        obstacle = known & (np.nan_to_num(h, nan=0.0) >= obstacle_threshold_m)
        ground = np.where(obstacle, np.nan, h)
        if np.isfinite(ground).any():
            out[2] = nearest_known_fill(ground)[0] / HEIGHT_SCALE_M
        near_h, dist = nearest_known_fill(h)
        out[3] = near_h >= obstacle_threshold_m
        out[4] = np.minimum(dist * res / DISTANCE_SCALE_M, 1.0)
    else:
        out[4] = 1.0
    out[5] = np.minimum(trajectory_distance_cells(traj_xy, h.shape, res) * res / DISTANCE_SCALE_M, 1.0)
    out[6] = rasterize_trajectory(traj_xy, cells, size_m)
    return out


# The channels that need distance transforms, stored once per training sample (datasets.py): the
# continuous ones as float16 (1e-3 relative, well under a millimetre of height), the 0/1 ones as uint8.
CACHED_FLOAT_CHANNELS = (2, 4, 5)
CACHED_FLAG_CHANNELS = (3, 6)


def pack_prefill(channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(7, S, S) from ``prefill_channels`` -> (float16 (3, S, S), uint8 (2, S, S)) to keep in memory;
    channels 0 and 1 are rebuilt from the height map by ``unpack_prefill``."""
    return (channels[list(CACHED_FLOAT_CHANNELS)].astype(np.float16),
            channels[list(CACHED_FLAG_CHANNELS)].astype(np.uint8))


def unpack_prefill(height_m: np.ndarray, floats: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """Inverse of ``pack_prefill`` given the same (S, S) height map -> (7, S, S) float32."""
    h = np.asarray(height_m, dtype=np.float32)
    known = np.isfinite(h)
    out = np.empty((FILL_RESIDUAL_CHANNELS,) + h.shape, np.float32)
    out[0] = np.where(known, h, 0.0) / HEIGHT_SCALE_M
    out[1] = known
    out[list(CACHED_FLOAT_CHANNELS)] = floats
    out[list(CACHED_FLAG_CHANNELS)] = flags
    return out

"""Map layers -> PNG images for the page (numpy + OpenCV; no rclpy).

Grids follow the project layout A[j, i] with row 0 at the y = origin edge, so every image is
flipped vertically (image row 0 = the top, largest y). Heights use one fixed colour scale,
0 .. ``height_max_m`` (the OccupancyGrid encoding's full scale), viridis, so colours compare
between robots and over time. Alpha carries what is known: 255 for observed cells, the
prediction's confidence (0..1 -> 0..255) for predicted cells, 0 for unknown cells.
"""
from __future__ import annotations

import base64
from dataclasses import dataclass

import cv2
import numpy as np

HEIGHT_MAX_M = 1.0
_LUT_BGR = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(1, 256), cv2.COLORMAP_VIRIDIS)[0]
_LUT_BGRA = np.concatenate([_LUT_BGR, np.full((256, 1), 255, np.uint8)], axis=1)  # (256, 4)
OBSTACLE_RGBA = {"obstacle": (200, 40, 40, 255), "free": (225, 225, 225, 255)}


@dataclass
class WorkingMap:
    """Observed cells plus the predicted cells that fill the observer's unknown ones."""

    height: np.ndarray      # (H, W) float32 [m], NaN where neither observed nor predicted
    confidence: np.ndarray  # (H, W) float32 in [0, 1]: 1 observed, prediction confidence, 0 unknown
    observed: np.ndarray    # (H, W) bool


def working_map(elevation: np.ndarray | None, predicted: np.ndarray | None = None,
                predicted_confidence: np.ndarray | None = None) -> WorkingMap | None:
    """Fuse the robot's own map with its latest prediction (observed cells always win).

    A prediction of another shape than the map is ignored (the map is the newer truth).
    Returns None when there is neither.
    """
    if elevation is None and predicted is None:
        return None
    if elevation is None:
        elevation = np.full(predicted.shape, np.nan, np.float32)
    observed = np.isfinite(elevation)
    height = np.where(observed, elevation, np.nan).astype(np.float32)
    confidence = observed.astype(np.float32)
    if predicted is not None and predicted.shape == elevation.shape:
        conf = (np.ones(predicted.shape, np.float32) if predicted_confidence is None
                or predicted_confidence.shape != predicted.shape else predicted_confidence)
        fill = ~observed & np.isfinite(predicted) & (conf > 0.0)
        height[fill] = predicted[fill]
        confidence[fill] = np.clip(conf[fill], 0.0, 1.0)
    return WorkingMap(height, confidence, observed)


def height_bgra(height: np.ndarray, confidence: np.ndarray | None = None,
                height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """(H, W) heights [m] (NaN unknown) -> (H, W, 4) uint8 BGRA (OpenCV order), flipped for display.

    ``confidence`` (same shape, 0..1) sets the alpha of every known cell; without it known
    cells are opaque. One LUT gather per cell: this runs for every image the page gets.
    """
    level = np.asarray(height, np.float32)[::-1] * np.float32(255.0 / height_max_m) + np.float32(0.5)
    known = np.isfinite(level)
    np.clip(level, 0.0, 255.0, out=level)
    np.nan_to_num(level, copy=False)
    out = _LUT_BGRA[level.astype(np.uint8)]
    if confidence is None:
        out[..., 3] *= known
    else:
        alpha = np.asarray(confidence, np.float32)[::-1] * np.float32(255.0) + np.float32(0.5)
        np.clip(alpha, 0.0, 255.0, out=alpha)
        np.nan_to_num(alpha, copy=False)
        out[..., 3] = alpha.astype(np.uint8) * known
    return out


def height_rgba(height: np.ndarray, confidence: np.ndarray | None = None,
                height_max_m: float = HEIGHT_MAX_M) -> np.ndarray:
    """As height_bgra, in RGBA order."""
    return cv2.cvtColor(height_bgra(height, confidence, height_max_m), cv2.COLOR_BGRA2RGBA)


def height_png(height: np.ndarray, confidence: np.ndarray | None = None) -> bytes:
    """A heightmap layer as the PNG the page shows."""
    return _encode_bgra(height_bgra(height, confidence))


def obstacle_rgba(grid: np.ndarray) -> np.ndarray:
    """OccupancyGrid obstacle layer (100 obstacle, 0 free, -1 unknown) -> flipped RGBA."""
    grid = np.asarray(grid)
    out = np.zeros(grid.shape + (4,), np.uint8)
    out[grid >= 50] = OBSTACLE_RGBA["obstacle"]
    out[(grid >= 0) & (grid < 50)] = OBSTACLE_RGBA["free"]
    return np.ascontiguousarray(out[::-1])


def _encode_bgra(bgra: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", bgra, [cv2.IMWRITE_PNG_COMPRESSION, 1])  # fast: the page is local
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def encode_png(rgba: np.ndarray) -> bytes:
    """RGBA uint8 image -> PNG bytes."""
    return _encode_bgra(cv2.cvtColor(np.ascontiguousarray(rgba), cv2.COLOR_RGBA2BGRA))


def png_data_url(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def colorbar_png(length_px: int = 256, thickness_px: int = 16) -> bytes:
    """Vertical colour bar of the height scale, 0 m at the bottom."""
    levels = np.linspace(1.0, 0.0, length_px, dtype=np.float32)[:, None] * HEIGHT_MAX_M
    bar = np.repeat(levels, thickness_px, axis=1)
    return encode_png(height_rgba(bar[::-1]))


def _to_px(xy_m: np.ndarray, size_px: int, size_m: float) -> np.ndarray:
    """Map points [m] -> image pixel coordinates (x right, y down), for cv2 drawing."""
    xy = np.asarray(xy_m, np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    px = np.empty_like(xy)
    px[:, 0] = xy[:, 0] / size_m * size_px
    px[:, 1] = (1.0 - xy[:, 1] / size_m) * size_px
    return np.round(px).astype(np.int32)


def thumbnail_png(height: np.ndarray, size_m: float, size_px: int = 192,
                  lines: tuple[tuple[np.ndarray, tuple[int, int, int]], ...] = (),
                  confidence: np.ndarray | None = None) -> bytes:
    """A heightmap on a dark background with polylines ((N, 2) [m], RGB) drawn on top."""
    rgba = height_rgba(height, confidence)
    img = cv2.resize(rgba, (size_px, size_px), interpolation=cv2.INTER_NEAREST).astype(np.float32)
    alpha = img[..., 3:4] / 255.0
    background = np.array([40, 40, 48], np.float32)
    rgb = np.ascontiguousarray((img[..., :3] * alpha + background * (1.0 - alpha)).astype(np.uint8))
    for xy, colour in lines:
        pts = _to_px(xy, size_px, size_m)
        if len(pts) >= 2:
            cv2.polylines(rgb, [pts.reshape(-1, 1, 2)], False, colour, 2, cv2.LINE_AA)
    return encode_png(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]))

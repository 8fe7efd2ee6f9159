"""Exact Euclidean distance transform that gives the same bits on every call.

OpenCV 5.1's ``distanceTransform(..., DIST_L2, DIST_MASK_PRECISE)`` with one thread
(``cv2.setNumThreads(1)``, as ctramp-generate-dataset's workers run) returns values that differ
in the last bit from one call to the next on the same input, and from the multi-threaded result.
Planning thresholds such as ``clearance < robot_radius`` sit on exact cell distances, so a
one-ulp difference flipped lethal cells, the planned path and with it the whole episode: two runs
of one dataset seed gave different bags. The exact distance to the nearest zero pixel is the
square root of an integer (dx^2 + dy^2 cells), so rounding the square restores it bit for bit.
"""
from __future__ import annotations

import cv2
import numpy as np

# Below this distance [cells] the float32 result's square is within 0.05 of its integer; beyond
# it is left as OpenCV gives it (that far, one ulp changes no threshold of a robot's size).
_SNAP_BELOW_CELLS = 1024.0


def euclidean_distance_cells(src: np.ndarray) -> np.ndarray:
    """float32[j, i]: exact distance [cells, centre to centre] to the nearest zero of ``src``.

    ``src`` is a 2-D uint8 image (zero = the cells measured to). Deterministic regardless of
    OpenCV's thread count. With no zero cell at all OpenCV's large sentinel is returned unchanged.
    """
    src = np.ascontiguousarray(src, dtype=np.uint8)
    if src.ndim != 2:
        raise ValueError(f"distance transform needs a 2-D image, got shape {src.shape}")
    dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    near = dist < _SNAP_BELOW_CELLS
    dist[near] = np.sqrt(np.rint(dist[near].astype(np.float64) ** 2)).astype(np.float32)
    return dist

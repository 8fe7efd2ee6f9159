"""Checking a stroke drawn on the retrieval page's canvas (no torch, no rclpy).

Strokes arrive in map metres on the ``size_m`` x ``size_m`` canvas (x east, y north, origin at
the lower-left corner); ``validate_stroke`` turns bad ones into a StrokeError whose message the
page shows as is.
"""
from __future__ import annotations

import numpy as np

MAX_STROKE_POINTS = 10_000


class StrokeError(ValueError):
    """A drawn stroke the page cannot use; str() is the message for the user."""


def validate_stroke(points: object, size_m: float) -> np.ndarray:
    """JSON [[x, y], ...] in metres -> (n, 2) float64, or StrokeError with a clear message."""
    if not isinstance(points, list):
        raise StrokeError("The stroke must be a list of [x, y] points.")
    if len(points) < 2:
        raise StrokeError(f"Draw a longer stroke: it has {len(points)} point{'s' * (len(points) != 1)}, "
                          "at least 2 are needed (press, drag, release).")
    if len(points) > MAX_STROKE_POINTS:
        raise StrokeError(f"The stroke has {len(points)} points; at most {MAX_STROKE_POINTS} are accepted.")
    try:
        xy = np.array(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise StrokeError("Every stroke point must be a pair of numbers [x, y] in metres.") from None
    if xy.ndim != 2 or xy.shape[1] != 2 or not np.isfinite(xy).all():
        raise StrokeError("Every stroke point must be a pair of finite numbers [x, y] in metres.")
    outside = int(np.count_nonzero((xy < 0.0).any(axis=1) | (xy > size_m).any(axis=1)))
    if outside:
        raise StrokeError(f"The stroke leaves the {size_m:g} m x {size_m:g} m canvas ({outside} of {len(xy)} "
                          "points outside). Draw it inside the square.")
    return xy

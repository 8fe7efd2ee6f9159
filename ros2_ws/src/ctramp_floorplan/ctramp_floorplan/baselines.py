"""Non-learned fills of a crop, the floor a learned map predictor must clear.

Both reuse ctramp_inference.baselines on a float map (free 0, obstacle 1, unknown NaN) and return
an obstacle probability per cell (observed cells keep their value):
- ``nearest``: every unknown cell takes the class of the nearest observed cell;
- ``telea``: OpenCV Telea inpainting (cv2.inpaint) of the unknown cells, read as a probability.
"""
from __future__ import annotations

import numpy as np
from ctramp_inference.baselines import nearest_known_fill, telea_fill

from ctramp_floorplan.crops import decode
from ctramp_floorplan.grid import KNOWN_FREE, KNOWN_OBSTACLE

BASELINES = ("nearest", "telea")


def known_as_float(codes: np.ndarray) -> np.ndarray:
    """(C, C) codes -> float32 map: 0 free, 1 obstacle, NaN unknown."""
    known, _ = decode(codes)
    out = np.full(known.shape, np.nan, np.float32)
    out[known == KNOWN_FREE] = 0.0
    out[known == KNOWN_OBSTACLE] = 1.0
    return out


def fill(codes: np.ndarray, method: str, telea_radius_px: int = 5) -> np.ndarray:
    """(C, C) obstacle probability of one crop; 0 everywhere if nothing is observed."""
    h = known_as_float(codes)
    if method == "nearest":
        out = nearest_known_fill(h)[0]
    elif method == "telea":
        out = telea_fill(h, telea_radius_px)
    else:
        raise ValueError(f"unknown baseline {method!r} (have {BASELINES})")
    return np.nan_to_num(np.clip(out, 0.0, 1.0), nan=0.0).astype(np.float32)

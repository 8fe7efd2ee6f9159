"""The inference node's parameters (name -> default, description) and what may change live.

The thresholds, rates and the predictor method are dynamic (``ros2 param set`` checks and applies
them at once; a new method loads its weights from model_dir first, and a load that fails is
refused); which robot the node serves and where its weights are is read-only.
"""
from __future__ import annotations

from typing import Any

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD

# the methods ctramp_inference.models.ensemble.METHODS builds (not imported: it loads torch)
METHODS = ("fill_residual", "vae_cl", "vae", "vae_traj_raster")

PARAMETERS: dict[str, tuple[Any, str]] = {
    # duplicate-code: a parameter table (name: (default, description)), data not logic
    "robot_id": ("robot1", "this (observer) robot's id"),
    "model_dir": ("models", "directory of the trained weights"),
    "method": (DEFAULT_PREDICTION_METHOD, "predictor: fill_residual (residual over a nearest fill), vae_cl "
               "(CTrAMP + VAEs, the thesis), vae (baseline) or vae_traj_raster; a new method loads its weights "
               "from model_dir"),
    "min_period_s": (0.25, "[s] at most one prediction per period; newer inputs replace pending ones"),
    "peer_refresh_period_s": (2.0, "[s, node clock] a peer's prediction is made again at most this often while "
                              "only its trajectory's growth or the map changed; a new peer, a shrunk trajectory or "
                              "another map geometry is predicted at once; 0 = on every change "
                              "(ctramp_inference.prediction_cache)"),
    "min_peer_points": (5, "peer trajectories with fewer points are not used"),
    "working_min_confidence": (0.5, "[0..1] predicted cells below this confidence stay unknown in "
                               "working_obstacles"),
    "obstacle_height_m": (0.6, "[m] height above local ground that makes an observed cell an obstacle"),
    "region_threshold": (-1.0, "[0..1] fill a cell when the predicted-region probability exceeds this; -1 = the "
                         "threshold stored with the model (whose fill rule also fills confident obstacles above "
                         "its lower obstacle_region_threshold, models/README.md)"),
    "num_threads": (1, "torch CPU threads (0 = 1)"),
}

_LIVE = {"dynamic": True}
RULES: dict[str, dict[str, Any]] = {
    "method": {**_LIVE, "choices": METHODS},
    "min_period_s": {**_LIVE, "ge": 0.0},
    "peer_refresh_period_s": {**_LIVE, "ge": 0.0},
    "min_peer_points": {**_LIVE, "ge": 1},
    "working_min_confidence": {**_LIVE, "ge": 0.0, "le": 1.0},
    "obstacle_height_m": {**_LIVE, "gt": 0.0},
    "region_threshold": {**_LIVE, "ge": 0.0, "le": 1.0, "special": (-1.0,)},
    "num_threads": {**_LIVE, "ge": 0},
}

# changes that make the last prediction stale: predict again with the new setting at once
REPREDICT = ("method", "min_peer_points", "working_min_confidence", "obstacle_height_m", "region_threshold")

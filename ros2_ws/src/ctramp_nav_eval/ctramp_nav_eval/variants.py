"""What each experiment variant gives the navigator besides the robot's own map.

- ``own``: nothing (own map only);
- ``nearest``: every unknown cell filled with the nearest known height (ctramp_inference
  NearestFillPredictor, confidence exp(-d / 3 m));
- ``vae``, ``default``, ``raster``: the shipped models (models/), baseline VAE, the default
  method (``vae_cl``, CTrAMP + VAEs: what run_stack.py and the inference node load by
  default, models/README.md) and ``vae_traj_raster``; each predicts from the robot's own map
  and the peer's trajectory;
- ``map_share``: the peer's whole elevation map delivered instead of its trajectory, its known
  cells with confidence 1 (the upper bound the prediction is measured against).

Observed cells always win in the navigator (ctramp_navigation.prediction_costmap), so a
prediction is only ever read where the robot has not observed.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD as DEFAULT_METHOD  # the node's default `method`
MODEL_METHODS = {"vae": "vae", "default": DEFAULT_METHOD, "raster": "vae_traj_raster"}
GOAL_VARIANTS = ("own", "nearest", "vae", "default", "raster", "map_share")
EXPLORE_VARIANTS = ("nearest_frontier", "predicted", "map_share")


@lru_cache(maxsize=8)
def _model(model_dir: str, method: str):
    import torch

    from ctramp_inference.predictor import MapPredictor
    torch.set_num_threads(1)
    return MapPredictor.load(model_dir, method=method)


class PredictionSource:
    """predict(own_elevation, peer_traj_xy, peer_elevation) -> (height, confidence) or None."""

    def __init__(self, variant: str, model_dir: str | Path = "models") -> None:
        if variant not in GOAL_VARIANTS:
            raise ValueError(f"variant must be one of {GOAL_VARIANTS}, got {variant!r}")
        self.variant = variant
        self._predictor = None
        if variant == "nearest":
            from ctramp_inference.baselines import NearestFillPredictor
            self._predictor = NearestFillPredictor()
        elif variant in MODEL_METHODS:
            self._predictor = _model(str(model_dir), MODEL_METHODS[variant])

    @property
    def uses_trajectory(self) -> bool:
        return self.variant not in ("own", "map_share")

    def predict(self, own: np.ndarray, peer_traj_xy: np.ndarray | None,
                peer_elevation: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
        if self.variant == "own":
            return None
        if self.variant == "map_share":
            if peer_elevation is None:
                return None
            known = np.isfinite(own)
            height = np.where(known, own, peer_elevation).astype(np.float32)
            conf = np.where(known | np.isfinite(peer_elevation), 1.0, 0.0).astype(np.float32)
            return height, conf
        if peer_traj_xy is None or len(peer_traj_xy) < 5:  # the inference node's min_peer_points
            return None
        pred = self._predictor.predict(own, peer_traj_xy)
        return pred.height, pred.confidence

    def predict_prediction(self, own: np.ndarray, peer_traj_xy: np.ndarray):
        """The predictor's whole Prediction (height, confidence, obstacle_prob, predicted_mask) from
        one peer's trajectory: what ctramp_inference.fusion fuses over several peers."""
        if not self.uses_trajectory:
            raise ValueError(f"variant {self.variant!r} does not predict from a trajectory")
        return self._predictor.predict(own, peer_traj_xy)

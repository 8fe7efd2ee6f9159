"""What each experiment variant gives the navigator besides the robot's own map.

- ``own``: nothing (own map only);
- ``nearest``: every unknown cell filled with the nearest known height (ctramp_inference
  NearestFillPredictor, confidence exp(-d / 3 m));
- ``vae``, ``default``, ``raster``: the shipped models (models/), baseline VAE, the default
  method (ctramp_common.constants.DEFAULT_PREDICTION_METHOD, ``fill_residual`` today: what
  run_stack.py and the inference node load by default, models/README.md) and
  ``vae_traj_raster``; each predicts from the robot's own map
  and the peer's trajectory;
- ``map_share``: the peer's whole elevation map delivered instead of its trajectory, its known
  cells with confidence 1 (the upper bound the prediction is measured against).

Observed cells always win in the navigator (ctramp_navigation.prediction_costmap), so a
prediction is only ever read where the robot has not observed.

A ``Candidate`` (ctramp-select-default's candidates file, ctramp_nav_eval.candidates) is a variant
of its own name: a prediction (``none``, ``nearest`` or a model method of ``model_dir``), fill-rule
overrides applied to the loaded model's config (the files stay as they are), and the navigator
settings it plans with (unknown_cost per experiment and the PredictionCostConfig). The goal and
exploration configs take candidates beside today's variants, whose rows do not change.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD as DEFAULT_METHOD  # the node's default `method`
from ctramp_navigation.prediction_costmap import PredictionCostConfig
MODEL_METHODS = {"vae": "vae", "default": DEFAULT_METHOD, "raster": "vae_traj_raster"}
GOAL_VARIANTS = ("own", "nearest", "vae", "default", "raster", "map_share")
EXPLORE_VARIANTS = ("nearest_frontier", "predicted", "map_share")
NON_MODEL_PREDICTIONS = ("none", "nearest")   # a candidate's prediction: these, or a model method
FILL_RULE_KEYS = ("region_threshold", "obstacle_fill_prob", "obstacle_region_threshold", "obstacle_logit_offset")
FillOverrides = tuple[tuple[str, float], ...]   # (key of FILL_RULE_KEYS, value), sorted by key


@lru_cache(maxsize=8)
def load_predictor(model_dir: str, method: str, fill: FillOverrides = ()):
    """The MapPredictor of <model_dir>/<method>/ with the fill-rule overrides applied to its loaded
    config (ensemble.json is not touched); cached, one per (directory, method, overrides)."""
    import torch

    from ctramp_inference.predictor import MapPredictor
    torch.set_num_threads(1)
    predictor = MapPredictor.load(model_dir, method=method)
    if not fill:
        return predictor
    model = predictor.model
    model.cfg = replace(model.cfg, **dict(fill))   # EnsembleConfig checks the values again
    return MapPredictor(model)


@dataclass(frozen=True)
class Candidate:
    """A prediction and the navigator settings it plans with, run as a variant named ``name``."""
    name: str
    prediction: str                       # "none", "nearest" or a model method (ctramp_inference METHODS)
    model_dir: str = "models"
    fill: FillOverrides = ()              # overrides of the model's fill rule (FILL_RULE_KEYS)
    unknown_cost: tuple[tuple[str, float], ...] = ()   # (experiment "goals"/"explore", cost); absent: the run's
    prediction_cost: PredictionCostConfig = field(default_factory=PredictionCostConfig)

    @property
    def learned(self) -> bool:
        return self.prediction not in NON_MODEL_PREDICTIONS

    @property
    def digest(self) -> str:
        """8 hex digits of every setting: a changed candidate gets run keys of its own."""
        text = json.dumps(asdict(self), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:8]

    def source(self) -> "PredictionSource":
        return PredictionSource(self.name, self.model_dir, prediction=self.prediction, fill=self.fill)

    def navigator_settings(self, settings, experiment: str):
        """settings (a nav_sim.SimSettings) with this candidate's unknown_cost for the experiment
        (kept when it names none) and its PredictionCostConfig."""
        cost = dict(self.unknown_cost).get(experiment)
        return replace(settings, unknown_cost=settings.unknown_cost if cost is None else float(cost),
                       prediction_cost=self.prediction_cost)


def find_candidate(candidates: tuple[Candidate, ...], variant: str) -> Candidate | None:
    return next((c for c in candidates if c.name == variant), None)


class PredictionSource:
    """predict(own_elevation, peer_traj_xy, peer_elevation) -> (height, confidence) or None.

    A variant of GOAL_VARIANTS, or, with ``prediction`` given (``none``, ``nearest``, ``map_share``
    or a model method, with fill-rule overrides), any name: a candidate's (Candidate.source)."""

    def __init__(self, variant: str, model_dir: str | Path = "models", prediction: str | None = None,
                 fill: FillOverrides = ()) -> None:
        if prediction is None:
            if variant not in GOAL_VARIANTS:
                raise ValueError(f"variant must be one of {GOAL_VARIANTS}, got {variant!r}")
            prediction = {"own": "none", "nearest": "nearest", "map_share": "map_share"}.get(variant) \
                or MODEL_METHODS[variant]
        self.variant, self.prediction = variant, prediction
        self._predictor = None
        if prediction == "nearest":
            from ctramp_inference.baselines import NearestFillPredictor
            self._predictor = NearestFillPredictor()
        elif prediction not in ("none", "map_share"):
            self._predictor = load_predictor(str(model_dir), prediction, tuple(fill))

    @property
    def uses_trajectory(self) -> bool:
        return self.prediction not in ("none", "map_share")

    def predict(self, own: np.ndarray, peer_traj_xy: np.ndarray | None,
                peer_elevation: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
        if self.prediction == "none":
            return None
        if self.prediction == "map_share":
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

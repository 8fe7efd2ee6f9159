"""Fusing predictions made with several peers' trajectories, and the thesis's step 5
(the prediction replaces the heightmap in unknown cells only; observed cells always win).

Fusion rule (documented in docs/interfaces.md): per cell,
1. an observed cell keeps its observed height, confidence 1, never overwritten;
2. otherwise the peer prediction with the highest confidence for that cell wins
   (ties go to the peer listed first, i.e. the most recently updated one);
3. cells no prediction fills stay unknown (NaN, confidence 0).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

OBSTACLE_PROB_THRESHOLD = 0.5


@dataclass
class FusedPrediction:
    height: np.ndarray          # (C, C) float32 [m], observed + predicted cells, NaN elsewhere
    confidence: np.ndarray      # (C, C) float32 in [0, 1], 1 on observed cells
    obstacle_prob: np.ndarray   # (C, C) float32, 0 where unknown
    predicted_mask: np.ndarray  # (C, C) bool, cells filled by a prediction (never observed ones)
    source: np.ndarray          # (C, C) int16: -1 observed/unknown, k = index of the winning peer


@dataclass
class PeerFusion:
    """Rule 2 over the peers alone, before the current observations (rule 1) are laid over it.

    The inference node keeps this while its peers' predictions stay the same and lays each new map
    over it (``apply_observed``), which is a few array operations instead of several per peer. That
    equals fusing again: a prediction never fills a cell that was observed when it was made, and a
    cell observed now is overridden either way."""
    best_conf: np.ndarray   # (C, C) float32: the winning prediction's confidence, 0 where none
    height: np.ndarray      # (C, C) float32 [m]: the winning prediction's height, NaN where none
    obstacle: np.ndarray    # (C, C) float32: the winning prediction's obstacle probability
    source: np.ndarray      # (C, C) int16: index of the winning peer, -1 where none


def fuse_peers(predictions: Sequence, shape: tuple[int, int]) -> PeerFusion:
    """Per cell, the prediction with the highest confidence (ties: the one listed first)."""
    shape = tuple(shape)
    best_conf = np.zeros(shape, np.float32)
    height = np.full(shape, np.nan, np.float32)
    obstacle = np.zeros(shape, np.float32)
    source = np.full(shape, -1, np.int16)
    for k, pred in enumerate(predictions):
        if pred.height.shape != shape:
            raise ValueError(f"prediction {k} has shape {pred.height.shape}, map has {shape}")
        conf = np.where(pred.predicted_mask, pred.confidence, 0.0).astype(np.float32)
        better = conf > best_conf
        best_conf = np.where(better, conf, best_conf)
        height = np.where(better, pred.height, height)
        obstacle = np.where(better, pred.obstacle_prob, obstacle)
        source = np.where(better, np.int16(k), source)
    return PeerFusion(best_conf=best_conf, height=height, obstacle=obstacle, source=source)


def apply_observed(observed: np.ndarray, peers: PeerFusion) -> FusedPrediction:
    """Rules 1 and 3: observed cells win over ``peers``; what no prediction fills stays unknown."""
    observed = np.asarray(observed, dtype=np.float32)
    if observed.shape != peers.source.shape:
        raise ValueError(f"map has shape {observed.shape}, the predictions {peers.source.shape}")
    known = ~np.isnan(observed)
    source = np.where(known, np.int16(-1), peers.source)
    predicted = source >= 0
    return FusedPrediction(height=np.where(known, observed, peers.height).astype(np.float32),
                           confidence=np.where(known, 1.0, peers.best_conf).astype(np.float32),
                           obstacle_prob=np.where(predicted, peers.obstacle, 0.0).astype(np.float32),
                           predicted_mask=predicted, source=source)


def fuse_predictions(observed: np.ndarray, predictions: Sequence) -> FusedPrediction:
    """Fuse per-peer predictions (objects with height/confidence/obstacle_prob/predicted_mask)."""
    observed = np.asarray(observed, dtype=np.float32)
    return apply_observed(observed, fuse_peers(predictions, observed.shape))


def working_obstacles(observed_obstacles: np.ndarray, fused: FusedPrediction,
                      min_confidence: float = 0.5) -> np.ndarray:
    """The navigator's working map (nav_msgs/OccupancyGrid values 100/0/-1).

    Observed cells keep their observed class; unknown cells predicted with at least
    ``min_confidence`` become 100 (obstacle prob >= 0.5) or 0; the rest stay -1.
    """
    obs = np.asarray(observed_obstacles, dtype=np.int8)
    if obs.shape != fused.height.shape:
        raise ValueError(f"obstacle grid {obs.shape} does not match prediction {fused.height.shape}")
    use = (obs < 0) & fused.predicted_mask & (fused.confidence >= min_confidence)
    pred_class = np.where(fused.obstacle_prob >= OBSTACLE_PROB_THRESHOLD, 100, 0).astype(np.int8)
    return np.where(use, pred_class, obs).astype(np.int8)

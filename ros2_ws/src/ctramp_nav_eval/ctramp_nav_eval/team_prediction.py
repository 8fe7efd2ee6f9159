"""A robot's prediction from every peer it has heard, fused with the inference node's rule.

The live inference node predicts once per usable peer (at least ``min_peer_points`` points)
and fuses the predictions with ctramp_inference.fusion.fuse_predictions (observed cells win;
elsewhere the most confident peer; ties to the peer listed first, the most recently heard).
``predict_from_peers`` does the same for a PredictionSource; for ``map_share`` each peer's map
is one confidence-1 prediction of the cells that peer knows, so several maps merge by the same
rule. With one usable peer the variant's own single-peer prediction is used as it is (that is
what fusing one prediction leaves on the cells the navigator reads), which keeps two-robot
runs exactly as before.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ctramp_inference.fusion import fuse_predictions
from ctramp_nav_eval.variants import PredictionSource

MIN_PEER_POINTS = 5   # the inference node's min_peer_points default


@dataclass
class SharedMap:
    """A peer's elevation map as a prediction: its known cells the robot has not observed."""
    height: np.ndarray
    confidence: np.ndarray
    obstacle_prob: np.ndarray
    predicted_mask: np.ndarray

    @classmethod
    def of(cls, own: np.ndarray, peer_elevation: np.ndarray) -> "SharedMap":
        known_by_peer = np.isfinite(peer_elevation)
        return cls(height=peer_elevation.astype(np.float32), confidence=known_by_peer.astype(np.float32),
                   obstacle_prob=np.zeros(own.shape, np.float32),
                   predicted_mask=known_by_peer & ~np.isfinite(own))


def usable_trajectories(trajectories: Sequence[np.ndarray | None]) -> list[np.ndarray]:
    """The trajectories with at least MIN_PEER_POINTS finite points (NaN rows are gaps)."""
    return [t for t in trajectories if t is not None and int(np.isfinite(t[:, 0]).sum()) >= MIN_PEER_POINTS]


def predict_from_peers(source: PredictionSource, own: np.ndarray, peer_trajectories: Sequence[np.ndarray | None],
                       peer_maps: Sequence[np.ndarray | None]) -> tuple[tuple[np.ndarray, np.ndarray] | None, int]:
    """((height, confidence) or None, how many peers it was made from).

    peer_trajectories / peer_maps: what the robot holds from each peer, the most recently heard
    first (only the variant's kind is read)."""
    if source.prediction == "none":
        return None, 0
    if source.prediction == "map_share":
        maps = [m for m in peer_maps if m is not None]
        if len(maps) <= 1:
            return (source.predict(own, None, maps[0]) if maps else None), len(maps)
        fused = fuse_predictions(own, [SharedMap.of(own, m) for m in maps])
        return (fused.height, fused.confidence), len(maps)
    trajs = usable_trajectories(peer_trajectories)
    if len(trajs) <= 1:
        return (source.predict(own, trajs[0], None) if trajs else None), len(trajs)
    fused = fuse_predictions(own, [source.predict_prediction(own, t) for t in trajs])
    return (fused.height, fused.confidence), len(trajs)

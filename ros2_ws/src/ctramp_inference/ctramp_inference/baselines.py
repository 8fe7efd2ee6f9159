"""Non-learned map-completion references with the ``MapPredictor.predict`` interface.

``predict(height, peer_traj_xy) -> Prediction``: ``height`` (C, C) float NaN unknown [m] in the
``A[j, i]`` layout, ``peer_traj_xy`` (L, 2) x, y [m] in the map frame (NaN rows ignored). The grid
spans ``size_m`` so the resolution is ``size_m / C``.

- ``CorridorPredictor``: the peer drove there, so cells within ``radius_m`` of its trajectory are
  free terrain (a LiDAR-free-space guess); heights by smooth (Telea) interpolation of the
  observer's known *ground* cells; confidence falls linearly with distance from the trajectory.
- ``NearestFillPredictor``: every unknown cell gets the height of the nearest known cell.
- ``nearest_on_cells``: the nearest fill kept only on given cells (the benchmark's
  ``nearest_same_cells`` reference: a plain fill of exactly the cells a learned method filled).
- ``TeleaPredictor``: OpenCV Telea inpainting of every unknown cell (the classic floor of
  elevation-map inpainting work).
- ``OraclePredictor``: fills exactly the peer-observed region (target known & input unknown)
  with ground truth; reference only (an upper bound on region precision).
Fill-everything methods get ``confidence = exp(-d / confidence_scale_m)`` with ``d`` the distance to
the nearest observed cell, so their accuracy-information-gain curves are meaningful.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from ctramp_inference.metrics import height_obstacle_mask, peer_region
from ctramp_inference.models.prefill import nearest_known_fill, trajectory_distance_cells  # noqa: F401 (re-exported)

try:
    from ctramp_inference.predictor import Prediction
except ModuleNotFoundError as exc:  # predictor.py not written yet: compatible stand-in
    if exc.name != "ctramp_inference.predictor":
        raise

    @dataclass
    class Prediction:  # type: ignore[no-redef]
        """Same fields as ctramp_inference.predictor.Prediction."""

        height: np.ndarray          # (C, C) float32 [m]; observed kept, predicted filled, NaN else
        obstacle_prob: np.ndarray   # (C, C) float32 in [0, 1]
        confidence: np.ndarray      # (C, C) float32 in [0, 1]; 1 for observed cells
        predicted_mask: np.ndarray  # (C, C) bool; cells this prediction filled


def _make_prediction(height: np.ndarray, filled: np.ndarray, mask: np.ndarray,
                     obstacle_prob: np.ndarray, confidence: np.ndarray) -> Prediction:
    obs = np.isfinite(height)
    mask = mask & ~obs & np.isfinite(filled)
    out_h = np.where(obs, height, np.where(mask, filled, np.nan)).astype(np.float32)
    conf = np.where(obs, 1.0, np.where(mask, confidence, 0.0)).astype(np.float32)
    return Prediction(height=out_h, obstacle_prob=obstacle_prob.astype(np.float32),
                      confidence=conf, predicted_mask=mask)


def _empty_prediction(height: np.ndarray) -> Prediction:
    z = np.zeros(height.shape, np.float32)
    return _make_prediction(height, np.full(height.shape, np.nan, np.float32),
                            np.zeros(height.shape, bool), z, z)


def distance_to_known_cells(known_mask: np.ndarray) -> np.ndarray:
    """Distance in cells from each cell to the nearest True cell (0 on them)."""
    return cv2.distanceTransform((~known_mask).astype(np.uint8), cv2.DIST_L2, 5)


def telea_fill(height: np.ndarray, radius_px: int = 5) -> np.ndarray:
    """OpenCV Telea inpainting of every unknown cell (NaN everywhere if nothing is known)."""
    known = np.isfinite(height)
    if not known.any():
        return np.full(height.shape, np.nan, np.float32)
    # cv2.inpaint on float32 returns noise here (OpenCV 5.1); uint16 is exact, so quantise the
    # known height range to 16 bits (steps of range / 65535, ~15 um for a 1 m range).
    lo, hi = float(height[known].min()), float(height[known].max())
    scale = (hi - lo) / 65535.0 if hi > lo else 1.0
    src = np.where(known, np.round((height - lo) / scale), 0).astype(np.uint16)
    out = cv2.inpaint(src, (~known).astype(np.uint8), radius_px, cv2.INPAINT_TELEA)
    return np.where(known, height, out.astype(np.float32) * scale + lo).astype(np.float32)


@dataclass
class CorridorConfig:
    size_m: float = 30.0
    radius_m: float = 2.0           # free-space half-width assumed around the peer's path
    ground_window_m: float = 4.0    # window of the local-ground rule that drops obstacle cells


class CorridorPredictor:
    """Marks the peer's corridor traversable, heights interpolated from known ground cells."""

    name = "corridor"

    def __init__(self, cfg: Optional[CorridorConfig] = None) -> None:
        self.cfg = cfg or CorridorConfig()

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray) -> Prediction:
        height = np.asarray(height, dtype=np.float32)
        res = self.cfg.size_m / height.shape[1]
        ground = np.where(height_obstacle_mask(height, res, window_m=self.cfg.ground_window_m),
                          np.nan, height)
        if not np.isfinite(ground).any():
            return _empty_prediction(height)
        d_m = trajectory_distance_cells(peer_traj_xy, height.shape, res) * res
        corridor = d_m <= self.cfg.radius_m
        conf = np.clip(1.0 - d_m / (self.cfg.radius_m + res), 0.0, 1.0)
        obstacle = height_obstacle_mask(height, res).astype(np.float32)  # observed obstacles kept
        return _make_prediction(height, telea_fill(ground), corridor, obstacle, conf)


@dataclass
class FillConfig:
    size_m: float = 30.0
    confidence_scale_m: float = 3.0  # confidence = exp(-distance to nearest observed cell / scale)


class NearestFillPredictor:
    """Every unknown cell takes the nearest known cell's height."""

    name = "nearest"

    def __init__(self, cfg: Optional[FillConfig] = None) -> None:
        self.cfg = cfg or FillConfig()

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray) -> Prediction:
        height = np.asarray(height, dtype=np.float32)
        if not np.isfinite(height).any():
            return _empty_prediction(height)
        res = self.cfg.size_m / height.shape[1]
        filled, dist = nearest_known_fill(height)
        return _fill_prediction(height, filled, dist * res, res, self.cfg.confidence_scale_m)


def restrict_prediction(height: np.ndarray, prediction: Prediction, cells: np.ndarray,
                        confidence: Optional[np.ndarray] = None) -> Prediction:
    """``prediction`` kept only on ``cells`` (observed cells stay the input's); its obstacle
    probabilities are kept as they are, ``confidence`` (if given) replaces its own."""
    height = np.asarray(height, dtype=np.float32)
    cells = np.asarray(cells, dtype=bool)
    if cells.shape != height.shape:
        raise ValueError(f"cells mask has shape {cells.shape}, the map {height.shape}")
    conf = prediction.confidence if confidence is None else np.asarray(confidence, np.float32)
    return _make_prediction(height, prediction.height, prediction.predicted_mask & cells,
                            prediction.obstacle_prob, conf)


def nearest_on_cells(height: np.ndarray, cells: np.ndarray, size_m: float = 30.0,
                     confidence: Optional[np.ndarray] = None) -> Prediction:
    """The ``nearest`` reference kept only on ``cells`` (another method's ``predicted_mask``).

    This is ctramp-benchmark's ``nearest_same_cells``: a plain fill of exactly the cells a learned
    method filled, so heights and obstacles are compared on equal footing. Obstacles follow the
    nearest reference's rule on its full fill; pass the method's ``confidence`` so both
    accuracy-information-gain curves drop the same cells at each threshold.
    """
    full = NearestFillPredictor(FillConfig(size_m=size_m)).predict(height, np.zeros((0, 2)))
    return restrict_prediction(height, full, cells, confidence)


class TeleaPredictor:
    """OpenCV Telea inpainting of every unknown cell."""

    name = "telea"

    def __init__(self, cfg: Optional[FillConfig] = None, radius_px: int = 5) -> None:
        self.cfg = cfg or FillConfig()
        self.radius_px = radius_px

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray) -> Prediction:
        height = np.asarray(height, dtype=np.float32)
        if not np.isfinite(height).any():
            return _empty_prediction(height)
        res = self.cfg.size_m / height.shape[1]
        dist_m = distance_to_known_cells(np.isfinite(height)) * res
        return _fill_prediction(height, telea_fill(height, self.radius_px), dist_m, res,
                                self.cfg.confidence_scale_m)


def _fill_prediction(height: np.ndarray, filled: np.ndarray, dist_m: np.ndarray,
                     res: float, scale_m: float) -> Prediction:
    full = np.where(np.isfinite(height), height, filled)
    obstacle = height_obstacle_mask(full, res).astype(np.float32)
    return _make_prediction(height, filled, ~np.isfinite(height), obstacle,
                            np.exp(-dist_m / scale_m))


class OraclePredictor:
    """Peer-observed cells filled with ground truth; needs the sample's target (reference only)."""

    name = "oracle"

    def predict(self, height: np.ndarray, peer_traj_xy: np.ndarray, *,
                target_height: Optional[np.ndarray] = None,
                gt_height: Optional[np.ndarray] = None,
                gt_obstacle: Optional[np.ndarray] = None) -> Prediction:
        if target_height is None or gt_height is None:
            raise ValueError("OraclePredictor.predict needs target_height and gt_height")
        height = np.asarray(height, dtype=np.float32)
        region = peer_region(height, target_height)
        obstacle = (gt_obstacle.astype(np.float32) if gt_obstacle is not None
                    else np.zeros(height.shape, np.float32))
        return _make_prediction(height, np.asarray(gt_height, np.float32), region, obstacle,
                                np.ones(height.shape, np.float32))


NON_LEARNED = {"corridor": CorridorPredictor, "nearest": NearestFillPredictor,
               "telea": TeleaPredictor, "oracle": OraclePredictor}

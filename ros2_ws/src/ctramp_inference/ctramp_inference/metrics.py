"""Map-completion metrics (plain numpy + OpenCV, no torch, no rclpy).

Definitions (thesis section 3.2 plus the metrics a reviewer asks for). All grids are ``A[j, i]``
float arrays in metres with NaN = unknown (docs/architecture.md).

- ``H_N``: cells known in the observer's map *before* prediction (the input).
- Predicted cells: input unknown, prediction finite (and ``predicted_mask`` when given).
- ``P_N = H_N + n_predicted``: cells known *after* prediction; ``E_N``: all cells of the grid.
- Information gain ``I = (P_N - H_N) / E_N`` (= predicted cells / all cells).
- Accuracy (thesis) ``A = 1 - sum_{i in P} e_i / P_N`` over all ``P_N`` cells known after
  prediction (observed cells keep their observed height). Height normalisation: the per-cell
  error is ``e_i = clip(|P_i - E_i| / R, 0, 1)`` with ``R`` the ground truth's height range
  (max - min of GT), so ``A`` lies in [0, 1]. ``accuracy_predicted`` is the same over predicted
  cells only (NaN when nothing is predicted): the thesis's ``A`` is diluted by observed cells,
  which are almost exact, so a method predicting nothing scores ``A`` close to 1.
- Obstacles: a cell is an obstacle when its height is more than 0.6 m above the local ground
  (the minimum over a ``ground_window_m`` square around it) or, for predictions carrying it,
  ``obstacle_prob >= 0.5``. The ground-truth mask is the dataset's ``gt_obstacle`` when given.
  IoU / precision / recall count predicted cells only.
- Terrain MAE [m] (``terrain_mae_m``): mean ``|P_i - E_i|`` over predicted cells that are not
  obstacles in the GT. It flatters a method that calls obstacles: a cell it calls obstacle on true
  ground (an obstacle top copied onto the ground beside it) still counts, but so does every such
  cell of a plain fill, while the method is never asked whether the call was right. Hence also:
- Terrain MAE on cells both call ground [m] (``terrain_mae_both_ground_m``): over predicted cells
  that the method and its reference (``reference_obstacle``: the reference's obstacle calls, e.g.
  the nearest fill of the same cells) both call ground; the same cells for both rows of a pair.
  NaN without a reference.
- Obstacle bleed (``obstacle_bleed``): predicted cells that are truly ground but called obstacle,
  as a share of all predicted cells.
- Heightmap MAE [m] (``height_mae_m``): mean ``|P_i - E_i|`` over every predicted cell, obstacles
  included.
- Region precision / recall: the peer-observed region is ``target known & input unknown``
  (what peer j actually saw that observer i had not). Precision = share of predicted cells in
  that region; recall = share of the region that was predicted.
- Obstacle IoU over the peer region: predicted obstacles on predicted cells against GT obstacles
  over the whole peer-observed region (an unfilled cell counts as no obstacle), so, unlike the IoU
  over predicted cells, filling fewer cells cannot raise it.
- Accuracy vs information gain curve: keep only predicted cells with ``confidence >= tau`` and
  sweep ``tau``. At equal information gain (equal predicted-cell count) on the same input, the
  thesis's ``A`` and ``accuracy_predicted`` order methods identically, so curves use the latter.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import Any, Optional, Sequence

import cv2
import numpy as np

OBSTACLE_THRESHOLD_M = 0.6
GROUND_WINDOW_M = 4.0
MIN_HEIGHT_RANGE_M = 1e-3
DEFAULT_THRESHOLDS = np.linspace(0.0, 1.0, 21)


@dataclass(frozen=True)
class MapMetrics:
    """All metrics of one prediction; NaN where a ratio has an empty denominator."""

    information_gain: float
    accuracy: float
    accuracy_predicted: float
    obstacle_iou: float
    obstacle_precision: float
    obstacle_recall: float
    terrain_mae_m: float
    region_precision: float
    region_recall: float
    obstacle_iou_region: float      # over the whole peer-revealed region (unfilled cells: no obstacle)
    terrain_mae_both_ground_m: float  # over predicted cells the method and its reference call ground
    obstacle_bleed: float           # truly-ground predicted cells called obstacle / predicted cells
    height_mae_m: float             # over every predicted cell, obstacles included
    n_observed: int
    n_predicted: int
    n_total: int
    n_peer_region: int

    def as_dict(self) -> dict[str, float]:
        return {k: (float(v) if isinstance(v, float) else int(v)) for k, v in asdict(self).items()}


METRIC_NAMES: tuple[str, ...] = (
    "information_gain", "accuracy", "accuracy_predicted", "obstacle_iou", "obstacle_precision",
    "obstacle_recall", "terrain_mae_m", "region_precision", "region_recall", "obstacle_iou_region",
    "terrain_mae_both_ground_m", "obstacle_bleed", "height_mae_m",
)


@dataclass(frozen=True)
class Curve:
    """Accuracy vs information gain over confidence thresholds (same length arrays)."""

    thresholds: np.ndarray
    information_gain: np.ndarray
    accuracy: np.ndarray            # thesis A at each threshold
    accuracy_predicted: np.ndarray  # A over the kept predicted cells (NaN when none kept)


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den > 0 else float("nan")


def _mae(pred_h: np.ndarray, gt_height: np.ndarray, cells: np.ndarray) -> float:
    """Mean |pred - gt| [m] over cells (NaN when there are none)."""
    if not cells.any():
        return float("nan")
    return float(np.mean(np.abs(pred_h[cells].astype(np.float64) - gt_height[cells])))


def known(height: np.ndarray) -> np.ndarray:
    return np.isfinite(height)


def height_range_m(gt_height: np.ndarray) -> float:
    """Height range of the ground truth, floored so a flat GT does not divide by zero."""
    g = gt_height[np.isfinite(gt_height)]
    if g.size == 0:
        return 1.0
    return max(float(g.max() - g.min()), MIN_HEIGHT_RANGE_M)


def normalised_error(pred: np.ndarray, gt: np.ndarray, range_m: float) -> np.ndarray:
    """Per-cell ``clip(|pred - gt| / range_m, 0, 1)``; non-finite pairs count as error 1."""
    e = np.abs(pred.astype(np.float64) - gt.astype(np.float64)) / range_m
    return np.clip(np.nan_to_num(e, nan=1.0, posinf=1.0), 0.0, 1.0)


def predicted_cells(input_height: np.ndarray, pred_height: np.ndarray,
                    predicted_mask: Optional[np.ndarray] = None) -> np.ndarray:
    """Cells the prediction adds: unknown in the input, finite in the prediction."""
    m = ~known(input_height) & known(pred_height)
    if predicted_mask is not None:
        m &= predicted_mask.astype(bool)
    return m


def peer_region(input_height: np.ndarray, target_height: np.ndarray) -> np.ndarray:
    """What the peer observed that the observer had not: target known & input unknown."""
    return known(target_height) & ~known(input_height)


def local_ground_m(height: np.ndarray, resolution_m: float,
                   window_m: float = GROUND_WINDOW_M) -> np.ndarray:
    """Minimum known height in a ``window_m`` square around each cell (NaN if none known)."""
    half = max(1, int(round(window_m / (2.0 * resolution_m))))
    src = np.where(known(height), height, np.inf).astype(np.float32)
    ground = cv2.erode(src, np.ones((2 * half + 1, 2 * half + 1), np.uint8),
                       borderType=cv2.BORDER_REPLICATE)
    return np.where(ground > 1e30, np.nan, ground).astype(np.float32)


def height_obstacle_mask(height: np.ndarray, resolution_m: float,
                         threshold_m: float = OBSTACLE_THRESHOLD_M,
                         window_m: float = GROUND_WINDOW_M) -> np.ndarray:
    """Obstacle = more than ``threshold_m`` above the local ground; unknown cells are False."""
    ground = local_ground_m(height, resolution_m, window_m)
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(height - ground, nan=0.0) > threshold_m


def predicted_obstacles(prediction: Any, resolution_m: float) -> np.ndarray:
    """Obstacle mask of a prediction: ``obstacle_prob >= 0.5`` if it has one, else the height rule."""
    prob = getattr(prediction, "obstacle_prob", None)
    if prob is not None and np.isfinite(prob).any():
        return np.nan_to_num(prob, nan=0.0) >= 0.5
    return height_obstacle_mask(prediction.height, resolution_m)


def compute_metrics(input_height: np.ndarray, prediction: Any, gt_height: np.ndarray,
                    target_height: Optional[np.ndarray] = None,
                    gt_obstacle: Optional[np.ndarray] = None,
                    resolution_m: float = 30.0 / 256,
                    reference_obstacle: Optional[np.ndarray] = None) -> MapMetrics:
    """Every metric of one prediction (see the module docstring for definitions).

    ``prediction`` is a ``Prediction`` (``height``, ``obstacle_prob``, ``confidence``,
    ``predicted_mask``). Without ``target_height`` the region metrics are NaN, without
    ``reference_obstacle`` (bool [j, i], the reference's obstacle calls) the both-ground MAE.
    """
    pred_h = np.asarray(prediction.height, dtype=np.float32)
    obs = known(input_height)
    pred = predicted_cells(input_height, pred_h, getattr(prediction, "predicted_mask", None))
    n_obs, n_pred, n_tot = int(obs.sum()), int(pred.sum()), int(input_height.size)
    rng = height_range_m(gt_height)
    err_pred = normalised_error(pred_h[pred], gt_height[pred], rng)
    err_obs = normalised_error(input_height[obs], gt_height[obs], rng)
    p_n = n_obs + n_pred
    accuracy = 1.0 - _ratio(err_pred.sum() + err_obs.sum(), p_n)

    gt_obs = (gt_obstacle.astype(bool) if gt_obstacle is not None
              else height_obstacle_mask(gt_height, resolution_m))
    po = predicted_obstacles(prediction, resolution_m) & pred
    go = gt_obs & pred
    tp, fp, fn = int((po & go).sum()), int((po & ~go).sum()), int((~po & go).sum())
    terrain = pred & ~gt_obs
    mae = _mae(pred_h, gt_height, terrain)
    both_ground = (pred & ~po & ~reference_obstacle.astype(bool)) if reference_obstacle is not None else None

    if target_height is not None:
        region = peer_region(input_height, target_height)
        hit = int((pred & region).sum())
        n_region = int(region.sum())
        r_prec, r_rec = _ratio(hit, n_pred), _ratio(hit, n_region)
        po_r, go_r = po & region, gt_obs & region
        iou_region = _ratio(int((po_r & go_r).sum()), int((po_r | go_r).sum()))
    else:
        n_region, r_prec, r_rec, iou_region = 0, float("nan"), float("nan"), float("nan")

    return MapMetrics(
        information_gain=_ratio(n_pred, n_tot), accuracy=accuracy,
        accuracy_predicted=1.0 - _ratio(err_pred.sum(), n_pred),
        obstacle_iou=_ratio(tp, tp + fp + fn), obstacle_precision=_ratio(tp, tp + fp),
        obstacle_recall=_ratio(tp, tp + fn), terrain_mae_m=mae,
        region_precision=r_prec, region_recall=r_rec, obstacle_iou_region=iou_region,
        terrain_mae_both_ground_m=_mae(pred_h, gt_height, both_ground) if both_ground is not None else float("nan"),
        obstacle_bleed=_ratio(int((po & ~gt_obs).sum()), n_pred), height_mae_m=_mae(pred_h, gt_height, pred),
        n_observed=n_obs, n_predicted=n_pred, n_total=n_tot, n_peer_region=n_region)


def accuracy_information_gain_curve(input_height: np.ndarray, prediction: Any,
                                    gt_height: np.ndarray,
                                    thresholds: Sequence[float] = DEFAULT_THRESHOLDS) -> Curve:
    """Information gain and accuracy when only predicted cells with confidence >= tau are kept."""
    taus = np.asarray(thresholds, dtype=np.float64)
    pred_h = np.asarray(prediction.height, dtype=np.float32)
    obs = known(input_height)
    pred = predicted_cells(input_height, pred_h, getattr(prediction, "predicted_mask", None))
    rng = height_range_m(gt_height)
    conf_all = getattr(prediction, "confidence", None)
    conf = (np.nan_to_num(np.asarray(conf_all, dtype=np.float64)[pred], nan=0.0)
            if conf_all is not None else np.ones(int(pred.sum())))
    err = normalised_error(pred_h[pred], gt_height[pred], rng)
    order = np.argsort(conf)
    conf_sorted, err_cum = conf[order], np.concatenate([[0.0], np.cumsum(err[order][::-1])])
    # number of kept cells for each tau = cells with conf >= tau
    n_kept = conf.size - np.searchsorted(conf_sorted, taus, side="left")
    err_kept = err_cum[n_kept]
    n_obs = int(obs.sum())
    err_obs = float(normalised_error(input_height[obs], gt_height[obs], rng).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = 1.0 - (err_kept + err_obs) / (n_kept + n_obs)
        acc_pred = np.where(n_kept > 0, 1.0 - err_kept / np.maximum(n_kept, 1), np.nan)
    return Curve(taus, n_kept / float(input_height.size), acc, acc_pred)


def mean_curve(curves: Sequence[Curve]) -> Curve:
    """Average curves over samples at each threshold (NaN accuracies ignored)."""
    if not curves:
        raise ValueError("mean_curve needs at least one curve")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Curve(curves[0].thresholds,
                     np.mean([c.information_gain for c in curves], axis=0),
                     np.nanmean([c.accuracy for c in curves], axis=0),
                     np.nanmean([c.accuracy_predicted for c in curves], axis=0))


def curve_envelope(information_gain: np.ndarray, accuracy: np.ndarray,
                   levels: np.ndarray) -> np.ndarray:
    """Best accuracy reachable with information gain >= each level (NaN if unreachable)."""
    ig = np.asarray(information_gain, dtype=np.float64)
    acc = np.asarray(accuracy, dtype=np.float64)
    ok = np.isfinite(ig) & np.isfinite(acc)
    ig, acc = ig[ok], acc[ok]
    out = np.full(len(levels), np.nan)
    for k, g in enumerate(levels):
        sel = ig >= g
        if sel.any():
            out[k] = acc[sel].max()
    return out


def curve_margin(curve: Curve, reference: Curve, n_levels: int = 50) -> float:
    """Smallest envelope difference ``curve - reference`` over the information-gain levels the
    reference reaches (``-inf`` where ``curve`` does not reach one, ``inf`` if the reference
    reaches none): >= 0 means the curve lies on or above the reference everywhere."""
    i_max = float(np.nanmax(reference.information_gain, initial=0.0))
    if i_max <= 0:
        return float("inf")
    levels = np.linspace(i_max / n_levels, i_max, n_levels)
    env_c = curve_envelope(curve.information_gain, curve.accuracy_predicted, levels)
    env_r = curve_envelope(reference.information_gain, reference.accuracy_predicted, levels)
    need = np.isfinite(env_r)
    if not need.any():
        return float("inf")
    return float(np.min(np.nan_to_num(env_c[need], nan=-np.inf) - env_r[need]))


def curve_dominates(curve: Curve, reference: Curve, n_levels: int = 50,
                    tol: float = 0.0) -> bool:
    """True when ``curve``'s envelope is >= ``reference``'s (minus ``tol``) at every information
    gain level ``reference`` reaches, i.e. the curve lies above the reference everywhere."""
    return bool(curve_margin(curve, reference, n_levels) >= -tol)


def curve_auc(curve: Curve, i_max: float, n_levels: int = 100) -> float:
    """Area under the accuracy envelope over information gain in [0, i_max] (unreached = 0)."""
    if i_max <= 0:
        return float("nan")
    levels = np.linspace(0.0, i_max, n_levels + 1)
    env = np.nan_to_num(curve_envelope(curve.information_gain, curve.accuracy_predicted, levels))
    return float(np.sum((env[1:] + env[:-1]) * 0.5 * np.diff(levels)))


def mean_ci(values: Sequence[float], level: float = 0.95, n_boot: int = 2000,
            seed: int = 0) -> tuple[float, float, float, int]:
    """Mean and percentile-bootstrap confidence interval, NaNs dropped -> (mean, lo, hi, n)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(v.mean())
    if v.size == 1:
        return m, float("nan"), float("nan"), 1
    rng = np.random.default_rng(seed)
    boots = v[rng.integers(0, v.size, size=(n_boot, v.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    return m, float(np.quantile(boots, a)), float(np.quantile(boots, 1.0 - a)), int(v.size)

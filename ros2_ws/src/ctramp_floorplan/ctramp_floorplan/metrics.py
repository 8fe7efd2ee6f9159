"""The paper's cell metrics: accuracy and free / obstacle precision and recall over scored cells.

Counts are kept as ``[tn, fp, fn, tp]`` with obstacle as the positive class, so free precision
is tn / (tn + fn) and free recall tn / (tn + fp). Two scorings are used:
- ``unknown``: target-square building cells the input does not know (what a method predicts);
- ``target``: every target-square building cell, observed cells copied from the input (the
  paper's "masked target region"; observed cells are always right, so this reads higher).
"""
from __future__ import annotations

import warnings

import numpy as np

METRIC_KEYS = ("accuracy", "free_precision", "free_recall", "obstacle_precision", "obstacle_recall")


def confusion(pred_obstacle: np.ndarray, truth_obstacle: np.ndarray, scored: np.ndarray) -> np.ndarray:
    """[tn, fp, fn, tp] (int64) over cells where ``scored``; the leading axis is kept if 3-D."""
    axes = tuple(range(pred_obstacle.ndim - 2, pred_obstacle.ndim))
    p, t, s = pred_obstacle.astype(bool), truth_obstacle.astype(bool), scored.astype(bool)
    return np.stack([(~p & ~t & s).sum(axis=axes), (p & ~t & s).sum(axis=axes),
                     (~p & t & s).sum(axis=axes), (p & t & s).sum(axis=axes)], axis=-1).astype(np.int64)


def _ratio(a: float, b: float) -> float:
    return float(a / b) if b > 0 else float("nan")


def summarize(counts: np.ndarray) -> dict[str, float]:
    """Metrics of summed ``[tn, fp, fn, tp]`` counts (any leading axes are summed)."""
    tn, fp, fn, tp = (float(v) for v in np.asarray(counts).reshape(-1, 4).sum(axis=0))
    n = tn + fp + fn + tp
    return {"accuracy": _ratio(tn + tp, n),
            "free_precision": _ratio(tn, tn + fn), "free_recall": _ratio(tn, tn + fp),
            "obstacle_precision": _ratio(tp, tp + fp), "obstacle_recall": _ratio(tp, tp + fn),
            "cells": int(n), "obstacle_fraction": _ratio(tp + fn, n)}


def bootstrap_ci(per_crop: np.ndarray, groups: np.ndarray, n_boot: int = 1000, seed: int = 0,
                 level: float = 0.95) -> dict[str, list[float]]:
    """Percentile CIs of each metric, resampling whole groups (plans) of per-crop counts (N, 4)."""
    rng = np.random.default_rng(seed)
    uniq, inv = np.unique(groups, return_inverse=True)
    per_group = np.zeros((len(uniq), 4), np.float64)
    np.add.at(per_group, inv, per_crop)
    draws = {k: [] for k in METRIC_KEYS}
    for _ in range(n_boot):
        s = summarize(per_group[rng.integers(len(uniq), size=len(uniq))])
        for k in METRIC_KEYS:
            draws[k].append(s[k])
    lo, hi = 100 * (1 - level) / 2, 100 * (1 + level) / 2
    with warnings.catch_warnings():  # a metric with no positives is NaN in every draw
        warnings.simplefilter("ignore", RuntimeWarning)
        return {k: [float(np.nanpercentile(v, lo)), float(np.nanpercentile(v, hi))] for k, v in draws.items()}

"""Decision thresholds chosen on the validation split, after training (``calibrate: true``).

The network's raw probabilities are thresholded at 0.5 downstream (metrics, costmaps, the
viewer), but 0.5 is rarely the best cut for a rare class trained with weighted BCE + Dice. So
after a stage trains, the exported best-val model is run over the val subset and
- ``obstacle_logit_offset`` is set so that p = 0.5 falls on the obstacle logit with the highest
  pooled IoU over the peer-revealed cells (the predictor adds it before the sigmoid);
- ``region_threshold`` becomes the lowest region probability (most cells filled) whose precision
  over unknown cells is at least ``min_region_precision`` (0.88: a filled cell should be right
  about nine times in ten); when none reaches it, the one with the highest F1.
Both are stored in the model's ensemble.json; the sweep is written beside the run's metrics.
Nothing here sees the test split.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader

from ctramp_inference.models.ensemble import MapCompletionEnsemble
from ctramp_inference.training.steps import ensemble_inputs

MAX_CELLS = 4_000_000
REGION_GRID = np.round(np.arange(0.05, 0.96, 0.05), 2)


@torch.no_grad()
def _collect(model: MapCompletionEnsemble, ds, device: torch.device, batch_size: int):
    obs_logit, obs_true, reg_prob, reg_true = [], [], [], []
    model.eval()
    for batch in DataLoader(ds, batch_size=batch_size, shuffle=False):
        x, kwargs = ensemble_inputs(batch, model.cfg.method, device)
        out = model(x, **kwargs)
        unknown = ~torch.isfinite(batch["input_height"])
        target_known = torch.isfinite(batch["target_height"])
        region = unknown & target_known
        obs_logit.append(out["obstacle_logit"].cpu()[region])
        obs_true.append(batch["gt_obstacle"][region] > 0.5)
        reg_prob.append(torch.sigmoid(out["region_logit"]).cpu()[unknown])
        reg_true.append(target_known[unknown])
    cat = lambda xs: torch.cat(xs).numpy() if xs else np.zeros(0)  # noqa: E731
    return cat(obs_logit), cat(obs_true).astype(bool), cat(reg_prob), cat(reg_true).astype(bool)


def _thin(rng: np.random.Generator, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    n = arrays[0].shape[0]
    if n <= MAX_CELLS:
        return arrays
    keep = rng.choice(n, MAX_CELLS, replace=False)
    return tuple(a[keep] for a in arrays)


def choose_region_threshold(rows: list[dict], min_precision: float) -> tuple[dict, bool]:
    """The row with the lowest threshold whose precision >= min_precision (True), else max F1 (False)."""
    precise = [r for r in rows if r["precision"] >= min_precision]
    if precise:
        return min(precise, key=lambda r: r["p"]), True
    return max(rows, key=lambda r: r["f1"]), False


def calibrate(model: MapCompletionEnsemble, val_ds, device: torch.device, batch_size: int,
              seed: int = 0, min_region_precision: float = 0.88) -> dict:
    """Sweep both thresholds on ``val_ds``; returns the chosen values and the sweep tables."""
    obs_logit, obs_true, reg_prob, reg_true = _collect(model, val_ds, device, batch_size)
    rng = np.random.default_rng(seed)
    obs_logit, obs_true = _thin(rng, obs_logit, obs_true)
    reg_prob, reg_true = _thin(rng, reg_prob, reg_true)
    obstacle_rows = []
    for p in np.round(np.arange(0.1, 0.91, 0.05), 2):
        cut = float(np.log(p / (1 - p)))
        pred = obs_logit >= cut
        tp, fp, fn = int((pred & obs_true).sum()), int((pred & ~obs_true).sum()), int((~pred & obs_true).sum())
        obstacle_rows.append({"p": float(p), "logit": cut, "iou": tp / max(tp + fp + fn, 1),
                              "precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1)})
    region_rows = []
    for p in REGION_GRID:
        pred = reg_prob > p
        tp, fp, fn = int((pred & reg_true).sum()), int((pred & ~reg_true).sum()), int((~pred & reg_true).sum())
        prec, rec = tp / max(tp + fp, 1), tp / max(tp + fn, 1)
        region_rows.append({"p": float(p), "precision": prec, "recall": rec,
                            "f1": 2 * prec * rec / max(prec + rec, 1e-9)})
    best_obs = max(obstacle_rows, key=lambda r: r["iou"])
    best_reg, precise = choose_region_threshold(region_rows, min_region_precision)
    return {"obstacle_logit_offset": -best_obs["logit"], "region_threshold": best_reg["p"],
            "obstacle_at_chosen": best_obs, "region_at_chosen": best_reg,
            "region_rule": (f"lowest threshold with val precision >= {min_region_precision:g}" if precise
                            else "highest F1 (no threshold reached the precision floor)"),
            "obstacle_sweep": obstacle_rows, "region_sweep": region_rows,
            "val_cells": {"obstacle": int(obs_true.size), "region": int(reg_true.size)}}

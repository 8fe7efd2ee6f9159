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


def main(argv: list[str] | None = None) -> int:
    """``ctramp-calibrate``: re-choose a trained model's decision thresholds on a validation split."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from ctramp_inference.models.bundle import load_ensemble, save_ensemble
    from ctramp_inference.models.serialization import ModelLoadError
    from ctramp_inference.training.datasets import TripletDataset, evenly_spaced_subset

    ap = argparse.ArgumentParser(prog="ctramp-calibrate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model-dir", required=True, help="model directory; <method>/ensemble.json is rewritten")
    ap.add_argument("--method", required=True)
    ap.add_argument("--data", required=True, help="dataset directory with the calibration split")
    ap.add_argument("--split", default="val", choices=("train", "val"), help="never the test split")
    ap.add_argument("--samples", type=int, default=0, help="evenly spaced subset (0: all)")
    ap.add_argument("--min-region-precision", type=float, default=0.88)
    ap.add_argument("--out", default=None, help="write the sweep here (JSON)")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    try:
        model = load_ensemble(args.model_dir, args.method)
        ds = TripletDataset(args.data, args.split, model.cfg.map_cells, prefill=model.cfg.joint,
                            obstacle_threshold_m=model.cfg.observed_obstacle_threshold_m)
    except (ModelLoadError, FileNotFoundError, ValueError) as exc:
        print(f"ctramp-calibrate: error: {exc}", file=sys.stderr)
        return 2
    if len(ds) == 0:
        print(f"ctramp-calibrate: error: {args.data}: split {args.split!r} is empty", file=sys.stderr)
        return 2
    ds = evenly_spaced_subset(ds, args.samples)
    result = calibrate(model, ds, torch.device("cpu"), 32, min_region_precision=args.min_region_precision)
    result["data"] = {"dataset": str(args.data), "split": args.split, "samples": len(ds)}
    model.cfg.obstacle_logit_offset = float(result["obstacle_logit_offset"])
    model.cfg.region_threshold = float(result["region_threshold"])
    save_ensemble(model, args.model_dir)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"ctramp-calibrate: {args.method}: obstacle p=0.5 at raw p={result['obstacle_at_chosen']['p']} "
          f"(IoU {result['obstacle_at_chosen']['iou']:.3f}), region threshold {result['region_threshold']} "
          f"(precision {result['region_at_chosen']['precision']:.3f}, recall {result['region_at_chosen']['recall']:.3f}; "
          f"{result['region_rule']}); {len(ds)} {args.split} samples of {args.data}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Decision thresholds chosen on a validation split, after training (``calibrate: true``).

The network's raw probabilities are thresholded at 0.5 downstream (metrics, costmaps, the
viewer), but 0.5 is rarely the best cut for a rare class trained with weighted BCE + Dice. So
after a stage trains, the exported best-val model is run over the val subset and
1. ``obstacle_logit_offset`` is set so that p = 0.5 falls on the obstacle logit with the highest
   IoU over the peer-revealed cells (the predictor adds it before the sigmoid);
2. the fill rule (``models.ensemble.fill_mask``): cells whose region probability exceeds
   ``region_threshold`` are filled, and so are confident obstacles (obstacle probability
   >= ``obstacle_fill_prob``) whose region probability exceeds the lower ``obstacle_region_threshold``
   (1.0 = off). Obstacles stand off the peer's path, where the region head is least sure, so a
   region cut alone leaves most of them out. Of every setting (joint part off included) that keeps
   region precision >= ``min_region_precision`` (0.86: the acceptance targets' floor 0.85 plus about
   the CI half-width on 40 environments), the one closest to meeting the region-recall and
   obstacle-IoU targets wins: the highest min(region recall / 0.65, obstacle IoU over the filled
   cells / 0.40), by the benchmark's definitions; when none reaches the floor, the region cut with
   the highest F1 alone.
IoU, precision and recall are means over samples by default (``averaging='per_sample'``), because
the benchmark and the acceptance targets average per environment: pooled counts weigh the large maps
of long runs and pick a cut that suits them, not the typical map. Pooled figures stay in the sweep.
Everything is evaluated on whole maps with the deployed rule; the sweep is written beside the
run's metrics and the chosen values into the model's ensemble.json. Nothing here sees the test split.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import DataLoader

from ctramp_inference.models.ensemble import EnsembleConfig, MapCompletionEnsemble, fill_mask
from ctramp_inference.training.datasets import evenly_spaced_subset
from ctramp_inference.training.steps import ensemble_inputs

MAX_SAMPLES = 2000                       # whole 128 x 128 maps kept in memory (~0.2 GB)
OBSTACLE_GRID = np.round(np.arange(0.1, 0.91, 0.05), 2)
REGION_GRID = np.round(np.arange(0.05, 0.96, 0.05), 2)
FILL_PROB_GRID = (0.5, 0.6, 0.7, 0.8)
FILL_REGION_GRID = (0.5, 0.45, 0.4, 0.35, 0.3, 0.25, 0.2, 0.15, 0.1)
FILL_THRESHOLD_MIN = 0.3                 # region thresholds below this fill too much to be worth a sweep
# What the fill rule aims at (acceptance targets, docs/targets.md, per environment): the chosen one is
# the setting closest to meeting both, max of min(recall / 0.65, IoU / 0.40), at the precision floor.
TARGET_REGION_RECALL = 0.65
TARGET_OBSTACLE_IOU = 0.40
AVERAGING = ("per_sample", "pooled")
DEFAULT_MIN_REGION_PRECISION = 0.86      # the targets' 0.85 floor + 0.01, about the half-width of the
                                         # 95% CI of the per-environment mean precision on 40 envs


@torch.no_grad()
def collect_maps(model: MapCompletionEnsemble, ds, device: torch.device, batch_size: int) -> dict[str, np.ndarray]:
    """(N, S, S) per sample: raw obstacle logit and region probability, unknown input, peer-revealed
    region (unknown & target known) and ground-truth obstacles."""
    cols: dict[str, list] = {k: [] for k in ("obstacle_logit", "region_prob", "unknown", "region", "gt_obstacle")}
    model.eval()
    for batch in DataLoader(ds, batch_size=batch_size, shuffle=False):
        x, kwargs = ensemble_inputs(batch, model.cfg.method, device)
        out = model(x, **kwargs)
        unknown = ~torch.isfinite(batch["input_height"])
        cols["obstacle_logit"].append(out["obstacle_logit"].cpu().float())
        cols["region_prob"].append(torch.sigmoid(out["region_logit"]).cpu().float())
        cols["unknown"].append(unknown)
        cols["region"].append(unknown & torch.isfinite(batch["target_height"]))
        cols["gt_obstacle"].append(batch["gt_obstacle"] > 0.5)
    return {k: torch.cat(v).numpy() for k, v in cols.items()}


def scores(pred: np.ndarray, true: np.ndarray, within: np.ndarray) -> dict[str, float]:
    """IoU / precision / recall of ``pred`` against ``true`` over the cells ``within`` (N, S, S):
    pooled over every cell, and as means over the samples where each is defined (a sample with no
    positive cell has no recall, one with nothing predicted no precision), as the benchmark averages."""
    p, t = pred & within, true & within
    tp = (p & t).sum((1, 2)).astype(np.float64)
    fp = (p & ~t).sum((1, 2)).astype(np.float64)
    fn = (~p & t).sum((1, 2)).astype(np.float64)

    def mean(num: np.ndarray, den: np.ndarray) -> float:
        ok = den > 0
        return float(np.mean(num[ok] / den[ok])) if ok.any() else 0.0

    T, P, N = tp.sum(), fp.sum(), fn.sum()
    return {"iou": float(T / max(T + P + N, 1)), "precision": float(T / max(T + P, 1)),
            "recall": float(T / max(T + N, 1)), "mean_iou": mean(tp, tp + fp + fn),
            "mean_precision": mean(tp, tp + fp), "mean_recall": mean(tp, tp + fn)}


def choose_fill(fill_rows: list[dict], region_rows: list[dict], min_precision: float,
                key: str = "mean_") -> tuple[dict, str]:
    """The fill setting closest to both targets at the precision floor (see the module docstring);
    without one at the floor, the region cut with the highest F1, joint fill off. (row, rule)."""
    precise = [r for r in fill_rows if r[key + "region_precision"] >= min_precision]
    if precise:
        best = max(precise, key=lambda r: min(r[key + "region_recall"] / TARGET_REGION_RECALL,
                                              r[key + "obstacle_iou"] / TARGET_OBSTACLE_IOU))
        return best, (f"highest min({key}region_recall / {TARGET_REGION_RECALL:g}, {key}obstacle_iou over the "
                      f"filled cells / {TARGET_OBSTACLE_IOU:g}) with {key}region_precision >= {min_precision:g}")
    thr = max(FILL_THRESHOLD_MIN, max(region_rows, key=lambda r: r["f1"])["p"])
    best = next(r for r in fill_rows if r["region_threshold"] == thr and r["obstacle_region_threshold"] == 1.0)
    return best, (f"highest region F1, joint fill off (no setting reached {key}region_precision "
                  f">= {min_precision:g})")


def _fill_scores(m: dict[str, np.ndarray], obstacle_prob: np.ndarray, predicted_obstacle: np.ndarray,
                 region_threshold: float, fill_prob: float, fill_region: float) -> dict[str, float]:
    """Region precision / recall and obstacle IoU over the filled cells of one fill rule
    (``predicted_obstacle`` = obstacle_prob >= 0.5, computed once for the whole sweep)."""
    filled = fill_mask(~m["unknown"], obstacle_prob, m["region_prob"], region_threshold, fill_prob, fill_region)
    region = scores(filled, m["region"], m["unknown"])       # filled and region both lie in unknown
    obstacles = scores(predicted_obstacle, m["gt_obstacle"], filled)
    return {"region_precision": region["precision"], "region_recall": region["recall"],
            "mean_region_precision": region["mean_precision"], "mean_region_recall": region["mean_recall"],
            "obstacle_iou": obstacles["iou"], "mean_obstacle_iou": obstacles["mean_iou"]}


def calibrate(model: MapCompletionEnsemble, val_ds, device: torch.device, batch_size: int,
              min_region_precision: float = DEFAULT_MIN_REGION_PRECISION, averaging: str = "per_sample",
              joint_fill: bool = True) -> dict:
    """Sweep the thresholds on ``val_ds`` (at most MAX_SAMPLES, evenly spaced); returns the chosen
    values and the sweep tables. ``joint_fill`` False keeps the region cut alone (no joint part)."""
    if averaging not in AVERAGING:
        raise ValueError(f"averaging must be one of {AVERAGING}, got {averaging!r}")
    m = collect_maps(model, evenly_spaced_subset(val_ds, MAX_SAMPLES), device, batch_size)
    key = "mean_" if averaging == "per_sample" else ""
    obstacle_rows = []
    for p in OBSTACLE_GRID:
        cut = float(np.log(p / (1 - p)))
        obstacle_rows.append({"p": float(p), "logit": cut,
                              **scores(m["obstacle_logit"] >= cut, m["gt_obstacle"], m["region"])})
    best_obs = max(obstacle_rows, key=lambda r: r[key + "iou"])
    obstacle_prob = 1.0 / (1.0 + np.exp(-np.clip(m["obstacle_logit"] - best_obs["logit"], -30.0, 30.0)))
    region_rows = []
    for p in REGION_GRID:
        sc = scores(m["region_prob"] > p, m["region"], m["unknown"])
        prec, rec = sc[key + "precision"], sc[key + "recall"]
        region_rows.append({"p": float(p), **sc, "f1": 2 * prec * rec / max(prec + rec, 1e-9)})
    predicted_obstacle = obstacle_prob >= 0.5
    fill_rows = []
    for thr in (t for t in REGION_GRID if t >= FILL_THRESHOLD_MIN):
        combos = [(0.5, 1.0)] + ([(fp, fr) for fp in FILL_PROB_GRID for fr in FILL_REGION_GRID if fr < thr]
                                 if joint_fill else [])
        for fp, fr in combos:
            fill_rows.append({"region_threshold": float(thr), "obstacle_fill_prob": fp, "obstacle_region_threshold": fr,
                              **_fill_scores(m, obstacle_prob, predicted_obstacle, float(thr), fp, fr)})
    best, rule = choose_fill(fill_rows, region_rows, min_region_precision, key)
    return {"obstacle_logit_offset": -best_obs["logit"], "region_threshold": best["region_threshold"],
            "obstacle_fill_prob": best["obstacle_fill_prob"],
            "obstacle_region_threshold": best["obstacle_region_threshold"],
            "obstacle_at_chosen": best_obs, "fill_at_chosen": best,
            "averaging": averaging, "min_region_precision": min_region_precision,
            "obstacle_rule": f"highest {key}iou over the peer-revealed cells", "fill_rule": rule,
            "obstacle_sweep": obstacle_rows, "region_sweep": region_rows, "fill_sweep": fill_rows,
            "val_cells": {"samples": int(m["unknown"].shape[0]), "obstacle": int(m["region"].sum()),
                          "region": int(m["unknown"].sum())}}


def apply_calibration(cfg: EnsembleConfig, result: dict) -> None:
    """Write the chosen thresholds into the model's config (saved with it by save_ensemble)."""
    cfg.obstacle_logit_offset = float(result["obstacle_logit_offset"])
    cfg.region_threshold = float(result["region_threshold"])
    cfg.obstacle_fill_prob = float(result["obstacle_fill_prob"])
    cfg.obstacle_region_threshold = float(result["obstacle_region_threshold"])


def summary(result: dict) -> str:
    """One line naming the chosen thresholds, their scores and the rule (CLI and training log)."""
    o, f = result["obstacle_at_chosen"], result["fill_at_chosen"]
    return (f"obstacle p=0.5 at raw p={o['p']} (IoU over the region {o['iou']:.3f} pooled, {o['mean_iou']:.3f} "
            f"per sample); region threshold {result['region_threshold']}; obstacles "
            f"filled at p >= {f['obstacle_fill_prob']} above region p {f['obstacle_region_threshold']} "
            f"(per sample: region precision {f['mean_region_precision']:.3f}, recall {f['mean_region_recall']:.3f}, "
            f"obstacle IoU {f['mean_obstacle_iou']:.3f} over filled cells; {result['fill_rule']})")


def main(argv: list[str] | None = None) -> int:
    """``ctramp-calibrate``: re-choose a trained model's decision thresholds on a validation split."""
    import argparse
    import json
    import sys
    from pathlib import Path

    from ctramp_inference.models.bundle import load_ensemble, save_ensemble
    from ctramp_inference.models.serialization import ModelLoadError
    from ctramp_inference.training.datasets import TripletDataset

    ap = argparse.ArgumentParser(prog="ctramp-calibrate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model-dir", required=True, help="model directory; <method>/ensemble.json is rewritten")
    ap.add_argument("--method", required=True)
    ap.add_argument("--data", required=True, help="dataset directory with the calibration split")
    ap.add_argument("--split", default="val", choices=("train", "val"), help="never the test split")
    ap.add_argument("--samples", type=int, default=0, help="evenly spaced subset (0: all)")
    ap.add_argument("--min-region-precision", type=float, default=DEFAULT_MIN_REGION_PRECISION)
    ap.add_argument("--averaging", choices=AVERAGING, default="per_sample",
                    help="decide on means over samples (as the benchmark: per environment) or pooled cells")
    ap.add_argument("--no-joint-fill", action="store_true", help="fill by the region cut alone (no joint obstacle fill)")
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
    result = calibrate(model, ds, torch.device("cpu"), 32, min_region_precision=args.min_region_precision,
                       averaging=args.averaging, joint_fill=not args.no_joint_fill)
    result["data"] = {"dataset": str(args.data), "split": args.split, "samples": len(ds)}
    apply_calibration(model.cfg, result)
    save_ensemble(model, args.model_dir)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"ctramp-calibrate: {args.method}: {summary(result)}; {len(ds)} {args.split} samples of {args.data}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

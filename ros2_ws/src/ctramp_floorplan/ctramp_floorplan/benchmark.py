"""Benchmark the 2D baseline against the paper and non-learned fills (``ctramp-benchmark-2d``).

    ctramp-benchmark-2d --data data/floorplan2d --model models/baseline_2d --out results/baseline_2d

On a split's crops (default ``test``: plans never used in training) it scores the model, the
nearest fill and the Telea fill of the same target masks: cell accuracy and free / obstacle
precision and recall (metrics.py; ``target`` and ``unknown`` scorings), a 95% bootstrap CI over
plans, and prediction time (CPU, per batch of 32 and per single crop). It writes report.md,
metrics.json, sample_crops.png and confusion_matrix.png to --out. It refuses to run when the
split's plans overlap the model's training plans.

Obstacle recall is compared at equal precision too (pr_curve.py): pr_curve.png is the network's
precision-recall curve over the split's target masks with the fills' operating points marked, and
the ``model_eq_<fill>`` rows read the network at the threshold where its precision on the
``--calibrate-split`` (val) crops matches that fill's, so no threshold is chosen on test.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ctramp_floorplan.baselines import BASELINES, fill
from ctramp_floorplan.crops import score_masks
from ctramp_floorplan.dataset import load_manifest, load_split
from ctramp_floorplan.metrics import bootstrap_ci, confusion, summarize
from ctramp_floorplan.model import load_model, predict_obstacle_prob
from ctramp_floorplan.pr_curve import (THRESHOLDS, at_precision, average_precision, f1_scores, pr_counts,
                                       precision_recall)
from ctramp_floorplan.report import PAPER, equal_precision_verdict, plot_confusions, plot_pr, plot_samples, write_report
from ctramp_floorplan.sysinfo import cpu_model

SCORINGS = ("target", "unknown")


def _leakage(manifest: dict, split: str, meta: dict) -> str:
    """'' if the evaluated plans are disjoint from the model's training plans, else the problem."""
    trained = meta.get("provenance", {}).get("train_plans")
    mine = manifest["splits"][split].get("plan_seeds")
    if not trained or not mine or manifest.get("source") != "generated":
        return ""
    lo, hi = max(trained[0], mine[0]), min(trained[1], mine[1])
    return f"plan seeds [{lo}, {hi}) are in both the {split} split and the training data" if lo < hi else ""


def _finite(v: np.ndarray) -> list:
    """JSON-safe: NaN (no cell predicted obstacle) as null."""
    return [round(float(x), 5) if np.isfinite(x) else None for x in v]


def calibrate(model: torch.nn.Module, codes: np.ndarray, target_cells: int, batch_size: int) -> dict:
    """Operating points chosen on validation crops, so none is tuned on the test split.

    - ``threshold``: best obstacle F1 on the unknown target cells;
    - ``equal_precision[fill]``: the most-recall threshold whose obstacle precision on the paper's
      ``target`` scoring is at least that plain fill's precision on the same crops (None if the
      network never gets that precise).
    """
    res = evaluate(model, codes, target_cells, {"model": 0.5, **{m: 0.5 for m in BASELINES}}, batch_size,
                   np.zeros(len(codes), bool))
    f1 = f1_scores(res["pr"]["unknown"])
    best = int(np.argmax(f1))
    equal = {}
    for m in BASELINES:
        fill_s = summarize(res["counts"][m]["target"])
        point = at_precision(res["pr"]["target"], fill_s["obstacle_precision"])
        equal[m] = point and {**point, "fill_precision": fill_s["obstacle_precision"],
                              "fill_recall": fill_s["obstacle_recall"]}
    return {"threshold": float(THRESHOLDS[best]), "val_obstacle_f1": float(f1[best]), "val_crops": int(codes.shape[0]),
            "val_average_precision": {s: average_precision(c) for s, c in res["pr"].items()},
            "equal_precision": equal}


def evaluate(model: torch.nn.Module, codes: np.ndarray, target_cells: int, thresholds: dict[str, float],
             batch_size: int, keep: np.ndarray) -> dict:
    """Per-crop confusion counts per method and scoring, timings, predictions for ``keep``, and
    the network's PR-curve counts per scoring (pr_curve.THRESHOLDS).

    ``thresholds`` maps each method to its obstacle threshold; a method named ``model...`` is the
    network's probability read at that threshold (so one forward pass serves every model row).
    """
    n = codes.shape[0]
    methods = tuple(thresholds)
    counts = {m: {s: np.zeros((n, 4), np.int64) for s in SCORINGS} for m in methods}
    kept = {m: {} for m in methods}
    times = {m: [] for m in methods}
    pr = {s: np.zeros((len(THRESHOLDS), 4), np.int64) for s in SCORINGS}
    for i0 in range(0, n, batch_size):
        batch = np.array(codes[i0:i0 + batch_size])  # a writable copy of the memory map
        masks = score_masks(batch, target_cells)
        t = time.perf_counter()
        p = predict_obstacle_prob(model, torch.from_numpy(batch), target_cells).numpy()
        times["model"].append((time.perf_counter() - t, len(batch)))
        for s in SCORINGS:
            pr[s] += pr_counts(p, masks["truth_obstacle"], masks[s])
        probs = {m: p for m in methods if m.startswith("model")}
        for m in BASELINES:
            t = time.perf_counter()
            probs[m] = np.stack([fill(c, m) for c in batch])
            times[m].append((time.perf_counter() - t, len(batch)))
        for m, prob in probs.items():
            pred = prob > thresholds[m]
            for s in SCORINGS:
                counts[m][s][i0:i0 + len(batch)] = confusion(pred, masks["truth_obstacle"], masks[s])
            for j in np.nonzero(keep[i0:i0 + len(batch)])[0]:
                kept[m][i0 + int(j)] = prob[j]
    return {"counts": counts, "times": times, "kept": kept, "pr": pr}


def single_crop_ms(model: torch.nn.Module, codes: np.ndarray, target_cells: int, n: int = 20) -> float:
    one = torch.from_numpy(np.array(codes[:1]))
    predict_obstacle_prob(model, one, target_cells)  # warm-up
    ts = []
    for i in range(min(n, codes.shape[0])):
        x = torch.from_numpy(np.array(codes[i:i + 1]))
        t = time.perf_counter()
        predict_obstacle_prob(model, x, target_cells)
        ts.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(ts))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-benchmark-2d", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="data directory from ctramp-generate-2d")
    ap.add_argument("--model", required=True, help="model directory (baseline_2d.safetensors + .json)")
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--split", default="test")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--samples", type=int, default=6, help="crops in sample_crops.png")
    ap.add_argument("--limit", type=int, default=None, help="at most N crops (smoke runs)")
    ap.add_argument("--bootstrap", type=int, default=1000, help="bootstrap resamples for the 95%% CIs")
    ap.add_argument("--allow-overlap", action="store_true", help="run even if plans overlap training")
    ap.add_argument("--calibrate-split", default="val",
                    help="split that chooses the val-F1 and equal-precision thresholds ('' = none); never --split")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    manifest = load_manifest(args.data)
    model, meta = load_model(args.model)
    problem = _leakage(manifest, args.split, meta)
    if problem and not args.allow_overlap:
        raise SystemExit(f"ctramp-benchmark-2d: {problem} (pass --allow-overlap to run anyway)")
    split = load_split(args.data, args.split)
    codes, plans = split["codes"][:args.limit], split["plan"][:args.limit]
    if codes.shape[-1] != meta["crop_cells"]:
        raise SystemExit(f"{args.data}: crops are {codes.shape[-1]} cells, the model takes {meta['crop_cells']}")
    if len(codes) == 0:
        raise SystemExit(f"{args.data}: split {args.split} has no crops")
    rng = np.random.default_rng(0)
    keep = np.zeros(len(codes), bool)
    keep[rng.choice(len(codes), size=min(args.samples, len(codes)), replace=False)] = True
    t0 = time.monotonic()
    thresholds = {"model": meta["threshold"]}
    calibration = None
    if args.calibrate_split:
        if args.calibrate_split == args.split:
            raise SystemExit(f"ctramp-benchmark-2d: --calibrate-split must differ from --split {args.split}")
        cal = load_split(args.data, args.calibrate_split)["codes"][:args.limit]
        calibration = {**calibrate(model, cal, meta["target_cells"], args.batch_size), "split": args.calibrate_split}
        thresholds["model_calibrated"] = calibration["threshold"]
        for m, point in calibration["equal_precision"].items():
            if point:
                thresholds[f"model_eq_{m}"] = point["threshold"]
    thresholds.update({m: 0.5 for m in BASELINES})
    res = evaluate(model, codes, meta["target_cells"], thresholds, args.batch_size, keep)
    for m in thresholds:
        if m.startswith("model"):
            res["times"][m] = res["times"]["model"]
    wall = time.monotonic() - t0
    results = {"split": args.split, "crops": len(codes), "plans": len(np.unique(plans)),
               "threshold": meta["threshold"], "leakage_check": problem or "ok: no plan in both",
               "cpu": cpu_model(), "threads": args.threads, "torch": torch.__version__,
               "model_provenance": meta.get("provenance", {}), "paper": PAPER, "thresholds": thresholds,
               "calibration": calibration, "methods": {}}
    for m, per in res["counts"].items():
        entry = {s: summarize(c) for s, c in per.items()}
        entry["ci95"] = {s: bootstrap_ci(c, plans, n_boot=args.bootstrap) for s, c in per.items()}
        full = [(t, b) for t, b in res["times"][m] if b == args.batch_size][1:] or res["times"][m]
        entry["ms_per_batch"] = 1000.0 * float(np.median([t for t, _ in full]))
        entry["ms_per_crop"] = 1000.0 * float(sum(t for t, _ in res["times"][m]) / len(codes))
        entry["confusion"] = {s: c.sum(axis=0).tolist() for s, c in per.items()}
        results["methods"][m] = entry
    results["pr_curve"] = {}
    for s, counts in res["pr"].items():
        prec, rec = precision_recall(counts)
        fills = {m: results["methods"][m][s] for m in BASELINES}
        results["pr_curve"][s] = {
            "average_precision": average_precision(counts),
            "at_fill_precision": {m: {"fill_precision": f["obstacle_precision"], "fill_recall": f["obstacle_recall"],
                                      "model": at_precision(counts, f["obstacle_precision"])} for m, f in fills.items()},
            "thresholds": THRESHOLDS.round(7).tolist(), "precision": _finite(prec), "recall": _finite(rec)}
    results["equal_precision_verdict"] = equal_precision_verdict(results) if calibration else None
    results["methods"]["model"]["ms_single_crop"] = single_crop_ms(model, codes, meta["target_cells"])
    results["batch_size"] = args.batch_size
    results["wall_s"] = round(wall, 1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    idx = np.nonzero(keep)[0]
    shown = {m: np.stack([res["kept"][m][i] for i in idx]) for m in ("model",) + BASELINES}
    plot_samples(out / "sample_crops.png", np.asarray(codes[idx]), shown, meta["target_cells"],
                 {m: thresholds[m] for m in shown})
    plot_pr(out / "pr_curve.png", results, res["pr"])
    plot_confusions(out / "confusion_matrix.png", {m: e["confusion"]["unknown"] for m, e in results["methods"].items()})
    (out / "metrics.json").write_text(json.dumps(results, indent=1) + "\n")
    write_report(out / "report.md", results, manifest, args)
    print((out / "report.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())

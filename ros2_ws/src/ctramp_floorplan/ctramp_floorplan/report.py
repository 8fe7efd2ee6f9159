"""The benchmark's report (markdown) and plots (sample crops, confusion matrices)."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ctramp_floorplan.crops import decode, target_mask
from ctramp_floorplan.grid import KNOWN_FREE, KNOWN_OBSTACLE, OBSTACLE, UNKNOWN, VOID
from ctramp_floorplan.stats import statistics_table

# Shrestha et al. (ICRA 2019) on the KTH floor plans, as anchors.md gives them.
PAPER = {"source": "Shrestha et al., ICRA 2019, KTH floor plans (anchors.md)", "accuracy": 0.925,
         "free_precision": 0.950, "free_recall": 0.963, "obstacle_precision": 0.770,
         "obstacle_recall": 0.706, "ms_per_batch": 5.0, "device": "GTX 980"}
NAMES = {"model": "baseline VAE (ours), p > 0.5", "model_calibrated": "baseline VAE (ours), val-F1 threshold",
         "nearest": "nearest fill", "telea": "OpenCV Telea fill"}
KEYS = ("accuracy", "free_precision", "free_recall", "obstacle_precision", "obstacle_recall")
TARGETS = (("accuracy", 0.925), ("obstacle_precision", 0.770), ("obstacle_recall", 0.706))
_COL = {"unknown": (0.55, 0.55, 0.55), "free": (1.0, 1.0, 1.0), "obstacle": (0.0, 0.0, 0.0),
        "void": (1.0, 0.75, 0.75), "pred_free": (0.72, 0.86, 1.0), "pred_obstacle": (0.0, 0.2, 0.8)}


def _pct(v: float) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{100 * v:.1f}%"


def _table(results: dict, scoring: str) -> str:
    head = ("| method | cell accuracy | free precision | free recall | obstacle precision | obstacle recall "
            "| ms / batch of 32 | ms / crop |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    p = PAPER
    lines.append(f"| paper (KTH, {p['device']}) | " + " | ".join(_pct(p[k]) for k in KEYS)
                 + f" | {p['ms_per_batch']:.0f} | n/a |")
    for m, e in results["methods"].items():
        s = e[scoring]
        lines.append(f"| {NAMES.get(m, m)} | " + " | ".join(_pct(s[k]) for k in KEYS)
                     + f" | {e['ms_per_batch']:.0f} | {e['ms_per_crop']:.1f} |")
    return "\n".join(lines)


def _checks(results: dict, scoring: str, name: str = "model") -> list[str]:
    model = results["methods"][name][scoring]
    out = [f"{NAMES[name]}:"]
    for key, goal in TARGETS:
        v = model[key]
        verdict = "PASS" if v >= goal else f"FAIL, short by {100 * (goal - v):.1f} points"
        out.append(f"- {key.replace('_', ' ')} >= {100 * goal:.1f}%: {_pct(v)} ({verdict})")
    rec = {m: results["methods"][m][scoring]["obstacle_recall"] for m in results["methods"]}
    others = {m: v for m, v in rec.items() if not m.startswith("model")}
    beats = all(rec[name] > v for v in others.values())
    out.append(f"- obstacle recall above nearest and Telea: {_pct(rec[name])} vs "
               + ", ".join(f"{NAMES[m]} {_pct(v)}" for m, v in others.items()) + f" ({'PASS' if beats else 'FAIL'})")
    return out


def _calibration(results: dict) -> list[str]:
    cal = results.get("calibration")
    if not cal:
        return []
    return ["## Threshold", "",
            f"The paper reads the network at p > 0.5. The second model row reads it at p > {cal['threshold']:.2f}, "
            f"the threshold of best obstacle F1 ({cal['val_obstacle_f1']:.3f}) on the unknown target cells of the "
            f"`{cal['split']}` split ({cal['val_crops']} crops, plans disjoint from train and test); chosen before "
            "the test split is read, so it is not tuned on test.", ""]


def write_report(path: Path, results: dict, manifest: dict, args: argparse.Namespace) -> None:
    split = manifest["splits"][results["split"]]
    prov = results["model_provenance"]
    mci = results["methods"]["model"]["ci95"]
    lines = [
        "# 2D baseline (Shrestha et al., ICRA 2019) on procedurally generated floor plans", "",
        f"`ctramp-benchmark-2d --data {args.data} --model {args.model} --out {args.out} --split {args.split}`", "",
        f"- Evaluated: {results['crops']} crops of the `{results['split']}` split, from {results['plans']} plans "
        f"(seeds {split.get('plan_seeds')}) not used in training. Leakage check: {results['leakage_check']}.",
        f"- Crops {manifest['config']['data']['crop_cells']}x{manifest['config']['data']['crop_cells']} cells at "
        f"{manifest['config']['generator']['resolution_m']} m, target mask {manifest['config']['data']['target_cells']}x"
        f"{manifest['config']['data']['target_cells']} centred on a frontier cluster. Obstacle if p > {results['threshold']}.",
        f"- Machine: {results['cpu']}, torch {results['torch']} on {results['threads']} CPU threads. Paper times are on a "
        f"{PAPER['device']} GPU, so the time columns do not compare.", "",
        "## Over the target masks (the paper's scoring)", "",
        "Every building cell of the 80x80 mask; cells the input observed are kept as observed by every method "
        "(they are always right).", "", _table(results, "target"), "",
        "## Over the unknown cells of the target masks (what each method actually predicts)", "",
        _table(results, "unknown"), "",
        "Baseline VAE, 95% bootstrap CI over plans: " + "; ".join(
            f"{k.replace('_', ' ')} {_pct(mci['unknown'][k][0])}-{_pct(mci['unknown'][k][1])} (unknown), "
            f"{_pct(mci['target'][k][0])}-{_pct(mci['target'][k][1])} (target)" for k in KEYS) + ".", "",
        "## Targets (issue 20: the paper's KTH figures)", "",
        *[line for scoring, title in (("target", "Target-mask scoring"), ("unknown", "Unknown-cell scoring"))
          for name in results["methods"] if name.startswith("model")
          for line in (f"{title}, " + _checks(results, scoring, name)[0], "", *_checks(results, scoring, name)[1:], "")],
        *_calibration(results),
        "## Model", "",
        f"- `{args.model}`: best-validation epoch {prov.get('best_epoch')}, {prov.get('steps')} steps, "
        f"{prov.get('train_crops')} training crops from plan seeds {prov.get('train_plans')}, seed {prov.get('seed')}, "
        f"bf16 {prov.get('bf16')}, trained on {prov.get('cpu')} ({prov.get('threads')} threads).", "",
        "## Data", "",
        "| split | plans | crops | skipped | mean exploration steps | mean coverage at the end |", "|---|---|---|---|---|---|",
    ]
    for name, s in manifest["splits"].items():
        ex = s.get("exploration", [])
        steps = np.mean([e["steps"] for e in ex]) if ex else float("nan")
        cov = np.mean([e["coverage"] for e in ex]) if ex else float("nan")
        lines.append(f"| {name} | {len(s['plans'])} | {s.get('crops', 0)} | {len(s['skipped'])} | {steps:.0f} | {cov:.2f} |")
    if manifest.get("statistics_all"):
        lines += ["", "Floor-plan statistics, all generated plans, beside KTH's published figures:", "",
                  statistics_table(manifest["statistics_all"], label="generated (ours)")]
    lines += ["", "## Plots", "", "![sample crops](sample_crops.png)", "",
              "Columns: input (grey unknown, white free, black obstacle), ground truth (pink: outside the building), "
              "then each method's fill of the target mask (light blue predicted free, blue predicted obstacle).", "",
              "![confusion matrices](confusion_matrix.png)", "",
              "Confusion matrices over the unknown target cells, rows normalised to the true class.", ""]
    path.write_text("\n".join(lines))


def _render(known: np.ndarray, truth: np.ndarray | None, pred: np.ndarray | None, region: np.ndarray) -> np.ndarray:
    img = np.empty(known.shape + (3,), np.float32)
    if truth is not None:
        for code, name in ((0, "free"), (OBSTACLE, "obstacle"), (VOID, "void")):
            img[truth == code] = _COL[name]
        return img
    for code, name in ((UNKNOWN, "unknown"), (KNOWN_FREE, "free"), (KNOWN_OBSTACLE, "obstacle")):
        img[known == code] = _COL[name]
    if pred is not None:
        fill = region & (known == UNKNOWN)
        img[fill & ~pred] = _COL["pred_free"]
        img[fill & pred] = _COL["pred_obstacle"]
    return img


def plot_samples(path: Path, codes: np.ndarray, probs: dict[str, np.ndarray], target_cells: int,
                 thresholds: dict[str, float]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    known, truth = decode(codes)
    c = codes.shape[-1]
    region = target_mask(c, target_cells)
    cols = ["input", "ground truth"] + [NAMES.get(m, m) for m in probs]
    fig, axes = plt.subplots(len(codes), len(cols), figsize=(2.2 * len(cols), 2.2 * len(codes)), squeeze=False)
    lo = (c - target_cells) / 2 - 0.5
    for i in range(len(codes)):
        panels = [_render(known[i], None, None, region), _render(known[i], truth[i], None, region)]
        panels += [_render(known[i], None, p[i] > thresholds[m], region) for m, p in probs.items()]
        for j, img in enumerate(panels):
            ax = axes[i, j]
            ax.imshow(img, interpolation="nearest")
            ax.add_patch(Rectangle((lo, lo), target_cells, target_cells, fill=False, ec="red", lw=0.8))
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(cols[j], fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_confusions(path: Path, counts: dict[str, list[int]]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(counts), figsize=(3.2 * len(counts), 3.0), squeeze=False)
    for ax, (m, (tn, fp, fn, tp)) in zip(axes[0], counts.items()):
        mat = np.array([[tn, fp], [fn, tp]], np.float64)
        norm = mat / np.maximum(mat.sum(axis=1, keepdims=True), 1.0)
        ax.imshow(norm, cmap="Blues", vmin=0.0, vmax=1.0)
        for r in range(2):
            for k in range(2):
                ax.text(k, r, f"{100 * norm[r, k]:.1f}%\n{int(mat[r, k]):,}", ha="center", va="center",
                        color="white" if norm[r, k] > 0.5 else "black", fontsize=8)
        ax.set_xticks([0, 1], ["free", "obstacle"])
        ax.set_yticks([0, 1], ["free", "obstacle"])
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
        ax.set_title(NAMES.get(m, m), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

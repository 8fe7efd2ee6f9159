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
         "model_eq_nearest": "baseline VAE (ours), val threshold at nearest's precision",
         "model_eq_telea": "baseline VAE (ours), val threshold at Telea's precision",
         "nearest": "nearest fill", "telea": "OpenCV Telea fill"}
CHECKED = ("model", "model_calibrated")  # rows checked against the paper; the model_eq_* rows face their fill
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
    s = {m: results["methods"][m][scoring] for m in results["methods"]}
    others = [m for m in s if not m.startswith("model")]
    beats = all(s[name]["obstacle_recall"] > s[m]["obstacle_recall"] for m in others)
    out.append(f"- obstacle recall above nearest and Telea, at unequal precision: {_pct(s[name]['obstacle_recall'])} "
               f"(precision {_pct(s[name]['obstacle_precision'])}) vs " + ", ".join(
                   f"{NAMES[m]} {_pct(s[m]['obstacle_recall'])} (precision {_pct(s[m]['obstacle_precision'])})"
                   for m in others) + f" ({'higher' if beats else 'not higher'}; not the verdict, see below)")
    return out


def equal_precision_verdict(results: dict) -> dict[str, bool | None]:
    """Per fill: does the network, at the val-chosen equal-precision threshold, beat it on the test
    target masks in recall without falling below its precision? None: no such threshold on val."""
    out = {}
    for fill in (m for m in results["methods"] if not m.startswith("model")):
        row = results["methods"].get(f"model_eq_{fill}")
        f = results["methods"][fill]["target"]
        out[fill] = None if row is None else bool(row["target"]["obstacle_recall"] > f["obstacle_recall"]
                                                  and row["target"]["obstacle_precision"] >= f["obstacle_precision"])
    return out


def _equal_precision(results: dict) -> list[str]:
    if not results.get("calibration"):
        return []
    verdict = equal_precision_verdict(results)
    met = all(verdict.values())
    lines = ["## Obstacle recall at equal precision: the target \"beats nearest and Telea\"", "",
             "Recall alone can be bought: calling every unknown cell obstacle gives 100% recall. The fills reach their "
             "recall at low obstacle precision, the network at p > 0.5 at high precision, so the rows above compare "
             "different operating points. The target is therefore judged where the network is at least as precise as "
             "each fill, on the paper's target-mask scoring: the network is read at the threshold of most recall whose "
             f"obstacle precision on the `{results['calibration']['split']}` crops is at least that fill's precision on "
             "the same crops. The threshold is chosen on val and applied to test unchanged; the network beats a fill if "
             "on test its recall is higher and its precision is not lower.", "",
             "| fill | fill precision | fill recall | VAE threshold (chosen on val) | VAE precision | VAE recall | result |",
             "|---|---|---|---|---|---|---|"]
    for fill, ok in verdict.items():
        f = results["methods"][fill]["target"]
        row = results["methods"].get(f"model_eq_{fill}")
        if row is None:
            lines.append(f"| {NAMES[fill]} | {_pct(f['obstacle_precision'])} | {_pct(f['obstacle_recall'])} | "
                         "none reaches its precision on val | n/a | n/a | FAIL |")
            continue
        lines.append(f"| {NAMES[fill]} | {_pct(f['obstacle_precision'])} | {_pct(f['obstacle_recall'])} | "
                     f"{results['thresholds'][f'model_eq_{fill}']:.4f} | {_pct(row['target']['obstacle_precision'])} | "
                     f"{_pct(row['target']['obstacle_recall'])} | {'PASS' if ok else 'FAIL'} |")
    lines += ["", f"**Beats nearest and Telea on obstacle recall at equal precision: {'PASS' if met else 'FAIL'}.**", "",
              "A check read off the test curve itself (pr_curve.png; this picks the threshold on test, so it only "
              "confirms the rows above): the network's most recall at precision >= each fill's test precision.", "",
              "| scoring | fill | fill precision | fill recall | VAE recall at that precision | threshold |",
              "|---|---|---|---|---|---|"]
    for scoring, curve in results.get("pr_curve", {}).items():
        for fill, a in curve["at_fill_precision"].items():
            m = a["model"]
            lines.append(f"| {scoring} | {NAMES[fill]} | {_pct(a['fill_precision'])} | {_pct(a['fill_recall'])} | "
                         + (f"{_pct(m['recall'])} (precision {_pct(m['precision'])}) | {m['threshold']:.4f} |"
                            if m else "not reached | n/a |"))
    lines += ["", "Network average precision (area under the test PR curve): " + ", ".join(
        f"{s} scoring {c['average_precision']:.3f}" for s, c in results.get("pr_curve", {}).items()) + ".", "",
        "![precision-recall curves](pr_curve.png)", ""]
    return lines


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
        "## Targets: the paper's KTH figures", "",
        *[line for scoring, title in (("target", "Target-mask scoring"), ("unknown", "Unknown-cell scoring"))
          for name in results["methods"] if name in CHECKED
          for line in (f"{title}, " + _checks(results, scoring, name)[0], "", *_checks(results, scoring, name)[1:], "")],
        *_equal_precision(results),
        *_calibration(results),
        "## Model", "",
        f"- `{args.model}`: best-validation epoch {prov.get('best_epoch')}, {prov.get('steps')} steps, "
        f"{prov.get('train_crops')} training crops from plan seeds {prov.get('train_plans')}, seed {prov.get('seed')}, "
        f"bf16 {prov.get('bf16')}, obstacle BCE weight {prov.get('obstacle_pos_weight', 1.0)}, "
        f"{prov.get('train_minutes', 'n/a')} min of training to that epoch"
        + (f" after {prov['init_from_steps']} steps of {prov['init_from']}" if prov.get("init_from") else "")
        + f", trained on {prov.get('cpu')} ({prov.get('threads')} threads).", "",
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


def plot_pr(path: Path, results: dict, pr: dict[str, np.ndarray]) -> None:
    """pr_curve.png: the network's test PR curve per scoring, every row's operating point marked."""
    from ctramp_floorplan.pr_curve import plot_pr_curves
    points = {s: {NAMES.get(m, m): (e[s]["obstacle_precision"], e[s]["obstacle_recall"])
                  for m, e in results["methods"].items()} for s in pr}
    titles = {"target": "target masks (the paper's scoring)", "unknown": "unknown cells of the target masks"}
    plot_pr_curves(path, pr, points, {s: f"{titles.get(s, s)}, {results['split']} split" for s in pr})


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

"""Obstacle precision-recall curves, and reading a curve at another method's precision.

Recall alone ranks methods unfairly: marking every unknown cell obstacle gives 100 % recall.
The nearest and Telea fills sit at 13-25 % obstacle precision, the network at p > 0.5 near 80 %,
so their recalls are only comparable at equal precision. ``pr_counts`` sums confusion counts at
every threshold of a grid (obstacle if p > t, as metrics.confusion), ``at_precision`` picks the
threshold with the most recall whose precision is still at least a given one.

The grid is evenly spaced in logit, sigmoid(-12 .. 12), because the fills' precision is close to
the obstacle base rate (~10 %), which the network reaches only at thresholds far below 0.05.
It holds 0.5 exactly, the paper's threshold.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

THRESHOLDS = 1.0 / (1.0 + np.exp(-np.linspace(-12.0, 12.0, 481)))


def pr_counts(prob: np.ndarray, truth_obstacle: np.ndarray, scored: np.ndarray,
              thresholds: np.ndarray = THRESHOLDS) -> np.ndarray:
    """(K, 4) int64 ``[tn, fp, fn, tp]`` over all ``scored`` cells, one row per threshold."""
    s = scored.astype(bool)
    p, t = np.asarray(prob)[s], truth_obstacle.astype(bool)[s]
    pos, neg = np.sort(p[t]), np.sort(p[~t])
    tp = len(pos) - np.searchsorted(pos, thresholds, side="right")  # p > threshold
    fp = len(neg) - np.searchsorted(neg, thresholds, side="right")
    return np.stack([len(neg) - fp, fp, len(pos) - tp, tp], axis=-1).astype(np.int64)


def precision_recall(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle precision and recall per row of (K, 4) counts (precision NaN where nothing is predicted)."""
    _, fp, fn, tp = (counts[:, i].astype(np.float64) for i in range(4))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(tp + fp > 0, tp / (tp + fp), np.nan), np.where(tp + fn > 0, tp / (tp + fn), np.nan)


def f1_scores(counts: np.ndarray) -> np.ndarray:
    _, fp, fn, tp = (counts[:, i].astype(np.float64) for i in range(4))
    return 2 * tp / np.maximum(2 * tp + fp + fn, 1.0)


def at_precision(counts: np.ndarray, precision: float, thresholds: np.ndarray = THRESHOLDS) -> dict | None:
    """The threshold of most recall with precision >= ``precision`` (ties: the most precise one);
    None if none reaches it."""
    prec, rec = precision_recall(counts)
    ok = np.nonzero(np.nan_to_num(prec, nan=-1.0) >= precision)[0]
    if len(ok) == 0:
        return None
    ok = ok[rec[ok] == np.nanmax(rec[ok])]
    k = int(ok[np.argmax(prec[ok])])
    return {"threshold": float(thresholds[k]), "precision": float(prec[k]), "recall": float(rec[k])}


def average_precision(counts: np.ndarray) -> float:
    """sum (R_k - R_k-1) * P_k over the grid from the highest threshold down (recall only grows)."""
    prec, rec = precision_recall(counts[::-1])
    keep = np.isfinite(prec) & np.isfinite(rec)
    r = np.concatenate([[0.0], rec[keep]])
    return float(np.sum(np.diff(r) * prec[keep]))


def plot_pr_curves(path: Path, curves: dict[str, np.ndarray], points: dict[str, dict[str, tuple[float, float]]],
                   titles: dict[str, str]) -> None:
    """One panel per scoring: the model's curve (counts (K, 4)) and named (precision, recall) points."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    markers = iter("osD^vP*X")
    style = {name: next(markers) for name in dict.fromkeys(n for pts in points.values() for n in pts)}
    fig, axes = plt.subplots(1, len(curves), figsize=(5.2 * len(curves), 6.0), squeeze=False)
    for ax, (scoring, counts) in zip(axes[0], curves.items()):
        prec, rec = precision_recall(counts)
        ax.plot(rec, prec, color="tab:blue", lw=1.5, label=f"baseline VAE (AP {average_precision(counts):.3f})")
        for name, (p, r) in points.get(scoring, {}).items():
            ax.plot([r], [p], marker=style[name], ls="none", ms=7, label=f"{name} (P {100 * p:.1f}%, R {100 * r:.1f}%)")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("obstacle recall")
        ax.set_ylabel("obstacle precision")
        ax.set_title(titles.get(scoring, scoring), fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

"""Run bookkeeping for training: seeding, device choice, the per-epoch metrics CSV and its plot."""
from __future__ import annotations

import csv
import math
import random
from pathlib import Path

import numpy as np
import torch


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def pick_device(name: str = "auto") -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class MetricsLog:
    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.rows: list[dict] = []
        if resume and path.is_file():
            with path.open() as f:
                self.rows = [dict(r) for r in csv.DictReader(f)]

    def append(self, row: dict) -> None:
        self.rows.append(row)
        keys: list[str] = []
        for r in self.rows:
            keys += [k for k in r if k not in keys]
        with self.path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(self.rows)

    def plot(self, png: Path, title: str) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        epochs = [float(r["epoch"]) for r in self.rows]
        for key in ("train_loss", "val_loss"):
            ys = [float(r[key]) if r.get(key) not in (None, "") else math.nan for r in self.rows]
            ax.plot(epochs, ys, marker="o", label=key)
        ax.set_xlabel("epoch")
        ax.set_ylabel("loss")
        ax.set_title(title)
        ax.legend()
        fig.tight_layout()
        fig.savefig(png, dpi=100)
        plt.close(fig)

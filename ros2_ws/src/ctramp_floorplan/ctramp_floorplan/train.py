"""Train the 2D baseline VAE on frontier crops (``ctramp-train-2d``).

    ctramp-train-2d --config cpu --data data/floorplan2d --out runs/baseline_2d
    ctramp-train-2d --config cpu --data data/floorplan2d --out runs/baseline_2d --resume
    ctramp-train-2d --config paper --data data/floorplan2d_paper --out runs/paper --device cuda
    ctramp-train-2d --config cpu --data data/floorplan2d --out runs/ft --init-from models/baseline_2d

Outputs under --out:
    checkpoint.pt     every epoch: model + optimizer state, epoch, step, config (tensors and plain
                      types only; read back with torch.load(weights_only=True)) for --resume
    metrics.csv/json  one row per epoch (train/val loss, val accuracy and obstacle P/R on the
                      unknown target cells); loss.png the loss curves
    model/            best-validation weights (baseline_2d.safetensors + baseline_2d.json)

The run stops at ``train.max_minutes`` (or --max-minutes) even mid-epoch; that partial epoch is
validated, saved and counted. ``train.init_from`` (or --init-from) starts from a saved model's
weights (a fine-tune; the optimizer starts fresh); its provenance carries the start model's steps
and minutes, so a fine-tune's total training time stays visible.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import random
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from ctramp_floorplan.configs import RunConfig, load_config
from ctramp_floorplan.crops import score_masks
from ctramp_floorplan.dataset import CropDataset, load_manifest
from ctramp_floorplan.metrics import confusion, summarize
from ctramp_floorplan.model import build_model, load_model, loss_targets, network_input, save_model, vae_loss
from ctramp_floorplan.sysinfo import cpu_model


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def initial_model(cfg: RunConfig) -> tuple[torch.nn.Module, dict]:
    """A fresh network, or ``train.init_from``'s weights (fine-tune) and that model's provenance."""
    model = build_model(cfg.model)
    if not cfg.train.init_from:
        return model, {}
    start, meta = load_model(cfg.train.init_from)
    if meta["model"] != asdict(cfg.model) or meta["crop_cells"] != cfg.data.crop_cells:
        raise SystemExit(f"{cfg.train.init_from}: network {meta['model']} at {meta['crop_cells']} cells differs "
                         f"from the config's {asdict(cfg.model)} at {cfg.data.crop_cells}")
    model.load_state_dict(start.state_dict())
    return model, meta.get("provenance", {})


def step_loss(model: torch.nn.Module, codes: torch.Tensor, cfg: RunConfig,
              device: torch.device) -> tuple[torch.Tensor, dict, torch.Tensor]:
    codes = codes.to(device)
    x = network_input(codes, cfg.data.target_cells)                    # (B, 4, C, C)
    truth, scored = loss_targets(codes, cfg.data.target_cells)         # (B, C, C)
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=cfg.train.bf16):
        logits, mu, logvar = model(x)                                  # (B, 1, C, C), (B, Z, h, w)
    loss, parts = vae_loss(logits, mu, logvar, truth, scored, cfg.train)
    return loss, parts, logits.detach().float().squeeze(1)


@torch.no_grad()
def validate(model: torch.nn.Module, ds: CropDataset, cfg: RunConfig, device: torch.device) -> dict:
    if len(ds) == 0:
        return {}
    model.eval()
    n, sums, counts = 0, {"val_loss": 0.0, "val_bce": 0.0}, np.zeros(4, np.int64)
    for codes in DataLoader(ds, batch_size=cfg.train.batch_size, shuffle=False):
        loss, parts, logits = step_loss(model, codes, cfg, device)
        b = codes.shape[0]
        sums["val_loss"] += float(loss) * b
        sums["val_bce"] += parts["bce"] * b
        masks = score_masks(codes.numpy(), cfg.data.target_cells)
        pred = (torch.sigmoid(logits) > cfg.train.threshold).cpu().numpy()
        counts += confusion(pred, masks["truth_obstacle"], masks["unknown"]).sum(axis=0)
        n += b
    model.train()
    m = summarize(counts)
    return {**{k: v / n for k, v in sums.items()}, "val_accuracy": m["accuracy"],
            "val_obstacle_precision": m["obstacle_precision"], "val_obstacle_recall": m["obstacle_recall"]}


def write_metrics(rows: list[dict], out_dir: Path, title: str) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with (out_dir / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out_dir / "metrics.json").write_text(json.dumps(rows, indent=1) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for key in ("train_loss", "val_loss"):
        ax.plot([r["epoch"] for r in rows], [r.get(key, math.nan) for r in rows], marker="o", label=key)
    ax.set_xlabel("epoch")
    ax.set_ylabel("bce_weight * BCE + kl_weight * KL")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "loss.png", dpi=100)
    plt.close(fig)


def train(cfg: RunConfig, data_dir: Path, out_dir: Path, device: torch.device, epochs: int | None = None,
          max_minutes: float | None = None, resume: bool = False, limit: int | None = None) -> list[dict]:
    """Train; returns the per-epoch metric rows. Exports the best-validation model to out/model."""
    seed_everything(cfg.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_cfg = cfg.train
    manifest = load_manifest(data_dir)
    train_ds = CropDataset.from_dir(data_dir, "train", augment=t_cfg.augment == "dihedral", seed=cfg.seed, limit=limit)
    val_ds = CropDataset.from_dir(data_dir, "val", limit=min(limit or t_cfg.val_max_crops, t_cfg.val_max_crops))
    if len(train_ds) == 0:
        raise SystemExit(f"{data_dir}: the train split has no crops")
    if train_ds.codes.shape[-1] != cfg.data.crop_cells:
        raise SystemExit(f"{data_dir}: crops are {train_ds.codes.shape[-1]} cells, the config wants {cfg.data.crop_cells}")
    model, start_prov = initial_model(cfg)
    model = model.to(device)
    opt_cls = torch.optim.Adam if t_cfg.optimizer == "adam" else torch.optim.AdamW
    optimizer = opt_cls(model.parameters(), lr=t_cfg.lr, weight_decay=t_cfg.weight_decay)
    gen = torch.Generator()
    loader = DataLoader(train_ds, batch_size=t_cfg.batch_size, shuffle=True, drop_last=len(train_ds) > t_cfg.batch_size,
                        generator=gen)
    n_epochs = epochs if epochs is not None else t_cfg.epochs
    budget_s = 60.0 * (max_minutes if max_minutes is not None else t_cfg.max_minutes)
    ckpt_path = out_dir / "checkpoint.pt"
    start, step, best, rows, spent_s = 0, 0, math.inf, [], 0.0
    if resume and ckpt_path.is_file():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        start, step, best, spent_s = int(ckpt["epoch"]), int(ckpt["step"]), float(ckpt["best"]), float(ckpt["spent_s"])
        rows = json.loads((out_dir / "metrics.json").read_text()) if (out_dir / "metrics.json").is_file() else []
        print(f"resumed from {ckpt_path} after epoch {start}")
    t0 = time.monotonic() - spent_s
    for epoch in range(start, n_epochs):
        model.train()
        gen.manual_seed(cfg.seed * 1000 + epoch)
        losses, bces, kls, out_of_time, ep_t0 = [], [], [], False, time.monotonic()
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{n_epochs}", leave=False, mininterval=10.0)
        for codes in bar:
            loss, parts, _ = step_loss(model, codes, cfg, device)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if t_cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), t_cfg.grad_clip)
            optimizer.step()
            step += 1
            losses.append(float(loss.detach()))
            bces.append(parts["bce"])
            kls.append(parts["kl"])
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
            if time.monotonic() - t0 > budget_s:
                out_of_time = True
                break
        bar.close()
        train_s = time.monotonic() - ep_t0
        row = {"epoch": epoch + 1, "step": step, "train_loss": float(np.mean(losses)), "train_bce": float(np.mean(bces)),
               "train_kl": float(np.mean(kls)), **validate(model, val_ds, cfg, device), "train_s": round(train_s, 1),
               "s_per_step": round(train_s / max(len(losses), 1), 3), "partial_epoch": out_of_time}
        rows.append(row)
        write_metrics(rows, out_dir, f"baseline_2d ({cfg.name})")
        score = row.get("val_loss", row["train_loss"])
        if score < best or not (out_dir / "model").is_dir():
            best = min(best, score)
            save_model(model, cfg, out_dir / "model", {
                "best_epoch": epoch + 1, "steps": step, "train_crops": len(train_ds), "val_crops": len(val_ds),
                "train_plans": manifest["splits"]["train"].get("plan_seeds"), "data_source": manifest.get("source"),
                "val_loss": row.get("val_loss"), "seed": cfg.seed, "bf16": t_cfg.bf16, "device": str(device),
                "cpu": cpu_model(), "torch": torch.__version__, "threads": torch.get_num_threads(),
                "obstacle_pos_weight": t_cfg.obstacle_pos_weight, "train_minutes": round((time.monotonic() - t0) / 60, 1),
                "init_from": t_cfg.init_from or None, "init_from_steps": start_prov.get("steps"),
                "init_from_minutes": start_prov.get("train_minutes")})
        torch.save({"model": model.state_dict(), "optimizer": optimizer.state_dict(), "epoch": epoch + 1, "step": step,
                    "best": best, "spent_s": time.monotonic() - t0, "config": cfg.to_dict()}, ckpt_path)
        print(f"epoch {epoch + 1}: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                                 for k, v in row.items() if k != "epoch"), flush=True)
        if out_of_time:
            print(f"stopped at the time budget ({budget_s / 60:.1f} min)")
            break
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ctramp-train-2d", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="cpu", help="preset name (cpu, paper) or a YAML file")
    ap.add_argument("--data", required=True, help="data directory from ctramp-generate-2d")
    ap.add_argument("--out", required=True, help="run directory")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--max-minutes", type=float, default=None)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--device", default="auto", help="auto (cuda when present), cpu, cuda")
    ap.add_argument("--limit", type=int, default=None, help="at most N crops per split (smoke runs)")
    ap.add_argument("--init-from", default=None, help="model dir to fine-tune (overrides train.init_from)")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    if args.init_from is not None:
        cfg.train.init_from = args.init_from
    torch.set_num_threads(cfg.train.num_threads)
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if args.device == "auto" else args.device)
    t0 = time.monotonic()
    print(f"ctramp-train-2d: config {cfg.name}, device {device}, out {args.out}")
    train(cfg, Path(args.data), Path(args.out), device, args.epochs, args.max_minutes, args.resume, args.limit)
    print(f"done in {(time.monotonic() - t0) / 60:.1f} min; model in {Path(args.out) / 'model'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

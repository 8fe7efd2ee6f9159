"""One training step and one validation pass per model family (CTrAMP, map-completion ensemble).

Pure functions of (model, batch, device): train.py's loop and benchmarks/bench_train_step.py
both call them, so what is profiled is what is trained.
"""
from __future__ import annotations

from dataclasses import asdict

import numpy as np
import torch
from torch.utils.data import DataLoader

from ctramp_inference.benchmark.retrieval import embed_pairs, retrieval_metrics
from ctramp_inference.models.clip import CTrAMP, CTrAMPConfig, clip_loss
from ctramp_inference.models.ensemble import EnsembleConfig, EnsembleSettings, MapCompletionEnsemble, ensemble_loss
from ctramp_inference.models.inputs import map_channels
from ctramp_inference.training.configs import PresetConfig, dataclass_from_dict
from ctramp_inference.training.datasets import PairDataset, TripletDataset
from ctramp_inference.training.distributed import gather_with_grad, unwrap

VAL_POOL = 1000


def build_ctramp(preset: PresetConfig) -> CTrAMP:
    return CTrAMP(CTrAMPConfig(trajectory=preset.trajectory, map=preset.map, map_cells=preset.map_cells,
                               size_m=preset.size_m))


def build_ensemble(preset: PresetConfig, method: str) -> MapCompletionEnsemble:
    settings = dataclass_from_dict(EnsembleSettings, {**asdict(preset.ensemble),
                                                      **preset.ensemble_overrides.get(method, {})},
                                   f"ensemble_overrides.{method}")
    cfg = EnsembleConfig(method=method, map_cells=preset.map_cells, size_m=preset.size_m,
                         trajectory=preset.trajectory if method == "vae_cl" else None, **asdict(settings))
    return MapCompletionEnsemble(cfg)


def ensemble_inputs(batch: dict, method: str, device: torch.device) -> tuple[torch.Tensor, dict]:
    """Batch -> network input (B, C_in, S, S) and the kwargs for MapCompletionEnsemble.forward."""
    if method == "fill_residual":   # built per sample by the dataset (models/prefill.py)
        return batch["prefill"].to(device), {}
    x = map_channels(batch["input_height"].to(device))
    if method == "vae_traj_raster":
        x = torch.cat([x, batch["raster"].to(device).unsqueeze(1)], dim=1)
    kwargs = {}
    if method == "vae_cl":
        kwargs = {"tokens": batch["tokens"].to(device), "attention_mask": batch["attention_mask"].to(device)}
    return x, kwargs


def _gt_height(batch: dict, device: torch.device) -> torch.Tensor | None:
    return batch["gt_height"].to(device) if "gt_height" in batch else None


# ----------------------------------------------------------------------------- step functions

def ctramp_step_loss(model: CTrAMP, batch: dict, device: torch.device, bf16: bool,
                     channels_last: bool = False) -> torch.Tensor:
    """CLIP loss of the batch; under torchrun, of the global batch: every rank's embeddings are
    gathered (with gradients), so each pair is contrasted with all W x B - 1 others, as open_clip."""
    maps = map_channels(batch["height"].to(device))
    if channels_last:  # the map encoder was converted too (run_stage)
        maps = maps.contiguous(memory_format=torch.channels_last)
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
        t, m, scale = model(batch["tokens"].to(device), batch["attention_mask"].to(device), maps)
    return clip_loss(gather_with_grad(t.float()), gather_with_grad(m.float()), scale)  # (W*B, E) each


def ensemble_step_loss(model: MapCompletionEnsemble, batch: dict, device: torch.device,
                       bf16: bool, channels_last: bool = False) -> tuple[torch.Tensor, dict]:
    cfg = unwrap(model).cfg  # model may be the DistributedDataParallel wrapper
    x, kwargs = ensemble_inputs(batch, cfg.method, device)
    if channels_last:  # the networks were converted too (run_stage); both NHWC is what is fast
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
        out = model(x, **kwargs)
    return ensemble_loss(out, batch["input_height"].to(device), batch["target_height"].to(device),
                         batch["gt_obstacle"].to(device), cfg, _gt_height(batch, device))


@torch.no_grad()
def validate_ctramp(model: CTrAMP, val_ds: PairDataset, device: torch.device, batch_size: int,
                    bf16: bool) -> dict:
    if len(val_ds) == 0:
        return {}
    idx = list(range(min(len(val_ds), VAL_POOL)))
    traj, maps = embed_pairs(model, torch.utils.data.Subset(val_ds, idx), device, batch_size, bf16)
    metrics = retrieval_metrics(traj, maps)
    # Validation loss at the training batch size, so it reads on the same scale as train_loss.
    losses = [float(clip_loss(traj[i:i + batch_size], maps[i:i + batch_size], model.logit_scale.exp().cpu()))
              for i in range(0, len(idx), batch_size) if len(idx[i:i + batch_size]) > 1]
    return {"val_loss": float(np.mean(losses)) if losses else float("nan"),
            "val_recall@1": metrics["traj_to_map"]["recall@1"],
            "val_recall@1_map_to_traj": metrics["map_to_traj"]["recall@1"],
            "val_pool": metrics["pool_size"]}


@torch.no_grad()
def validate_ensemble(model: MapCompletionEnsemble, val_ds: TripletDataset, device: torch.device,
                      batch_size: int, bf16: bool) -> dict:
    if len(val_ds) == 0:
        return {}
    model.eval()
    sums: dict[str, float] = {}
    tp = fp = fn = 0.0
    n = 0
    for batch in DataLoader(val_ds, batch_size=batch_size, shuffle=False):
        x, kwargs = ensemble_inputs(batch, model.cfg.method, device)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            out = model(x, **kwargs)
        loss, parts = ensemble_loss(out, batch["input_height"].to(device), batch["target_height"].to(device),
                                    batch["gt_obstacle"].to(device), model.cfg, _gt_height(batch, device))
        b = x.shape[0]
        for k, v in {"val_loss": float(loss), **{f"val_{k}": v for k, v in parts.items()}}.items():
            sums[k] = sums.get(k, 0.0) + v * b
        unknown = ~torch.isfinite(batch["input_height"].to(device))
        truth = unknown & torch.isfinite(batch["target_height"].to(device))
        pred = unknown & (torch.sigmoid(out["region_logit"]) > model.cfg.region_threshold)
        tp += float((pred & truth).sum())
        fp += float((pred & ~truth).sum())
        fn += float((~pred & truth).sum())
        n += b
    model.train()
    metrics = {k: v / n for k, v in sums.items()}
    metrics["val_region_precision"] = tp / max(tp + fp, 1.0)
    metrics["val_region_recall"] = tp / max(tp + fn, 1.0)
    return metrics


# ----------------------------------------------------------------------------- the loop

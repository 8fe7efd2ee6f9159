"""The Shrestha et al. baseline in 2D: the project's SkipVAE with 4 input channels, its loss, files.

Network: ``ctramp_inference.models.vae.SkipVAE`` (stride-2 convs with BatchNorm + LeakyReLU,
mu / log-variance convs, transposed-conv decoder with concatenated skips), ``in_channels=4``:
[unknown, free, obstacle, prediction mask]; one output logit per cell (obstacle).

Loss: ``bce_weight * BCE + kl_weight * KL`` with the BCE averaged over the target square's
building cells (void cells outside the plan carry no label) and the KL of vae.kl_divergence.

Files (``save_model`` / ``load_model``): ``baseline_2d.safetensors`` (state dict) and
``baseline_2d.json`` (network config, crop geometry, threshold, provenance). Nothing pickled.
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch
import torch.nn.functional as F
from ctramp_inference.models.serialization import load_json, load_weights_into, save_json, save_weights
from ctramp_inference.models.vae import SkipVAE, VAEConfig, kl_divergence

from ctramp_floorplan.configs import ModelConfig, RunConfig, TrainConfig
from ctramp_floorplan.crops import target_mask
from ctramp_floorplan.grid import KNOWN_FREE, KNOWN_OBSTACLE, OBSTACLE, UNKNOWN, VOID

WEIGHTS, META = "baseline_2d.safetensors", "baseline_2d.json"
IN_CHANNELS = ("unknown", "free", "obstacle", "prediction_mask")


def build_model(cfg: ModelConfig) -> SkipVAE:
    return SkipVAE(VAEConfig(in_channels=len(IN_CHANNELS), out_channels=1, widths=list(cfg.widths),
                             latent_channels=cfg.latent_channels, cond_dim=0,
                             latent_coords=cfg.latent_coords))


def network_input(codes: torch.Tensor, target_cells: int) -> torch.Tensor:
    """Crop codes (B, C, C) uint8 -> (B, 4, C, C) float32 [unknown, free, obstacle, mask]."""
    known = codes // 3
    b, c, _ = codes.shape
    mask = torch.from_numpy(target_mask(c, target_cells)).to(codes.device)
    return torch.stack([known == UNKNOWN, known == KNOWN_FREE, known == KNOWN_OBSTACLE,
                        mask.expand(b, -1, -1)], dim=1).float()  # (B, 4, C, C)


def loss_targets(codes: torch.Tensor, target_cells: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(obstacle truth (B, C, C) float, scored cells (B, C, C) bool: target square & building)."""
    truth = codes % 3
    c = codes.shape[-1]
    mask = torch.from_numpy(target_mask(c, target_cells)).to(codes.device)
    return (truth == OBSTACLE).float(), mask & (truth != VOID)


def vae_loss(logits: torch.Tensor, mu: torch.Tensor, logvar: torch.Tensor, truth: torch.Tensor,
             scored: torch.Tensor, cfg: TrainConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """logits (B, 1, C, C); truth, scored (B, C, C) -> (loss, {bce, kl})."""
    logits = logits.float().squeeze(1)
    weight = scored.float()
    if cfg.obstacle_pos_weight != 1.0:
        weight = weight * torch.where(truth > 0.5, cfg.obstacle_pos_weight, 1.0)
    bce_cells = F.binary_cross_entropy_with_logits(logits, truth, reduction="none")
    bce = (bce_cells * weight).sum() / weight.sum().clamp_min(1.0)
    kl = kl_divergence(mu, logvar)
    loss = cfg.bce_weight * bce + cfg.kl_weight * kl
    return loss, {"bce": float(bce.detach()), "kl": float(kl.detach())}


def save_model(model: SkipVAE, cfg: RunConfig, out_dir: str | Path, provenance: dict) -> None:
    out_dir = Path(out_dir)
    save_weights(model, out_dir / WEIGHTS)
    save_json({"format_version": 1, "model": asdict(cfg.model), "in_channels": list(IN_CHANNELS),
               "crop_cells": cfg.data.crop_cells, "target_cells": cfg.data.target_cells,
               "resolution_m": cfg.generator.resolution_m, "threshold": cfg.train.threshold,
               "config_name": cfg.name, "provenance": provenance}, out_dir / META)


def load_model(model_dir: str | Path) -> tuple[SkipVAE, dict]:
    """The model in eval mode and its metadata; ModelLoadError names the file at fault."""
    model_dir = Path(model_dir)
    meta = load_json(model_dir / META)
    model = build_model(ModelConfig(**meta["model"]))
    load_weights_into(model, model_dir / WEIGHTS)
    return model.eval(), meta


@torch.no_grad()
def predict_obstacle_prob(model: SkipVAE, codes: torch.Tensor, target_cells: int,
                          keep_observed: bool = True) -> torch.Tensor:
    """(B, C, C) uint8 codes -> (B, C, C) float obstacle probability (eval mode, z = mu).

    With ``keep_observed`` the cells the input observed keep their observed class (1 / 0).
    """
    logits, _, _ = model(network_input(codes, target_cells))
    prob = torch.sigmoid(logits.float().squeeze(1))
    if keep_observed:
        known = codes // 3
        prob = torch.where(known == KNOWN_OBSTACLE, 1.0, torch.where(known == KNOWN_FREE, 0.0, prob))
    return prob

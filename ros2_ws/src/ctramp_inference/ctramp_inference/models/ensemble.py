"""Ensemble VAE map completion (thesis 4.4.2) and its losses and post-processing.

Two SkipVAEs see the observer's partial map:
- VAE1 (obstacle VAE) predicts two logit channels: obstacle (weighted BCE, w = 3 obstacle,
  1 free) and *predicted region* — which unknown cells the peer's observations would make known
  (BCE over all unknown cells). The region head is what tells the predictor WHERE to fill.
- VAE2 (terrain VAE) predicts the terrain height (MSE over the target region's non-obstacle
  cells, in units of HEIGHT_SCALE_M), i.e. the ground beneath obstacles.

Methods (``EnsembleConfig.method``):
- ``vae``: baseline, no trajectory (it can only guess where the peer went).
- ``vae_cl``: the CTrAMP trajectory embedding (L2-normalised; frozen by default,
  ``finetune_trajectory`` to train it) is broadcast over both latents and concatenated.
- ``vae_traj_raster``: the rasterized peer trajectory is a third input channel.
- ``fill_residual`` (this project's default, not in the thesis): ONE network with four heads
  (obstacle, region, terrain residual, obstacle-top residual) over seven input channels
  (models/prefill.py: the map, a nearest-ground pre-fill, the nearest-obstacle pre-fill, the
  distance to known cells, the distance to the peer trajectory and its raster). Terrain =
  pre-fill + residual, so heights start at the classical fill and only move where the loss says;
  obstacle tops are learned (terrain + ``obstacle_height_m`` + residual), not a constant.

Losses use the target region R = unknown in input_height & known in target_height (obstacle,
terrain, against the peer's map as the thesis; with ``supervision_band_m`` > 0, R grown by that
band and against the ground truth, ``supervised_cells``), and all unknown input cells (region head).

Post-processing (numpy + OpenCV, ``combine_prediction``): obstacle probabilities are thresholded,
cleaned with cv2.findContours (blobs under ``min_blob_area_m2`` dropped, the rest filled); cells
with region probability > ``region_threshold`` (and confident obstacles above the lower
``obstacle_region_threshold``: ``fill_mask``) are filled: terrain, or terrain +
``obstacle_height_m`` on obstacle cells. Observed cells are always the input's.
Confidence: 1 for observed cells; region_prob * max(p_obs, 1 - p_obs) for filled cells; 0 else.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ctramp_common.constants import DEFAULT_PREDICTION_METHOD
from ctramp_inference.models.inputs import HEIGHT_SCALE_M
from ctramp_inference.models.prefill import FILL_RESIDUAL_CHANNELS, GROUND_FILL_CHANNEL
from ctramp_inference.models.trajectory_encoder import TrajectoryEncoder, TrajectoryEncoderConfig
from ctramp_inference.models.vae import SkipVAE, VAEConfig, fold_batchnorm, kl_divergence

METHODS = ("vae", "vae_cl", "vae_traj_raster", "fill_residual")
DEFAULT_METHOD = DEFAULT_PREDICTION_METHOD   # what the inference node, run_stack and the evaluations load
TERRAIN_LOSSES = ("mse", "l1")


@dataclass
class EnsembleSettings:
    """The fields shared by the three methods (a preset's ``ensemble:`` block)."""
    # duplicate-code: a field list; the same shape as other configs, data not logic
    widths: list[int] = field(default_factory=lambda: [16, 32, 64])
    latent_channels: int = 64
    latent_coords: bool = True
    kl_weight: float = 0.0
    obstacle_weight: float = 3.0
    region_weight: float = 1.0
    terrain_weight: float = 1.0
    obstacle_height_m: float = 0.7
    obstacle_threshold: float = 0.5
    region_threshold: float = 0.5
    min_blob_area_m2: float = 0.3
    observed_obstacle_threshold_m: float = 0.5
    finetune_trajectory: bool = False
    dice_weight: float = 0.0          # soft Dice on obstacles in the region, beside the weighted BCE
    terrain_loss: str = "mse"         # "mse" (thesis) or "l1" (the metric is an MAE)
    obstacle_top_weight: float = 0.0  # L1 on obstacle-top heights (fill_residual's 4th head)
    obstacle_logit_offset: float = 0.0  # added before the sigmoid when predicting (training/calibration.py)
    # Joint fill rule (fill_mask): an unknown cell with obstacle probability >= obstacle_fill_prob is
    # filled once its region probability exceeds obstacle_region_threshold, below region_threshold.
    # Obstacles sit off the peer's path, where the region head is least sure; 1.0 = off.
    obstacle_fill_prob: float = 0.5
    obstacle_region_threshold: float = 1.0
    # Where the obstacle, terrain and obstacle-top losses apply: 0 = the peer-revealed region, against
    # the peer's map (the thesis). > 0: also every unknown cell within this many metres of that region,
    # all against the ground truth (gt_height, gt_obstacle): the fill rule fills such cells (the far
    # side of an obstacle the peer only saw the front of), and the metrics score them against it.
    supervision_band_m: float = 0.0


@dataclass
class EnsembleConfig(EnsembleSettings):
    """EnsembleSettings plus what each training stage sets: method, map size, trajectory encoder."""
    method: str = "vae_cl"
    map_cells: int = 128
    size_m: float = 30.0
    trajectory: TrajectoryEncoderConfig | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if not (0.0 < self.obstacle_fill_prob <= 1.0 and 0.0 <= self.obstacle_region_threshold <= 1.0):
            raise ValueError("obstacle_fill_prob must be in (0, 1] and obstacle_region_threshold in [0, 1], got "
                             f"{self.obstacle_fill_prob} and {self.obstacle_region_threshold}")
        if not (math.isfinite(self.supervision_band_m) and self.supervision_band_m >= 0.0):
            raise ValueError(f"supervision_band_m must be a finite number >= 0, got {self.supervision_band_m}")
        if self.terrain_loss not in TERRAIN_LOSSES:
            raise ValueError(f"terrain_loss must be one of {TERRAIN_LOSSES}, got {self.terrain_loss!r}")
        if isinstance(self.trajectory, dict):
            self.trajectory = TrajectoryEncoderConfig(**self.trajectory)
        if self.method == "vae_cl" and self.trajectory is None:
            raise ValueError("method 'vae_cl' needs a trajectory encoder config")
        if self.method != "vae_cl":
            self.trajectory = None

    @property
    def in_channels(self) -> int:
        return {"vae_traj_raster": 3, "fill_residual": FILL_RESIDUAL_CHANNELS}.get(self.method, 2)

    @property
    def joint(self) -> bool:
        """One network with all heads (fill_residual) instead of the thesis's two VAEs."""
        return self.method == "fill_residual"

    @property
    def cond_dim(self) -> int:
        return self.trajectory.embed_dim if self.method == "vae_cl" else 0

    def vae_config(self, out_channels: int) -> VAEConfig:
        return VAEConfig(in_channels=self.in_channels, out_channels=out_channels, widths=list(self.widths),
                         latent_channels=self.latent_channels, cond_dim=self.cond_dim,
                         latent_coords=self.latent_coords)

    def to_dict(self) -> dict:
        return asdict(self)


class MapCompletionEnsemble(nn.Module):
    def __init__(self, cfg: EnsembleConfig) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.joint:  # obstacle, region logits, terrain residual, obstacle-top residual
            self.network = SkipVAE(cfg.vae_config(out_channels=4))
            nn.init.zeros_(self.network.out[-1].weight)   # start exactly at the pre-fill
            nn.init.zeros_(self.network.out[-1].bias)
        else:
            self.obstacle_vae = SkipVAE(cfg.vae_config(out_channels=2))  # obstacle, region logits
            self.terrain_vae = SkipVAE(cfg.vae_config(out_channels=1))  # terrain / HEIGHT_SCALE_M
        self.trajectory_encoder = TrajectoryEncoder(cfg.trajectory) if cfg.method == "vae_cl" else None
        if self.trajectory_encoder is not None and not cfg.finetune_trajectory:
            self.trajectory_encoder.requires_grad_(False)

    def train(self, mode: bool = True) -> "MapCompletionEnsemble":
        super().train(mode)
        if self.trajectory_encoder is not None and not self.cfg.finetune_trajectory:
            self.trajectory_encoder.eval()  # frozen: no dropout, fixed embedding
        return self

    def networks(self) -> dict[str, nn.Module]:
        """The map networks by their file stem in the model directory (models/bundle.py)."""
        if self.cfg.joint:
            return {"network": self.network}
        return {"obstacle": self.obstacle_vae, "terrain": self.terrain_vae}

    def fold_batchnorm(self) -> "MapCompletionEnsemble":
        """This ensemble with its map networks' BatchNorms folded into their convolutions
        (models/vae.fold_batchnorm): for inference only, outputs equal up to float rounding."""
        if self.cfg.joint:
            self.network = fold_batchnorm(self.network)
        else:
            self.obstacle_vae, self.terrain_vae = fold_batchnorm(self.obstacle_vae), fold_batchnorm(self.terrain_vae)
        return self

    def trajectory_embedding(self, tokens: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        with torch.set_grad_enabled(self.cfg.finetune_trajectory and torch.is_grad_enabled()):
            return F.normalize(self.trajectory_encoder(tokens, attention_mask).float(), dim=-1)  # (B, E)

    def forward(self, x: torch.Tensor, tokens: torch.Tensor | None = None,
                attention_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """x (B, in_channels, S, S) -> dict of (B, S, S) obstacle_logit, region_logit, terrain + latents."""
        cond = None
        if self.trajectory_encoder is not None:
            if tokens is None or attention_mask is None:
                raise ValueError("method 'vae_cl' needs trajectory tokens and attention mask")
            cond = self.trajectory_embedding(tokens, attention_mask)
        return self.complete(x, cond)

    def complete(self, x: torch.Tensor, cond: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The map networks alone: x and the trajectory embedding (B, E) or None -> forward's dict."""
        if self.cfg.joint:
            out, mu, lv = self.network(x, cond)
            terrain = x[:, GROUND_FILL_CHANNEL] + out[:, 2]
            top = terrain + self.cfg.obstacle_height_m / HEIGHT_SCALE_M + out[:, 3]
            return {"obstacle_logit": out[:, 0].float(), "region_logit": out[:, 1].float(),
                    "terrain": terrain.float(), "obstacle_top": top.float(), "mu": (mu,), "logvar": (lv,)}
        obs, mu1, lv1 = self.obstacle_vae(x, cond)
        ter, mu2, lv2 = self.terrain_vae(x, cond)
        return {"obstacle_logit": obs[:, 0].float(), "region_logit": obs[:, 1].float(),
                "terrain": ter[:, 0].float(), "mu": (mu1, mu2), "logvar": (lv1, lv2)}


def supervised_cells(unknown: torch.Tensor, region: torch.Tensor, gt_height: torch.Tensor | None,
                     cfg: EnsembleConfig) -> tuple[torch.Tensor, bool]:
    """(B, S, S) cells the obstacle/terrain losses cover, and whether they are scored against the
    ground truth: the peer-revealed region, or with ``supervision_band_m`` > 0 also the unknown cells
    within that distance of it (a square band: max-pooling the region)."""
    if cfg.supervision_band_m <= 0:
        return region, False
    if gt_height is None:
        raise ValueError("supervision_band_m > 0 needs the batch's gt_height")
    r = int(round(cfg.supervision_band_m / (cfg.size_m / region.shape[-1])))
    band = F.max_pool2d(region.float().unsqueeze(1), 2 * r + 1, stride=1, padding=r).squeeze(1) > 0.5
    return band & unknown & torch.isfinite(gt_height), True


def ensemble_loss(out: dict, input_height: torch.Tensor, target_height: torch.Tensor,
                  gt_obstacle: torch.Tensor, cfg: EnsembleConfig, gt_height: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, dict[str, float]]:
    """Total loss and its parts. Heights (B, S, S) [m] NaN unknown; gt_obstacle (B, S, S) {0, 1};
    gt_height (the full ground truth) is needed when ``cfg.supervision_band_m`` > 0."""
    unknown = ~torch.isfinite(input_height)
    target_known = torch.isfinite(target_height)
    region = unknown & target_known  # (B, S, S) cells the peer revealed
    cells, use_gt = supervised_cells(unknown, region, gt_height, cfg)
    heights = gt_height if use_gt else target_height
    obstacle = gt_obstacle.float()
    w = torch.where(obstacle > 0.5, cfg.obstacle_weight, 1.0) * cells.float()
    bce = F.binary_cross_entropy_with_logits(out["obstacle_logit"], obstacle, reduction="none")
    obstacle_loss = (w * bce).sum() / w.sum().clamp_min(1.0)
    parts: dict[str, float] = {"obstacle_wbce": float(obstacle_loss.detach())}
    if cfg.dice_weight > 0:
        dice = soft_dice_loss(torch.sigmoid(out["obstacle_logit"]), obstacle, cells)
        parts["obstacle_dice"] = float(dice.detach())
        obstacle_loss = obstacle_loss + cfg.dice_weight * dice
    terrain_cells = (cells & (obstacle < 0.5)).float()
    target_scaled = torch.nan_to_num(heights.float(), nan=0.0) / HEIGHT_SCALE_M
    err = out["terrain"] - target_scaled
    per_cell = err.abs() if cfg.terrain_loss == "l1" else err.pow(2)
    terrain_loss = (per_cell * terrain_cells).sum() / terrain_cells.sum().clamp_min(1.0)
    top_loss = torch.zeros((), device=terrain_loss.device)
    if cfg.obstacle_top_weight > 0 and "obstacle_top" in out:
        top_cells = (cells & (obstacle > 0.5)).float()
        top_loss = ((out["obstacle_top"] - target_scaled).abs() * top_cells).sum() / top_cells.sum().clamp_min(1.0)
        parts["obstacle_top_l1"] = float(top_loss.detach())
    region_bce = F.binary_cross_entropy_with_logits(out["region_logit"], target_known.float(), reduction="none")
    region_loss = (region_bce * unknown.float()).sum() / unknown.float().sum().clamp_min(1.0)
    kl = sum(kl_divergence(m, lv) for m, lv in zip(out["mu"], out["logvar"]))
    total = (obstacle_loss + cfg.terrain_weight * terrain_loss + cfg.region_weight * region_loss
             + cfg.kl_weight * kl + cfg.obstacle_top_weight * top_loss)
    parts.update({f"terrain_{cfg.terrain_loss}": float(terrain_loss.detach()),
                  "region_bce": float(region_loss.detach()), "kl": float(kl.detach())})
    return total, parts


def soft_dice_loss(prob: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """1 - soft Dice of obstacles inside ``mask``, per sample, averaged over samples with any
    obstacle or predicted mass there (a rare-class loss: it does not reward predicting all-free)."""
    m = mask.float()
    inter = (prob * target * m).flatten(1).sum(1)
    denom = ((prob + target) * m).flatten(1).sum(1)
    valid = denom > 1e-3
    if not bool(valid.any()):
        return prob.sum() * 0.0
    return (1.0 - (2.0 * inter[valid] + 1.0) / (denom[valid] + 1.0)).mean()


def clean_obstacles(obstacle_prob: np.ndarray, candidate: np.ndarray, threshold: float,
                    min_area_cells: float) -> np.ndarray:
    """Threshold, then keep filled external contours of at least min_area_cells (OpenCV)."""
    binary = ((obstacle_prob > threshold) & candidate).astype(np.uint8)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cleaned = np.zeros_like(binary)
    keep = [c for c in contours if max(cv2.contourArea(c), float(len(c))) >= min_area_cells]
    if keep:
        cv2.drawContours(cleaned, keep, -1, color=1, thickness=cv2.FILLED)
    return cleaned.astype(bool) & candidate


def fill_mask(known: np.ndarray, obstacle_prob: np.ndarray, region_prob: np.ndarray, region_threshold: float,
              obstacle_fill_prob: float = 0.5, obstacle_region_threshold: float = 1.0) -> np.ndarray:
    """Cells a prediction fills: unknown and region_prob > region_threshold, or a confident obstacle
    (obstacle_prob >= obstacle_fill_prob) with region_prob > obstacle_region_threshold. Any shape."""
    fill = region_prob > region_threshold
    if obstacle_region_threshold < region_threshold:
        fill |= (obstacle_prob >= obstacle_fill_prob) & (region_prob > obstacle_region_threshold)
    return ~known & fill


def combine_prediction(height_m: np.ndarray, obstacle_prob: np.ndarray, region_prob: np.ndarray,
                       terrain_m: np.ndarray, cfg: EnsembleConfig, region_threshold: float | None = None,
                       obstacle_top_m: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All (C, C) at the output resolution -> (height, obstacle_prob, confidence, predicted_mask).

    Predicted obstacle cells get ``obstacle_top_m`` where the model learns it, else terrain +
    ``cfg.obstacle_height_m``."""
    thr = cfg.region_threshold if region_threshold is None else region_threshold
    known = np.isfinite(height_m)
    predicted = fill_mask(known, obstacle_prob, region_prob, thr, cfg.obstacle_fill_prob, cfg.obstacle_region_threshold)
    res_m = cfg.size_m / height_m.shape[0]
    obstacles = clean_obstacles(obstacle_prob, ~known, cfg.obstacle_threshold, cfg.min_blob_area_m2 / res_m ** 2)
    top = terrain_m + cfg.obstacle_height_m if obstacle_top_m is None else obstacle_top_m
    filled = np.where(obstacles, top, terrain_m)
    out_height = np.where(known, height_m, np.where(predicted, filled, np.nan)).astype(np.float32)
    observed_obstacle = np.nan_to_num(height_m, nan=0.0) > cfg.observed_obstacle_threshold_m
    out_obstacle = np.where(known, observed_obstacle.astype(np.float32), obstacle_prob).astype(np.float32)
    certainty = np.maximum(obstacle_prob, 1.0 - obstacle_prob)
    confidence = np.where(known, 1.0, np.where(predicted, region_prob * certainty, 0.0)).astype(np.float32)
    return out_height, out_obstacle, np.clip(confidence, 0.0, 1.0), predicted

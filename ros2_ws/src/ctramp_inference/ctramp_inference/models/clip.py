"""CTrAMP: CLIP-style contrastive trajectory-map pretraining (thesis 4.3), model and loss.

Both encoders project to ``embed_dim``; embeddings are L2-normalised; the loss is CLIP's
symmetric InfoNCE. The temperature is learned as ``logit_scale`` = log(1 / T), initialised at
ln(1 / 0.07) = 2.659, exponentiated in forward, clamped to at most ln(100) under no_grad after
every optimizer step (``clamp_logit_scale_``) and kept out of weight decay (``param_groups``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from ctramp_inference.models.map_encoder import MapEncoder, MapEncoderConfig
from ctramp_inference.models.trajectory_encoder import TrajectoryEncoder, TrajectoryEncoderConfig

LOGIT_SCALE_INIT = math.log(1.0 / 0.07)
LOGIT_SCALE_MAX = math.log(100.0)


@dataclass
class CTrAMPConfig:
    trajectory: TrajectoryEncoderConfig = field(default_factory=TrajectoryEncoderConfig)
    map: MapEncoderConfig = field(default_factory=MapEncoderConfig)
    map_cells: int = 128
    size_m: float = 30.0

    def __post_init__(self) -> None:
        if isinstance(self.trajectory, dict):
            self.trajectory = TrajectoryEncoderConfig(**self.trajectory)
        if isinstance(self.map, dict):
            self.map = MapEncoderConfig(**self.map)
        if self.trajectory.embed_dim != self.map.embed_dim:
            raise ValueError(f"trajectory.embed_dim ({self.trajectory.embed_dim}) must equal "
                             f"map.embed_dim ({self.map.embed_dim})")

    @property
    def embed_dim(self) -> int:
        return self.trajectory.embed_dim

    def to_dict(self) -> dict:
        return asdict(self)


class CTrAMP(nn.Module):
    def __init__(self, cfg: CTrAMPConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.trajectory_encoder = TrajectoryEncoder(cfg.trajectory)
        self.map_encoder = MapEncoder(cfg.map)
        self.logit_scale = nn.Parameter(torch.tensor(LOGIT_SCALE_INIT))

    def encode_trajectory(self, tokens: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.trajectory_encoder(tokens, attention_mask).float(), dim=-1)  # (B, E)

    def encode_map(self, map_x: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.map_encoder(map_x).float(), dim=-1)  # (B, E)

    def forward(self, tokens: torch.Tensor, attention_mask: torch.Tensor,
                map_x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """-> (trajectory embeddings (B, E), map embeddings (B, E), logit scale exp())."""
        return (self.encode_trajectory(tokens, attention_mask), self.encode_map(map_x),
                self.logit_scale.exp())


def clip_loss(traj_emb: torch.Tensor, map_emb: torch.Tensor, logit_scale: torch.Tensor) -> torch.Tensor:
    """Symmetric InfoNCE over L2-normalised (B, E) embeddings; pair b matches pair b."""
    logits = logit_scale * traj_emb.float() @ map_emb.float().t()  # (B, B)
    labels = torch.arange(logits.shape[0], device=logits.device)
    return 0.5 * (F.cross_entropy(logits, labels) + F.cross_entropy(logits.t(), labels))


@torch.no_grad()
def clamp_logit_scale_(model: CTrAMP, max_value: float = LOGIT_SCALE_MAX) -> None:
    """Call after every optimizer step (CLIP): logit_scale <= ln(100)."""
    model.logit_scale.clamp_(max=max_value)


def param_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    """AdamW groups: decay for weight matrices/kernels; none for logit_scale, biases, norms, embeddings' 1-D params."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        if p.ndim < 2 or name.endswith("logit_scale"):
            no_decay.append(p)
        else:
            decay.append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]

"""Projection head shared by both CTrAMP encoders (the "simple CLIP" head)."""
from __future__ import annotations

import torch
from torch import nn


class ProjectionHead(nn.Module):
    """Linear -> GELU -> Linear with a residual, dropout and LayerNorm: features -> embed_dim."""

    def __init__(self, in_dim: int, embed_dim: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.proj = nn.Linear(in_dim, embed_dim)
        self.fc = nn.Linear(embed_dim, embed_dim)
        self.act = nn.GELU()
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(embed_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        p = self.proj(x)  # (B, E)
        return self.norm(p + self.drop(self.fc(self.act(p))))  # (B, E)

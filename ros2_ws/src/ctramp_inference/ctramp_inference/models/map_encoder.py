"""Map encoder: a ResNet (He et al. 2016) written here, over the 2 map channels of
``ctramp_inference.models.inputs.map_channels`` (height / 1.0 m with unknown = 0, known mask).

Depth 18 / 34 use BasicBlock, 50 uses Bottleneck (expansion 4); ``base_width`` scales every
stage (64 is the standard ResNet). Global average pool -> projection head -> ``embed_dim``.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ctramp_inference.models.projection import ProjectionHead

_LAYOUTS = {18: ("basic", (2, 2, 2, 2)), 34: ("basic", (3, 4, 6, 3)), 50: ("bottleneck", (3, 4, 6, 3))}


@dataclass
class MapEncoderConfig:
    # duplicate-code: a field list; the same shape as other configs, data not logic
    depth: int = 18
    base_width: int = 32
    in_channels: int = 2
    embed_dim: int = 128
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.depth not in _LAYOUTS:
            raise ValueError(f"map encoder depth must be one of {sorted(_LAYOUTS)}, got {self.depth}")


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, in_ch: int, width: int, stride: int) -> None:
        super().__init__()
        out_ch = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(in_ch, width, 3, stride, 1, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True),
            nn.Conv2d(width, out_ch, 3, 1, 1, bias=False), nn.BatchNorm2d(out_ch))
        self.short = _shortcut(in_ch, out_ch, stride)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.body(x) + self.short(x))


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, in_ch: int, width: int, stride: int) -> None:
        super().__init__()
        out_ch = width * self.expansion
        self.body = nn.Sequential(
            nn.Conv2d(in_ch, width, 1, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True),
            nn.Conv2d(width, width, 3, stride, 1, bias=False), nn.BatchNorm2d(width), nn.ReLU(inplace=True),
            nn.Conv2d(width, out_ch, 1, bias=False), nn.BatchNorm2d(out_ch))
        self.short = _shortcut(in_ch, out_ch, stride)
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.body(x) + self.short(x))


def _shortcut(in_ch: int, out_ch: int, stride: int) -> nn.Module:
    if stride == 1 and in_ch == out_ch:
        return nn.Identity()
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), nn.BatchNorm2d(out_ch))


class MapEncoder(nn.Module):
    def __init__(self, cfg: MapEncoderConfig) -> None:
        super().__init__()
        self.cfg = cfg
        kind, counts = _LAYOUTS[cfg.depth]
        block = BasicBlock if kind == "basic" else Bottleneck
        w = cfg.base_width
        self.stem = nn.Sequential(
            nn.Conv2d(cfg.in_channels, w, 7, 2, 3, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1))
        stages, in_ch = [], w
        for s, n in enumerate(counts):
            width = w * 2 ** s
            for b in range(n):
                stages.append(block(in_ch, width, 2 if (b == 0 and s > 0) else 1))
                in_ch = width * block.expansion
        self.stages = nn.Sequential(*stages)
        self.out_features = in_ch
        self.head = ProjectionHead(in_ch, cfg.embed_dim, cfg.dropout)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C_in, H, W) -> (B, F) globally average-pooled features."""
        return self.stages(self.stem(x)).mean(dim=(2, 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """-> (B, embed_dim) unnormalised embedding."""
        return self.head(self.features(x))

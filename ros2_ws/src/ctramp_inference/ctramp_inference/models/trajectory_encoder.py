"""Trajectory encoder: a small transformer encoder in the DistilBERT mould (thesis 4.3.2).

Token + learned position embeddings -> LayerNorm -> dropout -> N pre-LN blocks
(multi-head self-attention honouring the padding mask, GELU MLP) -> final LayerNorm ->
pooled -> projection head to ``embed_dim``.

Pooling is the masked mean over real tokens (SOS, cells, EOS; padding excluded). We chose it
over the SOS/[CLS] token because it needs no extra learning signal to aggregate the sequence,
which matters when training from scratch on a few thousand pairs.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ctramp_inference.models.projection import ProjectionHead
from ctramp_inference.tokenizer import PAD_ID, SEQ_LEN, VOCAB_SIZE


@dataclass
class TrajectoryEncoderConfig:
    # duplicate-code: a field list; the same shape as other configs, data not logic
    d_model: int = 128
    n_layers: int = 4
    n_heads: int = 4
    d_ff: int = 512
    dropout: float = 0.0
    embed_dim: int = 128
    vocab_size: int = VOCAB_SIZE
    max_len: int = SEQ_LEN
    pad_id: int = PAD_ID


class EncoderBlock(nn.Module):
    """Pre-LN transformer block: x + MHA(LN(x)), then x + MLP(LN(x))."""

    def __init__(self, d_model: int, n_heads: int, d_ff: int, dropout: float) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(d_model)
        self.attn = nn.MultiheadAttention(d_model, n_heads, dropout=dropout, batch_first=True)
        self.ln2 = nn.LayerNorm(d_model)
        self.mlp = nn.Sequential(nn.Linear(d_model, d_ff), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(d_ff, d_model))
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor, pad_mask: torch.Tensor) -> torch.Tensor:
        h = self.ln1(x)  # (B, T, D)
        a, _ = self.attn(h, h, h, key_padding_mask=pad_mask, need_weights=False)
        x = x + self.drop(a)
        return x + self.drop(self.mlp(self.ln2(x)))  # (B, T, D)


class TrajectoryEncoder(nn.Module):
    def __init__(self, cfg: TrajectoryEncoderConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.tok_emb = nn.Embedding(cfg.vocab_size, cfg.d_model, padding_idx=cfg.pad_id)
        self.pos_emb = nn.Embedding(cfg.max_len, cfg.d_model)
        self.emb_ln = nn.LayerNorm(cfg.d_model)
        self.emb_drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(EncoderBlock(cfg.d_model, cfg.n_heads, cfg.d_ff, cfg.dropout)
                                    for _ in range(cfg.n_layers))
        self.final_ln = nn.LayerNorm(cfg.d_model)
        self.head = ProjectionHead(cfg.d_model, cfg.embed_dim, cfg.dropout)
        self.apply(_init_weights)

    def features(self, tokens: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        """(B, T) tokens, (B, T) mask (1 real) -> (B, d_model) masked-mean pooled features."""
        # Padding is masked out everywhere, so trimming the batch to its longest real sequence
        # changes nothing but the cost (trajectories are mostly far shorter than 250 tokens).
        t = max(1, int(attention_mask.sum(dim=1).max()))
        tokens, attention_mask = tokens[:, :t], attention_mask[:, :t]
        pos = torch.arange(t, device=tokens.device)
        x = self.emb_drop(self.emb_ln(self.tok_emb(tokens) + self.pos_emb(pos)))  # (B, T, D)
        pad_mask = attention_mask == 0  # (B, T) True = ignore
        for block in self.blocks:
            x = block(x, pad_mask)
        x = self.final_ln(x)
        m = attention_mask.unsqueeze(-1).to(x.dtype)  # (B, T, 1)
        return (x * m).sum(1) / m.sum(1).clamp_min(1.0)  # (B, D)

    def forward(self, tokens: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        """-> (B, embed_dim) unnormalised embedding."""
        return self.head(self.features(tokens, attention_mask))


def _init_weights(module: nn.Module) -> None:
    if isinstance(module, nn.Linear):
        nn.init.normal_(module.weight, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Embedding):
        nn.init.normal_(module.weight, std=0.02)
        if module.padding_idx is not None:
            with torch.no_grad():
                module.weight[module.padding_idx].zero_()

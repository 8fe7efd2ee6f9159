"""Fully convolutional VAE with concatenated skip connections, after Shrestha et al. (ICRA 2019).

Encoder: three stride-2 4x4 convolutions of ``widths`` channels (32/64/128 thesis; 16/32/64 cpu),
each BatchNorm + LeakyReLU(0.2); stride-2 convolutions give mu and log-variance, so the latent is
(latent_channels, H/16, W/16) (8x8 on the 128 cpu maps, 16x16 on 256). A sampled z
(reparameterisation in training, z = mu in eval) is optionally concatenated with a condition
(the CTrAMP trajectory embedding broadcast over the latent grid, thesis 4.4.2 step 4) and with two
coordinate channels (x, y in [-1, 1]) so that a global vector can address map locations.
Decoder: stride-2 transposed convolutions mirroring the encoder; encoder level k is concatenated
onto decoder level k (level 0 = the input itself). Output: ``out_channels`` logits/values at full
resolution (no activation; the losses apply sigmoid/BCE-with-logits or MSE).

Input channels (see models/inputs.py): [height / 1.0 m with unknown = 0, known mask]
(+ rasterized peer trajectory for the ``vae_traj_raster`` variant).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval


@dataclass
class VAEConfig:
    in_channels: int = 2
    out_channels: int = 1
    widths: list[int] = field(default_factory=lambda: [16, 32, 64])
    latent_channels: int = 64
    cond_dim: int = 0
    latent_coords: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


def _down(in_ch: int, out_ch: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, 4, 2, 1, bias=False), nn.BatchNorm2d(out_ch),
                         nn.LeakyReLU(0.2, inplace=True))


def _up(in_ch: int, out_ch: int) -> nn.Sequential:
    return nn.Sequential(nn.ConvTranspose2d(in_ch, out_ch, 4, 2, 1, bias=False), nn.BatchNorm2d(out_ch),
                         nn.LeakyReLU(0.2, inplace=True))


def coord_channels(b: int, h: int, w: int, like: torch.Tensor) -> torch.Tensor:
    """(B, 2, H, W): x (column) and y (row) in [-1, 1]."""
    ys = torch.linspace(-1.0, 1.0, h, device=like.device, dtype=like.dtype)
    xs = torch.linspace(-1.0, 1.0, w, device=like.device, dtype=like.dtype)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx, gy]).unsqueeze(0).expand(b, -1, -1, -1)


class SkipVAE(nn.Module):
    def __init__(self, cfg: VAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        w = list(cfg.widths)
        chans = [cfg.in_channels] + w
        self.down = nn.ModuleList(_down(chans[k], chans[k + 1]) for k in range(len(w)))
        self.mu = nn.Conv2d(w[-1], cfg.latent_channels, 4, 2, 1)
        self.logvar = nn.Conv2d(w[-1], cfg.latent_channels, 4, 2, 1)
        dec_in = cfg.latent_channels + cfg.cond_dim + (2 if cfg.latent_coords else 0)
        ups = []
        for k in reversed(range(len(w))):  # decoder level k+1 -> k, output width w[k]
            ups.append(_up(dec_in, w[k]))
            dec_in = w[k] + chans[k + 1]  # concatenated with encoder level k+1 output
        # Last up-sampling goes from level 1 (H/2) to level 0 (H) and concatenates the input.
        self.up = nn.ModuleList(ups)
        self.final_up = _up(dec_in, w[0])
        self.out = nn.Sequential(nn.Conv2d(w[0] + cfg.in_channels, w[0], 3, 1, 1), nn.LeakyReLU(0.2, inplace=True),
                                 nn.Conv2d(w[0], cfg.out_channels, 1))

    @property
    def downsample(self) -> int:
        return 2 ** (len(self.cfg.widths) + 1)

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, C_in, H, W), cond (B, cond_dim) -> (out (B, C_out, H, W), mu, logvar (B, Z, H/16, W/16))."""
        if x.shape[-1] % self.downsample or x.shape[-2] % self.downsample:
            raise ValueError(f"map size {tuple(x.shape[-2:])} must be a multiple of {self.downsample}")
        skips = [x]
        h = x
        for layer in self.down:
            h = layer(h)
            skips.append(h)  # level k output, k = 1..n
        mu, logvar = self.mu(h), self.logvar(h)  # (B, Z, h, w)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if self.training else mu
        parts = [z]
        b, _, zh, zw = z.shape
        if self.cfg.cond_dim:
            if cond is None or cond.shape[-1] != self.cfg.cond_dim:
                raise ValueError(f"this VAE needs a condition of size {self.cfg.cond_dim}")
            parts.append(cond.to(z.dtype)[:, :, None, None].expand(-1, -1, zh, zw))
        if self.cfg.latent_coords:
            parts.append(coord_channels(b, zh, zw, z))
        h = torch.cat(parts, dim=1)
        for i, layer in enumerate(self.up):
            h = torch.cat([layer(h), skips[len(self.down) - i]], dim=1)
        h = torch.cat([self.final_up(h), skips[0]], dim=1)
        return self.out(h), mu, logvar


def fold_batchnorm(vae: SkipVAE) -> SkipVAE:
    """An inference copy whose convolutions absorb the BatchNorm after them (its running statistics),
    each BatchNorm replaced by an identity: the same function in eval mode up to float rounding
    (~1e-5 in the logits), about 12 % less CPU per forward pass on the 2-core CPUs measured
    (benchmarks/bench_predictor.py). For inference only: the copy has no BatchNorm left to train."""
    folded = copy.deepcopy(vae).eval()
    for block in (*folded.down, *folded.up, folded.final_up):
        conv, bn = block[0], block[1]
        block[0] = fuse_conv_bn_eval(conv, bn, transpose=isinstance(conv, nn.ConvTranspose2d))
        block[1] = nn.Identity()
    return folded


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """Mean over batch and latent elements of KL(N(mu, sigma) || N(0, 1))."""
    mu, logvar = mu.float(), logvar.float()
    return 0.5 * torch.mean(mu.pow(2) + logvar.exp() - 1.0 - logvar)

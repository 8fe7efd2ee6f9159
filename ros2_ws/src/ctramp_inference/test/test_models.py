import math

import numpy as np
import pytest
import torch

from ctramp_inference.models.clip import (LOGIT_SCALE_INIT, CTrAMP, CTrAMPConfig, clamp_logit_scale_, clip_loss,
                                          param_groups)
from ctramp_inference.models.ensemble import (EnsembleConfig, MapCompletionEnsemble, clean_obstacles,
                                              combine_prediction, ensemble_loss)
from ctramp_inference.models.inputs import map_channels, rasterize_trajectory, resample_height
from ctramp_inference.models.map_encoder import MapEncoder, MapEncoderConfig
from ctramp_inference.models.trajectory_encoder import TrajectoryEncoder, TrajectoryEncoderConfig
from ctramp_inference.models.vae import SkipVAE, VAEConfig
from ctramp_inference.tokenizer import PAD_ID, tokenize_batch

torch.set_num_threads(2)
TRAJ = TrajectoryEncoderConfig(d_model=32, n_layers=2, n_heads=2, d_ff=64, embed_dim=16)


def _tokens(b: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    xy = np.cumsum(rng.normal(0, 1.0, size=(b, 40, 2)), axis=1) + 15.0
    t, m = tokenize_batch(xy)
    return torch.from_numpy(t), torch.from_numpy(m)


def _heights(b: int, cells: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    h = torch.rand(b, cells, cells, generator=g) * 0.3
    h[:, :, cells // 2:] = float("nan")
    return h


def test_trajectory_encoder_shape_and_padding_ignored():
    torch.manual_seed(0)
    enc = TrajectoryEncoder(TRAJ).eval()
    tokens, mask = _tokens(3)
    out = enc(tokens, mask)
    assert out.shape == (3, 16)
    garbage = tokens.clone()
    garbage[mask == 0] = 7  # content under padding must not matter
    torch.testing.assert_close(enc(garbage, mask), out)
    assert (tokens[mask == 0] == PAD_ID).all()


@pytest.mark.parametrize("depth,width", [(18, 8), (34, 4), (50, 4)])
def test_map_encoder_depths(depth, width):
    enc = MapEncoder(MapEncoderConfig(depth=depth, base_width=width, embed_dim=16)).eval()
    assert enc(map_channels(_heights(2, 64))).shape == (2, 16)
    assert enc.out_features == width * 8 * (4 if depth == 50 else 1)


def test_map_channels_nan_free():
    x = map_channels(_heights(2, 16))
    assert x.shape == (2, 2, 16, 16) and torch.isfinite(x).all()
    assert (x[:, 1, :, 8:] == 0).all() and (x[:, 0, :, 8:] == 0).all()


def test_clip_loss_and_logit_scale():
    model = CTrAMP(CTrAMPConfig(trajectory=TRAJ, map=MapEncoderConfig(base_width=8, embed_dim=16), map_cells=32))
    assert math.isclose(float(model.logit_scale.detach()), LOGIT_SCALE_INIT, rel_tol=1e-6)
    e = torch.nn.functional.normalize(torch.randn(8, 16), dim=-1)
    perfect = clip_loss(e, e, torch.tensor(100.0))
    shuffled = clip_loss(e, e.roll(1, 0), torch.tensor(100.0))
    assert perfect < 0.1 < shuffled
    with torch.no_grad():
        model.logit_scale.fill_(10.0)
    clamp_logit_scale_(model)
    assert math.isclose(float(model.logit_scale.detach()), math.log(100.0), rel_tol=1e-6)
    groups = param_groups(model, 0.1)
    assert any(p is model.logit_scale for p in groups[1]["params"]) and groups[1]["weight_decay"] == 0.0
    assert not any(p is model.logit_scale for p in groups[0]["params"])


def test_vae_shapes_and_eval_deterministic():
    vae = SkipVAE(VAEConfig(in_channels=2, out_channels=2, widths=[8, 16, 32], latent_channels=8, cond_dim=4))
    x = map_channels(_heights(2, 64))
    cond = torch.randn(2, 4)
    out, mu, logvar = vae(x, cond)
    assert out.shape == (2, 2, 64, 64) and mu.shape == logvar.shape == (2, 8, 4, 4)
    vae.eval()
    torch.testing.assert_close(vae(x, cond)[0], vae(x, cond)[0])
    with pytest.raises(ValueError):
        vae(x)  # condition required
    with pytest.raises(ValueError):
        vae(map_channels(_heights(1, 40)), cond[:1])  # not a multiple of 16


def _ensemble(method: str, cells: int = 32) -> MapCompletionEnsemble:
    cfg = EnsembleConfig(method=method, map_cells=cells, widths=[8, 8, 8], latent_channels=8,
                         trajectory=TRAJ if method == "vae_cl" else None)
    return MapCompletionEnsemble(cfg)


def _triplet_batch(b: int, cells: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    gt = torch.rand(b, cells, cells, generator=g) * 0.3
    obstacle = (torch.rand(b, cells, cells, generator=g) > 0.9).float()
    gt = gt + 0.7 * obstacle
    inp = gt.clone()
    inp[:, :, cells // 2:] = float("nan")
    tgt = gt.clone()
    tgt[:, :, 3 * cells // 4:] = float("nan")
    tokens, mask = _tokens(b, seed)
    return {"input_height": inp, "target_height": tgt, "gt_obstacle": obstacle, "tokens": tokens,
            "attention_mask": mask, "raster": torch.zeros(b, cells, cells)}


@pytest.mark.parametrize("method", ["vae", "vae_cl", "vae_traj_raster"])
def test_ensemble_forward_loss_and_frozen_encoder(method):
    from ctramp_inference.training.train import ensemble_inputs
    model = _ensemble(method)
    batch = _triplet_batch(2, 32)
    x, kwargs = ensemble_inputs(batch, method, torch.device("cpu"))
    assert x.shape[1] == (3 if method == "vae_traj_raster" else 2)
    out = model(x, **kwargs)
    for k in ("obstacle_logit", "region_logit", "terrain"):
        assert out[k].shape == (2, 32, 32)
    loss, parts = ensemble_loss(out, batch["input_height"], batch["target_height"], batch["gt_obstacle"], model.cfg)
    assert torch.isfinite(loss) and set(parts) == {"obstacle_wbce", "terrain_mse", "region_bce", "kl"}
    loss.backward()
    if method == "vae_cl":
        assert all(p.grad is None for p in model.trajectory_encoder.parameters())
        assert not model.train().trajectory_encoder.training


def test_combine_prediction_keeps_observed_and_fills_region_only():
    cfg = EnsembleConfig(method="vae", map_cells=32, size_m=30.0, min_blob_area_m2=2.0)
    c = 32
    height = np.full((c, c), np.nan, np.float32)
    height[:, :8] = 0.1
    obstacle_prob = np.zeros((c, c), np.float32)
    obstacle_prob[10:16, 10:16] = 0.9  # a real blob (36 cells ~ 31 m^2)
    obstacle_prob[25, 25] = 0.9        # a speck below min_blob_area_m2
    region = np.zeros((c, c), np.float32)
    region[:, 8:20] = 0.8
    region[20:, 20:] = 0.8
    terrain = np.full((c, c), 0.2, np.float32)
    h, obs, conf, mask = combine_prediction(height, obstacle_prob, region, terrain, cfg)
    np.testing.assert_array_equal(h[:, :8], height[:, :8])
    assert (conf[:, :8] == 1).all() and not mask[:, :8].any()
    assert mask[:, 8:20].all() and np.isnan(h[:10, 20:]).all() and (conf[:10, 20:] == 0).all()
    np.testing.assert_allclose(h[12, 12], 0.9, atol=1e-6)   # terrain + 0.7 on the obstacle
    np.testing.assert_allclose(h[25, 25], 0.2, atol=1e-6)   # speck removed
    assert ((conf >= 0) & (conf <= 1)).all()
    cleaned = clean_obstacles(obstacle_prob, np.ones((c, c), bool), 0.5, 4)
    assert cleaned[10:16, 10:16].all() and not cleaned[25, 25]


def test_raster_and_resample():
    r = rasterize_trajectory(np.array([[0.5, 0.5], [29.5, 0.5], [np.nan, 1.0]]), 30, 30.0)
    assert r[0].sum() == 30 and r[1:].sum() == 0
    h = np.full((64, 64), np.nan, np.float32)
    h[:32] = 0.25
    s = resample_height(h, 32)
    assert s.shape == (32, 32) and np.allclose(s[:16], 0.25) and np.isnan(s[16:]).all()
    assert resample_height(s, 64).shape == (64, 64)


def test_bf16_autocast_matches_fp32():
    torch.manual_seed(0)
    clip = CTrAMP(CTrAMPConfig(trajectory=TRAJ, map=MapEncoderConfig(base_width=8, embed_dim=16), map_cells=32)).eval()
    tokens, mask = _tokens(8)
    maps = map_channels(_heights(8, 32))
    with torch.no_grad():
        ref = clip_loss(*clip(tokens, mask, maps))
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = clip_loss(*clip(tokens, mask, maps))
    assert abs(float(ref) - float(low)) < 0.03 * float(ref)
    model = _ensemble("vae_cl").eval()
    batch = _triplet_batch(4, 32)
    from ctramp_inference.training.train import ensemble_inputs
    x, kwargs = ensemble_inputs(batch, "vae_cl", torch.device("cpu"))
    with torch.no_grad():
        out32 = model(x, **kwargs)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out16 = model(x, **kwargs)
    args = (batch["input_height"], batch["target_height"], batch["gt_obstacle"], model.cfg)
    l32, l16 = ensemble_loss(out32, *args)[0], ensemble_loss(out16, *args)[0]
    assert abs(float(l32) - float(l16)) < 0.03 * float(l32)
    p32, p16 = torch.sigmoid(out32["region_logit"]), torch.sigmoid(out16["region_logit"])
    assert float((p32 - p16).abs().max()) < 0.05


def test_losses_fall_on_tiny_overfit_set():
    torch.manual_seed(0)
    clip = CTrAMP(CTrAMPConfig(trajectory=TRAJ, map=MapEncoderConfig(base_width=8, embed_dim=16), map_cells=32))
    opt = torch.optim.AdamW(param_groups(clip, 0.0), lr=2e-3)
    tokens, mask = _tokens(8)
    g = torch.Generator().manual_seed(1)
    maps = map_channels(torch.rand(8, 32, 32, generator=g))
    losses = []
    for _ in range(40):
        loss = clip_loss(*clip(tokens, mask, maps))
        opt.zero_grad()
        loss.backward()
        opt.step()
        clamp_logit_scale_(clip)
        losses.append(float(loss.detach()))
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])

    model = _ensemble("vae_traj_raster")
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    batch = _triplet_batch(4, 32)
    from ctramp_inference.training.train import ensemble_inputs
    x, kwargs = ensemble_inputs(batch, "vae_traj_raster", torch.device("cpu"))
    losses = []
    for _ in range(40):
        loss, _ = ensemble_loss(model(x, **kwargs), batch["input_height"], batch["target_height"],
                                batch["gt_obstacle"], model.cfg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])

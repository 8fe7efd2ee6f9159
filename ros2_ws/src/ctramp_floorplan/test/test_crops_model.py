import numpy as np
import pytest
import torch
from ctramp_floorplan.configs import TrainConfig, config_from_dict, load_config, tiny_config
from ctramp_floorplan.crops import decode, encode, score_masks, target_mask
from ctramp_floorplan.dataset import dihedral
from ctramp_floorplan.grid import FREE, KNOWN_FREE, KNOWN_OBSTACLE, OBSTACLE, UNKNOWN, VOID, crop_with_fill
from ctramp_floorplan.metrics import confusion, summarize
from ctramp_floorplan.model import build_model, load_model, loss_targets, network_input, save_model, vae_loss
from ctramp_inference.models.serialization import ModelLoadError

torch.set_num_threads(2)


def test_crop_window_pads_with_fill_and_target_is_centred():
    a = np.arange(100, dtype=np.uint8).reshape(10, 10)
    c = crop_with_fill(a, (0, 0), 6, 255)
    assert c.shape == (6, 6) and (c[:3] == 255).all() and c[3, 3] == a[0, 0]
    m = target_mask(256, 80)
    assert m.sum() == 6400 and m[88, 88] and m[167, 167] and not m[87, 128] and not m[128, 168]


def test_codes_round_trip_and_channels():
    rng = np.random.default_rng(0)
    known = rng.integers(0, 3, (2, 32, 32)).astype(np.uint8)
    truth = rng.integers(0, 3, (2, 32, 32)).astype(np.uint8)
    codes = encode(known, truth)
    k2, t2 = decode(codes)
    np.testing.assert_array_equal(k2, known)
    np.testing.assert_array_equal(t2, truth)
    x = network_input(torch.from_numpy(codes), 8)
    assert x.shape == (2, 4, 32, 32)
    np.testing.assert_array_equal(x[:, 0].numpy(), known == UNKNOWN)
    np.testing.assert_array_equal(x[:, 1].numpy(), known == KNOWN_FREE)
    np.testing.assert_array_equal(x[:, 2].numpy(), known == KNOWN_OBSTACLE)
    assert x[0, 3].sum() == 64 and x[0, 3, 16, 16] == 1
    masks = score_masks(codes, 8)
    assert not (masks["target"] & (truth == VOID)).any() and (masks["unknown"] <= masks["target"]).all()
    assert dihedral(codes[0], 5).shape == (32, 32)


def test_model_has_four_inputs_and_a_16x16x20_latent_at_256():
    model = build_model(load_config("cpu").model).eval()
    out, mu, logvar = model(torch.zeros(1, 4, 256, 256))
    assert out.shape == (1, 1, 256, 256) and mu.shape == (1, 20, 16, 16) and logvar.shape == mu.shape
    assert model.down[0][0].in_channels == 4
    paper = load_config("paper")
    assert paper.model.widths == [32, 64, 128] and paper.train.lr == 1e-3 and paper.train.weight_decay == 5e-3
    assert paper.train.bce_weight == 0.99 and paper.train.kl_weight == 0.01 and paper.train.batch_size == 32


def test_loss_is_bce_over_the_target_region_only_plus_kl_option():
    truth = np.full((1, 32, 32), FREE, np.uint8)
    truth[0, 15, :] = OBSTACLE
    truth[0, :2, :] = VOID
    codes = torch.from_numpy(encode(np.zeros_like(truth), truth))
    t, scored = loss_targets(codes, 8)
    assert scored.sum() == 64 and t[0, 15, 14] == 1
    logits = torch.zeros(1, 1, 32, 32)
    mu, logvar = torch.ones(1, 4, 2, 2), torch.zeros(1, 4, 2, 2)
    plain = TrainConfig(bce_weight=1.0, kl_weight=0.0)
    base, parts = vae_loss(logits, mu, logvar, t, scored, plain)
    assert base.item() == pytest.approx(np.log(2.0), rel=1e-5)
    logits2 = logits.clone()
    logits2[..., :10, :] = 9.0  # outside the target rows 12..19: no effect
    assert vae_loss(logits2, mu, logvar, t, scored, plain)[0].item() == pytest.approx(base.item())
    with_kl, parts = vae_loss(logits, mu, logvar, t, scored, TrainConfig(bce_weight=0.99, kl_weight=0.01))
    assert parts["kl"] == pytest.approx(0.5) and with_kl.item() == pytest.approx(0.99 * np.log(2) + 0.005, rel=1e-5)


def test_save_load_round_trip_and_corrupt_file(tmp_path):
    cfg = tiny_config()
    model = build_model(cfg.model).eval()
    save_model(model, cfg, tmp_path / "m", {"seed": 0})
    loaded, meta = load_model(tmp_path / "m")
    x = torch.rand(1, 4, 64, 64)
    torch.testing.assert_close(loaded(x)[0], model(x)[0])
    assert meta["crop_cells"] == 64 and meta["target_cells"] == 20
    (tmp_path / "m" / "baseline_2d.safetensors").write_bytes(b"junk")
    with pytest.raises(ModelLoadError, match="baseline_2d.safetensors"):
        load_model(tmp_path / "m")


def test_metrics_and_config_validation():
    pred = np.array([[[1, 0], [1, 0]]], bool)
    truth = np.array([[[1, 1], [0, 0]]], bool)
    s = summarize(confusion(pred, truth, np.ones_like(pred)))
    assert s["accuracy"] == 0.5 and s["obstacle_precision"] == 0.5 and s["obstacle_recall"] == 0.5
    with pytest.raises(ValueError, match="unknown keys"):
        config_from_dict({"train": {"lr": 1e-3, "colour": 1}})
    with pytest.raises(ValueError, match="overlap"):
        config_from_dict({"data": {"train_plans": [0, 10], "test_plans": [5, 20]}})


def test_obstacle_weighted_bce_weights_obstacle_cells():
    truth = np.full((1, 32, 32), FREE, np.uint8)
    truth[0, 15, :] = OBSTACLE  # 8 of the 64 target cells are obstacle
    t, scored = loss_targets(torch.from_numpy(encode(np.zeros_like(truth), truth)), 8)
    logits = torch.full((1, 1, 32, 32), 2.0)
    mu = logvar = torch.zeros(1, 4, 2, 2)
    bce_obstacle, bce_free = np.log1p(np.exp(-2.0)), np.log1p(np.exp(2.0))
    for w in (1.0, 3.0):
        loss, _ = vae_loss(logits, mu, logvar, t, scored, TrainConfig(bce_weight=1.0, kl_weight=0.0, obstacle_pos_weight=w))
        assert loss.item() == pytest.approx((w * 8 * bce_obstacle + 56 * bce_free) / (w * 8 + 56), rel=1e-5)
    cpu = load_config("cpu")
    assert cpu.train.obstacle_pos_weight == 3.0 and cpu.train.max_minutes <= 60.0
    assert load_config("paper").train.obstacle_pos_weight == 1.0  # the paper's plain BCE
    with pytest.raises(ValueError, match="obstacle_pos_weight"):
        config_from_dict({"train": {"obstacle_pos_weight": 0.0}})


def test_init_from_starts_from_saved_weights(tmp_path):
    from ctramp_floorplan.train import initial_model
    cfg = tiny_config()
    saved = build_model(cfg.model)
    save_model(saved, cfg, tmp_path / "m", {"steps": 7, "train_minutes": 1.5})
    assert initial_model(cfg)[1] == {}
    cfg.train.init_from = str(tmp_path / "m")
    model, prov = initial_model(cfg)
    assert prov["steps"] == 7 and model.training
    for a, b in zip(model.state_dict().values(), saved.state_dict().values()):
        torch.testing.assert_close(a, b)
    cfg.model.widths = [4, 8, 16]
    with pytest.raises(SystemExit, match="differs from the config"):
        initial_model(cfg)

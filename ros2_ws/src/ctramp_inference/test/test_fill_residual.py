"""fill_residual: pre-fill channels, a network that starts at the classical fill, losses, schedule."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import torch
import yaml

from ctramp_inference.models.bundle import load_ensemble, required_files, save_ensemble
from ctramp_inference.models.ensemble import (EnsembleConfig, MapCompletionEnsemble, ensemble_loss, soft_dice_loss,
                                              supervised_cells)
from ctramp_inference.models.prefill import (FILL_RESIDUAL_CHANNELS, nearest_known_fill, pack_prefill,
                                             prefill_channels, unpack_prefill)
from ctramp_inference.predictor import MapPredictor
from ctramp_inference.training.configs import StageTrainConfig, tiny_preset
from ctramp_inference.training.datasets import TripletDataset, write_synthetic_dataset
from ctramp_inference.training.train import _lr_at, main

torch.set_num_threads(2)


def _map() -> np.ndarray:
    h = np.full((32, 32), np.nan, np.float32)
    h[:, :10] = 0.1            # known ground on the left
    h[10:14, 8:10] = 0.9       # a known obstacle at the edge of the known area
    return h


def test_prefill_channels_nearest_ground_obstacle_and_distances():
    h = _map()
    traj = np.array([[20.0, 5.0], [20.0, 25.0]])  # x = 20 m: a vertical line at column ~21 of 32
    x = prefill_channels(h, traj, size_m=30.0)
    assert x.shape == (FILL_RESIDUAL_CHANNELS, 32, 32) and np.isfinite(x).all()
    assert np.allclose(x[0][np.isfinite(h)], h[np.isfinite(h)]) and (x[0][~np.isfinite(h)] == 0).all()
    # ground pre-fill ignores the obstacle: the unknown cells right of it get ground height, not 0.9
    assert np.allclose(x[2][:, 10:], 0.1) and np.allclose(x[2][10:14, 8:10], 0.1)
    # obstacle pre-fill: the nearest known cell of (12, 11) is the obstacle
    assert x[3][12, 11] == 1.0 and x[3][0, 11] == 0.0 and x[3][12, 5] == 0.0
    assert x[4][0, 5] == 0.0 and 0 < x[4][0, 20] < x[4][0, 30] <= 1.0   # distance to known grows
    col = int(20.0 / (30.0 / 32))
    assert x[5][16, col] < 0.05 and x[5][16, 0] > 0.5 and x[6][16, col] == 1.0
    empty = prefill_channels(np.full((32, 32), np.nan, np.float32), np.zeros((0, 2)), 30.0)
    assert np.isfinite(empty).all() and (empty[4] == 1).all() and (empty[5] == 1).all()


def test_nearest_known_fill_matches_brute_force():
    h = _map()
    fill, dist = nearest_known_fill(h)
    assert fill[0, 31] == pytest.approx(0.1) and dist[0, 31] == pytest.approx(22.0, abs=0.5)


def _cfg(**kw) -> EnsembleConfig:
    return EnsembleConfig(method="fill_residual", map_cells=32, widths=[8, 8, 8], latent_channels=8, **kw)


def test_untrained_network_predicts_exactly_the_prefill():
    model = MapCompletionEnsemble(_cfg()).eval()
    x = torch.from_numpy(prefill_channels(_map(), np.zeros((0, 2)), 30.0))[None]
    out = model(x)
    assert torch.allclose(out["terrain"], x[:, 2]) and torch.allclose(out["obstacle_top"], x[:, 2] + 0.7)
    assert torch.all(out["obstacle_logit"] == 0) and set(model.networks()) == {"network"}


def test_losses_dice_l1_and_obstacle_top():
    cfg = _cfg(dice_weight=1.0, terrain_loss="l1", obstacle_top_weight=1.0)
    model = MapCompletionEnsemble(cfg).train()
    h = _map()
    target = np.where(np.isnan(h), 0.2, h).astype(np.float32)
    obstacle = np.zeros((32, 32), np.float32)
    obstacle[20:24, 20:24] = 1
    target[obstacle > 0] = 0.95
    x = torch.from_numpy(prefill_channels(h, np.zeros((0, 2)), 30.0))[None]
    out = model(x)
    loss, parts = ensemble_loss(out, torch.from_numpy(h)[None], torch.from_numpy(target)[None],
                                torch.from_numpy(obstacle)[None], cfg)
    assert set(parts) == {"obstacle_wbce", "obstacle_dice", "terrain_l1", "obstacle_top_l1", "region_bce", "kl"}
    # terrain: the pre-fill is 0.1 on every unknown cell, the target 0.2: L1 = 0.1 at init
    assert parts["terrain_l1"] == pytest.approx(0.1, abs=1e-4)
    assert parts["obstacle_top_l1"] == pytest.approx(abs(0.1 + 0.7 - 0.95), abs=1e-4)
    loss.backward()
    assert all(p.grad is None or torch.isfinite(p.grad).all() for p in model.parameters())
    with pytest.raises(ValueError, match="terrain_loss"):
        _cfg(terrain_loss="huber")


def test_supervision_band_grows_the_region_and_scores_against_ground_truth():
    h = _map()                                  # columns 0-9 known
    target = np.full((32, 32), np.nan, np.float32)
    target[:, 10:14] = 0.2                      # the peer revealed columns 10-13
    gt = np.where(np.isnan(h), 0.3, h).astype(np.float32)
    obstacle = np.zeros((32, 32), np.float32)
    obstacle[:, 15] = 1                         # an obstacle just beyond what the peer saw
    gt[:, 15] = 1.0
    t = lambda a: torch.from_numpy(a)[None]
    unknown, region = ~torch.isfinite(t(h)), ~torch.isfinite(t(h)) & torch.isfinite(t(target))
    cells, use_gt = supervised_cells(unknown, region, t(gt), _cfg())
    assert not use_gt and torch.equal(cells, region)               # default: the thesis's region
    cfg = _cfg(supervision_band_m=2.0, obstacle_top_weight=1.0)    # 2 m = 2 cells of 0.94 m
    cells, use_gt = supervised_cells(unknown, region, t(gt), cfg)
    cols = torch.nonzero(cells[0].any(0)).flatten().tolist()
    assert use_gt and cols == list(range(10, 16))                  # region 10-13 plus 2 cells, never known cells
    x = torch.from_numpy(prefill_channels(h, np.zeros((0, 2)), 30.0))[None]
    out = MapCompletionEnsemble(cfg).train()(x)
    _, band = ensemble_loss(out, t(h), t(target), t(obstacle), cfg, t(gt))
    _, thesis = ensemble_loss(out, t(h), t(target), t(obstacle), _cfg(obstacle_top_weight=1.0))
    # heights come from the ground truth (0.3, pre-fill 0.1: L1 0.2), not the peer's map (0.2: 0.1)
    assert band["terrain_mse"] == pytest.approx(0.2 ** 2, abs=1e-4)
    assert thesis["terrain_mse"] == pytest.approx(0.1 ** 2, abs=1e-4)
    assert band["obstacle_top_l1"] > 0 and thesis["obstacle_top_l1"] == 0   # only the band reaches the obstacle
    with pytest.raises(ValueError, match="gt_height"):
        ensemble_loss(out, t(h), t(target), t(obstacle), cfg)
    with pytest.raises(ValueError, match="supervision_band_m"):
        _cfg(supervision_band_m=float("nan"))


def test_packed_prefill_round_trip_and_dataset_items(tmp_path):
    h = _map()
    traj = np.array([[20.0, 5.0], [20.0, 25.0]])
    x = prefill_channels(h, traj, size_m=30.0)
    y = unpack_prefill(h, *pack_prefill(x))
    assert y.dtype == np.float32 and y.shape == x.shape
    assert np.allclose(y, x, rtol=1e-3, atol=1e-4) and np.array_equal(y[[0, 1, 3, 6]], x[[0, 1, 3, 6]])
    write_synthetic_dataset(tmp_path, n=4, cells=32, seed=2, max_steps=60)
    exact, cached = TripletDataset(tmp_path, "train", prefill=True), TripletDataset(tmp_path, "train", prefill=True,
                                                                                     cache_prefill=True)
    traj = exact.peer_traj[1, :int(exact.peer_traj_len[1])]
    fresh = prefill_channels(exact[1]["input_height"].numpy(), traj, exact.size_m)
    assert np.array_equal(exact[1]["prefill"].numpy(), fresh)          # the shipped weights' inputs
    assert np.allclose(cached[1]["prefill"].numpy(), fresh, rtol=1e-3, atol=1e-4)
    assert cached._prefill_floats.dtype == np.float16 and exact._prefill_floats is None
    assert exact[1]["gt_height"].shape == (32, 32) and torch.isfinite(exact[1]["gt_height"]).all()


def test_soft_dice_perfect_and_empty():
    t = torch.zeros(2, 8, 8)
    t[0, 2:4, 2:4] = 1
    m = torch.ones(2, 8, 8, dtype=torch.bool)
    assert float(soft_dice_loss(t.clone(), t, m)) == pytest.approx(0.0, abs=1e-6)
    assert float(soft_dice_loss(torch.zeros(2, 8, 8), torch.zeros(2, 8, 8), m)) == 0.0  # nothing to find


def test_bundle_round_trip_and_predictor(tmp_path):
    model = MapCompletionEnsemble(_cfg())
    with torch.no_grad():
        model.network.out[-1].bias.copy_(torch.tensor([3.0, 3.0, 0.05, 0.1]))  # obstacles everywhere
    save_ensemble(model, tmp_path)
    assert sorted(p.name for p in (tmp_path / "fill_residual").iterdir()) == ["ensemble.json", "network.safetensors"]
    assert required_files("fill_residual") == ["fill_residual/ensemble.json", "fill_residual/network.safetensors"]
    pred = MapPredictor(load_ensemble(tmp_path, "fill_residual")).predict(_map(), np.array([[20.0, 5.0], [20.0, 25.0]]))
    h = _map()
    assert np.array_equal(pred.height[np.isfinite(h)], h[np.isfinite(h)])   # observed cells untouched
    filled = pred.predicted_mask
    assert filled.any() and not filled[np.isfinite(h)].any()
    # learned obstacle top: pre-fill 0.1 + residual 0.05 + 0.7 + 0.1 on obstacle cells
    assert np.allclose(pred.height[filled], 0.1 + 0.05 + 0.7 + 0.1, atol=1e-4)


def test_cosine_schedule():
    cfg = StageTrainConfig(lr=1.0, warmup_steps=10, schedule="cosine", min_lr_frac=0.1)
    assert _lr_at(0, cfg, 110) == pytest.approx(0.1) and _lr_at(9, cfg, 110) == pytest.approx(1.0)
    assert _lr_at(10, cfg, 110) == pytest.approx(1.0) and _lr_at(60, cfg, 110) == pytest.approx(0.55)
    assert _lr_at(110, cfg, 110) == pytest.approx(0.1) and _lr_at(500, cfg, 110) == pytest.approx(0.1)
    assert _lr_at(50, StageTrainConfig(lr=0.3), 110) == 0.3
    with pytest.raises(ValueError, match="schedule"):
        StageTrainConfig(schedule="step")


def test_train_fill_residual_rounds_early_stop_and_resume(tmp_path):
    data = tmp_path / "data"
    write_synthetic_dataset(data, n=10, cells=64, seed=5, max_steps=100)
    preset = tiny_preset(32).to_dict()
    preset["vae_train_overrides"] = {"fill_residual": {"val_every_steps": 1, "patience": 1, "lr": 0.0,
                                                       "max_steps": 6, "epochs": 50, "calibrate": True,
                                                       "cache_prefill": True}}
    preset["ensemble_overrides"] = {"fill_residual": {"dice_weight": 1.0, "terrain_loss": "l1",
                                                      "supervision_band_m": 1.0}}
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(preset))
    out = tmp_path / "run"
    assert main(["--config", str(cfg), "--data", str(data), "--out", str(out), "--stage", "fill_residual"]) == 0
    rows = list(csv.DictReader((out / "fill_residual" / "metrics.csv").open()))
    # lr 0: val loss never improves after the first round, so patience 1 stops at the second
    assert [int(r["step"]) for r in rows] == [1, 2] and "val_terrain_l1" in rows[0]
    assert all(math.isfinite(float(r["val_loss"])) for r in rows)
    assert (out / "models" / "fill_residual" / "network.safetensors").is_file()
    ckpt = torch.load(out / "fill_residual" / "checkpoint.pt", map_location="cpu", weights_only=True)
    assert ckpt["stopped"].startswith("early stopping") and ckpt["step"] == 2
    # calibration on val wrote its sweep and stored the chosen thresholds with the model
    cal = json.loads((out / "fill_residual" / "calibration.json").read_text())
    stored = json.loads((out / "models" / "fill_residual" / "ensemble.json").read_text())["config"]
    assert stored["region_threshold"] == cal["region_threshold"] and 0.05 <= cal["region_threshold"] <= 0.95
    assert stored["obstacle_logit_offset"] == pytest.approx(cal["obstacle_logit_offset"])
    assert {r["p"] for r in cal["obstacle_sweep"]} >= {0.5} and cal["val_cells"]["region"] > 0
    # resuming a stopped stage does nothing
    assert main(["--config", str(cfg), "--data", str(data), "--out", str(out), "--stage", "fill_residual",
                 "--resume"]) == 0
    assert len(list(csv.DictReader((out / "fill_residual" / "metrics.csv").open()))) == 2
    assert json.loads((out / "fill_residual" / "calibration.json").read_text()) == cal   # recalibrated, same


def test_fill_mask_adds_confident_obstacles_below_the_region_cut():
    from ctramp_inference.models.ensemble import fill_mask
    known = np.array([True, False, False, False, False])
    region = np.array([0.9, 0.9, 0.5, 0.5, 0.1])
    obstacle = np.array([0.9, 0.1, 0.9, 0.2, 0.9])
    assert fill_mask(known, obstacle, region, 0.6).tolist() == [False, True, False, False, False]
    assert fill_mask(known, obstacle, region, 0.6, 0.7, 0.3).tolist() == [False, True, True, False, False]
    assert fill_mask(known, obstacle, region, 0.4, 0.7, 0.6).tolist() == fill_mask(known, obstacle, region, 0.4).tolist()
    with pytest.raises(ValueError, match="obstacle_region_threshold"):
        _cfg(obstacle_region_threshold=1.5)


def test_prediction_fills_a_confident_obstacle_below_the_region_cut():
    """combine_prediction (the predictor's last step) applies the model's stored joint rule: a cell
    the region head is unsure of (0.4 < 0.6) is filled as an obstacle top when p_obstacle is 0.9."""
    from ctramp_inference.models.ensemble import combine_prediction
    h = np.full((32, 32), np.nan, np.float32)
    h[:, :8] = 0.1
    region = np.full((32, 32), 0.4, np.float32)
    region[:, 8:16] = 0.9
    obstacle = np.zeros((32, 32), np.float32)
    obstacle[20:26, 20:26] = 0.9                      # a 6 x 6 cell block (5 m2 > min_blob_area_m2)
    terrain = np.full((32, 32), 0.1, np.float32)
    off = combine_prediction(h, obstacle, region, terrain, _cfg(region_threshold=0.6))[3]
    height, _, conf, mask = combine_prediction(
        h, obstacle, region, terrain, _cfg(region_threshold=0.6, obstacle_fill_prob=0.8, obstacle_region_threshold=0.3))
    assert off[:, 8:16].all() and not off[20:26, 20:26].any()
    assert mask[20:26, 20:26].all() and (mask & ~off).sum() == 36 and not mask[:, :8].any()
    assert np.allclose(height[20:26, 20:26], 0.1 + 0.7) and np.allclose(conf[20:26, 20:26], 0.4 * 0.9)


def test_fill_rule_is_the_setting_closest_to_both_targets_at_the_precision_floor():
    from ctramp_inference.training.calibration import choose_fill

    def row(thr, fr, prec, rec, iou):
        return {"region_threshold": thr, "obstacle_fill_prob": 0.7, "obstacle_region_threshold": fr,
                "mean_region_precision": prec, "mean_region_recall": rec, "mean_obstacle_iou": iou}
    rows = [row(0.6, 1.0, 0.87, 0.62, 0.25), row(0.6, 0.4, 0.865, 0.62, 0.37),
            row(0.6, 0.2, 0.84, 0.63, 0.50), row(0.7, 0.3, 0.88, 0.55, 0.45)]
    best, rule = choose_fill(rows, [], 0.86)
    assert best is rows[1] and "0.86" in rule   # min(0.62/0.65, 0.37/0.40) = 0.925 beats 0.846 and 0.385
    region_rows = [{"p": 0.6, "f1": 0.7}, {"p": 0.7, "f1": 0.6}]
    best, rule = choose_fill(rows, region_rows, 0.95)   # none at the floor: best region F1, joint part off
    assert best is rows[0] and "off" in rule


def test_calibrate_cli_rewrites_thresholds_and_refuses_test(tmp_path):
    from ctramp_inference.training.calibration import main as calibrate_main
    data = tmp_path / "data"
    write_synthetic_dataset(data, n=10, cells=64, seed=6, max_steps=100)
    model = MapCompletionEnsemble(_cfg())
    save_ensemble(model, tmp_path / "models")
    out = tmp_path / "cal.json"
    assert calibrate_main(["--model-dir", str(tmp_path / "models"), "--method", "fill_residual", "--data", str(data),
                           "--min-region-precision", "0.0", "--out", str(out)]) == 0
    cal = json.loads(out.read_text())
    stored = json.loads((tmp_path / "models" / "fill_residual" / "ensemble.json").read_text())["config"]
    assert cal["data"]["split"] == "val" and cal["fill_sweep"] and cal["fill_at_chosen"] in cal["fill_sweep"]
    for name in ("region_threshold", "obstacle_fill_prob", "obstacle_region_threshold"):
        assert stored[name] == cal[name] == cal["fill_at_chosen"][name]
    with pytest.raises(SystemExit):   # argparse: the test split is not a choice
        calibrate_main(["--model-dir", str(tmp_path / "models"), "--method", "fill_residual", "--data", str(data),
                        "--split", "test"])
    assert calibrate_main(["--model-dir", str(tmp_path / "nothing"), "--method", "fill_residual",
                           "--data", str(data)]) == 2


@pytest.mark.slow
def test_compiled_training_exports_plain_weights(tmp_path):
    """compile: true trains through torch.compile, and the exported files load into an uncompiled model."""
    data = tmp_path / "data"
    write_synthetic_dataset(data, n=6, cells=32, seed=3, max_steps=60)
    preset = tiny_preset(32).to_dict()
    preset["vae_train_overrides"] = {"fill_residual": {"max_steps": 3, "epochs": 5, "compile": True,
                                                       "cache_prefill": True}}
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump(preset))
    out = tmp_path / "run"
    assert main(["--config", str(cfg), "--data", str(data), "--out", str(out), "--stage", "fill_residual"]) == 0
    rows = list(csv.DictReader((out / "fill_residual" / "metrics.csv").open()))
    assert rows and all(math.isfinite(float(r["train_loss"])) for r in rows)
    model = load_ensemble(out / "models", "fill_residual")          # strict load: no _orig_mod. keys
    assert not any("_orig_mod" in k for k in model.state_dict())

import csv
import json

import numpy as np
import pytest
import torch
import yaml

from ctramp_inference.training.configs import load_preset, preset_from_dict, tiny_preset
from ctramp_inference.training.datasets import PairDataset, TripletDataset, write_synthetic_dataset
from ctramp_inference.training.train import main

torch.set_num_threads(2)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    write_synthetic_dataset(d, n=14, cells=64, seed=3, max_steps=120)
    return d


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    return path


def test_synthetic_dataset_matches_format(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    assert manifest["format_version"] == 1 and manifest["map_cells"] == 64
    assert set(manifest["splits"]) == {"train", "val", "test"}
    with np.load(dataset / manifest["splits"]["train"]["triplet_shards"][0]) as z:
        n = z["input_height"].shape[0]
        assert z["input_height"].dtype == np.float16 and z["input_height"].shape == (n, 64, 64)
        assert z["gt_obstacle"].dtype == np.uint8 and z["peer_traj"].dtype == np.float32
        assert z["peer_traj_len"].dtype == np.int32 and z["rotation"].dtype == np.int8
        known_in = np.isfinite(z["input_height"])
        assert (np.isfinite(z["target_height"]) | ~known_in).all()  # target extends the input
        assert 0.0 <= float(np.nanmin(z["gt_height"])) and float(np.nanmax(z["gt_height"])) <= 1.05
    with np.load(dataset / manifest["splits"]["train"]["pair_shards"][0]) as z:
        assert z["is_subtrajectory"].dtype == bool and z["traj"].shape[-1] == 2
    trips = TripletDataset(dataset, "train", cells=32)
    item = trips[0]
    assert item["input_height"].shape == (32, 32) and item["tokens"].shape == (250,)
    pairs = PairDataset(dataset, "train", cells=32, random_subtrajectory_prob=1.0)
    assert pairs[0]["attention_mask"].sum() >= 3


def test_presets_load_and_reject_unknown_keys(tmp_path):
    cpu, thesis = load_preset("cpu"), load_preset("thesis")
    assert cpu.map_cells == 128 and cpu.map.depth == 18 and cpu.ensemble.widths == [16, 32, 64]
    assert thesis.map.depth == 50 and thesis.trajectory.d_model == 768 and thesis.trajectory.n_heads == 12
    assert thesis.ctramp_train.lr == 1e-6 and thesis.ctramp_train.batch_size == 16
    with pytest.raises(ValueError, match="unknown keys"):
        preset_from_dict({"map": {"depth": 18, "colour": 1}})


def test_train_all_stages_and_resume(dataset, tiny_config, tmp_path):
    out = tmp_path / "run"
    assert main(["--config", str(tiny_config), "--data", str(dataset), "--out", str(out), "--epochs", "2"]) == 0
    models = out / "models"
    for f in ("ctramp.json", "ctramp.safetensors", "vae/ensemble.json", "vae/obstacle.safetensors",
              "vae/terrain.safetensors", "vae_cl/trajectory_encoder.safetensors", "vae_traj_raster/terrain.safetensors"):
        assert (models / f).is_file(), f
    for stage in ("ctramp", "vae", "vae_cl", "vae_traj_raster"):
        assert (out / stage / "loss.png").stat().st_size > 0
        ckpt = torch.load(out / stage / "checkpoint.pt", map_location="cpu", weights_only=True)
        assert ckpt["epoch"] == 2 and ckpt["stage"] == stage
    rows = list(csv.DictReader((out / "ctramp" / "metrics.csv").open()))
    assert len(rows) == 2 and "val_recall@1" in rows[0] and "train_loss" in rows[0]
    vae_rows = list(csv.DictReader((out / "vae" / "metrics.csv").open()))
    assert "val_terrain_mse" in vae_rows[0] and "val_region_precision" in vae_rows[0]
    # resume: one more epoch continues from the checkpoint
    assert main(["--config", str(tiny_config), "--data", str(dataset), "--out", str(out), "--stage", "vae",
                 "--epochs", "3", "--resume"]) == 0
    rows = list(csv.DictReader((out / "vae" / "metrics.csv").open()))
    assert [float(r["epoch"]) for r in rows] == [1.0, 2.0, 3.0]
    assert int(rows[2]["step"]) > int(rows[1]["step"])


def test_vae_cl_needs_ctramp(dataset, tiny_config, tmp_path, capsys):
    assert main(["--config", str(tiny_config), "--data", str(dataset), "--out", str(tmp_path), "--stage", "vae_cl",
                 "--epochs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--stage ctramp" in err[0] and str(tmp_path / "models" / "ctramp.json") in err[0]


def test_time_budget_stops_stage(dataset, tiny_config, tmp_path):
    main(["--config", str(tiny_config), "--data", str(dataset), "--out", str(tmp_path), "--stage", "vae",
          "--epochs", "50", "--max-minutes", "0"])
    rows = list(csv.DictReader((tmp_path / "vae" / "metrics.csv").open()))
    assert len(rows) == 1 and rows[0]["partial_epoch"] == "True" and int(rows[0]["step"]) == 1

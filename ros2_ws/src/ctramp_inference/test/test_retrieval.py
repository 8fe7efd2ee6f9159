import json

import numpy as np
import pytest
import torch
import yaml

from ctramp_inference.benchmark.retrieval import fixed_pool, main, retrieval_metrics
from ctramp_inference.training.configs import tiny_preset
from ctramp_inference.training.datasets import write_synthetic_dataset
from ctramp_inference.training.train import main as train_main

torch.set_num_threads(2)


def test_metrics_identity_and_known_ranks():
    e = torch.nn.functional.normalize(torch.randn(20, 8, generator=torch.Generator().manual_seed(0)), dim=-1)
    m = retrieval_metrics(e, e)
    assert m["traj_to_map"]["recall@1"] == 1.0 and m["map_to_traj"]["median_rank"] == 1.0
    assert m["chance"]["recall@5"] == 5 / 20 and m["chance"]["median_rank"] == 10.5
    # map i is traj i's second-best answer: traj i matches map i+1 best
    t = torch.eye(4)
    maps = torch.eye(4) * 0.5 + torch.roll(torch.eye(4), 1, 0)  # map j = 0.5 e_j + e_{j-1}
    r = retrieval_metrics(t, maps, ks=(1, 2))
    assert r["traj_to_map"]["recall@1"] == 0.0 and r["traj_to_map"]["recall@2"] == 1.0
    assert r["traj_to_map"]["median_rank"] == 2.0


def test_fixed_pool_is_deterministic():
    assert (fixed_pool(10, 1000) == np.arange(10)).all()
    a, b = fixed_pool(5000, 1000, seed=0), fixed_pool(5000, 1000, seed=0)
    assert (a == b).all() and len(np.unique(a)) == 1000 and (np.diff(a) > 0).all()


def test_main_writes_json(tmp_path, capsys):
    write_synthetic_dataset(tmp_path / "data", n=10, cells=32, seed=7, max_steps=100)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    train_main(["--config", str(cfg), "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                "--stage", "ctramp", "--epochs", "1"])
    out = tmp_path / "r.json"
    assert main(["--model-dir", str(tmp_path / "run" / "models"), "--data", str(tmp_path / "data"),
                 "--split", "test", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    n_test = 2 * json.loads((tmp_path / "data" / "manifest.json").read_text())["splits"]["test"]["n_triplets"]
    assert res["pool_size"] == n_test  # all non-sub-trajectory pairs, fewer than 1000
    for d in ("traj_to_map", "map_to_traj", "chance"):
        assert set(res[d]) == {"recall@1", "recall@5", "recall@10", "median_rank"}
        assert 0.0 <= res[d]["recall@1"] <= res[d]["recall@10"] <= 1.0
    text = capsys.readouterr().out
    assert "chance" in text and "fewer than requested 1000" in text

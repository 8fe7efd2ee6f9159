"""ctramp-train under torchrun (DDP, gloo on the CPU): rank split, global-batch CLIP loss, N = 1 = plain."""
from __future__ import annotations

import csv
import json
import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from torch.utils.data import RandomSampler

from ctramp_inference.training.configs import tiny_preset
from ctramp_inference.training.datasets import write_synthetic_dataset
from ctramp_inference.training.distributed import RankSplitSampler
from ctramp_inference.training.train import main

TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
PROBE = Path(__file__).with_name("ddp_clip_probe.py")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("data")
    write_synthetic_dataset(d, n=14, cells=64, seed=3, max_steps=120)  # 30 train pairs, 10 triplets
    return d


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    return path


def _torchrun(nproc: int, args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([*TORCHRUN, "--nproc_per_node", str(nproc), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=240)


def test_rank_split_sampler_covers_each_sample_at_most_once() -> None:
    base = RandomSampler(range(11), generator=torch.Generator().manual_seed(4))
    torch_order = list(RandomSampler(range(11), generator=torch.Generator().manual_seed(4)))
    assert list(RankSplitSampler(base)) == torch_order  # W = 1: the plain order
    shares = []
    for r in range(3):
        base.generator.manual_seed(4)
        shares.append(list(RankSplitSampler(base, r, 3)))
    assert [len(s) for s in shares] == [3, 3, 3] == [len(RankSplitSampler(base, r, 3)) for r in range(3)]
    seen = [i for s in shares for i in s]
    assert len(set(seen)) == 9 and set(seen) == set(torch_order[:9])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_torchrun_single_process_equals_plain_training(dataset, tiny_config, tmp_path, monkeypatch) -> None:
    """N = 1 under torchrun's environment (a gloo group of one, DDP) trains exactly as a plain run."""
    args = ["--config", str(tiny_config), "--data", str(dataset), "--stage", "ctramp", "--epochs", "2"]
    assert main([*args, "--out", str(tmp_path / "plain")]) == 0
    for k, v in {"RANK": "0", "WORLD_SIZE": "1", "LOCAL_RANK": "0", "LOCAL_WORLD_SIZE": "1",
                 "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(_free_port())}.items():
        monkeypatch.setenv(k, v)
    assert main([*args, "--out", str(tmp_path / "ddp1")]) == 0
    assert not torch.distributed.is_initialized()  # main closes its process group
    rows = [list(csv.DictReader((tmp_path / run / "ctramp" / "metrics.csv").open())) for run in ("plain", "ddp1")]
    for key in ("step", "train_loss", "val_loss", "logit_scale"):
        assert [r[key] for r in rows[0]] == [r[key] for r in rows[1]], key
    a = torch.load(tmp_path / "plain" / "ctramp" / "checkpoint.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "ddp1" / "ctramp" / "checkpoint.pt", weights_only=True)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow  # two torchrun launches of 2 processes (imports dominate on 2 cores)
def test_torchrun_two_processes_gloo(dataset, tiny_config, tmp_path) -> None:
    probe = _torchrun(2, [str(PROBE), str(dataset), str(tmp_path / "probe.json")], tmp_path)
    assert probe.returncode == 0, probe.stderr[-3000:]
    res = json.loads((tmp_path / "probe.json").read_text())
    assert res["world_size"] == 2
    assert abs(res["dist_loss"] - res["single_loss"]) < 1e-5  # the contrastive batch is the global batch
    assert res["max_grad_diff"] < 1e-5 * max(1.0, res["max_grad"])  # gathered with gradients, DDP-averaged

    out = tmp_path / "run"
    run = _torchrun(2, ["-m", "ctramp_inference.training.train", "--config", str(tiny_config), "--data",
                        str(dataset), "--out", str(out), "--epochs", "1"], tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.count("[ctramp] epoch 1.0:") == 1  # rank 0 alone logs
    for stage in ("ctramp", "vae", "vae_cl", "vae_traj_raster"):
        assert [p.name for p in (out / stage).glob("*.pt")] == ["checkpoint.pt"]
        ckpt = torch.load(out / stage / "checkpoint.pt", map_location="cpu", weights_only=True)
        assert ckpt["epoch"] == 1 and not any(k.startswith("module.") for k in ckpt["model"])
        rows = list(csv.DictReader((out / stage / "metrics.csv").open()))
        assert len(rows) == 1 and math.isfinite(float(rows[0]["train_loss"]))
    # 30 train pairs, global batch 8 = 2 x 4: each rank takes 15, 3 full batches
    assert int(list(csv.DictReader((out / "ctramp" / "metrics.csv").open()))[0]["step"]) == 3
    assert (out / "models" / "ctramp.safetensors").is_file() and (out / "models" / "vae_cl" / "ensemble.json").is_file()


def test_more_processes_than_batch_samples_is_refused(dataset, tiny_config, tmp_path, monkeypatch) -> None:
    from ctramp_inference.training import distributed
    monkeypatch.setattr(distributed, "init", lambda device: (distributed.DistInfo(0, 16), torch.device("cpu")))
    with pytest.raises(SystemExit, match="16 processes but a batch of 8"):
        main(["--config", str(tiny_config), "--data", str(dataset), "--out", str(tmp_path), "--stage", "vae"])

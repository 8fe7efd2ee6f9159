"""ctramp-train refuses unusable input with one line naming the path and the fix, exit 2."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from ctramp_inference.training.configs import load_preset, tiny_preset
from ctramp_inference.training.datasets import write_synthetic_dataset
from ctramp_inference.training.preflight import RunInputError, check_dataset, check_run_dir
from ctramp_inference.training.train import main


@pytest.fixture(scope="module")
def no_val(tmp_path_factory) -> Path:
    """A dataset whose val split is empty (what 'seeds ending in 9' gave for seeds 0:4)."""
    d = tmp_path_factory.mktemp("noval")
    manifest = write_synthetic_dataset(d, n=3, cells=32, seed=1, max_steps=40)
    manifest["splits"]["val"] = {"seeds": [], "triplet_shards": [], "pair_shards": [], "n_triplets": 0, "n_pairs": 0}
    (d / "manifest.json").write_text(json.dumps(manifest))
    return d


def test_dataset_without_val_is_one_line_with_the_fix(no_val: Path, tmp_path: Path, capsys) -> None:
    assert main(["--config", "cpu", "--data", str(no_val), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(no_val) in err[0] and "'val'" in err[0]
    assert "--val-fraction" in err[0] and "--val-seeds" in err[0]
    assert not (tmp_path / "run").exists()  # nothing was started


def test_missing_manifest_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(RunInputError, match=str(tmp_path / "manifest.json")):
        check_dataset(tmp_path, ("vae",))


def test_run_dir_of_another_preset(tmp_path: Path) -> None:
    tiny, cpu = tiny_preset(32), load_preset("cpu")
    models = tmp_path / "models"
    models.mkdir()
    meta = {"kind": "ctramp", "config": {"trajectory": tiny.to_dict()["trajectory"]}}
    (models / "ctramp.json").write_text(json.dumps(meta))
    check_run_dir(tmp_path, ("vae_cl",), tiny, resume=False)
    with pytest.raises(RunInputError, match="another preset"):
        check_run_dir(tmp_path, ("vae_cl",), cpu, resume=False)
    (tmp_path / "vae").mkdir()
    torch.save({"config": tiny.to_dict()}, tmp_path / "vae" / "checkpoint.pt")
    check_run_dir(tmp_path, ("vae",), tiny, resume=True)
    check_run_dir(tmp_path, ("vae",), cpu, resume=False)  # no --resume: the checkpoint is replaced
    with pytest.raises(RunInputError, match=r"checkpoint\.pt.*drop --resume"):
        check_run_dir(tmp_path, ("vae",), cpu, resume=True)

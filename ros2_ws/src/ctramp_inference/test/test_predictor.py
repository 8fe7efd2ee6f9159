import json

import numpy as np
import pytest
import torch
import yaml

from ctramp_inference.models.serialization import ModelLoadError
from ctramp_inference.predict_cli import main as predict_main
from ctramp_inference.predictor import LIVE_OPTIONS, MapPredictor, Prediction
from ctramp_inference.training.configs import tiny_preset
from ctramp_inference.training.datasets import write_synthetic_dataset
from ctramp_inference.training.train import main as train_main

torch.set_num_threads(2)
METHODS = ("vae", "vae_cl", "vae_traj_raster", "fill_residual")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("pred")
    write_synthetic_dataset(root / "data", n=10, cells=64, seed=5, max_steps=120)
    cfg = root / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_preset(32).to_dict()))
    train_main(["--config", str(cfg), "--data", str(root / "data"), "--out", str(root / "run"), "--epochs", "1"])
    with np.load(root / "data" / "triplets_test_0000.npz") as z:
        sample = (z["input_height"][0].astype(np.float32), z["peer_traj"][0, :z["peer_traj_len"][0]])
    return root / "run" / "models", sample


@pytest.mark.parametrize("method", METHODS)
def test_predict_one_sample(trained, method):
    model_dir, (height, traj) = trained
    pred = MapPredictor.load(model_dir, method).predict(height, traj, region_threshold=0.3)
    assert isinstance(pred, Prediction)
    for a in (pred.height, pred.obstacle_prob, pred.confidence, pred.predicted_mask):
        assert a.shape == height.shape
    known = np.isfinite(height)
    np.testing.assert_array_equal(pred.height[known], height[known])
    assert (pred.confidence[known] == 1).all() and not pred.predicted_mask[known].any()
    assert np.isnan(pred.height[~known & ~pred.predicted_mask]).all()
    assert np.isfinite(pred.height[pred.predicted_mask]).all()
    assert ((pred.confidence >= 0) & (pred.confidence <= 1)).all()
    assert pred.height.dtype == np.float32 and pred.predicted_mask.dtype == bool


@pytest.mark.parametrize("method", METHODS)
def test_live_options_predict_what_the_default_predicts(trained, method):
    """NHWC tensors and BatchNorm folded into the convolutions (the inference node's options) change
    only float rounding: the network's fields agree to 1e-4, and no BatchNorm is left to run."""
    model_dir, (height, traj) = trained
    exact, live = MapPredictor.load(model_dir, method), MapPredictor.load(model_dir, method, **LIVE_OPTIONS)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for net in live.model.networks().values() for m in net.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in exact.model.modules())
    a, b = exact.fields(height, traj), live.fields(height, traj)
    for name in ("obstacle_prob", "region_prob", "terrain_m"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-4, err_msg=name)
    assert np.mean(exact.predict(height, traj).predicted_mask == live.predict(height, traj).predicted_mask) > 0.999



@pytest.mark.parametrize("method", METHODS)
def test_traced_network_equals_the_eager_one_bit_for_bit(trained, method):
    """The trace is made once on one input; maps of other sizes and trajectories of other lengths
    (the trajectory encoder trims padding per input, so it is kept out of the trace) give exactly
    the eager network's fields."""
    model_dir, (height, traj) = trained
    options = {**LIVE_OPTIONS, "trace": False}
    eager = MapPredictor.load(model_dir, method, **options)
    traced = MapPredictor.load(model_dir, method, **LIVE_OPTIONS)
    rng = np.random.default_rng(3)
    big = np.repeat(np.repeat(height, 2, 0), 2, 1)[:100, :100]
    for h, path in ((height, traj), (height, traj[:3]), (height, None), (big, np.vstack([traj, traj[::-1]]))):
        h = np.where(rng.random(h.shape) < 0.2, np.nan, h).astype(np.float32)
        a, b = eager.fields(h, path), traced.fields(h, path)
        for name in ("obstacle_prob", "region_prob", "terrain_m", "obstacle_top_m"):
            if getattr(a, name) is None:
                assert getattr(b, name) is None
            else:
                np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)

def test_any_input_size_and_no_nan_reaches_network(trained):
    model_dir, (height, traj) = trained
    predictor = MapPredictor.load(model_dir, "vae_cl")
    seen = []

    def check(_module, inputs):
        for t in inputs:
            if torch.is_tensor(t) and t.is_floating_point():
                seen.append(bool(torch.isfinite(t).all()))

    handles = [m.register_forward_pre_hook(check) for m in predictor.model.modules()]
    big = np.repeat(np.repeat(height, 2, 0), 2, 1)[:100, :100]  # C = 100, NaN-heavy
    pred = predictor.predict(big, np.vstack([traj, [[np.nan, np.nan]]]))
    for h in handles:
        h.remove()
    assert seen and all(seen)
    assert pred.height.shape == (100, 100)
    np.testing.assert_array_equal(pred.height[np.isfinite(big)], big[np.isfinite(big)])
    assert predictor.predict(height, None).height.shape == height.shape  # no trajectory at all


def test_truncated_weights_name_the_file(trained, tmp_path):
    model_dir, (height, traj) = trained
    bad = tmp_path / "models"
    (bad / "vae").mkdir(parents=True)
    for f in ("ensemble.json", "terrain.safetensors"):
        (bad / "vae" / f).write_bytes((model_dir / "vae" / f).read_bytes())
    data = (model_dir / "vae" / "obstacle.safetensors").read_bytes()
    (bad / "vae" / "obstacle.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelLoadError, match=r"obstacle\.safetensors.*truncated"):
        MapPredictor.load(bad, "vae")
    (bad / "vae" / "obstacle.safetensors").unlink()
    with pytest.raises(ModelLoadError, match=r"obstacle\.safetensors: weights file not found"):
        MapPredictor.load(bad, "vae")
    with pytest.raises(FileNotFoundError, match=r"vae_cl.*ensemble\.json"):  # also a ModelLoadError
        MapPredictor.load(bad, "vae_cl")


def test_mismatched_weights_list_keys(trained, tmp_path):
    model_dir, _ = trained
    bad = tmp_path / "models" / "vae"
    bad.mkdir(parents=True)
    meta = json.loads((model_dir / "vae" / "ensemble.json").read_text())
    meta["config"]["widths"] = [8, 8, 16]  # the weights were trained with [8, 8, 8]
    (bad / "ensemble.json").write_text(json.dumps(meta))
    for f in ("obstacle.safetensors", "terrain.safetensors"):
        (bad / f).write_bytes((model_dir / "vae" / f).read_bytes())
    with pytest.raises(ModelLoadError, match=r"obstacle\.safetensors: weights do not match.*shape mismatches.*down\.2"):
        MapPredictor.load(tmp_path / "models", "vae")


def test_predict_cli(trained, tmp_path):
    model_dir, (height, traj) = trained
    np.save(tmp_path / "H.npy", height)
    np.savetxt(tmp_path / "T.csv", traj, delimiter=",", header="x,y", comments="")
    rc = predict_main(["--heightmap", str(tmp_path / "H.npy"), "--trajectory", str(tmp_path / "T.csv"),
                       "--out", str(tmp_path / "P.npy"), "--png", str(tmp_path / "P.png"),
                       "--model-dir", str(model_dir), "--method", "vae_traj_raster"])
    assert rc == 0
    out = np.load(tmp_path / "P.npy")
    assert out.shape == height.shape and (tmp_path / "P.png").stat().st_size > 0
    assert np.load(tmp_path / "P.confidence.npy").shape == height.shape
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    assert predict_main(["--heightmap", str(tmp_path / "H.npy"), "--trajectory", str(tmp_path / "bad.csv"),
                         "--out", str(tmp_path / "Q.npy"), "--model-dir", str(model_dir)]) == 2
    # the same sample straight from the dataset (test triplet 0) gives the same prediction
    data = model_dir.parents[1] / "data"
    assert predict_main(["--dataset", str(data), "--split", "test", "--index", "0", "--out", str(tmp_path / "D.npy"),
                         "--model-dir", str(model_dir), "--method", "vae_traj_raster"]) == 0
    np.testing.assert_array_equal(np.load(tmp_path / "D.npy"), out)
    assert predict_main(["--dataset", str(data), "--index", "999", "--out", str(tmp_path / "E.npy"),
                         "--model-dir", str(model_dir)]) == 2


def test_predict_cli_origin_and_resolution(trained, tmp_path):
    """--origin/--resolution: the same map placed elsewhere with its trajectory predicts the same;
    the defaults (0 0, 30 m / width) are today's behaviour."""
    model_dir, (height, traj) = trained
    res = 30.0 / height.shape[1]
    np.save(tmp_path / "H.npy", height)
    np.savetxt(tmp_path / "T.csv", traj, delimiter=",", header="x,y", comments="")
    np.savetxt(tmp_path / "S.csv", traj + (-250.0, 40.0), delimiter=",", header="x,y", comments="")
    common = ["--heightmap", str(tmp_path / "H.npy"), "--model-dir", str(model_dir), "--method", "vae_cl"]
    assert predict_main([*common, "--trajectory", str(tmp_path / "T.csv"), "--out", str(tmp_path / "A.npy")]) == 0
    assert predict_main([*common, "--trajectory", str(tmp_path / "S.csv"), "--out", str(tmp_path / "B.npy"),
                         "--origin", "-250", "40", "--resolution", str(res)]) == 0
    a, b = np.load(tmp_path / "A.npy"), np.load(tmp_path / "B.npy")
    np.testing.assert_allclose(a, b, atol=1e-4, equal_nan=True)
    direct = MapPredictor.load(model_dir, "vae_cl").predict(height, traj)
    np.testing.assert_array_equal(a, direct.height)
    with pytest.raises(SystemExit):
        predict_main([*common, "--trajectory", str(tmp_path / "T.csv"), "--out", str(tmp_path / "C.npy"),
                      "--resolution", "0"])

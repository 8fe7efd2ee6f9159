"""The weights shipped in models/ load, predict, and match the model card's sha256 table."""
import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

from ctramp_inference.predictor import MapPredictor, required_model_files

MODELS = Path(__file__).resolve().parent.parent / "models"
pytestmark = pytest.mark.skipif(not (MODELS / "ctramp.json").exists(), reason="no shipped models")


def test_model_card_lists_every_file_with_its_sha256():
    card = (MODELS / "README.md").read_text()
    listed = dict(re.findall(r"\| `([^`]+)` \| [^|]+ \| `([0-9a-f]{64})` \|", card))
    files = {str(f.relative_to(MODELS)) for f in MODELS.rglob("*") if f.is_file() and f.name != "README.md"}
    assert set(listed) == files
    for name, digest in listed.items():
        assert hashlib.sha256((MODELS / name).read_bytes()).hexdigest() == digest, name


@pytest.mark.parametrize("method", ["vae", "vae_cl", "vae_traj_raster", "fill_residual"])
def test_shipped_weights_predict_one_map(method):
    assert all((MODELS / f).is_file() for f in required_model_files(method))
    predictor = MapPredictor.load(MODELS, method=method)
    height = np.full((256, 256), np.nan, np.float32)
    height[:, :100] = 0.1
    height[40:60, 40:60] = 0.8                       # an observed obstacle
    t = np.linspace(0.0, 1.0, 200)
    traj = np.stack([12 + 15 * t, 15 + 5 * np.sin(6 * t)], axis=1).astype(np.float32)
    pred = predictor.predict(height, traj)
    known = ~np.isnan(height)
    assert pred.height.shape == (256, 256)
    np.testing.assert_array_equal(pred.height[known], height[known])   # observed cells kept
    assert np.all(np.isnan(pred.height[~known & ~pred.predicted_mask]))
    assert np.all((pred.confidence >= 0) & (pred.confidence <= 1))
    assert not np.any(pred.predicted_mask & known)

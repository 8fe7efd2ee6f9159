"""The shipped default model must beat a plain fill on a small fixed set of unseen environments.

tests/fixtures/regression_set.npz (tools/make_regression_set.py): one triplet from each of 40
test-split environments. The default model (ctramp_inference.models.ensemble.DEFAULT_METHOD, the
one run_stack.py loads) predicts each; the test fails when
- its region precision (share of predicted cells the peer really observed), pooled over the set,
  drops below 0.85, or
- its terrain MAE on the cells it predicted is worse than the nearest-known-height fill of exactly
  those cells (ctramp-benchmark's ``nearest_same_cells``).
So a retrained model that is worse than a plain fill can no longer pass CI.

The same checks, with the same thresholds, run on the fixture of each held-out set in HELD_OUT
(tests/fixtures/regression_set_<name>.npz, `tools/make_regression_set.py --name <name>`, docs/ood.md)
once it exists: a world family the model never trained on must not turn it into something worse
than a plain fill either. Until a fixture is made its tests are skipped, saying how to make it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ctramp_inference import metrics as M
from ctramp_inference.baselines import nearest_on_cells
from ctramp_inference.models.ensemble import DEFAULT_METHOD
from ctramp_inference.predictor import MapPredictor

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "regression_set.npz"
MIN_REGION_PRECISION = 0.85
# held-out set -> (the terrain families its environments must have, the dataset it is made from)
HELD_OUT = {"test_terraces": (["terraces"], "data/ood/test_terraces/dataset")}


def held_out_fixture(name: str) -> Path:
    return ROOT / "tests" / "fixtures" / f"regression_set_{name}.npz"


def _existing(path: Path) -> Path:
    """``path``, or a skip saying how to make a held-out fixture that is not made yet."""
    name = path.stem.removeprefix("regression_set_")
    if path != FIXTURE and not path.is_file():
        pytest.skip(f"{path.name} not made yet: .venv/bin/python tools/make_regression_set.py "
                    f"--data {HELD_OUT[name][1]} --name {name}")
    return path


def _meta(path: Path) -> dict:
    with np.load(path) as z:
        return json.loads(str(z["meta"]))


@pytest.fixture(scope="module", params=[FIXTURE] + [held_out_fixture(n) for n in HELD_OUT],
                ids=lambda p: p.stem)
def fixture_path(request) -> Path:
    return _existing(request.param)


@pytest.fixture(scope="module")
def scored(fixture_path: Path) -> dict:
    with np.load(fixture_path) as z:
        data = {k: z[k] for k in z.files}
    size_m = json.loads(str(data["meta"]))["size_m"]
    predictor = MapPredictor.load(ROOT / "models", method=DEFAULT_METHOD)
    hit = n_pred = 0
    err_model: list[np.ndarray] = []
    err_nearest: list[np.ndarray] = []
    for k in range(data["input_height"].shape[0]):
        h = data["input_height"][k].astype(np.float32)
        target = data["target_height"][k].astype(np.float32)
        gt = data["gt_height"][k].astype(np.float32)
        traj = data["peer_traj"][k, :data["peer_traj_len"][k]]
        pred = predictor.predict(h, traj)
        cells = pred.predicted_mask
        hit += int((cells & M.peer_region(h, target)).sum())
        n_pred += int(cells.sum())
        terrain = cells & ~data["gt_obstacle"][k].astype(bool)
        ref = nearest_on_cells(h, cells, size_m)
        err_model.append(np.abs(pred.height[terrain] - gt[terrain]))
        err_nearest.append(np.abs(ref.height[terrain] - gt[terrain]))
    return {"n": data["input_height"].shape[0], "n_pred": n_pred, "region_precision": hit / max(n_pred, 1),
            "mae_model": float(np.concatenate(err_model).mean()),
            "mae_nearest": float(np.concatenate(err_nearest).mean())}


def test_fixture_is_small_and_from_distinct_environments(fixture_path):
    with np.load(fixture_path) as z:
        assert z["input_height"].shape[0] <= 40 and len(set(z["env_seed"].tolist())) == z["input_height"].shape[0]
    assert fixture_path.stat().st_size < 8e6


@pytest.mark.parametrize("name", sorted(HELD_OUT))
def test_held_out_fixture_holds_only_its_held_out_worlds(name):
    meta = _meta(_existing(held_out_fixture(name)))
    assert meta["name"] == name and meta["split"] == "test", meta
    assert meta["world_draws"]["families"] == HELD_OUT[name][0], meta["world_draws"]


def test_default_model_predicts_inside_the_peer_region(scored):
    assert scored["n_pred"] > 0, "the default model predicted no cell at all"
    assert scored["region_precision"] >= MIN_REGION_PRECISION, scored


def test_default_model_terrain_no_worse_than_nearest_fill_of_the_same_cells(scored):
    assert scored["mae_model"] <= scored["mae_nearest"], scored

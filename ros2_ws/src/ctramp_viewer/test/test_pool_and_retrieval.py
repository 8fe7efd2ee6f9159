"""Pool building and loading, and retrieval / what-if with the shipped models."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ctramp_inference.models.ensemble import METHODS
import pytest

from ctramp_viewer.pool import PoolError, load_pool
from ctramp_viewer.pool_builder import build_pool, free_region, visible_cells

SHIPPED_MODELS = Path(__file__).resolve().parents[4] / "models"


def test_visibility_shadows_cells_behind_an_obstacle() -> None:
    obstacle = np.zeros((64, 64), bool)
    obstacle[30:34, 40:42] = True                      # a wall east of the viewpoint
    seen = visible_cells(obstacle, np.array([[7.5, 7.5]], np.float32), 15.0 / 64, 6.0)
    res = 15.0 / 64
    assert seen[32, 32]                                # the sensor's own cell
    assert seen[32, 40]                                # the wall's near face
    assert not seen[32, 50]                            # behind the wall
    assert seen[20, 50]                                # in range, not behind it
    assert not seen[32, 32 + int(6.5 / res)]           # out of range


def test_free_region_keeps_off_obstacles_and_edges() -> None:
    obstacle = np.zeros((40, 40), bool)
    obstacle[:, 20] = True                             # splits the world in two
    obstacle[:, 21:] = True
    region = free_region(obstacle, 0.25, 0.5)
    assert region.any() and not region[:, 18:].any() and not region[0].any()


def test_build_and_load_pool(tmp_path: Path) -> None:
    manifest = build_pool(tmp_path / "pool", n_maps=12, maps_per_env=3, cells=64)
    assert manifest["splits"]["test"]["n_pairs"] == 12 and len(manifest["splits"]["test"]["seeds"]) == 4
    on_disk = json.loads((tmp_path / "pool" / "manifest.json").read_text())
    assert on_disk["generator_version"] == "viewer-pool-1"
    pool = load_pool(tmp_path / "pool", cells=128, pool_size=10)   # resampled to the model's size
    assert len(pool) == 10 and pool.heights.shape == (10, 128, 128) and pool.heights.dtype == np.float32
    known = np.isfinite(pool.heights).mean(axis=(1, 2))
    assert np.all(known > 0.02) and np.all(known < 0.95)
    for traj in pool.trajectories:
        assert traj.ndim == 2 and traj.shape[1] == 2 and np.isfinite(traj).all()
        assert traj.min() >= 0 and traj.max() <= 30
    again = load_pool(tmp_path / "pool", cells=128, pool_size=10)  # the same seeded choice
    assert np.array_equal(again.env_seeds, pool.env_seeds)


def test_load_pool_errors_say_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(PoolError, match="ctramp-viewer-pool --out"):
        load_pool(tmp_path, cells=128)
    (tmp_path / "manifest.json").write_text(json.dumps({"splits": {"test": {"pair_shards": []}}}))
    with pytest.raises(PoolError, match="no pair shards"):
        load_pool(tmp_path, cells=128)


def test_retrieve_ranks_by_similarity(engine) -> None:
    stroke = engine.pool.trajectories[3].astype(np.float64)
    r = engine.retrieve(stroke, k=5)
    assert len(r.indices) == 5 and np.all(np.diff(r.scores) <= 1e-6)
    assert np.all(np.abs(r.scores) <= 1.0 + 1e-5)
    full = engine.retrieve(stroke, k=1000)                      # k is cut to the pool
    assert len(full.indices) == len(engine.pool) and sorted(full.indices.tolist()) == list(range(len(engine.pool)))
    ranks = [int(np.where(engine.retrieve(t.astype(np.float64), k=len(engine.pool)).indices == i)[0][0])
             for i, t in enumerate(engine.pool.trajectories)]
    assert np.median(ranks) < len(engine.pool) / 4               # far better than chance (about N / 2)


def test_what_if_keeps_observed_cells_for_every_method(engine) -> None:
    stroke = np.array([[5.0, 5.0], [15.0, 20.0], [25.0, 10.0]])
    maps = engine.what_if(0, stroke)
    assert set(maps) == set(METHODS)
    observer = engine.pool.heights[0]
    for wm in maps.values():
        obs = np.isfinite(observer)
        assert np.array_equal(wm.height[obs], observer[obs]) and np.all(wm.confidence[obs] == 1.0)
    with pytest.raises(IndexError):
        engine.what_if(len(engine.pool), stroke)


def test_page_answers(engine) -> None:
    stroke = np.array([[2.0, 2.0], [10.0, 12.0]])
    answer = engine.retrieval_answer(stroke, k=4)
    assert answer["k"] == 4 and [r["rank"] for r in answer["results"]] == [1, 2, 3, 4]
    assert all(r["image"].startswith("data:image/png;base64,") for r in answer["results"])
    whatif = engine.what_if_answer(1, stroke)
    assert [p["method"] for p in whatif["panels"]] == list(METHODS)
    assert engine.pool_map_png(0, with_trajectory=True)[:4] == b"\x89PNG"


def test_map_embeddings_are_cached(pool_dir: Path, tmp_path: Path, engine) -> None:
    from ctramp_viewer.retrieval_engine import RetrievalEngine

    pool = engine.pool
    first = RetrievalEngine(SHIPPED_MODELS, pool, methods=("vae",), num_threads=1, cache_dir=tmp_path)
    again = RetrievalEngine(SHIPPED_MODELS, pool, methods=("vae",), num_threads=1, cache_dir=tmp_path)
    assert not first.embeddings_cached and again.embeddings_cached
    assert np.allclose(first.map_embeddings.numpy(), again.map_embeddings.numpy())
    assert np.allclose(engine.map_embeddings.numpy(), again.map_embeddings.numpy(), atol=1e-5)
    assert len(list(tmp_path.glob("ctramp_map_embeddings_*.npy"))) == 1

"""Map geometry with the shipped weights: a map shifted by whole cells with its trajectory
gives the same prediction shifted (within 1e-4 m), and a 60 m map gets its predictions along the
peer's path (>= 80 % of predicted cells within 12 m of it)."""
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from ctramp_inference.predictor import MapPredictor
from ctramp_inference.windowing import GridGeometry, predict_windowed
from ctramp_sim.terrain import TerrainConfig, generate_terrain

MODELS = Path(__file__).resolve().parent.parent / "models"
pytestmark = pytest.mark.skipif(not (MODELS / "vae_cl" / "ensemble.json").exists(), reason="no shipped models")
CELLS_60M = 512
RES = 60.0 / CELLS_60M
torch.set_num_threads(1)


def distance_to_path_m(path_xy: np.ndarray, cells: int, res: float) -> np.ndarray:
    """(cells, cells) distance [m] of every cell centre to the polyline (cell-accurate)."""
    img = np.full((cells, cells), 255, np.uint8)
    pts = np.floor(path_xy / res).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], isClosed=False, color=0, thickness=1)
    return cv2.distanceTransform(img, cv2.DIST_L2, 5) * res


@pytest.fixture(scope="module")
def world_60m():
    t = generate_terrain(TerrainConfig(size_m=60.0, cells=CELLS_60M), seed=1_000_003)
    observer = np.stack([np.linspace(5, 25, 40), np.full(40, 8.0)], axis=1)
    near_observer = distance_to_path_m(observer, CELLS_60M, RES) < 8.0
    observed = np.where(near_observer, t.heights, np.nan).astype(np.float32)   # the observer's own map
    s = np.linspace(0.0, 1.0, 300)
    peer = np.stack([10 + 40 * s, 12 + 35 * s + 3 * np.sin(8 * s)], axis=1)
    return observed, peer


@pytest.fixture(scope="module")
def predictor():
    return MapPredictor.load(MODELS, "vae_cl")


@pytest.mark.parametrize("method", ["vae_cl", "vae_traj_raster"])
def test_60m_map_predicts_along_the_peer_path(method, world_60m):
    observed, peer = world_60m
    out = predict_windowed(MapPredictor.load(MODELS, method), observed,
                           GridGeometry((0.0, 0.0), RES, CELLS_60M, CELLS_60M), peer)
    pm = out.predicted_mask
    assert pm.sum() > 1000
    dist = distance_to_path_m(peer, CELLS_60M, RES)
    assert np.mean(dist[pm] <= 12.0) >= 0.8
    yy, xx = (np.mgrid[0:CELLS_60M, 0:CELLS_60M] + 0.5) * RES
    far_end = np.hypot(xx - 50.0, yy - 47.0) < 3.0        # the path's end, 30+ m from the observer
    assert pm[far_end].mean() > 0.5


@pytest.mark.parametrize("dx, dy", [(12, -5), (-31, 17)])
def test_whole_cell_shift_in_a_large_map_shifts_the_prediction(predictor, world_60m, dx, dy):
    observed, peer = world_60m
    pad = 40                                               # NaN margin so the roll loses nothing
    big = np.full((CELLS_60M + 2 * pad,) * 2, np.nan, np.float32)
    big[pad:-pad, pad:-pad] = observed
    geom = GridGeometry((-pad * RES, -pad * RES), RES, *big.shape)
    a = predict_windowed(predictor, big, geom, peer)
    b = predict_windowed(predictor, np.roll(big, (dy, dx), axis=(0, 1)), geom, peer + (dx * RES, dy * RES))
    np.testing.assert_allclose(np.roll(a.height, (dy, dx), axis=(0, 1)), b.height, atol=1e-4, equal_nan=True)
    assert a.predicted_mask.sum() == b.predicted_mask.sum() > 0


def test_30m_map_with_moved_origin_predicts_the_same(predictor, world_60m):
    observed, peer = world_60m
    res = 30.0 / 256
    height = observed[:256, :256]  # any 256 x 256 block, read at 30 m / 256
    xy = peer[:120] * 0.5
    a = predict_windowed(predictor, height, GridGeometry((0.0, 0.0), res, 256, 256), xy)
    direct = predictor.predict(height, xy)                 # today's call: map corner = origin
    np.testing.assert_array_equal(a.height, direct.height)
    off = np.array([-117 * res, 403 * res])
    b = predict_windowed(predictor, height, GridGeometry(tuple(off), res, 256, 256), xy + off)
    np.testing.assert_allclose(a.height, b.height, atol=1e-4, equal_nan=True)

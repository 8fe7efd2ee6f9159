"""Windowing: map geometry carried, windows of the model's extent, overlaps fused (no model)."""
from types import SimpleNamespace

import numpy as np
import pytest

from ctramp_inference.windowing import GridGeometry, grid_problem, plan_windows, predict_windowed, window_cells

SIZE_M = 30.0


class FakePredictor:
    """Predicts every unknown cell within 3 m of the (window-local) path, height = the window's
    mean known height + 0.01 * local x; records what it was given."""

    def __init__(self) -> None:
        self.cfg = SimpleNamespace(size_m=SIZE_M, observed_obstacle_threshold_m=0.5)
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def predict(self, height, peer_traj_xy=None, region_threshold=None):
        self.calls.append((height.copy(), np.asarray(peer_traj_xy).copy()))
        n = height.shape[0]
        res = SIZE_M / n
        yy, xx = (np.mgrid[0:n, 0:n] + 0.5) * res
        xy = np.asarray(peer_traj_xy).reshape(-1, 2)
        near = np.zeros((n, n), bool)
        for x, y in xy:
            near |= np.hypot(xx - x, yy - y) < 3.0
        known = np.isfinite(height)
        mask = near & ~known
        base = float(np.nanmean(height)) if known.any() else 0.0
        h = np.where(known, height, np.where(mask, base + 0.01 * xx, np.nan)).astype(np.float32)
        conf = np.where(known, 1.0, np.where(mask, 0.5 + 0.01 * yy / SIZE_M, 0.0)).astype(np.float32)
        return SimpleNamespace(height=h, obstacle_prob=np.where(mask, 0.3, 0.0).astype(np.float32),
                               confidence=conf, predicted_mask=mask)


def test_window_cells_follow_resolution():
    assert window_cells(30.0, 30.0 / 256) == 256
    assert window_cells(30.0, 0.05) == 600
    assert window_cells(30.0, 0.2) == 150


def test_map_that_fits_is_one_window_at_its_corner_with_every_point():
    geom = GridGeometry((-100.0, 50.0), 30.0 / 256, 256, 256)
    xy = np.array([[-95.0, 55.0], [-80.0, 70.0], [np.nan, 1.0]])
    (w,) = plan_windows(geom, xy, 256)
    assert (w.row0, w.col0, w.cells) == (0, 0, 256)
    assert list(w.point_index) == [0, 1]


def test_peer_points_move_into_the_grid_frame():
    fake = FakePredictor()
    res = 30.0 / 128
    geom = GridGeometry((-100.0, 50.0), res, 128, 128)
    height = np.full((128, 128), np.nan, np.float32)
    xy = np.array([[-95.0, 55.0], [-80.0, 70.0]])
    predict_windowed(fake, height, geom, xy)
    (_, local), = fake.calls
    np.testing.assert_allclose(local, [[5.0, 5.0], [20.0, 20.0]], atol=1e-9)


def test_observed_cells_are_kept_and_unknown_beyond_windows_stay_unknown():
    fake = FakePredictor()
    geom = GridGeometry((0.0, 0.0), 0.25, 240, 240)          # 60 m map, n = 120
    height = np.full((240, 240), np.nan, np.float32)
    height[:40, :40] = 0.2
    height[10, 10] = 0.9
    xy = np.stack([np.linspace(5, 55, 60), np.linspace(5, 55, 60)], axis=1)
    out = predict_windowed(fake, height, geom, xy)
    known = np.isfinite(height)
    np.testing.assert_array_equal(out.height[known], height[known])
    assert (out.confidence[known] == 1).all() and not out.predicted_mask[known].any()
    assert out.obstacle_prob[10, 10] == 1.0 and out.obstacle_prob[0, 0] == 0.0
    assert np.isnan(out.height[~known & ~out.predicted_mask]).all()
    assert out.predicted_mask[200, 200] and not out.predicted_mask[20, 220]   # on / off the path


def test_long_path_gets_windows_of_half_extent_chunks_in_path_order():
    geom = GridGeometry((0.0, 0.0), 0.25, 400, 400)          # 100 m map, n = 120
    xy = np.stack([np.linspace(2, 98, 200), np.full(200, 50.0)], axis=1)
    windows = plan_windows(geom, xy, 120)
    assert len(windows) >= 6
    used = np.concatenate([w.point_index for w in windows])
    np.testing.assert_array_equal(used, np.arange(200))      # every point once, in order
    for w in windows:
        cells = geom.to_cells(xy[w.point_index])
        assert np.ptp(cells, axis=0).max() <= 60
        centre = 0.5 * (cells.min(axis=0) + cells.max(axis=0))
        assert np.all(np.abs(centre - (w.col0 + 60, w.row0 + 60)) <= 0.5)


def test_large_map_without_points_gets_no_window():
    geom = GridGeometry((0.0, 0.0), 0.25, 240, 240)
    assert plan_windows(geom, np.zeros((0, 2)), 120) == []


def test_overlap_goes_to_the_most_confident_window():
    fake = FakePredictor()
    geom = GridGeometry((0.0, 0.0), 0.25, 240, 240)
    height = np.full((240, 240), np.nan, np.float32)
    xy = np.stack([np.linspace(5, 55, 80), np.full(80, 30.0)], axis=1)
    out = predict_windowed(fake, height, geom, xy)
    assert len(out.windows) >= 2
    # every predicted cell's confidence is the max over the windows that predicted it
    best = np.zeros_like(out.confidence)
    for w, (_, local) in zip(out.windows, fake.calls):
        pred = FakePredictor().predict(np.full((120, 120), np.nan, np.float32), local)
        r0, c0 = max(w.row0, 0), max(w.col0, 0)
        r1, c1 = min(w.row0 + 120, 240), min(w.col0 + 120, 240)
        sub = pred.confidence[r0 - w.row0:r1 - w.row0, c0 - w.col0:c1 - w.col0]
        best[r0:r1, c0:c1] = np.maximum(best[r0:r1, c0:c1], sub)
    np.testing.assert_allclose(out.confidence, best)


@pytest.mark.parametrize("dx, dy", [(7, -3), (-20, 11)])
def test_whole_cell_shift_shifts_the_prediction(dx, dy):
    res = 0.25
    geom = GridGeometry((0.0, 0.0), res, 240, 240)
    height = np.full((240, 240), np.nan, np.float32)
    rng = np.random.default_rng(0)
    height[60:120, 50:110] = rng.uniform(0.0, 0.3, (60, 60))
    xy = np.stack([np.linspace(20, 40, 50), 20 + 10 * np.sin(np.linspace(0, 3, 50))], axis=1)
    a = predict_windowed(FakePredictor(), height, geom, xy)
    shifted = np.roll(height, (dy, dx), axis=(0, 1))           # content stays inside (NaN margin)
    b = predict_windowed(FakePredictor(), shifted, geom, xy + (dx * res, dy * res))
    np.testing.assert_allclose(np.roll(a.height, (dy, dx), axis=(0, 1)), b.height, atol=1e-4, equal_nan=True)
    c = predict_windowed(FakePredictor(), height, GridGeometry((dx * res, dy * res), res, 240, 240),
                         xy + (dx * res, dy * res))            # same data, origin moved
    np.testing.assert_allclose(a.height, c.height, atol=1e-4, equal_nan=True)


@pytest.mark.parametrize("args, words", [
    ((0.0, 4, 4, 16), "resolution"), ((float("nan"), 4, 4, 16), "resolution"),
    ((0.1, 0, 4, 0), "empty"), ((0.1, 4, 4, 15), "15 values"),
    ((0.1, 4, 4, 16, (float("inf"), 0.0)), "origin"),
    ((0.1, 4, 4, 16, (0.0, 0.0), (0.0, 0.0, 0.38, 0.92)), "orientation"),
])
def test_grid_problem_names_what_is_wrong(args, words):
    assert words in grid_problem(*args)


def test_good_grid_has_no_problem():
    assert grid_problem(0.1, 4, 3, 12, (-5.0, 2.0)) is None

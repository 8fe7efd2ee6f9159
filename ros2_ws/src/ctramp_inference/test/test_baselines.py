"""Non-learned references on small synthetic inputs."""
import numpy as np
import pytest

from ctramp_inference.baselines import (CorridorConfig, CorridorPredictor, FillConfig,
                                        NearestFillPredictor, OraclePredictor, Prediction,
                                        TeleaPredictor, nearest_on_cells, trajectory_distance_cells)

NAN = np.nan


def _two_column_input(n: int = 9) -> np.ndarray:
    h = np.full((n, n), NAN, np.float32)
    h[:, 0] = 1.0
    h[:, n - 1] = 2.0
    return h


def _check_common(h: np.ndarray, p: Prediction) -> None:
    obs = np.isfinite(h)
    assert p.height.shape == p.confidence.shape == p.obstacle_prob.shape == p.predicted_mask.shape
    assert p.height.dtype == np.float32 and p.predicted_mask.dtype == bool
    np.testing.assert_array_equal(p.height[obs], h[obs])          # observed cells kept
    assert not (p.predicted_mask & obs).any()
    assert np.all(p.confidence[obs] == 1.0)
    assert np.all((p.confidence >= 0) & (p.confidence <= 1))
    assert np.all(np.isfinite(p.height[p.predicted_mask]))
    assert np.all(np.isnan(p.height[~obs & ~p.predicted_mask]))


def test_nearest_fill_fills_every_unknown_cell_with_a_neighbours_height():
    h = _two_column_input()
    p = NearestFillPredictor(FillConfig(size_m=9.0)).predict(h, np.zeros((0, 2)))
    _check_common(h, p)
    np.testing.assert_array_equal(p.predicted_mask, ~np.isfinite(h))
    assert np.all(p.height[:, :4] == 1.0) and np.all(p.height[:, 5:] == 2.0)
    assert set(np.unique(p.height[:, 4])) <= {1.0, 2.0}
    assert p.confidence[4, 1] > p.confidence[4, 3]                # decays away from known cells


def test_nearest_fill_random_against_brute_force():
    rng = np.random.default_rng(3)
    h = rng.uniform(0, 0.3, (16, 16)).astype(np.float32)
    h[rng.random((16, 16)) < 0.8] = NAN
    p = NearestFillPredictor(FillConfig(size_m=16.0)).predict(h, np.zeros((0, 2)))
    kj, ki = np.nonzero(np.isfinite(h))
    for j, i in zip(*np.nonzero(~np.isfinite(h))):
        d = np.hypot(kj - j, ki - i)
        close = d <= d.min() + 0.5                                # cv2's L2 mask is approximate
        assert p.height[j, i] in h[kj[close], ki[close]]


def test_telea_runs_and_stays_in_range():
    h = _two_column_input(16)
    p = TeleaPredictor(FillConfig(size_m=16.0)).predict(h, np.zeros((0, 2)))
    _check_common(h, p)
    assert p.predicted_mask.sum() == np.isnan(h).sum()
    assert np.all((p.height >= 1.0 - 1e-5) & (p.height <= 2.0 + 1e-5))
    assert p.height[8, 2] < p.height[8, 13]


def test_corridor_only_near_trajectory_and_ignores_obstacles():
    n = 32                                                         # 1 m cells
    h = np.full((n, n), NAN, np.float32)
    h[:, :4] = 0.2                                                 # known ground strip
    h[10:13, 1:3] = 1.0                                            # an observed obstacle
    traj = np.array([[2.0, 16.5], [30.0, 16.5], [NAN, NAN]])       # along row j = 16
    p = CorridorPredictor(CorridorConfig(size_m=float(n), radius_m=2.0)).predict(h, traj)
    _check_common(h, p)
    rows = np.nonzero(p.predicted_mask.any(axis=1))[0]
    assert rows.min() >= 14 and rows.max() <= 18                   # within 2 m of y = 16.5
    assert p.predicted_mask[16, 4:30].all()
    np.testing.assert_allclose(p.height[p.predicted_mask], 0.2, atol=1e-4)
    assert np.all(p.obstacle_prob[p.predicted_mask] == 0.0)
    assert p.confidence[16, 20] > p.confidence[18, 20]


def test_corridor_without_trajectory_predicts_nothing():
    h = _two_column_input()
    p = CorridorPredictor(CorridorConfig(size_m=9.0)).predict(h, np.full((5, 2), NAN))
    assert not p.predicted_mask.any()
    assert np.isinf(trajectory_distance_cells(np.zeros((0, 2)), (4, 4), 1.0)).all()


def test_oracle_fills_peer_region_with_ground_truth():
    rng = np.random.default_rng(0)
    gt = rng.uniform(0, 1, (8, 8)).astype(np.float32)
    h = np.where(np.arange(8)[None, :] < 3, gt, NAN).astype(np.float32)
    target = np.where(np.arange(8)[None, :] < 5, gt, NAN).astype(np.float32)
    p = OraclePredictor().predict(h, np.zeros((0, 2)), target_height=target, gt_height=gt)
    _check_common(h, p)
    np.testing.assert_array_equal(p.predicted_mask, np.isfinite(target) & np.isnan(h))
    np.testing.assert_array_equal(p.height[p.predicted_mask], gt[p.predicted_mask])
    with pytest.raises(ValueError):
        OraclePredictor().predict(h, np.zeros((0, 2)))


def test_all_unknown_input_predicts_nothing():
    h = np.full((6, 6), NAN, np.float32)
    for pr in (NearestFillPredictor(), TeleaPredictor(), CorridorPredictor()):
        p = pr.predict(h, np.array([[1.0, 1.0], [20.0, 20.0]]))
        assert not p.predicted_mask.any()


def test_nearest_on_cells_keeps_only_the_given_cells():
    h = _two_column_input()
    cells = np.zeros(h.shape, bool)
    cells[2:5, 0:4] = True                                       # includes observed column 0
    conf = np.full(h.shape, 0.3, np.float32)
    p = nearest_on_cells(h, cells, size_m=9.0, confidence=conf)
    _check_common(h, p)
    np.testing.assert_array_equal(p.predicted_mask, cells & ~np.isfinite(h))
    assert np.all(p.height[p.predicted_mask] == 1.0)             # nearest known column is 1.0
    assert np.all(p.confidence[p.predicted_mask] == np.float32(0.3))
    full = NearestFillPredictor(FillConfig(size_m=9.0)).predict(h, np.zeros((0, 2)))
    np.testing.assert_array_equal(p.obstacle_prob, full.obstacle_prob)   # the nearest reference's rule
    with pytest.raises(ValueError, match="shape"):
        nearest_on_cells(h, cells[:4], size_m=9.0)

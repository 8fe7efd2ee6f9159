"""Multi-peer fusion with three robots' predictions: observed cells win, then the most confident
peer, ties to the peer listed first (the most recently updated); working obstacles follow."""
from types import SimpleNamespace

import numpy as np
import pytest

from ctramp_inference.fusion import apply_observed, fuse_peers, fuse_predictions, working_obstacles


def _pred(height: float, conf: np.ndarray, obstacle: float) -> SimpleNamespace:
    mask = conf > 0
    return SimpleNamespace(height=np.where(mask, height, np.nan).astype(np.float32),
                           confidence=conf.astype(np.float32),
                           obstacle_prob=np.where(mask, obstacle, 0.0).astype(np.float32),
                           predicted_mask=mask)


def test_three_peers_observed_first_then_most_confident():
    observed = np.full((4, 4), np.nan, np.float32)
    observed[0, :] = 0.05                                    # row 0 observed
    c = np.zeros((3, 4, 4))
    c[0, :, :2] = 0.6                                        # peer A: left half
    c[1, :, 1:3] = 0.8                                       # peer B: middle, most confident there
    c[2, :, 3] = 0.4                                         # peer C: right column only
    c[2, 3, 0] = 0.9                                         # ... and one cell where it beats A
    preds = [_pred(0.1, c[0], 0.9), _pred(0.2, c[1], 0.1), _pred(0.3, c[2], 0.2)]
    fused = fuse_predictions(observed, preds)

    np.testing.assert_array_equal(fused.height[0], observed[0])          # observed never overwritten
    assert (fused.confidence[0] == 1).all() and (fused.source[0] == -1).all()
    assert not fused.predicted_mask[0].any()
    expected_src = np.array([[0, 1, 1, 2]] * 3)
    expected_src[2, 0] = 2
    np.testing.assert_array_equal(fused.source[1:], expected_src)
    np.testing.assert_allclose(fused.height[1:], np.choose(expected_src, [0.1, 0.2, 0.3]), atol=1e-6)
    np.testing.assert_allclose(fused.confidence[1:], np.max(c[:, 1:], axis=0))
    np.testing.assert_allclose(fused.obstacle_prob[1:], np.choose(expected_src, [0.9, 0.1, 0.2]), atol=1e-6)

    obs_grid = np.where(np.isnan(observed), -1, 0).astype(np.int8)
    work = working_obstacles(obs_grid, fused, min_confidence=0.5)
    assert (work[0] == 0).all()                               # observed class kept
    assert work[1, 0] == 100 and work[1, 1] == 0              # A's obstacle (0.9), B's free (0.1)
    assert work[1, 3] == -1 and work[3, 0] == 0               # C at 0.4 < 0.5 stays unknown; C at 0.9 free


def test_ties_go_to_the_peer_listed_first_and_unpredicted_cells_stay_unknown():
    observed = np.full((2, 3), np.nan, np.float32)
    conf = np.array([[0.7, 0.7, 0.0], [0.0, 0.0, 0.0]])
    fused = fuse_predictions(observed, [_pred(0.4, conf, 0.0), _pred(0.9, conf, 0.0), _pred(0.5, conf * 0, 0.0)])
    assert (fused.source[0, :2] == 0).all()                   # most recently updated peer first
    np.testing.assert_allclose(fused.height[0, :2], 0.4)
    assert np.isnan(fused.height[0, 2]) and np.isnan(fused.height[1]).all()
    assert (fused.confidence[1] == 0).all() and (fused.source[1] == -1).all()


def test_a_peer_prediction_of_another_shape_is_an_error():
    with pytest.raises(ValueError, match="prediction 1"):
        fuse_predictions(np.zeros((2, 2), np.float32),
                         [_pred(0.1, np.ones((2, 2)), 0.0), _pred(0.1, np.ones((3, 3)), 0.0)])


def test_fusing_once_and_laying_newer_maps_over_it_is_the_per_cell_rule():
    """What the inference node does (fuse the peers once, lay each new map over the result) gives,
    cell by cell, the fusion rule, also where a cell was predicted and has been observed since."""
    rng = np.random.default_rng(7)
    shape = (12, 12)
    preds = []
    for k in range(4):
        conf = np.where(rng.random(shape) < 0.6, rng.choice([0.3, 0.5, 0.7], shape), 0.0)   # ties too
        preds.append(_pred(0.1 * (k + 1), conf, 0.2 * k))
    peers = fuse_peers(preds, shape)
    for _ in range(3):
        observed = np.where(rng.random(shape) < 0.4, rng.uniform(0, 0.3, shape), np.nan).astype(np.float32)
        fused = apply_observed(observed, peers)
        for j, i in np.ndindex(shape):
            if np.isfinite(observed[j, i]):
                want = (observed[j, i], 1.0, 0.0, -1)
            else:
                confs = [float(q.confidence[j, i]) if q.predicted_mask[j, i] else 0.0 for q in preds]
                k = int(np.argmax(confs))   # the first of equal maxima
                want = (preds[k].height[j, i], confs[k], preds[k].obstacle_prob[j, i], k) if confs[k] > 0 \
                    else (np.nan, 0.0, 0.0, -1)
            got = (fused.height[j, i], fused.confidence[j, i], fused.obstacle_prob[j, i], fused.source[j, i])
            np.testing.assert_array_equal(np.array(got, np.float64), np.array(want, np.float64))
            assert fused.predicted_mask[j, i] == (want[3] >= 0)
        same = fuse_predictions(observed, preds)
        for name in ("height", "confidence", "obstacle_prob", "predicted_mask", "source"):
            np.testing.assert_array_equal(getattr(same, name), getattr(fused, name))

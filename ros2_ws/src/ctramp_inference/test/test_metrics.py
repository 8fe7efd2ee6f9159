"""Metric definitions checked on hand-made grids with values computed by hand."""
import math

import numpy as np
import pytest

from ctramp_inference import metrics as M
from ctramp_inference.baselines import Prediction

NAN = np.nan


def _case():
    """4x4: row 0 observed; row 1 and cell (3,3) predicted (see comments for hand values)."""
    gt = np.array([[0, 0, 0, 0],
                   [0, 1, 1, 0],
                   [0, 0, 0, 0],
                   [0, 0, 0, 2]], np.float32)          # height range R = 2 m
    inp = np.full((4, 4), NAN, np.float32)
    inp[0] = 0.0                                      # H_N = 4, exact
    ph = inp.copy()
    ph[1] = [0.0, 0.0, 1.0, 0.3]                       # errors /R: 0, 0.5, 0, 0.15
    ph[3, 3] = 0.0                                     # error /R: 1.0
    mask = np.isfinite(ph) & ~np.isfinite(inp)         # 5 predicted cells
    obst = np.zeros((4, 4), np.float32)
    obst[1, 2] = obst[1, 3] = 1.0                      # TP (1,2), FP (1,3)
    obst[2, 0] = 1.0                                   # not predicted: ignored
    conf = np.ones((4, 4), np.float32)
    conf[1] = [0.9, 0.8, 0.6, 0.4]
    conf[3, 3] = 0.2
    gt_obs = np.zeros((4, 4), bool)
    gt_obs[1, 1] = gt_obs[1, 2] = gt_obs[3, 3] = True  # FN (1,1), (3,3)
    target = np.full((4, 4), NAN, np.float32)
    target[:2] = 0.0
    target[2, :2] = 0.0                                # peer region: row 1 + (2,0),(2,1) = 6
    pred = Prediction(height=ph, obstacle_prob=obst, confidence=conf, predicted_mask=mask)
    return inp, pred, gt, target, gt_obs


def test_metrics_by_hand():
    inp, pred, gt, target, gt_obs = _case()
    m = M.compute_metrics(inp, pred, gt, target_height=target, gt_obstacle=gt_obs,
                          resolution_m=1.0)
    assert m.n_observed == 4 and m.n_predicted == 5 and m.n_total == 16
    assert m.information_gain == pytest.approx(5 / 16)
    assert m.accuracy == pytest.approx(1 - 1.65 / 9)            # P_N = 9 cells
    assert m.accuracy_predicted == pytest.approx(1 - 1.65 / 5)
    assert m.obstacle_iou == pytest.approx(1 / 4)
    assert m.obstacle_precision == pytest.approx(1 / 2)
    assert m.obstacle_recall == pytest.approx(1 / 3)
    assert m.terrain_mae_m == pytest.approx(0.15)                # (0 + 0.3) / 2
    assert m.region_precision == pytest.approx(4 / 5)
    assert m.region_recall == pytest.approx(4 / 6)
    assert m.n_peer_region == 6
    # over the whole peer region: predicted obstacles (1,2), (1,3) vs GT (1,1), (1,2); (3,3) is outside it
    assert m.obstacle_iou_region == pytest.approx(1 / 3)


def test_nothing_predicted_and_no_target():
    inp, _, gt, _, gt_obs = _case()
    empty = Prediction(height=inp.copy(), obstacle_prob=np.zeros((4, 4), np.float32),
                       confidence=np.ones((4, 4), np.float32),
                       predicted_mask=np.zeros((4, 4), bool))
    m = M.compute_metrics(inp, empty, gt, gt_obstacle=gt_obs, resolution_m=1.0)
    assert m.information_gain == 0.0
    assert m.accuracy == 1.0                                     # the thesis's A rewards doing nothing
    assert math.isnan(m.accuracy_predicted) and math.isnan(m.region_precision)
    assert math.isnan(m.obstacle_iou) and math.isnan(m.terrain_mae_m) and math.isnan(m.obstacle_iou_region)
    _, _, _, target, _ = _case()
    m = M.compute_metrics(inp, empty, gt, target_height=target, gt_obstacle=gt_obs, resolution_m=1.0)
    assert m.obstacle_iou_region == 0.0 and math.isnan(m.obstacle_iou)   # filling nothing cannot score here


def test_error_is_clipped_to_one():
    gt = np.array([[0.0, 1.0]], np.float32)                      # R = 1
    inp = np.array([[NAN, 1.0]], np.float32)
    pred = Prediction(height=np.array([[5.0, 1.0]], np.float32),
                      obstacle_prob=np.zeros((1, 2), np.float32),
                      confidence=np.ones((1, 2), np.float32), predicted_mask=np.array([[True, False]]))
    m = M.compute_metrics(inp, pred, gt, resolution_m=1.0)
    assert m.accuracy_predicted == 0.0 and m.accuracy == pytest.approx(0.5)


def test_curve_by_hand():
    inp, pred, gt, _, _ = _case()
    c = M.accuracy_information_gain_curve(inp, pred, gt, thresholds=[0.0, 0.5, 0.7, 1.0])
    np.testing.assert_allclose(c.information_gain, [5 / 16, 3 / 16, 2 / 16, 0.0])
    np.testing.assert_allclose(c.accuracy_predicted[:3], [1 - 1.65 / 5, 1 - 0.5 / 3, 1 - 0.5 / 2])
    assert math.isnan(c.accuracy_predicted[3])
    np.testing.assert_allclose(c.accuracy, [1 - 1.65 / 9, 1 - 0.5 / 7, 1 - 0.5 / 6, 1.0])


def test_height_obstacle_mask_uses_local_ground():
    h = np.zeros((5, 5), np.float32)
    h[2, 2] = 0.7          # 0.7 above its 3x3 ground -> obstacle
    h[0, 0] = 0.5          # 0.5 above -> not an obstacle
    h[4, 4] = NAN
    mask = M.height_obstacle_mask(h, resolution_m=1.0, window_m=2.0)
    expected = np.zeros((5, 5), bool)
    expected[2, 2] = True
    np.testing.assert_array_equal(mask, expected)
    # a plateau raised by 0.7 m only counts where its window reaches lower ground
    h2 = np.zeros((7, 7), np.float32)
    h2[1:6, 1:6] = 0.7
    m2 = M.height_obstacle_mask(h2, resolution_m=1.0, window_m=2.0)
    assert m2[1, 1] and not m2[3, 3]


def test_curve_dominance_and_auc():
    t = np.array([0.0, 0.5, 1.0])
    high = M.Curve(t, np.array([0.4, 0.2, 0.0]), np.ones(3), np.array([0.9, 0.95, np.nan]))
    low = M.Curve(t, np.array([0.3, 0.1, 0.0]), np.ones(3), np.array([0.8, 0.9, np.nan]))
    short = M.Curve(t, np.array([0.1, 0.05, 0.0]), np.ones(3), np.array([0.99, 0.99, np.nan]))
    assert M.curve_dominates(high, low)
    assert not M.curve_dominates(low, high)         # low's best is worse at every level
    assert not M.curve_dominates(short, low)        # short never reaches low's information gain
    assert M.curve_margin(high, low) == pytest.approx(0.05)   # worst gap, at low's lowest levels
    assert M.curve_margin(short, low) == -math.inf
    below = M.Curve(t, high.information_gain, np.ones(3), high.accuracy_predicted - 0.03)
    assert M.curve_margin(below, high) == pytest.approx(-0.03)
    assert M.curve_dominates(below, high, tol=0.04) and not M.curve_dominates(below, high, tol=0.02)
    assert M.curve_auc(high, 0.4) > M.curve_auc(low, 0.4) > 0
    env = M.curve_envelope(high.information_gain, high.accuracy_predicted, np.array([0.1, 0.3, 0.5]))
    np.testing.assert_allclose(env[:2], [0.95, 0.9])
    assert math.isnan(env[2])


def test_mean_ci():
    m, lo, hi, n = M.mean_ci([2.0, 2.0, 2.0, np.nan])
    assert (m, lo, hi, n) == (2.0, 2.0, 2.0, 3)
    m, lo, hi, n = M.mean_ci(np.r_[np.zeros(50), np.ones(50)], seed=1)
    assert m == 0.5 and 0.35 < lo < 0.5 < hi < 0.65
    assert math.isnan(M.mean_ci([])[0])


def test_mean_curve_ignores_nan():
    t = np.array([0.0, 1.0])
    a = M.Curve(t, np.array([0.2, 0.0]), np.array([0.9, 1.0]), np.array([0.8, np.nan]))
    b = M.Curve(t, np.array([0.4, 0.2]), np.array([0.7, 0.9]), np.array([0.6, 0.5]))
    c = M.mean_curve([a, b])
    np.testing.assert_allclose(c.information_gain, [0.3, 0.1])
    np.testing.assert_allclose(c.accuracy_predicted, [0.7, 0.5])


def test_metrics_that_cannot_flatter_by_hand():
    """_case's 5 predicted cells: heights 0, 0, 1, 0.3, 0 against gt 0, 1, 1, 0, 2; calls obstacle on
    (1,2) (truly one) and (1,3) (truly ground); gt obstacles (1,1), (1,2), (3,3)."""
    inp, pred, gt, target, gt_obs = _case()
    m = M.compute_metrics(inp, pred, gt, target_height=target, gt_obstacle=gt_obs, resolution_m=1.0)
    assert m.obstacle_bleed == pytest.approx(1 / 5)              # (1,3): ground called obstacle
    assert m.height_mae_m == pytest.approx((0 + 1 + 0 + 0.3 + 2) / 5)
    assert math.isnan(m.terrain_mae_both_ground_m)              # no reference given
    # today's terrain MAE counts (1,3), which the method called obstacle, among the ground cells
    assert m.terrain_mae_m == pytest.approx((0 + 0.3) / 2)
    # the reference calls (1,0) obstacle: both call ground on (1,1) and (3,3) only
    ref_obstacle = np.zeros((4, 4), bool)
    ref_obstacle[1, 0] = True
    m = M.compute_metrics(inp, pred, gt, gt_obstacle=gt_obs, resolution_m=1.0, reference_obstacle=ref_obstacle)
    assert m.terrain_mae_both_ground_m == pytest.approx((1 + 2) / 2)


def test_both_ground_mae_scores_a_pair_on_the_same_cells():
    """A fill that calls obstacles beside a true one escapes the truly-ground MAE's errors there;
    on the cells both call ground, the two are compared on exactly the same cells."""
    gt = np.array([[0.0, 1.0, 0.0, 0.0]], np.float32)           # an obstacle at column 1
    gt_obs = np.array([[False, True, False, False]])
    inp = np.array([[0.0, NAN, NAN, NAN]], np.float32)
    mask = ~np.isfinite(inp)
    none = np.zeros((1, 4), np.float32)
    # "model": copies the top to column 2 but calls it obstacle; "plain": copies it and calls ground
    model = Prediction(np.array([[0.0, 1.0, 1.0, 0.1]], np.float32), np.array([[0, 1, 1, 0]], np.float32),
                       np.ones((1, 4), np.float32), mask)
    plain = Prediction(np.array([[0.0, 1.0, 1.0, 0.0]], np.float32), none, np.ones((1, 4), np.float32), mask)
    mm = M.compute_metrics(inp, model, gt, gt_obstacle=gt_obs, resolution_m=1.0,
                           reference_obstacle=plain.obstacle_prob >= 0.5)
    mp = M.compute_metrics(inp, plain, gt, gt_obstacle=gt_obs, resolution_m=1.0,
                           reference_obstacle=model.obstacle_prob >= 0.5)
    # truly ground: columns 2, 3 for both, whatever they called
    assert mm.terrain_mae_m == pytest.approx((1.0 + 0.1) / 2) and mp.terrain_mae_m == pytest.approx((1.0 + 0.0) / 2)
    # both call ground: column 3 only (the model called 1 and 2 obstacle)
    assert mm.terrain_mae_both_ground_m == pytest.approx(0.1) and mp.terrain_mae_both_ground_m == pytest.approx(0.0)
    assert mm.obstacle_bleed == pytest.approx(1 / 3) and mp.obstacle_bleed == 0.0
    assert mm.height_mae_m == pytest.approx((0 + 1.0 + 0.1) / 3) and mp.height_mae_m == pytest.approx(1.0 / 3)

import numpy as np
import pytest
from ctramp_floorplan.metrics import confusion
from ctramp_floorplan.pr_curve import THRESHOLDS, at_precision, average_precision, pr_counts, precision_recall


def test_pr_counts_match_confusion_at_every_threshold():
    rng = np.random.default_rng(0)
    prob = rng.random((3, 16, 16)).astype(np.float32)
    truth = rng.random((3, 16, 16)) < 0.2
    scored = rng.random((3, 16, 16)) < 0.8
    grid = np.array([0.1, 0.5, 0.9])
    counts = pr_counts(prob, truth, scored, grid)
    for k, t in enumerate(grid):
        np.testing.assert_array_equal(counts[k], confusion(prob > t, truth, scored).sum(axis=0))
    assert 0.5 in THRESHOLDS and THRESHOLDS.min() < 1e-5 and (np.diff(THRESHOLDS) > 0).all()


def test_at_precision_picks_most_recall_still_that_precise():
    # obstacle cells at p 0.9, 0.7, 0.3; free cells at p 0.8, 0.2, 0.1
    prob = np.array([[0.9, 0.7, 0.3, 0.8, 0.2, 0.1]])
    truth = np.array([[1, 1, 1, 0, 0, 0]], bool)
    grid = np.array([0.05, 0.15, 0.25, 0.5, 0.75, 0.85])
    counts = pr_counts(prob, truth, np.ones_like(truth), grid)
    prec, rec = precision_recall(counts)
    np.testing.assert_allclose(rec, [1, 1, 1, 2 / 3, 1 / 3, 1 / 3])
    assert at_precision(counts, 0.7, grid) == pytest.approx({"threshold": 0.25, "precision": 0.75, "recall": 1.0})
    assert at_precision(counts, 0.5, grid)["threshold"] == 0.25  # recall 1 at 0.05-0.25: the most precise
    assert at_precision(counts, 1.01, grid) is None
    assert 0.0 < average_precision(counts) <= 1.0


def test_perfect_ranking_has_average_precision_one():
    prob = np.array([[0.9, 0.8, 0.2, 0.1]])
    truth = np.array([[1, 1, 0, 0]], bool)
    assert average_precision(pr_counts(prob, truth, np.ones_like(truth))) == pytest.approx(1.0)

"""Wilcoxon signed-rank p-values against hand-counted exact values and the normal approximation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ctramp_nav_eval.paired_stats import wilcoxon_p


def test_exact_p_values_counted_by_hand() -> None:
    # all five positive: W+ = 15, only 1 of 32 sign patterns reaches it on each side
    assert wilcoxon_p([1, 2, 3, 4, 5]) == pytest.approx(2 / 32)
    # one negative smallest: W+ = 14; patterns with W+ >= 14 are {15, 14}: 2 of 32, two-sided 4/32
    assert wilcoxon_p([-1, 2, 3, 4, 5]) == pytest.approx(4 / 32)
    assert wilcoxon_p([-1, -2, -3, -4, -5]) == pytest.approx(2 / 32)   # symmetric


def _brute_force_p(d: np.ndarray) -> float:
    """Two-sided exact p by enumerating every sign pattern of the ranks (no ties)."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    w = ranks[d > 0].sum()
    total = ranks.sum()
    w = max(w, total - w)
    signs = (np.arange(2 ** d.size)[:, None] >> np.arange(d.size)) & 1
    return min(1.0, 2.0 * float(np.mean(signs @ ranks >= w)))


@pytest.mark.parametrize("seed", range(5))
def test_exact_p_matches_enumeration(seed: int) -> None:
    rng = np.random.default_rng(seed)
    d = rng.permutation(np.arange(1, 11, dtype=float)) * rng.choice([-1.0, 1.0], 10) + rng.normal(0, 0.01, 10)
    assert wilcoxon_p(d) == pytest.approx(_brute_force_p(d))


def test_zeros_dropped_nan_when_nothing_left() -> None:
    assert wilcoxon_p([0.0, 1, 2, 3, 4, 5]) == pytest.approx(2 / 32)
    assert math.isnan(wilcoxon_p([0.0, 0.0]))
    assert math.isnan(wilcoxon_p([]))


def test_ties_use_the_normal_approximation_and_large_shifts_are_significant() -> None:
    rng = np.random.default_rng(0)
    shifted = np.round(rng.normal(2.0, 1.0, 120), 1)          # ties, n > 50
    centred = np.round(rng.normal(0.0, 1.0, 120), 1)
    assert wilcoxon_p(shifted) < 1e-6
    assert wilcoxon_p(centred) > 0.01
    # the approximation is close to the exact value where both apply
    d = np.arange(1, 41, dtype=float) * np.where(np.arange(40) % 3 == 0, -1.0, 1.0)
    assert abs(wilcoxon_p(d, exact=False) - wilcoxon_p(d)) < 0.01

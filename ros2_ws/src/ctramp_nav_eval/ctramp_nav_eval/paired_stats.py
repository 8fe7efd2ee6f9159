"""The Wilcoxon signed-rank test on paired per-environment differences (plain numpy, no scipy).

``wilcoxon_p(differences)`` -> two-sided p-value. Zero differences are dropped (Wilcoxon's
original rule, scipy's default ``zero_method="wilcox"``); ties share their average rank. Without
ties and with n <= 50 the p-value is exact (the null distribution of W+ counted over every sign
pattern); otherwise it is the normal approximation with the tie correction of the variance and a
continuity correction. NaN when no difference is left.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

EXACT_MAX_N = 50


def _ranks(values: np.ndarray) -> np.ndarray:
    """1-based ranks, ties sharing their average rank."""
    order = np.argsort(values, kind="mergesort")
    ranks = np.empty(values.size, np.float64)
    sorted_v = values[order]
    i = 0
    while i < values.size:
        j = i
        while j + 1 < values.size and sorted_v[j + 1] == sorted_v[i]:
            j += 1
        ranks[order[i:j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return ranks


def _exact_upper_tail(n: int, w_plus: int) -> float:
    """P(W+ >= w_plus) under the null for ranks 1..n without ties."""
    counts = np.zeros(n * (n + 1) // 2 + 1, np.float64)
    counts[0] = 1.0
    for r in range(1, n + 1):
        counts[r:] = counts[r:] + counts[:-r].copy()
    return float(counts[w_plus:].sum() / 2.0 ** n)


def wilcoxon_p(differences: Sequence[float], exact: bool | None = None) -> float:
    """Two-sided p-value of the Wilcoxon signed-rank test that the differences centre on 0.

    ``exact``: None = exact when it is valid (no ties, n <= EXACT_MAX_N); False = the normal
    approximation."""
    d = np.asarray(differences, np.float64)
    d = d[np.isfinite(d) & (d != 0.0)]
    n = int(d.size)
    if n == 0:
        return math.nan
    ranks = _ranks(np.abs(d))
    w_plus = float(ranks[d > 0].sum())
    total = n * (n + 1) / 2.0
    ties = len(np.unique(np.abs(d))) < n
    if (not ties and n <= EXACT_MAX_N) if exact is None else (exact and not ties):
        w = int(round(max(w_plus, total - w_plus)))
        return min(1.0, 2.0 * _exact_upper_tail(n, w))
    _, tie_counts = np.unique(np.abs(d), return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float(np.sum(tie_counts ** 3 - tie_counts)) / 48.0
    if var <= 0:
        return 1.0
    dev = abs(w_plus - total / 2.0) - 0.5
    z = max(dev, 0.0) / math.sqrt(var)
    return float(min(1.0, math.erfc(z / math.sqrt(2.0))))

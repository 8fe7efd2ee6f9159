"""Exact distance transform: brute-force values, and the same bits whatever OpenCV's threads."""
from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np
import pytest

from ctramp_navigation.distance import euclidean_distance_cells


@pytest.fixture
def opencv_single_thread() -> Iterator[None]:
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    yield
    cv2.setNumThreads(before)


def _sparse_mask(seed: int, shape: tuple[int, int] = (64, 64), zeros: float = 0.02) -> np.ndarray:
    return (np.random.default_rng(seed).random(shape) > zeros).astype(np.uint8)


def test_matches_brute_force_exactly() -> None:
    src = _sparse_mask(3, (40, 50), 0.03)
    zj, zi = np.nonzero(src == 0)
    jj, ii = np.mgrid[:40, :50]
    d2 = ((jj[..., None] - zj) ** 2 + (ii[..., None] - zi) ** 2).min(axis=-1)
    dist = euclidean_distance_cells(src)
    assert dist.dtype == np.float32
    assert np.array_equal(dist, np.sqrt(d2.astype(np.float64)).astype(np.float32))


def test_same_bits_on_every_call_and_any_thread_count(opencv_single_thread: None) -> None:
    # OpenCV 5.1's DIST_MASK_PRECISE alone alternates in the last bit on such a mask with one
    # thread; that flipped a lethal cell and made two runs of a dataset seed diverge.
    src = _sparse_mask(0)
    single = [euclidean_distance_cells(src) for _ in range(6)]
    cv2.setNumThreads(2)
    multi = euclidean_distance_cells(src)
    for d in single:
        assert np.array_equal(d, multi)


def test_bad_input_and_no_zero_cell() -> None:
    with pytest.raises(ValueError, match="2-D"):
        euclidean_distance_cells(np.ones((2, 3, 4), np.uint8))
    far = euclidean_distance_cells(np.ones((5, 5), np.uint8))
    assert far.shape == (5, 5) and (far > 1e3).all()

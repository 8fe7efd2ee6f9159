import numpy as np
import pytest

from ctramp_inference.tokenizer import (EOS_ID, GRID_CELLS, MAX_CELLS, PAD_ID, SEQ_LEN, SOS_ID, detokenize,
                                        tokenize, tokenize_batch, trajectory_to_cells)

CELL_M = 30.0 / GRID_CELLS


def test_special_ids_and_layout():
    assert (PAD_ID, SOS_ID, EOS_ID, SEQ_LEN) == (784, 785, 786, 250)
    tokens, mask = tokenize(np.array([[0.5 * CELL_M, 0.5 * CELL_M], [1.5 * CELL_M, 0.5 * CELL_M],
                                      [1.5 * CELL_M, 1.5 * CELL_M]]))
    assert tokens.shape == (250,) and mask.shape == (250,)
    assert tokens.dtype == np.int64 and mask.dtype == np.int64
    # row from y, col from x: (col 1, row 0) -> 1, (col 1, row 1) -> 29
    assert tokens[:5].tolist() == [SOS_ID, 0, 1, 29, EOS_ID]
    assert (tokens[5:] == PAD_ID).all()
    assert mask[:5].tolist() == [1] * 5 and mask[5:].sum() == 0


def test_round_trip_to_cell_centres():
    rng = np.random.default_rng(0)
    cells = rng.integers(0, GRID_CELLS, size=(60, 2))
    cells = cells[np.r_[True, (np.diff(cells, axis=0) != 0).any(axis=1)]]  # no consecutive repeats
    centres = (cells + 0.5) * CELL_M
    jitter = rng.uniform(-0.4, 0.4, size=centres.shape) * CELL_M
    tokens, mask = tokenize(centres + jitter)
    assert mask.sum() == len(cells) + 2
    np.testing.assert_allclose(detokenize(tokens), centres, atol=1e-9)


def test_nan_dropped_repeats_collapsed_outside_clipped():
    xy = np.array([[0.1, 0.1], [np.nan, 3.0], [0.2, 0.2], [-5.0, 0.1], [40.0, 40.0], [29.9, 29.9]])
    ids = trajectory_to_cells(xy)
    assert ids.tolist() == [0, GRID_CELLS * GRID_CELLS - 1]


def test_long_trajectory_subsampled_keeping_ends():
    t = np.linspace(0, 60 * np.pi, 5000)
    xy = np.stack([15 + 13 * np.cos(t) * np.linspace(0.1, 1, t.size), 15 + 13 * np.sin(t) * np.linspace(0.1, 1, t.size)], 1)
    full = trajectory_to_cells(np.asarray(xy), 30.0)
    tokens, mask = tokenize(xy)
    ids = tokens[1:mask.sum() - 1]
    assert 2 < ids.size <= MAX_CELLS
    assert tokens[0] == SOS_ID and tokens[mask.sum() - 1] == EOS_ID
    first = int(np.floor(xy[0, 1] / CELL_M)) * GRID_CELLS + int(np.floor(xy[0, 0] / CELL_M))
    last = int(np.floor(xy[-1, 1] / CELL_M)) * GRID_CELLS + int(np.floor(xy[-1, 0] / CELL_M))
    assert ids[0] == first and ids[-1] == last
    assert (np.diff(ids) != 0).all()


def test_empty_and_batch():
    tokens, mask = tokenize(np.zeros((0, 2)))
    assert tokens[:2].tolist() == [SOS_ID, EOS_ID] and mask.sum() == 2
    batch = np.full((3, 10, 2), np.nan, np.float32)
    batch[0, :3] = [[1, 1], [2, 1], [3, 1]]
    batch[2, :10] = np.linspace(1, 20, 10)[:, None]
    bt, bm = tokenize_batch(batch, lengths=np.array([3, 0, 10]))
    for b in range(3):
        t, m = tokenize(batch[b])
        assert (bt[b] == t).all() and (bm[b] == m).all()
    with pytest.raises(ValueError):
        tokenize_batch(np.zeros((3, 2)))

"""Trajectory tokenizer (thesis 4.3.1) — the one place in the project that turns x,y into tokens.

The environment (``size_m`` x ``size_m``, map frame, origin at the corner) is divided into a
``GRID_CELLS`` x ``GRID_CELLS`` (28 x 28, ~1.07 m) grid. A point (x, y) falls in column
``col = floor(x / size_m * 28)`` and row ``row = floor(y / size_m * 28)``; its token id is
``row * 28 + col`` (row from y, col from x, the same A[j, i] layout as every grid in the
project), so ids run 0..783.

Special ids: PAD = 784, SOS = 785, EOS = 786 (vocabulary 787). A tokenized trajectory is
``SOS, cell ids..., EOS, PAD...`` of fixed length ``SEQ_LEN`` = 250 with an attention mask that
is 1 for every real token (SOS and EOS included) and 0 for padding.

Policies (all deterministic):
- NaN points (any coordinate NaN) are dropped.
- Points outside the map are clipped to the border cell they are nearest to.
- Consecutive repeats of a cell are collapsed to one token (a robot dwelling in a cell is
  one state, thesis Fig. 4.10).
- If more than ``MAX_CELLS`` = 248 cells remain, the collapsed sequence is subsampled uniformly
  (indices ``round(linspace(0, n - 1, 248))``), which keeps the first and last cell, then
  collapsed again (subsampling can make two kept neighbours equal), so the result is never
  longer than 248 cells.
"""
from __future__ import annotations

import numpy as np

GRID_CELLS = 28
N_CELL_TOKENS = GRID_CELLS * GRID_CELLS  # 784
PAD_ID = N_CELL_TOKENS  # 784
SOS_ID = N_CELL_TOKENS + 1  # 785
EOS_ID = N_CELL_TOKENS + 2  # 786
VOCAB_SIZE = N_CELL_TOKENS + 3  # 787
SEQ_LEN = 250
MAX_CELLS = SEQ_LEN - 2  # 248
DEFAULT_SIZE_M = 30.0


def _collapse_repeats(ids: np.ndarray) -> np.ndarray:
    if ids.size == 0:
        return ids
    keep = np.ones(ids.size, dtype=bool)
    keep[1:] = ids[1:] != ids[:-1]
    return ids[keep]


def trajectory_to_cells(xy_m: np.ndarray, size_m: float = DEFAULT_SIZE_M,
                        grid_cells: int = GRID_CELLS) -> np.ndarray:
    """(N, 2) x,y [m] -> collapsed cell ids (int64), NaN dropped, outside points clipped."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    cell_m = size_m / grid_cells
    col = np.clip(np.floor(xy[:, 0] / cell_m), 0, grid_cells - 1).astype(np.int64)
    row = np.clip(np.floor(xy[:, 1] / cell_m), 0, grid_cells - 1).astype(np.int64)
    ids = _collapse_repeats(row * grid_cells + col)
    max_cells = SEQ_LEN - 2
    if ids.size > max_cells:
        keep_idx = np.round(np.linspace(0, ids.size - 1, max_cells)).astype(np.int64)
        ids = _collapse_repeats(ids[keep_idx])
    return ids


def tokenize(xy_m: np.ndarray, size_m: float = DEFAULT_SIZE_M) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) trajectory [m] -> (tokens int64[250], attention_mask int64[250])."""
    ids = trajectory_to_cells(xy_m, size_m)
    tokens = np.full(SEQ_LEN, PAD_ID, dtype=np.int64)
    tokens[0] = SOS_ID
    tokens[1:1 + ids.size] = ids
    tokens[1 + ids.size] = EOS_ID
    mask = np.zeros(SEQ_LEN, dtype=np.int64)
    mask[:ids.size + 2] = 1
    return tokens, mask


def tokenize_batch(xy_m: np.ndarray, lengths: np.ndarray | None = None,
                   size_m: float = DEFAULT_SIZE_M) -> tuple[np.ndarray, np.ndarray]:
    """(B, L, 2) NaN-padded trajectories -> (tokens (B, 250), attention_mask (B, 250)) int64.

    ``lengths`` (B,) optionally limits each row to its first lengths[b] points (NaN padding is
    dropped either way).
    """
    xy = np.asarray(xy_m)
    if xy.ndim != 3 or xy.shape[-1] != 2:
        raise ValueError(f"tokenize_batch expects (B, L, 2) trajectories, got shape {xy.shape}")
    tokens = np.empty((xy.shape[0], SEQ_LEN), dtype=np.int64)
    masks = np.empty((xy.shape[0], SEQ_LEN), dtype=np.int64)
    for b in range(xy.shape[0]):
        row = xy[b] if lengths is None else xy[b, :int(lengths[b])]
        tokens[b], masks[b] = tokenize(row, size_m)
    return tokens, masks


def detokenize(tokens: np.ndarray, size_m: float = DEFAULT_SIZE_M) -> np.ndarray:
    """Tokens (any special ids ignored) -> (n, 2) cell centres x,y [m]."""
    ids = np.asarray(tokens, dtype=np.int64).ravel()
    ids = ids[ids < N_CELL_TOKENS]
    cell_m = size_m / GRID_CELLS
    col = ids % GRID_CELLS
    row = ids // GRID_CELLS
    return np.stack([(col + 0.5) * cell_m, (row + 0.5) * cell_m], axis=1)

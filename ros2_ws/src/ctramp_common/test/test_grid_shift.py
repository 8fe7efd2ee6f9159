"""ctramp_common.grid_shift: moving a layer to another origin by whole cells."""
import numpy as np
import pytest

from ctramp_common.grid_shift import cell_offset, shift_in_place, shifted


def _reference(a: np.ndarray, di: int, dj: int, fill: float) -> np.ndarray:
    """new[j, i] = a[j + dj, i + di], one cell at a time."""
    out = np.full_like(a, fill)
    rows, cols = a.shape
    for j in range(rows):
        for i in range(cols):
            if 0 <= j + dj < rows and 0 <= i + di < cols:
                out[j, i] = a[j + dj, i + di]
    return out


@pytest.mark.parametrize("di, dj", [(0, 0), (3, 0), (0, -5), (7, -2), (-4, 6), (11, 1), (-12, 0), (40, -40)])
def test_shift_keeps_the_overlap_and_fills_what_comes_in(di, dj) -> None:
    a = np.random.default_rng(0).random((9, 12)).astype(np.float32)
    want = _reference(a, di, dj, np.nan)
    np.testing.assert_array_equal(shifted(a, di, dj, np.nan), want)
    b = a.copy()
    shift_in_place(b, di, dj, np.nan)
    np.testing.assert_array_equal(b, want)


def test_shift_of_integer_and_bool_layers_uses_their_fill() -> None:
    counts = np.arange(16, dtype=np.uint32).reshape(4, 4)
    shift_in_place(counts, 1, -1, 0)
    assert counts[0].tolist() == [0, 0, 0, 0] and counts[:, 3].tolist() == [0, 0, 0, 0]
    assert counts[1, 0] == 1   # old cell (1, 0) is now cell (0, 1)
    mask = np.ones((3, 3), bool)
    assert shifted(mask, -1, 0, False)[:, 0].tolist() == [False] * 3


def test_cell_offset_only_on_one_lattice() -> None:
    assert cell_offset((0.0, 0.0), (0.5, -0.25), 0.125) == (4, -2)
    assert cell_offset((10.0, 3.0), (10.0, 3.0), 0.1) == (0, 0)
    assert cell_offset((0.0, 0.0), (0.05, 0.0), 0.1) is None       # half a cell: another lattice
    assert cell_offset((0.0, 0.0), (float("nan"), 0.0), 0.1) is None
    assert cell_offset((0.0, 0.0), (1.0, 0.0), 0.0) is None

"""Moving a grid's layers to another origin on the same lattice, by whole cells (plain numpy).

A robot-centric (rolling) map keeps its square around the robot by moving its origin in whole
cells (ctramp_mapping.elevation_map), so two grids of one robot taken at different times, or of
two robots on the same lattice, differ by an integer cell offset. Moving a layer to a new origin
is then a copy of the overlap; the cells that come in from outside get a fill value and the
cells that leave are dropped. No resampling, so nothing is blurred.

Convention (docs/architecture.md): ``A[j, i]``, cell (i, j) at ``origin + (i, j) * res``. A
grid whose origin moves by ``(di, dj)`` cells reads ``new[j, i] = old[j + dj, i + di]``.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["cell_offset", "shift_in_place", "shifted"]

LATTICE_TOLERANCE_CELLS = 1e-3   # origins this close to a whole-cell offset share the lattice


def cell_offset(from_origin_xy_m: Sequence[float], to_origin_xy_m: Sequence[float],
                resolution_m: float) -> tuple[int, int] | None:
    """Whole cells (di, dj) from one origin to the other; None when they are not on one lattice."""
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        return None
    out = []
    for a, b in zip(from_origin_xy_m, to_origin_xy_m):
        d = (float(b) - float(a)) / resolution_m
        if not math.isfinite(d) or abs(d - round(d)) > LATTICE_TOLERANCE_CELLS:
            return None
        out.append(int(round(d)))
    return out[0], out[1]


def _spans(n: int, d: int) -> tuple[slice, slice]:
    """(destination, source) index ranges along one axis for an origin moved by d cells."""
    return slice(max(0, -d), n - max(0, d)), slice(max(0, d), n - max(0, -d))


def shift_in_place(a: np.ndarray, di: int, dj: int, fill: float | int | bool) -> None:
    """Move a [j, i] layer's content for an origin moved by (di, dj) cells, in place.

    Kept cells are copied once (numpy buffers the overlapping copy); the strips that come in
    from outside the old square are set to ``fill``.
    """
    rows, cols = a.shape[0], a.shape[1]
    di, dj = int(di), int(dj)
    if di == 0 and dj == 0:
        return
    if abs(di) >= cols or abs(dj) >= rows:
        a[...] = fill
        return
    (dr, sr), (dc, sc) = _spans(rows, dj), _spans(cols, di)
    a[dr, dc] = a[sr, sc]
    if dj > 0:
        a[rows - dj:] = fill
    elif dj < 0:
        a[:-dj] = fill
    if di > 0:
        a[:, cols - di:] = fill
    elif di < 0:
        a[:, :-di] = fill


def shifted(a: np.ndarray, di: int, dj: int, fill: float | int | bool) -> np.ndarray:
    """A new array: ``a`` as seen from an origin (di, dj) cells away (see shift_in_place)."""
    out = np.full(a.shape, fill, a.dtype)
    rows, cols = a.shape[0], a.shape[1]
    if abs(int(di)) < cols and abs(int(dj)) < rows:
        (dr, sr), (dc, sc) = _spans(rows, int(dj)), _spans(cols, int(di))
        out[dr, dc] = a[sr, sc]
    return out

"""Cell codes and the FloorPlan container shared by the generator, the KTH loader and exploration.

Two grids, both ``A[row, col]`` = ``A[y, x]`` with cell (0, 0) at the top left:

- ground truth (``FloorPlan.grid``, uint8): ``FREE`` 0, ``OBSTACLE`` 1 (wall, clutter), ``VOID`` 2
  (outside the building; never observed, never scored);
- the robot's map (``known``, uint8): ``UNKNOWN`` 0, ``KNOWN_FREE`` 1, ``KNOWN_OBSTACLE`` 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FREE, OBSTACLE, VOID = 0, 1, 2
UNKNOWN, KNOWN_FREE, KNOWN_OBSTACLE = 0, 1, 2


@dataclass
class FloorPlan:
    """A rasterized floor plan.

    ``labels`` (int32, same shape) numbers the spaces (rooms and corridors) 1..n, 0 elsewhere;
    ``space_kinds[k - 1]`` is ``"room"`` or ``"corridor"`` for label k. Statistics use them.
    """

    grid: np.ndarray                      # (H, W) uint8 FREE / OBSTACLE / VOID
    resolution_m: float                   # metres per cell
    labels: np.ndarray                    # (H, W) int32 space id, 0 = none
    space_kinds: list[str] = field(default_factory=list)
    name: str = ""
    seed: int | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape  # type: ignore[return-value]

    @property
    def free(self) -> np.ndarray:
        return self.grid == FREE

    def transformed(self, k: int, flip: bool) -> FloorPlan:
        """The plan rotated by k * 90 degrees (then mirrored left-right if ``flip``)."""
        def t(a: np.ndarray) -> np.ndarray:
            a = np.rot90(a, k)
            return np.ascontiguousarray(a[:, ::-1] if flip else a)
        return FloorPlan(t(self.grid), self.resolution_m, t(self.labels), list(self.space_kinds),
                         self.name, self.seed)


def crop_with_fill(a: np.ndarray, center_rc: tuple[int, int], size: int, fill: int) -> np.ndarray:
    """The ``size`` x ``size`` window of ``a`` whose centre cell is ``center_rc``; ``fill`` outside."""
    r0 = int(center_rc[0]) - size // 2
    c0 = int(center_rc[1]) - size // 2
    out = np.full((size, size), fill, dtype=a.dtype)
    h, w = a.shape
    sr0, sc0 = max(r0, 0), max(c0, 0)
    sr1, sc1 = min(r0 + size, h), min(c0 + size, w)
    if sr0 < sr1 and sc0 < sc1:
        out[sr0 - r0:sr1 - r0, sc0 - c0:sc1 - c0] = a[sr0:sr1, sc0:sc1]
    return out


def target_slice(crop_cells: int, target_cells: int) -> slice:
    """Rows (and columns) of the centred target mask inside a crop."""
    lo = (crop_cells - target_cells) // 2
    return slice(lo, lo + target_cells)
